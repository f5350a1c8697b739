"""A long MCAP log read chunk by chunk (parsers/mcap_blocks.py) against the one-pass read."""

import numpy as np
import pandas as pd
import pytest
from mcap.writer import CompressionType, IndexType, Writer
from trfc.cli.app import app
from trfc.errors import ChannelError
from trfc.parsers.channels import ChannelSpec
from trfc.parsers.clock_blocks import NotStreamable
from trfc.parsers.mcap_blocks import McapBlocks
from trfc.parsers.mcap_reader import read_mcap
from trfc.parsers.mcap_select import read_summary
from trfc.pipeline import blocks as blocks_module
from trfc.pipeline.analyze import analyze_log
from trfc.pipeline.blocks import Streaming
from typer.testing import CliRunner

from tests.parsers.logs import flip_byte
from tests.trfc_cli.pipeline.streamed import assert_same_analysis

runner = CliRunner()
BLOCKS = Streaming(min_bytes=0, block_s=10.0)
"""Every MCAP chunk by chunk, the clock resampled 10 s at a time (the log is 75 s)."""


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A 75 s ROS 2 drive with a friction step, in the simulator's 1 MiB zstd chunks."""
    path = tmp_path_factory.mktemp("mcap_blocks") / "drive.mcap"
    args = ["simulate", str(path), "--duration", "75", "--encoding", "ros2"]
    result = runner.invoke(app, [*args, "--mu", "0.8", "--mu", "0.3@40"])
    assert result.exit_code == 0, result.stderr
    return path


def _streamed(monkeypatch, path, **kwargs):
    """`analyze_log` by the chunk-by-chunk read; its `read_clocked` must not fall back."""
    outcomes = []
    original = blocks_module.read_clocked

    def noted(*args, **kw):
        try:
            out = original(*args, **kw)
        except Exception as err:
            outcomes.append(type(err).__name__)
            raise
        outcomes.append("streamed")
        return out

    with monkeypatch.context() as m:
        m.setattr("trfc.pipeline.analyze.read_clocked", noted)
        analysis = analyze_log(path, threads=1, streaming=BLOCKS, **kwargs)
    return analysis, outcomes


@pytest.fixture(scope="module")
def both(drive):
    with pytest.MonkeyPatch.context() as m:
        streamed, outcomes = _streamed(m, drive)
    assert outcomes == ["streamed"]
    return analyze_log(drive, threads=1), streamed


def test_the_chunks_give_the_one_pass_read_bit_for_bit(drive):
    one_pass = read_mcap(drive)
    reader = McapBlocks(drive)
    reader.time_pass()
    pieces: dict[str, list] = {}
    bounds = []
    for block, until in reader.blocks():
        bounds.append(until)
        for name, (t, v) in block.items():
            pieces.setdefault(name, []).append((t, v))
    assert len(bounds) > 5  # read in many chunks
    assert bounds[-1] == np.inf and bounds[:-1] == sorted(bounds[:-1])
    assert list(reader.specs) == list(one_pass.signals)  # the one-pass reader's order
    for name, series in one_pass.signals.items():
        t = np.concatenate([t for t, _ in pieces[name]])
        v = np.concatenate([v for _, v in pieces[name]])
        np.testing.assert_array_equal(t, series.time_s, strict=True)
        np.testing.assert_array_equal(v, series.values, strict=True)
        assert reader.source(name) == series.source
        assert reader.periods[name] == series.clock.median_step_s
    log = reader.log({})
    assert repr(log.sources) == repr(one_pass.sources)  # counts, rates, gaps, from the indexes
    assert log.start_time_ns == one_pass.start_time_ns
    assert log.metadata == one_pass.metadata
    assert not one_pass.warnings


def test_analyze_by_chunks_gives_the_one_pass_results(both):
    whole, streamed = both
    assert_same_analysis(whole, streamed)


