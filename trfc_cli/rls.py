"""Recursive least squares with a forgetting factor: f0 tracked sample by sample.

The paper's "natural frequency finder". It runs the continuous-time regression of `ct`
(prefiltered derivatives, so a0 = ω0² is read off directly, no root finding per sample)
through RLS with forgetting factor λ: memory of about 1 / (1 - λ) samples. The estimate at
each estimate time is the state of the recursion at that instant, so it is causal.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from trfc_cli.ct import SETTLING_TIME_CONSTANTS, filtered, prefilter_bank
from trfc_cli.modes import Flag, FlagArray, ModeTrack, continuous_mode, refuse
from trfc_cli.settings import SubsystemSettings
from trfc_cli.windows import Windows

FloatArray = NDArray[np.float64]

INITIAL_COVARIANCE = 1e4
"""P(0) = this · I in scaled coordinates: an uninformative start."""
HIGH_PASS_BELOW_BAND = 5.0
"""The DC blocker's corner sits this factor below the band's low edge."""


def _high_pass(x: FloatArray, corner_hz: float, rate_hz: float) -> FloatArray:
    """First-order DC blocker, applied alike to current and speed (so y/u is unchanged).

    Without it the offsets (cruise current, wheel speed around vx / R) need a constant
    regressor that forgetting leaves unexcited, and the covariance winds up.
    """
    pole = math.exp(-2 * math.pi * corner_hz / rate_hz)
    out = np.full(x.size, np.nan)
    finite = np.isfinite(x)
    edges = np.flatnonzero(np.diff(np.r_[0, finite.astype(np.int8), 0]))
    for lo, hi in zip(edges[::2], edges[1::2], strict=True):
        run = x[lo:hi] - x[lo]
        out[lo:hi] = signal.lfilter([1.0, -1.0], [1.0, -pole], run) * (1 + pole) / 2
    return out


def rls_track(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    base_flags: FlagArray,
) -> ModeTrack:
    """f0 at every estimate time from RLS over the prefiltered regression."""
    bank = prefilter_bank(settings.rate_hz, settings.ct_prefilter_hz)
    settle = math.ceil(
        SETTLING_TIME_CONSTANTS * settings.rate_hz / (2 * math.pi * settings.ct_prefilter_hz)
    )
    corner = settings.band_hz[0] / HIGH_PASS_BELOW_BAND
    u_hp, y_hp = (_high_pass(x, corner, settings.rate_hz) for x in (u, y))
    fu, fy = filtered(u_hp, bank, settle), filtered(y_hp, bank, settle)
    phi = np.stack([-fy[1], -fy[0], fu[1], fu[0]], axis=1)
    target = fy[2]
    usable = np.isfinite(phi).all(axis=1) & np.isfinite(target)
    scale = np.sqrt(np.mean(phi[usable] ** 2, axis=0)) if usable.any() else np.ones(4)
    scale[scale == 0] = 1.0
    theta_scaled = _run(phi / scale, target, usable, settings.rls_forgetting)
    theta = theta_scaled / scale
    # read the recursion at the last sample before each estimate time
    stop = windows.start_index + windows.length
    n = windows.end_s.size
    sample = np.clip(stop - 1, 0, u.size - 1)
    a1, a0 = theta[sample, 0], theta[sample, 1]
    f0, zeta = continuous_mode(a1, a0)
    flags = base_flags.copy()
    flags[~windows.covered] |= Flag.NOT_COVERED
    lo, hi = settings.band_hz
    flags[windows.covered & ~((f0 >= lo) & (f0 <= hi))] |= Flag.NO_MODE
    std = np.full(n, np.nan)  # RLS gives no calibrated per-sample uncertainty
    quality = np.full(n, np.nan)
    refuse(f0, flags, zeta)
    return ModeTrack("rls", f0, std, zeta, quality, flags)


def _run(phi: FloatArray, target: FloatArray, usable: NDArray[np.bool_], lam: float) -> FloatArray:
    """θ after each sample (rows of `phi`); samples not `usable` leave θ unchanged."""
    n, p = phi.shape
    theta = np.zeros(p)
    cov = np.eye(p) * INITIAL_COVARIANCE
    history = np.full((n, p), np.nan)
    inv_lam = 1.0 / lam
    for t in np.flatnonzero(usable).tolist():
        x = phi[t]
        px = cov @ x
        gain = px / (lam + x @ px)
        theta = theta + gain * (target[t] - x @ theta)
        cov = (cov - np.outer(gain, px)) * inv_lam
        cov = (
            cov + cov.T
        ) * 0.5  # round-off makes P asymmetric, then indefinite: keep it symmetric
        history[t] = theta
    # carry θ forward over unusable samples so each instant has the latest estimate
    last = np.where(usable, np.arange(n), -1)
    np.maximum.accumulate(last, out=last)
    out = np.full((n, p), np.nan)
    seen = last >= 0
    out[seen] = history[last[seen]]
    return out
