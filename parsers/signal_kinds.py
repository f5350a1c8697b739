"""Channel-map entries for automotive logs: MDF4 channels, DBC signals, derived channels.

    [dbc]
    files = ["vehicle.dbc"]          # DBC files, relative to the map file

    [channels]
    speed         = { channel = "v_vehicle", group = 3 }              # MDF4 channel
    yaw_rate      = { channel = "yaw", source = "ESP", unit = "deg/s" }
    steer_current = { message = "EPS_1", signal = "Iq", bus = 0 }     # CAN signal (DBC)
    steer_speed   = { derive = "rate", of = { message = "SAS", signal = "Angle" },
                      smoothing_s = 0.02 }
    wheel_speed   = { derive = "mean", of = [{ message = "WHL", signal = "FL" },
                                             { message = "WHL", signal = "FR" }] }

Units: without `scale` the unit the log states (DBC signal unit, MDF channel unit) or `unit`
is converted to the canonical SI unit (`parsers.units`); `scale` alone is the whole factor from
the logged values to SI (for a torque standing in for a current, say); both multiply.
"""

from __future__ import annotations

import math
from pathlib import Path

from trfc.errors import ChannelError
from trfc.parsers.channels import ChannelSpec

KIND_KEYS = frozenset({"message", "signal", "channel", "derive"})
"""Keys that make an entry one of these kinds (the others: topic, column)."""
DERIVATIONS = ("rate", "mean")
"""What a derived channel computes from its sources."""
DEFAULT_SMOOTHING_S = 0.02
"""Savitzky-Golay window of a derived rate unless the map states one [s]."""

_SOURCE_KEYS = {
    "message": {"message", "signal", "bus", "unit", "scale"},
    "channel": {"channel", "group", "source", "unit", "scale"},
    "topic": {"topic", "field", "unit", "scale"},
    "column": {"column", "unit", "scale"},
}


