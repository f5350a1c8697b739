"""The bulk JSON path gives the generic decoder's values bit for bit, or steps aside."""

import json

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer
from numpy.testing import assert_array_equal
from trfc.errors import ChannelError, LogFormatError
from trfc.parsers import mcap_decode, mcap_json, mcap_reader, mcap_records
from trfc.parsers.channels import ChannelSpec
from trfc.parsers.fieldpath import extract
from trfc.parsers.mcap_json import json_columns
from trfc.parsers.mcap_reader import read_mcap

from tests.parsers.logs import T0_NS


def _generic(payloads, path):
    """What mcap_decode's generic loop computes for one path."""
    return np.array([float(extract(json.loads(p), path)) for p in payloads])


def _same_bits(a, b):
    assert a.dtype == b.dtype == np.float64
    assert_array_equal(a.view(np.uint64), b.view(np.uint64))  # also tells -0.0 from 0.0


def _number_texts(rng, n):
    """Number literals of every JSON form: reprs, exponents, long mantissas, ints, -0."""
    values = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
    texts = [repr(float(v)) for v in values]
    texts += [
        f"{rng.integers(1, 10)}.{rng.integers(0, 10**18):018d}{rng.integers(0, 10**9)}e{e}"
        for e in rng.integers(-330, 300, n)
    ]  # more digits than a double holds
    texts += ["-0", "0", "-0.0", "1E5", "2e-308", "4.9e-324", "1.7976931348623157e308"]
    texts += [str(int(x)) for x in (2**53 + 1, 2**63 - 1, 2**63 + 1, 2**64 - 1, 2**64 + 3)]
    texts += [str(-(2**63)), "123456789012345678901234567890"]
    return texts


def test_numbers_of_every_form_are_bit_identical():
    rng = np.random.default_rng(4)
    texts = _number_texts(rng, 2000)
    payloads = [f'{{"data": {t}}}'.encode() for t in texts]
    (got,) = json_columns(payloads, [("data",)])
    _same_bits(got, _generic(payloads, ("data",)))


def test_nested_fields_arrays_and_varying_layouts():
    rng = np.random.default_rng(5)
    texts = _number_texts(rng, 300)
    payloads = []
    for k, t in enumerate(texts):
        message = {
            "header": {"stamp": {"sec": k, "nanosec": 7}, "frame_id": "x1 2e3"},
            "velocity": [float(k), -1.5, {"z": k}],
            "note": "NaN" if k % 3 else "1.5",  # a NaN-like string where nobody looks
        }
        if k % 2:  # keys in another order, extra keys, an escaped key name
            message = {"extra": [1, 2, {"a": None}], **dict(reversed(message.items()))}
        text = json.dumps(message).replace(
            '"velocity"', '"veloc\\u0069ty"' if k % 5 == 0 else '"velocity"'
        )
        text = text.replace(f'"sec": {k}', '"sec": ' + t)
        payloads.append(text.encode())
    paths = [
        ("header", "stamp", "sec"),
        ("velocity", 0),
        ("velocity", 2, "z"),
        ("header", "stamp", "nanosec"),
    ]
    got = json_columns(payloads, paths)
    assert got is not None
    for column, path in zip(got, paths, strict=True):
        _same_bits(column, _generic(payloads, path))


def test_duplicate_keys_take_the_last_as_json_loads_does():
    payloads = [b'{"data": 1, "data": 2.5}', b'{"data": 3e1}']
    (got,) = json_columns(payloads, [("data",)])
    _same_bits(got, _generic(payloads, ("data",)))


@pytest.mark.parametrize(
    "odd",
    [
        b'{"data": NaN}',  # json.loads takes it; msgspec does not
        b'{"data": Infinity}',
        b'{"data": "NaN"}',  # a string: the generic decoder's error
        b'{"data": "1.5"}',
        b'{"data": true}',
        b'{"data": null}',
        b'{"other": 1}',
        b'{"data": 1e400}',
        b'{"data": 1, "label": "\xff"}',  # not UTF-8 where msgspec would not look
        b'\xef\xbb\xbf{"data": 1}',
        b"[1, 2]",
        b'{"data": 1',
    ],
)
def test_a_message_the_fast_path_cannot_vouch_for_sends_the_batch_back(odd):
    payloads = [b'{"data": 1.25}', odd, b'{"data": 2}']
    assert json_columns(payloads, [("data",)]) is None


