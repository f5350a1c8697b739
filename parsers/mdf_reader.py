"""ASAM MDF4 files (``.mf4``) through asammdf: mapped channels and raw CAN bus logging.

Only what the map names is read: the channels, each with its own time base (raster), unit
and conversion as the file defines them, through one `MDF.select` of (name, group, index)
triples; the file's other channels are never loaded. A name in several groups needs a
``group`` or ``source`` qualifier (the error lists where it is). Raw CAN bus logging
(``CAN_DataFrame`` groups, as CANedge and CANape write) is decoded with DBC files like a CAN
log (`parsers.can_reader`).
"""

from __future__ import annotations

import contextlib
import difflib
import gc
import io
import sys
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from trfc.errors import ChannelError, LogFormatError, reading
from trfc.parsers.can_frames import FrameLog
from trfc.parsers.can_reader import CanCatalog, map_dbc_files, sources_of, split_paths
from trfc.parsers.channels import ChannelMap, ChannelSpec
from trfc.parsers.dbc import DbcSet, load_dbc, require_automotive
from trfc.parsers.derive import SourceSeries, build_signal
from trfc.parsers.series import LogData, SourceStats, TimeSeries, source_stats
from trfc.parsers.signal_kinds import describe_source
from trfc.parsers.signals import CANONICAL_SIGNALS

if TYPE_CHECKING:
    from asammdf import MDF

BUS_FRAME = "CAN_DataFrame"
"""Channel-group prefix of MDF4 raw CAN bus logging (ASAM MDF bus logging standard)."""
_MASTER = 2
"""asammdf channel_type of a master (time) channel."""
_PEEK = 1000
"""Records read per group for `trfc inspect`'s rates (the span uses the first and last)."""


class MdfReader:
    """Reader for ``.mf4`` files (see `parsers.registry.LogReader`)."""

    format = "mdf"
    suffixes: tuple[str, ...] = (".mf4", ".mdf")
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
        """Read the canonical signals of `path` (see `read_mdf`)."""
        return read_mdf(path, channel_map=channel_map, dbc=split_paths(dbc))


@dataclass(frozen=True)
class _Place:
    group: int
    index: int
    group_name: str
    sources: tuple[str, ...]


def read_mdf(
    path: Path, *, channel_map: ChannelMap | None = None, dbc: tuple[Path, ...] = ()
) -> LogData:
    """Read the mapped channels of an MDF4 file (without a map: channels named canonically).

    Raises:
        UsageError: the automotive extra is missing.
        InputFileError: the file is missing or unreadable.
        LogFormatError: not an MDF file asammdf can open.
        ChannelError: a mapped channel is not there, or is ambiguous without a qualifier.
    """
    require_automotive()
    files = tuple(dict.fromkeys([*dbc, *map_dbc_files(channel_map)]))
    database = load_dbc(files) if files else None
    log = path.name
    with _open(path) as mdf:
        places = _places(mdf)
        specs = _wanted(channel_map, places)
        sources_needed = [s for spec in specs for s in sources_of(spec)]
        channel_specs = [s for s in sources_needed if s.message is None]
        bus = (
            _bus_catalog(mdf, database, log=log)
            if database is not None or any(s.message for s in sources_needed)
            else None
        )
        message_specs = [s for s in sources_needed if s.message is not None]
        if message_specs:
            if bus is None:
                raise ChannelError(
                    f"{log}: {message_specs[0].name} maps to message {message_specs[0].message!r}, "
                    "but the file has no CAN_DataFrame bus logging"
                )
            bus.check(message_specs)
        loaded = _select(mdf, channel_specs, places, log=log)

        def fetch(spec: ChannelSpec) -> SourceSeries:
            if spec.message is not None and bus is not None:
                return bus.fetch(spec)
            return loaded[_key(spec)]

        signals: dict[str, TimeSeries] = {s.name: build_signal(s, fetch, log=log) for s in specs}
        sources = _inventory(mdf, places) if channel_map is None else _mapped_sources(loaded)
        if bus is not None:
            sources += bus.sources
        start_ns = _start_ns(mdf)
    return LogData(
        path=path,
        format="mdf",
        start_time_ns=start_ns,
        signals=signals,
        sources=tuple(sources),
        warnings=tuple(bus.warnings) if bus is not None else (),
    )


