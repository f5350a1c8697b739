"""The block-by-block anti-alias filter gives sosfiltfilt's numbers, bit for bit."""

import math

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from scipy import signal
from trfc.parsers import zero_phase
from trfc.parsers.zero_phase import around, filtered_on_clock


def _one_pass(clock, t, v, *, source_rate_hz, sos, padlen):
    """What resampling computed before: the whole grid, sosfiltfilt, then interp."""
    m = math.floor((t[-1] - t[0]) * source_rate_hz) + 1
    grid = t[0] + np.arange(m) / source_rate_hz
    smooth = signal.sosfiltfilt(sos, np.interp(grid, t, v), padlen=padlen)
    return np.interp(clock, grid, smooth)


@pytest.mark.parametrize(
    ("samples", "source_hz", "target_hz", "block"),
    [
        (200_000, 1000.0, 250.0, 1 << 16),  # several default blocks, wheel rates
        (20_000, 250.0, 50.0, 1000),  # steering rates, blocks shorter than the padding
        (3_000, 1000.0, 250.0, 7),  # tiny blocks
        (40, 1000.0, 250.0, 5),  # a run shorter than the usual padding
    ],
)
def test_blocks_give_the_one_pass_numbers(samples, source_hz, target_hz, block):
    rng = np.random.default_rng(samples)
    # jittered stamps (5 % of a period) and a noisy sine: interpolation and filter both matter
    t = 3.3 + np.cumsum((1 + 0.05 * rng.standard_normal(samples)) / source_hz)
    v = np.sin(2 * np.pi * 3 * t) + 0.1 * rng.standard_normal(samples)
    t.flags.writeable = False  # as the readers deliver timestamps (shared by a log's signals)
    cutoff = 0.8 * target_hz / 2
    sos = signal.butter(6, cutoff, fs=source_hz, output="sos")
    m = math.floor((t[-1] - t[0]) * source_hz) + 1
    padlen = min(round(10 * source_hz / cutoff), m - 1)
    clock = 3.0 + np.arange(math.floor((t[-1] - 3.0) * target_hz) + 1) / target_hz
    clock = clock[(clock >= t[0] - 1e-6 / target_hz) & (clock <= t[-1] + 1e-6 / target_hz)]
    expected = _one_pass(clock, t, v, source_rate_hz=source_hz, sos=sos, padlen=padlen)
    got = filtered_on_clock(
        clock, t, v, source_rate_hz=source_hz, sos=sos, padlen=padlen, block=block
    )
    # a causal filter's state carried across blocks computes the same operations in the
    # same order, and interp reads the same two grid points: equal bit for bit, no tolerance
    assert_array_equal(got, expected)


def test_around_is_interp_bit_for_bit():
    rng = np.random.default_rng(7)
    t = np.cumsum(0.5 + rng.random(1000))
    v = rng.standard_normal(1000)
    t.flags.writeable = v.flags.writeable = False
    # points before, at, between and after the samples, in runs of every length
    x = np.sort(np.r_[t[0] - 3, t[::7], t[-1], t[-1] + 2, rng.uniform(t[0] - 1, t[-1] + 1, 500)])
    for a, b in ((0, x.size), (0, 1), (5, 6), (10, 300), (x.size - 3, x.size), (4, 4)):
        # the same bracketing pair and arithmetic: no tolerance
        assert_array_equal(around(x[a:b], t, v), np.interp(x[a:b], t, v))
        assert_array_equal(
            around(x[a:b], t, v, left=np.nan, right=-1.0),
            np.interp(x[a:b], t, v, left=np.nan, right=-1.0),
        )


def test_around_reads_only_the_samples_around_the_points(monkeypatch):
    t = np.arange(100_000) / 1000.0
    v = np.cos(t)
    passed: list[int] = []
    interp = np.interp

    def recording(x, xp, fp, **edges):
        passed.append(xp.size)
        return interp(x, xp, fp, **edges)

    monkeypatch.setattr(zero_phase.np, "interp", recording)
    around(np.linspace(10.0, 11.0, 50), t, v)
    # 1 s of samples and the two neighbours: not the 100 000 (interp copies a read-only xp)
    assert passed == [1002]


@pytest.mark.parametrize("block", [1 << 16, 1000, 7])
def test_filtfilt_is_sosfiltfilt_and_leaves_its_input(block):
    rng = np.random.default_rng(block)
    x = np.cumsum(rng.standard_normal(50_000))
    x.flags.writeable = False  # it must not write to it (it would raise)
    sos = signal.butter(6, 40.0, fs=1000.0, output="sos")
    # the forward state carried over the pieces and the backward pass over the same
    # samples in the same order: bit for bit
    assert_array_equal(zero_phase.filtfilt(sos, x, block=block), signal.sosfiltfilt(sos, x))
