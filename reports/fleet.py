"""The fleet table of a batch: one row per log and friction segment, as Parquet and CSV.

``OUT/fleet.parquet`` is a Parquet dataset partitioned by surface (hive layout:
``surface=snow/part-0.parquet``; ``surface=unknown`` where neither the metadata nor the file
name tells), readable by ``pandas.read_parquet``, ``pyarrow.dataset`` and
``dask.dataframe.read_parquet`` (all three give ``surface`` back as a categorical column).
``OUT/fleet.csv`` holds the same rows (surface empty where unknown). Both are written
atomically: the dataset is built in a temporary folder and renamed into place.
"""

from __future__ import annotations

import shutil
import tempfile
import uuid
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
from trfc.atomic import atomic_path
from trfc.defaults import SUBSYSTEMS
from trfc.pipeline.analyze import ESTIMATORS
from trfc.pipeline.batch_store import LogRecord
from trfc.pipeline.fleet import surface_of, vehicle_of

UNKNOWN_SURFACE = "unknown"
"""Partition of the logs whose surface is not known."""

_S, _F, _I = pa.string(), pa.float64(), pa.int64()
COLUMNS: list[tuple[str, pa.DataType, str]] = [
    ("log", _S, "absolute path of the log file"),
    ("folder", _S, "its results folder in OUT (as trfc analyze -o writes it)"),
    ("status", _S, "ok, or failed"),
    ("error", _S, "why it failed: one line"),
    ("size_bytes", _I, "file size [B]"),
    ("sha256", _S, "SHA-256 of the file"),
    ("vehicle", _S, "vehicle, from the metadata or the file name"),
    ("vehicle_source", _S, "where vehicle came from"),
    ("surface", _S, "surface, from the metadata or the file name (partition of fleet.parquet)"),
    ("surface_source", _S, "where surface came from"),
    ("start_time", pa.timestamp("ns", tz="UTC"), "absolute time of the log's t = 0 [UTC]"),
    ("duration_s", _F, "log duration [s]"),
    ("segment", _I, "index of the friction segment (constant mu_ref; whole log without it)"),
    ("segment_start_s", _F, "first estimate time of the segment [s]"),
    ("segment_end_s", _F, "last estimate time of the segment [s]"),
    ("mu_ref", _F, "reference friction of the segment [1]"),
    *[
        (f"mu_{est}_{stat}", _F, f"{est} μ: {doc}")
        for est in ESTIMATORS
        for stat, doc in (
            ("mean", "steady mean over the segment [1]"),
            ("std", "steady standard deviation [1]"),
            ("valid", "share of the steady estimate times with a value [1]"),
            ("rmse", "RMS error against mu_ref [1]"),
        )
    ],
    *[
        (col, typ, doc)
        for name, stem in SUBSYSTEMS.items()
        for col, typ, doc in (
            (f"f0_{stem}_hz", _F, f"{name} natural frequency, median over the segment [Hz]"),
            (f"f0_{stem}_valid", _F, f"share of estimate times with a {name} f0 [1]"),
            (f"flags_{stem}", _S, f"why {name} f0 was refused: flag share%, ..."),
        )
    ],
    ("warnings", _S, "what reading the log noticed, | between"),
    ("seconds", _F, "time its analysis took on the worker [s]"),
    ("trfc_version", _S, "version of trfc that analyzed it"),
    ("settings_hash", _S, "hash of the analysis settings, calibration and channel map"),
]
"""The fleet table's columns: name, Arrow type, meaning with unit."""
SCHEMA = pa.schema([(name, typ) for name, typ, _ in COLUMNS])


def fleet_table(records: list[LogRecord]) -> pd.DataFrame:
    """The fleet table of `records`: one row per log and segment, one per failed log."""
    rows: list[dict[str, Any]] = []
    for record in records:
        head: dict[str, Any] = {
            "log": record.log,
            "folder": record.key if record.status == "ok" else None,
            "status": record.status,
            "error": record.error,
            "size_bytes": record.size_bytes,
            "sha256": record.sha256,
            "seconds": record.seconds,
            "trfc_version": record.trfc_version,
            "settings_hash": record.settings_hash,
        }
        if record.rows:
            rows += [{**head, **row} for row in record.rows]
            continue
        path = Path(record.log)
        vehicle, vehicle_source = vehicle_of({}, path)
        surface, surface_source = surface_of({}, path)
        rows.append(
            {
                **head,
                "vehicle": vehicle,
                "vehicle_source": vehicle_source,
                "surface": surface,
                "surface_source": surface_source,
            }
        )
    table = pd.DataFrame(rows, columns=[name for name, _, _ in COLUMNS])
    table["start_time"] = pd.to_datetime(table["start_time"], utc=True).astype(
        "datetime64[ns, UTC]"
    )
    for name, typ, _ in COLUMNS:
        if typ == _I:
            table[name] = table[name].astype("Int64")
        elif typ == _F:
            table[name] = table[name].astype("float64")
        elif typ == _S:
            table[name] = table[name].astype(object).where(table[name].notna(), None)
    return table.sort_values(["log", "segment"], na_position="first", kind="stable").reset_index(
        drop=True
    )


def write_fleet(table: pd.DataFrame, out_dir: Path) -> list[Path]:
    """Write ``fleet.parquet`` (dataset partitioned by surface) and ``fleet.csv`` into `out_dir`.

    Each replaces an earlier one whole: a reader sees the old or the new table, never a half.
    """
    arrow = pa.Table.from_pandas(
        table.assign(surface=table["surface"].fillna(UNKNOWN_SURFACE)),
        schema=SCHEMA,
        preserve_index=False,
    )
    dataset = out_dir / "fleet.parquet"
    tmp = Path(tempfile.mkdtemp(prefix=".fleet.parquet.", suffix=".tmp", dir=out_dir))
    try:
        pads.write_dataset(
            arrow,
            tmp,
            format="parquet",
            partitioning=pads.partitioning(pa.schema([("surface", pa.string())]), flavor="hive"),
            basename_template="part-{i}.parquet",
            existing_data_behavior="overwrite_or_ignore",
        )
        _swap_in(tmp, dataset)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    csv = out_dir / "fleet.csv"
    with atomic_path(csv, force=True) as tmp_csv:
        table.to_csv(tmp_csv, index=False, date_format="%Y-%m-%dT%H:%M:%S.%fZ")
    return [dataset, csv]


def _swap_in(new: Path, target: Path) -> None:
    """Put folder `new` at `target`, moving an earlier one aside and deleting it after."""
    new.chmod(0o755)
    if not target.exists():
        new.rename(target)
        return
    old = target.with_name(f".{target.name}.{uuid.uuid4().hex[:8]}.old.tmp")
    target.rename(old)
    new.rename(target)
    shutil.rmtree(old, ignore_errors=True)


def read_fleet(out_dir: Path) -> pd.DataFrame:
    """The fleet table as written (``surface`` categorical, ``unknown`` where not known)."""
    return pd.read_parquet(out_dir / "fleet.parquet")
