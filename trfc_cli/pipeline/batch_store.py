"""The batch output folder OUT: one results folder per log and a manifest that makes reruns resume.

Layout::

    OUT/<key>/                 a log's results, as `trfc analyze -o` writes them
    OUT/manifest/batch.json    the settings every log of OUT was analyzed with, and their hash
    OUT/manifest/<key>.json    a log's record: input size, mtime and SHA-256, status, error,
                               time and CPU time on its worker, its fleet-table rows
    OUT/manifest/<key>.starts  while a log is analyzed: how often its analysis was started
    OUT/.partial-<key>-*/      a results folder being written (renamed to OUT/<key> when whole)

A log counts as done when its record says ``ok`` for the current settings hash: the record is
written after the results folder has been renamed into place, so an interrupted run leaves
either a complete folder with its record, or nothing that counts. Every file is written
atomically (`trfc.atomic`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from trfc.atomic import atomic_path
from trfc.errors import OutputExistsError
from trfc.parsers.channels import ChannelMap
from trfc.pipeline.analyze import AnalysisSettings
from trfc.version import __version__

MANIFEST = "manifest"
"""Folder of OUT holding the records."""
BATCH_FILE = "batch.json"
"""The batch's settings, in the manifest folder."""
BATCH_FORMAT = "trfc-batch"
BATCH_VERSION = 1
PARTIAL_PREFIX = ".partial-"
"""Results folders being written start with this."""
RESERVED = frozenset({MANIFEST, "fleet.parquet", "fleet.csv", "fleet.html"})
"""Names in OUT that are not results folders."""

Status = Literal["ok", "failed"]


@dataclass(frozen=True)
class LogRecord:
    """What the batch knows of one log: the manifest entry and its fleet-table rows."""

    key: str
    """Name of its results folder in OUT."""
    log: str
    """Absolute path of the log file."""
    size_bytes: int | None
    """File size [B] (None if it could not be read)."""
    mtime_ns: int | None
    """Modification time [ns since the epoch] when it was analyzed."""
    sha256: str | None
    """SHA-256 of the file (None if it was never read whole)."""
    settings_hash: str
    """`settings_hash` of the settings it was analyzed with."""
    status: Status
    """``ok`` (results folder written) or ``failed``."""
    error: str | None = None
    """Why it failed: one line."""
    seconds: float = math.nan
    """Time its analysis took on the worker [s]."""
    cpu_seconds: float = math.nan
    """CPU time the worker process spent meanwhile, all its threads [s]: over `seconds`, the
    cores the analysis used (above 1 it takes them from the other workers of the machine)."""
    worker: str | None = None
    """Who analyzed it: host name and process id of the worker (``host:pid``)."""
    trfc_version: str = __version__
    """Version of trfc that analyzed it."""
    rows: tuple[dict[str, Any], ...] = field(default=())
    """Its fleet-table rows, one per friction segment (`trfc.pipeline.fleet`)."""

    def to_json(self) -> dict[str, Any]:
        """Plain JSON data (NaN as null)."""
        data = dataclasses.asdict(self)
        data["rows"] = [_nulls(row) for row in self.rows]
        for name in ("seconds", "cpu_seconds"):
            data[name] = None if math.isnan(data[name]) else data[name]
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> LogRecord:
        """The record `to_json` wrote."""
        data = dict(data)
        data["rows"] = tuple(data.get("rows", ()))
        for name in ("seconds", "cpu_seconds"):
            data[name] = math.nan if data.get(name) is None else data[name]
        return cls(**data)


def _nulls(row: dict[str, Any]) -> dict[str, Any]:
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in row.items()}


def settings_json(settings: AnalysisSettings, channel_map: ChannelMap | None) -> dict[str, Any]:
    """What decides a log's results: the analysis settings, the calibration's lines, the map.

    The calibration enters by its numbers (not the file it came from); the tool version does
    not enter (the fleet table records it per log).
    """
    data = dataclasses.asdict(settings)
    cal = settings.calibration
    data["calibration"] = {
        name: None
        if sub is None
        else {k: getattr(sub, k) for k in ("c", "d", "c_std", "d_std", "cov_cd")}
        for name, sub in (("lateral", cal.lateral), ("longitudinal", cal.longitudinal))
    }
    data["channels"] = (
        None
        if channel_map is None
        else {name: dataclasses.asdict(spec) for name, spec in sorted(channel_map.items())}
    )
    return data


