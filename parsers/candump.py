"""Bulk parser of ``candump -L`` files with numpy.

python-can's `CanutilsLogReader` is the reference: `tests/parsers/test_can_reader.py`
compares the two on the same files.
Lines of one length laid out like the first of them (the usual case: one interface, one
identifier width, one data length) are copied as rows of a byte matrix and sliced into
columns; times and identifiers are built digit by digit over the columns. Other lines go
through a general pass that finds each line's fields by searching for its separators.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from trfc.parsers.can_frames import FrameLog, bus_number
from trfc.parsers.dbc import ByteMatrix

IntArray = NDArray[np.int64]
_Fields = tuple[Any, ...]
"""Times, ids, interface names, extended, lengths, data, FD flags of a block of lines."""

_HEX = np.full(256, 255, dtype=np.uint8)
for _k, _c in enumerate(b"0123456789abcdef"):
    _HEX[_c] = _k
for _k, _c in enumerate(b"ABCDEF"):
    _HEX[_c] = 10 + _k
_CHUNK = 1 << 17
"""Lines parsed together (bounds the temporary index arrays)."""


def parse_candump(raw: bytes) -> FrameLog | None:
    """Frames of a ``candump -L`` file in bulk; None when a line is not the plain layout.

    A line is ``(seconds) interface id#hexdata``, ``id##Fhexdata`` for CAN FD (F: flags),
    optionally followed by `` R`` or `` T``. Remote frames (``id#R``) go to python-can.
    """
    buf = np.frombuffer(raw, dtype=np.uint8)
    if buf.size == 0:
        return None
    ends = np.flatnonzero(buf == ord("\n"))
    if ends.size == 0 or ends[-1] != buf.size - 1:
        ends = np.append(ends, buf.size)
    starts = np.concatenate(([0], ends[:-1] + 1))
    nonempty = ends - starts > 1
    starts, ends = starts[nonempty], ends[nonempty]
    ends = ends - (buf[ends - 1] == ord("\r"))
    n = starts.size
    out = _Columns(n)
    rest: list[IntArray] = []
    lengths = ends - starts
    groups = np.unique(lengths)
    for length in groups.tolist() if groups.size <= _MAX_LAYOUTS else []:
        rows = np.flatnonzero(lengths == length)
        windows = np.lib.stride_tricks.sliding_window_view(buf, length)  # rows copied whole
        for k in range(0, rows.size, _CHUNK):
            chunk = rows[k : k + _CHUNK]
            lines = windows[starts[chunk]]
            parsed = _same_layout(lines)
            if parsed is None:
                rest.append(chunk)
                continue
            ok, fields = parsed
            out.put(chunk[ok], fields)
            rest.append(chunk[~ok])
    if groups.size > _MAX_LAYOUTS:
        rest = [np.arange(n)]
    left = np.concatenate(rest) if rest else np.zeros(0, dtype=np.int64)
    left.sort()
    for k in range(0, left.size, _CHUNK):
        chunk = left[k : k + _CHUNK]
        general = _parse_lines(buf, starts[chunk], ends[chunk])
        if general is None:
            return None
        out.put(chunk, general)
    return out.frames()


_MAX_LAYOUTS = 64
"""Line lengths parsed by the fixed-layout path; more send every line to the general one."""


class _Columns:
    """Frame fields collected group by group, put back in file order."""

    def __init__(self, n: int) -> None:
        self.time_s = np.zeros(n)
        self.ids = np.zeros(n, dtype=np.uint32)
        self.extended = np.zeros(n, dtype=bool)
        self.bus = np.zeros(n, dtype=np.int64)
        self.length = np.zeros(n, dtype=np.int64)
        self.fd = np.zeros(n, dtype=bool)
        self.data: list[tuple[IntArray, ByteMatrix]] = []

    def put(self, rows: IntArray, fields: _Fields) -> None:
        if rows.size == 0:
            return
        time_s, ids, names, extended, length, data, fd = fields
        self.time_s[rows] = time_s
        self.ids[rows] = ids
        self.extended[rows] = extended
        if bool(np.all(names == names[0])):  # one interface: no sort needed
            self.bus[rows] = bus_number(names[0].decode("ascii", "replace"), one_based=False)
        else:
            unique, inverse = np.unique(names, return_inverse=True)
            numbers = [
                bus_number(b.decode("ascii", "replace"), one_based=False) for b in unique.tolist()
            ]
            self.bus[rows] = np.array(numbers, dtype=np.int64)[inverse.ravel()]
        self.length[rows] = length
        self.fd[rows] = fd
        self.data.append((rows, data))

    def frames(self) -> FrameLog:
        width = max([8, *(d.shape[1] for _, d in self.data)])
        data = np.zeros((self.time_s.size, width), dtype=np.uint8)
        for rows, block in self.data:
            data[rows, : block.shape[1]] = block
        return FrameLog(self.time_s, self.ids, self.extended, self.bus, self.length, data, self.fd)


def _same_layout(lines: ByteMatrix) -> tuple[NDArray[np.bool_], _Fields] | None:  # noqa: C901
    """Fields of lines of one length laid out like the first one (column slices, no search).

    Returns which rows follow the first row's layout and their fields, or None when the first
    row is not a plain frame.
    """
    first = lines[0]
    close = np.flatnonzero(first == ord(")"))
    spaces = np.flatnonzero(first == ord(" "))
    if first[0] != ord("(") or close.size != 1 or spaces.size < 2:  # noqa: PLR2004
        return None
    c, s1, s2 = int(close[0]), int(spaces[0]), int(spaces[1])
    hashes = np.flatnonzero(first[s2:] == ord("#")) + s2
    if s1 != c + 1 or hashes.size == 0:
        return None
    h = int(hashes[0])
    fd = h + 1 < first.size and first[h + 1] == ord("#")
    data_start = h + 3 if fd else h + 1
    end = int(spaces[2]) if spaces.size > 2 else first.size  # noqa: PLR2004 - " R" / " T"
    n_chars = end - data_start
    if n_chars < 0 or n_chars % 2 or (h - s2 - 1) > 8 or h - s2 - 1 < 1:  # noqa: PLR2004
        return None
    ok = (lines[:, 0] == ord("(")) & (lines[:, c] == ord(")")) & (lines[:, s1] == ord(" "))
    ok &= (lines[:, s2] == ord(" ")) & (lines[:, h] == ord("#"))
    if fd:
        ok &= lines[:, h + 1] == ord("#")
    elif h + 1 < first.size:
        ok &= lines[:, h + 1] != ord("#")
    if end < first.size:
        ok &= lines[:, end] == ord(" ")
    id_nibbles = _HEX[lines[:, s2 + 1 : h]]
    data_nibbles = _HEX[lines[:, data_start:end]]
    for nibbles in (id_nibbles, data_nibbles):  # a non-hex character looks up as 255
        if nibbles.size and int(nibbles.max()) > 15:  # noqa: PLR2004 - rows checked only then
            ok &= nibbles.max(axis=1) < 16  # noqa: PLR2004
    everything = bool(ok.all())
    good = lines if everything else lines[ok]
    time_s = _digits_seconds(good[:, 1:c])
    if time_s is None:
        return None
    ids = np.zeros(good.shape[0], dtype=np.uint32)
    for column in (id_nibbles if everything else id_nibbles[ok]).T:  # Horner, one digit a step
        ids = (ids << np.uint32(4)) | column
    pairs = data_nibbles if everything else data_nibbles[ok]
    data = (pairs[:, 0::2] << 4) | pairs[:, 1::2]
    names = np.ascontiguousarray(good[:, s1 + 1 : s2]).view(f"S{s2 - s1 - 1}").ravel()
    count = good.shape[0]
    extended = np.full(count, h - s2 - 1 > 3) | (ids > 0x7FF)  # noqa: PLR2004
    fields = (
        time_s,
        ids,
        names,
        extended,
        np.full(count, n_chars // 2, dtype=np.int64),
        data.astype(np.uint8),
        np.full(count, fd),
    )
    return ok, fields


def _digits_seconds(chars: ByteMatrix) -> NDArray[np.float64] | None:
    """``seconds.fraction`` of equal width in each row, by digit arithmetic."""
    dots = np.flatnonzero(chars[0] == ord("."))
    if dots.size != 1 or not bool(np.all(chars[:, dots[0]] == ord("."))):
        return None
    dot, width = int(dots[0]), chars.shape[1]
    digits = chars - np.uint8(ord("0"))
    digits[:, dot] = 0
    if int(digits.max()) > 9:  # noqa: PLR2004
        return None
    whole = np.zeros(chars.shape[0], dtype=np.int64)
    frac = np.zeros(chars.shape[0], dtype=np.int64)
    for k in range(dot):  # Horner over the columns: a few vector steps, exact in integers
        whole = whole * 10 + digits[:, k]
    for k in range(dot + 1, width):
        frac = frac * 10 + digits[:, k]
    return np.asarray(whole + frac / 10.0 ** (width - dot - 1), dtype=np.float64)


def _parse_lines(
    buf: NDArray[np.uint8], starts: NDArray[np.int64], ends: NDArray[np.int64]
) -> _Fields | None:
    """Fields of the lines [starts, ends) of `buf`, or None if one is not a plain frame."""
    lo, hi = int(starts[0]), int(ends[-1])
    seg = buf[lo:hi]
    starts, ends = starts - lo, ends - lo
    if not bool(np.all(seg[starts] == ord("("))):
        return None
    closes = np.flatnonzero(seg == ord(")"))
    spaces = np.flatnonzero(seg == ord(" "))
    hashes = np.flatnonzero(seg == ord("#"))
    close = _next(closes, starts)
    space1 = _next(spaces, close)
    space2 = _next(spaces, None if space1 is None else space1 + 1)
    hash1 = _next(hashes, space2)
    if close is None or space1 is None or space2 is None or hash1 is None:
        return None
    space3 = _next_or(spaces, space2 + 1, hi - lo)
    frame_end = np.minimum(ends, space3)
    ok = (close < ends) & (space1 == close + 1) & (space2 < hash1) & (hash1 < frame_end)
    if not bool(ok.all()):
        return None
    fd = seg[np.minimum(hash1 + 1, seg.size - 1)] == ord("#")
    data_start = np.where(fd, hash1 + 3, hash1 + 1)
    n_chars = frame_end - data_start
    if bool(np.any(n_chars < 0)) or bool(np.any(n_chars % 2)):
        return None  # remote frames (id#R) and odd lines: python-can decides
    time_s = _seconds(seg, starts + 1, close - starts - 1)
    names = _fixed(seg, space1 + 1, space2 - space1 - 1)
    id_len = hash1 - space2 - 1
    ids = _hex_number(seg, space2 + 1, id_len)
    data = _hex_bytes(seg, data_start, n_chars // 2)
    if ids is None or data is None:
        return None
    extended = (id_len > 3) | (ids > 0x7FF)  # noqa: PLR2004 - candump writes 8 digits for 29 bits
    return time_s, ids.astype(np.uint32), names, extended, (n_chars // 2).astype(np.int64), data, fd


def _next(positions: IntArray, after: IntArray | None) -> IntArray | None:
    """The first of `positions` at or after each of `after` (None past the end)."""
    if after is None:
        return None
    k = np.searchsorted(positions, after)
    if bool(np.any(k >= positions.size)):
        return None
    return positions[k]


def _next_or(positions: IntArray, after: IntArray, default: int) -> IntArray:
    """As `_next`, with `default` past the end."""
    return np.append(positions, default)[np.searchsorted(positions, after)]


def _seconds(
    seg: NDArray[np.uint8], start: NDArray[np.int64], length: NDArray[np.int64]
) -> NDArray[np.float64]:
    """``seconds.fraction`` fields as float: digit arithmetic when all have one layout."""
    width = int(length[0])
    if bool(np.all(length == width)) and 0 < width <= 24:  # noqa: PLR2004
        chars = seg[start[:, None] + np.arange(width)]
        dots = np.flatnonzero(chars[0] == ord("."))
        if dots.size == 1 and bool(np.all(chars[:, dots[0]] == ord("."))):
            dot = int(dots[0])
            digits = chars.astype(np.int64) - ord("0")
            digits[:, dot] = 0
            if bool(np.all((digits >= 0) & (digits <= 9))):  # noqa: PLR2004
                whole = digits[:, :dot] @ (10 ** np.arange(dot - 1, -1, -1, dtype=np.int64))
                n_frac = width - dot - 1
                frac = digits[:, dot + 1 :] @ (10 ** np.arange(n_frac - 1, -1, -1, dtype=np.int64))
                return np.asarray(whole + frac / 10.0**n_frac, dtype=np.float64)
    return _fixed(seg, start, length).astype(np.float64)


def _chars(
    seg: NDArray[np.uint8], start: NDArray[np.int64], length: NDArray[np.int64]
) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
    width = max(int(length.max()), 1)
    if bool(np.all(length == width)):
        return seg[start[:, None] + np.arange(width)], np.ones((start.size, width), dtype=bool)
    index = start[:, None] + np.arange(width)
    inside = np.arange(width) < length[:, None]
    chars = seg[np.minimum(index, seg.size - 1)]
    chars[~inside] = 0
    return chars, inside


def _fixed(
    seg: NDArray[np.uint8], start: NDArray[np.int64], length: NDArray[np.int64]
) -> NDArray[np.bytes_]:
    chars, _ = _chars(seg, start, length)
    return np.ascontiguousarray(chars).view(f"S{chars.shape[1]}").ravel()


def _hex_number(
    seg: NDArray[np.uint8], start: NDArray[np.int64], length: NDArray[np.int64]
) -> NDArray[np.uint64] | None:
    chars, inside = _chars(seg, start, length)
    nibbles = _HEX[chars]
    if bool(np.any(nibbles[inside] == 255)) or bool(np.any(length > 8)):  # noqa: PLR2004
        return None
    power = np.clip(length[:, None] - 1 - np.arange(chars.shape[1]), 0, None).astype(np.uint64)
    weights = np.where(inside, np.uint64(16) ** power, np.uint64(0))
    return np.asarray((nibbles.astype(np.uint64) * weights).sum(axis=1), dtype=np.uint64)


def _hex_bytes(
    seg: NDArray[np.uint8], start: NDArray[np.int64], count: NDArray[np.int64]
) -> ByteMatrix | None:
    width = max(int(count.max()), 8)
    out = np.zeros((start.size, width), dtype=np.uint8)
    for n in np.unique(count).tolist():
        if n == 0:
            continue
        rows = np.flatnonzero(count == n)
        nibbles = _HEX[seg[start[rows, None] + np.arange(2 * n)]]
        if bool(np.any(nibbles == 255)):  # noqa: PLR2004
            return None
        out[rows, :n] = (nibbles[:, 0::2] << 4) | nibbles[:, 1::2]
    return out