def test_array_item_that_is_not_a_number_sends_the_batch_back():
    payloads = [b'{"v": [1, 2]}', b'{"v": [true, 2]}']
    assert json_columns(payloads, [("v", 0)]) is None
    assert json_columns([b'{"v": [1]}'], [("v", 1)]) is None
    assert json_columns([b'{"v": [%d]}' % 10**400], [("v", 0)]) is None


def test_paths_that_cannot_be_one_struct_are_left_to_the_generic_decoder():
    payloads = [b'{"a": {"b": 1}}']
    assert json_columns(payloads, [("a",), ("a", "b")]) is None
    assert json_columns(payloads, [(0, "a")]) is None
    assert json_columns(payloads, [("__class__",)]) is None


def _write(path, payloads, *, chunk_size=4000):
    with path.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, chunk_size=chunk_size)
        writer.start()
        cids = {t: writer.register_channel(t, "json", 0) for t in payloads}
        k = 0
        for i in range(max(len(p) for p in payloads.values())):
            for topic, items in payloads.items():
                if i < len(items):
                    t = T0_NS + 1000 * k
                    writer.add_message(cids[topic], log_time=t, data=items[i], publish_time=t)
                    k += 1
        writer.finish()


def _generic_read(monkeypatch, path, **kwargs):
    with monkeypatch.context() as m:
        m.setattr(mcap_reader, "json_chunk", lambda *_: {})
        m.setattr(mcap_decode, "json_columns_in", lambda *_: None)
        m.setattr(mcap_decode, "json_columns", lambda *_: None)
        m.setattr(mcap_records, "_GUESS_AFTER", -1)  # the record walk, never the guess
        return read_mcap(path, **kwargs)


def test_read_mcap_fast_and_generic_agree_on_nested_json(tmp_path, monkeypatch):
    rng = np.random.default_rng(6)
    texts = _number_texts(rng, 200)
    column = [
        json.dumps({"header": {"stamp": {"sec": k}}, "velocity": [0.5, k]})
        .replace(f"[0.5, {k}]", f"[{t}, {k}]")
        .encode()
        + (b" " * (k % 4))  # lengths vary: the guessed record starts are used
        for k, t in enumerate(texts)
    ]
    motor = [
        json.dumps({"current_q": float(v), "k": k}).encode()
        for k, v in enumerate(rng.standard_normal(len(column)))
    ]
    path = tmp_path / "nested.mcap"
    _write(path, {"/eps/column": column, "/eps/motor": motor})
    channel_map = {
        "steer_speed": ChannelSpec(
            "steer_speed", topic="/eps/column", field=("velocity", 0), scale=0.5
        ),
        "steer_current": ChannelSpec("steer_current", topic="/eps/motor", field=("current_q",)),
    }
    used = []

    def counted(*args):
        used.append(mcap_json.json_columns_in(*args) is not None)
        return mcap_json.json_columns_in(*args)

    monkeypatch.setattr(mcap_decode, "json_columns_in", counted)
    fast = read_mcap(path, channel_map=channel_map)
    assert used and all(used)  # every batch took the fast path
    generic = _generic_read(monkeypatch, path, channel_map=channel_map)
    for name in channel_map:
        _same_bits(fast.signals[name].values, generic.signals[name].values)
        assert_array_equal(fast.signals[name].time_s, generic.signals[name].time_s)
    assert fast.signals["steer_speed"].values.size == len(column)


