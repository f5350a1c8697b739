"""Simulated logs in memory, for tests that need signals with a known answer."""

from __future__ import annotations

from trfc.parsers.series import LogData, TimeSeries
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import (
    SensorSettings,
    SimulatedDrive,
    SimulationSettings,
    simulate_drive,
)
from trfc.simulation.vehicle import PRESETS


def simulated(
    preset: str = "paper",
    profile: tuple[tuple[float, float], ...] = ((0.0, 0.8),),
    *,
    duration_s: float = 30.0,
    noise: float = 0.1,
    seed: int = 0,
    **sensor_options: float,
) -> tuple[LogData, SimulatedDrive]:
    """A simulated drive as the readers would deliver it, and the drive with its truth."""
    settings = SimulationSettings(
        profile=tuple(MuStep(t, mu) for t, mu in profile),
        duration_s=duration_s,
        seed=seed,
        sensors=SensorSettings(output_noise=noise, **sensor_options),
    )
    drive = simulate_drive(PRESETS[preset], settings)
    return as_log(drive), drive


def as_log(drive: SimulatedDrive) -> LogData:
    signals = {
        name: TimeSeries(name, s.unit, s.time_s, s.values, source=f"sim {name}")
        for name, s in drive.signals.items()
    }
    return LogData(
        path=None,
        format="memory",
        start_time_ns=0,
        signals=signals,
        sources=(),
        label="simulated",
    )
