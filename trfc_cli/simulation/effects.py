"""The effects of a realistic drive: what they are physically, and their sizes drawn from ranges.

Every effect is off unless set; `RealisticEffects()` is the ideal drive of the paper's Sec. 5.
`draw_effects` draws each chosen effect's size from the range stated in `RANGES` with a
seeded generator, so that a benchmark over seeds covers the ranges instead of one tuned drive.

- ``speed-ramp`` (`SpeedProfile`): the vehicle accelerates and brakes slowly, as in the
  paper's experiment ("accelerated slowly and steadily"). Both tire relaxation times change
  with speed, τ = ry / vx and τx = σx / vx, so the models' matrices change continuously; the
  wheel speed follows vx / R, and the in-wheel motor carries the drive current that goes
  with the acceleration (`drive_current`).
- ``driver-torque`` (`DriverTorque`): a torque of the driver's hands on the column: slow
  band-limited corrections, present only while the hands are on. The motor current does
  not carry it; the torsion-bar sensor every EPS has does (logged as ``steer_torque``,
  also with ``eps``), so an estimator may take it as a second input or ignore it.
- ``curves`` (`Curves`): curves of trapezoidal curvature. The tire works at a lateral
  utilisation u = |ay| / (μ g) beyond the linear range, where the brush model's aligning
  stiffness and the longitudinal slip stiffness fall (`aligning_factor`, `slip_factor`);
  the log gains yaw rate, lateral acceleration and steering angle, and the column turns
  into and out of each curve.
- ``eps`` (`Eps`): the assist motor current is computed by the EPS from measured signals,
  a closed loop: active damping -Kd · ω_measured and assist of the driver's torque, plus a
  small band-limited dither, the only deliberate excitation.
- ``roughness`` (`Roughness`): road unevenness as an unmeasured torque on the wheel.
- ``sensors`` (`SensorFaults`): quantisation (column speed encoder, current ADCs, wheel
  speed in whole rpm, torsion-bar torque), a latency of a few ms of each signal, CAN-like
  100 Hz steering signals, dropped messages and dropouts of whole subsystems.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from trfc import defaults
from trfc.errors import UsageError

FloatArray = NDArray[np.float64]

GRAVITY_MPS2 = 9.81
"""Standard gravity [m/s²]."""


@dataclass(frozen=True)
class SpeedPhase:
    """Constant acceleration from `start_s` until the next phase."""

    start_s: float
    """When the phase begins [s]."""
    acceleration_mps2: float
    """Longitudinal acceleration [m/s²] (negative: braking)."""


@dataclass(frozen=True)
class SpeedProfile:
    """Vehicle speed vx(t): a start speed and phases of constant acceleration."""

    start_mps: float
    """Speed at t = 0 [m/s]."""
    phases: tuple[SpeedPhase, ...]
    """Acceleration phases, the first at 0 s."""

    def speed(self, time_s: FloatArray) -> FloatArray:
        """Speed vx at `time_s` [m/s] (piecewise linear)."""
        return self.start_mps + _integral(self.phases, time_s)

    def acceleration(self, time_s: FloatArray) -> FloatArray:
        """dvx/dt at `time_s` [m/s²] (piecewise constant)."""
        starts = np.array([p.start_s for p in self.phases])
        acc = np.array([p.acceleration_mps2 for p in self.phases])
        k = np.clip(np.searchsorted(starts, time_s, side="right") - 1, 0, None)
        return np.asarray(acc[k], dtype=np.float64)


def _integral(phases: tuple[SpeedPhase, ...], time_s: FloatArray) -> FloatArray:
    out = np.zeros_like(time_s, dtype=np.float64)
    ends = [p.start_s for p in phases[1:]] + [math.inf]
    for phase, end in zip(phases, ends, strict=True):
        out += phase.acceleration_mps2 * np.clip(np.minimum(time_s, end) - phase.start_s, 0, None)
    return out


@dataclass(frozen=True)
class DriverTorque:
    """Unmeasured torque of the driver's hands on the column (slow corrections)."""

    rms_nm: float
    """RMS of the torque while the hands are on [N m]."""
    bandwidth_hz: float
    """Corner of the 4th-order low-pass that shapes it [Hz] (corrections are slow)."""
    hands_on: tuple[tuple[float, float], ...]
    """Intervals [start, end) with the hands on the wheel [s]; hands off elsewhere."""


