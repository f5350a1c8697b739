"""Discrete ARX identification per window, after anti-alias decimation.

    y[t] + a1 y[t-1] + ... + a_na y[t-na] = b0 u[t] + ... + b_na u[t-na] + c + e[t]

Plain ARX(2, 2) on fast raw data is biased by output noise (docs/identification.md), so the signals
are first decimated to `arx_rate_hz` (about 10x the mode) and the order is chosen by BIC
over `arx_orders` on a sample of windows (one order per log: a per-window choice would add
variance). The friction mode is the pole pair in the band nearest the model's own FRF peak
(`modes.dominant_discrete_mode`); its uncertainty comes from the parameter covariance
through the root sensitivity dz/da_k = -z^(na-k) / A'(z).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from trfc.identification.lsq import (
    INFLATION_SAMPLE,
    BatchFit,
    batched_lstsq,
    inflation_of,
    invert_gram_stack,
)
from trfc.identification.modes import (
    MIN_INPUT_SHARE,
    Flag,
    FlagArray,
    ModeTrack,
    TransferModel,
    refuse,
)
from trfc.identification.settings import SubsystemSettings
from trfc.identification.windows import Windows, make_windows, runs
from trfc.parsers import dsp, zero_phase

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_MIN_RUN = 30
"""Decimated samples a run needs for the zero-phase filter's padding."""
ORDER_SAMPLE = 200
"""Windows used to choose the order."""
PEAK_GRID = 64
"""Log-spaced frequencies on which each model's FRF peak is searched."""
CHUNK = 4096
SSR_BLOCK = 512
"""Windows whose residuals `_ssr` builds at once (their rows fit the L2 cache)."""


