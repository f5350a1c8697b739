"""The result files written without pandas are the bytes pandas' conversions gave.

results.parquet and results.csv were written from the DataFrame (``pa.Table.from_pandas``),
the spectra and windows files through ``pa.array``; both import pandas, so `arrow_table`
makes the same arrays and tables from the numpy buffers. Here each file is written both
ways and compared byte for byte (issue 16, targets 5 and 6).
"""

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from trfc.pipeline.analyze import analyze_log, table_of
from trfc.reports import arrow_table, spectra
from trfc.reports.arrow_table import arrow_array, pandas_schema, text_array
from trfc.reports.results import write_csv, write_parquet, write_results

from tests.helpers import simulated

PIECE = 7
"""Rows per row group in the tests of pieces (200 rows: many pieces)."""


@pytest.fixture(scope="module")
def analysis():
    log, _ = simulated(profile=((0.0, 0.8), (6.0, 0.2)), duration_s=10.0, noise=0.02, seed=5)
    return analyze_log(log)


def test_the_results_columns_give_pandas_parquet_bytes(analysis, tmp_path):
    columns = analysis.columns
    assert pandas_schema(columns) is not None  # the path without pandas is taken
    frame = table_of(columns)
    frame.to_parquet(tmp_path / "pandas.parquet", index=False, compression="zstd")
    write_parquet(columns, tmp_path / "columns.parquet")
    assert (tmp_path / "columns.parquet").read_bytes() == (tmp_path / "pandas.parquet").read_bytes()
    write_parquet(frame, tmp_path / "p7.parquet", rows=PIECE)
    write_parquet(columns, tmp_path / "c7.parquet", rows=PIECE)
    assert pq.ParquetFile(tmp_path / "c7.parquet").metadata.num_row_groups > 20
    assert (tmp_path / "c7.parquet").read_bytes() == (tmp_path / "p7.parquet").read_bytes()
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "c7.parquet"), frame)


def test_the_results_columns_give_the_dataframes_csv(analysis, tmp_path):
    write_csv(analysis.columns, tmp_path / "columns.csv", rows=PIECE)
    write_csv(table_of(analysis.columns), tmp_path / "pandas.csv")
    assert (tmp_path / "columns.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()


def test_the_written_folder_is_the_one_written_through_pandas(analysis, tmp_path, monkeypatch):
    """The whole set: with pyarrow's own ``pa.array`` and the DataFrame, as before."""
    write_results(analysis, tmp_path / "now")
    monkeypatch.setattr(spectra, "arrow_array", lambda values: pa.array(np.asarray(values)))
    monkeypatch.setattr("trfc.reports.results.pandas_schema", lambda _columns: None)
    write_results(analysis, tmp_path / "before")
    names = sorted(p.name for p in (tmp_path / "now").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "before").iterdir())
    for name in names:
        assert (tmp_path / "now" / name).read_bytes() == (tmp_path / "before" / name).read_bytes()


def test_an_empty_table_or_another_kind_of_column_is_left_to_pandas(analysis, tmp_path):
    empty = {name: values[:0] for name, values in analysis.columns.items()}
    assert pandas_schema(empty) is None  # pandas types its empty text columns as object
    write_parquet(empty, tmp_path / "empty.parquet")
    table_of(empty).to_parquet(tmp_path / "pandas.parquet", index=False, compression="zstd")
    assert (tmp_path / "empty.parquet").read_bytes() == (tmp_path / "pandas.parquet").read_bytes()
    assert pandas_schema({"n": np.arange(3)}) is None
    assert pandas_schema({"x": np.ones(3), "y": [1, 2, 3]}) is None


def test_without_a_readable_pandas_version_pandas_makes_the_table(monkeypatch):
    monkeypatch.setattr(arrow_table, "pandas_version", lambda: None)
    assert pandas_schema({"x": np.ones(3)}) is None


@pytest.mark.parametrize(
    "values",
    [
        np.array([1.5, np.nan, -0.0, np.inf]),
        np.arange(10, dtype=np.int64),
        np.arange(10, dtype=np.uint16),
        np.array([True, False, True] * 5),
        np.linspace(0, 1, 9, dtype=np.float32),
        np.arange(20.0)[::3],  # not contiguous
        np.empty(0),
    ],
)
@pytest.mark.parametrize("nan_is_null", [False, True])
def test_arrow_array_is_pa_array(values, nan_is_null):
    theirs = pa.array(values, from_pandas=nan_is_null)
    mine = arrow_array(values, nan_is_null=nan_is_null)
    assert mine.type == theirs.type
    assert mine.null_count == theirs.null_count
    assert list(map(repr, mine.to_pylist())) == list(map(repr, theirs.to_pylist()))  # NaN, -0.0


def test_arrow_array_takes_one_dimension():
    with pytest.raises(ValueError, match="arrow_array takes 1-D arrays, not 2-D"):
        arrow_array(np.ones((2, 2)))


@pytest.mark.parametrize("values", [["", "gap|low_excitation", "both"], ["µ", "straße", ""], []])
def test_text_array_is_pa_array(values):
    theirs = pa.array(values, pa.large_string())
    assert text_array(values).equals(theirs)
