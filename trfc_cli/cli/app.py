"""The `trfc` command: a thin typer layer over the library functions.

Each command parses its options, calls library functions, and turns a `TrfcError` into one
line on stderr and a non-zero exit code. Nothing here computes anything itself.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, cast

import typer
from trfc import defaults
from trfc.cli import entry
from trfc.cli.entry import caused_by_interrupt, say_interrupted, set_leaves
from trfc.cli.extras import needs_extra
from trfc.errors import RunInterruptedError, TrfcError, UsageError
from trfc.simulation.scenarios import SCENARIOS
from trfc.version import __version__

if TYPE_CHECKING:
    from trfc.friction.calibration import Calibration
    from trfc.pipeline.analyze import AnalysisSettings
    from trfc.simulation.writers import Encoding

app = typer.Typer(
    name="trfc",
    help="Tire-road friction coefficient from the natural frequencies of the steering and "
    "in-wheel-motor drive systems, estimated offline from drive logs.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain click help: rich's formatter doubles `trfc --help`'s time
)


INTERRUPTED = "every file written is complete; the rest was not written"
"""What Ctrl-C leaves, unless a command says more."""


@contextlib.contextmanager
def user_errors(interrupted: str = INTERRUPTED) -> Iterator[None]:
    """Turn a `TrfcError` into ``trfc: error: <message>`` on stderr and its exit code.

    Ctrl-C gives ``trfc: interrupted: <interrupted>`` (what was and was not written) and exit
    code 130, also when a library turned the interrupt into another exception (an extension
    module interrupted during its import raises ImportError; `trfc.cli.entry`).
    """
    set_leaves(INTERRUPTED)  # from here on, files may be written
    try:
        yield
    except RunInterruptedError as err:
        say_interrupted(str(err).removeprefix("interrupted: "))
        raise typer.Exit(err.exit_code) from None
    except TrfcError as err:
        typer.echo(f"trfc: error: {err}", err=True)
        raise typer.Exit(err.exit_code) from None
    except KeyboardInterrupt:
        say_interrupted(interrupted)
        raise typer.Exit(RunInterruptedError.exit_code) from None
    except Exception as err:
        if not caused_by_interrupt(err):
            raise
        say_interrupted(interrupted)
        raise typer.Exit(RunInterruptedError.exit_code) from None


def _version(value: bool) -> None:
    if value:
        typer.echo(f"trfc {__version__}")
        raise typer.Exit


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Tire-road friction from steering and in-wheel-motor natural frequencies."""


ChannelsOption = Annotated[
    Path | None, typer.Option(help="Channel map (TOML) saying where each canonical signal is.")
]
DbcOption = Annotated[
    list[Path] | None,
    typer.Option(help="CAN and MDF4 bus logs: a DBC file that decodes the frames (repeatable)."),
]
TimeColumnOption = Annotated[
    str | None, typer.Option(help="CSV only: the time column (default: found by name).")
]
TimeUnitOption = Annotated[
    str | None, typer.Option(help="CSV only: unit of the time column: s, ms, us or ns.")
]


def _choice(names: Sequence[str]) -> dict[str, Any]:
    """Options of a `typer.Option` that takes one of `names` (--help lists them)."""

    def parse(value: str) -> str:
        if value not in names:
            raise typer.BadParameter(f"{value!r} is not one of {', '.join(names)}")
        return value

    return {"parser": parse, "metavar": "[" + "|".join(names) + "]"}


