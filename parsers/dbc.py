"""DBC files (through cantools) and the vectorised decoding of CAN signals from byte matrices.

Frames of one message are a matrix of bytes, one row per frame. A signal's bits are taken
from the at most eight bytes that hold it, joined into one 64-bit word per row (little- or
big-endian, as the DBC says), shifted and masked; sign, IEEE floats, scale and offset follow
cantools' own signal definitions, and multiplexed signals keep the rows whose multiplexer has
one of the signal's values. `tests/parsers/test_dbc.py` checks the result against cantools'
`decode_message` frame by frame.
"""

from __future__ import annotations

import difflib
import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from trfc.errors import ChannelError, LogFormatError, UsageError, reading

if TYPE_CHECKING:
    from cantools.database.can import Message, Signal

AUTOMOTIVE_MODULES = ("cantools", "can", "asammdf")
"""What the ``automotive`` extra installs (imported only when an MDF4 or CAN log is read)."""

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]
ByteMatrix = NDArray[np.uint8]

J1939_PDU2 = 240
"""PDU format from which the PDU-specific byte is part of a J1939 PGN (broadcast)."""


def missing_module() -> str | None:
    """The first module of the automotive extra that is not installed, if any."""
    return next((m for m in AUTOMOTIVE_MODULES if importlib.util.find_spec(m) is None), None)


def require_automotive() -> None:
    """Raise a one-line error when the ``automotive`` extra is not installed.

    Raises:
        UsageError: asammdf, python-can or cantools cannot be imported.
    """
    missing = missing_module()
    if missing is not None:
        raise UsageError(
            f"MDF4 and CAN logs need the automotive extra ({missing}): "
            "pip install 'trfc[automotive]'"
        )


@dataclass(frozen=True)
class DbcSet:
    """The messages of one or more DBC files."""

    files: tuple[Path, ...]
    """The DBC files, in the order given."""
    databases: tuple[Any, ...]
    """cantools databases, one per file."""

    @property
    def messages(self) -> list[Message]:
        """Every message of every file."""
        return [m for db in self.databases for m in db.messages]

    def message(self, name: str, *, entry: str) -> tuple[Message, Path]:
        """The message called `name` and the file it is in.

        Raises:
            ChannelError: no file has it; the message lists close matches.
        """
        for path, db in zip(self.files, self.databases, strict=True):
            for message in db.messages:
                if message.name == name:
                    return message, path
        names = [m.name for m in self.messages]
        raise ChannelError(
            f"{entry}: message {name!r} is not in {_file_list(self.files)}{_close(name, names)}"
        )

    def signal(self, message: Message, name: str, *, path: Path, entry: str) -> Signal:
        """Signal `name` of `message` (from the DBC file `path`).

        Raises:
            ChannelError: the message has no such signal; the message lists close matches.
        """
        for signal in message.signals:
            if signal.name == name:
                return signal
        names = [s.name for s in message.signals]
        raise ChannelError(
            f"{entry}: message {message.name!r} in {path.name} has no signal {name!r}"
            f"{_close(name, names)}; its signals: {', '.join(names[:12]) or 'none'}"
        )


def _file_list(files: Sequence[Path]) -> str:
    return ", ".join(p.name for p in files) if files else "any DBC file (none given)"


def _close(name: str, candidates: list[str]) -> str:
    folded = {c.lower(): c for c in candidates}
    close = difflib.get_close_matches(name.lower(), list(folded), n=3, cutoff=0.6)
    return f"; close matches: {', '.join(folded[c] for c in close)}" if close else ""


def load_dbc(files: Sequence[Path]) -> DbcSet:
    """Parse DBC files with cantools (not strict: real files overlap multiplexed signals).

    Raises:
        UsageError: the automotive extra is missing.
        InputFileError: a file is missing or unreadable.
        LogFormatError: a file does not parse as a DBC.
    """
    require_automotive()
    import cantools  # noqa: PLC0415 - optional dependency, slow to import
    from cantools.errors import Error as CantoolsError  # noqa: PLC0415

    databases = []
    for path in files:
        with reading(path, "DBC file"):
            text = path.read_text(encoding="cp1252", errors="replace")
        try:
            db = cantools.database.load_string(text, database_format="dbc", strict=False)
        except (CantoolsError, ValueError, KeyError, IndexError) as err:
            reason = str(err).replace("\n", " ")
            raise LogFormatError(
                f"{path.name}: not a DBC file cantools can read: {reason:.300}; "
                "check the file (e.g. open it in CANdb++ or run 'cantools dump')"
            ) from err
        databases.append(db)
    return DbcSet(files=tuple(files), databases=tuple(databases))


