"""Write an analysis to its output folder: results, summary and per-window spectra.

Files: results.csv, results.parquet, summary.json, and spectra_<subsystem>.parquet and
windows_<subsystem>.parquet for the report and the dashboard (`trfc.reports.spectra`).

Every file is written atomically (a temporary file beside it, then one rename), so a crash
leaves the old file or the new one. Nothing is replaced unless asked (`force`), and a rerun
on the same input gives byte-identical files: no wall-clock times are written.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pa_csv
from trfc.atomic import atomic_path
from trfc.errors import OutputExistsError
from trfc.friction.calibration import to_json
from trfc.pipeline.analyze import SHORT, Analysis
from trfc.reports.spectra import write_spectra
from trfc.version import __version__

RESULT_FILES = (
    "results.csv",
    "results.parquet",
    "summary.json",
    "spectra_steering.parquet",
    "spectra_wheel.parquet",
    "windows_steering.parquet",
    "windows_wheel.parquet",
)


def write_results(analysis: Analysis, out_dir: Path, *, force: bool = False) -> list[Path]:
    """Write the result files of `analysis` into `out_dir` (created if needed).

    Raises:
        OutputExistsError: a result file exists there and `force` is false.
    """
    existing = [out_dir / n for n in RESULT_FILES if (out_dir / n).exists()]
    if existing and not force:
        raise OutputExistsError(
            f"{out_dir} already holds results ({', '.join(p.name for p in existing)}); "
            "pass --force to replace them or choose another folder with -o"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    table = analysis.table
    with atomic_path(out_dir / "results.csv", force=True) as tmp:
        write_csv(table, tmp)
    written.append(out_dir / "results.csv")
    with atomic_path(out_dir / "results.parquet", force=True) as tmp:
        table.to_parquet(tmp, index=False, compression="zstd")
    written.append(out_dir / "results.parquet")
    with atomic_path(out_dir / "summary.json", force=True) as tmp:
        tmp.write_text(
            json.dumps(summary(analysis), indent=2, sort_keys=True) + "\n", encoding="utf-8"
        )
    written.append(out_dir / "summary.json")
    written += write_spectra(analysis, out_dir)
    return written


CSV_DIGITS = 9
"""Significant digits of the numbers in results.csv (results.parquet keeps all)."""


def write_csv(table: pd.DataFrame, path: Path) -> None:
    """`table` as CSV: numbers to `CSV_DIGITS` significant digits, empty cells for NaN.

    Written by Arrow's CSV writer, ten times faster than pandas' for long results. Text
    columns (flag names, fusion modes) never hold commas or quotes, so nothing is quoted.
    """
    columns = {}
    for name in table.columns:
        values = table[name]
        if pd.api.types.is_float_dtype(values):
            columns[name] = pa.array(significant(values.to_numpy(), CSV_DIGITS), from_pandas=True)
        else:
            columns[name] = pa.array(values, from_pandas=True)
    with path.open("wb") as f:
        f.write((",".join(map(str, table.columns)) + "\n").encode())
        pa_csv.write_csv(
            pa.table(columns),
            f,
            pa_csv.WriteOptions(include_header=False, quoting_style="none"),
        )


def significant(x: np.ndarray, digits: int) -> np.ndarray:
    """`x` rounded to `digits` significant digits.

    Each result is the double nearest to a decimal of `digits` significant digits, so its
    shortest representation has at most that many; it is ``float(f"{v:.{digits}g}")``
    except, at a near tie, one unit apart in the last digit.
    """
    out = np.array(x, dtype=float)
    finite = np.isfinite(out) & (out != 0)
    v = out[finite]
    power = digits - 1 - np.floor(np.log10(np.abs(v))).astype(int)
    # x·10^p rounds exactly while 10^p is exact (|p| ≤ 22); the rare others one by one
    exact = np.abs(power) <= 22  # noqa: PLR2004 - largest exact power of ten in a double
    up = exact & (power >= 0)
    r = np.empty_like(v)
    r[up] = np.round(v[up] * 10.0 ** power[up]) / 10.0 ** power[up]
    down = exact & ~up
    r[down] = np.round(v[down] / 10.0 ** -power[down]) * 10.0 ** -power[down]
    r[~exact] = [float(f"{value:.{digits}g}") for value in v[~exact]]
    out[finite] = r
    return out


def summary(analysis: Analysis) -> dict[str, Any]:
    """Settings, provenance and per-subsystem statistics, as plain JSON data."""
    ident = analysis.identification
    subsystems: dict[str, Any] = {}
    for name, sub in ident.subsystems.items():
        s = sub.settings
        methods = {}
        for method, track in sub.tracks.items():
            valid = track.valid
            methods[method] = {
                "valid_fraction": _num(float(valid.mean()) if valid.size else math.nan),
                "f0_median_hz": _num(
                    float(np.median(track.f0_hz[valid])) if valid.any() else math.nan
                ),
            }
        subsystems[name] = {
            "input": sub.sources["input"],
            "output": sub.sources["output"],
            "band_hz": list(s.band_hz),
            "rate_hz": s.rate_hz,
            "window_s": s.window_s,
            "hop_s": s.hop_s,
            "arx_order": sub.arx_order,
            "gaps": [
                {"signal": g.signal, "start_s": g.start_s, "end_s": g.end_s} for g in sub.gaps
            ],
            "methods": methods,
        }
    return {
        "tool": f"trfc {__version__}",
        "input": {
            "file": analysis.log.path.name,
            "sha256": analysis.input_sha256,
            "format": analysis.log.format,
            "duration_s": analysis.log.duration_s,
            "warnings": list(analysis.log.warnings),
        },
        "main_method": analysis.settings.method,
        "calibration": {
            "source": analysis.settings.calibration.source,
            **{
                k: v
                for k, v in to_json(analysis.settings.calibration).items()
                if k in ("lateral", "longitudinal")
            },
        },
        "fusion": {
            "method": analysis.settings.fusion.method,
            "tau0_s": analysis.settings.fusion.tau0_s,
            "lateral_restart_s": analysis.settings.fusion.restart_s,
            "steps_detected_s": [float(t) for t in analysis.friction.steps_s],
        },
        "segments": analysis.segments,
        "subsystems": subsystems,
        "missing": ident.missing,
        "columns": {c: _column_doc(c) for c in analysis.table.columns},
    }


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else x


_COLUMN_DOCS = {
    "f0_{stem}_hz": "{name} natural frequency, main method [Hz]",
    "f0_{stem}_std_hz": "standard uncertainty of f0_{stem}_hz [Hz]",
    "zeta_{stem}": "{name} damping ratio [1]",
    "flags_{stem}": "why f0_{stem}_hz is empty: flag names joined by |",
}


_COLUMN_DOCS = {
    "f0_{stem}_hz": "{name} natural frequency, main method [Hz]",
    "f0_{stem}_std_hz": "standard uncertainty of f0_{stem}_hz [Hz]",
    "zeta_{stem}": "{name} damping ratio [1]",
    "flags_{stem}": "why f0_{stem}_hz is empty: flag names joined by |",
}


def _column_doc(column: str) -> str:
    """What a results column holds, with its unit, for summary.json."""
    docs = {"time_s": "estimate time: end of its window [s]"}
    for name, stem in SHORT.items():
        docs |= {
            p.format(stem=stem): d.format(stem=stem, name=name) for p, d in _COLUMN_DOCS.items()
        }
        prefix = f"f0_{stem}_"
        if column.startswith(prefix) and column.endswith("_hz") and column not in docs:
            docs[column] = f"{name} natural frequency by the {column[len(prefix) : -3]} method [Hz]"
    return docs.get(column, "")
