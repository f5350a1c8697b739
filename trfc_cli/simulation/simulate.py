"""A whole simulated drive: excitation, both models, sensors with their own clocks and noise.

Random draws come from independent streams spawned from one seed, in a fixed order, so a
seed reproduces the same log bit for bit and changing one sensor's settings does not change
the noise of another.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from trfc import defaults
from trfc.errors import UsageError
from trfc.parsers.signals import CANONICAL_SIGNALS
from trfc.simulation.excitation import band_limited_noise
from trfc.simulation.integrate import Segment, simulate_piecewise
from trfc.simulation.models import LinearModel, steering_model, wheel_model
from trfc.simulation.scenarios import MuStep
from trfc.simulation.vehicle import VehicleParameters

FloatArray = NDArray[np.float64]

_STREAMS = (
    "steer_excitation",
    "wheel_excitation",
    "steer_current",
    "steer_speed",
    "wheel_current",
    "wheel_speed",
    "speed",
    "yaw_rate",
    "mu_ref",
)
"""One random stream per consumer, spawned in this order from the seed."""


@dataclass(frozen=True)
class SensorSettings:
    """Sampling and noise of the simulated sensors."""

    steer_rate_hz: float = defaults.STEER_RATE_HZ
    """Sample rate of assist-motor current and column speed [Hz]."""
    wheel_rate_hz: float = defaults.WHEEL_RATE_HZ
    """Sample rate of in-wheel-motor current and wheel speed [Hz]."""
    vehicle_rate_hz: float = defaults.VEHICLE_RATE_HZ
    """Sample rate of vehicle speed, yaw rate and the friction reference [Hz]."""
    jitter: float = defaults.JITTER
    """Standard deviation of each timestamp's offset from its nominal instant [sample periods]."""
    output_noise: float = defaults.OUTPUT_NOISE
    """Speed-sensor noise: standard deviation relative to the noise-free signal's [1]."""
    current_noise: float = defaults.CURRENT_NOISE
    """Current-sensor noise: standard deviation relative to the true current's [1]."""
    common_clock_hz: float | None = None
    """If set, every signal is sampled on this one clock (a measurement-system raster) [Hz]."""


@dataclass(frozen=True)
class ExcitationSettings:
    """Motor currents commanded during the drive (band-limited white noise plus a mean)."""

    steer_rms_a: float = 0.3
    """RMS of the assist-motor current [A] (hands-off straight driving: zero mean)."""
    steer_bandwidth_hz: float = 10.0
    """Bandwidth of the assist-motor current [Hz]."""
    wheel_mean_a: float = 20.0
    """Constant in-wheel-motor current holding the cruise speed [A]."""
    wheel_rms_a: float = 10.0
    """RMS of the in-wheel-motor current's random part [A]."""
    wheel_bandwidth_hz: float = 60.0
    """Bandwidth of the in-wheel-motor current's random part [Hz]."""


@dataclass(frozen=True)
class SimulationSettings:
    """Everything a simulated drive depends on, besides the vehicle."""

    profile: tuple[MuStep, ...]
    """Friction steps, the first at 0 s."""
    duration_s: float
    """Length of the drive [s]."""
    speed_mps: float = defaults.SPEED_MPS
    """Constant vehicle speed vx [m/s]."""
    seed: int = 0
    """Seed of every random draw."""
    sensors: SensorSettings = SensorSettings()
    """Sensor clocks and noise."""
    excitation: ExcitationSettings = ExcitationSettings()
    """Motor-current excitation."""
    grid_rate_hz: float = 20000.0
    """Rate of the zero-order-hold input grid the models are integrated on [Hz]."""

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form for log metadata."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SampledSignal:
    """One sensor's samples, in the canonical name and unit."""

    name: str
    """Canonical signal name (docs/contracts.md)."""
    unit: str
    """SI unit of `values`."""
    time_s: FloatArray
    """Sample instants from the start of the drive [s], increasing."""
    values: FloatArray
    """Measured values [unit]."""


@dataclass(frozen=True)
class SegmentTruth:
    """The true models during one constant-friction stretch."""

    start_s: float
    """Start of the segment [s]."""
    end_s: float
    """End of the segment [s]."""
    mu: float
    """Friction coefficient [1]."""
    f0_steer_hz: float
    """Steering natural frequency, eq. 23 [Hz]."""
    zeta_steer: float
    """Steering damping ratio [1]."""
    frf_peak_steer_hz: float
    """Frequency of the largest column-speed/current ratio [Hz]."""
    f0_wheel_hz: float
    """In-wheel-motor natural frequency [Hz]."""
    zeta_wheel: float
    """In-wheel-motor damping ratio [1]."""
    frf_peak_wheel_hz: float
    """Frequency of the largest wheel-speed/current ratio [Hz]."""


