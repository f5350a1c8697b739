"""MCAP reading: every encoding and compression, fast and generic paths, bad files."""

import math

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_ros2.decoder import DecoderFactory
from numpy.testing import assert_allclose, assert_array_equal
from trfc.errors import ChannelError, InputFileError, LogFormatError, TrfcError
from trfc.parsers import mcap_decode
from trfc.parsers.channels import ChannelSpec, load_channel_map
from trfc.parsers.fieldpath import parse_field_path
from trfc.parsers.mcap_reader import read_mcap

from tests.parsers.logs import (
    T0_NS,
    signal_values,
    write_json_mcap,
    write_protobuf_mcap,
    write_ros2_mcap,
)

COMPRESSIONS = [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE]


def _topics(n=300):
    return {
        "/eps/steer_current": signal_values(n, 10),
        "/eps/steer_speed": signal_values(n, 11),
        "/other/unrelated": signal_values(n, 12),
    }


@pytest.mark.parametrize("compression", COMPRESSIONS)
@pytest.mark.parametrize(("chunked", "indexed"), [(True, True), (True, False), (False, False)])
def test_json_round_trip(tmp_path, compression, chunked, indexed):
    path = tmp_path / "log.mcap"
    topics = _topics()
    write_json_mcap(path, topics, compression=compression, chunked=chunked, indexed=indexed)
    data = read_mcap(path)
    assert set(data.signals) == {"steer_current", "steer_speed"}
    assert_array_equal(data.signals["steer_speed"].values, topics["/eps/steer_speed"])
    assert_allclose(data.signals["steer_speed"].time_s, np.arange(300) / 100.0, atol=1e-12)
    assert data.start_time_ns == T0_NS
    assert data.signals["steer_speed"].source == "/eps/steer_speed data"
    assert data.warnings == ()
    assert {s.name: s.count for s in data.sources} == dict.fromkeys(topics, 300)
    assert all(s.rate_hz == pytest.approx(100.0) for s in data.sources)


def test_messages_out_of_log_time_order_are_sorted(tmp_path):
    path = tmp_path / "shuffled.mcap"
    topics = _topics(500)
    write_json_mcap(path, topics, shuffle_seed=3, chunk_size=2000)
    data = read_mcap(path)
    assert_array_equal(data.signals["steer_current"].values, topics["/eps/steer_current"])
    assert np.all(np.diff(data.signals["steer_current"].time_s) > 0)


def test_channel_metadata_unit_is_converted(tmp_path):
    path = tmp_path / "deg.mcap"
    values = signal_values(50, 1)
    write_json_mcap(
        path, {"/eps/steer_speed": values}, channel_metadata={"/eps/steer_speed": {"unit": "deg/s"}}
    )
    assert_allclose(read_mcap(path).signals["steer_speed"].values, values * math.pi / 180)


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_ros2_joint_state_and_float32_with_a_channel_map(tmp_path, compression):
    path = tmp_path / "ros2.mcap"
    truth = write_ros2_mcap(path, compression=compression)
    channel_map = {
        "steer_speed": ChannelSpec(
            "steer_speed",
            topic="/eps/column",
            field=parse_field_path("velocity[0]"),
            scale=math.pi / 180,
        ),
        "steer_current": ChannelSpec(
            "steer_current", topic="/eps/motor", field=parse_field_path("current_q")
        ),
    }
    data = read_mcap(path, channel_map=channel_map)
    assert_allclose(
        data.signals["steer_speed"].values, truth["steer_speed_deg_s"] * math.pi / 180, rtol=1e-15
    )
    assert_array_equal(
        data.signals["steer_current"].values, truth["steer_current"]
    )  # float32 exact
    assert data.signals["steer_current"].time_s[0] == pytest.approx(1e-6)  # logged 1 µs later
    assert data.signals["steer_speed"].source == "/eps/column velocity[0] × 0.0174533"
    kinds = {s.name: s.kind for s in data.sources}
    assert kinds["/eps/column"] == "sensor_msgs/msg/JointState (cdr)"


def test_ros2_fixed_and_generic_paths_give_identical_arrays(tmp_path, monkeypatch):
    path = tmp_path / "ros2.mcap"
    write_ros2_mcap(path, n=400)
    channel_map = {
        "steer_current": ChannelSpec("steer_current", topic="/eps/motor", field=("current_q",)),
        "wheel_current": ChannelSpec("wheel_current", topic="/eps/motor", field=("current_d",)),
        "steer_speed": ChannelSpec(
            "steer_speed", topic="/eps/column", field=("header", "stamp", "nanosec")
        ),
    }
    calls = []
    original = mcap_decode._target

    def spy(*args, **kwargs):
        target = original(*args, **kwargs)
        calls.append(target.fixed)
        return target

    monkeypatch.setattr(mcap_decode, "_target", spy)
    fast = read_mcap(path, channel_map=channel_map)
    assert all(f is not None for f in calls)  # all three fields sit at fixed offsets
    monkeypatch.setattr(mcap_decode.Definitions, "fixed_field", lambda _self, _path: None)
    slow = read_mcap(path, channel_map=channel_map)
    for name in channel_map:
        assert_array_equal(fast.signals[name].values, slow.signals[name].values)
        assert_array_equal(fast.signals[name].time_s, slow.signals[name].time_s)


