"""`trfc analyze` and `trfc demo` end to end: files, columns, reruns, bad input."""

import json
import math
import threading

import numpy as np
import pandas as pd
import pytest
from trfc.cli.app import app
from trfc.pipeline.analyze import analyze_log, file_sha256
from typer.testing import CliRunner

from tests.parsers.logs import write_ros2_mcap

runner = CliRunner()
CONTRACT = ["time_s", "f0_steer_hz", "f0_wheel_hz", "mu_lateral", "mu_longitudinal", "mu_fused"]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("analyze")
    for args in (
        ["--scenario", "snow", "--duration", "8", "snow.mcap"],
        ["--scenario", "cement", "--duration", "8", "cement.mcap"],
        ["--scenario", "paper", "paper.mcap"],
        ["--scenario", "paper", "paper.csv"],
    ):
        result = runner.invoke(app, ["simulate", *args[:-1], str(folder / args[-1])])
        assert result.exit_code == 0, result.stderr
    result = runner.invoke(
        app,
        [
            "calibrate",
            str(folder / "snow.mcap"),
            str(folder / "cement.mcap"),
            "-o",
            str(folder / "cal.json"),
        ],
    )
    assert result.exit_code == 0, result.stderr
    return folder


@pytest.mark.parametrize("log", ["paper.mcap", "paper.csv"])
def test_analyze_meets_the_contract_and_the_truth(folder, log):
    out = folder / f"out-{log}"
    result = runner.invoke(
        app,
        ["analyze", str(folder / log), "--calibration", str(folder / "cal.json"), "-o", str(out)],
    )
    assert result.exit_code == 0, result.stderr
    table = pd.read_csv(
        out / "results.csv", keep_default_na=False, na_values={c: [""] for c in CONTRACT}
    )
    assert table.columns[:2].tolist() == ["time_s", "f0_steer_hz"]
    assert set(CONTRACT) <= set(table.columns)
    parquet = pd.read_parquet(out / "results.parquet")
    assert table.columns.tolist() == parquet.columns.tolist()
    for column in parquet.columns:
        if not pd.api.types.is_numeric_dtype(parquet[column]):  # flags and fusion: text
            assert table[column].tolist() == parquet[column].tolist(), column
        else:  # written with 9 significant digits
            np.testing.assert_allclose(
                pd.to_numeric(table[column]), parquet[column], rtol=1e-8, err_msg=column
            )
    assert np.all(np.diff(table["time_s"]) > 0)
    summary = json.loads((out / "summary.json").read_text())
    segs = summary["segments"]
    assert [s["mu_ref"] for s in segs] == [0.8, 0.2]
    for seg in segs:
        # 2 % noise, calibration on the same vehicle: steady μ within 0.02 of the truth
        assert abs(seg["fused"]["mean"] - seg["mu_ref"]) < 0.02
        assert seg["fused"]["rmse"] < 0.03
    assert (
        summary["input"]["sha256"]
        == __import__("hashlib").sha256((folder / log).read_bytes()).hexdigest()
    )
    assert summary["calibration"]["source"].endswith("cal.json")
    assert "calibration: " in result.stdout and "fusion: adaptive" in result.stdout


def test_rerun_gives_identical_files(folder):
    outs = []
    for name in ("a", "b"):
        out = folder / f"rerun-{name}"
        assert (
            runner.invoke(
                app,
                [
                    "analyze",
                    str(folder / "paper.mcap"),
                    "--calibration",
                    str(folder / "cal.json"),
                    "-o",
                    str(out),
                ],
            ).exit_code
            == 0
        )
        outs.append(out)
    for file in ("results.csv", "results.parquet", "summary.json"):
        assert (outs[0] / file).read_bytes() == (outs[1] / file).read_bytes(), file


def test_one_thread_gives_the_same_analysis_without_starting_a_thread(folder, monkeypatch):
    log = folder / "paper.mcap"
    pooled = analyze_log(log)  # trfc's thread pool, and the SHA-256 on a thread of its own

    def no_thread(thread):
        raise AssertionError(f"threads=1 started the thread {thread.name}")

    monkeypatch.setattr(threading.Thread, "start", no_thread)
    alone = analyze_log(log, threads=1)
    pd.testing.assert_frame_equal(alone.table, pooled.table)
    assert alone.segments == pooled.segments
    assert alone.input_sha256 == pooled.input_sha256 == file_sha256(log)


