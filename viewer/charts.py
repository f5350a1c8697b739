"""The dashboard's charts as data: pure functions from the results to uPlot data and series.

Each function returns a `Chart`; the dashboard draws it once and, when the selection moves,
sends only a new `Chart.data` built by the same function (same series: no chart rebuild).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from trfc.defaults import METHOD_COLOURS
from trfc.reports.columns import REFITTED, refitted_track
from trfc.reports.spectra import Spectra
from trfc.viewer.folder import Results
from trfc.viewer.window import h1_band, model_response
from viser import uplot

FloatArray = NDArray[np.float64]

CHART_COLUMNS = 480
"""Bins of the time charts: about the pixel columns of their plot area (the panel is 540 px).
Each bin is drawn as its lowest and highest value, so no peak between samples is lost."""
CALIBRATION_POINTS = 1500
"""This log's windows drawn on the calibration chart, evenly spread (a cloud: more add nothing)."""
MODEL_POINTS = 160
"""Log-spaced frequencies at which the fitted models are drawn, besides the bins."""
COLOURS = {
    "lateral": "#1f77b4",
    "longitudinal": "#ff7f0e",
    "fused": "#2ca02c",
    "paper": "#9467bd",
    "ref": "#444444",
    "compare": "#d62728",
    "cursor": "#000000",
    "measured": "#222222",
    "raw": "#9a9a9a",
}
PHASE_RANGE_DEG = (-225.0, 225.0)
"""The phase axis' span [°]: a little beyond ±180° so that the ±180 tick labels are not cut
by the plot's edge."""
PHASE_STEPS_DEG = (45.0, 90.0, 180.0)
"""Tick steps of the phase axis [°]: uPlot's default 1-2-5 steps leave a short chart only
the 0 tick of ±180°."""
STEMS = {"steering": "steer", "wheel": "wheel"}
FREQUENCY_SYNC = "frequency"
"""uPlot cursor-sync key of a subsystem's three frequency charts (suffixed by its name)."""


@dataclass(frozen=True)
class Chart:
    """One uPlot chart: data, series and the configuration that never changes."""

    data: tuple[FloatArray, ...]
    """x, then one array per series."""
    series: tuple[uplot.Series, ...]
    """x first."""
    title: str
    """Title, with units."""
    scales: dict[str, uplot.Scale] = field(default_factory=dict)
    """Scales by key."""
    axes: tuple[uplot.Axis, ...] = ()
    """Axes (x first)."""
    bands: tuple[uplot.Band, ...] = ()
    """Filled bands between series."""
    sync: str | None = None
    """Cursor-sync key: charts sharing it follow one cursor."""


def line(label: str, colour: str, *, width: float = 1.5, **extra: Any) -> uplot.Series:  # noqa: ANN401 - uPlot options
    """A line series."""
    series = uplot.Series(label=label, stroke=colour, width=width, spanGaps=False)
    series.update(extra)  # type: ignore[typeddict-item]
    return series


def dots(label: str, colour: str, size: float) -> uplot.Series:
    """A series drawn as points only."""
    return uplot.Series(
        label=label,
        stroke=colour,
        width=0,
        points=uplot.Series_Points(show=True, size=size, fill=colour),
    )


def thin(n: int, count: int) -> NDArray[np.int64]:
    """At most `count` evenly spread rows of `n`."""
    return np.unique(np.linspace(0, n - 1, min(n, count)).astype(np.int64))


