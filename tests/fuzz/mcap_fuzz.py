"""MCAP seeds (mcap writers, trfc's simulator, hand-built records) and structure-aware mutators.

Mutators parse the record framing (opcode, length, content) at the top level and inside
chunks, so they can lie in exactly one place: a length, a chunk's claimed size or its
compression, a schema (recursive, garbage), a payload (empty, a JSON number, random bytes),
a log time.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import lz4.frame
import numpy as np
import zstandard
from mcap.writer import CompressionType

from tests.fuzz.formats import FuzzFormat, register
from tests.parsers import raw_mcap
from tests.parsers.logs import write_json_mcap, write_protobuf_mcap, write_ros2_mcap

MAGIC = raw_mcap.MAGIC
CHUNK, SCHEMA, CHANNEL, MESSAGE = 0x06, 0x03, 0x04, 0x05
Record = tuple[int, bytes]


def seeds(scratch: Path) -> list[bytes]:
    """Valid MCAP files of every layout trfc reads: small, so a read takes milliseconds."""
    out: list[bytes] = []
    rng = np.random.default_rng(0)
    topics = {
        "/eps/steer_current": rng.standard_normal(120),
        "/eps/steer_speed": rng.standard_normal(120),
        "/other/unrelated": rng.standard_normal(40),
    }
    for k, compression in enumerate(CompressionType):
        for chunked in (True, False):
            path = scratch / f"json{k}{chunked}.mcap"
            write_json_mcap(path, topics, compression=compression, chunked=chunked, chunk_size=2000)
            out.append(path.read_bytes())
        path = scratch / f"ros2{k}.mcap"
        write_ros2_mcap(path, n=60, compression=compression)
        out.append(path.read_bytes())
        path = scratch / f"proto{k}.mcap"
        write_protobuf_mcap(path, n=40, compression=compression)
        out.append(path.read_bytes())
    out.extend(_simulated(scratch))
    out.append(_raw(raw_mcap.cdr_speed_records(40), "zstd"))
    out.append(_raw(raw_mcap.json_speed_records(40), "lz4"))
    out.append(_raw(_recursive_records(), ""))
    return out


def _simulated(scratch: Path) -> list[bytes]:
    """Short simulated drives written by trfc's own MCAP writer (JSON and ROS 2 CDR)."""
    from trfc.simulation.scenarios import MuStep  # noqa: PLC0415
    from trfc.simulation.simulate import (  # noqa: PLC0415
        SensorSettings,
        SimulationSettings,
        simulate_drive,
    )
    from trfc.simulation.vehicle import PRESETS  # noqa: PLC0415
    from trfc.simulation.writers import write_drive  # noqa: PLC0415

    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8), MuStep(0.3, 0.2)),
        duration_s=0.6,
        seed=1,
        sensors=SensorSettings(steer_rate_hz=100.0, wheel_rate_hz=200.0, vehicle_rate_hz=20.0),
        grid_rate_hz=4000.0,
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    out = []
    for encoding in ("json", "ros2"):
        path = scratch / f"sim_{encoding}.mcap"
        write_drive(drive, path, encoding=encoding, force=True)
        out.append(path.read_bytes())
    return out


def _recursive_records() -> list[bytes]:
    return [
        raw_mcap.schema(1, "pkg/msg/Node", "ros2msg", b"float64 data\npkg/Node child\n"),
        raw_mcap.channel(1, 1, "/eps/steer_speed", "cdr"),
        *(raw_mcap.message(1, k * 10**7, raw_mcap.CDR_HEADER + b"\0" * 800) for k in range(5)),
    ]


def _raw(records: list[bytes], compression: str) -> bytes:
    body = b"".join(records)
    return _file([(CHUNK, _chunk_content(body, compression))])


# -- the record framing ----------------------------------------------------------------


def parse_records(data: bytes, start: int) -> tuple[list[Record], bytes]:
    """Records from `start` on, and whatever trails them (a footer's tail, garbage)."""
    records: list[Record] = []
    pos = start
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if pos + 9 + length > len(data):
            break
        records.append((opcode, data[pos + 9 : pos + 9 + length]))
        pos += 9 + length
    return records, data[pos:]


def join_records(records: list[Record]) -> bytes:
    return b"".join(struct.pack("<BQ", op, len(c)) + c for op, c in records)


