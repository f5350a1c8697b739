"""Running window statistics with pandas' results, bit for bit, without importing pandas.

The gates (`identification.identify`) and the fusion (`friction.fusion`,
`friction.agreement`) take running medians, maxima and means as
``pandas.Series(x).rolling(window, ...)`` does: NaN (and ±inf, which pandas' rolling
functions treat as missing) left out of each window, NaN where fewer than `min_periods`
values remain. Importing pandas was a third of the start-up of `trfc analyze` of a short log
(issue 16, target 5), so these give pandas' numbers with numpy:

- the median and the maximum are order statistics, the same whatever computes them: each
  window's sorted values (`trailing_median`) and a sparse table of maxima (`centred_max`);
- the mean is not: pandas sums the running window with Kahan compensation, adding the new
  value and subtracting the old one at each step, and any other order rounds differently.
  `centred_mean` runs that same sequence of operations (pandas' ``roll_mean``) in Python for
  a series of up to `MEAN_SAMPLES`, and calls pandas itself for a longer one, where pandas'
  import is small beside the work.

A running median over a long window of a long series (`MEDIAN_SAMPLES`) goes to pandas
as well. tests/trfc_cli/identification/test_rolling.py compares each function with
pandas on series with NaN, ±inf, signed zeros and runs of equal values.
"""

from __future__ import annotations

import math
from bisect import bisect_left, insort
from math import copysign
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import pandas as pd

FloatArray = NDArray[np.float64]

MEAN_SAMPLES = 100_000
"""Longest series whose running mean is computed here (about 1.5 µs a sample); pandas'
compiled loop beyond, where its import (0.3-0.4 s) costs less."""
SORTED_WINDOW = 64
"""Longest window a running median sorts whole at every sample (a piece of samples at a
time); a longer one keeps one sorted list, updated per sample (about 1 µs a sample)."""
MEDIAN_SAMPLES = 200_000
"""Longest series whose running median over a long window is taken here; pandas' skip list
beyond."""
_PIECE_CELLS = 1 << 20


def missing_as_nan(x: FloatArray) -> FloatArray:
    """`x` as float64 with ±inf as NaN, as pandas' rolling functions take it."""
    values = np.asarray(x, dtype=np.float64)
    inf = np.isinf(values)
    return np.where(inf, np.nan, values) if inf.any() else values


def _pandas_rolling(
    values: FloatArray, window: int, *, min_periods: int, center: bool = False
) -> pd.api.typing.Rolling[pd.Series[float]]:
    import pandas as pd  # noqa: PLC0415 - long series only: its import is most of a short run

    return pd.Series(values).rolling(window, min_periods=min_periods, center=center)


def trailing_median(x: FloatArray, window: int, *, min_periods: int) -> FloatArray:
    """``pd.Series(x).rolling(window, min_periods=min_periods).median().to_numpy()``.

    Each output is the median of the values present among the `window` ending there (the
    mean of the two middle ones for an even count); NaN where fewer than `min_periods`.
    (A median of zeros may differ from pandas' in the sign of the zero.)
    """
    if min_periods > window:
        raise ValueError(f"min_periods {min_periods} must be <= window {window}")  # as pandas
    values = missing_as_nan(x)
    n = values.size
    if n == 0:
        return np.empty(0)
    window = min(int(window), n)  # a longer window holds the same values
    least = max(int(min_periods), 1)
    if window <= SORTED_WINDOW:
        return _sorted_windows(values, window, least)
    if n <= MEDIAN_SAMPLES:
        return _running_median(values, window, least)
    rolled = _pandas_rolling(values, window, min_periods=min_periods)
    return np.asarray(rolled.median().to_numpy(), dtype=np.float64)


