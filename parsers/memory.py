"""Logs made in memory: canonical signals from a pandas DataFrame or from numpy arrays.

For a notebook user whose data is already loaded: the result is the same `LogData` a reader
delivers, so everything downstream (identify, analyze) takes it as it takes a file's. Values
must already be in the canonical SI units (docs/contracts.md); names must be canonical.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike
from trfc.errors import ChannelError, LogFormatError
from trfc.parsers.series import LogData, TimeSeries, source_stats
from trfc.parsers.signals import CANONICAL_SIGNALS

if TYPE_CHECKING:
    import pandas as pd


def log_from_arrays(
    signals: Mapping[str, tuple[ArrayLike, ArrayLike]],
    *,
    name: str = "arrays",
    metadata: Mapping[str, Mapping[str, str]] | None = None,
) -> LogData:
    """A log from ``{canonical name: (time [s], values [SI unit])}``.

    Each signal keeps its own clock, as in a log. NaN values are samples not taken and are
    dropped; times must be finite and increasing.

    Raises:
        ChannelError: a name that is not a canonical signal.
        LogFormatError: times and values of different lengths, times not finite or not
            increasing, or a signal without values.
    """
    series: dict[str, TimeSeries] = {}
    for signal, (time, values) in signals.items():
        canon = CANONICAL_SIGNALS.get(signal)
        if canon is None:
            raise ChannelError(
                f"{name}: {signal!r} is not a canonical signal; use one of "
                f"{', '.join(CANONICAL_SIGNALS)}"
            )
        t = np.asarray(time, dtype=np.float64).ravel()
        v = np.asarray(values, dtype=np.float64).ravel()
        if t.size != v.size:
            raise LogFormatError(
                f"{name}: {signal} has {t.size} times and {v.size} values; give one time a value"
            )
        keep = ~np.isnan(v)
        t, v = t[keep], v[keep]
        if t.size == 0:
            raise LogFormatError(f"{name}: {signal} has no values, only NaN")
        if not np.isfinite(t).all():
            raise LogFormatError(f"{name}: {signal} has a time that is not a finite number")
        if t.size > 1 and not (np.diff(t) > 0).all():
            raise LogFormatError(f"{name}: {signal} times must increase; sort them first")
        series[signal] = TimeSeries(signal, canon.unit, t, v, source=f"{name} {signal}")
    sources = tuple(
        source_stats(s.name, "float64", s.time_s) for s in series.values()
    )  # one source per signal, as a CSV column would be
    return LogData(
        path=None,
        format="memory",
        start_time_ns=0,
        signals=series,
        sources=sources,
        metadata={k: dict(v) for k, v in (metadata or {}).items()},
        label=name,
    )


def log_from_frame(
    frame: pd.DataFrame, *, time_column: str = "time_s", name: str = "dataframe"
) -> LogData:
    """A log from a DataFrame with a time column [s] and columns named after canonical signals.

    Columns with other names are ignored (as a CSV reader without a channel map does); an
    empty cell (NaN) is a sample not taken.

    Raises:
        ChannelError: no time column, or no column named after a canonical signal.
        LogFormatError: see `log_from_arrays`.
    """
    if time_column not in frame.columns:
        raise ChannelError(
            f"{name}: no time column {time_column!r}; columns: "
            f"{', '.join(map(str, frame.columns))}; pass time_column="
        )
    time = frame[time_column].to_numpy(dtype=np.float64)
    found = [c for c in frame.columns if c in CANONICAL_SIGNALS and c != time_column]
    if not found:
        raise ChannelError(
            f"{name}: no column is a canonical signal ({', '.join(CANONICAL_SIGNALS)}); "
            "rename the columns first"
        )
    return log_from_arrays(
        {str(c): (time, frame[c].to_numpy(dtype=np.float64)) for c in found}, name=name
    )
