"""The ct fit with a second measured input (the column's torsion-bar torque)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal
from trfc.identification.ct import fit_spans, regression_columns, torque_columns
from trfc.identification.latency import estimate_delay
from trfc.identification.settings import STEERING
from trfc.parsers.series import TimeSeries

RATE_HZ = STEERING.rate_hz
F0_HZ = 1.0
"""The paper vehicle's snow mode."""
ZETA = 1.4
"""Over-damped, as on snow: the mode the driver's slow torque disturbs most."""


def _two_input_drive(
    seed: int, *, seconds: float = 40.0, hands_on: bool = True
) -> tuple[np.ndarray, ...]:
    """Column speed of y'' + a1 y' + a0 y = b1 (u' + T'/ (Gm K)) at 50 Hz.

    u is a 0.1 A dither plus the assist of the driver's torque T (2 A per N m, as an EPS
    does), T a 0.3 N m RMS correction below 0.5 Hz: the unmeasured-input case whose
    equation error correlates with both the current and the speed.
    """
    rng = np.random.default_rng(seed)
    fine = 1000.0
    n = round(seconds * fine)
    t = np.arange(n) / fine
    low = signal.butter(4, 0.5, fs=fine, output="sos")
    torque = signal.sosfilt(low, rng.standard_normal(n))
    torque *= 0.3 / np.std(torque) if hands_on else 0.0
    band = signal.butter(2, (0.5, 8.0), btype="bandpass", fs=fine, output="sos")
    dither = signal.sosfilt(band, rng.standard_normal(n))
    dither *= 0.1 / np.std(dither)
    current = dither + 2.0 / 16.0 * torque
    w0 = 2 * math.pi * F0_HZ
    b1 = 160.0  # Gm K / Jd [rad/s² per A]
    column = signal.lti([b1, 0.0], [1.0, 2 * ZETA * w0, w0**2])
    drive = current + torque / 16.0  # the column feels Gm K iq + T
    _, speed, _ = signal.lsim(column, drive, t)
    current, speed, torque = _to_analysis_rate(fine, current, speed, torque)
    return current, speed + 0.002 * rng.standard_normal(speed.size), torque


def _to_analysis_rate(fine: float, *series: np.ndarray) -> tuple[np.ndarray, ...]:
    """The same zero-phase anti-alias filter on every signal (it keeps their relation
    exact), then every k-th sample."""
    aa = signal.butter(8, 0.4 * RATE_HZ, fs=fine, output="sos")
    pick = slice(None, None, round(fine / RATE_HZ))
    return tuple(signal.sosfiltfilt(aa, x)[pick] for x in series)


def _median_f0(columns: np.ndarray) -> float:
    window = round(STEERING.window_s * RATE_HZ)
    start = np.arange(200, columns.shape[0] - window, 10)
    fit = fit_spans(columns, start, start + window, sample=50)
    return float(np.nanmedian(fit.f0_hz))


def test_the_measured_torque_removes_the_bias_of_the_unmeasured_one():
    u, y, torque = _two_input_drive(seed=5)
    plain = regression_columns(u, y, STEERING)
    both = regression_columns(u, y, STEERING, torque=torque)
    assert torque_columns(plain) == []
    assert torque_columns(both) == [6, 7]
    np.testing.assert_array_equal(both[:, :6], plain[:, :6])  # the same first six columns
    biased, fixed = _median_f0(plain), _median_f0(both)
    # the model is exact for this system (measured within 0.2 % on four seeds): 0.5 %
    assert abs(fixed / F0_HZ - 1) < 0.005
    # without the torque the fit is far off (measured -25 to -36 %): a test that can fail
    assert abs(biased / F0_HZ - 1) > 0.1


def test_a_torque_that_is_only_sensor_noise_costs_little():
    """Hands off: the torque columns hold noise alone; f0 stays within 1 % as without them."""
    u, y, torque = _two_input_drive(seed=6, hands_on=False)
    assert np.all(torque == 0.0)
    noise = 0.01 * np.random.default_rng(7).standard_normal(u.size)  # sensor noise [N m]
    alone = _median_f0(regression_columns(u, y, STEERING))
    with_noise = _median_f0(regression_columns(u, y, STEERING, torque=noise))
    assert abs(alone / F0_HZ - 1) < 0.01  # the model is exact: speed noise only
    # two regressors of pure noise move it by under 0.1 % (measured on four seeds)
    assert abs(with_noise / alone - 1) < 0.003


def test_without_the_static_terms_the_column_fit_is_as_exact():
    """`zero_dc` drops b0 and g0 (the column's speed has a zero at s = 0): on the exact
    system f0 stays within 0.5 % (measured 0.02 %) and b0, g0 are reported as 0."""
    u, y, torque = _two_input_drive(seed=5)
    columns = regression_columns(u, y, STEERING, torque=torque)
    window = round(STEERING.window_s * RATE_HZ)
    start = np.arange(200, columns.shape[0] - window, 10)
    fit = fit_spans(columns, start, start + window, sample=50, zero_dc=True)
    assert fit.theta.shape == (start.size, 7)
    assert np.all(fit.theta[:, 3] == 0.0) and np.all(fit.theta[:, 6] == 0.0)
    assert abs(float(np.nanmedian(fit.f0_hz)) / F0_HZ - 1) < 0.005


def test_the_latency_search_takes_the_torque_along_with_the_current():
    """Current and torque stamped 4 ms late (one controller): the search on the steering's
    50 Hz clock finds -4 ms within 0.5 ms (measured 0.39 ms on three seeds)."""
    u, y, torque = _two_input_drive(seed=6)
    t = np.arange(u.size) / RATE_HZ
    late = 0.004
    current = TimeSeries("steer_current", "A", t + late, u, "test")
    speed = TimeSeries("steer_speed", "rad/s", t, y, "test")
    measured = TimeSeries("steer_torque", "N m", t + late, torque, "test")
    settings = STEERING.with_changes(max_latency_s=0.01)
    delay = estimate_delay(current, speed, settings, torque=measured)
    assert delay == pytest.approx(-late, abs=5e-4)
