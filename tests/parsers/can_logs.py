"""CAN logs built in code: a DBC made with cantools, a simulated drive encoded into frames,
written with python-can's own writers (candump -L, ASC, BLF, TRC)."""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np
from cantools.database.can import Database, Message, Signal
from cantools.database.conversion import BaseConversion
from trfc.simulation.scenarios import MuStep
from trfc.simulation.simulate import SensorSettings, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS

T0 = 1_700_000_000.0
"""Epoch of the first frame [s]."""
UNKNOWN_ID = 0x7F0
"""A frame on the bus that the DBC does not describe."""


def _signal(
    name, start, length, scale, *, unit, signed=True, order="little_endian", is_float=False
):
    conversion = BaseConversion.factory(scale=scale, offset=0, is_float=is_float)
    return Signal(
        name, start, length, byte_order=order, is_signed=signed, conversion=conversion, unit=unit
    )


def vehicle_database() -> Database:
    """Messages carrying trfc's signals in automotive units and both byte orders."""
    return Database(
        messages=[
            Message(0x101, "EPS_CURRENT", 8, [_signal("MotorCurrent", 0, 16, 0.0005, unit="A")]),
            Message(
                0x102,
                "EPS_COLUMN",
                8,
                # Motorola (big-endian) bytes 0-1, deg/s: converted to rad/s by the reader
                [_signal("ColumnSpeed", 7, 16, 0.02, unit="deg/s", order="big_endian")],
            ),
            Message(
                0x18FF1001,
                "WHEEL_MOTOR",
                8,
                [
                    _signal("WheelCurrent", 0, 16, 0.01, unit="A"),
                    _signal("WheelRpm", 32, 32, 1.0, unit="rpm", is_float=True),
                ],
                is_extended_frame=True,
            ),
            Message(
                0x300,
                "REFERENCE",
                8,
                [
                    _signal("Mu", 0, 16, 0.001, unit="", signed=False),
                    _signal("VehSpeed", 16, 16, 0.01, unit="km/h", signed=False),
                ],
            ),
        ]
    )


def write_dbc(path: Path) -> Path:
    path.write_text(vehicle_database().as_dbc_string(), encoding="utf-8")
    return path


MAP = """[dbc]
files = ["{dbc}"]

[channels]
steer_current = {{ message = "EPS_CURRENT", signal = "MotorCurrent" }}
steer_speed   = {{ message = "EPS_COLUMN", signal = "ColumnSpeed" }}
wheel_current = {{ message = "WHEEL_MOTOR", signal = "WheelCurrent" }}
wheel_speed   = {{ message = "WHEEL_MOTOR", signal = "WheelRpm" }}
speed         = {{ message = "REFERENCE", signal = "VehSpeed", bus = 2 }}
mu_ref        = {{ message = "REFERENCE", signal = "Mu", bus = 2 }}
"""


def simulated(profile, duration_s, seed):
    settings = SimulationSettings(
        profile=tuple(MuStep(t, mu) for t, mu in profile),
        duration_s=duration_s,
        seed=seed,
        sensors=SensorSettings(),
    )
    return simulate_drive(PRESETS["paper"], settings)


def drive_messages(drive) -> list[can.Message]:
    """The drive's signals as frames on two buses, one unknown identifier among them."""
    db = vehicle_database()
    s = drive.signals
    out: list[tuple[float, int, str, dict, int]] = []
    for k, t in enumerate(s["steer_current"].time_s):
        out.append((t, 0x101, "EPS_CURRENT", {"MotorCurrent": s["steer_current"].values[k]}, 1))
    for k, t in enumerate(s["steer_speed"].time_s):
        deg = np.degrees(s["steer_speed"].values[k])
        out.append((t, 0x102, "EPS_COLUMN", {"ColumnSpeed": deg}, 1))
    for k, t in enumerate(s["wheel_current"].time_s):
        rpm = s["wheel_speed"].values[k] * 60 / (2 * np.pi)
        values = {"WheelCurrent": s["wheel_current"].values[k], "WheelRpm": rpm}
        out.append((t, 0x18FF1001, "WHEEL_MOTOR", values, 1))
    for k, t in enumerate(s["mu_ref"].time_s):
        values = {"Mu": s["mu_ref"].values[k], "VehSpeed": s["speed"].values[k] * 3.6}
        out.append((t, 0x300, "REFERENCE", values, 2))
        out.append((t + 1e-4, UNKNOWN_ID, "", {}, 2))
    out.sort(key=lambda r: r[0])
    messages = []
    for t, frame_id, name, values, bus in out:
        if name:
            message = db.get_message_by_name(name)
            data = message.encode(values, scaling=True, strict=False)
        else:
            data = bytes(8)
        messages.append(
            can.Message(
                timestamp=T0 + round(t, 6),
                arbitration_id=frame_id,
                is_extended_id=frame_id > 0x7FF,
                data=data,
                channel=bus,
            )
        )
    return messages


def write_can_log(path: Path, messages: list[can.Message]) -> Path:
    """`messages` with python-can's writer for the suffix; channels as the format counts."""
    suffix = path.suffix.lower()
    with can.Logger(path) as writer:
        for m in messages:
            if suffix == ".log":  # candump names interfaces: can1, can2
                m = can.Message(  # noqa: PLW2901
                    timestamp=m.timestamp,
                    arbitration_id=m.arbitration_id,
                    is_extended_id=m.is_extended_id,
                    data=m.data,
                    channel=f"can{m.channel}",
                    is_fd=m.is_fd,
                )
            elif suffix in {".asc", ".blf", ".trc"}:  # python-can writes channel + 1
                m = can.Message(  # noqa: PLW2901
                    timestamp=m.timestamp,
                    arbitration_id=m.arbitration_id,
                    is_extended_id=m.is_extended_id,
                    data=m.data,
                    channel=m.channel - 1,
                    is_fd=m.is_fd,
                )
            writer.on_message_received(m)
    return path
