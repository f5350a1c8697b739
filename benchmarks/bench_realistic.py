"""Realistic drives: an ablation over the effects of `trfc.simulation.effects`.

    python -m benchmarks.bench_realistic [--quick] [--seeds N] [--effects NAME,...]

For each vehicle (the presets paper and light-damping, and suv: 2.5 Hz steering and 27 Hz
wheel modes), each effect alone and all together, and each seed (effect sizes drawn from the
ranges in `effects.RANGES` by the seed): simulate snow (μ 0.2) and cement (μ 0.8) drives
with the same effects, calibrate on them as `trfc calibrate` does, then analyze a 36 s drive
with μ 0.8 → 0.2 → 0.5 as `trfc analyze` does (its library calls on the signals in memory:
writing and reading the MCAP would only add time; the ct method only).

The steps lie on straights, as in the paper's test (its experiment drives straight, yaw rate
around zero, and its model is that of straight driving): after the drive's effects are
drawn, each nominal step time (12 s, 24 s) moves to the nearest time with 1 s of straight
before it (`STEP_LEAD_S`) and 5 s after it (`STEP_FOLLOW_S`: the 2 s convergence target, the
steering's 2 s window and 1 s), the second at least 5 s after the first (`place_steps`, on
`Curves.straights`: same seed, same times; without curves 12 s and 24 s). A step inside a
curve beyond the linear tire range cannot be read by a linear-range estimator without a
confidently wrong μ: the curve gates refuse the estimates there by design. That case stays
visible, apart and not a target: with all effects on, the same drives with the steps at the
nominal 12 s and 24 s ("steps inside curves": its table rows, per-step table and
convergence from the step and after the curve's end).

Per row, the worst and (second table) the median over vehicles and seeds (--by-vehicle
splits them by vehicle):
- f0 error: median |f0 / f0_true - 1| of the valid straight windows per subsystem, against
  the true f0 at the window's middle (it changes with speed and, in curves, utilisation);
- calibration f0: largest |f0 / f0_true - 1| of the calibration points (both subsystems);
- per estimator (lateral, longitudinal, fused): RMSE against μ on straight rows settled
  after each step (one steering window plus 1 s), the valid share of those rows, the
  share of curve rows (a window touching |ay| > 0.3 m/s²) that are valid yet more than 0.15
  off (rows whose estimator's window and prefilter memory reach back past a step are left
  out: they mix two roads, the step's transition, which the convergence measures; the
  fused value takes the steering's reach), and the convergence after each step (the
  worst over the steps; time until the estimate stays within 0.1) measured two ways:
  - "from the step": seconds from the step;
  - "from straight": seconds from the first moment after the step at which the vehicle is
    straight again (true |ay| ≤ 0.3 m/s², the curve gate's limit); the same as from the
    step where the step falls on a straight. A step inside a curve cannot be seen there:
    the curve gate refuses the lateral windows by design, and the wheel's too;
- dropout recovery: per dropout (sensors effect) that ends on a straight (not in the curve
  rows), seconds from the signals' return until the estimate is valid and within 0.1 of μ
  again; the worst over the dropouts ("-": none ended on a straight). Target: one window
  of that subsystem (steering 2 s, wheel 0.25 s; the fused value the wheel's). A dropout
  ending in a curve, or less than that window and 0.5 s before one (true |ay| > 0.3
  m/s²), is left out: there the curve gate refuses the estimates by design.

With all effects on, a table per drive and step follows (the placed steps, then the nominal
ones of "steps inside curves"): the true |ay| at the step, the
time left of the curve it lies in (entry to exit's end; "straight" if none), each
estimator's convergence from the step and after the curve's end, and how many steps lie in
a curve: the curve gates refuse the estimates there by design (the lateral within about
0.06 of μ at the 0.3 m/s² limit already, brush model; the wheel -0.09 at the 1.28 m/s² of
a held curve at μ 0.5), so a step inside a long curve cannot be read before its exit.

Drives run in a process pool (--jobs, default the machine's cores): each is independent.
The lines "Targets" at the end say met / NOT met per target on the worst values (steps on
straights); the lines "Not a target" below them give the nominal steps' convergence.

With --compare, the estimator choices are compared on the cases they are for (one seed):
the ct fit without and with the linear trend regressor (the wheel's default; also on the
steering), the step detector with a fixed threshold or also against μx's scatter (default),
the steering fit without the torsion-bar torque as second input (default with) or with a
hands-on gate as well, and the latency search off or on (default).

Targets (issue #11): each effect alone: fused RMSE ≤ 0.03 with ≥ 90 % valid; all together:
lateral, longitudinal and fused RMSE ≤ 0.05 with ≥ 70 % valid, convergence ≤ 2 s (steps on
straights), ≤ 2 % of curve rows confidently wrong, calibration f0 within 2 %.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from trfc.friction.calibration import Calibration, fit
from trfc.friction.estimate import friction
from trfc.friction.evaluation import CONVERGED_WITHIN, after_changes, convergence_time, segments
from trfc.friction.fusion import FusionSettings
from trfc.identification.ct import SETTLING_TIME_CONSTANTS
from trfc.identification.identify import identify
from trfc.identification.settings import STEERING, WHEEL
from trfc.parsers.series import LogData, TimeSeries
from trfc.pipeline.analyze import AnalysisSettings, reference_at, results_table
from trfc.pipeline.calibrate import _points
from trfc.simulation.effects import EFFECTS, Curves, draw_effects
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SimulatedDrive, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

VEHICLES = ("paper", "light-damping", "suv")
PROFILE = ((0.0, 0.8), (12.0, 0.2), (24.0, 0.5))
"""The analyzed drive's μ profile: the nominal step times, moved onto straights (`place_steps`)
except in the "steps inside curves" case, which keeps them."""
DURATION_S = 36.0
CAL_DURATION_S = 20.0
ESTIMATORS = {"lateral": "lateral", "longitudinal": "longitudinal", "fused": "fused"}
CURVE_AY_MPS2 = 0.3
"""A row whose window touches |ay| above this is a curve row."""
WRONG_MU = 0.15
"""A valid estimate this far off is confidently wrong."""
CASES = (*((e,) for e in EFFECTS), EFFECTS)
ESTIMATE_OF = {"steering": "lateral", "wheel": "longitudinal"}
"""Which estimator a subsystem's dropout interrupts."""
DROPOUT_WINDOW_S = {
    "lateral": STEERING.window_s,
    "longitudinal": WHEEL.window_s,
    "fused": WHEEL.window_s,
}
"""Dropout recovery target: one window of the estimator's subsystem [s]."""
CONVERGENCE_TARGET_S = 2.0
"""Issue #11: every estimator within 0.1 of the new μ this long after each step [s]."""
STEP_LEAD_S = 1.0
"""Straight before a placed step: at least this long after the preceding curve's exit [s]."""
STEP_FOLLOW_S = CONVERGENCE_TARGET_S + STEERING.window_s + 1.0
"""Straight after a placed step, and the least time between two steps: the convergence
target, the longest window (the steering's) and 1 s [s]."""
PLACEMENTS = ("straights", "nominal")
"""Where the steps go: moved onto straights (the targets), or kept at the nominal times
(the "steps inside curves" case, not a target)."""


