"""The fitted models and gate values identification returns, checked against a known system."""

import numpy as np
import pytest
from trfc.identification.identify import identify
from trfc.identification.modes import MIN_INPUT_SHARE, Flag
from trfc.viewer.window import model_f0, model_response

from tests.helpers import simulated


@pytest.fixture(scope="module")
def light():
    log, drive = simulated("light-damping", ((0.0, 0.8),), duration_s=20.0, noise=0.1, seed=3)
    return identify(log, methods=("ct", "arx", "spectral")), drive


@pytest.mark.parametrize(
    ("subsystem", "method", "tolerance"),
    [
        # f0 errors of these methods are 0.1-1.3 % (test_identify, bench_identify); a model's
        # magnitude peak sits at its damped resonance, below f0 by about ζ² (ζ ≈ 0.1 here: 1 %),
        # and the grid's spacing adds 0.3 %: 3 % separates a right model from a wrong one.
        ("steering", "ct", 0.03),
        ("steering", "arx", 0.03),
        ("wheel", "ct", 0.03),
        ("wheel", "arx", 0.03),
        # The spectral fit of 2 s windows has a few bins only: its f0 spread is about 5 %.
        ("steering", "spectral", 0.08),
    ],
)
def test_model_peak_is_at_the_true_frequency(light, subsystem, method, tolerance):
    result, drive = light
    sub = result.subsystems[subsystem]
    track = sub.tracks[method]
    truth = (
        drive.segments[0].f0_steer_hz if subsystem == "steering" else drive.segments[0].f0_wheel_hz
    )
    grid = np.geomspace(*sub.settings.band_hz, 2000)
    rows = np.flatnonzero(track.valid)
    assert rows.size > 50
    peaks = [grid[np.argmax(np.abs(model_response(track.model, r, grid)))] for r in rows[::5]]
    assert abs(np.median(peaks) / truth - 1) < tolerance


@pytest.mark.parametrize("method", ["ct", "spectral"])
def test_continuous_models_give_the_track_f0(light, method):
    result, _ = light
    track = result.subsystems["steering"].tracks[method]
    rows = np.flatnonzero(track.valid)
    from_model = np.array([model_f0(track.model, r) for r in rows])
    np.testing.assert_allclose(from_model, track.f0_hz[rows], rtol=1e-9)  # the same numbers
    # a window refused after its fit (not for missing data) keeps its model, to be seen
    fitted = (track.flags & (Flag.NOT_COVERED | Flag.GAP)) == 0
    assert np.isfinite(track.model.denominator[fitted]).all()
    assert np.isnan(track.f0_hz[fitted & ~track.valid]).all()


def test_gate_values_decide_the_flags(light):
    result, _ = light
    for sub in result.subsystems.values():
        gates = sub.gates
        ct = sub.tracks["ct"]
        fitted = (ct.flags & (Flag.NOT_COVERED | Flag.GAP)) == 0
        low = gates.input_std_a < gates.excitation_threshold_a
        np.testing.assert_array_equal((ct.flags & Flag.LOW_EXCITATION) != 0, fitted & low)
        poor = ~(ct.quality >= MIN_INPUT_SHARE)
        np.testing.assert_array_equal((ct.flags & Flag.POOR_FIT) != 0, fitted & poor)
        spectral = sub.tracks["spectral"]
        incoherent = ~(spectral.quality >= sub.settings.min_coherence)
        fitted_s = (spectral.flags & (Flag.NOT_COVERED | Flag.GAP)) == 0
        np.testing.assert_array_equal(
            (spectral.flags & Flag.LOW_COHERENCE) != 0, fitted_s & incoherent
        )
        assert gates.speed_mean_mps is not None  # the simulator logs speed and yaw rate
        assert np.nanmedian(gates.speed_mean_mps) > sub.settings.min_speed_mps
