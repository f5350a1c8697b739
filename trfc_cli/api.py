"""The public Python API: what `import trfc` offers (see README, "From Python").

Each function is a thin, keyword-friendly front to one library function, named in its
docstring; the `trfc` command calls those same library functions. Paths may be given as
`str` or `Path`; logs as a file or as a `LogData` already read or built in memory.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from pathlib import Path

from trfc import defaults
from trfc.errors import UsageError
from trfc.friction.calibration import PAPER_DEFAULT, Calibration, load_calibration
from trfc.friction.estimate import FrictionEstimates, friction
from trfc.friction.fusion import FusionSettings
from trfc.identification.identify import Identification
from trfc.identification.identify import identify as identify_log
from trfc.identification.settings import STEERING, WHEEL, SubsystemSettings
from trfc.parsers.channels import ChannelMap, load_channel_map
from trfc.parsers.registry import read_log as read_log_file
from trfc.parsers.series import LogData
from trfc.pipeline.analyze import Analysis, AnalysisSettings, analyze_log
from trfc.pipeline.calibrate import calibrate_logs
from trfc.simulation.scenarios import SCENARIOS
from trfc.simulation.simulate import SensorSettings, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import load_vehicle
from trfc.simulation.writers import write_drive

Channels = ChannelMap | Path | str | None
"""A channel map, or the TOML file of one (docs/contracts.md), or None for canonical names."""


def _channel_map(channels: Channels) -> ChannelMap | None:
    if channels is None or isinstance(channels, dict):
        return channels
    return load_channel_map(Path(channels))


def read_log(
    path: Path | str,
    *,
    channels: Channels = None,
    time_column: str | None = None,
    time_unit: str | None = None,
) -> LogData:
    """Read the canonical signals of a log of any format trfc reads (MCAP, CSV).

    `time_column` and `time_unit` are for CSV files whose time column trfc cannot tell by
    name. Wraps `trfc.parsers.registry.read_log`.

    Raises:
        InputFileError, LogFormatError, ChannelError: the file is missing, malformed, or
            lacks a channel the map names.
    """
    return read_log_file(
        Path(path),
        channel_map=_channel_map(channels),
        time_column=time_column,
        time_unit=time_unit,
    )


def identify(
    log: LogData,
    *,
    methods: Sequence[str] = defaults.DEFAULT_METHODS,
    steering: SubsystemSettings = STEERING,
    wheel: SubsystemSettings = WHEEL,
) -> Identification:
    """Natural frequency per window of each subsystem `log` has signals for, by each method.

    Wraps `trfc.identification.identify.identify`.

    Raises:
        UsageError: an unknown method or settings that cannot work.
    """
    return identify_log(log, subsystems=(steering, wheel), methods=methods)


def calibrate(
    logs: Iterable[tuple[LogData | Path | str, float | None]],
    *,
    channels: Channels = None,
    method: str = defaults.DEFAULT_METHOD,
    settings: AnalysisSettings | None = None,
) -> Calibration:
    """Fit f0² = c μ + d per subsystem from (log, μ) pairs of known friction.

    μ None takes it from the log: its metadata, its mu_ref signal, or a surface in its file
    name. `method` overrides the one in `settings`. Wraps
    `trfc.pipeline.calibrate.calibrate_logs`.

    Raises:
        UsageError: fewer than two frictions, or a friction that cannot be told.
    """
    return calibrate_logs(
        list(logs),
        channel_map=_channel_map(channels),
        settings=dataclasses.replace(settings or AnalysisSettings(), method=method),
    )


def estimate_mu(
    identification: Identification,
    calibration: Calibration | Path | str = PAPER_DEFAULT,
    *,
    method: str = defaults.DEFAULT_METHOD,
    fusion: FusionSettings | None = None,
) -> FrictionEstimates:
    """μ per subsystem from the natural frequencies, and both fusions of the two.

    `calibration` is a `Calibration` or its JSON file; the default is the paper's (eq. 27).
    Wraps `trfc.friction.estimate.friction`.

    Raises:
        InputFileError, LogFormatError: a calibration file that is missing or malformed.
    """
    return friction(
        identification,
        _calibration(calibration),
        method=method,
        fusion=fusion or FusionSettings(),
    )


def analyze(
    log: LogData | Path | str,
    *,
    calibration: Calibration | Path | str | None = None,
    channels: Channels = None,
    settings: AnalysisSettings | None = None,
) -> Analysis:
    """The whole chain on one log: identify, μ per subsystem, fused μ, the results table.

    `log` is a file or a `LogData`. `calibration` (a `Calibration` or its JSON file)
    replaces the one in `settings` (default: the paper's). Wraps
    `trfc.pipeline.analyze.analyze_log`.

    Raises:
        LogFormatError: the log has neither subsystem's signals (and what reading raises).
    """
    settings = settings or AnalysisSettings()
    if calibration is not None:
        settings = dataclasses.replace(settings, calibration=_calibration(calibration))
    return analyze_log(log, channel_map=_channel_map(channels), settings=settings)


def _calibration(calibration: Calibration | Path | str) -> Calibration:
    if isinstance(calibration, Calibration):
        return calibration
    return load_calibration(Path(calibration))


def simulate(
    path: Path | str,
    *,
    scenario: str = "paper",
    seed: int = 0,
    vehicle: str = defaults.VEHICLE,
    force: bool = False,
) -> list[Path]:
    """Write a simulated drive log of a named scenario; return the files written.

    The format follows the suffix (.mcap, or .csv with a ``.meta.json`` beside it), as
    ``trfc simulate --scenario SCENARIO PATH`` does. Scenarios: `SCENARIOS` in
    `trfc.simulation.scenarios` (paper, snow, cement, three-step). Wraps
    `trfc.simulation.simulate.simulate_drive` and `trfc.simulation.writers.write_drive`.

    Raises:
        UsageError: an unknown scenario or suffix.
        OutputExistsError: a file exists and `force` is false.
    """
    base = SCENARIOS.get(scenario)
    if base is None:
        raise UsageError(f"unknown scenario {scenario!r}; use one of {', '.join(SCENARIOS)}")
    path = Path(path)
    csv = path.suffix.lower() == ".csv"
    settings = SimulationSettings(
        profile=base.profile,
        duration_s=base.duration_s,
        speed_mps=base.speed_mps,
        seed=seed,
        sensors=SensorSettings(common_clock_hz=defaults.WHEEL_RATE_HZ if csv else None),
    )
    drive = simulate_drive(load_vehicle(vehicle), settings)
    return write_drive(drive, path, scenario=scenario, force=force)
