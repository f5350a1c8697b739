"""A realistic drive: both models under the effects of `trfc.simulation.effects`.

Time-varying speed and tire state, closed-loop EPS, unmeasured torques, curves and sensor
faults.

Integration. The models' matrices depend on vx (τ = ry / vx, τx = σx / vx, the slip
offset Cx · vx / σx) and, in curves, on the tire utilisation. They are held constant over
blocks of `BLOCK_S` (10 ms) at their values at the block's middle, and the input is held
over each step of the fine grid (zero-order hold), which `integrate.simulate_piecewise`
integrates exactly. Over a block vx changes by at most 1 m/s² · 10 ms = 10 mm/s, a relative
change of the relaxation times of 0.13 % at 8 m/s, and the matrices are taken at the
block's middle, so the error is of second order in that change. A friction step falls on
the block boundary nearest to it (≤ 5 ms away). The test suite checks the result against
scipy's RK45 on the continuously varying system.

Closed loop. The EPS current is iq = i_ext - Kd (ω + n), with i_ext the dither, the assist
of the driver's torque and the current holding a curve, n the noise of the EPS's own speed
sensor. The loop is linear, so it is integrated as ẋ = (A - B Kd C) x + B i_ext - B Kd n,
and the logged current is recomputed from the same ω and n: it is correlated with the
noise, as on a vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal
from trfc.simulation.effects import (
    GRAVITY_MPS2,
    RealisticEffects,
    SensorFaults,
    aligning_factor,
    slip_factor,
)
from trfc.simulation.excitation import band_limited_noise
from trfc.simulation.integrate import Segment, batched_modes, simulate_piecewise
from trfc.simulation.models import steering_model, wheel_model
from trfc.simulation.vehicle import VehicleParameters

FloatArray = NDArray[np.float64]

BLOCK_S = 0.01
"""Matrices are held over blocks of this length [s]."""
HOLD_SHARE = 0.7
"""Share of the curve's holding torque the assist provides (the driver the rest) [1]."""
ROLLING_COEFFICIENT = 0.012
"""Rolling resistance coefficient for the drive current [1]."""
DRAG_AREA_M2 = 0.7
"""Drag coefficient times frontal area for the drive current [m²]."""
AIR_DENSITY = 1.2
"""[kg/m³]."""
YAW_NOISE_RAD_S = 0.002
"""Yaw-rate sensor noise [rad/s]."""
LATERAL_NOISE_MPS2 = 0.05
"""Lateral-acceleration sensor noise [m/s²]."""
ANGLE_NOISE_RAD = 0.002
"""Steering-angle sensor noise [rad]."""
TORQUE_NOISE_NM = 0.01
"""Torsion-bar torque sensor noise [N m] (sensors resolve about 0.01-0.05 N m)."""


@dataclass(frozen=True)
class Conditions:
    """What the drive does over time, on a grid: the inputs of both models' matrices."""

    time_s: FloatArray
    """Grid instants [s]."""
    speed_mps: FloatArray
    """Vehicle speed vx [m/s]."""
    acceleration_mps2: FloatArray
    """dvx/dt [m/s²]."""
    mu: FloatArray
    """Friction of the road [1]."""
    utilisation: FloatArray
    """Signed lateral utilisation ay / (μ g) [1]."""

    @property
    def lateral_acceleration_mps2(self) -> FloatArray:
        """Lateral acceleration ay = u μ g [m/s²]."""
        return np.asarray(self.utilisation * self.mu * GRAVITY_MPS2)


@dataclass(frozen=True)
class TruthTrack:
    """The true natural frequencies as they change along a realistic drive, per block."""

    time_s: FloatArray
    """Middle of each block [s]."""
    f0_steer_hz: FloatArray
    """Steering natural frequency with the effective aligning stiffness [Hz]."""
    f0_wheel_hz: FloatArray
    """Wheel natural frequency with the effective slip stiffness and vx [Hz]."""
    speed_mps: FloatArray
    """Vehicle speed [m/s]."""
    lateral_acceleration_mps2: FloatArray
    """ay [m/s²]."""


