"""Per-window frequency responses, written for the report and the dashboard.

One Parquet file per subsystem, ``spectra_<subsystem>.parquet``: a row per estimate time
with list columns ``magnitude`` [rad/s per A], ``phase_rad`` and ``coherence`` over the
band's bins; the bin frequencies [Hz] are in the schema metadata (``frequency_hz``). Long
logs keep `MAX_ROWS` evenly spaced windows, so the files stay small.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray
from trfc.atomic import atomic_path
from trfc.pipeline.analyze import Analysis

MAX_ROWS = 1500
"""Windows kept per subsystem."""


@dataclass(frozen=True)
class Spectra:
    """What a spectra file holds."""

    subsystem: str
    """``steering`` or ``wheel``."""
    frequency_hz: NDArray[np.float64]
    """Bin frequencies [Hz]."""
    time_s: NDArray[np.float64]
    """Estimate time of each row [s]."""
    magnitude: NDArray[np.float32]
    """|H1|, shape (rows, bins) [rad/s per A]."""
    phase_rad: NDArray[np.float32]
    """Phase of H1 [rad]."""
    coherence: NDArray[np.float32]
    """γ² [1]."""


def write_spectra(analysis: Analysis, out_dir: Path) -> list[Path]:
    """Write ``spectra_<subsystem>.parquet`` for each subsystem the spectral method ran on."""
    written = []
    times = analysis.identification.time_s
    for name, sub in analysis.identification.subsystems.items():
        spectra = sub.spectra
        if spectra is None or spectra.h1.shape[0] == 0:
            continue
        keep = np.unique(
            np.linspace(0, spectra.h1.shape[0] - 1, min(MAX_ROWS, spectra.h1.shape[0])).astype(int)
        )
        h1 = spectra.h1[keep]
        table = pa.table(
            {
                "time_s": pa.array(times[spectra.window_index[keep]], pa.float64()),
                "magnitude": _lists(np.abs(h1)),
                "phase_rad": _lists(np.angle(h1)),
                "coherence": _lists(spectra.coherence[keep]),
            }
        )
        meta = {
            "frequency_hz": json.dumps([round(float(f), 6) for f in spectra.frequency_hz]),
            "subsystem": name,
        }
        table = table.replace_schema_metadata(meta)
        path = out_dir / f"spectra_{name}.parquet"
        with atomic_path(path, force=True) as tmp:
            pq.write_table(table, tmp, compression="zstd")
        written.append(path)
    return written


def _lists(values: NDArray[np.float64]) -> pa.Array:
    rows = np.nan_to_num(values, nan=np.nan).astype(np.float32)
    return pa.array(list(rows), type=pa.list_(pa.float32()))


def read_spectra(path: Path) -> Spectra:
    """Read a file written by `write_spectra`."""
    table = pq.read_table(path)
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}

    def stack(column: str) -> NDArray[np.float32]:
        values = table.column(column).to_pylist()
        return np.array(values, dtype=np.float32).reshape(len(values), -1)

    return Spectra(
        subsystem=meta.get("subsystem", path.stem.removeprefix("spectra_")),
        frequency_hz=np.array(json.loads(meta["frequency_hz"]), dtype=np.float64),
        time_s=table.column("time_s").to_numpy(),
        magnitude=stack("magnitude"),
        phase_rad=stack("phase_rad"),
        coherence=stack("coherence"),
    )
