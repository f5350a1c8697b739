"""From natural frequencies to μ per subsystem (calibration) and to fused μ."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trfc_cli.calibration import MU_RANGE, Calibration
from trfc_cli.ct import fit_spans, judge, regression_columns
from trfc_cli.fusion import FusionSettings, adaptive, complementary, detect_steps
from trfc_cli.identify import Identification, SubsystemIdentification
from trfc_cli.modes import Flag, FlagArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FrictionEstimates:
    """μ per estimate time."""

    lateral: FloatArray
    """From the steering natural frequency [1]."""
    lateral_std: FloatArray
    """Its standard uncertainty [1]."""
    lateral_flags: FlagArray
    """Why `lateral` is empty, where it is."""
    longitudinal: FloatArray
    """From the in-wheel-motor natural frequency [1]."""
    longitudinal_std: FloatArray
    """Its standard uncertainty [1]."""
    longitudinal_flags: FlagArray
    """Why `longitudinal` is empty, where it is."""
    fused: FloatArray
    """Fused by the chosen method [1]."""
    fused_std: FloatArray
    """Its standard uncertainty (adaptive fusion; NaN for eq. 26) [1]."""
    fusion_mode: list[str]
    """What each fused value was made of (`fusion.MODES`)."""
    fused_paper: FloatArray
    """Eq. 26 with the paper's τ0 [1]."""
    fused_adaptive: FloatArray
    """Uncertainty-weighted, step-aware fusion [1]."""
    steps_s: FloatArray
    """Friction steps the adaptive fusion detected [s]."""


def friction(
    identification: Identification,
    calibration: Calibration,
    *,
    method: str,
    fusion: FusionSettings,
) -> FrictionEstimates:
    """μ of each subsystem from its main-method f0, and both fusions of the two.

    Friction steps are detected on the fast longitudinal estimate; with the `ct` method the
    lateral fit then restarts from each step (`restart_lateral`) instead of averaging across it.
    """
    n = identification.time_s.size
    hop = float(np.median(np.diff(identification.time_s))) if n > 1 else 1.0
    mu_x, sx, fx = _subsystem_mu(identification, calibration, "wheel", method, None)
    steps = detect_steps(mu_x, step_mu=fusion.step_mu, samples=fusion.step_samples)
    steps_s = identification.time_s[steps] - hop if steps else np.empty(0)
    steering = identification.subsystems.get("steering")
    restart = None
    if steering is not None and method == "ct" and fusion.restart_s > 0 and steps:
        restart = restart_lateral(steering, identification.time_s, steps_s, fusion.restart_s)
    mu_y, sy, fy = _subsystem_mu(identification, calibration, "steering", method, restart)
    paper, paper_mode = complementary(mu_y, mu_x, hop_s=hop, tau0_s=fusion.tau0_s)
    stale_s = steering.settings.window_s if steering else 0.0
    if restart is not None:
        stale_s = fusion.restart_s
    smart = adaptive(mu_y, sy, mu_x, sx, hop_s=hop, lateral_window_s=stale_s, settings=fusion)
    chosen_is_paper = fusion.method == "paper"
    return FrictionEstimates(
        lateral=mu_y,
        lateral_std=sy,
        lateral_flags=fy,
        longitudinal=mu_x,
        longitudinal_std=sx,
        longitudinal_flags=fx,
        fused=paper if chosen_is_paper else smart.mu,
        fused_std=np.full(n, np.nan) if chosen_is_paper else smart.std,
        fusion_mode=paper_mode if chosen_is_paper else smart.mode,
        fused_paper=paper,
        fused_adaptive=smart.mu,
        steps_s=smart.steps_s,
    )


def _subsystem_mu(
    identification: Identification,
    calibration: Calibration,
    name: str,
    method: str,
    replaced: tuple[FloatArray, FloatArray, FlagArray] | None,
) -> tuple[FloatArray, FloatArray, FlagArray]:
    """μ, its uncertainty and flags of one subsystem (f0 track optionally `replaced`)."""
    n = identification.time_s.size
    sub = identification.subsystems.get(name)
    cal = calibration.for_subsystem(name)
    if sub is None or cal is None:
        return (
            np.full(n, np.nan),
            np.full(n, np.nan),
            np.full(n, int(Flag.NO_SIGNAL), dtype=np.int64),
        )
    track = sub.tracks[method]
    f0, f0_std, flags = replaced or (track.f0_hz, track.f0_std_hz, track.flags)
    mu, std = cal.mu(f0, f0_std)
    flags = flags.copy()
    outside = np.isfinite(mu) & ((mu < MU_RANGE[0]) | (mu > MU_RANGE[1]))
    flags[outside] |= Flag.OUT_OF_RANGE
    mu[flags != 0] = np.nan
    std[flags != 0] = np.nan
    return mu, std, flags


def restart_lateral(
    steering: SubsystemIdentification,
    time_s: FloatArray,
    steps_s: FloatArray,
    restart_s: float,
) -> tuple[FloatArray, FloatArray, FlagArray]:
    """The steering ct track with windows that straddle a detected step cut at the step.

    An estimate within `restart_s` after a step is refused (AFTER_STEP); later ones, until a
    full window has passed, fit only the data since the step.
    """
    settings = steering.settings
    track = steering.tracks["ct"]
    f0, std, flags = track.f0_hz.copy(), track.f0_std_hz.copy(), track.flags.copy()
    rate, t0 = settings.rate_hz, steering.clock_start_s
    index, span_start, span_stop = [], [], []
    for ts in steps_s:
        inside = np.flatnonzero((time_s > ts) & (time_s - settings.window_s < ts))
        early = inside[time_s[inside] - ts < restart_s]
        flags[early] |= Flag.AFTER_STEP
        f0[early] = std[early] = np.nan
        later = inside[time_s[inside] - ts >= restart_s]
        index.extend(later.tolist())
        span_start.extend([round((ts - t0) * rate)] * later.size)
        span_stop.extend(np.round((time_s[later] - t0) * rate).astype(int).tolist())
    if not index:
        return f0, std, flags
    k = np.array(index)
    start = np.clip(np.array(span_start), 0, steering.current.size)
    stop = np.clip(np.array(span_stop), 0, steering.current.size)
    columns = regression_columns(steering.current, steering.speed, settings)
    fits = fit_spans(columns, start, stop, sample=50)
    base = track.flags[k] & ~(Flag.NO_MODE | Flag.POOR_FIT | Flag.GAP)
    new_flags = base | judge(fits.f0_hz, fits.input_share, settings, fitted=~fits.spoiled)
    new_flags[fits.spoiled] |= Flag.GAP
    flags[k] = new_flags
    ok = new_flags == 0
    f0[k] = np.where(ok, fits.f0_hz, np.nan)
    std[k] = np.where(ok, fits.f0_std_hz, np.nan)
    return f0, std, flags
