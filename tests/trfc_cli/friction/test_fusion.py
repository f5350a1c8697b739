"""Fusion: eq. 26 discretised exactly, equal estimates unchanged, steps followed."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from trfc.friction.fusion import FusionSettings, adaptive, complementary, detect_steps

HOP = 0.05


def test_complementary_low_pass_is_exact():
    """μy steps from 0 to 1 with μx = 0: the output is 1 - e^(-t/τ0) at every sample."""
    n = 100
    mu_y = np.r_[0.0, np.ones(n - 1)]
    mu_x = np.zeros(n)
    out, mode = complementary(mu_y, mu_x, hop_s=HOP, tau0_s=0.5)
    # the first-order low-pass driven by a held step: exact at the samples, not Euler's (1 - h/τ)^k
    expected = np.zeros(n)
    alpha = math.exp(-HOP / 0.5)
    for k in range(1, n):
        expected[k] = alpha * expected[k - 1] + (1 - alpha)
    np.testing.assert_allclose(out, expected, rtol=1e-12)
    np.testing.assert_allclose(out[1:], 1 - alpha ** np.arange(1, n), rtol=1e-12)
    assert set(mode) == {"both"}


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.05, 1.2), min_size=2, max_size=60))
def test_equal_estimates_fuse_to_themselves(values):
    mu = np.array(values)
    paper, _ = complementary(mu, mu, hop_s=HOP, tau0_s=0.5)
    np.testing.assert_allclose(paper, mu, rtol=1e-12)
    smart = adaptive(
        mu,
        np.full(mu.size, 0.01),
        mu,
        np.full(mu.size, 0.02),
        hop_s=HOP,
        lateral_window_s=2.0,
        settings=FusionSettings(),
    )
    np.testing.assert_allclose(smart.mu, mu, rtol=1e-12)


def test_one_side_missing_passes_the_other_on():
    mu_y = np.array([0.5, np.nan, 0.5, np.nan])
    mu_x = np.array([np.nan, 0.6, 0.6, np.nan])
    out, mode = complementary(mu_y, mu_x, hop_s=HOP, tau0_s=0.5)
    assert mode == ["lateral_only", "longitudinal_only", "both", "none"]
    assert out[0] == 0.5 and out[1] == 0.6 and math.isnan(out[3])
    smart = adaptive(
        mu_y,
        np.full(4, 0.01),
        mu_x,
        np.full(4, 0.01),
        hop_s=HOP,
        lateral_window_s=2.0,
        settings=FusionSettings(),
    )
    assert smart.mode == ["lateral_only", "longitudinal_only", "both", "none"]
    assert smart.mu[0] == 0.5 and smart.mu[1] == 0.6


def _step_case(seed=0):
    """μ 0.8 → 0.2 at 10 s: μx follows at once (noisy), μy one 2 s window later."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, 20, HOP)
    true = np.where(t < 10, 0.8, 0.2)
    mu_x = true + 0.02 * rng.standard_normal(t.size)
    lag = np.clip((t - 10) / 2.0, 0, 1)
    mu_y = 0.8 + (0.2 - 0.8) * lag + 0.005 * rng.standard_normal(t.size)
    return t, true, mu_x, mu_y


def _converged_after(t, est, true_new, start=10.0):
    off = (t >= start) & (np.abs(est - true_new) > 0.1)
    return (t[off].max() if off.any() else start) - start + HOP


def test_step_is_detected_once():
    t, _, mu_x, _ = _step_case()
    steps = detect_steps(mu_x, step_mu=0.1, samples=3)
    assert len(steps) == 1
    assert t[steps[0].onset] == pytest.approx(10.0, abs=0.1)
    assert steps[0].onset <= steps[0].known <= steps[0].onset + 2