def test_a_nan_like_string_gives_the_generic_error(tmp_path, monkeypatch):
    path = tmp_path / "strings.mcap"
    messages = [b'{"data": %d}' % k for k in range(100)] + [b'{"data": "NaN"}']
    _write(path, {"/eps/steer_speed": messages})
    pattern = r"^strings\.mcap: field 'data' of /eps/steer_speed is str 'NaN', not a number$"
    with pytest.raises(ChannelError, match=pattern):
        read_mcap(path)
    with pytest.raises(ChannelError, match=pattern):
        _generic_read(monkeypatch, path)


def test_nan_literals_are_read_as_json_loads_reads_them(tmp_path, monkeypatch):
    path = tmp_path / "nan.mcap"
    messages = [b'{"data": %s}' % (b"NaN" if k % 7 == 0 else b"%d.5" % k) for k in range(300)]
    _write(path, {"/eps/steer_speed": messages}, chunk_size=500)
    fast = read_mcap(path).signals["steer_speed"].values
    _same_bits(fast, _generic_read(monkeypatch, path).signals["steer_speed"].values)
    assert np.isnan(fast[::7]).all()


def test_an_undecodable_message_gives_the_generic_error(tmp_path):
    path = tmp_path / "bad.mcap"
    _write(path, {"/eps/steer_speed": [b'{"data": 1}', b'{"data": 2', b'{"data": 3}']})
    with pytest.raises(LogFormatError, match=r"a message of /eps/steer_speed cannot be decoded as"):
        read_mcap(path)


def _chunk(records):
    return np.frombuffer(
        b"".join(bytes([op]) + len(c).to_bytes(8, "little") + c for op, c in records), np.uint8
    )


def test_guessed_record_starts_equal_the_walk():
    rng = np.random.default_rng(7)
    guessed_any = 0
    for _ in range(200):
        opcodes = rng.choice([3, 4, 5], size=int(rng.integers(1, 80)))
        records = [
            (  # a message record holds at least its header (22 bytes); others anything
                int(op),
                rng.integers(0, 256, int(rng.integers(22 if op == 5 else 0, 60)))
                .astype(np.uint8)
                .tobytes(),
            )
            for op in opcodes
        ]
        buf = _chunk(records)
        walked = np.cumsum([0] + [9 + len(c) for _, c in records[:-1]])
        guessed = mcap_records.chained_offsets(buf)
        if guessed is not None:  # None leaves it to the walk, which is always right
            assert_array_equal(guessed, walked)
            guessed_any += 1
        assert_array_equal(mcap_records.record_offsets(buf)[0], walked)
    assert guessed_any > 100  # random bytes rarely fool the pruning; the check catches them


def test_a_short_message_record_is_refused_on_the_guessed_path_too():
    rng = np.random.default_rng(11)
    records = [(5, bytes(rng.integers(22, 60, dtype=np.uint8))) for _ in range(80)]
    records[70] = (5, b"x" * 21)  # past the walk's first records: found by the guess
    buf = _chunk(records)
    assert mcap_records.chained_offsets(buf) is not None
    with pytest.raises(ValueError, match="fewer than a message header"):
        mcap_records.record_offsets(buf)


def test_guess_refuses_garbled_or_foreign_records():
    good = _chunk([(5, b"x" * 20), (5, b"y" * 21), (5, b"z" * 22)])
    assert mcap_records.chained_offsets(good) is not None
    assert mcap_records.chained_offsets(good[:-1]) is None  # last record cut short
    foreign = _chunk([(5, b"x" * 20), (9, b"y" * 21), (5, b"z" * 22)])
    assert mcap_records.chained_offsets(foreign) is None  # the walk reads opcode 9 too
    assert mcap_records.chained_offsets(good[:5]) is None


def test_guess_gives_way_to_the_walk_on_opcode_like_bytes():
    buf = np.full(1 << 16, 5, dtype=np.uint8)  # every byte a candidate: the guess would cost
    assert mcap_records.chained_offsets(buf) is None  # memory; the walk stops at once
    with pytest.raises(ValueError, match="runs past the chunk end"):
        mcap_records.record_offsets(buf)
