"""Motor-current excitation: band-limited white noise, as in the paper's Sec. 5."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import signal

FloatArray = NDArray[np.float64]

_PREROLL_S = 1.0
"""Filter settling time discarded before t = 0 [s], so the noise is stationary from the start."""


def band_limited_noise(
    rng: np.random.Generator,
    *,
    n_steps: int,
    step_s: float,
    bandwidth_hz: float,
    rms: float,
) -> FloatArray:
    """White Gaussian noise low-passed to `bandwidth_hz` and scaled to exactly `rms`.

    Args:
        rng: seeded generator; the draw depends only on it and the arguments.
        n_steps: number of samples on the grid.
        step_s: grid step [s].
        bandwidth_hz: cut-off of a 4th-order Butterworth low-pass [Hz].
        rms: root-mean-square of the returned sequence [unit of the current, A].
    """
    fs = 1.0 / step_s
    sos = signal.butter(4, bandwidth_hz, fs=fs, output="sos")
    preroll = round(_PREROLL_S * fs)
    white = rng.standard_normal(n_steps + preroll)
    shaped = signal.sosfilt(sos, white)[preroll:]
    return np.asarray(shaped * (rms / np.sqrt(np.mean(shaped**2))))
