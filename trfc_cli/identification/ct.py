"""Continuous-time fit of the friction mode per window (state-variable filter method).

The mode is modelled as y/u = (b1 s + b0) / (s² + a1 s + a0), which holds for the steering
column speed (b0 ≈ 0, the relaxation pole far above the band) and for the wheel speed.
Both signals pass the same prefilter F(s) = ωc³ / (s + ωc)³, which also yields their exact
first and second derivatives, so per window

    s²F y = -a1 sF y - a0 F y + b1 sF u + b0 F u + c

is linear least squares. Then f0 = √a0 / 2π and ζ = a1 / (2√a0) directly, for lightly and
over-damped modes alike: no poles to pick.

A second measured input. On the column the driver's hands add a torque Th beside the
motor's Gm K iq (eq. 2 with Th ≠ 0), and an EPS adds assist current in proportion to it:
unmeasured, Th leaves an equation error that is correlated with both the speed and the
current, and biases a0 (the paper's vehicle on snow, whose over-damped 1 Hz mode shares its
band with the driver's corrections: f0 20 % low). Every EPS measures Th with its torsion bar
(`steer_torque`); where the log has it, it enters the fit through the same denominator,
with its own numerator: + g1 sF Th + g0 F Th. Its gain 1/Jd is not needed: the two extra
parameters are linear.
 The prefilter is discretised with a first-order
hold, which keeps the frequency scale exact for smooth signals (a bilinear map would shift
f0 by (π f0 / fs)² / 3, 0.5 % for 2 Hz at 50 Hz).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from trfc.identification import ct_solve
from trfc.identification.ct_blocks import (
    MARK_ROWS,
    ColumnStream,
    MomentStream,
    StreamState,
    column_scale,
    frames,
)
from trfc.identification.lsq import (
    WindowMoments,
    residual_inflation,
    solve_moments,
    span_moments,
)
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
from trfc.parsers import dsp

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
    ad, bd, cd, dd = dsp.cont2discrete_foh(a, b, c, d, 1.0 / rate_hz)
    bank = []
    for k in range(3):
        num, den = dsp.ss2tf(ad, bd, cd[k : k + 1], dd[k : k + 1])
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
            part = dsp.lfilter(num, den, run)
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
    """Parameters [a1, a0, b1, b0, c] per span, then the torque's [g1, g0] where a second
    input was fitted, shape (spans, 5) or (spans, 7)."""
    a_covariance: FloatArray | None = None
    """Covariance of [a1, a0] per span, shape (spans, 2, 2) [1/s², 1/s³; 1/s³, 1/s⁴]."""


TARGET = 5
"""Column of the regression target s²Fy; the torque's columns, if any, follow it."""
PHYSICAL = 5
"""Parameters [a1, a0, b1, b0, c] of the plain model."""


def regression_columns(
    u: FloatArray,
    y: FloatArray,
    settings: SubsystemSettings,
    *,
    torque: FloatArray | None = None,
    settling: bool = True,
) -> FloatArray:
    """Columns [-sFy, -Fy, sFu, Fu, 1, s²Fy] of the continuous-time regression, per sample.

    With a second measured input `torque` [N m] on the same inertia, its columns
    [sF Th, F Th] follow (`fit_spans` then fits them beside the current's).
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
    columns = [-fy[1], -fy[0], fu[1], fu[0], np.ones(u.size), fy[2]]
    if torque is not None:
        ft = filtered(torque - np.nanmean(torque), bank, settle)
        columns += [ft[1], ft[0]]
    return np.column_stack(columns)


def regression_frames(
    u: FloatArray,
    y: FloatArray,
    settings: SubsystemSettings,
    start: NDArray[np.int64],
    length: int,
    *,
    torque: FloatArray | None = None,
) -> FloatArray:
    """`regression_columns` of the spans [start, start + length) (`start` ascending) only.

    Shape (spans, length, columns); the same numbers, bit for bit, without the whole
    record's columns (made a stretch at a time, `ct_blocks.ColumnStream`).
    """
    bank = prefilter_bank(settings.rate_hz, settings.ct_prefilter_hz)
    settle = math.ceil(
        SETTLING_TIME_CONSTANTS * settings.rate_hz / (2 * math.pi * settings.ct_prefilter_hz)
    )
    signals = [u, y] if torque is None else [u, y, torque]
    return frames(ColumnStream(signals, bank, settle), start, length)


def torque_columns(columns: FloatArray) -> list[int]:
    """Indices of a second input's columns in `regression_columns` output (none: [])."""
    return list(range(TARGET + 1, columns.shape[1]))


