"""`trfc analyze`: a log in; natural frequencies, μ and fused μ per estimate time out.

The table has one row per estimate time (the end of each window: estimates are causal). For
each subsystem it carries the f0 of the method chosen to feed μ (`trfc.defaults.DEFAULT_METHOD`,
picked by benchmarks/bench_identify.py) and, beside it, every method's f0; then μ per
subsystem through the calibration, and the fused μ.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
from trfc.defaults import DEFAULT_METHOD, DEFAULT_METHODS, SUBSYSTEMS
from trfc.errors import LogFormatError, TrfcError, UsageError
from trfc.friction.calibration import PAPER_DEFAULT, Calibration, check_calibration
from trfc.friction.estimate import FrictionEstimates, friction
from trfc.friction.evaluation import Segment, convergence_time, segments, steady_stats
from trfc.friction.fusion import FusionSettings
from trfc.identification import overlap
from trfc.identification.identify import ALL_METHODS, Identification, identify
from trfc.identification.modes import Flag, flag_names
from trfc.identification.overlap import Ahead
from trfc.identification.settings import STEERING, WHEEL, SubsystemSettings
from trfc.identification.spectral import SpectralChunk
from trfc.parsers.channels import ChannelMap
from trfc.parsers.clock_blocks import Clocked, NotStreamable
from trfc.parsers.heap import release
from trfc.parsers.mcap_ahead import in_calling_thread
from trfc.parsers.registry import read_log
from trfc.parsers.series import LogData
from trfc.pipeline.blocks import Streaming, read_clocked

if TYPE_CHECKING:
    import pandas as pd

ResultColumns: TypeAlias = dict[str, np.ndarray | list[str]]
"""The results table as columns: float64 arrays and lists of text, all one row per estimate."""


@dataclass(frozen=True)
class AnalysisSettings:
    """What `analyze_log` does."""

    steering: SubsystemSettings = STEERING
    """Steering identification settings."""
    wheel: SubsystemSettings = WHEEL
    """In-wheel-motor identification settings."""
    method: str = DEFAULT_METHOD
    """Method whose f0 goes into the main columns."""
    methods: tuple[str, ...] = DEFAULT_METHODS
    """Methods run (the main one always among them)."""
    options: dict[str, str | None] = field(default_factory=dict)
    """Reader options (time_column, time_unit)."""
    calibration: Calibration = PAPER_DEFAULT
    """f0² = c μ + d per subsystem."""
    fusion: FusionSettings = field(default_factory=FusionSettings)
    """How lateral and longitudinal μ are fused."""


@dataclass(frozen=True)
class Analysis:
    """The result of analysing one log."""

    log: LogData
    """What was read; its warnings also hold what the sanity gates refused (`sanity`,
    `agreement`), so that every report of warnings shows them."""
    input_sha256: str | None
    """SHA-256 of the log file (None for a log made in memory, or when only part of the file
    was read: see `input_identity`)."""
    identification: Identification
    """Natural frequencies per subsystem and method."""
    columns: ResultColumns
    """The results table's columns (see `results_columns`), as the files are written from."""
    friction: FrictionEstimates
    """μ per subsystem and fused."""
    segments: list[dict[str, object]]
    """Per-segment statistics against mu_ref (one whole-log segment without it)."""
    settings: AnalysisSettings
    """Settings used."""

    @cached_property
    def table(self) -> pd.DataFrame:
        """One row per estimate time (see `results_columns`), made on first use.

        pandas is not imported by an analysis that only writes its files (issue 16, target 5).
        """
        return table_of(self.columns)


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def input_identity(analysis: Analysis) -> dict[str, dict[str, Any]]:
    """Entries of summary.json's "input" for a log read in part (none for a whole read).

    ``partial_read.sha256`` is the SHA-256 of the bytes at ``ranges`` ([start, end) byte
    offsets, merged when adjacent), concatenated in the order listed, which is the order they
    were read: the MCAP magic, the chunks holding the channels used (of a chunk that also
    holds a camera frame or the like after them: its header, the message indexes of the
    channels used and its data up to their last message), the metadata records, and
    everything from the summary section to the end of the file. ``data_section_crc32`` is
    the CRC the writer recorded for the whole data section (not checked: that would read
    the skipped bytes); ``partly_read_chunks`` counts the chunks read in part, whose own CRC
    could not be checked either. A chunk with frames amid the needed messages is
    decompressed whole and checked against its CRC (``picked_chunks``); only its header and
    message indexes are in ``ranges``, and ``picked_sha256`` is the SHA-256 of the message
    records used from such chunks, decompressed and joined in file order: the compressed
    frames (``picked_bytes``) are decompressed but not hashed.
    """
    partial = analysis.log.partial_read
    if partial is None:
        return {}
    return {
        "partial_read": {
            "sha256": partial.sha256,
            "covers": "SHA-256 of the bytes in ranges, concatenated in the order listed",
            "ranges": [list(r) for r in partial.ranges],
            "bytes_read": partial.bytes_read,
            "file_size": partial.file_size,
            "data_section_crc32": partial.data_section_crc,
            "skipped_topics": list(partial.skipped_topics),
            "partly_read_chunks": partial.partly_read_chunks,
            "picked_chunks": partial.picked_chunks,
            "picked_bytes": partial.picked_bytes,
            "picked_sha256": partial.picked_sha256 or None,
        }
    }


