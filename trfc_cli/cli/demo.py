"""`trfc demo`: the whole job on simulated logs, from calibration runs to fused μ.

Simulates the calibration runs (compacted snow μ 0.2, cement μ 0.8) and the paper's Sec. 5
drive (μ 0.8 → 0.2 at 9 s), calibrates on the first two, analyzes the third, writes the HTML
reports, and returns what a user would look at.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from trfc.friction.calibration import Calibration
from trfc.pipeline.analyze import Analysis, AnalysisSettings, analyze_log
from trfc.pipeline.calibrate import calibrate_logs
from trfc.reports.calibration_file import write_calibration
from trfc.reports.calibration_html import write_calibration_report
from trfc.reports.results import write_results
from trfc.simulation.scenarios import SCENARIOS
from trfc.simulation.simulate import SimulationSettings, simulate_drive
from trfc.simulation.vehicle import load_vehicle
from trfc.simulation.writers import write_drive

DEMO_LOGS = ("snow", "cement", "paper")


@dataclass(frozen=True)
class Demo:
    """What the demo produced."""

    folder: Path
    """Where everything is."""
    logs: dict[str, Path]
    """Simulated logs by scenario."""
    calibration_file: Path
    """The fitted calibration."""
    calibration: Calibration
    """Its content."""
    results: list[Path]
    """Result files of the paper drive."""
    analysis: Analysis
    """The paper drive's analysis."""


def run_demo(
    folder: Path,
    *,
    force: bool = False,
    seed: int = 0,
    on_step: Callable[[str], None] | None = None,
) -> Demo:
    """Simulate, calibrate and analyze into `folder` (created if needed).

    Raises:
        OutputExistsError: a file it would write exists and `force` is false.
    """
    folder.mkdir(parents=True, exist_ok=True)
    vehicle = load_vehicle("paper")
    logs = {}
    for k, name in enumerate(DEMO_LOGS):
        if on_step:
            on_step(f"simulating {name}")
        scenario = SCENARIOS[name]
        settings = SimulationSettings(
            profile=scenario.profile,
            duration_s=scenario.duration_s,
            speed_mps=scenario.speed_mps,
            seed=seed + k,
        )
        path = folder / f"{name}.mcap"
        write_drive(simulate_drive(vehicle, settings), path, scenario=name, force=force)
        logs[name] = path
    if on_step:
        on_step("calibrating")
    calibration = calibrate_logs([(logs["snow"], None), (logs["cement"], None)])
    cal_file = write_calibration(calibration, folder / "calibration.json", force=force)
    calibration = dataclasses.replace(calibration, source=str(cal_file))
    if on_step:
        on_step("analyzing paper")
    analysis = analyze_log(logs["paper"], settings=AnalysisSettings(calibration=calibration))
    results = write_results(analysis, folder / "paper", force=force, report=True)
    write_calibration_report(calibration, folder / "calibration.html", force=force)
    return Demo(folder, logs, cal_file, calibration, results, analysis)