def test_existing_results_are_kept(folder):
    out = folder / "kept"
    assert (
        runner.invoke(app, ["analyze", str(folder / "paper.mcap"), "-o", str(out)]).exit_code == 0
    )
    before = (out / "results.csv").read_bytes()
    result = runner.invoke(app, ["analyze", str(folder / "paper.mcap"), "-o", str(out)])
    assert result.exit_code == 1
    assert result.stderr == (
        f"trfc: error: {out} already holds results (results.csv, results.parquet, summary.json, "
        "spectra_steering.parquet, spectra_wheel.parquet, windows_steering.parquet, "
        "windows_wheel.parquet); "
        "pass --force to replace them or choose another folder with -o\n"
    )
    assert (out / "results.csv").read_bytes() == before


def test_default_calibration_is_said(folder, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["analyze", str(folder / "paper.mcap"), "-o", "o1"])
    assert "calibration: paper default (eq. 27: c = 2.4, d = 2.08)" in result.stdout
    (tmp_path / "calibration.json").write_bytes((folder / "cal.json").read_bytes())
    result = runner.invoke(app, ["analyze", str(folder / "paper.mcap"), "-o", "o2"])
    assert "calibration: calibration.json" in result.stdout


def test_log_with_only_the_steering(tmp_path, folder):
    frame = pd.read_csv(folder / "paper.csv").drop(
        columns=["wheel_current [A]", "wheel_speed [rad/s]"]
    )
    frame.to_csv(tmp_path / "steer_only.csv", index=False)
    result = runner.invoke(
        app,
        [
            "analyze",
            str(tmp_path / "steer_only.csv"),
            "--calibration",
            str(folder / "cal.json"),
            "-o",
            str(tmp_path / "o"),
        ],
    )
    assert result.exit_code == 0, result.stderr
    assert "wheel    not identified: no wheel_current or wheel_speed" in result.stdout
    table = pd.read_csv(tmp_path / "o" / "results.csv", keep_default_na=False)
    assert set(table["flags_wheel"]) == {"no_signal"}
    late = table["time_s"] > 4
    assert (table.loc[late, "fusion"].isin(["lateral_only", "none"])).all()
    assert (
        table.loc[late & (table["fusion"] == "lateral_only"), "mu_fused"]
        == table.loc[late & (table["fusion"] == "lateral_only"), "mu_lateral"]
    ).all()


def test_ros2_log_with_a_channel_map(tmp_path):
    log = tmp_path / "ros2.mcap"
    write_ros2_mcap(log, n=800, rate_hz=100.0)
    channel_map = tmp_path / "map.toml"
    channel_map.write_text(
        "[channels]\n"
        'steer_current = { topic = "/eps/motor", field = "current_q" }\n'
        'steer_speed = { topic = "/eps/column", field = "velocity[0]", scale = 0.0174533 }\n'
    )
    result = runner.invoke(
        app, ["analyze", str(log), "--channels", str(channel_map), "-o", str(tmp_path / "o")]
    )
    # random test signals carry no mode, but the log is read, windows are flagged, files written
    assert result.exit_code == 0, result.stderr
    table = pd.read_csv(tmp_path / "o" / "results.csv", keep_default_na=False)
    assert table["flags_steer"].str.len().gt(0).mean() > 0.5


