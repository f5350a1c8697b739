"""JSON MCAP messages decoded in bulk: only the mapped fields, by msgspec, into float arrays.

The generic path (`mcap_decode`) runs `json.loads` and a field lookup per message: about
7 µs a message, most of a JSON log's read time. Here a msgspec decoder is built once per set
of field paths, for a struct that holds just those fields (typed ``float`` where the path is
all names, the raw value where it goes through an array index); msgspec skips every other
field in C. A batch (one channel's messages in one chunk) is decoded this way or not at all:
any message that msgspec rejects (a missing field, a string or bool where a number belongs,
``NaN``, a number out of range, a byte-order mark, non-UTF-8 text) sends the whole batch back
to the generic decoder, so values and error messages are the generic ones. A batch that
is decoded here gives the values `json.loads` gives, bit for bit (tests/parsers/test_mcap_json.py).

A chunk of JSON message records only (every chunk but the first, in the usual file) is
decoded whole first (`chunk_columns`): the chunk itself, its record headers overwritten,
is one JSON array read in one msgspec call, with no payload cut out; a random separator
proves that each payload was one value of its own. A chunk or channel it cannot vouch for
goes to the per-channel path above (tests/parsers/test_mcap_json_chunk.py).
"""

from __future__ import annotations

import functools
import math
import operator
import secrets
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import msgspec
import numpy as np
from numpy.typing import NDArray
from trfc.parsers.fieldpath import FieldPath, extract
from trfc.parsers.mcap_records import MESSAGE_DATA, MESSAGE_HEADER, OPCODE_MESSAGE, gather

FloatArray = NDArray[np.float64]
Payload = bytes | memoryview
_Getter = Callable[[Any], Any]


@dataclass(frozen=True)
class _Layout:
    """A msgspec decoder for the fields at some paths, and how to read each path back."""

    decode: Callable[[Payload], Any]
    """msgspec's decode for a struct of just those fields."""
    getters: list[tuple[_Getter, FieldPath]]
    """Per path: attribute getter of the decoded struct, and the rest of the path after an
    array index (empty when the struct field is the number itself)."""


def json_columns(
    payloads: Sequence[Payload], paths: Sequence[FieldPath]
) -> list[FloatArray] | None:
    """The numbers at `paths` in each JSON payload, one float64 array per path.

    Returns None when the fast path does not apply to these paths or to one of the payloads;
    the caller then decodes the batch with the generic decoder, which reports the problem.
    """
    layout = _layout(tuple(paths))
    if layout is None or not payloads or not _utf8(payloads):
        return None
    decode = layout.decode
    try:
        messages = list(map(decode, payloads))
    except msgspec.DecodeError:  # ValidationError too: a field missing or of another type
        return None
    columns = []
    for getter, rest in layout.getters:
        values: list[Any] | None = list(map(getter, messages))
        if rest:
            values = _numbers(values or [], rest)
            if values is None:
                return None
        column = np.array(values, dtype=np.float64)
        if rest and not bool(np.isfinite(column).all()):
            return None  # an int too large for float64: the generic decoder says so
        columns.append(column)
    return columns


def json_columns_in(
    buf: NDArray[np.uint8],
    data_offsets: NDArray[np.int64],
    lengths: NDArray[np.int64],
    paths: Sequence[FieldPath],
) -> list[FloatArray] | None:
    """`json_columns` of the payloads at `data_offsets` (lengths `lengths`) in a chunk `buf`."""
    raw = buf.base if isinstance(buf.base, bytes) and len(buf.base) == buf.size else buf.tobytes()
    payloads = [
        raw[o : o + n] for o, n in zip(data_offsets.tolist(), lengths.tolist(), strict=True)
    ]
    return json_columns(payloads, paths)


