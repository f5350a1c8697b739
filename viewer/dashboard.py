"""`trfc view`: a viser dashboard of an analysis folder.

Panels: μ over time and f0 per method (uPlot, refused windows marked), a window selector
(slider, arrows, or a click on the 3D waterfall) that shows that window's |H1|, phase and
coherence and moves a cursor on the time charts, a 3D waterfall of |H1| over time and
frequency per subsystem with the f0 track on it, summary and calibration as text, downloads,
and a second folder to compare with. Long logs are thinned for the time charts to at most
`MAX_CHART_POINTS` points (a screen shows fewer), so moving the selector stays fast.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import viser
from trfc.defaults import COLOURS, HOST, METHOD_COLOURS, PORT, SUBSYSTEMS
from trfc.errors import TrfcError
from trfc.reports.columns import REFITTED, refitted_track
from trfc.reports.results import read_results
from trfc.reports.spectra import Spectra

CURSOR_DELAY_S = 0.15
"""Quiet time after the last selector move before the time charts' cursors follow [s]."""
MAX_CHART_POINTS = 3000
"""Points per series on the time charts."""
STEMS = SUBSYSTEMS
WATERFALL_ROWS = 400
"""Windows drawn per waterfall (an overview: the spectrum panel shows every window)."""
TRACK_POINTS = 300
"""Points of the f0 track drawn on each waterfall."""
_PARALLEL = 1e-9
"""A click ray this close to parallel with the waterfalls' plane misses them."""
WATERFALL_SIZE = (10.0, 4.0, 2.0)
"""Extent of each waterfall in the scene: time, frequency, magnitude [scene units]."""


@dataclass
class Results:
    """One analysis folder, as the dashboard shows it."""

    folder: Path
    table: pd.DataFrame
    summary: dict[str, Any]
    spectra: dict[str, Spectra]

    @classmethod
    def load(cls, folder: Path) -> Results:
        """Read an analysis folder through `reports.results.read_results`.

        The panels still index the summary's plain JSON data (`Summary.to_json`).
        """
        results = read_results(folder)
        return cls(folder, results.table, results.summary.to_json(), results.spectra)


def _series(label: str, colour: str, **extra: object) -> dict[str, Any]:
    return {"label": label, "stroke": colour, "width": 1.5, "spanGaps": False, **extra}


def _thin(n: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, MAX_CHART_POINTS)).astype(int))


