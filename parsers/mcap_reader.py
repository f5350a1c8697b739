"""MCAP logs (JSON, ROS 2 CDR, protobuf; zstd, lz4 or no compression) into canonical signals.

One sequential pass over the records (decoded with the mcap library's record classes), so
indexed and unindexed files read alike and a truncated file keeps everything before the cut.
Chunks are read, decompressed, CRC-checked and their records found, then decoded in bulk
(`mcap_records`); within `mcap_ahead.linear_ahead` the first steps run a few MiB ahead on a
second thread (off by default: it cost more than it saved here). A corrupt chunk is
skipped with a warning that says what was lost.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Message, Metadata, Schema
from trfc.errors import ChannelError, LogFormatError, reading
from trfc.parsers.channels import ChannelMap, close_matches
from trfc.parsers.mcap_ahead import Ahead, threads_allowed, worked_ahead
from trfc.parsers.mcap_decode import ChannelPlan, DecoderCache, json_chunk, make_plan
from trfc.parsers.mcap_records import (
    OPCODE_CHANNEL,
    OPCODE_MESSAGE,
    OPCODE_SCHEMA,
    ByteArray,
    IntArray,
    channel_rows,
    crc32,
    gather,
    inflate_whole,
    log_times_ns,
    record_offsets,
)
from trfc.parsers.mcap_select import read_selected, select, skipped_sources
from trfc.parsers.series import (
    ClockStats,
    LogData,
    PartialRead,
    SourceStats,
    TimeSeries,
    clock_stats,
    source_stats,
)
from trfc.parsers.signals import CANONICAL_SIGNALS
from trfc.parsers.timecheck import OUTLIER_MIN_S, far_stamps

MAGIC = b"\x89MCAP0\r\n"

_STREAM_ERRORS = (McapError, struct.error, EOFError, ValueError, UnicodeDecodeError, OverflowError)
"""What the mcap library raises on a cut or garbled record stream."""


@dataclass
class _State:
    log: str
    channel_map: ChannelMap | None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    plans: dict[int, ChannelPlan] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    skipped_messages: int = 0
    data_end_seen: bool = False
    decoders: DecoderCache = field(default_factory=DecoderCache)
    """This file's decoders (never another file's: schema ids are per file)."""


class McapReader:
    """Reader for ``.mcap`` files (see `parsers.registry.LogReader`)."""

    format = "mcap"
    suffixes: tuple[str, ...] = (".mcap",)

    def read(
        self, path: Path, *, channel_map: ChannelMap | None = None, **_: str | None
    ) -> LogData:
        """Read every canonical signal of `path` (see `read_mcap`)."""
        return read_mcap(path, channel_map=channel_map)


def read_mcap(path: Path, *, channel_map: ChannelMap | None = None) -> LogData:
    """Read the canonical signals of an MCAP file.

    Without `channel_map`, topics whose last element is a canonical name (``/eps/steer_speed``)
    and top-level numeric fields with a canonical name are taken. Times are log times.

    Raises:
        InputFileError: the file is missing or unreadable.
        LogFormatError: not an MCAP file, nothing readable in it, or a needed topic undecodable.
        ChannelError: a mapped topic or field is not there, or a signal is found twice.
    """
    log = path.name
    size = _check_file(path)
    partial = _read_selected(path, size, channel_map, log)  # mcap_select; None: read it all
    if partial is not None:
        return partial
    state = _State(log=log, channel_map=channel_map)
    with path.open("rb") as stream:
        stream.seek(len(MAGIC))
        good = len(MAGIC)
        # records read, chunks decompressed and checked (ahead only within `linear_ahead`)
        with worked_ahead(_placed(stream, size), _held_bytes) as records:
            while True:
                try:  # only reading the record stream is salvaged; decoding errors are not
                    record, end = next(records)
                except StopIteration:
                    break
                except _STREAM_ERRORS as err:
                    state.warnings.append(_truncation_warning(state, good, size, err))
                    break
                _dispatch(record, state)
                good = end
    return _finish(path, state)


@dataclass(frozen=True)
class Inflated:
    """A chunk record decompressed, checked and its records found (`inflated`), ahead."""

    uncompressed_size: int
    """Its header's uncompressed size [bytes]."""
    message_start_time: int
    """Its header's first log time [ns]."""
    message_end_time: int
    """Its header's last log time [ns]."""
    records: ChunkRecords | None
    """Its records, or None when they could not be had (`reason`)."""
    reason: str = ""
    """Why the chunk is skipped (the warning's end), when `records` is None."""


