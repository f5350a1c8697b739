"""Relative latency between a subsystem's current and speed, found from the data.

Loggers stamp signals late by a few ms, each by its own amount. A relative delay δ of the
speed against the current multiplies the measured FRF by e^(-jωδ): 5 ms is 49° of phase
at 27 Hz and biases the continuous-time fit's f0 by 2-3 % (bench_realistic, sensors alone);
the steering's over-damped snow mode, whose phase changes slowly with frequency, loses up
to 5 % to 1.4 ms (paper vehicle, all effects). Since δ is a property of the logger and not of the
road, one value per log and subsystem is estimated on the analysis clock of the log's first
`SEARCH_SPAN_S`, and the δ whose windows the
continuous-time model fits best (smallest median residual of the filtered equation over
the windows; the current shifted by a fractional delay in the frequency domain) is kept:
a coarse pass over ±max, a fine one around its best, and a parabola through the best three.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray
from trfc.identification.ct import TARGET, model_columns, regression_columns
from trfc.identification.lsq import solve_moments, span_moments
from trfc.identification.settings import SubsystemSettings
from trfc.identification.windows import runs
from trfc.parsers.resample import to_uniform_clock
from trfc.parsers.series import TimeSeries

FloatArray = NDArray[np.float64]

SEARCH_SPAN_S = 20.0
"""Latency is estimated on at most this much of the log's start [s]."""
COARSE_STEPS = 11
"""Candidate delays over [-max, +max] in the first pass."""
FINE_STEPS = 9
"""Candidates over ± one coarse step around the best, in the second pass."""
DEADBAND_S = 3e-4
"""An estimate smaller than this is taken as no latency [s]: the search's own scatter is
about 0.1 ms on the wheel, and 0.3 ms moves a 27 Hz mode's f0 by 0.15 % at most."""
DEADBAND_RAD = math.radians(1.5)
"""Nor one whose phase at the top of the search band is below this: on the steering's
slower clock the search scatters more (0.4-0.6 ms: 0.59 ms found on a drive without any
latency, 0.39 ms off on an exact two-input system), and 1.5° there (0.83 ms at 5 Hz) is
harmless."""


def shifted(series: TimeSeries, delay_s: float) -> TimeSeries:
    """`series` with its timestamps moved by `delay_s` (later when positive)."""
    if delay_s == 0:
        return series
    return dataclasses.replace(series, time_s=series.time_s + delay_s)


def estimate_delay(
    current: TimeSeries,
    speed: TimeSeries,
    settings: SubsystemSettings,
    *,
    torque: TimeSeries | None = None,
) -> float:
    """The shift of the current's timestamps [s] that best aligns it with the speed.

    Searched over ±`settings.max_latency_s`; 0 when the search is off, the log too short or
    the estimate inside `DEADBAND_S`. A second input `torque` (reported with the current,
    so shifted with it) enters the fit as in `ct.regression_columns`: unmeasured, the
    driver's torque is what disturbed the steering's search.
    """
    delay = _search(current, speed, settings, torque)
    deadband = max(DEADBAND_S, DEADBAND_RAD / (2 * math.pi * settings.band_hz[1]))
    return 0.0 if abs(delay) < deadband else delay


