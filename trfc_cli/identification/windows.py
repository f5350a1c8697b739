"""Windows over a uniform clock: one per estimate time, ending at that time (causal).

Estimates of all subsystems share one clock, ``t_j = j · hop``; the estimate at t_j uses the
samples in [t_j - window, t_j) of its subsystem's clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
SPOILED_ROWS = 4096
"""Windows whose missing samples `Windows.spoiled` counts at once."""


@dataclass(frozen=True)
class Windows:
    """Windows of equal length on one uniform clock."""

    end_s: FloatArray
    """Estimate times: the end of each window [s]."""
    start_index: IntArray
    """First sample of each window on the clock; -1 where the window is not covered."""
    length: int
    """Samples per window."""

    @property
    def covered(self) -> NDArray[np.bool_]:
        """True where the whole window lies on the clock."""
        return self.start_index >= 0

    def frame(self, x: FloatArray) -> FloatArray:
        """The covered windows of `x` as rows, shape (covered windows, length) (a view)."""
        if x.size < self.length:  # a log shorter than one window: no window is covered
            return np.empty((0, self.length), dtype=np.float64)
        view = sliding_window_view(x, self.length)
        return view[self.start_index[self.covered]].astype(np.float64, copy=False)

    def spoiled(self, *signals: FloatArray) -> NDArray[np.bool_]:
        """For each covered window, whether any of `signals` misses a sample (NaN) in it.

        What ``~np.isfinite(self.frame(x)).all(axis=1)`` gives for each signal, or-ed, from
        one prefix sum of the missing samples instead of the frames (counts are exact).
        """
        start = self.start_index[self.covered]
        out = np.empty(start.size, dtype=bool)
        stream = PrefixStream(1)  # a stretch of windows at a time, not the whole record
        for lo in range(0, start.size, SPOILED_ROWS):
            mine = start[lo : lo + SPOILED_ROWS]
            first, end = stream.first, int(mine[-1]) + self.length
            following = int(start[lo + SPOILED_ROWS]) if lo + SPOILED_ROWS < start.size else end
            missing = np.zeros(max(end, following) - first)
            for x in signals:
                missing += ~np.isfinite(x[first : first + missing.size])
            (prefix,) = stream.stretch([missing], following)
            out[lo : lo + mine.size] = prefix[mine - first + self.length] - prefix[mine - first] > 0
        return out


def estimate_times(start_s: float, end_s: float, hop_s: float) -> FloatArray:
    """The shared estimate clock: multiples of `hop_s` in (start_s, end_s] [s]."""
    first = math.floor(start_s / hop_s) + 1
    last = math.floor(end_s / hop_s + 1e-9)
    return np.arange(first, last + 1, dtype=np.float64) * hop_s


def make_windows(
    end_s: FloatArray, *, clock_start_s: float, rate_hz: float, n_samples: int, window_s: float
) -> Windows:
    """Windows of `window_s` ending at each of `end_s` on a clock of `n_samples` at `rate_hz`."""
    length = round(window_s * rate_hz)
    stop = np.round((end_s - clock_start_s) * rate_hz).astype(np.int64)  # exclusive
    start = stop - length
    ok = (start >= 0) & (stop <= n_samples)
    return Windows(end_s=end_s, start_index=np.where(ok, start, -1), length=length)


def runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) of every run of True in `mask` (e.g. the finite stretches between gaps)."""
    edges = np.flatnonzero(np.diff(np.r_[0, np.asarray(mask, dtype=np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def prefix_sums(x: FloatArray) -> FloatArray:
    """0, x0, x0 + x1, ...: Σ x over [start, stop) is ``p[stop] - p[start]`` (NaN counts as 0)."""
    prefix = np.empty(x.size + 1)
    prefix[0] = 0.0
    np.cumsum(np.where(np.isnan(x), 0.0, x), out=prefix[1:])
    return prefix


def span_sums(x: FloatArray, start: IntArray, stop: IntArray) -> FloatArray:
    """Σ x over each sample span [start, stop), by one prefix sum (NaN counts as 0)."""
    prefix = prefix_sums(x)
    return np.asarray(prefix[stop] - prefix[start], dtype=np.float64)


class PrefixStream:
    """`prefix_sums` of several series of one record, a stretch of samples at a time.

    Each stretch starts where the previous call said the next would (`first`, 0 at the
    start); its prefix sums continue from the totals carried there, so every value is the
    whole record's, bit for bit (`np.cumsum` adds the same terms in the same order).
    """

    def __init__(self, count: int) -> None:
        """Prefix sums of `count` series."""
        self._carry = np.zeros(count)
        self.first = 0
        """The first sample of the next stretch."""

    def stretch(self, series: list[FloatArray], next_first: int) -> list[FloatArray]:
        """The prefix sums of `series` (samples [first, first + m) of the record), m + 1 each.

        ``out[g - first]`` is the whole record's ``prefix_sums(x)[g]``. `next_first` is
        where the next stretch starts (at most first + m).
        """
        keep = next_first - self.first
        out = []
        for k, x in enumerate(series):
            prefix = np.cumsum(np.r_[self._carry[k], np.where(np.isnan(x), 0.0, x)])
            self._carry[k] = prefix[keep]
            out.append(np.asarray(prefix, dtype=np.float64))
        self.first = next_first
        return out
