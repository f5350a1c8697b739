"""Sanity gates: refuse a natural frequency that would be confident and wrong.

The methods fit whatever they are given. Two ways of giving them the wrong thing pass every
per-window check and come out as a plausible, precise, wrong μ (issue 12):

- signals sampled too slowly for the search band: a 20 Hz wheel speed for a 5-50 Hz band
  aliases the mode; the fit still finds "a mode" (fused 0.29-0.60 for a true 0.8);
- current and speed swapped (or another pair of signals): the fit of current from speed
  still finds a pole pair in the band (lateral 0.41 for a true 0.8, 87 % of windows valid).

`sample_rate_problem` is checked before the fits, on the rates the signals were logged at;
`direction_problem` after them, on the whole log's frequency response at the identified f0.
Each returns a warning naming the signals (None when they pass); `identify` then refuses
every window of the subsystem with `Flag.LOW_RATE` or `Flag.IMPLAUSIBLE_DIRECTION`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray
from trfc.identification.modes import ModeTrack
from trfc.identification.settings import SubsystemSettings
from trfc.identification.spectral import welch_spectra
from trfc.identification.windows import runs
from trfc.parsers.series import TimeSeries

FloatArray = NDArray[np.float64]

MIN_SAMPLES_PER_PERIOD = 4.0
"""Logged samples per period of the band's top frequency, at least (Nyquist needs more
than 2). Measured on the paper preset (12 s drives, 10 % noise, ct): steering logged at 3x
its 5 Hz band top (15 Hz) reads f0 13 % low at μ 0.8 with 78 % of windows valid; at 4x
(20 Hz) within 2 %. The wheel at 2x its 50 Hz top (100 Hz) reads 2.5 % low, at 4x
(200 Hz) within 0.3 %."""
DIRECTION_PEAK_RATIO = 1.0
"""|speed/current| at the identified f0 over its larger band edge, at least: the velocity
per torque of the mode peaks at f0 for any damping (DESIGN.md §1), the inverse ratio has a
notch there. Measured (both presets, μ 0.2, 0.8 and a step, noise 10-30 %, 2 seeds):
1.11-7.7 in the true direction, 0.09-0.78 swapped."""
DIRECTION_INPUT_SHARE = 0.6
"""The fit's median input share (ct or arx quality) below which the current explains too
little of the speed. Measured as above: 0.93-1.00 in the true direction, 0.05-0.54 swapped.
A log is refused only when both tests fail, so that one odd spectrum does not refuse a
good log."""
EDGE_FRACTION = 1.25
"""The band edges' response is averaged over [low, low · this] and [high / this, high]."""


def logged_rate_hz(series: TimeSeries) -> float:
    """Median sample rate of a signal as logged [Hz] (inf for a single instant)."""
    clock = series.clock  # the reader's, when its stamps are in order (then all steps count)
    if clock.increasing and series.time_s.size > 1:
        return float(1.0 / clock.median_step_s)
    steps = np.diff(series.time_s)
    steps = steps[steps > 0]
    if steps.size == 0:
        return float("inf")
    return float(1.0 / np.median(steps))


def sample_rate_problem(
    current: TimeSeries,
    speed: TimeSeries,
    settings: SubsystemSettings,
    *,
    rates: Mapping[str, float] | None = None,
) -> str | None:
    """Why the signals are logged too slowly for the search band, or None if they are not.

    `rates` [Hz] by signal name replace `logged_rate_hz` of the series (a log read block by
    block, whose series hold only their first samples).
    """
    top = settings.band_hz[1]
    need = MIN_SAMPLES_PER_PERIOD * top
    for series in (current, speed):
        rate = rates[series.name] if rates and series.name in rates else logged_rate_hz(series)
        if rate < need:
            lo, hi = settings.band_hz
            nyquist = "above" if rate > 2 * top else "at or below"
            return (
                f"{settings.name}: {series.name} is logged at {rate:.3g} Hz, too slow for the "
                f"{lo:g}-{hi:g} Hz search band ({nyquist} Nyquist; at least {need:g} Hz, "
                f"{MIN_SAMPLES_PER_PERIOD:g} samples per period of {hi:g} Hz, are needed); "
                "every window is refused (flag low_rate)"
            )
    return None


def direction_problem(
    current: FloatArray,
    speed: FloatArray,
    settings: SubsystemSettings,
    tracks: dict[str, ModeTrack],
    *,
    sources: dict[str, str],
) -> str | None:
    """Why current → speed looks like the wrong direction, or None if it looks right.

    On the whole log's Welch estimate H1 = S_uy / S_uu (current u, speed y on the analysis
    clock), |H1| at the median identified f0 is compared with the band edges; and the fit's
    median input share with `DIRECTION_INPUT_SHARE`. Both must fail.
    """
    fitted = tracks.get("ct") or tracks.get("arx")
    main = fitted or next(iter(tracks.values()), None)
    if main is None or not main.valid.any():
        return None
    f0 = float(np.median(main.f0_hz[main.valid]))
    ratio = _peak_ratio(current, speed, settings, f0)
    if not ratio < DIRECTION_PEAK_RATIO:
        return None
    share = float(np.median(fitted.quality[fitted.valid])) if fitted is not None else 0.0
    if share >= DIRECTION_INPUT_SHARE:
        return None
    return (
        f"{settings.name}: the speed/current response has no peak at the identified "
        f"{f0:.3g} Hz (|H| there is {ratio:.2f} of the band edge's) and the current explains "
        f"only {share:.0%} of the speed: current ({sources.get('input', '?')}) and speed "
        f"({sources.get('output', '?')}) look swapped or are not this subsystem's; every "
        "window is refused (flag implausible_direction)"
    )


def _peak_ratio(
    current: FloatArray, speed: FloatArray, settings: SubsystemSettings, f0_hz: float
) -> float:
    """|H1(f0)| over the larger of |H1| at the band's two edges (NaN if too little data)."""
    segment = round(settings.window_s * settings.rate_hz)
    finite = np.isfinite(current) & np.isfinite(speed)
    s_uy: complex | NDArray[np.complex128] = 0.0
    s_uu: FloatArray | float = 0.0
    freq: FloatArray | None = None
    for lo, hi in runs(finite):
        if hi - lo < segment:
            continue
        # scipy.signal.csd and welch to round-off, in one batched FFT (30x faster)
        freq, cross, auto = welch_spectra(
            current[lo:hi], speed[lo:hi], nperseg=segment, rate_hz=settings.rate_hz
        )
        s_uy = s_uy + cross * (hi - lo)
        s_uu = s_uu + auto * (hi - lo)
    if freq is None:
        return float("nan")
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.abs(np.asarray(s_uy) / np.asarray(s_uu))
    lo_hz, hi_hz = settings.band_hz

    def level(a: float, b: float) -> float:
        at = np.interp(np.geomspace(a, b, 5), freq, gain)
        return float(np.exp(np.mean(np.log(at))))

    edge = max(level(lo_hz, lo_hz * EDGE_FRACTION), level(hi_hz / EDGE_FRACTION, hi_hz))
    return float(np.interp(f0_hz, freq, gain)) / edge
