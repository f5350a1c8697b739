"""Small logs built in code with the mcap library's own writers, for the parser tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.writer import CompressionType, IndexType, Writer
from mcap_protobuf.writer import Writer as ProtobufWriter
from mcap_ros2.writer import Writer as Ros2Writer
from numpy.testing import assert_array_equal
from trfc.parsers import mcap_reader
from trfc.parsers.mcap_reader import read_mcap

T0_NS = 1_700_000_000 * 10**9

JOINT_STATE = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

MOTOR_STATE = """# assist motor, fixed layout with mixed widths
uint8 mode
float32 current_q
int32 TICKS_PER_REV=4096
float64 current_d
"""


def signal_values(n, seed):
    rng = np.random.default_rng(seed)
    return rng.standard_normal(n)


def write_json_mcap(
    path: Path,
    topics: dict[str, np.ndarray],
    *,
    rate_hz: float = 100.0,
    compression: CompressionType = CompressionType.ZSTD,
    chunked: bool = True,
    indexed: bool = True,
    shuffle_seed: int | None = None,
    encoding: str = "json",
    channel_metadata: dict[str, dict[str, str]] | None = None,
    chunk_size: int = 1024 * 1024,
) -> None:
    """One std_msgs/Float64-like JSON topic per entry, samples at `rate_hz` from T0_NS."""
    with path.open("wb") as stream:
        writer = Writer(
            stream,
            compression=compression,
            use_chunking=chunked,
            index_types=IndexType.ALL if indexed else IndexType.NONE,
            use_summary_offsets=indexed,
            use_statistics=indexed,
            repeat_channels=indexed,
            repeat_schemas=indexed,
            chunk_size=chunk_size,
        )
        writer.start()
        schema = writer.register_schema(
            "std_msgs/msg/Float64",
            "jsonschema",
            json.dumps({"type": "object", "properties": {"data": {"type": "number"}}}).encode(),
        )
        events = []
        for topic, values in topics.items():
            cid = writer.register_channel(
                topic, encoding, schema, (channel_metadata or {}).get(topic, {})
            )
            for k, v in enumerate(values):
                events.append((T0_NS + round(k * 1e9 / rate_hz), cid, v))
        if shuffle_seed is not None:
            order = np.random.default_rng(shuffle_seed).permutation(len(events))
            events = [events[i] for i in order]
        else:
            events.sort(key=lambda e: e[0])
        for t, cid, v in events:
            writer.add_message(
                cid, log_time=t, data=json.dumps({"data": v}).encode(), publish_time=t
            )
        writer.finish()


def write_ros2_mcap(
    path: Path,
    n: int = 200,
    *,
    rate_hz: float = 100.0,
    compression: CompressionType = CompressionType.ZSTD,
) -> dict[str, np.ndarray]:
    """JointState on /eps/column (velocity[0] in deg/s) and a fixed-layout motor message."""
    speed = signal_values(n, 1) * 50.0
    current = signal_values(n, 2).astype(np.float32).astype(float)
    with path.open("wb") as stream:
        writer = Ros2Writer(stream, compression=compression)
        joint = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        motor = writer.register_msgdef("trfc_test/msg/MotorState", MOTOR_STATE)
        for k in range(n):
            t = T0_NS + round(k * 1e9 / rate_hz)
            writer.write_message(
                "/eps/column",
                joint,
                {
                    "header": {
                        "stamp": {"sec": t // 10**9, "nanosec": t % 10**9},
                        "frame_id": "column",
                    },
                    "name": ["column"],
                    "position": [0.0],
                    "velocity": [speed[k]],
                    "effort": [],
                },
                log_time=t,
                publish_time=t,
            )
            writer.write_message(
                "/eps/motor",
                motor,
                {"mode": 2, "current_q": current[k], "current_d": -current[k]},
                log_time=t + 1000,
                publish_time=t + 1000,
            )
        writer.finish()
    return {"steer_speed_deg_s": speed, "steer_current": current}


def wheel_message_class():
    """A protobuf message type made in code (no protoc): trfc_test.WheelState."""
    file_proto = descriptor_pb2.FileDescriptorProto(
        name="trfc_test/wheel.proto", package="trfc_test"
    )
    message = file_proto.message_type.add(name="WheelState")
    fields = descriptor_pb2.FieldDescriptorProto
    message.field.add(name="wheel_speed", number=1, type=fields.TYPE_DOUBLE)
    message.field.add(name="wheel_current", number=2, type=fields.TYPE_FLOAT)
    message.field.add(name="label", number=3, type=fields.TYPE_STRING)
    message.field.add(
        name="phase_currents", number=4, type=fields.TYPE_DOUBLE, label=fields.LABEL_REPEATED
    )
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_proto)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("trfc_test.WheelState"))


def write_protobuf_mcap(
    path: Path, n: int = 150, *, compression=CompressionType.LZ4
) -> dict[str, np.ndarray]:
    cls = wheel_message_class()
    speed = 50 + signal_values(n, 3)
    current = signal_values(n, 4).astype(np.float32).astype(float)
    with path.open("wb") as stream:
        writer = ProtobufWriter(stream, compression=compression)
        for k in range(n):
            t = T0_NS + k * 1_000_000
            msg = cls(wheel_speed=speed[k], wheel_current=current[k], label="fl")
            msg.phase_currents.extend([current[k], -current[k], 0.0])
            writer.write_message("/wheel_fl/state", msg, log_time=t, publish_time=t)
        writer.finish()
    return {"wheel_speed": speed, "wheel_current": current}


def linear_read(monkeypatch, path, **kwargs):
    """`read_mcap` of `path` by the linear pass (the selective read switched off)."""
    with monkeypatch.context() as m:
        m.setattr(mcap_reader, "_read_selected", lambda *_: None)
        return read_mcap(path, **kwargs)


def flip_byte(path, offset):
    """Corrupt the byte of `path` at `offset` in place (a test's own copy)."""
    blob = bytearray(path.read_bytes())
    blob[offset] ^= 0x55
    path.write_bytes(bytes(blob))


def assert_chunk_lost_as_linearly(monkeypatch, path, warning):
    """The selective read loses one corrupt chunk's messages exactly as the linear pass does."""
    selective = read_mcap(path)
    linear = linear_read(monkeypatch, path)
    assert selective.partial_read is not None
    assert len(selective.warnings) == 1 and warning in selective.warnings[0]
    assert selective.warnings == linear.warnings
    for name in ("steer_current", "steer_speed"):
        assert_array_equal(selective.signals[name].values, linear.signals[name].values)
        assert selective.signals[name].values.size < 400  # that chunk's messages are lost
