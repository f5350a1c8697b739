"""The fleet report ``OUT/fleet.html``: μ per log and surface, f0² against the calibration, failures.

Made from the fleet table alone; one self-contained file (plotly.js inlined once), like
report.html, so it opens anywhere without a network.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots
from trfc.atomic import atomic_path
from trfc.defaults import COLOURS
from trfc.friction.calibration import Calibration, SubsystemCalibration
from trfc.reports.html import LAYOUT

SURFACE_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
NO_SURFACE = "surface not known"


def write_fleet_report(table: pd.DataFrame, calibration: Calibration, path: Path) -> Path:
    """Render the fleet report of `table` (`trfc.reports.fleet.fleet_table`) to `path`."""
    with atomic_path(path, force=True) as tmp:
        tmp.write_text(render(table, calibration), encoding="utf-8")
    return path


def render(table: pd.DataFrame, calibration: Calibration) -> str:
    """The fleet report as one HTML string."""
    ok = table[table["status"] == "ok"].copy()
    ok["surface_label"] = ok["surface"].fillna(NO_SURFACE).astype(str)
    ok["label"] = [
        f"{Path(log).name} · {int(seg)}" if n > 1 else Path(log).name
        for log, seg, n in zip(
            ok["log"], ok["segment"], ok.groupby("log")["segment"].transform("size"), strict=True
        )
    ]
    ok = ok.sort_values(["surface_label", "log", "segment"], kind="stable")
    colours = {
        s: SURFACE_COLOURS[k % len(SURFACE_COLOURS)]
        for k, s in enumerate(sorted(ok["surface_label"].unique()))
    }
    figures = [mu_per_log_figure(ok, colours), mu_per_surface_figure(ok, colours)]
    figures.append(calibration_figure(ok, calibration))
    parts = [
        fig.to_html(
            full_html=False,
            include_plotlyjs=k == 0,
            div_id=f"figure-{k}",
            config={"displaylogo": False, "responsive": True},
        )
        for k, fig in enumerate(figures)
    ]
    return _PAGE.format(
        summary=summary_table(table),
        figures="\n".join(f'<section class="figure">{p}</section>' for p in parts),
        failures=failures_table(table),
    )


def mu_per_log_figure(ok: pd.DataFrame, colours: dict[str, str]) -> go.Figure:
    """Steady fused μ (± std) of each log and segment, coloured by surface; lateral, longitudinal."""
    fig = go.Figure()
    for surface, rows in ok.groupby("surface_label", sort=True):
        fig.add_trace(
            go.Scatter(
                x=rows["label"],
                y=rows["mu_fused_mean"],
                error_y={"type": "data", "array": rows["mu_fused_std"], "visible": True},
                mode="markers",
                name=f"fused: {surface}",
                marker={"size": 10, "color": colours[str(surface)]},
                customdata=rows["log"],
                hovertemplate="%{customdata}<br>fused μ %{y:.3f}<extra></extra>",
            )
        )
    for column, label, symbol in (
        ("mu_lateral_mean", "lateral (steering)", "circle-open"),
        ("mu_longitudinal_mean", "longitudinal (wheel)", "diamond-open"),
    ):
        fig.add_trace(
            go.Scatter(
                x=ok["label"],
                y=ok[column],
                mode="markers",
                name=label,
                marker={"size": 8, "symbol": symbol, "color": COLOURS[label.split()[0]]},
            )
        )
    if ok["mu_ref"].notna().any():
        fig.add_trace(
            go.Scatter(
                x=ok["label"],
                y=ok["mu_ref"],
                mode="markers",
                name="reference (mu_ref)",
                marker={"size": 12, "symbol": "line-ew-open", "color": COLOURS["reference"]},
            )
        )
    fig.update_layout(
        title="Steady μ per log and segment (fused ± std, coloured by surface)",
        xaxis_title="log · segment",
        yaxis_title="μ [1]",
        **{**LAYOUT, "height": 480},
    )
    fig.update_yaxes(range=[0, 1.3])
    return fig


def mu_per_surface_figure(ok: pd.DataFrame, colours: dict[str, str]) -> go.Figure:
    """Distribution of the steady fused μ over the logs of each surface."""
    fig = go.Figure()
    for surface, rows in ok.groupby("surface_label", sort=True):
        fig.add_trace(
            go.Box(
                y=rows["mu_fused_mean"],
                name=str(surface),
                boxpoints="all",
                jitter=0.3,
                marker={"color": colours[str(surface)]},
                text=rows["label"],
            )
        )
    fig.update_layout(
        title="Steady fused μ per surface (one point per log and segment)",
        xaxis_title="surface",
        yaxis_title="μ [1]",
        showlegend=False,
        **LAYOUT,
    )
    fig.update_yaxes(range=[0, 1.3])
    return fig


def calibration_figure(ok: pd.DataFrame, calibration: Calibration) -> go.Figure:
    """f0² of every log and segment against μ, with the calibration line f0² = c μ + d.

    μ is the segment's reference where the log has one (filled markers), else the steady
    fused estimate (open markers): off the line, the two subsystems disagree.
    """
    fig = make_subplots(
        rows=1,
        cols=2,
        subplot_titles=("steering (lateral)", "in-wheel motor (longitudinal)"),
        horizontal_spacing=0.1,
    )
    has_ref = ok["mu_ref"].notna()
    mu = ok["mu_ref"].where(has_ref, ok["mu_fused_mean"])
    for col, (stem, sub) in enumerate(
        (("steer", calibration.lateral), ("wheel", calibration.longitudinal)), start=1
    ):
        f2 = ok[f"f0_{stem}_hz"] ** 2
        for known, name, symbol in (
            (True, "μ = mu_ref", "circle"),
            (False, "μ = fused estimate", "circle-open"),
        ):
            pick = (has_ref == known) & f2.notna() & mu.notna()
            fig.add_trace(
                go.Scatter(
                    x=mu[pick],
                    y=f2[pick],
                    mode="markers",
                    name=name,
                    legendgroup=name,
                    showlegend=col == 1,
                    marker={"size": 9, "symbol": symbol, "color": "#1f77b4"},
                    text=ok["label"][pick],
                    hovertemplate="%{text}<br>μ %{x:.3f}<br>f0² %{y:.3f} Hz²<extra></extra>",
                ),
                row=1,
                col=col,
            )
        if sub is not None:
            _line(fig, sub, float(np.nanmax([1.0, *mu.dropna()])), col=col)
        fig.update_xaxes(title_text="μ [1]", row=1, col=col)
        fig.update_yaxes(title_text="f0² [Hz²]", row=1, col=col)
    fig.update_layout(
        title=f"f0² against the calibration line ({calibration.source})",
        **{**LAYOUT, "height": 480},
    )
    return fig


def _line(fig: go.Figure, sub: SubsystemCalibration, mu_max: float, *, col: int) -> None:
    grid = np.linspace(0.0, 1.1 * mu_max, 50)
    fig.add_trace(
        go.Scatter(
            x=grid,
            y=sub.c * grid + sub.d,
            mode="lines",
            name=f"f0² = {sub.c:.4g} μ {'+' if sub.d >= 0 else '-'} {abs(sub.d):.4g}",
            line={"color": "#444444"},
        ),
        row=1,
        col=col,
    )


def summary_table(table: pd.DataFrame) -> str:
    """Counts of logs, failures, segments and surfaces; versions and settings hashes."""
    logs = table.drop_duplicates("log")
    ok = table[table["status"] == "ok"]
    rows = [
        ("logs", str(len(logs))),
        ("analyzed", str(int((logs["status"] == "ok").sum()))),
        ("failed", str(int((logs["status"] == "failed").sum()))),
        ("friction segments", str(len(ok))),
        ("surfaces", ", ".join(sorted(ok["surface"].dropna().astype(str).unique())) or "-"),
        ("vehicles", ", ".join(sorted(ok["vehicle"].dropna().astype(str).unique())) or "-"),
        ("trfc", ", ".join(sorted(table["trfc_version"].dropna().unique()))),
        ("settings hash", ", ".join(sorted(table["settings_hash"].dropna().unique()))),
    ]
    cells = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
    return f'<table id="summary">{cells}</table>'


def failures_table(table: pd.DataFrame) -> str:
    """The failed logs with their one-line errors (a sentence when there are none)."""
    failed = table[table["status"] == "failed"]
    if failed.empty:
        return '<p id="failures">No log failed.</p>'
    body = "".join(
        f"<tr><td>{html.escape(str(log))}</td><td>{html.escape(str(err))}</td></tr>"
        for log, err in zip(failed["log"], failed["error"], strict=True)
    )
    return f'<table id="failures"><tr><th>log</th><th>error</th></tr>{body}</table>'


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>trfc fleet report</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 24px auto; max-width: 1200px; color: #222; }}
h1 {{ font-size: 1.5em; }} h2 {{ font-size: 1.2em; margin-top: 2em; }}
table {{ border-collapse: collapse; margin: 8px 0 16px; font-size: 0.9em; }}
th, td {{ border: 1px solid #ccc; padding: 4px 8px; text-align: left; }}
section.figure {{ margin: 12px 0 24px; }}
</style>
</head>
<body>
<h1>trfc fleet report</h1>
{summary}
<h2>Figures</h2>
{figures}
<h2>Failed logs</h2>
{failures}
</body>
</html>
"""
