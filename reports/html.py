"""A self-contained HTML report of an analysis folder: figures, segment table, provenance.

Reads only what `trfc analyze` wrote, through `reports.results.read_results`;
plotly.js is inlined once, so the file opens anywhere without a network.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots
from trfc.atomic import atomic_path
from trfc.defaults import COLOURS, METHOD_COLOURS, SUBSYSTEMS
from trfc.identification.windows import runs
from trfc.reports.columns import REFITTED, refitted_track
from trfc.reports.results import REPORT_FILE, read_results
from trfc.reports.spectra import Spectra
from trfc.reports.summary import InputSummary, Summary

LAYOUT = {"template": "plotly_white", "height": 420, "margin": {"l": 70, "r": 30, "t": 60, "b": 60}}


def load_folder(folder: Path) -> tuple[pd.DataFrame, Summary, dict[str, Spectra]]:
    """The results table, the summary and the spectra of an analysis folder (`read_results`).

    Raises:
        InputFileError: the folder does not hold `trfc analyze` results.
    """
    results = read_results(folder)
    return results.table, results.summary, results.spectra


def write_report(folder: Path, *, out: Path | None = None, force: bool = True) -> Path:
    """Render ``report.html`` (or `out`) for the analysis in `folder`."""
    table, summary, spectra = load_folder(folder)
    path = out or folder / REPORT_FILE
    with atomic_path(path, force=force) as tmp:
        tmp.write_text(render(table, summary, spectra), encoding="utf-8")
    return path


def render(table: pd.DataFrame, summary: Summary, spectra: dict[str, Spectra]) -> str:
    """The report as one HTML string."""
    figures = [mu_figure(table), f0_figure(table)]
    for name, spec in spectra.items():
        figures.append(frf_figure(spec, table, name))
        figures.append(waterfall_figure(spec, table, name))
    parts = []
    for k, fig in enumerate(figures):
        parts.append(
            fig.to_html(
                full_html=False,
                include_plotlyjs=k == 0,
                div_id=f"figure-{k}",
                config={"displaylogo": False, "responsive": True},
            )
        )
    title = f"trfc report: {summary.input.file}"
    return _PAGE.format(
        title=html.escape(title),
        header=html.escape(title),
        segments=segment_table(summary),
        figures="\n".join(f'<section class="figure">{p}</section>' for p in parts),
        provenance=provenance_table(summary),
    )


def mu_figure(table: pd.DataFrame) -> go.Figure:
    """μ over time: lateral, longitudinal, fused (both fusions), reference, ±1σ bands."""
    t = table["time_s"]
    fig = go.Figure()
    for column, label, colour in (
        ("mu_lateral", "lateral (steering)", COLOURS["lateral"]),
        ("mu_longitudinal", "longitudinal (wheel)", COLOURS["longitudinal"]),
        ("mu_fused", "fused", COLOURS["fused"]),
    ):
        std = table.get(f"{column}_std")
        if std is not None and np.isfinite(std).any():
            bx, by = _band(t.to_numpy(), table[column].to_numpy(), std.to_numpy())
            fig.add_trace(
                go.Scatter(
                    x=bx,
                    y=by,
                    fill="toself",
                    line={"width": 0},
                    fillcolor=_alpha(colour, 0.25),
                    name=f"{label} ±1σ",
                    hoverinfo="skip",
                )
            )
        fig.add_trace(
            go.Scatter(x=t, y=table[column], name=label, line={"color": colour, "width": 2})
        )
    if "mu_fused_paper" in table:
        fig.add_trace(
            go.Scatter(
                x=t,
                y=table["mu_fused_paper"],
                name="fused, eq. 26 (paper)",
                line={"color": COLOURS["fused_paper"], "width": 1.5, "dash": "dot"},
            )
        )
    if "mu_ref" in table:
        fig.add_trace(
            go.Scatter(
                x=t,
                y=table["mu_ref"],
                name="reference",
                line={"color": COLOURS["reference"], "dash": "dash", "shape": "hv"},
            )
        )
    fig.update_layout(
        title="Friction coefficient over time",
        xaxis_title="time [s]",
        yaxis_title="μ [1]",
        **LAYOUT,
    )
    fig.update_yaxes(range=[0, 1.3])
    return fig


def f0_figure(table: pd.DataFrame) -> go.Figure:
    """Natural frequency over time, per method, one panel per subsystem."""
    fig = make_subplots(
        rows=2,
        cols=1,
        shared_xaxes=True,
        subplot_titles=("steering", "in-wheel motor"),
        vertical_spacing=0.12,
    )
    for row, stem in enumerate(SUBSYSTEMS.values(), start=1):
        for method, colour in METHOD_COLOURS.items():
            column = f"f0_{stem}_{method}_hz"
            if column not in table or not np.isfinite(table[column]).any():
                continue
            fig.add_trace(
                go.Scatter(
                    x=table["time_s"],
                    y=table[column],
                    mode="lines",
                    name=method,
                    legendgroup=method,
                    showlegend=row == 1,
                    line={"color": colour, "width": 1.5},
                ),
                row=row,
                col=1,
            )
        if refitted_track(table, stem):
            fig.add_trace(
                go.Scatter(
                    x=table["time_s"],
                    y=table[f"f0_{stem}_hz"],
                    mode="lines",
                    name=REFITTED,
                    line={"color": "black", "width": 1.5, "dash": "dot"},
                ),
                row=row,
                col=1,
            )
        fig.update_yaxes(title_text="f0 [Hz]", row=row, col=1)
    fig.update_xaxes(title_text="time [s]", row=2, col=1)
    fig.update_layout(
        title="Natural frequency per method (gaps: refused windows, see flags)",
        **{**LAYOUT, "height": 560},
    )
    return fig


def frf_figure(spec: Spectra, table: pd.DataFrame, name: str) -> go.Figure:
    """|H1| and coherence of three windows (early, middle, late) with their identified f0."""
    rows = np.unique(np.linspace(0, spec.time_s.size - 1, 3).astype(int))
    fig = make_subplots(
        rows=2, cols=1, shared_xaxes=True, row_heights=[0.65, 0.35], vertical_spacing=0.08
    )
    stem = SUBSYSTEMS[name]
    palette = ("#1f77b4", "#d62728", "#2ca02c")
    f0_at = dict(
        zip(
            table["time_s"].round(6),
            table.get(f"f0_{stem}_hz", pd.Series(dtype=float)),
            strict=False,
        )
    )
    for colour, r in zip(palette, rows, strict=False):
        t = float(spec.time_s[r])
        label = f"window ending {t:.2f} s"
        fig.add_trace(
            go.Scatter(
                x=spec.frequency_hz, y=spec.magnitude[r], name=label, line={"color": colour}
            ),
            row=1,
            col=1,
        )
        fig.add_trace(
            go.Scatter(
                x=spec.frequency_hz,
                y=spec.coherence[r],
                name=f"γ², {label}",
                line={"color": colour, "dash": "dot"},
                showlegend=False,
            ),
            row=2,
            col=1,
        )
        f0 = f0_at.get(round(t, 6))
        if f0 is not None and np.isfinite(f0):
            fig.add_vline(
                x=float(f0), line={"color": colour, "dash": "dash", "width": 1}, row=1, col=1
            )
    fig.update_yaxes(title_text="|H1| [rad/s per A]", type="log", row=1, col=1)
    fig.update_yaxes(title_text="coherence γ² [1]", range=[0, 1.05], row=2, col=1)
    fig.update_xaxes(title_text="frequency [Hz]", row=2, col=1)
    title = f"{name}: frequency response of three windows (dashed: identified f0)"
    fig.update_layout(title=title, **{**LAYOUT, "height": 520})
    return fig


def waterfall_figure(spec: Spectra, table: pd.DataFrame, name: str) -> go.Figure:
    """|H1| over time and frequency (dB), with the f0 track on it."""
    stem = SUBSYSTEMS[name]
    magnitude_db = 20 * np.log10(np.maximum(spec.magnitude.T, 1e-12))
    fig = go.Figure(
        go.Heatmap(
            x=spec.time_s,
            y=spec.frequency_hz,
            z=magnitude_db,
            colorscale="Viridis",
            colorbar={"title": {"text": "|H1| [dB re 1 rad/s/A]"}},
            hovertemplate="t %{x:.2f} s<br>f %{y:.2f} Hz<br>%{z:.1f} dB<extra></extra>",
        )
    )
    column = f"f0_{stem}_hz"
    if column in table:
        fig.add_trace(
            go.Scatter(
                x=table["time_s"],
                y=table[column],
                mode="lines",
                name="identified f0",
                line={"color": "white", "width": 2},
            )
        )
    fig.update_layout(
        title=f"{name}: frequency response over time, identified f0 in white",
        xaxis_title="time [s] (window end)",
        yaxis_title="frequency [Hz]",
        **LAYOUT,
    )
    return fig


def segment_table(summary: Summary) -> str:
    """Per-segment μ statistics as an HTML table."""
    head = (
        "<tr><th>segment [s]</th><th>μ ref</th>"
        + "".join(
            f"<th>{label}<br>mean ± std</th><th>RMSE</th><th>converged after [s]</th>"
            for label in ("lateral", "longitudinal", "fused")
        )
        + "</tr>"
    )
    body = []
    for seg in summary.segments:
        cells = [f"{seg.start_s:.2f}-{seg.end_s:.2f}", _fmt(seg.mu_ref, 2)]
        for stats in (seg.lateral, seg.longitudinal, seg.fused):
            cells += [
                f"{_fmt(stats.mean, 3)} ± {_fmt(stats.std, 3)}",
                _fmt(stats.rmse, 3),
                _fmt(stats.convergence_s, 2),
            ]
        body.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    return f'<table id="segments">{head}{"".join(body)}</table>'


def identity_rows(log: InputSummary) -> list[tuple[str, str]]:
    """How the report's input can be recognised: its hash, the hash of what was read, or none.

    A file read whole has the SHA-256 of the file; a bag read in part (the chunks of other
    topics skipped, issue 16) has the SHA-256 of the byte ranges read (summary.json:
    ``input.partial_read``); a log made in memory has no file to hash.
    """
    if log.sha256:
        return [("input SHA-256", log.sha256)]
    partial = log.partial_read
    if partial:
        skipped = ", ".join(partial.get("skipped_topics") or ()) or "none"
        read = (
            f"{partial['sha256']} of the {len(partial['ranges'])} byte ranges read "
            f"({partial['bytes_read']:,} of {partial['file_size']:,} bytes; "
            "summary.json: input.partial_read)"
        )
        return [
            ("input SHA-256", "- (the file was read in part, not hashed whole)"),
            ("partial-read SHA-256", read),
            ("topics not read", skipped),
        ]
    if log.format == "memory":
        return [("input SHA-256", "- (a log made in memory, no file)")]
    return [("input SHA-256", "- (not recorded)")]


def provenance_table(summary: Summary) -> str:
    """Input, tool, calibration and settings as an HTML table."""
    cal = summary.calibration
    rows = [
        ("input file", summary.input.file),
        *identity_rows(summary.input),
        ("duration [s]", f"{summary.input.duration_s:.3f}"),
        ("tool", summary.tool),
        ("f0 method", summary.main_method),
        ("calibration", cal.source),
    ]
    for key, entry in (("lateral", cal.lateral), ("longitudinal", cal.longitudinal)):
        if entry:
            rows.append((f"{key} calibration", f"f0² = {entry.c:.4g} Hz² · μ + {entry.d:.4g} Hz²"))
    fusion = summary.fusion
    rows.append(("fusion", f"{fusion.method}, τ0 = {fusion.tau0_s} s"))
    rows.extend(
        (
            name,
            (
                f"{sub.input} → {sub.output}; band {sub.band_hz[0]:g}-{sub.band_hz[1]:g} Hz, "
                f"{sub.window_s:g} s windows every {sub.hop_s:g} s at {sub.rate_hz:g} Hz"
            ),
        )
        for name, sub in summary.subsystems.items()
    )
    rows.extend(("warning", w) for w in summary.input.warnings)
    cells = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows
    )
    return f'<table id="provenance">{cells}</table>'


def _band(
    t: np.ndarray, mid: np.ndarray, std: np.ndarray
) -> tuple[list[float | None], list[float | None]]:
    """Closed ±1σ polygons, one per run of valid estimates, separated by None.

    A single fill between an upper and a lower line would bridge the gaps between runs.
    """
    xs: list[float | None] = []
    ys: list[float | None] = []
    for lo, hi in runs(np.isfinite(mid) & np.isfinite(std)):
        tt, m, s = t[lo:hi], mid[lo:hi], std[lo:hi]
        xs += [*tt.tolist(), *tt[::-1].tolist(), None]
        ys += [*(m + s).tolist(), *(m - s)[::-1].tolist(), None]
    return xs, ys


def _fmt(value: object, digits: int) -> str:
    return f"{value:.{digits}f}" if isinstance(value, int | float) and np.isfinite(value) else "-"


def _alpha(hex_colour: str, alpha: float) -> str:
    r, g, b = (int(hex_colour[i : i + 2], 16) for i in (1, 3, 5))
    return f"rgba({r},{g},{b},{alpha})"


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 24px auto; max-width: 1200px; color: #222; }}
h1 {{ font-size: 1.5em; }} h2 {{ font-size: 1.2em; margin-top: 2em; }}
table {{ border-collapse: collapse; margin: 8px 0 16px; font-size: 0.9em; }}
th, td {{ border: 1px solid #ccc; padding: 4px 8px; text-align: right; }}
#provenance th, #provenance td {{ text-align: left; }}
section.figure {{ margin: 12px 0 24px; }}
</style>
</head>
<body>
<h1>{header}</h1>
<h2>Friction per segment</h2>
{segments}
<h2>Figures</h2>
{figures}
<h2>Settings and provenance</h2>
{provenance}
</body>
</html>
"""
