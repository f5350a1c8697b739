"""The fuzz campaign: inputs made from (seed, index), read in memory-limited worker processes.

Input `i` is fully determined by the campaign seed and `i`: its format (round robin over the
registered ones), its seed file and its mutations come from ``default_rng([seed, i])``, so a
failure is reproduced with ``python -m tests.fuzz --seed S --only i --save FILE``.

Each worker runs under ``RLIMIT_AS`` (4 GiB by default) and reads the inputs it is sent
through the format's reader (trfc's registry) and `inspect_lines`; every `analyze_every`-th
input also goes through `analyze_log`. Allowed outcomes: data, or a `TrfcError`. Anything
else is a failure; no answer within the time limit is a hang (the worker is killed and
replaced); a worker that dies is a crash.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
import selectors
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from tests.fuzz.formats import FORMATS, FuzzFormat, mutate

PLUGINS = ("tests.fuzz.mcap_fuzz", "tests.fuzz.csv_fuzz")
"""Modules that register the fuzzed formats (one line each for MDF4, CAN logs, ...)."""
MEMORY_LIMIT = 4 << 30
"""Address-space limit of a worker [bytes]."""
TIME_LIMIT_S = 10.0
"""Longest a single input may take [s]."""


@dataclass
class Finding:
    """One input that broke the rule."""

    index: int
    """Input index (reproduce with --only)."""
    format: str
    """Format name."""
    kind: str
    """``failure`` (another exception), ``hang`` or ``crash``."""
    detail: str
    """Exception type and message, or what happened."""


@dataclass
class Report:
    """What a campaign found."""

    count: int = 0
    """Inputs run."""
    outcomes: Counter[str] = field(default_factory=Counter)
    """``<format> data`` and ``<format> error`` counts."""
    findings: list[Finding] = field(default_factory=list)
    """Failures, hangs and crashes."""
    seconds: float = 0.0
    """Wall time [s]."""

    @property
    def clean(self) -> bool:
        """True when no input broke the rule."""
        return not self.findings

    def lines(self) -> list[str]:
        """A summary for a terminal."""
        out = [
            f"{self.count} inputs in {self.seconds:.1f} s: "
            + ", ".join(f"{k} {v}" for k, v in sorted(self.outcomes.items()))
        ]
        kinds = Counter(f.kind for f in self.findings)
        out.append(
            "clean: no traceback, hang or crash"
            if self.clean
            else "FOUND " + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items()))
        )
        out.extend(f"  #{f.index} {f.format} {f.kind}: {f.detail}" for f in self.findings[:50])
        return out


def load_plugins(plugins: Sequence[str]) -> list[FuzzFormat]:
    """Import the plugin modules; the formats they registered, in order."""
    FORMATS.clear()
    for name in plugins:
        module = importlib.import_module(name)
        importlib.reload(module)  # registration runs again after the clear
    return list(FORMATS.values())


def make_input(
    formats: list[FuzzFormat], seeds: dict[str, list[bytes]], seed: int, index: int
) -> tuple[FuzzFormat, bytes]:
    """The format and bytes of input `index` of campaign `seed`."""
    fmt = formats[index % len(formats)]
    rng = np.random.default_rng([seed, index])
    pool = seeds[fmt.name]
    return fmt, mutate(fmt, pool[int(rng.integers(0, len(pool)))], rng)


def build_seeds(formats: list[FuzzFormat], folder: Path) -> None:
    """Write every format's seed files into `folder/<format>/<k>.bin`."""
    for fmt in formats:
        scratch = folder / f"{fmt.name}-scratch"
        scratch.mkdir(parents=True, exist_ok=True)
        target = folder / fmt.name
        target.mkdir(parents=True, exist_ok=True)
        for k, data in enumerate(fmt.seeds(scratch)):
            (target / f"{k:03d}.bin").write_bytes(data)


def read_seeds(formats: list[FuzzFormat], folder: Path) -> dict[str, list[bytes]]:
    return {
        f.name: [p.read_bytes() for p in sorted((folder / f.name).glob("*.bin"))] for f in formats
    }


