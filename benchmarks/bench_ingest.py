"""Ingestion speed: a ROS 2 MCAP of >= 1,000,000 single-sample messages into canonical signals.

Layout as recorded on a vehicle: four topics, one std_msgs/msg/Float64 per sample, zstd
chunks. Baseline, in the same run on the same file: the mcap library's own
`iter_decoded_messages` loop with the mcap_ros2 decoder, collecting per-topic arrays.
Target: >= 10x faster than the baseline, peak memory <= 3x the decoded arrays.

CAN (issue #14): a candump -L log (or, with --can-format, BLF, ASC, TRC written by python-can
from it) of >= 1,000,000 frames (four messages, one unknown identifier) decoded into four
mapped signals by `read_can`, against a loop of python-can's `LogReader` and cantools'
`decode_message` in the same run; target >= 10x for candump and BLF (read in bulk). MDF4: the same
mapped channel read from a small file and from one with many unmapped groups; the time
ratio should stay near 1 (time follows the mapped data, not the file).

    python benchmarks/bench_ingest.py [--messages N] [--repeats K] [--part mcap|can|mdf|all]
        [--can-frames N] [--can-format .log|.blf|.asc|.trc]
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


CAN_DBC = """VERSION ""
BS_:
BU_:
BO_ 257 EPS_CURRENT: 8 Vector__XXX
 SG_ MotorCurrent : 0|16@1- (0.0005,0) [-16|16] "A" Vector__XXX
BO_ 258 EPS_COLUMN: 8 Vector__XXX
 SG_ ColumnSpeed : 7|16@0- (0.02,0) [-655|655] "deg/s" Vector__XXX
BO_ 2566852609 WHEEL_MOTOR: 8 Vector__XXX
 SG_ WheelCurrent : 0|16@1- (0.01,0) [-327|327] "A" Vector__XXX
 SG_ WheelRpm : 32|16@1+ (0.01,0) [0|655] "rpm" Vector__XXX
"""
CAN_MAP = """[channels]
steer_current = { message = "EPS_CURRENT", signal = "MotorCurrent" }
steer_speed = { message = "EPS_COLUMN", signal = "ColumnSpeed" }
wheel_current = { message = "WHEEL_MOTOR", signal = "WheelCurrent" }
wheel_speed = { message = "WHEEL_MOTOR", signal = "WheelRpm" }
"""
CAN_IDS = ("101", "102", "18FF1001", "7F0")


def write_candump(path: Path, n_frames: int, seed: int = 0) -> None:
    """Frames cycling over four identifiers (the last unknown to the DBC), random bytes."""
    rng = np.random.default_rng(seed)
    data = rng.integers(0, 256, (n_frames, 8), dtype=np.uint8)
    payload = [row.hex().upper() for row in map(bytes, data)]
    times = 1_700_000_000.0 + np.arange(n_frames) * 250e-6
    with path.open("w") as f:
        f.writelines(
            f"({t:.6f}) can0 {CAN_IDS[k % 4]}#{p}\n"
            for k, (t, p) in enumerate(zip(times.tolist(), payload, strict=True))
        )


def can_baseline(path: Path, dbc_path: Path) -> dict[str, list[float]]:
    import can
    import cantools

    db = cantools.database.load_file(dbc_path)
    wanted = {
        257: ("MotorCurrent",),
        258: ("ColumnSpeed",),
        0x18FF1001: ("WheelCurrent", "WheelRpm"),
    }
    out: dict[str, list[float]] = {s: [] for sigs in wanted.values() for s in sigs}
    times: dict[str, list[float]] = {s: [] for s in out}
    with can.LogReader(path) as reader:
        for msg in reader:
            names = wanted.get(msg.arbitration_id)
            if names is None:
                continue
            decoded = db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
            for name in names:
                out[name].append(decoded[name])
                times[name].append(msg.timestamp)
    return out


def convert(log: Path, suffix: str) -> Path:
    """The candump log rewritten with python-can's writer for `suffix` (.blf, .asc, .trc)."""
    import can

    out = log.with_suffix(suffix)
    with can.LogReader(log) as reader, can.Logger(out) as writer:
        for msg in reader:
            writer.on_message_received(msg)
    return out


