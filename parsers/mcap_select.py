"""Selective MCAP reading: only what the channels trfc needs occupy, found in the summary.

A bag with a camera topic is mostly camera bytes that trfc never decodes. When the file
has an intact summary (its CRC checks) with chunk indexes that list each chunk's channels,
the chunks holding none of the needed channels are not read at all. A chunk that holds
both is read in part: up to its last needed message when that comes early (a frame
closing the chunk), else decompressed whole, checked against its CRC, and only the needed
messages' records, found by the chunk's message indexes, handed to the reader (frames amid
the signals). Needed are the mapped topics with a channel map; without one, every channel
except those that cannot carry a canonical signal (an encoding trfc does not decode, or a
ROS 2 schema with no numeric field named like a canonical signal on a topic not named
like one).

The input identity of such a read (`PartialRead`) is the SHA-256 of the bytes read as they
are (magic, whole chunks, headers and message indexes, prefixes, summary), with the byte
ranges it covers, the file size and the data-section CRC the writer recorded, and the
SHA-256 of the records picked from chunks decompressed whole (their frames are not
hashed). Anything unexpected (no summary, a damaged one, no chunk indexes, nothing to
skip, a message index that does not match its chunk) returns None or raises, and
`read_mcap` does its linear pass over the whole file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import math
import struct
import zlib
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass
from typing import IO, Any

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, Metadata, MetadataIndex, Schema, Statistics
from trfc.parsers.channels import ChannelMap
from trfc.parsers.mcap_ahead import threads_allowed
from trfc.parsers.mcap_decode import DECODABLE
from trfc.parsers.mcap_records import crc32, gather
from trfc.parsers.ros2_layout import NUMERIC, Definitions
from trfc.parsers.series import LogData, PartialRead, SourceStats
from trfc.parsers.signals import CANONICAL_SIGNALS

MAGIC_SIZE = 8
FOOTER_SIZE = 9 + 8 + 8 + 4
"""Footer record: opcode, length, summary_start, summary_offset_start, summary_crc."""
DATA_END_SIZE = 9 + 4
_SUMMARY_RECORDS: dict[int, Any] = {
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.CHUNK_INDEX: ChunkIndex,
    Opcode.METADATA_INDEX: MetadataIndex,
    Opcode.STATISTICS: Statistics,
}


@dataclass(frozen=True)
class Summary:
    """What the summary section says, with the bytes it was read from."""

    schemas: dict[int, Schema]
    """Schemas by id."""
    channels: dict[int, Channel]
    """Channels by id."""
    chunks: list[ChunkIndex]
    """Chunk indexes, in file order."""
    metadata: list[MetadataIndex]
    """Metadata record locations."""
    statistics: Statistics | None
    """Message counts, if written."""
    start: int
    """Offset of the summary section [bytes]."""
    data_section_crc: int
    """CRC-32 of the data section recorded in DataEnd (0: not recorded)."""


@dataclass(frozen=True)
class Selection:
    """The chunks to read and the channels left out."""

    summary: Summary
    """The file's summary."""
    chunks: list[ChunkIndex]
    """Chunks holding a needed channel, in file order."""
    skipped_channels: list[int]
    """Channel ids not read."""
    needed: set[int]
    """Channel ids read."""


def select(stream: IO[bytes], size: int, channel_map: ChannelMap | None) -> Selection | None:
    """The chunks of the file in `stream` that hold needed channels, or None to read it all."""
    summary = read_summary(stream, size)
    if summary is None or not summary.chunks:
        return None
    if any(not c.message_index_offsets for c in summary.chunks):
        return None  # a chunk without message indexes: its channels are unknown
    listed = {cid for c in summary.chunks for cid in c.message_index_offsets}
    schemas = {c.schema_id for c in summary.channels.values()} - {0}
    if listed - set(summary.channels) or schemas - set(summary.schemas):
        return None  # channels or schemas only in the data section: read it all
    needed = _needed(summary, channel_map)
    if needed is None:
        return None
    chunks = [c for c in summary.chunks if needed & set(c.message_index_offsets)]
    skipped = sorted(set(summary.channels) - needed)
    if not chunks or (
        len(chunks) == len(summary.chunks)
        and not any(set(c.message_index_offsets) - needed for c in chunks)
    ):
        return None  # nothing to read or nothing to skip: the linear pass says what is there
    return Selection(summary, sorted(chunks, key=lambda c: c.chunk_start_offset), skipped, needed)