@app.command()
def simulate(
    out: Annotated[Path, typer.Argument(help="Output log: .mcap or .csv (by extension).")],
    *,
    scenario: Annotated[
        str | None,
        typer.Option(
            **_choice(list(SCENARIOS)),
            help="Named drive: "
            + "; ".join(f"{s.name}: {s.description}" for s in SCENARIOS.values())
            + ". Explicit options override its values.",
        ),
    ] = None,
    mu: Annotated[
        list[str] | None,
        typer.Option(
            help="Friction step MU or MU@START_S, repeatable: --mu 0.8 --mu 0.2@9. "
            "Replaces the scenario's profile."
        ),
    ] = None,
    duration: Annotated[
        float | None,
        typer.Option(help=f"Drive length [s] (scenario's, else {defaults.DURATION_S:g})."),
    ] = None,
    speed: Annotated[
        float | None,
        typer.Option(help=f"Vehicle speed vx [m/s] (scenario's, else {defaults.SPEED_MPS:g})."),
    ] = None,
    vehicle: Annotated[
        str,
        typer.Option(
            help="Vehicle parameters: preset 'paper', 'light-damping' or 'suv', or a .toml file."
        ),
    ] = defaults.VEHICLE,
    seed: Annotated[int, typer.Option(help="Seed of every random draw.")] = 0,
    noise: Annotated[
        float,
        typer.Option(help="Speed-sensor noise, std relative to the noise-free signal's [1]."),
    ] = defaults.OUTPUT_NOISE,
    current_noise: Annotated[
        float, typer.Option(help="Current-sensor noise, std relative to the current's [1].")
    ] = defaults.CURRENT_NOISE,
    steer_rate: Annotated[
        float, typer.Option(help="Steering sensor rate (current, column speed) [Hz].")
    ] = defaults.STEER_RATE_HZ,
    wheel_rate: Annotated[
        float, typer.Option(help="Wheel sensor rate (current, wheel speed) [Hz].")
    ] = defaults.WHEEL_RATE_HZ,
    jitter: Annotated[
        float, typer.Option(help="Timestamp jitter, std in sample periods [1].")
    ] = defaults.JITTER,
    csv_rate: Annotated[
        float | None,
        typer.Option(help="CSV only: the one clock all columns share [Hz] (default: wheel rate)."),
    ] = None,
    encoding: Annotated[
        str,
        typer.Option(
            **_choice(defaults.ENCODINGS),
            help="MCAP message encoding: json, or ros2 (CDR, std_msgs/msg/Float64).",
        ),
    ] = defaults.ENCODINGS[0],
    drive_kind: Annotated[
        str,
        typer.Option(
            "--drive",
            **_choice(defaults.DRIVE_KINDS),
            help="ideal (constant speed, white-noise currents, perfect sensors) or realistic "
            "(every effect on: speed ramps, driver torque, curves, closed-loop EPS, road "
            "roughness, sensor faults; sizes drawn from stated ranges by --seed).",
        ),
    ] = defaults.DRIVE_KINDS[0],
    effect: Annotated[
        list[str] | None,
        typer.Option(
            help="One effect of a realistic drive, repeatable: speed-ramp, driver-torque, "
            "curves, eps, roughness, sensors (only these are on)."
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace OUT if it exists.")] = False,
) -> None:
    """Simulate a drive log with known friction from the paper's steering and wheel models."""
    from trfc.simulation.effects import draw_effects  # noqa: PLC0415
    from trfc.simulation.scenarios import parse_mu_profile  # noqa: PLC0415
    from trfc.simulation.simulate import (  # noqa: PLC0415
        SensorSettings,
        SimulationSettings,
        simulate_drive,
    )
    from trfc.simulation.vehicle import load_vehicle  # noqa: PLC0415
    from trfc.simulation.writers import write_drive  # noqa: PLC0415

    with user_errors():
        base = SCENARIOS[scenario] if scenario else None
        if mu:
            profile = parse_mu_profile(mu)
        elif base:
            profile = base.profile
        else:
            raise UsageError("give a friction profile: --scenario NAME or --mu MU [--mu MU@T]")
        sensors = SensorSettings(
            steer_rate_hz=steer_rate,
            wheel_rate_hz=wheel_rate,
            jitter=jitter,
            output_noise=noise,
            current_noise=current_noise,
            common_clock_hz=(csv_rate or wheel_rate) if out.suffix.lower() == ".csv" else None,
        )
        length = (
            duration if duration is not None else (base.duration_s if base else defaults.DURATION_S)
        )
        names = list(effect or ())
        if drive_kind == "realistic" and not names:
            names = list(defaults.EFFECTS)
        settings = SimulationSettings(
            profile=profile,
            duration_s=length,
            speed_mps=speed
            if speed is not None
            else (base.speed_mps if base else defaults.SPEED_MPS),
            seed=seed,
            sensors=sensors,
            effects=draw_effects(names, seed=seed, duration_s=length),
        )
        drive = simulate_drive(load_vehicle(vehicle), settings)
        written = write_drive(
            drive,
            out,
            encoding=cast("Encoding", encoding),  # one of defaults.ENCODINGS: _choice checked
            scenario=scenario,
            force=force,
        )
    typer.echo(f"wrote {', '.join(str(p) for p in written)}")
    n = sum(s.values.size for s in drive.signals.values())
    speed_text = f"at {settings.speed_mps:g} m/s"
    if settings.effects.speed is not None:
        speed_text = f"from {settings.effects.speed.start_mps:.3g} m/s (speed profile)"
    typer.echo(
        f"  {settings.duration_s:g} s {speed_text}, vehicle {drive.vehicle.name}, "
        f"seed {seed}, {n} samples in {len(drive.signals)} signals"
    )
    if names:
        typer.echo(f"  effects: {', '.join(names)}")
    typer.echo("  segment          μ   f0 steer [Hz]  ζ steer  f0 wheel [Hz]  ζ wheel")
    for seg in drive.segments:
        typer.echo(
            f"  {seg.start_s:5.1f}-{seg.end_s:5.1f} s  {seg.mu:5.2f}  {seg.f0_steer_hz:13.3f}  "
            f"{seg.zeta_steer:7.3f}  {seg.f0_wheel_hz:13.3f}  {seg.zeta_wheel:7.3f}"
        )


@app.command()
def inspect(
    log: Annotated[
        Path, typer.Argument(help="Drive log: .mcap, .csv, .mf4, or a CAN log .log/.asc/.blf/.trc.")
    ],
    *,
    channels: ChannelsOption = None,
    dbc: DbcOption = None,
    suggest_map: Annotated[
        bool,
        typer.Option(
            "--suggest-map",
            help="Print a channel-map TOML draft (chosen by names, units, rates) instead.",
        ),
    ] = False,
    time_column: TimeColumnOption = None,
    time_unit: TimeUnitOption = None,
) -> None:
    """List a log's topics, columns, groups or messages (counts, rates, gaps) and signals found."""
    from trfc.parsers.can_reader import join_paths  # noqa: PLC0415
    from trfc.parsers.channels import load_channel_map  # noqa: PLC0415
    from trfc.parsers.registry import read_log  # noqa: PLC0415
    from trfc.pipeline.inspect import inspect_lines  # noqa: PLC0415
    from trfc.pipeline.suggest import suggest_map as draft  # noqa: PLC0415

    with user_errors():
        channel_map = load_channel_map(channels) if channels else None
        data = read_log(
            log,
            channel_map=channel_map,
            time_column=time_column,
            time_unit=time_unit,
            dbc=join_paths(dbc),
        )
    for warning in data.warnings:
        typer.echo(f"trfc: warning: {warning}", err=True)
    if suggest_map:
        typer.echo(draft(data, dbc=tuple(dbc or ())), nl=False)
        return
    for line in inspect_lines(data):
        typer.echo(line)


DEFAULT_METHODS_TEXT = ",".join(defaults.DEFAULT_METHODS)
"""--methods unless told."""
MethodOption = Annotated[
    str,
    typer.Option(
        **_choice(defaults.METHODS),
        help="Natural-frequency method for the main f0 columns and μ.",
    ),
]
MethodsOption = Annotated[
    str,
    typer.Option(
        help=f"Methods to run and write, comma-separated, from {', '.join(defaults.METHODS)}."
    ),
]
CalibrationOption = Annotated[
    Path | None,
    typer.Option(
        help="Calibration JSON from trfc calibrate (default: ./calibration.json if there, "
        "else the paper's c = 2.4, d = 2.08)."
    ),
]
FusionOption = Annotated[
    str,
    typer.Option(
        **_choice(defaults.FUSIONS),
        help="Fusion for mu_fused: adaptive (step-aware) or paper (eq. 26).",
    ),
]
Tau0Option = Annotated[
    float, typer.Option(help="Time constant τ0 of eq. 26's complementary filters [s].")
]
LateralRestartOption = Annotated[
    float,
    typer.Option(
        help="After a friction step the wheel estimate shows, refit the lateral μ from the "
        "step once this much data is in [s]; 0 keeps the paper's sliding steering windows."
    ),
]
ReportOption = Annotated[
    bool, typer.Option("--report", help="Also write report.html (figures, no network needed).")
]


@app.command()
def analyze(
    log: Annotated[Path, typer.Argument(help="Drive log: .mcap or .csv.")],
    *,
    out: Annotated[
        Path | None,
        typer.Option("-o", "--out", help="Output folder (default: trfc-<log name> here)."),
    ] = None,
    channels: ChannelsOption = None,
    dbc: DbcOption = None,
    method: MethodOption = defaults.DEFAULT_METHOD,
    methods: MethodsOption = DEFAULT_METHODS_TEXT,
    time_column: TimeColumnOption = None,
    time_unit: TimeUnitOption = None,
    calibration: CalibrationOption = None,
    fusion: FusionOption = defaults.DEFAULT_FUSION,
    tau0: Tau0Option = defaults.TAU0_S,
    lateral_restart: LateralRestartOption = defaults.LATERAL_RESTART_S,
    report: ReportOption = False,
    view: Annotated[
        bool,
        typer.Option("--view", help=f"Then open the dashboard on {defaults.HOST} (Ctrl-C stops)."),
    ] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Replace results already in the output folder.")
    ] = False,
) -> None:
    """Estimate μ per window from the steering and wheel natural frequencies; write the results."""
    out_dir = out or Path(f"trfc-{log.stem}")
    kept = f"{out_dir} keeps its previous results" if out_dir.is_dir() else f"{out_dir} not created"
    with user_errors(f"nothing written, {kept}"):
        with entry.importing():  # start-up time: see `entry.importing`
            from trfc.cli.progress import steps  # noqa: PLC0415
            from trfc.parsers.channels import load_channel_map  # noqa: PLC0415
            from trfc.pipeline.analyze import analyze_log  # noqa: PLC0415
            from trfc.reports.results import write_results  # noqa: PLC0415
            from trfc.reports.text import analysis_lines  # noqa: PLC0415

        channel_map = load_channel_map(channels) if channels else None
        settings = _analysis_settings(
            method=method,
            methods=methods,
            time_column=time_column,
            time_unit=time_unit,
            calibration=calibration,
            fusion=fusion,
            tau0=tau0,
            lateral_restart=lateral_restart,
            dbc=dbc,
        )
        with steps(["reading", "steering", "wheel"], label=log.name) as on_step:
            analysis = analyze_log(log, channel_map=channel_map, settings=settings, on_step=on_step)
        with needs_extra("reports", "trfc analyze --report", enabled=report):
            written = write_results(analysis, out_dir, force=force, report=report)
    with user_errors(f"{out_dir} holds the complete new results; the summary was not printed"):
        for warning in analysis.log.warnings:
            typer.echo(f"trfc: warning: {warning}", err=True)
        typer.echo(f"wrote {', '.join(str(p) for p in written)}")
        for line in analysis_lines(analysis):
            typer.echo(line)
    if view:
        with user_errors():
            _serve(out_dir, host=defaults.HOST, port=defaults.PORT, compare=None)


def _dbc(paths: list[Path] | None) -> str | None:
    """The reader option for --dbc files."""
    if not paths:  # the CAN reader's module only for CAN logs (start-up, issue 16)
        return None
    from trfc.parsers.can_reader import join_paths  # noqa: PLC0415

    return join_paths(paths)


def _analysis_settings(
    *,
    method: str,
    methods: str,
    time_column: str | None,
    time_unit: str | None,
    calibration: Path | None,
    fusion: str,
    tau0: float,
    lateral_restart: float,
    dbc: list[Path] | None = None,
) -> AnalysisSettings:
    """The analysis settings of the options analyze and batch share, checked."""
    from trfc.friction.fusion import FusionSettings  # noqa: PLC0415
    from trfc.pipeline.analyze import AnalysisSettings  # noqa: PLC0415

    if not (tau0 > 0):
        raise UsageError(f"--tau0 {tau0:g}: the time constant must be positive")
    if not (lateral_restart >= 0):
        raise UsageError(
            f"--lateral-restart {lateral_restart:g}: give seconds ≥ 0 (0 turns it off)"
        )
    names = tuple(m.strip() for m in methods.split(",") if m.strip())
    unknown = [m for m in names if m not in defaults.METHODS]
    if unknown:
        raise UsageError(f"unknown method {unknown[0]!r}; use one of {', '.join(defaults.METHODS)}")
    return AnalysisSettings(
        method=method,
        methods=names,
        options={"time_column": time_column, "time_unit": time_unit, "dbc": _dbc(dbc)},
        calibration=_calibration(calibration),
        fusion=FusionSettings(method=fusion, tau0_s=tau0, restart_s=lateral_restart),
    )


def _calibration(path: Path | None) -> Calibration:
    """The calibration asked for, else ./calibration.json, else the paper's."""
    from trfc.friction.calibration import PAPER_DEFAULT, load_calibration  # noqa: PLC0415

    if path is not None:
        return load_calibration(path)
    here = Path("calibration.json")
    return load_calibration(here) if here.is_file() else PAPER_DEFAULT


@app.command()
def batch(
    logs: Annotated[
        list[str] | None,
        typer.Argument(
            help="Logs: files, folders (searched for every log suffix trfc reads), or glob "
            "patterns ('runs/**/*.mcap')."
        ),
    ] = None,
    *,
    out: Annotated[
        Path, typer.Option("-o", "--out", help="Batch folder: a results folder per log, fleet.*")
    ],
    from_file: Annotated[
        Path | None,
        typer.Option(
            "--from", help="A text file of logs, one path or pattern a line (relative to it)."
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            help="Address of a running Dask scheduler (tcp://HOST:8786); default: a local "
            "cluster of one single-threaded worker process per core."
        ),
    ] = None,
    workers: Annotated[
        int | None, typer.Option(help="Worker processes of the local cluster (default: cores).")
    ] = None,
    channels: ChannelsOption = None,
    dbc: DbcOption = None,
    method: MethodOption = defaults.DEFAULT_METHOD,
    methods: MethodsOption = DEFAULT_METHODS_TEXT,
    time_column: TimeColumnOption = None,
    time_unit: TimeUnitOption = None,
    calibration: CalibrationOption = None,
    fusion: FusionOption = defaults.DEFAULT_FUSION,
    tau0: Tau0Option = defaults.TAU0_S,
    lateral_restart: LateralRestartOption = defaults.LATERAL_RESTART_S,
    report: ReportOption = False,
    force: Annotated[
        bool,
        typer.Option(
            "--force", help="Analyze every log again (also with other settings than OUT's)."
        ),
    ] = False,
) -> None:
    """Analyze many logs on a Dask cluster into OUT; write the fleet table and report."""
    from trfc.cli.batch_progress import batch_progress  # noqa: PLC0415
    from trfc.parsers.channels import load_channel_map  # noqa: PLC0415
    from trfc.pipeline.batch import find_logs, run_batch  # noqa: PLC0415
    from trfc.reports.fleet import fleet_table, write_fleet  # noqa: PLC0415
    from trfc.reports.fleet_html import write_fleet_report  # noqa: PLC0415
    from trfc.reports.fleet_job import analyze_job  # noqa: PLC0415

    with user_errors():
        channel_map = load_channel_map(channels) if channels else None
        settings = _analysis_settings(
            method=method,
            methods=methods,
            time_column=time_column,
            time_unit=time_unit,
            calibration=calibration,
            fusion=fusion,
            tau0=tau0,
            lateral_restart=lateral_restart,
            dbc=dbc,
        )
        paths = find_logs(logs or [], from_file=from_file, exclude=out)
        with batch_progress() as on_progress:
            result = run_batch(
                paths,
                out,
                job=analyze_job,
                settings=settings,
                channel_map=channel_map,
                report=report,
                scheduler=scheduler,
                workers=workers,
                force=force,
                on_progress=on_progress,
            )
        written: list[Path] = []
        if result.records:
            table = fleet_table(result.records)
            written = write_fleet(table, out)
            written.append(write_fleet_report(table, settings.calibration, out / "fleet.html"))
    typer.echo(
        f"analyzed {result.ran - result.failed} logs, {result.failed} failed, {result.skipped} "
        f"done before (of {len(paths)}) in {result.elapsed_s:.1f} s on {result.workers} workers"
    )
    if written:
        typer.echo(f"wrote {', '.join(str(p) for p in written)}")
    if result.interrupted:
        say_interrupted(
            f"{result.ran} logs finished in this run are kept; run the same command again to go on"
        )
        raise typer.Exit(130)
    failed = [r for r in result.records if r.status == "failed"]
    for record in failed:
        typer.echo(f"failed: {record.log}: {record.error}", err=True)
    if failed:
        typer.echo(
            f"trfc: error: {len(failed)} of {len(result.records)} logs failed; see "
            f"{out / 'fleet.csv'} (error column)",
            err=True,
        )
        raise typer.Exit(1)


@app.command()
def calibrate(
    logs: Annotated[
        list[str],
        typer.Argument(
            help="Logs of known friction: LOG or LOG:MU (μ otherwise from metadata, mu_ref or "
            "a surface in the file name: snow 0.2, cement 0.8, dry-asphalt 0.9, ...)."
        ),
    ],
    *,
    out: Annotated[Path, typer.Option("-o", "--out", help="Calibration JSON to write.")] = Path(
        "calibration.json"
    ),
    channels: ChannelsOption = None,
    dbc: DbcOption = None,
    method: Annotated[
        str,
        typer.Option(
            **_choice(defaults.METHODS),
            help="Natural-frequency method (use the one analyze uses).",
        ),
    ] = defaults.DEFAULT_METHOD,
    report: Annotated[
        bool, typer.Option("--report", help="Also write OUT with .html: f0² against μ, the fit.")
    ] = False,
    force: Annotated[bool, typer.Option("--force", help="Replace OUT if it exists.")] = False,
) -> None:
    """Fit f0² = c μ + d per subsystem from logs of known friction."""
    from trfc.atomic import check_writable  # noqa: PLC0415
    from trfc.cli.arguments import parse_log_spec  # noqa: PLC0415
    from trfc.parsers.channels import load_channel_map  # noqa: PLC0415
    from trfc.pipeline.analyze import AnalysisSettings  # noqa: PLC0415
    from trfc.pipeline.calibrate import calibrate_logs  # noqa: PLC0415
    from trfc.reports.calibration_file import write_calibration  # noqa: PLC0415
    from trfc.reports.text import calibration_lines  # noqa: PLC0415

    with user_errors():
        check_writable(out, force=force)
        channel_map = load_channel_map(channels) if channels else None
        specs = [parse_log_spec(text) for text in logs]
        if report:
            html_path = out.with_suffix(".html")
            check_writable(html_path, force=force)
        cal = calibrate_logs(
            specs,
            channel_map=channel_map,
            settings=AnalysisSettings(method=method, options={"dbc": _dbc(dbc)}),
        )
        write_calibration(cal, out, force=force)
        if report:
            with needs_extra("reports", "trfc calibrate --report"):
                from trfc.reports.calibration_html import write_calibration_report  # noqa: PLC0415

                write_calibration_report(cal, html_path, force=force)
    for warning in cal.warnings:
        typer.echo(f"trfc: warning: {warning}", err=True)
    typer.echo(f"wrote {out}" + (f", {html_path}" if report else ""))
    for line in calibration_lines(cal):
        typer.echo(line)


@app.command()
def report(
    folder: Annotated[Path, typer.Argument(help="An output folder of trfc analyze.")],
    *,
    out: Annotated[
        Path | None, typer.Option("-o", "--out", help="HTML file (default: FOLDER/report.html).")
    ] = None,
) -> None:
    """Write a self-contained HTML report (figures of μ, f0 and spectra) for an analysis."""
    with user_errors(), needs_extra("reports", "trfc report"):
        from trfc.reports.html import write_report  # noqa: PLC0415

        path = write_report(folder, out=out)
    typer.echo(f"wrote {path}")


@app.command()
def view(
    folder: Annotated[Path, typer.Argument(help="An output folder of trfc analyze.")],
    *,
    host: Annotated[
        str, typer.Option(help="Address to serve on (loopback by default).")
    ] = defaults.HOST,
    port: Annotated[int, typer.Option(help="Port (the next free one if taken).")] = defaults.PORT,
    compare: Annotated[
        list[Path] | None,
        typer.Option(
            help="An analysis folder a client may overlay (repeatable; the first is overlaid "
            "at the start). Folders of results under FOLDER are offered too; no others."
        ),
    ] = None,
) -> None:
    """Open the interactive dashboard (μ, f0, spectra, 3D waterfall) in a browser; Ctrl-C stops."""
    with user_errors():
        _serve(folder, host=host, port=port, compare=compare)


def _serve(folder: Path, *, host: str, port: int, compare: list[Path] | None) -> None:
    with needs_extra("viewer", "trfc view"):
        from trfc.viewer.access import is_loopback  # noqa: PLC0415 - viser: the viewer extra
        from trfc.viewer.dashboard import serve  # noqa: PLC0415

    def ready(url: str) -> None:
        if not is_loopback(host):
            typer.secho(
                f"WARNING: the dashboard is served on {host}, not only on this machine: anyone "
                "who can reach this port and has the token in the URL below can read these "
                "results. Share the URL only with people who may; use --host 127.0.0.1 to serve "
                "this machine only.",
                err=True,
                fg="red",
                bold=True,
            )
        typer.echo(f"dashboard: {url} (Ctrl-C to stop)")

    serve(folder, host=host, port=port, compare=compare, on_ready=ready)


@app.command()
def demo(
    folder: Annotated[
        Path, typer.Argument(help="Folder for the simulated logs and all results.")
    ] = Path("trfc-demo"),
    *,
    force: Annotated[
        bool, typer.Option("--force", help="Replace files of an earlier demo in FOLDER.")
    ] = False,
    view: Annotated[
        bool,
        typer.Option("--view", help=f"End in the dashboard on {defaults.HOST} (Ctrl-C stops)."),
    ] = False,
    drive_kind: Annotated[
        str,
        typer.Option(
            "--drive",
            **_choice(defaults.DRIVE_KINDS),
            help="ideal drives, or realistic ones (speed ramps, driver torque, curves, "
            "closed-loop EPS, road roughness, sensor faults) for all three logs.",
        ),
    ] = defaults.DRIVE_KINDS[0],
) -> None:
    """Simulate snow, cement and the paper's drive; calibrate; analyze; summarise."""
    from trfc.cli.progress import steps  # noqa: PLC0415
    from trfc.reports.text import analysis_lines, calibration_lines  # noqa: PLC0415

    names = [
        "simulating snow",
        "simulating cement",
        "simulating paper",
        "calibrating",
        "analyzing paper",
    ]
    with (
        user_errors(),
        needs_extra("reports", "trfc demo"),
        steps(names, label="demo") as on_step,
    ):
        from trfc.cli.demo import run_demo  # noqa: PLC0415 - writes reports: plotly

        result = run_demo(folder, force=force, realistic=drive_kind == "realistic", on_step=on_step)
    typer.echo(f"simulated {', '.join(str(p) for p in result.logs.values())}")
    typer.echo(f"calibrated on snow (μ 0.2) and cement (μ 0.8): {result.calibration_file}")
    for line in calibration_lines(result.calibration):
        typer.echo(line)
    typer.echo(f"analyzed {result.logs['paper']} (μ 0.8 for 0-9 s, 0.2 for 9-18 s):")
    for line in analysis_lines(result.analysis):
        typer.echo(line)
    typer.echo(f"results: {', '.join(str(p) for p in result.results)}")
    if view:
        with user_errors():
            _serve(result.folder / "paper", host=defaults.HOST, port=defaults.PORT, compare=None)


def main() -> None:
    """Run the `trfc` command with trfc's Ctrl-C handling (`trfc.cli.entry.main`)."""
    entry.main()
