"""The few scipy.signal routines trfc uses, without importing scipy.signal.

`import scipy.signal` runs its whole package: every filter-design, spectral, spline and
peak-finding module, scipy.stats, scipy.spatial and scipy.interpolate, and a docstring
rewrite of each public function. That is 0.6-1 s of CPU, most of a 60 s log's analysis
(issue 16, target 5). trfc needs a Butterworth low-pass design, zero-phase second-order
sections, linear filters, a periodic Hann window and a first-order-hold discretisation
(the Welch spectra of the direction gate are `trfc.identification.spectral.welch_spectra`).

The filters run scipy's own compiled loops (`_sigtools._linear_filter`, `_sosfilt._sosfilt`,
loaded from scipy.signal's folder without its ``__init__``), and the design code here is
scipy's (BSD-3-Clause), same operations in the same order: the coefficients and filtered
signals are bit-identical to scipy.signal's (tests/parsers/test_dsp.py compares them).
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import sys
import threading
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


_LOADING = threading.Lock()
"""Held while a compiled module loads: identify's threads filter at the same time, and a
module is in sys.modules before its initialisation has finished."""


def _compiled(name: str, package: str = "signal") -> ModuleType:
    """The compiled module `name` of `scipy.<package>`, without running its ``__init__``.

    Registered under its full name, so a later ``import scipy.signal`` reuses it.
    """
    with _LOADING:
        return _load(name, package)


@functools.cache
def _load(name: str, package: str) -> ModuleType:
    full = f"scipy.{package}.{name}"
    if full in sys.modules:
        return sys.modules[full]
    if f"scipy.{package}" in sys.modules:
        return importlib.import_module(full)
    import scipy  # noqa: PLC0415 - the bare package is cheap; its subpackages are not

    folder = Path(scipy.__file__).parent / package
    found = importlib.machinery.PathFinder.find_spec(name, [str(folder)])
    spec = importlib.util.spec_from_file_location(full, found.origin) if found else None
    if spec is None or spec.loader is None:  # a scipy laid out differently: its public path
        return importlib.import_module(full)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[full] = module  # only once initialised: no thread can see it half-made
    return module


def lfilter(b: Any, a: Any, x: FloatArray) -> FloatArray:  # noqa: ANN401 - coefficient lists
    """`scipy.signal.lfilter(b, a, x)` for a 1-D `x` and a recursive filter (len(a) > 1)."""
    b, a = np.atleast_1d(b), np.atleast_1d(a)
    if a.size < 2:  # noqa: PLR2004 - scipy convolves then; trfc filters are recursive
        msg = "lfilter here is for recursive filters (at least two a coefficients)"
        raise ValueError(msg)
    out: FloatArray = _compiled("_sigtools")._linear_filter(b, a, np.asarray(x), -1)  # noqa: SLF001
    return out


def lfilter_carried(
    b: FloatArray, a: FloatArray, x: FloatArray, state: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """`lfilter(b, a, x)` continued from `state` (zeros: from rest); returns the final state.

    `scipy.signal.lfilter(b, a, x, zi=state)`: the same operations in the same order as
    one call over the concatenated pieces, so a record filtered piece by piece is
    bit-identical to filtering it whole.
    """
    out, final = _compiled("_sigtools")._linear_filter(b, a, np.asarray(x), -1, state)  # noqa: SLF001
    return np.asarray(out, dtype=np.float64), np.asarray(final, dtype=np.float64)


def butter_lowpass_sos(order: int, cutoff_hz: float, rate_hz: float) -> FloatArray:
    """`scipy.signal.butter(order, cutoff_hz, fs=rate_hz, output="sos")`, shape (sections, 6)."""
    wn = np.asarray(cutoff_hz, dtype=np.float64) / (rate_hz / 2)
    if not 0 < wn < 1:
        msg = (
            "Digital filter critical frequencies must be 0 < Wn < fs/2 "
            f"(fs={rate_hz} -> fs/2={rate_hz / 2})"
        )
        raise ValueError(msg)
    fs = 2.0
    warped = float(2 * fs * np.tan(np.pi * wn / fs))
    # buttap: the analog prototype
    z = np.asarray([], dtype=np.float64)
    m = np.arange(-order + 1, order, 2, dtype=np.float64)
    p = -np.exp(1j * np.pi * m / (2 * order))  # the middle value 0 gives an exactly real pole
    k = 1.0
    # lp2lp_zpk
    degree = p.shape[0] - z.shape[0]
    z, p, k = warped * z, warped * p, k * warped**degree
    # bilinear_zpk
    fs2 = 2.0 * fs
    z_z = np.concatenate(((fs2 + z) / (fs2 - z), -np.ones(degree)))
    p_z = (fs2 + p) / (fs2 - p)
    k_z = k * np.real(np.prod(fs2 - z) / np.prod(fs2 - p))
    return _zpk2sos(z_z, p_z, k_z)


def _zpk2sos(z: Any, p: Any, k: Any) -> FloatArray:  # noqa: ANN401, C901, PLR0912 - scipy's, digital
    z, p, k = np.asarray(z), np.asarray(p), np.asarray(k)
    if len(z) == len(p) == 0:
        return np.asarray([[k, 0.0, 0.0, 1.0, 0.0, 0.0]])
    p = np.concatenate((p, np.zeros(max(len(z) - len(p), 0))))
    z = np.concatenate((z, np.zeros(max(len(p) - len(z), 0))))
    n_sections = (max(len(p), len(z)) + 1) // 2
    if len(p) % 2 == 1:
        p = np.concatenate((p, [0.0]))
        z = np.concatenate((z, [0.0]))
    z = np.concatenate(_cplxreal(z))
    p = np.concatenate(_cplxreal(p))
    k = k.real

    def idx_worst(p: Any) -> Any:  # noqa: ANN401 - digital: the closest to the unit circle
        return np.argmin(np.abs(1 - np.abs(p)))

    sos = np.zeros((n_sections, 6))
    for si in range(n_sections - 1, -1, -1):  # the "worst" last
        p1_idx = idx_worst(p)
        p1 = p[p1_idx]
        p = np.delete(p, p1_idx)
        if np.isreal(p1) and np.isreal(p).sum() == 0:  # the last remaining real pole
            z1_idx = _nearest_real_complex_idx(z, p1, "real")
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _single_zpksos([z1, 0], [p1, 0], 1)
        elif (
            len(p) + 1 == len(z)
            and not np.isreal(p1)
            and np.isreal(p).sum() == 1
            and np.isreal(z).sum() == 1
        ):  # one real pole and one real zero left: pair with a complex zero
            z1_idx = _nearest_real_complex_idx(z, p1, "complex")
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _single_zpksos([z1, z1.conj()], [p1, p1.conj()], 1)
        else:
            if np.isreal(p1):
                prealidx = np.flatnonzero(np.isreal(p))
                p2_idx = prealidx[idx_worst(p[prealidx])]
                p2 = p[p2_idx]
                p = np.delete(p, p2_idx)
            else:
                p2 = p1.conj()
            if len(z) > 0:
                z1_idx = _nearest_real_complex_idx(z, p1, "any")
                z1 = z[z1_idx]
                z = np.delete(z, z1_idx)
                if not np.isreal(z1):
                    sos[si] = _single_zpksos([z1, z1.conj()], [p1, p2], 1)
                elif len(z) > 0:
                    z2_idx = _nearest_real_complex_idx(z, p1, "real")
                    z2 = z[z2_idx]
                    z = np.delete(z, z2_idx)
                    sos[si] = _single_zpksos([z1, z2], [p1, p2], 1)
                else:
                    sos[si] = _single_zpksos([z1], [p1, p2], 1)
            else:
                sos[si] = _single_zpksos([], [p1, p2], 1)
    sos[0][:3] *= k  # the gain in the first section
    return sos


def _cplxreal(z: Any) -> tuple[Any, Any]:  # noqa: ANN401 - scipy's _cplxreal
    """The complex values of `z` with positive imaginary part (one of each pair), and the reals."""
    z = np.atleast_1d(z)
    if z.size == 0:
        return z, z
    tol = 100 * np.finfo((1.0 * z).dtype).eps
    z = z[np.lexsort((abs(z.imag), z.real))]
    real_indices = abs(z.imag) <= tol * abs(z)
    zr = z[real_indices].real
    if len(zr) == len(z):
        return np.array([]), zr
    z = z[~real_indices]
    zp = z[z.imag > 0]
    zn = z[z.imag < 0]
    if len(zp) != len(zn):
        msg = "Array contains complex value with no matching conjugate."
        raise ValueError(msg)
    same_real = np.diff(zp.real) <= tol * abs(zp[:-1])
    diffs = np.diff(np.concatenate(([0], same_real, [0])))
    run_starts = np.nonzero(diffs > 0)[0]
    run_stops = np.nonzero(diffs < 0)[0]
    for i in range(len(run_starts)):
        start, stop = run_starts[i], run_stops[i] + 1
        for chunk in (zp[start:stop], zn[start:stop]):
            chunk[...] = chunk[np.lexsort([abs(chunk.imag)])]
    if any(abs(zp - zn.conj()) > tol * abs(zn)):
        msg = "Array contains complex value with no matching conjugate."
        raise ValueError(msg)
    return (zp + zn.conj()) / 2, zr


def _nearest_real_complex_idx(fro: Any, to: Any, which: str) -> Any:  # noqa: ANN401
    order = np.argsort(np.abs(fro - to))
    if which == "any":
        return order[0]
    mask = np.isreal(fro[order])
    if which == "complex":
        mask = ~mask
    return order[np.nonzero(mask)[0][0]]


def _single_zpksos(z: list[Any], p: list[Any], k: float) -> FloatArray:
    sos = np.zeros(6)
    zeros, poles = np.asarray(z), np.asarray(p)
    gain = np.asarray(k, dtype=np.result_type(np.real(zeros), np.real(poles), k))
    b = np.multiply(np.atleast_1d(gain), _poly(zeros))
    a = np.atleast_1d(_poly(poles))
    sos[3 - len(b) : 3] = b
    sos[6 - len(a) : 6] = a
    return sos


def _poly(zeros: Any) -> Any:  # noqa: ANN401 - scipy.signal._polyutils.poly for numpy
    zeros = np.atleast_1d(np.asarray(zeros))
    if zeros.shape[0] == 0:
        return np.asarray(1.0, dtype=np.real(zeros).dtype)
    a = np.ones((1,), dtype=zeros.dtype)
    one = np.ones_like(zeros[0])
    for zero in zeros:
        a = np.convolve(a, np.stack((one, -zero)), mode="full")
    if np.iscomplexobj(a):
        roots = np.asarray(zeros, dtype=np.complex128)
        if np.all(np.sort(np.imag(roots)) == np.sort(np.imag(np.conj(roots)))):
            a = np.asarray(np.real(a), copy=True)
    return a


def sosfiltfilt(sos: FloatArray, x: FloatArray, *, padlen: int | None = None) -> FloatArray:
    """`scipy.signal.sosfiltfilt(sos, x, padlen=padlen)` for a 1-D `x` (odd padding).

    Raises:
        ValueError: `x` is not longer than the padding (scipy's message).
    """
    x = np.asarray(x)
    n_sections = sos.shape[0]
    ntaps = 2 * n_sections + 1
    ntaps -= min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
    edge = ntaps * 3 if padlen is None else padlen
    if x.shape[-1] <= edge:
        msg = f"The length of the input vector x must be greater than padlen, which is {edge}."
        raise ValueError(msg)
    ext = _odd_ext(x, edge) if edge > 0 else x
    zi = sosfilt_zi(sos)
    y, _ = sosfilt(sos, ext, zi * ext[:1])
    y, _ = sosfilt(sos, y[::-1], zi * y[-1:])
    y = y[::-1]
    return y[edge:-edge] if edge > 0 else y


def _odd_ext(x: FloatArray, n: int) -> FloatArray:
    if n > x.shape[-1] - 1:
        msg = (
            f"The extension length n ({n}) is too big. "
            f"It must not exceed x.shape[axis]-1, which is {x.shape[-1] - 1}."
        )
        raise ValueError(msg)
    left_end, left_ext = x[0:1], x[n:0:-1]
    right_end, right_ext = x[-1:], x[-2 : -(n + 2) : -1]
    return np.concatenate((2 * left_end - left_ext, x, 2 * right_end - right_ext))


def sosfilt(sos: FloatArray, x: FloatArray, zi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """`scipy.signal.sosfilt(sos, x, zi=zi)` for a 1-D `x`: (y, final state)."""
    dtype = np.result_type(sos, x, zi)
    state = np.array(zi, dtype=dtype).reshape(1, sos.shape[0], 2)
    y = np.array(x, dtype, order="C").reshape(1, -1)  # filtered in place
    _compiled("_sosfilt")._sosfilt(sos.astype(dtype, copy=False), y, state)  # noqa: SLF001
    return y.reshape(-1), state.reshape(sos.shape[0], 2)


def sosfilt_in_place(sos: FloatArray, x: FloatArray, state: FloatArray) -> None:
    """`dsp.sosfilt(sos, x, state)` written over `x`, the final state over `state`.

    `x` is 1-D, float64 and C-contiguous (a slice of a buffer: no copy is made); `state`
    float64 of shape (sections, 2), carried from the samples before. The same numbers as
    `sosfilt`, bit for bit.
    """
    _compiled("_sosfilt")._sosfilt(  # noqa: SLF001
        np.asarray(sos, dtype=np.float64), x.reshape(1, -1), state.reshape(1, sos.shape[0], 2)
    )


def sosfilt_zi(sos: FloatArray) -> FloatArray:
    """`scipy.signal.sosfilt_zi(sos)`: the sections' steady states for a unit step."""
    zi = np.empty((sos.shape[0], 2), dtype=sos.dtype)
    scale = 1.0
    for section in range(sos.shape[0]):
        b, a = sos[section, :3], sos[section, 3:]
        zi[section, ...] = scale * _lfilter_zi(b, a)
        scale *= np.sum(b) / np.sum(a)  # the section's gain at DC
    return zi


def _lfilter_zi(b: FloatArray, a: FloatArray) -> FloatArray:
    while a.shape[0] > 1 and a[0] == 0.0:
        a = a[1:]
    if a[0] != 1.0:
        b, a = b / a[0], a / a[0]
    n = max(a.shape[0], b.shape[0])
    if a.shape[0] < n:
        a = np.concatenate((a, np.zeros(n - a.shape[0], dtype=a.dtype)))
    elif b.shape[0] < n:
        b = np.concatenate((b, np.zeros(n - b.shape[0], dtype=b.dtype)))
    companion = np.zeros((n - 1, n - 1), dtype=(-a[1:] / (1.0 * a[0])).dtype)
    companion[0] = -a[1:] / (1.0 * a[0])
    companion[list(range(1, n - 1)), list(range(n - 2))] = 1
    i_minus_a = np.asarray(np.eye(n - 1) - companion.T, dtype=np.result_type(a, b))
    zi: FloatArray = np.linalg.solve(i_minus_a, b[1:] - a[1:] * b[0])
    return zi


def cont2discrete_foh(
    a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """`scipy.signal.cont2discrete((a, b, c, d), dt, method="foh")`: (ad, bd, cd, dd)."""
    n, m = a.shape[0], b.shape[1]
    upper = np.zeros((n + m, n + 2 * m))
    upper[:n, : n + m] = np.block([a, b]) * dt  # block_diag(block([a, b]) dt, eye(m))
    upper[n:, n + m :] = np.eye(m)
    ms = expm(np.block([[upper], [np.zeros((m, n + 2 * m))]]))
    ms11, ms12, ms13 = ms[:n, 0:n], ms[:n, n : n + m], ms[:n, n + m :]
    return ms11, ms12 - ms13 + ms11 @ ms13, c, d + c @ ms13


def expm(a: FloatArray) -> FloatArray:
    """`scipy.linalg.expm(a)` for a real square matrix, with scipy's compiled Padé kernels.

    `import scipy.linalg` costs 0.1-0.3 s (it pulls in scipy's array-API layer, numpy.testing
    and numpy.f2py); this is for one 5x5 matrix per analysis. A matrix that is diagonal or
    triangular, or a scipy whose kernels differ, goes to scipy.linalg.expm itself.
    """
    a = np.asarray(a, dtype=np.float64)
    n = a.shape[-1]
    rows, cols = np.nonzero(a)
    lower = int(max(0, (rows - cols).max(initial=0)))
    upper = int(max(0, (cols - rows).max(initial=0)))
    if a.ndim != 2 or n < 2 or a.shape[0] != n or lower == 0 or upper == 0:  # noqa: PLR2004
        from scipy.linalg import expm as scipy_expm  # noqa: PLC0415 - the general case

        return np.asarray(scipy_expm(a), dtype=np.float64)
    am = np.empty((5, n, n), dtype=a.dtype)
    am[0, :, :] = a
    try:
        kernels = _compiled("_matfuncs_expm", "linalg")
        m, squarings = kernels.pick_pade_structure(am)
        info = kernels.pade_UV_calc(am, m) if m >= 0 else -1
    except (AttributeError, TypeError, ImportError):
        info = -1
    if info != 0:
        from scipy.linalg import expm as scipy_expm  # noqa: PLC0415 - its errors and kernels

        return np.asarray(scipy_expm(a), dtype=np.float64)
    out: FloatArray = am[0]
    for _ in range(squarings):
        out = out @ out
    return out


def ss2tf(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray) -> tuple[FloatArray, Any]:
    """`scipy.signal.ss2tf(a, b, c, d)` for one input: (num (outputs, states + 1), den)."""
    a, b, c, d = (np.atleast_2d(np.asarray(v)) for v in (a, b, c, d))
    b, d = b[:, 0:1], d[:, 0:1]
    den = np.poly(a)
    num = np.empty((d.shape[0], a.shape[0] + 1), (a[:, 0] + b[:, 0] + c[0, :] + d + 0.0).dtype)
    for k in range(d.shape[0]):
        num[k] = np.poly(a - np.dot(b, np.atleast_2d(c[k, :]))) + (d[k] - 1) * den
    return num, den


def hann(n: int) -> FloatArray:
    """`scipy.signal.get_window("hann", n)`: the periodic Hann window."""
    if n <= 1:
        return np.ones(n, dtype=np.float64)
    fac = np.linspace(-np.pi, np.pi, n + 1, dtype=np.float64)
    w = np.zeros(n + 1, dtype=np.float64)
    for k, weight in enumerate(np.asarray([0.5, 0.5], dtype=np.float64)):
        w += weight * np.cos(k * fac)
    return w[:-1]
