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
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np
from numpy.typing import NDArray
from trfc.parsers.fieldpath import FieldPath, extract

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
    tree: dict[str, Any] = {}
    getters: list[tuple[_Getter, FieldPath]] = []
    for path in paths:
        names: list[str] = []
        for part in path:
            if isinstance(part, int):
                break
            names.append(part)
        if not names or any(n.startswith("__") for n in names):
            return None
        rest = path[len(names) :]
        if not _insert(tree, names, Any if rest else float):
            return None
        getters.append((operator.attrgetter(".".join(names)), rest))
    try:
        struct = _struct("Message", tree)
    except (TypeError, ValueError):  # a name msgspec cannot take as a field
        return None
    return _Layout(msgspec.json.Decoder(struct).decode, getters)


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


def _struct(name: str, tree: dict[str, Any]) -> Any:  # noqa: ANN401 - a msgspec Struct type
    fields = [
        (key, _struct(f"{name}_{key}", sub) if isinstance(sub, dict) else sub)
        for key, sub in tree.items()
    ]
    # gc=False: a decoded JSON value holds no cycles, and untracked structs spare the cyclic
    # collector a pass over every message of the batch (a third of the decode time)
    return msgspec.defstruct(name, fields, gc=False)