def inflated(chunk: Chunk) -> Inflated:
    """`chunk` decompressed, CRC-checked and its records found, or the reason they are not."""
    data, reason = _decompress(chunk)
    records = None
    if data is not None:
        records, reason = chunk_records(data)
    return Inflated(
        chunk.uncompressed_size, chunk.message_start_time, chunk.message_end_time, records, reason
    )


def _placed(stream: IO[bytes], size: int) -> Iterator[tuple[object, int]]:
    """`_records` with chunks `inflated`, each with the file offset after it."""
    for record in _records(stream, size):
        yield (inflated(record) if isinstance(record, Chunk) else record), stream.tell()


def _held_bytes(placed: tuple[object, int]) -> int:
    return _record_bytes(placed[0])


def _record_bytes(record: object) -> int:
    """The bytes `record` holds (for `Ahead`'s budget)."""
    if isinstance(record, Inflated):
        return record.records.buf.size if record.records else 0
    data = getattr(record, "data", None)
    return len(data) if isinstance(data, bytes | bytearray | memoryview) else 0


def _read_selected(
    path: Path, size: int, channel_map: ChannelMap | None, log: str
) -> LogData | None:
    """Only the chunks holding needed channels (`mcap_select`), or None to read the whole file."""
    state = _State(log=log, channel_map=channel_map)
    with path.open("rb") as stream:
        selection = select(stream, size, channel_map)
        if selection is None:
            return None

        def produce(put: Callable[[object, int], None]) -> PartialRead:
            def ahead(record: object) -> None:  # the chunk's records found here too
                done = inflated(record) if isinstance(record, Chunk) else record
                put(done, _record_bytes(done))

            return read_selected(stream, size, selection, ahead)

        partial: PartialRead | None
        try:  # the chunks read, decompressed and checked on a second thread (`mcap_ahead`)
            if not threads_allowed():
                partial = read_selected(stream, size, selection, lambda r: _dispatch(r, state))
            else:
                with Ahead(produce) as ahead:
                    for record in ahead:
                        _dispatch(record, state)
                    partial = ahead.result
        except (ChannelError, LogFormatError):
            raise
        except _STREAM_ERRORS:
            return None  # the summary promised more than the file holds: read it linearly
    assert partial is not None  # noqa: S101 - produce returned
    data = _finish(path, state)
    return skipped_sources(data, selection, partial)


_PARSED: dict[int, Any] = {
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.CHUNK: Chunk,
    Opcode.METADATA: Metadata,
    Opcode.DATA_END: DataEnd,
}
"""Records decoded with the mcap library's record classes; all others are skipped unread."""


def _records(stream: IO[bytes], size: int) -> Iterator[object]:
    """The data records of an MCAP, in file order, up to the footer (None for skipped ones).

    Indexes, statistics and summary records are skipped without parsing: they describe the
    data this pass reads anyway, and parsing message indexes costs more than the messages.

    Raises:
        EndOfFile: the file ends before its footer (truncated).
        ValueError: a record's length runs past the end of the file (garbled or truncated).
    """
    while True:
        header = stream.read(9)
        if len(header) < 9:  # noqa: PLR2004 - opcode and length
            raise EndOfFile
        opcode, length = struct.unpack("<BQ", header)
        if length > size - stream.tell():
            msg = f"record of {length} bytes runs past the end of the file"
            raise ValueError(msg)
        if opcode == Opcode.FOOTER:
            return
        if opcode == Opcode.MESSAGE:
            content = stream.read(length)
            yield Message.read(ReadDataStream(io.BytesIO(content)), length)
        elif opcode in _PARSED:
            content = stream.read(length)
            yield _PARSED[opcode].read(ReadDataStream(io.BytesIO(content)))
        else:
            stream.seek(length, io.SEEK_CUR)
            yield None


def _check_file(path: Path) -> int:
    with reading(path), path.open("rb") as f:
        head = f.read(len(MAGIC))
        f.seek(0, 2)
        size = f.tell()
    if size == 0:
        raise LogFormatError(f"{path.name}: the file is empty (0 bytes); record the drive again")
    if head != MAGIC:
        raise LogFormatError(
            f"{path.name}: not an MCAP file (it does not start with the MCAP magic bytes); "
            "convert it, e.g. a ROS 2 .db3 bag with 'ros2 bag convert', or use a .csv export"
        )
    return size


