"""The torsion-bar torque on realistic drives: logged, used as a second input, or gated."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from trfc.identification.identify import identify
from trfc.identification.modes import Flag
from trfc.identification.settings import STEERING, WHEEL
from trfc.parsers.series import LogData, TimeSeries
from trfc.simulation.effects import DriverTorque, Eps, RealisticEffects, Roughness, SensorFaults
from trfc.simulation.realistic import TORQUE_NOISE_NM
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SensorSettings, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

QUIET = SensorSettings(jitter=0.0, output_noise=0.02, current_noise=0.01)
EPS = Eps(
    damping_a_per_rad_s=0.1,
    assist_a_per_nm=2.0 / 16.0,  # twice the driver's torque, Gm K = 16 N m/A
    dither_rms_a=0.1,
    dither_band_hz=(0.5, 8.0),
    sensor_noise_rad_s=0.01,
)


def _drive(effects: RealisticEffects, *, mu: float = 0.2, duration: float = 20.0, seed: int = 3):
    settings = SimulationSettings(
        profile=(MuStep(0.0, mu),), duration_s=duration, seed=seed, sensors=QUIET, effects=effects
    )
    return simulate_drive(PRESETS["paper"], settings)


def _log(drive, *, without: str = "") -> LogData:
    signals = {
        n: TimeSeries(n, s.unit, s.time_s, s.values, n)
        for n, s in drive.signals.items()
        if n != without
    }
    return LogData(Path("sim.mcap"), "sim", 0, signals, ())


def test_the_torsion_bar_torque_is_logged_with_a_driver_or_an_eps():
    hands = ((2.0, 6.0),)
    drive = _drive(RealisticEffects(driver=DriverTorque(0.3, 0.5, hands)), duration=9.0)
    torque, current = drive.signals["steer_torque"], drive.signals["steer_current"]
    assert torque.unit == "N m"
    np.testing.assert_array_equal(torque.time_s, current.time_s)  # one controller reports both
    t = torque.time_s
    off = np.sqrt(np.mean(torque.values[(t < 1.8) | (t > 6.3)] ** 2))
    on = np.sqrt(np.mean(torque.values[(t > 2.5) & (t < 5.5)] ** 2))
    assert off == pytest.approx(TORQUE_NOISE_NM, rel=0.1)  # hands off: the sensor's noise
    # hands on: the 0.3 N m RMS correction, below 0.5 Hz, over 3 s (1.5 of its periods)
    assert 0.1 < on < 0.6
    assert "steer_torque" in _drive(RealisticEffects(eps=EPS), duration=3.0).signals
    rough = _drive(RealisticEffects(roughness=Roughness(2.0, 40.0)), duration=3.0)
    assert "steer_torque" not in rough.signals  # no driver, no EPS: no torsion-bar sensor
    lsb = 0.02
    coarse = _drive(
        RealisticEffects(eps=EPS, sensors=SensorFaults(steer_torque_lsb_nm=lsb)), duration=3.0
    )
    steps = coarse.signals["steer_torque"].values / lsb
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)


@pytest.mark.parametrize("seed", [3, 4])
def test_with_the_driver_torque_as_second_input_snow_f0_is_right(seed):
    """Paper vehicle on snow (1 Hz, over-damped), hands on throughout, EPS assisting twice
    the driver's torque: without the torque the fit is about 29 % low; with it within 1 %."""
    effects = RealisticEffects(driver=DriverTorque(0.3, 0.5, ((0.0, 100.0),)), eps=EPS)
    drive = _drive(effects, seed=seed)
    truth = drive.segments[0].f0_steer_hz

    def median_f0(log: LogData) -> float:
        result = identify(log, subsystems=(STEERING,), methods=("ct",))
        track = result.subsystems["steering"].tracks["ct"]
        keep = track.valid & (result.time_s > 3.0)
        assert keep.mean() > 0.6
        return float(np.median(track.f0_hz[keep]))

    with_torque = median_f0(_log(drive))
    without = median_f0(_log(drive, without="steer_torque"))
    # measured within 0.15 % on three seeds; 1 % is the 20 s median's scatter with margin
    assert abs(with_torque / truth - 1) < 0.01
    assert without / truth - 1 < -0.15  # the bias the torque removes (measured -29 %)


def test_a_log_without_the_torque_is_analysed_as_before():
    drive = _drive(RealisticEffects(driver=DriverTorque(0.3, 0.5, ((1.0, 4.0),))), duration=8.0)
    log = _log(drive, without="steer_torque")
    single = STEERING.with_changes(torque_signal=None)
    default = identify(log, subsystems=(STEERING, WHEEL), methods=("ct",))
    before = identify(log, subsystems=(single, WHEEL), methods=("ct",))
    a, b = default.subsystems["steering"], before.subsystems["steering"]
    assert a.torque is None
    np.testing.assert_array_equal(a.tracks["ct"].f0_hz, b.tracks["ct"].f0_hz)
    np.testing.assert_array_equal(a.tracks["ct"].flags, b.tracks["ct"].flags)


def test_the_hands_on_gate_refuses_the_windows_the_driver_touches():
    hands = ((6.0, 10.0),)
    drive = _drive(RealisticEffects(driver=DriverTorque(0.3, 0.5, hands)), duration=16.0)
    gated = STEERING.with_changes(max_hands_on_torque_nm=0.05)  # 5 × the sensor noise
    result = identify(_log(drive), subsystems=(gated,), methods=("ct",))
    flags = result.subsystems["steering"].tracks["ct"].flags
    t, window = result.time_s, gated.window_s
    touched = (flags & Flag.HANDS_ON) != 0
    inside = (t - window > 6.5) & (t < 9.5)  # windows within the hands-on stretch
    clear = ((t > 2.5) & (t < 5.8)) | (t - window > 10.4)  # windows off it, with the ramps
    assert touched[inside].all()
    assert not touched[clear].any()
    default = identify(_log(drive), subsystems=(STEERING,), methods=("ct",))
    assert not (default.subsystems["steering"].tracks["ct"].flags & Flag.HANDS_ON).any()


def test_the_gate_threshold_is_a_setting_with_its_own_units():
    gate = dataclasses.replace(STEERING, max_hands_on_torque_nm=0.05)
    assert gate.torque_signal == "steer_torque"
    assert WHEEL.torque_signal is None
