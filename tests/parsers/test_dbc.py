"""Vectorised DBC decoding against cantools' decode_message, frame by frame."""

import numpy as np
import pytest
from cantools.database.can import Database, Message, Signal
from cantools.database.conversion import BaseConversion
from trfc.errors import ChannelError, LogFormatError
from trfc.parsers.dbc import decode_signal, j1939_pgn, load_dbc

from tests.parsers.can_logs import write_dbc


def _sig(
    name,
    start,
    length,
    *,
    order="little_endian",
    signed=False,
    scale=1.0,
    offset=0.0,
    is_float=False,
    mux_ids=None,
    is_mux=False,
):
    return Signal(
        name,
        start,
        length,
        byte_order=order,
        is_signed=signed,
        conversion=BaseConversion.factory(scale=scale, offset=offset, is_float=is_float),
        multiplexer_ids=mux_ids,
        multiplexer_signal="Mode" if mux_ids else None,
        is_multiplexer=is_mux,
    )


MESSAGE = Message(
    0x1ABCDE01,
    "MIXED",
    16,
    [
        _sig("Mode", 0, 2, is_mux=True),
        _sig("LeUnsigned", 2, 13, scale=0.5, offset=-10.0),
        _sig("LeSigned", 15, 17, signed=True, scale=0.01, mux_ids=[1]),
        _sig("BeSigned", 39, 12, order="big_endian", signed=True, scale=0.1, mux_ids=[0, 2]),
        _sig("BeUnsigned", 45, 19, order="big_endian", scale=2.0),
        _sig("Float", 64, 32, is_float=True),
        _sig("Double", 96, 32, signed=True, scale=1e-3, offset=5.0),
    ],
    is_extended_frame=True,
    is_fd=True,
    strict=False,
)


def test_vectorised_decoding_equals_cantools():
    rng = np.random.default_rng(3)
    n = 500
    data = rng.integers(0, 256, (n, 16), dtype=np.uint8)
    floats = rng.normal(0, 100, n).astype("<f4")
    data[:, 8:12] = floats.view(np.uint8).reshape(n, 4)
    data[:, 0] = (data[:, 0] & 0xFC) | rng.integers(0, 3, n, dtype=np.uint8)  # mux 0, 1, 2
    lengths = np.full(n, 16, dtype=np.int64)
    db = Database(messages=[MESSAGE], strict=False)
    expected = [
        db.decode_message(MESSAGE.frame_id, bytes(row), decode_choices=False) for row in data
    ]
    for signal in MESSAGE.signals:
        keep, values = decode_signal(MESSAGE, signal, data, lengths)
        present = np.array([signal.name in e for e in expected])
        np.testing.assert_array_equal(keep, present, err_msg=signal.name)
        want = np.array([float(e[signal.name]) for e in expected if signal.name in e])
        # the same arithmetic: float64 raw × scale + offset, equal to rounding
        np.testing.assert_allclose(values, want, rtol=1e-12, atol=1e-12, err_msg=signal.name)


def test_short_frames_are_left_out():
    data = np.zeros((3, 16), dtype=np.uint8)
    keep, _ = decode_signal(
        MESSAGE, MESSAGE.get_signal_by_name("Float"), data, np.array([8, 12, 16])
    )
    assert keep.tolist() == [False, True, True]


def test_j1939_pgn_drops_priority_and_source():
    assert int(j1939_pgn(0x0CF00400)) == int(j1939_pgn(0x8CF004FE & 0x1FFFFFFF)) == 0xF004
    assert int(j1939_pgn(0x18EA00FE)) == 0xEA00  # PDU1: destination not part of the PGN


def test_dbc_that_does_not_parse(tmp_path):
    bad = tmp_path / "broken.dbc"
    bad.write_text('BO_ 12 X: 8 Y\n SG_ bad : 0|8@1+ (1,0 [0|1] "" Z\n')
    with pytest.raises(
        LogFormatError, match=r"^broken\.dbc: not a DBC file cantools can read: .*line 2"
    ):
        load_dbc([bad])


def test_unknown_message_and_signal_name_close_matches(tmp_path):
    dbc = load_dbc([write_dbc(tmp_path / "vehicle.dbc")])
    with pytest.raises(
        ChannelError,
        match=r"^map\.toml steer_current: message 'EPS_CURRNT' is not in vehicle\.dbc; close matches: EPS_CURRENT, EPS_COLUMN$",
    ):
        dbc.message("EPS_CURRNT", entry="map.toml steer_current")
    message, path = dbc.message("EPS_CURRENT", entry="x")
    with pytest.raises(
        ChannelError,
        match=r"^e: message 'EPS_CURRENT' in vehicle\.dbc has no signal 'MotorCurent'; close matches: MotorCurrent; its signals: MotorCurrent$",
    ):
        dbc.signal(message, "MotorCurent", path=path, entry="e")
