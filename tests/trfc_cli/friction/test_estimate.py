"""μ after a friction step: the lateral restart and its stiffness-only refit."""

import dataclasses
import math

import numpy as np
import pytest
from trfc.defaults import LATERAL_RESTART_S
from trfc.friction.calibration import Calibration, SubsystemCalibration
from trfc.friction.estimate import friction
from trfc.friction.evaluation import convergence_time, segments
from trfc.friction.fusion import FusionSettings, detect_steps
from trfc.friction.recovery import refit_across_gaps
from trfc.identification.ct import fit_spans, refit_stiffness, regression_columns
from trfc.identification.identify import identify
from trfc.identification.settings import CURVE_SMOOTHING_S, WHEEL
from trfc.pipeline.analyze import results_table
from trfc.simulation.effects import Curve, Curves, DriverTorque, RealisticEffects
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SensorSettings, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

from tests.helpers import as_log, simulated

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


DROPOUT = (3.0, 3.4)
"""A dropout of one subsystem's messages [s, s)."""


def _with_dropout(log, prefix: str):
    """`log` with no messages of the signals starting with `prefix` during `DROPOUT`."""
    signals = dict(log.signals)
    for name, s in log.signals.items():
        if name.startswith(prefix):
            keep = (s.time_s < DROPOUT[0]) | (s.time_s >= DROPOUT[1])
            signals[name] = dataclasses.replace(s, time_s=s.time_s[keep], values=s.values[keep])
    return dataclasses.replace(log, signals=signals)


@pytest.fixture(scope="module")
def dropouts():
    """A drive at μ 0.8 at 10 % noise (0.2 from 7.5 s, for the calibration through both),
    and its logs with a wheel and a steering dropout."""
    log, drive = simulated("paper", ((0.0, 0.8), (7.5, 0.2)), duration_s=10.0, noise=0.1, seed=3)
    return drive, {p: identify(_with_dropout(log, p), methods=("ct",)) for p in ("wheel", "steer")}


def _first_right(t, mu, after_s):
    """Seconds after `after_s` until `mu` is valid and within 0.1 of 0.8."""
    good = (t >= after_s) & np.isfinite(mu) & (np.abs(mu - 0.8) <= 0.1)
    return float(t[good][0] - after_s)


def test_wheel_estimates_are_back_within_a_window_after_a_dropout(dropouts):
    """The windows a gap spoiled are refitted on the rows they hold, with the prefilter's
    free responses from the restart: the first valid f0 after the return comes at most a
    wheel window (0.25 s) later, where the sliding fit needs the window plus the prefilter's
    settling (8 / (2π 20 Hz) = 64 ms); every refitted f0 is within 3 % of the truth (the
    sliding windows' own scatter at 10 % noise is about 1 %, and these hold fewer rows)."""
    drive, ident = dropouts
    wheel = ident["wheel"].subsystems["wheel"]
    t = ident["wheel"].time_s
    refitted = refit_across_gaps(wheel, t)
    assert refitted is not None
    truth = drive.segments[0].f0_wheel_hz
    after = (t >= DROPOUT[1]) & (t < 7.5)
    first_refit = t[after & refitted.valid][0] - DROPOUT[1]
    first_plain = t[after & wheel.tracks["ct"].valid][0] - DROPOUT[1]
    assert first_refit <= WHEEL.window_s, first_refit
    assert first_plain > WHEEL.window_s + 0.06, first_plain
    changed = refitted.valid & ~wheel.tracks["ct"].valid
    assert changed.sum() >= 3
    np.testing.assert_allclose(refitted.f0_hz[changed], truth, rtol=0.03)
    mu = friction(ident["wheel"], _true_calibration(drive), method="ct", fusion=FusionSettings())
    assert _first_right(t, mu.longitudinal, DROPOUT[1]) <= WHEEL.window_s


def test_lateral_estimate_is_back_within_a_window_after_a_dropout(dropouts):
    """After a steering dropout the lateral fit restarts at the signals' return with the
    other parameters held from before the gap: μ is valid and within 0.1 soon after the
    restart time (0.6 s), well within one steering window; the sliding windows alone need the window
    plus the prefilter's settling (2 s + 8 / (2π 2 Hz) = 2.64 s)."""
    drive, ident = dropouts
    identification = ident["steer"]
    t = identification.time_s
    calibration = _true_calibration(drive)
    restarted = friction(identification, calibration, method="ct", fusion=FusionSettings())
    plain = friction(identification, calibration, method="ct", fusion=FusionSettings(restart_s=0))
    back = _first_right(t, restarted.lateral, DROPOUT[1])
    # the restart time, then up to a hop of the estimate clock and the refit's μ std gate
    assert back <= LATERAL_RESTART_S + 0.4, back
    assert _first_right(t, plain.lateral, DROPOUT[1]) >= 2.6
    later = (t >= DROPOUT[1]) & (t < 7.5)
    valid = later & np.isfinite(restarted.lateral)
    assert np.max(np.abs(restarted.lateral[valid] - 0.8)) < 0.1
    assert np.isfinite(restarted.fused[later]).all()  # the wheel carries it meanwhile