def dbc_files(raw: dict[str, object], map_path: Path) -> tuple[Path, ...]:
    """The ``[dbc] files`` of a parsed map, resolved against the map's folder.

    Raises:
        ChannelError: the table is not ``files = ["a.dbc", ...]``.
    """
    table = raw.get("dbc")
    if table is None:
        return ()
    files = table.get("files") if isinstance(table, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise ChannelError(
            f'{map_path.name}: [dbc] must hold files = ["vehicle.dbc", ...] (paths relative to '
            "the map file)"
        )
    return tuple(map_path.parent / f for f in files)


def kind_spec(
    name: str, entry: dict[str, object], *, source: str, dbc: tuple[Path, ...]
) -> ChannelSpec:
    """A map entry with message, channel or derive (see the module docstring).

    Raises:
        ChannelError: the entry is malformed; the message names the map, the entry and the fix.
    """
    from trfc.parsers.signals import CANONICAL_SIGNALS  # noqa: PLC0415

    if name not in CANONICAL_SIGNALS:
        raise ChannelError(
            f"{source}: {name!r} is not a canonical signal; "
            f"use one of {', '.join(CANONICAL_SIGNALS)}"
        )
    if "derive" in entry:
        return _derived(name, entry, source=source, dbc=dbc)
    return _source(name, entry, where=name, source=source, dbc=dbc)


def _derived(
    name: str, entry: dict[str, object], *, source: str, dbc: tuple[Path, ...]
) -> ChannelSpec:
    derive = entry["derive"]
    if derive not in DERIVATIONS:
        raise ChannelError(
            f"{source}: {name}.derive = {derive!r}; use one of {', '.join(DERIVATIONS)}"
        )
    unknown = set(entry) - {"derive", "of", "smoothing_s", "scale"}
    if unknown:
        raise ChannelError(
            f"{source}: {name} has unknown key {min(unknown)!r}; a derived channel has "
            "derive, of, smoothing_s, scale"
        )
    of = entry.get("of")
    items = [of] if isinstance(of, dict) else of
    if not isinstance(items, list) or not items or not all(isinstance(i, dict) for i in items):
        raise ChannelError(
            f'{source}: {name}.of must be a source table like {{ message = "...", signal = '
            '"..." } or a list of them'
        )
    if derive == "rate" and len(items) != 1:
        raise ChannelError(f"{source}: {name}: a rate is of one source, not {len(items)}")
    smoothing = entry.get("smoothing_s", DEFAULT_SMOOTHING_S if derive == "rate" else None)
    if smoothing is not None:
        if derive != "rate":
            raise ChannelError(f"{source}: {name}: smoothing_s applies to derive = 'rate'")
        smoothing = _number(smoothing, f"{name}.smoothing_s", source=source, positive=True)
    inputs = tuple(
        _source(name, item, where=f"{name}.of[{k}]", source=source, dbc=dbc)
        for k, item in enumerate(items)
    )
    scale = _number(entry.get("scale", 1.0), f"{name}.scale", source=source, nonzero=True)
    return ChannelSpec(
        name=name,
        scale=scale,
        derive=str(derive),
        inputs=inputs,
        smoothing_s=smoothing,
        dbc=dbc,
        origin=source,
    )


def _source(
    name: str, entry: dict[str, object], *, where: str, source: str, dbc: tuple[Path, ...]
) -> ChannelSpec:
    kinds = [k for k in _SOURCE_KEYS if k in entry]
    if len(kinds) != 1:
        raise ChannelError(
            f"{source}: {where} needs one of message (CAN, with signal), channel (MDF4), "
            "topic (MCAP) or column (CSV)"
        )
    kind = kinds[0]
    unknown = set(entry) - _SOURCE_KEYS[kind]
    if unknown:
        raise ChannelError(
            f"{source}: {where} has unknown key {min(unknown)!r}; with {kind} the keys are "
            f"{', '.join(sorted(_SOURCE_KEYS[kind]))}"
        )
    text = {k: _text(entry[k], f"{where}.{k}", source=source) for k in entry if k in _TEXT_KEYS}
    if kind == "message" and "signal" not in text:
        raise ChannelError(f"{source}: {where} names message {text['message']!r} but no signal")
    ints = {
        k: _int(entry[k], f"{where}.{k}", source=source) for k in ("bus", "group") if k in entry
    }
    scale = _number(entry.get("scale", 1.0), f"{where}.scale", source=source, nonzero=True)
    if kind == "topic":
        from trfc.parsers.fieldpath import parse_field_path  # noqa: PLC0415

        field_path = parse_field_path(text["field"]) if "field" in text else ()
        return ChannelSpec(
            name=name,
            topic=text["topic"],
            field=field_path,
            scale=scale,
            unit=text.get("unit"),
            origin=source,
        )
    return ChannelSpec(
        name=name,
        column=text.get("column"),
        scale=scale,
        channel=text.get("channel"),
        group=ints.get("group"),
        source=text.get("source"),
        message=text.get("message"),
        signal=text.get("signal"),
        bus=ints.get("bus"),
        unit=text.get("unit"),
        file_unit="scale" not in entry or "unit" in entry,
        dbc=dbc,
        origin=source,
    )


_TEXT_KEYS = frozenset(
    {"message", "signal", "channel", "source", "topic", "field", "column", "unit"}
)


def _text(value: object, what: str, *, source: str) -> str:
    if not isinstance(value, str):
        raise ChannelError(f"{source}: {what} = {value!r} must be a string")
    return value


def _int(value: object, what: str, *, source: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ChannelError(f"{source}: {what} = {value!r} must be a whole number ≥ 0")
    return value


def _number(
    value: object, what: str, *, source: str, nonzero: bool = False, positive: bool = False
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ChannelError(f"{source}: {what} = {value!r} must be a finite number")
    if nonzero and value == 0:
        raise ChannelError(f"{source}: {what} must not be 0")
    if positive and value <= 0:
        raise ChannelError(f"{source}: {what} = {value!r} must be positive")
    return float(value)


def describe(spec: ChannelSpec) -> str:
    """Where a signal of these kinds is, in words, e.g. ``rate of SAS.Angle (SG 0.02 s)``."""
    scale = f" × {spec.scale:g}" if spec.scale != 1.0 else ""
    if spec.derive == "rate":
        source = describe_source(spec.inputs[0])
        return f"rate of {source} (Savitzky-Golay {spec.smoothing_s:g} s){scale}"
    if spec.derive == "mean":
        return f"mean of {', '.join(describe_source(s) for s in spec.inputs)}{scale}"
    return describe_source(spec) + scale


def describe_source(spec: ChannelSpec) -> str:
    """One source of a channel, without its scale."""
    if spec.message is not None:
        bus = f" bus {spec.bus}" if spec.bus is not None else ""
        return f"{spec.message}.{spec.signal}{bus}"
    if spec.channel is not None:
        qualifier = [f"group {spec.group}"] if spec.group is not None else []
        qualifier += [f"source {spec.source}"] if spec.source is not None else []
        return spec.channel + (f" ({', '.join(qualifier)})" if qualifier else "")
    if spec.topic is not None:
        from trfc.parsers.fieldpath import format_field_path  # noqa: PLC0415

        return f"{spec.topic} {format_field_path(spec.field)}".rstrip()
    return str(spec.column)
