"""Readers by file type: one small interface, a registry keyed by suffix.

Adding a format (MDF4, Parquet, ...) is one module with a class that has `format`,
`suffixes` and `read`, and one line in `READERS`. Tests can register a fake.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

from trfc.errors import InputFileError, LogFormatError
from trfc.parsers.can_reader import CanReader
from trfc.parsers.channels import ChannelMap
from trfc.parsers.csv_reader import CsvReader
from trfc.parsers.derive import read_with_derived
from trfc.parsers.mcap_reader import McapReader
from trfc.parsers.mdf_reader import MdfReader
from trfc.parsers.series import LogData


class LogReader(Protocol):
    """What every reader offers."""

    format: str
    """Short name of the format, e.g. ``mcap``."""
    suffixes: tuple[str, ...]
    """File-name endings it reads, lower case with the dot."""

    def read(
        self, path: Path, *, channel_map: ChannelMap | None = None, **options: str | None
    ) -> LogData:
        """Read the canonical signals of `path`."""
        ...


READERS: dict[str, LogReader] = {}
"""Readers by suffix."""


def register(reader: LogReader) -> None:
    """Make `reader` the reader of its suffixes."""
    for suffix in reader.suffixes:
        READERS[suffix] = reader


register(McapReader())
register(CsvReader())
register(MdfReader())
register(CanReader())


def read_log(
    path: Path, *, channel_map: ChannelMap | None = None, **options: str | None
) -> LogData:
    """Read a log with the reader registered for its suffix.

    Options (`time_column`, `time_unit`; `dbc`: DBC paths joined with `os.pathsep`) go to
    readers that take them. Derived channels of a map are resolved here for readers that do
    not resolve them themselves (`parsers.derive`).

    Raises:
        InputFileError: the file does not exist.
        LogFormatError: no reader for the suffix; otherwise whatever the reader raises.
    """
    if not path.exists():
        raise InputFileError(f"{path}: no such file")
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        known = ", ".join(sorted(READERS))
        raise LogFormatError(
            f"{path.name}: trfc reads {known} logs, not {path.suffix or 'files without a suffix'!r}"
        )
    derived = channel_map and any(spec.derive for spec in channel_map.values())
    if channel_map and derived and not getattr(reader, "derives", False):
        return read_with_derived(lambda m: reader.read(path, channel_map=m, **options), channel_map)
    return reader.read(path, channel_map=channel_map, **options)
