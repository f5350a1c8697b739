"""Calibration f0² [Hz²] = c μ + d per subsystem (eqs. 25, 27), fitted from logs of known μ.

A calibration file is JSON (``"format": "trfc-calibration"``, ``"version": 1``) with a
``lateral`` (steering) and, where wheel signals existed, a ``longitudinal`` entry, each
holding c and d with their standard errors and the points they were fitted from.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from trfc.defaults import ESTIMATES
from trfc.errors import LogFormatError, UsageError, reading

FloatArray = NDArray[np.float64]
FORMAT = "trfc-calibration"
VERSION = 1
MU_RANGE = (0.0, 1.5)
"""Friction coefficients outside this range are flagged out of range."""


@dataclass(frozen=True)
class CalibrationPoint:
    """One log's contribution: its friction and the natural frequency measured on it."""

    log: str
    """File name."""
    mu: float
    """Friction coefficient [1]."""
    mu_source: str
    """Where μ came from (suffix, metadata, mu_ref, file name)."""
    f0_hz: float
    """Median natural frequency over the valid windows [Hz]."""
    f0_spread_hz: float
    """Half the interquartile range of the windows' f0 [Hz]."""
    windows: int
    """Valid windows used."""


@dataclass(frozen=True)
class SubsystemCalibration:
    """f0² = c μ + d for one subsystem."""

    c: float
    """Slope [Hz²]."""
    d: float
    """Offset [Hz²]."""
    c_std: float
    """Standard error of c [Hz²]."""
    d_std: float
    """Standard error of d [Hz²]."""
    cov_cd: float
    """Covariance of c and d [Hz⁴]."""
    r_squared: float | None
    """Coefficient of determination (None for an exact two-point fit)."""
    method: str
    """f0 method the points were measured with."""
    points: tuple[CalibrationPoint, ...] = ()
    """What the line was fitted from (empty for a built-in default)."""

    def mu(self, f0_hz: FloatArray, f0_std_hz: FloatArray) -> tuple[FloatArray, FloatArray]:
        """μ = (f0² - d) / c and its standard uncertainty from f0's and from the calibration's."""
        f2 = f0_hz**2
        mu = (f2 - self.d) / self.c
        var_f = (2 * f0_hz * f0_std_hz / self.c) ** 2
        # ∂μ/∂c = -μ / c, ∂μ/∂d = -1 / c
        var_cal = (mu / self.c) ** 2 * self.c_std**2 + self.d_std**2 / self.c**2
        var_cal += 2 * (mu / self.c**2) * self.cov_cd
        return mu, np.sqrt(var_f + np.maximum(var_cal, 0.0))


@dataclass(frozen=True)
class Calibration:
    """Both subsystems' calibrations and where they came from."""

    lateral: SubsystemCalibration | None
    """Steering: lateral friction."""
    longitudinal: SubsystemCalibration | None
    """In-wheel motor: longitudinal friction."""
    source: str
    """File it was read from, or a built-in name."""
    warnings: tuple[str, ...] = field(default=())
    """What the fit noticed (one surface, f0 not rising with μ, ...)."""

    def for_subsystem(self, name: str) -> SubsystemCalibration | None:
        """The calibration of ``steering`` or ``wheel``."""
        return self.lateral if ESTIMATES[name] == "lateral" else self.longitudinal


PAPER_DEFAULT = Calibration(
    lateral=SubsystemCalibration(
        c=2.4, d=2.08, c_std=0.0, d_std=0.0, cov_cd=0.0, r_squared=None, method="paper eq. 27"
    ),
    longitudinal=SubsystemCalibration(
        # From the paper preset's wheel model (docs/parameters.md): (R² · 1.25e5 / (J σx) μ +
        # Bw vx / (J σx)) / 4π² at 15 m/s; the paper gives no longitudinal calibration.
        c=0.3**2 * 1.25e5 / (1.0 * 0.5) / (4 * math.pi**2),
        d=0.1 * 15.0 / (1.0 * 0.5) / (4 * math.pi**2),
        c_std=0.0,
        d_std=0.0,
        cov_cd=0.0,
        r_squared=None,
        method="paper preset model",
    ),
    source="paper default (eq. 27: c = 2.4, d = 2.08)",
)
"""The paper's experimental calibration (lateral) and the paper preset's model (longitudinal)."""


