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
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from reports.results import write_results
from tests.browser import browser_page
from trfc_cli.analyze import analyze_log
from trfc_cli.simulation.scenarios import MuStep
from trfc_cli.simulation.simulate import (
    SampledSignal,
    SensorSettings,
    SimulationSettings,
    simulate_drive,
)
from trfc_cli.simulation.vehicle import PRESETS
from trfc_cli.simulation.writers import write_drive
from viewer.dashboard import Dashboard

DRAWN = "[...document.querySelectorAll('.uplot')].filter(u => [...u.querySelectorAll('canvas')].some(c => c.width > 100)).length"


def results_folder(tmp: Path, minutes: int) -> Path:
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8), MuStep(30.0, 0.2)),
        duration_s=60.0,
        seed=5,
        sensors=SensorSettings(output_noise=0.1, common_clock_hz=1000.0),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    signals = {
        n: SampledSignal(
            n,
            s.unit,
            np.concatenate([s.time_s + 60.0 * k for k in range(minutes)]),
            np.tile(s.values, minutes),
        )
        for n, s in drive.signals.items()
    }
    log = tmp / "long.csv"
    write_drive(dataclasses.replace(drive, signals=signals), log)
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
                slider = page.locator("[role=slider]").first
                slider.focus()
                latencies = []
                for _ in range(15):
                    target = board.index + 2  # the page shows estimate numbers from 1
                    start = time.perf_counter()
                    slider.press("ArrowRight")
                    page.wait_for_function(
                        f"[...document.querySelectorAll('p')].some(e => e.textContent.includes('(estimate {target} of '))",
                        timeout=60000,
                        polling=5,
                    )
                    latencies.append(time.perf_counter() - start)
        finally:
            board.stop()
    median = statistics.median(latencies)
    print(
        f"results of a {args.minutes}-minute log: {rows} estimate times; server start {ready:.2f} s\n"
    )
    print("| measure | value | target |\n|---|---|---|")
    print(
        f"| page usable (connected, charts drawn) | {usable:.2f} s | ≤ 3 s {'met' if usable <= 3 else 'NOT met'} |"
    )
    print(
        f"| selector move → new window shown (median of 15) | {1000 * median:.0f} ms (max {1000 * max(latencies):.0f} ms) | ≤ 100 ms {'met' if median <= 0.1 else 'NOT met'} |"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
