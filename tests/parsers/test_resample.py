"""Uniform clocks: interpolation of jittered clocks, anti-aliasing, gaps kept out."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from trfc.errors import LogFormatError, UsageError
from trfc.parsers import dsp, resample
from trfc.parsers.resample import to_uniform_clock
from trfc.parsers.series import TimeSeries


def _series(name, t, v):
    return TimeSeries(
        name=name, unit="A", time_s=np.asarray(t, float), values=np.asarray(v, float), source="test"
    )


def _jittered(rate, duration, seed, jitter=0.1):
    rng = np.random.default_rng(seed)
    n = int(duration * rate)
    return np.arange(n) / rate + rng.uniform(-jitter, jitter, n) / rate


def test_jittered_clock_interpolates_a_slow_sine():
    t = _jittered(1000.0, 5.0, seed=1)
    f = 3.0
    u = to_uniform_clock([_series("steer_current", t, np.sin(2 * np.pi * f * t))], 200.0)
    # Linear interpolation of a 3 Hz sine sampled at 1 kHz: error ≤ (2π f / fs)² / 8 = 4.4e-5,
    # and the anti-alias filter passes 3 Hz (far below its 80 Hz cut-off) unchanged.
    assert_allclose(u.values["steer_current"], np.sin(2 * np.pi * f * u.time_s), atol=2e-4)
    assert u.rate_hz == 200.0
    assert np.all(u.valid)


def test_decimation_removes_what_would_alias_and_keeps_phase():
    t = np.arange(0, 10, 1 / 1000.0)
    inband = np.sin(2 * np.pi * 10 * t + 0.3)
    alias = np.sin(2 * np.pi * 190 * t)  # would fold onto 10 Hz at a 200 Hz clock
    u = to_uniform_clock([_series("wheel_speed", t, inband + alias)], 200.0)
    x = u.values["wheel_speed"]
    ref = np.sin(2 * np.pi * 10 * u.time_s + 0.3)
    core = slice(200, -200)  # away from the filter's edge transients
    # Butterworth order 6 forward-backward at 80 Hz: -0.0 dB at 10 Hz, < -80 dB at 190 Hz.
    assert_allclose(x[core], ref[core], atol=2e-3)


def test_signals_share_the_overlapping_span():
    a = _series("steer_current", np.arange(0, 5, 0.01), np.ones(500))
    b = _series("steer_speed", np.arange(1, 6, 0.004), np.ones(1250))
    u = to_uniform_clock([a, b], 50.0)
    assert u.start_s == pytest.approx(1.0)
    assert u.time_s[-1] <= 4.99 + 1e-9
    assert set(u.values) == {"steer_current", "steer_speed"}


def test_gaps_are_reported_and_not_interpolated():
    t = np.arange(0, 4, 0.001)
    t = t[(t < 1.5) | (t > 1.6)]  # 100 ms missing: a gap, not jitter
    u = to_uniform_clock([_series("wheel_current", t, np.cos(t))], 100.0)
    (gap,) = u.gaps
    assert gap.signal == "wheel_current"
    assert gap.start_s == pytest.approx(1.499, abs=1e-6)
    assert gap.end_s == pytest.approx(1.601, abs=1e-6)
    inside = (u.time_s > gap.start_s) & (u.time_s < gap.end_s)
    assert inside.sum() == 11  # 1.50, 1.51, ..., 1.60 s
    assert np.all(np.isnan(u.values["wheel_current"][inside]))
    assert not u.valid[inside].any()
    assert u.valid[~inside].all()


def test_duplicate_timestamps_and_nans_are_dropped():
    t = np.array([0.0, 0.01, 0.01, 0.02, 0.03, 0.04])
    v = np.array([0.0, 1.0, 9.0, np.nan, 3.0, 4.0])
    u = to_uniform_clock([_series("speed", t, v)], 100.0)
    assert_allclose(u.values["speed"], [0.0, 1.0, 2.0, 3.0, 4.0])


def test_bad_requests():
    s = _series("speed", [0, 1], [0, 1])
    with pytest.raises(UsageError, match=r"resampling rate 0\.0 Hz must be positive"):
        to_uniform_clock([s], 0.0)
    with pytest.raises(
        LogFormatError,
        match=r"^speed has 1 finite sample\(s\) of 2 \(the others are NaN or ±inf\); at least 2 "
        r"are needed \(test\)$",
    ):
        to_uniform_clock([_series("speed", [0, 1], [0, np.nan])], 10.0)
    late = _series("steer_speed", [2, 3], [0, 1])
    with pytest.raises(
        LogFormatError, match=r"the signals speed, steer_speed do not overlap in time"
    ):
        to_uniform_clock([s, late], 10.0)


@settings(max_examples=50, deadline=None)
@given(
    rate=st.floats(min_value=5.0, max_value=500.0),
    n=st.integers(min_value=3, max_value=400),
    source_rate=st.floats(min_value=10.0, max_value=2000.0),
)
@example(rate=5.0, n=3, source_rate=10.000000000000002)  # last instant equal up to round-off
def test_clock_covers_the_common_span(rate, n, source_rate):
    """Every output instant lies inside the span all inputs cover, one period apart."""
    t = np.arange(n) / source_rate
    u = to_uniform_clock([_series("speed", t, np.ones(n))], rate)
    assert u.time_s[0] >= t[0]
    assert u.time_s[-1] <= t[-1] + 1e-9
    assert t[-1] - u.time_s[-1] < 1 / rate
    assert_allclose(np.diff(u.time_s), 1 / rate, rtol=1e-9)
    assert_allclose(u.values["speed"], 1.0)


def test_anti_alias_filter_is_designed_once_and_each_caller_gets_a_copy():
    first = resample.anti_alias_sos(50.0, 1000.0)
    expected = dsp.butter_lowpass_sos(
        resample.ANTI_ALIAS_ORDER, resample.ANTI_ALIAS_FRACTION * 50.0 / 2, 1000.0
    )
    assert first.tobytes() == expected.tobytes()
    first[:] = 0.0  # a caller's copy: the next one is the design again
    assert resample.anti_alias_sos(50.0, 1000.0).tobytes() == expected.tobytes()
    with pytest.raises(ValueError, match="critical frequencies"):
        resample.anti_alias_sos(1000.0, 500.0)  # a cut-off above the source's Nyquist
