"""Lateral against longitudinal μ: refuse to fuse two estimates that contradict each other.

Both subsystems measure the same road. When their μ differ by more than their combined
uncertainties, persistently, at least one of them is wrong: a calibration from another
vehicle (lateral 0.80, longitudinal 1.15 on one log, issue 12), a wrong channel, a tire
outside its linear range. Which one cannot be told from the log, so neither estimate is
hidden: each stays in its own column. The fused value is what claims to be the road's μ, and
a weighted mean of two contradicting numbers is a third wrong one; it is refused (NaN, and
``fusion`` says ``subsystems_disagree``) where they disagree, and a warning gives the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.identification.rolling import trailing_median

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

DISAGREE_MODE = "subsystems_disagree"
"""The ``fusion`` value of an estimate refused because the subsystems disagree."""
DISAGREE_SIGMAS = 3.0
"""|μy - μx| over their combined standard uncertainty beyond which they disagree. Measured
(both presets, μ 0.2, 0.8 and a step, 10-30 % noise): the running median of this ratio stays
below 1.7 on consistent logs, and reaches 6.7-11 for a longitudinal calibration 30 % off at
μ 0.8 (0.80 against 1.14)."""


@dataclass(frozen=True)
class Disagreement:
    """Where lateral and longitudinal μ disagree."""

    mask: BoolArray
    """True at the estimate times where they disagree."""
    warning: str | None
    """What was found, or None."""


def disagreement(
    mu_y: FloatArray,
    std_y: FloatArray,
    mu_x: FloatArray,
    std_x: FloatArray,
    *,
    comparable: BoolArray,
    window: int,
    floor_mu: float,
) -> Disagreement:
    """Estimate times where the running median of (μy - μx) / σ exceeds `DISAGREE_SIGMAS`.

    σ² = σy² + σx² + 2 floor² (each estimate's own uncertainty plus the calibration floor the
    fusion adds). The median runs over the last `window` estimates where both exist and are
    `comparable` (not right after a friction step, where the slow lateral estimate is stale
    by design), and needs half of them: a persistent disagreement, not a spike, is flagged.
    """
    both = np.isfinite(mu_y) & np.isfinite(mu_x) & comparable
    var = np.nan_to_num(std_y, nan=0.0) ** 2 + np.nan_to_num(std_x, nan=0.0) ** 2
    z = np.where(both, (mu_y - mu_x) / np.sqrt(var + 2 * floor_mu**2), np.nan)
    window = max(int(window), 1)
    running = trailing_median(z, window, min_periods=max(window // 2, 1))
    mask = both & (np.abs(running) > DISAGREE_SIGMAS)
    if not mask.any():
        return Disagreement(mask, None)
    share = int(np.count_nonzero(mask)) / max(int(np.count_nonzero(both)), 1)
    warning = (
        f"lateral and longitudinal μ disagree beyond their uncertainties at {share:.0%} of the "
        f"times both exist (median there: lateral {np.median(mu_y[mask]):.2f}, longitudinal "
        f"{np.median(mu_x[mask]):.2f}): a calibration from another vehicle, or a wrong "
        f"channel? The fused μ is left empty there (fusion = {DISAGREE_MODE})"
    )
    return Disagreement(mask, warning)