def bench_can(n_frames: int, repeats: int, fmt: str = ".log") -> bool:
    from trfc.parsers.can_reader import read_can
    from trfc.parsers.channels import load_channel_map

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        log, dbc = folder / "drive.log", folder / "vehicle.dbc"
        dbc.write_text(CAN_DBC)
        (folder / "map.toml").write_text(CAN_MAP)
        channel_map = load_channel_map(folder / "map.toml")
        start = time.perf_counter()
        write_candump(log, n_frames)
        if fmt != ".log":
            log = convert(log, fmt)
        print(
            f"wrote {n_frames} {fmt} frames ({log.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - start:.1f} s"
        )
        t_base, ref = timed(lambda p: can_baseline(p, dbc), log, 1)
        t_ours, got = timed(
            lambda p: read_can(p, channel_map=channel_map, dbc=(dbc,)), log, repeats
        )
        np.testing.assert_allclose(
            got.signals["steer_current"].values, ref["MotorCurrent"], rtol=1e-12
        )
        np.testing.assert_allclose(
            got.signals["wheel_speed"].values,
            np.array(ref["WheelRpm"]) * 2 * np.pi / 60,
            rtol=1e-12,
        )
    ratio = t_base / t_ours
    print()
    print(f"| CAN decoding ({fmt}, 4 mapped signals) | median time [s] | frames/s | speed-up |")
    print("|---|---|---|---|")
    print(
        f"| python-can LogReader + cantools decode_message (baseline, 1 run) | {t_base:.2f} | {n_frames / t_base:,.0f} | 1.0x |"
    )
    print(
        f"| trfc read_can ({repeats} runs) | {t_ours:.3f} | {n_frames / t_ours:,.0f} | {ratio:.1f}x |"
    )
    if fmt in {".asc", ".trc"}:  # python-can reads these frame by frame in both runs: no target
        print("(python-can's reader in both: the decoding alone is vectorised)")
        return True
    print(f"target (>= 10x faster): {'met' if ratio >= 10 else 'NOT met'}")
    return ratio >= 10


def write_mf4(path: Path, extra_groups: int, samples: int) -> None:
    from asammdf import MDF, Signal

    rng = np.random.default_rng(1)
    t = np.arange(10_000) * 1e-3
    with MDF(version="4.10") as mdf:
        mdf.append(
            [Signal(rng.standard_normal(t.size), t, name="EPS_Iq", unit="A")], acq_name="EPS"
        )
        tt = np.arange(samples) * 1e-4
        for g in range(extra_groups):
            mdf.append(
                [
                    Signal(rng.standard_normal(samples), tt, name=f"unmapped_{g}_{c}", unit="V")
                    for c in range(10)
                ],
                acq_name=f"group{g}",
            )
        mdf.save(path, overwrite=True)


def bench_mdf(repeats: int) -> bool:
    from trfc.parsers.channels import load_channel_map
    from trfc.parsers.mdf_reader import read_mdf

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "map.toml").write_text('[channels]\nsteer_current = { channel = "EPS_Iq" }\n')
        channel_map = load_channel_map(folder / "map.toml")
        small, big = folder / "small.mf4", folder / "big.mf4"
        write_mf4(small, 0, 0)
        write_mf4(big, 40, 200_000)
        t_small, _ = timed(lambda p: read_mdf(p, channel_map=channel_map), small, repeats)
        t_big, got = timed(lambda p: read_mdf(p, channel_map=channel_map), big, repeats)
        assert got.signals["steer_current"].values.size == 10_000
        sizes = small.stat().st_size / 1e6, big.stat().st_size / 1e6
    ratio = t_big / t_small
    print()
    print("| MDF4: one mapped channel of 10,000 samples | file [MB] | median time [s] |")
    print("|---|---|---|")
    print(f"| small file (1 group) | {sizes[0]:.2f} | {t_small:.4f} |")
    print(
        f"| big file (+40 unmapped groups x 10 channels x 200,000 samples) | {sizes[1]:.0f} | {t_big:.4f} |"
    )
    print(
        f"time ratio big/small: {ratio:.2f} for a file {sizes[1] / sizes[0]:.0f}x larger (target: time follows the mapped data, ratio well below the size ratio)"
    )
    return ratio < 0.1 * sizes[1] / sizes[0]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline-repeats", type=int, default=3)
    parser.add_argument("--can-frames", type=int, default=1_000_000)
    parser.add_argument("--part", choices=["mcap", "can", "mdf", "all"], default="all")
    parser.add_argument("--can-format", choices=[".log", ".blf", ".asc", ".trc"], default=".log")
    args = parser.parse_args(argv)
    ok = True
    if args.part in {"can", "all"}:
        ok = bench_can(args.can_frames, args.repeats, args.can_format) and ok
    if args.part in {"mdf", "all"}:
        ok = bench_mdf(args.repeats) and ok
    if args.part in {"mcap", "all"}:
        ok = bench_mcap(args) and ok
    return 0 if ok else 1


def bench_mcap(args: argparse.Namespace) -> bool:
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
    return ok


if __name__ == "__main__":
    sys.exit(main())
