"""`ClockStats`: the median interval of a signal's stamps, computed once and carried with it,
gives every stage the numbers it computed itself before (bit for bit)."""

import dataclasses

import numpy as np
import pytest
from trfc.identification.sanity import logged_rate_hz
from trfc.parsers import series as series_module
from trfc.parsers.series import TimeSeries, clock_stats, source_stats


def _jittered(n=5000, seed=9):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0 + rng.normal(0.0, 2e-5, n)  # 1 kHz with 20 µs jitter
    t[3000:] += 0.05  # one gap of 50 periods
    return np.sort(t)


def test_clock_stats_of_increasing_stamps_are_the_sorted_path_numbers():
    t = _jittered()
    clock = clock_stats(t)
    assert clock.increasing
    assert clock.median_step_s == float(np.median(np.diff(t)))  # exactly: the same arithmetic
    assert clock.gaps == 1
    assert clock.longest_step_s == float(np.diff(t).max())
    assert source_stats("x", "f8", t, clock=clock) == source_stats("x", "f8", t)


@pytest.mark.parametrize(
    "t",
    [
        np.array([0.0, 0.1, 0.1, 0.2]),  # a repeated stamp
        np.array([0.0, 0.2, 0.1, 0.3]),  # out of order
        np.array([0.0, np.nan, 0.2]),
        np.array([]),
    ],
)
def test_stamps_not_strictly_increasing_are_left_to_each_stage(t):
    clock = clock_stats(t)
    assert not clock.increasing
    # the inventory sorts them itself, as before
    with_clock = source_stats("x", "f8", t, clock=clock)
    assert repr(with_clock) == repr(source_stats("x", "f8", t))
    if t.size:
        s = TimeSeries("steer_speed", "rad/s", t, np.ones(t.size), "test", known_clock=clock)
        steps = np.diff(t)
        steps = steps[steps > 0]  # the gate's own rule: positive steps only
        expected = float(1.0 / np.median(steps)) if steps.size else float("inf")
        assert logged_rate_hz(s) == expected


def test_a_series_computes_its_clock_once_and_a_replaced_one_its_own(monkeypatch):
    t = _jittered()
    calls = []
    original = series_module.clock_stats

    def counting(time_s):
        calls.append(time_s)
        return original(time_s)

    monkeypatch.setattr(series_module, "clock_stats", counting)
    s = TimeSeries("steer_speed", "rad/s", t, np.ones(t.size), "test")
    assert logged_rate_hz(s) == float(1.0 / np.median(np.diff(t)))
    assert logged_rate_hz(s) == logged_rate_hz(s)
    assert len(calls) == 1  # cached
    shifted = dataclasses.replace(s, time_s=t + 0.0123)
    assert shifted.clock.median_step_s == float(np.median(np.diff(t + 0.0123)))
    assert len(calls) == 2  # its own stamps, its own clock
    given = TimeSeries("steer_speed", "rad/s", t, np.ones(t.size), "test", known_clock=s.clock)
    assert given.clock is s.clock
    assert len(calls) == 2