def place_steps(
    curves: Curves | None, nominal: tuple[float, ...], duration_s: float
) -> tuple[float, ...]:
    """Each nominal step time moved to the nearest time on a straight (ties: the earlier).

    A placed step has `STEP_LEAD_S` of straight before it and `STEP_FOLLOW_S` after it (the
    drive's end counts as the end of a straight), and lies `STEP_FOLLOW_S` after the step
    before it (the first: after the drive's start) at least, so that every estimator can be
    read on a straight after every step, as in the paper's test. The curves are those drawn
    for the drive, so the same seed gives the same times.

    Raises:
        ValueError: no such time is left for a step.
    """
    stretches = curves.straights(duration_s) if curves is not None else ((0.0, duration_s),)
    placed: list[float] = []
    earliest = STEP_FOLLOW_S
    for step in nominal:
        spans = [(max(a + STEP_LEAD_S, earliest), b - STEP_FOLLOW_S) for a, b in stretches]
        options = sorted(
            (abs(t - step), t) for t in (min(max(step, lo), hi) for lo, hi in spans if lo <= hi)
        )
        if not options:
            raise ValueError(
                f"no straight of {STEP_LEAD_S + STEP_FOLLOW_S:g} s left for the step at "
                f"{step:g} s after {earliest:g} s (straights {stretches})"
            )
        placed.append(options[0][1])
        earliest = placed[-1] + STEP_FOLLOW_S
    return tuple(placed)