def read_selected(
    stream: IO[bytes],
    size: int,
    selection: Selection,
    dispatch: Callable[[object], None],
) -> PartialRead:
    """Feed the summary's schemas and channels, then the selected chunks, to `dispatch`.

    Raises:
        ValueError, struct.error, McapError: a selected chunk record is garbled (the caller
            then reads the file linearly).
    """
    summary = selection.summary
    reader = _HashingReader(stream, size)
    reader.read(0, MAGIC_SIZE)
    for schema in summary.schemas.values():
        dispatch(schema)
    for channel in summary.channels.values():
        dispatch(channel)
    places = sorted(
        [(c.chunk_start_offset, c.chunk_length, k) for k, c in enumerate(selection.chunks)]
        + [(m.offset, m.length, -1) for m in summary.metadata]
    )
    batch = _Batch(dispatch)
    picked = _Picked()
    pending: deque[tuple[_Part, tuple[int, int, ChunkIndex]]] = deque()

    def settle(keep: int) -> None:
        """Finish the oldest parts, in file order, until `keep` are left in flight."""
        while len(pending) > keep:
            part, (offset, length, index) = pending.popleft()
            records = part.finish(reader, picked)
            if records is not None:  # only the needed messages' records, decompressed
                batch.add_records(records, index)
            else:  # it fails its checks: handed whole to the reader, which says so
                chunk = _record(reader, offset, length, Chunk)
                assert isinstance(chunk, Chunk)  # noqa: S101 - _record checked its opcode
                batch.add(chunk)

    with ThreadPoolExecutor(PICK_THREADS) if threads_allowed() else nullcontext() as pool:
        for offset, length, k in places:
            index = selection.chunks[k] if k >= 0 else None
            if index is not None and set(index.message_index_offsets) - selection.needed:
                pending.append(
                    (_needed_part(index, selection.needed, reader, pool), (offset, length, index))
                )
                settle(2 * PICK_THREADS if pool else 0)
                continue
            settle(0)
            parsed = _record(reader, offset, length, Chunk if index is not None else Metadata)
            if isinstance(parsed, Chunk):
                batch.add(parsed)
            else:
                batch.flush()
                dispatch(parsed)
        settle(0)
    batch.flush()
    reader.read(summary.start, size - summary.start)
    return PartialRead(
        sha256=reader.digest.hexdigest(),
        ranges=tuple(reader.ranges),
        bytes_read=sum(b - a for a, b in reader.ranges),
        file_size=size,
        data_section_crc=summary.data_section_crc,
        skipped_topics=tuple(
            sorted({summary.channels[c].topic for c in selection.skipped_channels})
        ),
        partly_read_chunks=picked.prefixes,
        picked_chunks=picked.chunks,
        picked_bytes=picked.compressed_bytes,
        picked_sha256=picked.digest.hexdigest() if picked.chunks else "",
    )


class _HashingReader:
    """Reads byte ranges of the file, hashing them and noting where they were, in that order."""

    def __init__(self, stream: IO[bytes], size: int) -> None:
        self.stream, self.size = stream, size
        self.digest = hashlib.sha256()
        self.ranges: list[tuple[int, int]] = []

        self._deferred: list[tuple[int, bytes]] | None = None

    def read(self, start: int, length: int) -> bytes:
        data = self.read_unhashed(start, length)
        if self._deferred is not None:
            self._deferred.append((start, data))
        else:
            self._hash(start, data)
        return data

    def _hash(self, start: int, data: bytes) -> None:
        self.digest.update(data)
        if self.ranges and self.ranges[-1][1] == start:
            self.ranges[-1] = (self.ranges[-1][0], start + len(data))
        else:
            self.ranges.append((start, start + len(data)))

    @contextlib.contextmanager
    def deferred(self, reads: list[tuple[int, bytes]]) -> Iterator[None]:
        """Reads within are noted in `reads`, to be hashed by `commit` (in file order)."""
        self._deferred = reads
        try:
            yield
        finally:
            self._deferred = None

    def commit(self, reads: list[tuple[int, bytes]]) -> None:
        """Hash and note `reads` (from `deferred`) as if read now."""
        for start, data in reads:
            self._hash(start, data)

    def read_unhashed(self, start: int, length: int) -> bytes:
        """The bytes, neither hashed nor noted (a picked chunk's data: its CRC stands for them)."""
        if start < 0 or length < 0 or start + length > self.size:
            msg = f"a summary entry points outside the file (bytes {start}-{start + length})"
            raise ValueError(msg)
        self.stream.seek(start)
        return self.stream.read(length)


