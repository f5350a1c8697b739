"""Gates for realistic drives: a change of acceleration inside a wheel window, a curve's entry
(its |ay| and the column steered into it)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from trfc.identification.identify import identify
from trfc.identification.modes import Flag
from trfc.identification.settings import STEERING, WHEEL
from trfc.parsers.series import LogData, TimeSeries
from trfc.simulation.effects import (
    Curve,
    Curves,
    Eps,
    RealisticEffects,
    SpeedPhase,
    SpeedProfile,
)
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


def _curve_log(curves: Curves, *, mu: float, duration_s: float, seed: int):
    """The paper preset under an EPS (damping 0.1 A/(rad/s), 0.1 A dither) and `curves`."""
    eps = Eps(0.1, 2.0 / 16.0, 0.1, (0.5, 8.0), 0.01)
    settings = SimulationSettings(
        profile=(MuStep(0.0, mu),),
        duration_s=duration_s,
        seed=seed,
        effects=RealisticEffects(curves=curves, eps=eps),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    signals = {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}
    return drive, LogData(Path("curve.mcap"), "sim", 0, signals, ())


def test_steering_into_a_gentle_curve_is_refused_before_ay_reaches_its_limit():
    """The column steered into a curve moves by the driver's hands, which the current does
    not explain: the steering rate gate refuses those windows, not only the |ay| limit.

    A gentle curve on snow (μ 0.2, utilisation 0.3 after a 2 s entry: |ay| 0.59 m/s² held,
    0.3 m/s² only 1 s into the entry) under an EPS. Without the rate gate the windows
    ending in the first second of the entry read the steering mode up to 22 % high (the
    test asks > 10 %); with it every valid window is within 4 % of the true f0 (measured
    2.3 %: the EPS drive's scatter at μ 0.2, over-damped). The gate looks ahead by its
    smoothing and slope spans (0.2 s): windows ending 0.25 s or more before the entry stay
    valid.
    """
    entry_s = 6.0
    curve = Curve(start_s=entry_s, ramp_s=2.0, hold_s=2.0, utilisation=0.3, sign=1.0)
    drive, log = _curve_log(Curves((curve,)), mu=0.2, duration_s=10.0, seed=4)
    truth_track = drive.truth_track
    assert truth_track is not None
    errors = {}
    for rate in (math.inf, STEERING.max_steering_rate_rad_s):
        result = identify(
            log, subsystems=(STEERING.with_changes(max_steering_rate_rad_s=rate),), methods=("ct",)
        )
        track = result.subsystems["steering"].tracks["ct"]
        t = result.time_s
        truth = np.interp(t - STEERING.window_s / 2, truth_track.time_s, truth_track.f0_steer_hz)
        later = t > STEERING.window_s + 1.0
        errors[rate] = np.abs(track.f0_hz / truth - 1)[later & track.valid]
        if math.isfinite(rate):
            before = later & (t <= entry_s - 0.25)
            assert before.sum() > 40
            assert not np.any(track.flags[before] & Flag.IN_CURVE)
    assert errors[math.inf].max() > 0.10
    assert errors[STEERING.max_steering_rate_rad_s].max() < 0.04


def test_steering_angle_noise_alone_raises_no_curve():
    """On a straight the steering angle (0.002 rad noise at 100 Hz) has a rate scatter of
    about 0.003 rad/s after the gate's smoothing: 0.03 rad/s refuses no steering window."""
    _, log = _curve_log(Curves(()), mu=0.8, duration_s=20.0, seed=6)
    assert "steering_angle" in log.signals
    result = identify(log, subsystems=(STEERING,), methods=("ct",))
    flags = result.subsystems["steering"].tracks["ct"].flags
    assert not np.any(flags & Flag.IN_CURVE)
