"""The latency search's shared work gives the brute-force search's numbers, bit for bit.

`latency._DelayFit` computes the speed's prefiltered columns, their window moments and the
inputs' spectra once per search; the reference, `latency.misfit` of `latency.delayed`
inputs, recomputes everything for every candidate delay. Equality here is exact (==), not
approximate: the delay found moves every timestamp of the current, so a last-digit change
would show in every output file.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from trfc.identification import latency
from trfc.identification.ct import TARGET, model_columns, regression_columns
from trfc.identification.lsq import span_moments
from trfc.identification.settings import STEERING, WHEEL, SubsystemSettings
from trfc.parsers.resample import to_uniform_clock
from trfc.parsers.series import TimeSeries
from trfc.simulation.effects import DriverTorque, RealisticEffects, SensorFaults
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

LATE = (("wheel_speed", 0.004), ("steer_current", 0.003))
"""Speed 4 ms late on the wheel, current 3 ms late on the steering: both outside the
deadband, so the parabola's value is returned as found. The driver's hands on the column
log the torsion-bar torque, which the steering's search shifts with the current."""


@pytest.fixture(scope="module")
def signals() -> dict[str, TimeSeries]:
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8),),
        duration_s=12.0,
        seed=5,
        effects=RealisticEffects(
            driver=DriverTorque(rms_nm=0.3, bandwidth_hz=1.0, hands_on=((0.0, 12.0),)),
            sensors=SensorFaults(latency_s=LATE),
        ),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    return {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}


class _BruteForce:
    """The search's misfit as it was: everything recomputed for every candidate delay."""

    def __init__(
        self,
        u: np.ndarray,
        y: np.ndarray,
        settings: SubsystemSettings,
        window: int,
        *,
        torque: np.ndarray | None = None,
    ) -> None:
        self.u, self.y, self.settings, self.window, self.torque = u, y, settings, window, torque

    def misfit(self, delay_s: float) -> float:
        rate = self.settings.rate_hz
        torque = None if self.torque is None else latency.delayed(self.torque, delay_s, rate)
        u = latency.delayed(self.u, delay_s, rate)
        return latency.misfit(u, self.y, self.settings, self.window, torque)


def _record(
    signals: dict[str, TimeSeries], settings: SubsystemSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The search's clock of the first 12 s: current, speed and torque (if any)."""
    names = [settings.input_signal, settings.output_signal]
    if settings.torque_signal in signals:
        names.append(settings.torque_signal)
    clock = to_uniform_clock([signals[n] for n in names], settings.rate_hz)
    values = [clock.values[n] for n in names]
    keep = np.isfinite(np.vstack(values)).all(axis=0)
    u, y, *torque = (v[keep] for v in values)
    return u, y, torque[0] if torque else None


SETTINGS = {
    "steering (torque)": STEERING,
    "steering, zero dc": STEERING.with_changes(ct_zero_dc=True),
    "wheel (trend)": WHEEL,
    "wheel, no trend": WHEEL.with_changes(ct_trend=False),
}


@pytest.mark.parametrize("name", SETTINGS)
def test_each_candidates_misfit_is_the_brute_force_one(signals, name):
    settings = SETTINGS[name]
    u, y, torque = _record(signals, settings)
    window = round(settings.window_s * settings.rate_hz)
    fast = latency._DelayFit(u, y, settings, window, torque=torque)
    slow = _BruteForce(u, y, settings, window, torque=torque)
    delays = np.linspace(-settings.max_latency_s, settings.max_latency_s, 7)
    got = [fast.misfit(d) for d in delays]
    want = [slow.misfit(d) for d in delays]
    assert all(math.isfinite(c) for c in want)  # a real comparison, not NaN against NaN
    assert got == want


@pytest.mark.parametrize("subsystem", [STEERING, WHEEL], ids=["steering", "wheel"])
def test_the_delay_found_is_the_brute_force_searchs(signals, subsystem, monkeypatch):
    torque = signals.get(subsystem.torque_signal or "")
    current, speed = signals[subsystem.input_signal], signals[subsystem.output_signal]
    found = latency.estimate_delay(current, speed, subsystem, torque=torque)
    monkeypatch.setattr(latency, "_DelayFit", _BruteForce)
    reference = latency.estimate_delay(current, speed, subsystem, torque=torque)
    assert found == reference
    # the shifts that undo LATE (tests/.../test_latency.py checks them within 0.3 ms)
    expected = {"wheel": 0.004, "steering": -0.003}[subsystem.name]
    assert found == pytest.approx(expected, abs=3e-4)


def test_moments_across_a_gap_are_span_moments(signals):
    """Rows with a NaN in the middle of the record (not only the prefilter's settling at the
    start): the general path of the column scales and the spoiled windows."""
    settings = WHEEL
    u, y, _ = _record(signals, settings)
    window = round(settings.window_s * settings.rate_hz)
    fit = latency._DelayFit(u, y, settings, window)
    columns = fit.columns(0.002)
    columns[1010:1030, 2] = np.nan  # inside the window 1006-1068
    bad = ~np.isfinite(columns).all(axis=1)
    start = np.arange(200, columns.shape[0] - window, window, dtype=np.int64)
    want = span_moments(columns, start, start + window, trend=True)
    got = fit.moments(columns.copy(), bad, start, start + window)
    read = sorted({*model_columns(columns), columns.shape[1], TARGET})  # what the fit reads
    assert np.array_equal(got.sums[:, read][:, :, read], want.sums[:, read][:, :, read])
    assert np.array_equal(got.scale, want.scale)
    assert np.array_equal(got.spoiled, want.spoiled)
    assert got.spoiled.sum() == 1  # the gap spoils the one window it falls in
    assert np.array_equal(got.rows, want.rows)


def test_the_columns_are_regression_columns(signals):
    settings = STEERING
    u, y, torque = _record(signals, settings)
    assert torque is not None
    window = round(settings.window_s * settings.rate_hz)
    fit = latency._DelayFit(u, y, settings, window, torque=torque)
    rate = settings.rate_hz
    want = regression_columns(
        latency.delayed(u, 0.004, rate), y, settings, torque=latency.delayed(torque, 0.004, rate)
    )
    assert np.array_equal(fit.columns(0.004), want, equal_nan=True)


def test_a_short_log_is_not_searched():
    t = np.arange(0, 0.5, 1 / 250)
    current = TimeSeries("wheel_current", "A", t, np.sin(t), "test")
    speed = TimeSeries("wheel_speed", "rad/s", t, np.cos(t), "test")
    assert latency.estimate_delay(current, speed, WHEEL) == 0.0
