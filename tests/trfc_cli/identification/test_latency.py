"""The loggers' relative latency between current and speed, found from the data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from trfc.identification.identify import identify
from trfc.identification.settings import STEERING, WHEEL
from trfc.parsers.series import LogData, TimeSeries
from trfc.simulation.effects import RealisticEffects, SensorFaults
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS


@pytest.fixture(scope="module")
def late():
    faults = SensorFaults(latency_s=(("wheel_speed", 0.004), ("steer_current", 0.003)))
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8),),
        duration_s=12.0,
        seed=5,
        effects=RealisticEffects(sensors=faults),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    signals = {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}
    return LogData(Path("late.mcap"), "sim", 0, signals, ()), drive


def _f0_error(result, drive, name, attr):
    track = result.subsystems[name].tracks["ct"]
    keep = track.valid & (result.time_s > 3)
    return float(np.median(track.f0_hz[keep]) / getattr(drive.segments[0], attr) - 1)


def test_latency_is_found_and_f0_is_unbiased(late):
    """Speed 4 ms late on the wheel, current 3 ms late on the steering: the current must be
    moved +4 ms and -3 ms. Found within 0.3 ms (the grid's hold and noise leave ~0.1 ms);
    f0 then within 0.5 %, where without the search the wheel's is off by 1.3 %."""
    log, drive = late
    searched = (STEERING, WHEEL)  # both search ±10 ms by default
    result = identify(log, subsystems=searched, methods=("ct",))
    assert result.subsystems["wheel"].input_delay_s == pytest.approx(0.004, abs=3e-4)
    assert result.subsystems["steering"].input_delay_s == pytest.approx(-0.003, abs=3e-4)
    assert abs(_f0_error(result, drive, "wheel", "f0_wheel_hz")) <= 0.005
    assert abs(_f0_error(result, drive, "steering", "f0_steer_hz")) <= 0.005
    off = identify(
        log,
        subsystems=(
            STEERING.with_changes(max_latency_s=0.0),
            WHEEL.with_changes(max_latency_s=0.0),
        ),
        methods=("ct",),
    )
    assert off.subsystems["wheel"].input_delay_s == 0.0
    assert abs(_f0_error(off, drive, "wheel", "f0_wheel_hz")) >= 0.01
