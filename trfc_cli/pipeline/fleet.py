"""A log's rows of the fleet table: one per friction segment, from its analysis.

The columns that describe the analysis itself (vehicle, surface, start time, steady μ per
estimator, f0 per subsystem, flags) are made here, on the worker that analyzed the log; the
batch adds the file's columns (path, size, SHA-256, status, error, version, settings hash;
`trfc.reports.fleet`).
"""

from __future__ import annotations

import json
import re
from collections import Counter
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from trfc.defaults import SUBSYSTEMS
from trfc.pipeline.analyze import ESTIMATORS, Analysis
from trfc.pipeline.calibrate import SURFACES, surface_name

VEHICLE_KEYS = ("vehicle", "vehicle_id", "vehicle_name", "vin")
"""Metadata keys (in any metadata record of the log) that name the vehicle."""
_VEHICLE_IN_NAME = re.compile(r"(?:^|[_\-.\s])(?:vehicle|veh)[-_]([A-Za-z0-9]+)", re.IGNORECASE)
"""A vehicle named in a file name: ``..._vehicle-A12_...`` or ``veh_7``."""


def fleet_rows(analysis: Analysis) -> list[dict[str, Any]]:
    """One row per segment of `analysis.segments` (the whole log when it has no mu_ref).

    Each row: ``vehicle``, ``surface`` (and where each came from), ``start_time`` (ISO UTC,
    None without an epoch), ``duration_s``, ``segment``, ``segment_start_s``,
    ``segment_end_s``, ``mu_ref``; per estimator E of `ESTIMATORS` the steady
    ``mu_E_mean``, ``mu_E_std``, ``mu_E_valid`` (share of steady estimate times with a
    value) and ``mu_E_rmse`` (against mu_ref); per subsystem S (steer, wheel) ``f0_S_hz``
    (median of the main method's f0 over the segment), ``f0_S_valid`` (share with a value)
    and ``flags_S`` (why the others are empty: ``flag share%, ...``); and ``warnings``.
    """
    log = analysis.log
    path = log.path or Path()
    vehicle, vehicle_source = vehicle_of(log.metadata, path)
    surface, surface_source = surface_of(log.metadata, path)
    start = (
        datetime.fromtimestamp(log.start_time_ns / 1e9, tz=UTC).isoformat()
        if log.start_time_ns
        else None
    )
    head = {
        "vehicle": vehicle,
        "vehicle_source": vehicle_source,
        "surface": surface,
        "surface_source": surface_source,
        "start_time": start,
        "duration_s": float(log.duration_s),
        "warnings": " | ".join(log.warnings) or None,
    }
    table = analysis.table
    t = table["time_s"].to_numpy()
    rows = []
    for index, seg in enumerate(analysis.segments):
        start_s, end_s = float(seg["start_s"]), float(seg["end_s"])  # type: ignore[arg-type]
        row: dict[str, Any] = {
            **head,
            "segment": index,
            "segment_start_s": start_s,
            "segment_end_s": end_s,
            "mu_ref": seg.get("mu_ref"),
        }
        for label in ESTIMATORS:
            stats: dict[str, Any] = seg[label]  # type: ignore[assignment]
            row[f"mu_{label}_mean"] = stats.get("mean")
            row[f"mu_{label}_std"] = stats.get("std")
            row[f"mu_{label}_valid"] = stats.get("valid_fraction")
            row[f"mu_{label}_rmse"] = stats.get("rmse")
        inside = (t >= start_s) & (t <= end_s)
        for stem in SUBSYSTEMS.values():
            f0 = table[f"f0_{stem}_hz"].to_numpy()[inside]
            finite = np.isfinite(f0)
            row[f"f0_{stem}_hz"] = float(np.median(f0[finite])) if finite.any() else None
            row[f"f0_{stem}_valid"] = float(finite.mean()) if f0.size else None
            row[f"flags_{stem}"] = flag_summary(table[f"flags_{stem}"][inside])
        rows.append(row)
    return rows


def flag_summary(flags: pd.Series) -> str | None:
    """``low_coherence 12%, gap 3%``: each flag's share of the estimate times, largest first."""
    if flags.empty:
        return None
    counts: Counter[str] = Counter()
    for text in flags.dropna():
        counts.update(f for f in str(text).split("|") if f)
    if not counts:
        return None
    n = len(flags)
    return ", ".join(f"{name} {100 * c / n:.0f}%" for name, c in counts.most_common())


def vehicle_of(metadata: dict[str, dict[str, str]], path: Path) -> tuple[str | None, str | None]:
    """The vehicle a log's metadata names (a `VEHICLE_KEYS` entry), else its file name."""
    for record, entries in sorted(metadata.items()):
        for key in VEHICLE_KEYS:
            value = entries.get(key)
            if value:
                return _name(value), f"metadata {record}.{key}"
    match = _VEHICLE_IN_NAME.search(path.stem)
    if match:
        return match.group(1), "file name"
    return None, None


def surface_of(metadata: dict[str, dict[str, str]], path: Path) -> tuple[str | None, str | None]:
    """The surface a log's metadata names, else one of `SURFACES` in its file name.

    Metadata: a ``surface`` entry, or a simulated log's scenario that is a surface.
    """
    for record, entries in sorted(metadata.items()):
        if entries.get("surface"):
            return _name(entries["surface"]), f"metadata {record}.surface"
        scenario = entries.get("scenario", "")
        if scenario in SURFACES:
            return scenario, f"metadata {record}.scenario"
    name = surface_name(path.name)
    return (name, "file name") if name else (None, None)


def _name(value: str) -> str:
    """A metadata value that may be JSON of an object with a name (a simulated vehicle)."""
    try:
        data = json.loads(value)
    except ValueError:
        return value
    if isinstance(data, dict) and isinstance(data.get("name"), str):
        return str(data["name"])
    return value
