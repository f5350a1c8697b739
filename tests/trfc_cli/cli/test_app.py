"""The `trfc` command: exit codes, exact error lines, help text, reproducible files."""

import subprocess
import sys

import pytest
from trfc.cli.app import app
from trfc.version import __version__
from typer.core import TyperGroup
from typer.main import get_command
from typer.testing import CliRunner

runner = CliRunner()


def test_version():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.stdout == f"trfc {__version__}\n"


def test_python_dash_m_runs_the_cli():
    done = subprocess.run(
        [sys.executable, "-m", "trfc", "--version"], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0
    assert done.stdout.strip() == f"trfc {__version__}"


def _commands():
    group = get_command(app)
    assert isinstance(group, TyperGroup)
    return group.commands


def test_every_command_and_option_has_help_text():
    commands = _commands()
    assert "simulate" in commands
    for name, command in commands.items():
        assert command.help, f"command {name} has no help text"
        for param in command.params:
            assert getattr(param, "help", None), f"{name}: {param.name} has no help text"


def test_help_lists_the_commands():
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    for name in _commands():
        assert name in result.stdout


@pytest.mark.parametrize(
    ("args", "suffix"),
    [
        (["--scenario", "paper"], ".mcap"),
        (["--scenario", "paper", "--encoding", "ros2"], ".mcap"),
        (["--scenario", "snow", "--duration", "4"], ".csv"),
    ],
)
def test_seed_gives_byte_identical_files(tmp_path, args, suffix):
    outputs = []
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        out = tmp_path / folder / f"log{suffix}"
        result = runner.invoke(app, ["simulate", *args, "--seed", "9", str(out)])
        assert result.exit_code == 0, result.stderr
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]
    other = tmp_path / f"other{suffix}"
    assert runner.invoke(app, ["simulate", *args, "--seed", "10", str(other)]).exit_code == 0
    assert other.read_bytes() != outputs[0]


def test_simulate_prints_the_truth(tmp_path):
    result = runner.invoke(app, ["simulate", "--scenario", "paper", str(tmp_path / "p.mcap")])
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0] == f"wrote {tmp_path / 'p.mcap'}"
    assert lines[-2].split() == ["0.0-", "9.0", "s", "0.80", "2.002", "0.683", "21.355", "0.112"]
    assert lines[-1].split() == ["9.0-", "18.0", "s", "0.20", "1.001", "1.367", "10.680", "0.224"]


def test_simulate_realistic_names_its_effects(tmp_path):
    out = tmp_path / "r.mcap"
    result = runner.invoke(
        app, ["simulate", "--mu", "0.8", "--duration", "4", "--drive", "realistic", str(out)]
    )
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "(speed profile)" in lines[1]
    assert lines[2] == "  effects: speed-ramp, driver-torque, curves, eps, roughness, sensors"
    one = runner.invoke(
        app,
        [
            "simulate",
            "--mu",
            "0.8",
            "--duration",
            "4",
            "--effect",
            "roughness",
            str(tmp_path / "o.mcap"),
        ],
    )
    assert one.exit_code == 0
    assert "  effects: roughness" in one.stdout.splitlines()


@pytest.mark.parametrize(
    ("args", "code", "line"),
    [
        (
            ["x.mcap"],
            2,
            "trfc: error: give a friction profile: --scenario NAME or --mu MU [--mu MU@T]",
        ),
        (
            ["--mu", "fast", "x.mcap"],
            2,
            "trfc: error: --mu 'fast': expected MU or MU@START_S, e.g. 0.8 or 0.2@9",
        ),
        (
            ["--mu", "0.2@3", "x.mcap"],
            2,
            "trfc: error: --mu: the profile needs a step at 0 s (a value without @START_S)",
        ),
        (["--mu", "3", "x.mcap"], 2, "trfc: error: --mu '3': μ must be in (0, 2]"),
        (
            ["--mu", "0.5", "--effect", "rain", "x.mcap"],
            2,
            (
                "trfc: error: unknown effect 'rain'; use one of speed-ramp, driver-torque, "
                "curves, eps, roughness, sensors"
            ),
        ),
        (
            ["--mu", "0.5", "x.bag"],
            2,
            "trfc: error: x.bag: unknown output type '.bag'; use .mcap or .csv",
        ),
        (
            ["--mu", "0.5", "--vehicle", "tractor", "x.mcap"],
            1,
            (
                "trfc: error: unknown vehicle 'tractor': use a preset (paper, light-damping, "
                "suv) or a .toml file"
            ),
        ),
        (
            ["--mu", "0.5", "--speed", "0", "x.mcap"],
            1,
            "trfc: error: vehicle speed 0.0 m/s must be positive: both tire models divide by vx",
        ),
    ],
)
def test_bad_input_gives_one_line_and_exit_code(tmp_path, monkeypatch, args, code, line):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["simulate", *args])
    assert result.exit_code == code
    assert result.stderr == line + "\n"
    assert result.stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_unstable_vehicle_file_is_refused(tmp_path):
    vehicle = tmp_path / "table1-misread.toml"
    vehicle.write_text("[steering]\nbd = 0.03  # Table 1's value taken as N m s/rad\n")
    out = tmp_path / "x.mcap"
    result = runner.invoke(
        app, ["simulate", "--scenario", "paper", "--vehicle", str(vehicle), str(out)]
    )
    assert result.exit_code == 1
    assert result.stderr.startswith(
        "trfc: error: steering model unstable at μ = 0.8, vx = 15 m/s: the tire relaxation needs "
        "Bd·(Jd + τ·Bd) > τ·Jd·kα/Gs²"
    )
    assert result.stderr.count("\n") == 1
    assert not out.exists()


def test_existing_output_is_not_overwritten(tmp_path):
    out = tmp_path / "x.mcap"
    out.write_text("keep me")
    result = runner.invoke(app, ["simulate", "--mu", "0.5", "--duration", "1", str(out)])
    assert result.exit_code == 1
    assert result.stderr == (
        f"trfc: error: {out} exists; pass --force to replace it or choose another name\n"
    )
    assert out.read_text() == "keep me"
