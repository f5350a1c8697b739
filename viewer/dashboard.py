"""`trfc view`: a viser dashboard of an analysis folder, for reviewing window by window.

Layout: the control panel, docked left, holds the window selector (slider with its number
box, ◀ ▶ buttons), the selected window's f0 and ζ per method with uncertainties, and its
validity checks (value against threshold, and which flag it raised); a charts panel docked
right (`CHARTS_WIDTH` px, wider in a wide window: `trfc.viewer.layout`) has one tab per
subsystem with the window's |H1| (±2σ band and each method's fitted model), phase and
coherence on one frequency axis and its current and speed, a tab of μ and f0 over time, the
calibration (f0² against μ) and the summary. The 3D view between them shows each subsystem's
spectrogram (`trfc.viewer.scene`) with axes, the f0 track and the selected window.
Each browser tab is its own client with its own selection.

Every value a client sends is checked here: a window number out of range, negative, huge
or not a number is clamped or ignored and the widget put back; a folder to compare must be
one the command line offered. Requests pass `trfc.viewer.access` (Origin, Host, token).
"""

from __future__ import annotations

import math
import secrets
import signal
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import viser
from numpy.typing import NDArray
from trfc.defaults import HOST, PORT
from trfc.errors import TrfcError
from trfc.viewer import charts, keys, layout, scene
from trfc.viewer.access import Access, guarded_server, is_loopback, new_token
from trfc.viewer.charts import STEMS, Chart, FloatArray
from trfc.viewer.folder import Results, load_results
from trfc.viewer.text import (
    diagnostics_markdown,
    header_markdown,
    summary_markdown,
    window_markdown,
)

CURSOR_DELAY_S = 0.3
"""Quiet time after the last selector move before the time charts' cursors and the 3D
highlight follow [s]: stepping through windows shows each at once, and these (325 kB of
chart data on 1-hour results, a 3D frame) come once the stepping stops."""
MAIN_WIDTH = 320
"""Width of the control panel [px]."""
CHARTS_WIDTH = 540
"""Width of the charts panel as it opens, and its least [px]: with the control panel, 860
of 1280 px, leaving the 3D view 412 px (a third; it was 272 px with 380 + 620, too narrow
to read the waterfalls). In a wider window it widens to leave the view a third
(`trfc.viewer.layout`)."""
HEIGHTS = {
    "magnitude": 230,
    "phase": 170,
    "coherence": 140,
    "trace": 150,
    "time": 230,
    "calibration": 300,
}
"""Chart heights [px]."""
CHART_PADDING = (12, 24, 0, 0)
"""uPlot's padding around each chart, top, right, bottom, left [px]: viser's default has
none at the top, where the top y tick's label (centred on its tick) was cut in half."""
_PARALLEL = 1e-9
"""A click ray this close to parallel with the waterfalls' floor misses it."""
VIEW_FOV_RAD = 0.55
"""Vertical field of view of the 3D view (31.5°; viser's default 75° from this close tilts
the waterfalls' edges and relief by the perspective) [rad]."""
NARROWEST_VIEW = 0.525
"""Width over height of the 3D view at 1280 x 800 with both panels docked."""
FRAMED_ASPECT = 0.02
"""A view's aspect this close to the one framed is left as it is."""
FRAMED_DISTANCE = 1e-3
"""A camera this far from where it was framed has been moved by the user [scene units]."""
MAX_COMPARE_DEPTH = 3
"""Folder levels under the served folder searched for analysis folders to compare."""


def _set(handle: viser.GuiInputHandle[int], value: int) -> None:
    """Assign a widget's value (viser's slider type hides the setter from mypy)."""
    handle.value = value  # type: ignore[misc]  # viser 1.1 stubs: the setter is not seen


def same_data(old: Sequence[FloatArray], new: Sequence[FloatArray]) -> bool:
    """True if a chart's `new` data equals what it shows (`old`), NaN gaps included."""
    return len(old) == len(new) and all(
        a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
        for a, b in zip(old, new, strict=True)
    )


def update_chart(handle: viser.GuiUplotHandle, data: tuple[FloatArray, ...]) -> bool:
    """Send `data` to the chart of `handle` unless it already shows it; True if sent.

    Each chart sent makes the browser re-render and redraw it (uPlot, a few ms each on a
    loaded machine). A step of one window mostly keeps the same stored spectrum (long logs
    keep some windows' spectra: 1-hour results one in 48), whose charts need not move.
    viser itself compares single arrays, not a chart's tuple of them.
    """
    if same_data(handle.data, data):
        return False
    handle.data = data
    return True


