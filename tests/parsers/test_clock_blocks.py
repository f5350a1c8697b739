"""`clock_blocks.ClockStream` against `resample.to_uniform_clock` on the same signals."""

import numpy as np
import pytest
from trfc.parsers import clock_blocks
from trfc.parsers.clock_blocks import HEAD_INTERVALS, TAIL_S, ClockStream, NotStreamable
from trfc.parsers.resample import to_uniform_clock
from trfc.parsers.series import TimeSeries


def _series(name, t, v):
    return TimeSeries(name=name, unit="1", time_s=t, values=v, source=name)


def _signals(seed, seconds=200.0, jitter_s=2e-4):
    """A 1024 Hz current with two gaps and a 512 Hz speed, both noisy and broadband.

    The stamps are jittered by up to `jitter_s`; without jitter they are binary fractions,
    whose intervals are all the same float (so any run of them has the whole log's median).
    """
    rng = np.random.default_rng(seed)
    n = round(seconds * 1024)
    t_u = np.arange(n) / 1024 + rng.uniform(-jitter_s, jitter_s, n)
    t_u = t_u[(t_u < 95.0) | (t_u > 95.4)]  # a gap inside a block
    t_u = t_u[(t_u < 120.0 - 0.02) | (t_u > 120.05)]  # a gap across a block boundary
    t_y = 13 / 1024 + np.arange(round((seconds - 0.5) * 512)) / 512
    u = np.sin(2 * np.pi * 3.0 * t_u) + rng.normal(0, 0.5, t_u.size)
    y = np.cos(2 * np.pi * 7.0 * t_y) + rng.normal(0, 0.5, t_y.size)
    g = 0.2 + np.arange(0.0, seconds - 3.0, 0.1)
    return _series("u", t_u, u), _series("y", t_y, y), _series("g", g, np.sin(g))


def _streamed(series, gate, rate, *, piece_s, block_s, head=HEAD_INTERVALS):
    stream = ClockStream(["u", "y"], rate, gating=["g"], block_s=block_s, head_intervals=head)
    begin = min(s.time_s[0] for s in (*series, gate))
    end = max(s.time_s[-1] for s in (*series, gate))
    for lo in np.arange(begin, end + piece_s, piece_s):
        for s in (*series, gate):
            keep = (s.time_s >= lo) & (s.time_s < lo + piece_s)
            stream.add(s.name, s.time_s[keep], s.values[keep])
        stream.flush(lo + piece_s)
    stream.flush(final=True)
    return stream.result()


def test_a_log_shorter_than_the_head_is_resampled_bit_for_bit():
    # 200 s at 1024 Hz: fewer than HEAD_INTERVALS, so the sample periods are the one pass's
    # medians and the stream waits for them, holding the whole log: the same numbers
    u, y, gate = _signals(seed=3)
    whole = to_uniform_clock([u, y], 50.0)
    clock, _ = _streamed((u, y), gate, 50.0, piece_s=7.0, block_s=20.0)
    assert clock.gaps == whole.gaps
    for name in ("u", "y"):
        np.testing.assert_array_equal(clock.values[name], whole.values[name])


@pytest.mark.parametrize(
    ("rate", "piece_s", "block_s"),
    [(50.0, 7.0, 20.0), (250.0, 13.0, 60.0), (50.0, 90.0, 20.0)],  # the last: pieces > blocks
)
def test_the_stream_makes_the_one_pass_clock(rate, piece_s, block_s):
    # stamps without jitter, so that the median of the first 5000 intervals is the whole
    # log's: the blocks are resampled as they come, with the one pass's periods
    u, y, gate = _signals(seed=3, jitter_s=0.0)
    whole = to_uniform_clock([u, y], rate)
    clock, gating = _streamed((u, y), gate, rate, piece_s=piece_s, block_s=block_s, head=5000)
    assert clock.start_s == whole.start_s
    assert clock.n_samples == whole.n_samples
    assert clock.gaps == whole.gaps
    for name in ("u", "y"):
        a, b = clock.values[name], whole.values[name]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        # Blocks cut the zero-phase anti-alias filter's runs: its transients from a block's
        # ends decay over the 4 s overlap (130 time constants of its slowest pole) to below
        # float resolution; the rest is the same arithmetic. So: within a few ulps.
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13, equal_nan=True)
    expected = np.interp(whole.time_s, gate.time_s, gate.values, left=np.nan, right=np.nan)
    np.testing.assert_array_equal(gating["g"], expected)  # plain interpolation: bit for bit


def test_a_block_is_filtered_with_only_the_tail_beyond_it(monkeypatch):
    # pieces of 90 s hold minutes beyond a 20 s block: its filter runs over TAIL_S of them
    u, y, gate = _signals(seed=3, jitter_s=0.0)
    beyond: list[float] = []
    filtered = clock_blocks.filtered_on_clock

    def recording(clock, t, v, **kwargs):
        beyond.append(float(t[-1] - clock[-1]))
        return filtered(clock, t, v, **kwargs)

    monkeypatch.setattr(clock_blocks, "filtered_on_clock", recording)
    _streamed((u, y), gate, 50.0, piece_s=90.0, block_s=20.0, head=5000)
    assert len(beyond) > 10
    assert max(beyond) <= TAIL_S + 2 / 1024  # the sample after the tail's end, and round-off
    assert max(beyond) > TAIL_S - 2 / 1024  # the tail is there: the numbers stay the same


def test_samples_out_of_order_are_left_to_the_one_pass_read():
    stream = ClockStream(["u"], 50.0)
    stream.add("u", np.array([0.0, 0.1]), np.zeros(2))
    with pytest.raises(NotStreamable, match="out of order"):
        stream.add("u", np.array([0.05]), np.zeros(1))


def test_shared_stamps_are_checked_for_every_signal():
    # the stamps of a CSV's columns are one array, checked once: refused for each signal
    t = np.array([0.0, 0.2, 0.1])
    stream = ClockStream(["u", "y"], 50.0)
    for name in ("u", "y"):
        with pytest.raises(NotStreamable, match="out of order"):
            stream.add(name, t, np.zeros(3))
    # and a non-finite stamp is dropped for each signal, as without sharing
    t = np.array([0.0, np.nan, 0.3])
    stream = ClockStream(["u", "y"], 50.0)
    for name in ("u", "y"):
        stream.add(name, t, np.zeros(3))
        assert stream.signals[name].count == 2


def test_the_shared_stamps_check_is_not_fooled_by_a_shift():
    # the current's stamps shifted by the latency can round two neighbours to one value
    t = np.array([1e16 + 2.0, 1e16 + 4.0])  # neighbours; plus 1 both round to 1e16 + 4
    stream = ClockStream(["u", "y"], 50.0, shifts={"u": 1.0})
    stream.add("y", t, np.zeros(2))
    with pytest.raises(NotStreamable, match="out of order"):
        stream.add("u", t, np.zeros(2))


def test_signals_that_do_not_overlap_are_left_to_the_one_pass_read():
    stream = ClockStream(["u", "y"], 50.0)
    stream.add("u", np.arange(0.0, 1.0, 1e-3), np.zeros(1000))
    stream.add("y", np.arange(2.0, 3.0, 1e-3), np.zeros(1000))
    with pytest.raises(NotStreamable, match="do not overlap"):
        stream.flush(final=True)
