"""Calibration points: how a log's f0 is made from its windows', on realistic constant-μ logs.

    python -m benchmarks.bench_calibration [--seeds N] [--vehicles a,b] [--effects all|NAME,...]

The calibration logs of `bench_realistic` (snow μ 0.2 and cement μ 0.8, 20 s, the same
effects and seeds: seed 100 + 17 k, snow + 1, cement + 2), identified as `trfc calibrate`
does (ct). On the windows a point is measured from (`calibrate.point_windows`), each way of
making the log's f0 from them, against the true f0 (the median of the simulator's truth over
the log, as bench_realistic's "cal f0 err"):

- median: the plain median of the windows' f0 (trfc before the weighted median);
- weighted median: of f0², weighted by the inverse variance of f0² (`window_centre`, the
  default);
- weighted mean: the inverse-variance weighted mean of f0²;
- pooled fit: one continuous-time fit of all the windows' regressions at once (their
  moments summed, each window's own offset, and on the wheel its trend, concentrated out),
  the least-squares estimate for one set of parameters over the log.

Printed per subsystem: the worst and the median |f0 / f0_true - 1| over vehicles, seeds and
the two frictions. The "weighted median" line is what `trfc calibrate` does; the target
(issue #11) is 2 %.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from trfc.friction.calibration import window_centre
from trfc.identification.ct import TARGET, model_columns, regression_columns
from trfc.identification.identify import SubsystemIdentification, identify
from trfc.identification.lsq import span_moments
from trfc.identification.settings import STEERING, WHEEL
from trfc.identification.windows import make_windows
from trfc.pipeline.calibrate import point_windows
from trfc.simulation.effects import EFFECTS

from benchmarks.bench_realistic import CAL_DURATION_S, VEHICLES, _log, _simulate, _true_at

SUBSYSTEMS = {"steering": "f0_steer_hz", "wheel": "f0_wheel_hz"}
OFFSET = 4
"""Column of the constant regressor c in `ct.regression_columns`."""


def pooled_fit(sub: SubsystemIdentification, time_s: np.ndarray, keep: np.ndarray) -> float:
    """f0 of one ct fit over all windows `keep` at once (shared a1, a0, b, g; own offsets)."""
    s = sub.settings
    columns = regression_columns(sub.current, sub.speed, s, torque=sub.torque)
    windows = make_windows(
        time_s,
        clock_start_s=sub.clock_start_s,
        rate_hz=s.rate_hz,
        n_samples=sub.current.size,
        window_s=s.window_s,
    )
    start = windows.start_index[keep]
    moments = span_moments(columns, start, start + windows.length, trend=s.ct_trend)
    shared = [c for c in model_columns(columns, zero_dc=s.ct_zero_dc) if c != OFFSET]
    own = [OFFSET, *([columns.shape[1]] if s.ct_trend else [])]  # offset, trend: per window
    idx = [*shared, TARGET]
    z = moments.sums
    s_aa, s_an, s_nn = z[:, idx][:, :, idx], z[:, idx][:, :, own], z[:, own][:, :, own]
    total = (s_aa - s_an @ np.linalg.solve(s_nn, np.transpose(s_an, (0, 2, 1)))).sum(axis=0)
    p = len(shared)
    theta = np.linalg.solve(total[:p, :p], total[:p, p]) * moments.scale[TARGET]
    a0 = theta[shared.index(1)] / moments.scale[1]
    return math.sqrt(a0) / (2 * math.pi) if a0 > 0 else math.nan


def centres(sub: SubsystemIdentification, time_s: np.ndarray) -> dict[str, float]:
    keep = point_windows(time_s, sub, np.ones(time_s.size, dtype=bool), method="ct")
    track = sub.tracks["ct"]
    f0, std = track.f0_hz[keep], track.f0_std_hz[keep]
    weight = 1.0 / (2 * f0 * std) ** 2
    return {
        "median": float(np.median(f0)),
        "weighted median": window_centre(f0, std),
        "weighted mean": math.sqrt(float(np.sum(weight * f0**2) / np.sum(weight))),
        "pooled fit": pooled_fit(sub, time_s, keep),
    }


def run_one(job: tuple[str, tuple[str, ...], int, float]) -> dict[str, dict[str, float]]:
    """Relative f0 error of every centre per subsystem for one calibration log."""
    vehicle, effects, seed, mu = job
    drive = _simulate(vehicle, ((0.0, mu),), CAL_DURATION_S, effects, seed)
    ident = identify(_log(drive, "cal"), subsystems=(STEERING, WHEEL), methods=("ct",))
    out = {}
    for name, attr in SUBSYSTEMS.items():
        truth = float(np.median(_true_at(drive, np.linspace(2, CAL_DURATION_S, 50), attr)))
        out[name] = {
            k: v / truth - 1 for k, v in centres(ident.subsystems[name], ident.time_s).items()
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--vehicles", default=",".join(VEHICLES))
    parser.add_argument("--effects", default="all", help="all, or comma-separated effect names")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    args = parser.parse_args(argv)
    effects = EFFECTS if args.effects == "all" else tuple(args.effects.split(","))
    vehicles = tuple(args.vehicles.split(","))
    jobs = [
        (v, effects, 100 + 17 * k + offset, mu)
        for v in vehicles
        for k in range(args.seeds)
        for mu, offset in ((0.2, 1), (0.8, 2))
    ]
    if args.jobs <= 1:
        results = [run_one(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            results = list(pool.map(run_one, jobs))
    size = f"{len(vehicles)} vehicles × {args.seeds} seeds × 2 frictions"
    print(f"\n## Calibration f0 error [%], effects {args.effects}, {size}\n")
    names = list(results[0]["steering"])
    print("| centre | steering worst | steering median | wheel worst | wheel median |")
    print("|---|---|---|---|---|")
    for name in names:
        cells = []
        for sub in SUBSYSTEMS:
            err = np.abs([r[sub][name] for r in results])
            cells += [f"{100 * np.max(err):.2f}", f"{100 * np.median(err):.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")
    print("\nWorst per vehicle (both subsystems) [%]:\n")
    print("| centre | " + " | ".join(vehicles) + " |")
    print("|---|" + "---|" * len(vehicles))
    for name in names:
        worst = [
            max(
                abs(r[sub][name])
                for (v, *_), r in zip(jobs, results, strict=True)
                if v == veh
                for sub in SUBSYSTEMS
            )
            for veh in vehicles
        ]
        print(f"| {name} | " + " | ".join(f"{100 * w:.2f}" for w in worst) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
