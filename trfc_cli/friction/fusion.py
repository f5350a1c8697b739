"""Fusing the slow, robust lateral μ with the fast, noisy longitudinal μ.

`complementary` is the paper's eq. 26, μ = μx + LowPass_τ0(μy - μx), discretised exactly for
the estimate clock (α = e^(-h/τ0), zero-order hold). After a friction step its low-passed
difference keeps pulling the result back toward the stale lateral estimate until that one's
window has passed the step, so it converges no faster than the steering window.

`adaptive` weighs the two by their uncertainties and watches the fast estimate for a step:
when μx moves by more than `step_mu` against its own recent past and stays there, the
lateral estimate is known to be stale, and μx alone is used until it is fresh again: one
steering window after the step, or `restart_s` when the lateral fit restarts from the step
(`friction.restart_lateral`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.defaults import DEFAULT_FUSION, LATERAL_RESTART_S, TAU0_S
from trfc.identification.rolling import forward_filled, shifted, trailing_median

FloatArray = NDArray[np.float64]

MODES = ("none", "both", "lateral_only", "longitudinal_only", "after_step")
"""What each fused value was made of (column ``fusion``)."""


@dataclass(frozen=True)
class FusionSettings:
    """How μx and μy are fused."""

    method: str = DEFAULT_FUSION
    """``adaptive`` (uncertainty-weighted, step-aware) or ``paper`` (eq. 26)."""
    tau0_s: float = TAU0_S
    """Time constant of eq. 26's complementary filters [s] (the paper's 0.5 s)."""
    floor_mu: float = 0.02
    """Uncertainty floor added to each estimate's, for calibration error [1]."""
    step_mu: float = 0.1
    """A move of the fast estimate this large is a friction step [1]."""
    step_samples: int = 3
    """Estimates in a row that must show the move (against noise spikes)."""
    step_noise_factor: float = 4.0
    """A move must also exceed this many robust standard deviations of μx's recent scatter
    (noisy wheel estimates, e.g. on a rough road, raise the bar instead of raising steps)."""
    step_noise_samples: int = 40
    """Estimates over which that scatter is measured (2 s at the 0.05 s hop)."""
    step_reference_samples: int = 10
    """Estimates before a candidate move whose median is the level it moved from (0.5 s at
    the 0.05 s hop): a reference of only `step_samples` estimates is itself moved by a short
    transient of μx (a bump where an acceleration starts, two low estimates), and the
    return from it then looks like a step."""
    restart_s: float = LATERAL_RESTART_S
    """After a detected step the lateral fit restarts from it, once this much data is in [s]
    (0 turns the restart off: windows then straddle the step until they have passed it)."""


@dataclass(frozen=True)
class Step:
    """A friction step found in the fast estimate."""

    onset: int
    """Index of the first estimate that shows the move."""
    known: int
    """Index of the estimate at which the move is confirmed: nothing before it may use it."""


@dataclass(frozen=True)
class Fused:
    """Fused μ per estimate time."""

    mu: FloatArray
    """Fused friction coefficient [1]."""
    std: FloatArray
    """Its standard uncertainty [1]."""
    mode: list[str]
    """What it was made of, one of `MODES`."""
    steps: list[Step]
    """Friction steps for which the lateral estimate was set aside."""


def complementary(
    mu_y: FloatArray, mu_x: FloatArray, *, hop_s: float, tau0_s: float
) -> tuple[FloatArray, list[str]]:
    """Eq. 26, μ = μx + LP(μy - μx), exact for a first-order low-pass at hop `hop_s`.

    Where only one estimate exists it is passed on (and the filter state held); the
    low-pass starts from the first difference, so the output starts at μy.
    """
    alpha = math.exp(-hop_s / tau0_s)
    n = mu_x.size
    out = np.full(n, np.nan)
    mode = ["none"] * n
    state = math.nan
    for k in range(n):
        x, y = mu_x[k], mu_y[k]
        has_x, has_y = math.isfinite(x), math.isfinite(y)
        if has_x and has_y:
            diff = y - x
            state = diff if math.isnan(state) else alpha * state + (1 - alpha) * diff
            out[k], mode[k] = x + state, "both"
        elif has_y:
            out[k], mode[k] = y, "lateral_only"
        elif has_x:
            out[k], mode[k] = x, "longitudinal_only"
    return out, mode


