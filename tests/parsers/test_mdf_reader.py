"""MDF4 files written in code with asammdf: channels by name, group and source qualifiers,
units from the file, each channel on its own raster, derived rates."""

import json

import numpy as np
import pytest
from asammdf import MDF, Signal
from trfc.cli.app import app
from trfc.errors import ChannelError, LogFormatError
from trfc.parsers.channels import load_channel_map
from trfc.parsers.registry import read_log
from typer.testing import CliRunner

from tests.parsers.can_logs import simulated

runner = CliRunner()


@pytest.fixture(scope="module")
def mf4(tmp_path_factory):
    path = tmp_path_factory.mktemp("mdf") / "drive.mf4"
    t_fast = np.arange(0, 2, 0.001)
    t_slow = np.arange(0, 2, 0.01)
    angle_deg = 30 * np.sin(2 * np.pi * 1.5 * t_fast)
    with MDF(version="4.10") as mdf:
        mdf.append(
            [
                Signal(angle_deg, t_fast, name="SteeringAngle", unit="deg"),
                Signal(2.0 * np.cos(t_fast), t_fast, name="EPS_Iq", unit="A"),
            ],
            acq_name="EPS",
        )
        mdf.append([Signal(54.0 + t_slow, t_slow, name="v", unit="km/h")], acq_name="ESP")
        mdf.append([Signal(36.0 + t_slow, t_slow, name="v", unit="km/h")], acq_name="GPS")
        mdf.save(path, overwrite=True)
    return path, t_fast, angle_deg


def _map(tmp_path, text):
    path = tmp_path / "map.toml"
    path.write_text("[channels]\n" + text)
    return load_channel_map(path)


def test_channels_units_and_rasters(mf4, tmp_path):
    path, _, _ = mf4
    channel_map = _map(
        tmp_path,
        'steer_current = { channel = "EPS_Iq" }\n'
        'speed = { channel = "v", source = "GPS" }\n'
        'steer_speed = { derive = "rate", of = { channel = "SteeringAngle" }, smoothing_s = 0.01 }\n',
    )
    data = read_log(path, channel_map=channel_map)
    assert data.format == "mdf"
    np.testing.assert_allclose(data.signals["speed"].values, (36.0 + np.arange(0, 2, 0.01)) / 3.6)
    assert data.signals["speed"].time_s.size == 200  # its own raster, not the 1 kHz one
    assert data.signals["steer_current"].time_s.size == 2000
    rate = data.signals["steer_speed"]
    truth = np.radians(30 * 2 * np.pi * 1.5 * np.cos(2 * np.pi * 1.5 * rate.time_s))
    # an 11-sample parabola window at 1 kHz passes 1.5 Hz with a gain error of ~2e-4; the
    # file stores float64, so that is all the error there is (edges included: mode "interp")
    np.testing.assert_allclose(rate.values, truth, atol=1e-3 * np.abs(truth).max())
    assert rate.source == "rate of SteeringAngle (Savitzky-Golay 0.01 s)"
    assert {s.name for s in data.sources} == {"EPS_Iq", "v", "SteeringAngle"}  # only mapped


def test_group_qualifier(mf4, tmp_path):
    path, _, _ = mf4
    data = read_log(path, channel_map=_map(tmp_path, 'speed = { channel = "v", group = 1 }\n'))
    assert data.signals["speed"].values[0] == pytest.approx(54.0 / 3.6)


def test_ambiguous_missing_and_unconvertible_channels(mf4, tmp_path):
    path, _, _ = mf4
    with pytest.raises(
        ChannelError,
        match=r"^drive\.mf4: channel 'v' \(map\.toml speed\) is in 2 groups \(group 1 \(ESP\); group 2 \(GPS\)\); add group = N or source = \"\.\.\.\" to the entry$",
    ):
        read_log(path, channel_map=_map(tmp_path, 'speed = { channel = "v" }\n'))
    with pytest.raises(
        ChannelError,
        match=r"^drive\.mf4: channel 'SteerAngle' \(map\.toml steer_speed\) is not in the file; close matches: SteeringAngle$",
    ):
        read_log(path, channel_map=_map(tmp_path, 'steer_speed = { channel = "SteerAngle" }\n'))
    with pytest.raises(
        ChannelError,
        match=r"drive\.mf4: SteeringAngle \(yaw_rate\) is in 'deg', which trfc cannot convert to rad/s",
    ):
        read_log(path, channel_map=_map(tmp_path, 'yaw_rate = { channel = "SteeringAngle" }\n'))


