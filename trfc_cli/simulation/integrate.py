"""Exact integration of a linear system whose matrices change at known instants.

The input is held constant over each step of a fine grid (zero-order hold), so the
discretisation is exact: in the modal coordinates of each segment every mode is a scalar
recursion q[j+1] = e^(λh) q[j] + (e^(λh) - 1)/λ · d[j], run by `scipy.signal.lfilter`.
Between grid points and at segment boundaries the physical state is propagated exactly too,
so a change of μ mid-run keeps angle, speed, torque and force continuous.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal
from trfc.errors import ParameterError

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_MAX_EIGVEC_CONDITION = 1e8
"""Above this the eigenvector basis is too close to defective for modal integration."""


@dataclass(frozen=True)
class Segment:
    """One stretch of constant system matrices on the input grid."""

    first_step: int
    """Index of the first input step of the segment."""
    a: FloatArray
    """State matrix A."""
    b: FloatArray
    """Input matrix B (states × inputs)."""


def simulate_piecewise(
    segments: list[Segment],
    inputs: FloatArray,
    *,
    step_s: float,
    x0: FloatArray,
    sample_times_s: FloatArray,
    modes: list[tuple[ComplexArray, ComplexArray, ComplexArray]] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Integrate ẋ = A x + B u with u held over each grid step, matrices switching per segment.

    Args:
        segments: segments in time order; the first must start at step 0.
        inputs: input samples, shape (steps, inputs); u(t) = inputs[floor(t / step_s)].
        step_s: grid step h [s].
        x0: state at t = 0.
        sample_times_s: sorted times in [0, steps · h) at which to return the state [s].
        modes: eigenvalues, eigenvectors and their inverse per segment (`batched_modes`), when
            already known; by default each segment's are computed here.

    Returns:
        The states at `sample_times_s`, shape (samples, states), and the state at the end
        of the grid.
    """
    n_steps = inputs.shape[0]
    if not segments or segments[0].first_step != 0:
        msg = "the first segment must start at step 0"
        raise ValueError(msg)
    bounds = [s.first_step for s in segments] + [n_steps]
    out = np.empty((sample_times_s.size, x0.size))
    sample_step = np.minimum((sample_times_s / step_s).astype(np.int64), n_steps - 1)
    x = np.asarray(x0, dtype=float)
    for k, (seg, start, stop) in enumerate(zip(segments, bounds[:-1], bounds[1:], strict=True)):
        lam, vec, vec_inv = _modes(seg.a) if modes is None else modes[k]
        drive = inputs[start:stop] @ (vec_inv @ seg.b).T  # modal input, (steps, states)
        lam_h = np.exp(lam * step_s)
        gain = (lam_h - 1.0) / lam
        q0 = vec_inv @ x
        q = np.empty((stop - start + 1, lam.size), dtype=complex)
        q[0] = q0
        for i in range(lam.size):
            q[1:, i], _ = signal.lfilter(
                [gain[i]], [1.0, -lam_h[i]], drive[:, i], zi=[lam_h[i] * q0[i]]
            )
        lo, hi = np.searchsorted(sample_step, [start, stop])
        if hi > lo:
            j = sample_step[lo:hi] - start
            delta = sample_times_s[lo:hi] - (start + j) * step_s
            e = np.exp(np.outer(delta, lam))
            q_t = e * q[j] + (e - 1.0) / lam * drive[j]
            out[lo:hi] = (q_t @ vec.T).real
        x = (vec @ q[-1]).real
    return out, x


def batched_modes(a: FloatArray) -> list[tuple[ComplexArray, ComplexArray, ComplexArray]]:
    """`_modes` of a stack of state matrices (blocks, n, n) with one call each to eig and inv.

    Raises:
        ParameterError: a matrix is unstable or has a (nearly) repeated eigenvalue.
    """
    lam, vec = np.linalg.eig(a)
    if np.any(lam.real >= 0):
        k = int(np.flatnonzero(np.any(lam.real >= 0, axis=1))[0])
        raise ParameterError(f"model is not stable: eigenvalues {np.round(lam[k], 3)}")
    cond = np.linalg.cond(vec)
    if np.any(cond > _MAX_EIGVEC_CONDITION):
        raise ParameterError(
            "model has a (nearly) repeated eigenvalue, which modal integration cannot take; "
            "change a damping or stiffness parameter slightly"
        )
    vec = vec.astype(complex)
    inv = np.linalg.inv(vec)
    lam = lam.astype(complex)
    return [(lam[k], vec[k], inv[k]) for k in range(a.shape[0])]


def _modes(a: FloatArray) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
    lam, vec = np.linalg.eig(a)
    if np.any(lam.real >= 0):
        raise ParameterError(f"model is not stable: eigenvalues {np.round(lam, 3)}")
    if np.linalg.cond(vec) > _MAX_EIGVEC_CONDITION:
        raise ParameterError(
            "model has a (nearly) repeated eigenvalue, which modal integration cannot take; "
            "change a damping or stiffness parameter slightly"
        )
    return lam.astype(complex), vec.astype(complex), np.linalg.inv(vec).astype(complex)