def fit(points: list[CalibrationPoint], *, method: str) -> tuple[SubsystemCalibration, list[str]]:
    """Least-squares line f0² = c μ + d through `points`, with standard errors.

    Two points give the exact line; their uncertainty comes from each point's spread. More
    give a regression with the usual standard errors and R².

    Raises:
        UsageError: fewer than two distinct frictions.
    """
    mus = np.array([p.mu for p in points])
    if np.unique(mus).size < 2:  # noqa: PLR2004
        raise UsageError(
            f"a calibration needs logs of at least two frictions; got μ = "
            f"{', '.join(f'{m:g}' for m in np.unique(mus))} (e.g. snow 0.2 and cement 0.8)"
        )
    f2 = np.array([p.f0_hz**2 for p in points])
    design = np.column_stack([mus, np.ones_like(mus)])
    (c, d), *_ = np.linalg.lstsq(design, f2, rcond=None)
    gram_inv = np.linalg.inv(design.T @ design)
    if len(points) > 2:  # noqa: PLR2004
        residual = f2 - design @ np.array([c, d])
        sigma2 = float(residual @ residual) / (len(points) - 2)
        cov = sigma2 * gram_inv
        total = float(np.sum((f2 - f2.mean()) ** 2))
        r2: float | None = 1.0 - float(residual @ residual) / total if total > 0 else None
    else:
        # each point's f0² uncertainty: 2 f0 σ(median), σ(median) ≈ 1.25 · spread / √windows
        var_f2 = np.array(
            [(2 * p.f0_hz * 1.25 * p.f0_spread_hz) ** 2 / max(p.windows, 1) for p in points]
        )
        cov = gram_inv @ design.T @ np.diag(var_f2) @ design @ gram_inv
        r2 = None
    warnings = []
    if c <= 0:
        warnings.append(
            f"{method}: f0 does not rise with μ (c = {c:.3g} Hz²); check the μ of each log"
        )
    calibration = SubsystemCalibration(
        c=float(c),
        d=float(d),
        c_std=float(math.sqrt(cov[0, 0])),
        d_std=float(math.sqrt(cov[1, 1])),
        cov_cd=float(cov[0, 1]),
        r_squared=r2,
        method=method,
        points=tuple(points),
    )
    return calibration, warnings


def to_json(calibration: Calibration) -> dict[str, Any]:
    """Plain data for the calibration file."""
    from trfc.version import __version__  # noqa: PLC0415

    def entry(sub: SubsystemCalibration | None) -> dict[str, Any] | None:
        if sub is None:
            return None
        data = asdict(sub)
        data["model"] = "f0² [Hz²] = c μ + d"
        return data

    out: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "tool": f"trfc {__version__}",
        "lateral": entry(calibration.lateral),
        "warnings": list(calibration.warnings),
    }
    if calibration.longitudinal is not None:
        out["longitudinal"] = entry(calibration.longitudinal)
    return out


def load_calibration(path: Path | str) -> Calibration:
    """Read a calibration file.

    Raises:
        InputFileError: missing or unreadable.
        LogFormatError: not JSON, not a trfc calibration, another version, or bad values.
    """
    path = Path(path)
    try:
        with reading(path, "calibration file", hint="; make one with trfc calibrate"):
            text = path.read_text(encoding="utf-8")
        raw = json.loads(text)
    except (ValueError, UnicodeDecodeError) as err:
        raise LogFormatError(f"{path.name}: not a JSON calibration file: {err}") from err
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise LogFormatError(
            f'{path.name}: not a trfc calibration (no "format": "{FORMAT}"); '
            "make one with trfc calibrate"
        )
    if raw.get("version") != VERSION:
        raise LogFormatError(
            f"{path.name}: calibration format version {raw.get('version')!r}, this trfc reads "
            f"version {VERSION}; recalibrate with this trfc"
        )
    lateral = _entry(raw.get("lateral"), path=path, key="lateral")
    longitudinal = _entry(raw.get("longitudinal"), path=path, key="longitudinal")
    if lateral is None and longitudinal is None:
        raise LogFormatError(f"{path.name}: holds neither a lateral nor a longitudinal calibration")
    return Calibration(lateral=lateral, longitudinal=longitudinal, source=str(path))


def _entry(raw: object, *, path: Path, key: str) -> SubsystemCalibration | None:
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise LogFormatError(f"{path.name}: {key} must be an object with c and d")
    values = {}
    for name in ("c", "d", "c_std", "d_std", "cov_cd"):
        value = raw.get(name, 0.0 if name.endswith(("_std", "_cd")) else None)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise LogFormatError(f"{path.name}: {key}.{name} = {value!r} is not a finite number")
        values[name] = float(value)
    if values["c"] == 0:
        raise LogFormatError(f"{path.name}: {key}.c is 0: μ cannot be computed")
    try:
        points = tuple(CalibrationPoint(**p) for p in raw.get("points", []))
    except TypeError as err:
        raise LogFormatError(f"{path.name}: {key}.points are malformed: {err}") from err
    r2 = raw.get("r_squared")
    return SubsystemCalibration(
        **values,
        r_squared=float(r2) if isinstance(r2, int | float) else None,
        method=str(raw.get("method", "")),
        points=points,
    )
