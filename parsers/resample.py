"""Put chosen signals on one uniform clock: anti-alias, interpolate, and keep gaps out.

Each signal is split at its gaps (intervals over `GAP_PERIODS` of its median period). A run
sampled faster than the target is first brought to a uniform clock at its own rate and
low-passed with a zero-phase Butterworth filter below the target Nyquist frequency (zero
phase, so input and output keep their relative phase, which the FRF depends on); then every
run is linearly interpolated at the target instants it covers. Target samples inside a gap
are NaN and marked invalid: they are never interpolated over.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.errors import LogFormatError, UsageError
from trfc.parsers import dsp
from trfc.parsers.series import GAP_PERIODS, TimeSeries
from trfc.parsers.zero_phase import around, filtered_on_clock

FloatArray = NDArray[np.float64]

ANTI_ALIAS_FRACTION = 0.8
"""Anti-alias cut-off as a fraction of the target Nyquist frequency."""
ANTI_ALIAS_ORDER = 6
"""Butterworth order (doubled by the forward-backward pass)."""
DECIMATION_MARGIN = 1.25
"""A source faster than this times the target rate is low-passed first."""
CLOCK_SAMPLES_PER_LOGGED = 1000
"""At most this many clock samples per logged sample (of the longest signal): more means
the stamps span far more time than the samples could cover."""
CLOCK_SLACK = 100_000
"""Clock samples always allowed, whatever the sample count (short logs, slow signals)."""


@dataclass(frozen=True)
class Gap:
    """An interval in which a signal has no samples."""

    signal: str
    """Canonical name."""
    start_s: float
    """Last sample before the gap [s]."""
    end_s: float
    """First sample after the gap [s]."""


@dataclass(frozen=True)
class UniformSignals:
    """Signals on one uniform clock."""

    rate_hz: float
    """Sample rate [Hz]."""
    start_s: float
    """Time of sample 0 [s]."""
    values: dict[str, FloatArray]
    """Values by canonical name, NaN where not valid."""
    gaps: tuple[Gap, ...]
    """Gaps found in the sources, over the whole log."""

    @property
    def n_samples(self) -> int:
        """Number of samples on the clock."""
        return next(iter(self.values.values())).size if self.values else 0

    @property
    def time_s(self) -> FloatArray:
        """Sample instants [s]."""
        return self.start_s + np.arange(self.n_samples) / self.rate_hz

    @property
    def valid(self) -> NDArray[np.bool_]:
        """True where every signal has a value."""
        valid = np.ones(self.n_samples, dtype=bool)
        for v in self.values.values():
            valid &= np.isfinite(v)
        return valid


def anti_alias_sos(rate_hz: float, source_rate_hz: float) -> FloatArray:
    """The anti-alias filter of a source at `source_rate_hz` [Hz] for a clock at `rate_hz` [Hz].

    Designed once per pair of rates (a millisecond each time: a long log resampled a block
    at a time asks for it once per block and signal); each caller gets its own copy.

    Raises:
        ValueError: the cut-off is not below the source's Nyquist frequency (as
            `dsp.butter_lowpass_sos` says).
    """
    return _designed(rate_hz, source_rate_hz).copy()


@functools.lru_cache(maxsize=64)
def _designed(rate_hz: float, source_rate_hz: float) -> FloatArray:
    cutoff = ANTI_ALIAS_FRACTION * rate_hz / 2
    return dsp.butter_lowpass_sos(ANTI_ALIAS_ORDER, cutoff, source_rate_hz)


def to_uniform_clock(
    series: Sequence[TimeSeries], rate_hz: float, *, max_gap_periods: float = GAP_PERIODS
) -> UniformSignals:
    """Resample `series` onto one clock at `rate_hz` over the span they all cover.

    Raises:
        UsageError: `rate_hz` is not positive.
        LogFormatError: a signal has fewer than two samples, or the signals do not overlap.
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise UsageError(f"resampling rate {rate_hz!r} Hz must be positive")
    cleaned = [_clean(s) for s in series]
    start = max(float(t[0]) for t, _ in cleaned)
    end = min(float(t[-1]) for t, _ in cleaned)
    if end <= start:
        names = ", ".join(s.name for s in series)
        raise LogFormatError(f"the signals {names} do not overlap in time")
    n = math.floor((end - start) * rate_hz + 1e-9) + 1
    logged = max(t.size for t, _ in cleaned)
    if n > CLOCK_SAMPLES_PER_LOGGED * logged + CLOCK_SLACK:
        names = " and ".join(s.name for s in series)
        raise LogFormatError(
            f"{names} span {end - start:.6g} s with {logged} samples at most; a clock at "
            f"{rate_hz:g} Hz over that span would need {n} samples: the timestamps are "
            "implausible for the sample count (a far-off stamp, or a unit other than seconds?)"
        )
    clock = start + np.arange(n) / rate_hz
    values: dict[str, FloatArray] = {}
    gaps: list[Gap] = []
    for s, (t, v) in zip(series, cleaned, strict=True):
        out = np.full(n, np.nan)
        steps = np.diff(t)
        # the series' clock when _clean kept its stamps as they are (in order, all finite)
        period = s.clock.median_step_s if t is s.time_s else float(np.median(steps))
        breaks = np.flatnonzero(steps > max_gap_periods * period)
        gaps.extend(Gap(s.name, float(t[k]), float(t[k + 1])) for k in breaks)
        for lo, hi in zip(np.r_[0, breaks + 1], np.r_[breaks + 1, t.size], strict=True):
            fill_run(out, clock, t[lo:hi], v[lo:hi], source_period=period, rate_hz=rate_hz)
        values[s.name] = out
    return UniformSignals(rate_hz=rate_hz, start_s=start, values=values, gaps=tuple(gaps))