def settings_hash(settings: AnalysisSettings, channel_map: ChannelMap | None) -> str:
    """Hex SHA-256 (first 16 digits) of `settings_json`, in canonical JSON."""
    text = json.dumps(settings_json(settings, channel_map), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def open_out(out_dir: Path, *, settings: dict[str, Any], digest: str, force: bool) -> None:
    """Make `out_dir` a batch folder for `settings`, or check that it is one.

    Raises:
        OutputExistsError: `out_dir` holds other files than a batch's, or a batch of other
            settings, and `force` is false.
    """
    batch_file = out_dir / MANIFEST / BATCH_FILE
    if batch_file.is_file():
        earlier = json.loads(batch_file.read_text(encoding="utf-8")).get("settings_hash")
        if earlier != digest and not force:
            raise OutputExistsError(
                f"{out_dir} holds a batch of other settings (settings hash {earlier}, now "
                f"{digest}); choose another -o, or pass --force to analyze every log again "
                "with these settings"
            )
    elif out_dir.is_dir() and any(out_dir.iterdir()) and not force:
        raise OutputExistsError(
            f"{out_dir} exists and is not a trfc batch folder (no {MANIFEST}/{BATCH_FILE}); "
            "choose another -o or pass --force to write into it"
        )
    (out_dir / MANIFEST).mkdir(parents=True, exist_ok=True)
    content = {
        "format": BATCH_FORMAT,
        "version": BATCH_VERSION,
        "settings_hash": digest,
        "settings": settings,
    }
    with atomic_path(batch_file, force=True) as tmp:
        tmp.write_text(json.dumps(content, indent=2, sort_keys=True, default=str) + "\n")


def record_path(out_dir: Path, key: str) -> Path:
    """Where the record of log `key` lives."""
    return out_dir / MANIFEST / f"{key}.json"


def read_record(out_dir: Path, key: str) -> LogRecord | None:
    """The record of log `key`, if one was written (an unreadable one counts as none)."""
    try:
        return LogRecord.from_json(json.loads(record_path(out_dir, key).read_text("utf-8")))
    except (OSError, ValueError, TypeError):
        return None


def write_record(out_dir: Path, record: LogRecord) -> None:
    """Write the record of a log atomically (replacing an earlier one)."""
    with atomic_path(record_path(out_dir, record.key), force=True) as tmp:
        tmp.write_text(json.dumps(record.to_json(), indent=1, sort_keys=True) + "\n")


def records(out_dir: Path, digest: str) -> list[LogRecord]:
    """Every record in `out_dir` made with the settings of hash `digest`, by key."""
    found = []
    for path in sorted((out_dir / MANIFEST).glob("*.json")):
        if path.name == BATCH_FILE:
            continue
        record = read_record(out_dir, path.stem)
        if record is not None and record.settings_hash == digest:
            found.append(record)
    return found


@contextlib.contextmanager
def counted_start(out_dir: Path, key: str) -> Iterator[int]:
    """Count one more start of log `key`'s analysis; yield how many there were with it.

    The count survives the worker process: when a worker dies while analyzing the log, the
    next start sees it. It is cleared when the analysis returns or raises.
    """
    marker = out_dir / MANIFEST / f"{key}.starts"
    try:
        starts = int(marker.read_text(encoding="utf-8")) + 1
    except (OSError, ValueError):
        starts = 1
    with atomic_path(marker, force=True) as tmp:
        tmp.write_text(str(starts))
    try:
        yield starts
    finally:
        marker.unlink(missing_ok=True)


def clear_starts(out_dir: Path, key: str) -> None:
    """Forget the start count of log `key` (before a new run submits it)."""
    (out_dir / MANIFEST / f"{key}.starts").unlink(missing_ok=True)


@contextlib.contextmanager
def results_folder(out_dir: Path, key: str) -> Iterator[Path]:
    """Yield an empty folder to write log `key`'s results into; on success it becomes OUT/key.

    The folder is renamed into place whole (an earlier OUT/key is moved aside first and then
    deleted); on an exception it is deleted and OUT/key is left as it was.
    """
    partial = Path(tempfile.mkdtemp(prefix=f"{PARTIAL_PREFIX}{key}-", dir=out_dir))
    try:
        yield partial
        partial.chmod(0o755)
        final = out_dir / key
        if final.exists():
            old = out_dir / f"{PARTIAL_PREFIX}{key}-old-{uuid.uuid4().hex[:8]}"
            final.rename(old)
            partial.rename(final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            partial.rename(final)
    finally:
        shutil.rmtree(partial, ignore_errors=True)


def remove_partials(out_dir: Path) -> None:
    """Delete results folders an interrupted run left half-written, and stray temporary files."""
    for path in out_dir.glob(f"{PARTIAL_PREFIX}*"):
        shutil.rmtree(path, ignore_errors=True)
    for path in (out_dir / MANIFEST).glob(".*.tmp"):
        path.unlink(missing_ok=True)
    for path in out_dir.glob(".*.tmp"):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


def file_state(path: Path) -> tuple[int, int] | None:
    """(size [B], mtime [ns]) of `path`, or None if it cannot be stat'ed."""
    try:
        st = os.stat(path)  # noqa: PTH116 - one call for both numbers
    except OSError:
        return None
    return st.st_size, st.st_mtime_ns
