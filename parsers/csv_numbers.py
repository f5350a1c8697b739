"""A CSV file of plain numbers parsed by Arrow into the columns pandas would give.

Importing pandas was a third of the start-up of `trfc analyze` of a short log (issue 16,
target 5), and most logs are plain tables of decimal numbers. For such a file (nothing but
digits, points, minus signs, exponents, the delimiter and line ends below a header of
distinct names) Arrow's CSV reader gives what ``pandas.read_csv`` gives: the same names,
int64 columns where every cell is an integer, float64 otherwise (NaN for empty cells), and
the same values: both round every decimal correctly (fast_float; pandas since 3.1, before
which its own parser could be an ulp off, so an older pandas reads every CSV itself).
Anything else (text, quotes, spaces, ``+5``, an integer too long for int64, a line of
another width, a decimal comma, a file over `MOST_BYTES`) returns None, and
`csv_reader` reads the file with pandas as before. tests/parsers/test_csv_numbers.py
compares the two on generated files of every such kind.
"""

from __future__ import annotations

import codecs
import importlib.util
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pyarrow as pa

MOST_BYTES = 32 << 20
"""Largest file parsed here (about 6 minutes of a 1 kHz log): beyond it pandas' import is
small beside the parse, and its chunked parse holds less at once (here the file's bytes
and Arrow's columns, then their numpy copies)."""
_LONGEST_RUN = 18
"""Most digits and points in a row: 19 digits may not fit an int64 (pandas then makes the
column uint64 or text, Arrow float64)."""


def _classes(delimiter: bytes) -> bytes:
    """A `bytes.translate` table: digits and points to ``d``, the others allowed to ``,``.

    Every other byte becomes ``x``.
    """
    table = bytearray(b"x" * 256)
    for byte in b"0123456789.":
        table[byte] = ord("d")
    for byte in b"eE+-\n\r" + delimiter:
        table[byte] = ord(",")
    return bytes(table)


_VERSION = re.compile(r"""^__version__\s*=\s*["']([^"']+)["']""", re.MULTILINE)


def pandas_version() -> str | None:
    """The installed pandas' ``__version__``, read from its version module without importing it.

    None if pandas is not installed or keeps its version elsewhere (then pandas does the
    work that needs it, and knows its version itself).
    """
    spec = importlib.util.find_spec("pandas")
    if spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        source = Path(folder) / "_version_meson.py"  # written by pandas' meson build
        try:
            found = _VERSION.search(source.read_text(encoding="utf-8"))
        except OSError:
            continue
        if found:
            return found.group(1)
    return None


def pandas_rounds_correctly() -> bool:
    """Whether the installed pandas parses decimals correctly rounded (3.1 on)."""
    version = pandas_version()
    found = re.match(r"(\d+)\.(\d+)", version or "")
    return found is not None and (int(found.group(1)), int(found.group(2))) >= (3, 1)


def plain_numbers(path: Path, options: dict[str, Any]) -> dict[str, np.ndarray] | None:
    """The columns ``pandas.read_csv(path, **options)`` gives, or None if pandas must read it.

    `options` are `csv_reader.dialect`'s (``sep``, ``decimal``, ``encoding``).
    """
    delimiter = str(options["sep"]).encode()
    if options["decimal"] != "." or options["encoding"] != "utf-8-sig" or len(delimiter) != 1:
        return None
    try:
        data = path.read_bytes() if path.stat().st_size <= MOST_BYTES else b""
    except OSError:
        data = b""  # pandas says what is wrong
    header = _header(data, delimiter)
    if header is None or not _only_numbers(data, header[1], delimiter):
        return None
    if not pandas_rounds_correctly():
        return None
    import pyarrow as pa  # noqa: PLC0415 - not needed to read an MCAP log (start-up)
    import pyarrow.csv as pa_csv  # noqa: PLC0415

    try:
        table = pa_csv.read_csv(
            pa.py_buffer(data), parse_options=pa_csv.ParseOptions(delimiter=delimiter.decode())
        )
    except pa.ArrowInvalid:
        return None  # a line of another width...
    del data  # Arrow's columns hold their own copy
    if table.column_names != header[0] or table.num_rows == 0:
        return None
    return _columns(table)


def _header(data: bytes, delimiter: bytes) -> tuple[list[str], int] | None:
    """The names in the first line, and where it ends; None unless distinct and plain."""
    start = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    end = data.find(b"\n", start)
    line = data[start:end].rstrip(b"\r")
    try:
        names = line.decode("utf-8").split(delimiter.decode())
    except UnicodeDecodeError:
        return None
    if end < 0 or b'"' in line or not all(names) or len(set(names)) < len(names):
        return None
    return names, end


def _only_numbers(data: bytes, start: int, delimiter: bytes) -> bool:
    """Whether the bytes from `start` on are numbers pandas and Arrow type and read alike."""
    classes = data.translate(_classes(delimiter))
    if classes.find(b"x", start) >= 0 or classes.find(b"d" * (_LONGEST_RUN + 1), start) >= 0:
        return False
    # a plus sign outside an exponent: pandas reads "+5" as an integer, Arrow as a float
    plus = data.count(b"+", start)
    return not plus or plus == data.count(b"e+", start) + data.count(b"E+", start)


def _columns(table: pa.Table) -> dict[str, np.ndarray] | None:
    """The numbers of each column, or None if one is not int64, float64 or empty."""
    import pyarrow as pa  # noqa: PLC0415 - see `plain_numbers`

    columns: dict[str, np.ndarray] = {}
    for name, column in zip(table.column_names, table.columns, strict=True):
        kind = column.type
        if pa.types.is_null(kind):  # only empty cells
            columns[name] = np.full(table.num_rows, np.nan)
        elif pa.types.is_int64(kind) or pa.types.is_float64(kind):
            columns[name] = _values(column)
        else:
            return None
    return columns


def _values(column: pa.ChunkedArray) -> np.ndarray:
    """An int64 or float64 column's numbers, NaN for its empty cells, as pandas has them.

    An int64 column with empty cells becomes float64. Taken from the Arrow buffers:
    `to_numpy` would import pandas (pyarrow's conversions go through its pandas shim).
    """
    dtype = np.int64 if str(column.type) == "int64" else np.float64
    empty = column.null_count > 0
    pieces = []
    for chunk in column.chunks:
        validity, data = chunk.buffers()
        values = np.frombuffer(data, dtype, count=chunk.offset + len(chunk))[chunk.offset :]
        if empty:
            present = np.ones(len(chunk), dtype=bool)
            if validity is not None:
                bits = np.unpackbits(np.frombuffer(validity, np.uint8), bitorder="little")
                present = bits[chunk.offset : chunk.offset + len(chunk)].astype(bool)
            values = np.where(present, values, np.nan)
        pieces.append(values)
    return np.concatenate(pieces) if pieces else np.empty(0, dtype)
