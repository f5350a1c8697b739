"""`mcap_records.gather`: its strided path for records of one length (issue 16) takes the same
bytes as the general fancy-indexed path, at any alignment and up to the buffer's end."""

import zlib

import numpy as np
import pytest
import zstandard
from trfc.parsers import mcap_records
from trfc.parsers.mcap_records import gather


def _generic(buf, offsets, dtype):
    size = np.dtype(dtype).itemsize
    return np.array([buf[o : o + size].view(dtype)[0] for o in offsets.tolist()], dtype=dtype)


@pytest.mark.parametrize("dtype", ["<f8", "<u8", "<u2", "<i4", ">f8"])
@pytest.mark.parametrize("first", [0, 3])
def test_equal_steps_give_the_generic_values(dtype, first):
    buf = np.random.default_rng(4).integers(0, 256, 4003, dtype=np.uint8)
    size = np.dtype(dtype).itemsize
    step = 43
    offsets = np.arange(first, buf.size - size + 1, step, dtype=np.int64)
    np.testing.assert_array_equal(gather(buf, offsets, dtype), _generic(buf, offsets, dtype))
    assert mcap_records._common_step(offsets) == step


def test_uneven_or_overlapping_offsets_take_the_general_path():
    buf = np.random.default_rng(5).integers(0, 256, 500, dtype=np.uint8)
    uneven = np.array([0, 43, 90, 129], dtype=np.int64)
    overlapping = np.arange(0, 400, 4, dtype=np.int64)  # 4-byte steps, 8-byte values
    single = np.array([17], dtype=np.int64)
    for offsets in (uneven, overlapping, single):
        np.testing.assert_array_equal(gather(buf, offsets, "<f8"), _generic(buf, offsets, "<f8"))
    assert mcap_records._common_step(uneven) is None


def _masks(channel_ids):
    return [(int(c), channel_ids == c) for c in np.flatnonzero(np.bincount(channel_ids))]


def _rows(groups, n):
    return [(cid, np.arange(n)[rows]) for cid, rows in groups]


@pytest.mark.parametrize("n", [14, 15, 7001])
def test_channels_in_a_repeating_cycle_are_split_by_slices_like_masks(n):
    cycle = np.array([4, 1, 7, 2, 9, 3, 5])
    channel_ids = np.resize(cycle, n)  # the cycle repeated, the last one cut short for 15
    groups = mcap_records.channel_rows(channel_ids)
    assert all(isinstance(rows, slice) for _, rows in groups)
    # same ids in the same (ascending) order, the same rows as the masks of the general path
    got, expected = _rows(groups, n), _rows(_masks(channel_ids), n)
    assert [c for c, _ in got] == [c for c, _ in expected] == sorted(cycle.tolist())
    for (_, a), (_, b) in zip(got, expected, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "channel_ids",
    [
        np.array([1, 2, 1, 2, 2, 1, 1, 2]),  # the cycle breaks
        np.array([1, 1, 2, 1, 1, 2]),  # a cycle with an id twice: not one slice per id
        np.array([3, 5, 3]),  # shorter than two cycles
        np.random.default_rng(6).integers(1, 5, 1000),
    ],
)
def test_channels_out_of_cycle_get_masks(channel_ids):
    groups = mcap_records.channel_rows(channel_ids)
    assert not any(isinstance(rows, slice) for _, rows in groups)
    got, expected = _rows(groups, channel_ids.size), _rows(_masks(channel_ids), channel_ids.size)
    assert [c for c, _ in got] == [c for c, _ in expected]
    for (_, a), (_, b) in zip(got, expected, strict=True):
        np.testing.assert_array_equal(a, b)


