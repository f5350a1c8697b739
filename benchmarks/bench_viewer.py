"""The dashboard in headless Chromium on the results of a 1-hour log.

    python -m benchmarks.bench_viewer [--minutes N]

Measures, in the browser: time from opening the page until it is usable (connected, time
charts drawn) and, over 15 moves of the window selector each way (next button, a click on
the slider's track, ↑ in the slider's number box, → on the slider's thumb), the median
time until the page shows the new window (its text and spectrum arrive in the same
update). Targets: usable within 3 s, updates within 100 ms.

Chromium here renders WebGL in software (SwiftShader). viser's keyboard camera controls
take arrow keys from any element that is not an input field, so → on the slider's thumb
also turns the 3D camera, and the frame that follows blocks the page's main thread
(60 ms with an empty scene here, 100-500 ms with the waterfalls) before the new window
can be shown: that path is measured and reported, not held to the target.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from trfc.pipeline.analyze import analyze_log
from trfc.reports.results import write_results
from trfc.simulation.writers import write_drive
from trfc.viewer.dashboard import Dashboard

from benchmarks.common import hour_like_drive
from tests.browser import browser_page

THUMB_KEYS = "slider thumb, → key"
DRAWN = "[...document.querySelectorAll('.uplot')].filter(u => [...u.querySelectorAll('canvas')].some(c => c.width > 100)).length"


def results_folder(tmp: Path, minutes: int) -> Path:
    drive = hour_like_drive(minutes)
    log = tmp / "long.csv"
    write_drive(drive, log)
    out = tmp / "results"
    write_results(analyze_log(log), out)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=int, default=60)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = results_folder(Path(tmp), args.minutes)
        start = time.perf_counter()
        board = Dashboard(folder, port=8765)
        ready = time.perf_counter() - start
        rows = len(board.results.table)
        try:
            with browser_page(1600, 1000) as page:
                start = time.perf_counter()
                page.goto(board.url)
                page.wait_for_function(
                    "!document.body.innerText.includes('Connecting')", timeout=60000
                )
                page.wait_for_function(f"{DRAWN} >= 3", timeout=60000)
                usable = time.perf_counter() - start
                # the page numbers estimates from 1; wait until it no longer shows the current one
                moved = "![...document.querySelectorAll('p')].some(e => e.textContent.includes('(estimate {} of '))"
                latencies = {}
                track_root = page.locator(".mantine-Slider-root").first
                number_box = page.locator(".mantine-NumberInput-input").first
                thumb = page.locator("[role=slider]").first

                def track_click(k: int) -> None:  # a new spot on the track each time
                    track = track_root.bounding_box()  # where it is now: the panel may scroll
                    x = track["x"] + track["width"] * (0.3 + 0.02 * k)
                    page.mouse.click(x, track["y"] + track["height"] / 2)

                for label, act in (
                    ("next ▶ button", lambda _: page.get_by_role("button", name="next ▶").click()),
                    ("slider, mouse click on the track", track_click),
                    ("slider's number box, ↑ key", lambda _: number_box.press("ArrowUp")),
                    (THUMB_KEYS, lambda _: thumb.press("ArrowRight")),
                ):
                    times = []
                    for k in range(15):
                        current = board.index + 1
                        start = time.perf_counter()
                        act(k)
                        page.wait_for_function(moved.format(current), timeout=60000, polling=5)
                        times.append(time.perf_counter() - start)
                    latencies[label] = times
        finally:
            board.stop()
    print(
        f"results of a {args.minutes}-minute log: {rows} estimate times; server start {ready:.2f} s\n"
    )
    print("| measure | value | target |\n|---|---|---|")
    print(
        f"| page usable (connected, charts drawn) | {usable:.2f} s | ≤ 3 s {'met' if usable <= 3 else 'NOT met'} |"
    )
    for label, times in latencies.items():
        median = statistics.median(times)
        verdict = "met" if median <= 0.1 else "NOT met"
        if label == THUMB_KEYS:
            verdict = "- (viser turns the 3D camera on arrow keys outside input fields)"
        print(
            f"| {label} → new window shown (median of 15) | {1000 * median:.0f} ms (max {1000 * max(times):.0f} ms) | ≤ 100 ms {verdict} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
