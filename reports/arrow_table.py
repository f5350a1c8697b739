"""Arrow arrays and tables of numpy data as pyarrow makes them, without importing pandas.

``pa.array`` imports pandas, whatever it converts (pyarrow's pandas shim probes for it), and
importing pandas was a third of the start-up of `trfc analyze` of a short log (issue 16,
target 5). `arrow_array` and `text_array` make the same arrays from the numpy buffers.

The results columns become the Arrow table pandas would make of them.

results.parquet was written from a DataFrame (``pa.Table.from_pandas(frame,
preserve_index=False)``): float64 columns, text columns of pandas' ``str`` dtype (Arrow
``large_string``), and in the schema the ``pandas`` metadata that lets pandas read the table
back with its dtypes. The columns are converted here to that same table, the metadata
included, and the files stay the same byte for byte
(tests/reports/test_arrow_table.py compares them with pandas' conversion). Columns of other
kinds, and an empty table (whose text columns pandas types as ``object``), are left to
pandas (`pandas_schema` gives None).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pyarrow as pa
from trfc.parsers.csv_numbers import pandas_version

_TEXT = ("object", "str")
"""The (pandas_type, numpy_type) pandas' metadata gives a column of its ``str`` dtype."""


def column_rows(columns: Mapping[str, Sequence[Any] | np.ndarray]) -> int:
    """Rows of a table given as columns (0 for none)."""
    return len(next(iter(columns.values()))) if columns else 0


def _kind(values: Sequence[Any] | np.ndarray) -> str | None:
    """``"float"`` for a float64 array, ``"text"`` for a list of strings, else None."""
    if isinstance(values, np.ndarray):
        return "float" if values.dtype == np.float64 else None
    if type(values) is list and set(map(type, values)) <= {str}:
        return "text"
    return None


def pandas_schema(columns: Mapping[str, Sequence[Any] | np.ndarray]) -> pa.Schema | None:
    """The schema ``pa.Table.from_pandas(pd.DataFrame(columns), preserve_index=False)`` has.

    None when pandas must make the table: a column neither float64 nor text, no rows, or a
    pandas whose version cannot be read without importing it.
    """
    n = column_rows(columns)
    kinds = {name: _kind(values) for name, values in columns.items()}
    version = pandas_version()
    if n == 0 or None in kinds.values() or version is None:
        return None
    if any(len(values) != n for values in columns.values()):
        return None
    fields, described = [], []
    for name, kind in kinds.items():
        text = kind == "text"
        fields.append(pa.field(name, pa.large_string() if text else pa.float64()))
        pandas_type, numpy_type = _TEXT if text else ("float64", "float64")
        described.append(
            {
                "name": name,
                "field_name": name,
                "pandas_type": pandas_type,
                "numpy_type": numpy_type,
                "metadata": None,
            }
        )
    metadata = {
        "index_columns": [],
        "column_indexes": [],
        "columns": described,
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": version,
    }
    return pa.schema(fields, metadata={b"pandas": json.dumps(metadata).encode("utf8")})


def arrow_piece(
    columns: Mapping[str, Sequence[Any] | np.ndarray], schema: pa.Schema, lo: int, hi: int
) -> pa.Table:
    """Rows ``lo:hi`` of `columns` as an Arrow table of `schema` (NaN as null, as pandas')."""
    arrays = []
    for field in schema:
        values = columns[field.name][lo:hi]
        if isinstance(values, np.ndarray):
            arrays.append(arrow_array(values, nan_is_null=True))
        else:
            arrays.append(text_array(values))
    return pa.Table.from_arrays(arrays, schema=schema)


def arrow_array(values: np.ndarray, *, nan_is_null: bool = False) -> pa.Array:
    """``pa.array(values, from_pandas=nan_is_null)`` of a 1-D array of numbers or booleans.

    Its type is the one pyarrow gives the array's dtype; with `nan_is_null`, NaN is null
    (pandas' missing value), else a number.
    """
    array = np.ascontiguousarray(values)
    if array.ndim != 1:
        msg = f"arrow_array takes 1-D arrays, not {array.ndim}-D"
        raise ValueError(msg)
    validity, nulls = None, 0
    if nan_is_null and array.dtype.kind == "f":
        missing = np.isnan(array)
        nulls = int(np.count_nonzero(missing))
        if nulls:
            validity = pa.py_buffer(np.packbits(~missing, bitorder="little"))
    if array.dtype == np.bool_:
        data = pa.py_buffer(np.packbits(array, bitorder="little"))
    else:
        data = pa.py_buffer(array)
    kind = pa.from_numpy_dtype(array.dtype)
    return pa.Array.from_buffers(kind, array.size, [validity, data], null_count=nulls)


def text_array(values: Sequence[str]) -> pa.Array:
    """``pa.array(values, pa.large_string())`` of a list of strings."""
    joined = "".join(values)
    data = joined.encode()
    if len(data) == len(joined):  # ASCII: a character per byte
        lengths = np.fromiter(map(len, values), dtype=np.int64, count=len(values))
    else:
        encoded = [v.encode() for v in values]
        lengths = np.fromiter(map(len, encoded), dtype=np.int64, count=len(encoded))
    offsets = np.zeros(len(values) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    buffers = [None, pa.py_buffer(offsets), pa.py_buffer(data)]
    return pa.Array.from_buffers(pa.large_string(), len(values), buffers)