def test_one_call_zstd_gives_the_stream_or_leaves_it_to_the_stream():
    data = np.random.default_rng(7).integers(0, 4, 300_000, dtype=np.uint8).tobytes()
    frame = zstandard.ZstdCompressor().compress(data)
    unsized = zstandard.ZstdCompressor(write_content_size=False).compress(data)
    assert mcap_records.inflate_whole(frame, "zstd", len(data)) == data
    assert mcap_records.inflate_whole(unsized, "zstd", len(data)) == data
    # left to the streaming path, which reads across frames or reports the problem:
    assert mcap_records.inflate_whole(frame + frame, "zstd", 2 * len(data)) is None  # 2 frames
    assert mcap_records.inflate_whole(frame, "zstd", len(data) - 1) is None  # frame says more
    assert mcap_records.inflate_whole(unsized, "zstd", len(data) - 1) is None  # runs past it
    assert mcap_records.inflate_whole(unsized, "zstd", len(data) + 1) is None  # ends short
    assert mcap_records.inflate_whole(frame[:-10], "zstd", len(data)) is None  # cut off
    assert mcap_records.inflate_whole(b"\x00" * 40, "zstd", 40) is None  # not zstd
    assert mcap_records.inflate_whole(frame, "lz4", len(data)) is None  # zstd only
    assert mcap_records.inflate_whole(frame, "zstd", 0) is None


def test_crc32_is_zlibs():
    data = np.random.default_rng(8).integers(0, 256, 100_003, dtype=np.uint8).tobytes()
    assert mcap_records.crc32(data) == zlib.crc32(data)


def _walked(buf):
    """Record starts, opcodes and lengths by the plain one-by-one walk (the reference)."""
    raw, pos, starts = buf.tobytes(), 0, []
    while pos < len(raw):
        starts.append(pos)
        pos += 9 + int.from_bytes(raw[pos + 1 : pos + 9], "little")
    offsets = np.array(starts, dtype=np.int64)
    lengths = np.array([int.from_bytes(raw[o + 1 : o + 9], "little") for o in starts])
    return offsets, buf[offsets], lengths


def _record(opcode, content_length, rng):
    content = rng.integers(0, 256, content_length, dtype=np.uint8).tobytes()
    return bytes([opcode]) + content_length.to_bytes(8, "little") + content


@pytest.mark.parametrize(
    "layout",
    [
        [(5, 34)] * 5000,  # one run to the end: found at once (issue 16)
        [(3, 80), (4, 60)] + [(5, 34)] * 5000,  # schema and channel records, then one run
        ([(5, 34)] * 300 + [(5, 41)] * 20) * 12,  # many runs of two lengths
        [(5, 34)] * 4000 + [(5, 50)] + [(5, 34)] * 7,  # a run broken near the end
    ],
)
def test_record_offsets_equal_the_one_by_one_walk(layout):
    rng = np.random.default_rng(8)
    buf = np.frombuffer(b"".join(_record(op, n, rng) for op, n in layout), np.uint8)
    offsets, opcodes, lengths = mcap_records.record_offsets(buf)
    expected = _walked(buf)
    for got, want in zip((offsets, opcodes, lengths), expected, strict=True):
        np.testing.assert_array_equal(got, want)
    assert offsets.dtype == lengths.dtype == np.int64
    assert opcodes.dtype == np.uint8


@pytest.mark.parametrize(
    ("offsets", "viewed"), [(np.arange(3, 3900, 43), True), (np.array([0, 43, 90, 129]), False)]
)
def test_fields_views_and_gathers_hold_the_same_values(offsets, viewed):
    """`Fields.at` is a read-only view of the chunk for equal steps, a gather otherwise."""
    buf = np.random.default_rng(6).integers(0, 256, 4003, dtype=np.uint8)
    fields = mcap_records.Fields(buf, offsets.astype(np.int64))
    for distance, dtype in ((0, "<u2"), (9, "<u8"), (22, "<f8"), (5, "<i4")):
        got = fields.at(distance, dtype)
        np.testing.assert_array_equal(got, _generic(buf, offsets + distance, dtype))
        assert np.shares_memory(got, buf) == viewed
        assert not (viewed and got.flags.writeable)
        copied = fields.at(distance, dtype, copy=True)
        assert not np.shares_memory(copied, buf)
        np.testing.assert_array_equal(copied, got)
