"""The dashboard's text: header, the window's values, its validity checks, the summary.

Pure functions from the results (`trfc.viewer.folder.Results`) to Markdown.
"""

from __future__ import annotations

import math

from trfc.identification.modes import Flag
from trfc.viewer.charts import STEMS
from trfc.viewer.folder import Results
from trfc.viewer.window import gates, other_flags, spectrum_row, zeta_std


def _num(value: float, digits: int = 3) -> str:
    return f"{value:.{digits}g}" if math.isfinite(value) else "-"


def header_markdown(results: Results) -> str:
    """File, duration and main method."""
    s = results.summary
    return (
        f"**trfc** · `{s['input']['file']}` · {s['input']['duration_s']:.1f} s · "
        f"μ from f0 by `{s.get('main_method')}`"
    )


def window_markdown(results: Results, index: int) -> str:
    """The window's time, μ, and f0 and ζ with uncertainties per subsystem and method."""
    t = results.table
    time_s = float(t["time_s"].iloc[index])
    lines = [f"**window ending {time_s:.2f} s** ({index + 1} of {len(t)})", ""]
    mus = []
    for label, column in (
        ("fused", "mu_fused"),
        ("lateral", "mu_lateral"),
        ("longitudinal", "mu_longitudinal"),
        ("ref", "mu_ref"),
    ):
        if column in t:
            value = float(t[column].iloc[index])
            std = float(t[f"{column}_std"].iloc[index]) if f"{column}_std" in t else math.nan
            mus.append(
                f"{label} {_num(value)}"
                + (f" ± {_num(std, 2)}" if math.isfinite(std) and math.isfinite(value) else "")
            )
    lines += ["μ: " + " · ".join(mus), ""]
    main = str(results.summary.get("main_method", "ct"))
    for name, windows in results.windows.items():
        spec = results.spectra.get(name)
        shown = ""
        if spec is not None:
            row = spectrum_row(spec, time_s)
            if abs(float(spec.time_s[row]) - time_s) > 1e-9:  # noqa: PLR2004
                shown = f" (spectrum and signals: nearest stored window, {spec.time_s[row]:.2f} s)"
        lines += [
            f"**{name}**{shown}",
            "",
            "| method | f0 [Hz] | ζ [1] | flags |",
            "|---|---|---|---|",
        ]
        for method, track in windows.methods.items():
            f0, sd = float(track.f0_hz[index]), float(track.f0_std_hz[index])
            zeta, zsd = float(track.zeta[index]), zeta_std(track.model, index)
            flags = results_flags(int(track.flags[index]))
            name_md = f"**{method}**" if method == main else method
            f0_text = f"{f0:.3f} ± {sd:.3f}" if math.isfinite(f0) else "refused"
            zeta_text = (
                (f"{zeta:.3f} ± {zsd:.3f}" if math.isfinite(zsd) else f"{zeta:.3f}")
                if math.isfinite(zeta)
                else "-"
            )
            lines.append(f"| {name_md} | {f0_text} | {zeta_text} | {flags or 'valid'} |")
        lines.append("")
    if not results.windows:
        for name, stem in STEMS.items():
            if f"f0_{stem}_hz" in t:
                v = float(t[f"f0_{stem}_hz"].iloc[index])
                lines.append(
                    f"- f0 {name}: {_num(v, 4)} Hz ({t[f'flags_{stem}'].iloc[index] or 'valid'})"
                )
    return "\n".join(lines)


def results_flags(bits: int) -> str:
    """Flag bits as names joined by ``|``."""
    return "|".join((f.name or "").lower() for f in Flag if bits & f)


def diagnostics_markdown(results: Results, name: str, index: int) -> str:
    """The window's validity checks of the main method: value, rule, and the verdict."""
    windows = results.windows.get(name)
    if windows is None:
        return ""
    main = str(results.summary.get("main_method", "ct"))
    method = main if main in windows.methods else next(iter(windows.methods))
    lines = [f"**{name} checks** ({method})", "", "| check | value | rule | |", "|---|---|---|---|"]
    for gate in gates(windows, index, method):
        verdict = f"✗ {gate.flag}" if gate.raised else "✓"
        lines.append(f"| {gate.what} | {_num(gate.value)} | {gate.threshold} | {verdict} |")
    extra = other_flags(windows, index, method)
    if extra:
        lines += ["", *(f"- ✗ {e}" for e in extra)]
    others = [m for m in windows.methods if m != method]
    verdicts = []
    for m in others:
        failed = [
            g
            for g in gates(windows, index, m)
            if g.raised and g.flag in ("poor_fit", "low_coherence", "no_mode")
        ]
        text = ", ".join(f"{g.what} {_num(g.value)} vs {g.threshold}" for g in failed)
        verdicts.append(
            f"{m}: {text or ('valid' if int(windows.methods[m].flags[index]) == 0 else 'refused')}"
        )
    if verdicts:
        lines += ["", "other methods: " + "; ".join(verdicts)]
    return "\n".join(lines)


def summary_markdown(results: Results) -> str:
    """Per-segment μ, the calibration, provenance."""
    s = results.summary
    lines = [
        "| segment [s] | μ ref | lateral | longitudinal | fused | fused converged [s] |",
        "|---|---|---|---|---|---|",
    ]
    for seg in s.get("segments", []):
        m = {
            key: f"{seg[key]['mean']:.3f}" if seg[key].get("mean") is not None else "-"
            for key in ("lateral", "longitudinal", "fused")
        }
        conv = seg["fused"].get("convergence_s")
        ref = seg.get("mu_ref")
        lines.append(
            f"| {seg['start_s']:.2f}-{seg['end_s']:.2f} | {ref if ref is not None else '-'} | {m['lateral']} "
            f"| {m['longitudinal']} | {m['fused']} | {f'{conv:.2f}' if conv is not None else '-'} |"
        )
    cal = s.get("calibration", {})
    lines += ["", f"**calibration:** {cal.get('source', '')}"]
    for key in ("lateral", "longitudinal"):
        entry = cal.get(key)
        if entry:
            lines.append(
                f"- {key}: f0² = {entry['c']:.4g} Hz² · μ + {entry['d']:.4g} Hz² ({len(entry.get('points') or [])} logs)"
            )
    lines += [
        "",
        f"**input:** `{s['input']['file']}`, SHA-256 `{(s['input']['sha256'] or '-')[:16]}…`, {s['tool']}",
    ]
    return "\n".join(lines)
