"""Text summary of a log for `trfc inspect`: sources, rates, gaps, canonical signals found."""

from __future__ import annotations

import math
from datetime import UTC, datetime

from trfc.parsers.series import GAP_PERIODS, LogData
from trfc.parsers.signals import CANONICAL_SIGNALS


def inspect_lines(data: LogData) -> list[str]:
    """Lines describing `data`, for a terminal."""
    what = "topics" if data.format == "mcap" else "columns"
    count = sum(s.count for s in data.sources)
    start = ""
    if data.start_time_ns:
        stamp = datetime.fromtimestamp(data.start_time_ns / 1e9, tz=UTC)
        start = f" from {stamp.isoformat(timespec='milliseconds').replace('+00:00', 'Z')}"
    unit = "messages" if data.format == "mcap" else "values"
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
    for s in data.sources:
        rate = f"{s.rate_hz:9.1f}" if math.isfinite(s.rate_hz) else f"{'-':>9}"
        span = f"{s.start_s:7.3f}-{s.end_s:<7.3f}" if s.count else f"{'-':>15}"
        gaps = f"{s.gaps} ({s.longest_gap_s:.4f})" if s.count > 1 else "-"
        lines.append(
            f"  {s.name:<{name_w}}  {s.kind:<{kind_w}}  {s.count:>9}  {rate}  {span}  {gaps}"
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