class Dashboard:
    """The viser server and its panels for one analysis folder (plus one to compare)."""

    def __init__(
        self,
        folder: Path,
        *,
        host: str = HOST,
        port: int = PORT,
        compare: Path | None = None,
    ) -> None:
        """Load `folder` and start serving on `host`:`port` (the next free port if taken)."""
        self.results = Results.load(folder)
        self.compare: Results | None = None
        self.server = viser.ViserServer(host=host, port=port, label="trfc", verbose=False)
        self._lock = threading.RLock()
        self._cursor_timer: threading.Timer | None = None
        table = self.results.table
        self.rows = _thin(len(table))
        self.time = table["time_s"].to_numpy()[self.rows]
        self.index = len(table) // 2
        self._build_gui()
        self._build_scene()
        if compare is not None:
            self.load_compare(compare)
        self.select(self.index)

    @property
    def url(self) -> str:
        """Where the dashboard is served (the port actually bound)."""
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        """Stop serving and free the port."""
        if self._cursor_timer is not None:
            self._cursor_timer.cancel()
        self.server.stop()

    # --- panels ---------------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui, s = self.server.gui, self.results.summary
        gui.configure_theme(control_width="large", dark_mode=False)
        gui.add_markdown(
            f"**trfc** · `{s['input']['file']}` · {s['input']['duration_s']:.1f} s · f0 by `{s.get('main_method')}`"
        )
        with gui.add_folder("Friction μ over time"):
            self.mu_chart = gui.add_uplot(
                *self._mu_data(),
                title="μ [1] against time [s]",
                scales={"x": {"time": False}, "y": {"range": [0, 1.3]}},
                aspect=1.8,
            )
        self.f0_charts = {}
        for name in STEMS:
            data = self._f0_data(name)
            if data is None:
                continue
            values = np.concatenate([d[np.isfinite(d)] for d in data[0][1:-2]])
            lo, hi = (
                (float(values.min()) * 0.9, float(values.max()) * 1.1)
                if values.size
                else (0.0, 1.0)
            )
            with gui.add_folder(f"Natural frequency, {name}"):
                self.f0_charts[name] = gui.add_uplot(
                    *data,
                    title=f"{name} f0 [Hz] against time [s] (dots: refused windows)",
                    scales={"x": {"time": False}, "y": {"range": [lo, hi]}},
                    aspect=1.8,
                )
        with gui.add_folder("Window"):
            n = len(self.results.table)
            self.slider = gui.add_slider(
                "estimate", min=0, max=n - 1, step=1, initial_value=self.index
            )
            self.slider.on_update(lambda _: self.select(int(self.slider.value)))
            prev_button, next_button = gui.add_button("◀ previous"), gui.add_button("next ▶")
            prev_button.on_click(lambda _: self._step(-1))
            next_button.on_click(lambda _: self._step(+1))
            self.window_text = gui.add_markdown("")
        self.spectrum_charts = {}
        for name in self.results.spectra:
            with gui.add_folder(f"Spectrum of the window, {name}"):
                self.spectrum_charts[name] = gui.add_uplot(
                    *self._spectrum_data(name, 0),
                    title=f"{name}: |H1| [rad/s per A], phase [rad], γ² [1] against frequency [Hz]",
                    scales={
                        "x": {"time": False},
                        "mag": {"distr": 3},
                        "phase": {"range": [-3.3, 3.3]},
                        "coh": {"range": [0, 1.05]},
                    },
                    axes=(
                        {},
                        {"scale": "mag", "label": "|H1|"},
                        {"scale": "phase", "side": 1, "label": "phase, γ²"},
                    ),
                    aspect=1.6,
                )
        with gui.add_folder("Summary", expand_by_default=False):
            gui.add_markdown(self._summary_markdown())
        with gui.add_folder("Compare and download", expand_by_default=False):
            self.compare_path = gui.add_text("second folder", initial_value="")
            load = gui.add_button("overlay it")
            load.on_click(lambda _: self.load_compare(Path(self.compare_path.value)))
            self.compare_text = gui.add_markdown("")
            for name in ("results.csv", "summary.json"):
                button = gui.add_button(f"download {name}")
                button.on_click(lambda event, n=name: self._download(event, n))

    def _mu_data(self) -> tuple[tuple[np.ndarray, ...], tuple[dict[str, Any], ...]]:
        t = self.results.table
        cols = [
            ("mu_lateral", "lateral", COLOURS["lateral"]),
            ("mu_longitudinal", "longitudinal", COLOURS["longitudinal"]),
            ("mu_fused", "fused", COLOURS["fused"]),
            ("mu_fused_paper", "fused eq. 26", COLOURS["fused_paper"]),
        ]
        data = [self.time]
        series: list[dict[str, Any]] = [{"label": "time [s]"}]
        for column, label, colour in cols:
            if column in t:
                data.append(t[column].to_numpy()[self.rows])
                series.append(_series(label, colour))
        if "mu_ref" in t:
            data.append(t["mu_ref"].to_numpy()[self.rows])
            series.append(_series("reference", COLOURS["reference"], dash=[6, 4]))
        data.append(self._compare_on_grid("mu_fused"))
        series.append(_series("compare: fused", COLOURS["compare"], dash=[2, 3]))
        data.append(self._cursor("mu_fused"))
        series.append(
            _series(
                "selected window", COLOURS["cursor"], points={"show": True, "size": 10}, width=0
            )
        )
        return tuple(np.asarray(d, dtype=float) for d in data), tuple(series)

    def _f0_data(
        self, name: str
    ) -> tuple[tuple[np.ndarray, ...], tuple[dict[str, Any], ...]] | None:
        t, stem = self.results.table, STEMS[name]
        methods = [m for m in METHOD_COLOURS if f"f0_{stem}_{m}_hz" in t]
        if not methods or f"f0_{stem}_hz" not in t:
            return None
        data = [self.time]
        series: list[dict[str, Any]] = [{"label": "time [s]"}]
        for m in methods:
            data.append(t[f"f0_{stem}_{m}_hz"].to_numpy()[self.rows])
            series.append(_series(m, METHOD_COLOURS[m]))
        main = t[f"f0_{stem}_hz"].to_numpy()
        if refitted_track(t, stem):
            data.append(main[self.rows])
            series.append(_series(REFITTED, "#000000", dash=[4, 4]))
        floor = float(np.nanmin(main)) * 0.95 if np.isfinite(main).any() else 0.0
        refused = t[f"flags_{stem}"].fillna("").astype(str).to_numpy()[self.rows] != ""
        data.append(np.where(refused, floor, np.nan))
        series.append(_series("refused", "#999999", points={"show": True, "size": 3}, width=0))
        data.append(self._cursor(f"f0_{stem}_hz"))
        series.append(
            _series("selected", COLOURS["cursor"], points={"show": True, "size": 10}, width=0)
        )
        return tuple(np.asarray(d, dtype=float) for d in data), tuple(series)

    def _spectrum_data(
        self, name: str, row: int
    ) -> tuple[tuple[np.ndarray, ...], tuple[dict[str, Any], ...]]:
        spec = self.results.spectra[name]
        f = spec.frequency_hz
        data = [f, spec.magnitude[row], spec.phase_rad[row], spec.coherence[row]]
        series: list[dict[str, Any]] = [
            {"label": "frequency [Hz]"},
            _series("|H1|", "#1f77b4", scale="mag", width=2),
            _series("phase", "#ff7f0e", scale="phase"),
            _series("γ²", "#2ca02c", scale="coh", dash=[4, 3]),
        ]
        f0 = self._value(f"f0_{STEMS[name]}_hz")
        marker = np.full(f.size, np.nan)
        if np.isfinite(f0):
            k = int(np.argmin(np.abs(f - f0)))
            marker[k] = spec.magnitude[row][k]
        data.append(marker)
        series.append(
            _series(
                f"identified f0 {f0:.3f} Hz" if np.isfinite(f0) else "no f0",
                "#d62728",
                scale="mag",
                points={"show": True, "size": 12},
                width=0,
            )
        )
        other = self.compare.spectra.get(name) if self.compare else None
        if other is not None and other.frequency_hz.size == f.size:
            k = int(np.argmin(np.abs(other.time_s - spec.time_s[row])))
            data.append(other.magnitude[k])
            series.append(_series("compare: |H1|", COLOURS["compare"], scale="mag", dash=[2, 3]))
        return tuple(np.asarray(d, dtype=float) for d in data), tuple(series)

    # --- selection ------------------------------------------------------------------------

    def _value(self, column: str, index: int | None = None) -> float:
        t = self.results.table
        if column not in t:
            return float("nan")
        return float(t[column].iloc[self.index if index is None else index])

    def _cursor(self, column: str) -> np.ndarray:
        out = np.full(self.rows.size, np.nan)
        k = int(np.searchsorted(self.rows, self.index))
        k = min(k, self.rows.size - 1)
        out[k] = self._value(column)
        return out

    def _step(self, delta: int) -> None:
        self.slider.value = int(np.clip(self.index + delta, 0, len(self.results.table) - 1))

    def select(self, index: int) -> None:
        """Show window `index`: its spectra and values now, the cursors a moment later.

        The spectra and the text are small and go out at once; moving the cursors means
        resending the time charts, so rapid moves of the selector are coalesced into one.
        """
        with self._lock, self.server.atomic():
            self.index = index
            t = self.results.table
            time_s = float(t["time_s"].iloc[index])
            self.window_text.content = self._window_markdown(index, time_s)
            for name, chart in self.spectrum_charts.items():
                spec = self.results.spectra[name]
                row = int(np.argmin(np.abs(spec.time_s - time_s)))
                chart.data = self._spectrum_data(name, row)[0]  # same series: no chart rebuild
        if self._cursor_timer is not None:
            self._cursor_timer.cancel()
        self._cursor_timer = threading.Timer(CURSOR_DELAY_S, self._move_cursors)
        self._cursor_timer.daemon = True
        self._cursor_timer.start()

    def _move_cursors(self) -> None:
        with self._lock, self.server.atomic():
            time_s = float(self.results.table["time_s"].iloc[self.index])
            self.mu_chart.data = self._mu_data()[0]
            for name, chart in self.f0_charts.items():
                data = self._f0_data(name)
                if data is not None:
                    chart.data = data[0]
            for name, line in self.cursor_lines.items():
                line.position = (self._scene_x(name, time_s), 0.0, 0.0)

    def _window_markdown(self, index: int, time_s: float) -> str:
        t = self.results.table
        lines = [f"**window ending {time_s:.2f} s** (estimate {index + 1} of {len(t)})", ""]
        for label, column in (
            ("μ fused", "mu_fused"),
            ("μ lateral", "mu_lateral"),
            ("μ longitudinal", "mu_longitudinal"),
            ("μ reference", "mu_ref"),
        ):
            if column in t:
                v = self._value(column)
                lines.append(f"- {label}: {v:.3f}" if np.isfinite(v) else f"- {label}: -")
        for name, stem in STEMS.items():
            if f"f0_{stem}_hz" in t:
                v = self._value(f"f0_{stem}_hz")
                flags = str(t[f"flags_{stem}"].iloc[index] or "")
                lines.append(
                    f"- f0 {name}: {v:.3f} Hz" if np.isfinite(v) else f"- f0 {name}: - ({flags})"
                )
        return "\n".join(lines)

    # --- 3D waterfall ---------------------------------------------------------------------

    def _build_scene(self) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        self.cursor_lines: dict[str, Any] = {}
        self._scene_extent: dict[str, tuple[float, float, float]] = {}
        for k, (name, spec) in enumerate(self.results.spectra.items()):
            y0 = -k * (WATERFALL_SIZE[1] + 1.5)
            t_lo, t_hi = float(spec.time_s[0]), float(spec.time_s[-1])
            self._scene_extent[name] = (t_lo, max(t_hi, t_lo + 1e-9), y0)
            keep = np.unique(
                np.linspace(0, spec.time_s.size - 1, min(spec.time_s.size, WATERFALL_ROWS)).astype(
                    int
                )
            )
            tt, ff = np.meshgrid(spec.time_s[keep], spec.frequency_hz, indexing="ij")
            db = 20 * np.log10(np.maximum(spec.magnitude[keep], 1e-12))
            lo, hi = np.nanpercentile(db, [2, 98])
            level = np.clip((db - lo) / max(hi - lo, 1e-9), 0, 1)
            x = (tt - t_lo) / max(t_hi - t_lo, 1e-9) * WATERFALL_SIZE[0]
            f_lo, f_hi = float(spec.frequency_hz[0]), float(spec.frequency_hz[-1])
            y = y0 + (ff - f_lo) / max(f_hi - f_lo, 1e-9) * WATERFALL_SIZE[1]
            z = level * WATERFALL_SIZE[2]
            points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1).astype(np.float32)
            scene.add_point_cloud(
                f"/{name}/frf", points=points, colors=_viridis(level.ravel()), point_size=0.05
            )
            stem = STEMS[name]
            column = f"f0_{stem}_hz"
            if column in self.results.table:
                table = self.results.table
                # fat lines are costly to draw (each segment is a quad): an overview of the track
                track_rows = np.unique(
                    np.linspace(0, len(table) - 1, min(len(table), TRACK_POINTS)).astype(int)
                )
                f0 = table[column].to_numpy()[track_rows]
                ts = table["time_s"].to_numpy()[track_rows]
                ok = np.isfinite(f0) & (ts >= t_lo) & (ts <= t_hi)
                track = np.stack(
                    [
                        (ts[ok] - t_lo) / max(t_hi - t_lo, 1e-9) * WATERFALL_SIZE[0],
                        y0 + (f0[ok] - f_lo) / max(f_hi - f_lo, 1e-9) * WATERFALL_SIZE[1],
                        np.full(ok.sum(), WATERFALL_SIZE[2] + 0.05),
                    ],
                    axis=1,
                )
                if track.shape[0] > 1:
                    segments = np.stack([track[:-1], track[1:]], axis=1).astype(np.float32)
                    scene.add_line_segments(
                        f"/{name}/f0",
                        points=segments,
                        colors=(220, 30, 30),
                        thickness=3.0,
                        thickness_units="screen",
                    )
            cursor = np.array(
                [
                    [[0.0, y0, 0.0], [0.0, y0 + WATERFALL_SIZE[1], 0.0]],
                    [[0.0, y0, 0.0], [0.0, y0, WATERFALL_SIZE[2]]],
                ],
                dtype=np.float32,
            )
            self.cursor_lines[name] = scene.add_line_segments(
                f"/{name}/cursor",
                points=cursor,
                colors=(0, 0, 0),
                thickness=4.0,
                thickness_units="screen",
            )
            scene.add_label(
                f"/{name}/label",
                f"{name}: |H1| over time (x, {t_lo:.0f}-{t_hi:.0f} s) and frequency (y, {f_lo:.1f}-{f_hi:.1f} Hz); red: f0",
                position=(0.0, y0 + WATERFALL_SIZE[1] + 0.4, 0.0),
            )
        self.server.scene.on_click()(self._on_scene_click)
        depth = len(self._scene_extent) * (WATERFALL_SIZE[1] + 1.5)
        centre = (WATERFALL_SIZE[0] / 2, -depth / 2 + WATERFALL_SIZE[1], 0.0)
        self.server.initial_camera.look_at = centre
        self.server.initial_camera.position = (centre[0] - 1.0, centre[1] - 10.0, 6.5)

    def _scene_x(self, name: str, time: float) -> float:
        t_lo, t_hi, _ = self._scene_extent[name]
        return (time - t_lo) / (t_hi - t_lo) * WATERFALL_SIZE[0]

    def _on_scene_click(self, event: viser.SceneClickEvent) -> None:
        """A click on a waterfall selects the window at that time (the ray meets z = 0)."""
        origin, direction = np.array(event.ray_origin), np.array(event.ray_direction)
        if abs(direction[2]) < _PARALLEL or not self._scene_extent:
            return
        hit = origin + direction * (-origin[2] / direction[2])
        _, (t_lo, t_hi, _) = min(
            self._scene_extent.items(),
            key=lambda kv: abs(hit[1] - (kv[1][2] + WATERFALL_SIZE[1] / 2)),
        )
        time = t_lo + np.clip(hit[0] / WATERFALL_SIZE[0], 0, 1) * (t_hi - t_lo)
        index = int(np.argmin(np.abs(self.results.table["time_s"].to_numpy() - time)))
        self.slider.value = index

    # --- compare, summary, download -------------------------------------------------------

    def load_compare(self, folder: Path) -> None:
        """Overlay a second analysis folder's fused μ and spectra."""
        try:
            self.compare = Results.load(folder)
        except TrfcError as err:
            self.compare_text.content = f"cannot load: {err}"
            return
        self.compare_text.content = (
            f"overlaid: `{folder}` ({self.compare.summary['input']['file']})"
        )
        self.select(self.index)
        self._move_cursors()  # the overlay belongs on the time charts now, not after a pause

    def _compare_on_grid(self, column: str) -> np.ndarray:
        if self.compare is None or column not in self.compare.table:
            return np.full(self.rows.size, np.nan)
        other = self.compare.table
        return np.asarray(
            np.interp(self.time, other["time_s"], other[column], left=np.nan, right=np.nan)
        )

    def _summary_markdown(self) -> str:
        s = self.results.summary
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
                f"| {seg['start_s']:.2f}-{seg['end_s']:.2f} | {ref if ref is not None else '-'} | {m['lateral']} | {m['longitudinal']} | {m['fused']} | {f'{conv:.2f}' if conv is not None else '-'} |"
            )
        cal = s.get("calibration", {})
        lines += ["", f"**calibration:** {cal.get('source', '')}"]
        for key in ("lateral", "longitudinal"):
            entry = cal.get(key)
            if entry:
                lines.append(f"- {key}: f0² = {entry['c']:.4g} Hz² · μ + {entry['d']:.4g} Hz²")
        lines += [
            "",
            f"**input:** `{s['input']['file']}`, SHA-256 `{(s['input']['sha256'] or '-')[:16]}…`, {s['tool']}",
        ]
        return "\n".join(lines)

    def _download(self, event: viser.GuiEvent[Any], name: str) -> None:
        path = self.results.folder / name
        if event.client is not None and path.is_file():
            event.client.send_file_download(name, path.read_bytes())


def _viridis(level: np.ndarray) -> np.ndarray:
    """Viridis colours (uint8 RGB) for levels in [0, 1]."""
    stops = np.array(
        [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=float
    )
    x = np.clip(level, 0, 1) * (len(stops) - 1)
    i = np.minimum(x.astype(int), len(stops) - 2)
    frac = (x - i)[:, None]
    return np.asarray((stops[i] * (1 - frac) + stops[i + 1] * frac).astype(np.uint8))


def serve(
    folder: Path,
    *,
    host: str,
    port: int,
    compare: Path | None,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Serve the dashboard of `folder` until Ctrl-C (or SIGTERM), then free the port."""
    dashboard = Dashboard(folder, host=host, port=port, compare=compare)
    done = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: done.set()) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        if on_ready is not None:
            on_ready(dashboard.url)
        done.wait()
    finally:
        dashboard.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
