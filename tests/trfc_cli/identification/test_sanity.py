"""Sanity gates (issue 12): a log too slow for the band, or with current and speed swapped,
gives refused windows and a warning naming the signals, not a confident wrong f0."""

import dataclasses

import numpy as np
import pytest
from trfc.identification.identify import identify
from trfc.identification.modes import Flag
from trfc.identification.sanity import sample_rate_problem
from trfc.identification.settings import STEERING, WHEEL
from trfc.parsers.series import TimeSeries

from tests.helpers import simulated


def _swapped(log, current, speed):
    signals = dict(log.signals)
    signals[current] = dataclasses.replace(log.signals[speed], name=current)
    signals[speed] = dataclasses.replace(log.signals[current], name=speed)
    return dataclasses.replace(log, signals=signals)


@pytest.fixture(scope="module")
def drive_08():
    return simulated("paper", ((0.0, 0.8),), duration_s=12.0, noise=0.1, seed=2)


def test_true_direction_passes(drive_08):
    log, _ = drive_08
    result = identify(log, methods=("ct", "arx", "spectral"))
    assert result.warnings == ()
    for sub in result.subsystems.values():
        for track in sub.tracks.values():
            assert not np.any(track.flags & Flag.IMPLAUSIBLE_DIRECTION)
            assert track.valid.mean() > 0.5


@pytest.mark.parametrize(
    ("subsystem", "current", "speed"),
    [("steering", "steer_current", "steer_speed"), ("wheel", "wheel_current", "wheel_speed")],
)
def test_swapped_current_and_speed_are_refused(drive_08, subsystem, current, speed):
    """Swapped, the steering fit gave lateral 0.41 for a true 0.8 with 87 % of windows valid."""
    log, _ = drive_08
    result = identify(_swapped(log, current, speed), methods=("ct", "arx", "spectral"))
    for track in result.subsystems[subsystem].tracks.values():
        assert np.all(track.flags & Flag.IMPLAUSIBLE_DIRECTION)
        assert np.all(np.isnan(track.f0_hz))
    other = "wheel" if subsystem == "steering" else "steering"
    assert result.subsystems[other].tracks["ct"].valid.mean() > 0.5  # untouched
    (warning,) = result.warnings
    assert warning.startswith(
        f"{subsystem}: the speed/current response has no peak at the identified "
    )
    assert warning.endswith(
        f"current (sim {speed}) and speed (sim {current}) look swapped or are not this "
        "subsystem's; every window is refused (flag implausible_direction)"
    )


@pytest.mark.parametrize("rate_hz", [20.0, 150.0])
def test_wheel_logged_too_slowly_for_the_band_is_refused(rate_hz):
    """20 Hz (the issue's case) is below Nyquist for 50 Hz; 150 Hz above it but under 4x."""
    log, _ = simulated(
        "paper", ((0.0, 0.8),), duration_s=6.0, noise=0.1, seed=3, wheel_rate_hz=rate_hz
    )
    result = identify(log, methods=("ct",))
    wheel = result.subsystems["wheel"].tracks["ct"]
    assert np.all(wheel.flags & Flag.LOW_RATE)
    assert not wheel.valid.any()
    assert not np.any(result.subsystems["steering"].tracks["ct"].flags & Flag.LOW_RATE)
    nyquist = "at or below" if rate_hz <= 100 else "above"
    assert result.warnings == (
        (
            f"wheel: wheel_current is logged at {rate_hz:.3g} Hz, too slow for the 5-50 Hz search "
            f"band ({nyquist} Nyquist; at least 200 Hz, 4 samples per period of 50 Hz, are needed); "
            "every window is refused (flag low_rate)"
        ),
    )


def test_rate_gate_names_the_slow_signal():
    fast = TimeSeries("steer_current", "A", np.arange(100) / 100.0, np.zeros(100), "a")
    slow = TimeSeries("steer_speed", "rad/s", np.arange(10) / 10.0, np.zeros(10), "b")
    assert sample_rate_problem(fast, fast, STEERING) is None
    assert sample_rate_problem(fast, slow, STEERING).startswith(
        "steering: steer_speed is logged at 10 Hz, too slow for the 0.3-5 Hz search band"
    )
    assert sample_rate_problem(fast, fast, WHEEL).startswith(
        "wheel: steer_current is logged at 100 Hz"
    )


def test_unusable_subsystem_beside_a_good_one_is_missing_with_a_warning(drive_08):
    """The wheel speed all inf: the steering is still identified, and the reason is given."""
    log, _ = drive_08
    signals = dict(log.signals)
    wheel = signals["wheel_speed"]
    signals["wheel_speed"] = dataclasses.replace(wheel, values=np.full(wheel.values.size, np.inf))
    result = identify(dataclasses.replace(log, signals=signals), methods=("ct",))
    assert set(result.subsystems) == {"steering"}
    reason = (
        f"wheel_speed has 0 finite sample(s) of {wheel.values.size} (the others are NaN or ±inf); "
        "at least 2 are needed (sim wheel_speed)"
    )
    assert result.missing == {"wheel": reason}
    assert result.warnings == (f"wheel: not identified: {reason}",)


def test_signals_stamped_by_different_clocks_are_refused_before_allocating():
    """Current from 0 s, speed from 1e9 s (boot time against epoch): 2e10 estimate times."""
    from trfc.errors import LogFormatError  # noqa: PLC0415
    from trfc.parsers.series import LogData  # noqa: PLC0415

    t = np.arange(1000) / 100.0
    signals = {
        "steer_current": TimeSeries("steer_current", "A", t, np.sin(t), "a"),
        "steer_speed": TimeSeries("steer_speed", "rad/s", t + 1e9, np.sin(t), "b"),
    }
    log = LogData(
        path=None, format="mcap", start_time_ns=0, signals=signals, sources=(), label="clocks"
    )
    with pytest.raises(
        LogFormatError,
        match=r"^clocks: the signals span 0-1e\+09 s with 1000 samples at most: the timestamps are "
        r"implausible for the sample count \(signals stamped by different clocks, or a far-off "
        r"stamp\?\)$",
    ):
        identify(log, methods=("ct",))
