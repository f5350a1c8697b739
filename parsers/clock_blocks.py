"""Signals put on one uniform clock of the whole log, fed and resampled a block at a time.

`resample.to_uniform_clock` needs every signal whole; a 4-hour 1 kHz log's signals take
gigabytes. A `ClockStream` takes the same signals piece by piece, in time order, and
resamples each block of clock instants as soon as every signal has samples `OVERLAP_S`
beyond it, keeping only those samples: memory holds the analysis clock (4-20 times smaller
than the log) and a few blocks of raw samples.

The numbers are `to_uniform_clock`'s: the same clock instants (``start + k / rate``, start
the latest first sample), the same gaps (intervals over `GAP_PERIODS` median periods), the
same anti-alias grid of each run (anchored at the run's first sample, wherever the block
begins), the same interpolation, given each signal's median sample period (the caller's
first pass over the timestamps; else the median of the first `HEAD_INTERVALS` intervals,
which is the whole log's only for a log shorter than that: with jittered stamps another
period moves the anti-alias grid and changes the values). One thing differs (docs/memory.md):
a run longer than a block is filtered a block (plus `OVERLAP_S` before, `TAIL_S` after) at
a time: the zero-phase filter's transients from the block's cut ends decay over the overlap
(about 130 time constants of the slowest pole of the anti-alias filter) to below float
resolution, so the values agree to about 1e-15 relative, often bit for bit.

What a stream cannot resample as `to_uniform_clock` would (samples out of order, too few
finite ones, signals that do not overlap, stamps implausible for the sample count) raises
`NotStreamable`, and the caller reads the log in one pass, which reports it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from trfc.parsers.resample import (
    ANTI_ALIAS_FRACTION,
    CLOCK_SAMPLES_PER_LOGGED,
    CLOCK_SLACK,
    DECIMATION_MARGIN,
    Gap,
    UniformSignals,
    anti_alias_sos,
    fill_run,
)
from trfc.parsers.series import GAP_PERIODS
from trfc.parsers.zero_phase import around, filtered_on_clock

FloatArray = NDArray[np.float64]

OVERLAP_S = 4.0
"""Raw samples kept beyond each side of a block [s]: about 130 time constants of the
slowest pole of the anti-alias filter (Butterworth order 6 at 20 Hz: 31 ms)."""
TAIL_S = 2 * OVERLAP_S
"""Held samples beyond a block that its anti-alias filter runs over [s] (and the one after).
A reader's piece (2^17 CSV rows: 131 s at 1 kHz) often holds minutes beyond the block, each
filtered again for every block it outlasts: twice the filtering of the samples resampled.
The backward pass starting `TAIL_S` beyond the block instead of at the last sample held
gives the same numbers to a few ulps (its start-up transient and rounding decay over 260
time constants of the slowest pole), on the benchmarks' 1-hour logs bit for bit; a tail of
`OVERLAP_S` left 1e-14 differences in 0.2 % of the 50 Hz clock's samples."""
BLOCK_S = 60.0
"""Clock time resampled at once [s]."""
HEAD_INTERVALS = 1 << 18
"""Intervals of each signal whose median is its sample period."""
HEAD_LIMIT = 1 << 21
"""Samples of one signal held at most while waiting for another's `HEAD_INTERVALS`: the
periods are then taken from what is held."""


@dataclass(frozen=True)
class Clocked:
    """One subsystem's signals on its analysis clock, made block by block (`ClockStream`)."""

    clock: UniformSignals
    """The input, output and second input on the clock, as `to_uniform_clock` makes them."""
    gating: dict[str, FloatArray | None]
    """The gating signals the log has, interpolated onto the clock (NaN outside their span;
    None with fewer than two samples)."""
    delay_s: float
    """The shift of the current's timestamps applied before the clock [s] (`latency`)."""
    extents: dict[str, tuple[float, float, int]]
    """First and last timestamp [s] and sample count of each signal as logged."""
    rates: dict[str, float]
    """Median sample rate of each signal as logged [Hz] (`sanity.logged_rate_hz`)."""


_Where = tuple[int, int, tuple[int, ...]]
"""An array's memory: data address, size and strides (two live arrays alike hold the same
samples)."""


def _where(a: FloatArray) -> _Where:
    return (a.ctypes.data, a.size, a.strides)


class NotStreamable(Exception):  # noqa: N818 - a signal to the caller, not an error
    """The log needs the one-pass read (which reports what is wrong with it)."""