def _reach_s(settings) -> float:
    """A subsystem's window and its prefilter's memory before it [s]."""
    return settings.window_s + SETTLING_TIME_CONSTANTS / (2 * math.pi * settings.ct_prefilter_hz)


def _simulate(
    vehicle: str,
    profile,
    duration: float,
    effects: tuple[str, ...],
    seed: int,
    *,
    on_straights: bool = False,
):
    """The drive; `on_straights`: its steps moved by `place_steps` onto the drawn curves' straights."""
    fx = draw_effects(effects, seed=seed, duration_s=duration)
    if on_straights:
        times = place_steps(fx.curves, tuple(t for t, _ in profile[1:]), duration)
        profile = (profile[0], *((t, m) for t, (_, m) in zip(times, profile[1:], strict=True)))
    settings = SimulationSettings(
        profile=tuple(MuStep(t, m) for t, m in profile),
        duration_s=duration,
        seed=seed,
        effects=fx,
    )
    return simulate_drive(PRESETS[vehicle], settings)


def _straight_after(drive: SimulatedDrive, time_s: float) -> float:
    """The first time at or after `time_s` at which the true |ay| is within the curve gate."""
    track = drive.truth_track
    if track is None:
        return time_s
    later = (track.time_s >= time_s) & (np.abs(track.lateral_acceleration_mps2) <= CURVE_AY_MPS2)
    return float(track.time_s[later][0]) if later.any() else math.inf


def _straight_for(drive: SimulatedDrive, time_s: float, span_s: float) -> bool:
    """Whether the true |ay| stays within the curve gate from `time_s` for `span_s`."""
    track = drive.truth_track
    if track is None:
        return True
    inside = (track.time_s >= time_s) & (track.time_s <= time_s + span_s)
    return not bool(np.any(np.abs(track.lateral_acceleration_mps2[inside]) > CURVE_AY_MPS2))


def _ay_at(drive: SimulatedDrive, time_s: float) -> float:
    """The true |ay| at `time_s` [m/s²] (0 without curves)."""
    track = drive.truth_track
    if track is None:
        return 0.0
    return float(np.interp(time_s, track.time_s, np.abs(track.lateral_acceleration_mps2)))


def _curve_left(drive: SimulatedDrive, time_s: float) -> float:
    """Seconds from `time_s` to the end of the curve (its exit's end) it lies in, 0 if none."""
    curves = drive.settings.effects.curves
    for c in curves.curves if curves is not None else ():
        end = c.start_s + 2 * c.ramp_s + c.hold_s
        if c.start_s <= time_s < end:
            return end - time_s
    return 0.0


def _recovery(t, est, mu_ref, start_s: float) -> float:
    """Seconds from `start_s` until `est` is valid and within 0.1 of `mu_ref` (inf: never)."""
    good = (t >= start_s) & np.isfinite(est) & (np.abs(est - mu_ref) <= CONVERGED_WITHIN)
    return float(t[good][0] - start_s) if good.any() else math.inf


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


