"""The spectral method's fit and segment spectra against the general paths they replaced.

`spectral._fit` solves its 4x4 normal equations in the elimination's own layout and keeps
only the covariance of [a1, a0]; the general path is `lsq.gram_lstsq` (as the fit called
it before). The same operations on every element: the test asks for equality, bit for bit.
"""

import numpy as np
import pytest
from trfc.identification import spectral
from trfc.identification.lsq import gram_lstsq, gram_scale
from trfc.identification.modes import Flag
from trfc.identification.settings import STEERING, WHEEL
from trfc.identification.windows import estimate_times, make_windows
from trfc.parsers.resample import to_uniform_clock

from tests.helpers import simulated


def _general_fit(f, h, coh, peak_hz, *, n_segments, oversampling):
    """`spectral._fit` as it was, through `lsq.gram_lstsq` and `lsq.gram_scale`."""
    omega = 2 * np.pi * f
    gamma2 = np.clip(np.nan_to_num(coh), 1e-3, 0.999)
    h = np.nan_to_num(h)
    hr, hi = np.ascontiguousarray(h.real), np.ascontiguousarray(h.imag)
    power = hr**2 + hi**2
    var_h = (1 - gamma2) * power / (2 * n_segments * gamma2) + 1e-30
    w_peak = 2 * np.pi * np.where(np.isfinite(peak_hz), peak_hz, np.sqrt(f[0] * f[-1]))
    a1, a0 = w_peak, w_peak**2
    powers = omega[:, None] ** np.arange(5)[None, :]
    rows = 2 * f.size
    for iteration in range(spectral.SK_ITERATIONS + 1):
        with np.errstate(invalid="ignore", over="ignore"):
            magnitude2 = (a0[:, None] - omega**2) ** 2 + (a1[:, None] * omega) ** 2
        weight2 = 1.0 / (var_h * np.where(np.isfinite(magnitude2), magnitude2, 1.0))
        by_power = weight2 * power
        w_h, w_1 = by_power @ powers, weight2 @ powers
        w_r, w_i = (weight2 * hr) @ powers, (weight2 * hi) @ powers
        gram = np.zeros((h.shape[0], 5, 5))
        entries = {
            (0, 0): w_h[:, 2],
            (0, 2): -w_r[:, 2],
            (0, 3): w_i[:, 1],
            (1, 1): w_h[:, 0],
            (1, 2): -w_i[:, 1],
            (1, 3): -w_r[:, 0],
            (1, 4): w_h[:, 2],
            (2, 2): w_1[:, 2],
            (2, 4): -w_i[:, 3],
            (3, 3): w_1[:, 0],
            (3, 4): -w_r[:, 2],
            (4, 4): w_h[:, 4],
        }
        for (i, j), value in entries.items():
            gram[:, i, j] = gram[:, j, i] = value

        def ssr_of(theta, weight2=weight2):
            t0, t1, t2, t3 = (theta[:, k, None] for k in range(4))
            real = -(omega**2) * hr - (t0 * omega * hi - t1 * hr + t3)
            imag = -(omega**2) * hi - (-t0 * omega * hr - t1 * hi + t2 * omega)
            return np.sum(weight2 * (real**2 + imag**2), axis=1)

        fit = gram_lstsq(
            gram[:, :4, :4],
            gram[:, :4, 4],
            gram[:, 4, 4],
            rows=rows,
            scale=gram_scale(gram[:, :4, :4], rows),
            ssr_of=ssr_of if iteration == spectral.SK_ITERATIONS else None,
        )
        a1, a0 = fit.theta[:, 0], fit.theta[:, 1]
    return fit.theta, fit.covariance[:, :2, :2] * oversampling * spectral.HANN_BIN_CORRELATION


@pytest.mark.parametrize("rows", [1, 2, 7, 2048])
def test_the_spectral_fit_is_the_general_least_squares_bit_for_bit(rows):
    rng = np.random.default_rng(rows)
    f = np.linspace(5.0, 50.0, 12)
    f0 = rng.uniform(12.0, 30.0, rows)
    zeta = rng.uniform(0.05, 0.4, rows)
    s = 2j * np.pi * f[None, :]
    w0 = 2 * np.pi * f0[:, None]
    exact = (0.3 * s + 40.0) / (s**2 + 2 * zeta[:, None] * w0 * s + w0**2)
    noise = rng.standard_normal(exact.shape) + 1j * rng.standard_normal(exact.shape)
    # the spectra's layout in the method (column-major), which its products round by
    h = np.asfortranarray(exact * (1 + 0.05 * noise))
    coh = np.asfortranarray(rng.uniform(0.3, 0.99, exact.shape))
    peak = f0 * rng.uniform(0.9, 1.1, rows)
    if rows > 2:  # a window without a peak
        peak[1] = np.nan
    theta, cov = spectral._fit(f, h, coh, peak, n_segments=3, oversampling=2.0)
    ref_theta, ref_cov = _general_fit(f, h, coh, peak, n_segments=3, oversampling=2.0)
    np.testing.assert_array_equal(theta, ref_theta)
    np.testing.assert_array_equal(cov, ref_cov)
    # the known answer: f0 = √a0 / 2π; 5 % noise on 12 bins moves it by a few per cent
    np.testing.assert_allclose(np.sqrt(theta[:, 1]) / (2 * np.pi), f0, rtol=0.1)


@pytest.mark.parametrize("settings", [STEERING, WHEEL], ids=["steering", "wheel"])
def test_a_gap_longer_than_a_window_spoils_only_the_windows_holding_it(settings):
    """Windows inside a gap have no spectrum (NaN H): they must not spoil the chunk's fits.

    Their weights were some 1e30 times the others' and took over the column scales the
    chunk's windows share, so every window of the chunk (2048, 102 s) failed the
    conditioning test and lost its estimate.
    """
    log, _ = simulated("paper", ((0.0, 0.8),), duration_s=60.0, noise=0.1, seed=7)
    clock = to_uniform_clock(
        [log.signals[settings.input_signal], log.signals[settings.output_signal]],
        settings.rate_hz,
    )
    u = clock.values[settings.input_signal].copy()
    y = clock.values[settings.output_signal]
    times = estimate_times(clock.start_s, clock.start_s + u.size / settings.rate_hz, 0.05)
    windows = make_windows(
        times,
        clock_start_s=clock.start_s,
        rate_hz=settings.rate_hz,
        n_samples=u.size,
        window_s=settings.window_s,
    )
    flags = np.zeros(times.size, dtype=np.int64)
    clean, _ = spectral.spectral_track(u, y, windows, settings, flags)
    u[round(20 * settings.rate_hz) : round(25 * settings.rate_hz)] = np.nan  # a 5 s gap
    gapped, _ = spectral.spectral_track(u, y, windows, settings, flags)
    far = (windows.end_s < 19.0) | (windows.end_s > 25.0 + settings.window_s + 1.0)
    assert np.isfinite(clean.f0_hz[far]).mean() > 0.9  # the drive is excited
    # the windows away from the gap: the same data, so the same estimates to round-off
    # (their fits share the column scales with the others, which now leave out the gap's)
    np.testing.assert_allclose(gapped.f0_hz[far], clean.f0_hz[far], rtol=1e-9)
    inside = (windows.end_s > 20.0 + settings.window_s) & (windows.end_s < 25.0)
    assert np.isnan(gapped.f0_hz[inside]).all()
    assert (gapped.flags[inside] & Flag.GAP).all()
