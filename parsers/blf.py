"""Bulk reader of Vector BLF files of classic CAN frames, with numpy.

A BLF file is a header and a sequence of log containers (zlib-compressed or plain), whose
joined contents are objects: a 16-byte base header (``LOBJ``, header size, header version,
object size, object type), the rest of the header (flags and a timestamp), the payload, and
padding to the object size's remainder modulo 4 (the layout python-can's `BLFReader` reads).
Runs of equal objects are confirmed in vectorised blocks, as MCAP chunks are
(`parsers.mcap_records`). Files holding anything but CAN_MESSAGE objects (CAN FD, error
frames, other buses) return None and are read with python-can; the test suite compares both
readers on the same files.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
from numpy.typing import NDArray
from trfc.parsers.can_frames import FrameLog
from trfc.parsers.dbc import ByteMatrix

IntArray = NDArray[np.int64]

_FILE_HEADER = struct.Struct("<4sL")
_SYSTEMTIME_OFFSET = 40
"""Byte offset of the start time (eight uint16, a Windows SYSTEMTIME) in the file header."""
_OBJECT = struct.Struct("<4sHHLL")
_CONTAINER = struct.Struct("<H6xL4x")
LOG_CONTAINER = 10
CAN_MESSAGES = (1, 86)
"""CAN_MESSAGE and CAN_MESSAGE2: classic frames, the same first 16 payload bytes."""
_ZLIB, _PLAIN = 2, 0
_TEN_MICROSECONDS = 1
"""Object flag: the timestamp counts 10 µs, else nanoseconds."""
_EXTENDED = 0x80000000
_REMOTE = 0x80
_STREAK = 8


def parse_blf(raw: bytes) -> FrameLog | None:
    """Frames of a BLF file of classic CAN messages; None for anything else."""
    if len(raw) < _SYSTEMTIME_OFFSET + 16 or raw[:4] != b"LOGG":
        return None
    _, header_size = _FILE_HEADER.unpack_from(raw)
    start = _start_time(raw)
    data = _contents(raw, header_size)
    if data is None:
        return None
    buf = np.frombuffer(data, dtype=np.uint8)
    offsets = _object_offsets(buf, data)
    if offsets is None or offsets.size == 0:
        return None
    kinds = _u32(buf, offsets + 12)
    if not bool(np.isin(kinds, CAN_MESSAGES).all()):
        return None  # CAN FD, error frames, ...: python-can
    header = _u16(buf, offsets + 4).astype(np.int64)
    flags = _u32(buf, offsets + 16)
    ticks = np.ascontiguousarray(buf[(offsets + 24)[:, None] + np.arange(8)]).view("<u8").ravel()
    factor = np.where(flags == _TEN_MICROSECONDS, 1e-5, 1e-9)
    payload = offsets + header
    channel = _u16(buf, payload).astype(np.int64)
    frame_flags = buf[payload + 2]
    dlc = buf[payload + 3].astype(np.int64)
    can_id = _u32(buf, payload + 4)
    frames: ByteMatrix = buf[(payload + 8)[:, None] + np.arange(8)]
    length = np.minimum(dlc, 8)
    data_rows = np.where(np.arange(8) < length[:, None], frames, 0).astype(np.uint8)
    remote = (frame_flags & _REMOTE) != 0
    keep = ~remote
    return FrameLog(
        (ticks * factor + start)[keep],
        (can_id & 0x1FFFFFFF).astype(np.uint32)[keep],
        ((can_id & _EXTENDED) != 0)[keep],
        channel[keep],
        length[keep],
        data_rows[keep],
        np.zeros(int(keep.sum()), dtype=bool),
        int(remote.sum()),
    )


def _start_time(raw: bytes) -> float:
    """The file's start time as python-can's BLFReader takes it [s since the epoch]."""
    from can.io.blf import systemtime_to_timestamp  # noqa: PLC0415 - optional dependency

    fields = struct.unpack_from("<8H", raw, _SYSTEMTIME_OFFSET)
    return float(systemtime_to_timestamp(fields))


def _contents(raw: bytes, header_size: int) -> bytes | None:
    """The joined contents of every log container (objects may span two containers)."""
    pieces: list[bytes] = []
    pos = header_size
    while pos + _OBJECT.size <= len(raw):
        signature, _, _, size, kind = _OBJECT.unpack_from(raw, pos)
        if signature != b"LOBJ" or size < _OBJECT.size + _CONTAINER.size:
            return None
        if kind == LOG_CONTAINER:
            method, _ = _CONTAINER.unpack_from(raw, pos + _OBJECT.size)
            body = raw[pos + _OBJECT.size + _CONTAINER.size : pos + size]
            if method == _ZLIB:
                try:
                    pieces.append(zlib.decompress(body))
                except zlib.error:
                    return None
            elif method == _PLAIN:
                pieces.append(body)
            else:
                return None
        pos += size + size % 4
    return b"".join(pieces)


def _object_offsets(buf: NDArray[np.uint8], data: bytes) -> IntArray | None:
    """Start of every object; None when one does not start with ``LOBJ`` where expected."""
    starts: list[IntArray] = []
    singles: list[int] = []
    pos, streak, last = 0, 0, -1
    n = len(data)
    while pos + _OBJECT.size <= n:
        signature, _, _, size, _ = _OBJECT.unpack_from(data, pos)
        if signature != b"LOBJ" or size < _OBJECT.size or pos + size > n:
            return None
        step = size + size % 4
        streak = streak + 1 if step == last else 0
        last = step
        singles.append(pos)
        pos += step
        if streak >= _STREAK:
            starts.append(np.array(singles, dtype=np.int64))
            singles = []
            pos = _equal_run(buf, pos, step, starts)
            streak = 0
    if n - pos > 8:  # noqa: PLR2004 - more than padding left over
        return None
    starts.append(np.array(singles, dtype=np.int64))
    return np.concatenate(starts)


def _equal_run(buf: NDArray[np.uint8], pos: int, step: int, starts: list[IntArray]) -> int:
    """Append the starts of the objects of `step` bytes from `pos` on; return the next start."""
    signature = np.frombuffer(b"LOBJ", dtype=np.uint8)
    block = 256
    while True:
        count = min(block, (buf.size - pos) // step)
        if count == 0:
            return pos
        candidates = pos + step * np.arange(count, dtype=np.int64)
        same = np.all(buf[candidates[:, None] + np.arange(4)] == signature, axis=1)
        size = _u32(buf, candidates + 8).astype(np.int64)
        same &= size + size % 4 == step
        run = count if bool(same.all()) else int(np.argmin(same))
        starts.append(candidates[:run])
        pos += run * step
        if run < count:
            return pos
        block *= 2


def _u16(buf: NDArray[np.uint8], offsets: IntArray) -> NDArray[np.uint16]:
    return np.ascontiguousarray(buf[offsets[:, None] + np.arange(2)]).view("<u2").ravel()


def _u32(buf: NDArray[np.uint8], offsets: IntArray) -> NDArray[np.uint32]:
    return np.ascontiguousarray(buf[offsets[:, None] + np.arange(4)]).view("<u4").ravel()