def model_columns(columns: FloatArray, *, zero_dc: bool = False) -> list[int]:
    """The regressors of the fit: [a1, a0, b1, b0, c] and a second input's [g1, g0].

    With `zero_dc` the inputs' F u terms (b0, g0) are left out: the speed responds to the
    input's derivative only, as the column's does (eq. 2: a constant torque turns the
    column until the aligning torque balances it, then it stands still; the transfer
    function has a zero at s = 0 for any τ, Jd, Bd, kα).
    """
    return _model_columns(columns.shape[1], zero_dc=zero_dc)


def _model_columns(n_columns: int, *, zero_dc: bool) -> list[int]:
    """`model_columns` of regression columns numbering `n_columns`."""
    second = list(range(TARGET + 1, n_columns))
    if zero_dc:
        return [0, 1, 2, 4, *second[:1]]
    return [0, 1, 2, 3, 4, *second]


def _full_layout(theta: FloatArray, regressors: list[int], n_columns: int) -> FloatArray:
    """Parameters in the layout [a1, a0, b1, b0, c(, g1, g0)], zero where not fitted."""
    layout = [0, 1, 2, 3, 4, *range(TARGET + 1, n_columns)]
    out = np.zeros((theta.shape[0], len(layout)))
    for k, column in enumerate(regressors):
        out[:, layout.index(column)] = theta[:, k]
    return out


def fit_spans(
    columns: FloatArray,
    start: NDArray[np.int64],
    stop: NDArray[np.int64],
    *,
    sample: int,
    trend: bool = False,
    zero_dc: bool = False,
) -> SpanFit:
    """Fit every span [start, stop) of the regression `columns` at once.

    `zero_dc`: no F u terms (`model_columns`).

    The residual inflation for coloured residuals is measured on up to `sample` spans.
    With `trend` a linear trend local to each span (`lsq.span_moments`) is added where it
    explains significantly more: where the drop of the residual sum of squares, over the
    residual variance and the inflation, exceeds `TREND_CHI2` (a χ² test with one degree of
    freedom at 0.1 %). `theta` keeps the five model parameters.
    """
    regressors = model_columns(columns, zero_dc=zero_dc)
    solved = _solve(span_moments(columns, start, stop, trend=trend), regressors, trend=trend)

    def inflation(theta: FloatArray, *, with_trend: bool) -> float:
        pick = _inflation_pick(solved.spoiled, theta, sample)
        if pick is None:
            return 1.0
        length = int(np.min(stop[pick] - start[pick]))
        framed = columns[start[pick][:, None] + np.arange(length)[None, :]]
        return _inflation_of(framed, theta[pick], used=regressors, trend=with_trend)

    return _combine(solved, regressors, columns.shape[1], inflation)


BLOCK_WINDOWS = 4096
"""Windows whose ct fits are made at once (`ct_track`): the results do not depend on it
(bit-identical), the working memory does (about 3 MiB per 1000 windows)."""


def _fit_record(
    signals: list[FloatArray],
    settings: SubsystemSettings,
    start: NDArray[np.int64],
    stop: NDArray[np.int64],
    *,
    block: int | None = None,
) -> SpanFit:
    """`fit_spans(regression_columns(*signals), start, stop, ...)` of `ct_track`, by blocks.

    The columns are made `block` windows at a time (`ct_blocks`), three times over: for
    their scales, for the window moments and fits, and for the residuals of the inflation
    sample chosen from all the fits. Bit-identical to the whole-record computation for any
    `block` (default `BLOCK_WINDOWS`; start ascending, as windows are).
    """
    block = block or BLOCK_WINDOWS
    bank = prefilter_bank(settings.rate_hz, settings.ct_prefilter_hz)
    settle = math.ceil(
        SETTLING_TIME_CONSTANTS * settings.rate_hz / (2 * math.pi * settings.ct_prefilter_hz)
    )

    def stream() -> ColumnStream:
        return ColumnStream(signals, bank, settle)

    # the moments' pass keeps its states, from which the inflation sample's frames start
    columns = ColumnStream(signals, bank, settle, marks=MARK_ROWS)
    n_columns = columns.n_columns
    regressors = _model_columns(n_columns, zero_dc=settings.ct_zero_dc)
    trend = settings.ct_trend
    moments = MomentStream(column_scale(stream()), trend=trend)
    kept = np.empty((0, n_columns))  # the columns of [position - kept rows, position)
    # filled block by block (parts joined at the end were held twice)
    none = _solve(moments.moments(kept, start[:0], start[:0], 0), regressors, trend=trend)
    solved = none.sized(start.size)
    # no block of one window after others: numpy's batched products of a single matrix
    # round differently from those of many (seen in the last digit of a variance)
    edges = [*range(0, start.size, block), start.size]
    if len(edges) > 2 and edges[-1] - edges[-2] == 1:  # noqa: PLR2004 - two edges: one block
        del edges[-2]
    for lo, hi in itertools.pairwise(edges):
        part_start, part_stop = start[lo:hi], stop[lo:hi]
        following = start[hi] if hi < start.size else int(part_stop.max())
        end = max(int(part_stop.max()), int(following))
        kept = kept[moments.first - (columns.position - kept.shape[0]) :]
        kept = np.concatenate([kept, columns.advance(end)])
        fits = moments.moments(kept, part_start, part_stop, int(following))
        solved.put(lo, _solve(fits, regressors, trend=trend))

    # the inflation samples of the plain and the trend fits (mostly the same windows),
    # framed in one pass
    fitted = {False: solved.theta} | ({} if solved.trend is None else {True: solved.trend.theta})
    picks = {
        k: _inflation_pick(solved.spoiled, theta, INFLATION_SAMPLE) for k, theta in fitted.items()
    }
    framed = _sample_frames(stream, start, stop, picks, columns.states)

    def inflation(theta: FloatArray, *, with_trend: bool) -> float:
        pick = picks[with_trend]
        if pick is None:
            return 1.0
        return _inflation_of(framed[with_trend], theta[pick], used=regressors, trend=with_trend)

    return _combine(solved, regressors, n_columns, inflation)


