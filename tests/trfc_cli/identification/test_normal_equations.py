"""The ARX and spectral fits from each window's normal equations (issue 16) against the
row-by-row fits they replace, on simulated windows with a known answer.

The arithmetic differs (sums of lagged products and closed-form bin products instead of
ΦᵀΦ of the stacked rows; a vectorised Gauss-Jordan inverse instead of LAPACK's), so the
results agree to round-off amplified by the problems' conditioning, not bit for bit:
each tolerance says why it is what it is.
"""

import numpy as np
import pytest
from trfc.identification import arx, spectral
from trfc.identification.lsq import _invert, batched_lstsq, batched_theta, invert_gram
from trfc.identification.windows import make_windows


def _arx_windows(seed: int, offset: float):
    """u white, y from the ARX(2, 2) y = 1.6 y1 - 0.8 y2 + 0.5 u1 + 0.2 u2 (+ noise, offset)."""
    rng = np.random.default_rng(seed)
    n = 6000
    u = rng.standard_normal(n)
    y = np.zeros(n)
    for t in range(2, n):
        y[t] = 1.6 * y[t - 1] - 0.8 * y[t - 2] + 0.5 * u[t - 1] + 0.2 * u[t - 2]
    y += 0.01 * rng.standard_normal(n) + offset + 1e-3 * np.arange(n)  # offset and drift
    start = np.sort(rng.integers(0, n - 60, 700))
    return u, y, start


@pytest.mark.parametrize(("order", "offset"), [(2, 0.0), (4, 80.0), (6, 80.0)])
def test_arx_fit_from_moments_is_the_row_fit(order, offset):
    u, y, start = _arx_windows(seed=order, offset=offset)
    length = 50
    frames = start[:, None] + np.arange(length)
    rows, _ = arx._fit(u[frames], y[frames], order, input_share=True)
    fit, share = arx._fit_windows(u, y, start, length, order)
    _, row_share = arx._fit(u[frames], y[frames], order, input_share=True)
    p = 2 * order + 1
    # the known answer: A(z) = 1 - 1.6 z⁻¹ + 0.8 z⁻² (a1 = -1.6, a2 = 0.8 at order 2)
    if order == 2:
        np.testing.assert_allclose(np.median(fit.theta[:, :2], axis=0), [-1.6, 0.8], atol=0.02)
    # both solve the same normal equations in float64; their difference is the round-off of
    # forming and inverting them (condition of the scaled Gram up to about 1e5 at order 6,
    # times 1e-16): 1e-9 of the parameter vector's norm leaves a wide margin
    scale = np.linalg.norm(rows.theta[:, :p], axis=1)
    np.testing.assert_array_less(
        np.linalg.norm(fit.theta[:, :p] - rows.theta[:, :p], axis=1), 1e-9 * scale
    )
    np.testing.assert_allclose(fit.residual_variance, rows.residual_variance, rtol=1e-8)
    # the covariance: the same inverse times the same residual variance and inflation
    cov_scale = np.abs(rows.covariance[:, :p, :p]).max(axis=(1, 2))
    np.testing.assert_array_less(
        np.abs(fit.covariance[:, :p, :p] - rows.covariance[:, :p, :p]).max(axis=(1, 2)),
        1e-7 * cov_scale,
    )
    np.testing.assert_allclose(share, row_share, atol=1e-10)


def test_arx_fit_from_moments_keeps_the_inflation_per_window_for_few_windows():
    u, y, start = _arx_windows(seed=5, offset=0.0)
    start = start[:40]  # at most INFLATION_SAMPLE windows: each its own inflation
    frames = start[:, None] + np.arange(50)
    rows, _ = arx._fit(u[frames], y[frames], 3, input_share=True)
    fit, _ = arx._fit_windows(u, y, start, 50, 3)
    np.testing.assert_allclose(
        np.diagonal(fit.covariance, axis1=1, axis2=2)[:, :7],
        np.diagonal(rows.covariance, axis1=1, axis2=2)[:, :7],
        rtol=1e-7,
    )


