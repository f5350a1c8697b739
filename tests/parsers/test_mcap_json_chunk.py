"""A chunk decoded in one msgspec call gives each payload's own values, or steps aside.

`mcap_json.chunk_columns` turns a chunk into one JSON array. A damaged or crafted payload
must not borrow its neighbour's text (a payload ending inside a string merges with the next;
one holding two values splits in two): every such chunk must be refused, so that the
per-channel path gives today's values or error.
"""

import json
import subprocess
import sys

import msgspec
import numpy as np
import pytest
from numpy.testing import assert_array_equal
from trfc.errors import ChannelError, LogFormatError, TrfcError
from trfc.parsers import mcap_decode, mcap_json, mcap_reader, mcap_records
from trfc.parsers.mcap_json import chunk_columns, json_columns
from trfc.parsers.mcap_reader import read_mcap

from tests.parsers import raw_mcap
from tests.parsers.logs import T0_NS
from tests.parsers.test_mcap_json import _generic, _number_texts, _same_bits, _write

DATA = [("data",)]


def _chunk(messages):
    """A decompressed chunk of message records: `messages` is a list of (channel id, payload)."""
    records = [raw_mcap.message(cid, T0_NS + k, p) for k, (cid, p) in enumerate(messages)]
    offsets = np.cumsum([0] + [len(r) for r in records[:-1]]).astype(np.int64)
    buf = np.frombuffer(b"".join(records), np.uint8)
    ids = np.array([cid for cid, _ in messages])
    return buf, offsets, ids


def _columns(payloads, paths=DATA):
    """chunk_columns of one channel's `payloads`, as json_columns takes them."""
    buf, offsets, _ = _chunk([(1, p) for p in payloads])
    got = chunk_columns(buf, offsets, [(offsets, paths)])
    return None if got is None else got[0]


def test_values_are_bit_identical_to_each_message_decoded_alone():
    rng = np.random.default_rng(21)
    texts = _number_texts(rng, 500)
    payloads = [f'{{"data": {t}}}'.encode() for t in texts]
    got = _columns(payloads)
    assert got is not None
    _same_bits(got[0], _generic(payloads, ("data",)))
    _same_bits(got[0], json_columns(payloads, DATA)[0])


def test_channels_interleaved_with_nested_paths_and_strings_that_look_like_json():
    rng = np.random.default_rng(22)
    n = 300
    messages = []
    for k in range(n):
        note = ['a"b,"}', "x\\", '{"data": 9}, {"data": 8}', "],[", "\\u0022"][k % 5]
        messages.append((1, json.dumps({"data": float(rng.standard_normal()), "s": note}).encode()))
        column = {"header": {"stamp": {"sec": k}}, "v": [k * 0.5, -1], "note": note}
        messages.append((2, (" \t" * (k % 3) + json.dumps(column) + "\r\n" * (k % 2)).encode()))
        if k % 4 == 0:  # a third channel only counted, irregularly spaced
            messages.append((3, b'{"other": [1, {"a": null}], "data": 1}'))
    buf, offsets, ids = _chunk(messages)
    paths = {1: [("data",)], 2: [("header", "stamp", "sec"), ("v", 0)], 3: []}
    got = chunk_columns(buf, offsets, [(offsets[ids == c], p) for c, p in paths.items()])
    assert got is not None
    for (cid, p), columns in zip(paths.items(), got, strict=True):
        payloads = [m for c, m in messages if c == cid]
        assert len(columns) == len(p)
        for column, path in zip(columns, p, strict=True):
            _same_bits(column, _generic(payloads, path))


# Each would shift values between messages if a chunk were only counted: the per-message
# path refuses every one (json.loads: not one JSON object, or a field of another kind)
HOSTILE = {
    "merge": [b'{"data": 1, "y": "', b'"}'],  # one value across two payloads
    "split": [b'{"data": 1},{"data": 2}'],  # two values in one payload
    "split and merge": [b'{"data": 1},{"data": 2}', b'{"data": 3, "y": "', b'"}'],
    "forged separator": [b'{"data": 1},12345,{"data": 2}'],
    "string left open": [b'{"data": 1, "s": "\\"}'],  # the quote is escaped
    "trailing garbage": [b'{"data": 1} x'],
    "closes the list": [b'{"data": 1}]'],
    "closes twice": [b'{"data": 1}}'],
    "opens an array": [b'[{"data": 1}'],
    "empty": [b""],
    "whitespace only": [b" \n"],
    "number": [b"5"],
    "array": [b"[1, 2]"],
    "string": [b'"data"'],
    "null": [b"null"],
    "true": [b"true"],
    "NaN": [b'{"data": NaN}'],
    "null field": [b'{"data": null}'],
    "string field": [b'{"data": "1.5"}'],
    "bool field": [b'{"data": true}'],
    "too large": [b'{"data": 1e400}'],
    "not UTF-8": [b'{"data": 1, "s": "\xff"}'],
    "byte-order mark": [b'\xef\xbb\xbf{"data": 1}'],
}

