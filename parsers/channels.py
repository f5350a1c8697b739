"""Channel maps (docs/contracts.md): where a log keeps each canonical signal.

[channels]
steer_current = { topic = "/eps/motor", field = "current_q" }
steer_speed   = { topic = "/eps/column", field = "velocity[0]", scale = 0.0174533 }
wheel_speed   = { column = "wheel_fl_rad_s" }
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from trfc.errors import ChannelError, LogFormatError, reading
from trfc.parsers.fieldpath import FieldPath, format_field_path, parse_field_path
from trfc.parsers.signals import CANONICAL_SIGNALS


@dataclass(frozen=True)
class ChannelSpec:
    """Where one canonical signal is in a log."""

    name: str
    """Canonical name."""
    topic: str | None = None
    """MCAP topic."""
    field: FieldPath = ()
    """Path into the decoded message (MCAP); empty when the topic has one numeric field."""
    column: str | None = None
    """CSV column."""
    scale: float = 1.0
    """Factor from the logged unit to the canonical SI unit."""

    def describe(self) -> str:
        """Where the signal is, in the channel-map notation."""
        where = self.column if self.column is not None else f"{self.topic}"
        if self.field:
            where += f" {format_field_path(self.field)}"
        return where + (f" × {self.scale:g}" if self.scale != 1.0 else "")


ChannelMap = dict[str, ChannelSpec]


def load_channel_map(path: Path) -> ChannelMap:
    """Read a channel map TOML file.

    Raises:
        InputFileError: the file does not exist or cannot be read.
        LogFormatError: the file is not valid TOML or has no [channels] table.
        ChannelError: an entry names an unknown signal or is malformed.
    """
    try:
        with reading(path, "channel map"):
            text = path.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise LogFormatError(f"{path.name}: not valid TOML: {err}") from err
    table = raw.get("channels")
    if not isinstance(table, dict) or not table:
        raise LogFormatError(
            f"{path.name}: no [channels] table; write e.g. "
            '[channels] steer_current = { topic = "/eps/motor", field = "current_q" }'
        )
    return {name: _spec(name, entry, source=path.name) for name, entry in table.items()}


def _spec(name: str, entry: object, *, source: str) -> ChannelSpec:
    if name not in CANONICAL_SIGNALS:
        raise ChannelError(
            f"{source}: {name!r} is not a canonical signal; "
            f"use one of {', '.join(CANONICAL_SIGNALS)}"
        )
    if not isinstance(entry, dict):
        raise ChannelError(f"{source}: {name} must be a table like {{ topic = ..., field = ... }}")
    unknown = set(entry) - {"topic", "field", "column", "scale"}
    if unknown:
        raise ChannelError(
            f"{source}: {name} has unknown key {min(unknown)!r}; "
            "keys are topic, field, column, scale"
        )
    topic, column, field = entry.get("topic"), entry.get("column"), entry.get("field", "")
    if (topic is None) == (column is None):
        raise ChannelError(f"{source}: {name} needs either topic (MCAP) or column (CSV)")
    for key, value in (("topic", topic), ("column", column), ("field", field)):
        if value is not None and not isinstance(value, str):
            raise ChannelError(f"{source}: {name}.{key} = {value!r} must be a string")
    if column is not None and field:
        raise ChannelError(f"{source}: {name}: field applies to MCAP topics, not CSV columns")
    scale = _scale(entry.get("scale", 1.0), name=name, source=source)
    try:
        path = parse_field_path(field) if field else ()
    except ChannelError as err:
        raise ChannelError(f"{source}: {name}: {err}") from err
    return ChannelSpec(name=name, topic=topic, field=path, column=column, scale=scale)


def _scale(scale: object, *, name: str, source: str) -> float:
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not math.isfinite(scale):
        raise ChannelError(f"{source}: {name}.scale = {scale!r} must be a finite number")
    if scale == 0:
        raise ChannelError(f"{source}: {name}.scale must not be 0")
    return float(scale)
