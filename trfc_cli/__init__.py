"""trfc: tire-road friction coefficient from steering and in-wheel-motor natural frequencies.

The installed package `trfc` is made of the repository's folders, one subpackage a stage:

    trfc.parsers         (parsers/)   log files in -> canonical signals
    trfc.identification  (trfc_cli/)  signals -> windows -> natural frequencies
    trfc.friction        (trfc_cli/)  natural frequencies -> μ per subsystem -> fused μ
    trfc.pipeline        (trfc_cli/)  the whole chain on one log: analyze, calibrate, inspect
    trfc.simulation      (trfc_cli/)  drive logs with known friction
    trfc.reports         (reports/)   results -> CSV, Parquet, JSON, HTML
    trfc.viewer          (viewer/)    results -> the viser dashboard
    trfc.cli             (trfc_cli/)  the `trfc` command

Importing `trfc` is cheap: heavy modules are imported where they are used.
"""

from __future__ import annotations

from trfc.version import __version__

__all__ = ["__version__"]
