"""CAN logs in four formats, written with python-can, decoded with a DBC made in code."""

import json

import can
import numpy as np
import pytest
from cantools.database.can import Database, Message, Signal
from trfc.cli.app import app
from trfc.errors import ChannelError, LogFormatError
from trfc.parsers.blf import parse_blf
from trfc.parsers.can_frames import _python_can
from trfc.parsers.candump import parse_candump
from trfc.parsers.channels import load_channel_map
from trfc.parsers.registry import read_log
from typer.testing import CliRunner

from tests.parsers.can_logs import (
    MAP,
    UNKNOWN_ID,
    _signal,
    drive_messages,
    simulated,
    write_can_log,
    write_dbc,
)

runner = CliRunner()
FORMATS = [".log", ".asc", ".blf", ".trc"]


@pytest.fixture(scope="module")
def drive_logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("can")
    write_dbc(folder / "vehicle.dbc")
    (folder / "map.toml").write_text(MAP.format(dbc="vehicle.dbc"))
    drive = simulated([(0.0, 0.8)], 4.0, seed=1)
    messages = drive_messages(drive)
    logs = {fmt: write_can_log(folder / f"drive{fmt}", messages) for fmt in FORMATS}
    return folder, drive, logs


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_gives_the_simulated_signals(drive_logs, fmt):
    folder, drive, logs = drive_logs
    data = read_log(logs[fmt], channel_map=load_channel_map(folder / "map.toml"))
    assert data.format == "can"
    # the epoch of the first frame (ASC files state times from the start of the measurement)
    assert abs(data.start_time_ns - 1_700_000_000 * 10**9) < 10**7 or fmt == ".asc"
    # resolution of the DBC signals: half a step of each scale, in SI units
    steps = {
        "steer_current": 0.0005,
        "steer_speed": np.radians(0.02),
        "wheel_current": 0.01,
        "wheel_speed": 1e-4,
        "speed": 0.01 / 3.6,
        "mu_ref": 0.001,
    }
    for name, step in steps.items():
        got, want = data.signals[name], drive.signals[name]
        assert got.values.size == want.values.size, name
        np.testing.assert_allclose(got.values, want.values, atol=step / 2 + 1e-9, err_msg=name)
        # timestamps: microseconds in every format, from the first frame of the log; a
        # message carries its signals at the times of its first one
        clock = {"wheel_speed": "wheel_current", "speed": "mu_ref"}.get(name, name)
        offset = drive.signals[clock].time_s - got.time_s
        assert np.ptp(offset) < 2e-6, name
    assert data.signals["steer_speed"].source == "EPS_COLUMN.ColumnSpeed"
    n_unknown = drive.signals["mu_ref"].values.size
    assert data.warnings == (
        f"drive{fmt}: {n_unknown} frames of 1 identifiers the DBC files do not know: 0x{UNKNOWN_ID:03X}",
    )
    assert {s.name for s in data.sources} == {
        "EPS_CURRENT",
        "EPS_COLUMN",
        "WHEEL_MOTOR",
        "REFERENCE",
        "0x7F0",
    }


def test_bulk_candump_parser_equals_python_can(tmp_path):
    rng = np.random.default_rng(4)
    path = tmp_path / "mixed.log"
    with can.Logger(path) as writer:
        for k in range(600):
            fd = k % 5 == 0
            n = 12 if fd else int(rng.integers(0, 9))
            extended = k % 3 == 0
            writer.on_message_received(
                can.Message(
                    timestamp=1.7e9 + k * 1e-3,
                    arbitration_id=int(rng.integers(0, 1 << 29 if extended else 0x800)),
                    is_extended_id=extended,
                    is_fd=fd,
                    data=rng.integers(0, 256, n, dtype=np.uint8).tobytes(),
                    channel=f"vcan{k % 3}",
                )
            )
    bulk = parse_candump(path.read_bytes())
    assert bulk is not None
    reference = _python_can(path, one_based=False)
    for field in ("time_s", "arbitration_id", "extended", "bus", "length", "data", "fd"):
        np.testing.assert_array_equal(
            getattr(bulk, field), getattr(reference, field), err_msg=field
        )


def test_remote_frames_fall_back_to_python_can(tmp_path):
    path = tmp_path / "remote.log"
    path.write_text("(1.000000) can0 123#R\n(1.001000) can0 123#0102\n")
    assert parse_candump(path.read_bytes()) is None
    frames = _python_can(path, one_based=False)
    assert frames.count == 1 and frames.skipped == 1


