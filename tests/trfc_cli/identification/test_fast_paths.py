"""The fast paths of issue 16 against the straightforward code they replace.

Each fast path is compared with a plain reference on simulated data: bit-identical where
it performs the same arithmetic in another order of loops, or within a stated tolerance
where the arithmetic itself differs (the reason is given with each tolerance).
"""

import numpy as np
import pytest
from scipy import signal
from trfc.identification import sanity, spectral
from trfc.identification.lsq import batched_lstsq, batched_theta
from trfc.identification.settings import STEERING, WHEEL
from trfc.identification.spectral import welch_spectra
from trfc.identification.windows import estimate_times, make_windows, runs
from trfc.parsers.resample import to_uniform_clock
from trfc.parsers.series import TimeSeries

from tests.helpers import simulated


@pytest.mark.parametrize(("nperseg", "size"), [(62, 20_001), (100, 9_000), (31, 62)])
def test_welch_spectra_is_scipys_csd_and_welch(nperseg, size):
    rng = np.random.default_rng(3)
    u = rng.standard_normal(size) + 0.5
    y = np.convolve(u, [0.5, 0.3, 0.2], mode="same") + 0.1 * rng.standard_normal(size)
    freq, s_uy, s_uu = welch_spectra(u, y, nperseg=nperseg, rate_hz=250.0)
    ref_freq, ref_uy = signal.csd(u, y, fs=250.0, nperseg=nperseg)
    _, ref_uu = signal.welch(u, fs=250.0, nperseg=nperseg)
    np.testing.assert_array_equal(freq, ref_freq)
    # the same sums, the segments transformed in one batch and averaged in another order:
    # equal to round-off of a few hundred segments (1e-16 each), far below 1e-11
    np.testing.assert_allclose(s_uy, ref_uy, rtol=1e-11, atol=0)
    np.testing.assert_allclose(s_uu, ref_uu, rtol=1e-11, atol=0)


