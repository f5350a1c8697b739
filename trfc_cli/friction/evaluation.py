"""Friction estimates against a reference: segments, convergence after a step, steady RMSE.

Used for the per-segment summary of `trfc analyze` (when the log has mu_ref) and by the
accuracy benchmark.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

CONVERGED_WITHIN = 0.1
"""An estimate has converged once it stays within this of the new μ (the issue's rule)."""


@dataclass(frozen=True)
class Segment:
    """A stretch of constant reference friction."""

    start_s: float
    """First estimate time in it [s]."""
    end_s: float
    """Last estimate time in it [s]."""
    mu: float
    """Reference friction [1]."""


def segments(time_s: FloatArray, mu_ref: FloatArray) -> list[Segment]:
    """Runs of constant `mu_ref` (NaN reference: no segment)."""
    out: list[Segment] = []
    finite = np.isfinite(mu_ref)
    k = 0
    n = time_s.size
    while k < n:
        if not finite[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and finite[j + 1] and mu_ref[j + 1] == mu_ref[k]:
            j += 1
        out.append(Segment(float(time_s[k]), float(time_s[j]), float(mu_ref[k])))
        k = j + 1
    return out


def convergence_time(
    time_s: FloatArray, estimate: FloatArray, segment: Segment, *, within: float = CONVERGED_WITHIN
) -> float:
    """Seconds from the segment's start until `estimate` stays within `within` of its μ.

    Missing estimates do not count as off; an estimate that is off near the segment's end,
    or never valid, gives NaN (not converged).
    """
    inside = (time_s >= segment.start_s) & (time_s <= segment.end_s)
    t, e = time_s[inside], estimate[inside]
    valid = np.isfinite(e)
    if not valid.any():
        return math.nan
    off = valid & (np.abs(e - segment.mu) > within)
    if not off.any():
        return float(t[valid][0] - segment.start_s)
    last_off = float(t[off][-1])
    after = valid & (t > last_off)
    if not after.any():
        return math.nan
    return float(t[after][0] - segment.start_s)


def steady_stats(
    time_s: FloatArray, estimate: FloatArray, segment: Segment, *, settle_s: float
) -> dict[str, float | None]:
    """Mean, std, RMSE against μ, and valid share, after `settle_s` into the segment."""
    keep = (time_s >= segment.start_s + settle_s) & (time_s <= segment.end_s)
    values = estimate[keep]
    valid = values[np.isfinite(values)]
    if valid.size == 0:
        return {"mean": None, "std": None, "rmse": None, "valid_fraction": 0.0}
    return {
        "mean": float(valid.mean()),
        "std": float(valid.std()),
        "rmse": float(np.sqrt(np.mean((valid - segment.mu) ** 2))),
        "valid_fraction": float(valid.size / max(values.size, 1)),
    }


def after_changes(time_s: FloatArray, mu_ref: FloatArray, *, reach_s: float) -> NDArray[np.bool_]:
    """Rows whose estimate's data reach back past a change of `mu_ref` [bool per row].

    An estimate at t uses the data of (t - `reach_s`, t] (a window and the prefilter's memory
    before it): where the reference changed inside that span the estimate mixes two roads
    by construction, the step's transition, which `convergence_time` measures; counting it
    as a confidently wrong estimate as well would count the step twice.
    """
    changed = np.flatnonzero(np.diff(mu_ref) != 0) + 1  # first row of each new value
    out = np.zeros(time_s.size, dtype=bool)
    for k in changed.tolist():
        if not (math.isfinite(mu_ref[k]) and math.isfinite(mu_ref[k - 1])):
            continue
        # the change lies somewhere up to the first row of the new value: rows until that
        # row plus the reach may mix the two
        out |= (time_s >= time_s[k]) & (time_s < time_s[k] + reach_s)
    return out