def test_derived_rate_and_mean_from_a_can_log(drive_logs, tmp_path):
    folder, drive, logs = drive_logs
    path = tmp_path / "derived.toml"
    path.write_text(
        f'[dbc]\nfiles = ["{folder / "vehicle.dbc"}"]\n[channels]\n'
        'wheel_speed = { derive = "mean", of = [{ message = "WHEEL_MOTOR", signal = "WheelRpm" }, '
        '{ message = "WHEEL_MOTOR", signal = "WheelRpm", unit = "rpm" }] }\n'
    )
    data = read_log(logs[".log"], channel_map=load_channel_map(path))
    np.testing.assert_allclose(
        data.signals["wheel_speed"].values, drive.signals["wheel_speed"].values, atol=1e-4
    )
    assert data.signals["wheel_speed"].source.startswith("mean of WHEEL_MOTOR.WheelRpm, ")


def _map(tmp_path, folder, entry):
    path = tmp_path / "m.toml"
    path.write_text(f'[dbc]\nfiles = ["{folder / "vehicle.dbc"}"]\n[channels]\n{entry}\n')
    return load_channel_map(path)


def test_errors_name_the_file_and_entry(drive_logs, tmp_path):
    folder, _, logs = drive_logs
    bad_signal = _map(
        tmp_path, folder, 'steer_current = { message = "EPS_CURRENT", signal = "Current" }'
    )
    with pytest.raises(
        ChannelError,
        match=r"^m\.toml steer_current: message 'EPS_CURRENT' in vehicle\.dbc has no signal 'Current'",
    ):
        read_log(logs[".log"], channel_map=bad_signal)
    bad_bus = _map(tmp_path, folder, 'mu_ref = { message = "REFERENCE", signal = "Mu", bus = 5 }')
    with pytest.raises(
        ChannelError,
        match=r"^drive\.log: message 'REFERENCE' \(m\.toml mu_ref\) is not on bus 5; it is on bus 2$",
    ):
        read_log(logs[".log"], channel_map=bad_bus)
    with pytest.raises(ChannelError, match=r"no DBC file is given; pass --dbc FILE"):
        read_log(
            logs[".log"],
            channel_map={
                "mu_ref": _map(
                    tmp_path, folder, 'mu_ref = { message = "REFERENCE", signal = "Mu" }'
                )["mu_ref"].__class__("mu_ref", message="REFERENCE", signal="Mu")
            },
        )


def test_a_log_with_none_of_the_mapped_frames(tmp_path):
    write_dbc(tmp_path / "vehicle.dbc")
    log = tmp_path / "other.log"
    log.write_text("(1.000000) can0 555#0102030405060708\n(1.010000) can0 555#0102030405060708\n")
    channel_map = _map(
        tmp_path, tmp_path, 'steer_current = { message = "EPS_CURRENT", signal = "MotorCurrent" }'
    )
    with pytest.raises(
        LogFormatError,
        match=r"^other\.log: none of the mapped messages \(EPS_CURRENT\) is in the log; messages there: none the DBC files know$",
    ):
        read_log(log, channel_map=channel_map)


def test_cli_inspect_counts_unknown_frames_and_suggests_a_map(drive_logs, tmp_path):
    folder, _, logs = drive_logs
    dbc = str(folder / "vehicle.dbc")
    result = runner.invoke(app, ["inspect", str(logs[".blf"]), "--dbc", dbc])
    assert result.exit_code == 0, result.stderr
    assert "frames of 1 identifiers the DBC files do not know: 0x7F0" in result.stderr
    assert "WHEEL_MOTOR  CAN 0x18FF1001, 8 B, bus 1" in result.stdout
    assert "WheelCurrent [A], WheelRpm [rpm]" in result.stdout
    result = runner.invoke(app, ["inspect", str(logs[".blf"]), "--dbc", dbc, "--suggest-map"])
    assert result.exit_code == 0, result.stderr
    draft = tmp_path / "draft.toml"
    draft.write_text(result.stdout)
    suggested = load_channel_map(draft)
    assert suggested["speed"].message == "REFERENCE" and suggested["speed"].signal == "VehSpeed"
    assert suggested["steer_current"].signal == "MotorCurrent"
    assert suggested["wheel_speed"].signal == "WheelRpm"
    assert read_log(logs[".blf"], channel_map=suggested).signals.keys() == suggested.keys()


