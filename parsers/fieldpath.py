"""Dotted field paths with array indices, e.g. ``velocity[0]`` or ``header.stamp.sec``."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

from trfc.errors import ChannelError

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")

FieldPath = tuple[str | int, ...]


def parse_field_path(text: str) -> FieldPath:
    """Split ``a.b[2].c`` into ``("a", "b", 2, "c")``.

    Raises:
        ChannelError: the text is not a dotted path of names with optional ``[i]`` indices.
    """
    parts: list[str | int] = []
    for piece in text.split("."):
        match = _TOKEN.fullmatch(piece)
        if not match:
            raise ChannelError(
                f"field {text!r} is not a path like 'data', 'velocity[0]' or 'header.stamp.sec'"
            )
        parts.append(match.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", match.group(2)))
    return tuple(parts)


def format_field_path(path: FieldPath) -> str:
    """Inverse of `parse_field_path`."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def extract(message: object, path: FieldPath) -> object:
    """Follow `path` into a decoded message: a dict (JSON) or an object (ROS 2, protobuf).

    Raises:
        KeyError: a name is not in the message (the message names what is there).
        IndexError: an index is beyond the array.
    """
    value = message
    for part in path:
        if isinstance(part, int):
            if not isinstance(value, Sequence | bytes) or isinstance(value, str):
                raise KeyError(f"[{part}] applied to a non-array")
            if part >= len(value):
                raise IndexError(f"index [{part}] beyond an array of {len(value)}")
            value = value[part]
        elif isinstance(value, Mapping):
            if part not in value:
                raise KeyError(f"no field {part!r}; fields there: {', '.join(map(str, value))}")
            value = value[part]
        elif isinstance(value, _PLAIN):
            raise KeyError(
                f"no field {part!r}: the value there is {type(value).__name__} {value!r:.30}"
            )
        else:
            if not hasattr(value, part) or part.startswith("_"):
                raise KeyError(f"no field {part!r}; fields there: {', '.join(field_names(value))}")
            value = getattr(value, part)
    return value


_PLAIN = (int, float, str, bytes, bool, list, tuple, type(None))
"""Decoded values that are not messages: JSON numbers, strings, arrays, null."""


def field_names(message: object) -> list[str]:
    """Top-level field names of a decoded message (none for a plain value)."""
    if isinstance(message, Mapping):
        return [str(k) for k in message]
    if isinstance(message, _PLAIN):
        return []
    descriptor = getattr(message, "DESCRIPTOR", None)
    if descriptor is not None:  # protobuf
        return [f.name for f in descriptor.fields]
    slots = getattr(message, "__slots__", None)
    if slots:
        return [s for s in slots if not s.startswith("_")]
    return [k for k in getattr(message, "__dict__", {}) if not k.startswith("_")]