def _dispatch(record: object, state: _State) -> None:
    if isinstance(record, Schema):
        state.schemas[record.id] = record
    elif isinstance(record, Channel):
        state.channels[record.id] = record
    elif isinstance(record, Chunk | Inflated):
        _chunk(record, state)
    elif isinstance(record, Message):
        _message(record, state)
    elif isinstance(record, Metadata):
        state.metadata[record.name] = dict(record.metadata)
    elif isinstance(record, DataEnd):
        state.data_end_seen = True


def _plan(channel_id: int, payload: bytes, state: _State) -> ChannelPlan | None:
    plan = state.plans.get(channel_id)
    if plan is None:
        channel = state.channels.get(channel_id)
        if channel is None:
            return None  # message before its channel: not valid MCAP, counted as skipped
        schema = state.schemas.get(channel.schema_id)
        plan = make_plan(
            channel,
            schema,
            payload,
            channel_map=state.channel_map,
            log=state.log,
            decoders=state.decoders,
        )
        state.plans[channel_id] = plan
    return plan


def _message(message: Message, state: _State) -> None:
    plan = _plan(message.channel_id, message.data, state)
    if plan is None:
        state.skipped_messages += 1
        return
    log_time = log_times_ns(np.array([message.log_time], dtype=np.uint64))
    plan.add_payloads([message.data], log_time, state.log)


def _chunk(chunk: Chunk | Inflated, state: _State) -> None:
    if isinstance(chunk, Chunk):
        chunk = inflated(chunk)
    records = chunk.records
    if records is None:
        _skip_chunk(chunk, state, chunk.reason)
        return
    for record in records.inner:
        _dispatch(record, state)
    buf = records.buf
    # a chunk of JSON messages only, every channel known: decoded in one call where it can be
    whole = [(cid, rec) for cid, rec, _, _ in records.channels] if not records.inner else []
    bulk = json_chunk(buf, records.messages, whole, state.plans) if whole else {}
    for cid, rec, log_times, first_payload in records.channels:
        plan = _plan(cid, first_payload, state)
        if plan is None:
            state.skipped_messages += rec.size
            continue
        columns = bulk.get(cid)
        if columns is not None:
            plan.keep(log_times, columns)
        else:
            plan.add(buf, rec, log_times, state.log)


@dataclass(frozen=True)
class ChunkRecords:
    """The records of a decompressed chunk, found (`chunk_records`) before they are decoded."""

    buf: ByteArray
    """The chunk's records as bytes."""
    inner: list[Schema | Channel | None]
    """Its schema and channel records (None for other records that are not messages)."""
    channels: list[tuple[int, IntArray, IntArray, bytes]]
    """Per channel id, ascending: its message records' offsets in `buf`, their log times
    [ns] and the first message's payload (for the channel's plan)."""
    messages: IntArray
    """Every message record's offset in `buf`, ascending."""


def chunk_records(data: bytes) -> tuple[ChunkRecords | None, str]:
    """The records of a chunk's `data`, or None and why they cannot be read."""
    buf = np.frombuffer(data, dtype=np.uint8)
    try:
        offsets, opcodes, lengths = record_offsets(buf)
    except ValueError as err:
        return None, f"its records are garbled ({err})"
    try:
        inner = [
            _inner_record(int(opcodes[k]), data[offsets[k] + 9 : offsets[k] + 9 + lengths[k]])
            for k in np.flatnonzero(opcodes != OPCODE_MESSAGE).tolist()
        ]
    except _STREAM_ERRORS as err:
        return None, f"a schema or channel record in it is garbled ({err})"
    messages = offsets[opcodes == OPCODE_MESSAGE]
    channels = []
    if messages.size:
        channel_ids = gather(buf, messages + 9, "<u2").astype(np.int64)
        log_times = log_times_ns(np.asarray(gather(buf, messages + 15, "<u8"), dtype=np.uint64))
        for cid, mine in channel_rows(channel_ids):
            rec = messages[mine]
            first = int(rec[0])
            first_len = int(lengths[np.searchsorted(offsets, first)]) - 22
            # a copy: a slice's view would keep every channel's times of the chunk alive
            times = np.ascontiguousarray(log_times[mine])
            channels.append((cid, rec, times, data[first + 31 : first + 31 + first_len]))
    return ChunkRecords(buf, inner, channels, messages), ""


def _inner_record(opcode: int, content: bytes) -> Schema | Channel | None:
    stream = ReadDataStream(io.BytesIO(content))
    record: Schema | Channel | None = None
    if opcode == OPCODE_SCHEMA:
        record = Schema.read(stream)
    elif opcode == OPCODE_CHANNEL:
        record = Channel.read(stream)
    return record


