"""Start-up: the command module imports none of the heavy libraries a command may need."""

import gc
import importlib.metadata
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import trfc
from trfc.cli.app import app
from trfc.cli.entry import only_invoked
from trfc.version import __version__
from typer.main import get_command_name
from typer.testing import CliRunner

from benchmarks.bench_speed import HEAVY_MODULES as ANALYZE_HEAVY

HEAVY = ("scipy", "pandas", "pyarrow", "plotly", "viser", "mcap_ros2", "google.protobuf", "rich")


def test_importing_the_cli_imports_no_heavy_library():
    code = f"import sys, trfc.cli.app\nprint(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""  # each of these is imported inside the command that uses it


def test_help_imports_no_heavy_library():
    code = (
        "import sys\nfrom trfc.cli.app import app\n"
        "try:\n    app(['--help'])\nexcept SystemExit:\n    pass\n"
        f"print('loaded:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "Usage: " in out.stdout
    assert out.stdout.strip().endswith("loaded:")  # rich's help formatter is not loaded either


def test_the_version_literal_is_the_installed_one():
    assert trfc.__version__ == __version__ == importlib.metadata.version("trfc")


def _loaded_by_analyze(tmp_path, suffix, modules, drive=("--scenario", "paper")):
    """Which of `modules` `trfc analyze` of a short simulated `suffix` log imports."""
    log = tmp_path / f"drive{suffix}"
    trfc_command = str(Path(sys.executable).with_name("trfc"))
    subprocess.run(
        [trfc_command, "simulate", str(log), *drive, "--duration", "6"],
        check=True,
        capture_output=True,
    )
    code = (
        "import sys\nfrom trfc.cli.app import app\n"
        "try:\n    app(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
        f"print('loaded:' + ','.join(m for m in {modules!r} if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, "analyze", str(log), "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        check=True,
    )
    assert (tmp_path / "out" / "summary.json").exists()  # the analysis ran
    return out.stdout.strip().rsplit("loaded:", 1)[1]


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_analyze_imports_no_scipy_subpackage(tmp_path, suffix):
    assert _loaded_by_analyze(tmp_path, suffix, ANALYZE_HEAVY) == ""


REALISTIC = ("--drive", "realistic", "--mu", "0.8")
"""A drive with every gate's signal (steering angle, lateral acceleration) and sensor faults."""


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
@pytest.mark.parametrize("drive", [("--scenario", "paper"), REALISTIC])
def test_analyze_imports_no_pandas(tmp_path, suffix, drive):
    """pandas (0.3-0.4 s with the pyarrow.compute it imports) is left to the commands that
    need it: the running statistics (`identification.rolling`), the CSV parse
    (`parsers.csv_numbers`) and the result files (`reports.arrow_table`) do without."""
    assert "pandas" in ANALYZE_HEAVY
    loaded = _loaded_by_analyze(tmp_path, suffix, ("pandas", "pyarrow.compute"), drive)
    assert loaded == ""


def test_importing_pauses_the_collector_and_freezes_what_exists():
    from trfc.cli.entry import importing  # noqa: PLC0415

    assert gc.isenabled()
    try:
        with importing():
            assert not gc.isenabled()  # no collections while the modules are made
            made = [[i] for i in range(1000)]  # tracked objects, as an import makes
        assert gc.isenabled()
        assert gc.get_freeze_count() >= len(made)  # out of later collections' reach
    finally:
        gc.unfreeze()  # the rest of the test session collects as usual


def test_importing_leaves_a_disabled_collector_disabled():
    from trfc.cli.entry import importing  # noqa: PLC0415

    gc.disable()
    try:
        with importing():
            pass
        assert not gc.isenabled()
    finally:
        gc.unfreeze()
        gc.enable()


def test_analyze_of_a_csv_log_imports_no_other_reader(tmp_path):
    """The readers' modules load when a log of their kind is read (`registry.Deferred`)."""
    others = ("mcap", "trfc.parsers.mcap_reader", "trfc.parsers.can_reader", "trfc.parsers.dbc")
    assert _loaded_by_analyze(tmp_path, ".csv", others) == ""


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_analyze_without_a_channel_map_imports_no_toml_parser(tmp_path, suffix):
    """tomllib (0.01-0.02 s of regexes) loads with a channel map (`channels.load_channel_map`)."""
    assert _loaded_by_analyze(tmp_path, suffix, ("tomllib",)) == ""


def test_the_command_starts_openblas_with_one_thread(tmp_path):
    """numpy loaded by a command after `entry.main` set the variable: its OpenBLAS has one."""
    code = (
        "import atexit, json, os, sys\n"
        "def report():\n"
        "    from threadpoolctl import threadpool_info\n"
        "    pools = [p['num_threads'] for p in threadpool_info() if p['internal_api'] == 'openblas']\n"
        "    print(json.dumps([os.environ.get('OPENBLAS_NUM_THREADS'), pools]))\n"
        "atexit.register(report)\n"
        "from trfc.cli.entry import main\n"
        "sys.argv = ['trfc', *sys.argv[1:]]\n"
        "main()\n"
    )
    log = tmp_path / "drive.csv"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    command = [sys.executable, "-c", code, "simulate", str(log), "--mu", "0.8", "--duration", "2"]
    out = subprocess.run(command, capture_output=True, text=True, check=True, env=env)
    variable, pools = json.loads(out.stdout.splitlines()[-1])
    assert variable == "1"
    assert pools  # numpy's OpenBLAS was loaded (simulate uses numpy)...
    assert set(pools) == {1}  # ...with one thread


def test_a_blas_thread_count_in_the_environment_is_kept(monkeypatch):
    from trfc.cli.entry import one_blas_thread  # noqa: PLC0415

    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    one_blas_thread()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "3"
    monkeypatch.delenv("OPENBLAS_NUM_THREADS")
    one_blas_thread()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"


END_PROBE = """
import atexit, sys

atexit.register(lambda: print("atexit ran", flush=True))
from trfc.cli.entry import main

sys.argv = ["trfc", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize(("args", "status"), [(["--version"], 0), (["--no-such-option"], 2)])
def test_the_command_ends_after_the_atexit_functions_with_its_status(args, status):
    """From the program's __main__, `main` ends the process itself (`entry.end_process`): the
    atexit functions run, the output is flushed, the status is the command's."""
    out = subprocess.run(
        [sys.executable, "-c", END_PROBE, *args], capture_output=True, text=True, check=False
    )
    assert out.returncode == status
    assert out.stdout.endswith("atexit ran\n")
    if status == 0:
        assert out.stdout.startswith(f"trfc {__version__}")


def test_main_called_from_other_code_raises_systemexit(monkeypatch):
    """A caller that catches SystemExit (not the program's __main__) goes on as before."""
    from trfc.cli.entry import main  # noqa: PLC0415

    monkeypatch.setattr(sys, "argv", ["trfc", "--version"])
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    handler = signal.getsignal(signal.SIGINT)
    try:
        with pytest.raises(SystemExit) as end:
            main()
    finally:
        signal.signal(signal.SIGINT, handler)
        gc.unfreeze()
    assert end.value.code == 0


def test_end_process_returns_while_other_threads_run_or_for_a_message():
    from trfc.cli.entry import end_process  # noqa: PLC0415

    end_process("a message")  # sys.exit prints it: left to the interpreter
    release = threading.Event()
    worker = threading.Thread(target=release.wait)
    worker.start()
    try:
        end_process(0)  # a thread still running: the interpreter joins it first
    finally:
        release.set()
        worker.join()


COMMANDS = [c.name or get_command_name(c.callback.__name__) for c in app.registered_commands]


def test_a_command_run_makes_only_its_own_click_command():
    one = only_invoked(app, ["analyze", "drive.csv", "--force"])
    assert [c.callback.__name__ for c in one.registered_commands] == ["analyze"]
    assert len(app.registered_commands) == len(COMMANDS) > 1  # the app itself is left whole
    for args in (["--help"], ["--version"], ["analyz"], [], ["drive.csv"]):
        assert only_invoked(app, args) is app  # the root's help and suggestions list them all


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("extra", [["--help"], ["--no-such-option"]])
def test_a_command_reads_the_same_in_the_one_command_app(command, extra):
    """Its help, usage and errors, with the whole app and with the one `main` runs."""
    args = [command, *extra]
    whole = CliRunner().invoke(app, args, prog_name="trfc")
    one = CliRunner().invoke(only_invoked(app, args), args, prog_name="trfc")
    assert (one.exit_code, one.output) == (whole.exit_code, whole.output)
    assert f"trfc {command}" in whole.output
