"""Channel map TOML files and field paths."""

import pytest
from trfc.errors import ChannelError, InputFileError, LogFormatError
from trfc.parsers.channels import load_channel_map
from trfc.parsers.fieldpath import extract, format_field_path, parse_field_path


def test_design_example_parses(tmp_path):
    path = tmp_path / "map.toml"
    path.write_text(
        "[channels]\n"
        'steer_current = { topic = "/eps/motor", field = "current_q" }\n'
        'steer_speed   = { topic = "/eps/column", field = "velocity[0]", scale = 0.0174533 }\n'
        'wheel_speed   = { column = "wheel_fl_rad_s" }\n'
    )
    m = load_channel_map(path)
    assert m["steer_speed"].field == ("velocity", 0)
    assert m["steer_speed"].scale == 0.0174533
    assert m["steer_speed"].describe() == "/eps/column velocity[0] × 0.0174533"
    assert m["wheel_speed"].column == "wheel_fl_rad_s"
    assert m["wheel_speed"].describe() == "wheel_fl_rad_s"


@pytest.mark.parametrize(
    ("text", "error", "message"),
    [
        ("[channels\n", LogFormatError, r"^map\.toml: not valid TOML"),
        ("[other]\nx = 1\n", LogFormatError, r"^map\.toml: no \[channels\] table"),
        (
            '[channels]\nsteer_torq = { topic = "/a" }\n',
            ChannelError,
            r"^map\.toml: 'steer_torq' is not a canonical signal; use one of steer_current, ",
        ),
        ("[channels]\nspeed = 3\n", ChannelError, r"^map\.toml: speed must be a table"),
        (
            '[channels]\nspeed = { topic = "/a", unit = "m/s" }\n',
            ChannelError,
            r"^map\.toml: speed has unknown key 'unit'; keys are topic, field, column, scale$",
        ),
        (
            '[channels]\nspeed = { field = "x" }\n',
            ChannelError,
            r"^map\.toml: speed needs either topic \(MCAP\) or column \(CSV\)$",
        ),
        ('[channels]\nspeed = { topic = "/a", column = "b" }\n', ChannelError, r"either topic"),
        (
            '[channels]\nspeed = { column = "v", field = "x" }\n',
            ChannelError,
            r"field applies to MCAP topics",
        ),
        (
            '[channels]\nspeed = { topic = "/a", scale = "fast" }\n',
            ChannelError,
            r"speed\.scale = 'fast' must be a finite number",
        ),
        (
            '[channels]\nspeed = { topic = "/a", scale = 0 }\n',
            ChannelError,
            r"speed\.scale must not be 0",
        ),
        (
            '[channels]\nspeed = { topic = "/a", field = "v[x]" }\n',
            ChannelError,
            r"^map\.toml: speed: field 'v\[x\]' is not a path like",
        ),
        ("[channels]\nspeed = { topic = 5 }\n", ChannelError, r"speed\.topic = 5 must be a string"),
    ],
)
def test_bad_maps(tmp_path, text, error, message):
    path = tmp_path / "map.toml"
    path.write_text(text)
    with pytest.raises(error, match=message):
        load_channel_map(path)


def test_missing_map(tmp_path):
    with pytest.raises(InputFileError, match=r"nomap\.toml: no such channel map"):
        load_channel_map(tmp_path / "nomap.toml")


def test_field_paths():
    assert parse_field_path("header.stamp.sec") == ("header", "stamp", "sec")
    assert parse_field_path("a[2][3].b") == ("a", 2, 3, "b")
    assert format_field_path(("a", 2, 3, "b")) == "a[2][3].b"
    msg = {"a": [{"b": 1.5}], "c": 2}
    assert extract(msg, ("a", 0, "b")) == 1.5
    with pytest.raises(KeyError, match="no field 'd'; fields there: a, c"):
        extract(msg, ("d",))
    with pytest.raises(IndexError, match=r"index \[4\] beyond an array of 1"):
        extract(msg, ("a", 4))
