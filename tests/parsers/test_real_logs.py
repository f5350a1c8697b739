"""Every real log of ../shared/logs through `trfc inspect` (and --suggest-map): no traceback,
no stray library prints. Skipped where the shared folder is not beside the repository."""

from pathlib import Path

import numpy as np
import pytest
from asammdf import MDF
from trfc.cli.app import app
from trfc.parsers.channels import load_channel_map
from trfc.parsers.registry import read_log
from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parents[2]
LOGS = ROOT.parent / "shared" / "logs"
if not LOGS.is_dir():  # a worktree: the shared folder is two levels up
    LOGS = ROOT.parents[1] / "shared" / "logs"
FILES = (
    sorted(p for p in LOGS.rglob("*") if p.suffix.lower() in {".mcap", ".mf4"})
    if LOGS.is_dir()
    else []
)
DBC = LOGS / "mf4" / "CSS-Electronics-SAE-J1939-DEMO.dbc"
runner = CliRunner()
pytestmark = pytest.mark.skipif(not FILES, reason=f"no shared logs at {LOGS}")


def test_all_shared_files_are_there():
    # the shared README speaks of 23 rosbag2 files; the folder holds 20 MCAPs
    assert len([f for f in FILES if "rosbag2" in f.parts]) == 20
    assert len(FILES) == 24


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(LOGS)))
def test_inspect_every_real_log(path, capfd):
    args = ["inspect", str(path)] + (
        ["--dbc", str(DBC)] if path.name == "canedge_j1939.MF4" else []
    )
    for extra in ([], ["--suggest-map"]):
        result = runner.invoke(app, args + extra)
        assert result.exit_code == 0, result.output
        assert "Traceback" not in result.output and "Error with" not in result.output
        captured = capfd.readouterr()  # what libraries print past typer's capture
        assert captured.out == "" and captured.err == ""
    lines = runner.invoke(app, args).stdout.splitlines()
    rates = [line.split()[-4] for line in lines[2:] if line.startswith("  /")]
    assert all(r in {"-", "burst"} or r.startswith("~") or float(r) < 5000 for r in rates), rates


def test_burst_topics_have_no_rate():
    bag = next(p for p in FILES if p.name == "wbag_0.mcap")
    out = runner.invoke(app, ["inspect", str(bag)]).stdout
    assert "burst" in out and "500000000" not in out


def test_canedge_bus_logging_decodes_like_asammdf(tmp_path):
    path = next(p for p in FILES if p.name == "canedge_j1939.MF4")
    map_file = tmp_path / "map.toml"
    map_file.write_text(
        f'[dbc]\nfiles = ["{DBC}"]\n[channels]\n'
        'speed = { message = "CCVS1", signal = "WheelBasedVehicleSpeed" }\n'
    )
    data = read_log(path, channel_map=load_channel_map(map_file))
    speed = data.signals["speed"]
    with MDF(path) as mdf:
        reference = mdf.extract_bus_logging({"CAN": [(DBC, 0)]})
        ref = reference.get("WheelBasedVehicleSpeed")
    assert speed.values.size == ref.samples.size == 3993
    np.testing.assert_allclose(speed.values, ref.samples / 3.6, rtol=1e-12)  # km/h → m/s
    np.testing.assert_allclose(speed.time_s, ref.timestamps, atol=1e-9)


def test_suggested_maps_of_real_logs_read(tmp_path):
    for name, expect in (
        ("nissan_leaf_demo.mcap", {"steer_speed", "speed"}),
        ("canedge_j1939.MF4", {"speed"}),
        ("ASAP2_Demo_V171.mf4", {"speed"}),  # by its unit m/s alone, as its comment says
    ):
        path = next(p for p in FILES if p.name == name)
        result = runner.invoke(app, ["inspect", str(path), "--dbc", str(DBC), "--suggest-map"])
        draft = tmp_path / f"{name}.toml"
        draft.write_text(result.stdout)
        channel_map = load_channel_map(draft)
        assert set(channel_map) == expect
        data = read_log(path, channel_map=channel_map)
        assert set(data.signals) == expect
