"""CAN logs (candump -L, Vector ASC/BLF, PEAK TRC) decoded with DBC files into canonical signals.

Frames are read into arrays (`parsers.can_frames`), split by message, and each mapped signal
is decoded from the message's byte matrix at once (`parsers.dbc`). DBC files come from
``--dbc`` (the reader option `dbc`: paths joined with `os.pathsep`, as in PATH) and from the
channel map's ``[dbc] files``. Frames no DBC file knows are counted, listed by `trfc inspect`
and reported in a warning; they never stop the read.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from trfc.errors import ChannelError, LogFormatError
from trfc.parsers.can_frames import CAN_SUFFIXES, FrameLog, read_frames
from trfc.parsers.channels import ChannelMap, ChannelSpec
from trfc.parsers.dbc import DbcSet, decode_signal, load_dbc, matches
from trfc.parsers.derive import SourceSeries, build_signal
from trfc.parsers.series import LogData, SourceStats, TimeSeries, source_stats
from trfc.parsers.signals import CANONICAL_SIGNALS

_EPOCH_S = 1e8
"""Timestamps above this many seconds are an absolute epoch."""


class CanReader:
    """Reader for CAN logs (see `parsers.registry.LogReader`)."""

    format = "can"
    suffixes: tuple[str, ...] = CAN_SUFFIXES
    derives = True
    """Resolves derived channels itself (`parsers.derive`)."""

    def read(
        self,
        path: Path,
        *,
        channel_map: ChannelMap | None = None,
        dbc: str | None = None,
        **_: str | None,
    ) -> LogData:
        """Read the canonical signals of `path` (see `read_can`)."""
        return read_can(path, channel_map=channel_map, dbc=split_paths(dbc))


def split_paths(text: str | None) -> tuple[Path, ...]:
    """DBC paths of the reader option `dbc` (joined with `os.pathsep`)."""
    return tuple(Path(p) for p in (text or "").split(os.pathsep) if p)


def join_paths(paths: Sequence[Path | str] | None) -> str | None:
    """The reader option `dbc` for `paths` (None for none)."""
    return os.pathsep.join(str(p) for p in paths) if paths else None


def map_dbc_files(channel_map: ChannelMap | None) -> tuple[Path, ...]:
    """The ``[dbc] files`` a channel map names."""
    files: dict[Path, None] = {}
    for spec in (channel_map or {}).values():
        files.update(dict.fromkeys(spec.dbc))
    return tuple(files)


def read_can(
    path: Path, *, channel_map: ChannelMap | None = None, dbc: Sequence[Path] = ()
) -> LogData:
    """Read a CAN log and decode its mapped signals with DBC files.

    Without `channel_map`, DBC signals named like a canonical signal are taken.

    Raises:
        UsageError: the automotive extra is missing.
        InputFileError: the log or a DBC file is missing or unreadable.
        LogFormatError: the log or a DBC file cannot be parsed; no mapped message in the log.
        ChannelError: a map entry names a message or signal no DBC file has.
    """
    files = tuple(dict.fromkeys([*dbc, *map_dbc_files(channel_map)]))
    database = load_dbc(files) if files else None
    frames = read_frames(path)
    return decode_log(path, frames, database, channel_map=channel_map, kind="can")


class CanCatalog:
    """The messages of decoded frames: rows per DBC message, unknown identifiers, a fetch."""

    def __init__(
        self, frames: FrameLog, database: DbcSet | None, *, log: str, t0: float | None = None
    ) -> None:
        """Sort `frames` by time and find each DBC message's rows (times from `t0` [s])."""
        if bool(np.any(np.diff(frames.time_s) < 0)):
            frames = frames.take(np.argsort(frames.time_s, kind="stable"))
        self.frames = frames
        self.database = database
        self.log = log
        self.t0 = float(frames.time_s[0]) if t0 is None else t0
        self.rows: dict[str, np.ndarray] = {}
        self.unknown: dict[tuple[int, bool], int] = {}
        self.unknown_rows: dict[tuple[int, bool], np.ndarray] = {}
        _fill(self)

    @property
    def sources(self) -> list[SourceStats]:
        """One entry per message the DBC files know, and one per unknown identifier."""
        return _sources(self)

    @property
    def warnings(self) -> list[str]:
        """The unknown frames, counted."""
        if not self.unknown:
            return []
        count = sum(self.unknown.values())
        ids = ", ".join(_id_text(i, e) for i, e in sorted(self.unknown)[:8])
        more = ", ..." if len(self.unknown) > 8 else ""  # noqa: PLR2004
        where = "the DBC files do not know" if self.database else "no DBC file decodes (give --dbc)"
        return [
            f"{self.log}: {count} frames of {len(self.unknown)} identifiers {where}: {ids}{more}"
        ]

    def check(self, sources: list[ChannelSpec]) -> None:
        """Fail early on a message or signal not in the DBC files or not in the log.

        Raises:
            ChannelError: an entry's message or signal is unknown, or the message not logged.
            LogFormatError: none of the mapped messages is in the log.
        """
        _check_present(sources, self, log=self.log)

    def fetch(self, spec: ChannelSpec) -> SourceSeries:
        """The values of one message/signal entry."""
        return _decode(spec, self, log=self.log)


