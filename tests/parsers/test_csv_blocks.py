"""The block reader's threaded parse gives pandas' own chunks, whatever the file's dialect."""

import numpy as np
import pandas as pd
import pytest
from trfc.parsers.csv_blocks import CsvBlocks, frames
from trfc.parsers.csv_reader import dialect, read_csv


def _log(path, *, sep=",", decimal=".", bom=False, newline="\n", rows=1000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(rows) / 1000.0 + rng.uniform(0, 2e-4, rows)
    columns = {"time [s]": t, "steer_current [A]": rng.normal(size=rows)}
    columns["steer_speed [rad/s]"] = rng.normal(size=rows)
    text = pd.DataFrame(columns).to_csv(
        index=False, sep=sep, decimal=decimal, lineterminator=newline
    )
    path.write_bytes(("\ufeff" if bom else "").encode() + text.encode())
    return path


@pytest.mark.parametrize(
    "kind",
    ["plain", "semicolon and decimal comma", "byte order mark", "CRLF", "no final newline"],
)
@pytest.mark.parametrize("rows", [7, 8, 300, 999, 5000])
def test_the_threaded_frames_are_pandas_chunks(tmp_path, kind, rows):
    options = {
        "plain": {},
        "semicolon and decimal comma": {"sep": ";", "decimal": ","},
        "byte order mark": {"bom": True},
        "CRLF": {"newline": "\r\n"},
        "no final newline": {},
    }[kind]
    path = _log(tmp_path / "log.csv", **options)
    if kind == "no final newline":
        path.write_bytes(path.read_bytes().rstrip(b"\n"))
    read_options, plain = dialect(path)
    assert plain
    with pd.read_csv(path, chunksize=rows, **read_options) as chunks:
        expected = list(chunks)
    ours = list(frames(path, read_options, rows=rows, threads=2))
    # the same rows in the same pieces, every value bit for bit (the same parser)
    assert [f.shape for f in ours] == [f.shape for f in expected]
    for a, b in zip(ours, expected, strict=True):
        pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))
    time_only = list(frames(path, read_options, rows=rows, threads=2, usecols=["time [s]"]))
    pd.testing.assert_frame_equal(
        pd.concat(time_only, ignore_index=True),
        pd.concat(expected, ignore_index=True)[["time [s]"]],
    )


def test_blank_lines_are_skipped_as_pandas_skips_them(tmp_path):
    path = _log(tmp_path / "log.csv", rows=50)
    lines = path.read_text().splitlines()
    lines[10:10] = ["", ""]  # two blank lines: the piece holding them has two rows fewer
    path.write_text("\n".join(lines) + "\n")
    read_options, _ = dialect(path)
    ours = pd.concat(frames(path, read_options, rows=7, threads=2), ignore_index=True)
    pd.testing.assert_frame_equal(ours, pd.read_csv(path, **read_options))


def test_a_line_break_in_quotes_across_a_cut_fails_to_parse(tmp_path):
    path = _log(tmp_path / "log.csv", rows=20)
    lines = path.read_text().splitlines()
    cells = lines[7].split(",")
    lines[7] = f'{cells[0]},"1\n2",{cells[2]}'  # a quoted cell across lines 7 and 8
    path.write_text("\n".join(lines) + "\n")
    read_options, _ = dialect(path)
    with pytest.raises(pd.errors.ParserError, match="EOF inside string"):
        list(frames(path, read_options, rows=7, threads=2))


def test_the_block_reader_reads_the_same_on_one_thread_and_on_two(tmp_path):
    path = _log(tmp_path / "log.csv", rows=3000)
    results = []
    for workers in (1, 2):
        reader = CsvBlocks(path, rows=256, workers=workers)
        reader.time_pass()
        blocks = [b for b, _ in reader.blocks()]
        results.append((reader.period_s, reader.time_stats, blocks))
    (period, stats, one), (period2, stats2, two) = results
    assert (period2, stats2) == (period, stats)
    assert len(one) == len(two) == 12
    for a, b in zip(one, two, strict=True):
        assert a.keys() == b.keys()
        for name in a:
            np.testing.assert_array_equal(b[name][0], a[name][0])
            np.testing.assert_array_equal(b[name][1], a[name][1])


def test_the_blocks_hold_the_one_pass_readers_numbers_bit_for_bit(tmp_path):
    """Awkward values (17 significant digits, exponents, subnormals, a scaled unit, a slow
    column with empty cells) come out of the blocks as `read_csv` gives them whole: the
    full columns without a mask or copy, the others masked, both scaled alike."""
    rng = np.random.default_rng(12)
    rows = 2000
    t = np.arange(rows) / 1000.0 + rng.uniform(0, 2e-4, rows)
    current = rng.normal(size=rows) * 10.0 ** rng.integers(-310, 5, rows)  # subnormals too
    speed = rng.normal(size=rows)
    slow = np.where(np.arange(rows) % 10 == 0, rng.normal(size=rows), np.nan)
    lines = ["time [s],steer_current [mA],steer_speed [rad/s],yaw_rate [rad/s]"]
    lines += [
        f"{a!r},{b:.16e},{c!r},{'' if np.isnan(d) else repr(d)}"
        for a, b, c, d in zip(t.tolist(), current, speed.tolist(), slow.tolist(), strict=True)
    ]
    path = tmp_path / "log.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    whole = read_csv(path)
    reader = CsvBlocks(path, rows=300, workers=2)
    reader.time_pass()
    pieces: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for block, _ in reader.blocks():
        for name, piece in block.items():
            pieces.setdefault(name, []).append(piece)
    assert pieces.keys() == whole.signals.keys()
    for name, parts in pieces.items():
        times = np.concatenate([p[0] for p in parts])
        values = np.concatenate([p[1] for p in parts])
        assert times.tobytes() == whole.signals[name].time_s.tobytes(), name
        assert values.tobytes() == whole.signals[name].values.tobytes(), name
    assert whole.signals["steer_current"].values.size == rows  # scaled from mA, every row
    assert whole.signals["yaw_rate"].values.size == rows // 10
