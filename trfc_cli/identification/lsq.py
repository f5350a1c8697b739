"""Least squares for many windows at once, with parameter covariances.

Every window solves the same small problem (a few parameters, tens to hundreds of rows), so
the normal equations of all windows are formed with one `einsum` and solved with one
batched `solve`. Columns are scaled first, so derivatives [rad/s³] and offsets [rad/s]
share a conditioning.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.identification.windows import span_sums

FloatArray = NDArray[np.float64]

INFLATION_SAMPLE = 256
"""Windows on which the residuals' autocorrelation is measured."""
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
    scale, phi_s, inverse, theta_s = _scaled_solve(phi, target)
    residual = target - (phi_s @ theta_s[:, :, None])[:, :, 0]
    dof = max(rows - n_par, 1)
    ssr = np.sum(residual**2, axis=1)
    sigma2 = ssr / dof
    centred = target - target.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        r2 = 1.0 - ssr / np.sum(centred**2, axis=1)
    if not coloured:
        inflation: float | FloatArray = np.ones(n_windows)
    elif n_windows > INFLATION_SAMPLE:
        # the residuals' colour is a property of the signals, not of one window: measure it on
        # an even sample and use the median for all (the full computation costs as much as the fit)
        pick = np.unique(np.linspace(0, n_windows - 1, INFLATION_SAMPLE).astype(int))
        inflation = np.full(n_windows, inflation_of(residual[pick], per_window=False))
    else:
        inflation = _inflation(residual)
    cov_s = inverse * (sigma2 * inflation)[:, None, None]
    theta = theta_s / scale
    covariance = cov_s / np.outer(scale, scale)
    return BatchFit(theta=theta, covariance=covariance, r_squared=r2, residual_variance=sigma2)


def batched_theta(phi: FloatArray, target: FloatArray) -> FloatArray:
    """The parameters of `batched_lstsq` alone (bit-identical), without residuals or covariance."""
    scale, _, _, theta_s = _scaled_solve(phi, target)
    return np.asarray(theta_s / scale, dtype=np.float64)


def gram_lstsq(
    gram: FloatArray,
    rhs: FloatArray,
    yy: FloatArray,
    *,
    rows: int,
    scale: FloatArray,
    inflation: float | FloatArray = 1.0,
    ssr_of: Callable[[FloatArray], FloatArray] | None = None,
) -> BatchFit:
    """`batched_lstsq` from each window's normal equations instead of its rows.

    The same column scaling (`scale`, from `gram_scale`), conditioning test, solution and
    covariance, to round-off: the arithmetic of forming ΦᵀΦ is the caller's (prefix sums
    of lagged products, sums over bins), which is where the batched matrix products of
    `batched_lstsq` spent their time. The residual sum of squares is yᵀy - θ·Φᵀy.

    Args:
        gram: ΦᵀΦ per window, shape (windows, parameters, parameters).
        rhs: Φᵀy per window, shape (windows, parameters).
        yy: yᵀy per window [target unit²].
        rows: rows of every window's problem.
        scale: column scales, shape (parameters,).
        inflation: variance inflation for coloured residuals (see `batched_lstsq`).
        ssr_of: the residual sum of squares per window for parameters θ (windows,
            parameters), from the rows, where yᵀy - θ·Φᵀy would lose digits to cancellation.
    """
    n_par = rhs.shape[1]
    outer = np.outer(scale, scale)
    rhs_s = rhs / scale
    _, inverse = invert_gram(gram / outer)
    theta_s = (inverse @ rhs_s[:, :, None])[:, :, 0]
    theta = theta_s / scale
    if ssr_of is None:
        ssr = np.maximum(yy - np.einsum("wi,wi->w", theta_s, rhs_s), 0.0)
    else:
        ssr = ssr_of(theta)
    sigma2 = ssr / max(rows - n_par, 1)
    covariance = inverse * (sigma2 * inflation)[:, None, None] / outer
    return BatchFit(
        theta=theta,
        covariance=covariance,
        r_squared=np.full(rhs.shape[0], np.nan),
        residual_variance=sigma2,
    )


