"""Ctrl-C and SIGKILL at random moments of a long analyze: the folder holds the old set or the new.

A subprocess runs `trfc analyze --force` over a folder that already holds another log's results;
at a seeded random moment after trfc says its Ctrl-C handling is in place (`READY`), it gets
SIGINT or SIGKILL. Afterwards the folder must hold exactly the old files or exactly the new ones
(compared byte for byte with reference runs), and beside it at most a temporary folder, which
the next run removes; a SIGINT must give exit code 130 and one line saying which.

The regression tests below make each way the interpreter used to kill an interrupted trfc
(exit -2) happen on purpose, in a small probe command run as ``python -m``.
"""

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import typer
from trfc.atomic import PARTIAL, remove_leftovers
from trfc.cli.app import INTERRUPTED, app, user_errors
from trfc.cli.entry import NOTHING_WRITTEN, READY, Interrupt
from typer.testing import CliRunner

runner = CliRunner()
TRFC = [sys.executable, "-m", "trfc"]
N_RUNS = 6
"""Interrupted runs, SIGINT and SIGKILL in turn (each costs a whole analysis)."""


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _run(args):
    """Start trfc; return the process once it says its Ctrl-C handling is in place."""
    proc = subprocess.Popen(
        [*TRFC, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "TRFC_SAY_READY": "1"},
    )
    assert proc.stderr is not None
    assert proc.stderr.readline() == READY + "\n"
    return proc


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    root = tmp_path_factory.mktemp("kill")
    for name, args in (
        ("old", ["--mu", "0.5", "--duration", "4"]),
        ("long", ["--scenario", "paper", "--duration", "24"]),
    ):
        result = runner.invoke(app, ["simulate", *args, str(root / f"{name}.mcap")])
        assert result.exit_code == 0, result.stderr
    # reference sets, and how long a whole run takes here
    for name in ("old", "long"):
        started = time.monotonic()
        done = subprocess.run(
            [
                *TRFC,
                "analyze",
                str(root / f"{name}.mcap"),
                "-o",
                str(root / f"ref-{name}"),
                "--report",
            ],
            capture_output=True,
            text=True,
            check=False,
        )
        assert done.returncode == 0, done.stderr
    return root, time.monotonic() - started


