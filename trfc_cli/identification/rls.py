"""Recursive least squares with a forgetting factor: f0 tracked sample by sample.

The paper's "natural frequency finder". It runs the continuous-time regression of `ct`
(prefiltered derivatives, so a0 = ω0² is read off directly, no root finding per sample)
with forgetting factor λ: memory of about 1 / (1 - λ) samples. RLS with forgetting is the
exponentially weighted least-squares solution, θ_t = R_t⁻¹ r_t with R_t = λ R_(t-1) + φ_t φ_tᵀ
and r_t = λ r_(t-1) + φ_t y_t; that recursion runs here for every sample as a first-order
filter per moment (`scipy.signal.lfilter`, in C), and θ is solved at the estimate times.
This is the same estimator as the textbook P-matrix update (`_run`, kept as the reference the
tests compare against) without its round-off drift, and 20-50x faster on long logs.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from trfc.identification.ct import SETTLING_TIME_CONSTANTS, filtered, prefilter_bank
from trfc.identification.modes import Flag, FlagArray, ModeTrack, continuous_mode, refuse
from trfc.identification.settings import SubsystemSettings
from trfc.identification.windows import Windows, runs
from trfc.parsers import dsp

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
    for lo, hi in runs(np.isfinite(x)):
        run = x[lo:hi] - x[lo]
        out[lo:hi] = dsp.lfilter([1.0, -1.0], [1.0, -pole], run) * (1 + pole) / 2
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
    # read the recursion at the last sample before each estimate time
    n = windows.end_s.size
    stop = windows.start_index + windows.length  # uncovered windows are flagged below
    sample = np.clip(stop - 1, 0, u.size - 1)
    theta = _exponential_fit(phi / scale, target, usable, settings.rls_forgetting, sample) / scale
    a1, a0 = theta[:, 0], theta[:, 1]
    f0, zeta = continuous_mode(a1, a0)
    flags = base_flags.copy()
    flags[~windows.covered] |= Flag.NOT_COVERED
    lo, hi = settings.band_hz
    flags[windows.covered & ~((f0 >= lo) & (f0 <= hi))] |= Flag.NO_MODE
    std = np.full(n, np.nan)  # RLS gives no calibrated per-sample uncertainty
    quality = np.full(n, np.nan)
    refuse(f0, flags, zeta)
    return ModeTrack("rls", f0, std, zeta, quality, flags)


def _exponential_fit(
    phi: FloatArray,
    target: FloatArray,
    usable: NDArray[np.bool_],
    lam: float,
    at: NDArray[np.int64],
) -> FloatArray:
    """θ of the exponentially weighted fit at samples `at` (rows), shape (len(at), p).

    Unusable samples are skipped: they neither add to the moments nor decay them, as the
    P-matrix recursion leaves θ and P alone on them.
    """
    keep = np.flatnonzero(usable)
    x, y = phi[keep], target[keep]
    # position of each requested sample in the kept sequence (the last kept one at or before it)
    pos = np.searchsorted(keep, at, side="right") - 1
    p = x.shape[1]
    gram = np.zeros((at.size, p, p))
    rhs = np.zeros((at.size, p))
    ok = pos >= 0
    prior = 1.0 / INITIAL_COVARIANCE  # R_0 = P_0⁻¹ = I / INITIAL_COVARIANCE
    decay = lam ** (pos[ok] + 1.0)

    def moment(values: FloatArray) -> FloatArray:
        return np.asarray(dsp.lfilter([1.0], [1.0, -lam], values)[pos[ok]], dtype=np.float64)

    for i in range(p):
        rhs[ok, i] = moment(x[:, i] * y)
        for j in range(i, p):
            gram[ok, i, j] = gram[ok, j, i] = moment(x[:, i] * x[:, j])
        gram[ok, i, i] += prior * decay
    theta = np.full((at.size, p), np.nan)
    if ok.any():
        with np.errstate(invalid="ignore"):
            theta[ok] = np.linalg.solve(gram[ok], rhs[ok][:, :, None])[:, :, 0]
    return theta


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