def test_adaptive_follows_the_step_paper_lags():
    t, _, mu_x, mu_y = _step_case()
    paper, _ = complementary(mu_y, mu_x, hop_s=HOP, tau0_s=0.5)
    smart = adaptive(
        mu_y,
        np.full(t.size, 0.005),
        mu_x,
        np.full(t.size, 0.02),
        hop_s=HOP,
        lateral_window_s=2.0,
        settings=FusionSettings(),
    )
    # eq. 26 is pulled back toward the stale lateral value: about one steering window late.
    assert _converged_after(t, paper, 0.2) > 1.0
    # the step-aware fusion is within 0.1 a few estimates after the step
    assert _converged_after(t, smart.mu, 0.2) <= 0.25
    assert "after_step" in smart.mode
    steady = t > 14
    assert np.sqrt(np.mean((smart.mu[steady] - 0.2) ** 2)) < 0.01


def test_step_is_found_across_refused_estimates():
    """Windows straddling a step are often refused (NaN): the step is still detected."""
    x = np.r_[np.full(40, 0.8), [0.62, np.nan, 0.29], np.full(40, 0.2)]
    (step,) = detect_steps(x, step_mu=0.1, samples=3)
    assert 39 <= step.onset <= 41  # the move starts at 40; its median may show a sample early


def test_step_detection_and_fusion_are_causal():
    """Nothing before the estimate at which a step is known may change because of it:
    each output must equal the one computed from the estimates up to that time only."""
    t, _, mu_x, mu_y = _step_case(seed=4)
    std_y, std_x = np.full(t.size, 0.005), np.full(t.size, 0.02)
    (step,) = detect_steps(mu_x, step_mu=0.1, samples=3)
    assert detect_steps(mu_x[: step.known], step_mu=0.1, samples=3) == []
    full = adaptive(
        mu_y, std_y, mu_x, std_x, hop_s=HOP, lateral_window_s=2.0, settings=FusionSettings()
    )
    for m in range(step.onset, step.known + 3):
        part = adaptive(
            mu_y[: m + 1],
            std_y[: m + 1],
            mu_x[: m + 1],
            std_x[: m + 1],
            hop_s=HOP,
            lateral_window_s=2.0,
            settings=FusionSettings(),
        )
        assert part.mu[m] == full.mu[m], m
    assert full.mode[step.known - 1] == "both" and full.mode[step.known] == "after_step"


def test_noisy_wheel_estimate_raises_no_false_steps():
    """White scatter of σ 0.04 in μx: a fixed 0.1 threshold on medians of 3 crosses by chance
    now and then; measured against the scatter (4 robust σ) it does not, and a real step of
    0.5 in the same noise is still found within 4 estimates of its onset."""
    rng = np.random.default_rng(8)
    noisy = 0.5 + 0.04 * rng.standard_normal(4000)
    fixed = detect_steps(noisy, step_mu=0.1, samples=3)
    aware = detect_steps(noisy, step_mu=0.1, samples=3, noise_factor=4.0, noise_samples=40)
    assert len(fixed) > 0
    assert aware == []
    stepped = noisy.copy()
    stepped[2000:] -= 0.5
    found = detect_steps(stepped, step_mu=0.1, samples=3, noise_factor=4.0, noise_samples=40)
    assert len(found) == 1
    assert 2000 <= found[0].known <= 2004


def test_a_short_transient_of_the_wheel_estimate_is_no_step():
    """Where an acceleration starts, μx bumps up for a few estimates and dips below for two
    (seen in bench_realistic): against a reference of only the 3 estimates before, the
    return from the bump is a move of 0.11 and a false step; against the median of the 10
    before it is 0.06, no step. A real step of 0.6 is found at the same estimate either way."""
    bump = [0.53, 0.56, 0.58, 0.57, 0.55, 0.58, 0.45, 0.44]
    x = np.r_[np.full(40, 0.5), bump, np.full(40, 0.5)]
    assert len(detect_steps(x, step_mu=0.1, samples=3)) == 1
    assert detect_steps(x, step_mu=0.1, samples=3, reference_samples=10) == []
    stepped = np.r_[np.full(40, 0.8), np.full(40, 0.2)]
    short = detect_steps(stepped, step_mu=0.1, samples=3)
    long = detect_steps(stepped, step_mu=0.1, samples=3, reference_samples=10)
    assert short == long
    assert len(long) == 1