def _welch_at_once(u, y, nperseg, rate_hz):
    """welch_spectra as it was: every segment transformed at once, then numpy's mean."""
    hop = nperseg - nperseg // 2
    count = (u.size - nperseg // 2) // hop
    taper = signal.get_window("hann", nperseg)

    def spectra(x):
        segments = np.lib.stride_tricks.sliding_window_view(x, nperseg)[::hop][:count]
        return np.fft.rfft((segments - segments.mean(axis=1, keepdims=True)) * taper, axis=1)

    xu, xy = spectra(u), spectra(y)
    scale = np.full(nperseg // 2 + 1, 2.0 / (rate_hz * float(np.sum(taper**2))))
    scale[0] /= 2
    if nperseg % 2 == 0:
        scale[-1] /= 2
    return (np.conj(xu) * xy).mean(axis=0) * scale, (xu.real**2 + xu.imag**2).mean(axis=0) * scale


@pytest.mark.parametrize(("nperseg", "size"), [(62, 20_001), (125, 9_000), (31, 62)])
def test_welch_spectra_in_blocks_is_the_all_at_once_mean_bit_for_bit(nperseg, size):
    """Blocks of segments summed on row after row: the order of numpy's mean, so no tolerance."""
    rng = np.random.default_rng(4)
    u = rng.standard_normal(size) + 0.5
    y = np.convolve(u, [0.5, 0.3, 0.2], mode="same") + 0.1 * rng.standard_normal(size)
    ref_uy, ref_uu = _welch_at_once(u, y, nperseg, 250.0)
    for block in (1, 3, 64, 10**6):
        _, s_uy, s_uu = welch_spectra(
            u, y, nperseg=nperseg, rate_hz=250.0, segments_per_block=block
        )
        np.testing.assert_array_equal(s_uy, ref_uy)
        np.testing.assert_array_equal(s_uu, ref_uu)


@pytest.fixture(scope="module")
def drive():
    """A 12 s drive with a gap in both speeds, on each subsystem's analysis clock."""
    log, _ = simulated("paper", ((0.0, 0.8), (6.0, 0.3)), duration_s=12.0, noise=0.1, seed=7)
    out = {}
    for settings in (STEERING, WHEEL):
        clock = to_uniform_clock(
            [log.signals[settings.input_signal], log.signals[settings.output_signal]],
            settings.rate_hz,
        )
        u = clock.values[settings.input_signal].copy()
        y = clock.values[settings.output_signal].copy()
        y[u.size // 3 : u.size // 3 + 7] = np.nan
        times = estimate_times(clock.start_s, clock.start_s + u.size / settings.rate_hz, 0.05)
        windows = make_windows(
            times,
            clock_start_s=clock.start_s,
            rate_hz=settings.rate_hz,
            n_samples=u.size,
            window_s=settings.window_s,
        )
        out[settings.name] = (settings, u, y, windows)
    return out


def _per_window_cross_spectra(fu, fy, *, nperseg, step, nfft, taper):
    """The per-window segment spectra that `spectral._cross_spectra` replaced (all bins)."""
    n_seg = (fu.shape[1] - nperseg) // step + 1
    index = np.arange(n_seg)[:, None] * step + np.arange(nperseg)[None, :]
    su, sy = fu[:, index], fy[:, index]
    su = (su - su.mean(axis=2, keepdims=True)) * taper
    sy = (sy - sy.mean(axis=2, keepdims=True)) * taper
    xu = np.fft.rfft(su, n=nfft, axis=2)
    xy = np.fft.rfft(sy, n=nfft, axis=2)
    return (
        np.mean(np.abs(xu) ** 2, axis=1),
        np.mean(np.abs(xy) ** 2, axis=1),
        np.mean(np.conj(xu) * xy, axis=1),
    )


@pytest.mark.parametrize("subsystem", ["steering", "wheel"])
def test_shared_segment_spectra_are_the_per_window_ones(drive, subsystem):
    settings, u, y, windows = drive[subsystem]
    nperseg = 2 * windows.length // (settings.welch_segments + 1)
    step = nperseg // 2
    nfft = int(2 ** np.ceil(np.log2(spectral.ZERO_PAD * nperseg)))
    taper = signal.get_window("hann", nperseg)
    freq = np.fft.rfftfreq(nfft, d=1.0 / settings.rate_hz)
    band = (freq >= settings.band_hz[0]) & (freq <= settings.band_hz[1])
    covered = np.flatnonzero(windows.covered)
    fast = spectral._cross_spectra(
        np.nan_to_num(u),
        np.nan_to_num(y),
        windows.start_index[covered],
        n_segments=(windows.length - nperseg) // step + 1,
        nperseg=nperseg,
        step=step,
        nfft=nfft,
        taper=taper,
        band=band,
    )
    reference = _per_window_cross_spectra(
        np.nan_to_num(windows.frame(u)),
        np.nan_to_num(windows.frame(y)),
        nperseg=nperseg,
        step=step,
        nfft=nfft,
        taper=taper,
    )
    for got, want in zip(fast, reference, strict=True):
        np.testing.assert_array_equal(got, want[:, band])  # the same sums: bit-identical


def _scipy_peak_ratio(current, speed, settings, f0_hz):
    """`sanity._peak_ratio` as it was, on scipy.signal.csd and welch."""
    segment = round(settings.window_s * settings.rate_hz)
    finite = np.isfinite(current) & np.isfinite(speed)
    s_uy, s_uu, freq = 0.0, 0.0, None
    for lo, hi in runs(finite):
        if hi - lo < segment:
            continue
        freq, cross = signal.csd(current[lo:hi], speed[lo:hi], fs=settings.rate_hz, nperseg=segment)
        _, auto = signal.welch(current[lo:hi], fs=settings.rate_hz, nperseg=segment)
        s_uy, s_uu = s_uy + cross * (hi - lo), s_uu + auto * (hi - lo)
    gain = np.abs(s_uy / s_uu)
    lo_hz, hi_hz = settings.band_hz

    def level(a, b):
        return float(np.exp(np.mean(np.log(np.interp(np.geomspace(a, b, 5), freq, gain)))))

    edge = max(
        level(lo_hz, lo_hz * sanity.EDGE_FRACTION), level(hi_hz / sanity.EDGE_FRACTION, hi_hz)
    )
    return float(np.interp(f0_hz, freq, gain)) / edge


@pytest.mark.parametrize(("subsystem", "f0_hz"), [("steering", 1.7), ("wheel", 24.0)])
def test_direction_gate_ratio_is_scipys(drive, subsystem, f0_hz):
    settings, u, y, _ = drive[subsystem]
    fast = sanity._peak_ratio(u, y, settings, f0_hz)
    # scipy's spectra to 1e-14 (test above); a ratio of interpolated spectra keeps that
    assert fast == pytest.approx(_scipy_peak_ratio(u, y, settings, f0_hz), rel=1e-11)


def test_resampling_a_shuffled_signal_with_repeats_gives_the_sorted_clock():
    rng = np.random.default_rng(8)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, 3000))
    v = np.sin(2 * np.pi * 3 * t) + 0.01 * rng.standard_normal(t.size)
    order = rng.permutation(t.size)
    repeats = rng.choice(t.size, 50, replace=False)
    shuffled = TimeSeries(
        "x",
        "1",
        np.r_[t, t[repeats]][np.r_[order, t.size + np.arange(50)]],
        np.r_[v, v[repeats]][np.r_[order, t.size + np.arange(50)]],
        "test",
    )
    plain = to_uniform_clock([TimeSeries("x", "1", t, v, "test")], 250.0)
    again = to_uniform_clock([shuffled], 250.0)
    np.testing.assert_array_equal(again.values["x"], plain.values["x"])  # the sorted path's input


def test_batched_theta_is_batched_lstsqs_theta():
    rng = np.random.default_rng(9)
    phi = rng.standard_normal((300, 24, 4))
    target = phi @ np.array([1.0, -2.0, 0.5, 3.0]) + 0.1 * rng.standard_normal((300, 24))
    phi[5] = 0.0  # a singular window: NaN in both
    np.testing.assert_array_equal(
        batched_theta(phi, target), batched_lstsq(phi, target, coloured=False).theta
    )
