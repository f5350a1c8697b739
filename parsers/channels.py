"""Channel maps (docs/contracts.md): where a log keeps each canonical signal.

[channels]
steer_current = { topic = "/eps/motor", field = "current_q" }
steer_speed   = { topic = "/eps/column", field = "velocity[0]", scale = 0.0174533 }
wheel_speed   = { column = "wheel_fl_rad_s" }

Automotive logs (MDF4, CAN with DBC files; `parsers.signal_kinds` reads these entries):

[dbc]
files = ["vehicle.dbc"]                      # relative to the map file
[channels]
steer_current = { message = "EPS_1", signal = "MotorCurrent", bus = 0 }
steer_speed   = { derive = "rate", of = { channel = "SteerAngle", group = 3 }, smoothing_s = 0.02 }
wheel_speed   = { derive = "mean", of = [{ message = "WHL", signal = "FL" },
                                         { message = "WHL", signal = "FR" }] }
"""

from __future__ import annotations

import difflib
import math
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
    channel: str | None = None
    """MDF4 channel name."""
    group: int | None = None
    """MDF4 channel group index, where a channel name is in several groups."""
    source: str | None = None
    """MDF4 acquisition source (or group acquisition name), where a name is ambiguous."""
    message: str | None = None
    """CAN message name in the DBC files."""
    signal: str | None = None
    """Signal of `message`."""
    bus: int | None = None
    """CAN bus (channel) number; None takes the message from every bus."""
    unit: str | None = None
    """Unit of the logged values when the log's own unit is missing or wrong."""
    file_unit: bool = True
    """Convert the unit the log states (DBC, MDF) to SI; False when `scale` alone is the factor."""
    derive: str | None = None
    """``rate`` or ``mean`` for a derived channel (`inputs` hold its sources)."""
    inputs: tuple[ChannelSpec, ...] = ()
    """Sources of a derived channel."""
    smoothing_s: float | None = None
    """Savitzky-Golay window of a derived rate [s]."""
    dbc: tuple[Path, ...] = ()
    """DBC files of the map's ``[dbc]`` table."""
    origin: str = ""
    """File name of the map the entry came from, for messages."""

    def entry(self) -> str:
        """The map entry, for error messages: ``channel map x.toml, entry steer_speed``."""
        if self.origin:
            return f"channel map {self.origin}, entry {self.name}"
        return f"channel-map entry {self.name}"

    def describe(self) -> str:
        """Where the signal is, in the channel-map notation."""
        if self.derive is not None or self.message is not None or self.channel is not None:
            from trfc.parsers.signal_kinds import describe  # noqa: PLC0415 - the kinds import us

            return describe(self)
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
    import tomllib  # noqa: PLC0415 - its regexes: 0.01-0.02 s of every run without a map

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
    from trfc.parsers.signal_kinds import KIND_KEYS, dbc_files, kind_spec  # noqa: PLC0415

    dbc = dbc_files(raw, path)
    return {
        name: kind_spec(name, entry, source=path.name, dbc=dbc)
        if isinstance(entry, dict) and set(entry) & KIND_KEYS
        else _spec(name, entry, source=path.name)
        for name, entry in table.items()
    }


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
    return ChannelSpec(
        name=name, topic=topic, field=path, column=column, scale=scale, origin=source
    )


def close_matches(wanted: str, there: list[str]) -> str:
    """``"; did you mean '/eps/motor'?"`` for names in `there` close to `wanted`, or ``""``."""
    found = difflib.get_close_matches(wanted, there, n=3, cutoff=0.6)
    if not found:
        return ""
    return "; did you mean " + " or ".join(repr(f) for f in found) + "?"


def _scale(scale: object, *, name: str, source: str) -> float:
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not math.isfinite(scale):
        raise ChannelError(f"{source}: {name}.scale = {scale!r} must be a finite number")
    if scale == 0:
        raise ChannelError(f"{source}: {name}.scale must not be 0")
    return float(scale)