@dataclass
class _Signal:
    """One signal's held samples and what is carried from block to block."""

    name: str
    gating: bool
    """Interpolated onto the clock only (NaN outside its span), as identify's gates do."""
    shift_s: float = 0.0
    """Added to every timestamp (`latency.shifted`) [s]."""
    times: list[FloatArray] = field(default_factory=list)
    values: list[FloatArray] = field(default_factory=list)
    count: int = 0
    first_s: float = math.nan
    last_s: float = math.nan
    head: list[FloatArray] = field(default_factory=list)
    """The first intervals (up to `HEAD_INTERVALS`)."""
    head_size: int = 0
    period: float = math.nan
    run_start_s: float = math.nan
    """First sample of the run holding the first held sample."""
    gaps: list[Gap] = field(default_factory=list)
    scanned_s: float = -math.inf
    """The last held stamp whose interval from the one before has been looked at."""
    break_starts: NDArray[np.float64] = field(default_factory=lambda: np.empty(0))
    """Held stamps followed by a gap (found among the intervals up to `scanned_s`)."""
    ended: bool = False
    head_intervals: int = HEAD_INTERVALS

    def add(self, t: FloatArray, v: FloatArray, *, ordered: bool = False) -> None:
        """Hold (t, v); `ordered`: t is known finite and strictly increasing."""
        if self.shift_s != 0:
            t = t + self.shift_s
            ordered = False  # a sum can round two neighbours to one value
        keep = np.isfinite(v) if ordered else np.isfinite(t) & np.isfinite(v)
        if not keep.all():
            if self.gating:  # identify interpolates them as they are
                raise NotStreamable(f"{self.name}: a value is not finite")
            t, v = t[keep], v[keep]
        if t.size == 0:
            return
        previous = self.last_s
        increasing = ordered or bool(np.all(t[1:] > t[:-1]))
        if not increasing or (self.count and not t[0] > previous):
            raise NotStreamable(f"{self.name}: samples out of order")
        if self.count == 0:
            self.first_s = self.run_start_s = float(t[0])
        if self.head_size < self.head_intervals:
            steps = np.diff(t) if self.count == 0 else np.diff(np.r_[previous, t])
            take = steps[: self.head_intervals - self.head_size]
            self.head.append(take)
            self.head_size += take.size
        self.times.append(t)
        self.values.append(v)
        self.count += t.size
        self.last_s = float(t[-1])

    def held(self, joined: dict[tuple[_Where, ...], FloatArray]) -> tuple[FloatArray, FloatArray]:
        """The held samples, one array each.

        `joined` holds the timestamps already concatenated for the signals sharing them (a
        CSV's columns, an MCAP channel's fields): concatenated once.
        """
        if len(self.times) > 1:
            key = tuple(_where(p) for p in self.times)
            if key not in joined:
                joined[key] = np.concatenate(self.times)
            self.times = [joined[key]]
            self.values = [np.concatenate(self.values)]
        if not self.times:
            return np.empty(0), np.empty(0)
        return self.times[0], self.values[0]

    def fix_period(self) -> None:
        if math.isnan(self.period) and self.head_size:
            self.period = float(np.median(np.concatenate(self.head)))
            self.head = []

    def drop_before(self, t_keep: float) -> None:
        """Forget the samples before `t_keep`, but one (the interpolation's left neighbour)."""
        t, v = self.held({})
        k = max(int(np.searchsorted(t, t_keep, side="left")) - 1, 0)
        if k == 0:
            return
        if not self.gating:  # the run of the new first sample starts after the last gap in it
            breaks = self.breaks(t)
            breaks = breaks[breaks < k]
            if breaks.size:
                self.run_start_s = float(t[breaks[-1] + 1])
            self.break_starts = self.break_starts[self.break_starts >= t[k]]
        self.times, self.values = [t[k:]], [v[k:]]

    def breaks(self, t: FloatArray) -> NDArray[np.intp]:
        """Indices k of the held stamps `t` with a gap from t[k] to t[k + 1].

        Each interval is looked at once (a block's held samples reach a reader's piece
        beyond it): the same comparisons of the same differences as over all of `t`.
        """
        new = int(np.searchsorted(t, self.scanned_s, side="left"))  # the first one not seen
        found = np.flatnonzero(np.diff(t[new:]) > GAP_PERIODS * self.period) + new
        self.break_starts = np.r_[self.break_starts, t[found]]
        self.scanned_s = float(t[-1])
        return np.searchsorted(t, self.break_starts, side="left")