def run_one(
    vehicle: str,
    effects: tuple[str, ...],
    seed: int,
    settings: AnalysisSettings,
    steps: str = "straights",
) -> dict:
    """One drive's row values; `steps`: one of `PLACEMENTS`."""
    if steps not in PLACEMENTS:
        raise ValueError(f"steps {steps!r}: use one of {', '.join(PLACEMENTS)}")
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
    drive = _simulate(
        vehicle, PROFILE, DURATION_S, effects, seed, on_straights=steps == "straights"
    )
    log = _log(drive, "drive")
    identification = identify(log, subsystems=(settings.steering, settings.wheel), methods=("ct",))
    mu = friction(identification, calibration, method="ct", fusion=settings.fusion)
    t = identification.time_s
    mu_ref = reference_at(log, t)
    assert mu_ref is not None
    table = results_table(identification, main_method="ct", mu=mu, mu_ref=mu_ref)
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
        est = table[column].to_numpy()
        keep = straight & np.isfinite(est)
        out[f"f0_{sub}"] = (
            float(np.median(np.abs(est[keep] / truth[keep] - 1))) if keep.any() else math.nan
        )
    faults = drive.settings.effects.sensors
    # dropouts that end on a straight (not in the curve rows; below, one that lasts the
    # recovery's target, a window of the estimator's subsystem and the curve rows' 0.5 s):
    # after a curve or into one the curve gate holds the estimates refused by design, which
    # the curve columns measure
    returns = [
        (sub, start + length)
        for sub, start, length in (faults.dropouts if faults is not None else ())
        if start + length < DURATION_S - steer_window
        and not curve[min(np.searchsorted(t, start + length), t.size - 1)]
    ]
    steps = segments(t, mu_ref)[1:]
    out["steps"] = [
        {
            "step_s": seg.start_s,
            "ay": _ay_at(drive, seg.start_s),
            "curve_left": _curve_left(drive, seg.start_s),
            "conv": {
                label: convergence_time(t, getattr(mu, attr), seg)
                for label, attr in ESTIMATORS.items()
            },
        }
        for seg in steps
    ]
    for label, attr in ESTIMATORS.items():
        est = getattr(mu, attr)
        valid = np.isfinite(est)
        keep = straight & valid
        rmse = float(np.sqrt(np.mean((est[keep] - mu_ref[keep]) ** 2))) if keep.any() else math.nan
        conv = [convergence_time(t, est, seg) for seg in steps]
        # the same, from the first moment the vehicle is straight again after the step
        seen = [
            c - (_straight_after(drive, seg.start_s) - seg.start_s)
            for c, seg in zip(conv, steps, strict=True)
        ]
        # a row whose data reach back past a step mixes two roads (the step's transition,
        # in the convergence columns): not counted as wrong in a curve; the fused value may
        # hold the lateral one, so it takes the steering's reach
        reach = _reach_s(settings.wheel if label == "longitudinal" else settings.steering)
        counted = curve & ~after_changes(t, mu_ref, reach_s=reach)
        wrong = counted & valid & (np.abs(est - mu_ref) > WRONG_MU)
        own = [
            back
            for sub, back in returns
            if (label == "fused" or ESTIMATE_OF[sub] == label)
            and _straight_for(drive, back, DROPOUT_WINDOW_S[label] + 0.5)
        ]
        out[label] = {
            "rmse": rmse,
            "valid": float(keep.sum() / max(straight.sum(), 1)),
            "conv": _worst_of(conv),
            "seen": _worst_of([max(v, 0.0) if not math.isnan(v) else v for v in seen]),
            "wrong": float(wrong.sum() / counted.sum()) if counted.any() else math.nan,
            # NaN: no dropout of this estimator's signals ended on a straight
            "recovery": max(_recovery(t, est, mu_ref, back) for back in own) if own else math.nan,
        }
    return out


def _worst_of(values: list[float]) -> float:
    """The largest, NaN (never converged) if any is NaN, NaN for none."""
    if not values or any(math.isnan(v) for v in values):
        return math.nan
    return max(values)


def _nominal() -> str:
    """The nominal step times of `PROFILE`, "12 / 24"."""
    return " / ".join(f"{t:g}" for t, _ in PROFILE[1:])


def _seed(k: int) -> int:
    """The drive seed of the k-th seed of a run."""
    return 100 + 17 * k


def _run(job: tuple) -> dict:
    return run_one(*job)


def run_all(jobs: dict[tuple, tuple], workers: int) -> dict:
    """`run_one` for every job, in a pool of `workers` processes (1: in this one)."""
    if workers <= 1:
        return {key: _run(job) for key, job in jobs.items()}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return dict(zip(jobs, pool.map(_run, jobs.values()), strict=True))


