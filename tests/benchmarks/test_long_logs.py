"""The fast long-log writers write `write_drive`'s bytes for a drive repeated end to end."""

import dataclasses

import numpy as np
import pytest
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import (
    SampledSignal,
    SensorSettings,
    SimulationSettings,
    simulate_drive,
)
from trfc.simulation.vehicle import PRESETS
from trfc.simulation.writers import write_drive

from benchmarks.long_logs import repeated, write_csv, write_ros2_mcap


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_tiled_writer_writes_what_write_drive_writes(tmp_path, suffix):
    # 4 s at 1 kHz, 6 signals: 24k messages a copy; 3 copies span three 1 MiB chunks, so the
    # chunk cuts, the message indexes and the statistics are all compared
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8),),
        duration_s=4.0,
        seed=3,
        sensors=SensorSettings(common_clock_hz=1000.0),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    copies, period = 3, 4.0
    signals = {
        n: SampledSignal(
            n,
            s.unit,
            np.concatenate([repeated(drive, k, period)[n].time_s for k in range(copies)]),
            np.tile(s.values, copies),
        )
        for n, s in drive.signals.items()
    }
    expected = tmp_path / f"expected{suffix}"
    write_drive(dataclasses.replace(drive, signals=signals), expected, encoding="ros2")
    ours = tmp_path / f"ours{suffix}"
    (write_csv if suffix == ".csv" else write_ros2_mcap)(drive, copies, ours, period_s=period)
    assert ours.read_bytes() == expected.read_bytes()
    if suffix == ".csv":
        sidecar = "ours.meta.json", "expected.meta.json"
        assert (tmp_path / sidecar[0]).read_text() == (tmp_path / sidecar[1]).read_text()