def _sorted_windows(values: FloatArray, window: int, least: int) -> FloatArray:
    """`trailing_median` by sorting every window, `_PIECE_CELLS` cells at a time."""
    n = values.size
    padded = np.concatenate([np.full(window - 1, np.nan), values])
    out = np.empty(n)
    rows = max(_PIECE_CELLS // window, 1)
    for lo in range(0, n, rows):
        hi = min(lo + rows, n)
        cells = np.lib.stride_tricks.sliding_window_view(padded[lo : hi + window - 1], window)
        ordered = np.sort(cells, axis=1)  # NaN sorts last
        count = np.count_nonzero(~np.isnan(ordered), axis=1)
        k = np.arange(hi - lo)
        high = ordered[k, np.minimum(count // 2, window - 1)]
        low = ordered[k, np.maximum(count // 2 - 1, 0)]
        median = np.where(count % 2 == 1, high, (low + high) / 2)
        out[lo:hi] = np.where(count >= least, median, np.nan)
    return out


def _running_median(values: FloatArray, window: int, least: int) -> FloatArray:
    """`trailing_median` with one sorted list of the window's values, updated per sample."""
    x = values.tolist()
    ordered: list[float] = []
    out: list[float] = []
    nan = float("nan")
    for k, value in enumerate(x):
        if value == value:  # noqa: PLR0124 - not NaN
            insort(ordered, value)
        if k >= window:
            old = x[k - window]
            if old == old:  # noqa: PLR0124
                del ordered[bisect_left(ordered, old)]
        count = len(ordered)
        if count < least:
            out.append(nan)
        elif count % 2:
            out.append(ordered[count // 2])
        else:
            out.append((ordered[count // 2 - 1] + ordered[count // 2]) / 2)
    return np.array(out, dtype=np.float64)


def _centred_extent(window: int) -> tuple[int, int]:
    """Samples before and after each one in a centred window of `window` (pandas' split)."""
    after = (window - 1) // 2
    return window - 1 - after, after


def centred_max(x: FloatArray, window: int) -> FloatArray:
    """``pd.Series(x).rolling(window, min_periods=1, center=True).max().to_numpy()``.

    The largest value present in the window centred on each sample (cut at the ends); NaN
    where none is. (A maximum of zeros may differ from pandas' in the sign of the zero.)
    """
    values = missing_as_nan(x)
    n = values.size
    if n == 0:
        return np.empty(0)
    before, after = _centred_extent(int(window))
    present = np.pad(~np.isnan(values), (before, after))
    v = np.pad(
        np.where(np.isnan(values), -np.inf, values), (before, after), constant_values=-np.inf
    )
    width = before + after + 1
    level, span = v, 1  # level[i]: the largest of v[i : i + span]
    while 2 * span <= width:
        level = np.maximum(level[:-span], level[span:])
        span *= 2
    largest = np.maximum(level[:n], level[width - span : width - span + n])
    counts = np.concatenate([[0], np.cumsum(present)])
    found = counts[width : width + n] - counts[:n] > 0
    return np.where(found, largest, np.nan)


def centred_mean(x: FloatArray, window: int) -> FloatArray:
    """``pd.Series(x).rolling(window, min_periods=1, center=True).mean().to_numpy()``.

    The mean of the values present in the window centred on each sample (cut at the ends),
    by pandas' running Kahan sum, so equal to the last bit; NaN where none is.
    """
    values = missing_as_nan(x)
    n = values.size
    if n > MEAN_SAMPLES:
        rolled = _pandas_rolling(values, int(window), min_periods=1, center=True)
        return np.asarray(rolled.mean().to_numpy(), dtype=np.float64)
    if int(window) <= 1 or n == 0:  # pandas starts each one-sample window afresh: the value
        return values.copy()
    before, after = _centred_extent(int(window))
    return np.array(_roll_mean(values.tolist(), before, after), dtype=np.float64)


def _roll_mean(values: list[float], before: int, after: int) -> list[float]:  # noqa: C901, PLR0912 - one loop, as pandas'
    """Pandas' ``roll_mean`` (pandas/_libs/window/aggregations.pyx) with min_periods 1.

    For the windows ``[i - before, i + after]`` (cut at the ends), ``before + after`` ≥ 1.
    Every float operation is the one pandas does, in its order (Python's floats are the same
    IEEE doubles): the first window's values added, then at each sample the one leaving
    removed and the one entering added, each with its own Kahan compensation.
    """
    n = len(values)
    out: list[float] = []
    nan = math.nan
    total = add_comp = remove_comp = 0.0
    nobs = negative = same = 0
    previous = values[0]
    for val in values[: min(after + 1, n)]:  # pandas' "setup" of the first window
        if val == val:  # noqa: PLR0124 - not NaN, as pandas tests it
            nobs += 1
            y = val - add_comp
            t = total + y
            add_comp = t - total - y
            total = t
            if val < 0 or (val == 0 and copysign(1.0, val) < 0):  # C's signbit
                negative += 1
            same = same + 1 if val == previous else 1
            previous = val
    for i in range(n):
        if i:
            if i > before:
                val = values[i - before - 1]
                if val == val:  # noqa: PLR0124
                    nobs -= 1
                    y = -val - remove_comp
                    t = total + y
                    remove_comp = t - total - y
                    total = t
                    if val < 0 or (val == 0 and copysign(1.0, val) < 0):
                        negative -= 1
            if i + after < n:
                val = values[i + after]
                if val == val:  # noqa: PLR0124
                    nobs += 1
                    y = val - add_comp
                    t = total + y
                    add_comp = t - total - y
                    total = t
                    if val < 0 or (val == 0 and copysign(1.0, val) < 0):
                        negative += 1
                    same = same + 1 if val == previous else 1
                    previous = val
        if nobs > 0:
            mean = total / nobs
            if same >= nobs:
                mean = previous
            elif (negative == 0 and mean < 0) or (negative == nobs and mean > 0):
                mean = 0.0
            out.append(mean)
        else:
            out.append(nan)
    return out


def forward_filled(x: FloatArray) -> FloatArray:
    """``pd.Series(x).ffill().to_numpy()``: each NaN replaced by the last value before it."""
    values = np.asarray(x, dtype=np.float64)
    present = ~np.isnan(values)
    last = np.maximum.accumulate(np.where(present, np.arange(values.size), -1))
    return np.where(last >= 0, values[np.maximum(last, 0)], np.nan)


def shifted(x: FloatArray, periods: int) -> FloatArray:
    """``pd.Series(x).shift(periods).to_numpy()`` for `periods` ≥ 0 (NaN first)."""
    values = np.asarray(x, dtype=np.float64)
    out = np.full(values.size, np.nan)
    if periods < values.size:
        out[periods:] = values[: values.size - periods]
    return out