def decimate(x: FloatArray, factor: int, *, rate_hz: float) -> FloatArray:
    """Anti-alias (zero-phase Butterworth at 0.8 of the new Nyquist) and keep every `factor`-th.

    Each finite run is filtered on its own, so NaN gaps stay gaps and do not spread.
    """
    if factor == 1:
        return x.copy()
    sos = dsp.butter_lowpass_sos(6, 0.8 * rate_hz / factor / 2, rate_hz)
    out = np.full(-(-x.size // factor), np.nan)  # the samples 0, factor, 2 factor, ...
    for lo, hi in runs(np.isfinite(x)):
        if hi - lo > _MIN_RUN * factor:
            first = -(-lo // factor) * factor  # the first kept sample of the run
            # sosfiltfilt's numbers with one buffer of the run (it held five)
            kept = zero_phase.filtfilt(sos, x[lo:hi])[first - lo :: factor]
            out[first // factor : first // factor + kept.size] = kept
    return out


def arx_track(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    base_flags: FlagArray,
    *,
    clock_start_s: float,
) -> tuple[ModeTrack, int]:
    """Natural frequency per window by ARX; also returns the order used."""
    factor = max(round(settings.rate_hz / settings.arx_rate_hz), 1)
    rate = settings.rate_hz / factor
    ud, yd = (
        decimate(u, factor, rate_hz=settings.rate_hz),
        decimate(y, factor, rate_hz=settings.rate_hz),
    )
    dec = make_windows(
        windows.end_s,
        clock_start_s=clock_start_s,
        rate_hz=rate,
        n_samples=ud.size,
        window_s=settings.window_s,
    )
    n = windows.end_s.size
    f0, std, zeta, quality = (np.full(n, np.nan) for _ in range(4))
    flags = base_flags.copy()
    flags[~dec.covered] |= Flag.NOT_COVERED
    covered = np.flatnonzero(dec.covered)
    clean = ~dec.spoiled(ud, yd)
    flags[covered[~clean]] |= Flag.GAP
    order = settings.arx_order or _choose_order(
        ud, yd, dec.start_index[covered[clean]], dec.length, settings.arx_orders
    )
    lo, hi = settings.band_hz
    grid = np.geomspace(lo, hi, PEAK_GRID)
    coefficients = np.full((n, 2 * order + 1), np.nan)  # [a1..a_na, b0..b_na] per window
    for start in range(0, covered.size, CHUNK):
        part = slice(start, start + CHUNK)
        ok = clean[part]
        idx = covered[part][ok]
        if idx.size == 0:
            continue
        fit, share = _fit_windows(ud, yd, dec.start_index[idx], dec.length, order)
        freq, damping, sd = _modes(fit, order, rate, settings.band_hz, grid)
        f0[idx], std[idx], zeta[idx], quality[idx] = freq, sd, damping, share
        coefficients[idx] = fit.theta[:, : 2 * order + 1]
    fitted = dec.covered & ((flags & Flag.GAP) == 0)
    flags[fitted & ~np.isfinite(f0)] |= Flag.NO_MODE
    flags[fitted & ~(quality >= MIN_INPUT_SHARE)] |= Flag.POOR_FIT
    refuse(f0, flags, std, zeta)
    model = TransferModel(
        "z",
        numerator=coefficients[:, order:],
        denominator=np.column_stack([np.ones(n), coefficients[:, :order]]),
        rate_hz=rate,
    )
    return ModeTrack("arx", f0, std, zeta, quality, flags, model), order


def _regression(fu: FloatArray, fy: FloatArray, order: int) -> tuple[FloatArray, FloatArray]:
    """ARX(order, order + 1) regressors with a constant, and targets, per window."""
    length = fu.shape[1]
    rows = length - order
    cols = [-fy[:, order - k : length - k] for k in range(1, order + 1)]
    cols += [fu[:, order - k : length - k] for k in range(order + 1)]
    cols.append(np.ones((fu.shape[0], rows)))
    return np.stack(cols, axis=2), fy[:, order:]


def _fit(
    fu: FloatArray, fy: FloatArray, order: int, *, input_share: bool = False
) -> tuple[BatchFit, FloatArray]:
    """ARX fit per window, and (if asked) the share of the AR-only residual the input explains."""
    fu = fu - fu.mean(axis=1, keepdims=True)
    fy = fy - fy.mean(axis=1, keepdims=True)
    phi, target = _regression(fu, fy, order)
    fit = batched_lstsq(phi, target)
    share = np.full(fu.shape[0], np.nan)
    if input_share:
        own = [*range(order), phi.shape[2] - 1]  # output lags and the constant
        reduced = batched_lstsq(phi[:, :, own], target, coloured=False)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = 1.0 - fit.residual_variance / reduced.residual_variance
    return fit, share


def _fit_windows(
    ud: FloatArray, yd: FloatArray, start: NDArray[np.int64], length: int, order: int
) -> tuple[BatchFit, FloatArray]:
    """`_fit(..., input_share=True)` of the gap-free windows [start, start + length).

    From each window's normal equations (`_window_moments`) rather than its regressor
    rows: the same fits to round-off, in a fraction of the time. The residuals (for their
    variance, and their colour as `batched_lstsq` measures it on up to
    `INFLATION_SAMPLE` evenly spread windows) are computed row by row, lag by lag.
    Bit for bit the numbers `gram_lstsq` gave from these normal equations: they are laid
    parameters first and the frames time first for the residuals (windows along the last
    axis), so that each step of the elimination and of the residual sums is one pass over
    contiguous memory, and every sum is taken in the order `gram_lstsq` took it.
    """
    frames = start[:, None] + np.arange(length)
    fu, fy = ud[frames], yd[frames]
    fu -= fu.mean(axis=1, keepdims=True)
    fy -= fy.mean(axis=1, keepdims=True)
    gram = _window_moments(fu, fy, order)
    fu_t, fy_t = np.ascontiguousarray(fu.T), np.ascontiguousarray(fy.T)  # (length, windows)
    rows = length - order
    p = 2 * order + 2
    # `gram_scale`: the diagonal summed over the windows, one window after the other
    diagonal = np.stack([gram[i, i] for i in range(p)], axis=1)
    scale = np.sqrt(np.einsum("wi->i", diagonal) / max(start.size * rows, 1))
    scale[scale == 0] = 1.0
    n = start.size
    everything = list(range(p))
    own = [*range(order), p - 1]  # output lags and the constant
    theta, inverse, outer = _solve(gram, everything, scale)
    sigma2 = _ssr(fu_t, fy_t, order, theta, everything) / max(rows - p, 1)
    pick = (
        np.unique(np.linspace(0, n - 1, INFLATION_SAMPLE).astype(int))
        if n > INFLATION_SAMPLE
        else np.arange(n)
    )
    residual = _residuals(fu[pick], fy[pick], order, theta[pick], everything)
    inflation = inflation_of(residual, per_window=n <= INFLATION_SAMPLE)
    fit = BatchFit(
        theta=theta,
        covariance=inverse * sigma2[:, None, None] / outer * np.reshape(inflation, (-1, 1, 1)),
        r_squared=np.full(n, np.nan),
        residual_variance=sigma2,
    )
    theta_own, _, _ = _solve(gram, own, scale)
    sigma2_own = _ssr(fu_t, fy_t, order, theta_own, own) / max(rows - len(own), 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = 1.0 - sigma2 / sigma2_own
    return fit, share


def _solve(
    gram: FloatArray, columns: list[int], scale: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """θ, the scaled inverse and the scales' outer product of the regressors `columns`.

    `gram_lstsq`'s arithmetic for the target (the last column of `gram`, laid parameters
    first) on those regressors, bit for bit: scaled normal equations, inverted by
    `invert_gram_stack`, solved by the same batched matrix-vector products.
    """
    idx = np.array(columns)
    column_scale = scale[idx]
    outer = np.outer(column_scale, column_scale)
    rhs = np.ascontiguousarray(gram[idx, -1].T) / column_scale  # Φᵀy, (windows, parameters)
    first = columns == list(range(len(columns)))  # a leading block: a view, not a copy
    normal = gram[: len(columns), : len(columns)] if first else gram[idx[:, None], idx[None, :]]
    _, inverse = invert_gram_stack(normal / outer[:, :, None])
    theta = (inverse @ rhs[:, :, None])[:, :, 0] / column_scale
    return np.asarray(theta, dtype=np.float64), inverse, outer


def _ssr(
    fu: FloatArray, fy: FloatArray, order: int, theta: FloatArray, columns: list[int]
) -> FloatArray:
    """Σ of the squared `_residuals` per window, from the frames laid time first.

    The residuals are built a lag at a time over contiguous rows of samples, then summed
    per window as `_residuals`' rows are (the same values, the same order), `SSR_BLOCK`
    windows at a time.
    """
    length, n = fu.shape
    ssr = np.empty(n)
    out = np.empty((length - order, min(n, SSR_BLOCK)))
    term = np.empty_like(out)
    for lo in range(0, n, SSR_BLOCK):
        hi = min(lo + SSR_BLOCK, n)
        residual, product = out[:, : hi - lo], term[:, : hi - lo]
        residual[...] = fy[order:, lo:hi]
        for k, column in enumerate(columns):
            weight = theta[lo:hi, k]
            if column < order:  # -y(t - lag)
                lag = column + 1
                residual += np.multiply(fy[order - lag : length - lag, lo:hi], weight, out=product)
            elif column < 2 * order + 1:  # u(t - lag)
                lag = column - order
                residual -= np.multiply(fu[order - lag : length - lag, lo:hi], weight, out=product)
            else:  # the constant
                residual -= weight
        ssr[lo:hi] = np.sum(np.ascontiguousarray(residual.T) ** 2, axis=1)
    return ssr


def _residuals(
    fu: FloatArray, fy: FloatArray, order: int, theta: FloatArray, columns: list[int]
) -> FloatArray:
    """Residuals y - Φθ of `_regression`'s rows per window, θ for the regressors `columns`.

    Built lag by lag from the frames, without forming Φ.
    """
    length = fu.shape[1]
    out = fy[:, order:].copy()
    for k, column in enumerate(columns):
        weight = theta[:, k, None]
        if column < order:  # -y(t - lag)
            lag = column + 1
            out += weight * fy[:, order - lag : length - lag]
        elif column < 2 * order + 1:  # u(t - lag)
            lag = column - order
            out -= weight * fu[:, order - lag : length - lag]
        else:  # the constant
            out -= weight
    return out


def _window_moments(fu: FloatArray, fy: FloatArray, order: int) -> FloatArray:
    """ΦᵀΦ, Φᵀy and yᵀy of `_regression` of the (mean-free) windows `fu`, `fy`.

    Columns in `_regression`'s order, [-y(t-1) .. -y(t-na), u(t) .. u(t-na), 1], then the
    target y(t): shape (2 na + 3, 2 na + 3, windows), parameters first. An entry is a sum
    over the rows of a product of two lagged signals, z_a(τ) z_b(τ + d) with d the lags'
    difference: there are 4 na + 3 such products, and one matrix product of each with the
    masks of the rows of every lag gives all the entries it makes. (The products stay
    windows first: BLAS sums a matrix product in an order that depends on its layout.)
    """
    n, length = fu.shape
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
    flat = [x.reshape(-1) for x in signals]
    lagged = np.empty((n, length))  # row w: z_p(τ) z_q(τ + d) of window w for τ < length - d

    def product(p: int, q: int, d: int) -> FloatArray:
        # one pass over the frames end to end; the last d of each row straddle two windows
        np.multiply(
            flat[p][: flat[p].size - d], flat[q][d:], out=lagged.reshape(-1)[: lagged.size - d]
        )
        return lagged[:, : length - d]

    products: dict[tuple[int, int, int], FloatArray] = {}
    gram = np.empty((total, total, n))
    for i, (a, la, sa) in enumerate(columns):
        for j in range(i, len(columns)):
            b, lb, sb = columns[j]
            (p, lp), (q, lq) = ((a, la), (b, lb)) if la >= lb else ((b, lb), (a, la))
            key = (p, q, lp - lq)
            if key not in products:
                products[key] = over_rows(product(*key))
            sums = sa * sb * products[key][:, lp]
            gram[place[i], place[j]] = gram[place[j], place[i]] = sums
        sums = sa * firsts[a][:, la]
        gram[place[i], const] = gram[const, place[i]] = sums
    gram[const, const] = rows
    return gram


def _choose_order(
    ud: FloatArray,
    yd: FloatArray,
    start: NDArray[np.int64],
    length: int,
    orders: tuple[int, ...],
) -> int:
    """The order with the lowest BIC summed over up to `ORDER_SAMPLE` evenly spread windows.

    `start`: the first samples of the gap-free windows of `length` samples.
    """
    if start.size == 0:
        return orders[len(orders) // 2]
    pick = np.unique(np.linspace(0, start.size - 1, min(ORDER_SAMPLE, start.size)).astype(int))
    frames = start[pick, None] + np.arange(length)
    fu, fy = ud[frames], yd[frames]
    best, best_bic = orders[0], math.inf
    for order in orders:
        if length - order < 4 * (2 * order + 2):  # too few rows for this many parameters
            continue
        fit, _ = _fit(fu, fy, order)
        rows = length - order
        n_par = 2 * order + 2
        bic = float(np.nansum(rows * np.log(fit.residual_variance) + n_par * np.log(rows)))
        if bic < best_bic:
            best, best_bic = order, bic
    return best


def _modes(
    fit: BatchFit, order: int, rate: float, band: tuple[float, float], grid: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """f0, ζ and std(f0) of the friction mode of each window's ARX model (vectorised)."""
    n = fit.theta.shape[0]
    a = np.concatenate([np.ones((n, 1)), fit.theta[:, :order]], axis=1)  # A(z) coefficients
    b = fit.theta[:, order : 2 * order + 1]
    finite = np.isfinite(a).all(axis=1)
    a = np.where(finite[:, None], a, 0.0)
    a[~finite, 0] = 1.0
    companion = np.zeros((n, order, order))
    companion[:, 0, :] = -a[:, 1:]
    companion[:, np.arange(1, order), np.arange(order - 1)] = 1.0
    poles = np.asarray(np.linalg.eigvals(companion), dtype=np.complex128)  # (n, order)
    zinv = np.exp(-2j * np.pi * grid / rate)
    powers = zinv[None, :] ** np.arange(order + 1)[:, None]  # (order+1, grid)
    response = np.nan_to_num(b) @ powers
    with np.errstate(invalid="ignore", divide="ignore"):
        gain = np.abs(np.divide(response, a @ powers, out=response))
    # `np.nan_to_num` of a gain (≥ 0, NaN or +inf) in place, in fewer passes
    np.copyto(gain, 0.0, where=np.isnan(gain))
    np.copyto(gain, np.finfo(np.float64).max, where=np.isinf(gain))
    peak = grid[np.argmax(gain, axis=1)]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.asarray(np.log(poles) * rate, dtype=np.complex128)  # continuous time [rad/s]
    freq, damping, which = _select(s, rate, band, peak)
    sd = _frequency_std(
        poles, s, which, a=a, cov_a=fit.covariance[:, :order, :order], rate=rate, freq=freq
    )
    freq[~finite] = np.nan
    return freq, damping, sd


def _select(
    s: ComplexArray, rate: float, band: tuple[float, float], peak: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Vectorised `modes.dominant_discrete_mode`: f0, ζ and the poles used (i, j per window).

    `s`: the poles in continuous time, ln(z) · rate [rad/s]. A complex pole (upper half
    plane) stands for its pair, encoded (i, i); a pair of real poles (i, j) is an
    over-damped mode with f0 = √(s_i s_j) / 2π.
    """
    n, order = s.shape
    nyquist = np.pi * rate
    usable = (s.real < 0) & (np.abs(s.imag) < 0.999 * nyquist) & np.isfinite(s)
    tiny = 1e-9 * rate
    is_complex = usable & (s.imag > tiny)
    is_real = usable & (np.abs(s.imag) <= tiny)
    pairs = [(i, i) for i in range(order)] + [
        (i, j) for i in range(order) for j in range(i + 1, order)
    ]
    i_idx = np.array([p[0] for p in pairs])
    j_idx = np.array([p[1] for p in pairs])
    si, sj = s[:, i_idx], s[:, j_idx]
    same = i_idx == j_idx
    with np.errstate(invalid="ignore"):
        w = np.where(same, np.abs(si), np.sqrt(np.abs(si.real * sj.real)))
        zeta = np.where(same, -si.real / np.abs(si), -(si.real + sj.real) / (2 * w))
    valid = np.where(same, is_complex[:, i_idx], is_real[:, i_idx] & is_real[:, j_idx])
    f = w / (2 * np.pi)
    valid &= (f >= band[0]) & (f <= band[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        distance = np.where(valid, np.abs(np.log(f / peak[:, None])), np.inf)
    best = np.argmin(distance, axis=1)
    rows = np.arange(n)
    found = np.isfinite(distance[rows, best])
    freq = np.where(found, f[rows, best], np.nan)
    damping = np.where(found, zeta[rows, best], np.nan)
    which = np.stack([i_idx[best], j_idx[best]], axis=1)
    return freq, damping, which


def _frequency_std(
    poles: ComplexArray,
    s: ComplexArray,
    which: NDArray[np.int64],
    *,
    a: FloatArray,
    cov_a: FloatArray,
    rate: float,
    freq: FloatArray,
) -> FloatArray:
    """std(f0) from cov(a) through the root sensitivity of the chosen pole(s).

    `s`: the poles in continuous time, ln(z) · rate [rad/s].
    """
    n, order = poles.shape
    rows = np.arange(n)
    k = np.arange(1, order + 1)

    def dz_da(z: ComplexArray, a: FloatArray) -> ComplexArray:
        # A(z) = z^na + a1 z^(na-1) + ... + a_na: dz/da_k = -z^(na-k) / A'(z)
        deriv = np.zeros(z.size, dtype=complex)
        for m in range(order):  # A'(z) = Σ (na - m) a_m z^(na - m - 1)
            deriv += (order - m) * a[:, m] * z ** (order - m - 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.asarray(-(z[:, None] ** (order - k[None, :])) / deriv[:, None])

    zi = poles[rows, which[:, 0]]
    pair = which[:, 0] == which[:, 1]
    real = np.flatnonzero(~pair)  # the windows whose mode is a pair of real poles
    zj = poles[real, which[real, 1]]
    with np.errstate(divide="ignore", invalid="ignore"):
        si, sj = s[rows, which[:, 0]], s[real, which[real, 1]]
        dsi = rate * dz_da(zi, a) / zi[:, None]
        dsj = rate * dz_da(zj, a[real]) / zj[:, None]
        # complex: f = |s|/2π → df = Re(conj(s) ds) / (2π|s|);
        # real pair: df = f/2 (ds_i/s_i + ds_j/s_j)
        grad = (np.conj(si)[:, None] * dsi).real / (2 * np.pi * np.abs(si)[:, None])
        grad[real] = 0.5 * freq[real, None] * (dsi[real] / si[real, None] + dsj / sj[:, None]).real
        var = np.einsum("wi,wij,wj->w", grad, cov_a, grad)
    return np.sqrt(np.where(var >= 0, var, np.nan))
