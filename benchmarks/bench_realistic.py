"""Realistic drives: an ablation over the effects of `trfc.simulation.effects`.

    python -m benchmarks.bench_realistic [--quick] [--seeds N] [--effects NAME,...]

For each vehicle (the presets paper and light-damping, and suv: 2.5 Hz steering and 27 Hz
wheel modes), each effect alone and all together, and each seed (effect sizes drawn from the
ranges in `effects.RANGES` by the seed): simulate snow (μ 0.2) and cement (μ 0.8) drives
with the same effects, calibrate on them as `trfc calibrate` does, then analyze a 36 s drive
with μ 0.8 → 0.2 at 12 s → 0.5 at 24 s as `trfc analyze` does (its library calls on the
signals in memory: writing and reading the MCAP would only add time; the ct method only).

Per row (worst over vehicles and seeds; --by-vehicle splits them):
- f0 error: median |f0 / f0_true - 1| of the valid straight windows per subsystem, against
  the true f0 at the window's middle (it changes with speed and, in curves, utilisation);
- calibration f0: largest |f0 / f0_true - 1| of the calibration points (both subsystems);
- per estimator (lateral, longitudinal, fused): RMSE against μ on straight rows settled
  after each step (one steering window plus 1 s), the valid share of those rows, the worst
  convergence after a step (time until the estimate stays within 0.1), and the share of curve
  rows (a window touching |ay| > 0.3 m/s²) that are valid yet more than 0.15 off.

With --compare, the estimator choices are compared on the cases they are for (one seed):
the ct fit without and with the linear trend regressor (the wheel's default; also on the
steering), the step detector with a fixed threshold or also against μx's scatter (default),
the steering fit without the torsion-bar torque as second input (default with) or with a
hands-on gate as well, and the latency search off or on (default).

Targets (issue #11): each effect alone: fused RMSE ≤ 0.03 with ≥ 90 % valid; all together:
lateral, longitudinal and fused RMSE ≤ 0.05 with ≥ 70 % valid, convergence ≤ 2 s, ≤ 2 % of
curve rows confidently wrong, calibration f0 within 2 %.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from trfc.friction.calibration import Calibration, fit
from trfc.friction.estimate import friction
from trfc.friction.evaluation import convergence_time, segments
from trfc.friction.fusion import FusionSettings
from trfc.identification.identify import identify
from trfc.identification.settings import STEERING, WHEEL
from trfc.parsers.series import LogData, TimeSeries
from trfc.pipeline.analyze import AnalysisSettings, reference_at, results_table
from trfc.pipeline.calibrate import _points
from trfc.simulation.effects import EFFECTS, draw_effects
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SimulatedDrive, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

VEHICLES = ("paper", "light-damping", "suv")
PROFILE = ((0.0, 0.8), (12.0, 0.2), (24.0, 0.5))
DURATION_S = 36.0
CAL_DURATION_S = 20.0
ESTIMATORS = {"lateral": "lateral", "longitudinal": "longitudinal", "fused": "fused"}
CURVE_AY_MPS2 = 0.3
"""A row whose window touches |ay| above this is a curve row."""
WRONG_MU = 0.15
"""A valid estimate this far off is confidently wrong."""
CASES = (*((e,) for e in EFFECTS), EFFECTS)


def _simulate(vehicle: str, profile, duration: float, effects: tuple[str, ...], seed: int):
    fx = draw_effects(effects, seed=seed, duration_s=duration)
    settings = SimulationSettings(
        profile=tuple(MuStep(t, m) for t, m in profile),
        duration_s=duration,
        seed=seed,
        effects=fx,
    )
    return simulate_drive(PRESETS[vehicle], settings)


def _true_at(drive: SimulatedDrive, t: np.ndarray, attr: str) -> np.ndarray:
    track = drive.truth_track
    if track is None:
        seg = drive.segments
        starts = np.array([s.start_s for s in seg])
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, None)
        return np.array([getattr(seg[i], attr) for i in k])
    return np.interp(t, track.time_s, getattr(track, attr))


def _curve_rows(drive: SimulatedDrive, t: np.ndarray, window_s: float) -> np.ndarray:
    track = drive.truth_track
    if track is None:
        return np.zeros(t.size, dtype=bool)
    ay = np.abs(track.lateral_acceleration_mps2)
    out = np.zeros(t.size, dtype=bool)
    for k, end in enumerate(t):
        inside = (track.time_s >= end - window_s - 0.5) & (track.time_s <= end)
        out[k] = bool(np.any(ay[inside] > CURVE_AY_MPS2))
    return out


def _log(drive: SimulatedDrive, name: str) -> LogData:
    signals = {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}
    return LogData(Path(f"{name}.mcap"), "sim", 0, signals, ())


def _calibrate(drives: dict[str, SimulatedDrive], settings: AnalysisSettings) -> Calibration:
    """`calibrate_logs` on logs in memory, each of known μ (mu_ref)."""
    points: dict[str, list] = {"steering": [], "wheel": []}
    for name, drive in drives.items():
        log = _log(drive, name)
        ident = identify(log, subsystems=(settings.steering, settings.wheel), methods=("ct",))
        mu = drive.segments[0].mu
        mask = np.ones(ident.time_s.size, dtype=bool)
        for sub, point in _points(
            ident, f"{name}.mcap", mu=mu, source="mu_ref", mask=mask, method="ct"
        ):
            points[sub].append(point)
    fitted = {
        sub: fit(p, method="ct")[0] if len({q.mu for q in p}) >= 2 else None
        for sub, p in points.items()
    }
    return Calibration(lateral=fitted["steering"], longitudinal=fitted["wheel"], source="bench")


def run_one(vehicle: str, effects: tuple[str, ...], seed: int, settings: AnalysisSettings) -> dict:
    snow = _simulate(vehicle, ((0.0, 0.2),), CAL_DURATION_S, effects, seed + 1)
    cement = _simulate(vehicle, ((0.0, 0.8),), CAL_DURATION_S, effects, seed + 2)
    calibration = _calibrate({"snow": snow, "cement": cement}, settings)
    cal_err = 0.0
    drives = {"snow.mcap": snow, "cement.mcap": cement}
    for cal, attr in (
        (calibration.lateral, "f0_steer_hz"),
        (calibration.longitudinal, "f0_wheel_hz"),
    ):
        if cal is None:
            cal_err = math.inf
            continue
        for point in cal.points:
            sim = drives[point.log]
            truth = float(np.median(_true_at(sim, np.linspace(2, CAL_DURATION_S, 50), attr)))
            cal_err = max(cal_err, abs(point.f0_hz / truth - 1))
    drive = _simulate(vehicle, PROFILE, DURATION_S, effects, seed)
    log = _log(drive, "drive")
    identification = identify(log, subsystems=(settings.steering, settings.wheel), methods=("ct",))
    mu = friction(identification, calibration, method="ct", fusion=settings.fusion)
    t = identification.time_s
    mu_ref = reference_at(log, t)
    assert mu_ref is not None
    table = results_table(identification, main_method="ct", mu=mu, mu_ref=mu_ref)
    analysis = SimpleNamespace(friction=mu, table=table)
    steer_window = settings.steering.window_s
    curve = _curve_rows(drive, t, steer_window)
    settled = np.zeros(t.size, dtype=bool)
    for seg in segments(t, mu_ref):
        settled |= (t >= seg.start_s + steer_window + 1.0) & (t <= seg.end_s)
    straight = settled & ~curve
    out: dict = {"cal_f0": cal_err}
    for sub, attr, column in (
        ("steering", "f0_steer_hz", "f0_steer_hz"),
        ("wheel", "f0_wheel_hz", "f0_wheel_hz"),
    ):
        window = getattr(settings, sub).window_s
        truth = _true_at(drive, t - window / 2, attr)
        est = analysis.table[column].to_numpy()
        keep = straight & np.isfinite(est)
        out[f"f0_{sub}"] = (
            float(np.median(np.abs(est[keep] / truth[keep] - 1))) if keep.any() else math.nan
        )
    for label, attr in ESTIMATORS.items():
        est = getattr(analysis.friction, attr)
        valid = np.isfinite(est)
        keep = straight & valid
        rmse = float(np.sqrt(np.mean((est[keep] - mu_ref[keep]) ** 2))) if keep.any() else math.nan
        conv = [convergence_time(t, est, seg) for seg in segments(t, mu_ref)[1:]]
        wrong = curve & valid & (np.abs(est - mu_ref) > WRONG_MU)
        out[label] = {
            "rmse": rmse,
            "valid": float(keep.sum() / max(straight.sum(), 1)),
            "conv": max(conv) if conv and not any(math.isnan(c) for c in conv) else math.nan,
            "wrong": float(wrong.sum() / curve.sum()) if curve.any() else math.nan,
        }
    return out


def _worst(values, *, low_is_bad: bool = False) -> float:
    a = np.array(values, dtype=float)
    if np.isnan(a).any():
        return math.nan
    return float(a.min() if low_is_bad else a.max())


def _fmt(x: float, *, pct: bool = False, never: str = "-") -> str:
    if not np.isfinite(x):
        return never
    return f"{100 * x:.1f}" if pct else f"{x:.3f}"


def table(results: dict, cases, vehicles_list) -> None:
    head = "| effects | f0 err steer / wheel [%] | cal f0 err [%] |"
    for e in ESTIMATORS:
        head += f" {e} RMSE / valid [%] / conv [s] / curve wrong [%] |"
    print(head)
    print("|---|---|---|" + "---|" * len(ESTIMATORS))
    for case in cases:
        label = "all" if len(case) > 1 else case[0]
        runs = [r for (c, v, _), r in results.items() if c == case and v in vehicles_list]
        if not runs:
            continue
        f0s = _worst([r["f0_steering"] for r in runs])
        f0w = _worst([r["f0_wheel"] for r in runs])
        cal = _worst([r["cal_f0"] for r in runs])
        cells = [f"{_fmt(f0s, pct=True)} / {_fmt(f0w, pct=True)}", _fmt(cal, pct=True)]
        for e in ESTIMATORS:
            rm = _worst([r[e]["rmse"] for r in runs])
            va = _worst([r[e]["valid"] for r in runs], low_is_bad=True)
            co = _worst([r[e]["conv"] for r in runs])
            wr = _worst([r[e]["wrong"] for r in runs])
            cells.append(
                f"{_fmt(rm)} / {_fmt(va, pct=True)} / {_fmt(co, never='never')} / {_fmt(wr, pct=True)}"
            )
        print(f"| {label} | " + " | ".join(cells) + " |")


def variants() -> dict[str, AnalysisSettings]:
    base = AnalysisSettings()
    return {
        "defaults (trend on the wheel, noise-aware steps, latency search)": base,
        "no trend regressor": dataclasses.replace(base, wheel=WHEEL.with_changes(ct_trend=False)),
        "trend regressor on the steering too": dataclasses.replace(
            base, steering=STEERING.with_changes(ct_trend=True)
        ),
        "fixed step threshold (0.1)": dataclasses.replace(
            base, fusion=FusionSettings(step_noise_factor=0.0)
        ),
        "steering without the torque input (the log's steer_torque ignored)": dataclasses.replace(
            base, steering=STEERING.with_changes(torque_signal=None)
        ),
        "hands-on gate (0.05 N m) beside the torque input": dataclasses.replace(
            base, steering=STEERING.with_changes(max_hands_on_torque_nm=0.05)
        ),
        "no latency search": dataclasses.replace(
            base,
            steering=STEERING.with_changes(max_latency_s=0.0),
            wheel=WHEEL.with_changes(max_latency_s=0.0),
        ),
    }


def compare(vehicles: tuple[str, ...]) -> None:
    cases = (("speed-ramp",), ("driver-torque",), ("roughness",), ("sensors",), EFFECTS)
    print(f"\n## Estimator choices: worst over {len(vehicles)} vehicles × 1 seed\n")
    for label, settings in variants().items():
        print(f"\n### {label}\n")
        results = {
            (case, v, 0): run_one(v, case, 100, settings) for case in cases for v in vehicles
        }
        table(results, cases, vehicles)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--effects", default="", help="comma-separated cases (effect names or all)")
    parser.add_argument("--vehicles", default=",".join(VEHICLES))
    parser.add_argument("--by-vehicle", action="store_true")
    parser.add_argument("--compare", action="store_true", help="estimator choices only")
    args = parser.parse_args(argv)
    seeds = 1 if args.quick else args.seeds
    vehicles = tuple(args.vehicles.split(","))
    if args.compare:
        compare(vehicles)
        return 0
    cases = CASES
    if args.effects:
        wanted = args.effects.split(",")
        cases = tuple(c for c in CASES if ("all" if len(c) > 1 else c[0]) in wanted)
    results = {}
    settings = AnalysisSettings()
    for case in cases:
        for vehicle in vehicles:
            for k in range(seeds):
                results[(case, vehicle, k)] = run_one(vehicle, case, 100 + 17 * k, settings)
    print(f"\n## Realistic drives: worst over {len(vehicles)} vehicles × {seeds} seeds\n")
    table(results, cases, vehicles)
    if args.by_vehicle:
        for v in vehicles:
            print(f"\n### {v}\n")
            table(results, cases, (v,))
    print(
        "\nTargets: each effect alone: fused RMSE ≤ 0.03, ≥ 90 % valid; all: lateral, "
        "longitudinal and fused RMSE ≤ 0.05, ≥ 70 % valid, convergence ≤ 2 s, curve wrong "
        "≤ 2 %, calibration f0 within 2 %."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
