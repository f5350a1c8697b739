"""A long MCAP log read a chunk at a time, for logs too long to hold whole (docs/memory.md).

`McapBlocks` first reads the summary and every channel's message index records (`time_pass`:
the log times of all messages, 16 bytes each, without decompressing a chunk), one channel
at a time: from them the log's origin, each channel's exact clock statistics (its median
interval, which the resampling needs before the first block, and its inventory entry), a
CRC of its stamps, and each channel's decoding plan (made, as the one-pass reader makes it,
from the channel's first message). Then `blocks` walks the file as `mcap_reader.read_mcap`
does (the same record pass), and yields after
each chunk the messages it held, per canonical signal, with the time before which every
later chunk's messages lie (the summary's chunk start times).

Whatever the one-pass reader would warn about, refuse or do otherwise raises
`clock_blocks.NotStreamable`, so that the caller reads the file in one pass and reports it
in the one-pass reader's words: no summary or chunk indexes (or a damaged one), a message
outside chunks, a chunk lost (corrupt, garbled), a channel or schema differing from the
summary's, messages of undeclared channels, a signal found twice, a far-off stamp (none
may come near the one-pass screen's limit), stamps out of order or repeated in a channel,
a map the one-pass reader refuses, and message index stamps that are not the messages'
stamps (checked by count and CRC after the pass) or chunks whose times leave their
headers' ranges. Bags whose camera topics the selective read would skip are read by it.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, Message, Schema
from numpy.typing import NDArray
from trfc.parsers.channels import ChannelMap
from trfc.parsers.clock_blocks import NotStreamable
from trfc.parsers.mcap_ahead import worked_ahead
from trfc.parsers.mcap_decode import ChannelPlan, make_plan
from trfc.parsers.mcap_reader import (
    _STREAM_ERRORS,
    MAGIC,
    Inflated,
    _check_file,
    _close_stamps,
    _dispatch,
    _held_bytes,
    _placed,
    _seconds_since,
    _State,
    inflated,
)
from trfc.parsers.mcap_records import crc32, log_times_ns
from trfc.parsers.mcap_select import read_summary, select
from trfc.parsers.series import LogData, SourceStats, TimeSeries, clock_stats, source_stats
from trfc.parsers.signals import CANONICAL_SIGNALS

FloatArray = NDArray[np.float64]
Piece = tuple[FloatArray, FloatArray]


@dataclass
class _Stamps:
    """One channel's message stamps as its message indexes give them (`time_pass`)."""

    count: int
    crc: int
    """CRC-32 of the stamps (int64 [ns], in file order), to check the messages' against."""
    first: tuple[int, int]
    """Its first chunk's place in file order, and its id: the one-pass reader makes the
    plans of a chunk's new channels in the order of their ids."""
    seen_count: int = 0
    seen_crc: int = 0


