"""The analysis folder as the dashboard reads it: one function, `load_results`."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
from trfc.defaults import SUBSYSTEMS
from trfc.errors import InputFileError, TrfcError
from trfc.reports.results import read_results
from trfc.reports.spectra import Spectra, WindowTable, read_windows


@dataclass(frozen=True)
class Results:
    """One analysis folder, as the dashboard shows it."""

    folder: Path
    """Where it was read from."""
    table: pd.DataFrame
    """results.parquet: one row per estimate time."""
    summary: dict[str, Any]
    """summary.json as plain JSON data (`trfc.reports.summary.Summary.to_json`)."""
    spectra: dict[str, Spectra]
    """spectra_<subsystem>.parquet by subsystem name."""
    windows: dict[str, WindowTable]
    """windows_<subsystem>.parquet by subsystem name (absent in folders of older versions)."""


def load_results(folder: Path) -> Results:
    """Read everything the dashboard shows from an analysis folder.

    The folder's own format is `trfc.reports.results.read_results`'s; this adds the
    dashboard's per-window files (``windows_<subsystem>.parquet``).

    Raises:
        InputFileError: the folder does not hold readable `trfc analyze` results.
        LogFormatError: summary.json is not one this trfc reads.
    """
    try:
        read = read_results(folder)
        table, summary, spectra = read.table, read.summary.to_json(), read.spectra
        windows = {
            name: read_windows(folder / f"windows_{name}.parquet")
            for name in SUBSYSTEMS
            if (folder / f"windows_{name}.parquet").is_file()
        }
    except (OSError, pa.ArrowException, ValueError, KeyError, TypeError) as err:
        if isinstance(err, TrfcError):
            raise
        reason = err.msg if isinstance(err, json.JSONDecodeError) else str(err).splitlines()[0]
        raise InputFileError(
            f"{folder}: not readable as trfc analyze results ({type(err).__name__}: {reason}); "
            f"run trfc analyze LOG -o {folder} --force"
        ) from err
    if "time_s" not in table or len(table) == 0:
        raise InputFileError(f"{folder}: results.parquet has no estimates; rerun trfc analyze")
    return Results(folder, table, summary, spectra, windows)
