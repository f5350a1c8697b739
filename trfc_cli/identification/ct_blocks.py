"""The ct fit's regression columns and window moments a stretch of samples at a time.

`ct.regression_columns` and `lsq.span_moments` over a whole record hold every prefiltered
column and a prefix sum per product of two columns for every sample: for a 4-hour wheel
clock (3.6 M samples at 250 Hz) some 170 MiB of columns and a transient several times that
(docs/memory.md, issue 16 target 4). Here the columns are made a stretch at a time, the
prefilter's state carried from stretch to stretch, and the window sums come from prefix sums
carried the same way. Every number equals the whole-record computation's bit for bit: the
filters and the cumulative sums add the same terms in the same order (`dsp.lfilter_carried`,
`np.cumsum` from the carried total), and the columns' RMS scales are summed row after row,
as numpy's reduction over the rows of a (samples, columns) array sums them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from trfc.identification.lsq import WindowMoments
from trfc.identification.windows import runs
from trfc.parsers import dsp

FloatArray = NDArray[np.float64]
Bank = Sequence[tuple[FloatArray, FloatArray]]

STRETCH_ROWS = 1 << 16
"""Samples made at once where nothing else sets the stretch (the scales' pass, skipping)."""
FRAME_ROWS = 4096
"""Samples `frames` makes at once at least (its working memory: 200 KiB of 6 columns)."""
MARK_ROWS = 2048
"""Samples between the states a stream keeps to resume from (`ColumnStream(marks=...)`)."""


@dataclass(frozen=True)
class StreamState:
    """Where a `ColumnStream` stands: the filters' states and offsets at `position`."""

    position: int
    """The first sample not made yet."""
    next_run: tuple[int, ...]
    """The first run not finished, per signal."""
    carried: tuple[tuple[float, tuple[FloatArray, ...]] | None, ...]
    """Per signal, the run's offset and the filters' states, if a run goes on."""


class ColumnStream:
    """`ct.regression_columns` of a record, a stretch of samples at a time, in order.

    `signals` are the current, the speed and (optionally) the torque on the analysis clock;
    the columns are [-sFy, -Fy, sFu, Fu, 1, s²Fy] then [sF Th, F Th]. Each signal has its
    record mean removed and its filters restart at every finite run's first sample, its
    first `settle` samples NaN, as `ct.filtered` does.
    """

    def __init__(
        self, signals: Sequence[FloatArray], bank: Bank, settle: int, *, marks: int | None = None
    ) -> None:
        """Columns of `signals` through the prefilter `bank`, `settle` samples NaN per run.

        With `marks`, the stream keeps its state at every multiple of `marks` samples it
        passes (`states`), so that another stream of the same signals can resume there
        (`resume`) instead of filtering the record from its start.
        """
        self._signals = signals
        self._means = [float(np.nanmean(x)) for x in signals]
        self._runs = [runs(np.isfinite(x)) for x in signals]
        self._next = [0] * len(signals)  # the first run not finished, per signal
        self._state: list[tuple[float, list[FloatArray]] | None] = [None] * len(signals)
        self._bank = bank
        self._settle = settle
        self.position = 0
        """The first sample not made yet."""
        self.n_samples = signals[0].size
        """Samples of the record."""
        self.n_columns = 6 + 2 * (len(signals) - 2)
        """Columns per sample."""
        self._marks = marks
        self.states: list[StreamState] = []
        """The states kept at multiples of `marks` samples, in order."""

    def state(self) -> StreamState:
        """Where the stream stands now."""
        carried = tuple(
            None if c is None else (c[0], tuple(np.copy(x) for x in c[1])) for c in self._state
        )
        return StreamState(self.position, tuple(self._next), carried)

    def resume(self, state: StreamState) -> None:
        """Continue from `state`, taken by a stream of the same signals, bank and settle.

        The columns made from there on are those of a stream that came all the way, bit
        for bit (the filters continue from the same states, `dsp.lfilter_carried`).
        """
        self.position = state.position
        self._next = list(state.next_run)
        self._state = [
            None if c is None else (c[0], [np.copy(x) for x in c[1]]) for c in state.carried
        ]

    def advance(self, stop: int) -> FloatArray:
        """The columns of the samples [position, stop), shape (samples, columns)."""
        stop = max(min(stop, self.n_samples), self.position)
        if self._marks is None:
            return self._advance(stop)
        parts = []
        while True:
            if self.position % self._marks == 0 and (
                not self.states or self.states[-1].position < self.position
            ):
                self.states.append(self.state())
            if self.position >= stop:
                break
            parts.append(self._advance(min(stop, (self.position // self._marks + 1) * self._marks)))
        if not parts:
            return self._advance(stop)  # no samples
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def _advance(self, stop: int) -> FloatArray:
        """`advance` in one piece."""
        lo = self.position
        stop = max(min(stop, self.n_samples), lo)
        fu, fy, *rest = (self._filtered(i, lo, stop) for i in range(len(self._signals)))
        columns = [-fy[1], -fy[0], fu[1], fu[0], np.ones(stop - lo), fy[2]]
        for ft in rest:
            columns += [ft[1], ft[0]]
        self.position = stop
        return np.column_stack(columns)

    def _filtered(self, i: int, lo: int, hi: int) -> FloatArray:
        """s^k F of signal `i` on the samples [lo, hi), shape (3, samples)."""
        x, mean, spans = self._signals[i], self._means[i], self._runs[i]
        out = np.full((3, hi - lo), np.nan)
        k = self._next[i]
        while k < len(spans) and spans[k][0] < hi:
            run_lo, run_hi = spans[k]
            a, b = max(run_lo, lo), min(run_hi, hi)
            carried = self._state[i]
            if a == run_lo or carried is None:  # start from rest at the run's first value
                offset = float(x[run_lo] - mean)
                states = [np.zeros(max(len(num), len(den)) - 1) for num, den in self._bank]
            else:
                offset, states = carried
            piece = (x[a:b] - mean) - offset
            first = max(run_lo + self._settle, a)
            for j, (num, den) in enumerate(self._bank):
                part, states[j] = dsp.lfilter_carried(num, den, piece, states[j])
                if j == 0:
                    part = part + offset
                out[j, first - lo : b - lo] = part[first - a :]
            if b < run_hi:  # the run goes on in the next stretch
                self._state[i] = (offset, states)
                break
            self._state[i] = None
            k += 1
        self._next[i] = k
        return out


def column_scale(stream: ColumnStream) -> FloatArray:
    """The RMS of every column over the rows without a NaN (1 where zero), as `span_moments`.

    Consumes `stream` to the record's end.
    """
    total = np.zeros(stream.n_columns)
    count = 0
    while stream.position < stream.n_samples:
        z = stream.advance(stream.position + STRETCH_ROWS)
        good = z[np.isfinite(z).all(axis=1)]
        # row after row from the running total: numpy's sum over the rows does the same
        total = np.sum(np.vstack([total[None, :], good**2]), axis=0)
        count += good.shape[0]
    scale = np.sqrt(total / count) if count else np.ones(stream.n_columns)
    scale[~(scale > 0)] = 1.0
    return np.asarray(scale, dtype=np.float64)


class MomentStream:
    """`lsq.span_moments` of a record's columns, for the windows of one stretch at a time.

    Stretches are [first, stop) with `first` the previous call's `next_first` (0 at the
    start); the prefix sums restart from the totals carried at `next_first`.
    """

    def __init__(self, scale: FloatArray, *, trend: bool) -> None:
        """Moments of columns divided by `scale`, with the local trend column (`trend`)."""
        self._scale = scale
        self._trend = trend
        k = scale.size
        self._pairs = [(i, j) for i in range(k) for j in range(i, k)]
        # carried prefix totals: the products, then (trend) Σ z_j and Σ index z_j, then the bad rows
        self._carry = np.zeros(len(self._pairs) + (2 * k if trend else 0) + 1)
        self.first = 0
        """The first sample of the next stretch."""

    def moments(
        self,
        columns: FloatArray,
        start: NDArray[np.int64],
        stop: NDArray[np.int64],
        next_first: int,
    ) -> WindowMoments:
        """Moments of the spans [start, stop) inside the stretch of `columns` (from `first`).

        `next_first` is where the next stretch starts (at most this one's end).
        """
        offset = self.first
        # column by column (the same numbers in either layout; the products run faster)
        z = np.array(columns, dtype=np.float64, order="F")
        bad = np.asarray(~np.isfinite(z).all(axis=1), dtype=bool)
        z[bad] = 0.0
        z /= self._scale
        k = z.shape[1]
        lo, hi, keep = start - offset, stop - offset, next_first - offset
        carry = self._carry.copy()
        slot = iter(range(carry.size))
        prefix = np.empty(z.shape[0] + 1)  # the whole record's prefix sums from `offset`

        def span_sums(fill: Callable[[FloatArray], object]) -> FloatArray:
            # the series written after the carried total, then summed in place: what
            # np.cumsum(np.r_[total, series]) gives
            at = next(slot)
            prefix[0] = carry[at]
            fill(prefix[1:])
            np.cumsum(prefix, out=prefix)
            self._carry[at] = prefix[keep]
            return np.asarray(prefix[hi] - prefix[lo], dtype=np.float64)

        def product(a: FloatArray, b: FloatArray) -> Callable[[FloatArray], object]:
            return lambda out: np.multiply(a, b, out=out)

        def copy(a: NDArray[Any]) -> Callable[[FloatArray], object]:
            return lambda out: np.copyto(out, a)

        total = k + 1 if self._trend else k
        sums = np.empty((start.size, total, total))
        for i, j in self._pairs:
            sums[:, i, j] = sums[:, j, i] = span_sums(product(z[:, i], z[:, j]))
        rows = (stop - start).astype(np.int64)
        scale = self._scale
        if self._trend:
            index = np.arange(offset, offset + z.shape[0], dtype=np.float64)
            centre = (start + stop - 1) / 2.0
            sigma = np.sqrt(np.maximum(rows**2 - 1, 1) / 12.0)
            plains = [span_sums(copy(z[:, j])) for j in range(k)]
            for j in range(k):
                weighted = span_sums(product(index, z[:, j])) - centre * plains[j]
                sums[:, k, j] = sums[:, j, k] = weighted / sigma
            sums[:, k, k] = rows * (rows**2 - 1) / 12.0 / sigma**2
            scale = np.r_[scale, 1.0]
        spoiled = span_sums(copy(bad)) > 0
        self.first = next_first
        return WindowMoments(sums=sums, scale=scale, spoiled=spoiled, rows=rows)


def frames(
    stream: ColumnStream,
    start: NDArray[np.int64],
    length: int,
    *,
    states: Sequence[StreamState] = (),
) -> FloatArray:
    """The columns of the spans [start, start + length) (`start` ascending).

    `states`: states another stream of the same signals kept (`ColumnStream(marks=...)`):
    a span far ahead is reached from the latest of them before it.

    Shape (spans, length, columns); consumes `stream` up to the last span's end. The
    columns are made `FRAME_ROWS` at a time at least (never past the end of the last span
    starting in them), not span by span: sliding windows advance by a hop of a few
    samples, and making each hop's columns alone costs a dozen small filter calls
    (start-up, issue 16: 2/3 of writing a 60 s log's spectra files). The rows are the
    same to the last bit for any stretches.
    """
    out = np.empty((start.size, length, stream.n_columns))
    if start.size == 0:
        return out
    kept, kept_lo = np.empty((0, stream.n_columns)), stream.position
    for row, first in enumerate(start.tolist()):
        if stream.position < first + length:
            if first >= stream.position:  # nothing kept is needed: on to the span
                known = [m for m in states if stream.position < m.position <= first]
                if known:
                    stream.resume(known[-1])
                while stream.position < first - STRETCH_ROWS:
                    stream.advance(stream.position + STRETCH_ROWS)
                # the few samples before the span made with it (one call)
                kept, kept_lo = np.empty((0, stream.n_columns)), stream.position
            else:
                kept, kept_lo = kept[first - kept_lo :], first
            # no further than the last span starting within FRAME_ROWS: sparse spans (a
            # sample of windows) are each made alone
            within = int(start[np.searchsorted(start, stream.position + FRAME_ROWS) - 1])
            ahead = max(first + length, min(stream.position + FRAME_ROWS, within + length))
            kept = np.concatenate([kept, stream.advance(ahead)])
        out[row] = kept[first - kept_lo : first - kept_lo + length]
    return out