READ_TODAY = {"NaN", "too large", "byte-order mark"}
"""Messages json.loads reads (NaN, inf, UTF-8 with a byte-order mark); all others it refuses."""


@pytest.mark.parametrize("name", HOSTILE)
def test_a_payload_that_is_not_one_value_of_its_own_makes_the_chunk_step_aside(name):
    good = [b'{"data": %d.5}' % k for k in range(40)]
    payloads = good[:20] + HOSTILE[name] + good[20:]
    assert _columns(payloads) is None
    assert json_columns(payloads, DATA) is None  # the per-channel fast path steps aside too


def test_a_plain_batch_decode_would_shift_values_where_the_check_refuses():
    """The test above can fail: a split and a merge keep a naive count but shift values."""
    payloads = [b'{"data": 0}', *HOSTILE["split and merge"], b'{"data": 4}']
    naive = msgspec.json.decode(b"[" + b",".join(payloads) + b"]")
    assert len(naive) == len(payloads)  # the count matches ...
    assert [m["data"] for m in naive] == [0, 1, 2, 3, 4]  # ... but message 2 took 2, not 3
    assert _columns(payloads) is None


def test_a_guessed_separator_is_refused_and_each_process_draws_its_own():
    guessed = b",%d," % (mcap_json._NONCE ^ 1)
    payloads = [b'{"data": 1}' + guessed + b'{"data": 2}', b'{"data": 3, "y": "', b'"}']
    assert _columns(payloads) is None
    # the check rests on N being unknown to whoever wrote the file: with it, a split and a
    # merge would pass. N is drawn from `secrets` when trfc starts, so no file can hold it
    known = b",%d," % mcap_json._NONCE
    assert _columns([payloads[0].replace(guessed, known), *payloads[1:]]) is not None
    draw = [sys.executable, "-c", "from trfc.parsers import mcap_json; print(mcap_json._NONCE)"]
    drawn = {subprocess.run(draw, capture_output=True, check=True).stdout for _ in range(2)}
    assert len(drawn) == 2  # two starts, two numbers (2^-63 to fail)


def test_a_missing_field_sends_back_only_its_channel():
    messages = [(1, b'{"data": %d}' % k) for k in range(10)]
    messages += [(2, b'{"data": 1.5}'), (2, b'{"value": 2}'), (3, b'{"a": {"b": 1}}'), (3, b"{}")]
    messages += [(4, b'{"v": [1.5]}'), (4, b'{"v": [true]}')]
    buf, offsets, ids = _chunk(messages)
    paths = {1: DATA, 2: DATA, 3: [("a", "b")], 4: [("v", 0)]}
    got = chunk_columns(buf, offsets, [(offsets[ids == c], p) for c, p in paths.items()])
    assert got is not None
    assert_array_equal(got[0][0], np.arange(10.0))
    assert got[1:] == [None, None, None]


def test_a_chunk_that_is_not_message_records_back_to_back_is_refused():
    buf, offsets, _ = _chunk([(1, b'{"data": 1}'), (1, b'{"data": 2}')])
    mine = [(offsets, DATA)]
    assert chunk_columns(buf, offsets, mine) is not None
    assert chunk_columns(buf[:-1], offsets, mine) is None  # the last record cut short
    assert chunk_columns(buf, offsets[1:], [(offsets[1:], DATA)]) is None  # not from byte 0
    other = buf.copy()
    other[offsets[1]] = mcap_records.OPCODE_CHANNEL
    assert chunk_columns(other, offsets, mine) is None
    assert chunk_columns(buf, offsets, [(offsets + 1, DATA)]) is None  # not its records
    assert chunk_columns(buf, offsets, [(offsets, [])]) is None  # nothing to decode
    assert chunk_columns(buf, offsets, [(offsets, [("a",), ("a", "b")])]) is None  # conflict


def _read_or_error(path, **kwargs):
    try:
        read = read_mcap(path, **kwargs)
    except TrfcError as err:
        return type(err), str(err)
    return {
        k: (s.values.view(np.uint64).tolist(), s.time_s.tolist()) for k, s in read.signals.items()
    }


def _generic_read_or_error(monkeypatch, path):
    with monkeypatch.context() as m:
        m.setattr(mcap_reader, "json_chunk", lambda *_: {})
        m.setattr(mcap_decode, "json_columns_in", lambda *_: None)
        m.setattr(mcap_decode, "json_columns", lambda *_: None)
        m.setattr(mcap_records, "_GUESS_AFTER", -1)
        return _read_or_error(path)


