"""CAN frames of a log file as arrays: candump -L, Vector ASC and BLF, PEAK TRC.

Every format is read with python-can's reader for it. A regular ``candump -L`` file (one
``(time) interface id#data`` frame per line) is parsed in bulk with numpy instead, which the
test suite checks against python-can's `CanutilsLogReader` on the same files
(`parsers.candump`), and so is a BLF file of classic CAN frames (`parsers.blf`); a file
either cannot parse goes through python-can.

Bus numbers are the ones the file shows: the digits of a candump interface (``can1`` → 1),
the channel of an ASC, BLF or TRC file (1-based, as CANoe and PCAN-View count).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from trfc.errors import LogFormatError, reading
from trfc.parsers.dbc import ByteMatrix, require_automotive

CAN_SUFFIXES = (".log", ".asc", ".blf", ".trc")
"""Suffixes of the CAN log formats."""
_ONE_BASED = (".asc", ".blf")
"""Formats whose python-can reader counts channels from 0 where the file counts from 1."""


@dataclass(frozen=True)
class FrameLog:
    """The data frames of a log, one row per frame, in file order."""

    time_s: NDArray[np.float64]
    """Timestamps as the log states them [s] (an epoch or from the start of the log)."""
    arbitration_id: NDArray[np.uint32]
    """Identifiers (11 or 29 bits)."""
    extended: NDArray[np.bool_]
    """29-bit identifier."""
    bus: NDArray[np.int64]
    """Bus (channel) number as the file shows it; -1 when the log names none."""
    length: NDArray[np.int64]
    """Data bytes of each frame (0-8, CAN FD up to 64)."""
    data: ByteMatrix
    """Frame bytes, zero-padded to the longest frame."""
    fd: NDArray[np.bool_]
    """CAN FD frame."""
    skipped: int = 0
    """Remote and error frames, not decoded."""

    @property
    def count(self) -> int:
        """Number of data frames."""
        return int(self.time_s.size)

    def take(self, rows: NDArray[np.bool_] | NDArray[np.int64]) -> FrameLog:
        """The frames at `rows`."""
        return FrameLog(
            self.time_s[rows],
            self.arbitration_id[rows],
            self.extended[rows],
            self.bus[rows],
            self.length[rows],
            self.data[rows],
            self.fd[rows],
        )


def read_frames(path: Path) -> FrameLog:
    """Read every data frame of a CAN log.

    Raises:
        UsageError: the automotive extra is missing.
        InputFileError: the file cannot be read.
        LogFormatError: python-can cannot parse the file, or it holds no data frame.
    """
    require_automotive()
    suffix = path.suffix.lower()
    frames = None
    if suffix == ".log":
        from trfc.parsers.candump import parse_candump  # noqa: PLC0415 - it builds FrameLogs

        with reading(path, "CAN log"):
            raw = path.read_bytes()
        frames = parse_candump(raw)
    elif suffix == ".blf":
        from trfc.parsers.blf import parse_blf  # noqa: PLC0415 - it builds FrameLogs

        with reading(path, "CAN log"):
            raw = path.read_bytes()
        frames = parse_blf(raw)
    if frames is None:
        frames = _python_can(path, one_based=suffix in _ONE_BASED)
    if frames.count == 0:
        raise LogFormatError(
            f"{path.name}: no CAN data frames in the file"
            + (f" ({frames.skipped} remote or error frames)" if frames.skipped else "")
        )
    return frames


def _python_can(path: Path, *, one_based: bool) -> FrameLog:
    import can  # noqa: PLC0415 - optional dependency

    times: list[float] = []
    ids: list[int] = []
    ext: list[bool] = []
    buses: list[int] = []
    fds: list[bool] = []
    payloads: list[bytes] = []
    skipped = 0
    names: dict[object, int] = {}
    try:
        with reading(path, "CAN log"), can.LogReader(path) as reader:
            for msg in reader:
                if msg.is_remote_frame or msg.is_error_frame:
                    skipped += 1
                    continue
                times.append(msg.timestamp)
                ids.append(msg.arbitration_id)
                ext.append(msg.is_extended_id)
                channel = msg.channel
                if channel not in names:
                    names[channel] = bus_number(channel, one_based=one_based)
                buses.append(names[channel])
                fds.append(msg.is_fd)
                payloads.append(bytes(msg.data))
    except (ValueError, IndexError, KeyError, EOFError, UnicodeDecodeError) as err:
        raise LogFormatError(f"{path.name}: python-can cannot read it: {err}") from err
    except can.CanError as err:
        raise LogFormatError(f"{path.name}: python-can cannot read it: {err}") from err
    lengths = np.array([len(p) for p in payloads], dtype=np.int64)
    width = int(lengths.max()) if lengths.size else 8
    data = np.zeros((len(payloads), max(width, 8)), dtype=np.uint8)
    for n in np.unique(lengths).tolist():
        rows = np.flatnonzero(lengths == n)
        if n:
            joined = b"".join(payloads[r] for r in rows.tolist())
            data[rows, :n] = np.frombuffer(joined, dtype=np.uint8).reshape(rows.size, n)
    return FrameLog(
        np.array(times, dtype=np.float64),
        np.array(ids, dtype=np.uint32),
        np.array(ext, dtype=bool),
        np.array(buses, dtype=np.int64),
        lengths,
        data,
        np.array(fds, dtype=bool),
        skipped,
    )


def bus_number(channel: object, *, one_based: bool) -> int:
    """The bus number of a python-can channel or an interface name (``can1`` → 1; -1: none)."""
    if isinstance(channel, int):
        return channel + 1 if one_based else channel
    digits = re.search(r"(\d+)$", str(channel or ""))
    return int(digits.group(1)) if digits else -1
