"""The HTML reports: the numbers of summary.json, no network, figures drawn in Chromium."""

import json
import re

import pytest
from trfc.cli.app import app
from trfc.cli.demo import run_demo
from trfc.reports.html import provenance_table
from trfc.reports.summary import Summary
from typer.testing import CliRunner

from tests.browser import browser_page

runner = CliRunner()


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return run_demo(tmp_path_factory.mktemp("demo") / "d")


def test_report_holds_the_summary_numbers(demo):
    folder = demo.folder / "paper"
    html = (folder / "report.html").read_text(encoding="utf-8")
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["input"]["sha256"] in html
    table = html[
        html.index('<table id="segments">') : html.index(
            "</table>", html.index('<table id="segments">')
        )
    ]
    for seg in summary["segments"]:
        for key in ("lateral", "longitudinal", "fused"):
            assert f"{seg[key]['mean']:.3f} ± {seg[key]['std']:.3f}" in table
            assert f"{seg[key]['rmse']:.3f}" in table
        assert f"{seg['mu_ref']:.2f}" in table
    assert summary["calibration"]["source"] in html
    assert summary["tool"] in html


def test_report_loads_nothing_from_a_network(demo):
    html = (demo.folder / "paper" / "report.html").read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]+src=", html)
    assert not re.search(r"<link[^>]+href=", html)
    requests = []
    with browser_page() as page:
        page.on("request", lambda r: requests.append(r.url))
        page.goto((demo.folder / "paper" / "report.html").as_uri())
        page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length > 0")
    assert [u for u in requests if not u.startswith(("file:", "data:", "blob:"))] == []


def test_report_figures_are_drawn_in_chromium(demo, tmp_path):
    with browser_page() as page:
        page.goto((demo.folder / "paper" / "report.html").as_uri())
        page.wait_for_function("document.querySelectorAll('.js-plotly-plot').length == 6")
        page.wait_for_timeout(500)
        plots = page.evaluate(
            """() => [...document.querySelectorAll('.js-plotly-plot')].map(p => ({
                title: (p.querySelector('.gtitle') || {}).textContent || '',
                svg: p.querySelectorAll('.main-svg').length,
                drawn: [...p.querySelectorAll('.scatterlayer .trace path.js-line')]
                    .filter(l => (l.getAttribute('d') || '').length > 20).length,
                heat: p.querySelectorAll('.heatmaplayer image, .hm image').length,
                axes: [...p.querySelectorAll('.xtitle, .ytitle')].map(t => t.textContent),
            }))"""
        )
        page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
    titles = [p["title"] for p in plots]
    assert titles[0] == "Friction coefficient over time"
    assert any("frequency response over time" in t for t in titles)
    for plot in plots:
        assert plot["svg"] > 0
        assert plot["drawn"] > 0 or plot["heat"] > 0, plot["title"]
        assert all("[" in a for a in plot["axes"]), plot  # every axis title carries a unit
    assert plots[0]["drawn"] >= 4  # lateral, longitudinal, fused, eq. 26 (and the reference)


def test_trfc_report_command_and_missing_folder(demo, tmp_path):
    out = tmp_path / "r.html"
    result = runner.invoke(app, ["report", str(demo.folder / "paper"), "-o", str(out)])
    assert result.exit_code == 0
    assert out.stat().st_size > 1_000_000  # plotly.js is inlined
    result = runner.invoke(app, ["report", str(tmp_path)])
    assert result.exit_code == 1
    assert (
        result.stderr
        == f"trfc: error: {tmp_path}: no results.parquet and summary.json here; run trfc analyze LOG -o {tmp_path}\n"
    )


def test_calibration_report_is_drawn(demo):
    with browser_page() as page:
        page.goto((demo.folder / "calibration.html").as_uri())
        page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length > 0")
        points = page.evaluate("document.querySelectorAll('.scatterlayer .point').length")
        text = page.evaluate("document.querySelector('#fit').textContent")
    assert points >= 4  # two logs, two subsystems (plus residuals)
    assert f"{demo.calibration.lateral.c:.5g}" in text


def _summary_with_input(demo, **changes):
    folder = demo.folder / "paper"
    raw = json.loads((folder / "summary.json").read_text())
    raw["input"].update(changes)
    return Summary.from_json(raw, source=str(folder / "summary.json"))


def test_a_log_read_in_part_is_labelled_by_the_hash_of_what_was_read(demo):
    partial = {
        "sha256": "ab" * 32,
        "covers": "SHA-256 of the bytes in ranges, concatenated in the order listed",
        "ranges": [[0, 8], [120, 9000], [950000, 951000]],
        "bytes_read": 9888,
        "file_size": 951000,
        "data_section_crc32": 0,
        "skipped_topics": ["/camera/image"],
        "partly_read_chunks": 0,
    }
    table = provenance_table(_summary_with_input(demo, sha256=None, partial_read=partial))
    assert "made in memory" not in table
    assert f"{'ab' * 32} of the 3 byte ranges read (9,888 of 951,000 bytes;" in table
    assert "<th>topics not read</th><td>/camera/image</td>" in table


def test_a_log_made_in_memory_says_so_and_a_file_shows_its_hash(demo):
    memory = provenance_table(_summary_with_input(demo, sha256=None, format="memory"))
    assert "- (a log made in memory, no file)" in memory
    whole = _summary_with_input(demo)
    assert f"<th>input SHA-256</th><td>{whole.input.sha256}</td>" in provenance_table(whole)
