"""Per-window spectra, signals, fitted models and gate values, for the report and the dashboard.

Two Parquet files per subsystem:

``spectra_<subsystem>.parquet``
    A row per kept window (long logs keep `MAX_ROWS` evenly spaced ones): ``time_s``,
    ``window`` (its row in the results table) and list columns over the band's bins,
    ``magnitude`` [rad/s per A], ``phase_rad`` and ``coherence``; then the window's signals
    on the analysis clock, ``current_a`` [A] and ``speed`` [rad/s], and the same after the
    continuous-time fit's prefilter F(s) = ωc³ / (s + ωc)³ (record mean removed first),
    ``current_prefiltered_a`` and ``speed_prefiltered``. Schema metadata: ``frequency_hz``
    (bin frequencies [Hz]), ``rate_hz`` (the clock of the signals), ``welch_segments``.

``windows_<subsystem>.parquet``
    A row per estimate time (every window): ``time_s``; what the shared validity gates
    compared (``input_std_a``, ``yaw_rate_max``, ``speed_mean_mps``, ``acceleration_mps2``);
    and per method ``<m>_f0_hz``, ``<m>_f0_std_hz``, ``<m>_zeta``, ``<m>_quality``,
    ``<m>_flags`` (`Flag` bits) and the fitted model's coefficients ``<m>_num_<k>``,
    ``<m>_den_<k>`` (see `TransferModel`) with ``<m>_cov_a1a1``, ``<m>_cov_a1a0``,
    ``<m>_cov_a0a0`` for continuous models. Schema metadata ``trfc``: the thresholds each
    gate used and each model's domain and rate.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray
from trfc.atomic import atomic_path
from trfc.errors import InputFileError
from trfc.identification.ct import regression_frames
from trfc.identification.identify import SubsystemIdentification
from trfc.identification.modes import MIN_INPUT_SHARE, TransferModel
from trfc.identification.spectral import KEPT_WINDOWS
from trfc.identification.windows import make_windows
from trfc.pipeline.analyze import Analysis
from trfc.reports.arrow_table import arrow_array
from trfc.reports.row_groups import COMPRESSION, write_pieces

MAX_ROWS = KEPT_WINDOWS
"""Windows kept per subsystem in the spectra file (what identification keeps)."""
TRACES = ("current_a", "speed", "current_prefiltered_a", "speed_prefiltered")
"""Signal columns of the spectra file."""
GATES = ("input_std_a", "yaw_rate_max", "speed_mean_mps", "acceleration_mps2")
"""Gate columns of the windows file."""
_COV = ("cov_a1a1", "cov_a1a0", "cov_a0a0")

Float32 = NDArray[np.float32]
Float64 = NDArray[np.float64]


@dataclass(frozen=True)
class Spectra:
    """What a spectra file holds."""

    subsystem: str
    """``steering`` or ``wheel``."""
    frequency_hz: Float64
    """Bin frequencies [Hz]."""
    time_s: Float64
    """Estimate time of each row [s]."""
    magnitude: Float32
    """|H1|, shape (rows, bins) [rad/s per A]."""
    phase_rad: Float32
    """Phase of H1 [rad]."""
    coherence: Float32
    """γ² [1]."""
    window: NDArray[np.int64] | None = None
    """Row of each spectrum in the results table (None in files of older versions)."""
    traces: dict[str, Float32] | None = None
    """The windows' signals (`TRACES`), each shape (rows, samples) [A, rad/s]."""
    rate_hz: float = math.nan
    """Sample rate of `traces` [Hz]."""
    welch_segments: int = 0
    """Welch segments averaged per window (0: unknown)."""


@dataclass(frozen=True)
class Thresholds:
    """What the validity gates compared the window values with."""

    excitation_a: float
    """LOW_EXCITATION below this input standard deviation [A]."""
    max_yaw_rate: float
    """NOT_STRAIGHT above this |yaw rate| [rad/s]."""
    min_speed_mps: float
    """SPEED_NOT_STEADY below this mean speed [m/s]."""
    max_acceleration_mps2: float
    """SPEED_NOT_STEADY above this |acceleration| [m/s²]."""
    min_coherence: float
    """LOW_COHERENCE below this band-mean γ² (spectral) [1]."""
    min_input_share: float
    """POOR_FIT below this input share (ct, arx) [1]."""
    band_hz: tuple[float, float]
    """NO_MODE outside this band [Hz]."""


@dataclass(frozen=True)
class MethodWindows:
    """One method's per-window values."""

    f0_hz: Float64
    """Natural frequency [Hz] (NaN where refused)."""
    f0_std_hz: Float64
    """Its standard uncertainty [Hz]."""
    zeta: Float64
    """Damping ratio [1]."""
    quality: Float64
    """Input share (ct, arx) or band-mean coherence (spectral) [1]."""
    flags: NDArray[np.int64]
    """`Flag` bits."""
    model: TransferModel | None
    """The fitted model per window."""