def _sample_frames(
    stream: Callable[[], ColumnStream],
    start: NDArray[np.int64],
    stop: NDArray[np.int64],
    picks: dict[bool, NDArray[np.int64] | None],
    states: list[StreamState],
) -> dict[bool, FloatArray]:
    """The columns of the spans each of `picks` chose, as long as its shortest span.

    One pass of a `stream()` over the spans of all picks where they are equally long
    (windows are), from the latest of `states` before each: the same numbers as each
    pick framed alone from the record's start.
    """
    chosen = {k: pick for k, pick in picks.items() if pick is not None}
    if not chosen:
        return {}
    every = np.unique(np.concatenate(list(chosen.values())))
    lengths = stop[every] - start[every]
    if np.any(lengths != lengths[0]):  # spans of different lengths: one pass per pick
        return {
            k: frames(stream(), start[pick], int(np.min(stop[pick] - start[pick])), states=states)
            for k, pick in chosen.items()
        }
    framed = frames(stream(), start[every], int(lengths[0]), states=states)
    return {k: framed[np.searchsorted(every, pick)] for k, pick in chosen.items()}


@dataclass(frozen=True)
class _Solved:
    """What `fit_spans` keeps of each span's solves until the inflation is known."""

    theta: FloatArray
    """Parameters of the regressors, shape (spans, regressors)."""
    cov_a: FloatArray
    """Covariance of [a1, a0] before the inflation, shape (spans, 2, 2)."""
    residual: FloatArray
    """Residual variance [(rad/s³)²]."""
    residual_own: FloatArray
    """Residual variance of the output's own dynamics alone [(rad/s³)²]."""
    spoiled: NDArray[np.bool_]
    """True where the span holds missing or settling samples."""
    rows: NDArray[np.int64]
    """Samples per span."""
    trend: _Solved | None = None
    """The same with the span's own linear trend (`fit_spans(trend=True)`)."""

    def sized(self, n: int) -> _Solved:
        """Room for `n` spans of this one's shapes (filled by `put`)."""

        def room(x: NDArray[Any]) -> NDArray[Any]:
            return np.empty((n, *x.shape[1:]), dtype=x.dtype)

        return _Solved(
            theta=room(self.theta),
            cov_a=room(self.cov_a),
            residual=room(self.residual),
            residual_own=room(self.residual_own),
            spoiled=room(self.spoiled),
            rows=room(self.rows),
            trend=None if self.trend is None else self.trend.sized(n),
        )

    def put(self, lo: int, part: _Solved) -> None:
        """`part`'s spans into the spans from `lo` on."""
        for f in dataclasses.fields(self)[:-1]:
            mine = getattr(part, f.name)
            getattr(self, f.name)[lo : lo + mine.shape[0]] = mine
        if self.trend is not None and part.trend is not None:
            self.trend.put(lo, part.trend)


def _solve(moments: WindowMoments, regressors: list[int], *, trend: bool) -> _Solved:
    """The solves of `fit_spans` for each span of `moments`."""
    p = len(regressors)
    second = [c for c in regressors if c > TARGET]
    # "own" keeps the torque: the share is what the current explains beyond the driver
    own = [0, 1, 4, *second]

    def solved(extra: list[int]) -> _Solved:
        # lsq.solve_moments's numbers, only those kept (ct_solve)
        full = ct_solve.fit(moments, [*regressors, *extra], TARGET)
        return _Solved(
            theta=full.theta[:, :p].copy(),
            cov_a=full.cov_a,
            residual=full.residual_variance,
            residual_own=ct_solve.residual_variance(moments, [*own, *extra], TARGET),
            spoiled=moments.spoiled,
            rows=moments.rows,
        )

    plain = solved([])
    if not trend:
        return plain
    line = moments.sums.shape[1] - 1  # span_moments puts the trend column after the given ones
    return dataclasses.replace(plain, trend=solved([line]))