@dataclass(frozen=True)
class SimulatedDrive:
    """A simulated drive log with its ground truth."""

    vehicle: VehicleParameters
    """Vehicle parameters used."""
    settings: SimulationSettings
    """Settings used."""
    signals: dict[str, SampledSignal]
    """Sensor signals by canonical name."""
    segments: tuple[SegmentTruth, ...]
    """True friction and natural frequencies per segment."""


STEER_BAND_HZ = (0.1, 10.0)
"""Where the steering FRF peak is searched for the truth record [Hz]."""
WHEEL_BAND_HZ = (1.0, 100.0)
"""Where the wheel FRF peak is searched for the truth record [Hz]."""


def simulate_drive(vehicle: VehicleParameters, settings: SimulationSettings) -> SimulatedDrive:
    """Simulate one drive.

    Raises:
        ParameterError: the models are unstable for some μ of the profile.
        UsageError: the settings are inconsistent (profile beyond the duration, bad rates).
    """
    _check_settings(settings)
    h = 1.0 / settings.grid_rate_hz
    n_steps = round(settings.duration_s * settings.grid_rate_hz)
    rngs = dict(
        zip(
            _STREAMS,
            (np.random.default_rng(s) for s in np.random.SeedSequence(settings.seed).spawn(9)),
            strict=True,
        )
    )
    vx = settings.speed_mps
    steps = [s for s in settings.profile if s.start_s < settings.duration_s]
    first_steps = [round(s.start_s * settings.grid_rate_hz) for s in steps]
    steer_models = [steering_model(vehicle.steering, mu=s.mu, speed_mps=vx) for s in steps]
    wheel_models = [wheel_model(vehicle.wheel, mu=s.mu, speed_mps=vx) for s in steps]

    exc = settings.excitation
    steer_u = band_limited_noise(
        rngs["steer_excitation"],
        n_steps=n_steps,
        step_s=h,
        bandwidth_hz=exc.steer_bandwidth_hz,
        rms=exc.steer_rms_a,
    )
    wheel_u = exc.wheel_mean_a + band_limited_noise(
        rngs["wheel_excitation"],
        n_steps=n_steps,
        step_s=h,
        bandwidth_hz=exc.wheel_bandwidth_hz,
        rms=exc.wheel_rms_a,
    )
    clocks = _sensor_clocks(settings, rngs)

    steer_out = _run(steer_models, first_steps, steer_u[:, None], h=h, times=clocks["steer_speed"])
    wheel_inputs = np.column_stack([wheel_u, np.ones(n_steps)])
    wheel_x0 = _equilibrium(wheel_models[0], np.array([exc.wheel_mean_a, 1.0]))
    wheel_out = _run(
        wheel_models, first_steps, wheel_inputs, h=h, times=clocks["wheel_speed"], x0=wheel_x0
    )

    def held(u: FloatArray, times: FloatArray) -> FloatArray:
        return u[np.minimum((times / h).astype(np.int64), n_steps - 1)]

    sens = settings.sensors
    clean = {
        "steer_current": (held(steer_u, clocks["steer_current"]), sens.current_noise),
        "steer_speed": (steer_out, sens.output_noise),
        "wheel_current": (held(wheel_u, clocks["wheel_current"]), sens.current_noise),
        "wheel_speed": (wheel_out, sens.output_noise),
    }
    signals: dict[str, SampledSignal] = {}
    for name, (values, level) in clean.items():
        noisy = values + level * np.std(values) * rngs[name].standard_normal(values.size)
        signals[name] = _signal(name, clocks[name], noisy)
    t_v = clocks["speed"]
    signals["speed"] = _signal("speed", t_v, vx + 0.02 * rngs["speed"].standard_normal(t_v.size))
    t_y = clocks["yaw_rate"]
    signals["yaw_rate"] = _signal(
        "yaw_rate", t_y, 0.002 * rngs["yaw_rate"].standard_normal(t_y.size)
    )
    t_m = clocks["mu_ref"]
    starts = np.array([s.start_s for s in steps])
    mus = np.array([s.mu for s in steps])
    signals["mu_ref"] = _signal("mu_ref", t_m, mus[np.searchsorted(starts, t_m, side="right") - 1])

    ends = [s.start_s for s in steps[1:]] + [settings.duration_s]
    truth = tuple(
        SegmentTruth(
            start_s=s.start_s,
            end_s=end,
            mu=s.mu,
            f0_steer_hz=sm.natural_frequency_hz,
            zeta_steer=sm.damping_ratio,
            frf_peak_steer_hz=sm.frf_peak_hz(*STEER_BAND_HZ),
            f0_wheel_hz=wm.natural_frequency_hz,
            zeta_wheel=wm.damping_ratio,
            frf_peak_wheel_hz=wm.frf_peak_hz(*WHEEL_BAND_HZ),
        )
        for s, end, sm, wm in zip(steps, ends, steer_models, wheel_models, strict=True)
    )
    return SimulatedDrive(vehicle=vehicle, settings=settings, signals=signals, segments=truth)


