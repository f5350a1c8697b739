"""CSV exports of measurement tools into canonical signals.

Columns are named ``name``, ``name [unit]`` or ``name (unit)``. The time column is found by
its name (time, t, timestamp, time_s, ...) or given; its unit comes from the option, the
header, a name suffix (``_ms``), or the values: floats are seconds, large-stepped integers
nanoseconds. Empty cells mean "no sample here" and are left out of that signal.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias, overload

import numpy as np
from trfc.errors import ChannelError, LogFormatError, UsageError, reading
from trfc.parsers.channels import ChannelMap, close_matches
from trfc.parsers.csv_numbers import plain_numbers
from trfc.parsers.series import LogData, SourceStats, TimeSeries, clock_stats, source_stats
from trfc.parsers.signals import CANONICAL_SIGNALS
from trfc.parsers.timecheck import far_stamps
from trfc.parsers.units import factor_to_si

if TYPE_CHECKING:
    import pandas as pd

Column: TypeAlias = "pd.Series[Any] | np.ndarray[Any, Any]"
"""A column as read: pandas' (a file pandas parsed) or numbers only (`csv_numbers`)."""
Table: TypeAlias = "pd.DataFrame | dict[str, np.ndarray[Any, Any]]"

TIME_NAMES = (
    "time",
    "time_s",
    "t",
    "timestamp",
    "times",
    "stamp",
    "zeit",
    "time_ms",
    "time_us",
    "time_ns",
    "timestamp_ns",
    "timestamp_ms",
    "seconds",
    "sec",
)
"""Column names taken as the time column, in order of preference (case-insensitive)."""