def analyze_log(
    log: LogData | Path | str,
    *,
    channel_map: ChannelMap | None = None,
    settings: AnalysisSettings | None = None,
    on_step: Callable[[str], None] | None = None,
    threads: int | None = None,
    streaming: Streaming | None = None,
) -> Analysis:
    """Identify both subsystems of `log` (a file, or a log already read), estimate μ, tabulate.

    `channel_map` and the reader options of `settings` apply when `log` is a file. `threads`
    is what `identify` runs side by side on (default: one per core), with the file's SHA-256
    computed meanwhile on a thread of its own (and a long CSV log parsed on as many, see
    `streaming`); 1 does everything in the calling thread, for
    a caller that runs many analyses side by side (`trfc batch`'s workers). The results do
    not depend on it. `streaming` says which logs are read block by block (`pipeline.blocks`:
    a long CSV log, whose raw signals are then never whole in memory).

    Raises:
        UsageError: the main method is not among the methods run.
        LogFormatError: the log has neither subsystem's signals.
        (and whatever reading the log raises)
    """
    settings = settings or AnalysisSettings()
    methods = tuple(dict.fromkeys((settings.method, *settings.methods)))
    if settings.method not in ALL_METHODS:
        raise UsageError(f"unknown method {settings.method!r}; use one of {', '.join(ALL_METHODS)}")
    check_calibration(settings.calibration)  # one built in code is checked as a loaded one is
    if on_step:
        on_step("reading")
    clocked: dict[str, Clocked] | None = None
    ahead: dict[str, list[SpectralChunk]] = {}
    if isinstance(log, LogData):
        data, path = log, None
    else:
        path = Path(log)
        # threads=1: not even the MCAP reader's worker thread (`mcap_ahead`)
        with in_calling_thread() if threads == 1 else contextlib.nullcontext():
            data, clocked, ahead = _read(
                path, channel_map, settings, streaming or Streaming(), threads
            )
        release()  # what reading freed, before identification (issue 16, target 4)
    whole = path is not None and data.partial_read is None
    hashed = path if whole else None
    with ThreadPoolExecutor(max_workers=1) as pool:  # hashlib and reads release the GIL
        digest = pool.submit(file_sha256, hashed) if hashed and threads != 1 else None
        identification = identify(
            data,
            subsystems=(settings.steering, settings.wheel),
            methods=methods,
            on_step=on_step,
            workers=threads,
            clocked=clocked,
            ahead=ahead if "spectral" in methods else None,
        )
        input_sha256 = digest.result() if digest is not None else None
    if hashed is not None and digest is None:
        input_sha256 = file_sha256(hashed)
    if not identification.subsystems:
        reasons = "; ".join(f"{k}: {v}" for k, v in identification.missing.items())
        found = ", ".join(data.signals) or "none"
        raise LogFormatError(
            f"{data.name}: no subsystem can be identified ({reasons}); signals found: {found}. "
            "Map them with --channels (see trfc inspect)"
        )
    release()  # what identification freed, before the table
    mu = friction(
        identification, settings.calibration, method=settings.method, fusion=settings.fusion
    )
    noticed = (*identification.warnings, *mu.warnings)  # the sanity gates' refusals
    if noticed:
        data = dataclasses.replace(data, warnings=(*data.warnings, *noticed))
    mu_ref = reference_at(data, identification.time_s)
    columns = results_columns(identification, main_method=settings.method, mu=mu, mu_ref=mu_ref)
    return Analysis(
        log=data,
        input_sha256=input_sha256,
        identification=identification,
        columns=columns,
        friction=mu,
        segments=segment_summary(identification, mu, mu_ref),
        settings=settings,
    )