def _record(reader: _HashingReader, offset: int, length: int, kind: Any) -> object:  # noqa: ANN401
    record = reader.read(offset, length)
    opcode, body = record[0], int.from_bytes(record[1:9], "little")
    expected = Opcode.CHUNK if kind is Chunk else Opcode.METADATA
    if opcode != expected or body != length - 9:
        msg = f"the summary points at a record that is not there (byte {offset})"
        raise ValueError(msg)
    return kind.read(ReadDataStream(io.BytesIO(record[9:])))


class _Batch:
    """Selected chunks decompressed and checked here, joined into one for the reader.

    A bag whose camera frames close the writer's chunks leaves many small chunks of
    signals; the reader's cost per chunk (record walk, per-channel gathers) then outweighs
    their content. Records are self-delimiting, so consecutive chunks' records joined are
    the records of one uncompressed chunk. A chunk that does not decompress or check is
    handed over as it is, and the reader skips it with its usual warning.
    """

    def __init__(self, dispatch: Callable[[object], None]) -> None:
        self.dispatch = dispatch
        self.pieces: list[bytes] = []
        self.chunks: list[Chunk | ChunkIndex] = []
        self.size = 0

    def add(self, chunk: Chunk) -> None:
        data = chunk.data if chunk.compression == "" and not chunk.uncompressed_crc else None
        data = data if data is not None else _decompressed(chunk)
        if data is None:
            self.flush()
            self.dispatch(chunk)
            return
        self.pieces.append(data)
        self.chunks.append(chunk)
        self.size += len(data)
        if self.size >= BATCH_BYTES:
            self.flush()

    def add_records(self, records: bytes, index: ChunkIndex) -> None:
        """Message records already picked from a checked (or prefix-read) chunk."""
        self.pieces.append(records)
        self.chunks.append(index)
        self.size += len(records)
        if self.size >= BATCH_BYTES:
            self.flush()

    def flush(self) -> None:
        if not self.chunks:
            return
        joined = b"".join(self.pieces)
        self.dispatch(
            Chunk(
                message_start_time=min(c.message_start_time for c in self.chunks),
                message_end_time=max(c.message_end_time for c in self.chunks),
                uncompressed_size=len(joined),
                uncompressed_crc=0,  # each piece was checked against its own CRC
                compression="",
                data=joined,
            )
        )
        self.pieces, self.chunks, self.size = [], [], 0


@dataclass
class _Picked:
    """Chunks of which only the needed messages' records were used."""

    prefixes: int = 0
    """Read only up to their last needed message (their CRC could not be checked)."""
    chunks: int = 0
    """Decompressed whole and CRC-checked, the needed records picked by the message index."""
    compressed_bytes: int = 0
    """Their compressed data [bytes], read and decompressed but not hashed."""
    digest: Any = dataclasses.field(default_factory=hashlib.sha256)
    """SHA-256 of the records picked from those, in file order."""


class _Part:
    """The needed records of one chunk, being made.

    Its file reads (hashed once settled, in file order) and its records, or the
    decompression that makes them (on a pool thread, or when settled without one).
    """

    def __init__(self, reads: list[tuple[int, bytes]]) -> None:
        self.reads = reads
        self.records: bytes | None = None
        self.job: Future[bytes | None] | None = None
        self.whole: tuple[Chunk, np.ndarray] | None = None
        self.compressed_bytes = 0
        self.prefix = False

    def finish(self, reader: _HashingReader, picked: _Picked) -> bytes | None:
        """Its records (None: the chunk fails its checks), its reads hashed, `picked` noted."""
        reader.commit(self.reads)
        whole = self.job is not None or self.whole is not None
        if self.job is not None:
            self.records = self.job.result()
        elif self.whole is not None:
            self.records = _whole_part(*self.whole)
        if whole:
            if self.records is not None:
                picked.chunks += 1
                picked.compressed_bytes += self.compressed_bytes
                picked.digest.update(self.records)
        elif self.prefix and self.records is not None:
            picked.prefixes += 1
        return self.records