def _add_chart(gui: viser.GuiApi, chart: Chart, height: int) -> viser.GuiUplotHandle:
    return gui.add_uplot(
        chart.data,
        chart.series,
        title=chart.title,
        scales=chart.scales,
        axes=chart.axes or None,
        bands=chart.bands or None,
        cursor={"sync": {"key": chart.sync}} if chart.sync else None,
        height=height,
        padding=CHART_PADDING,
    )


class Session:
    """One client's panels and selection."""

    def __init__(self, board: Dashboard, client: viser.ClientHandle) -> None:
        """Build `client`'s panels, showing the middle window."""
        self.board, self.client = board, client
        self.results = board.results
        self.n = len(self.results.table)
        self.index = self.n // 2
        self.compare: Results | None = board.initial_compare
        self._lock = threading.RLock()
        self._timer: threading.Timer | None = None
        self._closed = False
        gui = client.gui
        keys.keep_arrow_keys_off_the_camera(client)
        gui.add_markdown(header_markdown(self.results))
        self.slider = gui.add_slider(
            "window", min=1, max=self.n, step=1, initial_value=self.index + 1
        )
        self.slider.on_update(lambda _: self.select(self.slider.value))
        row = gui.add_button_group("step", ("◀ previous", "next ▶"))
        row.on_click(lambda _: self.select(self.index + (1 if row.value == "next ▶" else -1) + 1))
        gui.add_markdown(
            "Keyboard: click the slider (← / →) or its number box (↑ / ↓); the 3D view's "
            "arrow keys work after a click on it."
        )
        # every widget is built showing the first window: nothing is sent twice at start
        self.window_text = gui.add_markdown(window_markdown(self.results, self.index))
        self.diagnostics = {
            name: gui.add_markdown(diagnostics_markdown(self.results, name, self.index))
            for name in self.results.spectra
        }
        with gui.add_folder("Compare and download", expand_by_default=False):
            options = ("(none)", *board.compare_choices)
            self.compare_choice = gui.add_dropdown(
                "second folder", options, initial_value=options[0]
            )
            self.compare_choice.on_update(lambda _: self.load_compare(self.compare_choice.value))
            self.compare_text = gui.add_markdown("")
            for name in ("results.csv", "summary.json"):
                button = gui.add_button(f"download {name}")
                button.on_click(self._downloader(name))
        self._build_charts(gui)
        self._fitted = False
        self.fit_nonce = secrets.token_urlsafe(16)
        board.fits[self.fit_nonce] = self
        keys.run_script(client, layout.fit_script(self.fit_nonce))
        client.flush()  # the panels in a batch of their own, applied at once (see Dashboard)
        for k, w in enumerate(board.waterfalls.values()):
            scene.draw(client.scene, w, legend=k == len(board.waterfalls) - 1)
        self.lines = {
            name: client.scene.add_line_segments(
                f"/selection/{name}", points=self._selection_points(name),
                colors=scene.TRACK_COLOUR, thickness=4.0, thickness_units="screen",
            )
            for name in board.surfaces
        }  # fmt: skip
        self._aspect = NARROWEST_VIEW
        self._framed = [board.camera_position(NARROWEST_VIEW)]
        client.camera.on_update(self._frame)

    def _frame(self, camera: viser.CameraHandle) -> None:
        """Frame the waterfalls for this client's view while its size settles.

        The browser reports its camera as its panels open (the view's width changes two or
        three times at start); each new aspect is framed again, until the user has moved
        the camera (it is at none of the positions set here; a report may still carry the
        one before the last).
        """
        with self._lock:
            at = np.asarray(camera.position)
            if self._closed or not any(
                np.allclose(at, p, atol=FRAMED_DISTANCE) for p in self._framed
            ):
                return
            aspect = camera.aspect
            if (
                not math.isfinite(aspect)
                or aspect <= 0
                or abs(aspect - self._aspect) <= FRAMED_ASPECT
            ):
                return
            self._aspect = aspect
            self._framed.append(self.board.camera_position(aspect))
            camera.position = self._framed[-1]
            camera.look_at = self.board.view_centre

    def fit_panels(self, window: float | None) -> None:
        """Widen the charts panel for a window `window` CSS px wide (once; None: ignored)."""
        with self._lock:
            if self._closed or self._fitted or window is None:
                return
            self._fitted = True
            width = layout.charts_width(window, MAIN_WIDTH, CHARTS_WIDTH)
            if width != CHARTS_WIDTH:
                self.charts_panel.set_width(width)
        self.client.flush()

    def _build_charts(self, gui: viser.GuiApi) -> None:
        panel = gui.add_panel()
        panel.dock_right()
        panel.set_width(CHARTS_WIDTH)
        self.charts_panel = panel
        self.frf: dict[str, tuple[viser.GuiUplotHandle, ...]] = {}
        self.traces: dict[str, tuple[viser.GuiUplotHandle, ...]] = {}
        for name in self.results.spectra:
            with panel.add_tab(f"{name} window"):
                mag, phase, coh = charts.frf_charts(self.results, name, self.index, self.compare)
                self.frf[name] = (
                    _add_chart(gui, mag, HEIGHTS["magnitude"]),
                    _add_chart(gui, phase, HEIGHTS["phase"]),
                    _add_chart(gui, coh, HEIGHTS["coherence"]),
                )
                traces = charts.trace_charts(self.results, name, self.index)
                if traces is not None:
                    self.traces[name] = tuple(_add_chart(gui, c, HEIGHTS["trace"]) for c in traces)
        rows = self.board.rows
        with panel.add_tab("over time"):
            mu = charts.mu_chart(self.results, rows, self.index, self.compare)
            self.mu_chart = _add_chart(gui, mu, HEIGHTS["time"])
            self.mu_data: tuple[FloatArray, ...] | None = mu.data
            self.f0_charts: dict[str, tuple[viser.GuiUplotHandle, tuple[FloatArray, ...]]] = {}
            for name in STEMS:
                chart = charts.f0_chart(self.results, name, rows, self.index)
                if chart is not None:
                    handle = _add_chart(gui, chart, HEIGHTS["time"])
                    self.f0_charts[name] = (handle, chart.data)
        with panel.add_tab("calibration"):
            self.calibration = {}
            for name in STEMS:
                chart = charts.calibration_chart(self.results, name, self.index)
                if chart is not None:
                    self.calibration[name] = _add_chart(gui, chart, HEIGHTS["calibration"])
            if not self.calibration:
                gui.add_markdown("No calibration points in summary.json.")
        with panel.add_tab("summary"):
            gui.add_markdown(summary_markdown(self.results))

    # --- selection ------------------------------------------------------------------------

    def select(self, value: object) -> None:
        """Show window `value` (1-based, as the widgets count), checked and clamped."""
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError, OverflowError):
            number = math.nan
        with self._lock:
            if self._closed:
                return
            if not math.isfinite(number):
                index = self.index  # not a number: keep the window, put the widget back
            else:
                index = int(min(max(round(number), 1), self.n)) - 1
            if self.slider.value != index + 1:
                _set(self.slider, index + 1)  # calls select again with the clamped value
                return
            if index == self.index and self.window_text.content:
                return
            self.index = index
            with self.client.atomic():
                self._show_window()
            self.client.flush()  # now, not at the end of viser's 16 ms batching window
        self._schedule_cursors()

    def _show_window(self) -> None:
        self.window_text.content = window_markdown(self.results, self.index)
        for name, text in self.diagnostics.items():
            text.content = diagnostics_markdown(self.results, name, self.index)
        for name, handles in self.frf.items():
            for handle, chart in zip(
                handles,
                charts.frf_charts(self.results, name, self.index, self.compare),
                strict=True,
            ):
                update_chart(handle, chart.data)
        for name, handles in self.traces.items():
            traces = charts.trace_data(self.results, name, self.index)
            if traces is not None:
                for handle, data in zip(handles, traces, strict=True):
                    update_chart(handle, data)

    def _schedule_cursors(self) -> None:
        """Follow the selection on the time charts and in the 3D view, after a pause.

        Resending the time charts and redrawing the 3D view are costly (the browser may draw
        WebGL in software): rapid moves are coalesced into one update, after they stop.
        """
        if self._timer is not None:
            self._timer.cancel()
        self._timer = threading.Timer(CURSOR_DELAY_S, self._move_cursors)
        self._timer.daemon = True
        self._timer.start()

    def _connected(self) -> bool:
        """False once the client has gone (a pending update then has no one to go to)."""
        return not self._closed and self.client.client_id in self.board.server.get_clients()

    def _move_cursors(self) -> None:
        with self._lock:
            if not self._connected():
                return
            self._update_cursors()

    def _update_cursors(self) -> None:
        """Move the selection marks; the time charts' other series are sent again unchanged.

        The charts go first, in a batch of their own: the browser applies a batch that
        touches the 3D scene only with its next frame, and a selection arriving meanwhile
        would wait behind it.
        """
        with self.client.atomic():
            rows = self.board.rows
            if self.mu_data is None:
                self.mu_data = charts.mu_chart(self.results, rows, self.index, self.compare).data
            cursor = charts.mu_cursor(self.results, rows, self.index)
            update_chart(self.mu_chart, (*self.mu_data[:-1], cursor))
            for name, (handle, data) in self.f0_charts.items():
                cursor = charts.f0_cursor(self.results, name, rows, self.index)
                update_chart(handle, (*data[:-1], cursor))
            for name, handle in self.calibration.items():
                cal = charts.calibration_chart(self.results, name, self.index)
                if cal is not None:
                    update_chart(handle, cal.data)
        self.client.flush()
        with self.client.atomic():
            for name, line in self.lines.items():
                line.points = self._selection_points(name)
        self.client.flush()

    def _selection_points(self, name: str) -> NDArray[np.float32]:
        """The selected window's spectrum drawn on subsystem `name`'s waterfall."""
        time_s = float(self.results.table["time_s"].iloc[self.index])
        surface, spec = self.board.surfaces[name], self.results.spectra[name]
        return scene.selection_points(surface, spec, time_s).astype(np.float32)

    def select_time(self, time_s: float) -> None:
        """Select the window nearest `time_s` [s]."""
        times = self.results.table["time_s"].to_numpy()
        self.select(int(np.argmin(np.abs(times - time_s))) + 1)

    # --- compare, download ----------------------------------------------------------------

    def load_compare(self, choice: object) -> None:
        """Overlay the folder offered as `choice` (only folders the command line allowed)."""
        if choice == "(none)":
            self.compare = None
            self.compare_text.content = ""
        elif not isinstance(choice, str) or choice not in self.board.compare_choices:
            self.compare_text.content = "not offered: choose one of the listed folders"
            return
        else:
            try:
                self.compare = load_results(self.board.compare_choices[choice])
            except TrfcError as err:
                self.compare = None
                self.compare_text.content = f"cannot load: {err}"
                return
            self.compare_text.content = (
                f"overlaid: `{choice}` ({self.compare.summary['input']['file']})"
            )
        with self._lock, self.client.atomic():
            self._show_window()
            self.mu_data = None  # the compared folder's line changes: rebuilt with the cursor
        self._move_cursors()

    def _downloader(self, name: str) -> Callable[[viser.GuiEvent[Any]], None]:
        def send(event: viser.GuiEvent[Any]) -> None:
            self.download(event, name)

        return send

    def download(self, event: viser.GuiEvent[Any], name: str) -> None:
        """Send `name` of the results folder to the client that asked."""
        path = self.results.folder / name
        if event.client is not None and path.is_file():
            event.client.send_file_download(name, path.read_bytes())

    def close(self) -> None:
        """Stop the pending cursor update; send nothing more."""
        self.board.fits.pop(self.fit_nonce, None)
        with self._lock:
            self._closed = True
            if self._timer is not None:
                self._timer.cancel()