def _file(records: list[Record], tail: bytes = b"") -> bytes:
    header = struct.pack("<I", 0) + struct.pack("<I", 4) + b"fuzz"
    return MAGIC + join_records([(0x01, header), *records]) + tail + MAGIC


def _split_chunk(content: bytes) -> tuple[int, int, int, int, str, bytes]:
    start, end, size, crc = struct.unpack_from("<QQQI", content, 0)
    (n,) = struct.unpack_from("<I", content, 28)
    compression = content[32 : 32 + n].decode("utf-8", "replace")
    (m,) = struct.unpack_from("<Q", content, 32 + n)
    return start, end, size, crc, compression, content[40 + n : 40 + n + m]


def _chunk_content(
    body: bytes, compression: str, *, size: int | None = None, crc: bool = True
) -> bytes:
    data = _compress(body, compression)
    name = compression.encode()
    head = struct.pack(
        "<QQQI", 0, 0, len(body) if size is None else size, zlib.crc32(body) if crc else 0
    )
    return head + struct.pack("<I", len(name)) + name + struct.pack("<Q", len(data)) + data


def _compress(body: bytes, compression: str) -> bytes:
    if compression == "zstd":
        return zstandard.ZstdCompressor().compress(body)
    if compression == "lz4":
        return lz4.frame.compress(body)
    return body


def _decompress(data: bytes, compression: str, size: int) -> bytes | None:
    try:
        if compression == "zstd":
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        if compression == "lz4":
            return bytes(lz4.frame.decompress(data))
    except (zstandard.ZstdError, RuntimeError, ValueError, MemoryError):
        return None
    return data if compression == "" else None


def _pick(rng: np.random.Generator, items: list[int]) -> int | None:
    return items[int(rng.integers(0, len(items)))] if items else None


LENGTH_LIES = (0, 1, 8, 21, 22, 2**31, 2**40, 2**63, 2**64 - 1)


def _lie(true: int, rng: np.random.Generator) -> int:
    choices = (*LENGTH_LIES, max(true - 1, 0), true + 1, int(rng.integers(0, 2**32)))
    return int(choices[int(rng.integers(0, len(choices)))])


def _top(data: bytes) -> tuple[list[Record], bytes] | None:
    if not data.startswith(MAGIC):
        return None
    return parse_records(data, len(MAGIC))


# -- mutators ----------------------------------------------------------------------------


def corrupt_record_length(data: bytes, rng: np.random.Generator) -> bytes:
    """Write a lying length into one top-level record's header."""
    parsed = _top(data)
    if parsed is None or not parsed[0]:
        return data
    records, _ = parsed
    k = int(rng.integers(0, len(records)))
    pos = len(MAGIC) + sum(9 + len(c) for _, c in records[:k])
    lie = _lie(len(records[k][1]), rng)
    return data[: pos + 1] + struct.pack("<Q", lie) + data[pos + 9 :]


def corrupt_chunk(data: bytes, rng: np.random.Generator) -> bytes:
    """Lie in one chunk: its claimed size, its compression name, or its data length."""
    parsed = _top(data)
    if parsed is None:
        return data
    records, tail = parsed
    k = _pick(rng, [i for i, (op, _) in enumerate(records) if op == CHUNK])
    if k is None:
        return data
    start, end, size, crc, compression, stored = _split_chunk(records[k][1])
    what = int(rng.integers(0, 3))
    if what == 0:
        size = _lie(size, rng)
    elif what == 1:  # claim another compression for the same bytes
        choices = ["", "zstd", "lz4", "bz2", "ZSTD", "zstd\0"]
        compression = choices[int(rng.integers(0, len(choices)))]
    else:
        stored = stored[: int(rng.integers(0, len(stored) + 1))]
    name = compression.encode()
    content = (
        struct.pack("<QQQI", start, end, size, crc)
        + struct.pack("<I", len(name))
        + name
        + struct.pack("<Q", len(stored))
        + stored
    )
    records[k] = (CHUNK, content)
    return _file(records[1:], tail) if records and records[0][0] == 0x01 else data


