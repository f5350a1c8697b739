"""Continuous-time fit of the friction mode per window (state-variable filter method).

The mode is modelled as y/u = (b1 s + b0) / (s² + a1 s + a0), which holds for the steering
column speed (b0 ≈ 0, the relaxation pole far above the band) and for the wheel speed.
Both signals pass the same prefilter F(s) = ωc³ / (s + ωc)³, which also yields their exact
first and second derivatives, so per window

    s²F y = -a1 sF y - a0 F y + b1 sF u + b0 F u + c

is linear least squares. Then f0 = √a0 / 2π and ζ = a1 / (2√a0) directly, for lightly and
over-damped modes alike: no poles to pick. The prefilter is discretised with a first-order
hold, which keeps the frequency scale exact for smooth signals (a bilinear map would shift
f0 by (π f0 / fs)² / 3, 0.5 % for 2 Hz at 50 Hz).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal
from trfc.identification.lsq import residual_inflation, solve_moments, span_moments
from trfc.identification.modes import (
    MIN_INPUT_SHARE,
    Flag,
    FlagArray,
    ModeTrack,
    TransferModel,
    continuous_mode,
    refuse,
)
from trfc.identification.settings import SubsystemSettings
from trfc.identification.windows import Windows, runs

FloatArray = NDArray[np.float64]

SETTLING_TIME_CONSTANTS = 8.0
"""Prefilter time constants (1/ωc) after a start or gap before its output is used."""
TREND_CHI2 = 10.83
"""χ²(1) at 0.1 %: the trend regressor enters a window only when it explains this much."""
INFLATION_SAMPLE = 200
"""Windows on which the residuals' autocorrelation is measured."""


def prefilter_bank(rate_hz: float, corner_hz: float) -> list[tuple[FloatArray, FloatArray]]:
    """Discrete filters (b, a) for s^k F(s), k = 0, 1, 2, with F = ωc³ / (s + ωc)³."""
    return list(_bank(rate_hz, corner_hz))


@functools.lru_cache(maxsize=16)
def _bank(rate_hz: float, corner_hz: float) -> tuple[tuple[FloatArray, FloatArray], ...]:
    wc = 2 * math.pi * corner_hz
    # z''' = ωc³ u - 3ωc z'' - 3ωc² z' - ωc³ z, states [z, z', z''] = [F u, s F u, s² F u]
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-(wc**3), -3 * wc**2, -3 * wc]])
    b = np.array([[0.0], [0.0], [wc**3]])
    c = np.eye(3)
    d = np.zeros((3, 1))
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), 1.0 / rate_hz, method="foh")
    bank = []
    for k in range(3):
        num, den = signal.ss2tf(ad, bd, cd[k : k + 1], dd[k : k + 1])
        bank.append((np.asarray(num[0], dtype=float), np.asarray(den, dtype=float)))
    return tuple(bank)


def filtered(x: FloatArray, bank: list[tuple[FloatArray, FloatArray]], settle: int) -> FloatArray:
    """s^k F x for k = 0, 1, 2, shape (3, samples); NaN inside gaps and while settling.

    The filters restart after every gap (NaN run), so a gap spoils only `settle` samples
    after it rather than the rest of the log.
    """
    out = np.full((3, x.size), np.nan)
    for lo, hi in runs(np.isfinite(x)):
        run = x[lo:hi] - x[lo]  # start the filter from rest at the run's first value
        for k, (num, den) in enumerate(bank):
            part = signal.lfilter(num, den, run)
            if k == 0:
                part = part + x[lo]
            out[k, lo + settle : hi] = part[settle:]
    return out


@dataclass(frozen=True)
class SpanFit:
    """Continuous-time fits of arbitrary sample spans."""

    f0_hz: FloatArray
    """Natural frequency [Hz] (NaN where the fit failed)."""
    f0_std_hz: FloatArray
    """Its standard uncertainty [Hz]."""
    zeta: FloatArray
    """Damping ratio [1]."""
    input_share: FloatArray
    """Share of the residual of the output's own dynamics that the current explains [1]."""
    spoiled: NDArray[np.bool_]
    """True where the span holds missing or settling samples."""
    theta: FloatArray
    """Parameters [a1, a0, b1, b0, c] per span, shape (spans, 5)."""
    a_covariance: FloatArray | None = None
    """Covariance of [a1, a0] per span, shape (spans, 2, 2) [1/s², 1/s³; 1/s³, 1/s⁴]."""


def regression_columns(
    u: FloatArray, y: FloatArray, settings: SubsystemSettings, *, settling: bool = True
) -> FloatArray:
    """Columns [-sFy, -Fy, sFu, Fu, 1, s²Fy] of the continuous-time regression, per sample.

    With `settling` the samples while the prefilter settles after a start or gap are NaN;
    without, they are kept, for a fit that models the settling (`free_response`).
    """
    bank = prefilter_bank(settings.rate_hz, settings.ct_prefilter_hz)
    settle = math.ceil(
        SETTLING_TIME_CONSTANTS * settings.rate_hz / (2 * math.pi * settings.ct_prefilter_hz)
    )
    if not settling:
        settle = 0
    # Removing the record means keeps the offsets (cruise current, wheel speed near vx / R)
    # from swamping the variations in the window sums; the constant regressor takes the rest.
    fu = filtered(u - np.nanmean(u), bank, settle)
    fy = filtered(y - np.nanmean(y), bank, settle)
    return np.column_stack([-fy[1], -fy[0], fu[1], fu[0], np.ones(u.size), fy[2]])


