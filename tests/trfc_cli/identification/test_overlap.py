"""The spectral chunks made while a log is read (`overlap.Ahead`) change no result."""

import dataclasses
import threading

import numpy as np
import pytest
from trfc.cli.app import app
from trfc.identification import spectral
from trfc.identification.identify import identify
from trfc.identification.modes import Flag
from trfc.identification.overlap import Ahead, overlapped
from trfc.identification.settings import STEERING, WHEEL
from trfc.pipeline import analyze
from trfc.pipeline.blocks import Streaming, read_clocked
from typer.testing import CliRunner

runner = CliRunner()
TINY = Streaming(min_bytes=0, block_s=1.0, rows=700)
"""Clocks filled a second at a time from 0.7 s of rows: many offers, each a small stretch."""
SMALL_CHUNK = 64
"""Windows per spectral chunk in these tests: a 75 s log has 1500 windows, 23 chunks."""


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    path = tmp_path_factory.mktemp("overlap") / "drive.csv"
    args = ["simulate", str(path), "--duration", "75", "--mu", "0.8", "--mu", "0.3@40"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.stderr
    return path


@pytest.fixture
def small_chunks(monkeypatch):
    monkeypatch.setattr(spectral, "CHUNK", SMALL_CHUNK)


def _read_with_snapshots(drive):
    """The read, and every progress it offered with the clock's arrays as they were then."""
    snapshots = []

    def keep(progress):  # copies: the samples from `done` on are still NaN or being written
        snapshots.append(
            [
                dataclasses.replace(p, values={n: a.copy() for n, a in p.values.items()})
                for p in progress
            ]
        )

    data, clocked = read_clocked(
        drive, subsystems=(STEERING, WHEEL), streaming=TINY, workers=1, on_clock=keep
    )
    return data, clocked, snapshots


def _same_spectral(a, b):
    for name, sub in a.subsystems.items():
        ta, tb = sub.tracks["spectral"], b.subsystems[name].tracks["spectral"]
        for field in ("f0_hz", "f0_std_hz", "zeta", "quality", "flags"):
            np.testing.assert_array_equal(getattr(tb, field), getattr(ta, field), err_msg=field)
        np.testing.assert_array_equal(tb.model.denominator_cov, ta.model.denominator_cov)
        sa, sb = sub.spectra, b.subsystems[name].spectra
        for field in ("window_index", "h1", "coherence", "peak_hz", "prominence"):
            np.testing.assert_array_equal(getattr(sb, field), getattr(sa, field), err_msg=field)


def _mangled(progress, how):
    if how == "predicted":
        return progress
    if how == "short":  # the log predicted 20 s shorter: the wrong spectra kept, recomputed
        return dataclasses.replace(progress, samples=progress.samples - 20 * 50)
    # a clock origin off by a sample: every chunk's windows differ, all recomputed
    return dataclasses.replace(progress, start_s=progress.start_s - 1 / progress.settings.rate_hz)


@pytest.mark.usefixtures("small_chunks")
@pytest.mark.parametrize("how", ["predicted", "short", "shifted"])
def test_chunks_made_in_tiny_stretches_give_the_one_pass_numbers(drive, how):
    data, clocked, snapshots = _read_with_snapshots(drive)
    ahead = Ahead(STEERING.hop_s)
    for progress in snapshots:
        for p in progress:
            ahead.advance(_mangled(p, how))
    made = ahead.spectral()
    # each chunk was made as soon as its samples were in: from the arrays as they were then
    # (NaN beyond), so a chunk that read a sample not yet resampled would differ below
    least = 1500 // SMALL_CHUNK - 2 if how != "short" else 1  # short: fewer windows planned
    assert len(made["steering"]) >= least
    assert len(made["wheel"]) >= least
    default = identify(data, clocked=clocked, methods=("spectral",), workers=1)
    overlapped = identify(data, clocked=clocked, methods=("spectral",), workers=1, ahead=made)
    _same_spectral(default, overlapped)


@pytest.mark.usefixtures("small_chunks")
def test_a_chunk_of_other_windows_or_without_the_kept_rows_is_not_used(drive):
    _, _, snapshots = _read_with_snapshots(drive)
    ahead = Ahead(STEERING.hop_s)
    for progress in snapshots:
        for p in progress:
            ahead.advance(p)
    made = ahead.spectral()["steering"]
    first = made[0]
    other = dataclasses.replace(first, start_index=first.start_index + 1)
    assert spectral._reusable(other, first.start_index, first.rows) is None
    sparse = dataclasses.replace(first, rows=first.rows[::2])  # its spectra are not used here
    assert spectral._reusable(sparse, first.start_index, first.rows) is None
    assert spectral._reusable(sparse, first.start_index, first.rows[1::2]) is None  # odd rows
    at = spectral._reusable(sparse, first.start_index, first.rows[2::4])
    np.testing.assert_array_equal(at, np.arange(1, sparse.rows.size, 2))


def test_the_spectral_flags_do_not_depend_on_the_chunks(drive, monkeypatch):
    # main's gate compared f0 with the kept-row indices of the last chunk: with more than
    # one chunk nearly every window was refused NO_MODE (fixed with the chunks split out)
    data, clocked = read_clocked(drive, subsystems=(STEERING, WHEEL), streaming=TINY, workers=1)
    whole = identify(data, clocked=clocked, methods=("spectral",), workers=1)
    monkeypatch.setattr(spectral, "CHUNK", SMALL_CHUNK)
    chunked = identify(data, clocked=clocked, methods=("spectral",), workers=1)
    for name, sub in whole.subsystems.items():
        flags = sub.tracks["spectral"].flags
        np.testing.assert_array_equal(chunked.subsystems[name].tracks["spectral"].flags, flags)
        assert np.mean((flags & Flag.NO_MODE) != 0) < 0.5  # the simulated mode is in band


@pytest.mark.usefixtures("small_chunks")
def test_the_overlapped_analyze_gives_the_serial_results(drive):
    serial = analyze.analyze_log(drive, threads=1, streaming=TINY)
    with overlapped():
        lapped = analyze.analyze_log(drive, threads=2, streaming=TINY)
    assert lapped.table.equals(serial.table)
    _same_spectral(serial.identification, lapped.identification)


def test_analyze_overlaps_only_when_asked(drive, monkeypatch):
    """Off by default (it cost more than it saved on 2 cores: `overlap.overlapped`)."""
    offered = []
    real = analyze.read_clocked

    def seen(*args, on_clock, **kwargs):
        offered.append(on_clock is not None)
        return real(*args, on_clock=on_clock, **kwargs)

    monkeypatch.setattr(analyze, "read_clocked", seen)
    analyze.analyze_log(drive, threads=2, streaming=TINY)
    with overlapped():
        analyze.analyze_log(drive, threads=2, streaming=TINY)
        analyze.analyze_log(drive, threads=1, streaming=TINY)  # threads=1: never a thread
    assert offered == [False, True, False]


def test_an_interrupted_read_stops_the_worker(drive, monkeypatch):
    def interrupted(*_args, on_clock, **_kwargs):
        on_clock([])
        raise KeyboardInterrupt

    monkeypatch.setattr(analyze, "read_clocked", interrupted)
    with overlapped(), pytest.raises(KeyboardInterrupt):
        analyze.analyze_log(drive, threads=2, streaming=TINY)
    assert not [t for t in threading.enumerate() if t.name == "trfc-ahead"]