def test_calibrate_and_analyze_a_candump_log_give_the_known_mu(tmp_path):
    write_dbc(tmp_path / "vehicle.dbc")
    (tmp_path / "map.toml").write_text(MAP.format(dbc="vehicle.dbc"))
    logs = {}
    for name, profile, duration in (
        ("snow", [(0.0, 0.2)], 8.0),
        ("cement", [(0.0, 0.8)], 8.0),
        ("paper", [(0.0, 0.8), (9.0, 0.2)], 18.0),
    ):
        logs[name] = write_can_log(
            tmp_path / f"{name}.log", drive_messages(simulated(profile, duration, seed=2))
        )
    cal = tmp_path / "cal.json"
    result = runner.invoke(
        app,
        [
            "calibrate",
            f"{logs['snow']}:0.2",
            f"{logs['cement']}:0.8",
            "--channels",
            str(tmp_path / "map.toml"),
            "-o",
            str(cal),
        ],
    )
    assert result.exit_code == 0, result.stderr
    out = tmp_path / "out"
    result = runner.invoke(
        app,
        [
            "analyze",
            str(logs["paper"]),
            "--channels",
            str(tmp_path / "map.toml"),
            "--calibration",
            str(cal),
            "-o",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.stderr
    segments = json.loads((out / "summary.json").read_text())["segments"]
    assert [s["mu_ref"] for s in segments] == [0.8, 0.2]
    for seg in segments:
        # as the MCAP/CSV test (2 % noise, same vehicle): the DBC's quantisation adds < 0.1 %
        assert abs(seg["fused"]["mean"] - seg["mu_ref"]) < 0.02


def test_can_fd_extended_frames_in_blf_and_asc(tmp_path):
    fd_message = Message(
        0x1F000001,
        "FD_MOTOR",
        32,
        [_signal("Torque", 200, 16, 0.01, unit="A")],
        is_extended_frame=True,
        is_fd=True,
    )
    (tmp_path / "fd.dbc").write_text(Database(messages=[fd_message]).as_dbc_string())
    values = np.round(np.linspace(-5, 5, 40), 2)
    messages = [
        can.Message(
            timestamp=10 + k * 0.01,
            arbitration_id=0x1F000001,
            is_extended_id=True,
            is_fd=True,
            data=fd_message.encode({"Torque": v}),
            channel=0,
        )
        for k, v in enumerate(values)
    ]
    for suffix in (".blf", ".asc", ".log"):
        path = tmp_path / f"fd{suffix}"
        with can.Logger(path) as writer:
            for m in messages:
                writer.on_message_received(m)
        channel_map = load_channel_map_from(
            tmp_path, 'steer_current = { message = "FD_MOTOR", signal = "Torque" }', "fd.dbc"
        )
        data = read_log(path, channel_map=channel_map)
        np.testing.assert_allclose(
            data.signals["steer_current"].values, values, atol=1e-9, err_msg=suffix
        )
        assert data.sources[0].kind.startswith("CAN FD 0x1F000001, 32 B")


def load_channel_map_from(tmp_path, entry, dbc):
    path = tmp_path / "fd.toml"
    path.write_text(f'[dbc]\nfiles = ["{dbc}"]\n[channels]\n{entry}\n')
    return load_channel_map(path)


def test_suggest_map_for_a_csv(tmp_path):
    t = np.arange(0, 1, 0.01)
    csv = tmp_path / "export.csv"
    csv.write_text(
        "time [s],EPS_MotorCurrent [A],SteeringWheelAngle [deg],VehicleSpeed [km/h]\n"
        + "\n".join(f"{x:.2f},{np.sin(x):.4f},{10 * np.cos(x):.4f},{50 + x:.3f}" for x in t)
    )
    result = runner.invoke(app, ["inspect", str(csv), "--suggest-map"])
    assert result.exit_code == 0, result.stderr
    draft = tmp_path / "draft.toml"
    draft.write_text(result.stdout)
    suggested = load_channel_map(draft)
    assert suggested["steer_current"].column == "EPS_MotorCurrent [A]"
    assert suggested["steer_speed"].derive == "rate"
    assert suggested["speed"].column == "VehicleSpeed [km/h]"
    assert (
        "# steer_speed [rad/s]: rate of SteeringWheelAngle: name has 'steer' and 'angle' (an angle), unit deg"
        in result.stdout
    )
    data = read_log(csv, channel_map=suggested)
    assert set(data.signals) == {"steer_current", "steer_speed", "speed"}
    assert data.signals["speed"].values[0] == pytest.approx(50 / 3.6)  # scale from [km/h]
    np.testing.assert_allclose(  # rate of 10 cos(t) deg, in rad/s (100 Hz, 5-sample window)
        data.signals["steer_speed"].values[5:-5],
        np.radians(-10 * np.sin(data.signals["steer_speed"].time_s[5:-5])),
        atol=2e-3,
    )


def test_lines_of_one_length_in_other_layouts_take_the_general_pass(tmp_path):
    path = tmp_path / "layouts.log"
    path.write_text(
        "(1.000000) can0 123#0102030405060708\n"
        "(1.001000) can10 12#0102030405060708\n"  # same length, fields elsewhere
        "(10.00200) can0 1A5#0102030405060708 R\n"
        "(1.004000) can2 18FEF100##1AABBCCDDEEFF0011\n"
    )
    bulk = parse_candump(path.read_bytes())
    assert bulk is not None
    reference = _python_can(path, one_based=False)
    for field in ("time_s", "arbitration_id", "extended", "bus", "length", "data", "fd"):
        np.testing.assert_array_equal(
            getattr(bulk, field), getattr(reference, field), err_msg=field
        )
    assert bulk.bus.tolist() == [0, 10, 0, 2]


def _random_messages(n, *, seed, fd_every=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        extended = k % 3 == 0
        fd = bool(fd_every) and k % fd_every == 0
        out.append(
            can.Message(
                timestamp=1.7e9 + k * 1e-3 + rng.uniform(0, 1e-4),
                arbitration_id=int(rng.integers(0, 1 << 29 if extended else 0x800)),
                is_extended_id=extended,
                is_fd=fd,
                is_remote_frame=not fd and k % 97 == 0,
                data=b""
                if not fd and k % 97 == 0
                else rng.integers(
                    0, 256, 12 if fd else int(rng.integers(0, 9)), dtype=np.uint8
                ).tobytes(),
                channel=k % 3,
            )
        )
    return out


def test_bulk_blf_reader_equals_python_can(tmp_path):
    path = tmp_path / "classic.blf"
    with can.Logger(path) as writer:  # zlib containers; objects span container boundaries
        for m in _random_messages(20_000, seed=6):
            writer.on_message_received(m)
    bulk = parse_blf(path.read_bytes())
    assert bulk is not None
    reference = _python_can(path, one_based=True)
    for field in ("time_s", "arbitration_id", "extended", "bus", "length", "data", "fd"):
        np.testing.assert_array_equal(
            getattr(bulk, field), getattr(reference, field), err_msg=field
        )
    assert bulk.skipped == reference.skipped == 207  # remote frames, counted, not decoded


def test_blf_with_can_fd_goes_through_python_can(tmp_path):
    path = tmp_path / "fd.blf"
    with can.Logger(path) as writer:
        for m in _random_messages(50, seed=7, fd_every=5):
            writer.on_message_received(m)
    assert parse_blf(path.read_bytes()) is None
    assert parse_blf(b"not a blf") is None


def test_more_error_branches(drive_logs, tmp_path):
    folder, _, logs = drive_logs
    topic = _map(tmp_path, folder, 'speed = { derive = "mean", of = [{ topic = "/v" }] }')
    with pytest.raises(
        ChannelError,
        match=r"^m\.toml speed: maps to a topic; a CAN log needs message = \"\.\.\.\", signal = \"\.\.\.\"",
    ):
        read_log(logs[".log"], channel_map=topic)
    partly = _map(
        tmp_path,
        folder,
        'speed = { message = "REFERENCE", signal = "VehSpeed" }\n'
        'steer_current = { message = "EPS_CURRENT", signal = "MotorCurrent" }',
    )
    only_reference = tmp_path / "reference.log"
    only_reference.write_text(
        "(1.000000) can2 300#0100020000000000\n(1.010000) can2 300#0100020000000000\n"
    )
    with pytest.raises(
        ChannelError,
        match=r"^reference\.log: message 'EPS_CURRENT' \(m\.toml steer_current\) has no frames in the log; messages there: REFERENCE$",
    ):
        read_log(only_reference, channel_map=partly)
    empty = tmp_path / "empty.log"
    empty.write_text("(1.000000) can0 123#R\n")
    with pytest.raises(
        LogFormatError,
        match=r"^empty\.log: no CAN data frames in the file \(1 remote or error frames\)$",
    ):
        read_log(empty)
    garbled = tmp_path / "garbled.log"
    garbled.write_text("this is not a candump line\n")
    with pytest.raises(LogFormatError, match=r"^garbled\.log: python-can cannot read it: "):
        read_log(garbled)


def test_multiplexer_that_never_selects_the_signal(tmp_path):
    mux = Message(
        0x200,
        "MUXED",
        8,
        [
            Signal("Page", 0, 8, is_multiplexer=True),
            Signal("Value", 8, 16, multiplexer_ids=[1], multiplexer_signal="Page"),
        ],
        strict=False,
    )
    (tmp_path / "mux.dbc").write_text(Database(messages=[mux]).as_dbc_string())
    log = tmp_path / "mux.log"
    log.write_text("(1.000000) can0 200#0005000000000000\n(1.010000) can0 200#0006000000000000\n")
    channel_map = load_channel_map_from(
        tmp_path, 'mu_ref = { message = "MUXED", signal = "Value" }', "mux.dbc"
    )
    with pytest.raises(
        ChannelError,
        match=r"^mux\.log: no frame of 'MUXED' carries 'Value' \(fd\.toml mu_ref\): the frames are too short or the multiplexer never selects it$",
    ):
        read_log(log, channel_map=channel_map)
