"""Timestamps a reader cannot trust: far-off stamps dropped with a warning, not believed.

One corrupt stamp (a flipped byte in a log time, a row typed by hand) can put a sample days
away from all others. Believed, it stretches the log's span a million times: the analysis
clock then allocates gigabytes for a 20 s drive. A sample whose stamp is far from its
neighbours while they agree with each other is such a stamp; so is a short run of them at
either end of the log. They are dropped, and the reader says which and where.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

OUTLIER_PERIODS = 1000.0
"""A step of more than this many median sample periods ..."""
OUTLIER_MIN_S = 60.0
"""... and more than this many seconds separates a stamp from the rest [s]."""
OUTLIER_RUN = 3
"""At most this many samples in a row (and under a tenth of all) count as far-off stamps."""


@dataclass(frozen=True)
class FarStamps:
    """Samples stamped far from the rest of their signal."""

    keep: BoolArray
    """True for the samples to keep."""
    warning: str | None
    """What was dropped, or None when nothing was."""


def far_stamps(time_s: FloatArray, *, what: str) -> FarStamps:
    """Find isolated far-off stamps in `time_s` (in file or arrival order) [s].

    The log is split where consecutive stamps are more than `OUTLIER_PERIODS` median periods
    and `OUTLIER_MIN_S` apart. A short piece (`OUTLIER_RUN`) at either end, or one in the
    middle whose neighbours are close to each other, is a far-off stamp. A real pause in a
    recording leaves long pieces on both sides, so it is kept.
    `what` names the signal in the warning (e.g. ``drive.csv: time column 'time'``).
    """
    t = np.asarray(time_s, dtype=np.float64)
    n = t.size
    keep = np.ones(n, dtype=bool)
    if n < 3:  # noqa: PLR2004 - nothing to compare a stamp with
        return FarStamps(keep, None)
    steps = np.abs(np.diff(t))
    if bool(steps.max() <= OUTLIER_MIN_S):  # no step can pass the limit: no median needed
        return FarStamps(keep, None)
    limit = max(OUTLIER_PERIODS * float(np.median(steps)), OUTLIER_MIN_S)
    cuts = np.flatnonzero(~(steps <= limit)) + 1  # NaN steps cut too
    if cuts.size == 0:
        return FarStamps(keep, None)
    bounds = np.r_[0, cuts, n]
    small = max(1, min(OUTLIER_RUN, (n - 1) // 10))
    for k in range(bounds.size - 1):
        lo, hi = int(bounds[k]), int(bounds[k + 1])
        if hi - lo > small:
            continue
        at_end = lo == 0 or hi == n
        bridged = not at_end and abs(t[hi] - t[lo - 1]) <= limit
        if at_end or bridged:
            keep[lo:hi] = False
    if keep.all() or not keep.any():
        return FarStamps(np.ones(n, dtype=bool), None)
    dropped = t[~keep]
    rest = t[keep]
    shown = ", ".join(f"{v:.6g} s" for v in dropped[:3]) + (", ..." if dropped.size > 3 else "")  # noqa: PLR2004
    warning = (
        f"{what}: dropped {dropped.size} sample(s) stamped far from the rest ({shown}; the "
        f"others lie between {float(np.min(rest)):.6g} and {float(np.max(rest)):.6g} s)"
    )
    return FarStamps(keep, warning)
