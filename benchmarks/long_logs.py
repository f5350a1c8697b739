"""Long simulated logs written fast: a drive repeated end to end, as `write_drive` would write it.

`hour_like_drive(minutes)` repeats a 60 s simulated drive; `write_drive` of it writes one
MCAP message at a time through the mcap library (about 40 minutes for a 1-hour ROS 2 log on
a loaded 2-core machine) and builds the CSV's rows as Python strings all at once. The
writers here take the drive once and its number of copies and write the same bytes:

- CSV: each copy's time column printed as `write_drive` prints it, the other cells' text
  made once and reused (the values repeat);
- ROS 2 MCAP: the mcap library's `Writer` writes everything but the messages (header,
  schema, channels, chunks, message indexes, metadata, summary, footer); the messages go
  into its chunk builder a chunk at a time as numpy records, cut where the writer's 1 MiB
  rule cuts, so that chunks, indexes and statistics are the writer's own.

`tests/benchmarks/test_long_logs.py` checks both byte for byte against `write_drive`.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from mcap.opcode import Opcode
from mcap.writer import CompressionType, Writer
from trfc.simulation import writers
from trfc.simulation.simulate import SampledSignal, SimulatedDrive
from trfc.version import __version__

from benchmarks.common import hour_like_drive

PERIOD_S = 60.0
"""Length of the drive `hour_like_drive` repeats [s]."""
MESSAGE = np.dtype(
    [
        ("opcode", "u1"),
        ("length", "<u8"),
        ("channel", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
        ("cdr", "V4"),
        ("data", "<f8"),
    ]
)
"""One MCAP Message record holding a CDR std_msgs/msg/Float64, packed (43 bytes)."""


def repeated(drive: SimulatedDrive, k: int, period_s: float) -> dict[str, SampledSignal]:
    """Copy `k` of `drive`'s signals, as `hour_like_drive` shifts them (``t + period_s * k``)."""
    return {
        n: dataclasses.replace(s, time_s=s.time_s + period_s * k) for n, s in drive.signals.items()
    }


def write_csv(drive: SimulatedDrive, copies: int, path: Path, *, period_s: float) -> None:
    """`write_drive` of `drive` repeated `copies` times, `period_s` apart, to a CSV file."""
    signals = list(drive.signals.values())
    header = ",".join(["time [s]"] + [f"{s.name} [{s.unit}]" for s in signals])
    cells = [writers._cells(s.values).tolist() for s in signals]  # noqa: SLF001
    rest = [",".join(parts) for parts in zip(*cells, strict=True)]
    partial = path.with_name(path.name + ".partial")
    with partial.open("w", encoding="utf-8") as f:
        f.write(header + "\n")
        for k in range(copies):
            stamps = np.char.mod("%.9f", signals[0].time_s + period_s * k).tolist()
            f.write("\n".join(f"{a},{b}" for a, b in zip(stamps, rest, strict=True)) + "\n")
    partial.replace(path)
    meta = writers.drive_metadata(drive, scenario=None)
    sidecar = path.with_name(f"{path.stem}.meta.json")
    decoded = writers._decoded(meta)  # noqa: SLF001
    sidecar.write_text(json.dumps(decoded, indent=2, sort_keys=True) + "\n", encoding="utf-8")


class _Index:
    """A Message Index record written in one piece (`MessageIndex` writes a pair at a time)."""

    def __init__(self, channel: int, pairs: np.ndarray) -> None:
        self.channel = channel
        self.pairs = pairs

    def write(self, stream) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel)
        stream.write4(self.pairs.nbytes)
        stream.write(self.pairs.tobytes())
        stream.finish_record()


def _copy_records(drive: SimulatedDrive, k: int, period_s: float, ids: list[int]) -> np.ndarray:
    """Copy `k`'s Message records in `write_drive`'s order (log time, ties by signal)."""
    signals = list(repeated(drive, k, period_s).values())
    times = [writers.START_TIME_NS + np.round(s.time_s * 1e9).astype(np.int64) for s in signals]
    all_times = np.concatenate(times)
    which = np.concatenate([np.full(t.size, i) for i, t in enumerate(times)])
    order = np.lexsort((which, all_times))
    records = np.empty(all_times.size, dtype=MESSAGE)
    records["opcode"], records["length"] = Opcode.MESSAGE, MESSAGE.itemsize - 9
    records["channel"] = np.asarray(ids, dtype=np.uint16)[which[order]]
    records["sequence"] = np.concatenate(
        [np.arange(t.size, dtype=np.int64) + k * t.size for t in times]
    )[order]
    records["log_time"] = records["publish_time"] = all_times[order]
    records["cdr"] = np.frombuffer(writers._CDR_LE_HEADER, dtype="V4")[0]  # noqa: SLF001
    records["data"] = np.concatenate([s.values for s in signals])[order]
    return records