def gram_scale(gram: FloatArray, rows: int) -> FloatArray:
    """The column scales of `batched_lstsq` (RMS over all windows and rows) from ΦᵀΦ."""
    n_windows = gram.shape[0]
    diagonal = np.einsum("wii->i", gram) if n_windows else np.zeros(gram.shape[1])
    scale = np.sqrt(diagonal / max(n_windows * rows, 1))
    scale[scale == 0] = 1.0
    return np.asarray(scale, dtype=np.float64)


def _scaled_solve(
    phi: FloatArray, target: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Column scales, scaled regressors, inverse Gram matrices and scaled parameters."""
    scale = np.sqrt(np.mean(phi**2, axis=(0, 1)))
    scale[scale == 0] = 1.0
    phi_s = phi / scale
    phi_t = phi_s.transpose(0, 2, 1)
    gram = phi_t @ phi_s
    rhs = (phi_t @ target[:, :, None])[:, :, 0]
    _, inverse = _invert(gram)
    theta_s = (inverse @ rhs[:, :, None])[:, :, 0]
    return scale, phi_s, inverse, theta_s


def inflation_of(residual: FloatArray, *, per_window: bool) -> float | FloatArray:
    """`batched_lstsq`'s variance inflation from the residuals of its sample of windows.

    Per window (`per_window`, when there were at most `INFLATION_SAMPLE` windows), else the
    median over the sample's finite values, for all windows (1 without any).
    """
    sampled = _inflation(residual)
    if per_window:
        return sampled
    finite = np.isfinite(sampled)
    return float(np.median(sampled[finite])) if finite.any() else 1.0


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


@dataclass(frozen=True)
class WindowMoments:
    """Sums of products of regressors and target over sample spans (windows)."""

    sums: FloatArray
    """Σ z_i z_j per window, shape (windows, columns, columns), in scaled units."""
    scale: FloatArray
    """Scale of each column (its RMS over the record)."""
    spoiled: NDArray[np.bool_]
    """True for windows holding a NaN in any column."""
    rows: NDArray[np.int64]
    """Samples per window."""


def span_moments(
    columns: FloatArray,
    start: NDArray[np.int64],
    stop: NDArray[np.int64],
    *,
    trend: bool = False,
) -> WindowMoments:
    """Second moments of `columns` over the sample spans [start, stop), any lengths.

    With `trend`, one more column follows the given ones: each span's own centred time
    τ = (k - centre) / σ (σ its RMS over the span, so the column is O(1) in every span),
    a linear trend regressor local to the span. Its moments come from prefix sums of
    k · z_j: Σ τ z_j = (Σ k z_j - centre Σ z_j) / σ, and Σ τ² = rows exactly.
    """
    z = np.array(columns, dtype=np.float64)
    bad = ~np.isfinite(z).all(axis=1)
    z[bad] = 0.0
    scale = np.sqrt(np.mean(z[~bad] ** 2, axis=0)) if (~bad).any() else np.ones(z.shape[1])
    scale[~(scale > 0)] = 1.0
    z /= scale
    k = z.shape[1]
    total = k + 1 if trend else k
    sums = np.empty((start.size, total, total))
    for i in range(k):
        for j in range(i, k):
            sums[:, i, j] = sums[:, j, i] = span_sums(z[:, i] * z[:, j], start, stop)
    rows = (stop - start).astype(np.int64)
    if trend:
        index = np.arange(z.shape[0], dtype=np.float64)
        centre = (start + stop - 1) / 2.0
        sigma = np.sqrt(np.maximum(rows**2 - 1, 1) / 12.0)
        for j in range(k):
            plain = span_sums(z[:, j], start, stop)
            weighted = span_sums(index * z[:, j], start, stop) - centre * plain
            sums[:, k, j] = sums[:, j, k] = weighted / sigma
        sums[:, k, k] = rows * (rows**2 - 1) / 12.0 / sigma**2
        scale = np.r_[scale, 1.0]
    spoiled = span_sums(np.asarray(bad, dtype=np.float64), start, stop) > 0
    return WindowMoments(sums=sums, scale=scale, spoiled=spoiled, rows=rows)


def solve_moments(
    moments: WindowMoments, regressors: list[int], target: int, *, inflation: float = 1.0
) -> BatchFit:
    """Least squares of column `target` on `regressors` per window, from their moments.

    The residual sum of squares is Σy² - θ·Φᵀy. `inflation` widens the covariance for
    coloured residuals (see `batched_lstsq`; estimate it on a sample of windows).
    """
    idx = np.array(regressors)
    gram = moments.sums[:, idx[:, None], idx[None, :]]
    rhs = moments.sums[:, idx, target]
    yy = moments.sums[:, target, target]
    n_windows, n_par = rhs.shape
    _, inverse = _invert(gram)
    inverse[moments.spoiled] = np.nan
    theta_s = (inverse @ rhs[:, :, None])[:, :, 0]
    ssr = np.maximum(yy - np.einsum("wi,wi->w", theta_s, rhs), 0.0)
    dof = np.maximum(moments.rows - n_par, 1)
    sigma2_s = ssr / dof
    scale_y = moments.scale[target]
    scale_x = moments.scale[idx]
    theta = theta_s * scale_y / scale_x
    covariance = inverse * (sigma2_s * inflation)[:, None, None] * scale_y**2
    covariance /= np.outer(scale_x, scale_x)
    return BatchFit(
        theta=theta,
        covariance=covariance,
        r_squared=np.full(n_windows, np.nan),
        residual_variance=sigma2_s * scale_y**2,
    )


MAX_CONDITION = 1e12
"""Gram matrices conditioned worse than this are treated as singular."""


def inverses(safe: FloatArray) -> FloatArray:
    """`np.linalg.inv` of each finite matrix of (matrices, p, p); NaN for an exactly singular one.

    One batched LAPACK call; only when a matrix is exactly singular (the batch raises) is
    each inverted alone, so one bad window does not spoil the others.
    """
    try:
        return np.asarray(np.linalg.inv(safe), dtype=np.float64)
    except np.linalg.LinAlgError:  # an exactly singular window: invert one by one
        n, p, _ = safe.shape
        inverse = np.full((n, p, p), np.nan)
        for k in range(n):
            with contextlib.suppress(np.linalg.LinAlgError):
                inverse[k] = np.linalg.inv(safe[k])
        return inverse


def _invert(gram: FloatArray) -> tuple[NDArray[np.bool_], FloatArray]:
    """Inverses of the Gram matrices that are finite and conditioned below `MAX_CONDITION`.

    Returns a mask of the good ones and the inverses, NaN for the others. The condition
    number is estimated as ‖G‖₁ ‖G⁻¹‖₁ (an upper bound within a factor of the dimension),
    far cheaper than singular values for tens of thousands of windows.
    """
    n, p, _ = gram.shape
    if n == 0:
        return np.zeros(0, dtype=bool), np.empty((0, p, p))
    finite = np.asarray(np.isfinite(gram).all(axis=(1, 2)), dtype=bool)
    safe = np.where(finite[:, None, None], gram, np.eye(p))
    inverse = inverses(safe)
    norm = np.abs(safe).sum(axis=1).max(axis=1)
    norm_inv = np.abs(inverse).sum(axis=1).max(axis=1)
    with np.errstate(invalid="ignore", over="ignore"):
        ok = finite & np.isfinite(norm_inv) & (norm * norm_inv < MAX_CONDITION)
    inverse[~ok] = np.nan
    return np.asarray(ok, dtype=bool), inverse


def invert_gram(gram: FloatArray) -> tuple[NDArray[np.bool_], FloatArray]:
    """`_invert` for symmetric positive semi-definite matrices (Gram matrices), vectorised.

    Gauss-Jordan elimination without pivoting (stable for positive definite matrices),
    each step one operation over all windows at once: for thousands of small matrices
    many times faster than LAPACK's one call per matrix. Equal to `_invert`'s inverses to
    round-off (relative differences about the condition number times 1e-16); the same
    conditioning test, so matrices that are singular, or nearly, give NaN here too.
    """
    p = gram.shape[1]
    finite = np.asarray(np.isfinite(gram).all(axis=(1, 2)), dtype=bool)
    safe = np.where(finite[:, None, None], gram, np.eye(p))
    work = np.ascontiguousarray(safe.transpose(1, 2, 0))  # (p, p, windows): steps over windows
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        gauss_jordan(work)
        inverse = np.ascontiguousarray(work.transpose(2, 0, 1))
        norm = np.abs(safe).sum(axis=1).max(axis=1)
        norm_inv = np.abs(inverse).sum(axis=1).max(axis=1)
        ok = finite & np.isfinite(norm_inv) & (norm * norm_inv < MAX_CONDITION)
    inverse[~ok] = np.nan
    return np.asarray(ok, dtype=bool), inverse


def gauss_jordan(work: FloatArray, scratch: FloatArray | None = None) -> None:
    """Invert in place each matrix of `work`, shape (p, p, windows), by Gauss-Jordan steps.

    No pivoting: meant for Gram matrices (symmetric, positive definite when they are any
    good); a singular one gives inf or NaN, which the callers' conditioning tests refuse.
    Each step works on all windows at once (the last axis, contiguous). `scratch`, of
    `work`'s shape, takes each step's rank-one update instead of a new temporary (the same
    numbers). Callers set numpy's error state (a zero pivot divides by zero).
    """
    p = work.shape[0]
    for k in range(p):
        pivot = work[k, k].copy()
        work[k, k] = 1.0
        work[k] /= pivot
        factor = work[:, k].copy()
        factor[k] = 0.0
        row = work[k].copy()
        work[:, k] = 0.0
        work[k] = row
        if scratch is None:
            work -= factor[:, None, :] * row[None, :, :]
        else:
            np.multiply(factor[:, None, :], row[None, :, :], out=scratch)
            work -= scratch


GAUSS_JORDAN_BLOCK = 512
"""Windows whose matrices `invert_gram_stack` eliminates at once (their work fits the L2 cache)."""


def invert_gram_stack(gram: FloatArray) -> tuple[NDArray[np.bool_], FloatArray]:
    """`invert_gram` of Gram matrices stored parameters first, shape (p, p, windows), bit for bit.

    The same elimination, step for step and element for element, in the layout it steps
    over (no transposing copy of the input), `GAUSS_JORDAN_BLOCK` windows at a time into
    one reused buffer (no temporary of the whole stack per step). Returns the mask of
    good matrices and the inverses as `invert_gram` does, shape (windows, p, p).
    """
    p, _, n = gram.shape
    finite = np.asarray(np.isfinite(gram).all(axis=(0, 1)), dtype=bool)
    safe = gram if finite.all() else np.where(finite, gram, np.eye(p)[:, :, None])
    work = np.empty((p, p, min(n, GAUSS_JORDAN_BLOCK)))
    update = np.empty_like(work)
    inverse = np.empty((n, p, p))
    norm, norm_inv = np.empty(n), np.empty(n)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for lo in range(0, n, GAUSS_JORDAN_BLOCK):
            m = min(n - lo, GAUSS_JORDAN_BLOCK)
            block, rank_one = work[:, :, :m], update[:, :, :m]
            # the 1-norms as `invert_gram` takes them: column sums (in row order), their maximum
            norm[lo : lo + m] = (
                np.abs(safe[:, :, lo : lo + m], out=rank_one).sum(axis=0).max(axis=0)
            )
            block[...] = safe[:, :, lo : lo + m]
            gauss_jordan(block, rank_one)
            inverse[lo : lo + m] = block.transpose(2, 0, 1)
            norm_inv[lo : lo + m] = np.abs(block, out=rank_one).sum(axis=0).max(axis=0)
        ok = finite & np.isfinite(norm_inv) & (norm * norm_inv < MAX_CONDITION)
    inverse[~ok] = np.nan
    return np.asarray(ok, dtype=bool), inverse


def residual_inflation(residuals: FloatArray) -> float:
    """Median variance inflation of a sample of windows' residuals (rows = windows)."""
    if residuals.size == 0:
        return 1.0
    return float(np.median(_inflation(residuals)))
