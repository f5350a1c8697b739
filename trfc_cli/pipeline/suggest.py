"""`trfc inspect LOG --suggest-map`: a channel-map draft chosen by names, units and rates.

Every numeric field of the log (MCAP topic fields, CSV columns, MDF4 channels, DBC signals
of the CAN messages logged) is scored against each canonical signal: words in its name
(``steer`` and ``current``; ``yaw`` and ``rate``), a unit that converts to the canonical unit,
and its rate (higher is better for identification). An angle where a rate is wanted becomes a
derived rate. The best candidate is written as an entry with the reasons as comments, the
next ones as commented alternatives: a draft for the user to check, not a decision.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

from trfc.errors import ChannelError
from trfc.parsers.csv_reader import split_unit
from trfc.parsers.series import LogData
from trfc.parsers.signals import CANONICAL_SIGNALS
from trfc.parsers.units import factor_to_si

RULES: dict[str, tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]] = {
    # canonical: (words of the subject, words of the quantity, words that rule it out)
    "steer_current": (
        ("steer", "eps", "assist", "column", "lenk"),
        ("current", "curr", "iq", "i_q", "strom"),
        ("wheel", "whl"),
    ),
    "steer_speed": (
        ("steer", "swa", "column", "handwheel", "lenk"),
        ("speed", "rate", "vel", "geschw", "omega"),
        ("current", "torque"),
    ),
    "wheel_current": (
        ("wheel", "whl", "motor", "inverter", "iwm", "rad_"),
        ("current", "curr", "iq", "i_q", "strom"),
        ("steer", "eps", "assist"),
    ),
    "wheel_speed": (
        ("wheel", "whl", "rad_"),
        ("speed", "rpm", "vel", "omega", "drehz"),
        ("vehicle", "based", "steer", "current"),
    ),
    "speed": (
        ("vehicle", "veh", "car", "based", "ground", "vx", "fzg"),
        ("speed", "velocity", "vel", "geschw"),
        ("steer", "engine", "yaw", "angular"),
    ),
    "yaw_rate": (("yaw", "gier"), ("rate", "vel", "speed", "z"), ("steer",)),
}
ANGLE_WORDS = ("angle", "ang", "winkel", "pos")
"""Words of an angle, whose rate can stand in for a speed."""


@dataclass(frozen=True)
class Candidate:
    """A numeric field of the log and how it would be mapped."""

    entry: str
    """Map entry text for the field itself, e.g. ``{ message = "EPS", signal = "Iq" }``."""
    label: str
    """The field's name as inspect shows it."""
    unit: str | None
    """Unit the log states."""
    rate_hz: float
    """Its source's median rate [Hz]."""
    stated_in_file: bool = True
    """The reader converts the stated unit itself (DBC, MDF4); False for CSV headers, MCAP."""


def suggest_map(data: LogData, *, dbc: tuple[Path, ...] = ()) -> str:
    """A channel-map TOML draft for `data` (see the module docstring)."""
    candidates = _candidates(data)
    lines = [
        f"# Channel map drafted by trfc inspect --suggest-map from {data.name}.",
        "# Chosen by names, units and rates: check every entry before use.",
        "",
    ]
    if dbc and data.format in {"can", "mdf"}:
        lines += ["[dbc]", f"files = [{', '.join(json.dumps(str(p.resolve())) for p in dbc)}]", ""]
    lines.append("[channels]")
    found = 0
    for name in RULES:
        ranked = _ranked(name, candidates)
        canon = CANONICAL_SIGNALS[name]
        if not ranked:
            lines.append(f"# {name} [{canon.unit}]: no candidate found ({canon.needed_for})")
            continue
        (_, entry, reasons), *others = ranked
        lines.append(f"# {name} [{canon.unit}]: {reasons}")
        lines.append(f"{name} = {entry}")
        found += 1
        lines.extend(f"# or: {name} = {e}  # {r}" for _, e, r in others[:2])
    if not found:
        lines.append(
            "# nothing in the log looks like a canonical signal: write the entries by hand"
        )
    return "\n".join(lines) + "\n"


def _candidates(data: LogData) -> list[Candidate]:
    out: list[Candidate] = []
    names: dict[str, int] = {}
    for source in data.sources:
        for f in source.fields:
            names[split_unit(f)[0]] = names.get(split_unit(f)[0], 0) + 1
    for source in data.sources:
        rate = source.rate_hz if math.isfinite(source.rate_hz) else 0.0
        if data.format == "csv":
            column, unit = split_unit(source.name)
            entry = f"{{ column = {json.dumps(source.name)} }}"
            out.append(Candidate(entry, column, unit, rate, stated_in_file=False))
            continue
        for text in source.fields or _mcap_fields(data, source.name):
            field, unit = split_unit(text)
            unit = None if unit in {None, "-", ""} else unit
            if data.format == "can" or (data.format == "mdf" and source.kind.startswith("CAN")):
                entry = f"{{ message = {json.dumps(source.name)}, signal = {json.dumps(field)} }}"
                label = f"{source.name}.{field}"
            elif data.format == "mdf":
                group = source.name.removeprefix("group ")
                qualifier = f", group = {group}" if names.get(field, 0) > 1 else ""
                entry = f"{{ channel = {json.dumps(field)}{qualifier} }}"
                label = field
            else:
                entry = f"{{ topic = {json.dumps(source.name)}, field = {json.dumps(field)} }}"
                label = f"{source.name} {field}"
            out.append(Candidate(entry, label, unit, rate, stated_in_file=data.format != "mcap"))
    return out


