"""ARX's window fits laid parameters first (issue 16, target 2) against the arithmetic they
replace, bit for bit: the same elementwise operations and the same sums in the same order,
so any difference (a reordered sum, a fused step) fails these tests, not a tolerance.

The old path is `lsq.gram_lstsq` on the Gram matrices laid windows first (the moments as
they were formed, copied here), with `lsq.invert_gram` and the residuals of
`arx._residuals`, as `arx._fit_windows` was.
"""

import numpy as np
import pytest
from numpy.typing import NDArray
from trfc.identification import arx
from trfc.identification.lsq import (
    GAUSS_JORDAN_BLOCK,
    INFLATION_SAMPLE,
    BatchFit,
    gram_lstsq,
    gram_scale,
    inflation_of,
    invert_gram,
    invert_gram_stack,
)

FloatArray = NDArray[np.float64]


def _identical(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit, NaN where NaN, and the same sign of every zero."""
    return bool(
        np.array_equal(a, b, equal_nan=True) and np.array_equal(np.signbit(a), np.signbit(b))
    )


def _windows(seed: int, n_windows: int, length: int):
    """A lightly damped ARX(2, 2) driven by white noise (plus an offset), and window starts."""
    rng = np.random.default_rng(seed)
    n = n_windows + length + 10
    u = rng.standard_normal(n)
    y = np.zeros(n)
    for t in range(2, n):
        y[t] = 1.6 * y[t - 1] - 0.8 * y[t - 2] + 0.5 * u[t - 1] + 0.2 * u[t - 2]
    y += 0.01 * rng.standard_normal(n) + 3.0
    start = np.sort(rng.integers(0, n - length, n_windows))
    return u, y, start


def _old_fit_windows(ud, yd, start, length, order) -> tuple[BatchFit, np.ndarray]:
    """`arx._fit_windows` before the layout change (main at session 8's start)."""
    frames = start[:, None] + np.arange(length)
    fu, fy = ud[frames], yd[frames]
    fu -= fu.mean(axis=1, keepdims=True)
    fy -= fy.mean(axis=1, keepdims=True)
    gram = _old_window_moments(fu, fy, order)
    rows = length - order
    p = 2 * order + 2
    scale = gram_scale(gram[:, :p, :p], rows)
    n = start.size
    own = [*range(order), p - 1]

    def ssr(theta, columns):
        return np.sum(arx._residuals(fu, fy, order, theta, columns) ** 2, axis=1)

    plain = gram_lstsq(
        gram[:, :p, :p],
        gram[:, :p, p],
        gram[:, p, p],
        rows=rows,
        scale=scale,
        ssr_of=lambda theta: ssr(theta, list(range(p))),
    )
    pick = (
        np.unique(np.linspace(0, n - 1, INFLATION_SAMPLE).astype(int))
        if n > INFLATION_SAMPLE
        else np.arange(n)
    )
    residual = arx._residuals(fu[pick], fy[pick], order, plain.theta[pick], list(range(p)))
    inflation = inflation_of(residual, per_window=n <= INFLATION_SAMPLE)
    fit = BatchFit(
        theta=plain.theta,
        covariance=plain.covariance * np.reshape(inflation, (-1, 1, 1)),
        r_squared=plain.r_squared,
        residual_variance=plain.residual_variance,
    )
    reduced = gram_lstsq(
        gram[:, own][:, :, own],
        gram[:, own, p],
        gram[:, p, p],
        rows=rows,
        scale=scale[own],
        ssr_of=lambda theta: ssr(theta, own),
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        share = 1.0 - fit.residual_variance / reduced.residual_variance
    return fit, share


def _old_window_moments(fu: FloatArray, fy: FloatArray, order: int) -> FloatArray:
    """`arx._window_moments` before the layout change: shape (windows, columns, columns).

    Columns in `_regression`'s order, [-y(t-1) .. -y(t-na), u(t) .. u(t-na), 1], then the
    target y(t): shape (windows, 2 na + 3, 2 na + 3). An entry is a sum over the rows of
    a product of two lagged signals, z_a(τ) z_b(τ + d) with d the lags' difference: there
    are 4 na + 3 such products, and one matrix product of each with the masks of the rows
    of every lag gives all the entries it makes.
    """
    length = fu.shape[1]
    rows = length - order
    signals = (fy, fu)
    # (signal, lag, sign) per column; the target y(t) last
    columns = [(0, k, -1.0) for k in range(1, order + 1)]
    columns += [(1, k, 1.0) for k in range(order + 1)]
    columns.append((0, 0, 1.0))
    total = len(columns) + 1  # the constant sits before the target, as in `_regression`
    const = total - 2
    place = [*range(const), total - 1]
    # rows[τ, lag]: whether sample τ of a series is the row t = τ + lag of the regression
    tau = np.arange(length)[:, None]
    lags = np.arange(order + 1)[None, :]
    in_rows = ((tau >= order - lags) & (tau < length - lags)).astype(np.float64)

    def over_rows(series: FloatArray) -> FloatArray:
        # Σ over the rows of the series shifted by each lag: column `lag` of the result
        return np.asarray(series @ in_rows[: series.shape[1]], dtype=np.float64)

    firsts = [over_rows(x) for x in signals]
    products: dict[tuple[int, int, int], FloatArray] = {}
    gram = np.empty((fu.shape[0], total, total))
    for i, (a, la, sa) in enumerate(columns):
        for j in range(i, len(columns)):
            b, lb, sb = columns[j]
            (p, lp), (q, lq) = ((a, la), (b, lb)) if la >= lb else ((b, lb), (a, la))
            key = (p, q, lp - lq)
            if key not in products:
                d = key[2]
                products[key] = over_rows(signals[p][:, : length - d] * signals[q][:, d:])
            sums = sa * sb * products[key][:, lp]
            gram[:, place[i], place[j]] = gram[:, place[j], place[i]] = sums
        sums = sa * firsts[a][:, la]
        gram[:, place[i], const] = gram[:, const, place[i]] = sums
    gram[:, const, const] = rows
    return gram


@pytest.mark.parametrize(
    ("order", "length", "n_windows"),
    [(2, 31, 1300), (4, 50, 700), (3, 31, 100), (6, 50, 2 * GAUSS_JORDAN_BLOCK + 3)],
)
def test_window_fits_are_the_old_arithmetic_bit_for_bit(order, length, n_windows):
    # the wheel's and steering's window lengths at their ARX rates (31 and 50 samples), more
    # windows than a block of the elimination and the residual sums, and fewer than the
    # inflation's sample (each window its own inflation)
    u, y, start = _windows(seed=order, n_windows=n_windows, length=length)
    fit, share = arx._fit_windows(u, y, start, length, order)
    old, old_share = _old_fit_windows(u, y, start, length, order)
    assert _identical(fit.theta, old.theta)
    assert _identical(fit.covariance, old.covariance)
    assert _identical(fit.residual_variance, old.residual_variance)
    assert _identical(share, old_share)
    # and the fit is the system's: A(z) = 1 - 1.6 z⁻¹ + 0.8 z⁻² at order 2 (1 % noise on y)
    if order == 2:
        np.testing.assert_allclose(np.median(fit.theta[:, :2], axis=0), [-1.6, 0.8], atol=0.02)


def test_gram_inverse_stack_is_invert_gram_bit_for_bit():
    rng = np.random.default_rng(4)
    n = GAUSS_JORDAN_BLOCK + 77  # a full block and a partial one
    x = rng.standard_normal((n, 30, 5)) * np.array([1.0, 1e3, 1e-2, 1.0, 5.0])
    gram = np.einsum("wri,wrj->wij", x, x)
    gram[3] = 0.0  # singular
    gram[8, 2, 1] = np.inf  # not finite
    gram[GAUSS_JORDAN_BLOCK + 5, :, 4] = gram[GAUSS_JORDAN_BLOCK + 5, :, 0]  # equal columns
    gram[GAUSS_JORDAN_BLOCK + 5, 4, :] = gram[GAUSS_JORDAN_BLOCK + 5, 0, :]
    gram[20] = np.diag([1.0, 1e-14, 1.0, 1.0, 1.0])  # conditioned past MAX_CONDITION
    ok, inverse = invert_gram_stack(np.ascontiguousarray(gram.transpose(1, 2, 0)))
    ref_ok, ref_inverse = invert_gram(gram)
    np.testing.assert_array_equal(ok, ref_ok)
    assert not ok[[3, 8, 20, GAUSS_JORDAN_BLOCK + 5]].any()
    assert ok.sum() == n - 4
    assert inverse.shape == (n, 5, 5)
    assert _identical(inverse, ref_inverse)


def test_residual_sums_are_the_rows_bit_for_bit():
    u, y, start = _windows(seed=9, n_windows=arx.SSR_BLOCK + 40, length=40)
    frames = start[:, None] + np.arange(40)
    fu, fy = u[frames] - 1.0, y[frames] - 3.0
    theta = np.random.default_rng(9).standard_normal((start.size, 8))
    columns = [0, 1, 2, 3, 4, 5, 6, 7]  # order 3: y lags, u lags, the constant
    ssr = arx._ssr(np.ascontiguousarray(fu.T), np.ascontiguousarray(fy.T), 3, theta, columns)
    rows = np.sum(arx._residuals(fu, fy, 3, theta, columns) ** 2, axis=1)
    assert _identical(ssr, rows)