@dataclass(frozen=True)
class Columns:
    """The rows of the results table in at most `CHART_COLUMNS` bins of consecutive rows.

    A series is drawn with two points per bin, its lowest and its highest value, at the
    bin's first and last time (a min-max envelope: a spike of one window still shows);
    a table short enough is drawn row by row.
    """

    starts: NDArray[np.int64]
    """First row of each bin."""
    n: int
    """Rows of the table."""

    @classmethod
    def of(cls, n: int, columns: int = CHART_COLUMNS) -> Columns:
        """Bins of `n` rows (one row each when `n` ≤ 2 `columns`)."""
        if n <= 2 * columns:
            return cls(np.arange(n, dtype=np.int64), n)
        return cls(np.unique(np.linspace(0, n, columns, endpoint=False).astype(np.int64)), n)

    @property
    def enveloped(self) -> bool:
        """True if bins hold more than one row."""
        return self.starts.size < self.n

    def times(self, time_s: FloatArray) -> FloatArray:
        """The drawn points' times: each bin's first and last (the rows' own if unbinned)."""
        if not self.enveloped:
            return time_s
        ends = np.append(self.starts[1:], self.n) - 1
        return np.stack([time_s[self.starts], time_s[ends]], axis=1).ravel()

    def values(self, values: FloatArray) -> FloatArray:
        """The bins' lowest and highest finite value (NaN if it has none)."""
        if not self.enveloped:
            return values
        with np.errstate(invalid="ignore"):
            low = np.fmin.reduceat(values, self.starts)
            high = np.fmax.reduceat(values, self.starts)
        return np.stack([low, high], axis=1).ravel()

    def cursor(self, index: int, values: FloatArray) -> FloatArray:
        """NaN except at the drawn point of row `index`'s bin, where it is `values[index]`."""
        size = self.starts.size * (2 if self.enveloped else 1)
        out = np.full(size, np.nan)
        k = int(np.searchsorted(self.starts, index, side="right")) - 1
        out[2 * k if self.enveloped else k] = values[index]
        return out


def _column(table: pd.DataFrame, name: str) -> FloatArray:
    return np.asarray(table[name].to_numpy(dtype=float), dtype=np.float64)


def time_scale(time_s: FloatArray) -> uplot.Scale:
    """The time axis of the charts over time: from the log's start (0 s) to its last window.

    (uPlot's own range would start at the first window's end, with no 0 tick.)
    """
    finite = time_s[np.isfinite(time_s)]
    end = float(finite.max()) if finite.size else 1.0
    return uplot.Scale(time=False, range=(0.0, max(end, 1e-6)))


def mu_chart(results: Results, rows: Columns, index: int, compare: Results | None) -> Chart:
    """μ over time: per subsystem, fused, eq. 26, reference, a compared folder, the selection."""
    t = results.table
    all_times = _column(t, "time_s")
    data = [rows.times(all_times)]
    series = [uplot.Series(label="time [s]")]
    for column, label, colour in (
        ("mu_lateral", "lateral", COLOURS["lateral"]),
        ("mu_longitudinal", "longitudinal", COLOURS["longitudinal"]),
        ("mu_fused", "fused", COLOURS["fused"]),
        ("mu_fused_paper", "fused eq. 26", COLOURS["paper"]),
    ):
        if column in t:
            data.append(rows.values(_column(t, column)))
            series.append(line(label, colour))
    if "mu_ref" in t:
        data.append(rows.values(_column(t, "mu_ref")))
        series.append(line("reference", COLOURS["ref"], dash=(6, 4)))
    other = np.full(all_times.size, np.nan)
    if compare is not None and "mu_fused" in compare.table:
        c = compare.table
        other = np.interp(
            all_times, _column(c, "time_s"), _column(c, "mu_fused"), left=np.nan, right=np.nan
        )
    data.append(rows.values(np.asarray(other, dtype=np.float64)))
    series.append(line("compare: fused", COLOURS["compare"], dash=(2, 3)))
    data.append(mu_cursor(results, rows, index))
    series.append(dots("selected window", COLOURS["cursor"], 10))
    return Chart(
        tuple(data),
        tuple(series),
        "μ [1] against time [s]",
        scales={"x": time_scale(all_times), "y": uplot.Scale(range=(0.0, 1.3))},
        axes=(uplot.Axis(label="time [s]"), uplot.Axis(label="μ [1]")),
    )


