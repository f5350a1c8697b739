"""Peak memory of ``trfc analyze`` against log duration, 1 min to 8 h (issue 16, target 4).

    python -m benchmarks.bench_memory                        # CSV and ROS 2 MCAP, 1 min to 8 h
    python -m benchmarks.bench_memory --durations 1m,10m,1h --formats csv    # a quick look

Long logs are built once into a cache folder (default: $TMPDIR/trfc-bench-memory) by repeating
a simulated 60 s drive end to end, its timestamps shifted by 60 s per copy, and written copy by
copy: building an 8-hour log needs no more memory than the 60 s drive (simulating 8 hours
would need about 50 GB). The CSV copies keep the simulated rows' text; the MCAP is written as
ROS 2 ``std_msgs/msg/Float64`` messages in zstd chunks, as ``trfc simulate --encoding ros2``
writes them, each chunk followed by its message indexes and the file closed by a summary
section with the chunk indexes (as the mcap and rosbag2 writers do; a long MCAP log's
chunk-by-chunk read needs them, `parsers/mcap_blocks.py`).

Each ``trfc analyze LOG -o DIR`` runs as its own subprocess and its peak resident set size
comes from ``os.wait4``. A duration whose peak, extrapolated along the line through the two
durations before it, would exceed half the memory available now is skipped with a note (the lead can run the
full range on an idle machine). CSV logs from 256 MiB on (about 45 minutes) are read block
by block (`trfc.pipeline.blocks`), and MCAP logs as large chunk by chunk; shorter ones in one
pass. Identification works a stretch of windows at a time with its state carried
(docs/memory.md, step (c)): what still grows with the log is the analysis clocks, the
per-window results and the results table.

What it prints per format, the lines that show target 4:
    ``<format>: peak ratio 8h/1h ...``  (target: at most 1.5, flat)
    ``<format>: growth ... MiB per hour of log``  (least-squares from 1 h on; bounded: about 0)
    ``<format>: 4 h peak ... MiB against 1024 MiB ...``  (target: under)
and, per duration, the peak and its growth per hour since the duration before. Logs over
1 GiB built by the run are deleted after their measurement unless ``--keep``; a log that would
take more than half the free disk is skipped with a note.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path
from typing import BinaryIO

import numpy as np
import psutil
import zstandard
from mcap.reader import make_reader
from mcap.summary import Summary

from benchmarks.long_logs import MESSAGE

TRFC = [sys.executable, "-m", "trfc"]
BASE_S = 60.0
"""Length of the simulated drive that is repeated [s]."""
DURATIONS = "1m,15m,1h,2h,4h,8h"
"""Default durations, from 1 minute to 8 hours."""
FLAT_FROM_S = 3600.0
"""The flatness ratio is taken from this duration on (the longest peak over this one's)."""
FLAT = 1.5
"""Largest ratio of the longest log's peak to the 1-hour one's called flat."""
BIG_LOG_MIB = 1024.0
"""Logs built by a run and larger than this are deleted after their measurement (``--keep``
keeps them)."""
GIB = 1024.0
"""Target of a 4-hour log's peak [MiB]."""
MESSAGES_PER_CHUNK = 20_000
"""Messages per MCAP chunk (about 0.9 MB uncompressed, the mcap writer's default size)."""
MAGIC = b"\x89MCAP0\r\n"
CDR_LE = b"\x00\x01\x00\x00"
"""CDR encapsulation header, little endian."""


def parse_duration(text: str) -> float:
    """``90s``, ``10m``, ``2h`` or plain seconds → seconds."""
    units = {"s": 1.0, "m": 60.0, "h": 3600.0}
    text = text.strip()
    if text and text[-1] in units:
        return float(text[:-1]) * units[text[-1]]
    return float(text)


def label(seconds: float) -> str:
    """Seconds as the shortest of ``Nh``, ``Nm``, ``Ns``."""
    for unit, size in (("h", 3600.0), ("m", 60.0)):
        if seconds >= size and seconds % size == 0:
            return f"{seconds / size:g}{unit}"
    return f"{seconds:g}s"


def base_logs(cache: Path) -> dict[str, Path]:
    """The simulated 60 s drive as CSV and ROS 2 MCAP, simulated once into `cache`."""
    cache.mkdir(parents=True, exist_ok=True)
    out = {"csv": cache / "base.csv", "mcap": cache / "base.mcap"}
    for fmt, path in out.items():
        if path.exists():
            continue
        extra = ["--encoding", "ros2"] if fmt == "mcap" else []
        profile = ["--mu", "0.8", "--mu", f"0.3@{BASE_S / 2:g}"]
        subprocess.run(  # noqa: S603 - our own command line
            [*TRFC, "simulate", str(path), "--duration", f"{BASE_S:g}", *profile, *extra],
            check=True,
            stdout=subprocess.DEVNULL,
        )
    return out


def tile_csv(base: Path, out: Path, copies: int) -> None:
    """`copies` of the CSV `base` end to end, each `BASE_S` later than the one before."""
    lines = base.read_text(encoding="utf-8").splitlines()
    header, rows = lines[0], lines[1:]
    times = np.array([float(r.split(",", 1)[0]) for r in rows])
    rest = [r.split(",", 1)[1] for r in rows]
    partial = out.with_suffix(".partial")
    with partial.open("w", encoding="utf-8") as f:
        f.write(header + "\n")
        for k in range(copies):
            stamps = np.char.mod("%.9f", times + k * BASE_S).tolist()
            f.write("\n".join(f"{a},{b}" for a, b in zip(stamps, rest, strict=True)) + "\n")
    partial.replace(out)
    sidecar = base.with_suffix(".meta.json")
    if sidecar.exists():
        shutil.copyfile(sidecar, out.with_suffix(".meta.json"))


def _record(opcode: int, content: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(content)) + content


def _text(value: str) -> bytes:
    raw = value.encode()
    return struct.pack("<I", len(raw)) + raw


def _write_schemas_and_channels(f: BinaryIO, summary: Summary, ids: list[int]) -> None:
    """The Schema and Channel records of `summary`'s channels `ids` (data and summary sections)."""
    for schema in summary.schemas.values():
        content = struct.pack("<H", schema.id) + _text(schema.name) + _text(schema.encoding)
        f.write(_record(0x03, content + struct.pack("<I", len(schema.data)) + schema.data))
    for c in ids:
        ch = summary.channels[c]
        entries = b"".join(_text(k) + _text(v) for k, v in ch.metadata.items())
        content = struct.pack("<HH", ch.id, ch.schema_id) + _text(ch.topic)
        content += _text(ch.message_encoding) + struct.pack("<I", len(entries)) + entries
        f.write(_record(0x04, content))


def tile_mcap(base: Path, out: Path, copies: int) -> None:
    """`copies` of the ROS 2 MCAP `base` end to end, each `BASE_S` later than the one before."""
    with base.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            msg = f"{base} has no summary section"
            raise ValueError(msg)
        stamps: dict[int, list[int]] = {c: [] for c in summary.channels}
        values: dict[int, list[float]] = {c: [] for c in summary.channels}
        for _, channel, message in reader.iter_messages():
            stamps[channel.id].append(message.log_time)
            values[channel.id].append(struct.unpack_from("<d", message.data, 4)[0])
    ids = sorted(c for c in stamps if stamps[c])
    t_ns = np.concatenate([np.asarray(stamps[c], dtype=np.uint64) for c in ids])
    data = np.concatenate([np.asarray(values[c], dtype=np.float64) for c in ids])
    channel = np.concatenate([np.full(len(stamps[c]), c, dtype=np.uint16) for c in ids])
    order = np.lexsort((channel, t_ns))
    t_ns, data, channel = t_ns[order], data[order], channel[order]
    counts = {c: len(stamps[c]) for c in ids}
    compressor = zstandard.ZstdCompressor()
    partial = out.with_suffix(".partial")
    with partial.open("wb") as f:
        f.write(MAGIC)
        f.write(_record(0x01, _text("ros2") + _text("trfc bench_memory")))
        _write_schemas_and_channels(f, summary, ids)
        sequence = np.zeros(t_ns.size, dtype=np.uint32)
        for c in ids:
            sequence[channel == c] = np.arange(counts[c], dtype=np.uint32)
        period_ns = np.uint64(round(BASE_S * 1e9))
        chunk_indexes: list[bytes] = []
        for k in range(copies):
            records = np.empty(t_ns.size, dtype=MESSAGE)
            records["opcode"], records["length"] = 0x05, MESSAGE.itemsize - 9
            records["channel"], records["data"] = channel, data
            records["sequence"] = sequence + np.uint32(k) * np.array(
                [counts[int(c)] for c in channel], dtype=np.uint32
            )
            records["log_time"] = records["publish_time"] = t_ns + np.uint64(k) * period_ns
            records["cdr"] = np.frombuffer(CDR_LE, dtype="V4")[0]
            for lo in range(0, records.size, MESSAGES_PER_CHUNK):
                part = records[lo : lo + MESSAGES_PER_CHUNK]
                raw = part.tobytes()
                packed = compressor.compress(raw)
                head = struct.pack(
                    "<QQQI",
                    int(part["log_time"][0]),
                    int(part["log_time"][-1]),
                    len(raw),
                    zlib.crc32(raw),
                )
                content = head + _text("zstd") + struct.pack("<Q", len(packed)) + packed
                start = f.tell()
                f.write(_record(0x06, content))
                chunk_indexes.append(_chunk_index(f, part, start, len(packed), len(raw)))
        f.write(_record(0x0F, struct.pack("<I", 0)))
        summary_start = f.tell()
        _write_schemas_and_channels(f, summary, ids)
        for index in chunk_indexes:
            f.write(index)
        f.write(_record(0x02, struct.pack("<QQI", summary_start, 0, 0)))
        f.write(MAGIC)
    partial.replace(out)


def _chunk_index(f: BinaryIO, part: np.ndarray, start: int, packed: int, raw: int) -> bytes:
    """Write the message indexes of the chunk at `start` holding `part`; its chunk index."""
    end = f.tell()
    offsets: dict[int, int] = {}
    for c in np.unique(part["channel"]).tolist():
        mine = np.flatnonzero(part["channel"] == c)
        pairs = np.empty((mine.size, 2), dtype="<u8")
        pairs[:, 0] = part["log_time"][mine]
        pairs[:, 1] = mine * MESSAGE.itemsize  # records of one size: offset in the chunk
        offsets[c] = f.tell()
        body = pairs.tobytes()
        f.write(_record(0x07, struct.pack("<HI", c, len(body)) + body))
    entries = b"".join(struct.pack("<HQ", c, at) for c, at in offsets.items())
    content = struct.pack(
        "<QQQQ",
        int(part["log_time"].min()),
        int(part["log_time"].max()),
        start,
        end - start,
    )
    content += struct.pack("<I", len(entries)) + entries
    content += struct.pack("<Q", f.tell() - end) + _text("zstd") + struct.pack("<QQ", packed, raw)
    return _record(0x08, content)


def long_log(cache: Path, base: Path, fmt: str, seconds: float) -> Path:
    """The log of `seconds` (a whole number of base drives), built once."""
    copies = max(round(seconds / BASE_S), 1)
    path = cache / f"drive-{label(copies * BASE_S)}.{fmt}"
    if not path.exists():
        t0 = time.perf_counter()
        (tile_csv if fmt == "csv" else tile_mcap)(base, path, copies)
        size = path.stat().st_size / 2**20
        print(f"  built {path.name}: {size:.0f} MiB in {time.perf_counter() - t0:.0f} s")
    return path


def peak_rss_mib(command: list[str]) -> tuple[float, float, int]:
    """Peak resident set size [MiB], CPU time [s] and exit code of `command`, run alone."""
    process = subprocess.Popen(  # noqa: S603 - our own command line
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    if process.stderr is not None:
        err = process.stderr.read().decode(errors="replace").strip()
        process.stderr.close()
        if process.returncode != 0:
            print(f"    failed ({process.returncode}): {err.splitlines()[-1] if err else ''}")
    return usage.ru_maxrss / 1024, usage.ru_utime + usage.ru_stime, process.returncode


def predicted(points: list[tuple[float, float]], seconds: float) -> float:
    """Peak at `seconds` along the line through the last two measured points [MiB]."""
    if len(points) < 2:
        return points[-1][1] if points else 0.0
    (t1, m1), (t2, m2) = points[-2], points[-1]
    slope = (m2 - m1) / (t2 - t1) if t2 > t1 else 0.0
    return m2 + max(slope, 0.0) * (seconds - t2)


def _room(base: Path, seconds: float) -> str | None:
    """Why the log of `seconds` cannot be built beside the cache (None: it can)."""
    size = base.stat().st_size * max(round(seconds / BASE_S), 1) / 2**20
    free = shutil.disk_usage(base.parent).free / 2**20
    if size > free / 2:
        return f"its log needs {size:.0f} MiB, more than half the {free:.0f} MiB free on disk"
    return None


def run_format(
    cache: Path, base: Path, fmt: str, durations: list[float], *, keep: bool = False
) -> None:
    """Measure and print one format's peaks against duration."""
    points: list[tuple[float, float]] = []
    print(f"{fmt}: duration  peak RSS [MiB]  CPU [s]  MiB per hour since the one before")
    for seconds in durations:
        guess = predicted(points, seconds)
        available = psutil.virtual_memory().available / 2**20
        if guess > available / 2:
            print(
                f"  {label(seconds):>8}  skipped: predicted {guess:.0f} MiB, more than half the "
                f"{available:.0f} MiB available"
            )
            continue
        copies = max(round(seconds / BASE_S), 1)
        built = not (cache / f"drive-{label(copies * BASE_S)}.{fmt}").exists()
        no_room = _room(base, seconds) if built else None
        if no_room is not None:
            print(f"  {label(seconds):>8}  skipped: {no_room}")
            continue
        log = long_log(cache, base, fmt, seconds)
        out = Path(tempfile.mkdtemp(prefix="trfc-bench-memory-out-"))
        try:
            peak, cpu, code = peak_rss_mib([*TRFC, "analyze", str(log), "-o", str(out / "r")])
        finally:
            shutil.rmtree(out, ignore_errors=True)
            if built and not keep and log.stat().st_size / 2**20 > BIG_LOG_MIB:
                log.unlink()  # an 8-hour log takes some 2.6 GB of disk
        if code != 0:
            continue
        step = ""
        if points:
            t0, m0 = points[-1]
            step = f"{(peak - m0) / ((seconds - t0) / 3600):+.0f}"
        points.append((seconds, peak))
        print(f"  {label(seconds):>8}  {peak:14.0f}  {cpu:7.1f}  {step:>8}")
    if len(points) < 2:
        print(f"{fmt}: fewer than two durations measured, no ratio")
        return
    summarise(fmt, points)


def growth_per_hour(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of peak against duration [MiB per hour] (from 1 h on, if 2 there)."""
    long = [(t, m) for t, m in points if t >= FLAT_FROM_S]
    use = long if len(long) >= 2 else points
    hours = np.array([t for t, _ in use]) / 3600
    return float(np.polyfit(hours, np.array([m for _, m in use]), 1)[0])


def summarise(fmt: str, points: list[tuple[float, float]]) -> None:
    """The lines that show target 4 for one format's measured `points` (duration [s], MiB)."""
    peaks = [m for _, m in points]
    (t1, _), (t2, m2) = points[0], points[-1]
    print(
        f"{fmt}: peak ratio largest/smallest {max(peaks) / min(peaks):.2f} "
        f"({label(t2)} against {label(t1)}; includes the {min(peaks):.0f} MiB of imports and "
        "one-pass read of the shortest)"
    )
    hour = [m for t, m in points if math.isclose(t, FLAT_FROM_S)]
    if hour and t2 > FLAT_FROM_S:
        ratio = m2 / hour[0]
        verdict = "flat" if ratio <= FLAT else "NOT flat"
        print(f"{fmt}: peak ratio {label(t2)}/1h {ratio:.2f} (target: at most {FLAT:g}): {verdict}")
    print(f"{fmt}: growth {growth_per_hour(points):.0f} MiB per hour of log (fit from 1 h on)")
    four = [m for t, m in points if math.isclose(t, 4 * 3600)]
    if four:
        verdict = "met" if four[0] < GIB else "NOT met"
        print(f"{fmt}: 4 h peak {four[0]:.0f} MiB against {GIB:.0f} MiB: {verdict}")
    else:
        print(f"{fmt}: 4 h peak not measured (predicted {predicted(points, 4 * 3600):.0f} MiB)")


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", default=DURATIONS, help="comma-separated, e.g. 1m,1h")
    parser.add_argument("--formats", default="csv,mcap", help="csv, mcap or both")
    parser.add_argument(
        "--cache", type=Path, default=Path(tempfile.gettempdir()) / "trfc-bench-memory"
    )
    parser.add_argument(
        "--keep",
        action="store_true",
        help=f"keep the logs built (by default those over {BIG_LOG_MIB:.0f} MiB are deleted)",
    )
    args = parser.parse_args(argv)
    durations = sorted(parse_duration(d) for d in args.durations.split(","))
    one, five, _ = os.getloadavg()
    print(f"bench_memory: load average {one:.2f}, {five:.2f} on {os.cpu_count()} cores")
    bases = base_logs(args.cache)
    for fmt in args.formats.split(","):
        run_format(args.cache, bases[fmt.strip()], fmt.strip(), durations, keep=args.keep)


if __name__ == "__main__":
    main()