def fit_spans(
    columns: FloatArray,
    start: NDArray[np.int64],
    stop: NDArray[np.int64],
    *,
    sample: int,
    trend: bool = False,
) -> SpanFit:
    """Fit every span [start, stop) of the regression `columns` at once.

    The residual inflation for coloured residuals is measured on up to `sample` spans.
    With `trend` a linear trend local to each span (`lsq.span_moments`) is added where it
    explains significantly more: where the drop of the residual sum of squares, over the
    residual variance and the inflation, exceeds `TREND_CHI2` (a χ² test with one degree of
    freedom at 0.1 %). `theta` keeps the five model parameters.
    """
    moments = span_moments(columns, start, stop, trend=trend)
    full = solve_moments(moments, [0, 1, 2, 3, 4], 5)
    own = solve_moments(moments, [0, 1, 4], 5)
    inflation: float | FloatArray = _inflation_sample(
        columns, start, stop, full.theta[:, :5], moments.spoiled, sample=sample
    )
    theta, covariance = full.theta, full.covariance
    residual, residual_own = full.residual_variance, own.residual_variance
    if trend:
        with_trend = solve_moments(moments, [0, 1, 2, 3, 4, 6], 5)
        own_trend = solve_moments(moments, [0, 1, 4, 6], 5)
        rows = moments.rows.astype(np.float64)
        ssr_plain = full.residual_variance * (rows - 5)
        ssr_trend = with_trend.residual_variance * (rows - 6)
        inflation_trend = _inflation_sample(
            columns,
            start,
            stop,
            with_trend.theta[:, :5],
            moments.spoiled,
            sample=sample,
            trend=True,
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            statistic = (ssr_plain - ssr_trend) / with_trend.residual_variance / inflation_trend
        # the trend only where the window needs it: a sixth parameter costs precision
        use = statistic > TREND_CHI2
        inflation = np.where(use, inflation_trend, inflation)
        theta = np.where(use[:, None], with_trend.theta[:, :5], full.theta)
        covariance = np.where(use[:, None, None], with_trend.covariance[:, :5, :5], covariance)
        residual = np.where(use, with_trend.residual_variance, residual)
        residual_own = np.where(use, own_trend.residual_variance, residual_own)
    with np.errstate(invalid="ignore", divide="ignore"):
        # Share of what the output's own dynamics leave unexplained that the current
        # explains: near 0 when speed and current are unrelated, whatever R² says.
        share = 1.0 - residual / residual_own
        a1, a0 = theta[:, 0], theta[:, 1]
        freq, damping = continuous_mode(a1, a0)
        # δf0 = f0 · δa0 / (2 a0): first-order propagation of the a0 variance.
        sd = freq * np.sqrt(covariance[:, 1, 1] * inflation) / (2 * a0)
    cov_a = covariance[:, :2, :2] * np.reshape(inflation, (-1, 1, 1))
    return SpanFit(freq, sd, damping, share, moments.spoiled, theta, cov_a)


def ct_track(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    base_flags: FlagArray,
) -> ModeTrack:
    """Natural frequency per window by the continuous-time fit."""
    columns = regression_columns(u, y, settings)
    covered = windows.covered
    start = windows.start_index[covered]
    spans = fit_spans(
        columns, start, start + windows.length, sample=INFLATION_SAMPLE, trend=settings.ct_trend
    )
    n = windows.end_s.size
    f0, std, zeta, quality = (np.full(n, np.nan) for _ in range(4))
    f0[covered], std[covered], zeta[covered] = spans.f0_hz, spans.f0_std_hz, spans.zeta
    quality[covered] = spans.input_share
    flags = base_flags.copy()
    flags[np.flatnonzero(covered)[spans.spoiled]] |= Flag.GAP
    flags |= judge(f0, quality, settings, fitted=covered & ((flags & Flag.GAP) == 0))
    flags[~covered] |= Flag.NOT_COVERED
    refuse(f0, flags, std, zeta)
    return ModeTrack("ct", f0, std, zeta, quality, flags, _model(spans, covered))


def _model(spans: SpanFit, covered: NDArray[np.bool_]) -> TransferModel:
    """Each window's (b1 s + b0) / (s² + a1 s + a0) from the span fits (NaN where uncovered)."""
    n = covered.size
    den, num, cov = np.full((n, 3), np.nan), np.full((n, 2), np.nan), np.full((n, 2, 2), np.nan)
    den[covered] = np.column_stack([np.ones(spans.theta.shape[0]), spans.theta[:, :2]])
    num[covered] = spans.theta[:, 2:4]
    if spans.a_covariance is not None:
        cov[covered] = spans.a_covariance
    return TransferModel("s", num, den, denominator_cov=cov)


def judge(
    f0: FloatArray, share: FloatArray, settings: SubsystemSettings, *, fitted: NDArray[np.bool_]
) -> FlagArray:
    """NO_MODE where f0 is outside the band, POOR_FIT where the current explains too little."""
    lo, hi = settings.band_hz
    flags = np.zeros(f0.size, dtype=np.int64)
    flags[fitted & ~((f0 >= lo) & (f0 <= hi))] |= Flag.NO_MODE
    flags[fitted & ~(share >= MIN_INPUT_SHARE)] |= Flag.POOR_FIT
    return flags


def _inflation_sample(
    columns: FloatArray,
    start: NDArray[np.int64],
    stop: NDArray[np.int64],
    theta: FloatArray,
    spoiled: NDArray[np.bool_],
    *,
    sample: int,
    trend: bool = False,
) -> float:
    """Residual variance inflation, estimated on up to `sample` evenly spread spans.

    With `trend`, each span's residual has its own straight line removed, as the fit did.
    """
    usable = np.flatnonzero(~spoiled & np.isfinite(theta).all(axis=1))
    if usable.size == 0:
        return 1.0
    pick = usable[np.unique(np.linspace(0, usable.size - 1, sample).astype(int))]
    length = int(np.min(stop[pick] - start[pick]))
    rows = start[pick][:, None] + np.arange(length)[None, :]
    phi = columns[rows][:, :, :5]
    target = columns[rows][:, :, 5]
    residual = target - np.einsum("wri,wi->wr", phi, theta[pick])
    if trend and length > 2:  # noqa: PLR2004 - a line needs two points and a residual
        tau = np.arange(length) - (length - 1) / 2
        residual = residual - residual.mean(axis=1, keepdims=True)
        residual -= np.outer(residual @ tau / (tau @ tau), tau)
    return residual_inflation(residual)


def free_response(settings: SubsystemSettings, samples: int) -> FloatArray:
    """The prefilter's free responses (ωc τ)^k e^(-ωc τ), k = 0, 1, 2, from a restart on.

    Whatever happened before a restart reaches the filtered equation after it only through
    the prefilter's state, that is as a combination of these three functions of the time τ
    since the restart: fitting them as extra regressors removes the pre-restart data exactly.
    """
    wc = 2 * math.pi * settings.ct_prefilter_hz
    x = wc * np.arange(samples) / settings.rate_hz
    return np.column_stack([x**k * np.exp(-x) for k in range(3)])


def refit_stiffness(
    columns: FloatArray,
    before: FloatArray,
    step: int,
    stop: NDArray[np.int64],
    settings: SubsystemSettings,
) -> SpanFit:
    """Refit only the stiffness a0 on the samples [step, stop) after a friction step.

    A friction step changes the tire's stiffness term and nothing else: in both models
    a1 (damping), b1 and b0 (motor gain, relaxation) are properties of the vehicle and its
    speed. So they are held at `before` ([a1, a0, b1, b0, c] of a window before the step)
    and only a0, the offset and the prefilter's free responses (`free_response`)
    are fitted to the new data: one physical unknown instead of five, which is what lets
    a fraction of a steering window pin f0 down. Spans are the samples [step, stop) for
    each stop, all starting at the step.
    """
    a1, _, b1, b0, _ = before
    lengths = stop - step  # samples since the step of each span
    seg = columns[step : step + int(lengths.max())]
    own = seg[:, 5] - a1 * seg[:, 0]  # s²Fy + a1 sFy = a0 Fy + b1 sFu + b0 Fu + c + free
    target = own - b1 * seg[:, 2] - b0 * seg[:, 3]
    # z: regressors [Fy, 1, three free responses], then the target, then `own`
    z = np.column_stack([seg[:, 1], seg[:, 4], free_response(settings, seg.shape[0]), target, own])
    moments = span_moments(z, np.zeros(stop.size, dtype=np.int64), lengths)
    regressors = [0, 1, 2, 3, 4]
    full = solve_moments(moments, regressors, 5)
    alone = solve_moments(moments, regressors, 6)
    # the residuals' colour, measured on the longest span (all of `seg`)
    residual = z[:, 5] - z[:, :5] @ full.theta[int(np.argmax(lengths))]
    inflation = residual_inflation(residual[None, :]) if np.isfinite(residual).all() else 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        share = 1.0 - full.residual_variance / alone.residual_variance
        a0 = full.theta[:, 0]
        freq, damping = continuous_mode(np.full(a0.size, a1), a0)
        sd = freq * np.sqrt(full.covariance[:, 0, 0] * inflation) / (2 * a0)
    held = np.broadcast_to([a1, b1, b0], (a0.size, 3))
    theta = np.column_stack([held[:, 0], a0, held[:, 1:], full.theta[:, 1]])
    return SpanFit(freq, sd, damping, share, moments.spoiled, theta)