@pytest.fixture
def chunk_calls(monkeypatch):
    """The channels each chunk decoded whole, in order."""
    calls: list[list[int]] = []

    def counted(*args):
        got = mcap_decode.json_chunk(*args)
        calls.append(sorted(got))
        return got

    monkeypatch.setattr(mcap_reader, "json_chunk", counted)
    return calls


def test_read_mcap_decodes_chunks_whole_with_the_generic_values(tmp_path, monkeypatch, chunk_calls):
    rng = np.random.default_rng(23)
    texts = _number_texts(rng, 100)
    path = tmp_path / "whole.mcap"
    _write(
        path,
        {
            "/eps/steer_speed": [b'{"data": %s}' % t.encode() for t in texts],
            "/eps/steer_current": [
                b'{"data": %r, "k": "x"}' % float(v) for v in rng.normal(size=len(texts))
            ],
        },
        chunk_size=2000,
    )
    fast = _read_or_error(path)
    assert len(chunk_calls) > 3 and all(c == [1, 2] for c in chunk_calls[1:])  # all but the first
    assert fast == _generic_read_or_error(monkeypatch, path)


@pytest.mark.parametrize("name", HOSTILE)
def test_read_mcap_gives_the_generic_values_or_error_on_a_hostile_message(
    tmp_path, monkeypatch, chunk_calls, name
):
    good = [b'{"data": %d.25}' % k for k in range(200)]
    path = tmp_path / "hostile.mcap"
    _write(path, {"/eps/steer_speed": good[:150] + HOSTILE[name] + good[150:]}, chunk_size=1000)
    got = _read_or_error(path)
    assert got == _generic_read_or_error(monkeypatch, path)
    if name in READ_TODAY:
        assert isinstance(got, dict)
        assert len(got["steer_speed"][0]) == len(good) + 1
    else:  # refused today, with the error of the message
        assert isinstance(got, tuple)
        assert got[0] in (ChannelError, LogFormatError)
    assert [] in chunk_calls[1:] and [1] in chunk_calls  # whole before it, then sent back


def test_a_channel_that_keeps_failing_stops_being_tried(tmp_path, chunk_calls):
    path = tmp_path / "strings.mcap"
    speed = [b'{"data": %d}' % k for k in range(300)]
    notes = [b'{"data": "note %d"}' % k for k in range(300)]  # counted only, a string field
    _write(path, {"/eps/steer_speed": speed, "/notes": notes}, chunk_size=1000)
    read = read_mcap(path)
    assert_array_equal(read.signals["steer_speed"].values, np.arange(300.0))
    assert len(chunk_calls) > mcap_decode.MAX_CHUNK_MISSES + 2  # every chunk asked, but
    assert not any(chunk_calls)  # the string field refused each: the per-channel path read it


def test_random_damage_never_gives_values_the_messages_alone_do_not():
    """Chunks of payloads with bytes changed, cut or added at random, JSON's own most often.

    Wherever chunk_columns answers for a channel, each message decoded alone must give the
    same values (json_columns, and the generic decoder); where a message alone fails, the
    chunk must not answer for its channel.
    """
    rng = np.random.default_rng(24)
    alphabet = np.frombuffer(b'{}[],:"\\ \t\n0123456789.eE-+datnulrsfNI\xff', np.uint8)
    answered = refused = damaged_answered = 0
    for _ in range(400):
        messages, damaged = [], set()
        for k in range(int(rng.integers(1, 30))):
            cid = int(rng.integers(1, 3))
            text = json.dumps({"data": float(rng.normal()), "s": 'q"\\,}' * (k % 2)}).encode()
            edited = bytearray(text)
            for _ in range(int(rng.poisson(0.15))):
                at, cut = int(rng.integers(0, len(edited) + 1)), int(rng.integers(0, 3))
                edited[at : at + cut] = bytes([int(rng.choice(alphabet))]) * int(rng.integers(0, 3))
            if edited != text:
                damaged.add(cid)
            messages.append((cid, bytes(edited)))
        buf, offsets, ids = _chunk(messages)
        present = [c for c in (1, 2) if (ids == c).any()]
        got = chunk_columns(buf, offsets, [(offsets[ids == c], DATA) for c in present])
        for j, c in enumerate(present):
            if got is None or got[j] is None:
                refused += 1
                continue
            answered += 1
            damaged_answered += c in damaged
            payloads = [m for i, m in messages if i == c]
            alone = json_columns(payloads, DATA)
            assert alone is not None
            _same_bits(got[j][0], alone[0])
            _same_bits(got[j][0], _generic(payloads, ("data",)))
    assert answered > 100 and refused > 100  # both branches are exercised, and damage that
    assert damaged_answered > 20  # leaves each payload one value (in a string, a digit) too
