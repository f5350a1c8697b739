"""Natural frequencies identified back from simulated drives whose answer is known."""

import numpy as np
import pytest
from trfc.identification import rls
from trfc.identification.identify import identify
from trfc.identification.modes import Flag
from trfc.identification.settings import STEERING

from tests.helpers import simulated

TRUTH = {"steering": "f0_steer_hz", "wheel": "f0_wheel_hz"}


def _errors(result, drive, subsystem, method, after_s=3.0):
    """Relative f0 errors of valid windows lying wholly inside a constant-μ segment."""
    track = result.subsystems[subsystem].tracks[method]
    window = result.subsystems[subsystem].settings.window_s
    errs = []
    for seg in drive.segments:
        inside = (result.time_s - window >= seg.start_s + after_s) & (result.time_s <= seg.end_s)
        keep = inside & track.valid
        errs.append(track.f0_hz[keep] / getattr(seg, TRUTH[subsystem]) - 1)
    return np.concatenate(errs)


@pytest.fixture(scope="module")
def light():
    log, drive = simulated(
        "light-damping", ((0.0, 0.8), (20.0, 0.2)), duration_s=40.0, noise=0.1, seed=1
    )
    return identify(log), drive


@pytest.fixture(scope="module")
def paper():
    log, drive = simulated("paper", ((0.0, 0.8), (20.0, 0.2)), duration_s=40.0, noise=0.1, seed=2)
    return identify(log), drive


@pytest.mark.parametrize(
    ("subsystem", "method", "tolerance"),
    [
        # The target for the lightly damped steering mode at 10 % noise is 1 %; the
        # benchmark measures 0.1-0.3 % for ct, 0.5-1.3 % for arx, 0.2-0.9 % for rls.
        ("steering", "ct", 0.01),
        ("steering", "arx", 0.02),
        ("steering", "rls", 0.02),
        # 0.25 s wheel windows: ct 0.2-0.4 %, arx 0.3-1 %.
        ("wheel", "ct", 0.01),
        ("wheel", "arx", 0.02),
    ],
)
def test_light_damping_median_error(light, subsystem, method, tolerance):
    result, drive = light
    errs = _errors(result, drive, subsystem, method)
    assert errs.size > 100
    assert np.median(np.abs(errs)) <= tolerance


def test_over_damped_paper_steering_by_continuous_time_fit(paper):
    """ζ = 1.4 at μ 0.2: the issue's target is 3 % with 2 s windows; ct measures 1.5-2 %."""
    result, drive = paper
    errs = _errors(result, drive, "steering", "ct")
    assert np.median(np.abs(errs)) <= 0.03
    assert abs(np.median(errs)) <= 0.01  # and no bias beyond the spread's median


def test_wheel_paper_preset(paper):
    result, drive = paper
    assert np.median(np.abs(_errors(result, drive, "wheel", "ct"))) <= 0.01


@pytest.mark.parametrize("segment", [0, 1])
@pytest.mark.parametrize("subsystem", ["steering", "wheel"])
def test_uncertainty_matches_the_scatter(light, subsystem, segment):
    """The stated std(f0) predicts the window-to-window scatter of the errors."""
    result, drive = light
    track = result.subsystems[subsystem].tracks["ct"]
    window = result.subsystems[subsystem].settings.window_s
    seg = drive.segments[segment]
    keep = track.valid & (result.time_s - window > seg.start_s + 3) & (result.time_s < seg.end_s)
    errors = track.f0_hz[keep] - getattr(seg, TRUTH[subsystem])
    ratio = np.std(errors) / np.median(track.f0_std_hz[keep])
    # Overlapping windows leave ~10-100 independent ones per segment, so the scatter itself is
    # known to ±30 % or so: a factor of two either way is the test (measured 0.9-1.6).
    assert 0.5 <= ratio <= 2.0
    # The std covers noise, not model error; the remaining bias (unmodelled tire relaxation
    # pole, prefilter discretisation) stays under 0.5 % of f0.
    assert abs(np.mean(errors)) <= 0.005 * getattr(seg, TRUTH[subsystem])


def test_jittered_clocks_and_other_rates():
    """Steering at 200 Hz and wheel at 800 Hz, 30 % of a period of jitter, still within 1 %."""
    log, drive = simulated(
        "light-damping",
        duration_s=25.0,
        noise=0.05,
        seed=4,
        jitter=0.3,
        steer_rate_hz=200.0,
        wheel_rate_hz=800.0,
    )
    result = identify(log, methods=("ct",))
    for subsystem in ("steering", "wheel"):
        assert np.median(np.abs(_errors(result, drive, subsystem, "ct"))) <= 0.01


def test_estimates_are_causal_and_windows_end_at_their_time(light):
    result, _ = light
    assert np.allclose(np.diff(result.time_s), STEERING.hop_s)
    for name, sub in result.subsystems.items():
        track = sub.tracks["ct"]
        first_valid = result.time_s[np.argmax(track.valid)]
        # No estimate before a whole window (plus the prefilter settling) has been seen.
        assert first_valid >= sub.settings.window_s, name
        assert (track.flags[result.time_s < sub.settings.window_s] & Flag.NOT_COVERED).all()


def test_rls_follows_a_friction_step(light):
    """After μ 0.8 → 0.2 at 20 s the recursive estimate settles within 5 memory constants."""
    result, drive = light
    for subsystem, attr in TRUTH.items():
        sub = result.subsystems[subsystem]
        track = sub.tracks["rls"]
        settle = 20.0 + 5 * sub.settings.rls_memory_s
        late = track.valid & (result.time_s > settle)
        assert np.median(np.abs(track.f0_hz[late] / getattr(drive.segments[1], attr) - 1)) < 0.03


def test_rls_recursion_equals_the_textbook_update():
    """The moment recursion gives the P-matrix RLS's θ (to round-off) at every sample."""
    rng = np.random.default_rng(9)
    n, p = 3000, 4
    phi = rng.standard_normal((n, p))
    target = phi @ np.array([0.5, -1.0, 2.0, 0.1]) + 0.3 * rng.standard_normal(n)
    usable = rng.uniform(size=n) > 0.05
    lam = 0.99
    reference = rls._run(phi, target, usable, lam)
    at = np.arange(100, n, 97)
    got = rls._exponential_fit(phi, target, usable, lam, at)
    np.testing.assert_allclose(got, reference[at], rtol=1e-6, atol=1e-9)
