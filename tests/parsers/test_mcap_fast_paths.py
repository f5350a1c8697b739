"""The MCAP reader's fast paths (issue 16) against the generic ones, on simulated ROS 2 bags
and on every real MCAP of ../shared/logs: the same signals bit for bit, the same inventory,
warnings and errors. Fast: a fixed CDR field gathered in bulk, channels in a repeating cycle
split by slices, one-call zstd, ISA-L's CRC-32, the far-stamp screen skipped when no step
nears its limit, the clock statistics computed once. Generic: a decoder call per message,
a mask per channel, streaming zstd, zlib's CRC-32, the screen always run."""

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer
from trfc.errors import TrfcError
from trfc.parsers import mcap_decode, mcap_reader, mcap_select
from trfc.parsers.mcap_reader import read_mcap
from trfc.parsers.series import ClockStats, clock_stats

from tests.parsers.logs import T0_NS
from tests.parsers.test_real_logs import FILES, LOGS

MCAPS = [p for p in FILES if p.suffix.lower() == ".mcap"]


def _masks(channel_ids):
    return [(int(c), channel_ids == c) for c in np.flatnonzero(np.bincount(channel_ids))]


def _generic(monkeypatch):
    monkeypatch.setattr(mcap_decode.Definitions, "fixed_field", lambda _self, _path: None)
    monkeypatch.setattr(mcap_reader, "channel_rows", _masks)
    monkeypatch.setattr(mcap_reader, "inflate_whole", lambda *_: None)
    monkeypatch.setattr(mcap_reader, "crc32", zlib.crc32)
    monkeypatch.setattr(mcap_select, "crc32", zlib.crc32)
    monkeypatch.setattr(mcap_reader, "_close_stamps", lambda _t: False)
    # no clock statistics given: the inventory sorts and takes its own median
    unknown = ClockStats(increasing=False, median_step_s=np.nan, longest_step_s=np.nan, gaps=0)
    monkeypatch.setattr(mcap_reader, "clock_stats", lambda _t: unknown)


def _outcome(path: Path):
    try:
        return read_mcap(path)
    except TrfcError as err:
        return str(err)


def _assert_same(fast, slow):
    if isinstance(slow, str) or isinstance(fast, str):
        assert fast == slow
        return
    assert list(fast.signals) == list(slow.signals)
    for name, series in fast.signals.items():
        np.testing.assert_array_equal(series.values, slow.signals[name].values, strict=True)
        np.testing.assert_array_equal(series.time_s, slow.signals[name].time_s, strict=True)
        assert series.source == slow.signals[name].source
        assert repr(series.clock) == repr(clock_stats(series.time_s))  # given = recomputed
    assert repr(fast.sources) == repr(slow.sources)  # NaN-safe comparison
    assert fast.warnings == slow.warnings
    assert fast.start_time_ns == slow.start_time_ns


@pytest.fixture
def drive_bag(tmp_path):
    """Three std_msgs/Float64 topics logged once per 1 ms tick in a cycle, jittered, in small
    zstd chunks (the layout of `trfc simulate --encoding ros2` with a common clock)."""
    path = tmp_path / "drive.mcap"
    rng = np.random.default_rng(11)
    topics = ["/eps/steer_speed", "/eps/steer_current", "/wheel_fl/wheel_speed"]
    values = rng.normal(size=(len(topics), 6000))
    stamps = T0_NS + np.arange(6000) * 1_000_000 + rng.integers(0, 200_000, 6000)
    with path.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, chunk_size=20_000)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n")
        channels = [writer.register_channel(t, "cdr", schema) for t in topics]
        for k, t in enumerate(stamps.tolist()):
            for c, channel in enumerate(channels):
                data = b"\x00\x01\x00\x00" + struct.pack("<d", values[c, k])
                writer.add_message(channel, log_time=t, data=data, publish_time=t, sequence=k)
        writer.finish()
    return path


def test_simulated_ros2_drive_reads_alike_both_ways(drive_bag, monkeypatch):
    kinds = []
    original = mcap_reader.channel_rows

    def noted(channel_ids):
        groups = original(channel_ids)
        kinds.extend(type(rows) for _, rows in groups)
        return groups

    monkeypatch.setattr(mcap_reader, "channel_rows", noted)
    fast = _outcome(drive_bag)
    assert not isinstance(fast, str)
    assert fast.signals["steer_speed"].values.size == 6000
    assert kinds.count(slice) > 30
    _generic(monkeypatch)
    slow = _outcome(drive_bag)
    _assert_same(fast, slow)


@pytest.mark.skipif(not MCAPS, reason=f"no shared logs at {LOGS}")
@pytest.mark.parametrize("path", MCAPS, ids=lambda p: str(p.relative_to(LOGS)))
def test_real_mcaps_read_alike_both_ways(path, monkeypatch):
    fast = _outcome(path)
    _generic(monkeypatch)
    slow = _outcome(path)
    _assert_same(fast, slow)
