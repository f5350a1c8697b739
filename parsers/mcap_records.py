"""Bulk access to the records inside a decompressed MCAP chunk, with numpy.

A chunk's records are ``opcode (1 byte) | length (8 bytes LE) | content``. Message content is
``channel_id u16 | sequence u32 | log_time u64 | publish_time u64 | data``. Walking a chunk
of equal-length records (one message type per chunk, the usual layout) is a single
vectorised check; mixed chunks are walked record by record.
"""

from __future__ import annotations

import numpy as np
import zstandard
from isal import isal_zlib
from numpy.typing import NDArray

IntArray = NDArray[np.int64]
ByteArray = NDArray[np.uint8]

crc32 = isal_zlib.crc32
"""zlib's CRC-32 (the MCAP chunk check), computed 4-5x faster by ISA-L; the same values."""

OPCODE_SCHEMA = 0x03
OPCODE_CHANNEL = 0x04
OPCODE_MESSAGE = 0x05
RECORD_HEADER = 9
"""Opcode and length bytes in front of every record's content."""
MESSAGE_HEADER = 2 + 4 + 8 + 8
"""Bytes of a message record's content before its data (channel, sequence, two times)."""
MESSAGE_DATA = RECORD_HEADER + MESSAGE_HEADER
"""Offset of a message's data from its record start."""


def record_offsets(buf: ByteArray) -> tuple[IntArray, NDArray[np.uint8], IntArray]:
    """Start offsets, opcodes and content lengths of all records in `buf`.

    Records are walked one by one until eight in a row have the same length; from there runs
    of equal-length records are confirmed in growing vectorised blocks. When the first
    `_GUESS_AFTER` records show no such run (JSON messages vary in length),
    `chained_offsets` finds all starts at once.

    Raises:
        ValueError: a record's length runs past the end of the buffer, or a message record is
            shorter than a message header.
    """
    n = buf.size
    raw = buf.base if isinstance(buf.base, bytes) and len(buf.base) == n else buf.tobytes()
    pieces: list[IntArray] = []
    singles: list[int] = []
    pos, streak, last_length = 0, 0, -1
    offsets: IntArray | None = None
    while pos < n:
        if pos + RECORD_HEADER > n:
            msg = f"record header at byte {pos} cut off at {n}"
            raise ValueError(msg)
        length = int.from_bytes(raw[pos + 1 : pos + RECORD_HEADER], "little")
        step = RECORD_HEADER + length
        if pos + step > n:
            msg = f"record at byte {pos} of length {length} runs past the chunk end {n}"
            raise ValueError(msg)
        streak = streak + 1 if length == last_length else 0
        last_length = length
        singles.append(pos)
        pos += step
        if len(singles) == _GUESS_AFTER and not pieces:  # no equal-length runs: guess instead
            offsets = chained_offsets(buf)
            if offsets is not None:
                break
        if streak >= _STREAK:
            pieces.append(np.array(singles, dtype=np.int64))
            singles = []
            pos = _equal_run(buf, pos, step, pieces, whole=len(pieces) == 1)
            streak = 0
    if offsets is None:  # walked to the end (the guess is checked the same way below)
        pieces.append(np.array(singles, dtype=np.int64))
        offsets = np.concatenate(pieces)
    records = Fields(buf, offsets)  # one run (the usual chunk): strided views, no gathers
    opcodes = np.asarray(records.at(0, "u1", copy=True), dtype=np.uint8)
    lengths = records.at(1, "<u8").astype(np.int64)
    short = (opcodes == OPCODE_MESSAGE) & (lengths < MESSAGE_HEADER)
    if short.any():
        k = int(np.argmax(short))
        msg = (
            f"message record at byte {int(offsets[k])} holds {int(lengths[k])} bytes, fewer than "
            f"a message header ({MESSAGE_HEADER})"
        )
        raise ValueError(msg)
    return offsets, opcodes, lengths


