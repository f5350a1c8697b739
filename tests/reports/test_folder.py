"""The analysis folder as one set: written whole or not at all, read back typed, errors in one line."""

import errno
import json
import os
import tempfile

import pandas as pd
import pytest
from trfc.atomic import PARTIAL, AtomicFolder, remove_leftovers
from trfc.cli.app import app
from trfc.errors import OutputError, OutputExistsError
from trfc.pipeline.analyze import analyze_log
from trfc.reports.results import FOLDER_FILES, read_results, write_results
from trfc.reports.summary import Summary
from typer.testing import CliRunner

from tests.helpers import simulated

runner = CliRunner()


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture(scope="module")
def analysis():
    log, _ = simulated(profile=((0.0, 0.8), (6.0, 0.2)), duration_s=10.0, noise=0.02, seed=5)
    return analyze_log(log)


@pytest.fixture(scope="module")
def log_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "drive.mcap"
    result = runner.invoke(app, ["simulate", "--mu", "0.8", "--duration", "6", str(path)])
    assert result.exit_code == 0, result.stderr
    return path


def test_results_read_back_as_written(analysis, tmp_path):
    written = write_results(analysis, tmp_path / "out")
    assert [p.name for p in written] == [
        "results.csv",
        "results.parquet",
        "summary.json",
        "spectra_steering.parquet",
        "spectra_wheel.parquet",
        "windows_steering.parquet",
        "windows_wheel.parquet",
    ]
    back = read_results(tmp_path / "out")
    pd.testing.assert_frame_equal(back.table, analysis.table)
    assert back.summary == Summary.from_analysis(analysis)
    assert back.summary.input.sha256 is None  # an in-memory log has no file to hash
    assert back.summary.segments[1].mu_ref == 0.2
    assert set(back.spectra) == {"steering", "wheel"}
    # the JSON round trip is exact: reading and writing again gives the same bytes
    text = (tmp_path / "out" / "summary.json").read_text()
    assert json.dumps(back.summary.to_json(), indent=2, sort_keys=True) + "\n" == text
    assert _names(tmp_path) == ["out"]  # no temporary folder left


def test_summary_without_reference_has_no_error_statistics(tmp_path):
    log, _ = simulated(duration_s=6.0, noise=0.02)
    log.signals.pop("mu_ref")
    data = write_results(analyze_log(log), tmp_path / "o")[2]
    (segment,) = json.loads(data.read_text())["segments"]
    assert segment["mu_ref"] is None and set(segment["fused"]) == {"mean", "std", "valid_fraction"}
    assert read_results(tmp_path / "o").summary.segments[0].fused.rmse is None


def test_report_is_part_of_the_set(analysis, tmp_path):
    written = write_results(analysis, tmp_path / "out", report=True)
    assert written[-1] == tmp_path / "out" / "report.html"
    assert "trfc report: " in written[-1].read_text()


