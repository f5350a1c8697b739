"""summary.json as typed data: what an analysis used and found, besides the results table.

`Summary.from_analysis` builds it, `to_json` gives the plain data written to summary.json
(sorted keys, so a rerun is byte-identical), `from_json` reads it back. The report and the
dashboard read attributes, never string keys (docs/contracts.md lists the fields).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from trfc.errors import LogFormatError
from trfc.friction.calibration import CalibrationPoint, SubsystemCalibration
from trfc.identification.identify import SubsystemIdentification
from trfc.pipeline.analyze import ESTIMATORS, Analysis, input_identity
from trfc.reports.columns import column_doc
from trfc.version import __version__

CALIBRATION_MODEL = "f0² [Hz²] = c μ + d"


@dataclass(frozen=True)
class EstimateStats:
    """One estimator over one segment, after it settled."""

    mean: float | None
    """Steady mean [1] (None without a valid estimate)."""
    std: float | None
    """Steady standard deviation [1]."""
    valid_fraction: float
    """Share of the segment's steady estimate times with a value [1]."""
    rmse: float | None = None
    """Root-mean-square error against mu_ref [1] (None without mu_ref)."""
    convergence_s: float | None = None
    """Time from the segment's start until within 0.1 of mu_ref for good [s]."""


@dataclass(frozen=True)
class SegmentSummary:
    """A span of constant mu_ref (the whole log without one)."""

    start_s: float
    """First estimate time of the segment [s]."""
    end_s: float
    """Last estimate time of the segment [s]."""
    mu_ref: float | None
    """Reference friction of the segment [1] (None without mu_ref)."""
    lateral: EstimateStats
    """The steering (lateral) μ."""
    longitudinal: EstimateStats
    """The in-wheel-motor (longitudinal) μ."""
    fused: EstimateStats
    """The fused μ (the fusion chosen)."""
    fused_paper: EstimateStats
    """The fused μ by eq. 26."""


@dataclass(frozen=True)
class InputSummary:
    """The log analysed."""

    file: str
    """File name (or the name of a log made in memory)."""
    sha256: str | None
    """SHA-256 of the file (None for a log made in memory)."""
    format: str
    """``mcap``, ``csv`` or ``memory``."""
    duration_s: float
    """First to last sample of any source [s]."""
    warnings: tuple[str, ...]
    """What the reader noticed and salvaged."""
    partial_read: dict[str, Any] | None = None
    """For a bag read in part, what was read and its hash (`pipeline.analyze.input_identity`)."""


@dataclass(frozen=True)
class MethodSummary:
    """One method's track over the whole log."""

    valid_fraction: float | None
    """Share of estimate times with an f0 [1]."""
    f0_median_hz: float | None
    """Median of its valid f0 [Hz]."""


@dataclass(frozen=True)
class GapSummary:
    """An interval without samples in one signal."""

    signal: str
    """Canonical name."""
    start_s: float
    """Last sample before the gap [s]."""
    end_s: float
    """First sample after the gap [s]."""


@dataclass(frozen=True)
class SubsystemSummary:
    """How one subsystem was identified."""

    input: str
    """Where the current came from (topic and field, or column)."""
    output: str
    """Where the speed came from."""
    band_hz: tuple[float, float]
    """Search band [Hz]."""
    rate_hz: float
    """Analysis clock [Hz]."""
    window_s: float
    """Window length [s]."""
    hop_s: float
    """Time between estimates [s]."""
    arx_order: int | None
    """ARX order used (None when ARX did not run)."""
    gaps: tuple[GapSummary, ...]
    """Gaps in its signals."""
    methods: dict[str, MethodSummary]
    """Per method run."""


@dataclass(frozen=True)
class FusionSummary:
    """How lateral and longitudinal μ were fused."""

    method: str
    """``adaptive`` or ``paper``."""
    tau0_s: float
    """Eq. 26's time constant [s]."""
    lateral_restart_s: float
    """Delay of the lateral refit after a step [s] (0: off)."""
    steps_detected_s: tuple[float, ...]
    """Onsets of the friction steps found in the wheel estimate [s]."""


@dataclass(frozen=True)
class CalibrationSummary:
    """The calibration μ came from."""

    source: str
    """Its file, or the name of a built-in one."""
    lateral: SubsystemCalibration | None
    """Steering line f0² = c μ + d."""
    longitudinal: SubsystemCalibration | None
    """In-wheel-motor line."""


