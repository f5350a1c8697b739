"""CSV files of plain numbers read by Arrow: pandas' columns, or None (`parsers.csv_numbers`).

The one-pass CSV reader takes `plain_numbers`' columns instead of ``pandas.read_csv``'s when
it gives them; they must be the same names, dtypes and values to the bit, so that every
result is the same (issue 16, targets 5 and 6); anything else must give None.
"""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from trfc.parsers import csv_numbers, csv_reader
from trfc.parsers.csv_numbers import plain_numbers
from trfc.parsers.csv_reader import dialect, read_csv


def _cells(rng: np.random.Generator, n: int, kind: str) -> list[str]:
    """Decimal text as exporters write it: fixed, %g with exponents, long mantissas."""
    if kind == "int":
        return [str(v) for v in rng.integers(-(10**12), 10**12, n)]
    if kind == "g":  # up to 17 significant digits, exponents to ±330 (inf and 0 beyond)
        digits = rng.integers(0, 17, n)
        mantissas = rng.uniform(-10, 10, n)
        exponents = rng.integers(-330, 330, n)
        return [f"{m:.{d}f}e{e:+03d}" for m, d, e in zip(mantissas, digits, exponents, strict=True)]
    digits = rng.integers(1, 11, n)  # at most 18 digits and a point in a row
    values = rng.normal(size=n) * 10.0 ** rng.integers(-6, 6, n)
    return [f"{v:.{d}f}" for v, d in zip(values, digits, strict=True)]