@dataclass(frozen=True)
class WindowTable:
    """What a windows file holds: every window's gate values and every method's fit."""

    subsystem: str
    """``steering`` or ``wheel``."""
    time_s: Float64
    """Estimate times [s]."""
    gates: dict[str, Float64]
    """`GATES` columns (NaN where the log lacks the gating signal)."""
    methods: dict[str, MethodWindows]
    """Per method."""
    thresholds: Thresholds
    """What the gates compared with."""


def write_spectra(
    analysis: Analysis, out_dir: Path, subsystems: Collection[str] | None = None
) -> list[Path]:
    """Write the spectra and windows files of each identified subsystem (of `subsystems`)."""
    written = []
    times = analysis.identification.time_s
    chosen = {
        name: sub
        for name, sub in analysis.identification.subsystems.items()
        if subsystems is None or name in subsystems
    }
    for name, sub in chosen.items():
        spectra = sub.spectra
        if spectra is None or spectra.h1.shape[0] == 0:
            continue
        keep = np.unique(
            np.linspace(0, spectra.h1.shape[0] - 1, min(MAX_ROWS, spectra.h1.shape[0])).astype(int)
        )
        h1 = spectra.h1[keep]
        rows = spectra.window_index[keep]
        columns = {
            "time_s": arrow_array(times[rows].astype(np.float64)),
            "window": arrow_array(rows.astype(np.int64)),
            "magnitude": _lists(np.abs(h1)),
            "phase_rad": _lists(np.angle(h1)),
            "coherence": _lists(spectra.coherence[keep]),
        }
        columns |= {k: _lists(v) for k, v in _traces(sub, times, rows).items()}
        meta = {
            "frequency_hz": json.dumps([round(float(f), 6) for f in spectra.frequency_hz]),
            "subsystem": name,
            "rate_hz": repr(sub.settings.rate_hz),
            "welch_segments": str(sub.settings.welch_segments),
        }
        table = _table(columns).replace_schema_metadata(meta)
        path = out_dir / f"spectra_{name}.parquet"
        with atomic_path(path, force=True) as tmp:
            pq.write_table(table, tmp, compression=COMPRESSION)
        written.append(path)
    for name, sub in chosen.items():
        path = out_dir / f"windows_{name}.parquet"
        with atomic_path(path, force=True) as tmp:
            write_pieces(tmp, times.size, partial(_window_table, sub, times))
        written.append(path)
    return written


def _traces(
    sub: SubsystemIdentification, times: Float64, rows: NDArray[np.int64]
) -> dict[str, Float64]:
    """The windows `rows` of the signals on the analysis clock, raw and prefiltered."""
    s = sub.settings
    windows = make_windows(
        times[rows],
        clock_start_s=sub.clock_start_s,
        rate_hz=s.rate_hz,
        n_samples=sub.current.size,
        window_s=s.window_s,
    )
    # [-sFy, -Fy, sFu, Fu, 1, s²Fy] of these windows only (not of the whole record)
    start = windows.start_index[windows.covered]
    columns = regression_frames(sub.current, sub.speed, s, start, windows.length)
    signals = (
        windows.frame(np.asarray(sub.current, dtype=np.float64)),
        windows.frame(np.asarray(sub.speed, dtype=np.float64)),
        columns[:, :, 3],
        -columns[:, :, 1],
    )
    out = {}
    for key, framed_covered in zip(TRACES, signals, strict=True):
        framed = np.full((rows.size, windows.length), np.nan)
        framed[windows.covered] = framed_covered
        out[key] = framed
    return out


def _window_table(sub: SubsystemIdentification, times: Float64, lo: int, hi: int) -> pa.Table:
    """Rows ``lo:hi`` of the windows file (`write_pieces` writes it a row group at a time)."""
    part = slice(lo, hi)
    nan = np.full(hi - lo, np.nan)
    gates = sub.gates
    columns: dict[str, Any] = {"time_s": times[part]}
    if gates is not None:
        for key in GATES:
            value = getattr(gates, key)
            columns[key] = nan if value is None else value[part]
    models: dict[str, dict[str, Any]] = {}
    for method, track in sub.tracks.items():
        columns |= {
            f"{method}_f0_hz": track.f0_hz[part],
            f"{method}_f0_std_hz": track.f0_std_hz[part],
            f"{method}_zeta": track.zeta[part],
            f"{method}_quality": track.quality[part],
            f"{method}_flags": track.flags[part],
        }
        model = track.model
        if model is None:
            continue
        models[method] = {"domain": model.domain, "rate_hz": model.rate_hz}
        for k in range(model.numerator.shape[1]):
            columns[f"{method}_num_{k}"] = model.numerator[part, k]
        for k in range(1, model.denominator.shape[1]):
            columns[f"{method}_den_{k}"] = model.denominator[part, k]
        if model.denominator_cov is not None:
            cov = model.denominator_cov
            for key, (i, j) in zip(_COV, ((0, 0), (0, 1), (1, 1)), strict=True):
                columns[f"{method}_{key}"] = cov[part, i, j]
    s = sub.settings
    meta = {
        "subsystem": sub.settings.name,
        "models": models,
        "thresholds": {
            "excitation_a": gates.excitation_threshold_a if gates else s.min_excitation_a,
            "max_yaw_rate": s.max_yaw_rate,
            "min_speed_mps": s.min_speed_mps,
            "max_acceleration_mps2": s.max_acceleration_mps2,
            "min_coherence": s.min_coherence,
            "min_input_share": MIN_INPUT_SHARE,
            "band_hz": list(s.band_hz),
        },
    }
    table = _table({k: arrow_array(np.asarray(v)) for k, v in columns.items()})
    return table.replace_schema_metadata({"trfc": json.dumps(meta, allow_nan=True)})