def _needed_part(
    index: ChunkIndex,
    needed: set[int],
    reader: _HashingReader,
    pool: ThreadPoolExecutor | None,
) -> _Part:
    """The records of the needed messages of a chunk that also holds unneeded channels.

    Their offsets come from the chunk's message indexes. A camera frame usually closes the
    writer's chunk: when the needed messages end within the first `PREFIX_SHARE` of the
    chunk, the compressed data is read and decompressed only that far (hashed, as the
    header and the message indexes are; the chunk's CRC covers all of its data, so it
    cannot be checked). Otherwise the chunk is decompressed whole (its compressed data is
    read but not hashed), checked against its CRC and the needed records picked out, on a
    `pool` thread when there is one: a bag whose frames sit amid the signals costs the
    decompression, not the parsing of the frames. Records None when the chunk fails its
    checks: the caller hands it to the reader whole, which skips it with the warning of
    the linear pass. The reads are hashed when the caller settles the part, in file order.

    Raises:
        ValueError: the message indexes do not describe the chunk's records.
    """
    reads: list[tuple[int, bytes]] = []
    part = _Part(reads)
    with reader.deferred(reads):
        header_length = 8 + 8 + 8 + 4
        start = index.chunk_start_offset + 9
        fixed = reader.read(start, header_length + 4)
        name_length = int.from_bytes(fixed[-4:], "little")
        compression = reader.read(start + header_length + 4, name_length).decode("utf-8", "replace")
        data_start = start + header_length + 4 + name_length + 8
        data_length = int.from_bytes(reader.read(data_start - 8, 8), "little")
        size = int.from_bytes(fixed[16:24], "little")
        crc = int.from_bytes(fixed[24:28], "little")
        offsets = _needed_offsets(index, needed, reader.read)
        if offsets.size == 0:
            part.records = b""
            return part
        last = int(offsets[-1])
        if compression in ("", "zstd") and last + 9 <= PREFIX_SHARE * size:
            source = _Source(reader.read, data_start, data_length, compression)
            head = source.take(last + 9)
            end = last + 9 + int.from_bytes(head[last + 1 : last + 9], "little") if head else 0
            prefix = source.take(end) if head and end <= size else None
            part.prefix = True
            part.records = None if prefix is None else _pick(prefix, offsets)  # hashed as read
            return part
    chunk = Chunk(
        message_start_time=index.message_start_time,
        message_end_time=index.message_end_time,
        uncompressed_size=size,
        uncompressed_crc=crc,
        compression=compression,
        data=reader.read_unhashed(data_start, data_length),
    )
    part.compressed_bytes = data_length
    if pool is None:
        part.whole = (chunk, offsets)  # decompressed when settled, in this thread
    else:
        part.job = pool.submit(_whole_part, chunk, offsets)
    return part


def _whole_part(chunk: Chunk, offsets: np.ndarray) -> bytes | None:
    """The records at `offsets` of `chunk` decompressed whole and checked (None: it fails).

    Raises:
        ValueError: an offset is not the start of a message record inside the chunk.
    """
    data = _decompressed(chunk)
    return None if data is None else _pick(data, offsets)


PICK_THREADS = 2
"""Threads decompressing and checking whole chunks for their needed records at once."""


def _needed_offsets(
    index: ChunkIndex, needed: set[int], read: Callable[[int, int], bytes]
) -> np.ndarray:
    """Offsets of the needed messages' records in the chunk's data, ascending.

    Raises:
        ValueError: a message index record is not where the chunk index says.
    """
    found = []
    for cid in sorted(needed & set(index.message_index_offsets)):
        at = index.message_index_offsets[cid]
        head = read(at, 9 + 2 + 4)
        if head[0] != Opcode.MESSAGE_INDEX or int.from_bytes(head[9:11], "little") != cid:
            msg = f"the summary points at a message index that is not there (byte {at})"
            raise ValueError(msg)
        count = int.from_bytes(head[11:15], "little") // 16
        found.append(np.frombuffer(read(at + 15, 16 * count), "<u8")[1::2])
    offsets = np.concatenate(found) if found else np.zeros(0, np.uint64)
    return np.sort(offsets.astype(np.int64))