def test_ros2_log_read_by_the_mcap_library_agrees(tmp_path):
    path = tmp_path / "ros2.mcap"
    write_ros2_mcap(path, n=120)
    with path.open("rb") as f:
        reference = [
            m.velocity[0]
            for _, ch, _, m in make_reader(
                f, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages()
            if ch.topic == "/eps/column"
        ]
    spec = ChannelSpec("steer_speed", topic="/eps/column", field=("velocity", 0))
    assert_array_equal(
        read_mcap(path, channel_map={"steer_speed": spec}).signals["steer_speed"].values, reference
    )


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_protobuf_fields_are_discovered_by_name(tmp_path, compression):
    path = tmp_path / "proto.mcap"
    truth = write_protobuf_mcap(path, compression=compression)
    data = read_mcap(path)
    assert set(data.signals) == {"wheel_speed", "wheel_current"}
    assert_array_equal(data.signals["wheel_speed"].values, truth["wheel_speed"])
    assert_array_equal(data.signals["wheel_current"].values, truth["wheel_current"])
    assert data.signals["wheel_speed"].source == "/wheel_fl/state wheel_speed"


def test_protobuf_repeated_field_by_index(tmp_path):
    path = tmp_path / "proto.mcap"
    truth = write_protobuf_mcap(path)
    spec = ChannelSpec("wheel_current", topic="/wheel_fl/state", field=("phase_currents", 1))
    data = read_mcap(path, channel_map={"wheel_current": spec})
    assert_array_equal(data.signals["wheel_current"].values, -truth["wheel_current"])


# --- bad input -------------------------------------------------------------------------------


def test_missing_empty_and_foreign_files(tmp_path):
    with pytest.raises(InputFileError, match=r"nope\.mcap: no such file"):
        read_mcap(tmp_path / "nope.mcap")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(
        LogFormatError,
        match=r"^empty\.mcap: the file is empty \(0 bytes\); record the drive again$",
    ):
        read_mcap(tmp_path / "empty.mcap")
    (tmp_path / "bag.mcap").write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(
        LogFormatError,
        match=r"^bag\.mcap: not an MCAP file \(it does not start with the MCAP magic bytes\); convert it",
    ):
        read_mcap(tmp_path / "bag.mcap")


def _chunk_spans(path):
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


def test_truncated_file_is_salvaged_with_a_warning(tmp_path):
    path = tmp_path / "full.mcap"
    topics = _topics(3000)
    write_json_mcap(path, topics, chunk_size=20000)
    spans = _chunk_spans(path)
    assert len(spans) > 4
    cut = spans[3][0] + spans[3][1] // 2  # in the middle of the fourth chunk
    cut_path = tmp_path / "cut.mcap"
    cut_path.write_bytes(path.read_bytes()[:cut])
    before = cut_path.read_bytes()
    data = read_mcap(cut_path)
    assert cut_path.read_bytes() == before  # the input is never modified
    n = data.signals["steer_speed"].values.size
    assert 0 < n < 3000
    assert_array_equal(data.signals["steer_speed"].values, topics["/eps/steer_speed"][:n])
    (warning,) = data.warnings
    kept = sum(s.count for s in data.sources)
    assert warning == (
        f"cut.mcap: the file is cut off or garbled after byte {spans[3][0]} of {cut} "
        f"(record of {spans[3][1] - 9} bytes runs past the end of the file); "
        f"kept the {kept} messages before it, lost the last {cut - spans[3][0]} bytes"
    )


def test_cut_inside_the_first_chunk_reads_nothing(tmp_path):
    path = tmp_path / "full.mcap"
    write_json_mcap(path, _topics(3000))
    start, length = _chunk_spans(path)[0]
    (tmp_path / "cut.mcap").write_bytes(path.read_bytes()[: start + length // 2])
    with pytest.raises(
        LogFormatError,
        match=r"^cut\.mcap: no message could be read; cut\.mcap: the file is cut off",
    ):
        read_mcap(tmp_path / "cut.mcap")


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_flipped_byte_in_a_chunk_skips_that_chunk(tmp_path, compression):
    path = tmp_path / "log.mcap"
    topics = _topics(3000)
    write_json_mcap(path, topics, chunk_size=20000, compression=compression)
    start, length = _chunk_spans(path)[2]
    raw = bytearray(path.read_bytes())
    raw[start + length - 40] ^= 0x55  # inside the chunk's (compressed) records
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(raw))
    data = read_mcap(bad)
    (warning,) = data.warnings
    assert warning.startswith("flipped.mcap: skipped a chunk of ")
    assert any(
        r in warning for r in ("CRC check", "does not decompress", "garbled", "size differs")
    )
    n = data.signals["steer_speed"].values.size
    assert 2000 < n < 3000
    assert np.all(np.isin(data.signals["steer_speed"].values, topics["/eps/steer_speed"]))


def test_unknown_encoding_of_a_mapped_topic(tmp_path):
    path = tmp_path / "fb.mcap"
    write_json_mcap(path, {"/eps/steer_speed": signal_values(10, 1)}, encoding="flatbuffer")
    assert read_mcap(path).signals == {}  # not needed: only listed
    spec = ChannelSpec("steer_speed", topic="/eps/steer_speed", field=("data",))
    with pytest.raises(
        LogFormatError,
        match=r"^fb\.mcap: /eps/steer_speed \(channel-map entry steer_speed\) uses message encoding "
        r"'flatbuffer', which trfc cannot decode \(it reads json, cdr, protobuf\); map the signal "
        r"to another topic$",
    ):
        read_mcap(path, channel_map={"steer_speed": spec})


def test_missing_topic_names_the_topics_there(tmp_path):
    path = tmp_path / "drive.mcap"
    write_json_mcap(path, _topics(20))
    spec = ChannelSpec("steer_current", topic="/eps/motr", field=("data",))
    with pytest.raises(
        ChannelError,
        match=r"^drive\.mcap: topic '/eps/motr' \(channel-map entry steer_current\) is not in the "
        r"file; topics there: /eps/steer_current, /eps/steer_speed, /other/unrelated$",
    ):
        read_mcap(path, channel_map={"steer_current": spec})


def test_missing_topic_from_a_map_file_names_the_file_the_entry_and_close_matches(tmp_path):
    path = tmp_path / "drive.mcap"
    write_json_mcap(path, _topics(20))
    channels = tmp_path / "car.toml"
    channels.write_text('[channels]\nsteer_current = { topic = "/eps/steer_curent" }\n')
    with pytest.raises(
        ChannelError,
        match=r"^drive\.mcap: topic '/eps/steer_curent' \(channel map car\.toml, entry "
        r"steer_current\) is not in the file; did you mean '/eps/steer_current' or '/eps/steer_speed'\?; "
        r"topics there: "
        r"/eps/steer_current, /eps/steer_speed, /other/unrelated$",
    ):
        read_mcap(path, channel_map=load_channel_map(channels))


def test_missing_field_names_the_fields_there(tmp_path):
    path = tmp_path / "ros2.mcap"
    write_ros2_mcap(path, n=5)
    spec = ChannelSpec("steer_speed", topic="/eps/column", field=("velocity", 3))
    with pytest.raises(
        ChannelError,
        match=r"^ros2\.mcap: field 'velocity\[3\]' not in /eps/column \(sensor_msgs/msg/JointState\) \(channel-map entry steer_speed\): index \[3\] beyond an array of 1$",
    ):
        read_mcap(path, channel_map={"steer_speed": spec})
    spec = ChannelSpec("steer_speed", topic="/eps/column", field=("speed",))
    with pytest.raises(
        ChannelError,
        match=r"no field 'speed'; fields there: header, name, position, velocity, effort",
    ):
        read_mcap(path, channel_map={"steer_speed": spec})


def test_string_field_is_not_a_number(tmp_path):
    path = tmp_path / "proto.mcap"
    write_protobuf_mcap(path, n=3)
    spec = ChannelSpec("wheel_speed", topic="/wheel_fl/state", field=("label",))
    with pytest.raises(
        ChannelError, match=r"field 'label' of /wheel_fl/state is str 'fl', not a number"
    ):
        read_mcap(path, channel_map={"wheel_speed": spec})


def test_signal_found_twice_asks_for_a_map(tmp_path):
    path = tmp_path / "twice.mcap"
    write_json_mcap(
        path, {"/a/steer_speed": signal_values(5, 1), "/b/steer_speed": signal_values(5, 2)}
    )
    with pytest.raises(
        ChannelError,
        match=r"^twice\.mcap: steer_speed found in 2 places \(/a/steer_speed data; /b/steer_speed data\); "
        r"choose one with --channels$",
    ):
        read_mcap(path)


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_random_corruption_never_escapes_as_a_traceback(tmp_path, compression):
    """Flip bytes anywhere: the reader returns data (maybe with warnings) or a TrfcError."""
    path = tmp_path / "log.mcap"
    write_json_mcap(path, _topics(2000), chunk_size=8000, compression=compression)
    raw = path.read_bytes()
    rng = np.random.default_rng(5)
    outcomes = {"read": 0, "error": 0}
    for trial in range(60):
        bad = bytearray(raw)
        for pos in rng.integers(8, len(raw), size=1 + trial % 3):
            bad[pos] ^= int(rng.integers(1, 256))
        victim = tmp_path / f"bad{trial}.mcap"
        victim.write_bytes(bytes(bad))
        try:
            read_mcap(victim)
            outcomes["read"] += 1
        except TrfcError:
            outcomes["error"] += 1
    # any other exception has failed the test already; both outcomes must have been exercised
    assert outcomes["read"] > 0
    assert outcomes["error"] > 0
