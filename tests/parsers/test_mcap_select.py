"""Selective MCAP reading: unneeded chunks skipped, same signals, an honest identity."""

import hashlib
import json
import zlib

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer
from numpy.testing import assert_array_equal
from trfc.parsers import mcap_select
from trfc.parsers.channels import ChannelSpec
from trfc.parsers.mcap_reader import read_mcap

from tests.parsers.logs import T0_NS, assert_chunk_lost_as_linearly, flip_byte, linear_read

IMAGE = "uint32 height\nuint32 width\nstring encoding\nuint8[] data\n"


def write_bag(path, *, frames=True, n=400, frame_bytes=50_000, seed=0, own_chunks=True):
    """JSON steering signals at 100 Hz and, if `frames`, a ROS 2 camera topic at 10 Hz whose
    frames sit in chunks of their own (the writer's chunk is closed around each frame) or,
    not `own_chunks`, close the chunk of the signals before them (as writers do)."""
    rng = np.random.default_rng(seed)
    values = {
        "/eps/steer_current": rng.standard_normal(n),
        "/eps/steer_speed": rng.standard_normal(n),
    }
    with path.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, chunk_size=4000)
        writer.start()
        schema = writer.register_schema("sensor_msgs/msg/Image", "ros2msg", IMAGE.encode())
        camera = writer.register_channel("/camera/image", "cdr", schema)
        cids = {t: writer.register_channel(t, "json", 0) for t in values}
        for k in range(n):
            t = T0_NS + k * 10_000_000
            for topic, v in values.items():
                writer.add_message(
                    cids[topic], log_time=t, data=b'{"data": %r}' % float(v[k]), publish_time=t
                )
            if frames and k % 10 == 0:
                if own_chunks:
                    writer._Writer__finalize_chunk()  # frames in chunks of their own
                frame = (
                    b"\x00\x01\x00\x00"
                    + rng.integers(0, 256, frame_bytes).astype(np.uint8).tobytes()
                )
                writer.add_message(camera, log_time=t + 1, data=frame, publish_time=t + 1)
                writer._Writer__finalize_chunk()  # the frame closes the chunk
        writer.finish()
    return values


@pytest.mark.parametrize("mapped", [False, True])
def test_camera_chunks_are_skipped_and_the_signals_are_the_same(tmp_path, monkeypatch, mapped):
    path = tmp_path / "bag.mcap"
    values = write_bag(path)
    channel_map = (
        {
            n: ChannelSpec(n, topic=f"/eps/{n}", field=("data",))
            for n in ("steer_current", "steer_speed")
        }
        if mapped
        else None
    )
    selective = read_mcap(path, channel_map=channel_map)
    linear = linear_read(monkeypatch, path, channel_map=channel_map)
    for name in ("steer_current", "steer_speed"):
        assert_array_equal(selective.signals[name].values, values[f"/eps/{name}"])
        assert_array_equal(selective.signals[name].time_s, linear.signals[name].time_s)
    partial = selective.partial_read
    assert partial is not None and linear.partial_read is None
    assert partial.skipped_topics == ("/camera/image",)
    size = path.stat().st_size
    assert partial.file_size == size
    assert partial.bytes_read < 0.2 * size  # 40 frames of 50 kB are most of the file
    blob = path.read_bytes()
    assert (
        partial.sha256 == hashlib.sha256(b"".join(blob[a:b] for a, b in partial.ranges)).hexdigest()
    )
    assert partial.bytes_read == sum(b - a for a, b in partial.ranges)
    data_end = blob.rfind(b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00", 0, size - 37)
    assert partial.data_section_crc == int.from_bytes(blob[data_end + 9 : data_end + 13], "little")
    assert partial.data_section_crc == 0  # the mcap library's writer records none
    crc = zlib.crc32(blob[: data_end + 9])  # as a recorder that does would: data section CRC
    path.write_bytes(blob[: data_end + 9] + crc.to_bytes(4, "little") + blob[data_end + 13 :])
    assert read_mcap(path, channel_map=channel_map).partial_read.data_section_crc == crc
    camera = next(s for s in selective.sources if s.name == "/camera/image")
    assert camera.count == 40 and camera.kind == "sensor_msgs/msg/Image (cdr), not read"
    assert camera.start_s == pytest.approx(1e-9) and camera.end_s == pytest.approx(3.9 + 1e-9)


def test_without_unneeded_chunks_the_whole_file_is_read(tmp_path):
    path = tmp_path / "light.mcap"
    write_bag(path, frames=False)
    assert read_mcap(path).partial_read is None


def test_a_damaged_summary_falls_back_to_the_linear_pass(tmp_path):
    path = tmp_path / "bag.mcap"
    values = write_bag(path)
    blob = bytearray(path.read_bytes())
    summary_start = int.from_bytes(blob[-37 + 9 : -37 + 17], "little")
    blob[summary_start + 20] ^= 0xFF  # inside the summary: its CRC no longer matches
    path.write_bytes(bytes(blob))
    data = read_mcap(path)
    assert data.partial_read is None
    assert_array_equal(data.signals["steer_speed"].values, values["/eps/steer_speed"])


def test_a_summary_pointing_at_nothing_falls_back_to_the_linear_pass(tmp_path, monkeypatch):
    path = tmp_path / "bag.mcap"
    values = write_bag(path)
    real = mcap_select.read_summary

    def shifted(stream, size):
        summary = real(stream, size)
        for c in summary.chunks:
            c.chunk_start_offset += 3
        return summary

    monkeypatch.setattr(mcap_select, "read_summary", shifted)
    data = read_mcap(path)
    assert data.partial_read is None
    assert_array_equal(data.signals["steer_current"].values, values["/eps/steer_current"])


def test_summary_json_states_what_the_partial_read_covers(tmp_path):
    from trfc.pipeline.analyze import analyze_log  # noqa: PLC0415 - the pipeline above parsers
    from trfc.reports.results import write_results  # noqa: PLC0415

    path = tmp_path / "bag.mcap"
    write_bag(path)
    analysis = analyze_log(path)
    write_results(analysis, tmp_path / "out")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())["input"]
    assert summary["sha256"] is None  # not the whole file's: only part of it was read
    partial = summary["partial_read"]
    blob = path.read_bytes()
    assert (
        partial["sha256"]
        == hashlib.sha256(b"".join(blob[a:b] for a, b in partial["ranges"])).hexdigest()
    )
    assert partial["covers"] == "SHA-256 of the bytes in ranges, concatenated in the order listed"
    assert partial["file_size"] == len(blob) and partial["skipped_topics"] == ["/camera/image"]


