"""`trfc batch`: many logs with the same settings, on a Dask cluster, resumable and fault-isolated.

The driver (`run_batch`) finds the logs, skips those already done in OUT (same settings,
same file size and mtime; `trfc.pipeline.batch_store`), and submits one Dask task per log
to a local cluster sized to the machine's cores or to a running scheduler. Each task runs a
*job* on a worker: the job reads the log there, writes its results folder and its record
into OUT (so workers need the inputs and OUT at the same paths as the driver: shared storage
on a multi-machine cluster), and returns the record. The job is passed in because it writes
result files, which this layer does not know: `trfc.reports.fleet_job.analyze_job` is the
one `trfc batch` uses; every job wraps its analysis in `run_job`.

Faults stay with their log: an error while analyzing becomes the log's failed record with
its one-line message; a worker that dies while analyzing a log gets the log retried once on
another worker, then the log is marked failed (a count of the starts of each log's analysis,
kept in OUT, so on any scheduler; Dask's own `allowed-failures` counts a death against every
task queued on the dying worker, and only backs it up). Ctrl-C cancels what is running:
completed logs keep their folders and records, and nothing half-written remains.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import math
import os
import re
import socket
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from trfc.errors import InputFileError, TrfcError, UsageError
from trfc.parsers.channels import ChannelMap
from trfc.parsers.registry import READERS
from trfc.pipeline.analyze import AnalysisSettings, file_sha256
from trfc.pipeline.batch_store import (
    LogRecord,
    clear_starts,
    counted_start,
    file_state,
    open_out,
    read_record,
    records,
    remove_partials,
    results_folder,
    settings_hash,
    settings_json,
    write_record,
)

if TYPE_CHECKING:
    from distributed import Client

MAX_STARTS = 2
"""Starts of a log's analysis before it is marked failed: one try, one retry after a worker
died while analyzing it."""
MISSING_DASK = "trfc batch needs Dask ({name} is not installed): pip install 'trfc[batch]'"
DASK_ALLOWED_FAILURES = 5
"""Deaths of workers holding a task before Dask fails it, on the local cluster."""
WORKER_DIED = (
    "the worker analyzing it died twice (a crash, running out of memory, or killed); "
    "see the Dask worker logs"
)
"""Error of a log whose analysis killed its worker on both tries."""


@dataclass(frozen=True)
class LogTask:
    """One log for a worker: where it is, where its results go, how to analyze it."""

    path: Path
    """The log file (absolute)."""
    key: str
    """Its results folder's name in OUT."""
    out_dir: Path
    """The batch folder OUT (absolute)."""
    settings: AnalysisSettings
    """Analysis settings."""
    channel_map: ChannelMap | None
    """Where the log keeps each canonical signal."""
    settings_hash: str
    """Hash of the settings and the channel map."""
    report: bool = False
    """Also write report.html into the results folder."""
    force: bool = False
    """Analyze it again even if OUT holds its results for the same file and settings."""


@dataclass(frozen=True)
class LogOutput:
    """What a job's analysis returns besides the files it wrote."""

    sha256: str | None
    """SHA-256 of the log file as it was read."""
    rows: list[dict[str, Any]]
    """Fleet-table rows of the log (one per friction segment)."""


Analysis = Callable[[LogTask, Path], LogOutput]
"""Analyze `task`'s log and write its results into the given (empty) folder."""
Job = Callable[[LogTask], LogRecord]
"""What runs on a worker for each log; wraps an `Analysis` in `run_job`."""


@dataclass(frozen=True)
class Progress:
    """Where the batch is, after each log."""

    total: int
    """Logs to analyze in this run (those done before not counted)."""
    done: int
    """Logs finished in this run, failed ones included."""
    failed: int
    """Logs that failed in this run."""
    skipped: int
    """Logs done before, with the same settings and unchanged files."""
    elapsed_s: float
    """Time since the first log was submitted [s]."""
    record: LogRecord | None = None
    """The log that just finished (None for the first report)."""
    dashboard: str | None = None
    """Link to the Dask dashboard, if the scheduler serves one."""
    workers: int = 0
    """Workers of the cluster when the batch started."""