def test_inspect_lists_groups_with_channels_and_units(mf4):
    path, _, _ = mf4
    data = read_log(path)
    assert [s.name for s in data.sources] == ["group 0", "group 1", "group 2"]
    assert data.sources[0].fields == ("SteeringAngle [deg]", "EPS_Iq [A]")
    assert data.sources[1].rate_hz == pytest.approx(100.0)


def test_not_an_mdf_file(tmp_path):
    path = tmp_path / "fake.mf4"
    path.write_bytes(b"PK\x03\x04 not mdf")
    with pytest.raises(LogFormatError, match=r"^fake\.mf4: not an MDF file"):
        read_log(path)


def _write_drive_mf4(path, drive):
    """Each signal in its own group (its own raster), in the units a measurement system uses."""
    s = drive.signals
    groups = [
        ("EPS", [("EPS_Iq", s["steer_current"].time_s, s["steer_current"].values, "A")]),
        (
            "SAS",
            [
                (
                    "ColumnSpeed",
                    s["steer_speed"].time_s,
                    np.degrees(s["steer_speed"].values),
                    "deg/s",
                )
            ],
        ),
        ("IWM_I", [("WheelCurrent", s["wheel_current"].time_s, s["wheel_current"].values, "A")]),
        (
            "IWM_N",
            [
                (
                    "WheelSpeed",
                    s["wheel_speed"].time_s,
                    s["wheel_speed"].values * 60 / (2 * np.pi),
                    "rpm",
                )
            ],
        ),
        ("REF", [("mu", s["mu_ref"].time_s, s["mu_ref"].values, "")]),
    ]
    with MDF(version="4.10") as mdf:
        for acq, signals in groups:
            mdf.append([Signal(v, t, name=n, unit=u) for n, t, v, u in signals], acq_name=acq)
        mdf.save(path, overwrite=True)
    return path


DRIVE_MAP = """[channels]
steer_current = { channel = "EPS_Iq" }
steer_speed = { channel = "ColumnSpeed" }
wheel_current = { channel = "WheelCurrent" }
wheel_speed = { channel = "WheelSpeed" }
mu_ref = { channel = "mu" }
"""


def test_calibrate_and_analyze_mdf4_give_the_known_mu(tmp_path):
    (tmp_path / "map.toml").write_text(DRIVE_MAP)
    logs = {
        name: _write_drive_mf4(tmp_path / f"{name}.mf4", simulated(profile, duration, seed=3))
        for name, profile, duration in (
            ("snow", [(0.0, 0.2)], 8.0),
            ("cement", [(0.0, 0.8)], 8.0),
            ("paper", [(0.0, 0.8), (9.0, 0.2)], 18.0),
        )
    }
    cal, out, channels = tmp_path / "cal.json", tmp_path / "out", str(tmp_path / "map.toml")
    result = runner.invoke(
        app,
        [
            "calibrate",
            str(logs["snow"]),
            str(logs["cement"]),
            "--channels",
            channels,
            "-o",
            str(cal),
        ],
    )
    assert result.exit_code == 0, result.stderr  # μ from each file's mu_ref channel
    result = runner.invoke(
        app,
        [
            "analyze",
            str(logs["paper"]),
            "--channels",
            channels,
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
        # float64 channels: the same data as the MCAP/CSV test, so its tolerance (2 % noise)
        assert abs(seg["fused"]["mean"] - seg["mu_ref"]) < 0.02


def test_mdf_error_branches(mf4, tmp_path):
    path, _, _ = mf4
    with pytest.raises(
        ChannelError,
        match=r"^map\.toml speed: maps to a topic; an MDF4 file needs channel = \"\.\.\.\"",
    ):
        read_log(
            path,
            channel_map=_map(tmp_path, 'speed = { derive = "mean", of = [{ topic = "/v" }] }\n'),
        )
    with pytest.raises(
        ChannelError,
        match=r"^drive\.mf4: channel v \(group 0\) \(map\.toml speed\) is not there; 'v' is in group 1 \(ESP\); group 2 \(GPS\)$",
    ):
        read_log(path, channel_map=_map(tmp_path, 'speed = { channel = "v", group = 0 }\n'))
    with pytest.raises(
        ChannelError,
        match=r"^drive\.mf4: speed maps to message 'CCVS1', but the file has no CAN_DataFrame bus logging$",
    ):
        read_log(path, channel_map=_map(tmp_path, 'speed = { message = "CCVS1", signal = "V" }\n'))
    broken = tmp_path / "broken.mf4"
    broken.write_bytes(b"MDF     4.10    " + bytes(48))
    with pytest.raises(LogFormatError, match=r"^broken\.mf4: asammdf cannot open it: "):
        read_log(broken)