def f0_chart(results: Results, name: str, rows: Columns, index: int) -> Chart | None:
    """f0 of subsystem `name` over time per method, refused windows as dots, the selection."""
    t, stem = results.table, STEMS[name]
    methods = [m for m in METHOD_COLOURS if f"f0_{stem}_{m}_hz" in t]
    if not methods or f"f0_{stem}_hz" not in t:
        return None
    data = [rows.times(_column(t, "time_s"))]
    series = [uplot.Series(label="time [s]")]
    for m in methods:
        data.append(rows.values(_column(t, f"f0_{stem}_{m}_hz")))
        series.append(line(m, METHOD_COLOURS[m]))
    main = _column(t, f"f0_{stem}_hz")
    if refitted_track(t, stem):
        data.append(rows.values(main))
        series.append(line(REFITTED, "#000000", dash=(4, 4)))
    finite = main[np.isfinite(main)]
    floor = float(finite.min()) * 0.95 if finite.size else 0.0
    refused = t[f"flags_{stem}"].fillna("").astype(str).to_numpy() != ""
    data.append(rows.values(np.where(refused, floor, np.nan)))  # a bin with one refused: a dot
    series.append(dots("refused", "#999999", 3))
    data.append(f0_cursor(results, name, rows, index))
    series.append(dots("selected", COLOURS["cursor"], 10))
    values = np.concatenate([d[np.isfinite(d)] for d in data[1:-2]])
    lo, hi = (float(values.min()) * 0.9, float(values.max()) * 1.1) if values.size else (0.0, 1.0)
    return Chart(
        tuple(data),
        tuple(series),
        f"{name} f0 [Hz] against time [s] (dots: refused windows)",
        scales={"x": time_scale(_column(t, "time_s")), "y": uplot.Scale(range=(lo, hi))},
        axes=(uplot.Axis(label="time [s]"), uplot.Axis(label="f0 [Hz]")),
    )


def mu_cursor(results: Results, rows: Columns, index: int) -> FloatArray:
    """The last series of `mu_chart` alone: the selected window's fused μ."""
    t = results.table
    fused = _column(t, "mu_fused") if "mu_fused" in t else np.full(len(t), np.nan)
    return rows.cursor(index, fused)


def f0_cursor(results: Results, name: str, rows: Columns, index: int) -> FloatArray:
    """The last series of `f0_chart` alone: the selected window's f0."""
    return rows.cursor(index, _column(results.table, f"f0_{STEMS[name]}_hz"))


