"""Readers by file type: one small interface, a registry keyed by suffix.

Adding a format (MDF4, Parquet, ...) is one module with a class that has `format`,
`suffixes` and `read`, and one line in `READERS`. Tests can register a fake.
"""

from __future__ import annotations

import functools
import importlib
from pathlib import Path
from typing import Protocol, cast

from trfc.errors import InputFileError, LogFormatError
from trfc.parsers.channels import ChannelMap
from trfc.parsers.derive import read_with_derived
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


class Deferred:
    """A reader whose module is imported when it first reads a log (its class's attributes).

    Start-up (issue 16): each reader module brings its libraries (the MCAP reader mcap,
    lz4, zstandard and trfc's decoders; the CAN reader the DBC layer), and a command reads
    one kind of log. tests/parsers/test_registry.py checks `format`, `suffixes` and
    `derives` against the classes.
    """

    def __init__(self, module: str, name: str, *, kind: str, suffixes: tuple[str, ...]) -> None:
        """The reader class `name` of `module`, reading `kind` logs ending in `suffixes`."""
        self.module = module
        """The reader class's module."""
        self.name = name
        """The reader class's name."""
        self.format = kind
        self.suffixes = suffixes

    @functools.cached_property
    def reader(self) -> LogReader:
        """The reader itself (its module imported)."""
        return cast("LogReader", getattr(importlib.import_module(self.module), self.name)())

    @property
    def derives(self) -> bool:
        """Whether the reader resolves derived channels itself (`parsers.derive`)."""
        return bool(getattr(self.reader, "derives", False))

    def read(
        self, path: Path, *, channel_map: ChannelMap | None = None, **options: str | None
    ) -> LogData:
        """Read the canonical signals of `path` with the reader."""
        return self.reader.read(path, channel_map=channel_map, **options)


register(Deferred("trfc.parsers.mcap_reader", "McapReader", kind="mcap", suffixes=(".mcap",)))
register(
    Deferred("trfc.parsers.csv_reader", "CsvReader", kind="csv", suffixes=(".csv", ".txt", ".tsv"))
)
register(Deferred("trfc.parsers.mdf_reader", "MdfReader", kind="mdf", suffixes=(".mf4", ".mdf")))
register(
    Deferred(
        "trfc.parsers.can_reader",
        "CanReader",
        kind="can",
        suffixes=(".log", ".asc", ".blf", ".trc"),  # can_frames.CAN_SUFFIXES
    )
)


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
