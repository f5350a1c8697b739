"""The analysis folder: the one module that writes it and reads it back.

Files (docs/contracts.md): results.csv and results.parquet (one row per estimate time),
summary.json (`Summary`), spectra_<subsystem>.parquet and windows_<subsystem>.parquet
(`reports.spectra`), and with ``report=True`` report.html (`reports.html`).

The set is written into a temporary folder beside the target and swapped into place at once
(`trfc.atomic.AtomicFolder`), so a reader finds the old set or the new one, never a mix,
and a run killed half-way leaves the old set and a temporary folder the next run removes.
Nothing is replaced unless asked (`force`), and a rerun on the same input gives
byte-identical files: no wall-clock times are written.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
from trfc.atomic import AtomicFolder
from trfc.defaults import SUBSYSTEMS
from trfc.errors import InputFileError, LogFormatError, RunInterruptedError, reading, writing
from trfc.pipeline.analyze import Analysis, ResultColumns, table_of
from trfc.reports.arrow_table import (
    arrow_array,
    arrow_piece,
    column_rows,
    pandas_schema,
    text_array,
)
from trfc.reports.row_groups import ROW_GROUP, write_pieces

if TYPE_CHECKING:
    import pandas as pd
from trfc.reports.spectra import Spectra, read_spectra, write_spectra
from trfc.reports.summary import Summary

RESULT_FILES = (
    "results.csv",
    "results.parquet",
    "summary.json",
    "spectra_steering.parquet",
    "spectra_wheel.parquet",
    "windows_steering.parquet",
    "windows_wheel.parquet",
)
"""What `write_results` writes (the spectra only for subsystems the spectral method ran on)."""
REPORT_FILE = "report.html"
"""The HTML report, written with ``report=True`` or by `trfc report`."""
FOLDER_FILES = (*RESULT_FILES, REPORT_FILE)
"""Everything an analysis folder may hold."""


@dataclass(frozen=True)
class Results:
    """An analysis folder, read back."""

    folder: Path
    """Where it is."""
    table: pd.DataFrame
    """results.parquet: one row per estimate time (columns in `summary.columns`)."""
    summary: Summary
    """summary.json."""
    spectra: dict[str, Spectra]
    """Per-window frequency responses by subsystem (those the spectral method ran on)."""


def write_results(
    analysis: Analysis, out_dir: Path | str, *, force: bool = False, report: bool = False
) -> list[Path]:
    """Write the result files of `analysis` as one set into `out_dir`; return their paths.

    `out_dir` is created if needed; an existing one must hold only an earlier set.
    ``report=True`` adds report.html (needs the reports extra, plotly).

    Raises:
        OutputExistsError: `out_dir` holds results and `force` is false, or files trfc did
            not write.
        OutputError: a file where the folder should be, no permission, a full disk.
        RunInterruptedError: Ctrl-C while writing; the message says what `out_dir` holds.
    """
    out_dir = Path(out_dir)
    kept = f"{out_dir} keeps its previous results" if out_dir.is_dir() else f"{out_dir} not created"
    target = AtomicFolder(out_dir, names=FOLDER_FILES, force=force)
    try:
        with writing(out_dir), target as tmp:
            names = _write_set(analysis, tmp, report=report)
    except KeyboardInterrupt as err:
        if target.replaced:
            raise RunInterruptedError(
                f"interrupted: {out_dir} holds the complete new results"
            ) from err
        raise RunInterruptedError(f"interrupted: nothing written, {kept}") from err
    return [out_dir / name for name in names]


def _write_set(analysis: Analysis, folder: Path, *, report: bool) -> list[str]:
    # each subsystem's spectra files on a thread of its own meanwhile: Arrow encodes and
    # compresses without the GIL (start-up, issue 16: the spectra files of a 60 s log take
    # twice the time of the results files, their two subsystems about the same)
    subsystems = list(analysis.identification.subsystems)
    with ThreadPoolExecutor(max_workers=max(len(subsystems), 1)) as pool:
        parts = [pool.submit(write_spectra, analysis, folder, (name,)) for name in subsystems]
        write_csv(analysis.columns, folder / "results.csv")
        write_parquet(analysis.columns, folder / "results.parquet")
        summary = Summary.from_analysis(analysis)
        (folder / "summary.json").write_text(
            json.dumps(summary.to_json(), indent=2, sort_keys=True) + "\n", encoding="utf-8"
        )
        names = ["results.csv", "results.parquet", "summary.json"]
        spectra = [p.name for part in parts for p in part.result()]
        names += sorted(spectra, key=lambda name: not name.startswith("spectra_"))  # stable
    if report:
        from trfc.reports.html import write_report  # noqa: PLC0415 - plotly: the reports extra

        names.append(write_report(folder).name)
    return names


def read_results(folder: Path | str) -> Results:
    """Read an analysis folder written by `write_results`.

    Raises:
        InputFileError: the folder does not hold trfc analyze results.
        LogFormatError: summary.json is not one this trfc reads.
    """
    folder = Path(folder)
    table_path, summary_path = folder / "results.parquet", folder / "summary.json"
    if not table_path.is_file() or not summary_path.is_file():
        raise InputFileError(
            f"{folder}: no results.parquet and summary.json here; run trfc analyze LOG -o {folder}"
        )
    with reading(summary_path):
        text = summary_path.read_text(encoding="utf-8")
    try:
        raw = json.loads(text)
    except ValueError as err:
        raise LogFormatError(f"{summary_path}: not JSON ({err}); rerun trfc analyze") from err
    summary = Summary.from_json(raw, source=str(summary_path))
    import pandas as pd  # noqa: PLC0415 - not imported by trfc analyze (start-up)

    with reading(table_path):
        table = pd.read_parquet(table_path)
    spectra = {
        name: read_spectra(folder / f"spectra_{name}.parquet")
        for name in SUBSYSTEMS
        if (folder / f"spectra_{name}.parquet").is_file()
    }
    return Results(folder=folder, table=table, summary=summary, spectra=spectra)


CSV_DIGITS = 9
"""Significant digits of the numbers in results.csv (results.parquet keeps all)."""


def write_parquet(
    table: pd.DataFrame | ResultColumns, path: Path, *, rows: int = ROW_GROUP
) -> None:
    """`table` (a DataFrame or the results columns) as Parquet (zstd), `rows` rows at a time.

    The file is ``table.to_parquet(path, index=False, compression="zstd")``'s, byte for byte,
    up to `rows` rows, for the columns too (`arrow_table`: pandas' schema metadata included);
    a longer table is written in row groups of `rows` (`reports.row_groups`).
    """
    if isinstance(table, dict):
        columns = table
        schema = pandas_schema(columns)
        if schema is not None:
            write_pieces(
                path,
                column_rows(columns),
                lambda lo, hi: arrow_piece(columns, schema, lo, hi),
                rows=rows,
            )
            return
        table = table_of(columns)  # a kind of column `arrow_table` does not make: as pandas does
    frame = table
    write_pieces(
        path,
        len(frame),
        lambda lo, hi: pa.Table.from_pandas(frame.iloc[lo:hi], preserve_index=False),
        rows=rows,
    )


def write_csv(table: pd.DataFrame | ResultColumns, path: Path, *, rows: int = ROW_GROUP) -> None:
    """`table` as CSV: numbers to `CSV_DIGITS` significant digits, empty cells for NaN.

    Written by Arrow's CSV writer, ten times faster than pandas' for long results. Text
    columns (flag names, fusion modes) never hold commas or quotes, so nothing is quoted.
    Converted `rows` rows at a time (the text does not depend on it), so that a long table
    is never whole in Arrow beside its rounded copy.
    """
    if isinstance(table, dict):
        columns = table
    else:
        columns = {str(name): table[name].to_numpy() for name in table.columns}
    n = column_rows(columns)
    with path.open("wb") as f:
        f.write((",".join(map(str, columns)) + "\n").encode())
        for lo in range(0, n, rows):
            piece = {}
            for name, column in columns.items():
                values = column[lo : lo + rows]
                if isinstance(values, np.ndarray) and values.dtype.kind == "f":
                    piece[name] = arrow_array(significant(values, CSV_DIGITS), nan_is_null=True)
                elif isinstance(values, list):
                    piece[name] = text_array(values)
                else:
                    piece[name] = pa.array(values, from_pandas=True)
            pa_csv.write_csv(
                pa.Table.from_arrays(list(piece.values()), names=list(piece)),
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
