"""From natural frequencies to μ per subsystem (calibration) and to fused μ."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from trfc_cli.calibration import MU_RANGE, Calibration
from trfc_cli.fusion import FusionSettings, adaptive, complementary
from trfc_cli.identify import Identification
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
    """μ of each subsystem from its main-method f0, and both fusions of the two."""
    n = identification.time_s.size
    per: dict[str, tuple[FloatArray, FloatArray, FlagArray]] = {}
    for name in ("steering", "wheel"):
        sub = identification.subsystems.get(name)
        cal = calibration.for_subsystem(name)
        if sub is None or cal is None:
            flags = np.full(n, int(Flag.NO_SIGNAL), dtype=np.int64)
            per[name] = (np.full(n, np.nan), np.full(n, np.nan), flags)
            continue
        track = sub.tracks[method]
        mu, std = cal.mu(track.f0_hz, track.f0_std_hz)
        flags = track.flags.copy()
        outside = np.isfinite(mu) & ((mu < MU_RANGE[0]) | (mu > MU_RANGE[1]))
        flags[outside] |= Flag.OUT_OF_RANGE
        mu[flags != 0] = np.nan
        std[flags != 0] = np.nan
        per[name] = (mu, std, flags)
    mu_y, sy, fy = per["steering"]
    mu_x, sx, fx = per["wheel"]
    hop = float(np.median(np.diff(identification.time_s))) if n > 1 else 1.0
    paper, paper_mode = complementary(mu_y, mu_x, hop_s=hop, tau0_s=fusion.tau0_s)
    steering = identification.subsystems.get("steering")
    window = steering.settings.window_s if steering else 0.0
    smart = adaptive(mu_y, sy, mu_x, sx, hop_s=hop, lateral_window_s=window, settings=fusion)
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