def run_one(fmt: FuzzFormat, data: bytes, path: Path, *, analyze: bool) -> str:
    """Read `data` as `fmt` from `path`: ``data`` or ``error``; other exceptions propagate."""
    from trfc.errors import TrfcError  # noqa: PLC0415
    from trfc.parsers.registry import read_log  # noqa: PLC0415
    from trfc.parsers.series import LogData  # noqa: PLC0415
    from trfc.pipeline.inspect import inspect_lines  # noqa: PLC0415

    path.write_bytes(data)
    try:
        log = fmt.read(path) if fmt.read is not None else read_log(path)
        if isinstance(log, LogData):
            inspect_lines(log)
        if analyze:
            from trfc.pipeline.analyze import analyze_log  # noqa: PLC0415

            analyze_log(path)
    except TrfcError:
        return "error"
    return "data"


# -- worker --------------------------------------------------------------------------------


def worker(
    seed: int, plugins: Sequence[str], seeds_dir: Path, memory: int, analyze_every: int
) -> None:
    """Serve input indices from stdin, one JSON line of outcome each on stdout."""
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    warnings.simplefilter("ignore")  # numpy's RuntimeWarnings are not failures
    formats = load_plugins(plugins)
    seeds = read_seeds(formats, seeds_dir)
    scratch = seeds_dir / f"work-{os.getpid()}"  # inside the parent's folder: removed with it
    scratch.mkdir()
    out = sys.stdout
    out.write(json.dumps({"ready": True}) + "\n")  # time limits start from here, not the imports
    out.flush()
    for line in sys.stdin:
        index = int(line)
        fmt, data = make_input(formats, seeds, seed, index)
        analyze = analyze_every > 0 and index % analyze_every == 0
        try:
            outcome, detail = (
                run_one(fmt, data, scratch / f"input{fmt.suffix}", analyze=analyze),
                "",
            )
        except Exception as err:  # noqa: BLE001 - exactly what the campaign looks for
            last = traceback.extract_tb(err.__traceback__)[-1]
            outcome = "failure"
            detail = f"{type(err).__name__}: {str(err)[:200]} (at {Path(last.filename).name}:{last.lineno})"
        out.write(
            json.dumps({"index": index, "format": fmt.name, "outcome": outcome, "detail": detail})
            + "\n"
        )
        out.flush()


# -- parent --------------------------------------------------------------------------------


@dataclass
class _Worker:
    process: subprocess.Popen[str]
    index: int | None = None
    since: float = 0.0
    ready: bool = False


def run(  # noqa: C901 - one scheduling loop: send, collect, time out, replace
    count: int,
    *,
    seed: int = 0,
    start: int = 0,
    workers: int = 1,
    time_limit_s: float = TIME_LIMIT_S,
    memory: int = MEMORY_LIMIT,
    plugins: Sequence[str] = PLUGINS,
    analyze_every: int = 0,
    progress: Callable[[Report], None] | None = None,
    progress_every: int = 1000,
) -> Report:
    """Run inputs `start` .. `start + count - 1` of campaign `seed`."""
    report = Report()
    began = time.monotonic()
    formats = load_plugins(plugins)
    names = [f.name for f in formats]
    with tempfile.TemporaryDirectory(prefix="trfc-fuzz-seeds-") as folder:
        build_seeds(formats, Path(folder))
        command = [
            sys.executable,
            "-m",
            "tests.fuzz.harness",
            "--worker",
            "--seed",
            str(seed),
            "--plugins",
            ",".join(plugins),
            "--seeds",
            folder,
            "--memory",
            str(memory),
            "--analyze-every",
            str(analyze_every),
        ]
        pending = list(range(start + count - 1, start - 1, -1))
        pool = [_spawn(command) for _ in range(max(1, workers))]
        selector = selectors.DefaultSelector()
        for w in pool:
            selector.register(_out(w), selectors.EVENT_READ, w)
        try:
            while pending or any(w.index is not None for w in pool):
                for w in pool:
                    if w.ready and w.index is None and pending:
                        w.index, w.since = pending.pop(), time.monotonic()
                        _send(w, w.index)
                for key, _ in selector.select(timeout=0.2):
                    w = key.data
                    line = _out(w).readline()
                    if not line:  # the worker died
                        code = w.process.wait()
                        _record_crash(report, w, names, f"worker exited with {code}")
                        selector.unregister(_out(w))
                        _replace(w, command, selector)
                        continue
                    result = json.loads(line)
                    if "ready" in result:
                        w.ready = True
                        continue
                    _record(report, result)
                    w.index = None
                    if progress and report.count % progress_every == 0:
                        report.seconds = time.monotonic() - began
                        progress(report)
                now = time.monotonic()
                for w in pool:
                    if w.index is not None and now - w.since > time_limit_s:
                        report.findings.append(
                            Finding(
                                w.index,
                                names[w.index % len(names)],
                                "hang",
                                f"no answer in {time_limit_s:g} s",
                            )
                        )
                        report.count += 1
                        selector.unregister(_out(w))
                        _kill(w)
                        w.index = None
                        _replace(w, command, selector)
        finally:
            for w in pool:
                _kill(w)
    report.seconds = time.monotonic() - began
    return report