@pytest.mark.parametrize(
    ("setup", "line"),
    [
        (
            "nothing",
            "trfc: error: x.csv: no subsystem can be identified (steering: no steer_current or steer_speed; wheel: no wheel_current or wheel_speed); signals found: speed. Map them with --channels (see trfc inspect)",
        ),
        (
            "short",
            "trfc: error: x.csv: no subsystem can be identified (steering: steer_current has 1 finite sample(s) of 1 (the others are NaN or ±inf); at least 2 are needed (steer_current); wheel: no wheel_current or wheel_speed); signals found: steer_current, steer_speed. Map them with --channels (see trfc inspect)",
        ),
        (
            "badcal",
            "trfc: error: cal.json: not a JSON calibration file: Expecting value: line 1 column 1 (char 0)",
        ),
        ("restart", "trfc: error: --lateral-restart -1: give seconds ≥ 0 (0 turns it off)"),
    ],
)
def test_bad_input(tmp_path, monkeypatch, setup, line):
    monkeypatch.chdir(tmp_path)
    args = ["analyze", "x.csv"]
    if setup == "nothing":
        (tmp_path / "x.csv").write_text("time,speed\n0.0,1\n0.1,1\n")
    elif setup == "short":
        (tmp_path / "x.csv").write_text("time,steer_current,steer_speed\n0.0,1,2\n")
    elif setup == "restart":
        (tmp_path / "x.csv").write_text("time,speed\n0.0,1\n")
        args += ["--lateral-restart=-1"]
    else:
        (tmp_path / "x.csv").write_text("time,speed\n0.0,1\n")
        (tmp_path / "cal.json").write_text("")
        args += ["--calibration", "cal.json"]
    result = runner.invoke(app, args)
    assert result.exit_code == (2 if setup == "restart" else 1)  # 2: a usage error
    assert result.stderr == line + "\n"
    assert not (tmp_path / "trfc-x").exists()


def test_lateral_restart_can_be_turned_off(folder):
    """0 gives the paper's sliding windows: no after_step flags, and the lateral estimate
    lags the 0.8 → 0.2 step at 9 s by about a steering window instead of 0.6 s."""
    lags = {}
    for restart in ("0.6", "0"):
        out = folder / f"restart-{restart}"
        args = ["analyze", str(folder / "paper.mcap"), "--calibration", str(folder / "cal.json")]
        result = runner.invoke(app, [*args, "--lateral-restart", restart, "-o", str(out)])
        assert result.exit_code == 0, result.stderr
        table = pd.read_csv(
            out / "results.csv", keep_default_na=False, na_values={"mu_lateral": [""]}
        )
        summary = json.loads((out / "summary.json").read_text())
        assert summary["fusion"]["lateral_restart_s"] == float(restart)
        assert table["flags_lateral"].str.contains("after_step").any() == (restart != "0")
        late = table[(table["time_s"] > 9.0) & (abs(table["mu_lateral"] - 0.2) > 0.1)]
        lags[restart] = late["time_s"].max() - 9.0
    assert lags["0.6"] < 1.0
    assert lags["0"] > 1.5


def test_demo_writes_everything(tmp_path):
    result = runner.invoke(app, ["demo", str(tmp_path / "d")])
    assert result.exit_code == 0, result.stderr
    for name in (
        "snow.mcap",
        "cement.mcap",
        "paper.mcap",
        "calibration.json",
        "paper/results.csv",
        "paper/summary.json",
    ):
        assert (tmp_path / "d" / name).is_file(), name
    summary = json.loads((tmp_path / "d" / "paper" / "summary.json").read_text())
    for seg in summary["segments"]:
        assert abs(seg["fused"]["mean"] - seg["mu_ref"]) < 0.02
    assert runner.invoke(app, ["demo", str(tmp_path / "d")]).exit_code == 1  # nothing overwritten
    assert runner.invoke(app, ["demo", str(tmp_path / "d"), "--force"]).exit_code == 0
    assert math.isfinite(summary["segments"][1]["fused"]["convergence_s"])


def test_demo_runs_realistic_drives(tmp_path):
    """All effects on (seed 0): the logs carry the curve signals, and the fused μ of the
    settled segments stays within 0.05 (measured 0.014 and 0.018; the lateral estimate alone
    is off by up to 0.07 here, see the README's realistic-drive table)."""
    result = runner.invoke(app, ["demo", str(tmp_path / "d"), "--drive", "realistic"])
    assert result.exit_code == 0, result.stderr
    summary = json.loads((tmp_path / "d" / "paper" / "summary.json").read_text())
    for seg in summary["segments"]:
        assert abs(seg["fused"]["mean"] - seg["mu_ref"]) < 0.05