def conditions(
    effects: RealisticEffects, *, time_s: FloatArray, speed_mps: float, mu: FloatArray
) -> Conditions:
    """Speed, friction and utilisation on `time_s`."""
    if effects.speed is not None:
        vx = effects.speed.speed(time_s)
        acc = effects.speed.acceleration(time_s)
    else:
        vx, acc = np.full(time_s.size, speed_mps), np.zeros(time_s.size)
    util = effects.curves.utilisation(time_s) if effects.curves else np.zeros(time_s.size)
    return Conditions(time_s, vx, acc, mu, util)


def effective_mus(vehicle: VehicleParameters, cond: Conditions) -> tuple[FloatArray, FloatArray]:
    """The μ at which each linear model has the curve-reduced stiffness (steering, wheel)."""
    s, w = vehicle.steering, vehicle.wheel
    mu_y = s.b_mu + aligning_factor(cond.utilisation) * (cond.mu - s.b_mu)
    cx = slip_factor(cond.utilisation) * (w.cx_per_mu_n * cond.mu + w.cx_offset_n)
    mu_x = (cx - w.cx_offset_n) / w.cx_per_mu_n
    return mu_y, mu_x


def block_models(
    vehicle: VehicleParameters, cond: Conditions, effects: RealisticEffects
) -> tuple[list[Segment], list[Segment], TruthTrack]:
    """Steering and wheel segments per block (`cond` sampled at block middles)."""
    mu_y, mu_x = effective_mus(vehicle, cond)
    steer, wheel = [], []
    f0s, f0w = np.empty(cond.time_s.size), np.empty(cond.time_s.size)
    kd = effects.eps.damping_a_per_rad_s if effects.eps else 0.0
    j_inv = 1.0 / vehicle.wheel.inertia_kg_m2
    for k in range(cond.time_s.size):
        vx = float(cond.speed_mps[k])
        sm = steering_model(vehicle.steering, mu=float(mu_y[k]), speed_mps=vx)
        wm = wheel_model(vehicle.wheel, mu=float(mu_x[k]), speed_mps=vx)
        b_iq = sm.b[:, :1]
        a_cl = sm.a - kd * b_iq @ sm.c
        b_th = np.array([[0.0], [1.0 / vehicle.steering.jd], [0.0]])
        steer.append(Segment(first_step=k, a=a_cl, b=np.hstack([b_iq, b_th, -kd * b_iq])))
        b_road = np.array([[j_inv], [0.0]])
        wheel.append(Segment(first_step=k, a=wm.a, b=np.hstack([wm.b, b_road])))
        f0s[k], f0w[k] = sm.natural_frequency_hz, wm.natural_frequency_hz
    truth = TruthTrack(
        cond.time_s, f0s, f0w, cond.speed_mps, np.asarray(cond.lateral_acceleration_mps2)
    )
    return steer, wheel, truth


def drive_current(
    vehicle: VehicleParameters, cond: Conditions, *, cruise_a: float, cruise_speed_mps: float
) -> FloatArray:
    """In-wheel-motor current that drives one of four wheels along the speed profile [A].

    J ω̇w = Kw iw - R Fx - Bw ωw with ωw ≈ vx / R and Fx the wheel's share (a quarter) of
    m a + rolling and air resistance: the cruise current `cruise_a` at `cruise_speed_mps`
    plus what acceleration, the wheel's own inertia and the speed-dependent drag add.
    """
    w = vehicle.wheel
    r, v, a = w.radius_m, cond.speed_mps, cond.acceleration_mps2
    drag = 0.5 * AIR_DENSITY * DRAG_AREA_M2 * (v**2 - cruise_speed_mps**2)
    force = (vehicle.mass_kg * a + drag) / 4.0
    torque = r * force + w.inertia_kg_m2 * a / r + w.bw_nm_s_per_rad * (v - cruise_speed_mps) / r
    return np.asarray(cruise_a + torque / w.kw_nm_per_a)


def hands_envelope(intervals: tuple[tuple[float, float], ...], time_s: FloatArray) -> FloatArray:
    """1 with the hands on, 0 off, with 0.3 s raised-cosine transitions [1]."""
    out = np.zeros(time_s.size)
    edge = 0.3
    for start, end in intervals:
        rise = np.clip((time_s - start) / edge, 0.0, 1.0)
        fall = np.clip((end - time_s) / edge, 0.0, 1.0)
        out = np.maximum(out, 0.5 - 0.5 * np.cos(np.pi * np.minimum(rise, fall)))
    return out


