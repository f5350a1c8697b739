"""trfc batch: two workers against one on the same logs, and the batch's per-log overhead.

    python -m benchmarks.bench_batch            # 16 ten-minute logs (simulated once, cached)
    python -m benchmarks.bench_batch --logs 4 --minutes 2    # a quick look

The logs are simulated once into a cache folder (default: $TMPDIR/trfc-bench-batch): `--distinct`
different drives (friction steps, seeds), copied to `--logs` files, since the cost of an
analysis does not depend on which friction a log holds. Then, in the same run:

1. ``trfc batch --workers 1`` and ``trfc batch --workers 2`` on all logs, each into a fresh
   folder, as subprocesses (wall time, cluster start and shutdown included);
2. plain ``trfc analyze LOG -o DIR`` on `--baseline-logs` of them, one subprocess each.

It prints the speed-up of two workers over one (target ≥ 1.7x on 2 cores) and the per-log
overhead of the one-worker batch against plain ``trfc analyze`` (target ≤ 10 %), with the load
average before and after: other processes on the machine take cores from both.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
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


THREAD_LIMITS = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
"""What Dask's nannies set in every worker process (distributed.nanny.pre-spawn-environ)."""


def timed(command: list[str], env: dict[str, str] | None = None) -> float:
    t0 = time.perf_counter()
    result = subprocess.run(  # noqa: S603
        command, capture_output=True, text=True, check=False, env={**os.environ, **(env or {})}
    )
    elapsed = time.perf_counter() - t0
    if result.returncode != 0:
        sys.exit(f"failed ({result.returncode}): {' '.join(command)}\n{result.stderr}")
    return elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=16, help="log files in the batch")
    parser.add_argument("--minutes", type=float, default=10.0, help="length of each log")
    parser.add_argument("--distinct", type=int, default=4, help="different simulated drives")
    parser.add_argument("--baseline-logs", type=int, default=4, help="logs run by plain analyze")
    parser.add_argument(
        "--cache", type=Path, default=Path(tempfile.gettempdir()) / "trfc-bench-batch"
    )
    args = parser.parse_args(argv)

    print(f"before: {load()}")
    logs = cached_logs(
        args.cache, n=args.logs, distinct=min(args.distinct, args.logs), minutes=args.minutes
    )
    size = sum(p.stat().st_size for p in logs) / 1e6
    print(f"{len(logs)} logs of {args.minutes:g} min ({size:.0f} MB) in {logs[0].parent}")
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as scratch:
        work = Path(scratch)
        wall = {}
        for workers in (1, 2):
            out = work / f"out-{workers}"
            command = [
                *TRFC,
                "batch",
                str(logs[0].parent),
                "-o",
                str(out),
                "--workers",
                str(workers),
            ]
            wall[workers] = timed(command)
            print(
                f"trfc batch --workers {workers}: {wall[workers]:.1f} s ({wall[workers] / len(logs):.2f} s per log)",
                flush=True,
            )
        plain, limited = [], []
        for k, log in enumerate(logs[: args.baseline_logs]):  # interleaved: the same load
            plain.append(timed([*TRFC, "analyze", str(log), "-o", str(work / f"plain-{k}")]))
            command = [*TRFC, "analyze", str(log), "-o", str(work / f"limited-{k}")]
            limited.append(timed(command, THREAD_LIMITS))
        per_log = statistics.median(plain)
        per_log_1 = statistics.median(limited)
        print(
            f"trfc analyze (one process per log, {len(plain)} logs): median {per_log:.2f} s per log"
        )
        print(f"trfc analyze with the workers' one-thread BLAS: median {per_log_1:.2f} s per log")
    speedup = wall[1] / wall[2]
    overhead = (wall[1] / len(logs)) / per_log - 1
    print(f"after: {load()}")
    print(f"speed-up, 2 workers against 1: {speedup:.2f}x (target ≥ 1.7x on 2 free cores)")
    print(
        f"per-log overhead of the 1-worker batch against plain trfc analyze: {100 * overhead:+.1f} % (target ≤ 10 %)"
    )
    overhead_1 = (wall[1] / len(logs)) / per_log_1 - 1
    print(f"  against trfc analyze with the workers' one-thread BLAS: {100 * overhead_1:+.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