def j1939_pgn(arbitration_id: NDArray[np.uint32] | int) -> NDArray[np.uint32]:
    """Parameter group number of 29-bit J1939 identifiers (priority and source dropped)."""
    ids = np.asarray(arbitration_id, dtype=np.uint32)
    pdu_format = (ids >> 16) & 0xFF
    pdu_specific = (ids >> 8) & 0xFF
    page = (ids >> 24) & 0x3
    pgn = (page << 16) | (pdu_format << 8) | np.where(pdu_format >= J1939_PDU2, pdu_specific, 0)
    return np.asarray(pgn, dtype=np.uint32)


def matches(message: Message, ids: NDArray[np.uint32], extended: BoolArray) -> BoolArray:
    """Which frames (`ids`, `extended`) carry `message`; J1939 messages match by PGN."""
    if message.protocol == "j1939":
        same = extended & (j1939_pgn(ids) == j1939_pgn(message.frame_id))
    else:
        same = (ids == message.frame_id) & (extended == bool(message.is_extended_frame))
    return np.asarray(same, dtype=bool)


def decode_signal(
    message: Message, signal: Signal, data: ByteMatrix, lengths: NDArray[np.int64]
) -> tuple[BoolArray, FloatArray]:
    """Physical values of `signal` in every row of `data` (frames of `message`).

    Args:
        message: The message the frames carry.
        signal: One of its signals.
        data: Frame bytes, one row per frame, zero-padded.
        lengths: Data bytes each frame really has.

    Returns:
        Which rows hold the signal (long enough and, if multiplexed, the right multiplexer
        value) and the physical values of those rows [DBC unit].
    """
    keep = _present(message, signal, data, lengths)
    raw = raw_value(signal, data[keep])
    if signal.is_float:
        bits = raw.astype(np.uint32) if signal.length == 32 else raw  # noqa: PLR2004
        values = bits.view(np.float32 if signal.length == 32 else np.float64).astype(float)  # noqa: PLR2004
    elif signal.is_signed:
        values = _signed(raw, signal.length).astype(float)
    else:
        values = raw.astype(float)
    return keep, values * float(signal.scale) + float(signal.offset)


def _present(
    message: Message, signal: Signal, data: ByteMatrix, lengths: NDArray[np.int64]
) -> BoolArray:
    first, count = _byte_span(signal)
    keep: BoolArray = lengths >= first + count
    if signal.multiplexer_ids and signal.multiplexer_signal:
        mux = message.get_signal_by_name(signal.multiplexer_signal)
        mux_keep = _present(message, mux, data, lengths) & keep
        selected = np.zeros(data.shape[0], dtype=bool)
        selected[mux_keep] = np.isin(
            raw_value(mux, data[mux_keep]), np.asarray(signal.multiplexer_ids, dtype=np.uint64)
        )
        keep = selected
    return keep


def _byte_span(signal: Signal) -> tuple[int, int]:
    """First byte and number of bytes holding the signal."""
    if signal.byte_order == "little_endian":
        first, offset = divmod(signal.start, 8)
    else:  # Motorola: the DBC start bit is the most significant bit, counted in its byte
        first, bit = divmod(signal.start, 8)
        offset = 7 - bit
    return first, (offset + signal.length + 7) // 8


def raw_value(signal: Signal, data: ByteMatrix) -> NDArray[np.uint64]:
    """The signal's bits in each row of `data`, as unsigned integers (no sign, no scale).

    Raises:
        LogFormatError: the signal spans more than eight bytes (a 64-bit value not aligned).
    """
    first, count = _byte_span(signal)
    if count > 8:  # noqa: PLR2004
        raise LogFormatError(
            f"signal {signal.name} spans {count} bytes; trfc decodes signals within 8 bytes"
        )
    cols = data[:, first : first + count].astype(np.uint64)
    word = np.zeros(data.shape[0], dtype=np.uint64)
    little = signal.byte_order == "little_endian"
    for k in range(count):
        shift = 8 * k if little else 8 * (count - 1 - k)
        word |= cols[:, k] << np.uint64(shift)
    if little:
        word >>= np.uint64(signal.start % 8)
    else:
        word >>= np.uint64(8 * count - (7 - signal.start % 8) - signal.length)
    mask = np.uint64((1 << signal.length) - 1)
    return word & mask


def _signed(raw: NDArray[np.uint64], length: int) -> NDArray[np.int64]:
    if length == 64:  # noqa: PLR2004
        return raw.view(np.int64)
    value = raw.astype(np.int64)
    return np.where(value >= 1 << (length - 1), value - (1 << length), value)