def adaptive(
    mu_y: FloatArray,
    std_y: FloatArray,
    mu_x: FloatArray,
    std_x: FloatArray,
    *,
    hop_s: float,
    lateral_window_s: float,
    settings: FusionSettings,
    steps: list[Step] | None = None,
) -> Fused:
    """Uncertainty-weighted fusion that trusts the fast estimate alone right after a step.

    The lateral estimate is set aside from the estimate at which a step is known until
    `lateral_window_s` after its onset; `steps` defaults to `detect_steps` on `mu_x`.
    """
    n = mu_x.size
    var_y = np.nan_to_num(std_y, nan=0.0) ** 2 + settings.floor_mu**2
    var_x = np.nan_to_num(std_x, nan=0.0) ** 2 + settings.floor_mu**2
    if steps is None:
        steps = detect_steps(
            mu_x,
            step_mu=settings.step_mu,
            samples=settings.step_samples,
            noise_factor=settings.step_noise_factor,
            noise_samples=settings.step_noise_samples,
            reference_samples=settings.step_reference_samples,
        )
    stale = np.zeros(n, dtype=bool)
    hold = math.ceil(lateral_window_s / hop_s) + settings.step_samples
    for step in steps:
        stale[step.known : step.onset + hold] = True
    has_x, has_y = np.isfinite(mu_x), np.isfinite(mu_y)
    w_y = np.where(has_y & ~stale, 1.0 / var_y, 0.0)
    w_x = np.where(has_x, 1.0 / var_x, 0.0)
    total = w_y + w_x
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = (w_y * np.nan_to_num(mu_y) + w_x * np.nan_to_num(mu_x)) / total
        std = np.sqrt(1.0 / total)
    mu[total == 0] = np.nan
    std[total == 0] = np.nan
    # right after a step with no wheel estimate, the stale lateral value is all there is
    only_y = has_y & ~has_x
    mu[only_y], std[only_y] = mu_y[only_y], np.sqrt(var_y[only_y])
    mode = np.full(n, "none", dtype=object)
    mode[has_x & has_y] = "both"
    mode[has_x & has_y & stale] = "after_step"
    mode[has_x & ~has_y] = "longitudinal_only"
    mode[has_y & ~has_x] = "lateral_only"
    return Fused(mu=mu, std=std, mode=[str(m) for m in mode], steps=steps)


def detect_steps(
    mu_x: FloatArray,
    *,
    step_mu: float,
    samples: int,
    noise_factor: float = 0.0,
    noise_samples: int = 40,
    reference_samples: int | None = None,
) -> list[Step]:
    """Where μx starts a lasting move of more than `step_mu` against its recent past.

    The reference is the median of the `reference_samples` (default `samples`) estimates
    before the candidate run; the run's own median (of `samples` estimates) must differ from
    it by `step_mu`. A step is known at the estimate that completes that run (causal), and
    its onset is the run's first estimate.

    With `noise_factor` > 0 the move must also exceed `noise_factor` robust standard
    deviations (1.4826 · median absolute deviation from the running median) of the
    `noise_samples` estimates before the reference: a scatter that wide is noise of the
    fast estimate, and a threshold fixed in μ would turn it into false steps.
    """
    series = forward_filled(mu_x)  # a refused estimate (NaN) keeps the last value
    recent = trailing_median(series, samples, min_periods=samples)
    span = samples if reference_samples is None else reference_samples
    reference = shifted(trailing_median(series, span, min_periods=span), samples)
    threshold = np.full(mu_x.size, step_mu)
    if noise_factor > 0:
        centre = trailing_median(series, noise_samples, min_periods=samples)
        deviation = np.abs(series - centre)
        spread = 1.4826 * trailing_median(deviation, noise_samples, min_periods=samples)
        late = shifted(spread, 2 * samples)
        scatter = noise_factor * np.where(np.isnan(late), 0.0, late)
        threshold = np.maximum(threshold, scatter)
    moved = np.abs(recent - reference) > threshold
    steps = []
    k, n = 0, mu_x.size
    while k < n:
        if moved[k]:
            steps.append(Step(onset=max(k - samples + 1, 0), known=k))
            k += 2 * samples  # one step, not one per estimate while it crosses
            while k < n and moved[k]:
                k += 1
        else:
            k += 1
    return steps
