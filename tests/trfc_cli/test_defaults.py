"""One source of truth: the library's settings and the command's options share trfc.defaults."""

import pytest
from trfc import defaults
from trfc.cli.app import app
from trfc.friction.fusion import FusionSettings
from trfc.simulation.simulate import SensorSettings, SimulationSettings
from typer.main import get_command
from typer.testing import CliRunner


def test_library_settings_default_to_trfc_defaults():
    fusion = FusionSettings()
    assert (fusion.method, fusion.tau0_s, fusion.restart_s) == (
        defaults.DEFAULT_FUSION,
        defaults.TAU0_S,
        defaults.LATERAL_RESTART_S,
    )
    sensors = SensorSettings()
    assert (
        sensors.steer_rate_hz,
        sensors.wheel_rate_hz,
        sensors.vehicle_rate_hz,
        sensors.jitter,
        sensors.output_noise,
        sensors.current_noise,
    ) == (
        defaults.STEER_RATE_HZ,
        defaults.WHEEL_RATE_HZ,
        defaults.VEHICLE_RATE_HZ,
        defaults.JITTER,
        defaults.OUTPUT_NOISE,
        defaults.CURRENT_NOISE,
    )
    assert SimulationSettings(profile=(), duration_s=1.0).speed_mps == defaults.SPEED_MPS


@pytest.mark.parametrize(
    ("command", "option", "value"),
    [
        ("analyze", "method", defaults.DEFAULT_METHOD),
        ("analyze", "methods", ",".join(defaults.DEFAULT_METHODS)),
        ("analyze", "fusion", defaults.DEFAULT_FUSION),
        ("analyze", "tau0", defaults.TAU0_S),
        ("analyze", "lateral_restart", defaults.LATERAL_RESTART_S),
        ("calibrate", "method", defaults.DEFAULT_METHOD),
        ("simulate", "noise", defaults.OUTPUT_NOISE),
        ("simulate", "current_noise", defaults.CURRENT_NOISE),
        ("simulate", "steer_rate", defaults.STEER_RATE_HZ),
        ("simulate", "wheel_rate", defaults.WHEEL_RATE_HZ),
        ("simulate", "jitter", defaults.JITTER),
        ("simulate", "vehicle", defaults.VEHICLE),
        ("simulate", "encoding", defaults.ENCODINGS[0]),
        ("view", "host", defaults.HOST),
        ("view", "port", defaults.PORT),
    ],
)
def test_command_options_default_to_trfc_defaults(command, option, value):
    params = {p.name: p for p in get_command(app).commands[command].params}
    assert params[option].default == value


def test_help_shows_the_choices_and_defaults():
    result = CliRunner().invoke(app, ["analyze", "--help"], env={"COLUMNS": "200"})
    assert "[ct|arx|spectral|rls]" in result.stdout
    assert "default: 0.5" in result.stdout and "default: 0.6" in result.stdout


def test_unknown_choice_is_refused_with_the_choices():
    result = CliRunner().invoke(app, ["analyze", "x.mcap", "--method", "fft"])
    assert result.exit_code == 2
    assert "'fft' is not one of ct, arx, spectral, rls" in result.stderr
