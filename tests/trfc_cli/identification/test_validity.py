"""Windows that cannot be trusted get no number and the right reason."""

import dataclasses

import numpy as np
import pytest
from trfc.errors import UsageError
from trfc.identification.identify import identify
from trfc.identification.modes import Flag
from trfc.identification.settings import STEERING, WHEEL
from trfc.parsers.series import TimeSeries

from tests.helpers import simulated


def _replace(log, name, values=None, time_s=None):
    old = log.signals[name]
    new = TimeSeries(
        name,
        old.unit,
        old.time_s if time_s is None else time_s,
        old.values if values is None else values,
        old.source,
    )
    return dataclasses.replace(log, signals={**log.signals, name: new})


@pytest.fixture(scope="module")
def base():
    return simulated("light-damping", duration_s=20.0, noise=0.05, seed=8)


def _flags_between(result, subsystem, method, lo, hi):
    t = result.time_s
    window = result.subsystems[subsystem].settings.window_s
    track = result.subsystems[subsystem].tracks[method]
    return track.flags[(t - window >= lo) & (t <= hi)], track


def test_silent_current_is_low_excitation(base):
    log, _ = base
    current = log.signals["steer_current"]
    quiet = current.values.copy()
    quiet[(current.time_s > 8) & (current.time_s < 14)] *= 0.01
    result = identify(_replace(log, "steer_current", quiet), methods=("ct", "spectral"))
    for method in ("ct", "spectral"):
        flags, track = _flags_between(result, "steering", method, 8.2, 13.8)
        assert flags.size > 50
        assert np.all(flags & Flag.LOW_EXCITATION)
        assert np.isnan(track.f0_hz[(result.time_s - 2 >= 8.2) & (result.time_s <= 13.8)]).all()


def test_gap_is_flagged_not_interpolated(base):
    log, _ = base
    speed = log.signals["wheel_speed"]
    keep = (speed.time_s < 10.0) | (speed.time_s > 10.3)
    result = identify(
        _replace(log, "wheel_speed", speed.values[keep], speed.time_s[keep]),
        methods=("ct", "arx", "spectral"),
    )
    for method in ("ct", "arx", "spectral"):
        flags, _ = _flags_between(result, "wheel", method, 9.9, 10.3)
        assert np.all(flags & Flag.GAP), method
    assert result.subsystems["wheel"].gaps[0].signal == "wheel_speed"


def test_cornering_and_speed_changes_are_gated(base):
    log, _ = base
    yaw = log.signals["yaw_rate"]
    turning = np.where((yaw.time_s > 5) & (yaw.time_s < 8), 0.3, yaw.values)
    speed = log.signals["speed"]
    braking = np.where(speed.time_s > 14, 15.0 - 2.0 * (speed.time_s - 14), speed.values)  # 2 m/s²
    changed = _replace(_replace(log, "yaw_rate", turning), "speed", braking)
    result = identify(changed, methods=("ct",))
    flags, _ = _flags_between(result, "steering", "ct", 5.0, 8.0)
    assert np.all(flags & Flag.NOT_STRAIGHT)
    flags, _ = _flags_between(result, "wheel", "ct", 14.5, 20.0)
    assert np.all(flags & Flag.SPEED_NOT_STEADY)
    before, _ = _flags_between(result, "wheel", "ct", 9.0, 13.9)
    assert not np.any(before & (Flag.SPEED_NOT_STEADY | Flag.NOT_STRAIGHT))


def test_no_mode_in_a_band_without_one(base):
    log, _ = base
    steering = STEERING.with_changes(band_hz=(3.0, 6.0))  # the mode is at 2.0 Hz
    result = identify(log, subsystems=(steering, WHEEL), methods=("ct", "arx"))
    for method in ("ct", "arx"):
        track = result.subsystems["steering"].tracks[method]
        covered = ~(track.flags & (Flag.NOT_COVERED | Flag.GAP)).astype(bool)
        assert np.mean(track.flags[covered] & Flag.NO_MODE > 0) > 0.9, method


def test_output_unrelated_to_input_has_low_coherence(base):
    log, _ = base
    speed = log.signals["steer_speed"]
    rng = np.random.default_rng(3)
    noise = rng.standard_normal(speed.values.size) * speed.values.std()
    result = identify(_replace(log, "steer_speed", noise), methods=("spectral", "ct"))
    flags = result.subsystems["steering"].tracks["spectral"].flags
    covered = result.time_s > 2.5
    # Three Welch averages make γ² a coarse screen (about 1/3 for unrelated signals, widely
    # spread): most windows, not all, fail it; the fit's checks refuse most of the rest.
    assert np.mean(flags[covered] & Flag.LOW_COHERENCE > 0) > 0.8
    assert np.mean(flags[covered] > 0) > 0.85
    ct_flags = result.subsystems["steering"].tracks["ct"].flags
    assert np.mean(ct_flags[covered] & (Flag.POOR_FIT | Flag.NO_MODE) > 0) > 0.9


def test_missing_subsystem_is_reported(base):
    log, _ = base
    signals = {k: v for k, v in log.signals.items() if not k.startswith("wheel")}
    result = identify(dataclasses.replace(log, signals=signals), methods=("ct",))
    assert set(result.subsystems) == {"steering"}
    assert result.missing == {"wheel": "no wheel_current or wheel_speed"}


def test_bad_settings_are_refused():
    with pytest.raises(
        UsageError, match=r"steering: band top 30 Hz must be below half the analysis rate 50 Hz"
    ):
        STEERING.with_changes(band_hz=(0.3, 30.0))
    with pytest.raises(
        UsageError, match=r"steering: window 0\.5 s is too short for a band starting at 0\.3 Hz"
    ):
        STEERING.with_changes(window_s=0.5)
    with pytest.raises(UsageError, match=r"wheel: hop 1 s must be in \(0, window\]"):
        WHEEL.with_changes(hop_s=1.0)


def test_gates_framed_in_parts_give_the_same_numbers(base, monkeypatch):
    # the shared gates frame FRAME_ROWS windows at a time; each window's row is reduced on
    # its own, so parts of 7 windows give every number bit for bit (a gap and yaw included)
    import trfc.identification.identify as identify_module  # noqa: PLC0415

    log, _ = base
    speed = log.signals["wheel_speed"]
    keep = (speed.time_s < 10.0) | (speed.time_s > 10.3)
    log = _replace(log, "wheel_speed", speed.values[keep], speed.time_s[keep])
    assert "yaw_rate" in log.signals
    whole = identify(log, methods=("ct",))
    monkeypatch.setattr(identify_module, "FRAME_ROWS", 7)
    parts = identify(log, methods=("ct",))
    for name, sub in whole.subsystems.items():
        other = parts.subsystems[name]
        for field in ("input_std_a", "yaw_rate_max"):
            np.testing.assert_array_equal(getattr(other.gates, field), getattr(sub.gates, field))
        assert other.gates.excitation_threshold_a == sub.gates.excitation_threshold_a
        np.testing.assert_array_equal(other.tracks["ct"].flags, sub.tracks["ct"].flags)
        np.testing.assert_array_equal(other.tracks["ct"].f0_hz, sub.tracks["ct"].f0_hz)
    assert np.any(whole.subsystems["wheel"].tracks["ct"].flags & Flag.GAP)
