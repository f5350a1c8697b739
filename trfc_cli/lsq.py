"""Least squares for many windows at once, with parameter covariances.

Every window solves the same small problem (a few parameters, tens to hundreds of rows), so
the normal equations of all windows are formed with one `einsum` and solved with one
batched `solve`. Columns are scaled first, so derivatives [rad/s³] and offsets [rad/s]
share a conditioning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

AUTOCORRELATION_LAGS = 10
"""Residual lags used to widen the covariance for coloured residuals."""


@dataclass(frozen=True)
class BatchFit:
    """Least-squares fits of many windows."""

    theta: FloatArray
    """Parameters, shape (windows, parameters); NaN where the problem was singular."""
    covariance: FloatArray
    """Parameter covariance, shape (windows, parameters, parameters)."""
    r_squared: FloatArray
    """Share of the target's variance the fit explains, per window [1]."""
    residual_variance: FloatArray
    """Residual variance per window [target unit²]."""


def batched_lstsq(phi: FloatArray, target: FloatArray, *, coloured: bool = True) -> BatchFit:
    """Fit ``target ≈ phi @ theta`` per window.

    Args:
        phi: regressors, shape (windows, rows, parameters).
        target: shape (windows, rows).
        coloured: widen the covariance by the residuals' autocorrelation (Bartlett-weighted,
            `AUTOCORRELATION_LAGS` lags), since filtered or sampled-fast residuals are not
            white and plain σ²(ΦᵀΦ)⁻¹ would understate the uncertainty.
    """
    n_windows, rows, n_par = phi.shape
    scale = np.sqrt(np.mean(phi**2, axis=(0, 1)))
    scale[scale == 0] = 1.0
    phi_s = phi / scale
    gram = np.einsum("wri,wrj->wij", phi_s, phi_s)
    rhs = np.einsum("wri,wr->wi", phi_s, target)
    theta_s = np.full((n_windows, n_par), np.nan)
    inverse = np.full((n_windows, n_par, n_par), np.nan)
    ok = np.linalg.cond(gram) < 1e12  # noqa: PLR2004 - numerically singular beyond this
    if ok.any():
        inverse[ok] = np.linalg.inv(gram[ok])
        theta_s[ok] = np.einsum("wij,wj->wi", inverse[ok], rhs[ok])
    residual = target - np.einsum("wri,wi->wr", phi_s, theta_s)
    dof = max(rows - n_par, 1)
    sigma2 = np.sum(residual**2, axis=1) / dof
    centred = target - target.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        r2 = 1.0 - np.sum(residual**2, axis=1) / np.sum(centred**2, axis=1)
    inflation = _inflation(residual) if coloured else np.ones(n_windows)
    cov_s = inverse * (sigma2 * inflation)[:, None, None]
    theta = theta_s / scale
    covariance = cov_s / np.outer(scale, scale)
    return BatchFit(theta=theta, covariance=covariance, r_squared=r2, residual_variance=sigma2)


def _inflation(residual: FloatArray) -> FloatArray:
    """Variance inflation 1 + 2 Σ (1 - k/(m+1)) ρ_k of each window's residuals (≥ 1)."""
    lags = min(AUTOCORRELATION_LAGS, residual.shape[1] // 4)
    if lags < 1:
        return np.ones(residual.shape[0])
    e = residual - residual.mean(axis=1, keepdims=True)
    power = np.sum(e * e, axis=1)
    total = np.ones(residual.shape[0])
    with np.errstate(invalid="ignore", divide="ignore"):
        for k in range(1, lags + 1):
            rho = np.sum(e[:, :-k] * e[:, k:], axis=1) / power
            total += 2.0 * (1.0 - k / (lags + 1)) * rho
    return np.where(np.isfinite(total), np.maximum(total, 1.0), 1.0)