class Dashboard:
    """The viser server of one analysis folder, with one `Session` per client."""

    def __init__(
        self,
        folder: Path,
        *,
        host: str = HOST,
        port: int = PORT,
        compare: Sequence[Path] | Path | None = None,
        token: str | None = None,
    ) -> None:
        """Load `folder` and start serving on `host`:`port` (the next free port if taken).

        `compare`: folders a client may overlay (besides analysis folders under `folder`);
        the first is overlaid from the start. Off loopback a token is always required
        (`token`, or a new one); on loopback only when given.

        Raises:
            InputFileError: `folder` or a `compare` folder is not readable analysis results.
        """
        self.results = load_results(folder)
        given = [compare] if isinstance(compare, Path) else list(compare or [])
        self.initial_compare = load_results(given[0]) if given else None
        self.compare_choices = compare_choices(folder, given)
        self.token = token or (None if is_loopback(host) else new_token())
        self.fits: dict[str, Session] = {}
        """Sessions by the nonce of their window report (`trfc.viewer.layout`)."""
        self.server = guarded_server(
            Access(self.token, on_window=self._window_report), host=host, port=port
        )
        self.rows = charts.Columns.of(len(self.results.table))
        self.sessions: dict[int, Session] = {}
        self._lock = threading.Lock()
        self.server.gui.configure_theme(
            control_width="large", dark_mode=False, show_share_button=False
        )
        self.server.gui.main_panel.dock_left()
        self.server.gui.main_panel.set_width(MAIN_WIDTH)
        self.waterfalls = self._build_scene()
        self.surfaces = {name: w.surface for name, w in self.waterfalls.items()}
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def url(self) -> str:
        """Where the dashboard is served (the port actually bound; the token if any)."""
        base = f"http://{self.server.get_host()}:{self.server.get_port()}"
        return f"{base}/?token={self.token}" if self.token else base

    def stop(self) -> None:
        """Stop serving and free the port."""
        for session in list(self.sessions.values()):
            session.close()
        self.server.stop()

    def _window_report(self, nonce: str, window: float | None) -> None:
        """A tab reported its window's width: fit its panels (an unknown nonce: nothing).

        Called on the server's event loop (its request hook): the session's lock is taken
        on a thread of its own, so that the loop never waits for a selection in progress.
        """
        session = self.fits.get(nonce)
        if session is not None:
            threading.Thread(target=session.fit_panels, args=(window,), daemon=True).start()

    def _connect(self, client: viser.ClientHandle) -> None:
        session = Session(self, client)
        with self._lock:
            self.sessions[client.client_id] = session

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    def _build_scene(self) -> dict[str, scene.Waterfall]:
        """The scene's settings (sent to every client first) and the waterfalls' geometry.

        The waterfalls themselves are drawn per client after its panels (`Session`): the
        browser applies a batch touching the 3D scene only with its next frame (with
        software WebGL the first, compiling its shaders, takes seconds), and panels queued
        behind it would wait for it.
        """
        api = self.server.scene
        api.set_up_direction("+z")
        api.configure_fog(1e3, 1e4, enabled=False)  # the waterfalls are read, not a landscape
        api.configure_environment_map(None)  # colours as the colour map gives them, not reflections
        api.configure_default_lights(enabled=True, cast_shadow=False)
        table = self.results.table
        waterfalls = {}
        for k, (name, spec) in enumerate(self.results.spectra.items()):
            column = f"f0_{STEMS[name]}_hz"
            track = (
                (table["time_s"].to_numpy(float), table[column].to_numpy(float))
                if column in table
                else None
            )
            waterfalls[name] = scene.waterfall(spec, k, track)
        api.on_click()(self._on_scene_click)
        self.view_centre, self.view_extent = scene.framing(len(waterfalls))
        self.server.initial_camera.fov = VIEW_FOV_RAD
        self.server.initial_camera.look_at = self.view_centre
        # framed for the narrowest view the layout leaves (420 x 800 px at 1280 x 800); each
        # client is framed again for its own view once it reports its size (`Session`)
        self.server.initial_camera.position = self.camera_position(NARROWEST_VIEW)
        return waterfalls

    def camera_position(self, aspect: float) -> tuple[float, float, float]:
        """Where the camera frames the waterfalls in a view of `aspect` (width / height)."""
        return scene.camera_position(self.view_centre, self.view_extent, VIEW_FOV_RAD, aspect)

    def _on_scene_click(self, event: viser.SceneClickEvent) -> None:
        """A click on a waterfall selects the window at that time (the ray meets z = 0)."""
        session = self.sessions.get(event.client_id)
        time_s = scene_click_time(self.surfaces, event.ray_origin, event.ray_direction)
        if session is not None and time_s is not None:
            session.select_time(time_s)


