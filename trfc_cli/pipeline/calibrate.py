"""`trfc calibrate`: natural frequencies of logs with known μ → f0² = c μ + d per subsystem.

The μ of each log comes, in this order, from the caller (the CLI's ``LOG:MU``), the log's
metadata (a simulated log's segments), its mu_ref signal, or a surface named in its file
name (`SURFACES`). A log holding several frictions gives one point per friction.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from trfc.defaults import ESTIMATES
from trfc.errors import UsageError
from trfc.friction.calibration import (
    Calibration,
    CalibrationPoint,
    SubsystemCalibration,
    fit,
    window_centre,
)
from trfc.identification.identify import Identification, SubsystemIdentification, identify
from trfc.parsers.channels import ChannelMap
from trfc.parsers.registry import read_log
from trfc.parsers.series import LogData
from trfc.pipeline.analyze import AnalysisSettings

SURFACES: dict[str, float] = {
    "ice": 0.1,
    "compacted-snow": 0.2,
    "snow": 0.2,
    "gravel": 0.55,
    "wet-asphalt": 0.6,
    "wet-cement": 0.65,
    "cement": 0.8,
    "concrete": 0.8,
    "dry-asphalt": 0.9,
    "asphalt": 0.9,
}
"""Friction of common surfaces named in file names (the paper: snow 0.2, cement 0.8)."""
GIVEN = "given"
"""Source of a μ the caller stated (the CLI's ``LOG:MU``)."""
SETTLE_S = 1.0
"""Windows starting within this of a friction change are left out of the points [s]."""


def surface_mu(name: str) -> tuple[float, str] | None:
    """μ of a surface named in a file name (longest name first), and which one."""
    surface = surface_name(name)
    return None if surface is None else (SURFACES[surface], f"surface '{surface}' in the file name")


def surface_name(name: str) -> str | None:
    """The surface of `SURFACES` named in a file name (longest name first), if any."""
    stem = re.sub(r"[\s_.]+", "-", Path(name).stem.lower())
    for surface in sorted(SURFACES, key=len, reverse=True):
        if re.search(rf"(^|-){re.escape(surface)}($|-|\d)", stem):
            return surface
    return None


def friction_groups(
    log: LogData, mu: float | None, time_s: np.ndarray
) -> list[tuple[float, str, np.ndarray]]:
    """(μ, where it came from, mask of estimate times) for each friction the log holds.

    `mu` is the friction the caller states; None looks in the log (metadata, mu_ref, the
    file name).

    Raises:
        UsageError: the friction cannot be told.
    """
    everything = np.ones(time_s.size, dtype=bool)
    if mu is not None:
        return [(mu, GIVEN, everything)]
    meta = log.metadata.get("trfc.simulation", {})
    if "segments" in meta:
        segments = json.loads(meta["segments"])
        return [
            (float(s["mu"]), "log metadata", (time_s >= s["start_s"]) & (time_s <= s["end_s"]))
            for s in segments
        ]
    ref = log.signals.get("mu_ref")
    if ref is not None and ref.values.size:
        k = np.clip(np.searchsorted(ref.time_s, time_s, side="right") - 1, 0, None)
        at = ref.values[k]
        return [(float(m), "mu_ref signal", at == m) for m in np.unique(at[np.isfinite(at)])]
    surface = surface_mu(log.name)
    if surface is not None:
        return [(surface[0], surface[1], everything)]
    raise UsageError(
        f"{log.name}: cannot tell this log's friction; append it ({log.name}:0.2), "
        f"log a mu_ref signal, or name the surface in the file name "
        f"({', '.join(sorted(SURFACES))})"
    )


def calibrate_logs(
    logs: Sequence[tuple[LogData | Path | str, float | None]],
    *,
    channel_map: ChannelMap | None = None,
    settings: AnalysisSettings | None = None,
    on_log: Callable[[str], None] | None = None,
) -> Calibration:
    """Fit f0² = c μ + d per subsystem from (log, μ) pairs.

    A log is a file or a log already read; μ None takes it from the log (`friction_groups`).
    `channel_map` and the reader options of `settings` apply to the files.

    Raises:
        UsageError: no log, a friction that cannot be told, or fewer than two frictions for
            the steering.
    """
    if not logs:
        raise UsageError("give at least two logs of known friction, e.g. snow.csv cement.csv")
    settings = settings or AnalysisSettings()
    points: dict[str, list[CalibrationPoint]] = {"steering": [], "wheel": []}
    for given, mu in logs:
        if on_log:
            on_log(given.name if isinstance(given, LogData) else Path(given).name)
        log = (
            given
            if isinstance(given, LogData)
            else read_log(Path(given), channel_map=channel_map, **settings.options)
        )
        ident = identify(
            log, subsystems=(settings.steering, settings.wheel), methods=(settings.method,)
        )
        for group_mu, source, mask in friction_groups(log, mu, ident.time_s):
            found = _points(
                ident, log.name, mu=group_mu, source=source, mask=mask, method=settings.method
            )
            for name, point in found:
                points[name].append(point)
    fitted: dict[str, SubsystemCalibration | None] = {}
    warnings: list[str] = []
    for name, pts in points.items():
        distinct = {p.mu for p in pts}
        if len(distinct) >= 2:  # noqa: PLR2004
            fitted[name], notes = _fit(name, pts, settings.method)
            warnings += [f"{ESTIMATES[name]}: {n}" for n in notes]
        else:
            fitted[name] = None
            if pts or name == "steering":
                warnings.append(
                    f"{ESTIMATES[name]}: no fit, the logs hold {len(distinct)} friction(s) with "
                    f"{name} signals; at least two are needed"
                )
    if fitted["steering"] is None and fitted["wheel"] is None:
        raise UsageError("; ".join(warnings) + " (e.g. snow 0.2 and cement 0.8)")
    return Calibration(
        lateral=fitted["steering"],
        longitudinal=fitted["wheel"],
        source="fitted",
        warnings=tuple(warnings),
    )


def _fit(
    name: str, points: list[CalibrationPoint], method: str
) -> tuple[SubsystemCalibration, list[str]]:
    """`fit`, its refusal naming the subsystem."""
    try:
        return fit(points, method=method)
    except UsageError as err:
        raise UsageError(f"{ESTIMATES[name]}: {err}") from err


def point_windows(
    time_s: np.ndarray, sub: SubsystemIdentification, mask: np.ndarray, *, method: str
) -> np.ndarray:
    """The windows one friction's point is measured from, as a mask of the estimate times.

    The valid windows of `method` among `mask` (the friction's estimate times) that start
    after the friction does, and `SETTLE_S` after it where it follows a change.
    """
    t = time_s
    group_start = t[mask][0] - sub.settings.hop_s
    settle = SETTLE_S if group_start > t[0] else 0.0  # after a change, not at the log start
    valid = sub.tracks[method].valid
    return np.asarray(mask & (t - sub.settings.window_s >= group_start + settle) & valid)


def _points(
    ident: Identification,
    log_name: str,
    *,
    mu: float,
    source: str,
    mask: np.ndarray,
    method: str,
) -> list[tuple[str, CalibrationPoint]]:
    out = []
    for name, sub in ident.subsystems.items():
        track = sub.tracks[method]
        if not mask.any():
            continue
        keep = point_windows(ident.time_s, sub, mask, method=method)
        if keep.sum() < 3:  # noqa: PLR2004 - a centre of fewer is not worth a point
            continue
        f0 = track.f0_hz[keep]
        q1, q3 = np.percentile(f0, [25, 75])
        out.append(
            (
                name,
                CalibrationPoint(
                    log=log_name,
                    mu=mu,
                    mu_source=source,
                    f0_hz=window_centre(f0, track.f0_std_hz[keep]),
                    f0_spread_hz=float((q3 - q1) / 2) if math.isfinite(q3 - q1) else 0.0,
                    windows=int(keep.sum()),
                ),
            )
        )
    return out