@dataclass(frozen=True)
class Curve:
    """One curve: curvature rising linearly, held, falling linearly (a clothoid's curvature)."""

    start_s: float
    """Curve entry begins [s]."""
    ramp_s: float
    """Entry and exit each take this long [s]."""
    hold_s: float
    """Constant-curvature part [s]."""
    utilisation: float
    """Lateral tire utilisation |ay| / (μ g) in the constant part [1]."""
    sign: float
    """+1 left, -1 right."""

    @property
    def end_s(self) -> float:
        """Curve exit ends [s]."""
        return self.start_s + 2 * self.ramp_s + self.hold_s


@dataclass(frozen=True)
class Curves:
    """Curves of the drive (straight driving between them)."""

    curves: tuple[Curve, ...]
    """The curves, in time order, not overlapping."""
    wheelbase_m: float = 2.6
    """Wheelbase L for the steering angle δ = L κ + K_us ay [m]."""
    understeer_rad_per_mps2: float = 0.002
    """Understeer gradient K_us [rad/(m/s²)]."""
    trail_torque_nm_per_mps2: float = 1.3
    """Aligning torque at the column per unit lateral acceleration, held by driver and assist
    in the curve [N m/(m/s²)] (pneumatic trail × front axle load / Gs)."""

    def utilisation(self, time_s: FloatArray) -> FloatArray:
        """Signed lateral utilisation ay / (μ g) at `time_s` [1]."""
        out = np.zeros_like(time_s, dtype=np.float64)
        for c in self.curves:
            t = time_s - c.start_s
            shape = np.clip(np.minimum(t, 2 * c.ramp_s + c.hold_s - t) / c.ramp_s, 0.0, 1.0)
            out += c.sign * c.utilisation * shape
        return out

    def straights(self, duration_s: float) -> tuple[tuple[float, float], ...]:
        """The stretches (start, end) of [0, `duration_s`] outside every curve [s].

        The curvature and so the lateral acceleration is zero there; a curve's stretch runs
        from its entry's start to its exit's end. Empty stretches are left out.
        """
        out: list[tuple[float, float]] = []
        start = 0.0
        for c in self.curves:
            if c.start_s > start:
                out.append((start, min(c.start_s, duration_s)))
            start = max(start, c.end_s)
        if start < duration_s:
            out.append((start, duration_s))
        return tuple((a, b) for a, b in out if b > a)


def aligning_factor(utilisation: FloatArray) -> FloatArray:
    """Aligning-stiffness share left at lateral utilisation u (brush model) [1].

    In the brush model with a parabolic pressure distribution the lateral force is
    Fy = μ Fz (1 - w³), w = 1 - θ α, and the aligning torque Mz ∝ θ α w³, so its slope
    around the operating point is dMz/dα = kα · w² (4 w - 3) with w = (1 - u)^(1/3):
    1 at u = 0, 0.43 at u = 0.3, zero near u = 0.58. Kept ≥ 0.15, since a hands-off column
    with no aligning stiffness has no mode at all.
    """
    w = np.cbrt(1.0 - np.clip(np.abs(utilisation), 0.0, 0.95))
    return np.asarray(np.maximum(w**2 * (4 * w - 3), 0.15), dtype=np.float64)


def slip_factor(utilisation: FloatArray) -> FloatArray:
    """Longitudinal slip-stiffness share left at lateral utilisation u [1].

    Combined slip in the brush model: the longitudinal slope at small longitudinal slip
    scales like the lateral force slope, (1 - u)^(2/3), since both share the adhesion region.
    """
    return np.asarray((1.0 - np.clip(np.abs(utilisation), 0.0, 0.95)) ** (2.0 / 3.0))


@dataclass(frozen=True)
class Eps:
    """Electric power steering in the loop: the motor current partly computed from sensors."""

    damping_a_per_rad_s: float
    """Active damping gain Kd: current -Kd · measured column speed [A/(rad/s)]."""
    assist_a_per_nm: float
    """Assist gain: current per N m of driver torque (torsion-bar sensor) [A/(N m)]."""
    dither_rms_a: float
    """RMS of the band-limited dither current, the only deliberate excitation [A]."""
    dither_band_hz: tuple[float, float]
    """Pass band of the dither [Hz]."""
    sensor_noise_rad_s: float
    """Noise of the EPS's own column-speed measurement, fed back through Kd [rad/s]."""


@dataclass(frozen=True)
class Roughness:
    """Road unevenness: an unmeasured torque on the wheel from the varying vertical load."""

    rms_nm: float
    """RMS of the torque [N m]."""
    bandwidth_hz: float
    """Corner of the 4th-order low-pass that shapes it [Hz]."""


