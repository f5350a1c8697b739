"""Welch H1 frequency response and coherence per window, with a parametric fit near the peak.

Each window is split into `welch_segments` half-overlapping Hann segments; H1 = Sxy / Sxx
and γ² = |Sxy|² / (Sxx Syy) are averaged over them. A 2 s window at 1 Hz resolution has
only a few bins in the band, so the peak is not read off a bin: the model
(b1 s + b0) / (s² + a1 s + a0) is fitted to H1 over the band by weighted linear least
squares (Levy), refined by Sanathanan-Koerner iterations, each bin weighted by the inverse
variance of H1, (1 - γ²) |H|² / γ². Then f0 = √a0 / 2π. The interpolated peak of |H1|
(parabola in log frequency) and its prominence are kept as diagnostics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray
from trfc.identification.lsq import MAX_CONDITION, gauss_jordan
from trfc.identification.modes import (
    Flag,
    FlagArray,
    ModeTrack,
    TransferModel,
    continuous_mode,
    refuse,
)
from trfc.identification.settings import SubsystemSettings
from trfc.identification.windows import Windows
from trfc.parsers import dsp

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

ZERO_PAD = 2
"""FFT length over segment length: a smooth spectrum for display and peak search."""
SK_ITERATIONS = 2
"""Sanathanan-Koerner re-weightings after the first Levy fit."""
HANN_BIN_CORRELATION = 1.5
"""Equivalent noise bandwidth of a Hann window [bins]: neighbouring bins are not independent."""
CHUNK = 2048
WELCH_BLOCK = 1024
"""Segments `welch_spectra` transforms at a time (a few MiB; the whole 4-hour wheel clock's
segments took some 220 MiB at once)."""
KEPT_WINDOWS = 1500
"""Per-window spectra kept: at most this many covered windows, evenly spread (what the
spectra file holds, `reports.spectra`); every window's spectra of a 4-hour log took 120 MiB."""


@dataclass(frozen=True)
class WindowSpectra:
    """H1 and coherence on the band's bins of covered windows (`KEPT_WINDOWS` at most)."""

    frequency_hz: FloatArray
    """Bin frequencies [Hz]."""
    window_index: NDArray[np.int64]
    """Which estimate time each row belongs to."""
    h1: ComplexArray
    """H1 = Sxy / Sxx, shape (rows, bins) [output unit per A]."""
    coherence: FloatArray
    """Magnitude-squared coherence γ², shape (rows, bins) [1]."""
    peak_hz: FloatArray
    """Interpolated peak of |H1| in the band, per row [Hz]."""
    prominence: FloatArray
    """Peak |H1| over the band's median |H1|, per row [1]."""


def kept_rows(covered: int) -> NDArray[np.int64]:
    """Which of `covered` windows (counted among the covered ones) keep their spectra."""
    picked = np.linspace(0, covered - 1, min(KEPT_WINDOWS, covered)).astype(int)
    return np.asarray(np.unique(picked), dtype=np.int64)


@dataclass(frozen=True)
class SpectralChunk:
    """The spectral method's numbers for `CHUNK` covered windows (fewer in the last chunk)."""

    start_index: NDArray[np.int64]
    """First sample of each window on the clock."""
    spoiled: NDArray[np.bool_]
    """Whether the window misses a sample (flag GAP)."""
    theta: FloatArray
    """[a1, a0, b1, b0] per window."""
    cov_a: FloatArray
    """Covariance of [a1, a0] per window."""
    f0_hz: FloatArray
    """Natural frequency per window [Hz] (before the flags refuse any)."""
    f0_std_hz: FloatArray
    """Its uncertainty [Hz]."""
    zeta: FloatArray
    """Damping ratio [1]."""
    quality: FloatArray
    """Mean coherence over the band [1]."""
    rows: NDArray[np.int64]
    """Positions in the chunk of the windows whose spectra follow, ascending."""
    h1: ComplexArray
    """H1 of those windows, shape (rows, bins)."""
    coherence: FloatArray
    """γ² of those windows, shape (rows, bins)."""
    peak_hz: FloatArray
    """Interpolated peak of |H1| of those windows [Hz]."""
    prominence: FloatArray
    """Peak over median |H1| of those windows [1]."""


