"""Start-up: the command module imports none of the heavy libraries a command may need."""

import gc
import importlib.metadata
import subprocess
import sys
from pathlib import Path

import pytest
import trfc
from trfc.version import __version__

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


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_analyze_imports_no_scipy_subpackage(tmp_path, suffix):
    log = tmp_path / f"drive{suffix}"
    trfc_command = str(Path(sys.executable).with_name("trfc"))
    subprocess.run(
        [trfc_command, "simulate", str(log), "--scenario", "paper", "--duration", "6"],
        check=True,
        capture_output=True,
    )
    code = (
        "import sys\nfrom trfc.cli.app import app\n"
        "try:\n    app(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
        f"print('loaded:' + ','.join(m for m in {ANALYZE_HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, "analyze", str(log), "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        check=True,
    )
    assert (tmp_path / "out" / "summary.json").exists()  # the analysis ran
    assert out.stdout.strip().endswith("loaded:")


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
    log = tmp_path / "drive.csv"
    trfc_command = str(Path(sys.executable).with_name("trfc"))
    subprocess.run(
        [trfc_command, "simulate", str(log), "--scenario", "paper", "--duration", "6"],
        check=True,
        capture_output=True,
    )
    others = ("mcap", "trfc.parsers.mcap_reader", "trfc.parsers.can_reader", "trfc.parsers.dbc")
    code = (
        "import sys\nfrom trfc.cli.app import app\n"
        "try:\n    app(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
        f"print('loaded:' + ','.join(m for m in {others!r} if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, "analyze", str(log), "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        check=True,
    )
    assert (tmp_path / "out" / "summary.json").exists()  # the analysis ran
    assert out.stdout.strip().endswith("loaded:")