def _table(columns: dict[str, pa.Array]) -> pa.Table:
    """``pa.table(columns)`` (which would import pandas: `arrow_table`)."""
    return pa.Table.from_arrays(list(columns.values()), names=list(columns))


def _lists(values: Float64) -> pa.Array:
    """Rows of equal length as a list column of float32."""
    rows = np.asarray(values, dtype=np.float32)
    offsets = np.arange(rows.shape[0] + 1, dtype=np.int32) * rows.shape[1]
    return pa.ListArray.from_arrays(arrow_array(offsets), arrow_array(rows.ravel()))


def _stack(table: pa.Table, column: str) -> Float32:
    """A list column of equal-length rows as a 2D array (NaN kept)."""
    values = table.column(column).combine_chunks()
    flat = values.flatten().to_numpy(zero_copy_only=False)
    return np.asarray(flat, dtype=np.float32).reshape(len(values), -1)


def read_spectra(path: Path) -> Spectra:
    """Read a file written by `write_spectra`."""
    table = pq.read_table(path)
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    names = set(table.column_names)
    return Spectra(
        subsystem=meta.get("subsystem", path.stem.removeprefix("spectra_")),
        frequency_hz=np.array(json.loads(meta["frequency_hz"]), dtype=np.float64),
        time_s=table.column("time_s").to_numpy(),
        magnitude=_stack(table, "magnitude"),
        phase_rad=_stack(table, "phase_rad"),
        coherence=_stack(table, "coherence"),
        window=table.column("window").to_numpy() if "window" in names else None,
        traces={k: _stack(table, k) for k in TRACES} if set(TRACES) <= names else None,
        rate_hz=float(meta.get("rate_hz", "nan")),
        welch_segments=int(meta.get("welch_segments", "0")),
    )


def read_windows(path: Path) -> WindowTable:
    """Read a file written by `write_spectra` (``windows_<subsystem>.parquet``).

    Raises:
        InputFileError: the file lacks the trfc metadata (not written by trfc analyze).
    """
    table = pq.read_table(path)
    raw = (table.schema.metadata or {}).get(b"trfc")
    if raw is None:
        raise InputFileError(f"{path}: no trfc metadata; rerun trfc analyze to rewrite it")
    meta = json.loads(raw)
    names = set(table.column_names)

    def col(name: str) -> Float64:
        return np.asarray(table.column(name).to_numpy(), dtype=np.float64)

    n = table.num_rows
    methods = {}
    for method in [c.removesuffix("_flags") for c in table.column_names if c.endswith("_flags")]:
        spec = meta["models"].get(method)
        model = None
        if spec is not None:
            num = [col(c) for c in _numbered(names, f"{method}_num_")]
            den = [np.ones(n), *(col(c) for c in _numbered(names, f"{method}_den_"))]
            cov = None
            if f"{method}_cov_a0a0" in names:
                c11, c10, c00 = (col(f"{method}_{k}") for k in _COV)
                cov = np.stack([np.stack([c11, c10], 1), np.stack([c10, c00], 1)], 1)
            model = TransferModel(
                spec["domain"],
                np.column_stack(num),
                np.column_stack(den),
                rate_hz=spec["rate_hz"],
                denominator_cov=cov,
            )
        methods[method] = MethodWindows(
            f0_hz=col(f"{method}_f0_hz"),
            f0_std_hz=col(f"{method}_f0_std_hz"),
            zeta=col(f"{method}_zeta"),
            quality=col(f"{method}_quality"),
            flags=np.asarray(table.column(f"{method}_flags").to_numpy(), dtype=np.int64),
            model=model,
        )
    th = meta["thresholds"]
    return WindowTable(
        subsystem=meta["subsystem"],
        time_s=col("time_s"),
        gates={k: col(k) if k in names else np.full(n, np.nan) for k in GATES},
        methods=methods,
        thresholds=Thresholds(
            excitation_a=float(th["excitation_a"]),
            max_yaw_rate=float(th["max_yaw_rate"]),
            min_speed_mps=float(th["min_speed_mps"]),
            max_acceleration_mps2=float(th["max_acceleration_mps2"]),
            min_coherence=float(th["min_coherence"]),
            min_input_share=float(th["min_input_share"]),
            band_hz=(float(th["band_hz"][0]), float(th["band_hz"][1])),
        ),
    )


def _numbered(names: set[str], prefix: str) -> list[str]:
    """Columns ``<prefix>0``, ``<prefix>1``, ... in order of their number."""
    found = [n for n in names if n.startswith(prefix) and n[len(prefix) :].isdigit()]
    return sorted(found, key=lambda n: int(n[len(prefix) :]))
