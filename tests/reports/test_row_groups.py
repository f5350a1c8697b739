"""Result files written a row group at a time: the files written whole, byte for byte or value for value.

Writing converts `ROW_GROUP` rows at a time (issue 16, target 4: bounded memory for long
logs). Up to that many rows the files must be the bytes the whole-table writers gave before;
beyond it, the same table in row groups. Tested with pieces of 7 rows on a 10 s drive (200
estimate times), so every file here has many pieces and a short last one.
"""

import io

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq
import pytest
from trfc.pipeline.analyze import analyze_log
from trfc.reports import spectra
from trfc.reports.results import CSV_DIGITS, significant, write_csv, write_parquet
from trfc.reports.row_groups import write_pieces

from tests.helpers import simulated

PIECE = 7
"""Rows per piece in these tests (200 rows: 28 pieces, the last one of 4)."""


@pytest.fixture(scope="module")
def analysis():
    log, _ = simulated(profile=((0.0, 0.8), (6.0, 0.2)), duration_s=10.0, noise=0.02, seed=5)
    return analyze_log(log)


def _csv_at_once(table: pd.DataFrame) -> bytes:
    """results.csv as written before: the whole table converted at once."""
    columns = {}
    for name in table.columns:
        values = table[name]
        if pd.api.types.is_float_dtype(values):
            columns[name] = pa.array(significant(values.to_numpy(), CSV_DIGITS), from_pandas=True)
        else:
            columns[name] = pa.array(values, from_pandas=True)
    out = io.BytesIO()
    out.write((",".join(map(str, table.columns)) + "\n").encode())
    options = pa_csv.WriteOptions(include_header=False, quoting_style="none")
    pa_csv.write_csv(pa.table(columns), out, options)
    return out.getvalue()


def test_the_csv_in_pieces_is_the_csv_at_once(analysis, tmp_path):
    table = analysis.table
    assert len(table) > 20 * PIECE  # many pieces
    for rows in (PIECE, len(table), 1 << 16):
        write_csv(table, tmp_path / "r.csv", rows=rows)
        assert (tmp_path / "r.csv").read_bytes() == _csv_at_once(table)
    write_csv(table.iloc[:0], tmp_path / "empty.csv", rows=PIECE)
    assert (tmp_path / "empty.csv").read_bytes() == _csv_at_once(table.iloc[:0])


def test_the_parquet_of_one_piece_is_to_parquets_bytes(analysis, tmp_path):
    table = analysis.table
    table.to_parquet(tmp_path / "before.parquet", index=False, compression="zstd")
    write_parquet(table, tmp_path / "now.parquet")  # 200 rows: one row group
    assert (tmp_path / "now.parquet").read_bytes() == (tmp_path / "before.parquet").read_bytes()
    table.iloc[:0].to_parquet(tmp_path / "e0.parquet", index=False, compression="zstd")
    write_parquet(table.iloc[:0], tmp_path / "e1.parquet", rows=PIECE)
    assert (tmp_path / "e1.parquet").read_bytes() == (tmp_path / "e0.parquet").read_bytes()


def test_the_parquet_in_pieces_holds_the_same_table(analysis, tmp_path):
    table = analysis.table
    write_parquet(table, tmp_path / "now.parquet", rows=PIECE)
    file = pq.ParquetFile(tmp_path / "now.parquet")
    assert file.metadata.num_row_groups == -(-len(table) // PIECE)
    assert [file.metadata.row_group(k).num_rows for k in (0, file.metadata.num_row_groups - 1)] == [
        PIECE,
        len(table) % PIECE,
    ]
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "now.parquet"), table)
    # and it is the file the whole-table writer gives with row groups of that size
    whole = pa.Table.from_pandas(table, preserve_index=False)
    pq.write_table(whole, tmp_path / "whole.parquet", row_group_size=PIECE, compression="zstd")
    assert (tmp_path / "now.parquet").read_bytes() == (tmp_path / "whole.parquet").read_bytes()


def test_the_windows_file_in_pieces_is_the_one_at_once(analysis, tmp_path, monkeypatch):
    times = analysis.identification.time_s
    n = times.size
    spectra.write_spectra(analysis, tmp_path)  # row groups of ROW_GROUP rows: one here
    for name, sub in analysis.identification.subsystems.items():
        at_once = spectra._window_table(sub, times, 0, n)
        pq.write_table(at_once, tmp_path / f"before_{name}.parquet", compression="zstd")
        now = (tmp_path / f"windows_{name}.parquet").read_bytes()
        assert now == (tmp_path / f"before_{name}.parquet").read_bytes()
        pq.write_table(at_once, tmp_path / "rg.parquet", row_group_size=PIECE, compression="zstd")
        write_pieces(
            tmp_path / "pieces.parquet",
            n,
            lambda lo, hi, sub=sub: spectra._window_table(sub, times, lo, hi),
            rows=PIECE,
        )
        assert (tmp_path / "pieces.parquet").read_bytes() == (tmp_path / "rg.parquet").read_bytes()
        back = spectra.read_windows(tmp_path / "pieces.parquet")
        for method, track in sub.tracks.items():
            np.testing.assert_array_equal(back.methods[method].f0_hz, track.f0_hz)
            np.testing.assert_array_equal(back.methods[method].flags, track.flags)
    # and write_spectra itself writes pieces: with smaller ones its files change layout
    monkeypatch.setattr(spectra, "write_pieces", _pieces_of(PIECE))
    (tmp_path / "small").mkdir()
    spectra.write_spectra(analysis, tmp_path / "small")
    groups = pq.ParquetFile(tmp_path / "small" / "windows_wheel.parquet").metadata.num_row_groups
    assert groups == -(-n // PIECE)


def _pieces_of(rows):
    def write(path, n_rows, piece):
        write_pieces(path, n_rows, piece, rows=rows)

    return write


def test_a_piece_with_another_schema_is_refused(tmp_path):
    def piece(lo, hi):
        values = np.arange(lo, hi, dtype=np.float64 if lo == 0 else np.int64)
        return pa.table({"x": values})

    with pytest.raises(ValueError, match="schema"):
        write_pieces(tmp_path / "x.parquet", 10, piece, rows=4)