@contextlib.contextmanager
def _open(path: Path) -> Iterator[MDF]:
    from asammdf import MDF  # noqa: PLC0415 - optional dependency

    with reading(path, "MDF file"), path.open("rb") as f:
        head = f.read(8)
    if not head.startswith((b"MDF", b"UnFinMF")):  # UnFinMF: a logger's unfinalised MDF4
        raise LogFormatError(
            f"{path.name}: not an MDF file (it does not start with 'MDF'); "
            "export the measurement as MDF 4 (.mf4)"
        )
    failure = None
    with _quiet_destructors():  # a half-built MDF object's __del__ raises on a damaged file
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                mdf = MDF(path)
        except Exception as err:  # noqa: BLE001 - asammdf raises anything on a damaged file
            failure = str(err) or type(err).__name__
    if failure is not None:
        raise LogFormatError(f"{path.name}: asammdf cannot open it: {failure}")
    try:
        yield mdf
    finally:
        mdf.close()


@contextlib.contextmanager
def _quiet_destructors() -> Iterator[None]:
    """Drop what destructors raise meanwhile (asammdf's MDF4.__del__ after a failed open)."""
    previous = sys.unraisablehook
    sys.unraisablehook = lambda _: None
    try:
        yield
    finally:
        gc.collect()
        sys.unraisablehook = previous


def _places(mdf: MDF) -> dict[str, list[_Place]]:
    """Where each channel name is: group, index, group name and source names."""
    out: dict[str, list[_Place]] = {}
    groups: list[Any] = list(mdf.groups)
    for gi, group in enumerate(groups):
        cg = group.channel_group
        names = [str(getattr(cg, "acq_name", "") or "")]
        if getattr(cg, "acq_source", None) is not None:
            names += [cg.acq_source.name, cg.acq_source.path]
        for ci, channel in enumerate(group.channels):
            if channel.channel_type == _MASTER or channel.name.startswith(BUS_FRAME):
                continue
            own = [channel.source.name, channel.source.path] if channel.source else []
            sources = tuple(dict.fromkeys(n for n in [*names, *own] if n))
            out.setdefault(channel.name, []).append(_Place(gi, ci, names[0], sources))
    return out


def _wanted(channel_map: ChannelMap | None, places: dict[str, list[_Place]]) -> list[ChannelSpec]:
    if channel_map is not None:
        return list(channel_map.values())
    found = []
    for name, spots in places.items():
        key = name.lower()
        if key in CANONICAL_SIGNALS and len(spots) == 1:
            found.append(ChannelSpec(key, channel=name))
    return found


def _key(spec: ChannelSpec) -> tuple[str | None, int | None, str | None]:
    return spec.channel, spec.group, spec.source


def _entry(spec: ChannelSpec) -> str:
    return f"{spec.origin} {spec.name}" if spec.origin else spec.name


def _place(spec: ChannelSpec, places: dict[str, list[_Place]], *, log: str) -> _Place:
    if spec.channel is None:
        kind = "topic" if spec.topic is not None else "column"
        raise ChannelError(
            f'{_entry(spec)}: maps to a {kind}; an MDF4 file needs channel = "..." '
            "(or message/signal for CAN bus logging)"
        )
    candidates = places.get(spec.channel, [])
    if not candidates:
        close = difflib.get_close_matches(spec.channel, list(places), n=3, cutoff=0.6)
        hint = f"; close matches: {', '.join(close)}" if close else ""
        raise ChannelError(
            f"{log}: channel {spec.channel!r} ({_entry(spec)}) is not in the file{hint}"
        )
    chosen = [
        p
        for p in candidates
        if (spec.group is None or p.group == spec.group)
        and (spec.source is None or spec.source in p.sources)
    ]
    where = "; ".join(
        f"group {p.group}" + (f" ({', '.join(p.sources)})" if p.sources else "") for p in candidates
    )
    if not chosen:
        raise ChannelError(
            f"{log}: channel {describe_source(spec)} ({_entry(spec)}) is not there; "
            f"{spec.channel!r} is in {where}"
        )
    if len(chosen) > 1:
        raise ChannelError(
            f"{log}: channel {spec.channel!r} ({_entry(spec)}) is in {len(chosen)} groups "
            f'({where}); add group = N or source = "..." to the entry'
        )
    return chosen[0]


def _select(
    mdf: MDF, specs: list[ChannelSpec], places: dict[str, list[_Place]], *, log: str
) -> dict[tuple[str | None, int | None, str | None], SourceSeries]:
    """The mapped channels, read in one `select` (only their groups' data is touched)."""
    keys = list(dict.fromkeys(_key(s) for s in specs))
    by_key = {_key(s): s for s in specs}
    located = [_place(by_key[k], places, log=log) for k in keys]
    if not located:
        return {}
    triples = [(k[0], p.group, p.index) for k, p in zip(keys, located, strict=True)]
    with contextlib.redirect_stdout(io.StringIO()):
        signals = mdf.select(triples, ignore_value2text_conversions=True)
    out = {}
    for key, signal in zip(keys, signals, strict=True):
        values = np.asarray(signal.samples)
        if values.ndim != 1 or values.dtype.kind not in "iufb":
            raise ChannelError(
                f"{log}: channel {key[0]!r} holds {values.dtype} values of shape {values.shape}, "
                "not one number per sample"
            )
        out[key] = SourceSeries(
            np.asarray(signal.timestamps, dtype=float), values.astype(float), signal.unit or None
        )
    return out


