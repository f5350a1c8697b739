"""Natural frequencies of both subsystems from a log: clocks, windows, validity, methods.

For each subsystem whose current and speed are in the log: resample both onto the
subsystem's analysis clock, cut windows ending at the shared estimate times, flag windows
that cannot be trusted (gaps, too little excitation, cornering, changing speed), and run
the requested methods on the same windows.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray
from trfc.errors import LogFormatError, UsageError
from trfc.identification.ct import SETTLING_TIME_CONSTANTS
from trfc.identification.latency import estimate_delay, shifted
from trfc.identification.methods import ESTIMATORS, MethodRun
from trfc.identification.modes import Flag, FlagArray, ModeTrack
from trfc.identification.rolling import centred_max, centred_mean, trailing_median
from trfc.identification.sanity import direction_problem, sample_rate_problem
from trfc.identification.settings import (
    ACCELERATION_CHANGE_SPAN_S,
    ACCELERATION_SPAN_S,
    CURVE_SMOOTHING_S,
    STEERING,
    STRAIGHT_REFERENCE_S,
    WHEEL,
    SubsystemSettings,
)
from trfc.identification.spectral import SpectralChunk, WindowSpectra, spectral_track
from trfc.identification.windows import (
    PrefixStream,
    Windows,
    estimate_times,
    make_windows,
)
from trfc.parsers.clock_blocks import Clocked
from trfc.parsers.resample import Gap, UniformSignals, to_uniform_clock
from trfc.parsers.series import LogData, TimeSeries

FloatArray = NDArray[np.float64]
ALL_METHODS = tuple(ESTIMATORS)
"""Every method name (`trfc.defaults.METHODS`)."""
ESTIMATES_PER_LOGGED = 100
"""At most this many estimate times per logged sample of the longest signal: more means
the stamps span far more time than the samples cover."""
ESTIMATES_SLACK = 100_000
"""Estimate times always allowed (short logs)."""
T = TypeVar("T")


@dataclass(frozen=True)
class Gates:
    """What the shared validity gates compared, per estimate time (NaN where not measured)."""

    input_std_a: FloatArray
    """Motor-current standard deviation in the window [A] (LOW_EXCITATION below threshold)."""
    excitation_threshold_a: float
    """The LOW_EXCITATION threshold of this log: the larger of the absolute floor and the
    relative one times the median input standard deviation [A]."""
    yaw_rate_max: FloatArray | None
    """Largest |yaw rate| in the window [rad/s] (NOT_STRAIGHT above the setting)."""
    speed_mean_mps: FloatArray | None
    """Mean vehicle speed in the window [m/s] (SPEED_NOT_STEADY below the setting)."""
    acceleration_mps2: FloatArray | None
    """Least-squares slope of the vehicle speed over the window, or over
    `ACCELERATION_SPAN_S` when that is longer [m/s²] (SPEED_NOT_STEADY above the setting)."""
    turning: NDArray[np.bool_] | None = None
    """Per sample of the analysis clock, True where the vehicle corners (IN_CURVE's signals)
    or its yaw rate is past NOT_STRAIGHT's limit: where a fit that restarts (after a
    friction step) must not take data from. None when the log has no such signal."""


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
    input_delay_s: float = 0.0
    """How much later the current's timestamps were moved to align it with the speed [s]
    (the loggers' relative latency, `latency.estimate_delay`)."""
    gates: Gates | None = None
    """The values the shared validity gates compared."""
    torque: FloatArray | None = None
    """The second input (`SubsystemSettings.torque_signal`) on the analysis clock [N m],
    None where the log has none."""


@dataclass(frozen=True)
class Identification:
    """Natural frequencies of a log."""

    time_s: FloatArray
    """Estimate times, shared by all subsystems and methods [s]."""
    subsystems: dict[str, SubsystemIdentification]
    """Identified subsystems by name."""
    missing: dict[str, str]
    """Subsystems that could not be identified, with the reason."""
    warnings: tuple[str, ...] = ()
    """What the sanity gates refused, and why (`sanity`)."""


def identify(
    data: LogData,
    *,
    subsystems: Sequence[SubsystemSettings] = (STEERING, WHEEL),
    methods: Sequence[str] = ALL_METHODS,
    on_step: Callable[[str], None] | None = None,
    workers: int | None = None,
    clocked: Mapping[str, Clocked] | None = None,
    ahead: Mapping[str, Sequence[SpectralChunk]] | None = None,
) -> Identification:
    """Identify the natural frequency of every subsystem the log has signals for.

    Subsystems, then their methods, run side by side on `workers` threads (default: one
    per core; see `parallel`); the results do not depend on it.

    `clocked` holds, per subsystem, its signals already on its analysis clock (a long log
    read block by block, `pipeline.blocks`): they are used instead of resampling `data`'s
    signals, which then hold only the first samples of each (for the sample-rate gate).
    `ahead` holds, per subsystem, the spectral method's window chunks made while that clock
    was read (`overlap.Ahead`); `spectral_track` checks each is the final windows' and
    computes anew what is not, so the results do not depend on it.

    Raises:
        UsageError: unknown method, or subsystems with different hops.
        LogFormatError: the signals span far more time than their samples cover. Signals of
            one subsystem that cannot be put on a clock (too few finite samples, no overlap)
            make it missing, with the reason.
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
    clocked = clocked or {}
    ahead = ahead or {}
    hop = hops.pop()
    first, last = _check_spans(data, present, hop, clocked)
    times = estimate_times(first, last, hop)
    runs_in_order = [name for name in ESTIMATORS if name in methods]  # the columns' order
    warnings: list[str] = []
    out = {}
    with parallel(workers) as pool:
        preparing = [
            (s, pool.submit(_prepare, data, s, times, clocked.get(s.name))) for s in present
        ]
        prepared = []
        runs: dict[tuple[str, str], Future[MethodRun]] = {}
        for s, future in preparing:
            try:
                prepared.append(future.result())
            except LogFormatError as err:  # this subsystem's signals cannot be used; others may
                missing[s.name] = str(err)
                warnings.append(f"{s.name}: not identified: {err}")
                continue
            # its methods start while the other subsystems are still being prepared
            p = prepared[-1]
            runs |= {
                (s.name, name): pool.submit(_run, p, name, ahead.get(s.name, ()))
                for name in runs_in_order
            }
        for p in prepared:
            if on_step:
                on_step(p.settings.name)
            results = {name: runs[(p.settings.name, name)].result() for name in runs_in_order}
            warnings.extend(p.warnings)
            out[p.settings.name] = _assemble(p, results, warnings)
    missing = {s.name: missing[s.name] for s in subsystems if s.name in missing}
    return Identification(time_s=times, subsystems=out, missing=missing, warnings=tuple(warnings))


def _check_spans(
    data: LogData,
    present: Sequence[SubsystemSettings],
    hop: float,
    clocked: Mapping[str, Clocked],
) -> tuple[float, float]:
    """The span of the signals used [s], checked against their sample count.

    Raises:
        LogFormatError: the signals span far more time than their samples cover.
    """

    def extent(s: SubsystemSettings, n: str) -> tuple[float, float, int]:
        if s.name in clocked:
            return clocked[s.name].extents[n]
        t = data.signals[n].time_s
        return float(t[0]), float(t[-1]), t.size

    spans = [extent(s, n) for s in present for n in (s.input_signal, s.output_signal)]
    first, last = min(a for a, _, _ in spans), max(b for _, b, _ in spans)
    logged = max(size for _, _, size in spans)
    if (last - first) / hop > ESTIMATES_PER_LOGGED * logged + ESTIMATES_SLACK:
        raise LogFormatError(
            f"{data.name}: the signals span {first:.6g}-{last:.6g} s with {logged} samples "
            f"at most: the timestamps are implausible for the sample count (signals stamped by "
            "different clocks, or a far-off stamp?)"
        )
    return first, last


@contextlib.contextmanager
def parallel(workers: int | None) -> Iterator[Executor]:
    """A pool for independent work, with BLAS held to one thread meanwhile.

    The work is many small matrices (window solves, ARX fits, segment FFTs), where
    OpenBLAS's own threads contend with the caller instead of helping; the cores are used
    by running subsystems and methods side by side (numpy and scipy release the GIL).
    `workers` defaults to the number of cores; 1 runs everything in the calling thread.
    """
    from threadpoolctl import threadpool_limits  # noqa: PLC0415 - only when identifying

    count = workers if workers is not None else (os.cpu_count() or 1)
    with threadpool_limits(limits=1, user_api="blas"):
        if count <= 1:
            yield _Serial()
        else:
            with ThreadPoolExecutor(max_workers=count, thread_name_prefix="trfc") as pool:
                yield pool


class _Serial(Executor):
    """An executor that runs each call at once in the caller's thread."""

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:  # noqa: ANN401
        future: Future[T] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as err:  # noqa: BLE001 - handed to the caller by result()
            future.set_exception(err)
        return future


@dataclass(frozen=True)
class _Prepared:
    """One subsystem on its analysis clock, cut into windows, with the shared flags."""

    settings: SubsystemSettings
    u_series: TimeSeries
    y_series: TimeSeries
    clock: UniformSignals
    windows: Windows
    flags: FlagArray
    warnings: tuple[str, ...]
    """What the sample-rate gate refused (`sanity.sample_rate_problem`)."""
    delay_s: float
    """Latency of the output behind the input, removed before the clock [s] (`latency`)."""
    gates: Gates
    """The values the shared validity gates compared."""

    @property
    def u(self) -> FloatArray:
        return self.clock.values[self.settings.input_signal]

    @property
    def y(self) -> FloatArray:
        return self.clock.values[self.settings.output_signal]

    @property
    def torque(self) -> FloatArray | None:
        return self.clock.values.get(self.settings.torque_signal or "")


def _prepare(
    data: LogData, settings: SubsystemSettings, times: FloatArray, clocked: Clocked | None
) -> _Prepared:
    u_series, y_series = data.signals[settings.input_signal], data.signals[settings.output_signal]
    torque_series = data.signals.get(settings.torque_signal or "")
    if clocked is None:
        delay = estimate_delay(u_series, y_series, settings, torque=torque_series)
        inputs = [shifted(u_series, delay), y_series]
        if torque_series is not None:  # reported with the current by the same controller
            inputs.append(shifted(torque_series, delay))
        clock = to_uniform_clock(inputs, settings.rate_hz)
        clock_s = clock.time_s

        def on_clock(name: str) -> FloatArray | None:
            return _on_clock(data.signals.get(name), clock_s)
    else:
        delay, clock = clocked.delay_s, clocked.clock

        def on_clock(name: str) -> FloatArray | None:
            return clocked.gating.get(name)

    u, y = clock.values[settings.input_signal], clock.values[settings.output_signal]
    windows = make_windows(
        times,
        clock_start_s=clock.start_s,
        rate_hz=settings.rate_hz,
        n_samples=clock.n_samples,
        window_s=settings.window_s,
    )
    flags, gates = _base_flags(u, y, windows, settings=settings, on_clock=on_clock)
    if torque_series is not None and math.isfinite(settings.max_hands_on_torque_nm):
        flags[_hands_on(clock.values[torque_series.name], windows, settings)] |= Flag.HANDS_ON
    rates = clocked.rates if clocked is not None else None
    too_slow = sample_rate_problem(u_series, y_series, settings, rates=rates)
    if too_slow is not None:
        flags |= Flag.LOW_RATE
    warnings = () if too_slow is None else (too_slow,)
    return _Prepared(settings, u_series, y_series, clock, windows, flags, warnings, delay, gates)


def _run(p: _Prepared, name: str, ahead: Sequence[SpectralChunk] = ()) -> MethodRun:
    """One method on a prepared subsystem (the spectral one with the chunks made `ahead`)."""
    if name == "spectral" and ahead:
        track, spectra = spectral_track(p.u, p.y, p.windows, p.settings, p.flags, ahead=ahead)
        return MethodRun(track, spectra=spectra)
    return ESTIMATORS[name](
        p.u, p.y, p.windows, p.settings, p.flags, clock_start_s=p.clock.start_s, torque=p.torque
    )


def _assemble(
    p: _Prepared, results: dict[str, MethodRun], warnings: list[str]
) -> SubsystemIdentification:
    tracks: dict[str, ModeTrack] = {}
    spectra = None
    order = None
    for name, run in results.items():
        tracks[name] = run.track
        spectra = run.spectra if run.spectra is not None else spectra
        order = run.arx_order if run.arx_order is not None else order
    sources = {"input": p.u_series.source, "output": p.y_series.source}
    swapped = direction_problem(p.u, p.y, p.settings, tracks, sources=sources)
    if swapped is not None:
        warnings.append(swapped)
        tracks = {
            name: _refused(track, Flag.IMPLAUSIBLE_DIRECTION) for name, track in tracks.items()
        }
    return SubsystemIdentification(
        settings=p.settings,
        tracks=tracks,
        spectra=spectra,
        arx_order=order,
        gaps=p.clock.gaps,
        sources=sources,
        clock_start_s=p.clock.start_s,
        current=p.u,
        speed=p.y,
        input_delay_s=p.delay_s,
        gates=p.gates,
        torque=p.torque,
    )


def _refused(track: ModeTrack, flag: Flag) -> ModeTrack:
    """`track` with every window refused for `flag`."""
    flags = track.flags | flag
    nan = np.full(flags.size, np.nan)
    return dataclasses.replace(track, f0_hz=nan, f0_std_hz=nan.copy(), zeta=nan.copy(), flags=flags)


def _base_flags(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    *,
    settings: SubsystemSettings,
    on_clock: Callable[[str], FloatArray | None],
) -> tuple[FlagArray, Gates]:
    """Flags every method shares, and the values they compared.

    ``on_clock(name)`` is the gating signal `name` on the clock (None if the log has none).
    """
    n = windows.end_s.size
    flags = np.zeros(n, dtype=np.int64)
    flags[~windows.covered] |= Flag.NOT_COVERED
    cov = windows.covered
    gap = np.zeros(n, dtype=bool)
    input_std = np.full(n, np.nan)
    gap[cov], input_std[cov] = _gap_and_spread(u, y, windows)
    flags[gap] |= Flag.GAP
    good = cov & ~gap
    threshold = math.nan
    if good.any():
        threshold = max(
            settings.min_excitation_a,
            settings.min_relative_excitation * float(np.median(input_std[good])),
        )
        flags[good & ~(input_std >= threshold)] |= Flag.LOW_EXCITATION
    yaw = on_clock("yaw_rate")
    worst = mean = slope = None
    if yaw is not None:
        worst = np.full(n, np.nan)
        worst[cov] = np.concatenate(
            [np.nanmax(np.abs(part.frame(yaw)), axis=1) for part in _parts(windows)] or [[]]
        )
        flags[cov & (worst > settings.max_yaw_rate)] |= Flag.NOT_STRAIGHT
    speed = on_clock("speed")
    if speed is not None:
        unsteady, mean, slope = _unsteady(speed, windows, settings)
        flags[unsteady] |= Flag.SPEED_NOT_STEADY
        if math.isfinite(settings.max_acceleration_change_mps2):
            changes = _acceleration_changes(speed, settings)
            # inside the window only: a kink in the prefilter's memory before it reads
            # within 1 % (the window that starts just after it fits the new slope)
            flags[_touches(changes, windows, settings, memory=False)] |= Flag.SPEED_NOT_STEADY
    cornering = _cornering(on_clock, u.size, speed, yaw, settings)
    if cornering is not None:
        flags[_touches(cornering, windows, settings)] |= Flag.IN_CURVE
    turning = cornering
    if yaw is not None:
        fast_yaw = np.abs(yaw) > settings.max_yaw_rate
        turning = fast_yaw if turning is None else turning | fast_yaw
    return flags, Gates(input_std, threshold, worst, mean, slope, turning)


def _hands_on(
    torque: FloatArray, windows: Windows, settings: SubsystemSettings
) -> NDArray[np.bool_]:
    """Windows whose torque standard deviation exceeds `max_hands_on_torque_nm`."""
    out = np.zeros(windows.end_s.size, dtype=bool)
    ok = windows.covered
    framed = windows.frame(torque)
    finite = np.isfinite(framed)
    count = np.maximum(finite.sum(axis=1), 1)
    mean = np.where(finite, framed, 0.0).sum(axis=1) / count
    spread = np.where(finite, framed - mean[:, None], 0.0)
    out[ok] = np.sqrt((spread**2).sum(axis=1) / count) > settings.max_hands_on_torque_nm
    return out


FRAME_ROWS = 4096
"""Windows framed at once by the shared gates (each row is reduced on its own, so the
results do not depend on it; a frame of every window of a 1-hour log took 58 MiB)."""


def _parts(windows: Windows) -> Iterator[Windows]:
    """The covered windows, `FRAME_ROWS` at a time, in order."""
    covered = np.flatnonzero(windows.covered)
    for lo in range(0, covered.size, FRAME_ROWS):
        rows = covered[lo : lo + FRAME_ROWS]
        yield Windows(windows.end_s[rows], windows.start_index[rows], windows.length)


def _gap_and_spread(
    u: FloatArray, y: FloatArray, windows: Windows
) -> tuple[NDArray[np.bool_], FloatArray]:
    """Per covered window: whether `u` or `y` misses a sample, and the spread of `u`.

    The spread is the standard deviation of the finite samples of `u` [A] (NaN with fewer
    than two).
    """
    gaps: list[NDArray[np.bool_]] = [np.empty(0, dtype=bool)]
    spreads: list[FloatArray] = [np.empty(0)]
    for part in _parts(windows):
        framed_u = part.frame(u)
        finite = np.isfinite(framed_u)
        whole = finite.all(axis=1) & np.isfinite(part.frame(y)).all(axis=1)
        gaps.append(np.asarray(~whole, dtype=bool))
        count = finite.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_u = np.where(finite, framed_u, 0.0).sum(axis=1) / count
            spread = np.where(finite, framed_u - mean_u[:, None], 0.0)
            spreads.append(np.where(count > 1, np.sqrt((spread**2).sum(axis=1) / count), np.nan))
    return np.concatenate(gaps), np.concatenate(spreads)


def _unsteady(
    speed: FloatArray, windows: Windows, settings: SubsystemSettings
) -> tuple[NDArray[np.bool_], FloatArray, FloatArray]:
    """Windows too slow, or with a speed slope too steep over max(window, ACCELERATION_SPAN_S).

    Returns the mask, and per window the mean speed [m/s] and the slope [m/s²] it compared.
    The prefix sums run `FRAME_ROWS` windows at a time (`PrefixStream`: the whole record's
    numbers, without five arrays of its length).
    """
    span = max(windows.length, round(ACCELERATION_SPAN_S * settings.rate_hz))
    stop = windows.start_index + windows.length
    start = np.maximum(stop - span, 0)
    ok = windows.covered
    out = np.zeros(windows.end_s.size, dtype=bool)
    mean_out, slope_out = np.full(out.size, np.nan), np.full(out.size, np.nan)
    if not ok.any():
        return out, mean_out, slope_out

    def series(first: int, end: int) -> list[FloatArray]:
        finite = np.isfinite(speed[first:end])
        v = np.where(finite, speed[first:end], 0.0)
        k = np.arange(first, end, dtype=np.float64)
        return [finite.astype(np.float64), v, k * v, k * finite, k * k * finite]

    for rows, lo, hi, prefixes in _stretches(np.flatnonzero(ok), start, stop, series):
        p_count, p_v, p_kv, p_k, p_kk = prefixes
        count, s_v = p_count[hi] - p_count[lo], p_v[hi] - p_v[lo]
        s_kv, s_k, s_kk = p_kv[hi] - p_kv[lo], p_k[hi] - p_k[lo], p_kk[hi] - p_kk[lo]
        own_lo = hi - windows.length  # the window itself, inside the longer slope span
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = s_v / count
            slope = (s_kv - s_k * s_v / count) / (s_kk - s_k**2 / count) * settings.rate_hz
            # the window's own mean speed decides "too slow"
            own = (p_v[hi] - p_v[own_lo]) / np.maximum(p_count[hi] - p_count[own_lo], 1)
        bad = (own < settings.min_speed_mps) | (np.abs(slope) > settings.max_acceleration_mps2)
        bad |= count < (hi - lo) / 2
        out[rows] = bad & np.isfinite(mean)
        mean_out[rows], slope_out[rows] = own, slope
    return out, mean_out, slope_out


def _stretches(
    rows: NDArray[np.int64],
    start: NDArray[np.int64],
    stop: NDArray[np.int64],
    series: Callable[[int, int], list[FloatArray]],
) -> Iterator[tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], list[FloatArray]]]:
    """The windows `rows` (spans [start, stop) ascending), `FRAME_ROWS` at a time.

    Yields the rows, their spans within the stretch of samples they cover, and the prefix
    sums of ``series(first, end)`` (the series on the stretch's samples [first, end)): the
    numbers `span_sums` gives over the whole record (`PrefixStream`).
    """
    stream = PrefixStream(len(series(0, 0)))
    for part in range(0, rows.size, FRAME_ROWS):
        mine = rows[part : part + FRAME_ROWS]
        first, end = stream.first, int(stop[mine[-1]])
        following = part + FRAME_ROWS < rows.size
        next_first = int(start[rows[part + FRAME_ROWS]]) if following else end
        prefixes = stream.stretch(series(first, max(end, next_first)), next_first)
        yield mine, start[mine] - first, stop[mine] - first, prefixes


