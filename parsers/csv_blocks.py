"""A CSV log read a block of rows at a time, for logs too long to hold whole.

`CsvBlocks` reads the time column alone first (`time_pass`: its exact median interval, which
the resampling needs before the first block, and the statistics of every full column), then
yields the canonical signals of `ROWS` rows at a time, with the conventions of
`csv_reader.read_csv` for the whole file (time column, unit and origin from the first rows;
empty cells left out; scales applied), and gathers each column's statistics for `trfc
inspect` and summary.json on the way. Whatever the one-pass reader would warn about or refuse (a
far-off stamp, times going back, a cell that is not a number, an empty column...) raises
`clock_blocks.NotStreamable` instead, so that the caller reads the file in one pass and
reports it in the one-pass reader's words.

A plain file (`csv_reader.dialect`) is parsed on a pool of threads (`frames`): the calling
thread cuts it into pieces of `ROWS` lines and each piece is parsed, with the header line
before it, by pandas' C parser (which releases the GIL), a few pieces ahead of the caller,
so that the parse runs beside the caller's resampling and on both cores. The frames are
pandas' own chunks, in order (a blank line, which pandas skips, makes a piece a row
shorter); what cannot be cut at line ends (a quoted field holding a line break: the piece
before the cut then ends inside the quotes and fails to parse) raises as a parse error,
which sends the log to the one-pass reader.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import os
from collections import deque
from collections.abc import Generator, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from trfc.errors import TrfcError
from trfc.parsers.channels import ChannelMap
from trfc.parsers.clock_blocks import NotStreamable
from trfc.parsers.csv_reader import (
    HANDLED,
    TimeBasis,
    _first_non_numeric,
    _numeric,
    _sidecar,
    _specs,
    _time_column,
    _time_factor,
    check_finite,
    dialect,
    seconds_of,
    time_basis,
    time_values,
)
from trfc.parsers.series import GAP_PERIODS, LogData, SourceStats, TimeSeries
from trfc.parsers.signals import CANONICAL_SIGNALS
from trfc.parsers.timecheck import OUTLIER_RUN, far_stamps

if TYPE_CHECKING:
    import pandas as pd

FloatArray = NDArray[np.float64]
ROWS = 1 << 17
"""Rows parsed at once."""
_CONTEXT = 4 * OUTLIER_RUN
"""Rows of the block before that the far-off stamp check sees again."""
_AHEAD = 2
"""Ranges parsed ahead of the caller per thread (memory: a few blocks of the file)."""


def frames(
    path: Path,
    options: dict[str, Any],
    *,
    rows: int,
    threads: int,
    usecols: list[str] | None = None,
) -> Generator[pd.DataFrame, None, None]:
    """`pandas.read_csv(path, chunksize=rows, usecols=usecols, **options)`'s chunks, in order.

    With `threads` (1 or more) and options without comment handling, parsed on that many
    threads beside the caller, `rows` lines at a time (see the module docstring);
    otherwise (0 threads) by pandas' own chunked reader, in the calling thread.

    Raises:
        pandas.errors.ParserError, UnicodeDecodeError, ValueError: as pandas raises them.
    """
    import pandas as pd  # noqa: PLC0415 - streamed logs only: a short log's analyze starts without

    with path.open("rb") as f:
        header = f.readline(1 << 20)
        sample = f.read(1 << 16)
    one_line = header.endswith(b"\n") and b"\r" not in header.rstrip(b"\r\n")
    if threads < 1 or "comment" in options or not header.strip() or not one_line:
        with pd.read_csv(path, chunksize=rows, usecols=usecols, **options) as chunks:
            yield from chunks
        return
    per_row = len(sample) / max(sample.count(b"\n"), 1)
    pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="trfc-csv")
    pending: deque[Future[pd.DataFrame]] = deque()
    try:
        for body in _bodies(path, len(header), rows, guess=max(round(per_row * rows), 1)):
            pending.append(pool.submit(_parse_body, header, body, usecols, options))
            if len(pending) >= threads * _AHEAD:
                yield from _nonempty(pending.popleft().result())
        while pending:
            yield from _nonempty(pending.popleft().result())
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _nonempty(frame: pd.DataFrame) -> Iterator[pd.DataFrame]:
    """`frame` unless it has no rows (a piece of blank lines: pandas' chunks have rows)."""
    if frame.shape[0]:
        yield frame


def _bodies(path: Path, start: int, rows: int, *, guess: int) -> Iterator[memoryview]:
    """The lines of `path` from byte `start` on, `rows` at a time (`guess`: their bytes).

    Each byte is read once and its line ends counted once; a piece's bytes are not copied.
    """
    with path.open("rb") as f:
        position = start
        while True:
            f.seek(position)
            data = f.read(guess)
            ended = len(data) < guess
            have = data.count(b"\n")
            while have < rows and not ended:  # lines longer than guessed: read on
                more = f.read(max(guess // 8, 1 << 12))
                ended = not more
                data += more
                have += more.count(b"\n")
            lines = have + (not data.endswith(b"\n"))  # the last line may lack its end
            if ended and lines <= rows:
                if data:
                    yield memoryview(data)
                return
            end = len(data)
            for _ in range(have - rows):  # back to the end of line `rows` (a few lines)
                end = data.rfind(b"\n", 0, end)
            cut = data.rfind(b"\n", 0, end) + 1
            yield memoryview(data)[:cut]
            position += cut
            guess = cut + cut // 64 + 256  # the next piece's lines are about as long


def _parse_body(
    header: bytes, body: memoryview, usecols: list[str] | None, options: dict[str, Any]
) -> pd.DataFrame:
    """The rows of `body` under the `header` line, as pandas parses them."""
    import pandas as pd  # noqa: PLC0415 - streamed logs only: a short log's analyze starts without

    frame: pd.DataFrame = pd.read_csv(io.BytesIO(header + body), usecols=usecols, **options)
    return frame


def _numeric_dtypes(frame: pd.DataFrame) -> bool:
    """Whether every column of `frame` is of a numeric dtype."""
    import pandas as pd  # noqa: PLC0415 - see `frames`

    return all(pd.api.types.is_numeric_dtype(d) for d in frame.dtypes)


class _Stats:
    """A column's `SourceStats`, gathered block by block.

    A column with a value in every row has the time column's statistics (`time_pass`); one
    with empty cells from its first block on keeps its own intervals (such columns are
    usually slow signals, few samples); one whose empty cells begin later would need the
    intervals of the blocks before, so the log is left to the one-pass reader.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.kinds: set[str] = set()
        self.full = True
        self.blocks = 0
        self.count = 0
        self.first = self.last = math.nan
        self.steps: list[FloatArray] = []

    def add(self, t: FloatArray, *, full: bool, kind: str) -> None:
        self.kinds.add(kind)
        self.blocks += 1
        if self.full and not full:
            if self.blocks > 1:
                raise NotStreamable(f"column {self.name!r} has empty cells from a later block")
            self.full = False
        if self.full or t.size == 0:
            return
        self.steps.append(np.diff(t) if self.count == 0 else np.diff(np.r_[self.last, t]))
        if self.count == 0:
            self.first = float(t[0])
        self.count += t.size
        self.last = float(t[-1])

    def stats(self, whole: SourceStats) -> SourceStats:
        kind = "float64" if "float64" in self.kinds else next(iter(self.kinds))
        if self.full:
            return dataclasses.replace(whole, name=self.name, kind=kind)
        if self.count == 0:
            return SourceStats(self.name, kind, 0, np.nan, np.nan, np.nan, 0, np.nan)
        if self.count == 1:
            return SourceStats(self.name, kind, 1, self.first, self.first, np.nan, 0, 0.0)
        dt = np.concatenate(self.steps)
        period = float(np.median(dt))
        gaps = int(np.count_nonzero(dt > GAP_PERIODS * period)) if period > 0 else 0
        rate = 1.0 / period if period > 0 else np.inf
        return SourceStats(
            self.name, kind, self.count, self.first, self.last, rate, gaps, float(dt.max())
        )


class CsvBlocks:
    """The canonical signals of a CSV file, `ROWS` rows at a time (see the module docstring)."""

    def __init__(
        self,
        path: Path,
        *,
        channel_map: ChannelMap | None = None,
        time_column: str | None = None,
        time_unit: str | None = None,
        rows: int = ROWS,
        workers: int | None = None,
    ) -> None:
        """Prepare to read `path` as `csv_reader.read_csv` would (nothing is read yet).

        `workers` is the cores to use (default: all; 1: the calling thread only): the time
        pass parses on that many threads, the blocks on one fewer beside the caller, which
        resamples meanwhile (`pipeline.blocks`).
        """
        self.path = path
        self.workers = workers if workers is not None else (os.cpu_count() or 1)
        self.channel_map = channel_map
        self.time_column = time_column
        self.time_unit = time_unit
        self.rows = rows
        self.basis: TimeBasis | None = None
        self.specs: dict[str, tuple[str, float]] = {}
        self.stats: dict[str, _Stats] = {}
        self.tcol = ""
        self.period_s = math.nan
        """Median interval of the time column [s] (`time_pass`)."""
        self.time_stats: SourceStats | None = None
        self.full: set[str] = set()
        """The signals whose every row has a value: their period is `period_s`."""

    def time_pass(self) -> None:
        """Read the time column alone (a cheap first pass): its exact median interval.

        Sets `period_s` and `time_stats` (the statistics of every column without empty
        cells), as the one-pass reader computes them from the whole column.

        Raises:
            NotStreamable: the file needs the one-pass reader (which says why, if it is
                wrong).
        """
        import pandas as pd  # noqa: PLC0415 - see `frames`

        log = self.path.name
        steps: list[FloatArray] = []
        first = last = math.nan
        count = 0
        basis: TimeBasis | None = None
        try:
            options, plain = dialect(self.path)
            if not plain:
                options |= HANDLED
            header = pd.read_csv(self.path, nrows=0, **options)
            tcol = _time_column([str(c) for c in header.columns], self.time_column, log=log)
            threads = self.workers if self.workers > 1 else 0
            chunks = frames(self.path, options, rows=self.rows, threads=threads, usecols=[tcol])
            with contextlib.closing(chunks):  # its threads end however the loop ends
                for frame in chunks:
                    column = frame[tcol]
                    if basis is None:
                        if frame.shape[0] == 0:
                            raise NotStreamable("no rows")
                        values = time_values(column, tcol, log=log)
                        factor = _time_factor(values, tcol, self.time_unit, log=log)
                        raw = values.to_numpy()
                        check_finite(raw, tcol, log=log)
                        basis = time_basis(raw, factor, tcol, log=log)
                    raw = time_values(column, tcol, log=log).to_numpy()
                    if raw.dtype.kind != np.asarray(basis.first).dtype.kind:
                        raise NotStreamable("the time column changes type")
                    check_finite(raw, tcol, log=log)
                    t = seconds_of(raw, basis)
                    if t.size == 0:
                        continue
                    steps.append(np.diff(t) if count == 0 else np.diff(np.r_[last, t]))
                    first = float(t[0]) if count == 0 else first
                    count += t.size
                    last = float(t[-1])
        except (TrfcError, pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
            raise NotStreamable(str(err)) from err
        if count < 2:  # noqa: PLR2004
            raise NotStreamable("too few rows")
        dt = np.concatenate(steps)
        steps.clear()
        longest = float(dt.max())
        period = float(np.median(dt, overwrite_input=True))  # reordered, the same values
        gaps = int(np.count_nonzero(dt > GAP_PERIODS * period)) if period > 0 else 0
        del dt
        rate = 1.0 / period if period > 0 else np.inf
        self.period_s = period
        self.time_stats = SourceStats(tcol, "", count, first, last, rate, gaps, longest)

    def blocks(self) -> Iterator[tuple[dict[str, tuple[FloatArray, FloatArray]], float]]:
        """Per block: each signal's (times [s], values [SI]), and the block's last time [s].

        Raises:
            NotStreamable: the file needs the one-pass reader (which says why, if it is
                wrong: no time column, a mapped column missing, a cell not a number...).
        """
        import pandas as pd  # noqa: PLC0415 - see `frames`

        log = self.path.name
        row0 = 0
        tail = np.empty(0)
        try:
            options, plain = dialect(self.path)
            if not plain:
                options |= HANDLED
            chunks = frames(self.path, options, rows=self.rows, threads=self.workers - 1)
            with contextlib.closing(chunks):  # its threads end however the loop ends
                for frame in chunks:
                    if self.basis is None:
                        self._start(frame, log=log)
                    t = self._times(frame, row0, log=log)
                    self._screen(np.r_[tail, t], log=log)
                    tail = np.r_[tail, t][-_CONTEXT:]
                    yield self._signals(frame, t), float(tail[-1]) if tail.size else -math.inf
                    row0 += frame.shape[0]
        except (TrfcError, pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
            raise NotStreamable(str(err)) from err
        if self.basis is None or row0 == 0:
            raise NotStreamable("no rows")
        for name, (col, _) in self.specs.items():
            if not self.stats[col].full and self.stats[col].count == 0:
                raise NotStreamable(f"{name} has no values")
        self.full = {name for name, (col, _) in self.specs.items() if self.stats[col].full}

    @staticmethod
    def _screen(t: FloatArray, *, log: str) -> None:
        """What the one-pass reader would warn about or refuse in the block's times `t`."""
        if far_stamps(t, what=log).warning is not None:
            raise NotStreamable("a far-off stamp")
        if bool(np.any(np.diff(t) < 0)):
            raise NotStreamable("times go back")

    def _start(self, frame: pd.DataFrame, *, log: str) -> None:
        if not _numeric_dtypes(frame):
            raise NotStreamable("a column is not numbers")
        columns = [str(c) for c in frame.columns]
        self.tcol = _time_column(columns, self.time_column, log=log)
        self.specs = _specs(columns, self.tcol, self.channel_map, log=log)
        if frame.shape[0] == 0:
            raise NotStreamable("no rows")
        values = time_values(frame[self.tcol], self.tcol, log=log)
        factor = _time_factor(values, self.tcol, self.time_unit, log=log)
        raw = values.to_numpy()
        check_finite(raw, self.tcol, log=log)
        self.basis = time_basis(raw, factor, self.tcol, log=log)
        self.kind = raw.dtype.kind
        self.stats = {c: _Stats(c) for c in columns if c != self.tcol}

    def _times(self, frame: pd.DataFrame, row0: int, *, log: str) -> FloatArray:
        assert self.basis is not None  # noqa: S101 - set by _start
        if not _numeric_dtypes(frame):
            raise NotStreamable("a column is not numbers")
        values = time_values(frame[self.tcol], self.tcol, log=log, row0=row0)
        raw = values.to_numpy()
        if raw.dtype.kind != self.kind:  # the one-pass column would be of one type
            raise NotStreamable("the time column changes type")
        check_finite(raw, self.tcol, log=log, row0=row0)
        return seconds_of(raw, self.basis)

    def _signals(
        self, frame: pd.DataFrame, t: FloatArray
    ) -> dict[str, tuple[FloatArray, FloatArray]]:
        numeric: dict[str, tuple[FloatArray, NDArray[np.bool_] | None]] = {}
        for col, stats in self.stats.items():
            values = _numeric(frame[col]).to_numpy(dtype=float)
            missing = np.isnan(values)
            full = not bool(missing.any())
            numeric[col] = (values, None if full else ~missing)
            stats.add(t if full else t[~missing], full=full, kind=str(frame[col].dtype))
        out = {}
        for name, (col, scale) in self.specs.items():
            values, keep = numeric[col]
            if keep is None:  # a value in every row (the usual): no mask, no copy to take
                out[name] = (t, values * scale)
                continue
            if _first_non_numeric(frame[col], values) is not None:
                raise NotStreamable(f"column {col!r} has a cell that is not a number")
            out[name] = (t[keep], values[keep] * scale)
        return out

    def log(self, signals: dict[str, TimeSeries]) -> LogData:
        """The log's inventory after `blocks` ran out, holding `signals` (what the caller kept).

        `signals` are whatever the caller kept of each signal (see `pipeline.blocks`).
        """
        assert self.basis is not None  # noqa: S101 - blocks() ran
        assert self.time_stats is not None  # noqa: S101 - time_pass() ran
        whole = self.time_stats
        return LogData(
            path=self.path,
            format="csv",
            start_time_ns=self.basis.start_ns,
            signals=signals,
            sources=tuple(s.stats(whole) for s in self.stats.values()),
            metadata=_sidecar(self.path),
        )

    def source(self, name: str) -> str:
        """Where signal `name` came from, as the one-pass reader says it."""
        col, scale = self.specs[name]
        return f"{col}" + (f" × {scale:g}" if scale != 1.0 else "")

    def unit(self, name: str) -> str:
        """The SI unit of signal `name`."""
        return CANONICAL_SIGNALS[name].unit
