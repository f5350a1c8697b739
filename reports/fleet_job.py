"""What a Dask worker does with one log of `trfc batch`: analyze it as `trfc analyze` does.

`analyze_into` is the one place where the batch calls the analysis and the results writer;
`analyze_job` is the job `trfc.pipeline.batch.run_batch` submits (it wraps `analyze_into` in
`run_job`: start counting, skipping unchanged logs, errors as failed records).
"""

from __future__ import annotations

from pathlib import Path

from trfc.pipeline.analyze import analyze_log
from trfc.pipeline.batch import LogOutput, LogTask, run_job
from trfc.pipeline.batch_store import LogRecord
from trfc.pipeline.fleet import fleet_rows
from trfc.reports.results import write_results


def analyze_into(task: LogTask, folder: Path) -> LogOutput:
    """Analyze `task`'s log and write its results folder into `folder`, as `trfc analyze -o`.

    In the worker's own thread, without trfc's thread pool and the hashing thread: the
    cluster runs one log per worker side by side, and a worker using more than its core
    would take it from the next one (see benchmarks/bench_batch.py).
    """
    analysis = analyze_log(
        task.path, channel_map=task.channel_map, settings=task.settings, threads=1
    )
    write_results(analysis, folder, force=True, report=task.report)
    return LogOutput(sha256=analysis.input_sha256, rows=fleet_rows(analysis))


def analyze_job(task: LogTask) -> LogRecord:
    """The job of `trfc batch` for one log (runs on a worker)."""
    return run_job(task, analyze_into)