SAMPLE_BLOCK = 1 << 16
"""Samples of the speed whose acceleration changes are found at once (the results do not
depend on it: prefix sums carried, `PrefixStream`; running maxima over an overlap)."""


def _acceleration_changes(
    speed: FloatArray, settings: SubsystemSettings, *, block: int | None = None
) -> NDArray[np.bool_]:
    """Samples at which the longitudinal acceleration changes by more than the setting.

    At each sample the speed's least-squares slope over `ACCELERATION_CHANGE_SPAN_S` after it
    is compared with the slope over as long before it; a sample is a change point where the
    difference exceeds `max_acceleration_change_mps2` and is the largest within that span
    on either side (the kink itself, not the samples near it whose spans still straddle it).
    Made `block` samples (default `SAMPLE_BLOCK`) at a time, with the spans' overlap.
    """
    block = block or SAMPLE_BLOCK
    n = speed.size
    h = max(round(ACCELERATION_CHANGE_SPAN_S * settings.rate_hz), 2)
    out = np.zeros(n, dtype=bool)
    if n < 2 * h + 1:
        return out
    stream = PrefixStream(5)
    for b0 in range(0, n, block):
        b1 = min(b0 + block, n)
        c0, c1 = max(h, b0 - h), min(n - h, b1 + h)  # the changes these samples compare
        r0, r1 = max(0, b0 - h), min(n, b1 + h)  # the samples of their running maxima
        first = stream.first  # = c0 - h
        next_first = max(0, b1 - 2 * h)
        end = min(max(c1 + h, next_first), n)
        finite = np.isfinite(speed[first:end])
        v = np.where(finite, speed[first:end], 0.0)
        k = np.arange(first, end, dtype=np.float64)
        p_count, p_v, p_kv, p_k, p_kk = stream.stretch(
            [finite.astype(np.float64), v, k * v, k * finite, k * k * finite], next_first
        )

        def slope(lo: NDArray[np.int64], hi: NDArray[np.int64]) -> FloatArray:
            lo, hi = lo - first, hi - first  # noqa: B023 - used within the iteration
            count = p_count[hi] - p_count[lo]  # noqa: B023
            s_v, s_k = p_v[hi] - p_v[lo], p_k[hi] - p_k[lo]  # noqa: B023
            s_kv, s_kk = p_kv[hi] - p_kv[lo], p_kk[hi] - p_kk[lo]  # noqa: B023
            with np.errstate(invalid="ignore", divide="ignore"):
                fitted = (s_kv - s_k * s_v / count) / (s_kk - s_k**2 / count) * settings.rate_hz
            return np.asarray(np.where(count >= h / 2, fitted, np.nan))

        at = np.arange(c0, max(c1, c0))
        change = np.full(r1 - r0, np.nan)
        change[at - r0] = np.abs(slope(at, at + h) - slope(at - h, at))
        largest = centred_max(change, 2 * h + 1)
        mine = slice(b0 - r0, b1 - r0)
        with np.errstate(invalid="ignore"):
            out[b0:b1] = (change[mine] > settings.max_acceleration_change_mps2) & (
                change[mine] >= largest[mine]
            )
    return out


