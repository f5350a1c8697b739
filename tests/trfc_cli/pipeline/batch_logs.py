"""Logs for the batch tests, simulated in a folder, and jobs that kill their worker.

The jobs live in a module (not in a test file's closure) so that Dask workers in other
processes import them by name.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

from trfc.cli.app import app
from trfc.pipeline.batch import LogOutput, LogTask, run_job
from trfc.pipeline.batch_store import LogRecord
from trfc.reports.fleet_job import analyze_into
from typer.testing import CliRunner

DURATION_S = "6"
"""Seconds of each simulated log: long enough for the 2 s steering windows to settle."""
LOGS = {
    # file name: simulate arguments
    "snow.mcap": ["--scenario", "snow"],
    "cement.mcap": ["--scenario", "cement"],
    "wet-asphalt_veh-7.csv": ["--mu", "0.6"],
}
"""Three logs: surfaces from the scenario metadata (snow, cement) and from the file name."""


def simulate_logs(folder: Path, names: tuple[str, ...] = tuple(LOGS)) -> list[Path]:
    """Simulate the `LOGS` named into `folder` (seeded: the same bytes every time)."""
    folder.mkdir(parents=True, exist_ok=True)
    runner = CliRunner()
    paths = []
    for name in names:
        args = [*LOGS[name], "--duration", DURATION_S, str(folder / name)]
        result = runner.invoke(app, ["simulate", *args])
        assert result.exit_code == 0, result.output
        paths.append(folder / name)
    # a measurement export without the simulator's sidecar: its name tells surface and vehicle
    (folder / "wet-asphalt_veh-7.meta.json").unlink(missing_ok=True)
    return paths


def write_bad_logs(folder: Path) -> dict[str, Path]:
    """A file that is no MCAP, and a CSV without any subsystem's signals."""
    folder.mkdir(parents=True, exist_ok=True)
    bad = folder / "broken.mcap"
    bad.write_bytes(b"this is not an MCAP file")
    empty = folder / "no-signals.csv"
    empty.write_text("time_s,speed\n" + "".join(f"{k / 100},15.0\n" for k in range(500)))
    return {"broken": bad, "no_signals": empty}


def _die_on(task: LogTask, folder: Path) -> LogOutput:
    """Kill the worker process on logs named ``crash*``; once only on logs named ``flaky*``."""
    name = task.path.name
    if name.startswith("crash"):
        os._exit(13)
    once = task.out_dir / f"{name}.died-once"
    if name.startswith("flaky") and not once.exists():
        once.write_text("1")
        os.kill(os.getpid(), signal.SIGKILL)
    return analyze_into(task, folder)


def dying_job(task: LogTask) -> LogRecord:
    """`analyze_job`, except that some logs kill their worker (see `_die_on`)."""
    return run_job(task, _die_on)
