"""MCAP files assembled record by record, for inputs no well-behaved writer would produce.

The mcap library's record classes write the framing (header, chunk, data end, footer); the
records inside a chunk are packed here by hand so that their lengths and contents can lie.
"""

from __future__ import annotations

import struct
from pathlib import Path

import lz4.frame
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Chunk, DataEnd, Footer, Header

MAGIC = b"\x89MCAP0\r\n"


def record(opcode: int, content: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(content)) + content


def _text(value: str | bytes) -> bytes:
    raw = value.encode() if isinstance(value, str) else value
    return struct.pack("<I", len(raw)) + raw


def schema(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    return record(3, struct.pack("<H", schema_id) + _text(name) + _text(encoding) + _text(data))


def channel(channel_id: int, schema_id: int, topic: str, encoding: str) -> bytes:
    content = struct.pack("<HH", channel_id, schema_id) + _text(topic) + _text(encoding)
    return record(4, content + struct.pack("<I", 0))


def message(channel_id: int, log_time_ns: int, data: bytes) -> bytes:
    return record(5, struct.pack("<HIQQ", channel_id, 0, log_time_ns, log_time_ns) + data)


def compress(body: bytes, compression: str) -> bytes:
    if compression == "zstd":
        return zstandard.ZstdCompressor(write_content_size=False).compress(body)
    if compression == "lz4":
        return lz4.frame.compress(body)
    return body


def write_chunked(
    path: Path,
    records: list[bytes],
    *,
    compression: str = "",
    claimed_size: int | None = None,
) -> Path:
    """One chunk holding `records`; its header may claim another uncompressed size."""
    body = b"".join(records)
    out = RecordBuilder()
    Header(profile="", library="trfc tests").write(out)
    Chunk(
        message_start_time=0,
        message_end_time=0,
        uncompressed_size=len(body) if claimed_size is None else claimed_size,
        uncompressed_crc=0,
        compression=compression,
        data=compress(body, compression),
    ).write(out)
    DataEnd(0).write(out)
    Footer(0, 0, 0).write(out)
    path.write_bytes(MAGIC + out.end() + MAGIC)
    return path


FLOAT64_MSG = b"float64 data\n"
CDR_HEADER = b"\x00\x01\x00\x00"


def json_speed_records(n: int = 20, *, rate_hz: float = 100.0) -> list[bytes]:
    """A JSON /eps/steer_speed channel with `n` messages."""
    return [
        schema(1, "std_msgs/msg/Float64", "jsonschema", b"{}"),
        channel(1, 1, "/eps/steer_speed", "json"),
        *(message(1, round(k * 1e9 / rate_hz), b'{"data": %d}' % k) for k in range(n)),
    ]


def cdr_speed_records(n: int = 20, *, rate_hz: float = 100.0) -> list[bytes]:
    """A ROS 2 CDR std_msgs/Float64 /eps/steer_speed channel with `n` messages."""
    return [
        schema(1, "std_msgs/msg/Float64", "ros2msg", FLOAT64_MSG),
        channel(1, 1, "/eps/steer_speed", "cdr"),
        *(
            message(1, round(k * 1e9 / rate_hz), CDR_HEADER + struct.pack("<d", k))
            for k in range(n)
        ),
    ]


def write_unchunked(path: Path, records: list[bytes]) -> Path:
    """`records` at the top level, outside any chunk."""
    head = RecordBuilder()
    Header(profile="", library="trfc tests").write(head)
    tail = RecordBuilder()
    DataEnd(0).write(tail)
    Footer(0, 0, 0).write(tail)
    path.write_bytes(MAGIC + head.end() + b"".join(records) + tail.end() + MAGIC)
    return path
