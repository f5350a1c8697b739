"""The batch's progress bar on a terminal: logs done, failed, throughput, ETA."""

import io
import re

from rich.console import Console
from trfc.cli.batch_progress import batch_progress
from trfc.pipeline.batch import Progress
from trfc.pipeline.batch_store import LogRecord


def _record(name, status):
    return LogRecord(
        name,
        f"/logs/{name}.mcap",
        10,
        1,
        None,
        "h",
        status,
        "bad file" if status == "failed" else None,
        2.0,
    )


def test_the_bar_shows_done_failed_rate_and_eta(capsys):
    screen = io.StringIO()
    console = Console(file=screen, force_terminal=True, width=150, color_system=None)
    with batch_progress(console) as update:
        update(Progress(3, 0, 0, 1, 0.0, dashboard="http://127.0.0.1:8787/status", workers=2))
        update(Progress(3, 1, 0, 1, 30.0, _record("a", "ok")))
        update(Progress(3, 2, 1, 1, 60.0, _record("b", "failed")))
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", screen.getvalue())
    assert "2/3 logs, 1 failed" in text
    assert "2.0 logs/min" in text  # 2 logs in 60 s
    assert "ETA" in text
    assert "failed: /logs/b.mcap: bad file" in text
    err = capsys.readouterr().err
    assert err.splitlines() == [
        "trfc batch: 3 logs to analyze, 1 done before, 2 workers",
        "dask dashboard: http://127.0.0.1:8787/status",
    ]
