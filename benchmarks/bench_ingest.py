"""Ingestion speed: a ROS 2 MCAP of >= 1,000,000 single-sample messages into canonical signals.

Layout as recorded on a vehicle: four topics, one std_msgs/msg/Float64 per sample, zstd
chunks. Baseline, in the same run on the same file: the mcap library's own
`iter_decoded_messages` loop with the mcap_ros2 decoder, collecting per-topic arrays.
Target: >= 10x faster than the baseline, peak memory <= 3x the decoded arrays.

    python benchmarks/bench_ingest.py [--messages N] [--repeats K]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
from trfc.parsers.mcap_reader import read_mcap

TOPICS = (
    "/eps/steer_current",
    "/eps/steer_speed",
    "/wheel_fl/wheel_current",
    "/wheel_fl/wheel_speed",
)


def write_log(path: Path, n_messages: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Interleaved topics at 1 kHz each, values random; returns the values per topic."""
    rng = np.random.default_rng(seed)
    per_topic = n_messages // len(TOPICS)
    values = {t: rng.standard_normal(per_topic) for t in TOPICS}
    with path.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="trfc benchmark")
        schema = writer.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n")
        channels = [writer.register_channel(t, "cdr", schema) for t in TOPICS]
        header = b"\x00\x01\x00\x00"
        payloads = {t: values[t].astype("<f8").tobytes() for t in TOPICS}
        t0 = 1_767_225_600 * 10**9
        for k in range(per_topic):
            for i, topic in enumerate(TOPICS):
                t = t0 + k * 1_000_000 + i * 1000
                data = header + payloads[topic][8 * k : 8 * k + 8]
                writer.add_message(channels[i], log_time=t, data=data, publish_time=t, sequence=k)
        writer.finish()
    return values


def baseline(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    times: dict[str, list[int]] = {t: [] for t in TOPICS}
    data: dict[str, list[float]] = {t: [] for t in TOPICS}
    with path.open("rb") as f:
        for _, channel, message, decoded in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            times[channel.topic].append(message.log_time)
            data[channel.topic].append(decoded.data)
    return {t: (np.array(times[t]), np.array(data[t])) for t in TOPICS}


def ours(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    log = read_mcap(path)
    return {
        t: (log.signals[t.rsplit("/", 1)[-1]].time_s, log.signals[t.rsplit("/", 1)[-1]].values)
        for t in TOPICS
    }


def timed(fn, path: Path, repeats: int) -> tuple[float, object]:
    durations, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn(path)
        durations.append(time.perf_counter() - start)
    return statistics.median(durations), result


def peak_memory(fn, path: Path) -> int:
    tracemalloc.start()
    fn(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline-repeats", type=int, default=3)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ingest.mcap"
        start = time.perf_counter()
        truth = write_log(path, args.messages)
        n = sum(v.size for v in truth.values())
        print(
            f"wrote {n} messages ({path.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - start:.1f} s"
        )
        t_base, ref = timed(baseline, path, args.baseline_repeats)
        t_ours, got = timed(ours, path, args.repeats)
        for topic in TOPICS:
            np.testing.assert_array_equal(got[topic][1], ref[topic][1])
            np.testing.assert_array_equal(got[topic][1], truth[topic])
        decoded_bytes = n * 16  # one float64 time and one float64 value per message
        peak = peak_memory(ours, path)
    ratio = t_base / t_ours
    memory_ratio = peak / decoded_bytes
    print()
    print("| reader | median time [s] | messages/s | speed-up |")
    print("|---|---|---|---|")
    print(
        f"| mcap iter_decoded_messages (baseline, {args.baseline_repeats} runs) | {t_base:.2f} | {n / t_base:,.0f} | 1.0x |"
    )
    print(
        f"| trfc read_mcap ({args.repeats} runs) | {t_ours:.3f} | {n / t_ours:,.0f} | {ratio:.1f}x |"
    )
    print()
    print(
        f"peak memory of read_mcap: {peak / 1e6:.1f} MB = {memory_ratio:.2f}x the decoded arrays ({decoded_bytes / 1e6:.1f} MB)"
    )
    ok = ratio >= 10 and memory_ratio <= 3
    print(f"targets (>= 10x faster, <= 3x memory): {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