def _pick(data: bytes, offsets: np.ndarray) -> bytes:
    """The message records at `offsets` of a chunk's `data`, joined in order.

    Raises:
        ValueError: an offset is not the start of a message record inside `data`.
    """
    buf = np.frombuffer(data, np.uint8)
    if int(offsets[0]) < 0 or int(offsets[-1]) + 9 > buf.size:
        msg = "a message index points outside its chunk"
        raise ValueError(msg)
    if np.any(buf[offsets] != Opcode.MESSAGE):
        msg = "a message index points at a record that is not a message"
        raise ValueError(msg)
    lengths = gather(buf, offsets + 1, "<u8").astype(np.uint64)
    if int(lengths.max()) > buf.size:
        msg = "a message record runs past the end of its chunk"
        raise ValueError(msg)
    ends = offsets + 9 + lengths.astype(np.int64)
    if int(ends[-1]) > buf.size or np.any(offsets[1:] < ends[:-1]):
        msg = "message records overlap or run past the end of their chunk"
        raise ValueError(msg)
    breaks = np.flatnonzero(offsets[1:] != ends[:-1]) + 1  # runs of adjacent records
    starts = offsets[np.concatenate(([0], breaks))].tolist()
    stops = ends[np.concatenate((breaks - 1, [ends.size - 1]))].tolist()
    return b"".join([data[a:b] for a, b in zip(starts, stops, strict=True)])


PREFIX_SHARE = 0.5
"""A chunk whose needed part is longer than this share of it is decompressed whole."""


class _Source:
    """The decompressed start of a chunk's data, read from the file as far as needed."""

    def __init__(
        self, read: Callable[[int, int], bytes], start: int, length: int, compression: str
    ) -> None:
        self.read, self.pos, self.end = read, start, start + length
        self.zstd = zstandard.ZstdDecompressor().decompressobj() if compression else None
        self.out = bytearray()

    def take(self, size: int) -> bytes | None:
        """The first `size` bytes, or None if the data ends (or fails to decompress) before."""
        while len(self.out) < size and self.pos < self.end:
            step = min(_READ_STEP, self.end - self.pos)
            piece = self.read(self.pos, step)
            self.pos += step
            try:
                self.out += self.zstd.decompress(piece) if self.zstd else piece
            except zstandard.ZstdError:
                return None
        return bytes(self.out[:size]) if len(self.out) >= size else None


_READ_STEP = 1 << 14
"""Compressed bytes read at a time while looking for a chunk's needed part."""

BATCH_BYTES = 4 << 20
"""Uncompressed bytes of selected chunks handed to the reader at once."""


def _decompressed(chunk: Chunk) -> bytes | None:
    """The chunk's records if they decompress to the stated size and match the CRC."""
    try:
        if chunk.compression == "zstd":
            data = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size
            )
        elif chunk.compression == "lz4":
            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            data = bytes(chunk.data)
        else:
            return None
    except (zstandard.ZstdError, RuntimeError, ValueError):
        return None
    if len(data) != chunk.uncompressed_size:
        return None
    if chunk.uncompressed_crc and crc32(data) != chunk.uncompressed_crc:
        return None
    return data


def read_summary(stream: IO[bytes], size: int) -> Summary | None:
    """The summary section, or None when there is none or it does not check out."""
    if size < 2 * MAGIC_SIZE + FOOTER_SIZE:
        return None
    stream.seek(size - MAGIC_SIZE - FOOTER_SIZE)
    footer = stream.read(FOOTER_SIZE + MAGIC_SIZE)
    if footer[0] != Opcode.FOOTER or footer[-MAGIC_SIZE:] != b"\x89MCAP0\r\n":
        return None
    start, _, crc = struct.unpack("<QQI", footer[9:FOOTER_SIZE])
    end = size - MAGIC_SIZE - FOOTER_SIZE
    if not MAGIC_SIZE < start <= end:
        return None
    stream.seek(start)
    section = stream.read(end - start)
    if crc and zlib.crc32(footer[: -MAGIC_SIZE - 4], zlib.crc32(section)) != crc:
        return None  # damaged: the linear pass reads the data section itself
    records = _summary_records(section)
    if records is None:
        return None
    return Summary(
        schemas={r.id: r for r in records if isinstance(r, Schema)},
        channels={r.id: r for r in records if isinstance(r, Channel)},
        chunks=[r for r in records if isinstance(r, ChunkIndex)],
        metadata=[r for r in records if isinstance(r, MetadataIndex)],
        statistics=next((r for r in records if isinstance(r, Statistics)), None),
        start=start,
        data_section_crc=_data_section_crc(stream, start),
    )