TIME_UNITS = {"s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9}
"""Time units and their factor to seconds."""

_UNIT = re.compile(r"^(?P<name>.*?)\s*(?:\[(?P<b>[^\]]*)\]|\((?P<p>[^)]*)\))\s*$")
_EPOCH_S = 1e8
"""Times above this many seconds (3 years) are taken as an absolute epoch."""
_LAST_EPOCH_S = 2**63 / 1e9
"""Times from this many seconds on (the year 2262) do not fit a nanosecond clock."""
_BACKWARDS_TOLERANCE = 1e-12
"""A step back smaller than this fraction of the time (printing round-off) is not a reversal."""
_INT_NS_MIN_STEP = 1000
"""An integer time column without a unit is nanoseconds if its median step is at least this."""


class CsvReader:
    """Reader for ``.csv`` files (see `parsers.registry.LogReader`)."""

    format = "csv"
    suffixes: tuple[str, ...] = (".csv", ".txt", ".tsv")

    def read(
        self,
        path: Path,
        *,
        channel_map: ChannelMap | None = None,
        time_column: str | None = None,
        time_unit: str | None = None,
        **_: str | None,
    ) -> LogData:
        """Read every canonical signal of `path` (see `read_csv`)."""
        return read_csv(path, channel_map=channel_map, time_column=time_column, time_unit=time_unit)


def split_unit(header: str) -> tuple[str, str | None]:
    """``"steer_speed [rad/s]"`` → ``("steer_speed", "rad/s")``; no unit gives None."""
    match = _UNIT.match(header)
    if not match:
        return header.strip(), None
    unit = match.group("b") if match.group("b") is not None else match.group("p")
    return match.group("name").strip(), unit.strip()


def read_csv(
    path: Path,
    *,
    channel_map: ChannelMap | None = None,
    time_column: str | None = None,
    time_unit: str | None = None,
) -> LogData:
    """Read the canonical signals of a CSV file.

    Raises:
        InputFileError: the file is missing or unreadable.
        LogFormatError: empty, no time column, time not numeric or not increasing.
        ChannelError: a mapped column is missing, a value is not a number, a unit unknown.
        UsageError: `time_unit` is not one of `TIME_UNITS`.
    """
    log = path.name
    frame = _load(path)
    columns = [str(c) for c in frame]
    tcol = _time_column(columns, time_column, log=log)
    time_s, start_time_ns = _time_seconds(frame[tcol], tcol, time_unit, log=log)
    time_s, kept_rows, time_warning = _screen_times(time_s, tcol, log=log)
    if kept_rows is not None:
        frame = _rows(frame, kept_rows)
        if start_time_ns and not kept_rows[0]:  # the epoch came from a dropped first row
            start_time_ns += round(float(time_s[0]) * 1e9)
            time_s = time_s - time_s[0]
    sources: list[SourceStats] = []
    numeric: dict[str, np.ndarray[Any, np.dtype[np.float64]]] = {}
    full: SourceStats | None = None
    clock = clock_stats(time_s)  # of the one time array the full columns share
    for col in columns:
        if col == tcol:
            continue
        values = _floats(_numeric(frame[col]))
        numeric[col] = values
        present = ~np.isnan(values)
        if present.all():  # most columns of a CSV: the time column's own statistics
            if full is None:
                full = source_stats(col, str(frame[col].dtype), time_s, clock=clock)
            sources.append(dataclasses.replace(full, name=col, kind=str(frame[col].dtype)))
        else:
            sources.append(source_stats(col, str(frame[col].dtype), time_s[present]))
    specs = _specs(columns, tcol, channel_map, log=log)
    signals: dict[str, TimeSeries] = {}
    time_s.flags.writeable = False  # shared by every column without empty cells (below)
    for name, (col, scale) in specs.items():
        values = numeric[col]
        bad = _first_non_numeric(frame[col], values)
        if bad is not None:
            raise ChannelError(
                f"{log}: column {col!r} has {_cell(frame[col], bad)!r} in data row {bad + 1}, "
                "not a number; fix the export or leave the cell empty"
            )
        keep = ~np.isnan(values)
        if not keep.any():
            raise ChannelError(f"{log}: column {col!r} ({name}) has no values, only empty cells")
        where = f"{col}" + (f" × {scale:g}" if scale != 1.0 else "")
        # a column without empty cells shares the one read-only time array: a copy per
        # signal cost a sixth of a 1 kHz log's memory per signal (docs/memory.md)
        signals[name] = TimeSeries(
            name=name,
            unit=CANONICAL_SIGNALS[name].unit,
            time_s=time_s if keep.all() else time_s[keep],
            values=values[keep] * scale,
            source=where,
            known_clock=clock if keep.all() else None,
        )
    return LogData(
        path=path,
        format="csv",
        start_time_ns=start_time_ns,
        signals=signals,
        sources=tuple(sources),
        metadata=_sidecar(path),
        warnings=() if time_warning is None else (time_warning,),
    )


def _head(path: Path) -> bytes:
    """The first 64 KiB of `path`, for sniffing its dialect."""
    with reading(path), path.open("rb") as f:
        return f.read(65536)


def dialect(path: Path) -> tuple[dict[str, Any], bool]:
    """`pandas.read_csv` options for `path` from its first 64 KiB, and whether it looks plain.

    Plain: neither comment lines nor spaces after the delimiter show in the start, so it is
    read without handling them first (three times faster).

    Raises:
        LogFormatError: the file is empty.
    """
    head = _head(path)
    if not head.strip():
        raise LogFormatError(f"{path.name}: the file is empty; export the measurement again")
    encoding = "utf-8-sig"
    try:
        text = head.decode(encoding)
    except UnicodeDecodeError:
        encoding = "latin-1"
        text = head.decode(encoding)
    try:
        delimiter = csv.Sniffer().sniff(text.split("\n", 1)[0], delimiters=",;\t|").delimiter
    except csv.Error:
        delimiter = ","
    decimal = "," if delimiter == ";" and re.search(r"\d,\d", text) else "."
    options: dict[str, Any] = {"sep": delimiter, "decimal": decimal, "encoding": encoding}
    plain = "#" not in text and not re.search(re.escape(delimiter) + r"[ \t]", text)
    return options, plain


HANDLED = {"skipinitialspace": True, "comment": "#"}
"""Options that handle comment lines and spaces after the delimiter."""


def _load(path: Path) -> Table:
    options, plain = dialect(path)
    numbers = plain_numbers(path, options) if plain else None
    if numbers is not None:  # a table of plain numbers: pandas' columns, without pandas
        return numbers
    import pandas as pd  # noqa: PLC0415 - 0.3-0.4 s of start-up: only for the files that need it

    # Comment lines and spaces after the delimiter cost the parser three times its plain
    # speed: a file whose start shows neither is read plainly first, and read again with
    # both handled if anything in it did not parse as numbers.
    frame = None
    if plain:
        frame = _parse(path, options)
        if not all(pd.api.types.is_numeric_dtype(d) for d in frame.dtypes):
            frame = None
    if frame is None:
        frame = _parse(path, {**options, **HANDLED})
    if frame.shape[0] == 0:
        raise LogFormatError(f"{path.name}: the table has a header but no rows")
    return frame


def _parse(path: Path, options: dict[str, Any]) -> pd.DataFrame:
    import pandas as pd  # noqa: PLC0415 - see `_load`

    try:
        frame: pd.DataFrame = pd.read_csv(path, **options)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise LogFormatError(f"{path.name}: not a readable CSV table: {err}") from err
    return frame


def _rows(frame: Table, kept: np.ndarray[Any, np.dtype[np.bool_]]) -> Table:
    """The rows of `frame` where `kept` is true."""
    if isinstance(frame, dict):
        return {name: values[kept] for name, values in frame.items()}
    return frame.loc[kept].reset_index(drop=True)


def _floats(values: Column) -> np.ndarray[Any, np.dtype[np.float64]]:
    """A numeric column as float64."""
    if isinstance(values, np.ndarray):
        return values.astype(float)
    return values.to_numpy(dtype=float)


def _array(values: Column) -> np.ndarray[Any, Any]:
    """A numeric column's numpy array."""
    return values if isinstance(values, np.ndarray) else values.to_numpy()


def _cell(column: Column, row: int) -> object:
    """The cell of `column` in data row `row` + 1, as read."""
    return column[row] if isinstance(column, np.ndarray) else column.iloc[row]


def _time_column(columns: list[str], given: str | None, *, log: str) -> str:
    if given is not None:
        if given in columns:
            return given
        raise ChannelError(
            f"{log}: time column {given!r} not found; columns there: {', '.join(columns)}"
        )
    by_name = {split_unit(c)[0].lower(): c for c in columns}
    for name in TIME_NAMES:
        if name in by_name:
            return by_name[name]
    raise LogFormatError(
        f"{log}: no time column (looked for {', '.join(TIME_NAMES[:5])}, ...); "
        f"name it with --time-column (columns there: {', '.join(columns)})"
    )


@dataclass(frozen=True)
class TimeBasis:
    """How a time column's values become seconds on the log's axis."""

    factor: float
    """Seconds per unit of the column."""
    first: Any
    """The first row's value, as read (an integer or a float)."""
    epoch: bool
    """The times are an absolute epoch: the axis starts at the first row."""
    start_ns: int
    """The epoch of the first row [ns] (0 when the times are not an epoch)."""


def _time_seconds(
    series: Column, col: str, unit: str | None, *, log: str
) -> tuple[np.ndarray[Any, np.dtype[np.float64]], int]:
    """Times [s] on the log's own axis, or from row 1 when they are an absolute epoch."""
    values = time_values(series, col, log=log)
    factor = _time_factor(values, col, unit, log=log)
    raw = _array(values)
    check_finite(raw, col, log=log)
    basis = time_basis(raw, factor, col, log=log)
    return seconds_of(raw, basis), basis.start_ns


@overload
def time_values(series: pd.Series[Any], col: str, *, log: str, row0: int = 0) -> pd.Series[Any]: ...
@overload
def time_values(
    series: np.ndarray[Any, Any], col: str, *, log: str, row0: int = 0
) -> np.ndarray[Any, Any]: ...
def time_values(series: Column, col: str, *, log: str, row0: int = 0) -> Column:
    """The time column's numbers (rows from `row0` on).

    Raises:
        LogFormatError: a value is true/false, empty or not a number.
    """
    values = _numeric(series)
    if values.dtype.kind == "b":
        raise LogFormatError(
            f"{log}: time column {col!r} holds true/false values, not times; name the time "
            "column with --time-column"
        )
    bad = _first_non_numeric(series, _floats(values), empty_is_bad=True)
    if bad is not None:
        cell = _cell(series, bad)
        what = "an empty cell" if _missing(cell) else repr(cell)
        raise LogFormatError(
            f"{log}: time column {col!r} has {what} in data row {row0 + bad + 1}, "
            "not a number; every row needs a time"
        )
    return values


def check_finite(raw: np.ndarray[Any, Any], col: str, *, log: str, row0: int = 0) -> None:
    """Raise LogFormatError naming the first time that is not finite (rows from `row0`)."""
    infinite = ~np.isfinite(raw.astype(float))
    if infinite.any():
        k = int(np.argmax(infinite))
        raise LogFormatError(
            f"{log}: time column {col!r} has {float(raw[k])} in data row {row0 + k + 1}, not a "
            "finite time; every row needs one"
        )


def time_basis(raw: np.ndarray[Any, Any], factor: float, col: str, *, log: str) -> TimeBasis:
    """The origin of a time column in `factor` seconds per unit, from its first value.

    Raises:
        LogFormatError: the first time is beyond the year 2262.
    """
    first = float(raw[0]) * factor
    if not abs(first) < _LAST_EPOCH_S:
        raise LogFormatError(
            f"{log}: time column {col!r} starts at {first:.6g} s, beyond the year 2262 where "
            "nanosecond clocks end; if the times are not seconds, give --time-unit (s, ms, us, ns)"
        )
    if first > _EPOCH_S:
        exact = raw.dtype.kind in "iu"
        start_ns = int(raw[0]) * round(factor * 1e9) if exact else round(first * 1e9)
        return TimeBasis(factor, raw[0], epoch=True, start_ns=start_ns)
    return TimeBasis(factor, raw[0], epoch=False, start_ns=0)


def seconds_of(
    raw: np.ndarray[Any, Any], basis: TimeBasis
) -> np.ndarray[Any, np.dtype[np.float64]]:
    """Time column values [its unit] → seconds on the log's axis."""
    relative = (raw - basis.first).astype(float) * basis.factor  # integer differences stay exact
    if basis.epoch:
        return np.asarray(relative)
    return np.asarray(relative + float(basis.first) * basis.factor)


def _screen_times(
    seconds: np.ndarray[Any, np.dtype[np.float64]], col: str, *, log: str
) -> tuple[
    np.ndarray[Any, np.dtype[np.float64]], np.ndarray[Any, np.dtype[np.bool_]] | None, str | None
]:
    """Far-off stamps dropped (`timecheck.far_stamps`), then the order checked.

    Returns the kept times, the mask of kept rows (None when all are) and a warning.

    Raises:
        LogFormatError: the times go backwards by more than rounding.
    """
    screened = far_stamps(seconds, what=f"{log}: time column {col!r}")
    keep = None if screened.warning is None else screened.keep
    kept = seconds if keep is None else seconds[keep]
    rows = np.arange(seconds.size) if keep is None else np.flatnonzero(keep)
    step = np.diff(kept)
    tolerance = _BACKWARDS_TOLERANCE * np.maximum(np.abs(kept[1:]), 1.0)
    if np.any(step < -tolerance):
        k = int(np.argmax(step < -tolerance)) + 1
        raise LogFormatError(
            f"{log}: time column {col!r} goes backwards at data row {int(rows[k]) + 1} "
            f"({kept[k]:.6g} s after {kept[k - 1]:.6g} s); sort the rows by time"
        )
    return kept, keep, screened.warning


def _missing(cell: object) -> bool:
    """Whether a cell as read is empty (NaN, None or pandas' NA)."""
    if isinstance(cell, float | np.floating):
        return math.isnan(cell)
    if isinstance(cell, int | str | np.integer):
        return False
    import pandas as pd  # noqa: PLC0415 - a cell pandas read

    return bool(pd.isna(cell))


@overload
def _numeric(series: pd.Series[Any]) -> pd.Series[Any]: ...
@overload
def _numeric(series: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]: ...
def _numeric(series: Column) -> Column:
    """Numbers of a column, NaN where a cell is not one (integers too long for a float too)."""
    if isinstance(series, np.ndarray):
        return series  # numbers only (`csv_numbers`)
    import pandas as pd  # noqa: PLC0415 - a column pandas read

    try:
        return pd.to_numeric(series, errors="coerce")
    except OverflowError:  # pandas gives up on a 400-digit integer instead of coercing it
        return pd.Series([_cell_number(v) for v in series], index=series.index, dtype=float)


def _cell_number(value: object) -> float:
    try:
        return float(str(value).strip())
    except (ValueError, OverflowError):
        return float("nan")


def _time_factor(values: Column, col: str, unit: str | None, *, log: str) -> float:
    if unit is not None:
        if unit not in TIME_UNITS:
            raise UsageError(f"--time-unit {unit!r}: use one of {', '.join(TIME_UNITS)}")
        return TIME_UNITS[unit]
    name, header_unit = split_unit(col)
    if header_unit is not None:
        if header_unit.lower() in TIME_UNITS:
            return TIME_UNITS[header_unit.lower()]
        raise LogFormatError(
            f"{log}: time column {col!r} is in {header_unit!r}; give --time-unit (s, ms, us, ns)"
        )
    suffix = name.lower().rsplit("_", 1)[-1] if "_" in name else ""
    if suffix in TIME_UNITS:
        return TIME_UNITS[suffix]
    if values.dtype.kind in "iu" and values.size > 1:
        if float(np.median(np.diff(_array(values)))) >= _INT_NS_MIN_STEP:
            return 1e-9
        raise LogFormatError(
            f"{log}: time column {col!r} holds small integers; say their unit with "
            "--time-unit (s, ms, us, ns)"
        )
    return 1.0


def _first_non_numeric(
    raw: Column,
    values: np.ndarray[Any, np.dtype[np.float64]],
    *,
    empty_is_bad: bool = False,
) -> int | None:
    missing = np.isnan(values)
    if not missing.any():
        return None
    if isinstance(raw, np.ndarray):  # numbers only: NaN is an empty cell
        return int(np.argmax(missing)) if empty_is_bad else None
    blank = raw.isna().to_numpy() | raw.astype(str).str.strip().isin(["", "nan", "NaN"]).to_numpy()
    bad = missing if empty_is_bad else (missing & ~blank)
    return int(np.argmax(bad)) if bad.any() else None


def _specs(
    columns: list[str], tcol: str, channel_map: ChannelMap | None, *, log: str
) -> dict[str, tuple[str, float]]:
    if channel_map is not None:
        out: dict[str, tuple[str, float]] = {}
        for spec in channel_map.values():
            if spec.column is None:
                raise ChannelError(
                    f"{log}: {spec.name} maps to topic {spec.topic!r} ({spec.entry()}); "
                    "a CSV needs column = ..."
                )
            if spec.column not in columns:
                others = [c for c in columns if c != tcol]
                raise ChannelError(
                    f"{log}: column {spec.column!r} ({spec.entry()}) is not in the file"
                    f"{close_matches(spec.column, others)}; columns there: {', '.join(others)}"
                )
            out[spec.name] = (spec.column, spec.scale)
        return out
    found: dict[str, tuple[str, float]] = {}
    for col in columns:
        name, unit = split_unit(col)
        key = name.lower()
        if col == tcol or key not in CANONICAL_SIGNALS:
            continue
        if key in found:
            raise ChannelError(
                f"{log}: {key} found in two columns ({found[key][0]!r}, {col!r}); "
                "choose one with --channels"
            )
        scale = factor_to_si(unit, CANONICAL_SIGNALS[key].unit, what=f"{log}: column {col!r}")
        found[key] = (col, scale)
    return found


def _sidecar(path: Path) -> dict[str, dict[str, str]]:
    """Metadata of a simulated CSV (``<stem>.meta.json``), in the MCAP record's form."""
    sidecar = path.with_name(f"{path.stem}.meta.json")
    if not sidecar.is_file():
        return {}
    try:
        raw = json.loads(sidecar.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(raw, dict):
        return {}
    flat = {k: v if isinstance(v, str) else json.dumps(v, sort_keys=True) for k, v in raw.items()}
    return {"trfc.simulation": flat}
