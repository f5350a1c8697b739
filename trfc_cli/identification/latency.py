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
from trfc.identification.ct import (
    SETTLING_TIME_CONSTANTS,
    TARGET,
    filtered,
    model_columns,
    prefilter_bank,
    regression_columns,
)
from trfc.identification.lsq import WindowMoments, solve_moments, span_moments
from trfc.identification.settings import SubsystemSettings
from trfc.identification.windows import runs, span_sums
from trfc.parsers.resample import to_uniform_clock
from trfc.parsers.series import TimeSeries

FloatArray = NDArray[np.float64]
OFFSET = 4
"""Column of the constant regressor in `ct.regression_columns`."""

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
    fit = _DelayFit(u[lo:hi], y[lo:hi], settings, window, torque=None if t is None else t[lo:hi])

    def costs(delays: FloatArray) -> FloatArray:
        return np.array([fit.misfit(d) for d in delays])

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
    return _Shifter(x, rate_hz).delayed(delay_s)


class _Shifter:
    """`delayed` for one record and many delays: its spectrum is taken once."""

    def __init__(self, x: FloatArray, rate_hz: float) -> None:
        n = x.size
        self.n = n
        self.rate_hz = rate_hz
        self.line = x[0] + (x[-1] - x[0]) * np.arange(n) / (n - 1)
        self.slope = (x[-1] - x[0]) / (n - 1)
        """Of the line, per sample [x unit]."""
        self.spectrum = np.fft.rfft(x - self.line)
        self.omega = 2 * np.pi * np.fft.rfftfreq(n, d=1.0 / rate_hz)

    def delayed(self, delay_s: float) -> FloatArray:
        shifted_part = np.fft.irfft(self.spectrum * np.exp(-1j * self.omega * delay_s), self.n)
        line_shifted = self.line - self.slope * delay_s * self.rate_hz
        return np.asarray(shifted_part + line_shifted)


def _cut(series: TimeSeries, start: float, end: float) -> TimeSeries:
    keep = (series.time_s >= start - 1.0) & (series.time_s <= end + 1.0)
    return dataclasses.replace(series, time_s=series.time_s[keep], values=series.values[keep])


