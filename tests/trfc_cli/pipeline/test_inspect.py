"""`trfc inspect` on simulated and on ROS 2 logs, and its error lines."""

import pytest
from trfc.cli.app import app
from trfc.parsers.signals import CANONICAL_SIGNALS
from typer.testing import CliRunner

from tests.parsers.logs import write_ros2_mcap
from tests.parsers.test_mcap_select import write_bag

runner = CliRunner()


@pytest.mark.parametrize("name", ["sim.mcap", "sim.csv"])
def test_inspect_lists_every_simulated_signal(tmp_path, name):
    log = tmp_path / name
    assert (
        runner.invoke(
            app, ["simulate", "--scenario", "paper", "--duration", "3", str(log)]
        ).exit_code
        == 0
    )
    result = runner.invoke(app, ["inspect", str(log)])
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith(f"{name}: {name[-4:].upper().strip('.')}, ")
    found = [line for line in lines if "←" in line]
    curve_only = {"lateral_acceleration", "steering_angle"}  # realistic drives log them
    assert [line.split()[0] for line in found] == [
        n for n in CANONICAL_SIGNALS if n not in curve_only
    ]
    if name.endswith(".mcap"):
        assert "  steer_speed    [rad/s]  ← /eps/steer_speed data  (749 samples)" in lines
        (wheel,) = [line for line in lines if line.startswith("  /wheel_fl/wheel_speed ")]
        count, rate = wheel.split()[3:5]
        assert count == "2999"
        assert float(rate) == pytest.approx(1000.0, rel=0.01)  # median of jittered intervals


def test_inspect_ros2_log_with_a_channel_map(tmp_path):
    log = tmp_path / "ros2.mcap"
    write_ros2_mcap(log, n=100)
    channel_map = tmp_path / "map.toml"
    channel_map.write_text(
        "[channels]\n"
        'steer_current = { topic = "/eps/motor", field = "current_q" }\n'
        'steer_speed = { topic = "/eps/column", field = "velocity[0]", scale = 0.0174533 }\n'
    )
    result = runner.invoke(app, ["inspect", str(log), "--channels", str(channel_map)])
    assert result.exit_code == 0, result.stderr
    assert "  steer_current  [A]      ← /eps/motor current_q  (100 samples)" in result.stdout
    assert (
        "  steer_speed    [rad/s]  ← /eps/column velocity[0] × 0.0174533  (100 samples)"
        in result.stdout
    )
    assert "  wheel_speed    [rad/s]  not found (longitudinal μ)" in result.stdout
    assert "sensor_msgs/msg/JointState (cdr)" in result.stdout


@pytest.mark.parametrize(
    ("files", "args", "line"),
    [
        ({}, ["nope.mcap"], "trfc: error: nope.mcap: no such file"),
        (
            {"log.bag": b"x"},
            ["log.bag"],
            "trfc: error: log.bag: trfc reads .asc, .blf, .csv, .log, .mcap, .mdf, .mf4, .trc, .tsv, .txt logs, not '.bag'",
        ),
        (
            {"e.mcap": b""},
            ["e.mcap"],
            "trfc: error: e.mcap: the file is empty (0 bytes); record the drive again",
        ),
        (
            {"m.toml": b"[channels\n", "x.csv": b"time,speed\n0.0,1\n"},
            ["x.csv", "--channels", "m.toml"],
            "trfc: error: m.toml: not valid TOML: Expected ']' at the end of a table declaration (at line 1, column 10)",
        ),
    ],
)
def test_inspect_errors_are_one_line(tmp_path, monkeypatch, files, args, line):
    monkeypatch.chdir(tmp_path)
    for name, content in files.items():
        (tmp_path / name).write_bytes(content)
    result = runner.invoke(app, ["inspect", *args])
    assert result.exit_code == 1
    assert result.stderr == line + "\n"


def test_truncated_log_warns_on_stderr(tmp_path):
    log = tmp_path / "sim.mcap"
    runner.invoke(app, ["simulate", "--scenario", "paper", str(log)])
    raw = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: int(len(raw) * 0.7)])
    result = runner.invoke(app, ["inspect", str(cut)])
    assert result.exit_code == 0
    assert result.stderr.startswith(
        "trfc: warning: cut.mcap: the file is cut off or garbled after byte "
    )
    assert result.stderr.count("\n") == 1


def test_a_topic_not_read_says_so_instead_of_gaps(tmp_path):
    # a bag read in part: the camera's chunks are skipped, so it has a count and no intervals
    log = tmp_path / "bag.mcap"
    write_bag(log)
    result = runner.invoke(app, ["inspect", str(log)])
    assert result.exit_code == 0, result.stderr
    (camera,) = [line for line in result.stdout.splitlines() if "/camera/image" in line]
    assert camera.endswith("  not read"), camera
    assert "nan" not in result.stdout
    (speed,) = [
        line for line in result.stdout.splitlines() if line.startswith("  /eps/steer_speed")
    ]
    assert speed.endswith("0 (0.0100)"), speed  # read: 100 Hz without a gap