def write_ros2_mcap(drive: SimulatedDrive, copies: int, path: Path, *, period_s: float) -> None:
    """`write_drive(..., encoding="ros2")` of `drive` repeated `copies` times, to an MCAP."""
    partial = path.with_name(path.name + ".partial")
    with partial.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=f"trfc {__version__}")
        schema = writer.register_schema(
            writers.FLOAT64_SCHEMA_NAME, "ros2msg", writers.FLOAT64_ROS2MSG.encode()
        )
        ids = [
            writer.register_channel(
                topic=writers.TOPICS[n],
                message_encoding="cdr",
                schema_id=schema,
                metadata={"canonical_name": n, "unit": s.unit},
            )
            for n, s in drive.signals.items()
        ]
        builder = writer._Writer__chunk_builder  # noqa: SLF001 - see the module docstring
        stats = writer._Writer__statistics  # noqa: SLF001
        limit = writer._Writer__chunk_size  # noqa: SLF001
        pending = np.empty(0, dtype=MESSAGE)
        for k in range(copies + 1):
            if k < copies:
                pending = np.concatenate([pending, _copy_records(drive, k, period_s, ids)])
            while pending.size:
                # the writer closes a chunk after the message that takes it past `limit`
                room = (limit - builder.count) // MESSAGE.itemsize + 1
                if room > pending.size and k < copies:
                    break  # wait for the next copy's messages
                part, pending = pending[:room], pending[room:]
                _fill(builder, stats, part)
                if builder.count > limit:
                    writer._Writer__finalize_chunk()  # noqa: SLF001
        writer.add_metadata(writers.METADATA_NAME, writers.drive_metadata(drive, scenario=None))
        writer.finish()
    partial.replace(path)


def _fill(builder, stats, part: np.ndarray) -> None:
    """Add the Message records `part` to the writer's chunk builder, as add_message would."""
    start = builder.count
    times = part["log_time"].astype(np.int64)
    if stats.message_count == 0:
        stats.message_start_time = int(times[0])
    stats.message_start_time = min(stats.message_start_time, int(times.min()))
    stats.message_end_time = max(stats.message_end_time, int(times.max()))
    channels = part["channel"]
    first = np.unique(channels, return_index=True)
    for cid in first[0][np.argsort(first[1])].tolist():  # in order of first appearance
        mine = np.flatnonzero(channels == cid)
        stats.channel_message_counts[cid] += mine.size
        pairs = np.empty((mine.size, 2), dtype="<u8")
        pairs[:, 0] = times[mine]
        pairs[:, 1] = start + mine * MESSAGE.itemsize
        old = builder.message_indices.get(cid)
        if old is not None:
            pairs = np.concatenate([old.pairs, pairs])
        builder.message_indices[cid] = _Index(cid, pairs)
    stats.message_count += part.size
    if builder.num_messages == 0:
        builder.message_start_time = int(times[0])
    builder.message_start_time = min(builder.message_start_time, int(times.min()))
    builder.message_end_time = max(builder.message_end_time, int(times.max()))
    builder.num_messages += part.size
    builder.record_writer.write(part.tobytes())


def long_logs(cache: Path, minutes: int) -> dict[str, Path]:
    """The CSV and ROS 2 MCAP of `hour_like_drive(minutes)` in `cache`, written once."""
    cache.mkdir(parents=True, exist_ok=True)
    drive = hour_like_drive(1)
    out = {
        "CSV": cache / f"drive-{minutes}min.csv",
        "ROS 2 MCAP": cache / f"drive-{minutes}min-ros2.mcap",
    }
    for kind, path in out.items():
        if path.exists():
            continue
        start = time.perf_counter()
        write = write_csv if kind == "CSV" else write_ros2_mcap
        write(drive, minutes, path, period_s=PERIOD_S)
        took = time.perf_counter() - start
        print(f"built {path.name}: {path.stat().st_size / 2**20:.0f} MiB in {took:.0f} s")
    return out
