"""μ after a friction step: the lateral restart and its stiffness-only refit."""

import math

import numpy as np
import pytest
from trfc.friction.calibration import Calibration, SubsystemCalibration
from trfc.friction.estimate import friction
from trfc.friction.evaluation import convergence_time, segments
from trfc.friction.fusion import FusionSettings, detect_steps
from trfc.identification.ct import fit_spans, refit_stiffness, regression_columns
from trfc.identification.identify import identify
from trfc.pipeline.analyze import results_table

from tests.helpers import simulated

STEP_S = 8.0
SEEDS = (0, 1, 2)


def _run(seed, profile=((0.0, 0.8), (STEP_S, 0.2))):
    log, drive = simulated("paper", profile, duration_s=12.0, noise=0.1, seed=seed)
    return identify(log, methods=("ct",)), drive


@pytest.fixture(scope="module")
def runs():
    return [_run(seed) for seed in SEEDS]


def _true_calibration(drive):
    """f0² = c μ + d through the simulator's true f0 of both segments (exact for the model)."""

    def line(attr):
        a, b = drive.segments
        fa, fb = getattr(a, attr), getattr(b, attr)
        c = (fa**2 - fb**2) / (a.mu - b.mu)
        return SubsystemCalibration(c, fa**2 - c * a.mu, 0.0, 0.0, 0.0, None, "truth")

    return Calibration(line("f0_steer_hz"), line("f0_wheel_hz"), source="truth")


def test_stiffness_refit_pins_f0_down_soon_after_a_step(runs):
    """0.8 s after 0.8 → 0.2, the stiffness-only refit is within 15 % of the new f0, where
    a free five-parameter fit of the same samples is not.

    Tolerance: μ ∝ f0² here, so the 0.1 band around μ 0.2 is ±22 % in f0; the refit's worst
    over 8 seeds in development was 11 %. The free fit sees 0.8 of an over-damped period
    and the pre-step data in its prefilter: it was off by 37 % (median) to 75 %.
    """
    refit_errors, free_errors = [], []
    for identification, drive in runs:
        steering = identification.subsystems["steering"]
        settings = steering.settings
        rate = settings.rate_hz
        step = round((STEP_S - steering.clock_start_s) * rate)
        window = round(settings.window_s * rate)
        columns = regression_columns(steering.current, steering.speed, settings)
        before = fit_spans(columns, np.array([step - window]), np.array([step]), sample=1)
        stop = np.array([step + round(0.8 * rate)])
        refit = refit_stiffness(columns, before.theta[0], step, stop, settings)
        free = fit_spans(columns, np.array([step]), stop, sample=1)
        truth = drive.segments[1].f0_steer_hz
        refit_errors.append(abs(refit.f0_hz[0] / truth - 1))
        free_errors.append(abs(np.nan_to_num(free.f0_hz[0]) / truth - 1))
        assert refit.f0_std_hz[0] > 0
    assert max(refit_errors) < 0.15, refit_errors
    assert min(free_errors) > 0.2, free_errors


def _lateral_convergence(identification, drive, fusion):
    mu = friction(identification, _true_calibration(drive), method="ct", fusion=fusion)
    t = identification.time_s
    reference = np.where(t < STEP_S, 0.8, 0.2)
    return convergence_time(t, mu.lateral, segments(t, reference)[1]), mu


def test_lateral_converges_within_a_second_after_a_step(runs):
    """The issue's target (≤ 1.0 s at 10 % noise), against ≥ one steering window without the
    restart (windows straddle the step until they have passed it)."""
    for identification, drive in runs:
        with_restart, _ = _lateral_convergence(identification, drive, FusionSettings())
        without, _ = _lateral_convergence(identification, drive, FusionSettings(restart_s=0))
        assert with_restart <= 1.0, with_restart
        assert without >= 1.5, without


def test_restart_changes_nothing_before_the_step_is_known(runs):
    identification, drive = runs[0]
    _, restarted = _lateral_convergence(identification, drive, FusionSettings())
    _, plain = _lateral_convergence(identification, drive, FusionSettings(restart_s=0))
    fusion = FusionSettings()
    (step,) = detect_steps(
        restarted.longitudinal, step_mu=fusion.step_mu, samples=fusion.step_samples
    )
    known = step.known
    np.testing.assert_array_equal(restarted.lateral[:known], plain.lateral[:known])
    assert not np.array_equal(restarted.lateral[known:], plain.lateral[known:])
    assert restarted.steps_s.tolist() == [identification.time_s[step.onset]]
    assert math.isclose(restarted.steps_s[0], STEP_S, abs_tol=0.15)


def test_results_give_the_f0_that_mu_lateral_came_from(runs):
    """f0_steer_hz is the refitted track after steps, so the calibration turns it into
    mu_lateral row by row; the per-method column keeps the sliding windows."""
    identification, drive = runs[1]
    calibration = _true_calibration(drive)
    mu = friction(identification, calibration, method="ct", fusion=FusionSettings())
    table = results_table(identification, main_method="ct", mu=mu, mu_ref=None)
    f0 = table["f0_steer_hz"].to_numpy()
    expected, _ = calibration.lateral.mu(f0, np.zeros_like(f0))
    valid = np.isfinite(table["mu_lateral"].to_numpy())
    np.testing.assert_allclose(table["mu_lateral"].to_numpy()[valid], expected[valid], rtol=1e-12)
    after = (identification.time_s > STEP_S + 0.7) & (identification.time_s < STEP_S + 1.5)
    assert not np.allclose(f0[after], table["f0_steer_ct_hz"].to_numpy()[after])
    assert table["flags_steer"].str.contains("after_step").any()
