"""Shared pieces of the benchmarks: simulated logs in memory, tiling, timing."""

from __future__ import annotations

import dataclasses
import statistics
import time
from collections.abc import Callable

import numpy as np
from trfc.parsers.series import LogData, TimeSeries
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import (
    SampledSignal,
    SensorSettings,
    SimulatedDrive,
    SimulationSettings,
    simulate_drive,
)
from trfc.simulation.vehicle import PRESETS


def simulated(
    preset, profile, *, duration_s, noise, seed, speed_mps=15.0
) -> tuple[LogData, SimulatedDrive]:
    settings = SimulationSettings(
        profile=tuple(MuStep(t, mu) for t, mu in profile),
        duration_s=duration_s,
        speed_mps=speed_mps,
        seed=seed,
        sensors=SensorSettings(output_noise=noise),
    )
    drive = simulate_drive(PRESETS[preset], settings)
    signals = {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()}
    return LogData(None, "memory", 0, signals, (), label=f"{preset} simulation"), drive


def tiled(log: LogData, times: int, period_s: float) -> LogData:
    """`log` repeated `times` times back to back: a long log with the same content."""
    signals = {}
    for name, s in log.signals.items():
        t = np.concatenate([s.time_s + period_s * k for k in range(times)])
        signals[name] = TimeSeries(name, s.unit, t, np.tile(s.values, times), s.source)
    return dataclasses.replace(log, signals=signals)


def median_time(fn: Callable[[], object], repeats: int) -> float:
    durations = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        durations.append(time.perf_counter() - start)
    return statistics.median(durations)


def pct(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{100 * x:.2f}"


def hour_like_drive(minutes: int) -> SimulatedDrive:
    """A 60 s simulated drive at 1 kHz on one clock (a CSV raster), repeated `minutes` times."""
    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8), MuStep(30.0, 0.2)),
        duration_s=60.0,
        seed=5,
        sensors=SensorSettings(output_noise=0.1, common_clock_hz=1000.0),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    signals = {
        name: SampledSignal(
            name,
            s.unit,
            np.concatenate([s.time_s + 60.0 * k for k in range(minutes)]),
            np.tile(s.values, minutes),
        )
        for name, s in drive.signals.items()
    }
    return dataclasses.replace(drive, signals=signals)