def _cornering(
    on_clock: Callable[[str], FloatArray | None],
    n_samples: int,
    speed: FloatArray | None,
    yaw: FloatArray | None,
    settings: SubsystemSettings,
) -> NDArray[np.bool_] | None:
    """True where the vehicle corners (flag IN_CURVE), from whatever curve signals exist.

    Lateral acceleration where logged, else yaw rate × speed; and the steering angle's
    departure from its running median (the straight-ahead position) and its rate (the
    column steered into or out of a curve, `max_steering_rate_rad_s`). Each is smoothed over
    `CURVE_SMOOTHING_S` first (centred, so without delay: it looks half of it ahead), so
    sensor noise alone does not cross the limits.
    """
    smooth = max(round(CURVE_SMOOTHING_S * settings.rate_hz), 1)

    def smoothed(x: FloatArray) -> FloatArray:
        # centred: a trailing mean lags by half its span, so at a curve's entry the last
        # 0.1 s of a window went unchecked (true |ay| 0.43 m/s², lateral μ 0.96 for 0.8)
        return centred_mean(x, smooth)

    found = False
    out = np.zeros(n_samples, dtype=bool)
    ay = on_clock("lateral_acceleration")
    if ay is None and yaw is not None and speed is not None:
        ay = yaw * speed
    if ay is not None:
        found = True
        out |= np.abs(smoothed(ay)) > settings.max_lateral_acceleration_mps2
    angle = on_clock("steering_angle")
    if angle is not None:
        found = True
        span = max(round(STRAIGHT_REFERENCE_S * settings.rate_hz), 1)
        ahead = trailing_median(angle, span, min_periods=1)
        out |= np.abs(smoothed(angle) - ahead) > settings.max_steering_angle_rad
        if math.isfinite(settings.max_steering_rate_rad_s):
            out |= np.abs(_rate(smoothed(angle), smooth, settings.rate_hz)) > (
                settings.max_steering_rate_rad_s
            )
    return out if found else None