def _mapped_sources(
    loaded: dict[tuple[str | None, int | None, str | None], SourceSeries],
) -> list[SourceStats]:
    return [
        source_stats(str(key[0]), f"MDF channel [{s.unit or '-'}]", s.time_s)
        for key, s in loaded.items()
    ]


def _inventory(mdf: MDF, places: dict[str, list[_Place]]) -> list[SourceStats]:
    """One entry per channel group, its rate from the first records, its channels and units."""
    fields: dict[int, list[str]] = {}
    groups: list[Any] = list(mdf.groups)
    for name, spots in places.items():
        for p in spots:
            unit = groups[p.group].channels[p.index].unit
            fields.setdefault(p.group, []).append(f"{name} [{unit or '-'}]")
    out = []
    for gi, group in enumerate(groups):
        cg = group.channel_group
        if gi not in fields or cg.cycles_nr == 0:
            continue
        master = np.asarray(mdf.get_master(gi, record_offset=0, record_count=_PEEK), dtype=float)
        last = np.asarray(
            mdf.get_master(gi, record_offset=max(cg.cycles_nr - 1, 0), record_count=1), dtype=float
        )
        stats = source_stats(f"group {gi}", str(getattr(cg, "acq_name", "") or "MDF group"), master)
        span = float(last[-1]) if last.size else stats.end_s
        out.append(replace(stats, count=int(cg.cycles_nr), end_s=span, fields=tuple(fields[gi])))
    return out


def _bus_catalog(mdf: MDF, database: DbcSet | None, *, log: str) -> CanCatalog | None:
    """CAN frames of every non-empty CAN_DataFrame group, as one catalog."""
    parts = []
    groups: list[Any] = list(mdf.groups)
    for gi, group in enumerate(groups):
        names = [c.name for c in group.channels]
        if f"{BUS_FRAME}.DataBytes" not in names or group.channel_group.cycles_nr == 0:
            continue
        wanted = ["ID", "IDE", "BusChannel", "DataLength", "DataBytes"] + (
            ["EDL"] if f"{BUS_FRAME}.EDL" in names else []
        )
        with contextlib.redirect_stdout(io.StringIO()):
            signals = mdf.select(
                [(f"{BUS_FRAME}.{n}", gi, names.index(f"{BUS_FRAME}.{n}")) for n in wanted]
            )
        columns = {n: np.asarray(s.samples) for n, s in zip(wanted, signals, strict=True)}
        data = columns["DataBytes"]
        if data.ndim != 2:  # noqa: PLR2004
            continue
        width = max(data.shape[1], 8)
        matrix = np.zeros((data.shape[0], width), dtype=np.uint8)
        matrix[:, : data.shape[1]] = data
        parts.append(
            FrameLog(
                np.asarray(signals[0].timestamps, dtype=float),
                (columns["ID"].astype(np.uint64) & 0x1FFFFFFF).astype(np.uint32),
                columns["IDE"].astype(bool),
                columns["BusChannel"].astype(np.int64),
                np.minimum(columns["DataLength"].astype(np.int64), data.shape[1]),
                matrix,
                columns["EDL"].astype(bool) if "EDL" in columns else np.zeros(data.shape[0], bool),
            )
        )
    if not parts:
        return None
    width = max(p.data.shape[1] for p in parts)
    frames = FrameLog(
        np.concatenate([p.time_s for p in parts]),
        np.concatenate([p.arbitration_id for p in parts]),
        np.concatenate([p.extended for p in parts]),
        np.concatenate([p.bus for p in parts]),
        np.concatenate([p.length for p in parts]),
        np.concatenate([np.pad(p.data, ((0, 0), (0, width - p.data.shape[1]))) for p in parts]),
        np.concatenate([p.fd for p in parts]),
    )
    return CanCatalog(frames, database, log=log, t0=0.0)


def _start_ns(mdf: MDF) -> int:
    start = getattr(mdf.header, "start_time", None)
    try:
        return round(start.timestamp() * 1e9) if start is not None else 0
    except (AttributeError, OverflowError, ValueError):
        return 0