def _read(
    path: Path,
    channel_map: ChannelMap | None,
    settings: AnalysisSettings,
    streaming: Streaming,
    threads: int | None = None,
) -> tuple[LogData, dict[str, Clocked] | None, dict[str, list[SpectralChunk]]]:
    """The log, and when read block by block (a long log) its analysis clocks.

    Within `overlap.overlapped` (and unless `threads` is 1) a thread meanwhile makes the
    spectral method's window chunks as each clock fills (`overlap.Ahead`), returned last.
    """
    if streaming.applies(path, channel_map):
        ahead = Ahead(settings.steering.hop_s) if threads != 1 and overlap.wanted() else None
        try:
            with ahead.running() if ahead else contextlib.nullcontext():
                data, clocked = read_clocked(
                    path,
                    subsystems=(settings.steering, settings.wheel),
                    channel_map=channel_map,
                    time_column=settings.options.get("time_column"),
                    time_unit=settings.options.get("time_unit"),
                    streaming=streaming,
                    workers=threads,
                    on_clock=ahead.offer if ahead else None,
                )
            return data, clocked, ahead.spectral() if ahead else {}
        except (NotStreamable, TrfcError):  # e.g. the latency search refusing the first rows
            pass  # read in one pass, which says what is wrong with the log (if anything)
    return read_log(path, channel_map=channel_map, **settings.options), None, {}


def reference_at(log: LogData, time_s: np.ndarray) -> np.ndarray | None:
    """The log's mu_ref at each estimate time (the last value logged before it), if any."""
    ref = log.signals.get("mu_ref")
    if ref is None or ref.values.size == 0:
        return None
    k = np.searchsorted(ref.time_s, time_s, side="right") - 1
    out = np.where(k >= 0, ref.values[np.clip(k, 0, None)], np.nan)
    return np.asarray(out, dtype=np.float64)


ESTIMATORS = ("lateral", "longitudinal", "fused", "fused_paper")
"""`FrictionEstimates` attributes summarised per segment."""


def segment_summary(
    identification: Identification, mu: FrictionEstimates, mu_ref: np.ndarray | None
) -> list[dict[str, object]]:
    """μ statistics per constant-mu_ref segment: steady mean, std, RMSE, convergence time.

    Steady means after one steering window plus 1 s; without mu_ref the whole log is one
    segment and only means and spreads are given.
    """
    t = identification.time_s
    if t.size == 0:
        return []
    steering = identification.subsystems.get("steering")
    settle = (steering.settings.window_s if steering else 0.5) + 1.0
    if mu_ref is None:
        parts = [Segment(float(t[0]), float(t[-1]), math.nan)]
    else:
        parts = segments(t, mu_ref)
    out: list[dict[str, object]] = []
    for seg in parts:
        row: dict[str, object] = {"start_s": seg.start_s, "end_s": seg.end_s}
        row["mu_ref"] = None if math.isnan(seg.mu) else seg.mu
        for label in ESTIMATORS:
            stats = steady_stats(t, getattr(mu, label), seg, settle_s=settle)
            if math.isnan(seg.mu):
                stats.pop("rmse")
            else:
                conv = convergence_time(t, getattr(mu, label), seg)
                stats["convergence_s"] = None if math.isnan(conv) else conv
            row[label] = stats
        out.append(row)
    return out


