"""Speed at fleet scale (issue 16): each target against its floor or baseline, in the same run.

    python -m benchmarks.bench_speed [--minutes M] [--repeats K] [--only json,selective,...]
    python -m benchmarks.bench_speed --only pipeline --minutes 60 --keep /tmp/trfc-bench-speed

1. JSON MCAP reading: trfc's bulk path against the generic per-message path it replaced
   (json.loads and a field lookup per message, records walked one by one: the code before
   issue 16, switched back on by monkeypatching) and against a floor: decompress, CRC, the
   message offsets from the message index records (numpy), and one msgspec call per
   channel and chunk on the payloads joined into one JSON array. Target line: "speed-up
   ... the floor". A second floor, one msgspec call per chunk on the chunk itself with its
   record headers overwritten (trfc's own method without its checks), is printed below it.
2. Selective reading of a bag with a large unmapped camera topic against the same drive
   without it, and against each layout's floor (summary, chunk indexes, the chunks that
   hold mapped channels decompressed, the mapped records picked by the message index; no
   decoding) plus the light bag's decoding. Three layouts: frames in chunks of their own,
   each frame closing the signals' chunk, several frames amid the signals in each chunk
   (the mcap library writer's default). Target lines: the last table of section 2.
3. Start-up: `trfc --help` and `trfc analyze` of 60 s CSV and JSON MCAP logs made by
   `trfc simulate`, as subprocesses, against `python -c "import numpy"`. Target lines:
   the table of section 3 (wall against 0.2 s and 0.8 s; CPU for a loaded machine).
   trfc's stale bytecode is compiled first, as installing a wheel does (`compile_trfc`).
4. BLAS threads and the thread pool: identify() with BLAS threads limited and the
   subsystems and methods in parallel, against one thread and default BLAS threads.
5. Whole analyze of CSV and ROS 2 MCAP logs of --minutes (the 60 s drive repeated, written
   in seconds by `benchmarks.long_logs` and kept in --keep's folder), against 1000x real
   time; a CSV from 256 MiB on (--minutes 60) is read block by block, and then also with
   the block reader's parse serial (the code before) and each stage alone. Target lines:
   the first table of section 5 (``x real time`` >= 1000, ``wall / target time`` <= 1);
   the overlap of reading and identifying (`identification.overlap`, off by default): the
   lines "overlapped against serial (the default), same run" under it, and the table "What
   the overlap moves";
   the read stage of both logs (`read_clocked`) against the floors of their parse follows.

The machine is shared: each section prints the load average it ran under; the times are
medians, and only the ratios measured in the same run mean much.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import math
import os
import py_compile
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

import msgspec
import numpy as np
import pandas as pd
import trfc
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex
from mcap.writer import CompressionType, Writer
from trfc.defaults import DEFAULT_METHODS
from trfc.identification import identify as identify_module
from trfc.identification.overlap import overlapped
from trfc.parsers import csv_blocks, mcap_ahead, mcap_decode, mcap_reader, mcap_records
from trfc.parsers.csv_blocks import CsvBlocks
from trfc.parsers.mcap_reader import read_mcap
from trfc.parsers.mcap_select import read_summary
from trfc.parsers.series import LogData, TimeSeries
from trfc.pipeline.analyze import analyze_log
from trfc.pipeline.blocks import Streaming, read_clocked
from trfc.simulation.writers import write_drive

from benchmarks.common import hour_like_drive, tiled
from benchmarks.long_logs import long_logs


def load() -> str:
    return f"load average {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores"


def medians(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median time of each function, the functions interleaved so load drifts hit all alike."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {k: statistics.median(v) for k, v in times.items()}


def timed_medians(
    fns: dict[str, Callable[[], object]], repeats: int
) -> dict[str, tuple[float, float]]:
    """Median wall and CPU time [s] of each function, interleaved (see `medians`)."""
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            wall, cpu = time.perf_counter(), time.process_time()
            fn()
            times[name].append((time.perf_counter() - wall, time.process_time() - cpu))
    return {
        k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
        for k, v in times.items()
    }


def in_series(fn: Callable[[], object]) -> Callable[[], object]:
    """`fn` with the MCAP chunks worked in the calling thread: the read before."""

    def run() -> object:
        with mcap_ahead.in_calling_thread():
            return fn()

    return run


def ahead(fn: Callable[[], object]) -> Callable[[], object]:
    """`fn` with every MCAP read's chunks worked ahead (linear reads only so if asked)."""

    def run() -> object:
        with mcap_ahead.linear_ahead():
            return fn()

    return run


