"""The short fuzz campaign of `make test` (the long one: `python -m tests.fuzz --count 100000`)."""

from __future__ import annotations

from tests.fuzz.harness import run

SHORT_RUN = 2000
"""Inputs of the campaign run with every `make test` (issue 12: at least 2,000)."""


def test_short_campaign_gives_data_or_a_trfc_error_only():
    report = run(SHORT_RUN, seed=12, workers=2)
    assert report.count == SHORT_RUN
    assert report.clean, "\n".join(report.lines())
    # both outcomes of both formats were exercised: the mutations neither all break the file
    # nor all leave it intact
    for fmt in ("mcap", "csv"):
        assert report.outcomes[f"{fmt} data"] > 0.05 * SHORT_RUN / 2, report.outcomes
        assert report.outcomes[f"{fmt} error"] > 0.05 * SHORT_RUN / 2, report.outcomes


def test_harness_catches_exceptions_hangs_memory_blow_ups_and_deaths():
    """The rule is enforced: a reader that breaks it in each way is reported, by input."""
    report = run(4, seed=0, plugins=("tests.fuzz.fake_formats",), time_limit_s=5.0)
    found = {(f.format, f.kind, f.detail.split(":")[0]) for f in report.findings}
    assert found == {
        ("raises", "failure", "IndexError"),
        ("hangs", "hang", "no answer in 5 s"),
        ("memory", "failure", "MemoryError"),
        ("dies", "crash", "worker exited with 3"),
    }
    assert not report.clean
    assert report.count == 4