def _stat(values, how: str, *, low_is_bad: bool = False, key: str = "") -> float:
    """The worst (NaN if any is NaN: never converged) or the median of `values`.

    In a median of convergence times a NaN (never) ranks above every time.

    Dropout recoveries are NaN where a run had no dropout on a straight: left out (NaN if
    none is left); inf is a recovery that never came.
    """
    a = np.array(values, dtype=float)
    if key == "recovery":
        a = a[~np.isnan(a)]
        if a.size == 0:
            return math.nan
    if how == "median":
        if key in ("conv", "seen"):
            # never converged counts as later than any time, so one such drive moves the
            # median by one place instead of making it "never"
            middle = float(np.median(np.where(np.isnan(a), np.inf, a)))
            return math.nan if math.isinf(middle) else middle
        return float(np.median(a))
    if np.isnan(a).any():
        return math.nan
    return float(a.min() if low_is_bad else a.max())


def _fmt(
    x: float, *, pct: bool = False, digits: int = 3, never: str = "-", gone: bool = False
) -> str:
    """`x` for the table: "never" for NaN (`gone`: for inf) where `never` says so, "-" if unset."""
    if (math.isinf(x) if gone else math.isnan(x)) and never != "-":
        return never
    if not np.isfinite(x):
        return "-"
    return f"{100 * x:.1f}" if pct else f"{x:.{digits}f}"


COLUMNS = (
    ("RMSE", "rmse", {}),
    ("valid [%]", "valid", {"pct": True}),
    ("conv. from the step [s]", "conv", {"digits": 2, "never": "never"}),
    ("conv. from straight [s]", "seen", {"digits": 2, "never": "never"}),
    ("curve rows wrong [%]", "wrong", {"pct": True}),
    ("dropout recovery [s]", "recovery", {"digits": 2, "never": "never", "gone": True}),
)


def _runs(results: dict, case, vehicles_list) -> list[dict]:
    return [r for (c, v, _), r in results.items() if c == case and v in vehicles_list]


def table(
    results: dict,
    cases,
    vehicles_list,
    how: str = "worst",
    *,
    all_label: str = "all",
    header: bool = True,
) -> None:
    """One row per case; per column lateral / longitudinal / fused, the `how` over runs.

    The case of all effects is labelled `all_label`; `header`: print the table's head first.
    """
    if header:
        head = "| effects | f0 err steer / wheel [%] | cal f0 err [%] |"
        head += "".join(f" {name}: lat / lon / fused |" for name, _, _ in COLUMNS)
        print(head)
        print("|---|---|---|" + "---|" * len(COLUMNS))
    for case in cases:
        label = all_label if len(case) > 1 else case[0]
        runs = _runs(results, case, vehicles_list)
        if not runs:
            continue
        f0s = _stat([r["f0_steering"] for r in runs], how)
        f0w = _stat([r["f0_wheel"] for r in runs], how)
        cal = _stat([r["cal_f0"] for r in runs], how)
        cells = [f"{_fmt(f0s, pct=True)} / {_fmt(f0w, pct=True)}", _fmt(cal, pct=True)]
        for _, key, style in COLUMNS:
            low = key == "valid"
            values = [
                _stat([r[e][key] for r in runs], how, low_is_bad=low, key=key) for e in ESTIMATORS
            ]
            cells.append(" / ".join(_fmt(v, **style) for v in values))
        print(f"| {label} | " + " | ".join(cells) + " |")


