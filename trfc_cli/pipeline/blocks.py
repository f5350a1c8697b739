"""A long CSV log read and resampled a block at a time: its analysis clocks, never it whole.

`trfc analyze` holds the analysis clocks of a log (its current and speed at 50 Hz and 250
Hz, and the gating signals there), 4-20 times smaller than the 1 kHz log. `read_clocked`
reads the file `csv_blocks.ROWS` rows at a time and hands every block to one
`clock_blocks.ClockStream` per subsystem, which resamples as soon as it can and forgets the
raw samples it no longer needs: memory holds the clocks and a few blocks of the log.

Whole-log statistics (docs/memory.md's table): the latency between current and speed comes
from the first `latency.SEARCH_SPAN_S` as in one pass (the first rows are held until they
cover it); the median sample periods from the first `clock_blocks.HEAD_INTERVALS`
intervals; the clocks' origin from the first samples, their end from the last; the
timestamp checks block by block (anything a check would warn about sends the log to the
one-pass reader, which says it). Each signal's first `HEAD_INTERVALS` samples stay in the
log's `signals` (for the sample-rate gate and `trfc inspect`'s view), and mu_ref only where
it changes (all that `analyze.reference_at` needs of it).

An MCAP log as large is read a chunk at a time the same way (`parsers/mcap_blocks.py`: its
message indexes first, for the exact medians and the origin). MDF4 and CAN logs are read in
one pass (their readers decode whole files).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeAlias

import numpy as np
from numpy.typing import NDArray
from trfc.identification.latency import SEARCH_SPAN_S, estimate_delay
from trfc.identification.overlap import ClockProgress
from trfc.identification.settings import SubsystemSettings
from trfc.parsers.channels import ChannelMap
from trfc.parsers.clock_blocks import (
    BLOCK_S,
    HEAD_INTERVALS,
    Clocked,
    ClockStream,
    NotStreamable,
)
from trfc.parsers.csv_blocks import ROWS, CsvBlocks
from trfc.parsers.csv_reader import CsvReader
from trfc.parsers.registry import READERS
from trfc.parsers.series import LogData, TimeSeries

if TYPE_CHECKING:
    from trfc.parsers.mcap_blocks import McapBlocks

FloatArray = NDArray[np.float64]

GATING = ("yaw_rate", "speed", "lateral_acceleration", "steering_angle")
"""Signals identify's gates interpolate onto each analysis clock."""
STREAM_MIN_BYTES = 256 << 20
"""CSV and MCAP files from this size on are read block by block (about 45 minutes of a 1 kHz
CSV log, 25-50 minutes of a ROS 2 MCAP); smaller ones in one pass, which is faster and the
same."""
_HEAD_MARGIN_S = 2.0
"""Held beyond the latency search's span: it takes samples up to a second past it [s]."""

Piece = tuple[FloatArray, FloatArray]
Reader: TypeAlias = "CsvBlocks | McapBlocks"


@dataclass(frozen=True)
class Streaming:
    """When and how `trfc analyze` reads a log block by block.

    The results do not depend on it beyond the round-off docs/memory.md states.
    """

    min_bytes: int = STREAM_MIN_BYTES
    """CSV and MCAP files from this size on are read block by block [bytes]."""
    block_s: float = BLOCK_S
    """Analysis-clock time resampled at once [s]."""
    rows: int = ROWS
    """Rows of the file parsed at once."""

    def applies(self, path: Path, channel_map: ChannelMap | None) -> bool:
        """Whether `path` is a CSV or MCAP log this large whose map derives nothing."""
        if not (path.suffix.lower() in CsvReader.suffixes or _is_mcap(path)) or not path.is_file():
            return False
        if channel_map and any(spec.derive for spec in channel_map.values()):
            return False
        return path.stat().st_size >= self.min_bytes


