"""`trfc batch` from the command line: output lines, exit codes, errors, and Ctrl-C."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pandas as pd
import psutil
import pytest
from trfc.cli.app import app
from trfc.pipeline.batch import folder_key
from trfc.pipeline.batch_store import MANIFEST, read_record
from trfc.reports.results import RESULT_FILES
from typer.testing import CliRunner

from tests.processes import still_running
from tests.trfc_cli.pipeline.batch_logs import simulate_logs, write_bad_logs

runner = CliRunner()


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("batch-cli") / "logs"
    simulate_logs(folder, ("snow.mcap", "cement.mcap"))
    write_bad_logs(folder)["no_signals"].unlink()
    return folder


def test_batch_writes_the_fleet_and_says_what_failed(logs, tmp_path):
    out = tmp_path / "out"
    args = [
        "batch",
        str(logs),
        "-o",
        str(out),
        "--workers",
        "1",
        "--methods",
        "ct",
        "--fusion",
        "paper",
        "--report",
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output
    lines = result.stdout.splitlines()
    assert re.fullmatch(
        r"analyzed 2 logs, 1 failed, 0 done before \(of 3\) in [\d.]+ s on 1 workers", lines[0]
    )
    assert lines[1] == f"wrote {out}/fleet.parquet, {out}/fleet.csv, {out}/fleet.html"
    err = result.stderr.splitlines()
    assert err[0] == "trfc batch: 3 logs to analyze, 1 workers"
    assert re.fullmatch(r"dask dashboard: http://127\.0\.0\.1:\d+/status", err[1])
    assert (
        sum(bool(re.match(r"\[\d/3\] .*: (ok|failed)", line)) for line in err) == 3
    )  # a line per log
    assert err[-1] == f"trfc: error: 1 of 3 logs failed; see {out}/fleet.csv (error column)"
    assert f"failed: {logs}/broken.mcap: broken.mcap: not an MCAP file" in result.stderr
    table = pd.read_csv(out / "fleet.csv")
    assert sorted(table["status"]) == ["failed", "ok", "ok"]
    settings = json.loads((out / MANIFEST / "batch.json").read_text())["settings"]
    assert (settings["methods"], settings["fusion"]["method"]) == (["ct"], "paper")
    snow = out / folder_key(logs / "snow.mcap")
    assert "f0_steer_arx_hz" not in pd.read_parquet(snow / "results.parquet").columns
    assert (snow / "report.html").is_file()  # --report, as analyze writes it

    again = runner.invoke(app, args)  # resumes: the done logs are skipped, the failed one retried
    assert again.exit_code == 1
    assert again.stdout.startswith("analyzed 0 logs, 1 failed, 2 done before (of 3)")
    other = runner.invoke(app, ["batch", str(logs), "-o", str(out), "--workers", "1"])
    assert other.exit_code == 1
    assert other.stderr.startswith(f"trfc: error: {out} holds a batch of other settings")


@pytest.mark.parametrize(
    "case",
    [
        (["nope.mcap"], 2, "trfc: error: nope.mcap: no such file or folder"),
        ([], 2, "trfc: error: give logs: files, folders or patterns, or --from LIST.txt"),
        (["LOGS", "--tau0", "0"], 2, "trfc: error: --tau0 0: the time constant must be positive"),
        (
            ["LOGS", "--methods", "ct,fft"],
            2,
            "trfc: error: unknown method 'fft'; use one of ct, arx, spectral, rls",
        ),
        (["LOGS", "--workers", "0"], 2, "trfc: error: --workers 0: give at least 1"),
        (
            ["LOGS", "--calibration", "missing.json"],
            1,
            "trfc: error: missing.json: no such calibration file; make one with trfc calibrate",
        ),
    ],
)
def test_batch_errors_are_one_line(logs, tmp_path, monkeypatch, case):
    args, code, message = case
    monkeypatch.chdir(tmp_path)
    args = [str(logs) if a == "LOGS" else a for a in args]
    result = runner.invoke(app, ["batch", *args, "-o", str(tmp_path / "out")])
    assert result.exit_code == code
    assert result.stderr.splitlines() == [message]


def test_batch_needs_an_out_folder(logs):
    result = runner.invoke(app, ["batch", str(logs)])
    assert result.exit_code == 2
    assert "Missing option '-o' / '--out'" in result.stderr


def test_ctrl_c_keeps_what_is_done_and_leaves_nothing_half_written(logs, tmp_path):
    many = tmp_path / "many"
    many.mkdir()
    for k in range(6):
        (many / f"snow-{k}.mcap").write_bytes((logs / "snow.mcap").read_bytes())
    out = tmp_path / "out"
    command = [sys.executable, "-m", "trfc", "batch", str(many), "-o", str(out), "--workers", "1"]
    # its own session, so that SIGINT goes to its process group, as Ctrl-C in a terminal does
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 240
        while not list((out / MANIFEST).glob("snow-*.json")) and time.monotonic() < deadline:
            time.sleep(0.2)
        family = psutil.Process(process.pid).children(recursive=True)
        assert family, "the batch started no worker processes"
        os.killpg(process.pid, signal.SIGINT)
        _, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, stderr
    assert "trfc: interrupted:" in stderr
    assert "Traceback" not in stderr
    assert still_running(family, timeout=30) == [], "worker processes outlived the batch"
    done = sorted(p.stem for p in (out / MANIFEST).glob("snow-*.json"))
    assert 1 <= len(done) < 6
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        [*done, MANIFEST, "fleet.csv", "fleet.html", "fleet.parquet"]
    )  # no partial folders
    for key in done:
        assert read_record(out, key).status == "ok"
        assert sorted(p.name for p in (out / key).iterdir()) == sorted(RESULT_FILES)
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]  # no temporary files
    assert len(pd.read_csv(out / "fleet.csv")) == len(done)

    rest = runner.invoke(app, ["batch", str(many), "-o", str(out), "--workers", "1"])
    assert rest.exit_code == 0, rest.output
    assert rest.stdout.startswith(
        f"analyzed {6 - len(done)} logs, 0 failed, {len(done)} done before (of 6)"
    )