class _DelayFit:
    """The continuous-time fit's misfit of one record for any delay of its input(s).

    Equal, bit for bit, to `misfit` of the delayed current (and torque) with the speed
    (tests/trfc_cli/identification/test_latency_search.py), for a fraction of the cost:
    the speed's side does not depend on the delay, so its prefiltered columns and their
    window moments are computed once, the inputs' spectra once (`_Shifter`), and per delay
    only the moments the fit reads, all in one prefix sum. The order of every floating-point
    operation is the one of `regression_columns` and `span_moments`: the column scales
    still come from the whole matrix, and a prefix sum along a row of a matrix adds in the
    same order as over that row alone. Measured on the 60 s logs of bench_speed's start-up:
    1.3-1.7x less CPU than the brute force, the same delays to the last bit.
    """

    def __init__(
        self,
        u: FloatArray,
        y: FloatArray,
        settings: SubsystemSettings,
        window: int,
        *,
        torque: FloatArray | None = None,
    ) -> None:
        self.settings = settings
        self.window = window
        self.bank = prefilter_bank(settings.rate_hz, settings.ct_prefilter_hz)
        self.settle = math.ceil(
            SETTLING_TIME_CONSTANTS * settings.rate_hz / (2 * math.pi * settings.ct_prefilter_hz)
        )
        self.inputs = [_Shifter(x, settings.rate_hz) for x in (u, torque) if x is not None]
        self.n_columns = TARGET + 1 + 2 * (len(self.inputs) - 1)
        # regression_columns: [-sFy, -Fy, sFu, Fu, 1, s²Fy(, sF Th, F Th)]
        self.input_columns = [(2, 3)] + [(k, k + 1) for k in range(TARGET + 1, self.n_columns, 2)]
        """Where each input's sF x and F x go in `regression_columns`."""
        self.delayed_columns = {c for pair in self.input_columns for c in pair}
        fy = filtered(y - np.nanmean(y), self.bank, self.settle)
        self.template = np.empty((y.size, self.n_columns))
        """`regression_columns` with the speed's side in place (which the delay leaves)."""
        self.template[:, [0, 1, OFFSET, TARGET]] = np.column_stack(
            [-fy[1], -fy[0], np.ones(y.size), fy[2]]
        )
        trend = [self.n_columns] if settings.ct_trend else []  # the trend follows the columns
        self.used = [*model_columns(self.layout(), zero_dc=settings.ct_zero_dc), *trend]
        wanted = sorted({*self.used, TARGET})
        k = self.n_columns
        self.keys: list[_Key] = [("pair", i, j) for n, i in enumerate(wanted) for j in wanted[n:]]
        """The sums over each window `solve_moments` reads, trend aside (i ≤ j)."""
        if settings.ct_trend:
            self.keys = [key for key in self.keys if key[2] != k]
            self.keys += [(kind, j, j) for kind in ("plain", "weighted") for j in wanted if j < k]
        self.spans: _Spans | None = None

    def layout(self) -> FloatArray:
        """An empty matrix with the columns of `regression_columns` (for `model_columns`)."""
        return np.empty((0, self.n_columns))

    def columns(self, delay_s: float) -> FloatArray:
        """`regression_columns` of the inputs delayed by `delay_s`, with the speed."""
        columns = self.template.copy()
        for shifter, (derivative, plain) in zip(self.inputs, self.input_columns, strict=True):
            x = shifter.delayed(delay_s)
            fx = filtered(x - np.nanmean(x), self.bank, self.settle)
            columns[:, derivative], columns[:, plain] = fx[1], fx[0]
        return columns

    def misfit(self, delay_s: float) -> float:
        """Median residual variance of the ct fit over non-overlapping windows (NaN if none)."""
        columns = self.columns(delay_s)
        good = np.asarray(np.isfinite(columns).all(axis=1), dtype=bool)
        window = self.window
        starts = [
            lo + j * window for lo, hi in runs(good) for j in range(math.floor((hi - lo) / window))
        ]
        if len(starts) < 2:  # noqa: PLR2004 - a comparison needs a few windows
            return math.nan
        begin = np.array(starts, dtype=np.int64)
        moments = self.moments(columns, ~good, begin, begin + window)
        fit = solve_moments(moments, self.used, TARGET)
        # the median: windows in a curve, or with the driver's torque where the log has none,
        # misfit for reasons a delay does not change, and a mean lets them choose it
        return float(np.nanmedian(fit.residual_variance))

    def moments(
        self,
        columns: FloatArray,
        bad: NDArray[np.bool_],
        start: NDArray[np.int64],
        stop: NDArray[np.int64],
    ) -> WindowMoments:
        """`span_moments(columns, start, stop, trend=...)` where `solve_moments` reads it.

        `columns` (overwritten) has a NaN in the rows `bad`. The entries the fit does not
        read are NaN.
        """
        z, scale = _scaled(columns, bad)
        if self.spans is None or not self.spans.matches(bad, start, stop):
            self.spans = _Spans.of(bad, start, stop)
        spans = self.spans
        todo = [key for key in self.keys if key not in spans.kept]
        found = spans.kept | _window_sums(todo, z, spans)
        spans.kept.update({key: found[key] for key in todo if self.fixed(key)})
        k = z.shape[1]
        total = k + 1 if self.settings.ct_trend else k
        sums = np.full((start.size, total, total), np.nan)
        for (kind, i, j), value in found.items():
            if kind == "pair":
                sums[:, i, j] = sums[:, j, i] = value
        rows = (stop - start).astype(np.int64)
        if self.settings.ct_trend:  # as `span_moments` does
            centre = (start + stop - 1) / 2.0
            sigma = np.sqrt(np.maximum(rows**2 - 1, 1) / 12.0)
            for kind, j, _ in self.keys:
                if kind == "plain":
                    weighted = found["weighted", j, j] - centre * found["plain", j, j]
                    sums[:, k, j] = sums[:, j, k] = weighted / sigma
            sums[:, k, k] = rows * (rows**2 - 1) / 12.0 / sigma**2
            scale = np.r_[scale, 1.0]
        return WindowMoments(sums=sums, scale=scale, spoiled=spans.spoiled, rows=rows)

    def fixed(self, key: _Key) -> bool:
        """Whether the sum `key` depends on the speed's columns alone (not on the delay)."""
        _, i, j = key
        return i not in self.delayed_columns and j not in self.delayed_columns


