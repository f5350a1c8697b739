"""Simulated drives: their measured FRF is the model's, friction steps keep the state."""

import numpy as np
import pytest
from scipy import signal
from trfc.errors import UsageError
from trfc.simulation.models import steering_model, wheel_model
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SensorSettings, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

FS = 500.0
RECORD_S = 200.0
SEGMENT = {"steering": 10000, "wheel": 1000}
"""Welch segment per subsystem [samples at FS]: 20 s (Δf = 0.05 Hz) and 2 s (Δf = 0.5 Hz)."""
BAND = {"steering": (0.2, 8.0), "wheel": (2.0, 60.0)}
SIGNALS = {"steering": ("steer_current", "steer_speed"), "wheel": ("wheel_current", "wheel_speed")}


@pytest.fixture(scope="module", params=[(p, m) for p in sorted(PRESETS) for m in (0.2, 0.8)])
def long_drive(request):
    preset, mu = request.param
    settings = SimulationSettings(
        profile=(MuStep(0.0, mu),),
        duration_s=RECORD_S,
        seed=11,
        grid_rate_hz=10000.0,
        sensors=SensorSettings(jitter=0.0, output_noise=0.0, current_noise=0.0, common_clock_hz=FS),
    )
    return preset, mu, simulate_drive(PRESETS[preset], settings)


def _h1(drive, subsystem):
    u, y = (drive.signals[n].values for n in SIGNALS[subsystem])
    nper = SEGMENT[subsystem]
    f, pxy = signal.csd(u, y, fs=FS, nperseg=nper)
    _, pxx = signal.welch(u, fs=FS, nperseg=nper)
    _, coh = signal.coherence(u, y, fs=FS, nperseg=nper)
    lo, hi = BAND[subsystem]
    keep = (f >= lo) & (f <= hi)
    n_averages = 2 * u.size // nper - 1  # Hann, 50 % overlap
    return f[keep], (pxy / pxx)[keep], coh[keep], n_averages


def _model(preset, mu, subsystem):
    vehicle = PRESETS[preset]
    if subsystem == "steering":
        return steering_model(vehicle.steering, mu=mu, speed_mps=15.0)
    return wheel_model(vehicle.wheel, mu=mu, speed_mps=15.0)


def _peak_hz(f, magnitude):
    """Peak of a quadratic in ln f fitted to ln|H| over the top 10 % of the hump (≥ 3 bins)."""
    k = int(np.argmax(magnitude))
    lo, hi = k, k
    while lo > 0 and (magnitude[lo - 1] >= 0.9 * magnitude[k] or hi - lo < 2):
        lo -= 1
        if hi - lo < 2 and hi < f.size - 1:
            hi += 1
    while hi < f.size - 1 and magnitude[hi + 1] >= 0.9 * magnitude[k]:
        hi += 1
    p = np.polyfit(np.log(f[lo : hi + 1]), np.log(magnitude[lo : hi + 1]), 2)
    return float(np.exp(-p[1] / (2 * p[0])))


@pytest.mark.parametrize("subsystem", ["steering", "wheel"])
def test_measured_frf_is_the_design_transfer_function(long_drive, subsystem):
    preset, mu, drive = long_drive
    f, h1, coh, n_avg = _h1(drive, subsystem)
    truth = _model(preset, mu, subsystem).frf(f)
    good = coh >= 0.98
    assert good.mean() > 0.9
    # Random error of H1 (Bendat & Piersol): sqrt(1 - γ²) / (|γ| sqrt(2 n_d)) per bin. Four of
    # those, plus 0.5 % for the Hann window's leakage, bound every bin at once.
    sigma = np.sqrt(1 - coh[good]) / (np.sqrt(coh[good]) * np.sqrt(2 * n_avg))
    ratio = h1[good] / truth[good]
    assert np.all(np.abs(np.abs(ratio) - 1) <= 4 * sigma + 0.005)
    # The models are driven by a current held over each 0.1 ms grid step; its samples lead the
    # smooth current the model effectively sees by up to half a step: π f h of phase
    # (0.019 rad at 60 Hz, against 0.01-0.02 rad per bin of H1 random error).
    zoh_phase = np.pi * f[good] / drive.settings.grid_rate_hz
    assert np.all(np.abs(np.angle(ratio)) <= 4 * sigma + 0.005 + zoh_phase)