class SpectralSetup:
    """The segments, FFT length and band bins of one subsystem's windows."""

    def __init__(self, settings: SubsystemSettings, length: int) -> None:
        """For windows of `length` samples on the clock of `settings`."""
        self.settings = settings
        self.length = length
        self.nseg = settings.welch_segments
        self.nperseg = 2 * length // (self.nseg + 1)
        self.step = self.nperseg // 2
        self.nfft = int(2 ** np.ceil(np.log2(ZERO_PAD * self.nperseg)))
        freq = np.asarray(np.fft.rfftfreq(self.nfft, d=1.0 / settings.rate_hz), dtype=np.float64)
        lo, hi = settings.band_hz
        self.band = (freq >= lo) & (freq <= hi)
        self.f_band = freq[self.band]
        self.taper = dsp.hann(self.nperseg)

    def chunk(
        self, u: FloatArray, y: FloatArray, start_index: NDArray[np.int64], rows: NDArray[np.int64]
    ) -> SpectralChunk:
        """The numbers of the covered windows starting at `start_index` (ascending).

        Each window's numbers do not depend on the others in the chunk, but numpy's
        batched products round by the batch: chunks are always `CHUNK` covered windows
        counted from the first (`spectral_track`), whoever computes them. `rows`: the
        positions whose spectra are kept.
        """
        length = self.length
        # the samples these windows span (not the whole record: the chunks of a long log
        # would each count the missing samples from its start)
        first = int(start_index[0])
        last = int(start_index[-1]) + length
        local = start_index - first
        within = Windows(local.astype(np.float64), local, length)
        spoiled = within.spoiled(u[first:last], y[first:last])
        sxx, syy, sxy = _cross_spectra(
            np.nan_to_num(u[first:last]),
            np.nan_to_num(y[first:last]),
            local,
            n_segments=(length - self.nperseg) // self.step + 1,
            nperseg=self.nperseg,
            step=self.step,
            nfft=self.nfft,
            taper=self.taper,
            band=self.band,
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            # in the column-major layout the band selection gave them before issue 16:
            # numpy's loops over strided and contiguous arrays round differently
            h = np.asfortranarray(sxy / sxx)
            coh = np.asfortranarray(np.abs(sxy) ** 2 / (sxx * syy))
        peak, prominence = _peak(self.f_band, np.asarray(np.abs(h), dtype=np.float64))
        theta, cov_a = _fit(
            self.f_band,
            h,
            np.asarray(coh, dtype=np.float64),
            peak,
            n_segments=self.nseg,
            oversampling=self.nfft / self.nperseg,
        )
        # copies, as the whole track's arrays gave them before (contiguous)
        a1, a0, cov_a0 = theta[:, 0].copy(), theta[:, 1].copy(), cov_a[:, 1, 1].copy()
        freq0, damping = continuous_mode(a1, a0)
        with np.errstate(invalid="ignore", divide="ignore"):
            sd = freq0 * np.sqrt(cov_a0) / (2 * a0)
        return SpectralChunk(
            start_index=start_index,
            spoiled=spoiled,
            theta=theta,
            cov_a=cov_a,
            f0_hz=freq0,
            f0_std_hz=sd,
            zeta=damping,
            quality=_band_mean(coh),
            rows=rows,
            h1=h[rows],
            coherence=coh[rows],
            peak_hz=peak[rows],
            prominence=prominence[rows],
        )


def _reusable(
    chunk: SpectralChunk | None, start_index: NDArray[np.int64], rows: NDArray[np.int64]
) -> NDArray[np.int64] | None:
    """Where `rows` sit among `chunk`'s kept rows, if it is these windows' and keeps them."""
    if chunk is None or not np.array_equal(chunk.start_index, start_index):
        return None
    at = np.searchsorted(chunk.rows, rows)
    if at.size and (at[-1] >= chunk.rows.size or not np.array_equal(chunk.rows[at], rows)):
        return None
    return np.asarray(at, dtype=np.int64)


def spectral_track(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    base_flags: FlagArray,
    *,
    ahead: Sequence[SpectralChunk | None] = (),
) -> tuple[ModeTrack, WindowSpectra]:
    """Natural frequency per window from the Welch H1 estimate, and the spectra themselves.

    `ahead` holds chunks computed while the clock was still being read
    (`identification.overlap`): the k-th is used for the k-th `CHUNK` of covered windows
    where it is those windows' and holds the spectra of those to keep, and computed anew
    otherwise. The results do not depend on it.
    """
    setup = SpectralSetup(settings, windows.length)
    f_band = setup.f_band
    lo, hi = settings.band_hz
    n = windows.end_s.size
    f0, std, zeta, quality = (np.full(n, np.nan) for _ in range(4))
    theta, cov_a = np.full((n, 4), np.nan), np.full((n, 2, 2), np.nan)  # [a1, a0, b1, b0]
    flags = base_flags.copy()
    covered = np.flatnonzero(windows.covered)
    # the kept rows, filled chunk by chunk
    keep = kept_rows(covered.size)
    h_all = np.empty((keep.size, f_band.size), dtype=np.complex128, order="F")
    c_all = np.empty((keep.size, f_band.size), order="F")
    peaks, proms = np.empty(keep.size), np.empty(keep.size)
    for number, start in enumerate(range(0, covered.size, CHUNK)):
        idx = covered[start : start + CHUNK]
        first, last = np.searchsorted(keep, [start, start + idx.size])
        mine = keep[first:last] - start
        part = ahead[number] if number < len(ahead) else None
        at = _reusable(part, windows.start_index[idx], mine)
        if part is None or at is None:
            part = setup.chunk(u, y, windows.start_index[idx], mine)
            at = np.arange(mine.size)
        flags[idx[part.spoiled]] |= Flag.GAP
        theta[idx], cov_a[idx] = part.theta, part.cov_a
        f0[idx], std[idx], zeta[idx] = part.f0_hz, part.f0_std_hz, part.zeta
        quality[idx] = part.quality
        h_all[first:last], c_all[first:last] = part.h1[at], part.coherence[at]
        peaks[first:last], proms[first:last] = part.peak_hz[at], part.prominence[at]
    fitted = windows.covered & ((flags & Flag.GAP) == 0)
    flags[fitted & ~(quality >= settings.min_coherence)] |= Flag.LOW_COHERENCE
    flags[fitted & ~((f0 >= lo) & (f0 <= hi))] |= Flag.NO_MODE
    flags[~windows.covered] |= Flag.NOT_COVERED
    refuse(f0, flags, std, zeta)
    spectra = WindowSpectra(
        frequency_hz=f_band,
        window_index=covered[keep],
        h1=h_all,
        coherence=c_all,
        peak_hz=peaks,
        prominence=proms,
    )
    model = TransferModel(
        "s",
        numerator=theta[:, 2:],
        denominator=np.column_stack([np.ones(n), theta[:, :2]]),
        denominator_cov=cov_a,
    )
    return ModeTrack("spectral", f0, std, zeta, quality, flags, model), spectra


def _band_mean(coh: FloatArray) -> FloatArray:
    """Mean γ² over the band per row (NaN for rows without a finite bin).

    With three Welch averages γ² of unrelated signals is about 1/3 with a wide spread, so this
    is a coarse screen; the fit's own checks (mode in band) catch what it lets through.
    """
    out = np.full(coh.shape[0], np.nan)
    has = np.isfinite(coh).any(axis=1)
    out[has] = np.nanmean(coh[has], axis=1)
    return out


def _cross_spectra(
    u: FloatArray,
    y: FloatArray,
    window_start: NDArray[np.int64],
    *,
    n_segments: int,
    nperseg: int,
    step: int,
    nfft: int,
    taper: FloatArray,
    band: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray, ComplexArray]:
    """Segment-averaged auto and cross spectra on the band's bins, per window.

    Segments of `nperseg` samples start every `step` samples from each window's start in
    `u` and `y` (gap-free: NaN set to 0); each has its mean removed (constant detrend). A
    segment that several windows share (windows a segment hop apart) is transformed once.
    """
    starts = window_start[:, None] + step * np.arange(n_segments)[None, :]
    unique, which = np.unique(starts, return_inverse=True)
    which = which.reshape(starts.shape)
    bins = np.flatnonzero(band)
    lo, hi = int(bins[0]), int(bins[-1]) + 1  # the band's bins are one run
    spectra = np.empty((unique.size, nfft // 2 + 1), dtype=np.complex128)

    def transformed(x: FloatArray) -> ComplexArray:
        segments = sliding_window_view(x, nperseg)[unique]
        # the mean summed sample by sample, as numpy sums it over the strided frames of
        # the per-window layout this replaces (the results stay bit-identical)
        total = segments[:, 0].copy()
        for k in range(1, nperseg):
            total += segments[:, k]
        total /= nperseg
        segments -= total[:, None]
        segments *= taper
        np.fft.rfft(segments, n=nfft, axis=1, out=spectra)
        return spectra[:, lo:hi].copy()

    # each unique segment's products once, then summed over each window's segments in
    # order, then divided by their number: what numpy's mean over the segments axis does
    xu = transformed(u)
    xy = transformed(y)
    puu = np.abs(xu) ** 2
    pyy = np.abs(xy) ** 2
    puy = np.conj(xu) * xy

    def window_mean(x: NDArray[Any]) -> NDArray[Any]:
        out: NDArray[Any] = x[which[:, 0]]
        for k in range(1, n_segments):
            out += x[which[:, k]]
        out /= n_segments
        return out

    sxx, syy, sxy = window_mean(puu), window_mean(pyy), window_mean(puy)
    return sxx, syy, sxy


def welch_spectra(
    u: FloatArray,
    y: FloatArray,
    *,
    nperseg: int,
    rate_hz: float,
    segments_per_block: int = WELCH_BLOCK,
) -> tuple[FloatArray, ComplexArray, FloatArray]:
    """Welch cross spectrum S_uy and auto spectrum S_uu of a gap-free record, one-sided.

    What `scipy.signal.csd` and `scipy.signal.welch` return with their defaults (periodic
    Hann segments of `nperseg`, half overlap, constant detrend, density scaling), equal to
    within round-off (about 1e-14 relative), the segments transformed in batched FFTs:
    scipy transforms them one at a time in Python, 30x slower on an hour-long log.
    `segments_per_block` segments at a time (memory for a block, not for the whole record:
    issue 16, target 4), their products summed on to the running sums row after row, the
    order of numpy's mean over all segments at once: the result does not depend on it, bit
    for bit.

    The record must hold at least `nperseg` samples (one segment).

    Returns:
        Bin frequencies [Hz], S_uy [output unit · A / Hz] and S_uu [A² / Hz].
    """
    noverlap = nperseg // 2
    hop = nperseg - noverlap
    count = (u.size - noverlap) // hop
    taper = dsp.hann(nperseg)

    def segment_spectra(x: FloatArray, lo: int, hi: int) -> ComplexArray:
        segments = sliding_window_view(x, nperseg)[::hop][lo:hi]
        segments = segments - segments.mean(axis=1, keepdims=True)
        return np.asarray(np.fft.rfft(segments * taper, axis=1), dtype=np.complex128)

    bins = nperseg // 2 + 1
    sum_uy: ComplexArray = np.empty((0, bins), dtype=np.complex128)
    sum_uu: FloatArray = np.empty((0, bins), dtype=np.float64)
    for lo in range(0, count, max(segments_per_block, 1)):
        hi = min(lo + max(segments_per_block, 1), count)
        xu, xy = segment_spectra(u, lo, hi), segment_spectra(y, lo, hi)
        # the running sum as the first row: numpy's reduction over rows adds them one after
        # the other into the first, so this continues the sum over all segments exactly
        sum_uy = np.add.reduce(np.concatenate([sum_uy, np.conj(xu) * xy]), axis=0)[None]
        sum_uu = np.add.reduce(np.concatenate([sum_uu, xu.real**2 + xu.imag**2]), axis=0)[None]
    scale = np.full(bins, 2.0 / (rate_hz * float(np.sum(taper**2))))
    scale[0] /= 2
    if nperseg % 2 == 0:
        scale[-1] /= 2  # the Nyquist bin, like DC, is not doubled
    s_uy = np.asarray(sum_uy[0] / count * scale, dtype=np.complex128)
    s_uu = np.asarray(sum_uu[0] / count * scale, dtype=np.float64)
    freq = np.asarray(np.fft.rfftfreq(nperseg, d=1.0 / rate_hz), dtype=np.float64)
    return freq, s_uy, s_uu


def _peak(f: FloatArray, magnitude: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Parabolic (in ln f, ln|H|) interpolation of each row's largest bin, and prominence."""
    rows = np.arange(magnitude.shape[0])
    safe = np.where(np.isfinite(magnitude), magnitude, 0.0)
    k = np.clip(np.argmax(safe, axis=1), 1, f.size - 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        la, lb, lc = (np.log(safe[rows, k + d]) for d in (-1, 0, 1))
        x = np.log(f)
        denom = la - 2 * lb + lc
        offset = np.where(denom < 0, 0.5 * (la - lc) / denom, 0.0)
        offset = np.clip(offset, -1.0, 1.0)
        step = np.where(offset >= 0, x[k + 1] - x[k], x[k] - x[k - 1])
        peak = np.exp(x[k] + offset * step)
        prominence = safe[rows, k] / np.median(safe, axis=1)
    return peak, prominence


def _fit(
    f: FloatArray,
    h: ComplexArray,
    coh: FloatArray,
    peak_hz: FloatArray,
    *,
    n_segments: int,
    oversampling: float,
) -> tuple[FloatArray, FloatArray]:
    """Sanathanan-Koerner fit of (b1 s + b0)/(s² + a1 s + a0) per row.

    Returns [a1, a0, b1, b0], shape (rows, 4), and the covariance of [a1, a0] (rows, 2, 2).
    """
    omega = 2 * np.pi * f
    gamma2 = np.clip(np.nan_to_num(coh), 1e-3, 0.999)
    # A window without a finite H or γ² in some bin (no input or no output there: a gap
    # set to 0, a constant signal) has weights some 1e30 times the others': it is left
    # out of the column scales, which are shared by the chunk's windows, or every other
    # window's scaled problem would fail the conditioning test.
    measured = np.asarray(np.isfinite(h).all(axis=1) & np.isfinite(coh).all(axis=1), dtype=bool)
    h = np.nan_to_num(h)
    hr, hi = np.ascontiguousarray(h.real), np.ascontiguousarray(h.imag)
    power = hr**2 + hi**2
    var_h = (1 - gamma2) * power / (2 * n_segments * gamma2) + 1e-30
    w_peak = 2 * np.pi * np.where(np.isfinite(peak_hz), peak_hz, np.sqrt(f[0] * f[-1]))
    a1, a0 = w_peak, w_peak**2  # ζ = 0.5 start
    # Each bin gives two rows, the real and imaginary parts of weight · (columns, target)
    # with columns [-s H, -H, s, 1] and target s² H, s = jω. Their products summed over a
    # bin's two rows, Re(conj(c_i) c_j), are powers of ω times |H|², Re H, Im H or 1
    # (some vanish): the normal equations of every pass are these few series summed over
    # the bins with that pass's squared weights.
    powers = omega[:, None] ** np.arange(5)[None, :]  # (bins, ω⁰ .. ω⁴)
    rows = 2 * f.size
    for _ in range(SK_ITERATIONS + 1):
        # 1 / (var(H) |A(jω)|²), A(s) = s² + a1 s + a0 of the previous pass
        with np.errstate(invalid="ignore", over="ignore"):
            magnitude2 = (a0[:, None] - omega**2) ** 2 + (a1[:, None] * omega) ** 2
        weight2 = 1.0 / (var_h * np.where(np.isfinite(magnitude2), magnitude2, 1.0))
        by_power = weight2 * power
        w_h, w_1 = by_power @ powers, weight2 @ powers
        w_r, w_i = (weight2 * hr) @ powers, (weight2 * hi) @ powers
        # ΦᵀΦ of [a1, a0, b1, b0] (symmetric; the two pairs not listed are 0) and Φᵀy
        gram = {
            (0, 0): w_h[:, 2],
            (0, 2): -w_r[:, 2],
            (0, 3): w_i[:, 1],
            (1, 1): w_h[:, 0],
            (1, 2): -w_i[:, 1],
            (1, 3): -w_r[:, 0],
            (2, 2): w_1[:, 2],
            (3, 3): w_1[:, 0],
        }
        rhs = np.column_stack([np.zeros(h.shape[0]), w_h[:, 2], -w_i[:, 3], -w_r[:, 2]])
        theta, inverse, scale = _solve_normal(gram, rhs, rows, measured)
        a1, a0 = theta[:, 0], theta[:, 1]  # only the denominator is carried on
    # the last pass's residuals, from the bins (θ·Φᵀy would lose digits to cancellation)
    t0, t1, t2, t3 = (theta[:, k, None] for k in range(4))
    real = -(omega**2) * hr - (t0 * omega * hi - t1 * hr + t3)
    imag = -(omega**2) * hi - (-t0 * omega * hr - t1 * hi + t2 * omega)
    ssr = np.sum(weight2 * (real**2 + imag**2), axis=1)
    sigma2 = ssr / max(rows - 4, 1)
    outer = np.outer(scale[:2], scale[:2])
    # Zero-padded and Hann-tapered bins are correlated: widen by the bins per independent one.
    cov_a = inverse[:, :2, :2] * (sigma2 * 1.0)[:, None, None] / outer
    cov_a = cov_a * oversampling * HANN_BIN_CORRELATION
    return theta, cov_a


def _solve_normal(
    gram: dict[tuple[int, int], FloatArray],
    rhs: FloatArray,
    rows: int,
    measured: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """θ of the 4x4 normal equations per window, with the scaled inverse and the scales.

    What `lsq.gram_lstsq` with `lsq.gram_scale`'s scales gives, bit for bit (the same
    operations on every element: `invert_gram`'s Gauss-Jordan elimination and conditioning
    test, the same batched product for θ), in the (row, column, window) layout the
    elimination works in, without the covariance of every parameter and the sums over
    tiny axes that cost most of that general path here. `gram` holds the upper triangle's
    entries that are not 0, each (windows,); the scales are those of the `measured`
    windows (all: `gram_scale`'s).

    Returns:
        θ (windows, 4), the inverse of the scaled Gram matrix (windows, 4, 4), NaN where
        it is singular or conditioned worse than `lsq.MAX_CONDITION`, and the scales (4,).
    """
    n, p = rhs.shape
    # the scales: RMS of each column over the `measured` windows and their rows, from the
    # diagonal sums
    diagonal = np.column_stack([gram[i, i] for i in range(p)])
    if not measured.all():
        diagonal = diagonal[measured]
    scale = np.sqrt(np.einsum("wi->i", diagonal) / max(diagonal.shape[0] * rows, 1))
    scale[scale == 0] = 1.0
    outer = np.outer(scale, scale)
    work = np.zeros((p, p, n))
    for (i, j), value in gram.items():
        work[i, j] = work[j, i] = value / outer[i, j]
    finite = np.isfinite(work).all(axis=(0, 1))
    work[:, :, ~finite] = np.eye(p)[:, :, None]
    safe = work.copy()
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        gauss_jordan(work)
        ok = finite & (_norm_1(safe) * _norm_1(work) < MAX_CONDITION)
    work[:, :, ~ok] = np.nan
    inverse = np.ascontiguousarray(work.transpose(2, 0, 1))
    theta = (inverse @ (rhs / scale)[:, :, None])[:, :, 0] / scale
    return theta, inverse, scale


def _norm_1(matrices: FloatArray) -> FloatArray:
    """‖M‖₁ (largest column sum of |M|) of matrices laid out (row, column, matrix).

    The column sums add the rows in order, as numpy's sum over the rows of (matrix, row,
    column) matrices does; NaN where a matrix holds one.
    """
    magnitude = np.abs(matrices)
    sums = magnitude[0].copy()
    for i in range(1, magnitude.shape[0]):
        sums += magnitude[i]
    return np.asarray(np.max(sums, axis=0), dtype=np.float64)
