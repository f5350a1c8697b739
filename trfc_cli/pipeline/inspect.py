"""Text summary of a log for `trfc inspect`: sources, rates, gaps, canonical signals found."""

from __future__ import annotations

import math
from datetime import UTC, datetime

from trfc.parsers.series import GAP_PERIODS, LogData, SourceStats
from trfc.parsers.signals import CANONICAL_SIGNALS

WORDS = {
    "mcap": ("topics", "messages"),
    "csv": ("columns", "values"),
    "mdf": ("groups", "records"),
    "can": ("messages", "frames"),
}
"""What a format's sources and their samples are called."""
BURST_SPAN_S = 1e-3
"""A source whose samples all lie within this span [s] is a burst: it has no rate."""
BURSTY = 10.0
"""Samples come in bursts when the mean interval is this many times the median one."""


def rate_text(stats: SourceStats) -> str:
    """The rate column [Hz]: median-interval rate, ``burst``, or ``~mean*`` for bursty sources."""
    if stats.count < 2 or not math.isfinite(stats.rate_hz):  # noqa: PLR2004
        return "-"
    span = stats.end_s - stats.start_s
    if span < BURST_SPAN_S:
        return "burst"
    mean_rate = (stats.count - 1) / span
    if stats.rate_hz > BURSTY * mean_rate:
        return f"~{mean_rate:.1f}*"
    return f"{stats.rate_hz:.1f}"


def inspect_lines(data: LogData) -> list[str]:
    """Lines describing `data`, for a terminal."""
    what, unit = WORDS.get(data.format, ("sources", "samples"))
    count = sum(s.count for s in data.sources)
    start = ""
    if data.start_time_ns:
        try:
            stamp = datetime.fromtimestamp(data.start_time_ns / 1e9, tz=UTC)
            start = f" from {stamp.isoformat(timespec='milliseconds').replace('+00:00', 'Z')}"
        except (ValueError, OverflowError, OSError):  # beyond the calendar: say the number
            start = f" from {data.start_time_ns} ns (not a calendar date)"
    lines = [
        (
            f"{data.name}: {data.format.upper()}, {data.duration_s:.3f} s{start}, "
            f"{len(data.sources)} {what}, {count} {unit}"
        ),
    ]
    name_w = max([len(what) - 1, *(len(s.name) for s in data.sources)])
    kind_w = max([4, *(len(s.kind) for s in data.sources)])
    lines.append(
        f"  {what[:-1]:<{name_w}}  {'type':<{kind_w}}  {unit:>9}  {'rate [Hz]':>9}  "
        f"{'span [s]':>15}  gaps (> {GAP_PERIODS:g} periods, longest interval [s])"
    )
    bursty = False
    not_read = set(data.partial_read.skipped_topics) if data.partial_read else set()
    for s in data.sources:
        rate = f"{rate_text(s):>9}"
        bursty = bursty or rate.endswith("*")
        span = f"{s.start_s:7.3f}-{s.end_s:<7.3f}" if s.count else f"{'-':>15}"
        gaps = _gaps_text(s, rate=rate.strip(), read=s.name not in not_read)
        lines.append(
            f"  {s.name:<{name_w}}  {s.kind:<{kind_w}}  {s.count:>9}  {rate}  {span}  {gaps}"
        )
        lines.extend(_fields(s.fields, indent=4 + name_w))
    if bursty:
        lines.append(
            "  * in bursts (median interval far below the mean): the rate is count / span; "
            "'burst': all within 1 ms"
        )
    lines.append("canonical signals:")
    for name, canon in CANONICAL_SIGNALS.items():
        sig = data.signals.get(name)
        unit_text = f"[{canon.unit}]"
        if sig is None:
            lines.append(f"  {name:<14} {unit_text:<8} not found ({canon.needed_for})")
        else:
            lines.append(f"  {name:<14} {unit_text:<8} ← {sig.source}  ({sig.values.size} samples)")
    return lines


def _gaps_text(stats: SourceStats, *, rate: str, read: bool) -> str:
    """The gaps column: count and longest interval, or why there are none to give.

    A topic whose chunks were skipped (a bag read in part) has counts from the bag's summary
    but no timestamps, so no intervals: ``not read``.
    """
    if not read:
        return "not read"
    if stats.count < 2 or rate == "burst" or not math.isfinite(stats.longest_gap_s):  # noqa: PLR2004
        return "-"
    return f"{stats.gaps} ({stats.longest_gap_s:.4f})"


def _fields(fields: tuple[str, ...], *, indent: int, width: int = 100) -> list[str]:
    """The signals of a message or group, wrapped."""
    lines, line = [], ""
    for f in fields:
        if line and len(line) + len(f) + 2 > width - indent:
            lines.append(" " * indent + line + ",")
            line = ""
        line = f"{line}, {f}" if line else f
    if line:
        lines.append(" " * indent + line)
    return lines