def test_signal_at_random_moments_leaves_old_or_new_set(logs):
    root, duration = logs
    old, new = _digest(root / "ref-old"), _digest(root / "ref-long")
    rng = np.random.default_rng(20261214)
    outcomes, codes = [], []
    for k in range(N_RUNS):
        work = root / f"run{k}"
        work.mkdir()
        shutil.copytree(root / "ref-old", work / "out")
        sig = (signal.SIGINT, signal.SIGKILL)[k % 2]
        # from the moment trfc is ready to a little past the usual end, so imports, the
        # identification, the write phase and the shut-down are all hit
        delay = float(rng.uniform(0.0, 1.05)) * duration
        proc = _run(
            ["analyze", str(root / "long.mcap"), "-o", str(work / "out"), "--report", "--force"]
        )
        time.sleep(delay)
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=120)
        found = _digest(work / "out") if (work / "out").exists() else None
        assert found in (old, new), f"run {k}: {sig!r} after {delay:.2f} s left {found}"
        beside = [p.name for p in work.iterdir() if p.name != "out"]
        assert all(n.startswith(".out.") and n.endswith(PARTIAL) for n in beside), beside
        if proc.returncode == 0:  # finished before the signal (or it came in the shut-down)
            assert found == new, stderr
            assert stdout.startswith("wrote "), stdout
        elif sig == signal.SIGINT:
            assert proc.returncode == 130, (k, delay, proc.returncode, stderr)
            (line,) = stderr.splitlines()  # one line, no traceback
            if found == old:  # the command's own line, or the one from before it started
                assert line in (
                    f"trfc: interrupted: nothing written, {work / 'out'} keeps its previous results",
                    f"trfc: interrupted: {NOTHING_WRITTEN}",
                ), line
            else:
                assert (
                    line.startswith(
                        f"trfc: interrupted: {work / 'out'} holds the complete new results"
                    )
                    or line == f"trfc: interrupted: {INTERRUPTED}"
                ), line
        else:
            assert proc.returncode == -signal.SIGKILL, (proc.returncode, stderr)
        outcomes.append("new" if found == new else "old")
        codes.append(proc.returncode)
        # what the killed run left beside the folder goes (the next run does this first) ...
        remove_leftovers(work / "out")
        assert [p.name for p in work.iterdir()] == ["out"]
    # ... and a whole run then writes the new set over an interrupted folder
    done = subprocess.run(
        [*TRFC, "analyze", str(root / "long.mcap"), "-o", str(work / "out"), "--report", "--force"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert _digest(work / "out") == new
    # the moments did interrupt runs, Ctrl-C among them (a test that cannot fail is a defect)
    assert "old" in outcomes
    assert 130 in codes, codes


def test_sigint_during_analysis_says_nothing_was_written(logs, tmp_path):
    root, duration = logs
    shutil.copytree(root / "ref-old", tmp_path / "out")
    proc = _run(
        ["analyze", str(root / "long.mcap"), "-o", str(tmp_path / "out"), "--report", "--force"]
    )
    time.sleep(0.3 * duration)  # the identification takes most of a run, writing the rest
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert _digest(tmp_path / "out") == _digest(root / "ref-old")
    assert proc.returncode == 130, (proc.returncode, stderr)
    assert (
        stderr
        == f"trfc: interrupted: nothing written, {tmp_path / 'out'} keeps its previous results\n"
    )


PROBE = """
import atexit, os, signal, sys
from trfc.cli import app as cli


def interrupt():
    os.kill(os.getpid(), signal.SIGINT)


@cli.app.command("in-exec")
def in_exec() -> None:
    # dataclasses and namedtuple run exec() of a string: an interrupt inside that code
    with cli.user_errors("nothing written, probe"):
        exec("interrupt()\\nfor _ in range(10**6): pass", {"interrupt": interrupt})


class AtTeardown:
    def __del__(self, kill=os.kill, pid=os.getpid(), sig=signal.SIGINT):
        kill(pid, sig)


KEPT = []


@cli.app.command("finish")
def finish(when: str) -> None:
    if when == "atexit":
        atexit.register(interrupt)
    else:  # deleted when the interpreter tears the modules down, after its signal handling
        KEPT.append(AtTeardown())
    print("done")


cli.main()
"""


def _probe(tmp_path, *args):
    (tmp_path / "trfc_probe.py").write_text(PROBE, encoding="utf-8")
    return subprocess.run(
        [sys.executable, "-m", "trfc_probe", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_interrupt_inside_exec_code_still_gives_130_and_the_line(tmp_path):
    # CPython marks a builtin KeyboardInterrupt that leaves exec()'d code as unhandled, even
    # when it is caught later, and `python -m` then killed itself with SIGINT (exit -2)
    done = _probe(tmp_path, "in-exec")
    assert (done.returncode, done.stderr) == (130, "trfc: interrupted: nothing written, probe\n")


@pytest.mark.parametrize("when", ["atexit", "teardown"])
def test_sigint_in_the_shut_down_changes_nothing(tmp_path, when):
    # after the command has said everything: in an atexit function a KeyboardInterrupt
    # printed a traceback; in the module teardown SIGINT had its default action back (-2)
    done = _probe(tmp_path, "finish", when)
    assert (done.returncode, done.stdout, done.stderr) == (0, "done\n", "")


def test_interrupt_a_library_turned_into_another_error_counts_as_interrupt(capsys):
    # a pybind11 module interrupted during its import raises this, the interrupt as cause
    with pytest.raises(typer.Exit) as stop, user_errors("nothing written, probe"):
        raise ImportError("initialization failed") from Interrupt()
    assert stop.value.exit_code == 130
    assert capsys.readouterr().err == "trfc: interrupted: nothing written, probe\n"


def test_a_plain_error_is_not_taken_for_an_interrupt():
    with pytest.raises(ImportError, match="no module"), user_errors():
        raise ImportError("no module")
