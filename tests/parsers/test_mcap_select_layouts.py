"""Selective MCAP reading in each layout of camera frames: same values as the full read.

Three layouts, as recorders write them (issue 16, target 3): frames in chunks of their own
(those chunks are skipped), each frame closing the chunk of the signals before it (read up
to the frame), and several frames amid the signals in each chunk (the mcap writer's
default with frames smaller than its chunk size: decompressed whole, CRC-checked, and only
the signals' records picked by the message index).
"""

import hashlib
import json
import struct

import numpy as np
import pytest
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
from numpy.testing import assert_array_equal
from trfc.parsers import mcap_select
from trfc.parsers.mcap_reader import read_mcap

from tests.parsers.logs import T0_NS, assert_chunk_lost_as_linearly, flip_byte, linear_read

IMAGE = "uint32 height\nuint32 width\nstring encoding\nuint8[] data\n"
SIGNALS = ("/eps/steer_current", "/eps/steer_speed")


def write_bag(path, layout, *, n=400, frame_bytes=20_000, compression=CompressionType.ZSTD):
    """JSON steering signals at 100 Hz and a ROS 2 camera topic at 10 Hz in `layout`.

    "own": frames in chunks of their own; "closing": each frame closes the chunk of the
    signals before it; "mixed": the writer's 100 kB chunks hold about four frames each,
    amid the signals.
    """
    rng = np.random.default_rng(7)
    values = {topic: rng.standard_normal(n) for topic in SIGNALS}
    with path.open("wb") as stream:
        chunk_size = 100_000 if layout == "mixed" else 4000
        writer = Writer(stream, compression=compression, chunk_size=chunk_size)
        writer.start()
        schema = writer.register_schema("sensor_msgs/msg/Image", "ros2msg", IMAGE.encode())
        camera = writer.register_channel("/camera/image", "cdr", schema)
        cids = {t: writer.register_channel(t, "json", 0) for t in values}
        for k in range(n):
            t = T0_NS + k * 10_000_000
            for topic, v in values.items():
                data = b'{"data": %r}' % float(v[k])
                writer.add_message(cids[topic], log_time=t, data=data, publish_time=t)
            if k % 10 == 5:
                if layout == "own":
                    writer._Writer__finalize_chunk()
                frame = b"\x00\x01\x00\x00" + rng.bytes(frame_bytes)  # incompressible
                writer.add_message(camera, log_time=t + 1, data=frame, publish_time=t + 1)
                if layout in ("own", "closing"):
                    writer._Writer__finalize_chunk()
        writer.finish()
    return values


