"""The natural-frequency methods by name: the registry `ESTIMATORS`.

Each estimator takes a subsystem's current and speed on its analysis clock, the windows,
the settings and the flags every method shares, and returns its track on the estimate times
(and what else it computed: the spectral method's per-window spectra, the ARX order). The
names and their order are `trfc.defaults.METHODS`; adding a method is one module and one
entry here (docs/identification.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from trfc.identification.arx import arx_track
from trfc.identification.ct import ct_track
from trfc.identification.modes import FlagArray, ModeTrack
from trfc.identification.rls import rls_track
from trfc.identification.settings import SubsystemSettings
from trfc.identification.spectral import WindowSpectra, spectral_track
from trfc.identification.windows import Windows

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MethodRun:
    """What one method found for one subsystem."""

    track: ModeTrack
    """Natural frequency, uncertainty, damping and flags per estimate time."""
    spectra: WindowSpectra | None = None
    """Per-window H1 and coherence (spectral method)."""
    arx_order: int | None = None
    """Model order chosen (ARX)."""


class Estimator(Protocol):
    """A natural-frequency method."""

    def __call__(
        self,
        u: FloatArray,
        y: FloatArray,
        windows: Windows,
        settings: SubsystemSettings,
        flags: FlagArray,
        *,
        clock_start_s: float,
        torque: FloatArray | None = None,
    ) -> MethodRun:
        """Identify every window of current `u` [A] and speed `y` [rad/s].

        `torque` [N m] is a second measured input on the same inertia where the log has
        one (the column's torsion-bar torque); only the ct fit uses it.
        """
        ...


def _ct(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    flags: FlagArray,
    *,
    clock_start_s: float,  # noqa: ARG001 - the protocol's
    torque: FloatArray | None = None,
) -> MethodRun:
    return MethodRun(ct_track(u, y, windows, settings, flags, torque=torque))


def _arx(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    flags: FlagArray,
    *,
    clock_start_s: float,
    torque: FloatArray | None = None,  # noqa: ARG001 - the protocol's; single-input fit
) -> MethodRun:
    track, order = arx_track(u, y, windows, settings, flags, clock_start_s=clock_start_s)
    return MethodRun(track, arx_order=order)


def _spectral(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    flags: FlagArray,
    *,
    clock_start_s: float,  # noqa: ARG001 - the protocol's
    torque: FloatArray | None = None,  # noqa: ARG001 - the protocol's; single-input H1
) -> MethodRun:
    track, spectra = spectral_track(u, y, windows, settings, flags)
    return MethodRun(track, spectra=spectra)


def _rls(
    u: FloatArray,
    y: FloatArray,
    windows: Windows,
    settings: SubsystemSettings,
    flags: FlagArray,
    *,
    clock_start_s: float,  # noqa: ARG001 - the protocol's
    torque: FloatArray | None = None,  # noqa: ARG001 - the protocol's; single-input fit
) -> MethodRun:
    return MethodRun(rls_track(u, y, windows, settings, flags))


ESTIMATORS: dict[str, Estimator] = {"ct": _ct, "arx": _arx, "spectral": _spectral, "rls": _rls}
"""Estimator by method name, in the order of `trfc.defaults.METHODS` (a test checks it)."""