def step_table(results: dict, case, vehicles_list) -> None:
    """Per drive and step of `case`: where it lies (|ay|, the curve's time left) and each
    estimator's convergence from it, so that a target "≤ 2 s after each step" can be judged
    against how long the curve gate must refuse the estimates by design."""
    print(
        "| vehicle | seed | step [s] | true |ay| at the step [m/s²] | curve left [s] "
        "| conv. from the step [s]: lat / lon / fused | after the curve [s]: lat / lon / fused |"
    )
    print("|---|---|---|---|---|---|---|")
    inside = straight = 0
    on_straights: list[float] = []
    in_curves: dict[str, list[list[float]]] = {"step": [], "end": []}
    for (c, vehicle, k), run in results.items():
        if c != case or vehicle not in vehicles_list:
            continue
        for step in run["steps"]:
            left = step["curve_left"]
            conv = [step["conv"][e] for e in ESTIMATORS]
            after = [v - left if not math.isnan(v) else v for v in conv]
            in_curve = left > 0.0
            inside += in_curve
            straight += not in_curve
            if not in_curve:
                on_straights += conv
            else:
                in_curves["step"].append(conv)
                in_curves["end"].append([max(v, 0.0) if not math.isnan(v) else v for v in after])
            print(
                f"| {vehicle} | {_seed(k)} | {step['step_s']:.2f} | {step['ay']:.2f} "
                f"| {_fmt(left, digits=2) if in_curve else 'straight'} "
                f"| {' / '.join(_fmt(v, digits=2, never='never') for v in conv)} "
                f"| {' / '.join(_fmt(max(v, 0.0), digits=2, never='never') for v in after)} |"
            )
    worst = _worst_of(on_straights)
    shown = f"{worst:.2f} s" if math.isfinite(worst) else "never"
    print(
        f"\n{inside} of {inside + straight} steps lie in a curve (from its entry's start to "
        "its exit's end: the curve gates refuse the lateral estimate there and the wheel's "
        f"above |ay| {CURVE_AY_MPS2:g} m/s² by design, `identification.settings`); the worst "
        f"convergence of any estimator after the steps on a straight: {shown}"
    )
    if inside:
        worst_in = {
            how: " / ".join(
                _fmt(_worst_of([row[k] for row in rows]), digits=2, never="never")
                for k in range(len(ESTIMATORS))
            )
            for how, rows in in_curves.items()
        }
        print(
            f"The worst of the {inside} steps in a curve, lat / lon / fused (not a target: a "
            f"linear-range estimator refuses there by design): from the step {worst_in['step']} "
            f"s, after the curve's end {worst_in['end']} s"
        )


def targets(results: dict, cases, vehicles_list) -> list[tuple[str, float, str, bool]]:
    """(target, worst value, limit, met) for each of the issue's targets the run covers."""
    out = []

    def check(name: str, value: float, limit: float, *, at_least: bool = False) -> None:
        met = bool(np.isfinite(value)) and (value >= limit if at_least else value <= limit)
        out.append((name, value, f"{'≥' if at_least else '≤'} {limit:g}", met))

    for case in cases:
        runs = _runs(results, case, vehicles_list)
        if not runs:
            continue
        if len(case) == 1:
            check(
                f"{case[0]}: fused RMSE", _stat([r["fused"]["rmse"] for r in runs], "worst"), 0.03
            )
            check(
                f"{case[0]}: fused valid",
                _stat([r["fused"]["valid"] for r in runs], "worst", low_is_bad=True),
                0.9,
                at_least=True,
            )
            continue
        for e in ESTIMATORS:
            check(f"all: {e} RMSE", _stat([r[e]["rmse"] for r in runs], "worst"), 0.05)
        for e in ESTIMATORS:
            valid = _stat([r[e]["valid"] for r in runs], "worst", low_is_bad=True)
            check(f"all: {e} valid", valid, 0.7, at_least=True)
        for key, how in (("conv", "from the step"), ("seen", "from straight")):
            for e in ESTIMATORS:
                check(
                    f"all: {e} convergence {how} [s]",
                    _stat([r[e][key] for r in runs], "worst"),
                    2.0,
                )
        for e in ESTIMATORS:
            check(f"all: {e} curve rows wrong", _stat([r[e]["wrong"] for r in runs], "worst"), 0.02)
        check("all: calibration f0 error", _stat([r["cal_f0"] for r in runs], "worst"), 0.02)
    for e, window in DROPOUT_WINDOW_S.items():
        # every run with sensor faults, alone or with the others: dropouts are rare per drive
        runs = [
            r for case in cases if "sensors" in case for r in _runs(results, case, vehicles_list)
        ]
        value = _stat([r[e]["recovery"] for r in runs], "worst", key="recovery")
        if runs and not math.isnan(value):
            check(f"sensors and all: {e} dropout recovery [s]", value, window)
    return out


