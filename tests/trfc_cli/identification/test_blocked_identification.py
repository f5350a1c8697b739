"""Identification in blocks of windows against the same computation over the whole record.

Every blocked computation carries its state (filter states, prefix-sum totals, the columns'
running sums of squares) across the blocks, so it adds the same terms in the same order as
one pass over the whole record: the tests ask for equality, bit for bit, not a tolerance.
A difference in the last digit would mean some sum is split differently.
"""

import dataclasses
import math

import numpy as np
import pytest
import trfc.identification.identify as identify_module
import trfc.identification.windows as windows_module
from trfc.identification import arx, ct, ct_blocks
from trfc.identification.ct_blocks import ColumnStream, column_scale
from trfc.identification.identify import (
    _acceleration_changes,
    _touches,
    _unsteady,
    identify,
)
from trfc.identification.settings import STEERING, WHEEL
from trfc.identification.windows import (
    PrefixStream,
    estimate_times,
    make_windows,
    prefix_sums,
    runs,
)
from trfc.parsers import dsp

from tests.helpers import simulated


def _record(settings, seconds, seed):
    """Current, speed and torque on a clock, with gaps; and the windows over it."""
    rng = np.random.default_rng(seed)
    n = round(seconds * settings.rate_hz)
    u = rng.standard_normal(n) + 0.01 * np.cumsum(rng.standard_normal(n))
    y = np.convolve(u, np.ones(5) / 5, "same") + 0.1 * rng.standard_normal(n) + 3.0
    u[n // 7 : n // 7 + 90] = np.nan  # a gap in the current, one sample missing in the speed
    y[n // 2] = np.nan
    torque = rng.standard_normal(n)
    times = estimate_times(-1.0, seconds + 1.0, settings.hop_s)
    windows = make_windows(
        times, clock_start_s=0.0, rate_hz=settings.rate_hz, n_samples=n, window_s=settings.window_s
    )
    return u, y, torque, windows


def _same(a, b):
    for field in dataclasses.fields(a):
        x, z = getattr(a, field.name), getattr(b, field.name)
        np.testing.assert_array_equal(z, x, err_msg=field.name)


@pytest.mark.parametrize("settings", [STEERING, WHEEL], ids=["steering", "wheel"])
@pytest.mark.parametrize("with_torque", [False, True])
def test_the_ct_fit_in_blocks_is_the_whole_record_fit(settings, with_torque):
    u, y, torque, windows = _record(settings, 100.0, seed=1)
    tq = torque if with_torque else None
    start = windows.start_index[windows.covered]
    for trend in (False, True):
        s = dataclasses.replace(settings, ct_trend=trend)
        columns = ct.regression_columns(u, y, s, torque=tq)
        whole = ct.fit_spans(
            columns,
            start,
            start + windows.length,
            sample=ct.INFLATION_SAMPLE,
            trend=trend,
            zero_dc=s.ct_zero_dc,
        )
        signals = [u, y] if tq is None else [u, y, tq]
        for block in (2, 333, ct.BLOCK_WINDOWS):  # 2: a last block of one window
            _same(whole, ct._fit_record(signals, s, start, start + windows.length, block=block))


def test_the_column_stream_makes_the_whole_record_columns():
    u, y, torque, _ = _record(STEERING, 120.0, seed=2)
    whole = ct.regression_columns(u, y, STEERING, torque=torque)
    assert np.isnan(whole).any()  # gaps and settling: the filters restart inside the record
    bank = ct.prefilter_bank(STEERING.rate_hz, STEERING.ct_prefilter_hz)
    settle = math.ceil(
        ct.SETTLING_TIME_CONSTANTS * STEERING.rate_hz / (2 * math.pi * STEERING.ct_prefilter_hz)
    )
    stream = ColumnStream([u, y, torque], bank, settle)
    parts = [stream.advance(stop) for stop in (1, 2, 500, 501, 930, 3001, u.size)]  # any sizes
    np.testing.assert_array_equal(np.concatenate(parts), whole)
    frames = ct.regression_frames(u, y, STEERING, np.array([0, 5, 5, 4000]), 100, torque=torque)
    np.testing.assert_array_equal(frames[0], whole[:100])
    np.testing.assert_array_equal(frames[2], whole[5:105])
    np.testing.assert_array_equal(frames[3], whole[4000:4100])
    # the scales, summed stretch by stretch, are the whole record's RMS to the last bit
    good = whole[np.isfinite(whole).all(axis=1)]
    scale = column_scale(ColumnStream([u, y, torque], bank, settle))
    np.testing.assert_array_equal(scale, np.sqrt(np.mean(good**2, axis=0)))


@pytest.mark.parametrize("ahead", [1, 7, 4096])
def test_frames_made_any_stretch_at_a_time_are_the_whole_record_columns(monkeypatch, ahead):
    """Sliding windows a hop apart, sparse ones, repeated ones, across a gap and the end."""
    monkeypatch.setattr(ct_blocks, "FRAME_ROWS", ahead)
    u, y, torque, windows = _record(WHEEL, 40.0, seed=5)
    whole = ct.regression_columns(u, y, WHEEL, torque=torque)
    dense = windows.start_index[windows.covered]
    start = np.concatenate([dense[:300], dense[300:700:37], dense[[700, 700]], dense[-5:]])
    framed = ct.regression_frames(u, y, WHEEL, start, windows.length, torque=torque)
    assert np.isnan(framed).any() and (start[-1] + windows.length == u.size)
    for row, first in enumerate(start):
        np.testing.assert_array_equal(framed[row], whole[first : first + windows.length])


def test_the_prefix_stream_gives_the_whole_record_prefix_sums():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(10_001) * 1e3
    x[17] = np.nan  # counts as 0, as in prefix_sums
    whole = prefix_sums(x)
    stream, first = PrefixStream(1), 0
    for next_first, end in ((900, 1000), (900, 4000), (3990, 10_001), (10_001, 10_001)):
        (prefix,) = stream.stretch([x[first:end]], next_first)
        np.testing.assert_array_equal(prefix, whole[first : end + 1])
        first = next_first


@pytest.mark.parametrize("rows", [97, 1000])
def test_the_speed_gates_in_stretches_are_the_one_pass_ones(monkeypatch, rows):
    rng = np.random.default_rng(4)
    n = round(400 * WHEEL.rate_hz)
    speed = 15.0 + np.cumsum(rng.standard_normal(n)) * 0.05
    speed[2000:2300] = np.nan
    times = estimate_times(-1.0, 401.0, WHEEL.hop_s)
    windows = make_windows(
        times, clock_start_s=0.0, rate_hz=WHEEL.rate_hz, n_samples=n, window_s=WHEEL.window_s
    )
    mask = rng.random(n) < 1e-3
    one_pass = (
        _unsteady(speed, windows, WHEEL),
        _acceleration_changes(speed, WHEEL, block=n),
        _touches(mask, windows, WHEEL),
        _touches(mask, windows, WHEEL, memory=False),
    )
    assert one_pass[1].sum() > 10  # the random walk has changes to find
    monkeypatch.setattr(identify_module, "FRAME_ROWS", rows)  # whole record: more than 8000
    stretched = (
        _unsteady(speed, windows, WHEEL),
        _acceleration_changes(speed, WHEEL, block=rows * 11),
        _touches(mask, windows, WHEEL),
        _touches(mask, windows, WHEEL, memory=False),
    )
    for a, b in zip(one_pass[0], stretched[0], strict=True):
        np.testing.assert_array_equal(b, a)
    for a, b in zip(one_pass[1:], stretched[1:], strict=True):
        np.testing.assert_array_equal(b, a)


def test_decimation_is_sosfiltfilt_per_run():
    rng = np.random.default_rng(5)
    x = rng.standard_normal(100_001)
    x[:3] = np.nan
    x[40_000:40_010] = np.nan
    x[70_000:70_050] = np.nan  # a run too short to filter between two gaps
    x[70_000 - 40 : 70_000] = np.nan
    for factor in (2, 3, 5):
        sos = dsp.butter_lowpass_sos(6, 0.8 * 50 / factor / 2, 50)
        expected = np.full(x.size, np.nan)
        for lo, hi in runs(np.isfinite(x)):
            if hi - lo > 30 * factor:
                expected[lo:hi] = dsp.sosfiltfilt(sos, x[lo:hi])
        np.testing.assert_array_equal(arx.decimate(x, factor, rate_hz=50), expected[::factor])


def test_identify_in_small_blocks_gives_the_one_block_results(monkeypatch):
    log, _ = simulated("paper", ((0.0, 0.8), (40.0, 0.3)), duration_s=50.0, seed=6)
    big = identify(log, workers=1)
    monkeypatch.setattr(identify_module, "FRAME_ROWS", 50)
    monkeypatch.setattr(identify_module, "SAMPLE_BLOCK", 777)
    monkeypatch.setattr(ct, "BLOCK_WINDOWS", 64)
    small = identify(log, workers=1)
    for name, sub in big.subsystems.items():
        other = small.subsystems[name]
        for method, track in sub.tracks.items():
            for field in ("f0_hz", "f0_std_hz", "zeta", "quality", "flags"):
                np.testing.assert_array_equal(
                    getattr(other.tracks[method], field),
                    getattr(track, field),
                    err_msg=f"{name} {method} {field}",
                )
        assert np.isfinite(sub.tracks["ct"].f0_hz).sum() > 100  # windows were fitted


@pytest.mark.parametrize("rows", [1, 3, 1000])
def test_spoiled_windows_in_stretches_are_the_framed_ones(monkeypatch, rows):
    u, y, _, windows = _record(STEERING, 200.0, seed=7)
    framed = ~np.isfinite(windows.frame(u)).all(axis=1) | ~np.isfinite(windows.frame(y)).all(axis=1)
    assert framed.sum() > 10  # the gap and the missing sample spoil windows
    monkeypatch.setattr(windows_module, "SPOILED_ROWS", rows)
    np.testing.assert_array_equal(windows.spoiled(u, y), framed)


@pytest.mark.parametrize("marks", [1, 97, 8192])
def test_frames_resumed_from_kept_states_are_the_whole_record_columns(marks):
    """A stream keeping its states every `marks` samples, then frames started from them."""
    u, y, torque, windows = _record(WHEEL, 40.0, seed=6)
    whole = ct.regression_columns(u, y, WHEEL, torque=torque)
    bank = ct.prefilter_bank(WHEEL.rate_hz, WHEEL.ct_prefilter_hz)
    settle = math.ceil(
        ct.SETTLING_TIME_CONSTANTS * WHEEL.rate_hz / (2 * math.pi * WHEEL.ct_prefilter_hz)
    )
    marked = ColumnStream([u, y, torque], bank, settle, marks=marks)
    parts = [marked.advance(stop) for stop in (1, 2, 500, 501, 930, 3001, u.size)]
    np.testing.assert_array_equal(np.concatenate(parts), whole)  # keeping states changes nothing
    assert [m.position for m in marked.states] == list(range(0, u.size + 1, marks))
    dense = windows.start_index[windows.covered]
    # inside a gap and its settling, just after it, sparse, repeated, the record's end
    gap = u.size // 7
    start = np.sort(np.r_[dense[::53], dense[[40, 40]], gap - 3, gap + 95, dense[-1]])
    framed = ct_blocks.frames(
        ColumnStream([u, y, torque], bank, settle), start, windows.length, states=marked.states
    )
    for row, first in enumerate(start):
        np.testing.assert_array_equal(framed[row], whole[first : first + windows.length])