def chained_offsets(buf: ByteArray) -> IntArray | None:
    """Record starts of `buf` found without a walk, or None when the guess does not hold.

    Variable-length records (JSON messages) defeat the equal-length runs of
    `record_offsets`; walking them one by one costs half a microsecond each. Instead every
    byte that could be an opcode of a chunk record (schema, channel, message) is a
    candidate; candidates whose successor (start + header + length) is neither a candidate
    nor the end are dropped until none is. The result is then checked to be an exact chain:
    it starts at 0, each record ends where the next begins and the last ends at the end of
    `buf`. A false start inside a real record cannot pass that check (the real record would
    have to end inside itself), so a returned array is the walk's answer; None leaves the
    walk (and its error messages) to `record_offsets`.
    """
    n = buf.size
    if n < RECORD_HEADER:
        return None
    starts = np.flatnonzero(
        (buf[: n - RECORD_HEADER + 1] >= OPCODE_SCHEMA)
        & (buf[: n - RECORD_HEADER + 1] <= OPCODE_MESSAGE)
    )
    if starts.size == 0 or starts[0] != 0 or starts.size > n // _MAX_CANDIDATE_SHARE:
        return None  # too many opcode-like bytes (binary payloads): the walk costs less
    lengths = gather_u64(buf, starts + 1)
    fits = lengths <= np.uint64(n) - (starts + RECORD_HEADER).astype(np.uint64)
    starts = starts[fits]
    ends = starts + RECORD_HEADER + lengths[fits].astype(np.int64)
    for _ in range(_PRUNE_ROUNDS):
        k = np.minimum(np.searchsorted(starts, ends), starts.size - 1)
        linked = (starts[k] == ends) | (ends == n)
        if bool(linked.all()):
            break
        starts, ends = starts[linked], ends[linked]
        if starts.size == 0:
            return None
    exact = starts[0] == 0 and ends[-1] == n and bool(np.array_equal(starts[1:], ends[:-1]))
    return starts if exact else None


_GUESS_AFTER = 64
"""Records walked without an equal-length run before `chained_offsets` is tried."""
_MAX_CANDIDATE_SHARE = 16
"""At most one candidate per this many bytes (JSON has about one per 25), so the guess's
memory stays a fraction of the chunk's whatever the bytes."""
_PRUNE_ROUNDS = 4
"""Rounds of dropping unlinked candidates before the chain check decides."""

_STREAK = 8
"""Equal-length records in a row before a vectorised run is tried."""


