"""Natural frequencies of both subsystems from a log: clocks, windows, validity, methods.

For each subsystem whose current and speed are in the log: resample both onto the
subsystem's analysis clock, cut windows ending at the shared estimate times, flag windows
that cannot be trusted (gaps, too little excitation, cornering, changing speed), and run
the requested methods on the same windows.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.errors import UsageError
from trfc.identification.methods import ESTIMATORS
from trfc.identification.modes import Flag, FlagArray, ModeTrack
from trfc.identification.settings import STEERING, WHEEL, SubsystemSettings
from trfc.identification.spectral import WindowSpectra
from trfc.identification.windows import Windows, estimate_times, make_windows
from trfc.parsers.resample import Gap, to_uniform_clock
from trfc.parsers.series import LogData, TimeSeries

FloatArray = NDArray[np.float64]
ALL_METHODS = tuple(ESTIMATORS)
"""Every method name (`trfc.defaults.METHODS`)."""


@dataclass(frozen=True)
class SubsystemIdentification:
    """Everything identified for one subsystem."""

    settings: SubsystemSettings
    """Settings used."""
    tracks: dict[str, ModeTrack]
    """Natural-frequency track per method, on the shared estimate times."""
    spectra: WindowSpectra | None
    """Per-window H1 and coherence (when the spectral method ran)."""
    arx_order: int | None
    """ARX order used (when ARX ran)."""
    gaps: tuple[Gap, ...]
    """Gaps in this subsystem's signals."""
    sources: dict[str, str]
    """Where the input and output came from."""
    clock_start_s: float
    """Time of the first sample of the analysis clock [s]."""
    current: FloatArray
    """Motor current on the analysis clock [A] (NaN in gaps)."""
    speed: FloatArray
    """Column or wheel speed on the analysis clock [rad/s] (NaN in gaps)."""


@dataclass(frozen=True)
class Identification:
    """Natural frequencies of a log."""

    time_s: FloatArray
    """Estimate times, shared by all subsystems and methods [s]."""
    subsystems: dict[str, SubsystemIdentification]
    """Identified subsystems by name."""
    missing: dict[str, str]
    """Subsystems that could not be identified, with the reason."""


def identify(
    data: LogData,
    *,
    subsystems: Sequence[SubsystemSettings] = (STEERING, WHEEL),
    methods: Sequence[str] = ALL_METHODS,
    on_step: Callable[[str], None] | None = None,
) -> Identification:
    """Identify the natural frequency of every subsystem the log has signals for.

    Raises:
        UsageError: unknown method, or subsystems with different hops.
        LogFormatError: signals that cannot be put on a clock (too short, no overlap).
    """
    unknown = [m for m in methods if m not in ALL_METHODS]
    if unknown:
        raise UsageError(f"unknown method {unknown[0]!r}; use one of {', '.join(ALL_METHODS)}")
    hops = {s.hop_s for s in subsystems}
    if len(hops) > 1:
        raise UsageError(f"all subsystems need the same hop, got {sorted(hops)} s")
    for s in subsystems:
        s.check()
    present = [
        s for s in subsystems if s.input_signal in data.signals and s.output_signal in data.signals
    ]
    missing = {
        s.name: "no "
        + " or ".join(n for n in (s.input_signal, s.output_signal) if n not in data.signals)
        for s in subsystems
        if s not in present
    }
    if not present:
        return Identification(time_s=np.empty(0), subsystems={}, missing=missing)
    spans = [
        (data.signals[n].time_s[0], data.signals[n].time_s[-1])
        for s in present
        for n in (s.input_signal, s.output_signal)
    ]
    times = estimate_times(min(a for a, _ in spans), max(b for _, b in spans), hops.pop())
    out = {}
    for s in present:
        if on_step:
            on_step(s.name)
        out[s.name] = _identify_subsystem(data, s, times, methods)
    return Identification(time_s=times, subsystems=out, missing=missing)


def _identify_subsystem(
    data: LogData, settings: SubsystemSettings, times: FloatArray, methods: Sequence[str]
) -> SubsystemIdentification:
    u_series, y_series = data.signals[settings.input_signal], data.signals[settings.output_signal]
    clock = to_uniform_clock([u_series, y_series], settings.rate_hz)
    u, y = clock.values[settings.input_signal], clock.values[settings.output_signal]
    windows = make_windows(
        times,
        clock_start_s=clock.start_s,
        rate_hz=settings.rate_hz,
        n_samples=clock.n_samples,
        window_s=settings.window_s,
    )
    flags = _base_flags(u, y, windows, settings=settings, data=data, clock_s=clock.time_s)
    tracks: dict[str, ModeTrack] = {}
    spectra = None
    order = None
    for name, estimator in ESTIMATORS.items():  # registry order: the columns' order
        if name in methods:
            run = estimator(u, y, windows, settings, flags, clock_start_s=clock.start_s)
            tracks[name] = run.track
            spectra = run.spectra if run.spectra is not None else spectra
            order = run.arx_order if run.arx_order is not None else order
    return SubsystemIdentification(
        settings=settings,
        tracks=tracks,
        spectra=spectra,
        arx_order=order,
        gaps=clock.gaps,
        sources={"input": u_series.source, "output": y_series.source},
        clock_start_s=clock.start_s,
        current=u,
        speed=y,
    )


def _base_flags(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    *,
    settings: SubsystemSettings,
    data: LogData,
    clock_s: FloatArray,
) -> FlagArray:
    """Flags every method shares."""
    n = windows.end_s.size
    flags = np.zeros(n, dtype=np.int64)
    flags[~windows.covered] |= Flag.NOT_COVERED
    cov = windows.covered
    framed_u = windows.frame(u)
    gap = np.zeros(n, dtype=bool)
    gap[cov] = ~(np.isfinite(framed_u).all(axis=1) & np.isfinite(windows.frame(y)).all(axis=1))
    flags[gap] |= Flag.GAP
    input_std = np.full(n, np.nan)
    input_std[cov] = np.nanstd(framed_u, axis=1)
    good = cov & ~gap
    if good.any():
        threshold = max(
            settings.min_excitation_a,
            settings.min_relative_excitation * float(np.median(input_std[good])),
        )
        flags[good & ~(input_std >= threshold)] |= Flag.LOW_EXCITATION
    yaw = _on_clock(data.signals.get("yaw_rate"), clock_s)
    if yaw is not None:
        worst = np.full(n, np.nan)
        worst[cov] = np.nanmax(np.abs(windows.frame(yaw)), axis=1)
        flags[cov & (worst > settings.max_yaw_rate)] |= Flag.NOT_STRAIGHT
    speed = _on_clock(data.signals.get("speed"), clock_s)
    if speed is not None:
        framed = windows.frame(speed)
        t = (np.arange(windows.length) - (windows.length - 1) / 2) / settings.rate_hz
        mean, slope = np.full(n, np.nan), np.full(n, np.nan)
        mean[cov] = framed.mean(axis=1)
        slope[cov] = (framed - mean[cov, None]) @ t / (t @ t)  # least-squares slope [m/s²]
        unsteady = (mean < settings.min_speed_mps) | (
            np.abs(slope) > settings.max_acceleration_mps2
        )
        flags[cov & unsteady] |= Flag.SPEED_NOT_STEADY
    return flags


def _on_clock(series: TimeSeries | None, clock_s: FloatArray) -> FloatArray | None:
    """A slow gating signal interpolated onto the clock; NaN outside its span."""
    if series is None or series.values.size < 2:  # noqa: PLR2004
        return None
    return np.interp(clock_s, series.time_s, series.values, left=np.nan, right=np.nan)
