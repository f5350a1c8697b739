"""The dashboard in headless Chromium on the results of a 1-hour log.

    python -m benchmarks.bench_viewer [--minutes N] [--results DIR] [--before] [--fixed-panels]

Measures, in the browser at 1600 x 1000: time from opening the page until it is usable
(connected, the window's charts drawn, its text shown) and, over 15 moves of the window
selector each way (next button, a click on the slider's track, ↑ in the slider's number
box, a click on the 3D waterfall, → on the slider's thumb), the median time until the
page shows the new window (its text and charts arrive in one update; the time charts'
cursors and the waterfall's highlight follow 0.3 s after the last move). Targets: usable
within 3 s, updates within 100 ms. Also printed per path: the server's CPU time per
selection, the browser's CPU time until the new window showed (all of Chromium's processes:
steadier than wall time on a loaded machine), the page's main-thread CPU time in that span
(Chrome's `Performance.getMetrics` TaskDuration; it includes Playwright's polling of the
page's text) and the bytes the browser received for it;
and whether the 3D camera stayed
still during the keyboard paths (it must: `trfc.viewer.keys`).

Chromium here renders WebGL in software (SwiftShader): every 3D frame blocks the page's
main thread (viser draws a frame each second, and after each pointer event on the view).

`--before` first runs every path with the dashboard sending every chart again on each
selection (as before it skipped the charts whose data did not change), in the same run, and
prints both. `--fixed-panels` likewise first runs them with the charts panel kept at its
540 px (as before it widened to leave the 3D view a third of the window: 732 px of 1600
then, 533 now) and prints both.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser
from playwright.sync_api import TimeoutError as PlaywrightTimeout
from trfc.pipeline.analyze import analyze_log
from trfc.reports.results import write_results
from trfc.simulation.writers import write_drive
from trfc.viewer import dashboard, layout
from trfc.viewer.dashboard import Dashboard, Session, update_chart

from benchmarks.common import hour_like_drive
from tests.browser import browser_page

KEYBOARD = ("slider's number box, ↑ key (keyboard)", "slider thumb, ← / → key (keyboard)")
DRAWN = "[...document.querySelectorAll('.uplot')].filter(u => [...u.querySelectorAll('canvas')].some(c => c.width > 100)).length"
SHOWN = "document.body.innerText.includes('({} of {})')"
CANVAS = "(() => { const c = [...document.querySelectorAll('canvas')].filter(c => !c.closest('.uplot')).sort((a, b) => b.width - a.width)[0].getBoundingClientRect(); return {x: c.x, y: c.y, width: c.width, height: c.height}; })()"


def browser_cpu_s() -> float:
    """CPU time so far of this process's descendants (the Playwright driver, Chromium's
    processes: renderer, GPU with its software WebGL) [s]; on a loaded machine a steadier
    measure of a path's cost than its wall time."""
    children: dict[int, list[int]] = {}
    ticks: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        pid = int(stat.parent.name)
        children.setdefault(int(fields[1]), []).append(pid)
        ticks[pid] = int(fields[11]) + int(fields[12])  # utime + stime
    total, todo = 0, list(children.get(os.getpid(), []))
    while todo:
        pid = todo.pop()
        total += ticks.get(pid, 0)
        todo += children.get(pid, [])
    return total / os.sysconf("SC_CLK_TCK")


def results_folder(tmp: Path, minutes: int) -> Path:
    drive = hour_like_drive(minutes)
    log = tmp / "long.csv"
    write_drive(drive, log)
    out = tmp / "results"
    write_results(analyze_log(log), out)
    return out


