"""What every identification method returns: a natural-frequency track with flags.

Flags say why a window got no number; they combine (a window can be both in a gap and
badly excited). In result files they are written as names joined by ``|``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntFlag

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
FlagArray = NDArray[np.int64]


class Flag(IntFlag):
    """Reasons an estimate was refused."""

    NOT_COVERED = 1
    """The window reaches before the log's start (the estimator is still filling)."""
    GAP = 2
    """The window holds samples missing from the log (or a filter settling after them)."""
    LOW_EXCITATION = 4
    """Too little motor-current variation to identify anything."""
    NOT_STRAIGHT = 8
    """Yaw rate too large: not straight driving."""
    SPEED_NOT_STEADY = 16
    """Vehicle speed varies too much, or is too low, in the window."""
    NO_MODE = 32
    """No natural frequency inside the search band."""
    LOW_COHERENCE = 64
    """Input and output are not coherent enough in the band (spectral method)."""
    POOR_FIT = 128
    """The model explains too little of the output."""
    OUT_OF_RANGE = 256
    """The friction coefficient from this frequency is outside the physical range."""
    NO_SIGNAL = 512
    """The log does not have this subsystem's signals."""
    AFTER_STEP = 1024
    """A friction step was detected less than the restart time ago: too little data after it."""
    LOW_RATE = 2048
    """The current or speed is logged too slowly for the search band (`sanity`)."""
    IMPLAUSIBLE_DIRECTION = 4096
    """The speed/current response has no peak at f0 and the current explains little: the
    signals look swapped, or are not this subsystem's (`sanity`)."""
    IN_CURVE = 8192
    """Cornering (lateral acceleration, yaw rate × speed or steering angle) in or just before
    the window: the tire is past its linear range, its stiffness lower than on the straight."""
    HANDS_ON = 16384
    """The driver's torque (torsion bar) varies more than the setting in the window
    (`max_hands_on_torque_nm`; off by default, where it is a second input instead)."""


MIN_INPUT_SHARE = 0.2
"""A fit whose current (input) terms explain less than this share of what the output's own
dynamics leave unexplained is refused as POOR_FIT (ct and arx)."""


def flag_names(flags: FlagArray) -> list[str]:
    """Flag bits as text per window: ``""`` or names such as ``gap|low_excitation``."""
    names = [(int(f), (f.name or "").lower()) for f in Flag]
    cache: dict[int, str] = {}
    out = []
    for value in flags.tolist():
        if value not in cache:
            cache[value] = "|".join(name for bit, name in names if value & bit)
        out.append(cache[value])
    return out


@dataclass(frozen=True)
class TransferModel:
    """The model each window's fit identified: speed over current, as polynomials.

    Continuous (``domain == "s"``): H(s) = (b1 s + b0) / (s² + a1 s + a0), coefficients
    highest power first (``numerator`` [b1, b0], ``denominator`` [1, a1, a0]). Discrete
    (``domain == "z"``, sampled at `rate_hz`): H = Σ b_k z^-k / Σ a_k z^-k with
    ``numerator`` [b0 .. b_n] and ``denominator`` [1, a1 .. a_n]. Rows are estimate times;
    NaN where nothing was fitted. Kept for refused windows too: a bad fit can be seen.
    """

    domain: str
    """``s`` (continuous) or ``z`` (discrete)."""
    numerator: FloatArray
    """Numerator coefficients per window, shape (windows, terms) [rad/s per A, in s or z]."""
    denominator: FloatArray
    """Denominator coefficients per window, shape (windows, terms), leading 1."""
    rate_hz: float | None = None
    """Sample rate of a discrete model [Hz]."""
    denominator_cov: FloatArray | None = None
    """Covariance of [a1, a0] per window, shape (windows, 2, 2) (continuous models)."""


@dataclass(frozen=True)
class ModeTrack:
    """Natural frequency of one subsystem by one method, one entry per estimate time."""

    method: str
    """``ct``, ``arx``, ``spectral`` or ``rls``."""
    f0_hz: FloatArray
    """Natural frequency [Hz]; NaN where flagged."""
    f0_std_hz: FloatArray
    """Standard uncertainty of `f0_hz` [Hz]."""
    zeta: FloatArray
    """Damping ratio of the mode [1]."""
    quality: FloatArray
    """Fit quality in [0, 1]: the share of the output's unexplained variation the current
    explains (ct, arx), or the band's mean coherence (spectral)."""
    flags: FlagArray
    """`Flag` bits; 0 where the estimate is valid."""
    model: TransferModel | None = None
    """The fitted model per window (ct, arx, spectral), for display against the data."""

    @property
    def valid(self) -> NDArray[np.bool_]:
        """True where the estimate is given."""
        return np.asarray(self.flags == 0, dtype=bool)


def refuse(track_f0: FloatArray, flags: FlagArray, *arrays: FloatArray) -> None:
    """Set `track_f0` and the other `arrays` to NaN wherever `flags` is not 0 (in place)."""
    bad = flags != 0
    for a in (track_f0, *arrays):
        a[bad] = np.nan


def continuous_mode(a1: FloatArray, a0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Natural frequency [Hz] and damping ratio of s² + a1 s + a0 (NaN where a0 ≤ 0)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        omega = np.sqrt(np.where(a0 > 0, a0, np.nan))
        return omega / (2 * np.pi), a1 / (2 * omega)


def dominant_discrete_mode(
    poles: NDArray[np.complex128], rate_hz: float, band_hz: tuple[float, float], peak_hz: float
) -> tuple[float, float]:
    """The pole pair of the friction mode among discrete `poles`: f0 [Hz] and ζ.

    Candidates are complex pairs and pairs of real poles (an over-damped mode, f0 = the
    geometric mean) whose frequency lies in the band; poles at Nyquist (negative real z) or
    unstable ones are ignored. Of the candidates, the one closest in log frequency to the
    model's own FRF peak `peak_hz` is the mode: a spurious lightly damped pair with a tiny
    residue does not make the FRF peak, so it is not taken.
    """
    lo, hi = band_hz
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.log(poles.astype(complex)) * rate_hz
    nyquist = np.pi * rate_hz
    stable = (s.real < 0) & (np.abs(s.imag) < 0.999 * nyquist) & np.isfinite(s)
    s = s[stable]
    candidates: list[tuple[float, float]] = []
    for p in s[s.imag > 1e-9 * rate_hz]:
        w = abs(p)
        candidates.append((w / (2 * np.pi), -p.real / w))
    real = np.sort(-s[np.abs(s.imag) <= 1e-9 * rate_hz].real)
    for i in range(real.size):
        for j in range(i + 1, real.size):
            w = float(np.sqrt(real[i] * real[j]))
            candidates.append((w / (2 * np.pi), float(real[i] + real[j]) / (2 * w)))
    inside = [c for c in candidates if lo <= c[0] <= hi]
    if not inside or not np.isfinite(peak_hz):
        return np.nan, np.nan
    return min(inside, key=lambda c: abs(np.log(c[0] / peak_hz)))
