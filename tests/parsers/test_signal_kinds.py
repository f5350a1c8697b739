"""Channel-map entries for MDF4 channels, DBC signals and derived channels; derived values."""

import numpy as np
import pytest
from trfc.errors import ChannelError, UsageError
from trfc.parsers import dbc as dbc_module
from trfc.parsers.channels import load_channel_map
from trfc.parsers.derive import rate
from trfc.parsers.registry import read_log


def _load(tmp_path, text):
    path = tmp_path / "map.toml"
    path.write_text(text)
    return load_channel_map(path)


def test_entries_of_every_kind(tmp_path):
    m = _load(
        tmp_path,
        '[dbc]\nfiles = ["a.dbc", "sub/b.dbc"]\n[channels]\n'
        'steer_current = { message = "EPS", signal = "Iq", bus = 1, scale = 0.01 }\n'
        'speed = { channel = "v", group = 3, unit = "km/h" }\n'
        'steer_speed = { derive = "rate", of = { topic = "/sas", field = "angle", unit = "deg" } }\n'
        'wheel_speed = { derive = "mean", of = [{ column = "fl" }, { column = "fr" }], scale = 0.5 }\n',
    )
    assert m["steer_current"].dbc == (tmp_path / "a.dbc", tmp_path / "sub" / "b.dbc")
    assert m["steer_current"].describe() == "EPS.Iq bus 1 × 0.01"
    assert m["steer_current"].file_unit is False  # scale alone is the whole factor
    assert m["speed"].describe() == "v (group 3)" and m["speed"].file_unit
    assert m["steer_speed"].smoothing_s == 0.02
    assert m["steer_speed"].describe() == "rate of /sas angle (Savitzky-Golay 0.02 s)"
    assert m["wheel_speed"].describe() == "mean of fl, fr × 0.5"


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        (
            'steer_torq = { message = "A", signal = "B" }',
            r"'steer_torq' is not a canonical signal",
        ),
        (
            'speed = { derive = "integral", of = { column = "a" } }',
            r"speed\.derive = 'integral'; use one of rate, mean$",
        ),
        (
            'speed = { derive = "mean", of = { column = "a" }, window = 2 }',
            r"speed has unknown key 'window'; a derived channel has derive, of, smoothing_s, scale$",
        ),
        ('speed = { derive = "mean", of = 3 }', r"speed\.of must be a source table like"),
        (
            'speed = { derive = "rate", of = [{ column = "a" }, { column = "b" }] }',
            r"speed: a rate is of one source, not 2$",
        ),
        (
            'speed = { derive = "mean", of = [{ column = "a" }], smoothing_s = 0.1 }',
            r"speed: smoothing_s applies to derive = 'rate'$",
        ),
        (
            'speed = { derive = "rate", of = { column = "a" }, smoothing_s = -1 }',
            r"speed\.smoothing_s = -1 must be positive$",
        ),
        (
            'speed = { derive = "rate", of = { column = "a", channel = "b" } }',
            r"speed\.of\[0\] needs one of message \(CAN, with signal\), channel \(MDF4\), topic \(MCAP\) or column \(CSV\)$",
        ),
        (
            'speed = { channel = "v", bus = 1 }',
            r"speed has unknown key 'bus'; with channel the keys are channel, group, scale, source, unit$",
        ),
        ('speed = { message = "VEH" }', r"speed names message 'VEH' but no signal$"),
        ('speed = { message = 5, signal = "v" }', r"speed\.message = 5 must be a string$"),
        (
            'speed = { message = "A", signal = "v", bus = -1 }',
            r"speed\.bus = -1 must be a whole number ≥ 0$",
        ),
        ('speed = { channel = "v", scale = 0 }', r"speed\.scale must not be 0$"),
        ('speed = { channel = "v", scale = "x" }', r"speed\.scale = 'x' must be a finite number$"),
    ],
)
def test_bad_entries(tmp_path, entry, message):
    with pytest.raises(ChannelError, match=r"^map\.toml: " + message.removeprefix("^")):
        _load(tmp_path, f"[channels]\n{entry}\n")


def test_bad_dbc_table(tmp_path):
    with pytest.raises(
        ChannelError, match=r'^map\.toml: \[dbc\] must hold files = \["vehicle\.dbc", \.\.\.\]'
    ):
        _load(tmp_path, '[dbc]\nfiles = "a.dbc"\n[channels]\nspeed = { channel = "v" }\n')


def test_rate_of_a_sampled_sine_and_its_errors():
    t = np.arange(0, 2, 0.004)  # 250 Hz
    angle = 0.3 * np.sin(2 * np.pi * 2.0 * t)
    grid, speed = rate((t, angle), smoothing_s=0.02, what="x")
    truth = 0.3 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * grid)
    # 5-sample parabola at 250 Hz, f · window = 0.04: inside, the gain error is (π f w)²/… ≈
    # 0.2 % of the amplitude; the first and last samples come from an edge fit (≈ 0.4 %)
    np.testing.assert_allclose(speed[2:-2], truth[2:-2], atol=3e-3 * np.abs(truth).max())
    np.testing.assert_allclose(speed, truth, atol=5e-3 * np.abs(truth).max())
    with pytest.raises(
        ChannelError, match=r"^x: a rate needs at least 3 samples, the source has 2$"
    ):
        rate((t[:2], angle[:2]), smoothing_s=0.02, what="x")
    with pytest.raises(ChannelError, match=r"^x: the source's samples have no time between them$"):
        rate((np.zeros(5), angle[:5]), smoothing_s=0.02, what="x")


def test_derived_rate_from_a_csv_column(tmp_path):
    t = np.arange(0, 3, 0.002)
    deg = 20 * np.sin(2 * np.pi * 1.0 * t)
    csv = tmp_path / "drive.csv"
    csv.write_text(
        "time_s,SteeringWheelAngle\n"
        + "\n".join(f"{a:.6f},{b:.9f}" for a, b in zip(t, deg, strict=True))
    )
    channel_map = _load(
        tmp_path,
        '[channels]\nsteer_speed = { derive = "rate", of = { column = "SteeringWheelAngle", unit = "deg" }, smoothing_s = 0.01 }\n',
    )
    data = read_log(csv, channel_map=channel_map)
    got = data.signals["steer_speed"]
    truth = np.radians(20 * 2 * np.pi * np.cos(2 * np.pi * got.time_s))
    np.testing.assert_allclose(got.values, truth, atol=1e-3 * np.abs(truth).max())


def test_missing_extra_is_one_line(monkeypatch):
    monkeypatch.setattr(dbc_module, "missing_module", lambda: "cantools")
    with pytest.raises(
        UsageError,
        match=r"^MDF4 and CAN logs need the automotive extra \(cantools\): pip install 'trfc\[automotive\]'$",
    ):
        dbc_module.require_automotive()
