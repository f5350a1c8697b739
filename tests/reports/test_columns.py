"""Every results column is documented: in summary.json (with its unit) and in the README's table."""

import json
import re
from pathlib import Path

import pytest
from trfc.defaults import METHODS
from trfc.pipeline.analyze import AnalysisSettings, analyze_log
from trfc.reports.columns import column_docs
from trfc.reports.results import write_results

from tests.helpers import simulated

README = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def columns_written(tmp_path_factory):
    """A results folder with every method and a reference: every column there can be."""
    log, _ = simulated(duration_s=5.0, noise=0.02)
    analysis = analyze_log(log, settings=AnalysisSettings(methods=METHODS))
    folder = write_results(analysis, tmp_path_factory.mktemp("c") / "out")[0].parent
    return list(analysis.table.columns), json.loads((folder / "summary.json").read_text())


def _readme_columns():
    start = README.index("| column | unit | meaning |")
    rows = README[start:].split("\n\n")[0].splitlines()[2:]
    names = set()
    for row in rows:
        for name in re.findall(r"`([^`]+)`", row.split("|")[1]):
            names |= {name.replace("<method>", m) for m in METHODS}
    return names


def test_summary_documents_every_column_with_a_unit_or_values(columns_written):
    columns, summary = columns_written
    assert set(columns) == set(column_docs())  # all methods and mu_ref: every column there is
    assert list(summary["columns"]) == sorted(columns)
    for name in columns:
        doc = summary["columns"][name]
        assert doc, f"{name} is not documented in summary.json"
        assert "[" in doc or "|" in doc or ":" in doc, f"{name}: no unit or values in {doc!r}"


def test_readme_table_lists_every_column(columns_written):
    columns, _ = columns_written
    assert set(columns) == _readme_columns()
