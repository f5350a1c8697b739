"""Identification settings per subsystem: signals, search band, clocks, windows, thresholds.

The defaults come from the identification benchmark (benchmarks/bench_identify.py): a 2 s
steering window and a 0.25 s wheel window meet the accuracy targets at 10 % output noise
with the shortest delay after a friction step.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from trfc.errors import UsageError

ACCELERATION_SPAN_S = 1.0
"""The speed slope is fitted over the window or this much before its end, the longer [s]."""
STRAIGHT_REFERENCE_S = 20.0
"""Span of the running median that is the straight-ahead steering angle [s]."""
CURVE_SMOOTHING_S = 0.2
"""Moving average of the curve signals before they are compared with the limits [s]."""
ACCELERATION_CHANGE_SPAN_S = 0.5
"""The speed slopes compared on either side of a sample, each fitted over this long [s]
(`max_acceleration_change_mps2`): at 0.02 m/s speed noise and 100 Hz their difference
scatters by 0.03 m/s²."""


@dataclass(frozen=True)
class SubsystemSettings:
    """How one subsystem's natural frequency is identified."""

    name: str
    """``steering`` or ``wheel``."""
    input_signal: str
    """Canonical name of the motor current [A]."""
    output_signal: str
    """Canonical name of the speed [rad/s]."""
    band_hz: tuple[float, float]
    """Where the friction mode is searched [Hz]."""
    rate_hz: float
    """Uniform analysis clock [Hz]."""
    window_s: float
    """Window length [s]; each estimate uses the window that ends at its time."""
    hop_s: float
    """Time between estimates [s]."""
    arx_rate_hz: float
    """Clock of the ARX fit after anti-alias decimation [Hz] (about 10x the mode)."""
    arx_orders: tuple[int, ...] = (2, 3, 4, 5, 6)
    """ARX orders na (nb = na + 1) the information criterion chooses from."""
    arx_order: int | None = None
    """Fixed ARX order instead of the criterion's choice."""
    ct_prefilter_hz: float = 2.0
    """Corner of the continuous-time fit's state-variable prefilter (ωc/2π) [Hz]."""
    ct_trend: bool = False
    """Fit a linear trend per window beside the constant (continuous-time fit): it takes
    what slow unmeasured inputs put into the filtered equation. On for the wheel, whose
    speed the vehicle speed drives through the slip (R Cx / (J σx) · F vx in the filtered
    equation: a ramp while accelerating; without it the wheel fit fails then). Off for the
    steering, which vx does not drive: there it costs precision (bench: f0 scatter 0.6 →
    1.0 % light damping, 2.4 → 3.8 % paper at μ 0.2) for nothing."""
    ct_zero_dc: bool = False
    """Fit no F u terms (b0 = 0, and g0 = 0 for a second input): the speed responds to the
    inputs' derivatives only, exact for the steering column (`ct.model_columns`)."""
    welch_segments: int = 3
    """Half-overlapping Welch segments per window (Δf = (segments + 1) / (2 · window))."""
    min_coherence: float = 0.5
    """Mean coherence over the band below which a spectral estimate is refused [1]."""
    min_excitation_a: float = 0.01
    """Input standard deviation in a window below which it is refused [A]."""
    min_relative_excitation: float = 0.2
    """Input standard deviation below this fraction of the log's median is refused [1]."""
    max_yaw_rate: float = 0.1
    """Largest |yaw rate| of straight driving [rad/s] (when the log has yaw_rate)."""
    max_acceleration_mps2: float = 1.25
    """Largest |longitudinal acceleration| (speed slope over the window, at least
    `ACCELERATION_SPAN_S` long) of steady driving [m/s²] (when the log has speed): beyond it
    drive torque moves the tire off its linear range. The trend regressor (`ct_trend`)
    handles slower acceleration; 1.25 leaves room for the slope's noise above the paper's
    ≤ 1 m/s²."""
    max_acceleration_change_mps2: float = math.inf
    """Largest change of the longitudinal acceleration inside a window [m/s²], when the log
    has speed: the difference of the speed slopes
    fitted over `ACCELERATION_CHANGE_SPAN_S` before and after each sample, at its local
    largest (the moment the acceleration changes). The vehicle speed drives the wheel
    speed through the slip, a linear trend regressor (`ct_trend`) takes a constant
    acceleration but not a kink inside the window: a change of 1 m/s² there read the
    27 Hz wheel mode 30 % low, 0.5 m/s² 16 %, 0.3 m/s² 4 % (flag SPEED_NOT_STEADY; inf: no
    gate). The change point is found with the speed up to `ACCELERATION_CHANGE_SPAN_S` after
    it (offline). 0.2 for the wheel, 7 times the slopes' scatter, refuses the 0.25 s of
    windows holding a change; off for the steering, which the vehicle speed does not drive."""
    max_lateral_acceleration_mps2: float = 0.3
    """Largest |lateral acceleration| of straight driving [m/s²], from lateral_acceleration,
    else yaw_rate × speed: beyond it (brush model, utilisation 0.15 on snow) the aligning
    stiffness has lost 30 %, a μ error of 0.06 on snow (flag IN_CURVE). The wheel's slip
    stiffness falls as (1 - u)^(2/3) there, a μ error of about -(2/3) |ay| / g at any μ
    (-0.02 at the limit). The wheel stays refused beyond it, as the steering: a correction
    by ay and the current μ would hold for the brush model's shape only (a tire with an
    elliptic friction limit, (1 - u²)^(1/2), corrected so reads 0.8 as 0.92 at u = 0.26 and
    0.97 at u = 0.45), and accepting the wheel up to a larger |ay| would not reach the held
    part of a curve (u ≥ 0.15: ≥ 1.2 m/s² at μ 0.8), where a step inside it waits."""
    max_steering_angle_rad: float = 0.1
    """Largest |steering_angle| (column) from its median over `STRAIGHT_REFERENCE_S` of
    straight driving [rad] (flag IN_CURVE; when the log has steering_angle)."""
    max_steering_rate_rad_s: float = math.inf
    """Largest |rate| of the steering_angle (column) of straight driving [rad/s]: the
    angle's slope over `CURVE_SMOOTHING_S` after its moving average over as long (centred),
    when the log has steering_angle (flag IN_CURVE; inf: no gate). Steering into or out of a
    curve moves the column by the driver's hands, a displacement the current does not
    drive: its speed steps by the steering rate, which the column model does not explain,
    long before |ay| reaches its limit (bench_realistic paper seed 117: a rate of 0.15
    rad/s from the curve's first 0.1 s read the steering mode 7-12 % high at |ay| ≤ 0.23
    m/s², lateral μ 0.57-0.63 for 0.5). 0.03 for the steering: 10 times the rate's scatter
    on the straight (0.003 rad/s at 0.002 rad angle noise and 100 Hz) and where that
    drive's bias falls to 2-3 % (the curve's steering rate scaled to 0.015-0.04 rad/s);
    off for the wheel, which the column does not drive."""
    max_latency_s: float = 0.0
    """Largest relative latency of speed against current searched for per log [s]
    (`latency.estimate_delay`); 0 turns the search off. On for the wheel (10 ms), where 5 ms
    is 49° at 27 Hz and 2-3 % of f0, and for the steering (10 ms), where 1.4 ms moves the
    over-damped snow mode by 5 %: there the search needs the driver's torque as a second
    input and the median misfit (bench_realistic, all effects, 3 vehicles × 3 seeds:
    lateral RMSE 0.048 without, 0.033 with; before the torque input it cost more than it
    gained, 0.049 without, 0.063 with)."""
    torque_signal: str | None = None
    """Canonical name of a measured torque on the same inertia [N m], a second input of the
    ct fit where the log has it (the steering's torsion-bar torque `steer_torque`: the
    driver's hands, which the EPS assists; `ct` module). None: single input."""
    max_hands_on_torque_nm: float = math.inf
    """Largest standard deviation of `torque_signal` in a window [N m] beyond which it is
    refused as HANDS_ON (when the log has it); inf: no gate. The alternative to the second
    input, kept for comparison (bench_realistic --compare): the gate loses every window the
    driver touches."""
    min_speed_mps: float = 2.0
    """Slowest vehicle speed at which the tire models hold [m/s]."""
    rls_memory_s: float = 1.0
    """Time constant of the recursive fit's exponential forgetting [s]."""

    @property
    def rls_forgetting(self) -> float:
        """Forgetting factor λ per sample of the analysis clock, exp(-1 / (memory · rate))."""
        return math.exp(-1.0 / (self.rls_memory_s * self.rate_hz))

    def with_changes(self, **changes: Any) -> SubsystemSettings:  # noqa: ANN401 - dataclass fields
        """A copy with `changes`, checked.

        Raises:
            UsageError: a value is out of range.
        """
        new = dataclasses.replace(self, **changes)
        new.check()
        return new

    def check(self) -> None:
        """Raise `UsageError` for settings that cannot work."""
        lo, hi = self.band_hz
        label = f"{self.name}:"
        if not (0 < lo < hi):
            raise UsageError(f"{label} band {self.band_hz} Hz must be 0 < low < high")
        if hi >= self.rate_hz / 2:
            raise UsageError(
                f"{label} band top {hi:g} Hz must be below half the analysis rate "
                f"{self.rate_hz:g} Hz"
            )
        if hi >= self.arx_rate_hz / 2:
            raise UsageError(
                f"{label} band top {hi:g} Hz must be below half the ARX rate "
                f"{self.arx_rate_hz:g} Hz"
            )
        if not (math.isfinite(self.window_s) and self.window_s * lo >= 0.25):  # noqa: PLR2004
            raise UsageError(
                f"{label} window {self.window_s:g} s is too short for a band starting at {lo:g} Hz "
                f"(needs at least a quarter period: {0.25 / lo:g} s)"
            )
        if not (0 < self.hop_s <= self.window_s):
            raise UsageError(f"{label} hop {self.hop_s:g} s must be in (0, window]")
        if self.arx_order is not None and self.arx_order < 2:  # noqa: PLR2004
            raise UsageError(f"{label} ARX order {self.arx_order} must be at least 2")
        if not (math.isfinite(self.rls_memory_s) and self.rls_memory_s * self.rate_hz >= 10):  # noqa: PLR2004
            raise UsageError(
                f"{label} RLS memory {self.rls_memory_s:g} s must span at least 10 samples"
            )


STEERING = SubsystemSettings(
    name="steering",
    input_signal="steer_current",
    output_signal="steer_speed",
    band_hz=(0.3, 5.0),
    rate_hz=50.0,
    window_s=2.0,
    hop_s=0.05,
    arx_rate_hz=25.0,
    ct_prefilter_hz=2.0,
    torque_signal="steer_torque",
    max_latency_s=0.01,
    max_steering_rate_rad_s=0.03,
)
"""Steering: 1-3 Hz mode, robust but slow."""

WHEEL = SubsystemSettings(
    name="wheel",
    input_signal="wheel_current",
    output_signal="wheel_speed",
    band_hz=(5.0, 50.0),
    rate_hz=250.0,
    window_s=0.25,
    hop_s=0.05,
    arx_rate_hz=125.0,
    ct_prefilter_hz=20.0,
    ct_trend=True,
    max_acceleration_change_mps2=0.2,
    max_latency_s=0.01,
    min_excitation_a=0.1,
    rls_memory_s=0.25,
)
"""In-wheel motor: 10-30 Hz mode, fast but noisy."""