def baseline() -> tuple[float, list[float], list[float]]:
    """viser alone, in the same browser at the same moment: a slider, a button and a text.

    The time until that page is usable, the latency of ↑ in the slider's number box and of
    a mouse click on the button (which steps the slider) are what any viser dashboard costs
    here; the dashboard's numbers are given as ratios to them (the machine's load changes
    both alike): keyboard paths to the key, mouse paths to the click.
    """
    server = viser.ViserServer(host="127.0.0.1", port=8766, verbose=False)
    slider = server.gui.add_slider("window", min=1, max=100000, step=1, initial_value=500)
    button = server.gui.add_button("next")
    text = server.gui.add_markdown("(500 of 100000)")
    slider.on_update(lambda _: setattr(text, "content", f"({slider.value} of 100000)"))
    button.on_click(lambda _: setattr(slider, "value", slider.value + 1))
    try:
        with browser_page(1600, 1000) as page:
            start = time.perf_counter()
            page.goto(f"http://127.0.0.1:{server.get_port()}")
            page.wait_for_function(SHOWN.format(500, 100000), timeout=60000)
            usable = time.perf_counter() - start
            box = page.locator(".mantine-NumberInput-input").first
            keys, clicks = [], []
            for _ in range(15):
                current = int(slider.value)
                start = time.perf_counter()
                box.press("ArrowUp")
                page.wait_for_function(SHOWN.format(current + 1, 100000), timeout=60000, polling=5)
                keys.append(time.perf_counter() - start)
            place = page.get_by_role("button", name="next").bounding_box()
            for _ in range(15):
                current = int(slider.value)
                start = time.perf_counter()
                page.mouse.click(place["x"] + place["width"] / 2, place["y"] + place["height"] / 2)
                page.wait_for_function(SHOWN.format(current + 1, 100000), timeout=60000, polling=5)
                clicks.append(time.perf_counter() - start)
    finally:
        server.stop()
    return usable, keys, clicks


def resend(handle: viser.GuiUplotHandle, data: tuple[np.ndarray, ...]) -> bool:
    """`trfc.viewer.dashboard.update_chart` as it was: the data sent whether changed or not."""
    handle.data = data
    return True


@dataclass
class Run:
    """One run of the dashboard's selection paths."""

    usable: float
    ready: float
    rows: int
    at_start: int
    latencies: dict[str, list[float]]
    server_ms: dict[str, float]
    kilobytes: dict[str, float]
    camera_moved: dict[str, bool]
    browser_ms: dict[str, float]
    main_ms: dict[str, float]
    view_px: float


def fixed(window: float, main: int, narrowest: int) -> int:
    """`trfc.viewer.layout.charts_width` as it was: the charts panel keeps its width."""
    del window, main
    return narrowest


