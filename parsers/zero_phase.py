"""Anti-alias a fast run and interpolate it onto a slower clock, block by block.

The same numbers as ``np.interp(clock, grid, sosfiltfilt(sos, np.interp(grid, t, v),
padlen=padlen))`` with ``grid = t[0] + arange(m) / rate`` (what `resample` did in one pass),
bit for bit, but holding one array of the run's length instead of five: the uniform grid
and its interpolated values are made a block at a time, the forward pass of the filter runs
over them with its state carried from block to block (a causal filter computes the same
numbers whatever the blocks), its output is the one buffer (written from its end, so that
the backward pass runs over it in memory order, in place, without copies). A 1-hour 1 kHz
run held 144 MiB of such copies at once.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from trfc.parsers import dsp

FloatArray = NDArray[np.float64]

BLOCK = 1 << 16
"""Samples per block of the grid and of the clock."""


def filtered_on_clock(
    clock: FloatArray,
    t: FloatArray,
    v: FloatArray,
    *,
    source_rate_hz: float,
    sos: FloatArray,
    padlen: int,
    block: int = BLOCK,
    anchor_s: float | None = None,
) -> FloatArray:
    """The run (t [s], v) anti-aliased by `sos` forward and backward, at `clock` [s].

    The run goes onto a uniform grid at `source_rate_hz` from t[0], is low-passed as
    `scipy.signal.sosfiltfilt` does (odd extension of `padlen` samples) and linearly
    interpolated at `clock`.

    `anchor_s` [s], when given, is where the grid starts instead of t[0]: the first sample
    of a run of which (t, v) is a part (`clock_blocks`, which resamples a long log a block at
    a time). The grid points then fall where the whole run's do, from the first one at or
    after t[0] to the last at or before t[-1].

    `padlen` must be smaller than the grid's length, as sosfiltfilt requires.
    """
    start = t[0] if anchor_s is None else anchor_s
    offset = 0 if anchor_s is None else max(math.ceil((t[0] - start) * source_rate_hz), 0)
    m = math.floor((t[-1] - start) * source_rate_hz) + 1 - offset

    def grid(a: int, b: int) -> FloatArray:  # start + arange(...) / rate, made in place
        points = np.arange(offset + a, offset + b, dtype=np.float64)
        points /= source_rate_hz
        points += start
        return points

    def smooth(a: int, b: int) -> FloatArray:
        return around(grid(a, b), t, v)

    filtered = _filtfilt(sos, smooth, m, padlen=padlen, block=block)
    out = np.empty(clock.size)
    for lo in range(0, clock.size, block):
        part = clock[lo : lo + block]
        # the grid points around this part of the clock, with a margin for round-off
        first = max(math.floor((part[0] - start) * source_rate_hz) - 2 - offset, 0)
        last = min(math.ceil((part[-1] - start) * source_rate_hz) + 3 - offset, m)
        out[lo : lo + part.size] = np.interp(part, grid(first, last), filtered[first:last])
    return out


def around(
    x: FloatArray,
    t: FloatArray,
    v: FloatArray,
    *,
    left: float | None = None,
    right: float | None = None,
) -> FloatArray:
    """``np.interp(x, t, v, left, right)`` for increasing `x`, bit for bit, from less of `t`.

    `np.interp` asks for writeable arrays and so copies a read-only `t` or `v` whole on
    every call (the readers' timestamps are read-only: a log's signals share them):
    interpolating a 1-hour 1 kHz run a block at a time copied its 29 MB of timestamps once
    per block, 55 times, which made resampling quadratic in the log's length. The slice
    holds every sample pair that brackets a point of `x` (from the last sample at or
    before x[0] to the first after x[-1]), so each point is interpolated from the same two
    samples with the same arithmetic, and the edges (`left` and `right`, by default the
    first and last value passed) are only used where they were before: before t[0] and
    after t[-1].
    """
    if x.size == 0:
        return np.empty(0)
    lo = max(int(np.searchsorted(t, x[0], side="right")) - 1, 0)
    hi = min(int(np.searchsorted(t, x[-1], side="right")) + 1, t.size)
    return np.asarray(np.interp(x, t[lo:hi], v[lo:hi], left=left, right=right))


def filtfilt(sos: FloatArray, x: FloatArray, *, block: int = BLOCK) -> FloatArray:
    """`dsp.sosfiltfilt(sos, x)` (default padding), bit for bit, holding one buffer.

    Raises:
        ValueError: `x` is not longer than the padding (sosfiltfilt's message).
    """
    ntaps = 2 * sos.shape[0] + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
    padlen = 3 * int(ntaps)
    if x.size <= padlen:
        return dsp.sosfiltfilt(sos, x)  # which raises its error
    # x's own slices: each copied before it is filtered in place
    return _filtfilt(sos, lambda a, b: x[a:b].copy(), x.size, padlen=padlen, block=block)


def _filtfilt(
    sos: FloatArray,
    values: Callable[[int, int], FloatArray],
    m: int,
    *,
    padlen: int,
    block: int,
) -> FloatArray:
    """`scipy.signal.sosfiltfilt(sos, x, padlen=padlen)` of the `m` samples x, in blocks.

    ``values(a, b)`` gives x[a:b] as a new array (it is overwritten); one buffer of
    m + 2 padlen samples is held. The forward pass writes it from its end, so the backward
    pass runs over it in place and in memory order; the result is a reversed view of it.
    """
    p = padlen
    zi = _steady_state(sos)
    buffer = np.empty(m + 2 * p)
    x0 = values(0, 1)[0]
    head = values(1, p + 1)  # odd extension: 2 x[0] - x[p], ..., 2 x[0] - x[1]
    left = 2 * x0 - head[::-1]
    tail = values(m - 1 - p, m)  # x[m-1-p], ..., x[m-1]
    right = 2 * tail[-1] - tail[-2::-1]
    # forward: the state carried across the pieces gives the one-pass numbers
    state = zi * (left[0] if p > 0 else x0)
    end = buffer.size
    middle = (values(a, min(a + block, m)) for a in range(0, m, block))  # made one at a time
    for piece in itertools.chain([left], middle, [right]):
        if piece.size == 0:
            continue
        dsp.sosfilt_in_place(sos, piece, state)
        buffer[end - piece.size : end] = piece[::-1]
        end -= piece.size
    # backward: the forward output from its end is the buffer in memory order
    state = zi * buffer[0]
    for begin in range(0, buffer.size, block):
        dsp.sosfilt_in_place(sos, buffer[begin : begin + block], state)
    return buffer[::-1][p : p + m]


def _steady_state(sos: FloatArray) -> FloatArray:
    """`dsp.sosfilt_zi(sos)`, worked out once per filter; each caller gets its own copy.

    A long log resampled a block at a time asks for it once per block and signal.
    """
    return _zi(np.asarray(sos, dtype=np.float64).tobytes(), sos.shape[0]).copy()


@functools.lru_cache(maxsize=64)
def _zi(coefficients: bytes, sections: int) -> FloatArray:
    return dsp.sosfilt_zi(np.frombuffer(coefficients, dtype=np.float64).reshape(sections, 6))
