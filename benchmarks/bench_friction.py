"""Friction estimates end to end: RMSE in steady segments, convergence after steps, speed.

    python -m benchmarks.bench_friction [--quick] [--seeds N]

Each scenario (run with N noise draws, 3 by default; each cell shows the worst) is calibrated on its own snow (μ 0.2) and cement (μ 0.8) runs (same vehicle,
speed and noise), then analyzed with `trfc analyze`'s pipeline. Per estimator (lateral,
longitudinal, fused by eq. 26, fused adaptively): the RMSE against the truth after the
estimators have settled (one steering window plus 1 s into each segment), and the time from
each step until the estimate stays within 0.1 of the new μ. Targets (10 % noise): fused
convergence ≤ 0.5 s, lateral ≤ 1.0 s, fused RMSE ≤ 0.03. The paper reports lateral
convergence of 2 s (μ 0.8) and 3 s (μ 0.2), fused 1.5 s. Three settings: the defaults, the
defaults without the lateral restart after detected steps (what the restart buys), and 1 s
steering windows (the other way to converge faster, and what it costs in RMSE).

Speed: the whole pipeline (read, identify, μ, fuse) on a 1-hour CSV log at 1 kHz, against
its duration (target ≥ 300x).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from trfc.friction.evaluation import convergence_time, segments, steady_stats
from trfc.friction.fusion import FusionSettings
from trfc.identification.settings import STEERING
from trfc.pipeline.analyze import AnalysisSettings, analyze_log
from trfc.pipeline.calibrate import calibrate_logs
from trfc.reports.results import write_results
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import (
    SensorSettings,
    SimulationSettings,
    simulate_drive,
)
from trfc.simulation.vehicle import PRESETS
from trfc.simulation.writers import write_drive

from benchmarks.common import hour_like_drive, median_time

ESTIMATORS = {
    "lateral": "lateral",
    "longitudinal": "longitudinal",
    "fused (eq. 26)": "fused_paper",
    "fused (adaptive)": "fused_adaptive",
}
PAPER = ((0.0, 0.8), (9.0, 0.2))
THREE = ((0.0, 0.9), (8.0, 0.15), (16.0, 0.4))


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    preset: str
    noise: float
    speed: float
    profile: tuple[tuple[float, float], ...]
    duration: float


CASES = (
    Case("paper Sec. 5", "paper", 0.1, 15.0, PAPER, 18.0),
    Case("paper Sec. 5, light damping", "light-damping", 0.1, 15.0, PAPER, 18.0),
    Case("paper Sec. 5, 20 % noise", "paper", 0.2, 15.0, PAPER, 18.0),
    Case("three steps", "paper", 0.1, 15.0, THREE, 24.0),
    Case("three steps, 25 m/s", "paper", 0.1, 25.0, THREE, 24.0),
    Case("three steps, light damping, 20 % noise", "light-damping", 0.2, 15.0, THREE, 24.0),
)


def _simulate(folder: Path, name: str, case: Case, profile, duration: float, seed: int) -> Path:
    settings = SimulationSettings(
        profile=tuple(MuStep(t, m) for t, m in profile),
        duration_s=duration,
        speed_mps=case.speed,
        seed=seed,
        sensors=SensorSettings(output_noise=case.noise),
    )
    path = folder / f"{name}.mcap"
    write_drive(simulate_drive(PRESETS[case.preset], settings), path, force=True)
    return path


def run_case(case: Case, folder: Path, settings: AnalysisSettings, seed: int) -> list[dict]:
    snow = _simulate(folder, "snow", case, ((0.0, 0.2),), 20.0, seed + 1)
    cement = _simulate(folder, "cement", case, ((0.0, 0.8),), 20.0, seed + 2)
    calibration = calibrate_logs([(snow, None), (cement, None)], settings=settings)
    log = _simulate(folder, "drive", case, case.profile, case.duration, seed)
    analysis = analyze_log(log, settings=dataclasses.replace(settings, calibration=calibration))
    t = analysis.identification.time_s
    mu_ref = analysis.table["mu_ref"].to_numpy()
    settle = settings.steering.window_s + 1.0
    rows = []
    for k, seg in enumerate(segments(t, mu_ref)):
        row = {"segment": f"{seg.mu:g}", "step": k > 0}
        for label, attr in ESTIMATORS.items():
            est = getattr(analysis.friction, attr)
            row[label] = (
                steady_stats(t, est, seg, settle_s=settle)["rmse"],
                convergence_time(t, est, seg) if k > 0 else np.nan,
            )
        rows.append(row)
    return rows


def _worst(values: list[float]) -> float:
    """The largest value, NaN (not converged, or no estimate) beating everything."""
    array = np.array(values, dtype=float)
    return math.nan if np.isnan(array).any() else float(array.max())


def accuracy(quick: bool, settings: AnalysisSettings, title: str, seeds: int) -> dict:
    print(f"\n## {title}\n")
    print(f"Each cell: the worst over {seeds} seeds (a different noise draw each).\n")
    print("| scenario | μ | " + " | ".join(f"{e} RMSE / conv. [s]" for e in ESTIMATORS) + " |")
    print("|---|---|" + "---|" * len(ESTIMATORS))
    totals: dict = {e: {"rmse": [], "conv": []} for e in ESTIMATORS}
    cases = CASES[:2] if quick else CASES
    with tempfile.TemporaryDirectory() as tmp:
        for i, case in enumerate(cases):
            runs = [
                run_case(case, Path(tmp), settings, seed=100 + 10 * i + 1000 * k)
                for k in range(seeds)
            ]
            for rows in zip(*runs, strict=True):
                first = rows[0]
                cells = []
                for label in ESTIMATORS:
                    rmses = [r[label][0] if r[label][0] is not None else math.nan for r in rows]
                    convs = [r[label][1] for r in rows]
                    if case.noise <= 0.1:
                        totals[label]["rmse"].extend(x for x in rmses if np.isfinite(x))
                        if first["step"]:
                            totals[label]["conv"].extend(convs)
                    rmse, conv = _worst(rmses), _worst(convs)
                    r = f"{rmse:.3f}" if np.isfinite(rmse) else "-"
                    c = f"{conv:.2f}" if np.isfinite(conv) else ("never" if first["step"] else "-")
                    cells.append(f"{r} / {c}")
                print(f"| {case.name} | {first['segment']} | " + " | ".join(cells) + " |")
    print("\nAt 10 % noise, over all steady segments, steps and seeds:\n")
    print("| estimator | worst RMSE | median convergence [s] | worst convergence [s] |")
    print("|---|---|---|---|")
    for label, v in totals.items():
        conv = np.array(v["conv"], dtype=float)
        worst = "never" if np.isnan(conv).any() else f"{conv.max():.2f}"
        print(f"| {label} | {max(v['rmse']):.3f} | {np.nanmedian(conv):.2f} | {worst} |")
    return totals


def speed(quick: bool) -> None:
    minutes = 10 if quick else 60
    print(f"\n## Speed: the whole pipeline on a {minutes}-minute CSV log at 1 kHz\n")
    long_drive = hour_like_drive(minutes)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.csv"
        start = time.perf_counter()
        write_drive(long_drive, path)
        print(f"wrote {path.stat().st_size / 1e6:.0f} MB in {time.perf_counter() - start:.0f} s")
        out = Path(tmp) / "out"
        elapsed = median_time(
            lambda: write_results(analyze_log(path), out, force=True), 3 if not quick else 1
        )
    duration = minutes * 60.0
    ratio = duration / elapsed
    print("\n| log | pipeline time [s] | duration / time | target |\n|---|---|---|---|")
    print(
        f"| {minutes} min at 1 kHz | {elapsed:.1f} | {ratio:.0f} | ≥ 300 {'met' if ratio >= 300 else 'NOT met'} |"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seeds", type=int, default=3, help="noise draws per scenario")
    args = parser.parse_args(argv)
    seeds = 1 if args.quick else args.seeds
    accuracy(
        args.quick,
        AnalysisSettings(),
        "Accuracy with the default settings (2 s steering windows, restart after steps)",
        seeds,
    )
    no_restart = AnalysisSettings(fusion=FusionSettings(restart_s=0.0))
    accuracy(args.quick, no_restart, "Without the lateral restart after detected steps", seeds)
    short = AnalysisSettings(steering=STEERING.with_changes(window_s=1.0))
    accuracy(args.quick, short, "With 1 s steering windows", seeds)
    speed(args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
