"""The ct fit's window solves from their moments: `lsq.solve_moments`'s numbers, only those kept.

ct solves four least-squares problems per window (with and without the current, with and
without the window's trend) and keeps of each the residual variance, and of the two with
the current the parameters and the covariance of [a1, a0]. `lsq.solve_moments` makes every
parameter's covariance too, and its conditioning test sums over axes of three or four
elements, which numpy does slowly: on a 1-hour log those took a third of the solves. Here
the same operations give the same numbers, bit for bit (`tests/trfc_cli/identification/
test_ct_solve.py`), the rest is left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.identification.lsq import MAX_CONDITION, WindowMoments, inverses

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MomentFit:
    """One least-squares problem per window, solved from the window's moments."""

    theta: FloatArray
    """Parameters, shape (windows, regressors)."""
    cov_a: FloatArray
    """Covariance of the first two parameters, shape (windows, 2, 2)."""
    residual_variance: FloatArray
    """Residual variance per window [target unit²]."""


def fit(moments: WindowMoments, regressors: list[int], target: int) -> MomentFit:
    """`lsq.solve_moments`'s θ, residual variance and covariance of the first two regressors."""
    theta_s, inverse, sigma2_s = _solved(moments, regressors, target)
    scale_y = moments.scale[target]
    scale_x = moments.scale[np.array(regressors)]
    theta = theta_s * scale_y / scale_x
    # with solve_moments' inflation 1.0: σ² · 1.0 is σ²
    cov_a = inverse[:, :2, :2] * (sigma2_s * 1.0)[:, None, None] * scale_y**2
    cov_a /= np.outer(scale_x[:2], scale_x[:2])
    return MomentFit(theta=theta, cov_a=cov_a, residual_variance=sigma2_s * scale_y**2)


def residual_variance(moments: WindowMoments, regressors: list[int], target: int) -> FloatArray:
    """`lsq.solve_moments(moments, regressors, target)`'s residual variance alone."""
    _, _, sigma2_s = _solved(moments, regressors, target)
    return np.asarray(sigma2_s * moments.scale[target] ** 2, dtype=np.float64)


def _solved(
    moments: WindowMoments, regressors: list[int], target: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Scaled θ, the inverse Gram matrices and the scaled residual variance per window."""
    idx = np.array(regressors)
    gram = moments.sums[:, idx[:, None], idx[None, :]]
    rhs = moments.sums[:, idx, target]
    yy = moments.sums[:, target, target]
    inverse = _inverse(gram)
    inverse[moments.spoiled] = np.nan
    theta_s = (inverse @ rhs[:, :, None])[:, :, 0]
    ssr = np.maximum(yy - np.einsum("wi,wi->w", theta_s, rhs), 0.0)
    dof = np.maximum(moments.rows - idx.size, 1)
    return theta_s, inverse, ssr / dof


def _inverse(gram: FloatArray) -> FloatArray:
    """`lsq._invert(gram)`'s inverses (NaN where not finite or badly conditioned).

    The column sums of |G| of its condition test add the rows one after the other, as
    numpy's sum over the rows does.
    """
    n, p, _ = gram.shape
    if n == 0:
        return np.empty((0, p, p))
    finite = np.asarray(np.isfinite(gram).reshape(n, -1).all(axis=1), dtype=bool)
    safe = np.where(finite[:, None, None], gram, np.eye(p))
    inverse = inverses(safe)
    with np.errstate(invalid="ignore", over="ignore"):
        ok = finite & (_norm_1(safe) * _norm_1(inverse) < MAX_CONDITION)
    inverse[~ok] = np.nan
    return np.asarray(inverse, dtype=np.float64)


def _norm_1(matrices: FloatArray) -> FloatArray:
    """‖M‖₁ (largest column sum of |M|) per matrix of (matrices, rows, columns); NaN with one."""
    magnitude = np.abs(matrices)
    sums = magnitude[:, 0].copy()
    for i in range(1, magnitude.shape[1]):
        sums += magnitude[:, i]
    return np.asarray(np.max(sums, axis=1), dtype=np.float64)
