"""Signals of a channel map from their sources: unit conversion, derived rates and means.

A rate is the Savitzky-Golay derivative (polynomial order 2) of its source resampled onto a
uniform clock at the source's median interval, over a window of `smoothing_s` (an odd number
of samples, at least 3): the least-squares slope of a parabola through that window, which
passes a sinusoid of frequency f with a gain within 1 % while f · window < 0.1 and removes
the quantisation noise of a logged angle above it. A mean averages its sources after linear
interpolation onto the first source's timestamps, within the span all of them cover.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from trfc.errors import ChannelError
from trfc.parsers.channels import ChannelMap, ChannelSpec
from trfc.parsers.series import FloatArray, LogData, TimeSeries
from trfc.parsers.signal_kinds import describe, describe_source
from trfc.parsers.signals import CANONICAL_SIGNALS
from trfc.parsers.units import factor_to_si

SAVGOL_ORDER = 2
"""Polynomial order of the Savitzky-Golay rate."""


@dataclass(frozen=True)
class SourceSeries:
    """One source as the log has it, before conversion to SI."""

    time_s: FloatArray
    """Timestamps from the start of the log [s], increasing."""
    values: FloatArray
    """Values [`unit`]."""
    unit: str | None
    """Unit the log states (DBC signal or MDF channel unit); None if it states none."""


Fetch = Callable[[ChannelSpec], SourceSeries]
"""Reads one source entry (message/signal, channel, topic or column) of a map."""


def build_signal(spec: ChannelSpec, fetch: Fetch, *, log: str) -> TimeSeries:
    """The canonical signal `spec` describes, from the sources `fetch` reads, in SI units.

    Raises:
        ChannelError: a unit cannot be converted, or a derived channel's sources are too short.
    """
    canonical = CANONICAL_SIGNALS[spec.name].unit
    if spec.derive == "rate":
        time_s, values = rate(
            _si(spec.inputs[0], fetch, _integral_unit(canonical), log=log),
            smoothing_s=float(spec.smoothing_s or 0.0),
            what=f"{log}: {spec.name}",
        )
        values = values * spec.scale
    elif spec.derive == "mean":
        time_s, values = mean([_si(s, fetch, canonical, log=log) for s in spec.inputs])
        values = values * spec.scale
    else:
        time_s, values = _si(spec, fetch, canonical, log=log)
    return TimeSeries(spec.name, canonical, time_s, values, describe(spec))


def _integral_unit(unit: str) -> str:
    """The unit whose rate is `unit`: rad/s → rad."""
    return unit.removesuffix("/s") if unit.endswith("/s") else unit


def _si(spec: ChannelSpec, fetch: Fetch, unit: str, *, log: str) -> tuple[FloatArray, FloatArray]:
    source = fetch(spec)
    factor = spec.scale
    if spec.file_unit:
        stated = spec.unit or source.unit or None
        what = f"{log}: {describe_source(spec)} ({spec.name})"
        factor *= factor_to_si(stated, unit, what=what)
    return source.time_s, source.values * factor


def rate(
    series: tuple[FloatArray, FloatArray], *, smoothing_s: float, what: str
) -> tuple[FloatArray, FloatArray]:
    """Savitzky-Golay derivative of (time [s], values) on a uniform clock (module docstring).

    Raises:
        ChannelError: fewer than three samples, or no time between them.
    """
    from scipy.signal import savgol_filter  # noqa: PLC0415 - scipy.signal takes seconds to import

    time_s, values = series
    if time_s.size < 3:  # noqa: PLR2004
        raise ChannelError(f"{what}: a rate needs at least 3 samples, the source has {time_s.size}")
    period = float(np.median(np.diff(time_s)))
    if not period > 0:
        raise ChannelError(f"{what}: the source's samples have no time between them")
    grid = time_s[0] + period * np.arange(int((time_s[-1] - time_s[0]) / period) + 1)
    uniform = np.interp(grid, time_s, values)
    window = max(3, round(smoothing_s / period) | 1)
    window = min(window, grid.size if grid.size % 2 else grid.size - 1)
    order = min(SAVGOL_ORDER, window - 1)
    derivative = savgol_filter(uniform, window, order, deriv=1, delta=period, mode="interp")
    return grid, np.asarray(derivative, dtype=float)


def mean(sources: list[tuple[FloatArray, FloatArray]]) -> tuple[FloatArray, FloatArray]:
    """Average of the sources on the first one's timestamps, where all of them have data."""
    start = max(float(t[0]) for t, _ in sources)
    end = min(float(t[-1]) for t, _ in sources)
    base = sources[0][0]
    time_s = base[(base >= start) & (base <= end)]
    stack = np.vstack([np.interp(time_s, t, v) for t, v in sources])
    return time_s, stack.mean(axis=0)


def read_with_derived(
    read: Callable[[ChannelMap | None], LogData], channel_map: ChannelMap
) -> LogData:
    """Read a log whose reader knows only plain entries, then add the derived channels.

    The plain entries are read in one pass; each source of a derived channel in one more (the
    formats this serves, MCAP and CSV, read a signal per entry name).
    """
    plain = {n: s for n, s in channel_map.items() if s.derive is None}
    data = read(plain)
    signals = dict(data.signals)
    for name, spec in channel_map.items():
        if spec.derive is None:
            continue

        def fetch(source: ChannelSpec, name: str = name) -> SourceSeries:
            inner = dataclasses.replace(source, name=name, unit=None, scale=1.0)
            series = read({name: inner}).signals[name]
            return SourceSeries(series.time_s, series.values, None)

        signals[name] = build_signal(spec, fetch, log=data.name)
    return dataclasses.replace(data, signals=signals)