def ahead_table(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Each of `fns` with the chunks worked ahead and in series: a table, and the wall medians.

    Returns the wall medians of both ("NAME" and "NAME serial").
    """
    both = {
        **{k: ahead(fn) for k, fn in fns.items()},
        **{f"{k} serial": in_series(fn) for k, fn in fns.items()},
    }
    t = timed_medians(both, repeats)
    print(
        "Chunks read, decompressed and CRC-checked ahead on a second thread (`mcap_ahead`) "
        "against in series (the code before), same run, medians:\n"
    )
    print(
        "| what | ahead wall [s] | ahead CPU [s] | series wall [s] | series CPU [s] | wall series / ahead |"
    )
    print("|---|---|---|---|---|---|")
    for name in fns:
        (w, c), (ws, cs) = t[name], t[f"{name} serial"]
        print(f"| {name} | {w:.2f} | {c:.2f} | {ws:.2f} | {cs:.2f} | {ws / w:.2f} |")
    print()
    return {k: w for k, (w, _) in t.items()}


def generic_read(path: Path):
    """read_mcap as before issue 16: json.loads per message, records walked one by one."""
    saved = (mcap_decode.json_columns_in, mcap_decode.json_columns, mcap_records._GUESS_AFTER)  # noqa: SLF001
    saved_chunk = mcap_reader.json_chunk
    mcap_decode.json_columns_in = lambda *_: None
    mcap_decode.json_columns = lambda *_: None
    mcap_reader.json_chunk = lambda *_: {}
    mcap_records._GUESS_AFTER = -1  # noqa: SLF001
    try:
        return read_mcap(path)
    finally:
        mcap_decode.json_columns_in, mcap_decode.json_columns, mcap_records._GUESS_AFTER = saved  # noqa: SLF001
        mcap_reader.json_chunk = saved_chunk


def _checked_chunks(f: BinaryIO) -> Iterator[tuple[ChunkIndex, bytes]]:
    """Each chunk of the open MCAP `f` decompressed and checked by the reader's CRC-32.

    The CRC is the reader's (ISA-L's, `mcap_records.crc32`; zlib's takes 4-5x longer), so a
    floor built on this holds the least work of the same checks.
    """
    for index in make_reader(f).get_summary().chunk_indexes:
        f.seek(index.chunk_start_offset + 9)
        chunk = Chunk.read(ReadDataStream(io.BytesIO(f.read(index.chunk_length - 9))))
        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
        assert mcap_records.crc32(data) == chunk.uncompressed_crc
        yield index, data


def _message_offsets(f: BinaryIO, index: ChunkIndex) -> list[tuple[int, np.ndarray]]:
    """Per channel of a chunk, its messages' offsets in the decompressed chunk (message indexes)."""
    first = min(index.message_index_offsets.values())
    f.seek(first)
    raw = f.read(index.message_index_length)
    per_channel = []
    for cid, at in index.message_index_offsets.items():
        start = at - first  # record: opcode, length, channel_id u16, u32 bytes, pairs
        pairs = int.from_bytes(raw[start + 11 : start + 15], "little") // 16
        offsets = np.frombuffer(raw, "<u8", 2 * pairs, start + 15)[1::2].astype(np.int64)
        per_channel.append((cid, offsets))
    return per_channel


def json_floor(path: Path) -> dict[int, np.ndarray]:
    """The least work a JSON reader can do: decompress, CRC, index offsets, one decode per batch."""
    field = msgspec.defstruct("Float64", [("data", float)])
    decode = msgspec.json.Decoder(list[field]).decode
    out: dict[int, list[np.ndarray]] = {}
    with path.open("rb") as f:
        for index, data in _checked_chunks(f):
            for cid, offsets in _message_offsets(f, index):
                buf = np.frombuffer(data, np.uint8)
                lengths = mcap_records.gather(buf, offsets + 1, "<u8").astype(np.int64) - 22
                starts = offsets + mcap_records.MESSAGE_DATA
                text = (
                    b"["
                    + b",".join(
                        [
                            data[s : s + n]
                            for s, n in zip(starts.tolist(), lengths.tolist(), strict=True)
                        ]
                    )
                    + b"]"
                )
                out.setdefault(cid, []).append(np.array([m.data for m in decode(text)]))
    return {cid: np.concatenate(v) for cid, v in out.items()}


def json_chunk_floor(path: Path) -> dict[int, np.ndarray]:
    """`json_floor` with one msgspec call per chunk instead of per channel and chunk.

    The least work of trfc's whole-chunk decode (`mcap_json.chunk_columns`): decompress,
    CRC, every message's offset from the message indexes, each record header overwritten
    with a comma and spaces (one assignment through a view of overlapping items), one
    decode of the chunk as a JSON array, the values split by channel. No checks.
    """
    field = msgspec.defstruct("Float64", [("data", float)], gc=False)
    decode = msgspec.json.Decoder(list[field]).decode
    head = mcap_records.MESSAGE_DATA
    comma, bracket = np.void(b",".ljust(head)), np.void(b"[".ljust(head))
    out: dict[int, list[np.ndarray]] = {}
    with path.open("rb") as f:
        for index, data in _checked_chunks(f):
            per_channel = _message_offsets(f, index)
            starts = np.sort(np.concatenate([o for _, o in per_channel]))
            work = np.empty(len(data) + 1, np.uint8)
            work[:-1] = np.frombuffer(data, np.uint8)
            work[-1] = ord("]")
            heads = np.ndarray((work.size - head + 1,), comma.dtype, buffer=work, strides=(1,))
            heads[starts[1:]] = comma
            work[: starts[0]] = ord(" ")  # the schema and channel records of the first chunk
            heads[starts[0]] = bracket  # (in this drive no other records lie between messages)
            values = np.fromiter((m.data for m in decode(work.data)), np.float64, starts.size)
            for cid, offsets in per_channel:
                out.setdefault(cid, []).append(values[np.searchsorted(starts, offsets)])
    return {cid: np.concatenate(v) for cid, v in out.items()}


def bench_json(tmp: Path, minutes: int, repeats: int) -> None:
    print(f"## 1. JSON MCAP reading, a {minutes}-minute simulated drive\n")
    path = tmp / f"drive-{minutes}min.mcap"
    if not path.exists():
        write_drive(hour_like_drive(minutes), path, encoding="json", scenario=None)
    ours, generic = read_mcap(path), generic_read(path)
    n = sum(s.values.size for s in ours.signals.values())
    for name, series in ours.signals.items():
        np.testing.assert_array_equal(series.values, generic.signals[name].values)
    floors = json_floor(path), json_chunk_floor(path)
    for cid, values in floors[0].items():  # the floors read what trfc reads
        np.testing.assert_array_equal(values, floors[1][cid])
    print(
        f"{n} messages, {path.stat().st_size / 1e6:.0f} MB; values identical to the generic path; {load()}\n"
    )
    t = medians(
        {
            "generic": lambda: generic_read(path),
            "ours": lambda: read_mcap(path),
            "floor": lambda: json_floor(path),
            "chunk floor": lambda: json_chunk_floor(path),
        },
        repeats,
    )
    print("| reader | median [s] | messages/s | ours / it |")
    print("|---|---|---|---|")
    for name, label in (
        ("generic", "generic path (before)"),
        ("ours", "trfc read_mcap"),
        ("floor", "floor"),
        ("chunk floor", "floor, one call per chunk (no checks)"),
    ):
        print(f"| {label} | {t[name]:.2f} | {n / t[name]:,.0f} | {t['ours'] / t[name]:.2f} |")
    speedup, to_floor = t["generic"] / t["ours"], t["ours"] / t["floor"]
    ok = speedup >= 5 and to_floor <= 1.5
    print(
        f"\nspeed-up {speedup:.1f}x (target >= 5x), {to_floor:.2f}x the floor (target <= 1.5x): {'met' if ok else 'NOT met'}"
    )
    print(
        f"against the floor of one call per chunk (trfc's own method, without its checks): "
        f"{t['ours'] / t['chunk floor']:.2f}x\n"
    )
    ahead_table({"read JSON MCAP": lambda: read_mcap(path)}, repeats)


IMAGE = b"uint32 height\nuint32 width\nstring encoding\nuint8[] data\n"


def heavy_bag(light: Path, heavy: Path, *, layout: str, frame_bytes: int, rate_hz: float) -> None:
    """`light`'s messages and a ROS 2 camera topic of incompressible frames at `rate_hz`.

    layout: "own", each frame in a chunk of its own (the writer's chunk closed around it);
    "closing", each frame closes the chunk of the signals before it (a writer whose chunk
    size is below a frame's); "mixed", frames appended to the chunk being filled, several
    per chunk (the mcap library's 1 MiB chunks with 400 kB frames).
    """
    rng = np.random.default_rng(0)

    def frame() -> bytes:  # each frame different: compressed images do not repeat
        return b"\x00\x01\x00\x00" + rng.bytes(frame_bytes)

    with light.open("rb") as f, heavy.open("wb") as out:
        reader = make_reader(f)
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="bench_speed")
        summary = reader.get_summary()
        schemas = {
            sid: writer.register_schema(s.name, s.encoding, s.data)
            for sid, s in summary.schemas.items()
        }
        channels = {
            cid: writer.register_channel(
                c.topic, c.message_encoding, schemas.get(c.schema_id, 0), c.metadata
            )
            for cid, c in summary.channels.items()
        }
        camera = writer.register_channel(
            "/camera/image",
            "cdr",
            writer.register_schema("sensor_msgs/msg/Image", "ros2msg", IMAGE),
        )
        next_frame = None
        for _, channel, message in reader.iter_messages():
            if next_frame is None:
                next_frame = message.log_time
            while message.log_time >= next_frame:
                if layout == "own":
                    writer._Writer__finalize_chunk()  # noqa: SLF001
                writer.add_message(
                    camera, log_time=next_frame, data=frame(), publish_time=next_frame
                )
                if layout in ("own", "closing"):
                    writer._Writer__finalize_chunk()  # noqa: SLF001
                next_frame += round(1e9 / rate_hz)
            writer.add_message(
                channels[channel.id],
                log_time=message.log_time,
                data=message.data,
                publish_time=message.publish_time,
            )
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        writer.finish()