def test_a_corrupt_selected_chunk_is_skipped_as_the_linear_pass_skips_it(tmp_path, monkeypatch):
    path = tmp_path / "bag.mcap"
    write_bag(path)
    with path.open("rb") as f:
        summary = mcap_select.read_summary(f, path.stat().st_size)
    camera = next(c for c, ch in summary.channels.items() if ch.topic == "/camera/image")
    signal_chunk = [c for c in summary.chunks if camera not in c.message_index_offsets][5]
    flip_byte(path, signal_chunk.chunk_start_offset + signal_chunk.chunk_length - 10)
    assert_chunk_lost_as_linearly(monkeypatch, path, "skipped a chunk")


def test_chunks_are_handed_over_in_batches(tmp_path, monkeypatch):
    path = tmp_path / "bag.mcap"
    values = write_bag(path)
    monkeypatch.setattr(mcap_select, "BATCH_BYTES", 10_000)  # several batches of small chunks
    data = read_mcap(path)
    assert_array_equal(data.signals["steer_speed"].values, values["/eps/steer_speed"])


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.NONE])
def test_chunks_closed_by_a_frame_are_read_up_to_the_frame(tmp_path, monkeypatch, compression):
    path = tmp_path / "mixed.mcap"
    monkeypatch.setattr(Writer, "__init__", _with_compression(compression))
    values = write_bag(path, own_chunks=False, n=100, frame_bytes=300_000)  # zstd blocks: 128 kB
    selective = read_mcap(path)
    linear = linear_read(monkeypatch, path)
    for name in ("steer_current", "steer_speed"):
        assert_array_equal(selective.signals[name].values, values[f"/eps/{name}"])
        assert_array_equal(selective.signals[name].time_s, linear.signals[name].time_s)
    partial = selective.partial_read
    assert [(s.name, s.count) for s in selective.sources if "camera" in s.name] == [
        ("/camera/image", 10)
    ]
    assert partial.partly_read_chunks == 10  # every chunk ends with a frame
    assert partial.bytes_read < 0.5 * partial.file_size
    blob = path.read_bytes()
    assert (
        partial.sha256 == hashlib.sha256(b"".join(blob[a:b] for a, b in partial.ranges)).hexdigest()
    )


def test_a_frame_before_most_of_the_signals_means_the_whole_chunk_is_read(tmp_path):
    path = tmp_path / "early.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, chunk_size=10**6)
        writer.start()
        schema = writer.register_schema("sensor_msgs/msg/Image", "ros2msg", IMAGE.encode())
        camera = writer.register_channel("/camera/image", "cdr", schema)
        speed = writer.register_channel("/eps/steer_speed", "json", 0)
        writer.add_message(speed, log_time=T0_NS, data=b'{"data": 0.5}', publish_time=T0_NS)
        writer.add_message(camera, log_time=T0_NS + 1, data=bytes(1000), publish_time=T0_NS)
        for k in range(1, 300):  # the needed part runs past the frame to the chunk's end
            t = T0_NS + k * 10**7
            writer.add_message(speed, log_time=t, data=b'{"data": %d}' % k, publish_time=t)
        writer._Writer__finalize_chunk()
        t = T0_NS + 10**10
        writer.add_message(camera, log_time=t, data=bytes(1000), publish_time=t)
        writer.finish()
    data = read_mcap(path)
    assert data.partial_read is not None and data.partial_read.partly_read_chunks == 0
    assert_array_equal(data.signals["steer_speed"].values, [0.5, *range(1, 300)])
    camera = [s for s in data.sources if s.name == "/camera/image"]
    assert len(camera) == 1 and camera[0].count == 2  # from the summary, not the one frame seen


def _with_compression(compression):
    original = Writer.__init__

    def init(self, stream, **kwargs):
        kwargs["compression"] = compression
        original(self, stream, **kwargs)

    return init