def decode_log(
    path: Path,
    frames: FrameLog,
    database: DbcSet | None,
    *,
    channel_map: ChannelMap | None,
    kind: str,
) -> LogData:
    """LogData of decoded CAN frames.

    Raises:
        LogFormatError: the map names messages, and none of them is in the log.
        ChannelError: a map entry's message or signal is not in the DBC files, or not logged.
    """
    catalog = CanCatalog(frames, database, log=path.name)
    specs = _wanted(channel_map, database)
    catalog.check([s for spec in specs for s in sources_of(spec)])
    signals: dict[str, TimeSeries] = {
        spec.name: build_signal(spec, catalog.fetch, log=path.name) for spec in specs
    }
    t0 = catalog.t0
    return LogData(
        path=path,
        format=kind,
        start_time_ns=round(t0 * 1e9) if t0 > _EPOCH_S else 0,
        signals=signals,
        sources=tuple(catalog.sources),
        warnings=tuple(catalog.warnings),
    )


def _id_text(arbitration_id: int, extended: bool) -> str:
    return f"0x{arbitration_id:08X}" if extended else f"0x{arbitration_id:03X}"


def _fill(catalog: CanCatalog) -> None:
    """Rows of each DBC message and of each unknown identifier, matched per distinct identifier."""
    frames, database = catalog.frames, catalog.database
    keys = frames.arbitration_id.astype(np.int64) * 2 + frames.extended
    unique, inverse = np.unique(keys, return_inverse=True)
    order = np.argsort(inverse.ravel(), kind="stable")
    bounds = np.searchsorted(inverse.ravel()[order], np.arange(unique.size + 1))
    ids = (unique // 2).astype(np.uint32)
    extended = (unique % 2).astype(bool)
    claimed = np.zeros(unique.size, dtype=bool)
    for message in database.messages if database else []:
        hit = np.flatnonzero(matches(message, ids, extended) & ~claimed)
        if hit.size:
            rows = np.concatenate([order[bounds[j] : bounds[j + 1]] for j in hit.tolist()])
            catalog.rows[message.name] = np.sort(rows)
            claimed[hit] = True
    for j in np.flatnonzero(~claimed).tolist():
        key = (int(ids[j]), bool(extended[j]))
        catalog.unknown_rows[key] = order[bounds[j] : bounds[j + 1]]
        catalog.unknown[key] = int(bounds[j + 1] - bounds[j])


def _sources(catalog: CanCatalog) -> list[SourceStats]:
    frames, out = catalog.frames, []
    database = catalog.database
    for name, rows in catalog.rows.items():
        message = next(m for m in (database.messages if database else []) if m.name == name)
        buses = sorted(set(frames.bus[rows].tolist()))
        fd = " FD" if bool(frames.fd[rows].any()) else ""
        kind = (
            f"CAN{fd} {_id_text(message.frame_id, message.is_extended_frame)}, {message.length} B"
        )
        if len(buses) > 1 or buses[0] >= 0:
            kind += f", bus {'/'.join(map(str, buses))}"
        fields = tuple(f"{s.name} [{s.unit or '-'}]" for s in message.signals)
        stats = source_stats(name, kind, frames.time_s[rows] - catalog.t0)
        out.append(_with_fields(stats, fields))
    what = "not in the DBC files" if database else "no DBC"
    for (arbitration_id, extended), rows in sorted(catalog.unknown_rows.items()):
        times = frames.time_s[rows] - catalog.t0
        out.append(source_stats(_id_text(arbitration_id, extended), what, times))
    return out


def _with_fields(stats: SourceStats, fields: tuple[str, ...]) -> SourceStats:
    import dataclasses  # noqa: PLC0415

    return dataclasses.replace(stats, fields=fields)


def _wanted(channel_map: ChannelMap | None, database: DbcSet | None) -> list[ChannelSpec]:
    if channel_map is not None:
        return list(channel_map.values())
    found: dict[str, ChannelSpec] = {}
    for message in database.messages if database else []:
        for signal in message.signals:
            if signal.name.lower() in CANONICAL_SIGNALS and signal.name.lower() not in found:
                name = signal.name.lower()
                found[name] = ChannelSpec(name, message=message.name, signal=signal.name)
    return list(found.values())


def sources_of(spec: ChannelSpec) -> tuple[ChannelSpec, ...]:
    """The source entries of a map entry: its inputs if derived, else itself."""
    return spec.inputs if spec.derive else (spec,)


def _entry(spec: ChannelSpec) -> str:
    return f"{spec.origin} {spec.name}" if spec.origin else spec.name


def _check_present(sources: list[ChannelSpec], catalog: CanCatalog, *, log: str) -> None:
    for source in sources:
        if source.message is None:
            kind = "topic" if source.topic is not None else "column" if source.column else "channel"
            raise ChannelError(
                f"{_entry(source)}: maps to a {kind}; a CAN log needs "
                'message = "...", signal = "..." (see trfc inspect LOG --dbc FILE)'
            )
        if catalog.database is None:
            raise ChannelError(
                f"{_entry(source)}: maps to message {source.message!r} but no DBC file is given; "
                'pass --dbc FILE or add [dbc] files = ["..."] to the map'
            )
        message, dbc_path = catalog.database.message(source.message, entry=_entry(source))
        catalog.database.signal(message, str(source.signal), path=dbc_path, entry=_entry(source))
    missing = [s for s in sources if s.message not in catalog.rows]
    if sources and len(missing) == len(sources):
        logged = ", ".join(list(catalog.rows)[:10]) or "none the DBC files know"
        mapped = ", ".join(sorted({str(s.message) for s in sources}))
        raise LogFormatError(
            f"{log}: none of the mapped messages ({mapped}) is in the log; messages there: {logged}"
        )
    if missing:
        s = missing[0]
        raise ChannelError(
            f"{log}: message {s.message!r} ({_entry(s)}) has no frames in the log; "
            f"messages there: {', '.join(catalog.rows)}"
        )


def _decode(spec: ChannelSpec, catalog: CanCatalog, *, log: str) -> SourceSeries:
    database, frames = catalog.database, catalog.frames
    if database is None or spec.message is None:  # pragma: no cover - _check_present
        raise ChannelError(f"{_entry(spec)}: no DBC message")
    message, dbc_path = database.message(spec.message, entry=_entry(spec))
    signal = database.signal(message, str(spec.signal), path=dbc_path, entry=_entry(spec))
    rows = catalog.rows[spec.message]
    if spec.bus is not None:
        on_bus = rows[frames.bus[rows] == spec.bus]
        if on_bus.size == 0:
            buses = ", ".join(map(str, sorted(set(frames.bus[rows].tolist()))))
            raise ChannelError(
                f"{log}: message {spec.message!r} ({_entry(spec)}) is not on bus {spec.bus}; "
                f"it is on bus {buses}"
            )
        rows = on_bus
    try:
        keep, values = decode_signal(message, signal, frames.data[rows], frames.length[rows])
    except LogFormatError as err:
        raise LogFormatError(f"{dbc_path.name}: {err}") from err
    if not keep.any():
        raise ChannelError(
            f"{log}: no frame of {spec.message!r} carries {signal.name!r} ({_entry(spec)}): "
            "the frames are too short or the multiplexer never selects it"
        )
    time_s = frames.time_s[rows][keep] - catalog.t0
    return SourceSeries(time_s, values, signal.unit or None)
