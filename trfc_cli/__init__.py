"""trfc: tire-road friction coefficient from steering and in-wheel-motor natural frequencies.

From Python (README, "From Python")::

    import trfc
    log = trfc.read_log("drive.mcap")                 # or trfc.log_from_frame(df)
    cal = trfc.calibrate([("snow.mcap", 0.2), ("cement.mcap", 0.8)])
    analysis = trfc.analyze(log, calibration=cal)     # analysis.table: one row per estimate
    trfc.write_results(analysis, "drive-results")

The installed package `trfc` is made of the repository's folders, one subpackage a stage
(docs/layout.md):

    trfc.parsers         (parsers/)   log files in -> canonical signals
    trfc.identification  (trfc_cli/)  signals -> windows -> natural frequencies
    trfc.friction        (trfc_cli/)  natural frequencies -> μ per subsystem -> fused μ
    trfc.pipeline        (trfc_cli/)  the whole chain on one log: analyze, calibrate, inspect
    trfc.simulation      (trfc_cli/)  drive logs with known friction
    trfc.reports         (reports/)   results -> CSV, Parquet, JSON, HTML; and back
    trfc.viewer          (viewer/)    results -> the viser dashboard
    trfc.cli             (trfc_cli/)  the `trfc` command

Importing `trfc` is cheap: the names below are imported on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from trfc.version import __version__

if TYPE_CHECKING:
    from trfc.api import analyze, calibrate, estimate_mu, identify, read_log, simulate
    from trfc.errors import TrfcError
    from trfc.friction.calibration import Calibration, load_calibration
    from trfc.friction.estimate import FrictionEstimates
    from trfc.friction.fusion import FusionSettings
    from trfc.identification.identify import Identification
    from trfc.parsers.memory import log_from_arrays, log_from_frame
    from trfc.parsers.series import LogData
    from trfc.pipeline.analyze import Analysis, AnalysisSettings
    from trfc.reports.calibration_file import write_calibration
    from trfc.reports.results import Results, read_results, write_results
    from trfc.reports.summary import Summary

_EXPORTS = {
    "read_log": "trfc.api",
    "log_from_frame": "trfc.parsers.memory",
    "log_from_arrays": "trfc.parsers.memory",
    "identify": "trfc.api",
    "calibrate": "trfc.api",
    "estimate_mu": "trfc.api",
    "analyze": "trfc.api",
    "simulate": "trfc.api",
    "write_results": "trfc.reports.results",
    "read_results": "trfc.reports.results",
    "write_calibration": "trfc.reports.calibration_file",
    "load_calibration": "trfc.friction.calibration",
    "LogData": "trfc.parsers.series",
    "Identification": "trfc.identification.identify",
    "Calibration": "trfc.friction.calibration",
    "FrictionEstimates": "trfc.friction.estimate",
    "FusionSettings": "trfc.friction.fusion",
    "AnalysisSettings": "trfc.pipeline.analyze",
    "Analysis": "trfc.pipeline.analyze",
    "Results": "trfc.reports.results",
    "Summary": "trfc.reports.summary",
    "TrfcError": "trfc.errors",
}
"""Public name -> the module that defines it."""

__all__ = [
    "Analysis",
    "AnalysisSettings",
    "Calibration",
    "FrictionEstimates",
    "FusionSettings",
    "Identification",
    "LogData",
    "Results",
    "Summary",
    "TrfcError",
    "__version__",
    "analyze",
    "calibrate",
    "estimate_mu",
    "identify",
    "load_calibration",
    "log_from_arrays",
    "log_from_frame",
    "read_log",
    "read_results",
    "simulate",
    "write_calibration",
    "write_results",
]


def __getattr__(name: str) -> object:
    """Import a public name on first use (PEP 562), so `import trfc` loads no numpy."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'trfc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names, for completion in notebooks."""
    return sorted(__all__)
