"""The viser dashboard in headless Chromium: connects, draws, follows the selector; and its server."""

import contextlib
import signal
import socket
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest
from trfc.cli.demo import run_demo
from trfc.viewer.dashboard import WATERFALL_SIZE, Dashboard

from tests.browser import browser_page


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bindable(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return run_demo(tmp_path_factory.mktemp("view") / "d")


@pytest.fixture
def dashboard(demo):
    board = Dashboard(demo.folder / "paper", port=_free_port())
    yield board
    board.stop()


DRAWN = (
    "[...document.querySelectorAll('.uplot')].filter(u =>"
    " [...u.querySelectorAll('canvas')].some(c => c.width > 100 && c.height > 50)).length"
)


def _open(page, url):
    page.goto(url)
    page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=30000)
    page.wait_for_function(f"{DRAWN} >= 3", timeout=30000)


def test_page_connects_and_charts_are_drawn(dashboard):
    with browser_page(1600, 1000) as page:
        _open(page, dashboard.url)
        page.get_by_text("Spectrum of the window, wheel").scroll_into_view_if_needed()
        page.wait_for_function(f"{DRAWN} >= 4", timeout=10000)
        charts = page.evaluate(
            "[...document.querySelectorAll('.uplot')].map(u => ({"
            " title: (u.querySelector('.u-title') || {}).textContent || '',"
            " drawn: [...u.querySelectorAll('canvas')].some(c => c.width > 100 && c.height > 50) }))"
        )
        webgl = page.evaluate(
            "[...document.querySelectorAll('canvas')].some(c => !c.closest('.uplot') && c.width > 300)"
        )
    drawn = {c["title"] for c in charts if c["drawn"]}
    assert "μ [1] against time [s]" in drawn
    assert any(t.startswith("steering f0 [Hz]") for t in drawn)
    assert any(t.startswith("wheel: |H1|") for t in drawn)
    assert webgl  # the 3D waterfall's canvas


def test_moving_the_selector_changes_the_window(dashboard):
    with browser_page(1600, 1000) as page:
        _open(page, dashboard.url)
        before_index = dashboard.index
        before = page.inner_text("body")
        assert f"(estimate {before_index + 1} of " in before
        slider = page.locator("[role=slider]").first
        slider.focus()
        for _ in range(5):
            slider.press("ArrowRight")
        page.wait_for_function(
            f"document.body.innerText.includes('(estimate {before_index + 6} of ')", timeout=10000
        )
        assert dashboard.index == before_index + 5
        # the keyboard way the README gives: ↑ in the number box beside the slider
        number_box = page.locator(".mantine-NumberInput-input").first
        for _ in range(2):
            number_box.press("ArrowUp")
        page.wait_for_function(
            f"document.body.innerText.includes('(estimate {before_index + 8} of ')", timeout=10000
        )
        assert dashboard.index == before_index + 7
        # a click on the slider's track picks the window at that fraction of the log
        track = page.locator(".mantine-Slider-root").first.bounding_box()
        page.mouse.click(track["x"] + 0.25 * track["width"], track["y"] + track["height"] / 2)
        page.wait_for_function(
            f"!document.body.innerText.includes('(estimate {before_index + 8} of ')", timeout=10000
        )
        n = len(dashboard.results.table)
        assert abs(dashboard.index - 0.25 * (n - 1)) < 0.05 * n
    # the spectrum shown is that window's
    spec = dashboard.results.spectra["steering"]
    time_s = float(dashboard.results.table["time_s"].iloc[dashboard.index])
    row = int(np.argmin(np.abs(spec.time_s - time_s)))
    np.testing.assert_allclose(dashboard.spectrum_charts["steering"].data[1], spec.magnitude[row])


def test_loopback_only_by_default_and_port_freed_on_stop(demo):
    port = _free_port()
    board = Dashboard(demo.folder / "paper", port=port)
    assert board.server.get_host() == "127.0.0.1"
    assert board.url == f"http://127.0.0.1:{port}"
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


def test_click_on_a_waterfall_selects_that_time(dashboard):
    name = "steering"
    t_lo, t_hi, y0 = dashboard._scene_extent[name]
    target = t_lo + 0.75 * (t_hi - t_lo)
    x = 0.75 * WATERFALL_SIZE[0]
    event = SimpleNamespace(ray_origin=(x, y0 + 1.0, 5.0), ray_direction=(0.0, 0.0, -1.0))
    dashboard._on_scene_click(event)
    chosen = float(dashboard.results.table["time_s"].iloc[dashboard.index])
    assert chosen == pytest.approx(target, abs=0.05)


def test_compare_overlays_a_second_folder(dashboard, demo, tmp_path):
    dashboard.load_compare(demo.folder / "paper")
    compare = dashboard.mu_chart.data[-2]
    assert np.isfinite(compare).mean() > 0.5
    dashboard.load_compare(tmp_path)
    assert "cannot load" in dashboard.compare_text.content


def test_download_sends_the_results(dashboard):
    sent = []
    client = SimpleNamespace(send_file_download=lambda name, content: sent.append((name, content)))
    dashboard._download(SimpleNamespace(client=client), "results.csv")
    assert sent == [("results.csv", (dashboard.results.folder / "results.csv").read_bytes())]


def test_trfc_view_prints_the_bound_url_and_stops_on_ctrl_c(demo):
    port = _free_port()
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
            proc.communicate(timeout=20)
            assert proc.returncode == 0
        finally:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
    assert _bindable(port)
