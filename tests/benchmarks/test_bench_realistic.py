"""bench_realistic's accounting of steps and dropouts against the curves of a drive."""

import math

import numpy as np
import pytest
from trfc.pipeline.analyze import AnalysisSettings
from trfc.simulation.effects import EFFECTS, Curve, Curves, RealisticEffects, draw_effects
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

from benchmarks.bench_realistic import (
    CURVE_AY_MPS2,
    DURATION_S,
    ESTIMATORS,
    PROFILE,
    STEP_FOLLOW_S,
    STEP_LEAD_S,
    _curve_left,
    _simulate,
    _straight_for,
    place_steps,
    run_one,
    step_table,
)

NOMINAL = tuple(t for t, _ in PROFILE[1:])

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
    # the steps in curves are summed up apart: from the step and after the curve's end
    assert "from the step 4.70 / 4.70 / 4.70 s, after the curve's end 0.10 / 0.10 / 0.10 s" in out


def _fits(curves: Curves, time_s: float) -> bool:
    """Whether `time_s` has STEP_LEAD_S of straight before and STEP_FOLLOW_S after it, read
    from the curvature itself on a 1 ms grid (not from `Curves.straights`); a step placed
    exactly STEP_LEAD_S after a curve's exit reads a utilisation of rounding size there."""
    if time_s + STEP_FOLLOW_S > DURATION_S:
        return False
    t = np.arange(time_s - STEP_LEAD_S, time_s + STEP_FOLLOW_S + 5e-4, 1e-3)
    return bool(np.all(np.abs(curves.utilisation(t)) < 1e-9))


@pytest.mark.parametrize("seed", [100, 117, 134])  # bench_realistic's three seeds
def test_steps_are_placed_on_the_nearest_straight_long_enough(seed):
    curves = draw_effects(EFFECTS, seed=seed, duration_s=DURATION_S).curves
    assert curves is not None
    placed = place_steps(curves, NOMINAL, DURATION_S)
    # the same seed draws the same curves, so the same times
    again = draw_effects(EFFECTS, seed=seed, duration_s=DURATION_S).curves
    assert place_steps(again, NOMINAL, DURATION_S) == placed
    earliest = STEP_FOLLOW_S
    for step, nominal in zip(placed, NOMINAL, strict=True):
        assert step >= earliest - 1e-9
        assert _fits(curves, step)
        # no time nearer the nominal one fits (searched on a 10 ms grid, the placed time
        # itself on an edge within 1 ms of the grid's)
        grid = np.arange(earliest, DURATION_S, 0.01)
        near = grid[np.abs(grid - nominal) < abs(step - nominal) - 0.002]
        assert not any(_fits(curves, float(t)) for t in near)
        earliest = step + STEP_FOLLOW_S


def test_the_nominal_steps_of_seed_134_lie_in_curves_and_move_out():
    """Seed 134's curves hold both nominal steps (12 s, 24 s), the worst case of the fixed
    profile; placed, the simulated drive's μ steps where `place_steps` says, and the true
    |ay| there is within the curve gate for the straight the step needs."""
    curves = draw_effects(EFFECTS, seed=134, duration_s=DURATION_S).curves
    assert curves is not None
    assert all(curves.utilisation(np.array(NOMINAL)) != 0.0)
    placed = place_steps(curves, NOMINAL, DURATION_S)
    assert all(abs(p - n) > 0.5 for p, n in zip(placed, NOMINAL, strict=True))
    drive = _simulate("paper", PROFILE, DURATION_S, ("curves",), 134, on_straights=True)
    assert tuple(s.start_s for s in drive.segments[1:]) == placed
    assert [s.mu for s in drive.segments] == [m for _, m in PROFILE]
    for step in placed:
        assert _straight_for(drive, step - STEP_LEAD_S, STEP_LEAD_S + STEP_FOLLOW_S)
        assert _curve_left(drive, step) == 0.0
    assert all(_curve_left(drive, t) > 0.0 for t in NOMINAL)  # the same curves
    assert CURVE_AY_MPS2 == 0.3  # the curve gate's limit the straights are read against


def test_without_curves_the_steps_stay_and_without_a_straight_they_are_refused():
    assert place_steps(None, NOMINAL, DURATION_S) == NOMINAL
    assert place_steps(Curves(()), NOMINAL, DURATION_S) == NOMINAL
    busy = Curves((Curve(3.0, 2.0, 26.0, 0.3, 1.0),))  # 3-33 s: no straight of 6 s after 5 s
    with pytest.raises(ValueError, match="no straight of 6 s left for the step at 12 s after 5 s"):
        place_steps(busy, NOMINAL, DURATION_S)


def test_an_unknown_step_placement_is_refused():
    with pytest.raises(ValueError, match="steps 'anywhere': use one of straights, nominal"):
        run_one("paper", ("curves",), 100, AnalysisSettings(), "anywhere")
