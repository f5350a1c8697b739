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

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray
from scipy import fft, signal
from trfc.identification.lsq import batched_lstsq, batched_theta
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

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

ZERO_PAD = 2
"""FFT length over segment length: a smooth spectrum for display and peak search."""
SK_ITERATIONS = 2
"""Sanathanan-Koerner re-weightings after the first Levy fit."""
HANN_BIN_CORRELATION = 1.5
"""Equivalent noise bandwidth of a Hann window [bins]: neighbouring bins are not independent."""
CHUNK = 2048


@dataclass(frozen=True)
class WindowSpectra:
    """H1 and coherence of each covered window on the band's bins."""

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


def spectral_track(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    base_flags: FlagArray,
) -> tuple[ModeTrack, WindowSpectra]:
    """Natural frequency per window from the Welch H1 estimate, and the spectra themselves."""
    nseg = settings.welch_segments
    nperseg = 2 * windows.length // (nseg + 1)
    step = nperseg // 2
    nfft = int(2 ** np.ceil(np.log2(ZERO_PAD * nperseg)))
    freq = np.asarray(np.fft.rfftfreq(nfft, d=1.0 / settings.rate_hz), dtype=np.float64)
    lo, hi = settings.band_hz
    band = (freq >= lo) & (freq <= hi)
    f_band = freq[band]
    taper = signal.get_window("hann", nperseg)
    n = windows.end_s.size
    f0, std, zeta, quality = (np.full(n, np.nan) for _ in range(4))
    theta, cov_a = np.full((n, 4), np.nan), np.full((n, 2, 2), np.nan)  # [a1, a0, b1, b0]
    flags = base_flags.copy()
    covered = np.flatnonzero(windows.covered)
    frames_u, frames_y = windows.frame(u), windows.frame(y)
    zeroed_u, zeroed_y = np.nan_to_num(u), np.nan_to_num(y)
    h_rows, c_rows, peaks, proms = [], [], [], []
    for start in range(0, covered.size, CHUNK):
        idx = covered[start : start + CHUNK]
        fu, fy = frames_u[start : start + CHUNK], frames_y[start : start + CHUNK]
        spoiled = ~(np.isfinite(fu).all(axis=1) & np.isfinite(fy).all(axis=1))
        flags[idx[spoiled]] |= Flag.GAP
        sxx, syy, sxy = _cross_spectra(
            zeroed_u,
            zeroed_y,
            windows.start_index[idx],
            n_segments=(windows.length - nperseg) // step + 1,
            nperseg=nperseg,
            step=step,
            nfft=nfft,
            taper=taper,
            band=band,
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            # in the column-major layout the band selection gave them before issue 16:
            # numpy's loops over strided and contiguous arrays round differently
            h = np.asfortranarray(sxy / sxx)
            coh = np.asfortranarray(np.abs(sxy) ** 2 / (sxx * syy))
        peak, prominence = _peak(f_band, np.asarray(np.abs(h), dtype=np.float64))
        theta[idx], cov_a[idx] = _fit(
            f_band,
            h,
            np.asarray(coh, dtype=np.float64),
            peak,
            n_segments=nseg,
            oversampling=nfft / nperseg,
        )
        a1, a0, cov_a0 = theta[idx, 0], theta[idx, 1], cov_a[idx, 1, 1]
        freq0, damping = continuous_mode(a1, a0)
        with np.errstate(invalid="ignore", divide="ignore"):
            sd = freq0 * np.sqrt(cov_a0) / (2 * a0)
        f0[idx], std[idx], zeta[idx], quality[idx] = freq0, sd, damping, _band_mean(coh)
        h_rows.append(h)
        c_rows.append(coh)
        peaks.append(peak)
        proms.append(prominence)
    fitted = windows.covered & ((flags & Flag.GAP) == 0)
    flags[fitted & ~(quality >= settings.min_coherence)] |= Flag.LOW_COHERENCE
    flags[fitted & ~((f0 >= lo) & (f0 <= hi))] |= Flag.NO_MODE
    flags[~windows.covered] |= Flag.NOT_COVERED
    refuse(f0, flags, std, zeta)
    spectra = WindowSpectra(
        frequency_hz=f_band,
        window_index=covered,
        h1=np.concatenate(h_rows) if h_rows else np.empty((0, f_band.size), complex),
        coherence=np.concatenate(c_rows) if c_rows else np.empty((0, f_band.size)),
        peak_hz=np.concatenate(peaks) if peaks else np.empty(0),
        prominence=np.concatenate(proms) if proms else np.empty(0),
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

    def transformed(x: FloatArray) -> ComplexArray:
        segments = sliding_window_view(x, nperseg)[unique]
        # the mean summed sample by sample, as numpy sums it over the strided frames of
        # the per-window layout this replaces (the results stay bit-identical)
        total = segments[:, 0].copy()
        for k in range(1, nperseg):
            total += segments[:, k]
        segments = (segments - (total / nperseg)[:, None]) * taper
        spectra = np.fft.rfft(segments, n=nfft, axis=1)[:, band]
        return np.asarray(spectra[which.reshape(starts.shape)], dtype=np.complex128)

    xu, xy = transformed(u), transformed(y)  # (windows, segments, band bins)
    sxx = np.mean(np.abs(xu) ** 2, axis=1)
    syy = np.mean(np.abs(xy) ** 2, axis=1)
    sxy = np.mean(np.conj(xu) * xy, axis=1)
    return sxx, syy, sxy


def welch_spectra(
    u: FloatArray, y: FloatArray, *, nperseg: int, rate_hz: float
) -> tuple[FloatArray, ComplexArray, FloatArray]:
    """Welch cross spectrum S_uy and auto spectrum S_uu of a gap-free record, one-sided.

    What `scipy.signal.csd` and `scipy.signal.welch` return with their defaults (periodic
    Hann segments of `nperseg`, half overlap, constant detrend, density scaling), equal to
    within round-off (about 1e-14 relative), all segments transformed in one batched FFT:
    scipy transforms them one at a time in Python, 30x slower on an hour-long log.

    Returns:
        Bin frequencies [Hz], S_uy [output unit · A / Hz] and S_uu [A² / Hz].
    """
    noverlap = nperseg // 2
    hop = nperseg - noverlap
    count = (u.size - noverlap) // hop
    taper = signal.get_window("hann", nperseg)

    def segment_spectra(x: FloatArray) -> ComplexArray:
        segments = sliding_window_view(x, nperseg)[::hop][:count]
        segments = segments - segments.mean(axis=1, keepdims=True)
        return np.asarray(fft.rfft(segments * taper, axis=1), dtype=np.complex128)

    xu, xy = segment_spectra(u), segment_spectra(y)
    scale = np.full(nperseg // 2 + 1, 2.0 / (rate_hz * float(np.sum(taper**2))))
    scale[0] /= 2
    if nperseg % 2 == 0:
        scale[-1] /= 2  # the Nyquist bin, like DC, is not doubled
    s_uy = np.asarray((np.conj(xu) * xy).mean(axis=0) * scale, dtype=np.complex128)
    s_uu = np.asarray((xu.real**2 + xu.imag**2).mean(axis=0) * scale, dtype=np.float64)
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
    s = 2j * np.pi * f[None, :]
    gamma2 = np.clip(np.nan_to_num(coh), 1e-3, 0.999)
    h = np.nan_to_num(h)
    var_h = (1 - gamma2) * np.abs(h) ** 2 / (2 * n_segments * gamma2) + 1e-30
    w_peak = 2 * np.pi * np.where(np.isfinite(peak_hz), peak_hz, np.sqrt(f[0] * f[-1]))
    a_prev = s**2 + w_peak[:, None] * s + w_peak[:, None] ** 2  # ζ = 0.5 start
    columns = np.stack([-s * h, -h, s * np.ones_like(h), np.ones_like(h)], axis=2)
    for iteration in range(SK_ITERATIONS + 1):
        weight = 1.0 / np.sqrt(var_h * np.abs(a_prev) ** 2)
        complex_phi = columns * weight[:, :, None]
        complex_target = (s**2 * h) * weight
        phi = np.concatenate([complex_phi.real, complex_phi.imag], axis=1)
        target = np.concatenate([complex_target.real, complex_target.imag], axis=1)
        if iteration < SK_ITERATIONS:  # only the denominator is carried to the next pass
            theta = batched_theta(phi, target)
        else:
            fit = batched_lstsq(phi, target, coloured=False)
            theta = fit.theta
        a1, a0 = theta[:, 0], theta[:, 1]
        a_prev = s**2 + a1[:, None] * s + a0[:, None]
        a_prev = np.where(np.isfinite(a_prev), a_prev, 1.0)
    # Zero-padded and Hann-tapered bins are correlated: widen by the bins per independent one.
    cov_a = fit.covariance[:, :2, :2] * oversampling * HANN_BIN_CORRELATION
    return fit.theta, cov_a
