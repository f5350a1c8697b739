# ruff: noqa: S104 - serving on all interfaces is what one test checks
"""The dashboard in headless Chromium: layout at two sizes, every selection path, the keyboard
and the 3D camera, the tabs; and its server (ports, Ctrl-C, downloads, compare)."""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import viser
from trfc.viewer import layout, scene
from trfc.viewer.dashboard import CHARTS_WIDTH, MAIN_WIDTH, Dashboard, Session
from trfc.viewer.window import model_response

from tests.browser import browser_page
from tests.viewer.conftest import free_port

DRAWN = (
    "[...document.querySelectorAll('.uplot')].filter(u =>"
    " [...u.querySelectorAll('canvas')].some(c => c.width > 100 && c.height > 50)).length"
)
SIZES = ((1600, 1000), (1280, 800))


def _bindable(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


def _shown(page, k, n):
    page.wait_for_function(
        f"document.body.innerText.includes('({k} of {n})')", timeout=15000, polling=20
    )


def _open(page, board):
    page.goto(board.url)
    page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=30000)
    n = len(board.results.table)
    _shown(page, n // 2 + 1, n)
    page.wait_for_function(f"{DRAWN} >= 5", timeout=30000)
    _wait(lambda: len(board.sessions) == 1)
    return next(iter(board.sessions.values()))


def _wait_framed(page, board, session):
    """Wait until the camera frames the waterfalls for the page's 3D view (the browser
    reports its size two or three times as the panels open; each is framed again)."""
    view = page.evaluate(
        "(() => { const r = [...document.querySelectorAll('canvas')].filter(c => !c.closest('.uplot'))"
        ".sort((a, b) => b.width - a.width)[0].getBoundingClientRect(); return r.width / r.height; })()"
    )
    camera = session.client.camera
    _wait(
        lambda: (
            abs(session._aspect - view) <= 0.03
            and np.allclose(camera.position, board.camera_position(session._aspect), atol=1e-2)
        ),
        timeout=30,
    )


def _wait(predicate, timeout=15.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _box(page, title):
    """Bounding box of the plot area of the uPlot chart titled `title`."""
    return page.evaluate(
        "t => { const u = [...document.querySelectorAll('.uplot')].find(u =>"
        " (u.querySelector('.u-title') || {}).textContent === t);"
        " const r = u.querySelector('.u-over').getBoundingClientRect();"
        " return {x: r.x, y: r.y, width: r.width, height: r.height}; }",
        title,
    )


def _screenshot(page, tmp_path, name):
    path = tmp_path / name
    for note in page.locator(".mantine-Notification-closeButton").all():
        note.click()  # "software WebGL" notices of the headless browser
    page.screenshot(path=path)
    folder = os.environ.get("TRFC_SCREENSHOTS")
    if folder:
        page.screenshot(path=Path(folder) / name)
    assert path.stat().st_size > 10_000


@pytest.mark.parametrize(("width", "height"), SIZES)
def test_layout_is_readable(dashboard, tmp_path, width, height):
    with browser_page(width, height) as page:
        session = _open(page, dashboard)
        # the waterfalls framed for this view, not for the narrowest (at 1600 they filled
        # only part of it)
        _wait_framed(page, dashboard, session)
        mag = _box(page, "steering: |H1| [rad/s per A] with ±2σ band, fitted models")
        phase = _box(page, "steering: phase of H1 [°]")
        coherence = _box(page, "steering: coherence γ² [1]")
        canvas = page.evaluate(
            "Math.max(...[...document.querySelectorAll('canvas')].filter(c => !c.closest('.uplot'))"
            ".map(c => c.getBoundingClientRect().width))"
        )
        text = page.inner_text("body")
        _screenshot(page, tmp_path, f"dashboard-{width}x{height}.png")
    # separate charts on one frequency axis: the same plot-area columns, stacked
    assert mag["width"] >= 400  # the plot area in the 540 px panel (or wider)
    for other in (phase, coherence):
        assert other["x"] == pytest.approx(mag["x"], abs=1)
        assert other["width"] == pytest.approx(mag["width"], abs=1)
    assert mag["y"] < phase["y"] < coherence["y"]
    # the 3D view keeps room between the panels: at 1280 x 800 it was 272 px (21 %), too
    # narrow to read the spectrograms' time axis; now a third of the window or more
    assert canvas >= 0.3 * width
    # and about a third in a wider window too, the charts panel widened (its WebGL frames
    # cost less with fewer pixels: trfc.viewer.layout): 533 of 1600 px, 412 of 1280
    charts = layout.charts_width(width, MAIN_WIDTH, CHARTS_WIDTH)
    assert canvas == pytest.approx(width - MAIN_WIDTH - layout.DOCK_CHROME - charts, abs=2)
    assert canvas <= 0.34 * width
    for expected in ("current std [A]", "input share [1]", "model f0 [Hz]", "± ", "ζ [1]"):
        assert expected in text


INK_AT_TOP = """t => {
  const u = [...document.querySelectorAll('.uplot')].find(u =>
    (u.querySelector('.u-title') || {}).textContent === t);
  const canvas = u.querySelector('canvas');
  const left = u.querySelector('.u-over').getBoundingClientRect().left
    - canvas.getBoundingClientRect().left;
  const scale = canvas.width / canvas.getBoundingClientRect().width;
  const rows = canvas.getContext('2d').getImageData(0, 0, Math.floor(left * scale), 3).data;
  let ink = 0;
  for (let i = 3; i < rows.length; i += 4) ink += rows[i] > 64 ? 1 : 0;
  return ink;
}"""
"""Pixels with ink in the top 3 rows of a chart's canvas left of its plot area (where the
y tick labels are): a label cut by the canvas' top edge has ink there."""


@pytest.mark.parametrize(("width", "height"), SIZES)
def test_top_tick_labels_lie_inside_the_charts(dashboard, width, height):
    # the defect: the calibration chart's top y label "8" and the steering f0 chart's top
    # "3" were cut in half by the canvas' top edge (uPlot's padding at the top was 0)
    titles = {
        "over time": ("μ [1] against time [s]",
                      "steering f0 [Hz] against time [s] (dots: refused windows)"),
        "calibration": ("steering: f0² [Hz²] against μ [1] (ct method)",
                        "wheel: f0² [Hz²] against μ [1] (ct method)"),
        "steering window": ("steering: |H1| [rad/s per A] with ±2σ band, fitted models",
                            "steering: phase of H1 [°]", "steering: coherence γ² [1]"),
    }  # fmt: skip
    with browser_page(width, height) as page:
        _open(page, dashboard)
        for tab, names in titles.items():
            page.get_by_role("tab", name=tab).click()
            for title in names:
                page.wait_for_function(
                    f"[...document.querySelectorAll('.uplot')].some(u => (u.querySelector('.u-title') || {{}}).textContent === {title!r} && u.querySelector('canvas').width > 100)",
                    timeout=10000,
                )
            page.wait_for_timeout(300)  # drawn on the next frame
            for title in names:
                assert page.evaluate(INK_AT_TOP, title) == 0, title


def test_panels_reach_the_browser_before_the_waterfalls(dashboard, monkeypatch):
    events = []

    def recorded(owner, attribute, event):
        original = getattr(owner, attribute)

        def call(*args, **kwargs):
            events.append(event)
            return original(*args, **kwargs)

        monkeypatch.setattr(owner, attribute, call)

    recorded(viser.ClientHandle, "flush", "flush")
    recorded(viser.GuiApi, "add_uplot", "chart")
    recorded(scene, "draw", "waterfall")
    with browser_page(1280, 800) as page:
        _open(page, dashboard)  # and the panels' charts are drawn
    first = events.index("waterfall")
    last_chart = len(events) - 1 - events[::-1].index("chart")
    # every chart was sent, in a batch of its own, before the first waterfall (a batch
    # touching the 3D scene waits for the browser's next WebGL frame, and what is queued
    # behind it too)
    assert last_chart < first
    assert "flush" in events[last_chart:first]
    assert events.count("waterfall") == len(dashboard.results.spectra)


def test_every_selection_path_moves_the_window(dashboard):
    n = len(dashboard.results.table)
    with browser_page(1600, 1000) as page:
        session = _open(page, dashboard)
        start = session.index
        page.get_by_role("button", name="next ▶").click()
        _shown(page, start + 2, n)
        page.get_by_role("button", name="◀ previous").click()
        page.get_by_role("button", name="◀ previous").click()
        _shown(page, start, n)
        number_box = page.locator(".mantine-NumberInput-input").first
        for _ in range(3):
            number_box.press("ArrowUp")
        _shown(page, start + 3, n)
        assert session.index == start + 2
        track = page.locator(".mantine-Slider-root").first.bounding_box()
        page.mouse.click(track["x"] + 0.25 * track["width"], track["y"] + track["height"] / 2)
        _wait(lambda: abs(session.index - 0.25 * (n - 1)) < 0.05 * n)
        # a click on a waterfall: the ray straight down at 75 % of the steering time axis
        surface = dashboard.surfaces["steering"]
        x = 0.75 * scene.SIZE[0]
        event = SimpleNamespace(
            client_id=session.client.client_id,
            ray_origin=(x, surface.y0 + 1.0, 5.0),
            ray_direction=(0.0, 0.0, -1.0),
        )
        dashboard._on_scene_click(event)
        chosen = float(dashboard.results.table["time_s"].iloc[session.index])
        assert chosen == pytest.approx(surface.time_at(x), abs=0.05)
        _shown(page, session.index + 1, n)
    # what the charts show is that window's
    spec = dashboard.results.spectra["steering"]
    row = int(np.argmin(np.abs(spec.time_s - chosen)))
    np.testing.assert_allclose(
        session.frf["steering"][0].data[1][np.isfinite(session.frf["steering"][0].data[1])],
        spec.magnitude[row],
        rtol=1e-6,
    )
    window = dashboard.results.windows["steering"]
    ct = window.methods["ct"].model
    shown = session.frf["steering"][0].data
    ct_column = 5  # after x, bins, joined, +2σ, -2σ
    expected = np.abs(model_response(ct, int(spec.window[row]), shown[0]))
    np.testing.assert_allclose(shown[ct_column], expected, rtol=1e-6)


def test_arrow_keys_on_the_panel_move_the_window_not_the_camera(dashboard):
    n = len(dashboard.results.table)
    with browser_page(1600, 1000) as page:
        session = _open(page, dashboard)
        camera = session.client.camera
        _wait_framed(page, dashboard, session)  # the framing at start is over
        time.sleep(1.0)  # let the last camera reports settle
        before = np.array(camera.position)
        start = session.index
        number_box = page.locator(".mantine-NumberInput-input").first
        number_box.focus()
        for _ in range(5):
            page.keyboard.down("ArrowUp")
            time.sleep(0.15)  # held, as a user's key: the camera would move all that time
            page.keyboard.up("ArrowUp")
        _shown(page, start + 6, n)
        # the slider's thumb: not a text field, so viser's camera would take these keys too
        page.locator("[role=slider]").first.focus()
        for key in ("ArrowRight", "ArrowRight", "ArrowLeft", "ArrowRight"):
            page.keyboard.down(key)
            time.sleep(0.15)
            page.keyboard.up(key)
        _shown(page, start + 8, n)
        page.get_by_role("button", name="next ▶").focus()  # a focused button, likewise
        page.keyboard.down("ArrowLeft")
        time.sleep(0.3)
        page.keyboard.up("ArrowLeft")
        time.sleep(0.5)
        after_keys = np.array(camera.position)
        # the control: the same key held with nothing focused turns viser's camera
        page.locator("body").click(position={"x": 5, "y": 990})
        page.keyboard.down("ArrowLeft")
        time.sleep(0.6)
        page.keyboard.up("ArrowLeft")
        _wait(lambda: not np.allclose(np.array(camera.position), before, atol=1e-3), timeout=5)
    np.testing.assert_allclose(after_keys, before, atol=1e-6)
    assert session.index == start + 7


def test_tabs_over_time_calibration_and_summary(dashboard, tmp_path):
    with browser_page(1600, 1000) as page:
        _open(page, dashboard)
        page.get_by_role("tab", name="over time").click()
        page.wait_for_function(
            "[...document.querySelectorAll('.u-title')].some(t => t.textContent === 'μ [1] against time [s]')",
            timeout=10000,
        )
        assert _box(page, "μ [1] against time [s]")["width"] >= 400
        _screenshot(page, tmp_path, "dashboard-over-time.png")
        page.get_by_role("tab", name="calibration").click()
        title = "steering: f0² [Hz²] against μ [1] (ct method)"
        page.wait_for_function(
            f"[...document.querySelectorAll('.u-title')].some(t => t.textContent === '{title}')",
            timeout=10000,
        )
        assert _box(page, title)["width"] >= 400
        _screenshot(page, tmp_path, "dashboard-calibration.png")
        page.get_by_role("tab", name="summary").click()
        page.wait_for_function("document.body.innerText.includes('SHA-256')", timeout=10000)


def test_loopback_only_by_default_and_port_freed_on_stop(demo):
    port = free_port()
    board = Dashboard(demo.folder / "paper", port=port)
    assert board.server.get_host() == "127.0.0.1"
    assert board.url == f"http://127.0.0.1:{port}"
    assert board.token is None
    others = {
        ip for *_, (ip, *_) in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)
    } - {"127.0.0.1"}
    for ip in others:
        if ip.startswith("127."):
            continue
        with socket.socket() as s:
            s.settimeout(1)
            assert s.connect_ex((ip, port)) != 0, f"reachable on {ip}"
    assert not _bindable(port)
    board.stop()
    deadline = time.monotonic() + 5
    while not _bindable(port) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _bindable(port)


def test_taken_port_moves_to_the_next_and_says_so(demo):
    with socket.socket() as blocker:
        blocker.bind(("127.0.0.1", 0))
        blocker.listen()
        taken = blocker.getsockname()[1]
        board = Dashboard(demo.folder / "paper", port=taken)
        try:
            assert board.server.get_port() != taken
            assert board.url.endswith(f":{board.server.get_port()}")
        finally:
            board.stop()


def test_compare_offers_only_the_allowed_folders(dashboard, demo):
    assert list(dashboard.compare_choices.values()) == [(demo.folder / "copy").resolve()]
    session = _Headless(dashboard)
    session.load_compare(str(demo.folder / "copy"))
    assert session.compare is not None
    assert "overlaid" in session.compare_text.content
    for hostile in ("/etc", str(demo.folder / "paper" / ".."), 12, None):
        session.load_compare(hostile)
        assert "not offered" in session.compare_text.content


class _Headless:
    """The compare logic of a session, without a browser (only what load_compare touches)."""

    def __init__(self, board):
        self.board, self.compare = board, None
        self.compare_text = SimpleNamespace(content="")
        self.load_compare = Session.load_compare.__get__(self)
        self._lock = contextlib.nullcontext()
        self.client = SimpleNamespace(atomic=contextlib.nullcontext)

    def _show_window(self):
        pass

    def _move_cursors(self):
        pass


def test_download_sends_the_results(dashboard):
    sent = []
    client = SimpleNamespace(send_file_download=lambda name, content: sent.append((name, content)))
    holder = SimpleNamespace(results=dashboard.results)
    Session.download(holder, SimpleNamespace(client=client), "results.csv")
    assert sent == [("results.csv", (dashboard.results.folder / "results.csv").read_bytes())]


def test_trfc_view_prints_the_bound_url_and_stops_on_ctrl_c(demo):
    port = free_port()
    command = [
        sys.executable,
        "-m",
        "trfc",
        "view",
        str(demo.folder / "paper"),
        "--port",
        str(port),
    ]
    with subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    ) as proc:
        try:
            line = ""
            deadline = time.monotonic() + 60
            while not line.startswith("dashboard:") and time.monotonic() < deadline:
                line = proc.stdout.readline()
            assert line.strip() == f"dashboard: http://127.0.0.1:{port} (Ctrl-C to stop)"
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=20)
            assert proc.returncode == 0
            assert "WARNING" not in err
        finally:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
    assert _bindable(port)


def test_trfc_view_off_loopback_warns_and_prints_a_token(demo):
    port = free_port()
    command = [
        sys.executable,
        "-m",
        "trfc",
        "view",
        str(demo.folder / "paper"),
        "--port",
        str(port),
        "--host",
        "0.0.0.0",
    ]
    with subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    ) as proc:
        try:
            line = ""
            deadline = time.monotonic() + 60
            while not line.startswith("dashboard:") and time.monotonic() < deadline:
                line = proc.stdout.readline()
            assert line.startswith(f"dashboard: http://0.0.0.0:{port}/?token=")
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=20)
            assert "WARNING: the dashboard is served on 0.0.0.0" in err
        finally:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
