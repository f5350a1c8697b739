"""Units a log may state for a signal, and the factor to its canonical SI unit."""

from __future__ import annotations

import math

from trfc.errors import ChannelError

_FACTORS: dict[str, dict[str, float]] = {
    "A": {"a": 1.0, "ma": 1e-3, "ka": 1e3},
    "rad/s": {
        "rad/s": 1.0,
        "deg/s": math.pi / 180.0,
        "°/s": math.pi / 180.0,
        "rpm": 2.0 * math.pi / 60.0,
        "1/min": 2.0 * math.pi / 60.0,
    },
    "m/s": {"m/s": 1.0, "km/h": 1.0 / 3.6, "kph": 1.0 / 3.6, "mph": 0.44704},
    "m/s^2": {"m/s^2": 1.0, "m/s²": 1.0, "m/s2": 1.0, "g": 9.80665},
    "N m": {"nm": 1.0, "n·m": 1.0, "n*m": 1.0, "n.m": 1.0, "ncm": 0.01, "knm": 1e3},
    "1": {"1": 1.0, "": 1.0, "-": 1.0},
    "rad": {"rad": 1.0, "deg": math.pi / 180.0, "°": math.pi / 180.0, "grad": math.pi / 180.0},
}


def factor_to_si(unit: str | None, canonical_unit: str, *, what: str) -> float:
    """Factor that turns values in `unit` into `canonical_unit`; 1 when no unit is stated.

    Raises:
        ChannelError: the unit is stated but unknown or of another quantity.
    """
    if unit is None:
        return 1.0
    table = _FACTORS.get(canonical_unit, {canonical_unit.lower(): 1.0})
    key = unit.strip().lower().replace(" ", "")
    if key in table:
        return table[key]
    known = ", ".join(k for k in table if k)
    raise ChannelError(
        f"{what} is in {unit!r}, which trfc cannot convert to {canonical_unit} (it knows {known}); "
        "give a scale in a channel map (--channels)"
    )