def _padded(values: FloatArray, margin: float = 0.08) -> tuple[float, float]:
    """The span of the finite `values`, widened by `margin` of it on each side."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return (0.0, 1.0)
    lo, hi = float(finite.min()), float(finite.max())
    pad = margin * max(hi - lo, abs(hi), 1e-12)
    return (lo - pad, hi + pad)


def magnitude_range(spec: Spectra) -> tuple[float, float]:
    """One |H1| axis for every window of a subsystem [rad/s per A]: windows compare by eye.

    (Fixed ranges also keep uPlot from auto-ranging charts built in a hidden tab to nothing.)
    """
    finite = spec.magnitude[np.isfinite(spec.magnitude) & (spec.magnitude > 0)]
    if finite.size == 0:
        return (1e-3, 1.0)
    lo, hi = np.percentile(finite, [0.5, 99.5])
    return (_nice_log(float(lo) / 3, down=True), _nice_log(float(hi) * 3, down=False))


def _nice_log(value: float, *, down: bool) -> float:
    """The 1-2-5 value next below (or above) `value` > 0."""
    decade = 10.0 ** math.floor(math.log10(value))
    steps = [m * decade for m in (1, 2, 5, 10)]
    return max(v for v in steps if v <= value) if down else min(v for v in steps if v >= value)


def trace_range(traces: NDArray[np.float32]) -> tuple[float, float]:
    """A symmetric axis for a signal with its window means removed, over all windows."""
    centred = traces - np.nanmean(traces, axis=1, keepdims=True)
    finite = np.abs(centred[np.isfinite(centred)])
    top = float(np.percentile(finite, 99.9)) * 1.15 if finite.size else 1.0
    return (-top, top)


def frequency_grid(bins: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
    """The bins and `MODEL_POINTS` log-spaced frequencies over them, sorted; where the bins are."""
    fine = np.geomspace(bins[0], bins[-1], MODEL_POINTS)
    grid = np.unique(np.concatenate([bins, fine]))
    return grid, np.searchsorted(grid, bins).astype(np.int64)


def frf_charts(
    results: Results, name: str, index: int, compare: Results | None
) -> tuple[Chart, Chart, Chart]:
    """|H1| with its band and each method's fitted model, phase, and coherence of one window.

    The three share one frequency axis (same x values, range and cursor).
    """
    spec = results.spectra[name]
    time_s = float(results.table["time_s"].iloc[index])
    row = int(np.argmin(np.abs(spec.time_s - time_s)))
    grid, at = frequency_grid(spec.frequency_hz)

    log_f, log_grid = np.log(spec.frequency_hz), np.log(grid)

    def on_bins(values: FloatArray) -> FloatArray:
        """Values at the bins only (NaN between: drawn as points)."""
        out = np.full(grid.size, np.nan)
        out[at] = values
        return out

    def joined(values: FloatArray, *, log: bool = False) -> FloatArray:
        """The bins joined across the grid (uPlot draws NaN as a drop, not a gap)."""
        ok = np.isfinite(values) & (values > 0 if log else True)
        if ok.sum() < 2:  # noqa: PLR2004 - a line needs two points
            return np.full(grid.size, np.nan)
        if log:
            return np.exp(np.interp(log_grid, log_f[ok], np.log(values[ok])))
        return np.interp(log_grid, log_f[ok], values[ok])

    mag = spec.magnitude[row].astype(np.float64)
    coh = spec.coherence[row].astype(np.float64)
    lower, upper = h1_band(mag, coh, spec.welch_segments or 3)
    phase = np.degrees(spec.phase_rad[row].astype(np.float64))
    mag_data = [
        grid,
        on_bins(mag),
        joined(mag, log=True),
        joined(upper, log=True),
        joined(lower, log=True),
    ]
    mag_series = [
        uplot.Series(label="frequency [Hz]"),
        dots("measured |H1| (bins)", COLOURS["measured"], 7),
        line("joined", COLOURS["measured"], width=1),
        line("+2σ", "rgba(34,34,34,0.3)", width=1),
        line("-2σ", "rgba(34,34,34,0.3)", width=1),
    ]
    phase_data = [grid, on_bins(phase), joined(phase)]
    phase_series = [
        uplot.Series(label="frequency [Hz]"),
        dots("measured (bins)", COLOURS["measured"], 7),
        line("joined", COLOURS["measured"], width=1),
    ]
    windows = results.windows.get(name)
    main = str(results.summary.get("main_method", "ct"))
    window_row = int(spec.window[row]) if spec.window is not None else index
    for method, track in windows.methods.items() if windows else ():
        if track.model is None:
            continue
        h = model_response(track.model, window_row, grid)
        width = 2.5 if method == main else 1.5
        label = "spectral (SK fit)" if method == "spectral" else method
        mag_data.append(np.abs(h))
        mag_series.append(line(f"{label} model", METHOD_COLOURS.get(method, "#777"), width=width))
        phase_data.append(np.degrees(np.angle(h)))
        phase_series.append(line(label, METHOD_COLOURS.get(method, "#777"), width=width))
    other = compare.spectra.get(name) if compare else None
    if other is not None and other.frequency_hz.size == spec.frequency_hz.size:
        k = int(np.argmin(np.abs(other.time_s - time_s)))
        mag_data.append(joined(other.magnitude[k].astype(np.float64), log=True))
        mag_series.append(line("compare: |H1|", COLOURS["compare"], dash=(2, 3)))
    threshold = windows.thresholds.min_coherence if windows else math.nan
    mean = float(np.nanmean(coh)) if np.isfinite(coh).any() else math.nan
    coh_data = (
        grid,
        on_bins(coh),
        joined(coh),
        np.full(grid.size, mean),
        np.full(grid.size, threshold),
    )
    coh_series = (
        uplot.Series(label="frequency [Hz]"),
        dots("γ² (bins)", "#2ca02c", 7),
        line("joined", "#2ca02c", width=1),
        line("band mean", "#2ca02c", dash=(6, 3)),
        line("threshold (spectral)", "#d62728", dash=(2, 2)),
    )
    x_scale = uplot.Scale(time=False, distr=3, range=(float(grid[0]), float(grid[-1])))
    x_axis = uplot.Axis(label="frequency [Hz]")
    sync = f"{FREQUENCY_SYNC}-{name}"
    magnitude = Chart(
        tuple(np.asarray(d, dtype=np.float64) for d in mag_data),
        tuple(mag_series),
        f"{name}: |H1| [rad/s per A] with ±2σ band, fitted models",
        scales={"x": x_scale, "y": uplot.Scale(distr=3, range=magnitude_range(spec))},
        axes=(x_axis, uplot.Axis(label="|H1| [rad/s per A]", size=60)),
        bands=(uplot.Band(series=(3, 4), fill="rgba(34,34,34,0.12)"),),
        sync=sync,
    )
    phase = Chart(
        tuple(np.asarray(d, dtype=np.float64) for d in phase_data),
        tuple(phase_series),
        f"{name}: phase of H1 [°]",
        scales={"x": x_scale, "y": uplot.Scale(range=PHASE_RANGE_DEG)},
        axes=(x_axis, uplot.Axis(label="phase [°]", size=60, incrs=PHASE_STEPS_DEG)),
        sync=sync,
    )
    coherence = Chart(
        coh_data,
        coh_series,
        f"{name}: coherence γ² [1]",
        scales={"x": x_scale, "y": uplot.Scale(range=(0.0, 1.12))},
        axes=(x_axis, uplot.Axis(label="γ² [1]", size=60)),
        sync=sync,
    )
    return magnitude, phase, coherence


TRACES = (
    ("current_a", "current_prefiltered_a", "motor current", "A"),
    ("speed", "speed_prefiltered", "speed", "rad/s"),
)
"""The two signals of a window: resampled and prefiltered keys, what, unit."""


def trace_data(
    results: Results, name: str, index: int
) -> tuple[tuple[FloatArray, ...], tuple[FloatArray, ...]] | None:
    """The data of `trace_charts` alone (what changes with the window)."""
    spec = results.spectra[name]
    if spec.traces is None:
        return None
    time_s = float(results.table["time_s"].iloc[index])
    row = int(np.argmin(np.abs(spec.time_s - time_s)))
    samples = spec.traces["current_a"].shape[1]
    x = (np.arange(samples) - (samples - 1)) / spec.rate_hz  # the last sample at the end: 0 s
    out = []
    for raw_key, filtered_key, _, _ in TRACES:
        raw = spec.traces[raw_key][row].astype(np.float64)
        filtered = spec.traces[filtered_key][row].astype(np.float64)
        out.append(
            (
                x,
                raw - np.nanmean(raw) if np.isfinite(raw).any() else raw,
                filtered - np.nanmean(filtered) if np.isfinite(filtered).any() else filtered,
            )
        )
    return out[0], out[1]


def trace_charts(results: Results, name: str, index: int) -> tuple[Chart, Chart] | None:
    """The window's current and speed: window mean removed, and after the ct prefilter.

    The prefiltered signals are what the continuous-time fit regresses.
    """
    spec, both = results.spectra[name], trace_data(results, name, index)
    if spec.traces is None or both is None:
        return None
    out = []
    for data, (raw_key, _, what, unit) in zip(both, TRACES, strict=True):
        out.append(
            Chart(
                data,
                (
                    uplot.Series(label="time before the window's end [s]"),
                    line("resampled, mean removed", COLOURS["raw"]),
                    line("ct prefilter F(s)", "#1f77b4", width=2),
                ),
                f"{name}: {what} [{unit}] in the window",
                scales={
                    "x": uplot.Scale(time=False),
                    "y": uplot.Scale(range=trace_range(spec.traces[raw_key])),
                },
                axes=(
                    uplot.Axis(label="time before window end [s]"),
                    uplot.Axis(label=f"{what} [{unit}]", size=60),
                ),
            )
        )
    return out[0], out[1]


CALIBRATION_KEYS = {"steering": "lateral", "wheel": "longitudinal"}


def calibration_chart(results: Results, name: str, index: int) -> Chart | None:
    """f0² against μ: the calibration logs, the fitted line, this log's windows, the selection.

    This log's windows sit at μ_ref when the log has it (their distance from the line is
    the error), else at their own estimate (on the line: where on it, and how spread).
    """
    key = CALIBRATION_KEYS[name]
    cal = results.summary.get("calibration", {}).get(key)
    stem = STEMS[name]
    t = results.table
    if not cal or f"f0_{stem}_hz" not in t:
        return None
    c, d = float(cal["c"]), float(cal["d"])
    points = cal.get("points") or []
    cal_mu = np.array([float(p["mu"]) for p in points], dtype=np.float64)
    cal_f2 = np.array([float(p["f0_hz"]) ** 2 for p in points], dtype=np.float64)
    f0 = _column(t, f"f0_{stem}_hz")
    has_ref = "mu_ref" in t and bool(np.isfinite(_column(t, "mu_ref")).any())
    mu_col = "mu_ref" if has_ref else f"mu_{key}"
    mu = _column(t, mu_col) if mu_col in t else (f0**2 - d) / c
    ok = np.flatnonzero(np.isfinite(mu) & np.isfinite(f0))
    ok = ok[thin(ok.size, CALIBRATION_POINTS)] if ok.size else ok
    sel_f0 = float(f0[index]) if np.isfinite(f0[index]) else math.nan
    sel_mu = float(mu[index]) if np.isfinite(mu[index]) else math.nan
    line_mu = np.array([0.0, 1.5])
    xs = np.concatenate([cal_mu, mu[ok], line_mu, [sel_mu] if np.isfinite(sel_mu) else []])
    order = np.argsort(xs, kind="stable")
    n_cal, n_win, n_line = cal_mu.size, ok.size, 2
    kinds = np.repeat([0, 1, 2, 3], [n_cal, n_win, n_line, xs.size - n_cal - n_win - n_line])[order]
    ys = np.concatenate(
        [cal_f2, f0[ok] ** 2, c * line_mu + d, [sel_f0**2] if np.isfinite(sel_mu) else []]
    )[order]
    xs = xs[order]

    def only(kind: int) -> FloatArray:
        return np.where(kinds == kind, ys, np.nan)

    fitted = c * xs + d
    where = "μ_ref" if has_ref else f"its μ_{key}"
    return Chart(
        (xs, only(0), fitted, only(1), only(3)),
        (
            uplot.Series(label="μ [1]"),
            dots("calibration logs", "#d62728", 11),
            line(f"f0² = {c:.4g} μ + {d:.4g}", "#444444", width=2),
            dots(f"this log's windows (at {where})", "rgba(31,119,180,0.6)", 6),
            dots("selected window", COLOURS["cursor"], 12),
        ),
        f"{name}: f0² [Hz²] against μ [1] ({cal.get('method', '?')} method)",
        scales={
            "x": uplot.Scale(time=False, range=(0.0, 1.5)),
            "y": uplot.Scale(range=_padded(np.concatenate([ys, fitted]))),
        },
        axes=(uplot.Axis(label="μ [1]"), uplot.Axis(label="f0² [Hz²]", size=60)),
    )
