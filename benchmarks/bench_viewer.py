"""The dashboard in headless Chromium on the results of a 1-hour log.

    python -m benchmarks.bench_viewer [--minutes N]

Measures, in the browser: time from opening the page until it is usable (connected, time
charts drawn) and, over 15 moves of the window selector, the median time until the page
shows the new window (its text and spectrum arrive in the same update). Targets: usable
within 3 s, updates within 100 ms. Chromium here renders WebGL in software (SwiftShader), so
the 3D waterfall's canvas costs the page's main thread far more than on a GPU.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import hour_like_drive
from reports.results import write_results
from tests.browser import browser_page
from trfc_cli.analyze import analyze_log
from trfc_cli.simulation.writers import write_drive
from viewer.dashboard import Dashboard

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
                for label, control, action in (
                    ("next ▶ button", page.get_by_role("button", name="next ▶"), "click"),
                    ("slider, arrow key", page.locator("[role=slider]").first, "press"),
                ):
                    times = []
                    for _ in range(15):
                        current = board.index + 1
                        start = time.perf_counter()
                        control.click() if action == "click" else control.press("ArrowRight")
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
        print(
            f"| {label} → new window shown (median of 15) | {1000 * median:.0f} ms (max {1000 * max(times):.0f} ms) | ≤ 100 ms {'met' if median <= 0.1 else 'NOT met'} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
