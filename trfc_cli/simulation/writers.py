"""Write a simulated drive as MCAP (JSON or ROS 2 CDR messages) or as CSV.

MCAP layout: one topic per canonical signal, one ``std_msgs/msg/Float64`` message per sample
(field ``data``), log and publish time equal to the sample instant in nanoseconds since
`START_TIME_NS`. Channel metadata holds the canonical name and unit. A metadata record
``trfc.simulation`` holds the vehicle, the settings and the true natural frequencies per
segment, each as JSON.

CSV layout: a measurement-system export with one clock for all signals, columns
``time [s]`` and ``<canonical name> [<unit>]``; the same metadata goes into a sidecar
``<stem>.meta.json``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Literal

import numpy as np
from mcap.writer import CompressionType, Writer
from trfc.atomic import atomic_path, check_writable
from trfc.errors import UsageError
from trfc.simulation.simulate import SimulatedDrive
from trfc.version import __version__

Encoding = Literal["json", "ros2"]

START_TIME_NS = 1_767_225_600 * 10**9
"""Timestamp of t = 0 in the MCAP: 2026-01-01T00:00:00Z [ns since the Unix epoch]."""

TOPICS: dict[str, str] = {
    "steer_current": "/eps/steer_current",
    "steer_speed": "/eps/steer_speed",
    "steer_torque": "/eps/steer_torque",
    "wheel_current": "/wheel_fl/wheel_current",
    "wheel_speed": "/wheel_fl/wheel_speed",
    "speed": "/vehicle/speed",
    "yaw_rate": "/vehicle/yaw_rate",
    "lateral_acceleration": "/vehicle/lateral_acceleration",
    "steering_angle": "/vehicle/steering_angle",
    "mu_ref": "/truth/mu_ref",
}
"""MCAP topic of each canonical signal; the last path element is the canonical name."""

FLOAT64_SCHEMA_NAME = "std_msgs/msg/Float64"
FLOAT64_ROS2MSG = "float64 data\n"
FLOAT64_JSONSCHEMA = {
    "type": "object",
    "title": FLOAT64_SCHEMA_NAME,
    "properties": {"data": {"type": "number"}},
    "required": ["data"],
}
_CDR_LE_HEADER = b"\x00\x01\x00\x00"
"""CDR encapsulation header: little-endian plain CDR."""

METADATA_NAME = "trfc.simulation"


def drive_metadata(drive: SimulatedDrive, *, scenario: str | None) -> dict[str, str]:
    """The drive's provenance and truth as the string map an MCAP metadata record holds."""
    return {
        "tool": f"trfc {__version__}",
        "scenario": scenario or "",
        "seed": str(drive.settings.seed),
        "vehicle": json.dumps(drive.vehicle.to_dict(), sort_keys=True),
        "settings": json.dumps(drive.settings.to_dict(), sort_keys=True),
        "segments": json.dumps([dataclasses.asdict(s) for s in drive.segments], sort_keys=True),
        "start_time_ns": str(START_TIME_NS),
    }


def write_drive(
    drive: SimulatedDrive,
    path: Path,
    *,
    encoding: Encoding = "json",
    scenario: str | None = None,
    force: bool = False,
) -> list[Path]:
    """Write `drive` to `path`, the format chosen by its extension (.mcap or .csv).

    Returns the files written. Each is written atomically; nothing existing is replaced
    unless `force`.

    Raises:
        UsageError: unknown extension, or CSV requested for signals on different clocks.
        OutputExistsError: an output exists and `force` is false.
    """
    suffix = path.suffix.lower()
    metadata = drive_metadata(drive, scenario=scenario)
    if suffix == ".mcap":
        with atomic_path(path, force=force) as tmp:
            _write_mcap(drive, tmp, encoding=encoding, metadata=metadata)
        return [path]
    if suffix == ".csv":
        sidecar = path.with_name(f"{path.stem}.meta.json")
        check_writable(sidecar, force=force)
        with atomic_path(path, force=force) as tmp:
            _write_csv(drive, tmp)
        with atomic_path(sidecar, force=force) as tmp:
            tmp.write_text(json.dumps(_decoded(metadata), indent=2, sort_keys=True) + "\n")
        return [path, sidecar]
    raise UsageError(f"{path.name}: unknown output type {suffix!r}; use .mcap or .csv")