MAX_CHUNK_BYTES = 1 << 30
"""Largest decompressed chunk read [bytes] (writers make chunks of a few MiB)."""
MAX_EXPANSION = {"zstd": 32768, "lz4": 256}
"""Most a compressed stream can expand: zstd's densest block is 4 bytes for 128 KiB, an lz4
sequence adds at most 255 bytes per byte. A header claiming more is corrupt."""
_PIECE = 1 << 20
"""Decompressed bytes read at a time [bytes]."""


def _decompress(chunk: Chunk) -> tuple[bytes | None, str]:
    """The chunk's records, or None and why they cannot be had within bounds.

    The header's uncompressed size is checked before anything is allocated, and the stream
    is inflated in pieces that stop one piece past that size: a 200-byte chunk claiming a
    terabyte costs nothing.
    """
    claimed = chunk.uncompressed_size
    compression = chunk.compression
    if compression not in {"", *MAX_EXPANSION}:
        return None, f"its compression {compression!r} is unknown"
    limit = min(MAX_CHUNK_BYTES, len(chunk.data) * MAX_EXPANSION.get(compression, 1))
    if claimed > limit:
        return None, (
            f"its header claims {claimed} bytes from {len(chunk.data)} stored, more than "
            f"{compression or 'an uncompressed chunk'} can hold ({limit} bytes at most)"
        )
    try:
        data = _inflate(chunk.data, compression, claimed)
    except (zstandard.ZstdError, RuntimeError, ValueError, MemoryError) as err:
        return None, f"it does not decompress ({err})"
    if len(data) != claimed:
        return None, "its size differs from its header"
    if chunk.uncompressed_crc and crc32(data) != chunk.uncompressed_crc:
        return None, "it fails its CRC check (corrupt bytes)"
    return bytes(data), ""


def _inflate(data: bytes, compression: str, claimed: int) -> bytes:
    """Decompress `data`, stopping once more than `claimed` bytes have come out."""
    if compression == "":
        return data
    whole = inflate_whole(data, compression, claimed)  # one call for the usual one-frame chunk
    if whole is not None:
        return whole
    out = bytearray()
    if compression == "zstd":
        reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
        while len(out) <= claimed:
            piece = reader.read(min(_PIECE, claimed + 1 - len(out)))
            if not piece:
                break
            out += piece
        return bytes(out)
    decompressor = lz4.frame.LZ4FrameDecompressor()
    rest = data
    while len(out) <= claimed and not decompressor.eof:
        piece = decompressor.decompress(rest, max_length=min(_PIECE, claimed + 1 - len(out)))
        rest = b""
        if not piece and decompressor.needs_input:
            break
        out += piece
    return bytes(out)


def _skip_chunk(chunk: Chunk | Inflated, state: _State, reason: str) -> None:
    state.warnings.append(
        f"{state.log}: skipped a chunk of {chunk.uncompressed_size} bytes with messages logged "
        f"between {chunk.message_start_time} and {chunk.message_end_time} ns: {reason}"
    )


def _truncation_warning(state: _State, good: int, size: int, err: Exception) -> str:
    kept = sum(sum(t.size for t in p.times) for p in state.plans.values())
    if isinstance(err, EndOfFile):
        what = "it ends before its footer"
    else:
        what = str(err) or type(err).__name__
    if state.data_end_seen:
        return (
            f"{state.log}: the summary section is cut off or garbled after byte {good} of {size} "
            f"({what}); all {kept} messages were read"
        )
    return (
        f"{state.log}: the file is cut off or garbled after byte {good} of {size} ({what}); "
        f"kept the {kept} messages before it, lost the last {size - good} bytes"
    )