@dataclass(frozen=True)
class SensorFaults:
    """What real loggers and buses do to the signals."""

    steer_speed_lsb_rad_s: float = 0.0
    """Quantisation step of the column speed (encoder) [rad/s]; 0 off."""
    steer_current_lsb_a: float = 0.0
    """ADC step of the assist-motor current [A]; 0 off."""
    wheel_current_lsb_a: float = 0.0
    """ADC step of the in-wheel-motor current [A]; 0 off."""
    wheel_speed_lsb_rad_s: float = 0.0
    """Quantisation of the wheel speed [rad/s]; whole rpm is 2π/60 = 0.1047; 0 off."""
    steer_torque_lsb_nm: float = 0.0
    """Quantisation step of the torsion-bar torque [N m]; 0 off."""
    latency_s: tuple[tuple[str, float], ...] = ()
    """Per canonical signal, how late its samples are stamped [s]."""
    steer_rate_hz: float | None = None
    """CAN-like rate of both steering signals [Hz] (None: the sensor settings' rate)."""
    drop_probability: float = 0.0
    """Chance that any one message is lost [1]."""
    dropouts: tuple[tuple[str, float, float], ...] = ()
    """(subsystem ``steering`` or ``wheel``, start [s], length [s]): no messages at all."""


@dataclass(frozen=True)
class RealisticEffects:
    """The effects switched on (None: off); all None is the ideal drive."""

    speed: SpeedProfile | None = None
    """Speed ramps (``speed-ramp``)."""
    driver: DriverTorque | None = None
    """Unmeasured driver torque (``driver-torque``)."""
    curves: Curves | None = None
    """Curves (``curves``)."""
    eps: Eps | None = None
    """Closed-loop EPS with a dither (``eps``)."""
    roughness: Roughness | None = None
    """Road roughness (``roughness``)."""
    sensors: SensorFaults | None = None
    """Sensor faults (``sensors``)."""

    @property
    def any(self) -> bool:
        """True when at least one effect is on."""
        return any(
            x is not None
            for x in (self.speed, self.driver, self.curves, self.eps, self.roughness, self.sensors)
        )


EFFECTS = defaults.EFFECTS
"""Effect names for ``--effect``; ``--drive realistic`` switches all of them on."""

RANGES: dict[str, str] = {
    "speed-ramp": "start 10-20 m/s; phases of 3-6 s alternating cruise and ±0.3-1.0 m/s², "
    "speed kept in 8-30 m/s",
    "driver-torque": "0.1-0.3 N m RMS below 0.3-0.8 Hz, hands on for 2-6 s stretches, "
    "about half the time",
    "curves": "a curve every 10-18 s (1-2 s entry/exit, 2-4 s held, then 6-10 s of "
    "straight), utilisation 0.15-0.45",
    "eps": "damping Kd 0.05-0.15 A/(rad/s), assist 1-3 times the driver's torque, "
    "dither 0.08-0.15 A RMS in 0.5-8 Hz, EPS speed noise 0.005-0.02 rad/s",
    "roughness": "1-4 N m RMS below 20-60 Hz",
    "sensors": "column speed 0.002-0.008 rad/s, currents 0.005-0.02 A / 0.05-0.2 A steps, "
    "torsion-bar torque 0.005-0.02 N m steps, "
    "wheel speed in whole rpm, latency 0-5 ms per signal, steering at 100 Hz, "
    "0.2-1 % messages dropped, one 0.3-0.8 s dropout per subsystem",
}
"""The ranges `draw_effects` draws each effect's size from (documented in the help text)."""


def draw_effects(
    names: list[str] | tuple[str, ...], *, seed: int, duration_s: float
) -> RealisticEffects:
    """The chosen effects with sizes drawn from `RANGES` by a generator seeded with `seed`.

    Each effect draws from its own stream, so switching one on or off does not change the
    others' sizes.

    Raises:
        UsageError: an unknown effect name.
    """
    unknown = [n for n in names if n not in EFFECTS]
    if unknown:
        raise UsageError(f"unknown effect {unknown[0]!r}; use one of {', '.join(EFFECTS)}")
    streams = np.random.SeedSequence([seed, 11]).spawn(len(EFFECTS))
    rng = {name: np.random.default_rng(s) for name, s in zip(EFFECTS, streams, strict=True)}
    effects = RealisticEffects()
    if "speed-ramp" in names:
        effects = replace(effects, speed=_draw_speed(rng["speed-ramp"], duration_s))
    if "driver-torque" in names:
        effects = replace(effects, driver=_draw_driver(rng["driver-torque"], duration_s))
    if "curves" in names:
        effects = replace(effects, curves=_draw_curves(rng["curves"], duration_s))
    if "eps" in names:
        r = rng["eps"]
        gain = 16.0  # Gm K of the paper: an assist ratio of 1-3 times the driver's torque
        effects = replace(
            effects,
            eps=Eps(
                damping_a_per_rad_s=r.uniform(0.05, 0.15),
                assist_a_per_nm=r.uniform(1.0, 3.0) / gain,
                dither_rms_a=r.uniform(0.08, 0.15),
                dither_band_hz=(0.5, 8.0),
                sensor_noise_rad_s=r.uniform(0.005, 0.02),
            ),
        )
    if "roughness" in names:
        r = rng["roughness"]
        effects = replace(
            effects, roughness=Roughness(rms_nm=r.uniform(1.0, 4.0), bandwidth_hz=r.uniform(20, 60))
        )
    if "sensors" in names:
        effects = replace(effects, sensors=_draw_sensors(rng["sensors"], duration_s))
    return effects


