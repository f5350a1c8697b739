"""Where the memory of one ``trfc analyze`` goes: peak RSS per phase, what stays, each step's transient.

    python -m benchmarks.memory_phases LOG                # e.g. bench_memory's drive-1h.csv
    python -m benchmarks.memory_phases LOG --steps        # and each identification step (tracemalloc)

Three tables (docs/memory.md quotes them per hour of log, comparing two durations):

- the peak resident set size of each phase of ``analyze_log`` and ``write_results`` in this
  process (sampled every 10 ms; the phases are ``analyze_log``'s ``on_step`` names);
- what the `Analysis` holds once made [MiB]: per subsystem the tracks (every method's
  per-window values and models), the analysis clocks, the gates; the results table, the μ
  estimates, the log's signals (heads only, for a log read block by block);
- with ``--steps``: the traced transient (peak above the start) and what stays of each
  identification step, run serially (``workers=1``): the shared gates (``prepare``), each
  method, and ``assemble`` (the direction check). Arrow's allocations are not traced.
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import shutil
import tempfile
import threading
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import psutil

MIB = 2**20


def held_mib(obj: object, seen: set[int]) -> float:  # noqa: PLR0911 - one return per kind
    """MiB of the numpy arrays and frames reachable from `obj` not counted in `seen` yet."""
    if id(obj) in seen:
        return 0.0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        owner = obj
        while isinstance(owner.base, np.ndarray):
            owner = owner.base
        if owner is not obj and id(owner) in seen:
            return 0.0
        seen.add(id(owner))
        return owner.nbytes / MIB
    if isinstance(obj, pd.DataFrame):
        return float(obj.memory_usage(deep=True).sum()) / MIB
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return sum(held_mib(getattr(obj, f.name), seen) for f in dataclasses.fields(obj))
    if isinstance(obj, dict):
        return sum(held_mib(v, seen) for v in obj.values())
    if isinstance(obj, list | tuple):
        return sum(held_mib(v, seen) for v in obj)
    return 0.0


def phases(log: Path) -> None:
    """Peak RSS per phase, then what the analysis holds."""
    from trfc.pipeline.analyze import analyze_log
    from trfc.reports.results import write_results

    process = psutil.Process()
    phase, peaks, done = ["imports"], {}, threading.Event()

    def sample() -> None:
        while not done.is_set():
            rss = process.memory_info().rss / MIB
            peaks[phase[0]] = max(peaks.get(phase[0], 0.0), rss)
            time.sleep(0.01)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    time.sleep(0.05)
    analysis = analyze_log(log, on_step=lambda step: phase.__setitem__(0, step))
    phase[0] = "made"
    time.sleep(0.05)
    ctypes.CDLL("libc.so.6").malloc_trim(0)
    after = process.memory_info().rss / MIB
    out = Path(tempfile.mkdtemp(prefix="trfc-memory-phases-"))
    try:
        phase[0] = "writing"
        write_results(analysis, out / "r")
        time.sleep(0.05)
    finally:
        done.set()
        sampler.join()
        shutil.rmtree(out, ignore_errors=True)
    print(f"{log.name}: peak RSS per phase [MiB]")
    for name, peak in peaks.items():
        print(f"  {name:16s} {peak:7.0f}")
    print(f"  after analyze_log, freed memory returned (malloc_trim): {after:.0f}")
    seen: set[int] = set()
    print(f"{log.name}: held by the analysis [MiB]")
    for name, sub in analysis.identification.subsystems.items():
        for part in ("tracks", "current", "speed", "torque", "gates", "spectra"):
            print(f"  {name + '.' + part:20s} {held_mib(getattr(sub, part), seen):7.1f}")
    print(f"  {'identification rest':20s} {held_mib(analysis.identification, seen):7.1f}")
    print(f"  {'results table':20s} {held_mib(analysis.table, seen):7.1f}")
    print(f"  {'friction':20s} {held_mib(analysis.friction, seen):7.1f}")
    print(f"  {'log signals':20s} {held_mib(analysis.log, seen):7.1f}")


def steps(log: Path) -> None:
    """Each identification step's traced transient and what it keeps."""
    from trfc.identification import identify as ident
    from trfc.pipeline.analyze import AnalysisSettings, _read
    from trfc.pipeline.blocks import Streaming

    settings = AnalysisSettings()
    data, clocked = _read(log, None, settings, Streaming(), 1)
    tracemalloc.start()
    print(f"{log.name}: identification steps, serial [MiB]: transient (traced peak), kept")

    def traced(label: Callable[..., str], step: Callable[..., Any]) -> Callable[..., Any]:
        def run(*args: Any, **kwargs: Any) -> Any:
            start = tracemalloc.get_traced_memory()[0]
            tracemalloc.reset_peak()
            result = step(*args, **kwargs)
            now, peak = tracemalloc.get_traced_memory()
            print(f"  {label(*args):24s} {(peak - start) / MIB:7.1f} {(now - start) / MIB:7.1f}")
            return result

        return run

    ident._prepare = traced(lambda _d, s, *_: f"prepare {s.name}", ident._prepare)  # noqa: SLF001
    ident._run = traced(lambda p, m: f"{p.settings.name} {m}", ident._run)  # noqa: SLF001
    ident._assemble = traced(lambda p, *_: f"assemble {p.settings.name}", ident._assemble)  # noqa: SLF001
    ident.identify(
        data,
        subsystems=(settings.steering, settings.wheel),
        methods=settings.methods,
        workers=1,
        clocked=clocked,
    )


def main(argv: list[str] | None = None) -> None:
    """Run it (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path)
    parser.add_argument("--steps", action="store_true", help="each identification step too")
    args = parser.parse_args(argv)
    phases(args.log)
    if args.steps:
        steps(args.log)


if __name__ == "__main__":
    main()