def _picked_records(path):
    """The signals' message records in the chunks that also hold frames, in file order.

    Made with the mcap library's reader, not trfc's: what `picked_sha256` must cover.
    """
    with path.open("rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    inner = [breakup_chunk(c) for c in chunks]
    channels = {r.id: r.topic for records in inner for r in records if isinstance(r, Channel)}
    out = []
    for records in inner:
        messages = [r for r in records if isinstance(r, Message)]
        if not any(channels[m.channel_id] == "/camera/image" for m in messages):
            continue  # a chunk of signals only is read whole (its bytes are in `ranges`)
        out += [
            struct.pack(
                "<BQHIQQ",
                0x05,
                22 + len(m.data),
                m.channel_id,
                m.sequence,
                m.log_time,
                m.publish_time,
            )
            + m.data
            for m in messages
            if channels[m.channel_id] in SIGNALS
        ]
    return b"".join(out)


@pytest.mark.parametrize(
    "compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE]
)
@pytest.mark.parametrize("layout", ["own", "closing", "mixed"])
def test_every_layout_reads_what_the_full_read_reads(tmp_path, monkeypatch, layout, compression):
    path = tmp_path / f"{layout}.mcap"
    # frames of 300 kB span zstd blocks of 128 kB: a frame closing a chunk is read in part
    n, frame_bytes = (100, 300_000) if layout == "closing" else (400, 20_000)
    values = write_bag(path, layout, n=n, frame_bytes=frame_bytes, compression=compression)
    selective = read_mcap(path)
    linear = linear_read(monkeypatch, path)
    for topic in SIGNALS:  # bit for bit: the same records reach the same decoder
        name = topic.rsplit("/", 1)[1]
        assert_array_equal(selective.signals[name].values, values[topic])
        assert_array_equal(selective.signals[name].values, linear.signals[name].values)
        assert_array_equal(selective.signals[name].time_s, linear.signals[name].time_s)
    assert selective.warnings == linear.warnings == ()
    partial = selective.partial_read
    assert partial is not None and partial.skipped_topics == ("/camera/image",)
    camera = next(s for s in selective.sources if s.name == "/camera/image")
    assert camera.count == n // 10  # from the summary's statistics: no frame was decoded
    blob = path.read_bytes()
    assert (
        partial.sha256 == hashlib.sha256(b"".join(blob[a:b] for a, b in partial.ranges)).hexdigest()
    )
    if layout == "own":  # the frames' chunks are never read
        assert (partial.partly_read_chunks, partial.picked_chunks) == (0, 0)
        assert partial.bytes_read < 0.2 * partial.file_size
    elif layout == "closing" and compression != CompressionType.LZ4:
        assert partial.partly_read_chunks == 10 and partial.picked_chunks == 0
        assert partial.bytes_read < 0.5 * partial.file_size  # a frame's first block at most
    else:  # lz4 cannot be read in part; mixed chunks hold needed records after frames
        assert partial.picked_chunks > 0 and partial.partly_read_chunks == 0
        assert partial.bytes_read < 0.1 * partial.file_size  # headers and message indexes
        assert partial.bytes_read + partial.picked_bytes <= partial.file_size
        assert partial.picked_sha256 == hashlib.sha256(_picked_records(path)).hexdigest()


def test_a_corrupt_picked_chunk_is_skipped_as_the_linear_pass_skips_it(tmp_path, monkeypatch):
    path = tmp_path / "mixed.mcap"
    write_bag(path, "mixed")
    with path.open("rb") as f:
        summary = mcap_select.read_summary(f, path.stat().st_size)
    chunk = summary.chunks[2]
    flip_byte(path, chunk.chunk_start_offset + chunk.chunk_length // 2)  # inside a frame
    assert_chunk_lost_as_linearly(monkeypatch, path, "fails its CRC check")


def test_a_message_index_pointing_elsewhere_falls_back_to_the_linear_pass(tmp_path):
    path = tmp_path / "mixed.mcap"
    values = write_bag(path, "mixed")
    with path.open("rb") as f:
        summary = mcap_select.read_summary(f, path.stat().st_size)
    speed = next(c for c, ch in summary.channels.items() if ch.topic == "/eps/steer_speed")
    at = summary.chunks[1].message_index_offsets[speed]
    blob = bytearray(path.read_bytes())
    entry = at + 15 + 16 * 3 + 8  # the offset of the chunk's fourth steer_speed message
    offset = int.from_bytes(blob[entry : entry + 8], "little")
    blob[entry : entry + 8] = (offset + 3).to_bytes(8, "little")  # into the record's length
    path.write_bytes(bytes(blob))
    data = read_mcap(path)
    assert data.partial_read is None  # the linear pass does not use the message indexes
    assert_array_equal(data.signals["steer_speed"].values, values["/eps/steer_speed"])


def test_summary_json_states_the_picked_records(tmp_path):
    from trfc.pipeline.analyze import analyze_log  # noqa: PLC0415 - the pipeline above parsers
    from trfc.reports.results import write_results  # noqa: PLC0415

    path = tmp_path / "mixed.mcap"
    write_bag(path, "mixed")
    write_results(analyze_log(path), tmp_path / "out")
    partial = json.loads((tmp_path / "out" / "summary.json").read_text())["input"]["partial_read"]
    assert partial["picked_chunks"] > 0 and partial["partly_read_chunks"] == 0
    assert partial["picked_sha256"] == hashlib.sha256(_picked_records(path)).hexdigest()
    assert partial["bytes_read"] + partial["picked_bytes"] <= partial["file_size"]
