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
MIN_MU_SPREAD = 0.05
"""Frictions closer than this cannot calibrate: their f0 differ by less than f0 scatters, so
c would be set by noise (μ 0.5 and 0.5000001 give c = 3e7) [1]."""
SLOPE_SIGMAS = 2.0
"""c must exceed this many of its standard errors: a smaller f0 change over the calibrated μ
range is below its own uncertainty (about 95 % confidence that f0 rises with μ at all)."""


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
    """Natural frequency of the log: the valid windows' `window_centre` [Hz]."""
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


def window_centre(f0_hz: FloatArray, f0_std_hz: FloatArray) -> float:
    """One log's f0 from its windows' f0 and their standard uncertainties [Hz].

    A calibration log holds one friction, so every window estimates the same f0 and a
    robust centre of them is the log's. The windows differ in how much they know, by an
    order of magnitude where the excitation is the driver's corrections and a dither (the
    paper's vehicle on snow, an over-damped 1 Hz mode: per-window f0 interquartile range
    15 %). So the centre is the median of the windows' f0² weighted by the inverse variance
    of f0² (the fit's a0 = (2π f0)², whose variance its covariance gives; the calibration
    line is linear in it): the minimiser of Σ wᵢ |f0² - f0ᵢ²|, which a window of little
    information moves no more than its share of the weight and an outlying window no
    further than its neighbour, as in a plain median. Interpolated between the windows'
    weight midpoints, so equal weights give the plain median. benchmarks/bench_calibration
    (bench_realistic's calibration logs, all effects, 3 vehicles × 6 seeds × 2 frictions),
    worst point against the plain median: steering 3.2 → 1.3 %, wheel 1.8 → 1.1 %; the
    inverse-variance weighted mean gave 2.0 / 1.3 %, one pooled fit of all windows' moments
    1.7 / 2.3 % (its shared numerator cannot follow the wheel's speed-dependent terms), and
    random-effects weights (an extra between-window variance) 3.8 / 1.3 %.

    Falls back to the plain median of f0 where a window has no usable uncertainty (the rls
    method gives none, a noise-free fit gives 0).
    """
    f0 = np.asarray(f0_hz, dtype=np.float64)
    var = (2 * f0 * np.asarray(f0_std_hz, dtype=np.float64)) ** 2
    with np.errstate(divide="ignore"):
        weight = 1.0 / var
    if not (np.isfinite(weight).all() and (weight > 0).all()):
        return float(np.median(f0))
    order = np.argsort(f0)
    f2, w = f0[order] ** 2, weight[order]
    total = float(w.sum())
    midpoints = (np.cumsum(w) - w / 2) / total
    return math.sqrt(float(np.interp(0.5, midpoints, f2)))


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
    for problem in point_problems(points):
        raise UsageError(f"{method}: {problem}")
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
    warnings: list[str] = []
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
    for problem in line_problems(calibration):
        raise UsageError(f"{method}: {problem}")
    return calibration, warnings


def point_problems(points: tuple[CalibrationPoint, ...] | list[CalibrationPoint]) -> list[str]:
    """What makes these points unfit to calibrate on: μ out of range, or too close together."""
    out = [
        f"{p.log}: μ {p.mu:g} ({p.mu_source}) is outside ({MU_RANGE[0]:g}, {MU_RANGE[1]:g}], "
        "the range analyze accepts"
        for p in points
        if not MU_RANGE[0] < p.mu <= MU_RANGE[1]
    ]
    mus = sorted({p.mu for p in points})
    if len(mus) > 1 and mus[-1] - mus[0] < MIN_MU_SPREAD:
        out.append(
            f"the frictions μ = {', '.join(f'{m:.9g}' for m in mus)} lie closer together than "
            f"{MIN_MU_SPREAD:g}: their f0 cannot resolve the slope; calibrate on frictions "
            "further apart (e.g. snow 0.2 and cement 0.8)"
        )
    return out