@dataclass(frozen=True)
class Summary:
    """Everything summary.json holds."""

    tool: str
    """``trfc <version>`` that wrote it."""
    input: InputSummary
    """The log."""
    main_method: str
    """The method whose f0 feeds μ."""
    calibration: CalibrationSummary
    """The calibration used."""
    fusion: FusionSummary
    """The fusion used."""
    segments: tuple[SegmentSummary, ...]
    """μ statistics per constant-mu_ref segment."""
    subsystems: dict[str, SubsystemSummary]
    """Identified subsystems by name."""
    missing: dict[str, str]
    """Subsystems not identified, with the reason."""
    columns: dict[str, str]
    """Each results column and what it holds, with its unit."""

    @classmethod
    def from_analysis(cls, analysis: Analysis) -> Summary:
        """The summary of `analysis`."""
        settings = analysis.settings
        return cls(
            tool=f"trfc {__version__}",
            input=InputSummary(
                file=analysis.log.name,
                sha256=analysis.input_sha256,
                format=analysis.log.format,
                duration_s=analysis.log.duration_s,
                warnings=tuple(analysis.log.warnings),
                partial_read=input_identity(analysis).get("partial_read"),  # issue 16
            ),
            main_method=settings.method,
            calibration=CalibrationSummary(
                source=settings.calibration.source,
                lateral=settings.calibration.lateral,
                longitudinal=settings.calibration.longitudinal,
            ),
            fusion=FusionSummary(
                method=settings.fusion.method,
                tau0_s=settings.fusion.tau0_s,
                lateral_restart_s=settings.fusion.restart_s,
                steps_detected_s=tuple(float(t) for t in analysis.friction.steps_s),
            ),
            segments=tuple(_segment(row) for row in analysis.segments),
            subsystems={
                name: _subsystem(sub) for name, sub in analysis.identification.subsystems.items()
            },
            missing=dict(analysis.identification.missing),
            columns={str(c): column_doc(str(c)) for c in analysis.columns},
        )

    def to_json(self) -> dict[str, Any]:
        """Plain data for summary.json."""
        data = asdict(self)
        if data["input"]["partial_read"] is None:  # a file read whole: its sha256 says it
            del data["input"]["partial_read"]
        cal = data["calibration"]
        for key in ("lateral", "longitudinal"):
            if cal[key] is not None:
                cal[key]["model"] = CALIBRATION_MODEL
        if cal["longitudinal"] is None:
            del cal["longitudinal"]
        for seg in data["segments"]:
            if seg["mu_ref"] is None:  # nothing to compare with: no error, no convergence
                for label in ESTIMATORS:
                    del seg[label]["rmse"], seg[label]["convergence_s"]
        return data

    @classmethod
    def from_json(cls, raw: Any, *, source: str) -> Summary:  # noqa: ANN401 - parsed JSON
        """Read what `to_json` wrote.

        Raises:
            LogFormatError: `raw` is not a summary of this version's layout.
        """
        try:
            cal = raw["calibration"]
            return cls(
                tool=str(raw["tool"]),
                input=InputSummary(**{**raw["input"], "warnings": tuple(raw["input"]["warnings"])}),
                main_method=str(raw["main_method"]),
                calibration=CalibrationSummary(
                    source=str(cal["source"]),
                    lateral=_line(cal.get("lateral")),
                    longitudinal=_line(cal.get("longitudinal")),
                ),
                fusion=FusionSummary(
                    **{
                        **raw["fusion"],
                        "steps_detected_s": tuple(raw["fusion"]["steps_detected_s"]),
                    }
                ),
                segments=tuple(
                    SegmentSummary(
                        **{
                            **seg,
                            **{label: EstimateStats(**seg[label]) for label in ESTIMATORS},
                        }
                    )
                    for seg in raw["segments"]
                ),
                subsystems={
                    name: SubsystemSummary(
                        **{
                            **sub,
                            "band_hz": tuple(sub["band_hz"]),
                            "gaps": tuple(GapSummary(**g) for g in sub["gaps"]),
                            "methods": {m: MethodSummary(**v) for m, v in sub["methods"].items()},
                        }
                    )
                    for name, sub in raw["subsystems"].items()
                },
                missing=dict(raw["missing"]),
                columns=dict(raw["columns"]),
            )
        except (KeyError, TypeError, AttributeError) as err:
            raise LogFormatError(
                f"{source}: not a summary.json this trfc reads ({type(err).__name__}: {err}); "
                "rerun trfc analyze"
            ) from err


def _line(raw: dict[str, Any] | None) -> SubsystemCalibration | None:
    if raw is None:
        return None
    fields = {k: v for k, v in raw.items() if k != "model"}
    fields["points"] = tuple(CalibrationPoint(**p) for p in fields.get("points", ()))
    return SubsystemCalibration(**fields)


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _segment(row: dict[str, Any]) -> SegmentSummary:
    return SegmentSummary(
        start_s=row["start_s"],
        end_s=row["end_s"],
        mu_ref=row["mu_ref"],
        **{label: EstimateStats(**row[label]) for label in ESTIMATORS},
    )


def _subsystem(sub: SubsystemIdentification) -> SubsystemSummary:
    s = sub.settings
    methods = {}
    for method, track in sub.tracks.items():
        valid = track.valid
        methods[method] = MethodSummary(
            valid_fraction=_num(float(valid.mean()) if valid.size else math.nan),
            f0_median_hz=_num(float(np.median(track.f0_hz[valid])) if valid.any() else math.nan),
        )
    return SubsystemSummary(
        input=sub.sources["input"],
        output=sub.sources["output"],
        band_hz=s.band_hz,
        rate_hz=s.rate_hz,
        window_s=s.window_s,
        hop_s=s.hop_s,
        arx_order=sub.arx_order,
        gaps=tuple(GapSummary(g.signal, g.start_s, g.end_s) for g in sub.gaps),
        methods=methods,
    )
