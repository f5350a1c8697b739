"""Progress of `trfc batch` on stderr: a bar on a terminal, else one line per log."""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterator

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from trfc.pipeline.batch import Progress as BatchProgress
from trfc.pipeline.batch import eta_s


@contextlib.contextmanager
def batch_progress(console: Console | None = None) -> Iterator[Callable[[BatchProgress], None]]:
    """Yield the callback `run_batch` reports to: logs done, failed, throughput and ETA.

    A bar on `console` (default: stderr, when it is a terminal), else one line per log.
    """
    if console is None and not sys.stderr.isatty():
        yield _lines
        return
    console = console or Console(stderr=True)
    columns = (
        TextColumn("batch"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} logs, {task.fields[failed]} failed"),
        TextColumn("{task.fields[rate]}"),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task("", total=None, failed=0, rate="")

        def update(p: BatchProgress) -> None:
            if p.record is None:
                _started(p)
                bar.update(task, total=p.total)
                return
            bar.update(task, completed=p.done, failed=p.failed, rate=_rate(p))
            if p.record.status == "failed":
                bar.console.print(f"failed: {p.record.log}: {p.record.error}", markup=False)

        yield update


def _started(p: BatchProgress) -> None:
    if p.total == 0:
        typer.echo(f"trfc batch: all {p.skipped} logs done before; nothing to analyze", err=True)
        return
    done = f", {p.skipped} done before" if p.skipped else ""
    typer.echo(f"trfc batch: {p.total} logs to analyze{done}, {p.workers} workers", err=True)
    if p.dashboard:
        typer.echo(f"dask dashboard: {p.dashboard}", err=True)


def _rate(p: BatchProgress) -> str:
    return f"{60 * p.done / p.elapsed_s:.1f} logs/min" if p.elapsed_s > 0 else ""


def _lines(p: BatchProgress) -> None:
    """One plain line per log (stderr is not a terminal)."""
    if p.record is None:
        _started(p)
        return
    r = p.record
    eta = eta_s(p)
    what = f"ok {r.key}" if r.status == "ok" else f"failed: {r.error}"
    typer.echo(
        f"[{p.done}/{p.total}] {r.log}: {what} ({r.seconds:.1f} s); {p.failed} failed, "
        f"{_rate(p)}, ETA {'-' if math.isnan(eta) else f'{eta:.0f} s'}",
        err=True,
    )