def line_problems(sub: SubsystemCalibration) -> list[str]:
    """What makes a calibration line unusable: c ≤ 0, negative errors, an unresolved slope."""
    out = []
    if not sub.c > 0:
        out.append(
            f"c = {sub.c:.3g} Hz² is not positive: f0 does not rise with μ, which no road does "
            "(are the μ of the logs swapped?)"
        )
    out.extend(
        f"{name} = {getattr(sub, name):g} is negative: a standard error cannot be"
        for name in ("c_std", "d_std")
        if getattr(sub, name) < 0
    )
    if sub.c > 0 and sub.c <= SLOPE_SIGMAS * sub.c_std:
        out.append(
            f"c = {sub.c:.3g} Hz² is within {SLOPE_SIGMAS:g} standard errors "
            f"({sub.c_std:.3g} Hz²) of 0: the f0 change between the frictions is below its "
            "uncertainty; calibrate on frictions further apart or on longer logs"
        )
    return out + point_problems(sub.points)


def check_calibration(calibration: Calibration) -> None:
    """Refuse a calibration (loaded or built in code) that would give confident wrong μ.

    Raises:
        LogFormatError: a subsystem's line or points fail `line_problems`.
    """
    for key in ("lateral", "longitudinal"):
        sub = getattr(calibration, key)
        problems = line_problems(sub) if sub is not None else []
        if problems:
            raise LogFormatError(
                f"{Path(calibration.source).name}: {key}: {problems[0]}; recalibrate with "
                "trfc calibrate"
            )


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
        values[name] = _finite(value, f"{path.name}: {key}.{name}")
    if values["c"] == 0:
        raise LogFormatError(f"{path.name}: {key}.c is 0: μ cannot be computed")
    points_raw = raw.get("points", [])
    if not isinstance(points_raw, list):
        raise LogFormatError(f"{path.name}: {key}.points must be a list")
    points = tuple(_point(p, f"{path.name}: {key}.points[{k}]") for k, p in enumerate(points_raw))
    r2 = raw.get("r_squared")
    sub = SubsystemCalibration(
        **values,
        r_squared=None if r2 is None else _finite(r2, f"{path.name}: {key}.r_squared"),
        method=str(raw.get("method", "")),
        points=points,
    )
    problems = line_problems(sub)
    if problems:
        raise LogFormatError(f"{path.name}: {key}: {problems[0]}; recalibrate with trfc calibrate")
    return sub


def _finite(value: object, where: str) -> float:
    """`value` as a float, or a `LogFormatError` naming `where` (huge integers included)."""
    number = math.nan
    if isinstance(value, int | float) and not isinstance(value, bool):
        try:
            number = float(value)
        except OverflowError:  # an integer of hundreds of digits
            number = math.inf
    if not math.isfinite(number):
        text = repr(value)
        shown = text if len(text) <= 24 else f"{text[:12]}... ({len(text)} characters)"  # noqa: PLR2004
        raise LogFormatError(f"{where} = {shown} is not a finite number")
    return number


_POINT_TEXT = ("log", "mu_source")
_POINT_NUMBERS = ("mu", "f0_hz", "f0_spread_hz", "windows")


def _point(raw: object, where: str) -> CalibrationPoint:
    if not isinstance(raw, dict) or set(raw) != {*_POINT_TEXT, *_POINT_NUMBERS}:
        fields = ", ".join((*_POINT_TEXT, *_POINT_NUMBERS))
        raise LogFormatError(f"{where} is malformed: it needs exactly {fields}")
    for name in _POINT_TEXT:
        if not isinstance(raw[name], str):
            raise LogFormatError(f"{where}.{name} = {raw[name]!r} must be text")
    numbers = {name: _finite(raw[name], f"{where}.{name}") for name in _POINT_NUMBERS}
    return CalibrationPoint(
        log=raw["log"],
        mu=numbers["mu"],
        mu_source=raw["mu_source"],
        f0_hz=numbers["f0_hz"],
        f0_spread_hz=numbers["f0_spread_hz"],
        windows=int(numbers["windows"]),
    )