def measure(folder: Path, *, resend_all: bool = False, fixed_panels: bool = False) -> Run:
    """Open the dashboard of `folder` in the browser and time every selection path."""
    cpu: list[float] = []
    select = Session.select

    def timed_select(session: Session, value: object) -> None:
        begin = time.thread_time()
        select(session, value)
        cpu.append(time.thread_time() - begin)

    Session.select = timed_select  # type: ignore[method-assign]
    if resend_all:  # the dashboard before: every chart sent again on every selection
        dashboard.update_chart = resend
    charts_width = layout.charts_width
    if fixed_panels:  # the layout before: the charts panel 540 px wide in any window
        layout.charts_width = fixed
    start = time.perf_counter()
    board = Dashboard(folder, port=8765)
    ready = time.perf_counter() - start
    rows = len(board.results.table)
    try:
        with browser_page(1600, 1000) as page:
            received: list[int] = []
            page.on(
                "websocket",
                lambda ws: ws.on("framereceived", lambda data: received.append(len(data))),
            )
            start = time.perf_counter()
            page.goto(board.url)
            page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=60000)
            page.wait_for_function(SHOWN.format(rows // 2 + 1, rows), timeout=60000)
            page.wait_for_function(f"{DRAWN} >= 5", timeout=60000)
            usable = time.perf_counter() - start
            at_start = sum(received)
            page.wait_for_timeout(1000)  # the panels fitted to the window (trfc.viewer.layout)
            view_px = page.evaluate(CANVAS)["width"]

            def dismiss() -> None:
                """Close viser's notices ("WebGL is running in software" may come late and
                cover the ◀ ▶ buttons)."""
                page.evaluate(  # a script's click: no wait on a notice already closing
                    "document.querySelectorAll('.mantine-Notification-closeButton')"
                    ".forEach(b => b.click())"
                )
                # gone, not fading out: a fading notice still takes the clicks under it
                page.wait_for_function(
                    "!document.querySelector('.mantine-Notification-root')", timeout=10000
                )

            session = next(iter(board.sessions.values()))
            # the page numbers windows from 1; wait until it no longer shows the current one
            moved = "!document.body.innerText.includes('({} of {})')"
            latencies, server_ms, kilobytes, camera_moved, browser_ms = {}, {}, {}, {}, {}
            main_ms: dict[str, float] = {}
            cdp = page.context.new_cdp_session(page)
            cdp.send("Performance.enable", {"timeDomain": "threadTicks"})

            def main_thread_s() -> float:
                """CPU time so far of the page's main thread (its tasks: scripts, React,
                uPlot, layout, WebGL frames and their read-back) [s]."""
                metrics = cdp.send("Performance.getMetrics")["metrics"]
                return next(m["value"] for m in metrics if m["name"] == "TaskDuration")

            track_root = page.locator(".mantine-Slider-root").first
            number_box = page.locator(".mantine-NumberInput-input").first
            thumb = page.locator("[role=slider]").first

            def track_click(k: int) -> None:  # a new spot on the track each time
                track = track_root.bounding_box()  # where it is now: the panel may scroll
                x = track["x"] + track["width"] * (0.3 + 0.02 * k)
                page.mouse.click(x, track["y"] + track["height"] / 2)

            def button_click(_: int) -> None:  # a plain click, as a user's, where it is now
                box = page.get_by_role("button", name="next ▶").bounding_box()
                page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)

            def waterfall_click(k: int) -> None:  # across the view: a new time each click
                canvas = page.evaluate(CANVAS)  # where it is now: the panels may resize it
                x = canvas["x"] + canvas["width"] * (0.3 + 0.03 * k)
                page.mouse.click(x, canvas["y"] + canvas["height"] * 0.4)

            def thumb_key(_: int) -> None:  # away from the end the waterfall may have left
                at_end = session.index + 1 > rows // 2
                thumb.press("ArrowLeft" if at_end else "ArrowRight")

            for label, act in (
                ("next ▶ button, mouse click", button_click),
                ("slider, mouse click on the track", track_click),
                (KEYBOARD[0], lambda _: number_box.press("ArrowUp")),
                ("3D waterfall, mouse click", waterfall_click),
                (KEYBOARD[1], thumb_key),
            ):
                times, selections, sizes, browser, main_thread = [], [], [], [], []
                camera = np.array(session.client.camera.position)
                for k in range(15):
                    current = session.index + 1
                    dismiss()
                    cpu.clear()
                    before = len(received)
                    cpu_before, main_before = browser_cpu_s(), main_thread_s()
                    start = time.perf_counter()
                    act(k)
                    try:
                        page.wait_for_function(
                            moved.format(current, rows), timeout=60000, polling=5
                        )
                    except PlaywrightTimeout as err:
                        message = (
                            f"{label}, move {k + 1}: the page still shows window {current} "
                            f"after 60 s (server: window {session.index + 1})"
                        )
                        raise SystemExit(message) from err
                    times.append(time.perf_counter() - start)
                    browser.append(browser_cpu_s() - cpu_before)
                    main_thread.append(main_thread_s() - main_before)
                    selections.append(max(cpu, default=0.0))  # select nests on the slider
                    sizes.append(sum(received[before:]))
                latencies[label] = times
                server_ms[label] = 1000 * statistics.median(selections)
                kilobytes[label] = statistics.median(sizes) / 1000
                browser_ms[label] = 1000 * statistics.median(browser)
                main_ms[label] = 1000 * statistics.median(main_thread)
                camera_moved[label] = not np.allclose(
                    np.array(session.client.camera.position), camera, atol=1e-6
                )
    finally:
        board.stop()
        Session.select = select  # type: ignore[method-assign]
        dashboard.update_chart = update_chart
        layout.charts_width = charts_width
    return Run(
        usable,
        ready,
        rows,
        at_start,
        latencies,
        server_ms,
        kilobytes,
        camera_moved,
        browser_ms,
        main_ms,
        view_px,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=int, default=60)
    parser.add_argument(
        "--results", type=Path, help="reuse (or first write) the results folder here"
    )
    parser.add_argument(
        "--fixed-panels",
        action="store_true",
        help="first run the paths with the charts panel fixed at 540 px (as before it widened "
        "in a wide window) and print both",
    )
    parser.add_argument(
        "--before",
        action="store_true",
        help="first run the paths with every chart sent again on each selection (as before "
        "the dashboard skipped unchanged charts) and print both",
    )
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        if args.results is not None and (args.results / "results" / "summary.json").is_file():
            folder = args.results / "results"
        else:
            folder = results_folder(args.results or Path(tmp), args.minutes)
        # the dashboard as it was first (--before), then as it is, one after the other
        before = measure(folder, resend_all=True) if args.before else None
        old_layout = measure(folder, fixed_panels=True) if args.fixed_panels else None
        run = measure(folder)
    base_usable, base_keys, base_clicks = baseline()
    key, click = statistics.median(base_keys), statistics.median(base_clicks)
    print(
        f"results of a {args.minutes}-minute log: {run.rows} estimate times; server start "
        f"{run.ready:.2f} s; {run.at_start / 1e6:.2f} MB received until usable; 3D view "
        f"{run.view_px:.0f} px wide of 1600\n"
        f"baseline, viser alone (a slider and a text) in the same run: usable {base_usable:.2f} s, "
        f"↑ in the number box {1000 * key:.0f} ms, mouse click on a button {1000 * click:.0f} ms "
        "(medians of 15)\n"
    )
    print("| measure | value | × baseline (its key or click) | target |\n|---|---|---|---|")
    print(
        f"| page usable (connected, charts drawn) | {run.usable:.2f} s | {run.usable / base_usable:.1f} | ≤ 3 s {'met' if run.usable <= 3 else 'NOT met'} |"
    )
    for label, times in run.latencies.items():
        median = statistics.median(times)
        verdict = "met" if median <= 0.1 else "NOT met"
        if label in KEYBOARD and run.camera_moved[label]:
            verdict = "NOT met (the 3D camera turned)"
        print(
            f"| {label} → new window shown (median of 15) | {1000 * median:.0f} ms (max {1000 * max(times):.0f} ms) | {median / (key if label in KEYBOARD else click):.1f} | ≤ 100 ms {verdict} |"
        )
    print(
        "\n| path | server CPU per selection | browser CPU until shown | page main thread CPU "
        "until shown | received until shown | 3D camera |\n|---|---|---|---|---|---|"
    )
    for label in run.latencies:
        still = "turned" if run.camera_moved[label] else "still"
        print(
            f"| {label} | {run.server_ms[label]:.1f} ms | {run.browser_ms[label]:.0f} ms | {run.main_ms[label]:.0f} ms | {run.kilobytes[label]:.0f} kB | {still if label in KEYBOARD else '-'} |"
        )
    if before is not None:
        print(
            "\nBefore (--before: every chart sent again on every selection), same run, medians:\n"
            "| path | shown before | shown now | now / before | main thread before | now "
            "| received before | now |\n|---|---|---|---|---|---|---|---|"
        )
        for label, times in run.latencies.items():
            was, now = statistics.median(before.latencies[label]), statistics.median(times)
            print(
                f"| {label} | {1000 * was:.0f} ms | {1000 * now:.0f} ms | {now / was:.2f} | {before.main_ms[label]:.0f} ms | {run.main_ms[label]:.0f} ms | {before.kilobytes[label]:.0f} kB | {run.kilobytes[label]:.0f} kB |"
            )
    if old_layout is not None:
        print(
            f"\nFixed panels (--fixed-panels: the charts panel 540 px, the 3D view "
            f"{old_layout.view_px:.0f} px; now {run.view_px:.0f} px), same run, medians:\n"
            "| path | shown, fixed panels | shown now | now / fixed | × baseline fixed | now "
            "| browser CPU fixed | now |\n|---|---|---|---|---|---|---|---|"
        )
        for label, times in run.latencies.items():
            was, now = statistics.median(old_layout.latencies[label]), statistics.median(times)
            base = key if label in KEYBOARD else click
            print(
                f"| {label} | {1000 * was:.0f} ms | {1000 * now:.0f} ms | {now / was:.2f} | {was / base:.1f} | {now / base:.1f} | {old_layout.browser_ms[label]:.0f} ms | {run.browser_ms[label]:.0f} ms |"
            )
        print(
            f"| page usable | {old_layout.usable:.2f} s | {run.usable:.2f} s | "
            f"{run.usable / old_layout.usable:.2f} | {old_layout.usable / base_usable:.1f} | "
            f"{run.usable / base_usable:.1f} | - | - |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