def _row_fit(f, h, coh, peak_hz, *, n_segments, oversampling):
    """The spectral fit before issue 16's speed work: the stacked real rows of every bin."""
    s = 2j * np.pi * f[None, :]
    gamma2 = np.clip(np.nan_to_num(coh), 1e-3, 0.999)
    h = np.nan_to_num(h)
    var_h = (1 - gamma2) * np.abs(h) ** 2 / (2 * n_segments * gamma2) + 1e-30
    w_peak = 2 * np.pi * np.where(np.isfinite(peak_hz), peak_hz, np.sqrt(f[0] * f[-1]))
    a_prev = s**2 + w_peak[:, None] * s + w_peak[:, None] ** 2
    columns = np.stack([-s * h, -h, s * np.ones_like(h), np.ones_like(h)], axis=2)
    for iteration in range(spectral.SK_ITERATIONS + 1):
        weight = 1.0 / np.sqrt(var_h * np.abs(a_prev) ** 2)
        complex_phi = columns * weight[:, :, None]
        complex_target = (s**2 * h) * weight
        phi = np.concatenate([complex_phi.real, complex_phi.imag], axis=1)
        target = np.concatenate([complex_target.real, complex_target.imag], axis=1)
        if iteration < spectral.SK_ITERATIONS:
            theta = batched_theta(phi, target)
        else:
            fit = batched_lstsq(phi, target, coloured=False)
            theta = fit.theta
        a_prev = s**2 + theta[:, 0, None] * s + theta[:, 1, None]
        a_prev = np.where(np.isfinite(a_prev), a_prev, 1.0)
    cov_a = fit.covariance[:, :2, :2] * oversampling * spectral.HANN_BIN_CORRELATION
    return fit.theta, cov_a


def test_spectral_fit_from_bin_products_is_the_row_fit():
    rng = np.random.default_rng(11)
    f = np.linspace(5.0, 50.0, 12)
    f0 = rng.uniform(12.0, 30.0, 500)
    zeta = rng.uniform(0.05, 0.4, 500)
    s = 2j * np.pi * f[None, :]
    w0 = 2 * np.pi * f0[:, None]
    exact = (0.3 * s + 40.0) / (s**2 + 2 * zeta[:, None] * w0 * s + w0**2)
    noise = 1 + 0.02 * (rng.standard_normal(exact.shape) + 1j * rng.standard_normal(exact.shape))
    h = exact * noise
    coh = rng.uniform(0.6, 0.99, exact.shape)
    coh[:3] = np.nan  # windows without a coherence: the fits clip it the same way
    peak = f0 * rng.uniform(0.95, 1.05, f0.size)
    peak[5] = np.nan
    theta, cov = spectral._fit(f, h, coh, peak, n_segments=3, oversampling=2.0)
    ref_theta, ref_cov = _row_fit(f, h, coh, peak, n_segments=3, oversampling=2.0)
    # the known answer: f0 = √a0 / 2π; 2 % noise on 12 bins moves it by up to about 3 %
    np.testing.assert_allclose(np.sqrt(theta[:, 1]) / (2 * np.pi), f0, rtol=0.05)
    # 4 parameters, conditioning of the scaled problem about 1e3: 1e-10 is round-off
    np.testing.assert_allclose(theta, ref_theta, rtol=1e-10)
    np.testing.assert_allclose(cov, ref_cov, rtol=1e-8)


def test_vectorised_gram_inverse_is_lapacks():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((300, 40, 6))
    gram = np.einsum("wri,wrj->wij", x, x)
    gram[7] = 0.0  # singular
    gram[9, 0, 0] = np.nan  # not finite
    gram[11, :, 1] = gram[11, :, 0]  # two equal columns: singular
    gram[11, 1, :] = gram[11, 0, :]
    ok, inverse = invert_gram(gram)
    ref_ok, ref_inverse = _invert(gram)
    np.testing.assert_array_equal(ok, ref_ok)
    assert not ok[[7, 9, 11]].any()
    assert np.isnan(inverse[~ok]).all()
    # well-conditioned 6x6 Gram matrices (condition about 10): both within 1e-14 of the inverse
    np.testing.assert_allclose(inverse[ok], ref_inverse[ok], rtol=1e-12, atol=1e-15)


def test_spoiled_windows_are_those_whose_frames_miss_a_sample():
    rng = np.random.default_rng(4)
    u, y = rng.standard_normal(2000), rng.standard_normal(2000)
    u[rng.integers(0, 2000, 15)] = np.nan
    y[300:340] = np.nan
    windows = make_windows(
        np.arange(1, 90) * 0.25, clock_start_s=0.0, rate_hz=100.0, n_samples=2000, window_s=0.5
    )
    frames_bad = ~(
        np.isfinite(windows.frame(u)).all(axis=1) & np.isfinite(windows.frame(y)).all(axis=1)
    )
    np.testing.assert_array_equal(windows.spoiled(u, y), frames_bad)
    assert frames_bad.any()
    assert not frames_bad.all()
