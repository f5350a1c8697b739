"""`calibrate_logs` on realistic constant-μ logs: each point's f0 against the simulator's truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from trfc.parsers.series import LogData, TimeSeries
from trfc.pipeline.calibrate import calibrate_logs
from trfc.simulation.effects import EFFECTS, draw_effects
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SimulatedDrive, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

DURATION_S = 20.0


def _drive(mu: float, seed: int) -> SimulatedDrive:
    """A constant-μ drive of the paper vehicle with every realistic effect (sizes by `seed`)."""
    settings = SimulationSettings(
        profile=(MuStep(0.0, mu),),
        duration_s=DURATION_S,
        seed=seed,
        effects=draw_effects(EFFECTS, seed=seed, duration_s=DURATION_S),
    )
    return simulate_drive(PRESETS["paper"], settings)


def _log(drive: SimulatedDrive, name: str) -> LogData:
    signals = {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}
    return LogData(Path(name), "sim", 0, signals, ())


def _truth(drive: SimulatedDrive, attr: str) -> float:
    """The f0 of the straight parts (curves lower it; their windows are refused) [Hz]."""
    track = drive.truth_track
    assert track is not None
    return float(np.max(getattr(track, attr)))


def test_over_damped_snow_mode_calibrates_within_two_percent():
    """Paper vehicle on snow (μ 0.2): an over-damped 1 Hz steering mode (ζ ≈ 1.4) next to the
    driver's 0.3-0.8 Hz corrections, which the EPS assists (an input correlated with the
    current, measured only through the torsion bar), plus speed ramps, curves, roughness
    and sensor faults; seed 101 is bench_realistic's snow log of its first seed.

    Its 2 s windows' f0 scatter with an interquartile range of 15 %, and they differ
    tenfold in what they know: the plain median of the windows' f0 put this log's point
    3.2 % low. The weighted median (`window_centre`) gives each window its information's
    share. Tolerance 2 %: the issue's target for calibration points, which the weighted
    median meets with room (worst 1.3 % over 3 vehicles × 6 seeds × 2 frictions in
    bench_realistic; 0.5 % on this log). The cement log (μ 0.8, ζ ≈ 0.7) is the second
    friction the fit needs, held to the same tolerance, as are both wheel points.
    """
    snow, cement = _drive(0.2, 101), _drive(0.8, 102)
    drives = {"snow.mcap": snow, "cement.mcap": cement}
    cal = calibrate_logs([(_log(snow, "snow.mcap"), 0.2), (_log(cement, "cement.mcap"), 0.8)])
    assert cal.lateral is not None
    assert cal.longitudinal is not None
    for sub, attr in ((cal.lateral, "f0_steer_hz"), (cal.longitudinal, "f0_wheel_hz")):
        assert len(sub.points) == 2
        for point in sub.points:
            truth = _truth(drives[point.log], attr)
            assert point.f0_hz == pytest.approx(truth, rel=0.02), (point.log, attr)