def _mcap_fields(data: LogData, topic: str) -> list[str]:
    """Numeric fields of an MCAP topic from its schema (ROS 2 msg or JSON schema)."""
    if data.format != "mcap" or data.path is None:
        return []
    schemas = _mcap_schemas(data.path)
    return schemas.get(topic, [])


_SCHEMA_CACHE: dict[Path, dict[str, list[str]]] = {}


def _mcap_schemas(path: Path) -> dict[str, list[str]]:  # noqa: C901 - three schema kinds
    if path in _SCHEMA_CACHE:
        return _SCHEMA_CACHE[path]
    from mcap.reader import make_reader  # noqa: PLC0415
    from trfc.parsers.ros2_layout import NUMERIC, Definitions  # noqa: PLC0415

    out: dict[str, list[str]] = {}
    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - a damaged summary only means no suggestions from schemas
        summary = None
    if summary is not None:
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            if schema is None:
                continue
            fields: list[str] = []
            if schema.encoding == "ros2msg":
                try:
                    defs = Definitions(schema.name, schema.data.decode("utf-8"))
                    for item in defs.fields():
                        if item.base in NUMERIC and item.array is None:
                            fields.append(item.name)
                        elif item.array is None and "/" in item.base:
                            fields += [
                                f"{item.name}.{g.name}"
                                for g in defs.fields(item.base)
                                if g.base in NUMERIC and g.array is None
                            ]
                except (ValueError, KeyError, UnicodeDecodeError):
                    fields = []
            elif schema.encoding == "jsonschema":
                try:
                    props = json.loads(schema.data).get("properties", {})
                    fields = [k for k, v in props.items() if v.get("type") in {"number", "integer"}]
                except (ValueError, AttributeError):
                    fields = []
            out[channel.topic] = fields
    _SCHEMA_CACHE[path] = out
    return out


def _words(text: str) -> str:
    spaced = re.sub(r"([a-z])([A-Z])", r"\1_\2", text)
    return "_" + re.sub(r"[^a-z0-9]+", "_", spaced.lower()) + "_"


def _has(words: str, options: tuple[str, ...]) -> str | None:
    for w in options:
        if (f"_{w}" in words) if len(w) <= 3 else (w in words):  # noqa: PLR2004
            return w.strip("_")
    return None


def _converts(unit: str | None, canonical: str) -> bool:
    if unit is None:
        return False
    try:
        factor_to_si(unit, canonical, what="")
    except ChannelError:
        return False
    return True


def _ranked(name: str, candidates: list[Candidate]) -> list[tuple[float, str, str]]:
    subject, quantity, exclude = RULES[name]
    canonical = CANONICAL_SIGNALS[name].unit
    ranked = []
    for c in candidates:
        words = _words(c.label)
        if _has(words, exclude):
            continue
        who, what = _has(words, subject), _has(words, quantity)
        angle = _has(words, ANGLE_WORDS)
        rate_text = f"{c.rate_hz:.0f} Hz" if c.rate_hz else "rate unknown"
        unit_text = f"unit {c.unit}" if c.unit else "no unit stated"
        if who and what:
            score = 4.0 + 2.0 * _converts(c.unit, canonical)
            entry = _scaled(c, canonical)
            reasons = f"{c.label}: name has {who!r} and {what!r}, {unit_text}, {rate_text}"
        elif who and canonical == "rad/s" and name == "steer_speed" and (angle or not what):
            score = (3.0 if angle else 2.5) + 2.0 * _converts(c.unit, "rad")
            unit_key = "" if c.unit and c.stated_in_file else f', unit = "{c.unit or "rad"}"'
            inner = c.entry[:-2] + unit_key + " }"
            entry = f'{{ derive = "rate", of = {inner}, smoothing_s = 0.02 }}'
            reasons = (
                f"rate of {c.label}: name has {who!r}"
                + (f" and {angle!r} (an angle)" if angle else " and no rate word (an angle?)")
                + f", {unit_text}"
                f"{' (rad assumed: check)' if not c.unit else ''}, {rate_text}; "
                "Savitzky-Golay derivative over 0.02 s"
            )
        elif c.unit and _converts(c.unit, canonical) and canonical not in {"1", "A"} and who:
            score = 2.0
            entry = _scaled(c, canonical)
            reasons = f"{c.label}: name has {who!r}, {unit_text}, {rate_text}"
        elif name == "speed" and _converts(c.unit, canonical):
            score = 1.0  # a speed unit says "speed", not whose: the lowest rank
            entry = _scaled(c, canonical)
            reasons = f"{c.label}: only its unit {c.unit} says speed, {rate_text}: check it"
        else:
            continue
        score += min(math.log10(1.0 + c.rate_hz), 3.0) / 3.0
        ranked.append((score, entry, reasons))
    ranked.sort(key=lambda r: -r[0])
    return ranked


def _scaled(c: Candidate, canonical: str) -> str:
    """The entry, with the factor of a unit the reader would not convert itself."""
    if c.stated_in_file or not _converts(c.unit, canonical):
        return c.entry
    factor = factor_to_si(c.unit, canonical, what="")
    return c.entry if factor == 1.0 else c.entry[:-2] + f", scale = {factor:.9g} }}"
