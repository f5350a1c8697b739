"""Input files that cannot be read name themselves and what they should have been."""

import pytest
from trfc.errors import InputFileError
from trfc.friction.calibration import load_calibration
from trfc.parsers.channels import load_channel_map
from trfc.parsers.registry import read_log
from trfc.simulation.vehicle import load_vehicle


@pytest.mark.parametrize(
    ("load", "name", "what"),
    [
        (read_log, "d.csv", "file"),
        (read_log, "d.mcap", "file"),
        (load_channel_map, "d.toml", "channel map"),
        (load_calibration, "d.json", "calibration file"),
        (load_vehicle, "d.toml", "vehicle file"),
    ],
)
def test_a_folder_given_for_a_file(tmp_path, load, name, what):
    folder = tmp_path / name
    folder.mkdir()
    with pytest.raises(InputFileError, match=rf"^{folder}: is a folder, not a {what}$"):
        load(folder)
