"""Parquet files written a row group at a time, so that writing needs memory for one piece.

A results table of a long log is converted to Arrow and encoded `ROW_GROUP` rows at a
time instead of whole (issue 16, target 4: the whole-table conversions of an 8-hour log's
files took some 50 MiB per hour of log at once; docs/memory.md). A file of at most
`ROW_GROUP` rows is byte for byte the one ``pyarrow.parquet.write_table`` writes of the
whole table; a longer one is the one it writes with ``row_group_size=ROW_GROUP``: the same
table, values and schema, read back, in row groups of `ROW_GROUP` rows.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

ROW_GROUP = 1 << 16
"""Rows per row group and per piece converted at a time (about 54 minutes of estimates at
the default 20 per second; a piece of the results table is some 15 MiB)."""
COMPRESSION = "zstd"
"""Compression of every Parquet file trfc writes."""


def write_pieces(
    path: Path, n_rows: int, piece: Callable[[int, int], pa.Table], *, rows: int = ROW_GROUP
) -> None:
    """Write the table whose rows ``lo:hi`` `piece` makes, one row group of `rows` at a time.

    Every piece must have the first one's schema (its metadata included, which the file
    keeps); an empty table (`n_rows` 0) is written as ``write_table`` writes it.

    Raises:
        ValueError: a piece's schema differs from the first one's (a defect of `piece`).
    """
    bounds = [(lo, min(lo + rows, n_rows)) for lo in range(0, n_rows, rows)] or [(0, 0)]
    first = piece(*bounds[0])
    with pq.ParquetWriter(path, first.schema, compression=COMPRESSION) as writer:
        writer.write_table(first)
        del first
        for lo, hi in bounds[1:]:
            writer.write_table(piece(lo, hi))