def chunk_columns(
    buf: NDArray[np.uint8],
    messages: NDArray[np.int64],
    channels: Sequence[tuple[NDArray[np.int64], Sequence[FieldPath]]],
) -> list[list[FloatArray] | None] | None:
    """Each channel's numbers at its paths, for a chunk of JSON message records only, in one call.

    `buf` is a decompressed chunk that holds message records only, at `messages` (ascending);
    `channels` gives per channel the offsets of its records (some of `messages`) and its
    paths (none for a channel only counted; its messages must still fit the layout).

    The chunk itself becomes one JSON array: a copy whose record headers (31 bytes before
    each payload) are overwritten with ``,N,`` and spaces, N a random 63-bit number drawn
    once per process, so the text reads ``[p0 ,N, p1 ,N, ... ]``. It is decoded in one
    msgspec call as a list of layout structs and N's. Exactly 2n - 1 items with N at every
    odd place prove that each payload was one JSON value of its own: a payload that ends
    inside a string or an object swallows the N after it, one holding two values adds an
    item, and to make up for either a payload would have to guess N. Each item is then what
    `json_columns` decodes from that payload alone, and so is each value.

    Returns per channel its columns (one float64 array per path, `[]` without paths), or
    None for a channel whose values a message leaves in doubt (a field missing or null, an
    array item that is not a number): that channel takes the per-channel path. None for the
    whole chunk when it is not such a chunk, a message does not fit the layout (any JSON
    error, a field of another type, ``NaN``), the text is not ASCII, or the paths cannot be
    one struct.
    """
    layout = _chunk_layout(tuple(tuple(paths) for _, paths in channels))
    if layout is None or messages.size == 0 or not _tiled(buf, messages):
        return None
    structs = _chunk_items(layout, _chunk_text(buf, messages), messages.size)
    if structs is None:
        return None
    # the item of the record at byte k is row[k // 31] (records hold 31 bytes at least, so
    # no two starts share a slot): a scatter, then a gather per channel, 10x faster than a
    # binary search. Slots where no record starts hold garbage, so each channel's rows are
    # checked to lead back to its offsets
    row = np.empty(buf.size // MESSAGE_DATA + 1, np.int32)  # < 2^31 records: MAX_CHUNK_BYTES
    row[messages // MESSAGE_DATA] = np.arange(messages.size, dtype=np.int32)
    out: list[list[FloatArray] | None] = []
    for offsets, paths in channels:
        if offsets.size == 0 or int(offsets.min()) < 0 or int(offsets.max()) >= buf.size:
            return None
        rows = row[offsets // MESSAGE_DATA]
        if not np.array_equal(messages.take(rows, mode="clip"), offsets):
            return None
        out.append(_struct_columns(_rows(structs, rows), [layout.getters[p] for p in paths]))
    return out


def _chunk_text(buf: NDArray[np.uint8], messages: NDArray[np.int64]) -> NDArray[np.uint8]:
    """The chunk as ``[p0 ,N, p1 ,N, ... ]``: a copy, its record headers overwritten."""
    work = np.empty(buf.size + 1, np.uint8)  # the chunk and a closing bracket
    work[:-1] = buf
    work[-1] = ord("]")
    # items k of this view are work[k : k + MESSAGE_DATA] (a stride of one byte): one fancy
    # assignment overwrites every record header
    heads = np.ndarray((work.size - MESSAGE_DATA + 1,), _SEPARATOR.dtype, buffer=work, strides=(1,))
    heads[messages[1:]] = _SEPARATOR
    heads[0] = _OPENING
    return work


def _chunk_items(layout: _ChunkLayout, text: NDArray[np.uint8], n: int) -> list[Any] | None:
    """The `n` structs of a chunk's `text`, or None unless it is n values N apart in ASCII."""
    if int(text.max()) >= 0x80:  # noqa: PLR2004 - not ASCII: the per-payload UTF-8 check
        return None
    try:
        items = layout.decode(text.data)
    except msgspec.DecodeError:  # ValidationError too
        return None
    if len(items) != 2 * n - 1 or items[1::2].count(_NONCE) != n - 1:
        return None
    return items[0::2]


@dataclass(frozen=True)
class _ChunkLayout:
    """A msgspec decoder for a chunk's text (`chunk_columns`), and how to read each path."""

    decode: Callable[[memoryview], list[Any]]
    """msgspec's decode for a list of structs (every path's fields, all optional) and N's."""
    getters: dict[FieldPath, tuple[_Getter, FieldPath]]
    """Per path: attribute getter of a decoded struct, and the rest after an array index."""


_NONCE = secrets.randbits(63)
"""The number between the payloads of a chunk's text: random, so no payload can forge it."""
_SEPARATOR = np.void(f",{_NONCE},".encode().ljust(MESSAGE_DATA))
"""What every record header but the first becomes in a chunk's text."""
_OPENING = np.void(b"[".ljust(MESSAGE_DATA))
"""What the first record header becomes."""


def _tiled(buf: NDArray[np.uint8], messages: NDArray[np.int64]) -> bool:
    """The message records at `messages` follow one another from byte 0 to the end of `buf`."""
    if int(messages[0]) != 0 or int(messages[-1]) + MESSAGE_DATA > buf.size:
        return False
    lengths = gather(buf, messages + 1, "<u8").astype(np.int64)
    ends = messages + (MESSAGE_DATA - MESSAGE_HEADER) + lengths
    return (
        bool(np.all(gather(buf, messages, "u1") == OPCODE_MESSAGE))
        and bool(np.all(lengths >= MESSAGE_HEADER))
        and int(ends[-1]) == buf.size
        and bool(np.array_equal(ends[:-1], messages[1:]))
    )


def _rows(structs: list[Any], rows: NDArray[np.integer[Any]]) -> list[Any]:
    """The items at `rows` of `structs`: a slice when they are evenly spaced (the usual)."""
    first, last = int(rows[0]), int(rows[-1])
    if rows.size > 1:
        step = int(rows[1]) - first
        if (
            step > 0
            and last - first == step * (rows.size - 1)
            and bool(np.all(np.diff(rows) == step))
        ):
            return structs[first : last + 1 : step]
    return [structs[k] for k in rows.tolist()]


def _struct_columns(
    messages: list[Any], getters: list[tuple[_Getter, FieldPath]]
) -> list[FloatArray] | None:
    """The columns of decoded chunk structs, or None when one is missing or not a number."""
    columns = []
    for getter, rest in getters:
        try:
            if rest:
                numbers = _numbers(list(map(getter, messages)), rest)
                if numbers is None:
                    return None
                column = np.array(numbers, dtype=np.float64)
            else:
                column = np.fromiter(map(getter, messages), np.float64, count=len(messages))
        except AttributeError:  # an object on the way is missing or null (None)
            return None
        # NaN only where a field is missing (its default): msgspec refuses NaN literals; an
        # int too large for float64 after an array index (the generic decoder says so)
        if not bool(np.isfinite(column).all()):
            return None
        columns.append(column)
    return columns


@functools.lru_cache(maxsize=256)
def _chunk_layout(channels: tuple[tuple[FieldPath, ...], ...]) -> _ChunkLayout | None:
    """The chunk decoder for every channel's paths, or None when they cannot be one struct."""
    parsed = _tree(p for paths in channels for p in paths)
    if parsed is None or not parsed[1]:
        return None
    tree, getters = parsed
    try:
        struct = _struct("Message", tree, optional=True)
    except (TypeError, ValueError):  # a name msgspec cannot take as a field
        return None
    item = struct | Literal[_NONCE]
    return _ChunkLayout(msgspec.json.Decoder(list[item]).decode, getters)  # type: ignore[valid-type]


def _utf8(payloads: Sequence[Payload]) -> bool:
    """Every payload is text `json.loads` reads as UTF-8 (msgspec skips fields unread)."""
    joined = b"".join(payloads)
    if joined.isascii():
        return True
    try:
        for p in payloads:  # one by one: a character split between two payloads is invalid
            bytes(p).decode("utf-8", "surrogatepass")  # what json.loads does with bytes
    except UnicodeDecodeError:
        return False
    return True


def _numbers(values: list[Any], rest: FieldPath) -> list[float] | None:
    """`rest` of each path followed into the raw values; None unless all are numbers."""
    out: list[float] = []
    for value in values:
        try:
            number: Any = extract(value, rest)
        except (KeyError, IndexError):
            return None
        kind = type(number)
        if kind is float:
            out.append(number)
        elif kind is int:
            try:
                out.append(float(number))
            except OverflowError:
                return None
        else:
            return None
    return out


@functools.lru_cache(maxsize=256)
def _layout(paths: tuple[FieldPath, ...]) -> _Layout | None:
    """The decoder for `paths`, or None when they cannot be a struct (e.g. they conflict)."""
    parsed = _tree(paths)
    if parsed is None:
        return None
    tree, getters = parsed
    try:
        struct = _struct("Message", tree)
    except (TypeError, ValueError):  # a name msgspec cannot take as a field
        return None
    return _Layout(msgspec.json.Decoder(struct).decode, [getters[p] for p in paths])


def _tree(
    paths: Iterable[FieldPath],
) -> tuple[dict[str, Any], dict[FieldPath, tuple[_Getter, FieldPath]]] | None:
    """The nested field names of `paths` (a struct's tree) and each path's getter and rest.

    None when a path has no name to start with or conflicts with another (`_insert`).
    """
    tree: dict[str, Any] = {}
    getters: dict[FieldPath, tuple[_Getter, FieldPath]] = {}
    for path in dict.fromkeys(paths):
        names = _names(path)
        if names is None:
            return None
        rest = path[len(names) :]
        if not _insert(tree, names, Any if rest else float):
            return None
        getters[path] = (operator.attrgetter(".".join(names)), rest)
    return tree, getters


def _names(path: FieldPath) -> list[str] | None:
    """The names `path` starts with (up to an array index); None when there are none to use."""
    names: list[str] = []
    for part in path:
        if isinstance(part, int):
            break
        names.append(part)
    if not names or any(n.startswith("__") for n in names):
        return None
    return names


def _insert(tree: dict[str, Any], names: list[str], leaf: object) -> bool:
    """Put `leaf` at `names` in the nested `tree`; False when a path conflicts with another."""
    node = tree
    for name in names[:-1]:
        child = node.setdefault(name, {})
        if not isinstance(child, dict):
            return False
        node = child
    last = names[-1]
    if last in node and node[last] != leaf:
        return False
    node[last] = leaf
    return True


def _struct(name: str, tree: dict[str, Any], *, optional: bool = False) -> Any:  # noqa: ANN401 - a msgspec Struct type
    """A struct type for `tree`; `optional`: every field may be missing (NaN, None: its default)."""
    fields: list[Any] = []
    for key, sub in tree.items():
        kind = _struct(f"{name}_{key}", sub, optional=optional) if isinstance(sub, dict) else sub
        if not optional:
            fields.append((key, kind))
        elif kind is float:
            fields.append((key, float, math.nan))
        else:
            fields.append((key, kind | None, None))
    # gc=False: a decoded JSON value holds no cycles, and untracked structs spare the cyclic
    # collector a pass over every message of the batch (a third of the decode time)
    return msgspec.defstruct(name, fields, gc=False)