@dataclass(frozen=True)
class BatchResult:
    """What a batch run did, and every log OUT holds for these settings."""

    records: list[LogRecord]
    """Every record in OUT for the settings (this run's and earlier runs')."""
    ran: int
    """Logs analyzed in this run."""
    failed: int
    """Logs that failed in this run."""
    skipped: int
    """Logs skipped as done before."""
    interrupted: bool
    """Whether Ctrl-C stopped the run before every log was analyzed."""
    elapsed_s: float
    """Wall time of the run [s]."""
    workers: int
    """Workers of the cluster."""
    settings_hash: str
    """Hash of the settings."""


# ---------------------------------------------------------------- which logs


def find_logs(
    items: Sequence[str], *, from_file: Path | None = None, exclude: Path | None = None
) -> list[Path]:
    """The log files named by `items` (files, folders, glob patterns) and by `from_file`.

    Folders are searched recursively for files of a known log suffix (hidden folders and
    `exclude`, the output folder, skipped). Lines of `from_file` are paths or patterns,
    relative to its folder; blank lines and ``#`` comments are ignored; a listed file that
    is missing is kept, and fails as that log. Paths are made absolute, duplicates dropped,
    order kept.

    Raises:
        UsageError: nothing given, a pattern matching nothing, or a path that does not exist.
        InputFileError: `from_file` cannot be read.
    """
    wanted: list[Path] = []
    for item in items:
        wanted += _expand(item, base=Path.cwd(), exclude=exclude, strict=True)
    if from_file is not None:
        try:
            lines = from_file.read_text(encoding="utf-8").splitlines()
        except OSError as err:
            raise InputFileError(
                f"{from_file}: cannot read the list of logs: {err.strerror}"
            ) from err
        for line in lines:
            text = line.split("#", 1)[0].strip()
            if text:
                wanted += _expand(text, base=from_file.parent, exclude=exclude, strict=False)
    if not items and from_file is None:
        raise UsageError("give logs: files, folders or patterns, or --from LIST.txt")
    unique = list(dict.fromkeys(p.resolve() for p in wanted))
    if not unique:
        raise UsageError(f"no logs ({', '.join(sorted(READERS))}) found in {', '.join(items)}")
    return unique


def _expand(text: str, *, base: Path, exclude: Path | None, strict: bool) -> list[Path]:
    path = Path(text).expanduser()
    path = path if path.is_absolute() else base / path
    if path.is_dir():
        return _logs_in(path, exclude)
    if path.exists() or (not strict and not glob.has_magic(text)):
        return [path]
    if glob.has_magic(text):
        matches = sorted(Path(m) for m in glob.glob(str(path), recursive=True))  # noqa: PTH207
        found = [p for m in matches for p in (_logs_in(m, exclude) if m.is_dir() else [m])]
        if not found and strict:
            raise UsageError(f"{text}: no file matches this pattern")
        return found
    raise UsageError(f"{text}: no such file or folder")


def _logs_in(folder: Path, exclude: Path | None) -> list[Path]:
    skip = exclude.resolve() if exclude is not None else None
    found = []
    for root, dirs, files in os.walk(folder):
        here = Path(root)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and (here / d).resolve() != skip)
        found += [here / f for f in sorted(files) if Path(f).suffix.lower() in READERS]
    return found


def folder_key(path: Path) -> str:
    """The results folder name of a log: its stem and 8 hex digits of its absolute path's hash.

    Stable across runs, and different for two logs of the same name in different folders.
    """
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", path.stem).strip("._") or "log"
    digest = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:8]
    return f"{stem[:80]}-{digest}"


# ---------------------------------------------------------------- on a worker


