"""The batch engine: which logs, resuming, fault isolation, on a real Dask LocalCluster."""

import dataclasses
import json
import math
import os
import re
import shutil
import socket

import pytest
from trfc.errors import InputFileError, LogFormatError, OutputExistsError, UsageError
from trfc.friction.calibration import PAPER_DEFAULT
from trfc.parsers.channels import ChannelSpec
from trfc.parsers.registry import READERS
from trfc.pipeline import batch_dask
from trfc.pipeline.analyze import AnalysisSettings, analyze_log
from trfc.pipeline.batch import (
    MAX_STARTS,
    WORKER_DIED,
    LogOutput,
    LogTask,
    find_logs,
    folder_key,
    run_batch,
    run_job,
)
from trfc.pipeline.batch_dask import dask_client
from trfc.pipeline.batch_store import (
    MANIFEST,
    LogRecord,
    open_out,
    read_record,
    remove_partials,
    results_folder,
    settings_hash,
)
from trfc.reports.fleet_job import analyze_job
from trfc.reports.results import RESULT_FILES, write_results

from tests.trfc_cli.pipeline.batch_logs import dying_job, simulate_logs, write_bad_logs

# ---------------------------------------------------------------- which logs


def test_find_logs_takes_files_folders_patterns_and_lists(tmp_path, monkeypatch):
    for name in ("a/x.mcap", "a/deep/y.csv", "a/.hidden/z.mcap", "a/notes.pdf", "b/w.MCAP"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("")
    out = tmp_path / "a" / "out"
    out.mkdir()
    (out / "results.csv").write_text("")  # a batch folder inside the inputs is not searched
    listed = tmp_path / "list.txt"
    listed.write_text("# logs of day 2\n\nb/w.MCAP  # relative to the list\nb/missing.mcap\n")
    monkeypatch.chdir(tmp_path)
    found = find_logs(
        ["a", "b/*.MCAP", str(tmp_path / "a" / "x.mcap")], from_file=listed, exclude=out
    )
    assert found == [
        tmp_path / "a" / "x.mcap",
        tmp_path / "a" / "deep" / "y.csv",
        tmp_path / "b" / "w.MCAP",
        tmp_path / "b" / "missing.mcap",  # a listed file that is missing fails as that log
    ]


def test_find_logs_errors(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty").mkdir()
    with pytest.raises(
        UsageError, match=r"^give logs: files, folders or patterns, or --from LIST.txt$"
    ):
        find_logs([])
    with pytest.raises(UsageError, match=r"^nope.mcap: no such file or folder$"):
        find_logs(["nope.mcap"])
    with pytest.raises(UsageError, match=r"^runs/\*\*/\*.mcap: no file matches this pattern$"):
        find_logs(["runs/**/*.mcap"])
    suffixes = ", ".join(sorted(READERS))  # every registered reader's suffix
    with pytest.raises(UsageError, match=rf"^no logs \({re.escape(suffixes)}\) found in empty$"):
        find_logs(["empty"])
    with pytest.raises(
        InputFileError, match=r"list.txt: cannot read the list of logs: No such file"
    ):
        find_logs([], from_file=tmp_path / "list.txt")


def test_folder_keys_are_stable_and_tell_same_named_logs_apart(tmp_path):
    day1, day2 = tmp_path / "day 1" / "snow.mcap", tmp_path / "day2" / "snow.mcap"
    assert folder_key(day1) == folder_key(tmp_path / "day 1" / ".." / "day 1" / "snow.mcap")
    assert folder_key(day1) != folder_key(day2)
    assert folder_key(day1).startswith("snow-")
    assert folder_key(tmp_path / "drive #7 (wet).csv").startswith("drive_7_wet-")


def test_settings_hash_follows_what_decides_the_results():
    base = AnalysisSettings()
    digest = settings_hash(base, None)
    moved = dataclasses.replace(PAPER_DEFAULT, source="elsewhere/calibration.json")
    assert settings_hash(dataclasses.replace(base, calibration=moved), None) == digest
    lateral = dataclasses.replace(PAPER_DEFAULT.lateral, c=2.5)
    other = dataclasses.replace(PAPER_DEFAULT, lateral=lateral)
    assert settings_hash(dataclasses.replace(base, calibration=other), None) != digest
    assert settings_hash(dataclasses.replace(base, method="arx"), None) != digest
    channel_map = {"steer_current": ChannelSpec("steer_current", topic="/eps/motor")}
    assert settings_hash(base, channel_map) != digest


# ---------------------------------------------------------------- the batch folder


def test_open_out_refuses_foreign_folders_and_other_settings(tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.pdf").write_text("")
    with pytest.raises(
        OutputExistsError,
        match=r"foreign exists and is not a trfc batch folder \(no manifest/batch.json\); choose another -o or pass --force to write into it$",
    ):
        open_out(foreign, settings={}, digest="aaaa", force=False)
    out = tmp_path / "out"
    open_out(out, settings={}, digest="aaaa", force=False)
    open_out(out, settings={}, digest="aaaa", force=False)  # the same settings again: fine
    with pytest.raises(
        OutputExistsError,
        match=r"out holds a batch of other settings \(settings hash aaaa, now bbbb\); choose another -o, or pass --force to analyze every log again with these settings$",
    ):
        open_out(out, settings={}, digest="bbbb", force=False)
    open_out(out, settings={}, digest="bbbb", force=True)
    assert json.loads((out / MANIFEST / "batch.json").read_text())["settings_hash"] == "bbbb"


def test_a_results_folder_appears_whole_or_not_at_all(tmp_path):
    def crash_while_writing():
        with results_folder(tmp_path, "log-1") as folder:
            (folder / "results.csv").write_text("half")
            raise RuntimeError

    with pytest.raises(RuntimeError):
        crash_while_writing()
    assert list(tmp_path.iterdir()) == []
    with results_folder(tmp_path, "log-1") as folder:
        (folder / "results.csv").write_text("first")
    with results_folder(tmp_path, "log-1") as folder:
        (folder / "results.csv").write_text("second")
    assert [p.name for p in tmp_path.iterdir()] == ["log-1"]
    assert (tmp_path / "log-1" / "results.csv").read_text() == "second"
    (tmp_path / ".partial-log-2-x").mkdir()  # what a killed worker leaves
    remove_partials(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["log-1"]


def _task(tmp_path, name="a.mcap"):
    log = tmp_path / name
    log.write_text("log")
    (tmp_path / "out" / MANIFEST).mkdir(parents=True, exist_ok=True)
    return LogTask(log, folder_key(log), tmp_path / "out", AnalysisSettings(), None, "h1")


def test_run_job_records_errors_as_one_line_and_refuses_a_third_start(tmp_path):
    task = _task(tmp_path)

    def bad_file(task, _folder):
        raise LogFormatError(f"{task.path.name}: not an MCAP file\n(second line)")

    record = run_job(task, bad_file)
    assert (record.status, record.error) == ("failed", "a.mcap: not an MCAP file (second line)")
    assert read_record(task.out_dir, task.key) == record
    assert not (task.out_dir / task.key).exists()

    def bug(_task, _folder):
        return {}["missing"]

    assert run_job(task, bug).error == "internal error: KeyError: 'missing'"

    starts = task.out_dir / MANIFEST / f"{task.key}.starts"
    starts.write_text(str(MAX_STARTS))  # two starts whose workers died
    record = run_job(task, bad_file)
    assert record.error == WORKER_DIED
    assert not starts.exists()


def test_run_job_skips_an_unchanged_log_done_before(tmp_path):
    task = _task(tmp_path)
    calls = []

    def analysis(task, folder):
        calls.append(task.key)
        (folder / "results.csv").write_text("x")
        return LogOutput(
            sha256=__import__("hashlib").sha256(b"log").hexdigest(), rows=[{"segment": 0}]
        )

    first = run_job(task, analysis)
    second = run_job(task, analysis)
    assert calls == [task.key]
    assert second.status == "ok"
    assert second.rows == first.rows
    run_job(dataclasses.replace(task, force=True), analysis)  # --force: analyzed again
    assert calls == [task.key, task.key]
    task.path.write_text("log, edited")
    run_job(task, analysis)
    assert calls == [task.key, task.key, task.key]


# ---------------------------------------------------------------- on a LocalCluster


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """Three simulated logs and two bad ones, a calibration from the snow and cement ones."""
    folder = tmp_path_factory.mktemp("campaign")
    logs = simulate_logs(folder / "logs")
    bad = write_bad_logs(folder / "logs")
    from trfc.pipeline.calibrate import calibrate_logs  # noqa: PLC0415

    calibration = calibrate_logs([(logs[0], None), (logs[1], None)])
    settings = AnalysisSettings(calibration=dataclasses.replace(calibration, source="fitted"))
    out = folder / "out"
    paths = find_logs([str(folder / "logs")])
    result = run_batch(paths, out, job=analyze_job, settings=settings, workers=2)
    return {
        "folder": folder,
        "logs": logs,
        "bad": bad,
        "out": out,
        "result": result,
        "settings": settings,
        "paths": paths,
    }


def test_each_log_gets_the_folder_analyze_writes(campaign, tmp_path):
    result, out = campaign["result"], campaign["out"]
    assert (result.ran, result.failed, result.skipped, result.interrupted) == (5, 2, 0, False)
    assert result.workers == 2
    for log in campaign["logs"]:
        mine = tmp_path / log.stem
        write_results(analyze_log(log, settings=campaign["settings"]), mine)
        batch = out / folder_key(log)
        for name in RESULT_FILES:
            assert (batch / name).read_bytes() == (mine / name).read_bytes(), (log.name, name)
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == sorted(
        [MANIFEST, *(folder_key(p) for p in campaign["logs"])]
    )


def test_records_say_which_worker_took_how_long(campaign):
    records = campaign["result"].records
    workers = {r.worker for r in records}
    assert 1 <= len(workers) <= 2  # the cluster's two worker processes, neither this one
    for worker in workers:
        host, pid = worker.rsplit(":", 1)
        assert (host, pid != str(os.getpid())) == (socket.gethostname(), True)
    for record in records:
        assert record.seconds > 0
        assert record.cpu_seconds > 0
        back = read_record(campaign["out"], record.key)  # as the manifest holds it
        assert (back.cpu_seconds, back.worker) == (record.cpu_seconds, record.worker)
    old = {k: v for k, v in records[0].to_json().items() if k not in ("cpu_seconds", "worker")}
    assert math.isnan(LogRecord.from_json(old).cpu_seconds)  # a record of an earlier version


def test_fleet_rows_hold_the_known_friction(campaign):
    by_name = {r.log.rsplit("/", 1)[-1]: r for r in campaign["result"].records}
    truth = {"snow.mcap": 0.2, "cement.mcap": 0.8, "wet-asphalt_veh-7.csv": 0.6}
    for name, mu in truth.items():
        (row,) = by_name[name].rows
        assert row["mu_ref"] == mu
        # the fused steady mean of a 6 s simulated log at 2 % sensor noise: within 0.03 of the
        # truth (the demo's segments are within 0.001; a short log has few steady windows)
        assert row["mu_fused_mean"] == pytest.approx(mu, abs=0.03), name
        assert row["mu_fused_valid"] > 0.9
    assert by_name["snow.mcap"].rows[0]["surface"] == "snow"
    assert by_name["snow.mcap"].rows[0]["surface_source"] == "metadata trfc.simulation.scenario"
    csv_row = by_name["wet-asphalt_veh-7.csv"].rows[0]
    assert (csv_row["surface"], csv_row["surface_source"]) == ("wet-asphalt", "file name")
    assert (csv_row["vehicle"], csv_row["vehicle_source"]) == ("7", "file name")
    assert by_name["snow.mcap"].rows[0]["vehicle"] == "paper"  # the simulated vehicle's name
    # the simulator starts its logs at 2026-01-01 UTC; t = 0 is the first (jittered) sample
    assert by_name["snow.mcap"].rows[0]["start_time"].startswith("2026-01-01T00:00:00.000")


def test_bad_logs_fail_alone_with_their_one_line_error(campaign):
    by_name = {r.log.rsplit("/", 1)[-1]: r for r in campaign["result"].records}
    broken, empty = by_name["broken.mcap"], by_name["no-signals.csv"]
    assert broken.status == empty.status == "failed"
    assert broken.error.startswith("broken.mcap: not an MCAP file")
    assert empty.error.startswith("no-signals.csv: no subsystem can be identified")
    assert "\n" not in broken.error + empty.error
    assert broken.size_bytes == 24
    assert not (campaign["out"] / folder_key(campaign["bad"]["broken"])).exists()


def test_a_rerun_skips_what_is_done_and_redoes_failed_and_changed_logs(campaign, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(campaign["out"], out)
    settings, paths = campaign["settings"], campaign["paths"]
    again = run_batch(paths, out, job=analyze_job, settings=settings, workers=1)
    assert (again.ran, again.failed, again.skipped) == (2, 2, 3)  # the failed ones are retried
    snow = campaign["logs"][0]
    changed = tmp_path / "snow.mcap"
    shutil.copy(campaign["logs"][1], changed)  # another file's bytes, at the same path as...
    moved = [changed if p == snow else p for p in paths]
    third = run_batch(moved, out, job=analyze_job, settings=settings, workers=1)
    assert third.ran == 3  # the new path and the two failed ones
    assert len(third.records) == 6  # the fleet covers every log OUT holds
    other = dataclasses.replace(settings, method="arx")
    with pytest.raises(OutputExistsError, match="holds a batch of other settings"):
        run_batch(paths, out, job=analyze_job, settings=other, workers=1)


def test_local_workers_have_the_memory_allocator_of_trfc_analyze(monkeypatch):
    # Dask's nannies set MALLOC_TRIM_THRESHOLD_, which also fixes glibc's mmap threshold:
    # every large array is then mapped and faulted in afresh, for 40-60 % more CPU per log
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    with dask_client(None, 1) as client:
        seen = client.run(lambda: (os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.getpid()))
    ((trim, pid),) = seen.values()
    assert trim is None
    assert pid != os.getpid()  # a worker process, not this one


def test_a_dashboard_port_taken_meanwhile_gives_another_port(monkeypatch):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        # found free, then taken by another program before the cluster binds it
        monkeypatch.setattr(batch_dask, "_dashboard_address", lambda: f"127.0.0.1:{port}")
        with dask_client(None, 1) as client:  # Dask's warning would be an error here
            link = client.dashboard_link
    assert link.startswith("http://127.0.0.1:")
    assert f":{port}/" not in link


def test_a_worker_that_dies_is_retried_once_then_its_log_fails(campaign, tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("crash.mcap", "flaky.mcap"):
        shutil.copy(campaign["logs"][0], logs / name)
    shutil.copy(campaign["logs"][1], logs / "cement.mcap")
    result = run_batch(
        find_logs([str(logs)]),
        tmp_path / "out",
        job=dying_job,
        settings=campaign["settings"],
        workers=2,
    )
    status = {r.log.rsplit("/", 1)[-1]: (r.status, r.error) for r in result.records}
    assert status == {
        "crash.mcap": ("failed", WORKER_DIED),  # killed its worker on both tries
        "flaky.mcap": ("ok", None),  # killed its worker once: the retry succeeded
        "cement.mcap": ("ok", None),
    }
    assert not list((tmp_path / "out" / MANIFEST).glob("*.starts"))


def test_missing_dask_is_a_one_line_error(tmp_path, monkeypatch):
    import sys  # noqa: PLC0415

    monkeypatch.setitem(sys.modules, "distributed", None)
    log = tmp_path / "a.mcap"
    log.write_text("")
    with pytest.raises(
        UsageError,
        match=r"^trfc batch needs Dask \(distributed is not installed\): pip install 'trfc\[batch\]'$",
    ):
        run_batch([log], tmp_path / "out", job=analyze_job, settings=AnalysisSettings())
