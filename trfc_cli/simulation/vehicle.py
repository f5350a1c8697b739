"""Vehicle parameter sets: the paper's Table 1, a lightly damped variant, or a TOML file.

Symbols follow docs/parameters.md. Attribute docstrings give the units; angles are in radians.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from trfc.errors import ParameterError, reading


@dataclass(frozen=True)
class SteeringParameters:
    """Column-assist steering system with a relaxed aligning torque (docs/method.md)."""

    gs: float
    """Steering ratio Gs, column angle over road-wheel angle [1]."""
    gm: float
    """Gear ratio Gm from assist motor to column [1]."""
    k_nm_per_a: float
    """Assist-motor torque constant K [N m/A]."""
    jd: float
    """Column-side inertia Jd [kg m²]."""
    bd: float
    """Column-side viscous damping Bd [N m s/rad]."""
    ry_m: float
    """Lateral relaxation length ry [m]; τ = ry / vx."""
    a_mu: float
    """Slope aμ of μ = aμ kα + bμ [rad/(N m)]."""
    b_mu: float
    """Offset bμ of μ = aμ kα + bμ [1]."""

    def aligning_stiffness(self, mu: float) -> float:
        """Aligning-torque stiffness kα at friction `mu` [N m/rad]."""
        return (mu - self.b_mu) / self.a_mu


@dataclass(frozen=True)
class WheelParameters:
    """In-wheel-motor drive system with a relaxed longitudinal tire force (docs/method.md)."""

    radius_m: float
    """Wheel radius R [m]."""
    inertia_kg_m2: float
    """Wheel and rotor inertia J [kg m²]."""
    kw_nm_per_a: float
    """In-wheel-motor torque constant Kw [N m/A]."""
    bw_nm_s_per_rad: float
    """Bearing and motor viscous damping Bw [N m s/rad]."""
    sigma_x_m: float
    """Longitudinal relaxation length σx [m]; τx = σx / vx."""
    cx_per_mu_n: float
    """Slip stiffness per unit friction: Cx = cx_per_mu_n · μ + cx_offset_n [N]."""
    cx_offset_n: float
    """Slip stiffness at μ = 0 [N]."""

    def slip_stiffness(self, mu: float) -> float:
        """Longitudinal slip stiffness Cx at friction `mu` [N]."""
        return self.cx_per_mu_n * mu + self.cx_offset_n


@dataclass(frozen=True)
class VehicleParameters:
    """Everything the simulator needs to know about one vehicle."""

    name: str
    """Preset name or the TOML file it came from."""
    steering: SteeringParameters
    """Steering system."""
    wheel: WheelParameters
    """In-wheel-motor drive of the observed wheel."""
    mass_kg: float
    """Vehicle mass [kg] (recorded for reference; the single-wheel models do not use it)."""

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, as written into log metadata and result files."""
        return dataclasses.asdict(self)


_P = TypeVar("_P", SteeringParameters, WheelParameters)

_PAPER = VehicleParameters(
    name="paper",
    steering=SteeringParameters(
        gs=15.9,
        gm=4.0,
        k_nm_per_a=4.0,
        jd=0.1,
        bd=0.03 * 180.0 / math.pi,  # Table 1 lists 0.03 N m s/deg
        ry_m=0.05,
        a_mu=0.0002,
        b_mu=0.0,
    ),
    wheel=WheelParameters(
        radius_m=0.3,
        inertia_kg_m2=1.0,
        kw_nm_per_a=1.5,  # not in the paper: a typical in-wheel-motor torque constant
        bw_nm_s_per_rad=0.1,  # not in the paper: small bearing and motor damping
        sigma_x_m=0.5,
        cx_per_mu_n=1.25e5,  # docs/parameters.md: fits the paper's Fig. 4 slip stiffness
        cx_offset_n=0.0,
    ),
    mass_kg=1274.0,
)

PRESETS: dict[str, VehicleParameters] = {
    "paper": _PAPER,
    "light-damping": dataclasses.replace(
        _PAPER,
        name="light-damping",
        steering=dataclasses.replace(_PAPER.steering, bd=0.2),
    ),
}
"""Built-in parameter sets: the paper's Table 1 and the lightly damped steering of its Fig. 5."""


def load_vehicle(spec: str | Path) -> VehicleParameters:
    """Return a preset by name, or the parameters in a TOML file.

    A TOML file may name a preset to start from (``base = "paper"``, the default) and
    override any field in its ``[steering]`` and ``[wheel]`` tables, plus ``mass_kg``.

    Raises:
        ParameterError: unknown preset, unknown key, or a value that is not a positive number.
        InputFileError: the file does not exist or cannot be read.
    """
    text = str(spec)
    if text in PRESETS:
        return PRESETS[text]
    path = Path(text)
    if path.suffix.lower() != ".toml":
        raise ParameterError(
            f"unknown vehicle {text!r}: use a preset ({', '.join(PRESETS)}) or a .toml file"
        )
    try:
        with reading(path, "vehicle file"):
            text = path.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ParameterError(f"{path.name}: not valid TOML: {err}") from err
    return _vehicle_from_mapping(raw, source=path.name)


def _vehicle_from_mapping(raw: dict[str, Any], *, source: str) -> VehicleParameters:
    base_name = raw.pop("base", "paper")
    if base_name not in PRESETS:
        raise ParameterError(
            f"{source}: base {base_name!r} is not a preset; use one of {', '.join(PRESETS)}"
        )
    base = PRESETS[base_name]
    steering = _override(base.steering, raw.pop("steering", {}), source=source, name="steering")
    wheel = _override(base.wheel, raw.pop("wheel", {}), source=source, name="wheel")
    mass = _number(raw.pop("mass_kg", base.mass_kg), source=source, key="mass_kg", sign=1)
    if raw:
        raise ParameterError(
            f"{source}: unknown key {min(raw)!r}; top-level keys are base, mass_kg, "
            "[steering], [wheel]"
        )
    return VehicleParameters(name=source, steering=steering, wheel=wheel, mass_kg=mass)


def _override(base: _P, table: object, *, source: str, name: str) -> _P:
    if not isinstance(table, dict):
        raise ParameterError(f"{source}: [{name}] must be a table of numbers")
    fields = {f.name for f in dataclasses.fields(base)}
    changes: dict[str, float] = {}
    for key, value in table.items():
        if key not in fields:
            raise ParameterError(
                f"{source}: unknown key {key!r} in [{name}]; "
                f"known keys: {', '.join(sorted(fields))}"
            )
        changes[key] = _number(value, source=source, key=f"{name}.{key}", sign=_SIGN.get(key, 1))
    return dataclasses.replace(base, **changes)


_SIGN = {"b_mu": -1, "cx_offset_n": -1, "bw_nm_s_per_rad": 0}
"""Keys that may be any finite number (-1) or also zero (0); all others must be positive (1)."""


def _number(value: object, *, source: str, key: str, sign: int) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{source}: {key} = {value!r} is not a number")
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(f"{source}: {key} = {value!r} must be finite")
    if (sign == 1 and number <= 0) or (sign == 0 and number < 0):
        kind = "positive" if sign == 1 else "zero or positive"
        raise ParameterError(f"{source}: {key} = {value!r} must be {kind}")
    return number