def test_replacing_needs_force_and_keeps_old_set_on_failure(analysis, tmp_path, monkeypatch):
    out = tmp_path / "out"
    write_results(analysis, out)
    before = {n: (out / n).read_bytes() for n in _names(out)}
    with pytest.raises(OutputExistsError, match="already holds results"):
        write_results(analysis, out)

    def full(*_args, **_kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("trfc.reports.results.write_parquet", full)
    with pytest.raises(
        OutputError,
        match=rf"^{out}: no space left on the device; free some or choose another output path$",
    ):
        write_results(analysis, out, force=True)
    assert {n: (out / n).read_bytes() for n in _names(out)} == before
    assert _names(tmp_path) == ["out"]


def test_folder_with_other_files_is_refused(analysis, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(
        OutputExistsError,
        match=rf"^{tmp_path} holds files trfc did not write \(notes\.txt\); give a folder of its own$",
    ):
        write_results(analysis, tmp_path, force=True)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_leftovers_of_dead_runs_are_removed_and_live_ones_kept(tmp_path):
    target = tmp_path / "out"
    dead = tmp_path / f".out.999999999.abc{PARTIAL}"  # no such process
    live = tmp_path / f".out.{os.getpid()}.abc{PARTIAL}"  # this process: alive
    other = tmp_path / f".other.999999999.abc{PARTIAL}"  # beside another folder
    for folder in (dead, live, other):
        folder.mkdir()
        (folder / "results.csv").write_text("x")
    assert remove_leftovers(target) == [dead]
    assert not dead.exists() and live.exists() and other.exists()


def test_failed_swap_leaves_old_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("old")

    def fail_half_way():
        with AtomicFolder(out, names=FOLDER_FILES, force=True) as tmp:
            (tmp / "results.csv").write_text("new")
            raise RuntimeError

    with pytest.raises(RuntimeError):
        fail_half_way()
    assert (out / "results.csv").read_text() == "old"
    assert _names(tmp_path) == ["out"]


# --- output paths through the command: one line naming the path and the fix -----------------


def _analyze(log_file, out, *extra):
    return runner.invoke(app, ["analyze", str(log_file), "-o", str(out), *extra])


def test_existing_file_as_output(log_file, tmp_path):
    out = tmp_path / "results.txt"
    out.write_text("mine")
    result = _analyze(log_file, out)
    assert result.exit_code == 1
    assert (
        result.stderr
        == f"trfc: error: {out}: is a file, not a folder; give a new folder or one trfc wrote\n"
    )
    assert out.read_text() == "mine"


def test_output_under_a_file(log_file, tmp_path):
    (tmp_path / "file").write_text("mine")
    out = tmp_path / "file" / "sub" / "out"
    result = _analyze(log_file, out)
    assert result.exit_code == 1
    assert (
        result.stderr
        == f"trfc: error: {out}: {tmp_path / 'file'} is a file, not a folder; choose another output path\n"
    )


def test_read_only_folder(log_file, tmp_path, monkeypatch):
    # chmod does not stop root (CI runs as root), so the OS's refusal is simulated
    def refuse(*_args, **_kwargs):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(tempfile, "mkdtemp", refuse)
    out = tmp_path / "ro" / "out"
    result = _analyze(log_file, out)
    assert result.exit_code == 1
    assert (
        result.stderr
        == f"trfc: error: {out}: cannot write it (Permission denied); choose another output path\n"
    )
    assert not out.exists()


def test_full_disk_leaves_no_partial_file(log_file, tmp_path, monkeypatch):
    def full(*_args, **_kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("trfc.reports.results.write_csv", full)
    out = tmp_path / "out"
    result = _analyze(log_file, out)
    assert result.exit_code == 1
    assert (
        result.stderr
        == f"trfc: error: {out}: no space left on the device; free some or choose another output path\n"
    )
    assert _names(tmp_path) == []  # neither the folder nor a temporary one
    monkeypatch.undo()
    assert _analyze(log_file, out).exit_code == 0  # so the rerun does not refuse


def test_calibration_output_errors(log_file, tmp_path):
    (tmp_path / "file").write_text("mine")
    out = tmp_path / "file" / "cal.json"
    result = runner.invoke(app, ["calibrate", f"{log_file}:0.8", "-o", str(out)])
    assert result.exit_code == 1
    assert (
        result.stderr
        == f"trfc: error: {out}: {tmp_path / 'file'} is a file, not a folder; choose another output path\n"
    )


def test_folder_given_for_a_file_output(log_file, tmp_path):
    result = runner.invoke(app, ["calibrate", f"{log_file}:0.8", "-o", str(tmp_path)])
    assert result.exit_code == 1
    assert result.stderr == f"trfc: error: {tmp_path}: is a folder, not a file; give a file name\n"


def test_simulated_log_on_a_full_disk_leaves_nothing(tmp_path, monkeypatch):
    def full(*_args, **_kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("trfc.simulation.writers._write_mcap", full)
    out = tmp_path / "log.mcap"
    result = runner.invoke(app, ["simulate", "--mu", "0.8", "--duration", "2", str(out)])
    assert result.exit_code == 1
    assert (
        result.stderr
        == f"trfc: error: {out}: no space left on the device; free some or choose another output path\n"
    )
    assert _names(tmp_path) == []