class McapBlocks:
    """The canonical signals of an MCAP file, a chunk at a time (see the module docstring)."""

    def __init__(self, path: Path, *, channel_map: ChannelMap | None = None) -> None:
        """Prepare to read `path` as `mcap_reader.read_mcap` would (nothing is read yet)."""
        self.path = path
        self.channel_map = channel_map
        self.state = _State(log=path.name, channel_map=channel_map)
        self.specs: dict[str, tuple[ChannelPlan, int]] = {}
        """Each canonical signal: its channel's plan and the target's index, in the order the
        one-pass reader finds them."""
        self.periods: dict[str, float] = {}
        """Median interval of each signal's stamps [s]."""
        self.full: set[str] = set()
        """The signals read (every one has its own stamps: none has empty cells)."""
        self.span_s = math.nan
        """Last stamp less first of the whole log [s]."""
        self._size = 0
        self._t0 = 0
        self._stamps: dict[int, _Stamps] = {}
        self._sources: list[SourceStats] = []
        self._periods: dict[int, float] = {}
        self._chunks: list[ChunkIndex] = []
        self._channels: dict[int, Channel] = {}
        self._schemas: dict[int, Schema] = {}

    def time_pass(self) -> None:
        """Read the summary and the message indexes: origin, clock statistics and plans.

        Raises:
            NotStreamable: the file needs the one-pass reader (which says why, if it is
                wrong).
            TrfcError: the one-pass reader's errors about the file or a mapped topic.
        """
        self._size = size = _check_file(self.path)
        with self.path.open("rb") as stream:
            if select(stream, size, self.channel_map) is not None:
                raise NotStreamable("a bag with topics the selective read skips")
            summary = read_summary(stream, size)
            if summary is None or not summary.chunks:
                raise NotStreamable("no summary with chunk indexes")
            if any(not c.message_index_offsets for c in summary.chunks):
                raise NotStreamable("a chunk without message indexes")
            self._chunks = sorted(summary.chunks, key=lambda c: c.chunk_start_offset)
            self._channels, self._schemas = summary.channels, summary.schemas
            listed = sorted({cid for c in self._chunks for cid in c.message_index_offsets})
            if set(listed) - set(self._channels):
                raise NotStreamable("messages of a channel the summary does not declare")
            self._check_map()
            self._t0 = min(c.message_start_time for c in self._chunks)
            low = min(self._channel_stamps(stream, cid) for cid in listed)
            if low != self._t0:
                raise NotStreamable("chunk start times that are not their messages' first")
        self._plans()
        firsts = [s.start_s for s in self._sources]
        lasts = [s.end_s for s in self._sources]
        self.span_s = max(lasts) - min(firsts)

    def _index_stamps(self, stream: IO[bytes], cid: int) -> tuple[list[NDArray[np.uint64]], int]:
        """The stamps of `cid` in each chunk's message index, in file order; its first chunk."""
        pieces = []
        first = -1
        for k, chunk in enumerate(self._chunks):
            at = chunk.message_index_offsets.get(cid)
            if at is None:
                continue
            stream.seek(at)
            head = stream.read(15)
            if len(head) < 15 or head[0] != Opcode.MESSAGE_INDEX:  # noqa: PLR2004
                raise NotStreamable("a message index that is not where the summary says")
            if int.from_bytes(head[9:11], "little") != cid:
                raise NotStreamable("a message index of another channel")
            length = int.from_bytes(head[11:15], "little")
            if length % 16 or at + 15 + length > self._size:
                raise NotStreamable("a garbled message index")
            pairs = np.frombuffer(stream.read(length), "<u8")
            times, offsets = pairs[0::2], pairs[1::2]
            if offsets.size == 0:
                continue
            if not bool(np.all(offsets[1:] > offsets[:-1])):  # the writers' order is the file's
                order = np.argsort(offsets, kind="stable")  # file order, as messages arrive
                if np.any(np.diff(offsets[order]) == 0):
                    raise NotStreamable("a message index listing one message twice")
                times = times[order]
            pieces.append(times)
            first = k if first < 0 else first
        if first < 0:
            raise NotStreamable("a channel with empty message indexes")
        return pieces, first

    def _check_map(self) -> None:
        topics = {c.topic for c in self._channels.values()}
        for spec in (self.channel_map or {}).values():
            if spec.topic is None or spec.topic not in topics:
                raise NotStreamable(f"{spec.name}: the one-pass reader refuses its map entry")

    def _channel_stamps(self, stream: IO[bytes], cid: int) -> int:
        """Read channel `cid`'s stamps from its message indexes; return the earliest [ns]."""
        pieces, first = self._index_stamps(stream, cid)
        t_ns = log_times_ns(np.concatenate(pieces))
        del pieces
        if not _close_stamps(t_ns) or int(t_ns.max()) - self._t0 >= 1 << 62:
            raise NotStreamable("a stamp far from the others")
        self._stamps[cid] = _Stamps(t_ns.size, crc32(t_ns), (first, cid))
        low = int(t_ns.min())
        time_s = _seconds_since(t_ns, self._t0)
        del t_ns
        clock = clock_stats(time_s)
        if not clock.increasing and time_s.size > 1:
            raise NotStreamable("stamps out of order or repeated")
        channel = self._channels[cid]
        schema = self._schemas.get(channel.schema_id)
        kind = ChannelPlan(channel, schema, [], None).kind
        self._sources.append(source_stats(channel.topic, kind, time_s, clock=clock))
        self._periods[cid] = clock.median_step_s
        return low

    def _plans(self) -> None:
        """Each channel's plan, from its first message, in the order the messages arrive."""
        state = self.state
        cache: tuple[int, Inflated] | None = None
        with self.path.open("rb") as stream:
            for cid, stamps in sorted(self._stamps.items(), key=lambda item: item[1].first):
                k = stamps.first[0]
                if cache is None or cache[0] != k:
                    cache = (k, inflated(self._chunk(stream, self._chunks[k])))
                records = cache[1].records
                if records is None:
                    raise NotStreamable("a chunk that the one-pass reader skips")
                payload = next(p for c, _, _, p in records.channels if c == cid)
                channel = self._channels[cid]
                plan = make_plan(
                    channel,
                    self._schemas.get(channel.schema_id),
                    payload,
                    channel_map=self.channel_map,
                    log=state.log,
                    decoders=state.decoders,
                )
                state.plans[cid] = plan
                for j, target in enumerate(plan.targets):
                    if target.name in self.specs:
                        raise NotStreamable(f"{target.name} found twice")
                    self.specs[target.name] = (plan, j)
                    self.periods[target.name] = self._periods[cid]

    def _chunk(self, stream: IO[bytes], index: ChunkIndex) -> Chunk:
        stream.seek(index.chunk_start_offset)
        content = stream.read(index.chunk_length)
        if content[:1] != bytes([Opcode.CHUNK]):
            raise NotStreamable("a chunk that is not where the summary says")
        try:
            chunk: Chunk = Chunk.read(ReadDataStream(io.BytesIO(content[9:])))
        except _STREAM_ERRORS as err:
            raise NotStreamable(f"a garbled chunk ({err})") from err
        return chunk

    def blocks(self) -> Iterator[tuple[dict[str, Piece], float]]:
        """Per chunk: each signal's (times [s], values [SI]) in it, and a time bound [s].

        Every message of a later chunk is logged at or after the bound (inf at the end).

        Raises:
            NotStreamable: the file needs the one-pass reader (see the module docstring).
        """
        state = self.state
        # the earliest start of the chunks after each one, in file order
        starts = np.array([c.message_start_time for c in self._chunks], dtype=np.uint64)
        later = np.r_[np.minimum.accumulate(starts[::-1])[::-1][1:], np.uint64(2**63 - 1)]
        seen = 0
        with self.path.open("rb") as stream:
            stream.seek(len(MAGIC))
            with worked_ahead(_placed(stream, self._size), _held_bytes) as records:
                try:
                    for record, _ in records:
                        if isinstance(record, Message):
                            raise NotStreamable("a message outside chunks")
                        if not isinstance(record, Inflated):
                            _dispatch(record, state)
                            continue
                        if seen >= len(self._chunks) or not _matches(record, self._chunks[seen]):
                            raise NotStreamable("a chunk the summary does not list")
                        if record.records is None:
                            raise NotStreamable("a chunk the one-pass reader skips")
                        _dispatch(record, state)
                        block = self._harvest(record)
                        bound = int(later[seen])
                        seen += 1
                        until = math.inf if bound >= 2**63 - 1 else (bound - self._t0) / 1e9
                        yield block, until
                except _STREAM_ERRORS as err:
                    raise NotStreamable(f"the record stream ends early ({err})") from err
        self._check_pass(seen)
        self.full = set(self.specs)

    def _harvest(self, chunk: Inflated) -> dict[str, Piece]:
        """The messages the chunk added to the plans, taken out of them, in seconds."""
        out: dict[str, Piece] = {}
        for cid, plan in self.state.plans.items():
            if not plan.times:
                continue
            stamps = self._stamps.get(cid)
            if stamps is None:
                raise NotStreamable("messages of a channel without a message index")
            for t_ns in plan.times:
                low, high = int(t_ns.min()), int(t_ns.max())
                if low < chunk.message_start_time or high > chunk.message_end_time:
                    raise NotStreamable("a message logged outside its chunk's time range")
                stamps.seen_count += t_ns.size
                stamps.seen_crc = crc32(t_ns, stamps.seen_crc)
            t_ns = plan.times[0] if len(plan.times) == 1 else np.concatenate(plan.times)
            plan.times.clear()
            time_s = _seconds_since(t_ns, self._t0)
            for target in plan.targets:
                values = target.values
                joined = values[0] if len(values) == 1 else np.concatenate(values)
                values.clear()
                out[target.name] = (time_s, joined)
        return out

    def _check_pass(self, seen: int) -> None:
        """What the pass saw is what the summary and the message indexes said."""
        state = self.state
        if seen != len(self._chunks):
            raise NotStreamable("chunks the summary lists but the file does not hold")
        if state.warnings or state.skipped_messages:
            raise NotStreamable("the one-pass reader would warn")
        for cid, stamps in self._stamps.items():
            if (stamps.seen_count, stamps.seen_crc) != (stamps.count, stamps.crc):
                raise NotStreamable("message stamps that are not their message index's")
            if state.channels.get(cid) != self._channels[cid]:
                raise NotStreamable("a channel differing from the summary's")
            schema_id = self._channels[cid].schema_id
            if state.schemas.get(schema_id) != self._schemas.get(schema_id):
                raise NotStreamable("a schema differing from the summary's")

    def log(self, signals: dict[str, TimeSeries]) -> LogData:
        """The log's inventory after `blocks` ran out, holding `signals` (what the caller kept)."""
        return LogData(
            path=self.path,
            format="mcap",
            start_time_ns=self._t0,
            signals=signals,
            sources=tuple(sorted(self._sources, key=lambda s: s.name)),
            metadata=self.state.metadata,
        )

    def source(self, name: str) -> str:
        """Where signal `name` came from, as the one-pass reader says it."""
        plan, j = self.specs[name]
        return plan.targets[j].describe(plan.channel.topic)

    def unit(self, name: str) -> str:
        """The SI unit of signal `name`."""
        return CANONICAL_SIGNALS[name].unit


def _matches(chunk: Inflated, index: ChunkIndex) -> bool:
    return (chunk.message_start_time, chunk.message_end_time, chunk.uncompressed_size) == (
        index.message_start_time,
        index.message_end_time,
        index.uncompressed_size,
    )