class ClockStream:
    """Signals resampled onto one clock as their samples arrive (see the module docstring).

    `names` are resampled as `to_uniform_clock` does (their common span sets the clock);
    `gating` are interpolated onto the clock with NaN outside their own span, as identify's
    gates interpolate the slow gating signals (they do not bound the clock).
    """

    def __init__(
        self,
        names: Sequence[str],
        rate_hz: float,
        *,
        gating: Sequence[str] = (),
        shifts: dict[str, float] | None = None,
        block_s: float = BLOCK_S,
        periods: dict[str, float] | None = None,
        head_intervals: int = HEAD_INTERVALS,
        capacity: int = 0,
    ) -> None:
        """A stream onto a clock at `rate_hz` [Hz], resampling `block_s` [s] at a time.

        `shifts` [s] are added to the timestamps of the signals they name. `periods` [s]
        are the signals' median sample periods (the whole log's, from a first pass over its
        timestamps); a signal without one takes the median of its first `head_intervals`
        intervals (the same for a log shorter than that). `capacity`, the most clock
        samples there can be (from a first pass), has the clock's arrays made at once:
        blocks appended would leave the heap fragmented, freed memory not returned.
        """
        self.rate_hz = rate_hz
        self.block = max(round(block_s * rate_hz), 1)
        shifts = shifts or {}
        self.signals = {
            n: _Signal(n, gating=False, shift_s=shifts.get(n, 0.0), head_intervals=head_intervals)
            for n in names
        }
        for name, period in (periods or {}).items():
            self.signals[name].period = period
        self.signals |= {n: _Signal(n, gating=True) for n in gating if n not in self.signals}
        self.parts: dict[str, list[FloatArray]] = {n: [] for n in self.signals}
        self.arrays = {n: np.full(capacity, np.nan) for n in self.signals} if capacity else {}
        self.done = 0
        """Clock samples resampled so far."""
        self.ordered: dict[_Where, tuple[FloatArray, bool]] = {}
        """Whether the stamps added since the last flush are finite and increasing."""
        self.start_s = math.nan

    def add(self, name: str, t: FloatArray, v: FloatArray) -> None:
        """Append samples of `name` (times [s] increasing, after those added before)."""
        where = _where(t)
        if where not in self.ordered:  # checked once for the signals sharing the stamps
            ordered = bool(np.isfinite(t).all()) and bool(np.all(t[1:] > t[:-1]))
            self.ordered[where] = (t, ordered)  # t held: its memory is not reused
        self.signals[name].add(t, v, ordered=self.ordered[where][1])

    def flush(self, until_s: float = math.inf, *, final: bool = False) -> None:
        """Resample every whole block the samples allow (`final`: all that is left).

        Every sample before `until_s` [s] (before the shifts) has been added.
        """
        self.ordered.clear()
        if final:
            for s in self.signals.values():
                s.ended = True
        main = [s for s in self.signals.values() if not s.gating]
        if not self._ready(main, final=final):
            return
        stop = self._final_stop(main) if final else self._safe_stop(main, until_s)
        logged = max(s.count for s in main)
        if stop > CLOCK_SAMPLES_PER_LOGGED * logged + CLOCK_SLACK:
            raise NotStreamable("a clock implausible for the sample count")
        while self.done < stop:
            self._resample(self.done, min(self.done + self.block, stop))

    def _ready(self, main: list[_Signal], *, final: bool) -> bool:
        """Whether the clock's start and the periods are known (they are at the end)."""
        if any(s.count == 0 for s in main):
            if final:
                raise NotStreamable("a signal has no samples")
            return False
        if math.isnan(self.start_s):
            self.start_s = max(s.first_s for s in main)
        if any(math.isnan(s.period) for s in main):
            waiting = any(s.head_size < s.head_intervals for s in main)
            if waiting and not final and max(s.count for s in main) < HEAD_LIMIT:
                return False
            for s in main:
                s.fix_period()
        return True

    def _final_stop(self, main: list[_Signal]) -> int:
        """The clock's length: up to the earliest last sample, as `to_uniform_clock`."""
        end = min(s.last_s for s in main)
        if end <= self.start_s or any(s.count < 2 for s in main):  # noqa: PLR2004
            raise NotStreamable("the signals do not overlap")
        return math.floor((end - self.start_s) * self.rate_hz + 1e-9) + 1

    def _safe_stop(self, main: list[_Signal], until_s: float) -> int:
        """The end of the whole blocks every signal has `OVERLAP_S` of samples beyond."""
        # the clock ends at the earliest last sample: none beyond what each has shown
        shown = [until_s + s.shift_s for s in self.signals.values()]
        safe = min(*shown, *(s.last_s for s in main)) - OVERLAP_S
        if not math.isfinite(safe):
            return self.done
        stop = math.floor((safe - self.start_s) * self.rate_hz)
        return self.done + max(stop - self.done, 0) // self.block * self.block

    def _resample(self, lo: int, hi: int) -> None:
        clock = self.start_s + np.arange(lo, hi) / self.rate_hz
        joined: dict[tuple[_Where, ...], FloatArray] = {}
        for s in self.signals.values():
            t, v = s.held(joined)
            whole = self.arrays.get(s.name)
            if whole is not None and hi > whole.size:
                raise NotStreamable("a clock longer than the first pass allows")
            out = np.full(clock.size, np.nan) if whole is None else whole[lo:hi]
            if s.gating:
                if t.size:
                    out[:] = around(clock, t, v, left=np.nan, right=np.nan)
            else:
                self._runs(s, t, v, clock, out)
            if whole is None:
                self.parts[s.name].append(out)
            s.drop_before(float(clock[-1]) + 1 / self.rate_hz - OVERLAP_S)
        self.done = hi

    def _runs(
        self, s: _Signal, t: FloatArray, v: FloatArray, clock: FloatArray, out: FloatArray
    ) -> None:
        breaks = s.breaks(t)
        seen = s.gaps[-1].start_s if s.gaps else -math.inf
        s.gaps.extend(Gap(s.name, float(t[k]), float(t[k + 1])) for k in breaks if t[k] > seen)
        starts, stops = np.r_[0, breaks + 1], np.r_[breaks + 1, t.size]
        for a, b in zip(starts, stops, strict=True):
            whole_start = a > 0 or t[0] == s.run_start_s
            whole_end = b < t.size or s.ended
            if whole_start and whole_end:  # the whole run is held: resampled as in one pass
                fill_run(out, clock, t[a:b], v[a:b], source_period=s.period, rate_hz=self.rate_hz)
            else:
                self._part(s, t[a:b], v[a:b], clock, out, anchor=t[a] if a > 0 else s.run_start_s)

    def _part(
        self,
        s: _Signal,
        t: FloatArray,
        v: FloatArray,
        clock: FloatArray,
        out: FloatArray,
        *,
        anchor: float,
    ) -> None:
        """Part of a run longer than what is held, onto the clock instants it covers."""
        tol = 1e-6 / self.rate_hz
        lo = int(np.searchsorted(clock, t[0] - tol, side="left"))
        hi = int(np.searchsorted(clock, t[-1] + tol, side="right"))
        if hi <= lo:
            return
        source_rate = 1.0 / s.period
        if source_rate > DECIMATION_MARGIN * self.rate_hz and t.size > 1:
            cutoff = ANTI_ALIAS_FRACTION * self.rate_hz / 2
            sos = anti_alias_sos(self.rate_hz, source_rate)
            cut = int(np.searchsorted(t, float(clock[-1]) + TAIL_S, side="right")) + 1
            t, v = t[:cut], v[:cut]
            m = math.floor((t[-1] - t[0]) * source_rate) + 1
            padlen = min(round(10 * source_rate / cutoff), m - 2)
            if padlen > 0:
                out[lo:hi] = filtered_on_clock(
                    clock[lo:hi],
                    t,
                    v,
                    source_rate_hz=source_rate,
                    sos=sos,
                    padlen=padlen,
                    anchor_s=anchor,
                )
                return
        out[lo:hi] = around(clock[lo:hi], t, v)

    def result(self) -> tuple[UniformSignals, dict[str, FloatArray | None]]:
        """The clock after `flush(final=True)`: the resampled signals, and the gating ones.

        A gating signal with fewer than two samples is None (identify's gates skip it).
        """
        main = [s for s in self.signals.values() if not s.gating]
        values = {s.name: self._values(s.name) for s in main}
        gaps = tuple(g for s in main for g in s.gaps)
        clock = UniformSignals(rate_hz=self.rate_hz, start_s=self.start_s, values=values, gaps=gaps)
        gating = {
            s.name: self._values(s.name) if s.count >= 2 else None  # noqa: PLR2004
            for s in self.signals.values()
            if s.gating
        }
        return clock, gating

    def _values(self, name: str) -> FloatArray:
        if name in self.arrays:
            return self.arrays[name][: self.done]
        return np.concatenate(self.parts[name]) if self.parts[name] else np.empty(0)