def selective_floor(path: Path, topics: set[str]) -> int:
    """The least work of reading `topics`: no decoding, no CRC, no hashing.

    The summary and chunk indexes, then each chunk holding a mapped channel read and
    decompressed; from a chunk that also holds other channels, the mapped messages'
    records picked by its message indexes (numpy). Returns the bytes kept.
    """
    total = 0
    with path.open("rb") as f:
        summary = read_summary(f, path.stat().st_size)
        wanted = {cid for cid, c in summary.channels.items() if c.topic in topics}
        for index in summary.chunks:
            if not wanted & set(index.message_index_offsets):
                continue
            f.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(io.BytesIO(f.read(index.chunk_length - 9))))
            data = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size
            )
            if not set(index.message_index_offsets) - wanted:
                total += len(data)
                continue
            first = min(index.message_index_offsets.values())
            f.seek(first)
            raw = f.read(index.message_index_length)
            found = []
            for cid in wanted & set(index.message_index_offsets):
                at = index.message_index_offsets[cid] - first
                pairs = int.from_bytes(raw[at + 11 : at + 15], "little") // 16
                found.append(np.frombuffer(raw, "<u8", 2 * pairs, at + 15)[1::2])
            offsets = np.sort(np.concatenate(found).astype(np.int64))
            buf = np.frombuffer(data, np.uint8)
            lengths = mcap_records.gather(buf, offsets + 1, "<u8").astype(np.int64) + 9
            starts = np.repeat(offsets - np.concatenate(([0], np.cumsum(lengths)[:-1])), lengths)
            total += buf[starts + np.arange(int(lengths.sum()))].size
    return total