def scene_click_time(
    surfaces: dict[str, scene.Surface], origin: Sequence[float], direction: Sequence[float]
) -> float | None:
    """The time under a click ray on the waterfalls' floor (z = 0), or None if it misses."""
    o, d = np.asarray(origin, dtype=float), np.asarray(direction, dtype=float)
    if (
        not surfaces
        or not (np.isfinite(o).all() and np.isfinite(d).all())
        or abs(d[2]) < _PARALLEL
        or o[2] * d[2] >= 0
    ):
        return None
    hit = o + d * (-o[2] / d[2])
    nearest = min(surfaces.values(), key=lambda s: abs(hit[1] - (s.y0 + scene.SIZE[1] / 2)))
    return nearest.time_at(float(hit[0]))


def compare_choices(folder: Path, given: Sequence[Path]) -> dict[str, Path]:
    """Folders a client may overlay: those given, and analysis folders under `folder`."""
    found = list(given)
    base = folder.resolve()
    for depth in range(1, MAX_COMPARE_DEPTH + 1):
        found += sorted(p.parent for p in base.glob("/".join(["*"] * depth) + "/summary.json"))
    out: dict[str, Path] = {}
    for path in found:
        resolved = path.resolve()
        if resolved != base and (resolved / "summary.json").is_file():
            out.setdefault(str(path), resolved)
    return out


def serve(
    folder: Path,
    *,
    host: str,
    port: int,
    compare: Sequence[Path] | Path | None,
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