def _search(  # noqa: PLR0911 - each early return is a case with nothing to search
    current: TimeSeries, speed: TimeSeries, settings: SubsystemSettings, torque: TimeSeries | None
) -> float:
    limit = settings.max_latency_s
    if limit <= 0:
        return 0.0
    start = max(current.time_s[0], speed.time_s[0])
    end = min(start + SEARCH_SPAN_S, current.time_s[-1], speed.time_s[-1])
    window = round(settings.window_s * settings.rate_hz)
    if (end - start) * settings.rate_hz < 4 * window:
        return 0.0
    series = [_cut(current, start, end), _cut(speed, start, end)]
    if torque is not None:
        series.append(_cut(torque, start, end))
    clock = to_uniform_clock(series, settings.rate_hz)
    u = clock.values[settings.input_signal]
    y = clock.values[settings.output_signal]
    t = None if torque is None else clock.values[torque.name]
    finite = np.isfinite(u) & np.isfinite(y) & (True if t is None else np.isfinite(t))
    spans = runs(finite)
    lo, hi = max(spans, key=lambda r: r[1] - r[0]) if spans else (0, 0)
    if hi - lo < 4 * window:
        return 0.0
    u_run, y_run = u[lo:hi], y[lo:hi]
    t_run = None if t is None else t[lo:hi]

    def costs(delays: FloatArray) -> FloatArray:
        rate = settings.rate_hz
        return np.array(
            [
                _misfit(
                    delayed(u_run, d, rate),
                    y_run,
                    settings,
                    window,
                    None if t_run is None else delayed(t_run, d, rate),
                )
                for d in delays
            ]
        )

    coarse = np.linspace(-limit, limit, COARSE_STEPS)
    cost = costs(coarse)
    if not np.isfinite(cost).any():
        return 0.0
    best = coarse[int(np.nanargmin(cost))]
    step = coarse[1] - coarse[0]
    candidates = np.linspace(best - step, best + step, FINE_STEPS)
    cost = costs(candidates)
    if not np.isfinite(cost).any():
        return float(best)
    k = int(np.nanargmin(cost))
    if 0 < k < candidates.size - 1 and np.isfinite(cost[k - 1 : k + 2]).all():
        c0, c1, c2 = cost[k - 1 : k + 2]
        curvature = c0 - 2 * c1 + c2
        if curvature > 0:
            fine = candidates[1] - candidates[0]
            return float(candidates[k] + 0.5 * fine * (c0 - c2) / curvature)
    return float(candidates[k])


def delayed(x: FloatArray, delay_s: float, rate_hz: float) -> FloatArray:
    """`x` (gap-free, uniform) delayed by `delay_s`, a fractional shift in the frequency domain.

    The straight line through the end points is taken out first, so the record wraps around
    without a jump (no ringing from the ends), and put back after the shift.
    """
    n = x.size
    line = x[0] + (x[-1] - x[0]) * np.arange(n) / (n - 1)
    spectrum = np.fft.rfft(x - line)
    omega = 2 * np.pi * np.fft.rfftfreq(n, d=1.0 / rate_hz)
    shifted_part = np.fft.irfft(spectrum * np.exp(-1j * omega * delay_s), n)
    line_shifted = line - (x[-1] - x[0]) / (n - 1) * delay_s * rate_hz
    return np.asarray(shifted_part + line_shifted)


def _cut(series: TimeSeries, start: float, end: float) -> TimeSeries:
    keep = (series.time_s >= start - 1.0) & (series.time_s <= end + 1.0)
    return dataclasses.replace(series, time_s=series.time_s[keep], values=series.values[keep])


def _misfit(
    u: FloatArray,
    y: FloatArray,
    settings: SubsystemSettings,
    window: int,
    torque: FloatArray | None = None,
) -> float:
    """Median residual variance of the ct fit over non-overlapping windows (NaN if none)."""
    columns = regression_columns(u, y, settings, torque=torque)
    good = np.asarray(np.isfinite(columns).all(axis=1), dtype=bool)
    starts = [
        lo + j * window for lo, hi in runs(good) for j in range(math.floor((hi - lo) / window))
    ]
    if len(starts) < 2:  # noqa: PLR2004 - a comparison needs a few windows
        return math.nan
    begin = np.array(starts, dtype=np.int64)
    moments = span_moments(columns, begin, begin + window, trend=settings.ct_trend)
    extra = [columns.shape[1]] if settings.ct_trend else []  # the trend follows the columns
    regressors = model_columns(columns, zero_dc=settings.ct_zero_dc)
    fit = solve_moments(moments, [*regressors, *extra], TARGET)
    # the median: windows in a curve, or with the driver's torque where the log has none,
    # misfit for reasons a delay does not change, and a mean lets them choose it
    return float(np.nanmedian(fit.residual_variance))
