"""ROS 2 message definitions (``ros2msg`` schemas): field names and fixed CDR offsets.

A field whose position in the CDR payload does not depend on the data (no string or
sequence before it) can be read for all messages at once with numpy; `fixed_field` finds its
byte offset and dtype. Everything else goes through the generic decoder.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from trfc.parsers.fieldpath import FieldPath

PRIMITIVES: dict[str, tuple[str, int]] = {
    "bool": ("u1", 1),
    "byte": ("u1", 1),
    "char": ("u1", 1),
    "int8": ("i1", 1),
    "uint8": ("u1", 1),
    "int16": ("i2", 2),
    "uint16": ("u2", 2),
    "int32": ("i4", 4),
    "uint32": ("u4", 4),
    "int64": ("i8", 8),
    "uint64": ("u8", 8),
    "float32": ("f4", 4),
    "float64": ("f8", 8),
}
"""Fixed-size primitive types: numpy dtype code (without byte order) and size [bytes]."""

NUMERIC = frozenset(PRIMITIVES) - {"bool", "byte", "char"}

_BUILTIN_DEFINITIONS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
}

_SEPARATOR = re.compile(r"^=+\s*$", re.MULTILINE)
_CONSTANT = re.compile(r"^[A-Za-z_]\w*\s*=")
_ARRAY = re.compile(r"^(?P<base>[^\[\]]+)(?:\[(?P<bound><=)?(?P<size>\d*)\])?$")


class RecursiveSchemaError(ValueError):
    """A message type contains itself, directly or through other types: no payload ends."""


@dataclass(frozen=True)
class MsgField:
    """One field of a message definition."""

    name: str
    """Field name."""
    base: str
    """Element type: a primitive, ``string``, or a qualified message type ``pkg/Type``."""
    array: int | None
    """None for a scalar, N for a fixed array of N, -1 for a sequence."""


@dataclass(frozen=True)
class FixedField:
    """Where a numeric field sits in every CDR payload of a message type."""

    offset: int
    """Byte offset from the start of the payload, encapsulation header included."""
    dtype: str
    """numpy dtype code without byte order, e.g. ``f8``."""


class Definitions:
    """The message types of one schema, its own and the ones it depends on."""

    def __init__(self, schema_name: str, text: str) -> None:
        """Parse a ``ros2msg`` schema named `schema_name` (e.g. ``sensor_msgs/msg/JointState``)."""
        self.root = _normalise(schema_name, package=None)
        blocks = _SEPARATOR.split(text)
        self.types: dict[str, list[MsgField]] = {}
        for name, body in _BUILTIN_DEFINITIONS.items():
            self.types[name] = _parse_fields(body, package=name.split("/")[0])
        for i, block in enumerate(blocks):
            lines = block.strip().splitlines()
            if i == 0:
                type_name = self.root
            else:
                if not lines or not lines[0].startswith("MSG:"):
                    msg = "a dependency block must start with 'MSG: pkg/Type'"
                    raise ValueError(msg)
                type_name = _normalise(lines[0][4:].strip(), package=None)
                lines = lines[1:]
            self.types[type_name] = _parse_fields("\n".join(lines), package=type_name.split("/")[0])
        self._check_acyclic()

    def _check_acyclic(self) -> None:
        """Raise `RecursiveSchemaError` if a type reaches itself through its fields.

        ROS 2 forbids recursive messages; the layout walk and the decoders would recurse
        without end on one, so it is refused here, with the cycle named.
        """
        done: set[str] = set()

        def visit(name: str, path: list[str]) -> None:
            if name in path:
                cycle = " → ".join([*path[path.index(name) :], name])
                msg = f"recursive message type: {cycle}"
                raise RecursiveSchemaError(msg)
            if name in done or name not in self.types:
                return
            for f in self.types[name]:
                if f.base not in PRIMITIVES and f.base not in {"string", "wstring"}:
                    visit(f.base, [*path, name])
            done.add(name)

        for name in list(self.types):
            visit(name, [])

    def fields(self, type_name: str | None = None) -> list[MsgField]:
        """Fields of `type_name` (default: the schema's own type)."""
        return self.types[type_name or self.root]

    def fixed_field(self, path: FieldPath) -> FixedField | None:
        """Offset and dtype of the numeric field at `path`, or None if it is not at a fixed place.

        Raises:
            KeyError: the path names a field the definition does not have.
        """
        offset = 0  # CDR aligns relative to the byte after the 4-byte encapsulation header
        type_name = self.root
        remaining = list(path)
        while remaining:
            name = remaining.pop(0)
            if not isinstance(name, str):
                raise KeyError(f"index [{name}] where a field name belongs")
            f, start = self._locate(type_name, name, offset)
            index = remaining.pop(0) if remaining and isinstance(remaining[0], int) else None
            if start is None or f.array == -1 or f.base == "string":
                return None
            element = self._element(f, index if isinstance(index, int) else None, start)
            if element is None:
                return None
            offset = element
            if f.base in PRIMITIVES:
                if remaining:
                    raise KeyError(f"field {name!r} is a {f.base}, it has no sub-fields")
                code, size = PRIMITIVES[f.base]
                return FixedField(offset=4 + _align(offset, size), dtype=code)
            if not remaining:
                raise KeyError(f"field {name!r} is a message ({f.base}); name one of its fields")
            type_name = f.base
        return None

    def _locate(self, type_name: str, name: str, offset: int) -> tuple[MsgField, int | None]:
        """Field `name` of `type_name` and its start when the type starts at `offset`."""
        fields = self.fields(type_name)
        names = [f.name for f in fields]
        if name not in names:
            raise KeyError(f"no field {name!r}; fields there: {', '.join(names)}")
        position: int | None = offset
        for f in fields:
            if f.name == name:
                return f, position
            position = self._advance(f, position) if position is not None else None
        raise AssertionError  # pragma: no cover - name is in names

    def _element(self, f: MsgField, index: int | None, start: int) -> int | None:
        """Start of element `index` of fixed array `f` (or of `f` itself when scalar)."""
        if index is None:
            if f.array is not None:
                raise KeyError(f"field {f.name!r} is an array: add an index, e.g. {f.name}[0]")
            return start
        if f.array is None:
            raise KeyError(f"field {f.name!r} is not an array")
        if index >= f.array:
            raise KeyError(f"index [{index}] beyond {f.name}, an array of {f.array}")
        offset: int | None = start
        for _ in range(index):
            offset = (
                self._advance(MsgField(f.name, f.base, None), offset)
                if offset is not None
                else None
            )
        return offset

    def _advance(self, f: MsgField, offset: int) -> int | None:
        """Offset after field `f` starting at `offset`, or None if its size varies."""
        if f.array == -1 or f.base in {"string", "wstring"}:
            return None
        count = 1 if f.array is None else f.array
        for _ in range(count):
            if f.base in PRIMITIVES:
                size = PRIMITIVES[f.base][1]
                offset = _align(offset, size) + size
            else:
                for sub in self.fields(f.base):
                    advanced = self._advance(sub, offset)
                    if advanced is None:
                        return None
                    offset = advanced
        return offset


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


def _normalise(type_name: str, *, package: str | None) -> str:
    parts = type_name.strip().split("/")
    if len(parts) == 3 and parts[1] == "msg":  # noqa: PLR2004 - pkg/msg/Type
        return f"{parts[0]}/{parts[2]}"
    if len(parts) == 1:
        if parts[0] == "Header":
            return "std_msgs/Header"
        return f"{package}/{parts[0]}" if package else parts[0]
    return "/".join(parts)


def _parse_fields(body: str, *, package: str) -> list[MsgField]:
    fields: list[MsgField] = []
    for raw in body.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        type_text, _, rest = line.partition(" ")
        rest = rest.strip()
        if _CONSTANT.match(rest):  # "int32 FOO=1": a constant, not part of the payload
            continue
        name = rest.split()[0] if rest else ""
        match = _ARRAY.match(type_text)
        if not match or not name:
            msg = f"cannot read the field line {raw.strip()!r}"
            raise ValueError(msg)
        base = match.group("base")
        base = re.sub(r"<=\d+$", "", base)  # bounded string
        if base not in PRIMITIVES and base not in {"string", "wstring"}:
            base = _normalise(base, package=package)
        if match.group("size") is None and "[" not in type_text:
            array = None
        elif match.group("bound") or not match.group("size"):
            array = -1
        else:
            array = int(match.group("size"))
        fields.append(MsgField(name=name, base=base, array=array))
    return fields
