"""Short text summaries of results for the terminal."""

from __future__ import annotations

from typing import cast

from trfc.friction.calibration import Calibration
from trfc.pipeline.analyze import Analysis


def calibration_lines(cal: Calibration) -> list[str]:
    """Points and fitted lines of a calibration, for the terminal."""
    lines = []
    for label, sub in (("lateral", cal.lateral), ("longitudinal", cal.longitudinal)):
        if sub is None:
            continue
        r2 = f", R² {sub.r_squared:.4f}" if sub.r_squared is not None else ""
        lines.append(
            f"  {label}: f0² = {sub.c:.4g} (± {sub.c_std:.2g}) Hz² · μ "
            f"{'+' if sub.d >= 0 else '-'} {abs(sub.d):.4g} (± {sub.d_std:.2g}) Hz²{r2}"
        )
        lines.extend(
            f"    {p.log}: μ {p.mu:g} ({p.mu_source}), f0 {p.f0_hz:.4f} ± "
            f"{p.f0_spread_hz:.4f} Hz over {p.windows} windows"
            for p in sub.points
        )
    return lines


def analysis_lines(analysis: Analysis) -> list[str]:
    """Short text summary of an analysis for the terminal."""
    ident = analysis.identification
    header = (
        f"  {ident.time_s.size} estimate times, f0 by {analysis.settings.method}, "
        f"calibration: {analysis.settings.calibration.source}, "
        f"fusion: {analysis.settings.fusion.method}"
    )
    lines = [header]
    for name, sub in ident.subsystems.items():
        valid = sub.tracks[analysis.settings.method].valid
        lines.append(
            f"  {name:<8} {valid.mean():.0%} of windows valid, {sub.settings.window_s:g} s "
            f"windows ({sub.sources['input']} → {sub.sources['output']})"
        )
    for name, reason in ident.missing.items():
        lines.append(f"  {name:<8} not identified: {reason}")
    lines.append(
        "  segment           μ ref   lateral       longitudinal  fused"
        "         (steady mean, convergence [s])"
    )
    for seg in analysis.segments:
        ref = f"{seg['mu_ref']:.2f}" if seg["mu_ref"] is not None else "  - "
        cells = []
        for key in ("lateral", "longitudinal", "fused"):
            stats = cast("dict[str, float | None]", seg[key])
            mean = stats["mean"]
            conv = stats.get("convergence_s")
            text = f"{mean:.3f}" if mean is not None else "  -  "
            text += f" ({conv:.2f})" if conv is not None else ""
            cells.append(f"{text:<13}")
        lines.append(
            (
                f"  {seg['start_s']:6.2f}-{seg['end_s']:6.2f} s  {ref:>5}   " + " ".join(cells)
            ).rstrip()
        )
    return lines
