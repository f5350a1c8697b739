"""`trfc analyze`: a log in, a table of natural frequencies per estimate time out.

The table has one row per estimate time (the end of each window: estimates are causal). For
each subsystem it carries the estimate of the method chosen to feed μ (`DEFAULT_METHOD`,
picked by benchmarks/bench_identify.py) and, beside it, every method's estimate.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from parsers.channels import ChannelMap
from parsers.registry import read_log
from parsers.series import LogData
from trfc_cli.errors import LogFormatError, UsageError
from trfc_cli.identify import ALL_METHODS, Identification, identify
from trfc_cli.modes import Flag, flag_names
from trfc_cli.settings import STEERING, WHEEL, SubsystemSettings

DEFAULT_METHOD = "ct"
"""The f0 method that feeds μ: the most accurate in the identification benchmark."""
SHORT = {"steering": "steer", "wheel": "wheel"}
"""Column-name stem of each subsystem."""


@dataclass(frozen=True)
class AnalysisSettings:
    """What `analyze_log` does."""

    steering: SubsystemSettings = STEERING
    """Steering identification settings."""
    wheel: SubsystemSettings = WHEEL
    """In-wheel-motor identification settings."""
    method: str = DEFAULT_METHOD
    """Method whose f0 goes into the main columns."""
    methods: tuple[str, ...] = ALL_METHODS
    """Methods run (the main one always among them)."""
    options: dict[str, str | None] = field(default_factory=dict)
    """Reader options (time_column, time_unit)."""


@dataclass(frozen=True)
class Analysis:
    """The result of analysing one log."""

    log: LogData
    """What was read."""
    input_sha256: str
    """SHA-256 of the log file."""
    identification: Identification
    """Natural frequencies per subsystem and method."""
    table: pd.DataFrame
    """One row per estimate time (see `results_table`)."""
    settings: AnalysisSettings
    """Settings used."""


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def analyze_log(
    path: Path,
    *,
    channel_map: ChannelMap | None = None,
    settings: AnalysisSettings | None = None,
    on_step: Callable[[str], None] | None = None,
) -> Analysis:
    """Read `path`, identify both subsystems, and tabulate the natural frequencies.

    Raises:
        UsageError: the main method is not among the methods run.
        LogFormatError: the log has neither subsystem's signals.
        (and whatever reading the log raises)
    """
    settings = settings or AnalysisSettings()
    methods = tuple(dict.fromkeys((settings.method, *settings.methods)))
    if settings.method not in ALL_METHODS:
        raise UsageError(f"unknown method {settings.method!r}; use one of {', '.join(ALL_METHODS)}")
    if on_step:
        on_step("reading")
    log = read_log(path, channel_map=channel_map, **settings.options)
    identification = identify(
        log, subsystems=(settings.steering, settings.wheel), methods=methods, on_step=on_step
    )
    if not identification.subsystems:
        reasons = "; ".join(f"{k}: {v}" for k, v in identification.missing.items())
        found = ", ".join(log.signals) or "none"
        raise LogFormatError(
            f"{path.name}: no subsystem can be identified ({reasons}); signals found: {found}. "
            "Map them with --channels (see trfc inspect)"
        )
    table = results_table(identification, main_method=settings.method)
    return Analysis(
        log=log,
        input_sha256=file_sha256(path),
        identification=identification,
        table=table,
        settings=settings,
    )


def results_table(identification: Identification, *, main_method: str) -> pd.DataFrame:
    """The results table: one row per estimate time.

    Columns ``time_s``, then per subsystem (stem ``steer`` or ``wheel``): ``f0_<stem>_hz``,
    ``f0_<stem>_std_hz``, ``zeta_<stem>``, ``flags_<stem>`` from the main method, and
    ``f0_<stem>_<method>_hz`` for every method. A subsystem the log lacks has empty values
    and the flag ``no_signal``.
    """
    n = identification.time_s.size
    columns: dict[str, object] = {"time_s": identification.time_s}
    for name, stem in SHORT.items():
        sub = identification.subsystems.get(name)
        if sub is None:
            empty = np.full(n, np.nan)
            columns |= {f"f0_{stem}_hz": empty, f"f0_{stem}_std_hz": empty, f"zeta_{stem}": empty}
            columns[f"flags_{stem}"] = flag_names(np.full(n, int(Flag.NO_SIGNAL)))
            continue
        main = sub.tracks[main_method]
        columns[f"f0_{stem}_hz"] = main.f0_hz
        columns[f"f0_{stem}_std_hz"] = main.f0_std_hz
        columns[f"zeta_{stem}"] = main.zeta
        columns[f"flags_{stem}"] = flag_names(main.flags)
        for method, track in sub.tracks.items():
            columns[f"f0_{stem}_{method}_hz"] = track.f0_hz
    return pd.DataFrame(columns)
