"""CSV reading: time columns and units, delimiters, channel maps, bad tables."""

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal
from trfc.errors import ChannelError, InputFileError, LogFormatError, UsageError
from trfc.parsers.channels import ChannelSpec
from trfc.parsers.csv_reader import read_csv, split_unit


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("name", ["time", "t", "Timestamp", "time_s", "time [s]", "Time (s)"])
def test_time_column_found_by_name(tmp_path, name):
    path = _write(tmp_path / "a.csv", f"{name},steer_speed\n0.0,1\n0.01,2\n0.02,3\n")
    sig = read_csv(path).signals["steer_speed"]
    assert_allclose(sig.time_s, [0.0, 0.01, 0.02])
    assert_array_equal(sig.values, [1, 2, 3])


@pytest.mark.parametrize(
    ("header", "times", "expected_s"),
    [
        ("time_ms", ["0", "10", "20"], [0.0, 0.01, 0.02]),
        ("time [ms]", ["5.5", "15.5", "25.5"], [0.0055, 0.0155, 0.0255]),
        (
            "timestamp",
            ["1700000000000000000", "1700000000010000000", "1700000000020000000"],
            [0, 0.01, 0.02],
        ),
        ("t", ["2000000", "12000000", "22000000"], [0.002, 0.012, 0.022]),  # integer ns
    ],
)
def test_time_units(tmp_path, header, times, expected_s):
    rows = "\n".join(f"{t},{k}" for k, t in enumerate(times))
    data = read_csv(_write(tmp_path / "a.csv", f"{header},wheel_speed\n{rows}\n"))
    assert_allclose(data.signals["wheel_speed"].time_s, expected_s, atol=1e-12)
    if header == "timestamp":
        assert data.start_time_ns == 1_700_000_000_000_000_000  # exact, from the integers


def test_time_unit_option_and_small_integers(tmp_path):
    path = _write(tmp_path / "a.csv", "t,speed\n0,1\n1,1\n2,1\n")
    with pytest.raises(
        LogFormatError,
        match=r"a\.csv: time column 't' holds small integers; say their unit with --time-unit",
    ):
        read_csv(path)
    assert_allclose(read_csv(path, time_unit="ms").signals["speed"].time_s, [0, 0.001, 0.002])
    with pytest.raises(UsageError, match=r"--time-unit 'h': use one of s, sec, ms, us, µs, ns"):
        read_csv(path, time_unit="h")


@pytest.mark.parametrize(
    ("text", "decimal"),
    [
        ("time;steer_current [A]\n0,0;1,5\n0,1;2,5\n", True),
        ("time\tsteer_current [A]\n0.0\t1.5\n0.1\t2.5\n", False),
        ("time|steer_current [A]\n0.0|1.5\n0.1|2.5\n", False),
    ],
)
def test_delimiters_are_sniffed(tmp_path, text, decimal):
    sig = read_csv(_write(tmp_path / "a.csv", text)).signals["steer_current"]
    assert_allclose(sig.values, [1.5, 2.5])
    assert_allclose(sig.time_s, [0.0, 0.1])
    assert decimal == ("," in text.splitlines()[1])


@pytest.mark.parametrize(
    "late",
    [
        "# operator note: tyre pressure checked\n",  # a comment line past the sniffed start
        "30.0, 9\n",  # a space after the delimiter
    ],
)
def test_comments_and_spaces_beyond_the_sniffed_start(tmp_path, late):
    """The plain fast parse is only a first try: what it cannot read as numbers is read
    again with comments and spaces handled, so the result does not depend on where they are."""
    rows = "".join(f"{k * 1e-3:.3f},{k % 7}\n" for k in range(20000))  # > 64 KiB
    path = _write(tmp_path / "a.csv", "time,steer_current [A]\n" + rows + late + "31.0,8\n")
    sig = read_csv(path).signals["steer_current"]
    expected_tail = [8.0] if late.startswith("#") else [9.0, 8.0]
    assert sig.values.size == 20000 + len(expected_tail)
    assert_allclose(sig.values[-len(expected_tail) :], expected_tail)
    assert sig.time_s[-1] == 31.0