def corrupt_inside_chunk(data: bytes, rng: np.random.Generator) -> bytes:
    """Open one chunk, corrupt a record in it, close it again (valid CRC, maybe recompressed)."""
    parsed = _top(data)
    if parsed is None:
        return data
    records, tail = parsed
    k = _pick(rng, [i for i, (op, _) in enumerate(records) if op == CHUNK])
    if k is None:
        return data
    _, _, size, _, compression, stored = _split_chunk(records[k][1])
    body = _decompress(stored, compression, size)
    if body is None:
        return data
    inner, rest = parse_records(body, 0)
    if not inner:
        return data
    inner_bytes = _corrupt_inner(inner, rest, rng)
    if rng.random() < 0.3:
        compression = ["", "zstd", "lz4"][int(rng.integers(0, 3))]
    records[k] = (CHUNK, _chunk_content(inner_bytes, compression, crc=rng.random() < 0.8))
    return _file(records[1:], tail) if records[0][0] == 0x01 else data


PAYLOADS = (
    b"",
    b"\x00",
    b"\x00\x01",
    raw_mcap.CDR_HEADER,
    b"5",
    b"null",
    b"[1, 2]",
    b'"text"',
    b'{"data": "x"}',
    b'{"data": 1e999}',
    b'{"data": NaN}',
    b'{"data": ' + b"9" * 400 + b"}",
    b"\x01\x00\x00\x00" + b"\xff" * 8,
    b"\xff" * 64,
)
SCHEMAS = (
    (b"pkg/msg/Node", b"ros2msg", b"float64 data\npkg/Node child\n"),
    (b"pkg/msg/A", b"ros2msg", b"pkg/B b\n" + b"=" * 80 + b"\nMSG: pkg/B\npkg/A a\n"),
    (b"std_msgs/msg/Float64", b"ros2msg", b"float64[999999999] data\n"),
    (b"std_msgs/msg/Float64", b"ros2msg", b"float65 data\n"),
    (b"std_msgs/msg/Float64", b"ros2msg", b"string data\n"),
    (b"x.Y", b"protobuf", b"\xff\xfe\x00garbage"),
    (b"x", b"jsonschema", b"{"),
    (b"std_msgs/msg/Float64", b"ros2idl", b"module x {};"),
)


def _corrupt_inner(inner: list[Record], rest: bytes, rng: np.random.Generator) -> bytes:
    what = int(rng.integers(0, 5))
    k = int(rng.integers(0, len(inner)))
    opcode, content = inner[k]
    if what == 0:  # a lying length
        raw = join_records(inner)
        pos = sum(9 + len(c) for _, c in inner[:k])
        return raw[: pos + 1] + struct.pack("<Q", _lie(len(content), rng)) + raw[pos + 9 :] + rest
    messages = [i for i, (op, _) in enumerate(inner) if op == MESSAGE]
    schemas = [i for i, (op, _) in enumerate(inner) if op == SCHEMA]
    if what == 1 and messages:  # another payload
        m = _pick(rng, messages)
        assert m is not None
        head = inner[m][1][:22]
        inner[m] = (MESSAGE, head + PAYLOADS[int(rng.integers(0, len(PAYLOADS)))])
    elif what == 2 and messages:  # a far-off or wrapped log time
        m = _pick(rng, messages)
        assert m is not None
        c = bytearray(inner[m][1])
        lie = [2**63 - 1, 2**63, 2**64 - 1, 10**17, 0][int(rng.integers(0, 5))]
        c[6:14] = struct.pack("<Q", lie)
        inner[m] = (MESSAGE, bytes(c))
    elif what == 3 and schemas:
        s = _pick(rng, schemas)
        assert s is not None
        (schema_id,) = struct.unpack_from("<H", inner[s][1], 0)
        name, encoding, text = SCHEMAS[int(rng.integers(0, len(SCHEMAS)))]
        parts = [struct.pack("<I", len(x)) + x for x in (name, encoding, text)]
        inner[s] = (SCHEMA, struct.pack("<H", schema_id) + b"".join(parts))
    elif what == 4:
        if rng.random() < 0.5:
            inner.insert(k, inner[k])
        else:
            del inner[k]
    else:
        c = bytearray(content)
        if c:
            c[int(rng.integers(0, len(c)))] ^= 0xFF
        inner[k] = (opcode, bytes(c))
    return join_records(inner) + rest


register(
    FuzzFormat(
        name="mcap",
        suffix=".mcap",
        seeds=seeds,
        mutators=(corrupt_record_length, corrupt_chunk, corrupt_inside_chunk, corrupt_inside_chunk),
    )
)
