"""A self-contained HTML report of a calibration: f0² against μ, the line, residuals."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots
from trfc.atomic import atomic_path
from trfc.friction.calibration import Calibration, SubsystemCalibration
from trfc.reports.html import LAYOUT


def write_calibration_report(calibration: Calibration, path: Path, *, force: bool = False) -> Path:
    """Render the calibration report to `path` (atomically; kept unless `force`)."""
    parts: list[str] = []
    rows: list[str] = []
    for k, (label, sub) in enumerate(
        (
            ("lateral (steering)", calibration.lateral),
            ("longitudinal (wheel)", calibration.longitudinal),
        )
    ):
        if sub is None:
            continue
        fig = figure(sub, label)
        parts.append(
            fig.to_html(
                full_html=False,
                include_plotlyjs=not parts,
                div_id=f"figure-{k}",
                config={"displaylogo": False},
            )
        )
        r2 = f"{sub.r_squared:.5f}" if sub.r_squared is not None else "exact (2 points)"
        rows.append(
            f"<tr><td>{html.escape(label)}</td><td>{sub.c:.5g} ± {sub.c_std:.2g}</td>"
            f"<td>{sub.d:.5g} ± {sub.d_std:.2g}</td><td>{r2}</td><td>{len(sub.points)}</td></tr>"
        )
        rows.extend(
            f"<tr class='point'><td>{html.escape(p.log)}</td><td colspan='2'>μ {p.mu:g} ({html.escape(p.mu_source)})</td>"
            f"<td>f0 {p.f0_hz:.4f} ± {p.f0_spread_hz:.4f} Hz</td><td>{p.windows} windows</td></tr>"
            for p in sub.points
        )
    warnings = "".join(f"<li>{html.escape(w)}</li>" for w in calibration.warnings)
    page = _PAGE.format(
        table="".join(rows),
        figures="\n".join(parts),
        warnings=f"<ul>{warnings}</ul>" if warnings else "",
    )
    with atomic_path(path, force=force) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return path


def figure(sub: SubsystemCalibration, label: str) -> go.Figure:
    """f0² [Hz²] against μ with each log's spread, the fitted line, and residuals."""
    mus = np.array([p.mu for p in sub.points])
    f2 = np.array([p.f0_hz**2 for p in sub.points])
    err = np.array([2 * p.f0_hz * p.f0_spread_hz for p in sub.points])
    fig = make_subplots(
        rows=2, cols=1, shared_xaxes=True, row_heights=[0.7, 0.3], vertical_spacing=0.08
    )
    fig.add_trace(
        go.Scatter(
            x=mus,
            y=f2,
            mode="markers",
            name="logs (median f0², bars: spread)",
            error_y={"type": "data", "array": err, "visible": True},
            text=[p.log for p in sub.points],
            marker={"size": 10},
        ),
        row=1,
        col=1,
    )
    grid = np.linspace(0.0, max(1.0, float(mus.max()) * 1.1), 50)
    fig.add_trace(
        go.Scatter(
            x=grid,
            y=sub.c * grid + sub.d,
            mode="lines",
            name=f"f0² = {sub.c:.4g} μ {'+' if sub.d >= 0 else '-'} {abs(sub.d):.4g}",
        ),
        row=1,
        col=1,
    )
    fig.add_trace(
        go.Scatter(
            x=mus,
            y=f2 - (sub.c * mus + sub.d),
            mode="markers",
            name="residual",
            marker={"size": 9},
            showlegend=False,
        ),
        row=2,
        col=1,
    )
    fig.update_yaxes(title_text="f0² [Hz²]", row=1, col=1)
    # scale the residuals against the points' spread, not against round-off (2-point fits)
    span = max(
        3 * float(err.max(initial=0.0)),
        1.2 * float(np.abs(f2 - (sub.c * mus + sub.d)).max()),
        1e-3 * float(f2.max()),
    )
    fig.update_yaxes(title_text="residual [Hz²]", range=[-span, span], row=2, col=1)
    fig.update_xaxes(title_text="μ [1]", row=2, col=1)
    fig.update_layout(title=f"{label}: f0² = c μ + d", **{**LAYOUT, "height": 520})
    return fig


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>trfc calibration</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 24px auto; max-width: 1100px; color: #222; }}
table {{ border-collapse: collapse; font-size: 0.9em; }} th, td {{ border: 1px solid #ccc; padding: 4px 8px; }}
tr.point td {{ color: #555; }}
</style></head>
<body>
<h1>trfc calibration: f0² [Hz²] = c μ + d</h1>
<table id="fit"><tr><th>estimate</th><th>c [Hz²]</th><th>d [Hz²]</th><th>R²</th><th>points</th></tr>{table}</table>
{warnings}
{figures}
</body>
</html>
"""
