"""Inputs a hostile or broken recorder produces (issue 12): data or one TrfcError, never a
traceback, never another file's schema, never gigabytes for a small file."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer as Ros2Writer
from numpy.testing import assert_array_equal
from trfc.errors import ChannelError, LogFormatError
from trfc.parsers.channels import ChannelSpec, load_channel_map
from trfc.parsers.csv_reader import read_csv
from trfc.parsers.fieldpath import parse_field_path
from trfc.parsers.mcap_reader import read_mcap
from trfc.parsers.resample import to_uniform_clock
from trfc.parsers.series import LogData, TimeSeries
from trfc.parsers.timecheck import far_stamps
from trfc.pipeline.inspect import inspect_lines

from tests.parsers.logs import write_ros2_mcap
from tests.parsers.raw_mcap import (
    CDR_HEADER,
    cdr_speed_records,
    channel,
    json_speed_records,
    message,
    record,
    schema,
    write_chunked,
    write_unchunked,
)


def _speed_map(field: str = "data", topic: str = "/eps/steer_speed"):
    spec = ChannelSpec("steer_speed", topic=topic, field=parse_field_path(field))
    return {"steer_speed": spec}


def _ros2_file(path: Path, name: str, text: str, make) -> Path:
    with path.open("wb") as stream:
        writer = Ros2Writer(stream, compression=CompressionType.NONE)
        schema_id = writer.register_msgdef(name, text)
        for k in range(50):
            t = k * 10**7
            writer.write_message("/eps/steer_speed", schema_id, make(k), log_time=t, publish_time=t)
        writer.finish()
    return path


def test_second_file_is_decoded_with_its_own_schema_not_the_firsts(tmp_path):
    """Both files have schema id 1, with different layouts (the issue's 1e199 speeds)."""
    plain = _ros2_file(
        tmp_path / "a.mcap", "std_msgs/msg/Float64", "float64 data\n", lambda k: {"data": 1.0 * k}
    )
    labelled = _ros2_file(
        tmp_path / "b.mcap",
        "trfc_test/msg/Labelled",
        "string label\nfloat64 data\n",
        lambda k: {"label": "column", "data": 2.0 * k},
    )
    first = read_mcap(plain)
    second = read_mcap(labelled)
    # exact: both are float64 values written and read back unchanged
    assert_array_equal(first.signals["steer_speed"].values, np.arange(50.0))
    assert_array_equal(second.signals["steer_speed"].values, 2.0 * np.arange(50.0))
    assert_array_equal(read_mcap(plain).signals["steer_speed"].values, np.arange(50.0))


def test_message_shorter_than_its_header_last_in_a_chunk(tmp_path):
    path = write_chunked(tmp_path / "short.mcap", [*json_speed_records(), record(5, b"\x01\x00")])
    with pytest.raises(
        LogFormatError,
        match=r"^short\.mcap: no message could be read; short\.mcap: skipped a chunk of \d+ bytes "
        r"with messages logged between 0 and 0 ns: its records are garbled \(message record at "
        r"byte \d+ holds 2 bytes, fewer than a message header \(22\)\)$",
    ):
        read_mcap(path)


def test_empty_cdr_payload_last_in_a_chunk(tmp_path):
    path = write_chunked(tmp_path / "empty.mcap", [*cdr_speed_records(), message(1, 10**9, b"")])
    with pytest.raises(
        LogFormatError,
        match=r"^empty\.mcap: a message of /eps/steer_speed cannot be decoded as "
        r"std_msgs/msg/Float64 \(cdr\): Invalid CDR data size 0",
    ):
        read_mcap(path)


def test_json_channel_whose_first_message_is_a_number(tmp_path):
    records = [*json_speed_records(0), *(message(1, k * 10**7, b"%d" % k) for k in range(5))]
    path = write_chunked(tmp_path / "number.mcap", records)
    assert read_mcap(path).signals == {}  # not an object: listed, not read
    with pytest.raises(
        LogFormatError,
        match=r"^number\.mcap: the first message of /eps/steer_speed \(channel-map entry "
        r"steer_speed\) cannot be decoded: it is JSON int b'0', not an object$",
    ):
        read_mcap(path, channel_map=_speed_map())


def test_json_message_that_becomes_a_number_later(tmp_path):
    records = [*json_speed_records(5), message(1, 10**9, b"7")]
    path = write_chunked(tmp_path / "later.mcap", records)
    with pytest.raises(
        ChannelError,
        match=r"^later\.mcap: field 'data' not in a message of /eps/steer_speed .*: no field "
        r"'data': the value there is int 7$",
    ):
        read_mcap(path)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_chunk_claiming_a_terabyte_is_skipped_without_allocating_it(tmp_path, compression):
    path = write_chunked(
        tmp_path / "bomb.mcap",
        json_speed_records(),
        compression=compression,
        claimed_size=2**40,
    )
    with pytest.raises(
        LogFormatError,
        match=rf"^bomb\.mcap: no message could be read; .* its header claims 1099511627776 "
        rf"bytes from \d+ stored, more than {compression} can hold \(\d+ bytes at most\)$",
    ):
        read_mcap(path)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_chunk_claiming_more_than_it_holds_is_inflated_in_bounded_pieces(tmp_path, compression):
    """A claim within the format's expansion limit, but false: read, compared, skipped."""
    path = write_chunked(
        tmp_path / "liar.mcap", json_speed_records(), compression=compression, claimed_size=5000
    )
    with pytest.raises(LogFormatError, match=r"its size differs from its header\)?$"):
        read_mcap(path)


def test_zstd_frame_header_claiming_a_terabyte(tmp_path):
    """The frame's own content size lies (2^40): the stream reader does not believe it."""
    import zstandard  # noqa: PLC0415

    body = b"".join(json_speed_records())
    frame = bytearray(zstandard.ZstdCompressor(write_content_size=True).compress(body))
    frame[4] |= 0xC0  # frame content size field: 8 bytes
    frame[5:5] = struct.pack("<Q", 2**40)[: 8 - 2]  # widen the 2-byte size field to 8
    path = tmp_path / "frame.mcap"
    from mcap.data_stream import RecordBuilder  # noqa: PLC0415
    from mcap.records import Chunk, DataEnd, Footer, Header  # noqa: PLC0415

    out = RecordBuilder()
    Header(profile="", library="t").write(out)
    Chunk(
        message_start_time=0,
        message_end_time=0,
        uncompressed_size=len(body),
        uncompressed_crc=0,
        compression="zstd",
        data=bytes(frame),
    ).write(out)
    DataEnd(0).write(out)
    Footer(0, 0, 0).write(out)
    path.write_bytes(b"\x89MCAP0\r\n" + out.end() + b"\x89MCAP0\r\n")
    with pytest.raises(LogFormatError, match=r"^frame\.mcap: no message could be read; .*chunk"):
        read_mcap(path)


RECURSIVE = b"float64 data\npkg/Node child\n"


@pytest.mark.parametrize("field", ["data", "child.data"])
def test_recursive_ros2msg_schema(tmp_path, field):
    records = [
        schema(1, "pkg/msg/Node", "ros2msg", RECURSIVE),
        channel(1, 1, "/eps/steer_speed", "cdr"),
        # a payload deep enough to take a naive decoder past Python's recursion limit
        *(message(1, k * 10**7, CDR_HEADER + b"\x00" * 8 * 2000) for k in range(5)),
    ]
    path = write_chunked(tmp_path / "node.mcap", records)
    assert read_mcap(path).signals == {}
    with pytest.raises(
        LogFormatError,
        match=r"^node\.mcap: the first message of /eps/steer_speed \(channel-map entry "
        r"steer_speed\) cannot be decoded: recursive message type: pkg/Node → pkg/Node$",
    ):
        read_mcap(path, channel_map=_speed_map(field))


def test_recursion_through_another_type_is_named(tmp_path):
    text = b"pkg/B b\n" + b"=" * 80 + b"\nMSG: pkg/B\nfloat64 x\npkg/A a\n"
    records = [
        schema(1, "pkg/msg/A", "ros2msg", text),
        channel(1, 1, "/eps/steer_speed", "cdr"),
        message(1, 0, CDR_HEADER + b"\x00" * 16),
    ]
    path = write_chunked(tmp_path / "ab.mcap", records)
    with pytest.raises(LogFormatError, match=r"recursive message type: pkg/A → pkg/B → pkg/A$"):
        read_mcap(path, channel_map=_speed_map("b.x"))


def test_one_far_off_log_time_is_dropped_with_a_warning(tmp_path):
    records = json_speed_records(200)
    records.append(message(1, 10**5 * 10**9, b'{"data": 0}'))  # 1e5 s into a 2 s log
    data = read_mcap(write_chunked(tmp_path / "far.mcap", records))
    speed = data.signals["steer_speed"]
    assert speed.values.size == 200
    assert speed.time_s[-1] == pytest.approx(1.99)
    assert data.warnings == (
        (
            "far.mcap: /eps/steer_speed: dropped 1 sample(s) stamped far from the rest "
            "(100000 s; the others lie between 0 and 1.99 s)"
        ),
    )


def _csv(path: Path, times, columns: dict[str, object]) -> Path:
    header = ",".join(["time", *columns])
    rows = [
        ",".join([str(t), *(str(np.asarray(v)[k]) for v in columns.values())])
        for k, t in enumerate(times)
    ]
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def test_csv_times_beyond_the_nanosecond_clock(tmp_path):
    path = _csv(tmp_path / "far.csv", 2.5e11 + np.arange(5.0), {"steer_speed": np.ones(5)})
    with pytest.raises(
        LogFormatError,
        match=r"^far\.csv: time column 'time' starts at 2\.5e\+11 s, beyond the year 2262 where "
        r"nanosecond clocks end; if the times are not seconds, give --time-unit \(s, ms, us, ns\)$",
    ):
        read_csv(path)


@pytest.mark.parametrize(("row", "text"), [(0, "inf"), (3, "-inf")])
def test_csv_time_inf(tmp_path, row, text):
    times: list[object] = [0.0, 0.01, 0.02, 0.03, 0.04]
    times[row] = text
    path = _csv(tmp_path / "inf.csv", times, {"steer_speed": np.ones(5)})
    with pytest.raises(
        LogFormatError,
        match=rf"^inf\.csv: time column 'time' has {text} in data row {row + 1}, not a finite "
        r"time; every row needs one$",
    ):
        read_csv(path)


@pytest.mark.parametrize("where", [0, 1000, 1999])
def test_csv_single_far_off_row_is_dropped_with_a_warning(tmp_path, where):
    times = np.round(np.arange(2000) * 0.01, 2)
    far = times.astype(object)
    far[where] = "100000"
    path = _csv(tmp_path / "row.csv", far, {"steer_speed": np.arange(2000.0)})
    data = read_csv(path)
    speed = data.signals["steer_speed"]
    assert speed.values.size == 1999
    assert where not in speed.values  # the far row's value went with it
    assert data.warnings[0].startswith(
        "row.csv: time column 'time': dropped 1 sample(s) stamped far from the rest (100000 s;"
    )


def test_csv_time_going_backwards_is_still_an_error(tmp_path):
    path = _csv(tmp_path / "back.csv", [0.0, 0.01, 0.005, 0.02], {"steer_speed": np.ones(4)})
    with pytest.raises(
        LogFormatError, match=r"goes backwards at data row 3 \(0\.005 s after 0\.01 s\)"
    ):
        read_csv(path)


def test_a_real_pause_in_a_recording_is_kept():
    """A 10-minute pause between two long stretches is a gap, not a far-off stamp."""
    t = np.r_[np.arange(0, 20, 0.01), 600 + np.arange(0, 20, 0.01)]
    assert far_stamps(t, what="x").warning is None


def test_csv_column_missing_names_map_file_entry_and_close_matches(tmp_path):
    path = _csv(tmp_path / "drive.csv", [0.0, 0.1], {"steer_speed_rad_s": [1, 2]})
    channels = tmp_path / "bench.toml"
    channels.write_text('[channels]\nsteer_speed = { column = "steer_sped_rad_s" }\n')
    with pytest.raises(
        ChannelError,
        match=r"^drive\.csv: column 'steer_sped_rad_s' \(channel map bench\.toml, entry steer_speed\) "
        r"is not in the file; did you mean 'steer_speed_rad_s'\?; columns there: steer_speed_rad_s$",
    ):
        read_csv(path, channel_map=load_channel_map(channels))


def test_inspect_of_a_start_time_beyond_the_calendar():
    data = LogData(path=Path("x.mcap"), format="mcap", start_time_ns=10**21, signals={}, sources=())
    assert inspect_lines(data)[0] == (
        "x.mcap: MCAP, 0.000 s from 1000000000000000000000 ns (not a calendar date), 0 topics, "
        "0 messages"
    )


def _series(name, t, v):
    return TimeSeries(name, "A", np.asarray(t, float), np.asarray(v, float), source=f"col {name}")


def test_all_inf_signal_is_a_clear_error():
    t = np.arange(100) * 0.01
    with pytest.raises(
        LogFormatError,
        match=r"^steer_speed has 0 finite sample\(s\) of 100 \(the others are NaN or ±inf\); at "
        r"least 2 are needed \(col steer_speed\)$",
    ):
        to_uniform_clock(
            [_series("steer_current", t, t), _series("steer_speed", t, np.full(100, np.inf))], 50.0
        )


def test_clock_over_an_implausible_span_is_refused_before_allocating():
    """Two samples 1e8 s apart would need 5e9 clock samples at 50 Hz (40 GB)."""
    with pytest.raises(
        LogFormatError,
        match=r"^steer_current and steer_speed span 1e\+08 s with 3 samples at most; a clock at "
        r"50 Hz over that span would need 5000000001 samples: the timestamps are implausible",
    ):
        to_uniform_clock(
            [
                _series("steer_current", [0, 5e7, 1e8], [0, 1, 2]),
                _series("steer_speed", [0, 5e7, 1e8], [0, 1, 2]),
            ],
            50.0,
        )


def test_json_integer_of_hundreds_of_digits_reads_as_infinite(tmp_path):
    """Python's json gives an int no float holds; it reads as JSON's 1e999 does (inf)."""
    records = [*json_speed_records(5), message(1, 10**8, b'{"data": ' + b"9" * 400 + b"}")]
    speed = read_mcap(write_chunked(tmp_path / "huge.mcap", records)).signals["steer_speed"]
    assert_array_equal(speed.values, [0.0, 1.0, 2.0, 3.0, 4.0, np.inf])


def test_garbled_schema_inside_a_chunk_skips_that_chunk(tmp_path):
    records = json_speed_records(5)
    records[0] = record(3, b"\x01\x00\xff\xff\xff\x7f")  # a name length past the record's end
    with pytest.raises(
        LogFormatError,
        match=r"^bad\.mcap: no message could be read; .*: a schema or channel record in it is garbled",
    ):
        read_mcap(write_chunked(tmp_path / "bad.mcap", records))


def test_log_time_past_two_to_the_63_outside_chunks_is_a_far_off_stamp(tmp_path):
    records = [*json_speed_records(50), message(1, 2**64 - 1, b'{"data": 0}')]
    data = read_mcap(write_unchunked(tmp_path / "wrap.mcap", records))
    assert data.signals["steer_speed"].values.size == 50
    assert data.warnings[0].startswith(
        "wrap.mcap: /eps/steer_speed: dropped 1 sample(s) stamped far from the rest"
    )


def test_map_entry_without_a_field_on_a_message_of_many_names_the_entry(tmp_path):
    path = tmp_path / "drive.mcap"
    write_ros2_mcap(path, n=5)
    channels = tmp_path / "car.toml"
    channels.write_text('[channels]\nsteer_current = { topic = "/eps/motor" }\n')
    with pytest.raises(
        ChannelError,
        match=r"^drive\.mcap: steer_current maps to /eps/motor without a field \(channel map "
        r"car\.toml, entry steer_current\), and its messages have 3 numeric fields \(mode, "
        r'current_q, current_d\); add field = "\.\.\."$',
    ):
        read_mcap(path, channel_map=load_channel_map(channels))


def test_csv_time_column_of_booleans(tmp_path):
    path = tmp_path / "bool.csv"
    path.write_text("time,steer_speed\nTRUE,1\nFALSE,2\n")
    with pytest.raises(
        LogFormatError,
        match=r"^bool\.csv: time column 'time' holds true/false values, not times; name the time "
        r"column with --time-column$",
    ):
        read_csv(path)