def _draw_speed(r: np.random.Generator, duration_s: float) -> SpeedProfile:
    v = r.uniform(10.0, 20.0)
    start = v
    phases = []
    t = 0.0
    cruise = bool(r.integers(2))
    while t < duration_s:
        length = r.uniform(3.0, 6.0)
        acc = 0.0
        if not cruise:
            acc = r.uniform(0.3, 1.0) * (1 if r.integers(2) else -1)
            end_v = v + acc * length
            if not 8.0 <= end_v <= 30.0:  # noqa: PLR2004 - the stated speed range
                acc = -acc
        phases.append(SpeedPhase(t, acc))
        v += acc * length
        t += length
        cruise = not cruise
    return SpeedProfile(start, tuple(phases))


def _draw_driver(r: np.random.Generator, duration_s: float) -> DriverTorque:
    intervals = []
    t = r.uniform(0.0, 3.0)
    while t < duration_s:
        length = r.uniform(2.0, 6.0)
        intervals.append((t, t + length))
        t += length + r.uniform(2.0, 6.0)
    return DriverTorque(
        rms_nm=r.uniform(0.1, 0.3), bandwidth_hz=r.uniform(0.3, 0.8), hands_on=tuple(intervals)
    )


def _draw_curves(r: np.random.Generator, duration_s: float) -> Curves:
    curves = []
    t = r.uniform(4.0, 8.0)
    while True:
        ramp, hold = r.uniform(1.0, 2.0), r.uniform(2.0, 4.0)
        if t + 2 * ramp + hold > duration_s:
            break
        curves.append(Curve(t, ramp, hold, r.uniform(0.15, 0.45), 1.0 if r.integers(2) else -1.0))
        t += 2 * ramp + hold + r.uniform(6.0, 10.0)
    return Curves(tuple(curves))


def _draw_sensors(r: np.random.Generator, duration_s: float) -> SensorFaults:
    names = ("steer_current", "steer_speed", "wheel_current", "wheel_speed")
    dropouts = []
    for subsystem in ("steering", "wheel"):
        length = r.uniform(0.3, 0.8)
        if duration_s > 4 * length:
            dropouts.append((subsystem, r.uniform(0.2, 0.8) * duration_s, length))
    return SensorFaults(
        steer_speed_lsb_rad_s=r.uniform(0.002, 0.008),
        steer_current_lsb_a=r.uniform(0.005, 0.02),
        wheel_current_lsb_a=r.uniform(0.05, 0.2),
        wheel_speed_lsb_rad_s=2 * math.pi / 60,
        latency_s=tuple((n, float(r.uniform(0.0, 0.005))) for n in names),
        steer_rate_hz=100.0,
        drop_probability=r.uniform(0.002, 0.01),
        dropouts=tuple(dropouts),
        steer_torque_lsb_nm=r.uniform(0.005, 0.02),  # drawn last: the others' draws unchanged
    )


def check_effects(effects: RealisticEffects, *, duration_s: float) -> None:
    """Raise `UsageError` for effect settings that cannot be simulated."""
    if effects.speed is not None:
        t = np.linspace(0.0, duration_s, 1001)
        slowest = float(np.min(effects.speed.speed(t)))
        if slowest < 2.0:  # noqa: PLR2004 - the tire models need rolling
            raise UsageError(
                f"speed profile falls to {slowest:.3g} m/s; keep it above 2 m/s (the tire "
                "models divide by vx)"
            )
    if effects.sensors is not None and not 0 <= effects.sensors.drop_probability < 0.5:  # noqa: PLR2004
        raise UsageError(
            f"drop probability {effects.sensors.drop_probability!r} must be in [0, 0.5)"
        )
