"""Lateral against longitudinal μ (issue 12): a persistent disagreement beyond their
uncertainties empties the fused value and says so; consistent estimates pass."""

import dataclasses

import numpy as np
import pytest
from trfc.friction.agreement import DISAGREE_MODE, disagreement
from trfc.friction.calibration import PAPER_DEFAULT
from trfc.friction.estimate import friction
from trfc.friction.fusion import FusionSettings
from trfc.identification.identify import identify

from tests.helpers import simulated

N = 200


def _check(mu_x, *, comparable=None, std=0.01):
    rng = np.random.default_rng(4)
    mu_y = 0.8 + 0.01 * rng.standard_normal(N)
    s = np.full(N, std)
    ok = np.ones(N, dtype=bool) if comparable is None else comparable
    return disagreement(mu_y, s, mu_x, s, comparable=ok, window=40, floor_mu=0.02)


def test_consistent_estimates_pass():
    assert not _check(np.full(N, 0.8)).mask.any()


def test_persistent_offset_beyond_the_uncertainties_is_found():
    """0.35 apart with σ = sqrt(2 (0.01² + 0.02²)) ≈ 0.032: about 11 σ."""
    split = _check(np.full(N, 1.15))
    assert split.mask[40:].all()
    assert split.warning == (
        "lateral and longitudinal μ disagree beyond their uncertainties at 90% of the times both "
        "exist (median there: lateral 0.80, longitudinal 1.15): a calibration from another "
        "vehicle, or a wrong channel? The fused μ is left empty there (fusion = subsystems_disagree)"
    )


def test_a_spike_or_a_stale_stretch_after_a_step_is_not_a_disagreement():
    mu_x = np.full(N, 0.8)
    mu_x[100:105] = 1.5  # five estimates: the running median over 40 ignores them
    assert not _check(mu_x).mask.any()
    stale = np.full(N, 0.8)
    stale[100:140] = 0.2  # right after a step the slow lateral estimate is stale by design
    comparable = np.ones(N, dtype=bool)
    comparable[100:140] = False
    assert not _check(stale, comparable=comparable).mask.any()


@pytest.fixture(scope="module")
def identified():
    log, _ = simulated("paper", ((0.0, 0.8),), duration_s=12.0, noise=0.1, seed=2)
    return identify(log, methods=("ct",))


def test_calibration_from_another_vehicle_empties_the_fused_value(identified):
    """The wheel calibration 30 % off: longitudinal reads 1.14 for a true 0.8 (issue 12)."""
    wrong = dataclasses.replace(PAPER_DEFAULT.longitudinal, c=PAPER_DEFAULT.longitudinal.c * 0.7)
    calibration = dataclasses.replace(PAPER_DEFAULT, longitudinal=wrong)
    mu = friction(identified, calibration, method="ct", fusion=FusionSettings())
    refused = np.array([m == DISAGREE_MODE for m in mu.fusion_mode])
    assert refused.mean() > 0.5
    assert np.all(np.isnan(mu.fused[refused]))
    assert np.all(np.isnan(mu.fused_paper[refused]))
    assert np.all(np.isnan(mu.fused_adaptive[refused]))
    # each subsystem's own estimate stays: which one is wrong cannot be told from the log
    assert np.nanmedian(mu.lateral[refused]) == pytest.approx(0.8, abs=0.05)
    assert np.nanmedian(mu.longitudinal[refused]) == pytest.approx(0.8 / 0.7, abs=0.05)
    (warning,) = mu.warnings
    assert warning.startswith("lateral and longitudinal μ disagree beyond their uncertainties")


def test_same_log_with_its_own_calibration_is_fused(identified):
    mu = friction(identified, PAPER_DEFAULT, method="ct", fusion=FusionSettings())
    assert mu.warnings == ()
    assert DISAGREE_MODE not in mu.fusion_mode