class _Kept:
    """What is kept of each signal as logged: the head, extents, and mu_ref's changes."""

    def __init__(self) -> None:
        self.head: dict[str, list[Piece]] = {}
        self.head_size: dict[str, int] = {}
        self.extents: dict[str, tuple[float, float, int]] = {}
        self.ref: list[Piece] = []
        self.ref_last = np.nan

    def add(self, name: str, t: FloatArray, v: FloatArray) -> None:
        if t.size == 0:
            return
        first, _, count = self.extents.get(name, (float(t[0]), 0.0, 0))
        self.extents[name] = (first, float(t[-1]), count + t.size)
        size = self.head_size.get(name, 0)
        if size <= HEAD_INTERVALS:
            take = HEAD_INTERVALS + 1 - size
            self.head.setdefault(name, []).append((t[:take], v[:take]))
            self.head_size[name] = size + min(take, t.size)
        if name == "mu_ref":  # the last value logged before a time is all that is used
            changed = np.r_[v[0] != self.ref_last, v[1:] != v[:-1]]
            self.ref.append((t[changed], v[changed]))
            self.ref_last = v[-1]

    def series(self, name: str, reader: Reader) -> TimeSeries:
        pieces = self.ref if name == "mu_ref" else self.head[name]
        return TimeSeries(
            name=name,
            unit=reader.unit(name),
            time_s=np.concatenate([t for t, _ in pieces]),
            values=np.concatenate([v for _, v in pieces]),
            source=reader.source(name),
        )


def read_clocked(
    path: Path,
    *,
    subsystems: Sequence[SubsystemSettings],
    channel_map: ChannelMap | None = None,
    time_column: str | None = None,
    time_unit: str | None = None,
    streaming: Streaming | None = None,
    workers: int | None = None,
    on_clock: Callable[[list[ClockProgress]], None] | None = None,
) -> tuple[LogData, dict[str, Clocked]]:
    """Read the CSV or MCAP log `path` block by block onto each subsystem's analysis clock.

    `workers` threads parse the file ahead of the resampling (`csv_blocks.frames`; default:
    one per core; 1 parses in the calling thread). `on_clock` is told after every block
    how far each clock is (`identification.overlap.Ahead.offer`: identification work that
    starts while the read goes on).

    Returns the log (its signals only in part: see the module docstring) and, per subsystem
    whose input and output it has, the signals on its clock, for `identify.identify`.

    Raises:
        NotStreamable: the log needs the one-pass read (which reports what is wrong).
        (and the one-pass reader's errors about the header)
    """
    streaming = streaming or Streaming()
    block_s = streaming.block_s
    reader: Reader = (
        _mcap_blocks(path, channel_map)
        if _is_mcap(path)
        else CsvBlocks(
            path,
            channel_map=channel_map,
            time_column=time_column,
            time_unit=time_unit,
            rows=streaming.rows,
            workers=workers,
        )
    )
    reader.time_pass()
    kept = _Kept()
    held: list[dict[str, Piece]] = []
    streams: dict[str, ClockStream] | None = None
    present: list[SubsystemSettings] = []
    resampled: set[str] = set()
    for block, until in reader.blocks():
        for name, (t, v) in block.items():
            kept.add(name, t, v)
        if streams is None:
            present = [
                s
                for s in subsystems
                if s.input_signal in reader.specs and s.output_signal in reader.specs
            ]
            resampled = {n for s in present for n in _resampled(s, reader)}
            held.append(block)
            if not _head_covers(kept, present):
                continue
            streams = _streams(kept, reader, present, block_s)
            _feed(streams, held, until)
            held = []
        else:
            _feed(streams, [block], until)
        if on_clock is not None:
            on_clock(_progress(streams, kept, reader, present))
    for name in resampled:  # their period is the time column's: a value in every row
        if name not in reader.full:
            raise NotStreamable(f"{name} has empty cells")
    if streams is None:  # a log shorter than the latency search's span
        streams = _streams(kept, reader, present, block_s)
        _feed(streams, held, np.inf)
    clocked = {}
    for s in present:
        stream = streams[s.name]
        stream.flush(final=True)
        clock, gating = stream.result()
        names = (s.input_signal, s.output_signal, s.torque_signal or "")
        clocked[s.name] = Clocked(
            clock=clock,
            gating=gating,
            delay_s=stream.signals[s.input_signal].shift_s,
            extents={n: kept.extents[n] for n in names if n in kept.extents},
            rates={n: 1.0 / _period(reader, n) for n in _resampled(s, reader)},
        )
    logged = set(kept.head) | ({"mu_ref"} if kept.ref else set())
    signals = {n: kept.series(n, reader) for n in sorted(logged, key=list(reader.specs).index)}
    return reader.log(signals), clocked


def _is_mcap(path: Path) -> bool:
    """Whether `path` is named as an MCAP log (by the registry, without importing its reader)."""
    reader = READERS.get(path.suffix.lower())
    return reader is not None and reader.format == "mcap"