@pytest.mark.parametrize("subsystem", ["steering", "wheel"])
def test_measured_frf_peaks_at_the_analytic_frequency(long_drive, subsystem):
    preset, mu, drive = long_drive
    f, h1, _, _ = _h1(drive, subsystem)
    model = _model(preset, mu, subsystem)
    exact_peak = model.frf_peak_hz(*BAND[subsystem])
    # A fit over several bins resolves a sharp peak to a quarter of a bin (Δf = 1/segment
    # length: 0.05 Hz steering, 0.5 Hz wheel). The over-damped paper steering mode (ζ 1.4) is
    # flat on top (|H| within 10 % over 0.5-2 Hz), so there the 1 % magnitude error of a
    # 200 s record limits the peak to about 1 % of f0.
    delta_f = FS / SEGMENT[subsystem]
    tolerance = max(delta_f / 4, 0.01 * exact_peak)
    assert abs(_peak_hz(f, np.abs(h1)) - exact_peak) <= tolerance
    assert exact_peak == pytest.approx(model.natural_frequency_hz, rel=0.01)


def test_friction_step_keeps_the_state_continuous():
    """Across μ 0.8 → 0.2 the column speed moves no more than in any other sample period."""
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8), MuStep(5.0, 0.2)),
        duration_s=10.0,
        seed=3,
        sensors=SensorSettings(jitter=0.0, output_noise=0.0, current_noise=0.0),
    )
    drive = simulate_drive(PRESETS["light-damping"], settings)
    for name in ("steer_speed", "wheel_speed"):
        sig = drive.signals[name]
        steps = np.abs(np.diff(sig.values))
        k = int(np.searchsorted(sig.time_s, 5.0))
        assert steps[k - 1] <= np.quantile(steps, 0.999)
    assert [s.mu for s in drive.segments] == [0.8, 0.2]
    assert drive.segments[0].f0_steer_hz == pytest.approx(2.0019, abs=1e-4)
    assert drive.segments[1].f0_steer_hz == pytest.approx(1.0010, abs=1e-4)


def test_sensor_clocks_rates_jitter_and_noise():
    settings = SimulationSettings(profile=(MuStep(0.0, 0.5),), duration_s=10.0, seed=5)
    drive = simulate_drive(PRESETS["paper"], settings)
    rates = {"steer_speed": 250.0, "wheel_speed": 1000.0, "speed": 100.0}
    for name, rate in rates.items():
        dt = np.diff(drive.signals[name].time_s)
        assert np.all(dt > 0)
        assert np.median(dt) == pytest.approx(1 / rate, rel=0.01)
        # jitter 0.05 of a period on each stamp: the differences spread by √2 · 0.05 periods.
        assert np.std(dt) * rate == pytest.approx(np.sqrt(2) * 0.05, rel=0.15)
    assert np.unique(drive.signals["mu_ref"].values).tolist() == [0.5]
    assert np.mean(drive.signals["wheel_current"].values) == pytest.approx(20.0, abs=0.5)


def test_seed_reproduces_and_changes_the_drive():
    def run(seed):
        s = SimulationSettings(profile=(MuStep(0.0, 0.5),), duration_s=2.0, seed=seed)
        return simulate_drive(PRESETS["paper"], s).signals["steer_speed"].values

    np.testing.assert_array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"duration_s": 0.0}, r"duration 0\.0 s must be positive"),
        ({"sensors": SensorSettings(steer_rate_hz=9000.0)}, r"steering rate 9000\.0 Hz must be"),
        ({"sensors": SensorSettings(jitter=0.6)}, r"jitter 0\.6 must be between 0 and 0\.45"),
        ({"sensors": SensorSettings(output_noise=-1.0)}, r"output noise -1\.0 must be zero"),
        ({"profile": (MuStep(1.0, 0.5),)}, r"needs a step at 0 s"),
    ],
)
def test_bad_settings_are_refused(changes, message):
    settings = SimulationSettings(**{"profile": (MuStep(0.0, 0.5),), "duration_s": 2.0, **changes})
    with pytest.raises(UsageError, match=message):
        simulate_drive(PRESETS["paper"], settings)