def bench_selective(tmp: Path, minutes: int, repeats: int) -> None:
    minutes = max(1, minutes // 5)
    print(
        f"## 2. Selective reading: a {minutes}-minute ROS 2 drive with and without a camera topic\n"
    )
    light = tmp / f"light-{minutes}min.mcap"
    if not light.exists():
        write_drive(hour_like_drive(minutes), light, encoding="ros2", scenario=None)
    bags = {"light": light}
    for layout in ("own", "closing", "mixed"):
        bags[layout] = tmp / f"heavy-{layout}-{minutes}min.mcap"
        if not bags[layout].exists():
            heavy_bag(light, bags[layout], layout=layout, frame_bytes=400_000, rate_hz=10.0)
    topics = {c.topic for c in make_reader(light.open("rb")).get_summary().channels.values()}
    reference = analyze_log(light).table
    for name in ("own", "closing", "mixed"):
        pd.testing.assert_frame_equal(analyze_log(bags[name]).table, reference)
    print("results of analyze identical for the three bags; " + load() + "\n")
    fns: dict[str, Callable[[], object]] = {}
    for name, path in bags.items():
        fns[f"read {name}"] = lambda p=path: read_mcap(p)
        fns[f"analyze {name}"] = lambda p=path: analyze_log(p)
        fns[f"floor {name}"] = lambda p=path: selective_floor(p, topics)
    t = medians(fns, repeats)
    print(
        "| bag | size [MB] | read [s] | selective floor [s] | read / floor | analyze [s] | analyze / light |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, label in (
        ("light", "light (no camera)"),
        ("own", "camera, frames in chunks of their own"),
        ("closing", "camera, each frame closing the chunk of the signals before it"),
        ("mixed", "camera, several frames amid the signals in each chunk"),
    ):
        size = bags[name].stat().st_size / 1e6
        print(
            f"| {label} | {size:.0f} | {t['read ' + name]:.2f} | {t['floor ' + name]:.2f} | {t['read ' + name] / t['floor ' + name]:.2f} "
            f"| {t['analyze ' + name]:.2f} | {t['analyze ' + name] / t['analyze light']:.2f} |"
        )
    print()
    timed = ahead_table(
        {f"{what} {name}": fns[f"{what} {name}"] for what in ("read", "analyze") for name in bags},
        repeats,
    )
    print("| layout | analyze / light analyze, ahead | in series (before) |")
    print("|---|---|---|")
    for name in ("own", "closing", "mixed"):
        print(
            f"| {name} | {timed[f'analyze {name}'] / timed['analyze light']:.2f} "
            f"| {timed[f'analyze {name} serial'] / timed['analyze light serial']:.2f} |"
        )
    print()
    for name in ("own", "closing", "mixed"):
        partial = read_mcap(bags[name]).partial_read
        if partial is None:
            print(f"{name}: read whole")
            continue
        print(
            f"{name}: hashed {partial.bytes_read / 1e6:.1f} of {partial.file_size / 1e6:.0f} MB "
            f"(identity: SHA-256 of those bytes); {partial.partly_read_chunks} chunks read up to "
            f"their last needed message; {partial.picked_chunks} chunks decompressed whole, "
            f"CRC-checked and their needed records picked ({partial.picked_bytes / 1e6:.0f} MB "
            "compressed, not hashed; their records' SHA-256 stated)"
        )
    print(
        "\nfloor with decoding = the light bag's read + (this layout's floor - the light "
        "bag's floor): decoding the same messages, plus reading and decompressing what the "
        "layout forces to be decompressed; likewise for analyze\n"
    )
    print(
        "| layout | read / light read | read / floor with decoding (target <= 1.5) "
        "| analyze / light analyze (target <= 1.2) | analyze floor / light analyze |"
    )
    print("|---|---|---|---|---|")
    for name in ("own", "closing", "mixed"):
        extra = t[f"floor {name}"] - t["floor light"]
        read_floor = t["read light"] + extra
        analyze_floor = t["analyze light"] + extra
        read_ratio = t[f"read {name}"] / read_floor
        analyze_ratio = t[f"analyze {name}"] / t["analyze light"]
        inherent = analyze_floor / t["analyze light"]
        print(
            f"| {name} | {t[f'read {name}'] / t['read light']:.2f} | {read_ratio:.2f} "
            f"({'met' if read_ratio <= 1.5 else 'NOT met'}) | {analyze_ratio:.2f} "
            f"({'met' if analyze_ratio <= 1.2 else 'NOT met'}) | {inherent:.2f}"
            f"{' (the floor itself exceeds 1.2)' if inherent > 1.2 else ''} |"
        )
    print()


def timed_run(command: list[str]) -> tuple[float, float]:
    """Wall and CPU time [s] of `command` as a subprocess (its output discarded)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)  # noqa: S603 - our own commands
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


HEAVY_MODULES = (
    "scipy.signal",
    "scipy.linalg",
    "scipy.stats",
    "pandas",
    "pyarrow.compute",
    "plotly",
    "viser",
    "dask",
    "pydantic",
)
"""Modules `trfc analyze` no longer imports (issue 16, target 5; tests/trfc_cli/cli/test_startup.py
checks it): scipy.signal alone cost 0.6-1 s; pandas 0.3-0.4 s with the pyarrow.compute it
imports; pydantic, typer 0.29's option coercion, 0.17 s."""


ANALYZE_IMPORTS = (
    "import trfc.cli.app, trfc.cli.progress, trfc.parsers.csv_reader, trfc.pipeline.analyze, "
    "trfc.reports.results, trfc.reports.text, threadpoolctl; "
    "from trfc.parsers import dsp; dsp._compiled('_sigtools'); dsp._compiled('_sosfilt')"
)
"""What `trfc analyze` of a CSV log imports, as a program that does nothing else."""


def stale_bytecode(package: Path) -> list[Path]:
    """The modules under `package` whose cached bytecode is missing or older than the source."""
    stale = []
    for source in sorted(package.rglob("*.py")):
        cached = Path(importlib.util.cache_from_source(str(source)))
        try:
            header = cached.read_bytes()[:16]
        except OSError:
            stale.append(source)
            continue
        stat = source.stat()
        fresh = (
            header[:4] == importlib.util.MAGIC_NUMBER
            and int.from_bytes(header[8:12], "little") == int(stat.st_mtime) & 0xFFFFFFFF
            and int.from_bytes(header[12:16], "little") == stat.st_size & 0xFFFFFFFF
        )
        if not fresh:
            stale.append(source)
    return stale


def compile_trfc() -> str:
    """Byte-compile trfc's stale modules, as installing a wheel does; say how many there were.

    With PYTHONDONTWRITEBYTECODE set (as on this machine), an editable install compiles a
    module it imports anew on every start once its source has changed since the install
    (make test compiles only when it installs): 0.1-0.15 s CPU of `trfc analyze` when every
    module is stale, which no user of an installed trfc pays.
    """
    package = Path(trfc.__file__).parent
    stale = stale_bytecode(package)
    for source in stale:
        py_compile.compile(str(source), doraise=True)
    total = len(list(package.rglob("*.py")))
    return f"bytecode: {len(stale)} of {total} trfc modules were stale or missing, compiled first"


def bench_startup(tmp: Path, minutes: int, repeats: int) -> None:
    """`trfc --help` and `trfc analyze` of 60 s logs made by `trfc simulate`, as subprocesses."""
    del minutes
    print("## 3. Start-up: trfc --help, and trfc analyze of a 60 s log from trfc simulate\n")
    print(compile_trfc() + "\n")
    trfc = str(Path(sys.executable).with_name("trfc"))
    logs = {"CSV": tmp / "short-60s.csv", "JSON MCAP": tmp / "short-60s.mcap"}
    for log in logs.values():
        if not log.exists():
            timed_run([trfc, "simulate", str(log), "--scenario", "paper", "--duration", "60"])
    out = tmp / "short-out"
    cases: dict[str, list[str]] = {
        'python -c "import numpy" (baseline)': [sys.executable, "-c", "import numpy"],
        "trfc --help": [trfc, "--help"],
        # the floor the imports set: the modules trfc analyze of a CSV log loads, no work
        "imports of trfc analyze (CSV), no work": [sys.executable, "-c", ANALYZE_IMPORTS],
    }
    for kind, log in logs.items():
        cases[f"trfc analyze (60 s {kind})"] = [
            trfc,
            "analyze",
            str(log),
            "-o",
            str(out),
            "--force",
        ]
    targets = {"trfc --help": 0.2} | {k: 0.8 for k in cases if k.startswith("trfc analyze")}
    runs = max(repeats, 5)
    print(f"{load()}; median of {runs} runs each, interleaved\n")
    walls: dict[str, list[float]] = {k: [] for k in cases}
    cpus: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(runs):
        for label, command in cases.items():
            wall, cpu = timed_run(command)
            walls[label].append(wall)
            cpus[label].append(cpu)
    base = statistics.median(walls['python -c "import numpy" (baseline)'])
    base_cpu = statistics.median(cpus['python -c "import numpy" (baseline)'])
    print(
        "| command | wall [s] | CPU [s] | wall / baseline | CPU / baseline "
        "| target wall [s] | met |"
    )
    print("|---|---|---|---|---|---|---|")
    for label in cases:
        wall, cpu = statistics.median(walls[label]), statistics.median(cpus[label])
        target = targets.get(label)
        met = "-" if target is None else ("met" if wall <= target else "NOT met")
        shown = "-" if target is None else f"{target:.1f}"
        print(
            f"| {label} | {wall:.2f} | {cpu:.2f} | {wall / base:.1f} | {cpu / base_cpu:.1f} "
            f"| {shown} | {met} |"
        )
    probe = (
        "import sys; from trfc.cli.app import app\n"  # not main: it ends the process
        "try:\n    app(sys.argv[1:], prog_name='trfc')\nexcept SystemExit:\n    pass\n"
        f"print(' '.join(m for m in {HEAVY_MODULES!r} if m in sys.modules) or 'none')"
    )
    print()
    for kind, log in logs.items():
        heavy = subprocess.run(  # noqa: S603 - our own interpreter
            [sys.executable, "-c", probe, "analyze", str(log), "-o", str(out), "--force"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.split("\n")[-2]
        print(f"heavy modules imported by trfc analyze ({kind}): {heavy}")
    print(f"(of {', '.join(HEAVY_MODULES)})")
    imports = {}
    for module in ("typer", "pandas", "pyarrow.parquet", "scipy.signal"):
        code = (
            "import time, numpy; t = time.process_time(); "
            f"import {module}; print(time.process_time() - t)"
        )
        imports[module] = statistics.median(
            float(timed_run_output([sys.executable, "-c", code])) for _ in range(3)
        )
    print(
        "import CPU [s] after numpy (each alone, fresh interpreter): "
        + ", ".join(f"{m} {v:.2f}" for m, v in imports.items())
        + " (scipy.signal and pandas no longer imported)"
    )
    shutil.rmtree(out, ignore_errors=True)
    print()


def timed_run_output(command: list[str]) -> str:
    """Standard output of `command`."""
    return subprocess.run(command, check=True, capture_output=True, text=True).stdout  # noqa: S603


def bench_threads(tmp: Path, minutes: int, repeats: int) -> None:
    del tmp
    print(
        f"## 4. BLAS threads and the thread pool: identify() on a {minutes}-minute 1 kHz log, default methods\n"
    )

    drive = hour_like_drive(1)
    one = LogData(
        Path("sim"),
        "sim",
        0,
        {n: TimeSeries(n, s.unit, s.time_s, s.values, n) for n, s in drive.signals.items()},
        (),
    )
    log = tiled(one, minutes, 60.0)
    methods = ("ct", "arx", "spectral")

    @contextlib.contextmanager
    def default_blas(workers):
        del workers
        yield identify_module._Serial()  # noqa: SLF001 - the code before issue 16

    def before():
        saved = identify_module.parallel
        identify_module.parallel = default_blas
        try:
            return identify_module.identify(log, methods=methods)
        finally:
            identify_module.parallel = saved

    runs = {
        "serial, BLAS default threads (before)": before,
        "serial, BLAS 1 thread": lambda: identify_module.identify(log, methods=methods, workers=1),
        "pool of 2, BLAS 1 thread (now)": lambda: identify_module.identify(
            log, methods=methods, workers=2
        ),
    }
    results = {k: fn() for k, fn in runs.items()}
    reference = results["serial, BLAS 1 thread"]
    identical = {}
    for k, r in results.items():
        identical[k] = all(
            np.array_equal(
                r.subsystems[s].tracks[m].f0_hz,
                reference.subsystems[s].tracks[m].f0_hz,
                equal_nan=True,
            )
            for s in reference.subsystems
            for m in methods
        )
    print(load() + "\n")
    t = medians(runs, repeats)
    base = t["serial, BLAS default threads (before)"]
    print("| run | median [s] | speed-up | f0 tracks bit-identical to serial BLAS-1 |")
    print("|---|---|---|---|")
    for k in runs:
        print(f"| {k} | {t[k]:.2f} | {base / t[k]:.2f}x | {identical[k]} |")
    print()


def serial_parse():
    """The block reader's parse as before issue 16's CSV work: pandas' chunks, in the caller."""
    original = csv_blocks.frames

    def frames(path, options, **kwargs):
        return original(path, options, **{**kwargs, "threads": 0})

    return _patched(csv_blocks, "frames", frames)


@contextlib.contextmanager
def _patched(module, name: str, value):
    saved = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, saved)


def bench_pipeline(tmp: Path, minutes: int, repeats: int) -> None:
    print(
        f"## 5. Whole analyze, default methods, a {minutes}-minute 1 kHz log (target >= 1000x real time)\n"
    )
    paths = long_logs(tmp, minutes)  # the drive repeated, written as write_drive writes it
    streamed = Streaming().applies(paths["CSV"], None)
    print(
        f"CSV {paths['CSV'].stat().st_size / 2**20:.0f} MiB "
        f"({'read block by block' if streamed else 'read in one pass'}), ROS 2 MCAP "
        f"{paths['ROS 2 MCAP'].stat().st_size / 2**20:.0f} MiB; {load()}\n"
    )

    def before() -> object:
        with serial_parse():
            return analyze_log(paths["CSV"])

    def with_overlap(path: Path) -> object:
        with overlapped():
            return analyze_log(path)

    runs: dict[str, Callable[[], object]] = {
        "CSV, serial parse (before)": before,
        "CSV": lambda: analyze_log(paths["CSV"]),
        "CSV, overlapped (overlap.overlapped)": lambda: with_overlap(paths["CSV"]),
        "ROS 2 MCAP": lambda: analyze_log(paths["ROS 2 MCAP"]),
        "ROS 2 MCAP, overlapped (overlap.overlapped)": lambda: with_overlap(paths["ROS 2 MCAP"]),
    }
    if not streamed:
        del runs["CSV, serial parse (before)"]  # one pass: pandas' own threads, as before
        del runs["CSV, overlapped (overlap.overlapped)"]
    if not Streaming().applies(paths["ROS 2 MCAP"], None):
        del runs["ROS 2 MCAP, overlapped (overlap.overlapped)"]
    t, cpu = medians_cpu(runs, repeats)
    duration = 60 * minutes
    target = duration / 1000
    print(
        "| log | analyze wall [s] | CPU [s] | x real time | / 1000x target | wall / target time |"
    )
    print("|---|---|---|---|---|---|")
    for kind in runs:
        factor = duration / t[kind]
        print(
            f"| {kind} | {t[kind]:.2f} | {cpu[kind]:.2f} | {factor:.0f} | {factor / 1000:.2f} "
            f"| {t[kind] / target:.2f} |"
        )
    for kind in ("CSV", "ROS 2 MCAP"):
        if f"{kind}, overlapped (overlap.overlapped)" in runs:
            lap = f"{kind}, overlapped (overlap.overlapped)"
            print(
                f"\n{kind} overlapped against serial (the default), same run: wall "
                f"{t[lap] / t[kind]:.2f}x, CPU {cpu[lap] / cpu[kind]:.2f}x"
            )
    if streamed:
        table = analyze_log(paths["CSV"]).table
        same = table.equals(before().table)
        print(f"\nCSV results (table) bit-identical with the serial parse: {same}")
        same = table.equals(with_overlap(paths["CSV"]).table)
        print(f"CSV results (table) bit-identical with the overlap: {same}")
    print()
    _read_stages(paths, repeats)
    if streamed:
        _overlap_stages(paths["CSV"], repeats)
    if streamed:
        _streamed_stages(paths["CSV"], repeats)
    mcap = paths["ROS 2 MCAP"]
    ahead_table(
        {
            "read ROS 2 MCAP": lambda: read_mcap(mcap),
            "analyze ROS 2 MCAP": lambda: analyze_log(mcap),
        },
        repeats,
    )
    _stages(paths, repeats)


def _overlap_stages(path: Path, repeats: int) -> None:
    """What the overlap moves: identify after the read, with the chunks made ahead or not."""
    from trfc.identification.overlap import Ahead
    from trfc.identification.settings import STEERING, WHEEL

    subsystems = (STEERING, WHEEL)

    def read(ahead: Ahead | None):
        with ahead.running() if ahead else contextlib.nullcontext():
            return read_clocked(
                path, subsystems=subsystems, on_clock=ahead.offer if ahead else None
            )

    ahead = Ahead(STEERING.hop_s)
    data, clocks = read(ahead)
    made = ahead.spectral()
    stages: dict[str, Callable[[], object]] = {
        "read_clocked (before)": lambda: read(None),
        "read_clocked + spectral chunks on a thread": lambda: read(Ahead(STEERING.hop_s)),
        "identify after the read (before)": lambda: identify_module.identify(
            data, subsystems=subsystems, methods=DEFAULT_METHODS, clocked=clocks
        ),
        "identify after the read, chunks made ahead": lambda: identify_module.identify(
            data, subsystems=subsystems, methods=DEFAULT_METHODS, clocked=clocks, ahead=made
        ),
    }
    stage_table("What the overlap moves (CSV, each alone", stages, repeats)
    counts = ", ".join(f"{name} {len(chunks)}" for name, chunks in made.items())
    print(f"\nspectral chunks made while reading: {counts} (of {_chunk_counts(data, clocks)})\n")


def _chunk_counts(data: LogData, clocks: dict) -> str:
    """The spectral chunks each subsystem has in all."""
    from trfc.identification import spectral

    result = identify_module.identify(data, methods=("spectral",), clocked=clocks)
    return ", ".join(
        f"{name} {-(-int(np.sum((sub.tracks['spectral'].flags & 1) == 0)) // spectral.CHUNK)}"
        for name, sub in result.subsystems.items()
    )


def medians_cpu(
    fns: dict[str, Callable[[], object]], repeats: int
) -> tuple[dict[str, float], dict[str, float]]:
    """Median wall and CPU time of each function, interleaved (see `medians`)."""
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            fn()
            wall[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    return (
        {k: statistics.median(v) for k, v in wall.items()},
        {k: statistics.median(v) for k, v in cpu.items()},
    )


def _read_stages(paths: dict[str, Path], repeats: int) -> None:
    """The read stage of analyze (`read_clocked`: read and resampled onto the clocks) of
    each log, wall and CPU, against the floor of its parse (same run, medians)."""
    from trfc.identification.settings import STEERING, WHEEL

    streaming = Streaming(min_bytes=0)  # block by block whatever the size, as analyze reads these

    def clocked(path: Path):
        return read_clocked(path, subsystems=(STEERING, WHEEL), streaming=streaming)

    fns: dict[str, Callable[[], object]] = {
        "read_clocked CSV": lambda: clocked(paths["CSV"]),
        "floor: pandas.read_csv of the file": lambda: pd.read_csv(paths["CSV"]),
        "read_clocked ROS 2 MCAP": lambda: clocked(paths["ROS 2 MCAP"]),
        "floor: decompress, CRC, one reshape per chunk": lambda: cdr_floor(paths["ROS 2 MCAP"]),
    }
    stage_table("Read stage of analyze, each log block by block onto both clocks (", fns, repeats)
    print()


def stage_table(
    title: str, fns: dict[str, Callable[[], object]], repeats: int
) -> tuple[dict[str, float], dict[str, float]]:
    """Time each of `fns` (medians) and print a table of wall and CPU seconds under `title`.

    `title` ends where the load average goes: "...(each alone" gets "; load ...):".
    """
    t, cpu = medians_cpu(fns, repeats)
    joint = "" if title.endswith("(") else "; "
    print(f"{title}{joint}{load()}):\n")
    print("| stage | wall [s] | CPU [s] |")
    print("|---|---|---|")
    for name in fns:
        print(f"| {name} | {t[name]:.2f} | {cpu[name]:.2f} |")
    return t, cpu


def _streamed_stages(path: Path, repeats: int) -> None:
    """Where a long CSV log's analyze goes: each stage alone, wall and CPU, medians."""
    from trfc.identification.settings import STEERING, WHEEL
    from trfc.pipeline.analyze import file_sha256

    def time_pass(workers: int | None) -> None:
        CsvBlocks(path, workers=workers).time_pass()

    def parse(workers: int | None) -> None:
        reader = CsvBlocks(path, workers=workers)
        for _ in reader.blocks():
            pass

    def clocked(workers: int | None):
        return read_clocked(path, subsystems=(STEERING, WHEEL), workers=workers)

    data, clocks = clocked(None)
    subsystems = (STEERING, WHEEL)
    stages: dict[str, Callable[[], object]] = {
        "time pass, serial (before)": lambda: time_pass(1),
        "time pass, threaded": lambda: time_pass(None),
        "block parse, serial (before)": lambda: parse(1),
        "block parse, threaded": lambda: parse(None),
        "read_clocked (both + resampling), serial (before)": lambda: clocked(1),
        "read_clocked, threaded": lambda: clocked(None),
        "floor: pandas.read_csv of the file (its own threads)": lambda: pd.read_csv(path),
        "identify (clocks given), pool of 2": lambda: identify_module.identify(
            data, subsystems=subsystems, methods=DEFAULT_METHODS, clocked=clocks
        ),
        "SHA-256 of the file (beside identify)": lambda: file_sha256(path),
    }
    t, cpu = stage_table("Stages of the block-by-block CSV analyze (each alone", stages, repeats)
    base = "read_clocked (both + resampling), serial (before)"
    print(
        f"\nread_clocked threaded / serial: wall {t['read_clocked, threaded'] / t[base]:.2f}, "
        f"CPU {cpu['read_clocked, threaded'] / cpu[base]:.2f}; the rest of analyze (friction, "
        "table, segments) is analyze - read_clocked - identify\n"
    )


def _cpu(fn: Callable[[], object]) -> float:
    """CPU seconds of all threads of this process while `fn` runs."""
    start = time.process_time()
    fn()
    return time.process_time() - start


def _cpu_median(fn: Callable[[], object], repeats: int) -> float:
    return statistics.median(_cpu(fn) for _ in range(repeats))


def _stages(paths: dict[str, Path], repeats: int) -> None:
    """Each stage's CPU time against a floor of its own arithmetic, serial, in the same run."""
    from threadpoolctl import threadpool_limits
    from trfc.identification import ct, spectral
    from trfc.identification.settings import STEERING, WHEEL
    from trfc.parsers.registry import read_log
    from trfc.parsers.resample import to_uniform_clock

    print(
        "Stages (CPU seconds, serial, BLAS 1 thread, medians; floor = the arithmetic the "
        "stage cannot avoid, built here):\n"
    )
    rows: list[tuple[str, float, float, str]] = []
    log = read_log(paths["CSV"])
    rows.append(
        (
            "read CSV",
            _cpu_median(lambda: read_log(paths["CSV"]), repeats),
            _cpu_median(lambda: pd.read_csv(paths["CSV"]), repeats),
            "pandas.read_csv of the file",
        )
    )
    rows.append(
        (
            "read ROS 2 MCAP",
            _cpu_median(lambda: read_mcap(paths["ROS 2 MCAP"]), repeats),
            _cpu_median(lambda: cdr_floor(paths["ROS 2 MCAP"]), repeats),
            "decompress, CRC, one reshape per chunk of fixed-length records",
        )
    )
    with threadpool_limits(limits=1, user_api="blas"):
        for settings in (STEERING, WHEEL):
            series = [log.signals[settings.input_signal], log.signals[settings.output_signal]]
            clock = to_uniform_clock(series, settings.rate_hz)
            u, y = clock.values[settings.input_signal], clock.values[settings.output_signal]

            rows.append(
                (
                    f"resample {settings.name}",
                    _cpu_median(
                        lambda s=series, st=settings: to_uniform_clock(s, st.rate_hz), repeats
                    ),
                    _cpu_median(
                        lambda s=series, c=clock: _resample_floor(s, c.time_s, c.rate_hz),
                        repeats,
                    ),
                    RESAMPLE_FLOOR,
                )
            )
            prepared = identify_module._prepare(log, settings, _times(log), None)  # noqa: SLF001
            order = identify_module._run(prepared, "arx").arx_order or 4  # noqa: SLF001
            for method, floor_fn, what in (
                (
                    "ct",
                    lambda p=prepared: _ct_floor(p, ct),
                    "prefilter + prefix-sum moments + solves",
                ),
                (
                    "arx",
                    lambda p=prepared, order=order: _arx_floor(p, order),
                    f"decimation + prefix-sum lagged moments + inverses + poles (order {order})",
                ),
                (
                    "spectral",
                    lambda p=prepared: _spectral_floor(p, spectral),
                    "segment FFTs + 3 batched 4x4 solves",
                ),
            ):
                rows.append(
                    (
                        f"{method} {settings.name}",
                        _cpu_median(
                            lambda p=prepared, m=method: identify_module._run(p, m),  # noqa: SLF001
                            repeats,
                        ),
                        _cpu_median(floor_fn, repeats),
                        what,
                    )
                )
            segment = round(settings.window_s * settings.rate_hz)
            rows.append(
                (
                    f"direction gate {settings.name}",
                    _cpu_median(
                        lambda u=u, y=y, st=settings, n=segment: _direction(u, y, st, n), repeats
                    ),
                    _cpu_median(lambda u=u, y=y, n=segment: _segment_ffts(u, y, n), repeats),
                    "the Welch segment FFTs",
                )
            )
    for kind in ("CSV", "ROS 2 MCAP"):
        spent, floor_s = _streamed_resampling(paths[kind], repeats)
        rows.append(
            (
                f"resample streamed {kind} (ClockStream in read_clocked, as analyze runs it)",
                spent,
                floor_s,
                (
                    f"{RESAMPLE_FLOOR}, one pass over each signal of both clocks, + the gating "
                    "signals' np.interp (the blocks' 4 s before and 8 s after are not in it)"
                ),
            )
        )
    print("| stage | CPU [s] | floor [s] | / floor | floor is |")
    print("|---|---|---|---|---|")
    for name, spent, floor_s, what in rows:
        print(f"| {name} | {spent:.2f} | {floor_s:.2f} | {spent / floor_s:.2f} | {what} |")
    print()


def _times(log: LogData) -> np.ndarray:
    from trfc.identification.windows import estimate_times

    first = min(s.time_s[0] for s in log.signals.values())
    last = max(s.time_s[-1] for s in log.signals.values())
    return estimate_times(first, last, 0.05)


def _direction(u: np.ndarray, y: np.ndarray, settings, segment: int) -> None:
    from trfc.identification.spectral import welch_spectra

    finite = np.isfinite(u) & np.isfinite(y)
    welch_spectra(u[finite], y[finite], nperseg=segment, rate_hz=settings.rate_hz)


def _segment_ffts(u: np.ndarray, y: np.ndarray, segment: int) -> None:
    from numpy.lib.stride_tricks import sliding_window_view

    finite = np.isfinite(u) & np.isfinite(y)
    for x in (u[finite], y[finite]):
        np.fft.rfft(sliding_window_view(x, segment)[:: segment - segment // 2], axis=1)


RESAMPLE_FLOOR = (
    "np.interp onto the source-rate grid, sosfiltfilt, np.interp onto the clock (the median "
    "period is the reader's, ClockStats)"
)


def _resample_floor(series: list[TimeSeries], clock_s: np.ndarray, rate_hz: float) -> None:
    """The arithmetic resampling cannot avoid, per signal: its jittered samples onto a uniform
    grid at their own rate (the filter needs one), the zero-phase anti-alias filter there,
    the interpolation at the clock. The median period comes with the series (the reader
    computed it once for every stage), so it is not in the floor."""
    from scipy import signal

    cutoff = 0.8 * rate_hz / 2
    for s in series:
        rate = 1.0 / s.clock.median_step_s
        grid = s.time_s[0] + np.arange(math.floor((s.time_s[-1] - s.time_s[0]) * rate) + 1) / rate
        sos = signal.butter(6, cutoff, fs=rate, output="sos")
        smooth = signal.sosfiltfilt(
            sos, np.interp(grid, s.time_s, s.values), padlen=round(10 * rate / cutoff)
        )
        np.interp(clock_s, grid, smooth)


def _streamed_resampling(path: Path, repeats: int) -> tuple[float, float]:
    """CPU of the resampling inside read_clocked (`ClockStream._resample`, timed in its
    thread) and the one-pass floor of the same signals, medians [s]."""
    from trfc.identification.settings import STEERING, WHEEL
    from trfc.parsers import clock_blocks
    from trfc.parsers.registry import read_log
    from trfc.pipeline.blocks import GATING

    spent = [0.0]
    resample = clock_blocks.ClockStream._resample  # noqa: SLF001

    def timed(self, lo: int, hi: int) -> None:
        start = time.thread_time()
        try:
            resample(self, lo, hi)
        finally:
            spent[0] += time.thread_time() - start

    def streamed() -> float:
        spent[0] = 0.0
        read_clocked(path, subsystems=(STEERING, WHEEL), workers=1)
        return spent[0]

    clock_blocks.ClockStream._resample = timed  # noqa: SLF001
    try:
        ours = statistics.median(streamed() for _ in range(repeats))
    finally:
        clock_blocks.ClockStream._resample = resample  # noqa: SLF001
    log = read_log(path)
    _, clocked = read_clocked(path, subsystems=(STEERING, WHEEL), workers=1)

    def floor() -> None:
        for settings in (STEERING, WHEEL):
            clock = clocked[settings.name].clock
            names = (settings.input_signal, settings.output_signal, settings.torque_signal)
            series = [log.signals[n] for n in names if n in log.signals]
            _resample_floor(series, clock.time_s, clock.rate_hz)
            for name in GATING:
                if name in log.signals:
                    g = log.signals[name]
                    np.interp(clock.time_s, g.time_s, g.values, left=np.nan, right=np.nan)

    return ours, _cpu_median(floor, repeats)


def _ct_floor(p, ct) -> None:
    from trfc.identification.lsq import solve_moments, span_moments

    columns = ct.regression_columns(p.u, p.y, p.settings)
    start = p.windows.start_index[p.windows.covered]
    moments = span_moments(columns, start, start + p.windows.length, trend=p.settings.ct_trend)
    solve_moments(moments, [0, 1, 2, 3, 4], 5)


def _arx_floor(p, order: int) -> None:
    """Normal equations of every window from prefix sums of lagged products, inverted.

    At the order the log's ARX fit chose (the wheel's is 2 or 3, the steering's 4).
    """
    from trfc.identification.arx import decimate

    s = p.settings
    factor = max(round(s.rate_hz / s.arx_rate_hz), 1)
    ud = np.nan_to_num(decimate(p.u, factor, rate_hz=s.rate_hz))
    yd = np.nan_to_num(decimate(p.y, factor, rate_hz=s.rate_hz))
    length = round(s.window_s * s.rate_hz / factor)
    start = np.clip(p.windows.start_index[p.windows.covered] // factor, 0, ud.size - length)
    signals = [yd, ud]
    columns = [(0, k) for k in range(1, order + 1)] + [(1, k) for k in range(order + 1)]
    n = len(columns) + 1
    gram = np.empty((start.size, n, n))
    for i, (a, la) in enumerate(columns):
        for j, (b, lb) in enumerate(columns[i:], start=i):
            x, z = signals[a], signals[b]
            prod = x[order - la : x.size - la] * z[order - lb : z.size - lb]
            prefix = np.concatenate([[0.0], np.cumsum(prod)])
            gram[:, i, j] = gram[:, j, i] = prefix[start + length - order] - prefix[start]
    gram[:, -1, :] = gram[:, :, -1] = length - order
    np.linalg.inv(gram + np.eye(n))
    companion = np.zeros((start.size, order, order))
    companion[:, 0, :] = gram[:, 0, 1 : order + 1]
    companion[:, np.arange(1, order), np.arange(order - 1)] = 1.0
    np.linalg.eigvals(companion)


def _spectral_floor(p, spectral) -> None:
    """The unique segment FFTs of the band, and three batched solves of 4x4 normal equations."""
    from numpy.lib.stride_tricks import sliding_window_view

    s, w = p.settings, p.windows
    nperseg = 2 * w.length // (s.welch_segments + 1)
    step = nperseg // 2
    nfft = int(2 ** np.ceil(np.log2(spectral.ZERO_PAD * nperseg)))
    n_seg = (w.length - nperseg) // step + 1
    starts = np.unique(w.start_index[w.covered][:, None] + step * np.arange(n_seg)[None, :])
    for x in (np.nan_to_num(p.u), np.nan_to_num(p.y)):
        np.fft.rfft(sliding_window_view(x, nperseg)[starts], n=nfft, axis=1)
    gram = np.tile(np.eye(4), (int(w.covered.sum()), 1, 1))
    for _ in range(spectral.SK_ITERATIONS + 1):
        np.linalg.inv(gram)


def cdr_floor(path: Path) -> int:
    """Decompress and CRC every chunk, take each fixed-length record's fields by one reshape.

    The CRC is the reader's (`_checked_chunks`).
    """
    total = 0
    with path.open("rb") as f:
        for _, data in _checked_chunks(f):
            buf = np.frombuffer(data, np.uint8)
            step = 9 + int.from_bytes(data[1:9], "little")
            records = buf[: buf.size // step * step].reshape(-1, step)
            channel = records[:, 9:11].copy().view("<u2")[:, 0]
            times = records[:, 15:23].copy().view("<u8")[:, 0]
            values = records[:, step - 8 :].copy().view("<f8")[:, 0]
            for cid in np.flatnonzero(np.bincount(channel)):
                mine = channel == cid
                total += times[mine].size + values[mine].size
    return total


SECTIONS = {
    "json": bench_json,
    "selective": bench_selective,
    "startup": bench_startup,
    "threads": bench_threads,
    "pipeline": bench_pipeline,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only", default=",".join(SECTIONS))
    parser.add_argument("--keep", type=Path, help="Folder to keep (and reuse) the logs in.")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for name in args.only.split(","):
            SECTIONS[name](folder, args.minutes, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
