"""`mcap_ahead.Ahead`: chunks made on a worker thread reach the reader as a serial loop would
give them (order, errors, early stops, a bounded backlog), and the MCAP reads with it equal
the same reads done in the calling thread."""

import threading
import time

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer
from trfc.errors import TrfcError
from trfc.parsers import mcap_ahead
from trfc.parsers.channels import ChannelSpec
from trfc.parsers.mcap_ahead import Ahead, items_ahead
from trfc.parsers.mcap_reader import read_mcap
from trfc.parsers.mcap_select import read_summary

from tests.parsers.logs import T0_NS, flip_byte, write_ros2_mcap


def test_items_arrive_in_order_then_the_result():
    def produce(put):
        for k in range(50):
            put(k, 1)
        return "done"

    with Ahead(produce) as ahead:
        assert list(ahead) == list(range(50))
        assert ahead.result == "done"


def test_the_producers_error_comes_after_the_items_made_before_it():
    def produce(put):
        for k in range(5):
            put(k, 1)
        msg = "record 5 is garbled"
        raise ValueError(msg)

    seen = []
    with Ahead(produce) as ahead, pytest.raises(ValueError, match="record 5 is garbled"):
        seen.extend(ahead)
    assert seen == [0, 1, 2, 3, 4]


def test_the_backlog_stays_within_the_budget():
    held = []

    def produce(put):
        for k in range(40):
            put(k, 4)
            held.append(put.__self__._held)  # the backlog right after the put

    ahead = Ahead(produce, budget=10)
    with ahead:
        for _ in ahead:
            time.sleep(0.001)  # a slow reader: the producer runs ahead as far as it may
    # items of 4 bytes in a budget of 10: two at most wait (three would be 12)
    assert max(held) <= 8
    assert len(held) == 40


def test_one_item_larger_than_the_budget_still_passes():
    with Ahead(items_ahead(iter([b"x" * 100, b"y"]), len), budget=10) as ahead:
        assert list(ahead) == [b"x" * 100, b"y"]


def test_a_reader_that_stops_early_stops_the_producer():
    made = []

    def produce(put):
        for k in range(10_000):
            made.append(k)
            put(k, 1)
        return "finished"

    ahead = Ahead(produce, budget=4)
    with ahead:
        for k in ahead:
            if k == 2:
                break
    assert not any(t.name == "mcap-ahead" and t.is_alive() for t in threading.enumerate())
    assert ahead.result is None  # it never ran to its end
    assert len(made) < 100  # stopped at the budget's edge, not after all 10,000


def test_in_the_calling_thread_no_thread_is_started(tmp_path, monkeypatch):
    path = tmp_path / "drive.mcap"
    _small_chunks(path)

    def no_thread(thread):
        raise AssertionError(f"a read in the calling thread started {thread.name}")

    with monkeypatch.context() as m:
        m.setattr(threading.Thread, "start", no_thread)
        with mcap_ahead.in_calling_thread():
            alone = read_mcap(path)
            assert not mcap_ahead.threads_allowed()
    assert mcap_ahead.threads_allowed()
    _assert_same(alone, read_mcap(path))


def test_a_linear_read_starts_no_thread_unless_asked(tmp_path, monkeypatch):
    path = tmp_path / "joint.mcap"
    write_ros2_mcap(path, 400, compression=CompressionType.ZSTD)  # every topic mapped
    started = []
    start = threading.Thread.start

    def noted(thread):
        started.append(thread.name)
        start(thread)

    monkeypatch.setattr(threading.Thread, "start", noted)
    serial = read_mcap(path)
    assert started == []  # off by default: it cost more than it saved (mcap_ahead)
    with mcap_ahead.linear_ahead():
        _assert_same(read_mcap(path), serial)
    assert started == ["mcap-ahead"]


def _read(path, serial, **kwargs):
    with mcap_ahead.in_calling_thread() if serial else mcap_ahead.linear_ahead():
        try:
            return read_mcap(path, **kwargs)
        except TrfcError as err:
            return str(err)


def _assert_same(a, b):
    if isinstance(a, str) or isinstance(b, str):
        assert a == b
        return
    assert list(a.signals) == list(b.signals)
    for name, series in a.signals.items():
        np.testing.assert_array_equal(series.values, b.signals[name].values, strict=True)
        np.testing.assert_array_equal(series.time_s, b.signals[name].time_s, strict=True)
    assert repr(a.sources) == repr(b.sources)
    assert a.warnings == b.warnings
    assert a.partial_read == b.partial_read


def _small_chunks(path, n=3000):
    """Two Float64 topics in 40 small zstd chunks, and a camera-like topic amid them."""
    with path.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, chunk_size=4000)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n")
        blob = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        speed = writer.register_channel("/eps/steer_speed", "cdr", schema)
        current = writer.register_channel("/eps/steer_current", "cdr", schema)
        camera = writer.register_channel("/camera/raw", "cdr", blob)
        for k in range(n):
            t = T0_NS + k * 1_000_000
            data = b"\x00\x01\x00\x00" + np.float64(np.sin(k / 50)).tobytes()
            writer.add_message(speed, log_time=t, data=data, publish_time=t)
            writer.add_message(current, log_time=t, data=data, publish_time=t)
            if k % 300 == 0:
                frame = b"\x00\x01\x00\x00" + (2000).to_bytes(4, "little") + bytes(2000)
                writer.add_message(camera, log_time=t, data=frame, publish_time=t)
        writer.finish()


@pytest.mark.parametrize("damage", ["none", "corrupt chunk", "truncated"])
def test_reads_with_the_chunks_ahead_equal_the_serial_ones(tmp_path, damage):
    path = tmp_path / "drive.mcap"
    _small_chunks(path)
    if damage == "corrupt chunk":
        with path.open("rb") as f:
            chunk = read_summary(f, path.stat().st_size).chunks[12]
        flip_byte(path, chunk.chunk_start_offset + chunk.chunk_length // 2)
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size * 2 // 3])
    whole = _read(path, serial=False)
    _assert_same(whole, _read(path, serial=True))
    if damage != "none":
        assert not isinstance(whole, str)
        assert whole.warnings  # a lost chunk or the cut, said the same way both ways
    # the selective read (the camera topic left out) and the linear pass, each both ways
    channel_map = {
        n: ChannelSpec(n, topic=f"/eps/{n}", field=("data",))
        for n in ("steer_current", "steer_speed")
    }
    _assert_same(
        _read(path, serial=False, channel_map=channel_map),
        _read(path, serial=True, channel_map=channel_map),
    )


def test_a_decoding_error_stops_the_read_ahead(tmp_path):
    path = tmp_path / "joint.mcap"
    write_ros2_mcap(path, 400, compression=CompressionType.ZSTD)
    channel_map = {"steer_speed": ChannelSpec("steer_speed", topic="/eps/column", field=("nope",))}
    with pytest.raises(TrfcError, match="nope"):
        read_mcap(path, channel_map=channel_map)
    assert not any(t.name == "mcap-ahead" and t.is_alive() for t in threading.enumerate())
