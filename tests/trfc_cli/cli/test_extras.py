"""A command whose optional part is not installed says which extra to install, in one line."""

import sys

import pytest
from trfc.cli.app import app
from trfc.cli.extras import needs_extra
from typer.testing import CliRunner

runner = CliRunner()


@pytest.fixture
def without(monkeypatch):
    """Make `import <package>` fail as if the package were not installed."""

    def hide(*packages):
        for name in list(sys.modules):
            if name.split(".")[0] in packages or name.startswith(
                (
                    "trfc.reports.html",
                    "trfc.reports.calibration_html",
                    "trfc.viewer",
                    "trfc.cli.demo",
                )
            ):
                monkeypatch.delitem(sys.modules, name)
        for package in packages:
            monkeypatch.setitem(sys.modules, package, None)

    return hide


def test_report_without_plotly(without, tmp_path):
    without("plotly")
    result = runner.invoke(app, ["report", str(tmp_path)])
    assert result.exit_code == 1
    assert (
        result.stderr
        == "trfc: error: trfc report needs the reports extra: pip install 'trfc[reports]'\n"
    )


def test_demo_without_plotly(without, tmp_path):
    without("plotly")
    result = runner.invoke(app, ["demo", str(tmp_path / "d")])
    assert result.exit_code == 1
    assert (
        result.stderr
        == "trfc: error: trfc demo needs the reports extra: pip install 'trfc[reports]'\n"
    )


def test_view_without_viser(without, tmp_path):
    without("viser")
    result = runner.invoke(app, ["view", str(tmp_path)])
    assert result.exit_code == 1
    assert (
        result.stderr
        == "trfc: error: trfc view needs the viewer extra: pip install 'trfc[viewer]'\n"
    )


def test_analysis_without_the_extras_still_works(without, tmp_path):
    without("plotly", "viser")
    log = tmp_path / "log.csv"
    assert (
        runner.invoke(app, ["simulate", "--mu", "0.8", "--duration", "4", str(log)]).exit_code == 0
    )
    result = runner.invoke(app, ["analyze", str(log), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.stderr
    result = runner.invoke(app, ["analyze", str(log), "-o", str(tmp_path / "out2"), "--report"])
    assert (
        result.stderr
        == "trfc: error: trfc analyze --report needs the reports extra: pip install 'trfc[reports]'\n"
    )
    assert not (tmp_path / "out2").exists()


def test_other_missing_modules_are_not_blamed_on_an_extra():
    with pytest.raises(ModuleNotFoundError), needs_extra("reports", "trfc report"):
        import trfc_no_such_module  # noqa: F401, PLC0415