def print_targets(results: dict, cases, vehicles_list, in_curves: dict | None = None) -> None:
    """The targets' lines; then, from `in_curves` (the steps kept at their nominal times,
    all effects), the worst convergence, marked as not a target."""
    print("\nTargets (issue #11; worst over vehicles and seeds; steps on straights):\n")
    for name, value, limit, met in targets(results, cases, vehicles_list):
        shown = f"{value:.3g}" if np.isfinite(value) else "never"
        print(f"- {name}: {shown} (target {limit}) {'met' if met else 'NOT met'}")
    runs = _runs(in_curves or {}, EFFECTS, vehicles_list)
    if not runs:
        return
    print(f"\nNot a target: steps at the nominal {_nominal()} s, in curves or not (all effects):\n")
    for key, how in (("conv", "from the step"), ("seen", "from straight")):
        values = [_stat([r[e][key] for r in runs], "worst") for e in ESTIMATORS]
        shown = " / ".join(_fmt(v, digits=2, never="never") for v in values)
        print(f"- convergence {how} [s], lat / lon / fused: {shown}")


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


def compare(vehicles: tuple[str, ...], workers: int) -> None:
    cases = (("speed-ramp",), ("driver-torque",), ("roughness",), ("sensors",), EFFECTS)
    print(f"\n## Estimator choices: worst over {len(vehicles)} vehicles × 1 seed\n")
    for label, settings in variants().items():
        print(f"\n### {label}\n")
        jobs = {(case, v, 0): (v, case, 100, settings) for case in cases for v in vehicles}
        table(run_all(jobs, workers), cases, vehicles)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--effects", default="", help="comma-separated cases (effect names or all)")
    parser.add_argument("--vehicles", default=",".join(VEHICLES))
    parser.add_argument("--by-vehicle", action="store_true")
    parser.add_argument("--compare", action="store_true", help="estimator choices only")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    args = parser.parse_args(argv)
    seeds = 1 if args.quick else args.seeds
    vehicles = tuple(args.vehicles.split(","))
    if args.compare:
        compare(vehicles, args.jobs)
        return 0
    cases = CASES
    if args.effects:
        wanted = args.effects.split(",")
        cases = tuple(c for c in CASES if ("all" if len(c) > 1 else c[0]) in wanted)
    settings = AnalysisSettings()
    jobs = {
        (case, vehicle, k): (vehicle, case, _seed(k), settings)
        for case in cases
        for vehicle in vehicles
        for k in range(seeds)
    }
    # the "steps inside curves" case: all effects with the steps at their nominal times
    nominal = {
        (EFFECTS, vehicle, k): (vehicle, EFFECTS, _seed(k), settings, "nominal")
        for vehicle in vehicles
        for k in range(seeds)
        if EFFECTS in cases
    }
    started = time.perf_counter()
    both = run_all(
        {
            **{("straights", *k): j for k, j in jobs.items()},
            **{("nominal", *k): j for k, j in nominal.items()},
        },
        args.jobs,
    )
    elapsed = time.perf_counter() - started
    results = {k[1:]: r for k, r in both.items() if k[0] == "straights"}
    in_curves = {k[1:]: r for k, r in both.items() if k[0] == "nominal"}
    size = f"{len(vehicles)} vehicles × {seeds} seeds"
    print(f"\n## Realistic drives: worst over {size}\n")
    table(results, cases, vehicles)
    print(f"\n## Realistic drives: median over {size}\n")
    table(results, cases, vehicles, how="median")
    if args.by_vehicle:
        for v in vehicles:
            print(f"\n### {v} (worst over {seeds} seeds)\n")
            table(results, cases, (v,))
    if EFFECTS in cases:
        print(f"\n## Steps with all effects on, placed on straights, per drive ({size})\n")
        step_table(results, EFFECTS, vehicles)
        print(
            f"\n## Steps inside curves (not a target): all effects, steps at the nominal "
            f"{_nominal()} s ({size})\n\nA step inside a curve beyond the linear tire range "
            "cannot be read by a linear-range estimator without a confidently wrong μ: the "
            "curve gates refuse the estimates there by design, and they converge after the "
            "curve's end.\n"
        )
        table(in_curves, (EFFECTS,), vehicles, all_label="all, nominal steps (worst)")
        table(
            in_curves,
            (EFFECTS,),
            vehicles,
            how="median",
            all_label="all, nominal steps (median)",
            header=False,
        )
        print()
        step_table(in_curves, EFFECTS, vehicles)
    print_targets(results, cases, vehicles, in_curves)
    drives = len(jobs) + len(nominal)
    print(f"\n{drives} drives in {elapsed:.0f} s with {args.jobs} worker(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