def _rate(x: FloatArray, span: int, rate_hz: float) -> FloatArray:
    """The slope of `x` across `span` samples centred on each sample [unit/s] (0 at the ends).

    Centred like the smoothing before it, so at a curve's entry the gate sees the steering
    begin up to a span ahead.
    """
    half = max(span // 2, 1)
    out = np.zeros(x.size)
    if x.size > 2 * half:
        out[half:-half] = (x[2 * half :] - x[: -2 * half]) * rate_hz / (2 * half)
    return out


def _touches(
    mask: NDArray[np.bool_],
    windows: Windows,
    settings: SubsystemSettings,
    *,
    memory: bool = True,
) -> NDArray[np.bool_]:
    """Windows with a True of `mask` inside them (`memory`: or in the prefilter's memory before)."""
    reach = math.ceil(
        SETTLING_TIME_CONSTANTS * settings.rate_hz / (2 * math.pi * settings.ct_prefilter_hz)
    )
    reach = reach if memory else 0
    ok = windows.covered
    out = np.zeros(windows.end_s.size, dtype=bool)
    stop = windows.start_index + windows.length
    start = np.maximum(windows.start_index - reach, 0)

    def series(first: int, end: int) -> list[FloatArray]:
        return [mask[first:end].astype(np.float64)]

    for rows, lo, hi, (prefix,) in _stretches(np.flatnonzero(ok), start, stop, series):
        out[rows] = prefix[hi] - prefix[lo] > 0
    return out


def _on_clock(series: TimeSeries | None, clock_s: FloatArray) -> FloatArray | None:
    """A slow gating signal interpolated onto the clock; NaN outside its span."""
    if series is None or series.values.size < 2:  # noqa: PLR2004
        return None
    return np.interp(clock_s, series.time_s, series.values, left=np.nan, right=np.nan)
