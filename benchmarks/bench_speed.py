"""Speed at fleet scale (issue 16): each target against its floor or baseline, in the same run.

    python -m benchmarks.bench_speed [--minutes M] [--repeats K] [--only json,selective,...]

1. JSON MCAP reading: trfc's bulk path against the generic per-message path it replaced
   (json.loads and a field lookup per message, records walked one by one: the code before
   issue 16, switched back on by monkeypatching) and against a floor: decompress, CRC, the
   message offsets from the message index records (numpy), and one msgspec call per
   channel and chunk on the payloads joined into one JSON array.
2. Selective reading of a bag with a large unmapped camera topic against the same drive
   without it, and against the selective floor (summary, chunk indexes, only the chunks that
   hold mapped channels, decompressed).
3. Start-up: `trfc --help` and `trfc analyze` of a 60 s log, as subprocesses.
4. BLAS threads and the thread pool: identify() with BLAS threads limited and the
   subsystems and methods in parallel, against one thread and default BLAS threads.

The machine is shared: each section prints the load average it ran under; the times are
medians, and only the ratios measured in the same run mean much.
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
import zlib
from collections.abc import Callable
from pathlib import Path

import msgspec
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk
from trfc.parsers import mcap_decode, mcap_records
from trfc.parsers.mcap_reader import read_mcap
from trfc.simulation.writers import write_drive

from benchmarks.common import hour_like_drive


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


def generic_read(path: Path):
    """read_mcap as before issue 16: json.loads per message, records walked one by one."""
    saved = (mcap_decode.json_columns_in, mcap_decode.json_columns, mcap_records._GUESS_AFTER)
    mcap_decode.json_columns_in = lambda *_: None
    mcap_decode.json_columns = lambda *_: None
    mcap_records._GUESS_AFTER = -1
    try:
        return read_mcap(path)
    finally:
        mcap_decode.json_columns_in, mcap_decode.json_columns, mcap_records._GUESS_AFTER = saved


def json_floor(path: Path) -> dict[int, np.ndarray]:
    """The least work a JSON reader can do: decompress, CRC, index offsets, one decode per batch."""
    field = msgspec.defstruct("Float64", [("data", float)])
    decode = msgspec.json.Decoder(list[field]).decode
    out: dict[int, list[np.ndarray]] = {}
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
        for index in summary.chunk_indexes:
            f.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(io.BytesIO(f.read(index.chunk_length - 9))))
            data = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size
            )
            assert zlib.crc32(data) == chunk.uncompressed_crc
            first = min(index.message_index_offsets.values())
            f.seek(first)
            raw = f.read(index.message_index_length)
            for cid, at in index.message_index_offsets.items():
                start = at - first  # record: opcode, length, channel_id u16, u32 bytes, pairs
                pairs = int.from_bytes(raw[start + 11 : start + 15], "little") // 16
                offsets = np.frombuffer(raw, "<u8", 2 * pairs, start + 15)[1::2].astype(np.int64)
                buf = np.frombuffer(data, np.uint8)
                lengths = mcap_records.gather(buf, offsets + 1, "<u8").astype(np.int64) - 22
                starts = offsets + mcap_records.MESSAGE_DATA
                text = b"[" + b",".join([data[s : s + n] for s, n in zip(starts.tolist(), lengths.tolist(), strict=True)]) + b"]"
                out.setdefault(cid, []).append(np.array([m.data for m in decode(text)]))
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
    print(f"{n} messages, {path.stat().st_size / 1e6:.0f} MB; values identical to the generic path; {load()}\n")
    t = medians(
        {"generic": lambda: generic_read(path), "ours": lambda: read_mcap(path), "floor": lambda: json_floor(path)},
        repeats,
    )
    print("| reader | median [s] | messages/s | ours / it |")
    print("|---|---|---|---|")
    for name, label in (("generic", "generic path (before)"), ("ours", "trfc read_mcap"), ("floor", "floor")):
        print(f"| {label} | {t[name]:.2f} | {n / t[name]:,.0f} | {t['ours'] / t[name]:.2f} |")
    speedup, to_floor = t["generic"] / t["ours"], t["ours"] / t["floor"]
    ok = speedup >= 5 and to_floor <= 1.5
    print(f"\nspeed-up {speedup:.1f}x (target >= 5x), {to_floor:.2f}x the floor (target <= 1.5x): {'met' if ok else 'NOT met'}\n")


SECTIONS = {"json": bench_json}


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
