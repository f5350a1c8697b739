"""bench_realistic's accounting of steps and dropouts against the curves of a drive."""

import math

import numpy as np
from trfc.simulation.effects import Curve, Curves, RealisticEffects
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

from benchmarks.bench_realistic import ESTIMATORS, _curve_left, _straight_for, step_table

CURVE = Curve(start_s=2.0, ramp_s=1.0, hold_s=2.0, utilisation=0.3, sign=1.0)
"""Entry 2-3 s, held 3-5 s (|ay| 0.3 · 0.8 · 9.81 = 2.35 m/s²), exit 5-6 s."""


def _drive():
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8),),
        duration_s=8.0,
        seed=1,
        effects=RealisticEffects(curves=Curves((CURVE,))),
    )
    return simulate_drive(PRESETS["paper"], settings)


def test_a_step_knows_the_time_left_of_its_curve():
    drive = _drive()
    assert _curve_left(drive, 1.0) == 0.0
    assert math.isclose(_curve_left(drive, 4.0), 2.0)  # the exit ends at 6 s
    assert _curve_left(drive, 6.5) == 0.0


def test_a_dropout_counts_only_before_a_straight_as_long_as_its_target():
    drive = _drive()
    assert _straight_for(drive, 0.0, 1.5)  # |ay| passes 0.3 m/s² 0.13 s into the entry
    assert not _straight_for(drive, 0.0, 2.5)
    assert _straight_for(drive, 6.0, 1.9)


def test_step_table_counts_the_steps_in_curves_and_the_worst_on_straights(capsys):
    def run(steps):
        return {
            "steps": [
                {"step_s": s, "ay": ay, "curve_left": left, "conv": dict.fromkeys(ESTIMATORS, c)}
                for s, ay, left, c in steps
            ]
        }

    case = ("curves",)
    results = {
        (case, "paper", 0): run([(12.0, 0.0, 0.0, 0.5), (24.0, 1.28, 4.6, 4.7)]),
        (case, "suv", 0): run([(12.0, 0.0, 0.0, 1.2), (24.0, 0.0, 0.0, np.nan)]),
        (("eps",), "paper", 0): run([(12.0, 0.0, 0.0, 9.0)]),  # another case: left out
    }
    step_table(results, case, ("paper", "suv"))
    out = capsys.readouterr().out
    step_table(results, case, ("paper",))
    assert "after the steps on a straight: 0.50 s" in capsys.readouterr().out
    assert "| paper | 100 | 24.00 | 1.28 | 4.60 | 4.70 / 4.70 / 4.70 | 0.10 / 0.10 / 0.10 |" in out
    assert "| suv | 100 | 24.00 | 0.00 | straight | never / never / never |" in out
    # a step on a straight that never converged makes the worst there "never"
    assert "1 of 4 steps lie in a curve" in out
    assert "after the steps on a straight: never" in out
