"""analyze on hostile logs (issue 12): refused windows and warnings, never a crash."""

import numpy as np
import pytest
from trfc.errors import LogFormatError
from trfc.parsers.channels import ChannelSpec
from trfc.pipeline.analyze import analyze_log
from trfc.simulation.writers import write_drive

from tests.helpers import simulated


def _csv(path, time_s, rng):
    current, speed = rng.standard_normal(time_s.size), rng.standard_normal(time_s.size)
    rows = "\n".join(
        f"{float(t)!r},{u},{y}" for t, u, y in zip(time_s, current, speed, strict=True)
    )
    path.write_text("time,steer_current,steer_speed\n" + rows + "\n")
    return path


def test_log_shorter_than_the_steering_window_gives_refused_windows(tmp_path):
    """1.5 s against a 2 s window: every estimate refused as not covered (was a ValueError)."""
    path = _csv(tmp_path / "short.csv", np.arange(150) * 0.01, np.random.default_rng(0))
    analysis = analyze_log(path)
    assert len(analysis.table) > 0
    assert set(analysis.table["flags_steer"]) == {"not_covered"}
    assert set(analysis.table["fusion"]) == {"none"}
    assert analysis.table["mu_fused"].isna().all()


def test_one_far_off_row_costs_nothing_and_is_reported(tmp_path):
    """A row stamped 1e8 s in a 20 s log made analyze allocate 15 GiB; now it is dropped."""
    t = np.arange(2000) * 0.01
    t[-1] = 1e8
    analysis = analyze_log(_csv(tmp_path / "far.csv", t, np.random.default_rng(1)))
    assert analysis.table["time_s"].max() < 20.0
    assert analysis.log.warnings == (
        (
            "far.csv: time column 'time': dropped 1 sample(s) stamped far from the rest (1e+08 s; "
            "the others lie between 0 and 19.98 s)"
        ),
    )


def test_swapped_channel_map_is_refused_with_a_warning(tmp_path):
    """The map gives the column speed as the current and back: lateral μ refused, said why."""
    _, drive = simulated("paper", ((0.0, 0.8),), duration_s=8.0, noise=0.1, seed=2)
    path = tmp_path / "drive.mcap"
    write_drive(drive, path)
    swapped = {
        "steer_current": ChannelSpec("steer_current", topic="/eps/steer_speed", field=("data",)),
        "steer_speed": ChannelSpec("steer_speed", topic="/eps/steer_current", field=("data",)),
        "wheel_current": ChannelSpec(
            "wheel_current", topic="/wheel_fl/wheel_current", field=("data",)
        ),
        "wheel_speed": ChannelSpec("wheel_speed", topic="/wheel_fl/wheel_speed", field=("data",)),
    }
    analysis = analyze_log(path, channel_map=swapped)
    assert analysis.table["mu_lateral"].isna().all()
    assert analysis.table["flags_lateral"].str.contains("implausible_direction").all()
    assert analysis.table["mu_longitudinal"].notna().mean() > 0.5
    (warning,) = analysis.log.warnings
    assert warning.startswith("steering: the speed/current response has no peak")
    assert (
        "current (/eps/steer_speed data) and speed (/eps/steer_current data) look swapped"
        in warning
    )


def test_all_inf_speed_is_one_line_naming_the_file(tmp_path):
    t = np.arange(500) * 0.01
    rows = "\n".join(f"{float(x)!r},{np.sin(x)},inf" for x in t)
    path = tmp_path / "inf.csv"
    path.write_text("time,steer_current,steer_speed\n" + rows + "\n")
    with pytest.raises(
        LogFormatError,
        match=r"^inf\.csv: no subsystem can be identified \(steering: steer_speed has 0 finite "
        r"sample\(s\) of 500 \(the others are NaN or ±inf\); at least 2 are needed \(steer_speed\); "
        r"wheel: no wheel_current or wheel_speed\)",
    ):
        analyze_log(path)