def _spawn(command: list[str]) -> _Worker:
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    process = subprocess.Popen(
        command,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
        start_new_session=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    return _Worker(process)


def _out(w: _Worker) -> IO[str]:
    assert w.process.stdout is not None
    return w.process.stdout


def _send(w: _Worker, index: int) -> None:
    assert w.process.stdin is not None
    w.process.stdin.write(f"{index}\n")
    w.process.stdin.flush()


def _kill(w: _Worker) -> None:
    if w.process.poll() is None:
        os.killpg(w.process.pid, signal.SIGKILL)
    w.process.wait()
    for pipe in (w.process.stdin, w.process.stdout):
        if pipe is not None:
            pipe.close()


def _replace(w: _Worker, command: list[str], selector: selectors.BaseSelector) -> None:
    _kill(w)
    fresh = _spawn(command)
    w.process, w.ready = fresh.process, False
    selector.register(_out(w), selectors.EVENT_READ, w)


def _record(report: Report, result: dict[str, str]) -> None:
    report.count += 1
    if result["outcome"] == "failure":
        report.findings.append(
            Finding(int(result["index"]), result["format"], "failure", result["detail"])
        )
    else:
        report.outcomes[f"{result['format']} {result['outcome']}"] += 1


def _record_crash(report: Report, w: _Worker, names: list[str], detail: str) -> None:
    if w.index is None:
        return
    report.count += 1
    report.findings.append(Finding(w.index, names[w.index % len(names)], "crash", detail))
    w.index = None


def reproduce(seed: int, index: int, save: Path | None, plugins: Sequence[str] = PLUGINS) -> str:
    """Run input `index` in this process (tracebacks show), optionally saving it."""
    formats = load_plugins(plugins)
    with tempfile.TemporaryDirectory() as folder:
        build_seeds(formats, Path(folder))
        seeds = read_seeds(formats, Path(folder))
        fmt, data = make_input(formats, seeds, seed, index)
        if save is not None:
            save.write_bytes(data)
        return f"#{index} {fmt.name}: " + run_one(
            fmt, data, Path(folder) / f"input{fmt.suffix}", analyze=True
        )


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m tests.fuzz`: run a campaign (exit 1 if it found anything)."""
    parser = argparse.ArgumentParser(prog="python -m tests.fuzz", description=__doc__)
    parser.add_argument("--count", type=int, default=2000, help="inputs to run")
    parser.add_argument("--seed", type=int, default=0, help="campaign seed")
    parser.add_argument("--start", type=int, default=0, help="first input index")
    parser.add_argument("--workers", type=int, default=1, help="worker processes")
    parser.add_argument("--time-limit", type=float, default=TIME_LIMIT_S, help="seconds per input")
    parser.add_argument(
        "--memory-gib",
        type=float,
        default=MEMORY_LIMIT / 2**30,
        help="address-space limit per worker",
    )
    parser.add_argument(
        "--analyze-every", type=int, default=500, help="also analyze every N-th input (0: never)"
    )
    parser.add_argument("--only", type=int, help="reproduce one input in this process")
    parser.add_argument("--save", type=Path, help="with --only: write the input to this file")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--plugins", default=",".join(PLUGINS), help="modules registering formats")
    parser.add_argument("--seeds", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--memory", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    plugins = tuple(p for p in args.plugins.split(",") if p)
    if args.worker:
        worker(args.seed, plugins, args.seeds, args.memory, args.analyze_every)
        return 0
    if args.only is not None:
        sys.stdout.write(reproduce(args.seed, args.only, args.save, plugins) + "\n")
        return 0

    def show(report: Report) -> None:
        sys.stdout.write(report.lines()[0] + "\n")
        sys.stdout.flush()

    report = run(
        args.count,
        seed=args.seed,
        start=args.start,
        workers=args.workers,
        time_limit_s=args.time_limit,
        memory=int(args.memory_gib * 2**30),
        plugins=plugins,
        analyze_every=args.analyze_every,
        progress=show,
    )
    sys.stdout.write("\n".join(report.lines()) + "\n")
    return 0 if report.clean else 1


if __name__ == "__main__":
    sys.exit(main())
