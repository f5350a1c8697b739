"""Gates for realistic drives: a change of acceleration inside a wheel window, a curve's entry."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from trfc.identification.identify import identify
from trfc.identification.modes import Flag
from trfc.identification.settings import STEERING, WHEEL
from trfc.parsers.series import LogData, TimeSeries
from trfc.simulation.effects import Curve, Curves, RealisticEffects, SpeedPhase, SpeedProfile
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

BRAKING_S = 4.0
"""The cruise ends and braking at 1 m/s² begins here [s]."""


def _braking_drive():
    """The suv (27 Hz wheel mode at μ 0.8, 21 Hz at 0.5) cruising, then braking at 1 m/s²."""
    profile = SpeedProfile(15.0, (SpeedPhase(0.0, 0.0), SpeedPhase(BRAKING_S, -1.0)))
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.5),),
        duration_s=7.0,
        seed=3,
        effects=RealisticEffects(speed=profile),
    )
    drive = simulate_drive(PRESETS["suv"], settings)
    signals = {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}
    return drive, LogData(Path("braking.mcap"), "sim", 0, signals, ())


def _errors(drive, log, settings):
    result = identify(log, subsystems=(settings,), methods=("ct",))
    track = result.subsystems["wheel"].tracks["ct"]
    truth_track = drive.truth_track
    assert truth_track is not None
    t = result.time_s
    truth = np.interp(t - settings.window_s / 2, truth_track.time_s, truth_track.f0_wheel_hz)
    return t, track, track.f0_hz / truth - 1


def test_a_change_of_acceleration_refuses_only_the_windows_holding_it():
    """The trend regressor takes a constant acceleration, not a kink inside the window.

    Without the gate the window with the braking onset near its middle reads the wheel mode
    off by 10.5 % (the test asks > 6 %: 3 times the tolerance below). With it, that window
    and the others holding the change (window 0.25 s, hop 0.05 s: at most 6) are refused as
    SPEED_NOT_STEADY, and every valid window is within 2 % of the
    true f0 (measured 0.25 %: the braking itself, a constant acceleration, biases nothing
    with the trend regressor; 2 % leaves room for the noise of other seeds).
    """
    drive, log = _braking_drive()
    t, plain, plain_err = _errors(
        drive, log, WHEEL.with_changes(max_acceleration_change_mps2=math.inf)
    )
    later = t > 1.0
    assert np.nanmax(np.abs(plain_err[later & plain.valid])) > 0.06
    t, gated, err = _errors(drive, log, WHEEL)
    assert np.nanmax(np.abs(err[later & gated.valid])) < 0.02
    refused = later & ((gated.flags & Flag.SPEED_NOT_STEADY) != 0)
    assert 1 <= refused.sum() <= 6
    assert np.all((t[refused] > BRAKING_S) & (t[refused] <= BRAKING_S + 0.3))


def test_steady_speed_noise_raises_no_change():
    """At steady speed (noise 0.02 m/s at 100 Hz) the slopes' difference scatters by about
    0.03 m/s², so the 0.2 m/s² limit refuses no window."""
    profile = SpeedProfile(15.0, (SpeedPhase(0.0, 0.0),))
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8),),
        duration_s=12.0,
        seed=5,
        effects=RealisticEffects(speed=profile),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    signals = {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}
    log = LogData(Path("s.mcap"), "sim", 0, signals, ())
    result = identify(log, subsystems=(WHEEL,), methods=("ct",))
    flags = result.subsystems["wheel"].tracks["ct"].flags
    assert not np.any(flags & Flag.SPEED_NOT_STEADY)


def test_a_curve_entry_is_flagged_from_the_moment_ay_passes_the_limit():
    """The curve signals' smoothing must not delay the gate.

    A curve whose |ay| rises at 1.6 m/s² per second (paper preset, μ 0.8, utilisation 0.3
    over a 1.5 s entry) passes 0.3 m/s² at 4.19 s. Every steering window whose end has a
    true |ay| above 0.33 m/s² (the limit plus 3 times the smoothed sensor noise, 0.05 m/s²
    over 20 samples: 0.011) must be IN_CURVE. A trailing 0.2 s mean lagged 0.1 s behind:
    windows past the limit were valid with it (this test fails there).
    """
    curve = Curve(start_s=4.0, ramp_s=1.5, hold_s=2.0, utilisation=0.3, sign=1.0)
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8),),
        duration_s=8.0,
        seed=4,
        effects=RealisticEffects(curves=Curves((curve,))),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    signals = {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}
    log = LogData(Path("curve.mcap"), "sim", 0, signals, ())
    result = identify(log, subsystems=(STEERING,), methods=("ct",))
    flags = result.subsystems["steering"].tracks["ct"].flags
    track = drive.truth_track
    assert track is not None
    ay_end = np.interp(result.time_s, track.time_s, np.abs(track.lateral_acceleration_mps2))
    past = ay_end > 0.33
    assert past.sum() > 10
    assert np.all(flags[past] & Flag.IN_CURVE)
