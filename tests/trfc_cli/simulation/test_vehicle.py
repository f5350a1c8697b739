"""Vehicle parameter presets and TOML files."""

import math

import pytest
from trfc.errors import InputFileError, ParameterError
from trfc.simulation.vehicle import PRESETS, load_vehicle


def test_presets_follow_design_table():
    paper = load_vehicle("paper")
    assert paper.steering.bd == pytest.approx(0.03 * 180 / math.pi)  # 0.03 N m s/deg = 1.72 /rad
    assert paper.steering.gs == 15.9
    assert paper.wheel.slip_stiffness(0.8) == pytest.approx(1e5)
    light = load_vehicle("light-damping")
    assert light.steering.bd == 0.2
    assert light.wheel == paper.wheel


def test_toml_overrides_a_preset(tmp_path):
    path = tmp_path / "car.toml"
    path.write_text(
        'base = "light-damping"\nmass_kg = 1500\n[steering]\ngs = 16.5\n[wheel]\nradius_m = 0.31\n'
    )
    car = load_vehicle(path)
    assert car.name == "car.toml"
    assert car.steering.gs == 16.5
    assert car.steering.bd == PRESETS["light-damping"].steering.bd
    assert car.wheel.radius_m == 0.31
    assert car.mass_kg == 1500.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[steering]\ngs = \n", r"car\.toml: not valid TOML"),
        (
            "[steering]\ngz = 1.0\n",
            r"car\.toml: unknown key 'gz' in \[steering\]; known keys: a_mu, b_mu, bd",
        ),
        ("[wheel]\nradius_m = -0.3\n", r"car\.toml: wheel\.radius_m = -0\.3 must be positive"),
        ("[wheel]\nradius_m = 'big'\n", r"car\.toml: wheel\.radius_m = 'big' is not a number"),
        (
            'base = "tractor"\n',
            r"car\.toml: base 'tractor' is not a preset; use one of paper, light-damping",
        ),
        ("colour = 1\n", r"car\.toml: unknown key 'colour'; top-level keys are base, mass_kg"),
        ("steering = 3\n", r"car\.toml: \[steering\] must be a table of numbers"),
    ],
)
def test_bad_toml_is_refused(tmp_path, text, message):
    path = tmp_path / "car.toml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=message):
        load_vehicle(path)


def test_missing_file_and_unknown_preset(tmp_path):
    with pytest.raises(InputFileError, match=r"nope\.toml: no such vehicle file"):
        load_vehicle(tmp_path / "nope.toml")
    with pytest.raises(
        ParameterError,
        match=r"unknown vehicle 'tractor': use a preset \(paper, light-damping, suv\) or a \.toml",
    ):
        load_vehicle("tractor")
