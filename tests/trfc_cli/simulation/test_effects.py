"""Realistic drives: each effect at small size against a known answer."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate
from trfc.errors import UsageError
from trfc.identification.identify import identify
from trfc.identification.modes import Flag
from trfc.identification.settings import STEERING, WHEEL
from trfc.parsers.series import LogData, TimeSeries
from trfc.simulation.effects import (
    EFFECTS,
    Curve,
    Curves,
    DriverTorque,
    Eps,
    RealisticEffects,
    Roughness,
    SensorFaults,
    SpeedPhase,
    SpeedProfile,
    aligning_factor,
    draw_effects,
    slip_factor,
)
from trfc.simulation.models import steering_model, wheel_model
from trfc.simulation.realistic import (
    BLOCK_S,
    block_models,
    conditions,
    hands_envelope,
    integrate_blocks,
)
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SensorSettings, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

PAPER = PRESETS["paper"]
QUIET = SensorSettings(jitter=0.0, output_noise=0.02, current_noise=0.01)


def _drive(effects: RealisticEffects, *, mu=0.8, duration=12.0, seed=3, sensors=QUIET):
    settings = SimulationSettings(
        profile=(MuStep(0.0, mu),), duration_s=duration, seed=seed, sensors=sensors, effects=effects
    )
    return simulate_drive(PAPER, settings)


def _log(drive) -> LogData:
    signals = {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}
    return LogData(Path("sim.mcap"), "sim", 0, signals, ())


def _median_f0(
    drive, subsystem: str, *, after_s: float = 3.0, settings=None
) -> tuple[float, float]:
    subs = settings or (STEERING, WHEEL)
    result = identify(_log(drive), subsystems=subs, methods=("ct",))
    track = result.subsystems[subsystem].tracks["ct"]
    keep = track.valid & (result.time_s > after_s)
    return float(np.median(track.f0_hz[keep])), float(keep.sum() / (result.time_s > after_s).sum())


def test_block_integration_matches_rk45_on_a_speed_ramp():
    """Matrices held per 10 ms block vs RK45 on the continuously varying system.

    A 1 m/s² ramp from 8 m/s changes τ and τx by 0.13 % per block, taken at its middle (a
    second-order error); the smooth input is held at each 50 µs step's middle value, so the
    hold adds no first-order delay. 0.5 % of the response's RMS is the tolerance (measured
    0.3 %).
    """
    effects = RealisticEffects(speed=SpeedProfile(8.0, (SpeedPhase(0.0, 1.0),)))
    h, duration = 5e-5, 1.0
    n = round(duration / h)
    middles = (np.arange(round(duration / BLOCK_S)) + 0.5) * BLOCK_S
    cond = conditions(effects, time_s=middles, speed_mps=8.0, mu=np.full(middles.size, 0.8))
    steer, wheel, _ = block_models(PAPER, cond, effects)
    grid = np.arange(n) * h

    def current(t):
        return np.sin(2 * np.pi * 1.7 * t) + 0.5 * np.sin(2 * np.pi * 19.0 * t)

    times = np.linspace(0.05, duration - 0.01, 200)
    u = current(grid + h / 2)  # the hold at mid-step has no first-order delay
    zeros = np.zeros(n)
    ours_s = integrate_blocks(
        steer, np.column_stack([u, zeros, zeros]), step_s=h, x0=np.zeros(3), times=times
    )
    ours_w = integrate_blocks(
        wheel, np.column_stack([u, zeros, zeros]), step_s=h, x0=np.zeros(2), times=times
    )

    def steer_rhs(t, x):
        m = steering_model(PAPER.steering, mu=0.8, speed_mps=8.0 + t)
        return m.a @ x + m.b[:, 0] * current(t)

    def wheel_rhs(t, x):
        m = wheel_model(PAPER.wheel, mu=0.8, speed_mps=8.0 + t)
        return m.a @ x + m.b[:, 0] * current(t)  # slip-offset input off: only the dynamics

    for rhs, ours, size in ((steer_rhs, ours_s, 3), (wheel_rhs, ours_w, 2)):
        ref = integrate.solve_ivp(
            rhs, (0, duration), np.zeros(size), t_eval=times, rtol=1e-9, atol=1e-12, max_step=1e-3
        ).y.T
        speed_ours, speed_ref = ours[:, 1 if size == 3 else 0], ref[:, 1 if size == 3 else 0]
        assert np.max(np.abs(speed_ours - speed_ref)) <= 0.005 * np.sqrt(np.mean(speed_ref**2))


def test_draws_are_seeded_within_their_ranges_and_independent():
    a = draw_effects(EFFECTS, seed=4, duration_s=30.0)
    assert a == draw_effects(EFFECTS, seed=4, duration_s=30.0)
    assert a != draw_effects(EFFECTS, seed=5, duration_s=30.0)
    # switching another effect off does not change this one's size
    assert draw_effects(["roughness"], seed=4, duration_s=30.0).roughness == a.roughness
    assert a.roughness is not None and 1.0 <= a.roughness.rms_nm <= 4.0
    assert a.eps is not None and 0.05 <= a.eps.damping_a_per_rad_s <= 0.15
    assert a.speed is not None
    t = np.linspace(0, 30, 301)
    assert np.all(np.abs(a.speed.acceleration(t)) <= 1.0)
    assert a.speed.speed(t).min() >= 8.0 and a.speed.speed(t).max() <= 30.0


def test_straights_are_the_stretches_without_curvature():
    curves = Curves(
        (Curve(2.0, 1.0, 2.0, 0.3, 1.0), Curve(10.0, 0.5, 1.0, 0.2, -1.0))  # 2-6 s, 10-12 s
    )
    assert curves.straights(14.0) == ((0.0, 2.0), (6.0, 10.0), (12.0, 14.0))
    assert curves.straights(11.0) == ((0.0, 2.0), (6.0, 10.0))  # the drive ends in a curve
    assert curves.straights(5.0) == ((0.0, 2.0),)
    assert Curves(()).straights(8.0) == ((0.0, 8.0),)
    # the utilisation is zero on every straight and not zero anywhere strictly inside a curve
    t = np.linspace(0.0, 14.0, 14001)
    on = np.zeros(t.size, dtype=bool)
    for a, b in curves.straights(14.0):
        on |= (t >= a) & (t <= b)
    u = np.abs(curves.utilisation(t))
    assert np.all(u[on] == 0.0)
    assert np.all(u[~on] > 0.0)


def test_unknown_effect_and_too_slow_a_profile_are_refused():
    with pytest.raises(UsageError, match="unknown effect 'rain'; use one of speed-ramp"):
        draw_effects(["rain"], seed=0, duration_s=10.0)
    slow = RealisticEffects(speed=SpeedProfile(5.0, (SpeedPhase(0.0, -1.0),)))
    with pytest.raises(UsageError, match="speed profile falls to -5 m/s; keep it above 2 m/s"):
        _drive(slow, duration=10.0)


def test_a_ramp_changes_the_true_wheel_f0_as_the_model_says_and_is_identified():
    """f0² = (R² Cx + Bw vx) / (J σx) / 4π²: the truth track follows vx, and the fit with
    its trend regressor stays within 1 % while the car accelerates at 1 m/s² (without the
    trend it misses by far more: the speed ramp drives the wheel through the slip)."""
    effects = RealisticEffects(speed=SpeedProfile(10.0, (SpeedPhase(0.0, 1.0),)))
    drive = _drive(effects, duration=10.0)
    track = drive.truth_track
    assert track is not None
    w = PAPER.wheel
    expected = np.sqrt(
        (w.radius_m**2 * w.cx_per_mu_n * 0.8 + w.bw_nm_s_per_rad * track.speed_mps)
        / (w.inertia_kg_m2 * w.sigma_x_m)
    ) / (2 * np.pi)
    np.testing.assert_allclose(track.f0_wheel_hz, expected, rtol=1e-9)
    np.testing.assert_allclose(track.speed_mps, 10.0 + track.time_s, rtol=1e-12)
    truth = float(np.median(track.f0_wheel_hz))
    f0, valid = _median_f0(drive, "wheel")
    assert abs(f0 / truth - 1) <= 0.01
    assert valid >= 0.95  # 1 m/s² is steady driving: nothing refused
    # Without the trend the fit misses by far more, or is so poor that the direction gate
    # (`sanity.direction_problem`) refuses every window: either way no confident wrong f0.
    plain = identify(
        _log(drive), subsystems=(STEERING, WHEEL.with_changes(ct_trend=False)), methods=("ct",)
    )
    plain_track = plain.subsystems["wheel"].tracks["ct"]
    plain_keep = plain_track.valid & (plain.time_s > 3.0)
    if plain_keep.any():
        f0_plain = float(np.median(plain_track.f0_hz[plain_keep]))
        assert abs(f0_plain / truth - 1) > 3 * abs(f0 / truth - 1)
    else:
        assert np.all(plain_track.flags & Flag.IMPLAUSIBLE_DIRECTION)


def test_drive_current_carries_the_acceleration():
    """Accelerating at 1 m/s² takes m a / 4 · R / Kw more current, plus the wheel's inertia
    and, at 16 m/s instead of 15, a little more drag and bearing loss."""
    effects = RealisticEffects(
        speed=SpeedProfile(15.0, (SpeedPhase(0.0, 0.0), SpeedPhase(5.0, 1.0)))
    )
    drive = _drive(effects, duration=10.0)
    cur = drive.signals["wheel_current"]
    cruise = cur.values[(cur.time_s > 1) & (cur.time_s < 4.5)].mean()
    accelerating = cur.values[(cur.time_s > 5.5) & (cur.time_s < 6.5)].mean()
    w = PAPER.wheel
    drag = 0.5 * 1.2 * 0.7 * (16.0**2 - 15.0**2) / 4
    torque = w.radius_m * (PAPER.mass_kg / 4 + drag) + w.inertia_kg_m2 / w.radius_m
    extra = (torque + w.bw_nm_s_per_rad / w.radius_m) / w.kw_nm_per_a
    # the random excitation (10 A RMS, 60 Hz) averages to ±0.3 A over a second
    assert accelerating - cruise == pytest.approx(extra, abs=1.5)


def test_driver_torque_moves_the_column_only_with_hands_on():
    hands = ((2.0, 5.0),)
    env = hands_envelope(hands, np.array([1.0, 2.15, 3.0, 4.99, 6.0]))
    np.testing.assert_allclose(env[[0, 2, 4]], [0.0, 1.0, 0.0])
    assert 0 < env[1] < 1 and 0 < env[3] < 1
    clean = dataclasses.replace(QUIET, output_noise=0.0)
    quiet = _drive(RealisticEffects(sensors=SensorFaults()), duration=8.0, sensors=clean)
    pushed = _drive(
        RealisticEffects(sensors=SensorFaults(), driver=DriverTorque(0.3, 0.5, hands)),
        duration=8.0,
        sensors=clean,
    )
    a, b = quiet.signals["steer_speed"], pushed.signals["steer_speed"]
    diff = np.abs(a.values - b.values)
    off = a.time_s < 1.9
    on = (a.time_s > 2.5) & (a.time_s < 5.0)
    assert np.max(diff[off]) == 0.0  # same seed, no torque yet: identical
    assert np.sqrt(np.mean(diff[on] ** 2)) > 0.01  # the hands move it [rad/s]


def test_brush_model_factors():
    """w = (1 - u)^(1/3): aligning slope w²(4w - 3), 1 at u = 0, ~0.43 at 0.3, floor 0.15."""
    np.testing.assert_allclose(aligning_factor(np.array([0.0])), [1.0])
    w = (0.7) ** (1 / 3)
    np.testing.assert_allclose(aligning_factor(np.array([0.3, -0.3])), [w**2 * (4 * w - 3)] * 2)
    assert aligning_factor(np.array([0.6]))[0] == 0.15
    np.testing.assert_allclose(slip_factor(np.array([0.3])), [0.7 ** (2 / 3)])


def test_curve_logs_its_signals_and_lowers_the_true_f0():
    curve = Curve(start_s=2.0, ramp_s=1.0, hold_s=3.0, utilisation=0.3, sign=1.0)
    drive = _drive(RealisticEffects(curves=Curves((curve,))), duration=9.0)
    ay = drive.signals["lateral_acceleration"]
    held = (ay.time_s > 3.2) & (ay.time_s < 5.8)
    # ay = u μ g in the held part, sensor noise 0.05 m/s²
    assert np.mean(ay.values[held]) == pytest.approx(0.3 * 0.8 * 9.81, abs=0.02)
    yaw = drive.signals["yaw_rate"]
    assert np.mean(yaw.values[held]) == pytest.approx(0.3 * 0.8 * 9.81 / 15.0, abs=0.002)
    angle = drive.signals["steering_angle"]
    expected = PAPER.steering.gs * (2.6 * 2.3544 / 15.0**2 + 0.002 * 2.3544)
    assert np.mean(angle.values[held]) == pytest.approx(expected, rel=0.02)
    track = drive.truth_track
    assert track is not None
    straight = steering_model(PAPER.steering, mu=0.8, speed_mps=15.0).natural_frequency_hz
    inside = (track.time_s > 3.2) & (track.time_s < 5.8)
    reduced = straight * math.sqrt(float(aligning_factor(np.array([0.3]))[0]))
    np.testing.assert_allclose(track.f0_steer_hz[inside], reduced, rtol=1e-9)


def test_curve_windows_are_flagged_in_curve():
    curve = Curve(start_s=6.0, ramp_s=1.0, hold_s=3.0, utilisation=0.3, sign=-1.0)
    drive = _drive(RealisticEffects(curves=Curves((curve,))), duration=14.0)
    result = identify(_log(drive), methods=("ct",))
    t = result.time_s
    for name in ("steering", "wheel"):
        flags = result.subsystems[name].tracks["ct"].flags
        held = (t > 7.5) & (t < 10.0)
        assert np.all(flags[held] & 8192)  # Flag.IN_CURVE
        before = (t > 3.0) & (t < 5.0)
        assert not np.any(flags[before] & 8192)


def test_eps_closes_the_loop_and_the_plant_is_still_identified():
    """The logged current holds -Kd · ω: with a 0.1 A dither only, the fit still finds f0
    within 2 % (the loop adds damping, not stiffness; f0 is the plant's)."""
    eps = Eps(
        damping_a_per_rad_s=0.1,
        assist_a_per_nm=0.1,
        dither_rms_a=0.1,
        dither_band_hz=(0.5, 8.0),
        sensor_noise_rad_s=0.01,
    )
    raster = dataclasses.replace(QUIET, output_noise=0.0, current_noise=0.0, common_clock_hz=1000.0)
    closed = _drive(RealisticEffects(eps=eps), duration=6.0, sensors=raster)
    opened = _drive(
        RealisticEffects(eps=dataclasses.replace(eps, damping_a_per_rad_s=0.0)),
        duration=6.0,
        sensors=raster,
    )
    # same dither: the current's difference is the feedback -Kd (ω + n) of the closed run
    feedback = closed.signals["steer_current"].values - opened.signals["steer_current"].values
    omega = closed.signals["steer_speed"].values
    slope = np.dot(feedback, omega) / np.dot(omega, omega)
    assert slope == pytest.approx(-0.1, rel=0.02)  # n (0.01 rad/s) is independent of ω
    drive = _drive(RealisticEffects(eps=eps), duration=20.0)
    truth = drive.segments[0].f0_steer_hz
    f0, valid = _median_f0(drive, "steering")
    assert abs(f0 / truth - 1) <= 0.02
    assert valid >= 0.9


def test_road_roughness_is_an_unmeasured_wheel_torque():
    """2 N m RMS on the wheel: f0 within 2 % (the wheel's current explains less, the fit holds)."""
    drive = _drive(RealisticEffects(roughness=Roughness(2.0, 40.0)), duration=10.0)
    truth = drive.segments[0].f0_wheel_hz
    f0, valid = _median_f0(drive, "wheel")
    assert abs(f0 / truth - 1) <= 0.02
    assert valid >= 0.9


def test_quantisation_steps_are_visible_and_f0_survives():
    """Whole rpm on the wheel speed and a 5 mA ADC: every value on the grid; f0 within 1.5 %."""
    rpm = 2 * math.pi / 60
    faults = SensorFaults(wheel_speed_lsb_rad_s=rpm, steer_current_lsb_a=0.005)
    drive = _drive(RealisticEffects(sensors=faults), duration=10.0)
    speed = drive.signals["wheel_speed"].values
    np.testing.assert_allclose(speed / rpm, np.round(speed / rpm), atol=1e-9)
    assert np.unique(np.round(speed / rpm)).size > 3
    cur = drive.signals["steer_current"].values
    np.testing.assert_allclose(cur / 0.005, np.round(cur / 0.005), atol=1e-9)
    truth = drive.segments[0].f0_wheel_hz
    f0, _ = _median_f0(drive, "wheel")
    assert abs(f0 / truth - 1) <= 0.015


def test_latency_shifts_the_cross_correlation_by_the_set_time():
    """4 ms on the column speed at a 1 kHz raster: the stamped signal lags by 4 samples."""
    sensors = dataclasses.replace(QUIET, output_noise=0.0, common_clock_hz=1000.0)
    base = RealisticEffects(sensors=SensorFaults())
    late = RealisticEffects(sensors=SensorFaults(latency_s=(("steer_speed", 0.004),)))
    a = _drive(base, duration=6.0, sensors=sensors).signals["steer_speed"].values
    b = _drive(late, duration=6.0, sensors=sensors).signals["steer_speed"].values
    lags = np.arange(-10, 11)
    xc = [np.dot(a[100:-100], np.roll(b, -k)[100:-100]) for k in lags]
    assert lags[int(np.argmax(xc))] == 4


def test_can_rate_drops_and_dropouts():
    faults = SensorFaults(
        steer_rate_hz=100.0, drop_probability=0.01, dropouts=(("wheel", 4.0, 0.5),)
    )
    drive = _drive(RealisticEffects(sensors=faults), duration=10.0)
    steer = drive.signals["steer_speed"].time_s
    assert np.median(np.diff(steer)) == pytest.approx(0.01, rel=0.01)
    assert steer.size == pytest.approx(1000 * 0.99, abs=30)  # 1 % lost, binomial ±10
    wheel = drive.signals["wheel_speed"].time_s
    assert not np.any((wheel >= 4.0) & (wheel < 4.5))
    assert np.any((wheel > 3.9) & (wheel < 4.0)) and np.any((wheel >= 4.5) & (wheel < 4.6))


def test_after_a_dropout_the_wheel_recovers_within_a_window():
    """The filters restart after the gap; estimates are back one window plus the settling
    (8 prefilter time constants, 64 ms) plus at most one hop after it ends."""
    faults = SensorFaults(dropouts=(("wheel", 5.0, 0.5),))
    drive = _drive(RealisticEffects(sensors=faults), duration=10.0)
    result = identify(_log(drive), methods=("ct",))
    track = result.subsystems["wheel"].tracks["ct"]
    t = result.time_s
    back = t[(t > 5.5) & track.valid]
    settle = 8 / (2 * math.pi * WHEEL.ct_prefilter_hz)
    assert back[0] - 5.5 <= WHEEL.window_s + settle + WHEEL.hop_s + 1e-9
    assert not np.any(track.valid[(t > 5.0) & (t < 5.5)])


def test_raster_csv_keeps_lost_samples_as_empty_cells(tmp_path):
    from trfc.parsers.registry import read_log  # noqa: PLC0415
    from trfc.simulation.writers import write_drive  # noqa: PLC0415

    sensors = dataclasses.replace(QUIET, common_clock_hz=500.0)
    faults = SensorFaults(dropouts=(("steering", 2.0, 0.5),), steer_rate_hz=100.0)
    drive = _drive(RealisticEffects(sensors=faults), duration=5.0, sensors=sensors)
    path = tmp_path / "drive.csv"
    write_drive(drive, path)
    log = read_log(path)
    t = log.signals["steer_speed"].time_s
    assert not np.any((t >= 2.0) & (t < 2.5))
    held = log.signals["steer_speed"].values[(t > 1.0) & (t < 1.2)]
    assert np.unique(held).size <= 21  # 100 Hz messages held on the 500 Hz raster


def test_without_lateral_acceleration_yaw_rate_times_speed_gates_the_curve():
    curve = Curve(start_s=5.0, ramp_s=1.0, hold_s=3.0, utilisation=0.3, sign=1.0)
    drive = _drive(RealisticEffects(curves=Curves((curve,))), duration=12.0)
    log = _log(drive)
    signals = {
        k: v for k, v in log.signals.items() if k not in {"lateral_acceleration", "steering_angle"}
    }
    result = identify(dataclasses.replace(log, signals=signals), methods=("ct",))
    flags = result.subsystems["wheel"].tracks["ct"].flags
    t = result.time_s
    held = (t > 6.5) & (t < 9.0)
    assert np.all(flags[held] & 8192)  # r · vx = ay = 2.35 m/s² > 0.3
    # early in the entry, r · vx ≤ 0.9 m/s² but r ≤ 0.06 rad/s: only IN_CURVE sees it
    entry = (t > 5.3) & (t < 5.42)
    assert np.all(flags[entry] & 8192)
    assert not np.any(flags[entry] & 8)


def test_faster_acceleration_than_steady_is_flagged():
    """2 m/s² is beyond the 1.25 m/s² of steady driving: SPEED_NOT_STEADY once the ≥ 1 s
    slope sees it; 1 m/s² is not (test_a_ramp_changes_the_true_wheel_f0...)."""
    effects = RealisticEffects(
        speed=SpeedProfile(10.0, (SpeedPhase(0.0, 0.0), SpeedPhase(4.0, 2.0)))
    )
    drive = _drive(effects, duration=8.0)
    result = identify(_log(drive), methods=("ct",))
    t = result.time_s
    for name in ("steering", "wheel"):
        flags = result.subsystems[name].tracks["ct"].flags
        assert np.all(flags[t > 5.5] & 16)
        assert not np.any(flags[(t > 3.0) & (t < 3.9)] & 16)