def results_table(
    identification: Identification,
    *,
    main_method: str,
    mu: FrictionEstimates,
    mu_ref: np.ndarray | None,
) -> pd.DataFrame:
    """The results table (`results_columns`) as a DataFrame."""
    return table_of(results_columns(identification, main_method=main_method, mu=mu, mu_ref=mu_ref))


def table_of(columns: ResultColumns) -> pd.DataFrame:
    """The DataFrame of the results `columns` (text columns of pandas' ``str`` dtype)."""
    import pandas as pd  # noqa: PLC0415 - 0.3-0.4 s of start-up: only where a table is asked for

    return pd.DataFrame(columns)


def results_columns(
    identification: Identification,
    *,
    main_method: str,
    mu: FrictionEstimates,
    mu_ref: np.ndarray | None,
) -> ResultColumns:
    """The results table's columns: one row per estimate time.

    Columns ``time_s``, then per subsystem (stem ``steer`` or ``wheel``): ``f0_<stem>_hz``,
    ``f0_<stem>_std_hz``, ``zeta_<stem>``, ``flags_<stem>`` from the main method (for the
    steering, as μ_lateral used it: refitted after detected steps), and
    ``f0_<stem>_<method>_hz`` for every method's sliding windows. A subsystem the log
    lacks has empty values and the flag ``no_signal``. Then ``mu_lateral``,
    ``mu_longitudinal``, ``mu_fused`` with ``_std`` uncertainties and flags, ``fusion``
    (what the fused value was made of), ``mu_fused_paper`` and ``mu_fused_adaptive`` (both
    fusions), and ``mu_ref`` if logged.
    """
    n = identification.time_s.size
    columns: ResultColumns = {"time_s": identification.time_s}
    for name, stem in SUBSYSTEMS.items():
        sub = identification.subsystems.get(name)
        if sub is None:
            empty = np.full(n, np.nan)
            columns |= {f"f0_{stem}_hz": empty, f"f0_{stem}_std_hz": empty, f"zeta_{stem}": empty}
            columns[f"flags_{stem}"] = flag_names(np.full(n, int(Flag.NO_SIGNAL)))
            continue
        main = sub.tracks[main_method]
        if name == "steering" and mu.steering_track is not None:
            main = mu.steering_track  # what μ_lateral came from: refitted after steps
        columns[f"f0_{stem}_hz"] = main.f0_hz
        columns[f"f0_{stem}_std_hz"] = main.f0_std_hz
        columns[f"zeta_{stem}"] = main.zeta
        columns[f"flags_{stem}"] = flag_names(main.flags)
        for method, track in sub.tracks.items():
            columns[f"f0_{stem}_{method}_hz"] = track.f0_hz
    columns |= {
        "mu_lateral": mu.lateral,
        "mu_lateral_std": mu.lateral_std,
        "flags_lateral": flag_names(mu.lateral_flags),
        "mu_longitudinal": mu.longitudinal,
        "mu_longitudinal_std": mu.longitudinal_std,
        "flags_longitudinal": flag_names(mu.longitudinal_flags),
        "mu_fused": mu.fused,
        "mu_fused_std": mu.fused_std,
        "fusion": mu.fusion_mode,
        "mu_fused_paper": mu.fused_paper,
        "mu_fused_adaptive": mu.fused_adaptive,
    }
    if mu_ref is not None:
        columns["mu_ref"] = mu_ref
    return columns