def _summary_records(section: bytes) -> list[object] | None:
    out: list[object] = []
    pos = 0
    try:
        while pos < len(section):
            opcode, length = struct.unpack_from("<BQ", section, pos)
            body = section[pos + 9 : pos + 9 + length]
            if len(body) != length:
                return None
            kind = _SUMMARY_RECORDS.get(opcode)
            if kind is not None:
                out.append(kind.read(ReadDataStream(io.BytesIO(body))))
            pos += 9 + length
    except (struct.error, ValueError, UnicodeDecodeError, EOFError):
        return None
    return out


def _data_section_crc(stream: IO[bytes], summary_start: int) -> int:
    stream.seek(summary_start - DATA_END_SIZE)
    record = stream.read(DATA_END_SIZE)
    if record[0] != Opcode.DATA_END or int.from_bytes(record[1:9], "little") != 4:  # noqa: PLR2004
        return 0
    return int.from_bytes(record[9:13], "little")


def _needed(summary: Summary, channel_map: ChannelMap | None) -> set[int] | None:
    """Channel ids to read; None when a mapped topic is not in the summary (let the pass say so)."""
    if channel_map is not None:
        topics = {s.topic for s in channel_map.values()}
        needed = {cid for cid, c in summary.channels.items() if c.topic in topics}
        if topics - {summary.channels[c].topic for c in needed}:
            return None
        return needed
    return {cid for cid, c in summary.channels.items() if _may_carry_a_signal(c, summary)}


def _may_carry_a_signal(channel: Channel, summary: Summary) -> bool:
    """False only when the channel provably carries no canonical signal for discovery."""
    if channel.message_encoding not in DECODABLE:
        return False
    leaf = channel.topic.rstrip("/").rsplit("/", 1)[-1]
    if leaf in CANONICAL_SIGNALS:
        return True
    schema = summary.schemas.get(channel.schema_id)
    if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
        return True  # JSON and protobuf fields are known only from a message
    try:
        fields = Definitions(schema.name, schema.data.decode("utf-8")).fields()
    except (ValueError, UnicodeDecodeError, KeyError):
        return True
    numeric = {f.name for f in fields if f.base in NUMERIC and f.array is None}
    return bool(numeric & set(CANONICAL_SIGNALS))


def skipped_sources(data: LogData, selection: Selection, partial: PartialRead) -> LogData:
    """`data` with the skipped channels in its inventory (counts from the summary) and `partial`."""
    summary = selection.summary
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    extra = []
    for cid in selection.skipped_channels:
        channel = summary.channels[cid]
        times = [
            (c.message_start_time, c.message_end_time)
            for c in summary.chunks
            if cid in c.message_index_offsets
        ]
        schema = summary.schemas.get(channel.schema_id)
        kind = f"{schema.name if schema and schema.name else 'no schema'} "
        kind += f"({channel.message_encoding or 'no encoding'}), not read"
        start = (min(t for t, _ in times) - data.start_time_ns) / 1e9 if times else math.nan
        end = (max(t for _, t in times) - data.start_time_ns) / 1e9 if times else math.nan
        extra.append(
            SourceStats(channel.topic, kind, counts.get(cid, 0), start, end, math.nan, 0, math.nan)
        )
    # A skipped channel's messages in chunks read in part were seen by the reader, not all
    # of them: the summary's count replaces its entry (kept only without statistics).
    replaced = {e.name for e in extra} if summary.statistics else set()
    seen = {s.name for s in data.sources}
    extra = [e for e in extra if e.name in replaced or e.name not in seen]
    kept = [s for s in data.sources if s.name not in replaced]
    sources = tuple(sorted((*kept, *extra), key=lambda s: s.name))
    return dataclasses.replace(data, sources=sources, partial_read=partial)
