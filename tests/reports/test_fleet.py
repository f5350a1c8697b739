"""The fleet table (Parquet dataset and CSV) and the fleet report, from real records."""

import re

import dask.dataframe as dd
import pandas as pd
import pyarrow.dataset as pads
import pytest
from trfc.friction.calibration import PAPER_DEFAULT
from trfc.pipeline.analyze import AnalysisSettings
from trfc.pipeline.batch import LogTask, folder_key, run_job
from trfc.pipeline.batch_store import MANIFEST
from trfc.reports.fleet import COLUMNS, fleet_table, read_fleet, write_fleet
from trfc.reports.fleet_html import write_fleet_report
from trfc.reports.fleet_job import analyze_into

from tests.browser import browser_page
from tests.trfc_cli.pipeline.batch_logs import simulate_logs, write_bad_logs


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Records of three simulated logs and two bad ones, made by the job without Dask."""
    folder = tmp_path_factory.mktemp("fleet")
    logs = [*simulate_logs(folder / "logs"), *write_bad_logs(folder / "logs").values()]
    out = folder / "out"
    (out / MANIFEST).mkdir(parents=True)
    settings = AnalysisSettings()
    records = [
        run_job(LogTask(log, folder_key(log), out, settings, None, "h"), analyze_into)
        for log in logs
    ]
    return {"out": out, "records": records, "table": fleet_table(records)}


def test_the_table_has_a_row_per_log_and_segment(fleet):
    table = fleet["table"]
    assert table.columns.tolist() == [name for name, _, _ in COLUMNS]
    assert len(table) == 5  # three one-segment logs, two failed logs
    failed = table[table["status"] == "failed"]
    assert sorted(failed["log"].str.rsplit("/", n=1).str[-1]) == ["broken.mcap", "no-signals.csv"]
    assert failed["error"].str.len().min() > 20
    assert failed["mu_fused_mean"].isna().all()
    ok = table[table["status"] == "ok"]
    assert ok["sha256"].str.fullmatch("[0-9a-f]{64}").all()
    assert (ok["size_bytes"] > 0).all()
    assert ok["folder"].tolist() == [folder_key(__import__("pathlib").Path(p)) for p in ok["log"]]
    assert str(table["start_time"].dtype) == "datetime64[ns, UTC]"
    assert sorted(ok["surface"]) == ["cement", "snow", "wet-asphalt"]


def test_the_dataset_reads_back_in_pandas_pyarrow_and_dask(fleet, tmp_path):
    written = write_fleet(fleet["table"], tmp_path)
    assert [p.name for p in written] == ["fleet.parquet", "fleet.csv"]
    partitions = sorted(p.name for p in (tmp_path / "fleet.parquet").iterdir())
    assert partitions == [
        "surface=cement",
        "surface=snow",
        "surface=unknown",  # the two failed logs' names name no surface
        "surface=wet-asphalt",
    ]
    expected = fleet["table"].assign(surface=fleet["table"]["surface"].fillna("unknown"))
    key = ["log", "segment"]

    def normal(frame):
        """Text columns as objects with None (readers differ: NaN, pd.NA, categorical)."""
        frame = frame.sort_values(key, na_position="first").reset_index(drop=True)
        for name in frame.columns:
            column = frame[name]
            if not pd.api.types.is_numeric_dtype(column) and name != "start_time":
                frame[name] = [None if pd.isna(v) else str(v) for v in column]
        return frame

    def same(frame):
        pd.testing.assert_frame_equal(
            normal(frame[expected.columns]), normal(expected), check_dtype=False
        )

    same(read_fleet(tmp_path))
    same(pd.read_parquet(tmp_path / "fleet.parquet"))
    same(pads.dataset(tmp_path / "fleet.parquet", partitioning="hive").to_table().to_pandas())
    same(dd.read_parquet(tmp_path / "fleet.parquet").compute())
    csv = pd.read_csv(tmp_path / "fleet.csv")
    assert csv.columns.tolist() == expected.columns.tolist()
    assert csv["mu_fused_mean"].tolist() == pytest.approx(
        fleet["table"]["mu_fused_mean"].tolist(), nan_ok=True
    )
    assert csv["error"].dropna().tolist() == fleet["table"]["error"].dropna().tolist()


def test_a_new_table_replaces_the_old_whole(fleet, tmp_path):
    write_fleet(fleet["table"], tmp_path)
    fewer = fleet["table"][fleet["table"]["status"] == "ok"]
    write_fleet(fewer, tmp_path)
    assert len(read_fleet(tmp_path)) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fleet.csv",
        "fleet.parquet",
    ]  # no leftovers
    assert "surface=unknown" not in {p.name for p in (tmp_path / "fleet.parquet").iterdir()}


def test_the_fleet_report_draws_offline_in_chromium(fleet, tmp_path):
    path = write_fleet_report(fleet["table"], PAPER_DEFAULT, tmp_path / "fleet.html")
    html = path.read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]+src=", html)
    assert not re.search(r"<link[^>]+href=", html)
    for record in fleet["records"]:
        if record.error:
            assert record.error.replace("'", "&#x27;") in html
    requests = []
    with browser_page() as page:
        page.on("request", lambda r: requests.append(r.url))
        page.goto(path.as_uri())
        page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length >= 3")
        page.wait_for_timeout(300)
        plots = page.evaluate(
            """() => [...document.querySelectorAll('.js-plotly-plot')].map(p => ({
                title: (p.querySelector('.gtitle') || {}).textContent || '',
                points: p.querySelectorAll('.scatterlayer .trace .point').length,
                boxes: p.querySelectorAll('.boxlayer .trace').length,
                lines: [...p.querySelectorAll('.scatterlayer .trace path.js-line')]
                    .filter(l => /^M[^L]+L/.test(l.getAttribute('d') || '')).length,
                axes: [...p.querySelectorAll('.xtitle, .ytitle')].map(t => t.textContent),
            }))"""
        )
        failures = page.locator("#failures tr").count()
        page.screenshot(path=str(tmp_path / "fleet.png"), full_page=True)
    assert [u for u in requests if not u.startswith(("file:", "data:", "blob:"))] == []
    assert plots[0]["title"].startswith("Steady μ per log and segment")
    assert plots[0]["points"] >= 3 * 3  # fused, lateral, longitudinal of three logs
    assert plots[1]["boxes"] == 3  # cement, snow, wet-asphalt
    assert plots[2]["title"].startswith("f0² against the calibration line")
    assert plots[2]["lines"] == 2  # the lateral and the longitudinal calibration line (straight:
    # plotly draws them as one segment each)
    assert plots[2]["points"] >= 3
    for plot in plots:
        assert all("[" in a for a in plot["axes"] if a != "surface" and "log" not in a), plot
    assert failures == 3  # a header and the two failed logs
