"""Picking the friction mode among discrete poles: spurious pairs, Nyquist poles, over-damping."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from trfc.identification.arx import _select
from trfc.identification.modes import Flag, continuous_mode, dominant_discrete_mode, flag_names

RATE = 25.0
BAND = (0.3, 5.0)


def _z(f_hz, zeta):
    w = 2 * np.pi * f_hz
    s = -zeta * w + 1j * w * np.sqrt(1 - zeta**2)
    return np.exp(s / RATE)


def test_spurious_light_pair_is_not_taken_over_the_fr_peak():
    """A lightly damped spurious pair at 4 Hz loses to the real mode at 2 Hz where the FRF peaks."""
    real, spurious = _z(2.0, 0.3), _z(4.0, 0.01)
    poles = np.array([real, np.conj(real), spurious, np.conj(spurious)])
    f0, zeta = dominant_discrete_mode(poles, RATE, BAND, peak_hz=2.05)
    assert f0 == pytest.approx(2.0, rel=1e-9)
    assert zeta == pytest.approx(0.3, rel=1e-9)
    least_damped = min([(2.0, 0.3), (4.0, 0.01)], key=lambda c: c[1])
    assert least_damped[0] != f0  # the naive rule would have failed here


def test_nyquist_and_unstable_poles_are_ignored():
    poles = np.array([-0.95 + 0.0j, _z(1.5, 0.2), np.conj(_z(1.5, 0.2)), 1.2 + 0.1j, 1.2 - 0.1j])
    f0, _ = dominant_discrete_mode(poles, RATE, BAND, peak_hz=1.4)
    assert f0 == pytest.approx(1.5, rel=1e-9)


def test_over_damped_mode_is_the_geometric_mean_of_two_real_poles():
    s1, s2 = -2.77, -14.28  # the paper steering at μ 0.2
    poles = np.exp(np.array([s1, s2, -300.0]) / RATE).astype(complex)
    f0, zeta = dominant_discrete_mode(poles, RATE, BAND, peak_hz=1.0)
    assert f0 == pytest.approx(np.sqrt(s1 * s2) / (2 * np.pi), rel=1e-9)
    assert zeta == pytest.approx((-s1 - s2) / (2 * np.sqrt(s1 * s2)), rel=1e-9)


def test_no_candidate_in_band():
    poles = np.array([_z(8.0, 0.1), np.conj(_z(8.0, 0.1))])
    assert np.isnan(dominant_discrete_mode(poles, RATE, BAND, peak_hz=4.0)[0])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.1, 8.0), st.floats(0.02, 0.95)), min_size=1, max_size=3),
    st.lists(st.floats(0.5, 60.0), max_size=3),
    st.floats(0.3, 5.0),
)
def test_vectorised_choice_agrees_with_the_scalar_rule(pairs, reals, peak):
    # Two modes at one frequency tie; which one wins then is round-off, not a rule.
    assume(len({round(f, 6) for f, _ in pairs}) == len(pairs))
    poles = []
    for f, zeta in pairs:
        z = _z(f, zeta)
        poles += [z, np.conj(z)]
    poles += [np.exp(-r / RATE) + 0j for r in reals]
    poles = np.array(poles)
    expected = dominant_discrete_mode(poles, RATE, BAND, peak_hz=peak)
    s = np.log(poles[None, :]) * RATE  # `_select` takes the poles in continuous time
    got_f, got_zeta, _ = _select(s, RATE, BAND, np.array([peak]))
    if np.isnan(expected[0]):
        assert np.isnan(got_f[0])
    else:
        assert got_f[0] == pytest.approx(expected[0], rel=1e-9)
        assert got_zeta[0] == pytest.approx(expected[1], rel=1e-9)


def test_continuous_mode_and_flag_names():
    f0, zeta = continuous_mode(np.array([2.0, 1.0]), np.array([(2 * np.pi) ** 2, -1.0]))
    assert f0[0] == pytest.approx(1.0)
    assert zeta[0] == pytest.approx(1 / (2 * np.pi))
    assert np.isnan(f0[1])
    names = flag_names(np.array([0, int(Flag.GAP | Flag.LOW_EXCITATION), int(Flag.NO_MODE)]))
    assert names == ["", "gap|low_excitation", "no_mode"]