_Key = tuple[str, int, int]
"""A sum over each window: ("pair", i, j) of z_i z_j, ("plain", j, j) of z_j, ("weighted",
j, j) of k z_j (k the sample's index), z the scaled columns (`lsq.span_moments`)."""


def _scaled(columns: FloatArray, bad: NDArray[np.bool_]) -> tuple[FloatArray, FloatArray]:
    """`span_moments`' scaled columns (`columns` overwritten) and the scales, its arithmetic."""
    z = columns
    z[bad] = 0.0
    settling = int(np.argmin(bad)) if bad.any() else 0
    general = bool(bad.all() or bad[settling:].any())
    # the usual case: the prefilter's settling at the start, no gap (the same rows, no copy)
    kept = z[~bad] if general else z[settling:]
    scale = np.sqrt(np.mean(kept**2, axis=0)) if kept.size else np.ones(z.shape[1])
    scale[~(scale > 0)] = 1.0
    z /= scale
    return z, scale


def _window_sums(todo: list[_Key], z: FloatArray, spans: _Spans) -> dict[_Key, FloatArray]:
    """The sums `todo` over each window of `spans`, by one prefix sum along the rows.

    Row by row, the additions of `windows.span_sums`, in the same order.
    """
    if not todo:
        return {}
    z_rows = z.T
    prefix = np.empty((len(todo), z.shape[0] + 1))
    prefix[:, 0] = 0.0
    for n, (kind, i, j) in enumerate(todo):
        if kind == "pair":
            np.multiply(z_rows[i], z_rows[j], out=prefix[n, 1:])
        elif kind == "weighted":
            np.multiply(spans.index, z_rows[j], out=prefix[n, 1:])
        else:
            prefix[n, 1:] = z_rows[j]
    np.cumsum(prefix[:, 1:], axis=1, out=prefix[:, 1:])
    per_span = prefix[:, spans.stop] - prefix[:, spans.start]
    return {key: per_span[n] for n, key in enumerate(todo)}


@dataclasses.dataclass(frozen=True)
class _Spans:
    """The windows of one search and its NaN rows, with the delay-independent sums over them."""

    bad: NDArray[np.bool_]
    """Rows holding a NaN in any column."""
    start: NDArray[np.int64]
    stop: NDArray[np.int64]
    index: FloatArray
    """Each row's index."""
    spoiled: NDArray[np.bool_]
    """Windows holding a bad row."""
    kept: dict[_Key, FloatArray] = dataclasses.field(default_factory=dict)
    """Sums over each window that depend on the speed alone."""

    @classmethod
    def of(
        cls, bad: NDArray[np.bool_], start: NDArray[np.int64], stop: NDArray[np.int64]
    ) -> _Spans:
        spoiled = span_sums(np.asarray(bad, dtype=np.float64), start, stop) > 0
        index = np.arange(bad.size, dtype=np.float64)
        return cls(bad=bad, start=start, stop=stop, index=index, spoiled=spoiled)

    def matches(
        self, bad: NDArray[np.bool_], start: NDArray[np.int64], stop: NDArray[np.int64]
    ) -> bool:
        """Whether these are the same rows and windows."""
        return (
            np.array_equal(bad, self.bad)
            and np.array_equal(start, self.start)
            and np.array_equal(stop, self.stop)
        )


def misfit(
    u: FloatArray,
    y: FloatArray,
    settings: SubsystemSettings,
    window: int,
    torque: FloatArray | None = None,
) -> float:
    """Median residual variance of the ct fit over non-overlapping windows (NaN if none).

    The definition the search's `_DelayFit` computes faster, kept as the reference.
    """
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