def _mcap_blocks(path: Path, channel_map: ChannelMap | None) -> McapBlocks:
    """The MCAP block reader of `path`; its module (and the mcap library) loaded only now."""
    from trfc.parsers.mcap_blocks import McapBlocks  # noqa: PLC0415 - start-up of CSV runs

    return McapBlocks(path, channel_map=channel_map)


def _period(reader: Reader, name: str) -> float:
    """The median sample period of signal `name` [s] (a CSV's: its time column's)."""
    return reader.period_s if isinstance(reader, CsvBlocks) else reader.periods[name]


def _resampled(s: SubsystemSettings, reader: Reader) -> list[str]:
    """The signals of `s` that its clock resamples (not only interpolates)."""
    names = [s.input_signal, s.output_signal]
    torque = s.torque_signal
    return names + ([torque] if torque is not None and torque in reader.specs else [])


def _head_covers(kept: _Kept, present: list[SubsystemSettings]) -> bool:
    """Whether the rows held so far cover the latency search of every subsystem."""
    for s in present:
        start = max(kept.extents[s.input_signal][0], kept.extents[s.output_signal][0])
        if s.input_signal not in kept.extents or s.output_signal not in kept.extents:
            return False  # an MCAP's chunk may hold some of the signals only
        for n in (s.input_signal, s.output_signal, s.torque_signal):
            short = (
                n in kept.extents and kept.extents[n][1] <= start + SEARCH_SPAN_S + _HEAD_MARGIN_S
            )
            if n is not None and short:
                return False
    return True


def _streams(
    kept: _Kept, reader: Reader, present: list[SubsystemSettings], block_s: float
) -> dict[str, ClockStream]:
    """One stream per subsystem, its current shifted by the latency found in the head."""
    out = {}
    gating = [n for n in GATING if n in reader.specs]
    for s in present:
        torque_name = s.torque_signal if s.torque_signal in reader.specs else None
        periods = {n: _period(reader, n) for n in _resampled(s, reader)}
        torque = kept.series(torque_name, reader) if torque_name else None
        delay = estimate_delay(
            kept.series(s.input_signal, reader),
            kept.series(s.output_signal, reader),
            s,
            torque=torque,
        )
        names = [s.input_signal, s.output_signal] + ([torque_name] if torque_name else [])
        if set(names) & set(gating):  # one name, two uses: left to the one-pass read
            raise NotStreamable(f"{s.name}: a signal both resampled and gating")
        shifts = {s.input_signal: delay} | ({torque_name: delay} if torque_name else {})
        span = _span(reader)
        out[s.name] = ClockStream(
            names,
            s.rate_hz,
            gating=gating,
            shifts=shifts,
            block_s=block_s,
            periods=periods,
            capacity=math.floor(span * s.rate_hz + 1e-9) + 2,
        )
    return out


def _progress(
    streams: dict[str, ClockStream], kept: _Kept, reader: Reader, present: list[SubsystemSettings]
) -> list[ClockProgress]:
    """How far each clock is, with its final length predicted from the first pass."""
    ends = [n for s in present for n in (s.input_signal, s.output_signal)]
    first = min(kept.extents[n][0] for n in ends)  # as identify's estimate times start
    last = first + _span(reader)  # every signal taken to end with the log
    out = []
    for s in present:
        stream = streams[s.name]
        if stream.done == 0 or not stream.arrays:
            continue
        end = min(last + stream.signals[n].shift_s for n in _resampled(s, reader))
        samples = math.floor((end - stream.start_s) * s.rate_hz + 1e-9) + 1
        out.append(
            ClockProgress(s, stream.arrays, stream.done, stream.start_s, first, last, samples)
        )
    return out


def _span(reader: Reader) -> float:
    """The log's last timestamp less its first [s] (after `time_pass`)."""
    if not isinstance(reader, CsvBlocks):
        return reader.span_s
    assert reader.time_stats is not None  # noqa: S101 - time_pass() ran
    return reader.time_stats.end_s - reader.time_stats.start_s


def _feed(streams: dict[str, ClockStream], blocks: list[dict[str, Piece]], until: float) -> None:
    """Hand `blocks` to every stream, then resample what is complete before `until` [s]."""
    for stream in streams.values():
        for block in blocks:
            for name in stream.signals:
                if name in block:
                    stream.add(name, *block[name])
        stream.flush(until)