def _corrupt_a_chunk(drive, tmp_path):
    bad = tmp_path / "corrupt.mcap"
    bad.write_bytes(drive.read_bytes())
    with bad.open("rb") as f:
        chunk = read_summary(f, bad.stat().st_size).chunks[3]
    flip_byte(bad, chunk.chunk_start_offset + chunk.chunk_length // 2)
    return bad


def test_a_lost_chunk_sends_the_log_to_the_one_pass_reader(drive, tmp_path, monkeypatch):
    bad = _corrupt_a_chunk(drive, tmp_path)
    whole = analyze_log(bad, threads=1)
    streamed, outcomes = _streamed(monkeypatch, bad)
    assert outcomes == ["NotStreamable"]
    assert any("skipped a chunk" in w for w in whole.log.warnings)
    assert streamed.log.warnings == whole.log.warnings
    pd.testing.assert_frame_equal(streamed.table, whole.table)


def test_a_missing_topic_is_reported_as_in_one_pass(drive, monkeypatch):
    channel_map = {"steer_speed": ChannelSpec("steer_speed", topic="/eps/steer_sped")}
    with pytest.raises(ChannelError, match=r"topic '/eps/steer_sped' .* is not in the file"):
        _streamed(monkeypatch, drive, channel_map=channel_map)


def _stamps_bag(path, stamps, *, indexed=True):
    """steer_current and steer_speed (std_msgs/Float64) at `stamps` [ns], in small chunks."""
    with path.open("wb") as stream:
        writer = Writer(
            stream,
            compression=CompressionType.ZSTD,
            chunk_size=4000,
            index_types=IndexType.ALL if indexed else IndexType.CHUNK,
        )
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n")
        channels = [
            writer.register_channel(f"/eps/{n}", "cdr", schema)
            for n in ("steer_current", "steer_speed")
        ]
        for k, t in enumerate(stamps):
            for channel in channels:
                data = b"\x00\x01\x00\x00" + np.float64(np.sin(k / 9)).tobytes()
                writer.add_message(channel, log_time=int(t), data=data, publish_time=int(t))
        writer.finish()


@pytest.mark.parametrize(
    ("case", "reason"),
    [
        ("far stamp", "far"),
        ("stamps back", "out of order"),
        ("no message index", "message indexes"),
    ],
)
def test_what_the_one_pass_reader_treats_otherwise_is_not_streamed(tmp_path, case, reason):
    stamps = 1_700_000_000_000_000_000 + np.arange(3000) * 1_000_000
    if case == "far stamp":
        stamps[2000] += 10**15  # 11 days off: the one-pass screen drops it, with a warning
    if case == "stamps back":
        stamps[1500], stamps[1501] = stamps[1501], stamps[1500]  # the one pass sorts them
    path = tmp_path / "bag.mcap"
    _stamps_bag(path, stamps, indexed=case != "no message index")
    one_pass = read_mcap(path)
    assert any("far" in w for w in one_pass.warnings) == (case == "far stamp")
    reader = McapBlocks(path)
    with pytest.raises(NotStreamable, match=reason):
        reader.time_pass()


def test_message_index_stamps_that_are_not_the_messages_are_caught(tmp_path):
    stamps = 1_700_000_000_000_000_000 + np.arange(3000) * 1_000_000
    path = tmp_path / "bag.mcap"
    _stamps_bag(path, stamps)
    with path.open("rb") as f:
        chunk = read_summary(f, path.stat().st_size).chunks[5]
    at = min(chunk.message_index_offsets.values()) + 15 + 16  # the second message's log time
    blob = bytearray(path.read_bytes())
    blob[at : at + 8] = (int.from_bytes(blob[at : at + 8], "little") + 1).to_bytes(8, "little")
    path.write_bytes(bytes(blob))  # 1 ns off, still in order: only the CRC can tell
    reader = McapBlocks(path)
    reader.time_pass()  # the index alone looks sound
    with pytest.raises(NotStreamable, match="not their message index"):
        list(reader.blocks())