def _decoded(metadata: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in metadata.items():
        out[key] = json.loads(value) if key in {"vehicle", "settings", "segments"} else value
    return out


def _write_mcap(
    drive: SimulatedDrive, path: Path, *, encoding: Encoding, metadata: dict[str, str]
) -> None:
    names = list(drive.signals)
    times = [
        START_TIME_NS + np.round(drive.signals[n].time_s * 1e9).astype(np.int64) for n in names
    ]
    all_times = np.concatenate(times)
    which = np.concatenate([np.full(t.size, i) for i, t in enumerate(times)])
    order = np.lexsort((which, all_times))  # log-time order, ties by signal
    payloads = [_payloads(drive.signals[n].values, encoding) for n in names]
    index_in_signal = np.concatenate([np.arange(t.size) for t in times])

    with path.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2" if encoding == "ros2" else "", library=f"trfc {__version__}")
        if encoding == "ros2":
            schema_id = writer.register_schema(
                FLOAT64_SCHEMA_NAME, "ros2msg", FLOAT64_ROS2MSG.encode()
            )
        else:
            schema_id = writer.register_schema(
                FLOAT64_SCHEMA_NAME, "jsonschema", json.dumps(FLOAT64_JSONSCHEMA).encode()
            )
        channel_ids = [
            writer.register_channel(
                topic=TOPICS[n],
                message_encoding="cdr" if encoding == "ros2" else "json",
                schema_id=schema_id,
                metadata={"canonical_name": n, "unit": drive.signals[n].unit},
            )
            for n in names
        ]
        sequence = [0] * len(names)
        for k in order.tolist():
            i = int(which[k])
            t = int(all_times[k])
            writer.add_message(
                channel_ids[i],
                log_time=t,
                data=payloads[i][int(index_in_signal[k])],
                publish_time=t,
                sequence=sequence[i],
            )
            sequence[i] += 1
        writer.add_metadata(METADATA_NAME, metadata)
        writer.finish()


def _payloads(values: np.ndarray[Any, np.dtype[np.float64]], encoding: Encoding) -> list[bytes]:
    if encoding == "ros2":
        raw = values.astype("<f8").tobytes()
        return [_CDR_LE_HEADER + raw[8 * k : 8 * k + 8] for k in range(values.size)]
    return [b'{"data": %s}' % repr(float(v)).encode() for v in values]


def _cells(values: np.ndarray[Any, np.dtype[np.float64]]) -> np.ndarray[Any, np.dtype[Any]]:
    """Values as text, 9 significant digits; a lost sample (NaN) as an empty cell."""
    text = np.char.mod("%.9g", values)
    return np.where(np.isnan(values), "", text)


def _write_csv(drive: SimulatedDrive, path: Path) -> None:
    signals = list(drive.signals.values())
    clock = signals[0].time_s
    if any(s.time_s.shape != clock.shape or np.any(s.time_s != clock) for s in signals):
        raise UsageError(
            "CSV needs all signals on one clock; simulate with a common clock (the CLI does this "
            "for .csv outputs)"
        )
    header = ",".join(["time [s]"] + [f"{s.name} [{s.unit}]" for s in signals])
    columns = [np.char.mod("%.9f", clock)] + [_cells(s.values) for s in signals]
    rows = [",".join(parts) for parts in zip(*(c.tolist() for c in columns), strict=True)]
    path.write_text(header + "\n" + "\n".join(rows) + "\n", encoding="utf-8")