def test_lateral_restart_after_a_step_in_a_curve_starts_where_it_is_straight():
    """A step (0.8 → 0.2) inside a curve: the curve gate refuses the lateral windows by design
    until the window and the prefilter's memory have left the curve (2.64 s after it).
    The restart takes its data only from where the vehicle is straight again (|ay| ≤ 0.3,
    Gates.turning), so μ is valid and within 0.1 of 0.2 within 1.5 s of that moment (restart
    0.6 s, then the refit's μ std ≤ 0.05); no valid lateral estimate inside the curve."""
    curve = Curve(start_s=5.0, ramp_s=1.0, hold_s=2.0, utilisation=0.3, sign=1.0)
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8), MuStep(6.5, 0.2)),
        duration_s=14.0,
        seed=2,
        sensors=SensorSettings(output_noise=0.1),
        effects=RealisticEffects(curves=Curves((curve,))),
    )
    drive = simulate_drive(PRESETS["light-damping"], settings)
    identification = identify(as_log(drive), methods=("ct",))
    t = identification.time_s
    track = drive.truth_track
    bent = np.abs(track.lateral_acceleration_mps2) > 0.3
    straight_s = float(track.time_s[bent][-1])
    mu = friction(identification, _true_calibration(drive), method="ct", fusion=FusionSettings())
    good = (t > straight_s) & np.isfinite(mu.lateral) & (np.abs(mu.lateral - 0.2) <= 0.1)
    assert t[good][0] - straight_s <= 1.5, t[good][0] - straight_s
    # from when |ay| passes 0.3 (plus the gate's 0.2 s smoothing) to the curve's end
    turning = (t >= track.time_s[bent][0] + CURVE_SMOOTHING_S) & (t <= straight_s)
    assert not np.isfinite(mu.lateral[turning]).any()
    plain = friction(
        identification, _true_calibration(drive), method="ct", fusion=FusionSettings(restart_s=0)
    )
    assert t[(t > straight_s) & np.isfinite(plain.lateral)][0] - straight_s >= 2.0


@pytest.mark.parametrize("seed", [0, 1, 4])
def test_lateral_refit_after_a_step_holds_gains_of_the_lookback_not_of_one_window(seed):
    """A step (0.8 → 0.2) on the paper vehicle (over-damped snow mode) with the driver's
    hands off for the 3 s before it and on again after it. The last clean window before the
    step saw no torque, so its torque gains (g1, g0 of the steer_torque input) are whatever
    fits noise; held, they multiply the torque of the hands once they are back, and the
    stiffness refit came out 0.1-0.4 off until the sliding window took over (2.65-2.70 s for
    these seeds, as in bench_realistic's driver-torque drives; seeds 2, 3, 5 happened to
    pass). The median over the lookback's clean windows (some with the hands on), fitted
    without the F u terms (b0 = g0 = 0, exact for the column), gives μ within 0.1 of 0.2
    0.6-0.7 s after the step (all six seeds) and it stays there.

    Tolerance: 1.2 s is the restart (0.6 s) plus the detection's delay (3 estimates) and
    the refit's μ std gate, with margin; the one-window hold fails it by more than 1 s.
    """
    step_s = 8.0
    driver = DriverTorque(rms_nm=0.2, bandwidth_hz=0.5, hands_on=((1.0, 5.0), (8.2, 14.0)))
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8), MuStep(step_s, 0.2)),
        duration_s=14.0,
        seed=seed,
        sensors=SensorSettings(output_noise=0.05),
        effects=RealisticEffects(driver=driver),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    identification = identify(as_log(drive), methods=("ct",))
    t = identification.time_s
    mu = friction(identification, _true_calibration(drive), method="ct", fusion=FusionSettings())
    seg = segments(t, np.where(t < step_s, 0.8, 0.2))[1]
    converged = convergence_time(t, mu.lateral, seg)
    assert converged <= 1.2, converged
