"""Start-up: the command module imports none of the heavy libraries a command may need."""

import importlib.metadata
import subprocess
import sys

import trfc
from trfc.version import __version__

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
