"""trfc batch: two workers against one, against plain `trfc analyze`, and its CPU per log.

    python -m benchmarks.bench_batch            # 16 ten-minute logs (simulated once, cached)
    python -m benchmarks.bench_batch --logs 4 --minutes 2    # a quick look

The logs are simulated once into a cache folder (default: $TMPDIR/trfc-bench-batch): `--distinct`
different drives (friction steps, seeds), copied to `--logs` files, since the cost of an
analysis does not depend on which friction a log holds. Then, in the same run:

1. ``trfc batch --workers 1`` and ``trfc batch --workers 2`` on all logs, each into a fresh
   folder, as subprocesses (wall time: start-up, cluster, fleet table and report, shutdown);
   each log's record in OUT/manifest gives its time and CPU time on its worker, and which
   worker it was;
2. plain ``trfc analyze LOG -o DIR``, one process per log, one after the other, on
   `--baseline-logs` of them (default all): what a user runs without the batch;
3. the library in one process that has imported trfc already (no start-up per log):
   ``trfc.analyze`` + ``trfc.write_results`` as a user calls them, and ``analyze_log(...,
   threads=1)`` as a batch worker runs it, on the same logs.

The RESULTS lines give the targets (on 2 free cores): two workers against one ≥ 1.7x; the
one-worker batch's per-log overhead against plain ``trfc analyze`` ≤ 10 %. Beside them: the
overhead against the library in process (so that the start-up `trfc analyze` pays per log is
not counted as the batch's gain), the throughput a user sees (logs per minute, two workers
against plain ``trfc analyze`` one log after the other), and the load-independent evidence for
the scaling: CPU seconds per log, and the cores each worker used while analyzing (CPU time
over time; two workers can only double one if each uses one core). Wall times are only
meaningful on a quiet machine: the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

TRFC = [sys.executable, "-m", "trfc"]
PROFILES = [
    ((0.8, 0.0), (0.2, 0.5)),
    ((0.2, 0.0),),
    ((0.9, 0.0), (0.15, 1 / 3), (0.4, 2 / 3)),
    ((0.6, 0.0),),
]
"""Friction profiles of the distinct drives, (μ, start as a share of the drive): the paper's
step, snow, three steps, wet asphalt."""


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores"


def cached_logs(cache: Path, *, n: int, distinct: int, minutes: float) -> list[Path]:
    """`n` log files of `minutes` each in `cache`, simulated once (`distinct` drives)."""
    folder = cache / f"logs-{minutes:g}min"
    folder.mkdir(parents=True, exist_ok=True)
    sources = []
    for k in range(distinct):
        path = folder / f"drive-{k}.mcap"
        if not path.exists():
            t0 = time.perf_counter()
            profile = [
                a
                for mu, share in PROFILES[k % len(PROFILES)]
                for a in ("--mu", f"{mu:g}@{share * minutes * 60:g}")
            ]
            args = [
                *profile,
                "--duration",
                f"{minutes * 60:g}",
                "--seed",
                str(k),
                "--encoding",
                "ros2",
            ]
            subprocess.run(  # noqa: S603 - our own command
                [*TRFC, "simulate", *args, str(path)], check=True, capture_output=True
            )
            print(f"simulated {path.name} in {time.perf_counter() - t0:.1f} s", flush=True)
        sources.append(path)
    logs = folder / f"batch-{n}"
    logs.mkdir(exist_ok=True)
    out = []
    for k in range(n):
        path = logs / f"log-{k:02d}.mcap"
        if not path.exists():
            shutil.copyfile(sources[k % distinct], path)
        out.append(path)
    return out


def run(command: list[str], *, cwd: Path | None = None) -> tuple[float, float, str]:
    """Run `command`; its wall time [s], the CPU time of it and its children [s], its stdout."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    result = subprocess.run(  # noqa: S603 - our own commands
        command, capture_output=True, text=True, check=False, cwd=cwd
    )
    elapsed = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        sys.exit(f"failed ({result.returncode}): {' '.join(command)}\n{result.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return elapsed, cpu, result.stdout


def in_process(logs: list[str], out: str, threads: int | None) -> None:
    """Analyze `logs` one after the other in this process; print each one's time, CPU time.

    Run as a subprocess by `main` (``threads`` None: ``trfc.analyze`` as a user calls it;
    1: ``analyze_log(..., threads=1)`` as a batch worker runs it).
    """
    import trfc  # imported before the clock starts
    from trfc.pipeline.analyze import analyze_log

    times = []
    for k, log in enumerate(logs):
        t0, cpu0 = time.perf_counter(), time.process_time()
        analysis = trfc.analyze(log) if threads is None else analyze_log(log, threads=threads)
        trfc.write_results(analysis, Path(out) / f"log-{k}")
        times.append((time.perf_counter() - t0, time.process_time() - cpu0))
    print(json.dumps(times))


def library(logs: list[Path], out: Path, threads: int | None) -> list[tuple[float, float]]:
    """`in_process` in a fresh interpreter: (time, CPU time) per log [s]."""
    code = (
        "import sys; from benchmarks.bench_batch import in_process; "
        f"in_process(sys.argv[3:], sys.argv[1], {threads!r})"
    )
    command = [sys.executable, "-c", code, str(out), "-", *map(str, logs)]
    _, _, stdout = run(command, cwd=Path(__file__).resolve().parents[1])
    return [(wall, cpu) for wall, cpu in json.loads(stdout)]


def manifest(out: Path) -> list[dict[str, object]]:
    """The records of a batch folder (OUT/manifest/<key>.json), as JSON data."""
    paths = sorted((out / "manifest").glob("*.json"))
    return [json.loads(p.read_text(encoding="utf-8")) for p in paths if p.name != "batch.json"]


@dataclass(frozen=True)
class BatchRun:
    """One ``trfc batch`` run, from outside and from its records."""

    wall_s: float
    """Wall time of the command [s]."""
    cpu_s: float
    """CPU time of the command, its cluster and its workers [s]."""
    task_s: float
    """Median time of a log on its worker [s]."""
    task_cpu_s: float
    """Median CPU time of a worker process while it analyzed a log [s]."""
    busy_s: float
    """Time the workers spent analyzing, summed over the logs [s]."""
    workers: dict[str, tuple[int, float, float]]
    """Per worker (host:pid): logs, cores used while analyzing, share of the wall time busy."""


def batch(logs: list[Path], out: Path, workers: int) -> BatchRun:
    """Run ``trfc batch --workers N`` on the logs' folder."""
    command = [*TRFC, "batch", str(logs[0].parent), "-o", str(out), "--workers", str(workers)]
    wall, cpu, _ = run(command)
    found = manifest(out)
    failed = [r for r in found if r["status"] != "ok"]
    if failed or len(found) != len(logs):
        sys.exit(f"trfc batch --workers {workers}: {len(failed)} of {len(found)} logs failed")
    by_worker: dict[str, list[tuple[float, float]]] = {}
    for record in found:
        times = by_worker.setdefault(str(record["worker"]), [])
        times.append((float(record["seconds"]), float(record["cpu_seconds"])))
    every = [t for times in by_worker.values() for t in times]
    return BatchRun(
        wall_s=wall,
        cpu_s=cpu,
        task_s=statistics.median(t for t, _ in every),
        task_cpu_s=statistics.median(c for _, c in every),
        busy_s=sum(t for t, _ in every),
        workers={
            name: (
                len(times),
                sum(c for _, c in times) / sum(t for t, _ in times),
                sum(t for t, _ in times) / wall,
            )
            for name, times in sorted(by_worker.items())
        },
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=16, help="log files in the batch")
    parser.add_argument("--minutes", type=float, default=10.0, help="length of each log")
    parser.add_argument("--distinct", type=int, default=4, help="different simulated drives")
    parser.add_argument(
        "--baseline-logs", type=int, default=0, help="logs run without the batch (0: all)"
    )
    parser.add_argument(
        "--cache", type=Path, default=Path(tempfile.gettempdir()) / "trfc-bench-batch"
    )
    args = parser.parse_args(argv)

    print(f"before: {load()}", flush=True)
    logs = cached_logs(
        args.cache, n=args.logs, distinct=min(args.distinct, args.logs), minutes=args.minutes
    )
    n = len(logs)
    baseline = logs[: args.baseline_logs or n]
    size = sum(p.stat().st_size for p in logs) / 1e6
    print(f"{n} logs of {args.minutes:g} min ({size:.0f} MB) in {logs[0].parent}", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as scratch:
        work = Path(scratch)
        runs = {}
        for workers in (1, 2):
            runs[workers] = b = batch(logs, work / f"out-{workers}", workers)
            print(
                f"trfc batch --workers {workers}: {b.wall_s:.1f} s ({b.wall_s / n:.2f} s per log); "
                f"on its worker a log takes {b.task_s:.2f} s, {b.task_cpu_s:.2f} CPU-s "
                f"(median); the whole command {b.cpu_s / n:.2f} CPU-s per log",
                flush=True,
            )
            for name, (count, cores, busy) in b.workers.items():
                print(
                    f"  worker {name}: {count} logs, {cores:.2f} cores used while analyzing, "
                    f"busy {100 * busy:.0f} % of the batch's wall time"
                )
        plain = [
            run([*TRFC, "analyze", str(log), "-o", str(work / f"plain-{k}")])[:2]
            for k, log in enumerate(baseline)
        ]
        plain_s = statistics.median(w for w, _ in plain)
        plain_cpu = statistics.median(c for _, c in plain)
        print(
            f"plain trfc analyze, one process per log, one after the other ({len(plain)} logs): "
            f"median {plain_s:.2f} s, {plain_cpu:.2f} CPU-s per log (start-up included)",
            flush=True,
        )
        user = library(baseline, work / "library", None)
        alone = library(baseline, work / "library-1", 1)
        lib_s, lib_cpu = (statistics.median(x) for x in zip(*user, strict=True))
        one_s, one_cpu = (statistics.median(x) for x in zip(*alone, strict=True))
        print(
            f"trfc.analyze in process (no start-up, {len(user)} logs): median {lib_s:.2f} s, "
            f"{lib_cpu:.2f} CPU-s per log ({lib_cpu / lib_s:.2f} cores)"
        )
        print(
            f"analyze_log(threads=1) in process, as a worker runs it: median {one_s:.2f} s, "
            f"{one_cpu:.2f} CPU-s per log ({one_cpu / one_s:.2f} cores)",
            flush=True,
        )
    print(f"after: {load()}")
    w1, w2 = runs[1].wall_s, runs[2].wall_s
    fixed = w1 - runs[1].busy_s
    print("RESULTS (targets hold on 2 free cores; compare the load averages above)")
    print(f"speed-up, 2 workers against 1: {w1 / w2:.2f}x (target ≥ 1.7x)")
    longest = max(busy for _, _, busy in runs[2].workers.values()) * w2
    print(
        f"  of the analyzing alone (once-per-batch costs apart): {runs[1].busy_s / longest:.2f}x; "
        f"once per batch: {fixed:.1f} s with 1 worker, {w2 - longest:.1f} s with 2"
    )
    print(
        "per-log overhead of the 1-worker batch against plain trfc analyze: "
        f"{100 * (w1 / n / plain_s - 1):+.1f} % (target ≤ 10 %)"
    )
    print(
        "per-log overhead of the 1-worker batch against trfc.analyze in process: "
        f"{100 * (w1 / n / lib_s - 1):+.1f} %; against analyze_log(threads=1): "
        f"{100 * (w1 / n / one_s - 1):+.1f} %"
    )
    print(
        f"  of it, once per batch (start-up, cluster, fleet table and report, shutdown): "
        f"{fixed / n:.2f} s per log; on the worker, a log "
        f"{100 * (runs[1].task_s / one_s - 1):+.1f} % against analyze_log(threads=1)"
    )
    print(
        f"throughput: 2-worker batch {60 * n / w2:.1f} logs/min, plain trfc analyze one after "
        f"the other {60 / plain_s:.1f} logs/min: {plain_s * n / w2:.2f}x; trfc.analyze in one "
        f"process {60 / lib_s:.1f} logs/min"
    )
    print(
        f"CPU-s per log: on a batch worker {runs[1].task_cpu_s:.2f} (1 worker), "
        f"{runs[2].task_cpu_s:.2f} (2 workers); analyze_log(threads=1) {one_cpu:.2f}; "
        f"trfc.analyze {lib_cpu:.2f}; plain trfc analyze {plain_cpu:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