def run_job(task: LogTask, analysis: Analysis) -> LogRecord:
    """Run `analysis` for one log on a worker, and record what came of it in OUT.

    A log whose file is unchanged (same SHA-256) since a record of the same settings said
    ``ok`` is not analyzed again. Errors become a failed record with their one-line message;
    a third start (the worker died on both tries) is refused as failed.
    """
    t0, cpu0 = time.perf_counter(), time.process_time()
    state = file_state(task.path)
    size, mtime = state if state is not None else (None, None)
    base = LogRecord(
        key=task.key,
        log=str(task.path),
        size_bytes=size,
        mtime_ns=mtime,
        sha256=None,
        settings_hash=task.settings_hash,
        status="failed",
    )
    with counted_start(task.out_dir, task.key) as starts:
        if starts > MAX_STARTS:
            record = replace(base, error=WORKER_DIED)
        else:
            record = _analyzed(task, analysis, base)
        record = replace(
            record,
            seconds=time.perf_counter() - t0,
            cpu_seconds=time.process_time() - cpu0,
            worker=f"{socket.gethostname()}:{os.getpid()}",
        )
        write_record(task.out_dir, record)
    return record


def _analyzed(task: LogTask, analysis: Analysis, base: LogRecord) -> LogRecord:
    try:
        earlier = read_record(task.out_dir, task.key)
        if (
            not task.force
            and earlier is not None
            and earlier.status == "ok"
            and earlier.settings_hash == task.settings_hash
            and (task.out_dir / task.key).is_dir()
            and earlier.sha256 == file_sha256(task.path)
        ):
            return replace(earlier, size_bytes=base.size_bytes, mtime_ns=base.mtime_ns)
        with results_folder(task.out_dir, task.key) as folder:
            output = analysis(task, folder)
        return replace(base, status="ok", sha256=output.sha256, rows=tuple(output.rows))
    except TrfcError as err:
        return replace(base, error=_one_line(str(err)))
    except OSError as err:
        return replace(base, error=_one_line(f"{task.path}: cannot read: {err.strerror or err}"))
    except Exception as err:  # noqa: BLE001 - any failure of one log is that log's, not the batch's
        return replace(base, error=_one_line(f"internal error: {type(err).__name__}: {err}"))


def _one_line(text: str) -> str:
    return " ".join(text.split()) or "failed without a message"


# ---------------------------------------------------------------- the driver


def run_batch(
    logs: Sequence[Path],
    out_dir: Path,
    *,
    job: Job,
    settings: AnalysisSettings,
    channel_map: ChannelMap | None = None,
    report: bool = False,
    scheduler: str | None = None,
    workers: int | None = None,
    force: bool = False,
    on_progress: Callable[[Progress], None] | None = None,
) -> BatchResult:
    """Analyze `logs` into `out_dir` with `job` on Dask workers; see the module docstring.

    Args:
        logs: Log files (absolute paths, as `find_logs` gives).
        out_dir: The batch folder OUT.
        job: What a worker runs per log (`trfc.reports.fleet_job.analyze_job`).
        settings: Analysis settings for every log.
        channel_map: Where the logs keep each canonical signal.
        report: Also write each log's report.html.
        scheduler: Address of a running Dask scheduler; None starts a local cluster.
        workers: Workers of the local cluster (default: the machine's cores).
        force: Analyze every log again, and write into an OUT that is not a batch folder.
        on_progress: Called once when the cluster is up and after each log.

    Raises:
        UsageError: Dask is not installed, or `workers` is below 1.
        OutputExistsError: OUT is not a batch folder, or holds other settings (see `open_out`).
        TrfcError: the scheduler cannot be reached.
    """
    t_start = time.perf_counter()
    out_dir = out_dir.resolve()
    digest = settings_hash(settings, channel_map)
    open_out(out_dir, settings=settings_json(settings, channel_map), digest=digest, force=force)
    remove_partials(out_dir)
    tasks, skipped = _todo(logs, out_dir, settings, channel_map, digest, report=report, force=force)
    ran = failed = n_workers = 0
    interrupted = False
    report_progress = on_progress or (lambda _p: None)
    try:
        if not tasks:  # every log done before: no cluster needed
            report_progress(Progress(0, 0, 0, skipped, 0.0))
        else:
            with _dask_client(scheduler, workers) as client:
                n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
                t0 = time.perf_counter()
                report_progress(
                    Progress(
                        len(tasks),
                        0,
                        0,
                        skipped,
                        0.0,
                        dashboard=_dashboard(client),
                        workers=n_workers,
                    )
                )
                for record in _results(client, job, tasks):
                    ran += 1
                    failed += record.status == "failed"
                    report_progress(
                        Progress(len(tasks), ran, failed, skipped, time.perf_counter() - t0, record)
                    )
    except KeyboardInterrupt:
        interrupted = True
    if scheduler is None or not interrupted:
        remove_partials(out_dir)  # workers of a running cluster may still write theirs
    return BatchResult(
        records=records(out_dir, digest),
        ran=ran,
        failed=failed,
        skipped=skipped,
        interrupted=interrupted,
        elapsed_s=time.perf_counter() - t_start,
        workers=n_workers,
        settings_hash=digest,
    )