def _combine(
    solved: _Solved,
    regressors: list[int],
    n_columns: int,
    inflation_of: Callable[..., float],
) -> SpanFit:
    """`fit_spans`'s result from the solves and the inflation measured on a sample."""
    p = len(regressors)
    inflation: float | FloatArray = inflation_of(solved.theta, with_trend=False)
    theta, cov_a = solved.theta, solved.cov_a
    residual, residual_own = solved.residual, solved.residual_own
    line = solved.trend
    if line is not None:
        rows = solved.rows.astype(np.float64)
        ssr_plain = solved.residual * (rows - p)
        ssr_trend = line.residual * (rows - p - 1)
        inflation_trend = inflation_of(line.theta, with_trend=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            statistic = (ssr_plain - ssr_trend) / line.residual / inflation_trend
        # the trend only where the window needs it: a sixth parameter costs precision
        use = statistic > TREND_CHI2
        inflation = np.where(use, inflation_trend, inflation)
        theta = np.where(use[:, None], line.theta, theta)
        cov_a = np.where(use[:, None, None], line.cov_a, cov_a)
        residual = np.where(use, line.residual, residual)
        residual_own = np.where(use, line.residual_own, residual_own)
    theta = _full_layout(theta, regressors, n_columns)
    with np.errstate(invalid="ignore", divide="ignore"):
        # Share of what the output's own dynamics leave unexplained that the current
        # explains: near 0 when speed and current are unrelated, whatever R² says.
        share = 1.0 - residual / residual_own
        a1, a0 = theta[:, 0], theta[:, 1]
        freq, damping = continuous_mode(a1, a0)
        # δf0 = f0 · δa0 / (2 a0): first-order propagation of the a0 variance.
        sd = freq * np.sqrt(cov_a[:, 1, 1] * inflation) / (2 * a0)
    cov_a = cov_a * np.reshape(inflation, (-1, 1, 1))
    return SpanFit(freq, sd, damping, share, solved.spoiled, theta, cov_a)


def ct_track(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    base_flags: FlagArray,
    *,
    torque: FloatArray | None = None,
) -> ModeTrack:
    """Natural frequency per window by the continuous-time fit (`torque`: a second input).

    The fits are made `BLOCK_WINDOWS` windows at a time (`_fit_record`): working memory
    bounded for any log length, the numbers those of one fit of the whole record.
    """
    covered = windows.covered
    start = windows.start_index[covered]
    signals = [u, y] if torque is None else [u, y, torque]
    spans = _fit_record(signals, settings, start, start + windows.length)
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


def _inflation_pick(
    spoiled: NDArray[np.bool_], theta: FloatArray, sample: int
) -> NDArray[np.int64] | None:
    """Up to `sample` evenly spread spans with a fit, for the residual inflation (None: none)."""
    usable = np.flatnonzero(~spoiled & np.isfinite(theta).all(axis=1))
    if usable.size == 0:
        return None
    return np.asarray(usable[np.unique(np.linspace(0, usable.size - 1, sample).astype(int))])


def _inflation_of(
    framed: FloatArray, theta: FloatArray, *, used: list[int], trend: bool = False
) -> float:
    """Residual variance inflation of the spans' columns `framed` (spans, rows, columns).

    `theta` holds the parameters of the regressor columns `used`, in that order.

    With `trend`, each span's residual has its own straight line removed, as the fit did.
    """
    length = framed.shape[1]
    phi = framed[:, :, used]
    target = framed[:, :, TARGET]
    residual = target - np.einsum("wri,wi->wr", phi, theta)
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
    speed. So they are held at `before` ([a1, a0, b1, b0, c] of a window before the step,
    then a second input's [g1, g0] where `columns` have one) and only a0, the offset and
    the prefilter's free responses (`free_response`) are fitted to the new data: one
    physical unknown instead of five, which is what lets a fraction of a steering window
    pin f0 down. Spans are the samples [step, stop) for
    each stop, all starting at the step.
    """
    a1, _, b1, b0, _ = before[:PHYSICAL]
    lengths = stop - step  # samples since the step of each span
    seg = columns[step : step + int(lengths.max())]
    second = torque_columns(columns)
    own = seg[:, TARGET] - a1 * seg[:, 0]  # s²Fy + a1 sFy = a0 Fy + b1 sFu + b0 Fu + c + free
    if second and before.size > PHYSICAL:  # the torque's gains are the column's, held too
        own = own - seg[:, second] @ before[PHYSICAL : PHYSICAL + len(second)]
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