def _finish(path: Path, state: _State) -> LogData:
    log = state.log
    plans = [p for p in state.plans.values() if p.times]
    if not plans:
        if state.warnings:
            raise LogFormatError(f"{log}: no message could be read; {state.warnings[0]}")
        raise LogFormatError(f"{log}: the file holds no messages")
    times_ns = [_drain(p.times) for p in plans]  # pieces freed as they are joined
    keeps = [_screen(plan, t_ns, state) for plan, t_ns in zip(plans, times_ns, strict=True)]
    t0 = min(
        int(t.min() if k is None else t[k].min()) for t, k in zip(times_ns, keeps, strict=True)
    )
    sources: list[SourceStats] = []
    found: dict[str, list[TimeSeries]] = {}
    for plan, t_all, keep in zip(plans, times_ns, keeps, strict=True):
        t_ns = t_all if keep is None else t_all[keep]
        time_s = _seconds_since(t_ns, t0)
        time_s.flags.writeable = False  # shared by the channel's signals, its clock computed once
        clock = clock_stats(time_s)
        sources.append(source_stats(plan.channel.topic, plan.kind, time_s, clock=clock))
        for series in _plan_series(plan, t_ns, time_s, keep, clock):
            found.setdefault(series.name, []).append(series)
    _check_map(state)
    signals: dict[str, TimeSeries] = {}
    for name, candidates in found.items():
        if len(candidates) > 1:
            raise ChannelError(
                f"{log}: {name} found in {len(candidates)} places "
                f"({'; '.join(c.source for c in candidates)}); choose one with --channels"
            )
        signals[name] = candidates[0]
    if state.skipped_messages:
        state.warnings.append(
            f"{log}: skipped {state.skipped_messages} messages of channels never declared"
        )
    return LogData(
        path=path,
        format="mcap",
        start_time_ns=t0,
        signals=signals,
        sources=tuple(sorted(sources, key=lambda s: s.name)),
        metadata=state.metadata,
        warnings=tuple(state.warnings),
    )


def _screen(plan: ChannelPlan, t_ns: np.ndarray, state: _State) -> np.ndarray | None:
    """The samples of `plan` to keep (`far_stamps`; None: all), its warning noted."""
    if _close_stamps(t_ns):
        return None
    screened = far_stamps(t_ns / 1e9, what=f"{state.log}: {plan.channel.topic}")
    if screened.warning is None:
        return None
    state.warnings.append(screened.warning)
    return screened.keep


def _close_stamps(t_ns: np.ndarray) -> bool:
    """No two consecutive stamps are far enough apart for `far_stamps` to drop one.

    Checked on the integers, without the conversion to seconds: steps under
    `OUTLIER_MIN_S` less a second stay under it in seconds whatever the rounding.
    """
    if t_ns.size < 2:  # noqa: PLR2004 - no step
        return True
    steps = np.diff(t_ns)
    bound = round((OUTLIER_MIN_S - 1.0) * 1e9)
    return bool(steps.max() <= bound and steps.min() >= -bound)


def _seconds_since(t_ns: np.ndarray, t0: int) -> np.ndarray:
    """(t_ns - t0) [s], exact in integers unless the span overflows them."""
    if int(t_ns.max()) - t0 < 1 << 62:
        # one array, not two: subtracted in integers (the loop follows the inputs), cast, divided
        seconds = np.empty(t_ns.size)
        np.subtract(t_ns, t0, out=seconds, casting="unsafe")
        seconds /= 1e9
        return seconds
    return np.asarray((t_ns.astype(np.float64) - float(t0)) / 1e9, dtype=np.float64)


def _plan_series(
    plan: ChannelPlan,
    t_ns: np.ndarray,
    time_s: np.ndarray,
    keep: np.ndarray | None,
    clock: ClockStats,
) -> list[TimeSeries]:
    """The channel's signals (far-off stamps not `keep`-t), sorted by log time.

    `clock` is `clock_stats(time_s)`, given to the signals when `time_s` is already sorted.
    """
    ordered = clock.increasing or bool(np.all(np.diff(t_ns) >= 0))
    order = None if ordered else np.argsort(t_ns, kind="stable")
    out = []
    for target in plan.targets:
        values = _drain(target.values)
        if keep is not None:
            values = values[keep]
        out.append(
            TimeSeries(
                name=target.name,
                unit=CANONICAL_SIGNALS[target.name].unit,
                time_s=time_s if order is None else time_s[order],
                values=values if order is None else values[order],
                source=target.describe(plan.channel.topic),
                known_clock=clock if order is None else None,
            )
        )
    return out


def _drain(pieces: list[np.ndarray]) -> np.ndarray:
    """Join `pieces` and empty the list, so peak memory holds one copy, not two."""
    joined = np.concatenate(pieces)
    pieces.clear()
    return joined


def _check_map(state: _State) -> None:
    topics = sorted({c.topic for c in state.channels.values()})
    for spec in (state.channel_map or {}).values():
        if spec.topic is None:
            raise ChannelError(
                f"{state.log}: {spec.name} maps to CSV column {spec.column!r} "
                f"({spec.entry()}); an MCAP needs topic = ..."
            )
        if spec.topic not in topics:
            raise ChannelError(
                f"{state.log}: topic {spec.topic!r} ({spec.entry()}) is not in the file"
                f"{close_matches(spec.topic, topics)}; topics there: {', '.join(topics)}"
            )
