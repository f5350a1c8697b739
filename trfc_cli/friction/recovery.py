"""The wheel's estimates around a dropout: fit the windows a gap spoiled on the data they have.

The continuous-time fit's equation, s²Fy = -a1 sFy - a0 Fy + b1 sFu + b0 Fu + c, holds at
every sample of the prefiltered signals, so a window with a hole can be fitted on the rows
it has. What the hole costs is the prefilter: it restarts from rest after the gap, and
until it settles its output differs from the filtered signal by a combination of its free
responses (`ct.free_response`) from the restart. The sliding fit refuses those samples for
eight time constants (`ct.SETTLING_TIME_CONSTANTS`), so a window is valid again only a
window plus that settling time after the signals return. Fitting the three free responses
of each restart inside (or just before) the window as extra regressors removes that
difference exactly, so the wheel estimate is valid again as soon as its window holds
enough data: at most one window after the signals return, usually sooner.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from trfc.identification.ct import (
    SETTLING_TIME_CONSTANTS,
    free_response,
    judge,
    regression_columns,
)
from trfc.identification.identify import SubsystemIdentification
from trfc.identification.lsq import batched_lstsq
from trfc.identification.modes import Flag, ModeTrack, continuous_mode
from trfc.identification.settings import SubsystemSettings
from trfc.identification.windows import runs

FloatArray = NDArray[np.float64]

MIN_ROWS_SHARE = 0.6
"""A window holding less than this share of its samples stays refused (GAP)."""
MAX_RESTARTS = 2
"""A window with more restarts of the prefilter than this stays refused (GAP)."""
METHOD = "ct"
"""The method whose windows are refitted."""


def refit_across_gaps(sub: SubsystemIdentification, time_s: FloatArray) -> ModeTrack | None:
    """The ct track with each GAP window refitted on its finite rows (None: no gap).

    Per window the regressors are the model's five, the three free responses of every
    prefilter restart from one settling time before the window on, and, with `ct_trend`,
    a linear trend; the f0 uncertainty comes from the residuals (coloured) as in the
    sliding fit. Windows keep every other flag they had.
    """
    settings = sub.settings
    track = sub.tracks[METHOD]
    if np.isfinite(sub.current).all() and np.isfinite(sub.speed).all():
        return None  # no gap: nothing to refit (and no need to filter the record again)
    columns = regression_columns(sub.current, sub.speed, settings, settling=False)
    n = columns.shape[0]
    finite = np.asarray(np.isfinite(columns).all(axis=1), dtype=bool)
    restarts = [int(hi) for _, hi in runs(~finite) if hi < n]
    if not restarts:
        return None
    rate = settings.rate_hz
    window = round(settings.window_s * rate)
    settle = math.ceil(SETTLING_TIME_CONSTANTS * rate / (2 * math.pi * settings.ct_prefilter_hz))
    stop = np.round((time_s - sub.clock_start_s) * rate).astype(np.int64)
    start = stop - window
    spoiled = (track.flags & Flag.GAP) != 0
    picked = np.flatnonzero(spoiled & (start >= 0) & (stop <= n))
    jobs: list[tuple[int, list[int]]] = []
    for k in picked.tolist():
        inside = [r for r in restarts if start[k] - settle < r < stop[k]]
        rows = int(finite[start[k] : stop[k]].sum())
        if 0 < len(inside) <= MAX_RESTARTS and rows >= MIN_ROWS_SHARE * window:
            jobs.append((k, inside))
    if not jobs:
        return None
    f0, std = track.f0_hz.copy(), track.f0_std_hz.copy()
    zeta, quality, flags = track.zeta.copy(), track.quality.copy(), track.flags.copy()
    free = free_response(settings, settle + window)
    for restarts_in in range(1, MAX_RESTARTS + 1):
        group = [(k, inside) for k, inside in jobs if len(inside) == restarts_in]
        if not group:
            continue
        index = np.array([k for k, _ in group])
        phi, target, counts = _regression(
            group, columns, finite, start=start, free=free, settings=settings
        )
        theta, variance, cov = _fit(phi, target, counts)
        own = [0, 1, 4, *range(5, phi.shape[2])]  # without the current's terms
        _, variance_own, _ = _fit(phi[:, :, own], target, counts)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = 1.0 - variance / variance_own
            freq, damping = continuous_mode(theta[:, 0], theta[:, 1])
            sd = freq * np.sqrt(cov[:, 1, 1]) / (2 * theta[:, 1])
        new_flags = (track.flags[index] & ~(Flag.GAP | Flag.NO_MODE | Flag.POOR_FIT)) | judge(
            freq, share, settings, fitted=np.isfinite(variance)
        )
        ok = new_flags == 0
        flags[index] = new_flags
        f0[index] = np.where(ok, freq, np.nan)
        std[index] = np.where(ok, sd, np.nan)
        zeta[index] = np.where(ok, damping, np.nan)
        quality[index] = share
    return ModeTrack(track.method, f0, std, zeta, quality, flags)


def _regression(
    group: list[tuple[int, list[int]]],
    columns: FloatArray,
    finite: NDArray[np.bool_],
    *,
    start: NDArray[np.int64],
    free: FloatArray,
    settings: SubsystemSettings,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Regressors, target and finite row count per window; missing rows are zero rows."""
    window = round(settings.window_s * settings.rate_hz)
    restarts = len(group[0][1])
    n_par = 5 + 3 * restarts + int(settings.ct_trend)
    phi = np.zeros((len(group), window, n_par))
    target = np.zeros((len(group), window))
    counts = np.zeros(len(group))
    for j, (k, inside) in enumerate(group):
        span = np.arange(start[k], start[k] + window)
        keep = finite[span]
        counts[j] = keep.sum()
        phi[j, keep, :5] = columns[span[keep], :5]
        target[j, keep] = columns[span[keep], 5]
        for m, r in enumerate(inside):
            age = span - r
            after = keep & (age >= 0) & (age < free.shape[0])
            phi[j, after, 5 + 3 * m : 8 + 3 * m] = free[age[after]]
        if settings.ct_trend:
            phi[j, keep, -1] = (np.arange(window)[keep] - (window - 1) / 2) / window
    return phi, target, counts


def _fit(
    phi: FloatArray, target: FloatArray, counts: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """θ, residual variance and covariance per window, with missing rows as zero rows.

    A zero row adds nothing to the normal equations; only the degrees of freedom would be
    counted from the window's length, so the variance is rescaled to the rows it has.
    """
    fit = batched_lstsq(phi, target)
    rows, n_par = phi.shape[1], phi.shape[2]
    scale = (rows - n_par) / np.maximum(counts - n_par, 1.0)
    return fit.theta, fit.residual_variance * scale, fit.covariance * scale[:, None, None]
