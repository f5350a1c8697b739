"""The models against docs/method.md and docs/parameters.md: transfer functions, natural frequencies, stability."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal
from trfc.errors import ParameterError
from trfc.simulation.models import steering_model, wheel_model
from trfc.simulation.vehicle import PRESETS, SteeringParameters

PAPER = PRESETS["paper"]


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("mu", [0.15, 0.2, 0.5, 0.8, 1.0])
def test_state_space_has_design_transfer_functions(preset, mu):
    """The simulated state space and docs/method.md's transfer function are the same system."""
    vehicle = PRESETS[preset]
    for model in (
        steering_model(vehicle.steering, mu=mu, speed_mps=15.0),
        wheel_model(vehicle.wheel, mu=mu, speed_mps=15.0),
    ):
        num, den = signal.ss2tf(model.a, model.b[:, :1], model.c, np.zeros((1, 1)))
        # Both are normalised to a monic denominator; rounding of a 3x3 determinant only.
        assert_allclose(den, model.den / model.den[0], rtol=1e-10)
        expected_num = np.concatenate([np.zeros(den.size - model.num.size), model.num])
        expected_num = expected_num / model.den[0]
        # ss2tf leaves ~1e-14 of the largest coefficient where docs/method.md has an exact zero.
        assert_allclose(num[0], expected_num, rtol=1e-9, atol=1e-12 * np.abs(expected_num).max())


def test_steering_design_formulas_by_hand():
    """docs/method.md writes ω/iq = Gm K s(τs+1) / (τJd s³ + (Jd+τBd) s² + Bd s + kα/Gs²)."""
    p = PAPER.steering
    tau = p.ry_m / 15.0
    k_alpha = 0.8 / p.a_mu
    model = steering_model(p, mu=0.8, speed_mps=15.0)
    assert_allclose(model.num, [p.gm * p.k_nm_per_a * tau, p.gm * p.k_nm_per_a, 0.0])
    assert_allclose(model.den, [tau * p.jd, p.jd + tau * p.bd, p.bd, k_alpha / p.gs**2], rtol=1e-12)


@pytest.mark.parametrize(
    ("mu", "f0_hz", "zeta"),
    # docs/parameters.md: "f0 = 1.00 Hz at μ = 0.2 (ζ ≈ 1.4) and 2.00 Hz at μ = 0.8 (ζ ≈ 0.7)".
    [(0.2, 1.00, 1.4), (0.8, 2.00, 0.7)],
)
def test_paper_steering_natural_frequency(mu, f0_hz, zeta):
    model = steering_model(PAPER.steering, mu=mu, speed_mps=15.0)
    # docs/parameters.md quotes two decimals; eq. 23 gives 1.0010 and 2.0019 Hz.
    assert model.natural_frequency_hz == pytest.approx(f0_hz, abs=0.005)
    assert model.damping_ratio == pytest.approx(zeta, abs=0.05)


def test_natural_frequency_squared_is_linear_in_mu():
    """f0² = c μ + d (eqs. 25, 27) holds exactly for both models."""
    mus = np.linspace(0.1, 1.0, 7)
    for build, params in ((steering_model, PAPER.steering), (wheel_model, PAPER.wheel)):
        f2 = np.array([build(params, mu=m, speed_mps=15.0).natural_frequency_hz ** 2 for m in mus])
        slope, offset = np.polyfit(mus, f2, 1)
        assert_allclose(f2, slope * mus + offset, rtol=1e-12)
        assert slope > 0


def test_wheel_mode_is_in_the_design_range():
    """docs/method.md and docs/parameters.md: fx ≈ R/(2π) sqrt(Cx/(σx J)), 16-21 Hz for 60-100 kN of slip stiffness."""
    w = PAPER.wheel
    for mu in (0.48, 0.8):
        model = wheel_model(w, mu=mu, speed_mps=15.0)
        approx = w.radius_m / (2 * math.pi) * math.sqrt(w.slip_stiffness(mu) / (w.sigma_x_m * 1.0))
        # The exact value adds Bw·vx to R²Cx (0.1 · 15 against 9e3 N m: under 0.02 %).
        assert model.natural_frequency_hz == pytest.approx(approx, rel=2e-4)
        assert 16.0 <= model.natural_frequency_hz <= 21.5


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("mu", [0.2, 0.8])
def test_frf_peak_sits_at_the_natural_frequency(preset, mu):
    """The amplitude ratio peaks at f0; the relaxation zero moves it a little (docs/method.md)."""
    vehicle = PRESETS[preset]
    steer = steering_model(vehicle.steering, mu=mu, speed_mps=15.0)
    wheel = wheel_model(vehicle.wheel, mu=mu, speed_mps=15.0)
    # τ = 3.3 ms against a 0.16-0.5 s period: the third pole moves the peak by < 0.1 %.
    assert steer.frf_peak_hz(0.1, 10.0) == pytest.approx(steer.natural_frequency_hz, rel=1e-3)
    # The zero at 1/τx = 30 rad/s lifts |H| at high frequency and ζ up to 0.22 pulls the peak
    # down: together under 1 % at these damping ratios.
    assert wheel.frf_peak_hz(1.0, 100.0) == pytest.approx(wheel.natural_frequency_hz, rel=1e-2)


def test_table1_damping_read_as_rad_is_refused():
    """Bd = 0.03 N m s/rad (Table 1 misread) is unstable at μ = 0.8 (docs/parameters.md)."""
    wrong = SteeringParameters(**{**PAPER.steering.__dict__, "bd": 0.03})
    assert steering_model(wrong, mu=0.1, speed_mps=15.0).damping_ratio > 0  # stable at low μ
    with pytest.raises(
        ParameterError,
        match=r"steering model unstable at μ = 0\.8, vx = 15 m/s: the tire relaxation needs "
        r"Bd·\(Jd \+ τ·Bd\) > τ·Jd·kα/Gs², here 0\.003003 ≤ 0\.005274 "
        r"\(Bd = 0\.03 N m s/rad, τ = 0\.003333 s\); "
        r"raise Bd, lower ry or drive faster",
    ):
        steering_model(wrong, mu=0.8, speed_mps=15.0)


def test_relaxation_condition_matches_eigenvalues():
    """The refusal condition is exactly where a pole crosses into the right half plane."""
    base = PAPER.steering.__dict__
    for bd in np.linspace(0.02, 0.2, 37):
        params = SteeringParameters(**{**base, "bd": float(bd)})
        tau = params.ry_m / 15.0
        k_col = (0.8 / params.a_mu) / params.gs**2
        stable = bool(np.all(np.roots([tau * params.jd, params.jd + tau * bd, bd, k_col]).real < 0))
        if stable:
            steering_model(params, mu=0.8, speed_mps=15.0)
        else:
            with pytest.raises(ParameterError, match="unstable"):
                steering_model(params, mu=0.8, speed_mps=15.0)


def test_bad_speed_and_stiffness_are_refused():
    with pytest.raises(ParameterError, match=r"vehicle speed 0\.0 m/s must be positive"):
        wheel_model(PAPER.wheel, mu=0.8, speed_mps=0.0)
    with pytest.raises(ParameterError, match=r"aligning stiffness kα = 0 N m/rad at μ = 0"):
        steering_model(PAPER.steering, mu=0.0, speed_mps=15.0)
    with pytest.raises(ParameterError, match=r"slip stiffness Cx = -1\.25e\+04 N at μ = -0\.1"):
        wheel_model(PAPER.wheel, mu=-0.1, speed_mps=15.0)