def _clean(s: TimeSeries) -> tuple[FloatArray, FloatArray]:
    """Finite samples, sorted, with repeated timestamps dropped (the first one kept)."""
    keep = np.isfinite(s.time_s) & np.isfinite(s.values)
    if np.count_nonzero(keep) < 2:  # noqa: PLR2004
        raise LogFormatError(
            f"{s.name} has {np.count_nonzero(keep)} finite sample(s) of {s.values.size} "
            f"(the others are NaN or ±inf); at least 2 are needed ({s.source})"
        )
    t, v = s.time_s, s.values
    if not keep.all():
        t, v = t[keep], v[keep]
    if not bool(np.all(t[1:] > t[:-1])):  # a log in order (the usual) is used as is, no copies
        order = np.argsort(t, kind="stable")
        t, v = t[order], v[order]
        first = np.r_[True, np.diff(t) > 0]
        t, v = t[first], v[first]
    if t.size < 2:  # noqa: PLR2004
        raise LogFormatError(f"{s.name} has {t.size} usable sample(s); at least 2 are needed")
    return t, v


def fill_run(
    out: FloatArray,
    clock: FloatArray,
    t: FloatArray,
    v: FloatArray,
    *,
    source_period: float,
    rate_hz: float,
) -> None:
    """Write the run (t, v) into `out` at the clock instants it covers.

    `source_period` [s] is the signal's median sample period; `rate_hz` the clock's.
    """
    # a clock instant within a millionth of a period of the run's ends is inside it (round-off)
    tol = 1e-6 / rate_hz
    lo = int(np.searchsorted(clock, t[0] - tol, side="left"))
    hi = int(np.searchsorted(clock, t[-1] + tol, side="right"))
    if hi <= lo:
        return
    source_rate = 1.0 / source_period
    if source_rate > DECIMATION_MARGIN * rate_hz and t.size > 1:
        m = math.floor((t[-1] - t[0]) * source_rate) + 1
        cutoff = ANTI_ALIAS_FRACTION * rate_hz / 2
        sos = anti_alias_sos(rate_hz, source_rate)
        # Odd extension over ten periods of the cut-off lets the edge transients die out.
        padlen = min(round(10 * source_rate / cutoff), m - 1)
        if padlen > 0:  # block by block, one copy of the run instead of five (zero_phase)
            out[lo:hi] = filtered_on_clock(
                clock[lo:hi], t, v, source_rate_hz=source_rate, sos=sos, padlen=padlen
            )
            return
        grid = t[0] + np.arange(m) / source_rate
        t, v = grid, around(grid, t, v)
    out[lo:hi] = around(clock[lo:hi], t, v)