def _equal_run(
    buf: ByteArray, pos: int, step: int, pieces: list[IntArray], *, whole: bool = False
) -> int:
    """Append the starts of the records of length `step` from `pos` on; return the next start.

    `whole`: try every record to the end at once first (the chunk's first run: in the usual
    chunk, of one message type, it is the rest of the chunk). Later runs grow their blocks
    from a few hundred records, so that many short runs cost no more than their records.
    """
    opcode, length = buf[pos - step], step - RECORD_HEADER
    block = max((buf.size - pos) // step, 1) if whole else 256
    flat = np.ascontiguousarray(buf)
    while True:
        count = min(block, (buf.size - pos) // step)
        if count == 0:
            return pos
        # the candidates' opcodes and lengths as strided views: no index arrays, no copies
        opcodes = np.ndarray((count,), np.uint8, buffer=flat, offset=pos, strides=(step,))
        lengths = np.ndarray((count,), "<u8", buffer=flat, offset=pos + 1, strides=(step,))
        same = (opcodes == opcode) & (lengths == length)
        run = count if bool(same.all()) else int(np.argmin(same))
        pieces.append(pos + step * np.arange(run, dtype=np.int64))
        pos += run * step
        if run < count:
            return pos
        block *= 2


def gather(buf: ByteArray, offsets: IntArray, dtype: str) -> NDArray[np.generic]:
    """Values of `dtype` (with byte order, e.g. ``<f8``) starting at each of `offsets`."""
    return Fields(buf, offsets).at(0, dtype, copy=True)


class Fields:
    """The fields at one distance from each of a chunk's record `offsets`, read in bulk.

    Records of one length one after another (the usual chunk) are equally spaced: every
    field is then a strided view of the chunk (no index array, no copy), and the spacing
    is found once for all the fields read. Otherwise each field is one fancy-index gather.
    """

    def __init__(self, buf: ByteArray, offsets: IntArray) -> None:
        """The records of `buf` (a decompressed chunk) that start at `offsets` [bytes]."""
        self.flat = np.ascontiguousarray(buf)
        self.offsets = offsets
        self.step = _common_step(offsets)

    def at(self, distance: int, dtype: str, *, copy: bool = False) -> NDArray[np.generic]:
        """The `dtype` value (with byte order) at `distance` [bytes] past each offset.

        Without `copy`, a read-only view of the chunk where the offsets are equally spaced:
        do not keep it longer than the chunk.
        """
        offsets, flat = self.offsets, self.flat
        size = np.dtype(dtype).itemsize
        step = self.step
        if step is not None and step >= size:  # records of one length: one strided view
            first = int(offsets[0]) + distance
            if first >= 0 and first + step * (offsets.size - 1) + size <= flat.size:
                view = np.ndarray(
                    (offsets.size,), np.dtype(dtype), buffer=flat, offset=first, strides=(step,)
                )
                if copy:
                    return view.copy()
                view.flags.writeable = False
                return view
        # a view whose item k is the value at byte k (items overlap: a stride of one byte), so
        # one 1-D fancy index takes every value (3x faster than rows of `size` bytes)
        values = np.ndarray(
            (max(flat.size - size + 1, 0),), np.dtype(dtype), buffer=flat, strides=(1,)
        )
        return values[offsets + distance]


def _common_step(offsets: IntArray) -> int | None:
    """The step between consecutive `offsets` when it is one positive number, else None."""
    if offsets.size < 2:  # noqa: PLR2004 - a step needs two offsets
        return None
    step = int(offsets[1] - offsets[0])
    if step <= 0 or int(offsets[-1] - offsets[0]) != step * (offsets.size - 1):
        return None
    return step if bool(np.all(np.diff(offsets) == step)) else None


def gather_u64(buf: ByteArray, offsets: IntArray) -> NDArray[np.uint64]:
    """Little-endian uint64 at each of `offsets`."""
    return np.asarray(gather(buf, offsets, "<u8"), dtype=np.uint64)


def log_times_ns(raw: NDArray[np.uint64]) -> IntArray:
    """Log times as int64 [ns], stamps past 2^63 clipped to the largest.

    Such a stamp is no time of this era; clipped, it stays far off instead of wrapping to a
    plausible negative one.
    """
    return np.minimum(raw, np.uint64(2**63 - 1)).astype(np.int64)


def channel_rows(channel_ids: IntArray) -> list[tuple[int, slice | NDArray[np.bool_]]]:
    """Each channel id among a chunk's messages with the rows that hold it, ids ascending.

    A writer that logs every channel once per tick writes the ids in one repeating cycle;
    each channel's rows are then a slice (a view, no mask). Otherwise a mask per channel.
    """
    ids = np.flatnonzero(np.bincount(channel_ids))  # np.unique, cheaper
    cycle, n = ids.size, channel_ids.size
    if n >= 2 * cycle and bool(np.array_equal(channel_ids[cycle:], channel_ids[:-cycle])):
        head = channel_ids[:cycle]
        if np.unique(head).size == cycle:  # each id once per cycle
            return [(int(head[j]), slice(int(j), None, cycle)) for j in np.argsort(head)]
    return [(int(cid), channel_ids == cid) for cid in ids.tolist()]


def inflate_whole(data: bytes, compression: str, claimed: int) -> bytes | None:
    """A chunk's `data` decompressed in one call, or None to take the streaming path.

    Only a zstd chunk of exactly one frame that states `claimed` bytes (or no size) and
    decompresses to `claimed` bytes is done here, so the output is bounded by `claimed`
    (already checked by the caller) and equals the streaming decompression's; anything else
    (several frames, a frame claiming another size, a corrupt frame) returns None and the
    streaming path gives its usual answer or warning.
    """
    if compression != "zstd" or claimed <= 0:
        return None
    try:
        if zstandard.frame_content_size(data) not in (claimed, -1):
            return None
        out = zstandard.ZstdDecompressor().decompress(
            data, max_output_size=claimed, allow_extra_data=False
        )
    except zstandard.ZstdError:
        return None
    return out if len(out) == claimed else None