def test_header_units_are_converted(tmp_path):
    path = _write(
        tmp_path / "a.csv",
        "time,steer_speed [deg/s],speed [km/h],wheel_current (mA)\n0.0,180,36,1500\n1.0,90,72,500\n",
    )
    data = read_csv(path)
    assert_allclose(data.signals["steer_speed"].values, [math.pi, math.pi / 2])
    assert_allclose(data.signals["speed"].values, [10.0, 20.0])
    assert_allclose(data.signals["wheel_current"].values, [1.5, 0.5])


def test_unknown_unit_asks_for_a_scale(tmp_path):
    path = _write(tmp_path / "a.csv", "time,steer_speed [furlong/s]\n0.0,1\n1.0,2\n")
    with pytest.raises(
        ChannelError,
        match=r"a\.csv: column 'steer_speed \[furlong/s\]' is in 'furlong/s', which trfc cannot convert to rad/s .*give a scale in a channel map",
    ):
        read_csv(path)


def test_channel_map_columns_with_scale(tmp_path):
    path = _write(tmp_path / "a.csv", "zeit,EPS_Iq,LenkWinkelGeschw\n0,1,10\n0.5,2,20\n")
    channel_map = {
        "steer_current": ChannelSpec("steer_current", column="EPS_Iq"),
        "steer_speed": ChannelSpec("steer_speed", column="LenkWinkelGeschw", scale=0.5),
    }
    data = read_csv(path, channel_map=channel_map)
    assert_allclose(data.signals["steer_speed"].values, [5, 10])
    assert data.signals["steer_speed"].source == "LenkWinkelGeschw × 0.5"
    bad = {"steer_current": ChannelSpec("steer_current", column="Iq")}
    with pytest.raises(
        ChannelError,
        match=r"a\.csv: column 'Iq' \(channel-map entry steer_current\) is not in the file; columns there: EPS_Iq, LenkWinkelGeschw",
    ):
        read_csv(path, channel_map=bad)
    topic = {"steer_current": ChannelSpec("steer_current", topic="/eps/motor")}
    with pytest.raises(
        ChannelError,
        match=r"steer_current maps to topic '/eps/motor' \(channel-map entry steer_current\); a CSV needs column",
    ):
        read_csv(path, channel_map=topic)


def test_empty_cells_are_samples_not_taken(tmp_path):
    path = _write(
        tmp_path / "a.csv", "time,steer_current,wheel_speed\n0,1,\n0.001,,50\n0.002,3,\n0.003,,51\n"
    )
    data = read_csv(path)
    assert_allclose(data.signals["steer_current"].time_s, [0, 0.002])
    assert_allclose(data.signals["wheel_speed"].values, [50, 51])
    assert {s.name: s.count for s in data.sources} == {"steer_current": 2, "wheel_speed": 2}