def _todo(
    logs: Sequence[Path],
    out_dir: Path,
    settings: AnalysisSettings,
    channel_map: ChannelMap | None,
    digest: str,
    *,
    report: bool,
    force: bool,
) -> tuple[list[LogTask], int]:
    """The tasks of the logs not done yet, and how many were done."""
    tasks: list[LogTask] = []
    skipped = 0
    for path in logs:
        key = folder_key(path)
        earlier = read_record(out_dir, key)
        state = file_state(path)
        if (
            not force
            and earlier is not None
            and earlier.status == "ok"
            and earlier.settings_hash == digest
            and state == (earlier.size_bytes, earlier.mtime_ns)
            and (out_dir / key).is_dir()
        ):
            skipped += 1
            continue
        clear_starts(out_dir, key)
        tasks.append(LogTask(path, key, out_dir, settings, channel_map, digest, report, force))
    return tasks, skipped


def _results(client: Client, job: Job, tasks: list[LogTask]) -> Iterator[LogRecord]:
    """Submit one Dask task per log; yield the records as they complete."""
    from distributed import as_completed  # noqa: PLC0415 - Dask is optional (the batch extra)

    by_key = {}
    futures = []
    for task in tasks:
        future = client.submit(job, task, key=f"trfc-analyze-{task.key}-{uuid.uuid4().hex[:8]}")
        by_key[future.key] = task
        futures.append(future)
    try:
        for future in as_completed(futures):
            task = by_key[future.key]
            try:
                record = future.result()
            except Exception as err:  # noqa: BLE001 - the worker died (KilledWorker) or was lost
                record = _lost(task, err)
            future.release()
            yield record
    finally:
        with contextlib.suppress(Exception):
            client.cancel(futures)


def _lost(task: LogTask, err: Exception) -> LogRecord:
    """The failed record of a log whose task ended without a record (its workers died)."""
    state = file_state(task.path)
    size, mtime = state if state is not None else (None, None)
    name = type(err).__name__
    error = WORKER_DIED if name == "KilledWorker" else _one_line(f"Dask: {name}: {err}")
    record = LogRecord(
        key=task.key,
        log=str(task.path),
        size_bytes=size,
        mtime_ns=mtime,
        sha256=None,
        settings_hash=task.settings_hash,
        status="failed",
        error=error,
    )
    write_record(task.out_dir, record)
    clear_starts(task.out_dir, task.key)
    return record


def local_workers() -> int:
    """Workers of the default local cluster: the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _dask_client(
    scheduler: str | None, workers: int | None
) -> contextlib.AbstractContextManager[Client]:
    """`trfc.pipeline.batch_dask.dask_client`, or a one-line error when Dask is missing."""
    try:
        from trfc.pipeline.batch_dask import dask_client  # noqa: PLC0415 - Dask is optional
    except ImportError as err:
        raise UsageError(MISSING_DASK.format(name=err.name)) from err
    return dask_client(scheduler, workers)


def _dashboard(client: Client) -> str | None:
    with contextlib.suppress(Exception):
        link = client.dashboard_link
        return str(link) if link else None
    return None


def eta_s(progress: Progress) -> float:
    """Seconds until every log is done, at this run's mean rate so far (NaN before the first)."""
    if progress.done == 0 or progress.elapsed_s <= 0:
        return math.nan
    return (progress.total - progress.done) * progress.elapsed_s / progress.done