def _run(
    models: list[LinearModel],
    first_steps: list[int],
    inputs: FloatArray,
    *,
    h: float,
    times: FloatArray,
    x0: FloatArray | None = None,
) -> FloatArray:
    segments = [
        Segment(first_step=k, a=m.a, b=m.b) for m, k in zip(models, first_steps, strict=True)
    ]
    start = np.zeros(models[0].a.shape[0]) if x0 is None else x0
    states, _ = simulate_piecewise(segments, inputs, step_s=h, x0=start, sample_times_s=times)
    return np.asarray(states @ models[0].c[0])


def _equilibrium(model: LinearModel, u: FloatArray) -> FloatArray:
    """State at rest under the constant input `u`: A x + B u = 0."""
    return np.asarray(np.linalg.solve(model.a, -model.b @ u))


def _sensor_clocks(
    settings: SimulationSettings, rngs: dict[str, np.random.Generator]
) -> dict[str, FloatArray]:
    sens = settings.sensors
    rates = {
        "steer_current": sens.steer_rate_hz,
        "steer_speed": sens.steer_rate_hz,
        "wheel_current": sens.wheel_rate_hz,
        "wheel_speed": sens.wheel_rate_hz,
        "speed": sens.vehicle_rate_hz,
        "yaw_rate": sens.vehicle_rate_hz,
        "mu_ref": sens.vehicle_rate_hz,
    }
    if sens.common_clock_hz is not None:
        rate = sens.common_clock_hz
        times = _jittered_clock(rngs["mu_ref"], rate, settings.duration_s, sens.jitter)
        return dict.fromkeys(rates, times)
    return {
        name: _jittered_clock(rngs[name], rate, settings.duration_s, sens.jitter)
        for name, rate in rates.items()
    }


def _jittered_clock(
    rng: np.random.Generator, rate_hz: float, duration_s: float, jitter: float
) -> FloatArray:
    """Nominal instants k / rate with a random phase and Gaussian jitter, kept increasing."""
    period = 1.0 / rate_hz
    phase = rng.uniform(0.0, 0.5) * period
    n = math.floor((duration_s - phase) * rate_hz)
    offsets = np.clip(jitter * rng.standard_normal(n), -0.45, 0.45) * period
    times = phase + np.arange(n) * period + offsets
    return np.asarray(times[(times >= 0) & (times < duration_s)])


def _signal(name: str, time_s: FloatArray, values: FloatArray) -> SampledSignal:
    return SampledSignal(
        name=name, unit=CANONICAL_SIGNALS[name].unit, time_s=time_s, values=np.asarray(values)
    )


def _check_settings(settings: SimulationSettings) -> None:
    if not (math.isfinite(settings.duration_s) and settings.duration_s > 0):
        raise UsageError(f"duration {settings.duration_s!r} s must be positive")
    sens = settings.sensors
    rates = {
        "steering rate": sens.steer_rate_hz,
        "wheel rate": sens.wheel_rate_hz,
        "vehicle rate": sens.vehicle_rate_hz,
    }
    if sens.common_clock_hz is not None:
        rates["common clock"] = sens.common_clock_hz
    for label, rate in rates.items():
        if not (math.isfinite(rate) and 0 < rate <= settings.grid_rate_hz / 4):
            raise UsageError(
                f"{label} {rate!r} Hz must be positive and at most {settings.grid_rate_hz / 4:g} Hz"
            )
        if rate * settings.duration_s < 2:  # noqa: PLR2004 - a signal needs two samples
            raise UsageError(f"{label} {rate:g} Hz gives fewer than 2 samples in the drive")
    if not 0 <= sens.jitter <= 0.45:  # noqa: PLR2004 - keeps timestamps increasing
        raise UsageError(f"jitter {sens.jitter!r} must be between 0 and 0.45 sample periods")
    for label, level in (
        ("output noise", sens.output_noise),
        ("current noise", sens.current_noise),
    ):
        if not (math.isfinite(level) and level >= 0):
            raise UsageError(f"{label} {level!r} must be zero or positive")
    if settings.profile[0].start_s != 0:
        raise UsageError("the friction profile needs a step at 0 s")
