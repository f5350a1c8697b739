"""A long CSV log analysed block by block against the same log analysed in one pass."""

import numpy as np
import pandas as pd
import pytest
from trfc.cli.app import app
from trfc.errors import ChannelError
from trfc.parsers.clock_blocks import HEAD_INTERVALS
from trfc.pipeline.analyze import analyze_log
from trfc.pipeline.blocks import Streaming
from typer.testing import CliRunner

from tests.trfc_cli.pipeline.streamed import assert_same_analysis

runner = CliRunner()
BLOCKS = Streaming(min_bytes=0, block_s=10.0, rows=7000)
"""Every CSV block by block, in blocks much shorter than the log (7 s of rows, 10 s of clock)."""


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    path = tmp_path_factory.mktemp("blocks") / "drive.csv"
    args = ["simulate", str(path), "--duration", "75", "--mu", "0.8", "--mu", "0.3@40"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.stderr
    return path


@pytest.fixture(scope="module")
def both(drive):
    return analyze_log(drive, threads=1), analyze_log(drive, threads=1, streaming=BLOCKS)


def test_the_blocks_give_the_one_pass_results(both):
    whole, blocks = both
    assert_same_analysis(whole, blocks)


def test_the_blocks_keep_only_the_start_of_each_signal(both, drive):
    whole, blocks = both
    rows = pd.read_csv(drive, usecols=[0]).shape[0]
    current = blocks.log.signals["steer_current"]
    assert current.time_s.size == min(rows, HEAD_INTERVALS + 1)  # the first samples only
    head = whole.log.signals["steer_current"].values[: current.values.size]
    np.testing.assert_array_equal(current.values, head)
    ref = blocks.log.signals["mu_ref"]
    assert ref.values.tolist() == [0.8, 0.3]  # mu_ref where it changes: all reference_at needs


def test_a_far_off_stamp_sends_the_log_to_the_one_pass_reader(drive, tmp_path):
    lines = drive.read_text(encoding="utf-8").splitlines()
    first, rest = lines[1].split(",", 1)
    lines[20000] = f"{float(first) + 1e6},{rest}"  # a stamp 11 days away
    bad = tmp_path / "far.csv"
    bad.write_text("\n".join(lines) + "\n", encoding="utf-8")
    whole, blocks = analyze_log(bad, threads=1), analyze_log(bad, threads=1, streaming=BLOCKS)
    assert any("far" in w for w in whole.log.warnings)
    assert blocks.log.warnings == whole.log.warnings
    pd.testing.assert_frame_equal(blocks.table, whole.table)


# the one-pass reader's pandas warns of the column's mixed types in a file this long
@pytest.mark.filterwarnings("ignore::pandas.errors.DtypeWarning")
def test_a_cell_that_is_not_a_number_is_reported_as_in_one_pass(drive, tmp_path):
    lines = drive.read_text(encoding="utf-8").splitlines()
    cells = lines[30001].split(",")
    cells[1] = "x1"
    lines[30001] = ",".join(cells)
    bad = tmp_path / "cell.csv"
    bad.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(ChannelError, match=r"'x1' in data row 30001, not a number"):
        analyze_log(bad, threads=1, streaming=BLOCKS)


def test_the_threaded_parse_gives_the_serial_results(both, drive):
    _, serial = both
    # the parse threads hand over pandas' own chunks (tests/parsers/test_csv_blocks.py), so
    # the resampling sees the same blocks: the results are bit for bit the serial ones
    threaded = analyze_log(drive, threads=2, streaming=BLOCKS)
    pd.testing.assert_frame_equal(threaded.table, serial.table, check_exact=True)
    assert threaded.log.sources == serial.log.sources