def _table(path, rng, n=2000, *, sep=",", empty=0.0):
    kinds = ["f", "g", "int", "g", "int"]
    columns = {
        f"c{k} [A]" if k else "time [s]": _cells(rng, n, kind) for k, kind in enumerate(kinds)
    }
    columns["time [s]"] = [f"{t:.6f}" for t in np.arange(n) * 1e-3]
    for name in list(columns)[1:]:
        gone = rng.random(n) < empty
        columns[name] = ["" if g else c for g, c in zip(gone, columns[name], strict=True)]
    lines = [sep.join(columns)] + [sep.join(row) for row in zip(*columns.values(), strict=True)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _assert_pandas_columns(path):
    options, _ = dialect(path)
    mine = plain_numbers(path, options)
    assert mine is not None
    theirs = pd.read_csv(path, **options)
    assert list(mine) == list(theirs.columns)
    for name, values in mine.items():
        assert values.dtype == theirs[name].dtype, name
        assert values.tobytes() == theirs[name].to_numpy().tobytes(), name


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("empty", [0.0, 0.05])
def test_plain_numbers_are_pandas_columns(tmp_path, seed, empty):
    """Random mantissas of up to 17 digits, exponents to ±330: the same doubles, as both
    parsers round correctly; an integer column with empty cells becomes float64 NaN."""
    rng = np.random.default_rng(seed)
    _assert_pandas_columns(_table(tmp_path / "log.csv", rng, empty=empty))


@pytest.mark.parametrize(
    "text",
    [
        "\ufefftime,a\r\n0.0,1\r\n\r\n0.1,2.5e-05\r\n",  # BOM, CRLF, a blank line
        "time;a\n0.0;1\n0.1;\n",  # another delimiter, an empty cell
        "time,a\n0,\n1,\n",  # a column of empty cells only
        "time,a\n1.,.5\n-.5,-0\n",  # points at the ends
        "time,a\n1e400,-1e-400\n2,3\n",  # out of range: inf and 0, as pandas
    ],
)
def test_plain_numbers_of_edge_cases_are_pandas_columns(tmp_path, text):
    path = tmp_path / "log.csv"
    path.write_bytes(text.encode())
    _assert_pandas_columns(path)


@pytest.mark.parametrize(
    "text",
    [
        "time,a\n0,+5\n",  # pandas: int64; Arrow: float64
        'time,a\n0,"1"\n',  # quoted
        "time,a\n0,nan\n",  # a word
        "time,a\n0,1 \n",  # a space
        "time,a\n0,12345678901234567890\n",  # beyond int64
        "time,a\n0,1\n1,2,3\n",  # a line of another width
        "time,a\n0,1\n1\n",  # a short line
        "time,time\n0,1\n",  # a name twice
        "time,\n0,1\n",  # no name
        "time,a\n",  # no rows
        "time,a\n0,1-2\n",  # not a number
        "time,a\n2024-01-02,1\n",  # a date
        "time;a\n0,5;1,5\n",  # decimal commas
    ],
)
def test_anything_else_is_left_to_pandas(tmp_path, text):
    path = tmp_path / "log.csv"
    path.write_bytes(text.encode())
    assert plain_numbers(path, dialect(path)[0]) is None


def test_a_column_that_changes_type_after_arrows_first_block_is_pandas_column(tmp_path):
    """Arrow types a column from its first block (1 MiB); an integer column with a decimal
    far below is widened to float64, as pandas makes it (an Arrow that refused it would
    give None: `plain_numbers` catches ArrowInvalid)."""
    path = tmp_path / "log.csv"
    rows = [f"{k},{k}" for k in range(300_000)] + ["300000,0.5"]
    path.write_text("time,a\n" + "\n".join(rows) + "\n", encoding="utf-8")
    _assert_pandas_columns(path)


def test_a_large_file_or_an_older_pandas_is_left_to_pandas(tmp_path, monkeypatch):
    path = _table(tmp_path / "log.csv", np.random.default_rng(1), n=50)
    options = dialect(path)[0]
    assert plain_numbers(path, options) is not None
    monkeypatch.setattr(csv_numbers, "MOST_BYTES", 100)
    assert plain_numbers(path, options) is None
    monkeypatch.undo()
    assert csv_numbers.pandas_version() == pd.__version__  # read without importing it
    monkeypatch.setattr(csv_numbers, "pandas_version", lambda: "3.0.2")  # its own parser
    assert plain_numbers(path, options) is None


@pytest.mark.parametrize("empty", [0.0, 0.05])
def test_read_csv_gives_the_same_log_either_way(tmp_path, monkeypatch, empty):
    rng = np.random.default_rng(7)
    n = 3000
    t = np.arange(n) * 1e-3
    lines = ["time [s],steer_current [A],steer_speed [rad/s],speed [km/h]"]
    for k in range(n):
        cells = [f"{t[k]:.6f}", f"{rng.normal():.9g}", f"{rng.normal() * 1e-6:.9g}", str(k % 7)]
        if rng.random() < empty:
            cells[2] = ""
        lines.append(",".join(cells))
    path = tmp_path / "drive.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    fast = read_csv(path)
    monkeypatch.setattr(csv_reader, "plain_numbers", lambda _path, _options: None)
    slow = read_csv(path)
    assert [dataclasses.astuple(s) for s in fast.sources] == [
        dataclasses.astuple(s) for s in slow.sources
    ]
    assert fast.signals.keys() == slow.signals.keys()
    for name, series in fast.signals.items():
        assert series.time_s.tobytes() == slow.signals[name].time_s.tobytes()
        assert series.values.tobytes() == slow.signals[name].values.tobytes()
        assert series.source == slow.signals[name].source


def test_an_empty_time_cell_is_reported_as_by_pandas(tmp_path, monkeypatch):
    path = tmp_path / "drive.csv"
    path.write_text("time,steer_current\n0.0,1\n,2\n0.2,3\n", encoding="utf-8")
    with pytest.raises(csv_reader.LogFormatError, match="'time' has an empty cell in data row 2"):
        read_csv(path)
    monkeypatch.setattr(csv_reader, "plain_numbers", lambda _path, _options: None)
    with pytest.raises(csv_reader.LogFormatError, match="'time' has an empty cell in data row 2"):
        read_csv(path)
