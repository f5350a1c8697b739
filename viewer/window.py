"""What the dashboard shows of one window: model responses, the H1 band, gates against thresholds.

Pure functions of what the results folder holds (`trfc.viewer.folder.Results`); the
dashboard only sends their output to the browser.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.identification.modes import Flag, TransferModel
from trfc.reports.spectra import Spectra, WindowTable

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

BAND_SIGMAS = 2.0
"""Half-width of the H1 band in standard errors (about 95 %)."""


def model_response(model: TransferModel, row: int, frequency_hz: FloatArray) -> ComplexArray:
    """The fitted model of window `row` at `frequency_hz` [rad/s per A] (NaN if not fitted)."""
    num, den = model.numerator[row], model.denominator[row]
    if not (np.isfinite(num).all() and np.isfinite(den).all()):
        return np.full(frequency_hz.size, np.nan, dtype=np.complex128)
    omega = 2 * np.pi * frequency_hz
    if model.domain == "s":
        s = 1j * omega
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.asarray(np.polyval(num, s) / np.polyval(den, s), dtype=np.complex128)
    rate = float(model.rate_hz or math.nan)
    zinv = np.exp(-1j * omega / rate)
    powers_num = zinv[:, None] ** np.arange(num.size)[None, :]
    powers_den = zinv[:, None] ** np.arange(den.size)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray((powers_num @ num) / (powers_den @ den), dtype=np.complex128)


def h1_band(
    magnitude: FloatArray, coherence: FloatArray, segments: int
) -> tuple[FloatArray, FloatArray]:
    """Lower and upper edge of the H1 magnitude's random-error band [rad/s per A].

    The normalised random error of |H1| from n averages is ε = √(1 - γ²) / (|γ| √(2n))
    (Bendat and Piersol, Random Data, eq. 9.90); the band is |H1| · exp(±2ε), which is
    |H1| (1 ± 2ε) for small ε and stays positive on a log axis. Half-overlapping Hann
    segments are not fully independent, so taking n = the number of segments is cautious.
    """
    gamma2 = np.clip(np.asarray(coherence, dtype=np.float64), 1e-6, 1.0)
    n = max(segments, 1)
    eps = np.sqrt((1 - gamma2) / (2 * n * gamma2))
    mag = np.asarray(magnitude, dtype=np.float64)
    return mag * np.exp(-BAND_SIGMAS * eps), mag * np.exp(BAND_SIGMAS * eps)


def zeta_std(model: TransferModel | None, row: int) -> float:
    """Standard uncertainty of ζ = a1 / (2√a0) from the covariance of [a1, a0] (NaN if none)."""
    if model is None or model.domain != "s" or model.denominator_cov is None:
        return math.nan
    a1, a0 = float(model.denominator[row, 1]), float(model.denominator[row, 2])
    if not a0 > 0:
        return math.nan
    grad = np.array([1 / (2 * math.sqrt(a0)), -a1 / (4 * a0**1.5)])
    var = float(grad @ model.denominator_cov[row] @ grad)
    return math.sqrt(var) if var >= 0 else math.nan


def model_f0(model: TransferModel | None, row: int) -> float:
    """√a0 / 2π of a continuous model, also where the window was refused [Hz] (NaN if none)."""
    if model is None or model.domain != "s":
        return math.nan
    a0 = float(model.denominator[row, 2])
    return math.sqrt(a0) / (2 * math.pi) if a0 > 0 else math.nan


def spectrum_row(spectra: Spectra, time_s: float) -> int:
    """The spectra row nearest to `time_s` (long logs keep only some windows' spectra)."""
    return int(np.argmin(np.abs(spectra.time_s - time_s)))


@dataclass(frozen=True)
class Gate:
    """One validity check of a window: what was measured, against what."""

    flag: str
    """The flag it raises, lower case (``low_excitation``)."""
    what: str
    """What was measured, with its unit."""
    value: float
    """The window's value (NaN: not measured)."""
    threshold: str
    """The rule, e.g. ``≥ 0.058``."""
    raised: bool
    """True where the window carries the flag."""


def gates(windows: WindowTable, row: int, method: str) -> list[Gate]:
    """The checks that decide whether window `row` is kept by `method`, with their values.

    The shared gates (excitation, yaw rate, speed) and the method's own (input share for ct
    and arx, band coherence for spectral, f0 in the band).
    """
    th, g = windows.thresholds, windows.gates
    track = windows.methods[method]
    flags = int(track.flags[row])

    def raised(flag: Flag) -> bool:
        return bool(flags & flag)

    out = [
        Gate(
            "low_excitation",
            "current std [A]",
            float(g["input_std_a"][row]),
            f"≥ {th.excitation_a:.3g}",
            raised(Flag.LOW_EXCITATION),
        )
    ]
    if np.isfinite(g["yaw_rate_max"]).any():
        out.append(
            Gate(
                "not_straight",
                "peak yaw rate [rad/s]",
                float(g["yaw_rate_max"][row]),
                f"≤ {th.max_yaw_rate:.3g}",
                raised(Flag.NOT_STRAIGHT),
            )
        )
    if np.isfinite(g["speed_mean_mps"]).any():
        unsteady = raised(Flag.SPEED_NOT_STEADY)
        out.append(
            Gate(
                "speed_not_steady",
                "mean speed [m/s]",
                float(g["speed_mean_mps"][row]),
                f"≥ {th.min_speed_mps:.3g}",
                unsteady and float(g["speed_mean_mps"][row]) < th.min_speed_mps,
            )
        )
        out.append(
            Gate(
                "speed_not_steady",
                "abs. acceleration [m/s²]",
                abs(float(g["acceleration_mps2"][row])),
                f"≤ {th.max_acceleration_mps2:.3g}",
                unsteady and abs(float(g["acceleration_mps2"][row])) > th.max_acceleration_mps2,
            )
        )
    if method == "spectral":
        out.append(
            Gate(
                "low_coherence",
                "band-mean γ² [1]",
                float(track.quality[row]),
                f"≥ {th.min_coherence:.3g}",
                raised(Flag.LOW_COHERENCE),
            )
        )
    else:
        out.append(
            Gate(
                "poor_fit",
                "input share [1]",
                float(track.quality[row]),
                f"≥ {th.min_input_share:.3g}",
                raised(Flag.POOR_FIT),
            )
        )
    f0 = float(track.f0_hz[row])
    if not np.isfinite(f0):
        f0 = model_f0(track.model, row)
    lo, hi = th.band_hz
    out.append(Gate("no_mode", "model f0 [Hz]", f0, f"in {lo:g}-{hi:g}", raised(Flag.NO_MODE)))
    return out


OTHER_FLAGS = {
    Flag.NOT_COVERED: "the window starts before the log",
    Flag.GAP: "samples missing in the window (or the prefilter settling after a gap)",
    Flag.NO_SIGNAL: "the log lacks this subsystem's signals",
}
"""Flags that compare no value: what they mean."""


def other_flags(windows: WindowTable, row: int, method: str) -> list[str]:
    """The window's flags that no value decides, as text."""
    flags = int(windows.methods[method].flags[row])
    return [f"{(f.name or '').lower()}: {text}" for f, text in OTHER_FLAGS.items() if flags & f]