def band_noise(
    rng: np.random.Generator,
    *,
    n: int,
    step_s: float,
    low_hz: float | None,
    high_hz: float,
    rms: float,
) -> FloatArray:
    """Band-limited noise of exactly `rms` (a low-pass, or a band-pass when `low_hz` is set)."""
    if low_hz is None:
        return band_limited_noise(rng, n_steps=n, step_s=step_s, bandwidth_hz=high_hz, rms=rms)
    sos = signal.butter(2, (low_hz, high_hz), btype="bandpass", fs=1.0 / step_s, output="sos")
    pre = round(2.0 / low_hz / step_s)
    x = signal.sosfilt(sos, rng.standard_normal(n + pre))[pre:]
    return np.asarray(x * (rms / np.sqrt(np.mean(x**2))))


def degrade(
    name: str,
    time_s: FloatArray,
    values: FloatArray,
    faults: SensorFaults | None,
    rng: np.random.Generator,
    *,
    raster: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """Quantise, drop messages and cut dropouts of one signal (latency is applied upstream).

    On a `raster` (one logger clock) lost samples stay as NaN, which a CSV writes as empty.
    """
    if faults is None:
        return time_s, values
    lsb = {
        "steer_speed": faults.steer_speed_lsb_rad_s,
        "steer_current": faults.steer_current_lsb_a,
        "steer_torque": faults.steer_torque_lsb_nm,
        "wheel_current": faults.wheel_current_lsb_a,
        "wheel_speed": faults.wheel_speed_lsb_rad_s,
    }.get(name, 0.0)
    if lsb > 0:
        values = np.round(values / lsb) * lsb
    keep = rng.uniform(size=time_s.size) >= faults.drop_probability
    subsystem = (
        "steering" if name.startswith("steer_") else "wheel" if name.startswith("wheel_") else None
    )
    for which, start, length in faults.dropouts:
        if which == subsystem:
            keep &= ~((time_s >= start) & (time_s < start + length))
    if raster:
        return time_s, np.where(keep, values, np.nan)
    return time_s[keep], values[keep]


def latency(faults: SensorFaults | None, name: str) -> float:
    """How late the samples of `name` are stamped [s]."""
    if faults is None:
        return 0.0
    return dict(faults.latency_s).get(name, 0.0)


def kinematic_column(
    vehicle: VehicleParameters, cond: Conditions, effects: RealisticEffects
) -> tuple[FloatArray, FloatArray]:
    """Column angle [rad] and speed [rad/s] the driver steers to follow the curves."""
    if effects.curves is None:
        zeros = np.zeros(cond.time_s.size)
        return zeros, zeros
    ay = cond.lateral_acceleration_mps2
    kappa = ay / cond.speed_mps**2
    c = effects.curves
    angle = vehicle.steering.gs * (c.wheelbase_m * kappa + c.understeer_rad_per_mps2 * ay)
    return np.asarray(angle), np.gradient(angle, cond.time_s)


def sample_at(time_s: FloatArray, grid_s: FloatArray, values: FloatArray) -> FloatArray:
    """Linear interpolation of a smooth grid quantity at `time_s`."""
    return np.asarray(np.interp(time_s, grid_s, values))


def integrate_blocks(
    segments: list[Segment],
    inputs: FloatArray,
    *,
    step_s: float,
    x0: FloatArray,
    times: FloatArray,
) -> FloatArray:
    """States at the (unsorted) `times`, integrating block by block."""
    order = np.argsort(times, kind="stable")
    steps_per_block = round(BLOCK_S / step_s)
    blocks = [Segment(first_step=s.first_step * steps_per_block, a=s.a, b=s.b) for s in segments]
    sorted_times = np.clip(times[order], 0.0, inputs.shape[0] * step_s * (1 - 1e-12))
    modes = batched_modes(np.stack([s.a for s in segments]))
    states, _ = simulate_piecewise(
        blocks, inputs, step_s=step_s, x0=x0, sample_times_s=sorted_times, modes=modes
    )
    out = np.empty_like(states)
    out[order] = states
    return out


def equilibrium(segment: Segment, u: FloatArray) -> FloatArray:
    """State at rest under the constant input `u`: A x + B u = 0."""
    return np.asarray(np.linalg.solve(segment.a, -segment.b @ u))


@dataclass(frozen=True)
class Excitation:
    """The deliberate currents, as `simulate.ExcitationSettings` gives them."""

    steer_rms_a: float
    """RMS of the assist-motor excitation without EPS [A]."""
    steer_bandwidth_hz: float
    """Its bandwidth [Hz]."""
    wheel_mean_a: float
    """Cruise current of the in-wheel motor [A]."""
    wheel_rms_a: float
    """RMS of the in-wheel-motor excitation [A]."""
    wheel_bandwidth_hz: float
    """Its bandwidth [Hz]."""


@dataclass(frozen=True)
class RealisticRun:
    """Clean-sensor inputs of a realistic run, prepared by `simulate.simulate_drive`."""

    vehicle: VehicleParameters
    """Vehicle."""
    effects: RealisticEffects
    """Effects switched on."""
    mu_starts_s: FloatArray
    """Start of each friction step [s]."""
    mu_values: FloatArray
    """Friction of each step [1]."""
    speed_mps: float
    """Speed without a speed profile [m/s]."""
    step_s: float
    """Fine grid step [s]."""
    n_steps: int
    """Fine grid steps."""
    excitation: Excitation
    """Deliberate currents."""
    output_noise: float
    """Speed-sensor noise relative to the dynamic part of the signal [1]."""
    current_noise: float
    """Current-sensor noise relative to the dynamic part of the current [1]."""
    raster: bool = False
    """All signals on one logger clock (CSV): lost samples become empty cells, and the
    100 Hz CAN steering values are held until the next message."""


STEERING_SIGNALS = ("steer_current", "steer_speed")
TORQUE_SIGNAL = "steer_torque"
"""The torsion-bar torque, logged when the drive has a driver's torque or an EPS."""
WHEEL_SIGNALS = ("wheel_current", "wheel_speed")
EXTRA_STREAMS = (
    "driver",
    "dither",
    "eps_noise",
    "roughness",
    "faults",
    "curve_sensors",
    "torque_sensor",
)
"""Random streams of the effects, spawned apart from the ideal drive's."""


def run_realistic(
    run: RealisticRun,
    clocks: dict[str, FloatArray],
    rngs: dict[str, np.random.Generator],
    seed: int,
) -> tuple[dict[str, tuple[FloatArray, FloatArray]], TruthTrack]:
    """All signals of a realistic drive as (time, values), and the true f0 per block.

    `clocks` are the sensors' nominal stamps; `rngs` the ideal drive's streams (its
    excitation and sensor noise draws are reused, so an effect alone changes only itself).
    """
    children = np.random.SeedSequence([seed, 7]).spawn(len(EXTRA_STREAMS))
    extra = dict(zip(EXTRA_STREAMS, (np.random.default_rng(s) for s in children), strict=True))
    fx, h, n = run.effects, run.step_s, run.n_steps
    grid = np.arange(n, dtype=np.float64) * h
    n_blocks = math.ceil(n * h / BLOCK_S - 1e-9)
    middles = (np.arange(n_blocks, dtype=np.float64) + 0.5) * BLOCK_S

    def mu_at(t: FloatArray) -> FloatArray:
        k = np.searchsorted(run.mu_starts_s, t, side="right") - 1
        return np.asarray(run.mu_values[np.clip(k, 0, None)])

    on_grid = conditions(fx, time_s=grid, speed_mps=run.speed_mps, mu=mu_at(grid))
    on_blocks = conditions(fx, time_s=middles, speed_mps=run.speed_mps, mu=mu_at(middles))
    steer_segments, wheel_segments, truth = block_models(run.vehicle, on_blocks, fx)
    out: dict[str, tuple[FloatArray, FloatArray]] = {}
    out |= _steering(
        run, clocks=clocks, rngs=rngs, extra=extra, cond=on_grid, grid=grid, segments=steer_segments
    )
    out |= _wheel(run, clocks=clocks, rngs=rngs, extra=extra, cond=on_grid, segments=wheel_segments)
    out |= _vehicle(run, clocks=clocks, rngs=rngs, extra=extra, cond=on_grid)
    faults = fx.sensors
    for name in (*STEERING_SIGNALS, TORQUE_SIGNAL, *WHEEL_SIGNALS):
        if name not in out:
            continue
        t, v = out[name]
        steering = name in STEERING_SIGNALS or name == TORQUE_SIGNAL
        if run.raster and faults is not None and faults.steer_rate_hz and steering:
            message = np.floor(t * faults.steer_rate_hz)
            first = np.r_[0, np.flatnonzero(np.diff(message)) + 1]
            v = v[first][np.searchsorted(first, np.arange(t.size), side="right") - 1]
        out[name] = degrade(name, t, v, faults, extra["faults"], raster=run.raster)
    return out, truth


def _steering(
    run: RealisticRun,
    *,
    clocks: dict[str, FloatArray],
    rngs: dict[str, np.random.Generator],
    extra: dict[str, np.random.Generator],
    grid: FloatArray,
    cond: Conditions,
    segments: list[Segment],
) -> dict[str, tuple[FloatArray, FloatArray]]:
    fx, h, n, exc = run.effects, run.step_s, run.n_steps, run.excitation
    p = run.vehicle.steering
    base = band_limited_noise(
        rngs["steer_excitation"],
        n_steps=n,
        step_s=h,
        bandwidth_hz=exc.steer_bandwidth_hz,
        rms=exc.steer_rms_a,
    )
    torque = np.zeros(n)
    if fx.driver is not None:
        shaped = band_limited_noise(
            extra["driver"], n_steps=n, step_s=h, bandwidth_hz=fx.driver.bandwidth_hz, rms=1.0
        )
        torque = fx.driver.rms_nm * shaped * hands_envelope(fx.driver.hands_on, grid)
    hold = np.zeros(n)
    driver_hold = np.zeros(n)
    if fx.curves is not None:
        column_torque = fx.curves.trail_torque_nm_per_mps2 * cond.lateral_acceleration_mps2
        hold = HOLD_SHARE * column_torque / (p.gm * p.k_nm_per_a)
        driver_hold = (1.0 - HOLD_SHARE) * column_torque
    eps_noise = np.zeros(n)
    kd = 0.0
    if fx.eps is not None:
        e = fx.eps
        kd = e.damping_a_per_rad_s
        lo, hi = e.dither_band_hz
        dither = band_noise(
            extra["dither"], n=n, step_s=h, low_hz=lo, high_hz=hi, rms=e.dither_rms_a
        )
        external = dither + e.assist_a_per_nm * torque
        per = round(1e-3 / h)  # the EPS samples its speed sensor at 1 kHz
        coarse = extra["eps_noise"].standard_normal(n // per + 1) * e.sensor_noise_rad_s
        eps_noise = np.repeat(coarse, per)[:n]
    else:
        external = base
    inputs = np.column_stack([external, torque, eps_noise])  # hold balances the curve's
    # aligning torque at the operating point: it is in the logged current, not the deviations
    t_i = clocks["steer_current"] - latency(fx.sensors, "steer_current")
    t_o = clocks["steer_speed"] - latency(fx.sensors, "steer_speed")
    states = integrate_blocks(
        segments, inputs, step_s=h, x0=np.zeros(3), times=np.concatenate([t_i, t_o])
    )
    omega_i, omega_o = states[: t_i.size, 1], states[t_i.size :, 1]

    def held(u: FloatArray, t: FloatArray) -> FloatArray:
        return np.asarray(u[np.clip((t / h).astype(np.int64), 0, n - 1)])

    dynamic_current = held(external, t_i) - kd * (omega_i + held(eps_noise, t_i))
    current = dynamic_current + held(hold, t_i)
    current += (
        run.current_noise
        * np.std(dynamic_current)
        * rngs["steer_current"].standard_normal(t_i.size)
    )
    _, column_speed = kinematic_column(run.vehicle, cond, fx)
    speed = omega_o + sample_at(t_o, grid, column_speed)
    speed += run.output_noise * np.std(omega_o) * rngs["steer_speed"].standard_normal(t_o.size)
    out = {
        "steer_current": (clocks["steer_current"], current),
        "steer_speed": (clocks["steer_speed"], speed),
    }
    if fx.driver is not None or fx.eps is not None:
        # The torsion bar between steering wheel and column measures the driver's torque
        # (the steering wheel's inertia neglected, as in the column model): the torque the
        # EPS computes its assist from, reported with the current by the same controller.
        measured = held(torque + driver_hold, t_i)
        measured += TORQUE_NOISE_NM * extra["torque_sensor"].standard_normal(t_i.size)
        out[TORQUE_SIGNAL] = (clocks["steer_current"], measured)
    return out


def _wheel(
    run: RealisticRun,
    *,
    clocks: dict[str, FloatArray],
    rngs: dict[str, np.random.Generator],
    extra: dict[str, np.random.Generator],
    cond: Conditions,
    segments: list[Segment],
) -> dict[str, tuple[FloatArray, FloatArray]]:
    fx, h, n, exc = run.effects, run.step_s, run.n_steps, run.excitation
    w = run.vehicle.wheel
    if fx.speed is not None:
        mean = drive_current(
            run.vehicle, cond, cruise_a=exc.wheel_mean_a, cruise_speed_mps=float(cond.speed_mps[0])
        )
    else:
        mean = np.full(n, exc.wheel_mean_a)
    current = mean + band_limited_noise(
        rngs["wheel_excitation"],
        n_steps=n,
        step_s=h,
        bandwidth_hz=exc.wheel_bandwidth_hz,
        rms=exc.wheel_rms_a,
    )
    road = np.zeros(n)
    if fx.roughness is not None:
        road = band_limited_noise(
            extra["roughness"],
            n_steps=n,
            step_s=h,
            bandwidth_hz=fx.roughness.bandwidth_hz,
            rms=fx.roughness.rms_nm,
        )
    inputs = np.column_stack([current, np.ones(n), road])
    x0 = equilibrium(segments[0], np.array([mean[0], 1.0, 0.0]))
    t_i = clocks["wheel_current"] - latency(fx.sensors, "wheel_current")
    t_o = clocks["wheel_speed"] - latency(fx.sensors, "wheel_speed")
    states = integrate_blocks(segments, inputs, step_s=h, x0=x0, times=t_o)
    omega = states[:, 0]
    rolling = sample_at(t_o, cond.time_s, cond.speed_mps) / w.radius_m
    dynamic = omega - rolling
    omega = omega + run.output_noise * np.std(dynamic - np.mean(dynamic)) * rngs[
        "wheel_speed"
    ].standard_normal(t_o.size)
    logged = current[np.clip((t_i / h).astype(np.int64), 0, n - 1)]
    dynamic_current = logged - np.interp(t_i, cond.time_s, mean)
    logged = logged + run.current_noise * np.std(dynamic_current) * rngs[
        "wheel_current"
    ].standard_normal(t_i.size)
    return {
        "wheel_current": (clocks["wheel_current"], logged),
        "wheel_speed": (clocks["wheel_speed"], omega),
    }


def _vehicle(
    run: RealisticRun,
    *,
    clocks: dict[str, FloatArray],
    rngs: dict[str, np.random.Generator],
    extra: dict[str, np.random.Generator],
    cond: Conditions,
) -> dict[str, tuple[FloatArray, FloatArray]]:
    t_v = clocks["speed"]
    vx = sample_at(t_v, cond.time_s, cond.speed_mps)
    out = {"speed": (t_v, vx + 0.02 * rngs["speed"].standard_normal(t_v.size))}
    t_y = clocks["yaw_rate"]
    ay_grid = cond.lateral_acceleration_mps2
    yaw = sample_at(t_y, cond.time_s, ay_grid / cond.speed_mps)
    out["yaw_rate"] = (t_y, yaw + YAW_NOISE_RAD_S * rngs["yaw_rate"].standard_normal(t_y.size))
    if run.effects.curves is not None:
        r = extra["curve_sensors"]
        ay = sample_at(t_v, cond.time_s, ay_grid)
        out["lateral_acceleration"] = (t_v, ay + LATERAL_NOISE_MPS2 * r.standard_normal(t_v.size))
        angle, _ = kinematic_column(run.vehicle, cond, run.effects)
        theta = sample_at(t_v, cond.time_s, angle)
        out["steering_angle"] = (t_v, theta + ANGLE_NOISE_RAD * r.standard_normal(t_v.size))
    t_m = clocks["mu_ref"]
    k = np.searchsorted(run.mu_starts_s, t_m, side="right") - 1
    out["mu_ref"] = (t_m, run.mu_values[np.clip(k, 0, None)])
    return out
