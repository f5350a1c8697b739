"""bench_memory's long logs: a drive repeated end to end reads back as the drive, shifted."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from trfc.parsers.registry import read_log
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SensorSettings, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS
from trfc.simulation.writers import write_drive

from benchmarks.bench_memory import (
    BASE_S,
    growth_per_hour,
    label,
    parse_duration,
    predicted,
    summarise,
    tile_csv,
    tile_mcap,
)


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_tiled_log_is_the_drive_repeated(tmp_path, suffix):
    clock = 1000.0 if suffix == ".csv" else None  # a CSV has one clock for all columns
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8),),
        duration_s=2.0,
        seed=3,
        sensors=SensorSettings(common_clock_hz=clock),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    base = tmp_path / f"base{suffix}"
    write_drive(drive, base, encoding="ros2")
    out = tmp_path / f"long{suffix}"
    (tile_csv if suffix == ".csv" else tile_mcap)(base, out, 3)
    one, three = read_log(base), read_log(out)
    assert set(three.signals) == set(one.signals)
    for name, series in one.signals.items():
        tiled = three.signals[name]
        assert tiled.values.size == 3 * series.values.size
        # CSV: the values' text is copied; MCAP: the float64 payloads are
        assert_array_equal(tiled.values, np.tile(series.values, 3))
        shifted = np.concatenate([series.time_s + k * BASE_S for k in range(3)])
        # CSV stamps are printed to 1 ns; MCAP stamps are integer nanoseconds
        assert_allclose(tiled.time_s, shifted, atol=1.5e-9, rtol=0)


def test_durations_and_extrapolation():
    assert [parse_duration(t) for t in ("90s", "10m", "2h", "5")] == [90, 600, 7200, 5]
    assert [label(s) for s in (60, 7200, 90)] == ["1m", "2h", "90s"]
    # the line through (1 h, 1000) and (2 h, 2000) gives 4000 at 4 h; one point: itself
    assert predicted([(3600, 1000), (7200, 2000)], 14400) == pytest.approx(4000)
    assert predicted([(3600, 1000)], 14400) == 1000


def test_the_curve_is_summarised_from_one_hour_on(capsys):
    # peaks on a line of 100 MiB per hour from 1 h on, the 1-minute one below it (one pass)
    points = [(60.0, 200.0), (3600.0, 500.0), (7200.0, 600.0), (4 * 3600.0, 800.0)]
    points.append((8 * 3600.0, 1200.0))
    assert growth_per_hour(points) == pytest.approx(100.0, rel=1e-9)
    assert growth_per_hour(points[:2]) == pytest.approx(300.0 / (3540 / 3600), rel=1e-9)
    summarise("csv", points)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("csv: peak ratio largest/smallest 6.00 (8h against 1m;")
    assert lines[1] == "csv: peak ratio 8h/1h 2.40 (target: at most 1.5): NOT flat"
    assert lines[2] == "csv: growth 100 MiB per hour of log (fit from 1 h on)"
    summarise("mcap", [(3600.0, 500.0), (8 * 3600.0, 700.0)])
    assert "mcap: peak ratio 8h/1h 1.40 (target: at most 1.5): flat" in capsys.readouterr().out