@pytest.mark.parametrize(
    ("text", "error", "message"),
    [
        ("", LogFormatError, r"^a\.csv: the file is empty; export the measurement again$"),
        ("time,steer_speed\n", LogFormatError, r"^a\.csv: the table has a header but no rows$"),
        (
            "x,steer_speed\n0,1\n",
            LogFormatError,
            r"^a\.csv: no time column \(looked for time, time_s, t, timestamp, times, \.\.\.\); name it with --time-column \(columns there: x, steer_speed\)$",
        ),
        (
            "time,steer_speed\n0,1\n0.1,fast\n",
            ChannelError,
            r"^a\.csv: column 'steer_speed' has 'fast' in data row 2, not a number; fix the export or leave the cell empty$",
        ),
        (
            "time,steer_speed\n0,1\nnoon,2\n",
            LogFormatError,
            r"^a\.csv: time column 'time' has 'noon' in data row 2, not a number; every row needs a time$",
        ),
        (
            "time,steer_speed\n0,1\n,2\n",
            LogFormatError,
            r"^a\.csv: time column 'time' has an empty cell in data row 2, not a number",
        ),
        (
            "time,steer_speed\n0,1\n0.2,2\n0.1,3\n",
            LogFormatError,
            r"^a\.csv: time column 'time' goes backwards at data row 3 \(0\.1 s after 0\.2 s\); sort the rows by time$",
        ),
        (
            "time,steer_speed\n0,\n0.1,\n",
            ChannelError,
            r"^a\.csv: column 'steer_speed' \(steer_speed\) has no values, only empty cells$",
        ),
        (
            "time,speed,Speed [m/s]\n0,1,1\n",
            ChannelError,
            r"^a\.csv: speed found in two columns \('speed', 'Speed \[m/s\]'\); choose one with --channels$",
        ),
        (
            "time [h],speed\n0,1\n",
            LogFormatError,
            r"^a\.csv: time column 'time \[h\]' is in 'h'; give --time-unit",
        ),
    ],
)
def test_bad_tables(tmp_path, text, error, message):
    path = _write(tmp_path / "a.csv", text)
    with pytest.raises(error, match=message):
        read_csv(path)
    assert path.read_text() == text  # inputs are never modified


def test_missing_file_and_given_time_column(tmp_path):
    with pytest.raises(InputFileError, match=r"b\.csv: no such file"):
        read_csv(tmp_path / "b.csv")
    path = _write(tmp_path / "a.csv", "clock,speed\n0.0,1\n1.0,2\n")
    assert_allclose(read_csv(path, time_column="clock").signals["speed"].time_s, [0, 1])
    with pytest.raises(
        ChannelError, match=r"a\.csv: time column 'zeit' not found; columns there: clock, speed"
    ):
        read_csv(path, time_column="zeit")


def test_split_unit():
    assert split_unit("steer_speed [rad/s]") == ("steer_speed", "rad/s")
    assert split_unit("Speed (km/h)") == ("Speed", "km/h")
    assert split_unit("wheel_speed") == ("wheel_speed", None)


@settings(max_examples=40, deadline=None)
@given(
    values=st.lists(
        st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=2, max_size=50
    ),
    step=st.floats(min_value=1e-4, max_value=10.0),
)
def test_csv_round_trip_is_exact(tmp_path_factory, values, step):
    """Whatever pandas writes with 17 significant digits reads back bit for bit."""
    path = tmp_path_factory.mktemp("rt") / "rt.csv"
    times = np.arange(len(values)) * step
    pd.DataFrame({"time [s]": times, "wheel_current [A]": values}).to_csv(
        path, index=False, float_format="%.17g"
    )
    sig = read_csv(path).signals["wheel_current"]
    assert_array_equal(sig.values, np.array(values))
    assert_array_equal(sig.time_s, times)


def test_full_columns_share_one_read_only_time_array(tmp_path):
    # A column without empty cells takes the time column's array itself (a copy per signal
    # was a sixth of a 1 kHz log's memory per signal); one with gaps keeps its own times.
    path = _write(
        tmp_path / "a.csv",
        "time,steer_current,steer_speed,speed\n0.0,1,2,15\n0.01,3,4,\n0.02,5,6,15.5\n",
    )
    signals = read_csv(path).signals
    current, speed_col, vehicle = signals["steer_current"], signals["steer_speed"], signals["speed"]
    assert current.time_s is speed_col.time_s
    assert not current.time_s.flags.writeable  # shared: nobody may change it in place
    assert vehicle.time_s is not current.time_s
    assert_array_equal(vehicle.time_s, [0.0, 0.02])
    assert_array_equal(vehicle.values, [15, 15.5])
    assert_array_equal(speed_col.values, [2, 4, 6])
