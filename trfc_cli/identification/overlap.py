"""Identification work done while a long log is still being read (reading and identifying overlap).

`pipeline.blocks.read_clocked` fills each subsystem's analysis clock a block at a time and
offers its progress here (`ClockProgress`); `Ahead` works beside it on a thread of its own
and makes the spectral method's window chunks (`spectral.SpectralSetup.chunk`, `CHUNK`
covered windows at a time) as soon as the clock holds every sample they span. `identify`
then hands them to `spectral_track`, which uses a chunk only where it is that of the final
windows (the same first samples) and holds the spectra of the windows kept, and computes
it anew otherwise: the results do not depend on what was made ahead, nor on when.

What can go first (the stages' dependency graph, docs/memory.md): the spectral method's
windows depend on their own samples only; the clock's samples [0, done) are final once
resampled (the stream's arrays, the same memory the clock ends in). The rest waits for the
whole clock: the ct columns remove the record's mean before the prefilter and scale by the
record's RMS; ARX decimates each finite run with a zero-phase filter (the backward pass
starts at the run's end) and chooses its order on windows spread over the whole log; the
shared gates' LOW_EXCITATION threshold is a median over all windows, the curve gates use
centred running medians, and the estimate times end at the log's last stamp.

Which spectra a chunk keeps depends on how many windows the log has in all
(`spectral.kept_rows`); while reading, that count is predicted from the first pass over the
timestamps (`ClockProgress.samples`, `last_s`), and a chunk keeps the rows of every count
within `KEEP_MARGIN` of it. A wrong prediction costs a recomputed chunk, never a different
result.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator, Mapping, Sequence
from contextvars import ContextVar
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.identification import spectral
from trfc.identification.settings import SubsystemSettings
from trfc.identification.spectral import SpectralChunk, SpectralSetup, kept_rows
from trfc.identification.windows import estimate_times, make_windows

FloatArray = NDArray[np.float64]

KEEP_MARGIN = 2
"""Window counts either side of the predicted one whose kept rows a chunk made ahead holds."""

_WANTED: ContextVar[bool] = ContextVar("trfc_overlap_wanted", default=False)


@contextlib.contextmanager
def overlapped() -> Iterator[None]:
    """`trfc analyze` of a long log within makes the spectral chunks while reading (`Ahead`).

    Off by default: on the quiet 2-core machine (`bench_speed --only pipeline --minutes 60`,
    same run, medians of 3) the thread cost more than it saved, because the block read
    already keeps both cores busy (its parse runs on threads): the 1-hour CSV analyze 1.03x
    the serial wall time (CPU 1.07x), the ROS 2 MCAP 1.14x (CPU 1.22x); the read itself
    took 0.96 s longer while identify after it took 0.76 s less. The results are the same
    either way.
    """
    token = _WANTED.set(True)
    try:
        yield
    finally:
        _WANTED.reset(token)


def wanted() -> bool:
    """Whether analyze should read and identify overlapped (within `overlapped`)."""
    return _WANTED.get()


@dataclass(frozen=True)
class ClockProgress:
    """How far one subsystem's analysis clock is, as `read_clocked` fills it."""

    settings: SubsystemSettings
    """The subsystem's settings (its clock rate, window, band)."""
    values: Mapping[str, FloatArray]
    """The clock's arrays by signal name; the samples [0, done) are final."""
    done: int
    """Clock samples resampled so far."""
    start_s: float
    """Time of the clock's first sample [s]."""
    first_s: float
    """The earliest first stamp of the signals identify spans (the estimate times' origin) [s]."""
    last_s: float
    """The latest last stamp of those signals, predicted from the first pass [s]."""
    samples: int
    """The clock's length, predicted from the first pass."""


class Ahead:
    """The spectral method's window chunks of each subsystem, made on a thread while reading."""

    def __init__(self, hop_s: float) -> None:
        """For estimate times every `hop_s` [s] (identify's shared hop)."""
        self.hop_s = hop_s
        self._cond = threading.Condition()
        self._latest: dict[str, ClockProgress] = {}
        self._fresh = False
        self._closed = False
        self._chunks: dict[str, list[SpectralChunk]] = {}
        self._plans: dict[str, _Plan] = {}

    def offer(self, progress: Sequence[ClockProgress]) -> None:
        """Tell the worker how far the clocks are (called by the reader after every block)."""
        with self._cond:
            self._latest |= {p.settings.name: p for p in progress}
            self._fresh = True
            self._cond.notify()

    @contextlib.contextmanager
    def running(self) -> Iterator[Ahead]:
        """The worker thread, started now and stopped (after its current chunk) on leaving."""
        worker = threading.Thread(target=self._work, name="trfc-ahead", daemon=True)
        worker.start()
        try:
            yield self
        finally:
            with self._cond:
                self._closed = True
                self._cond.notify()
            worker.join()

    def spectral(self) -> dict[str, list[SpectralChunk]]:
        """The chunks made, per subsystem, in order from the first (after `running`)."""
        return {name: list(chunks) for name, chunks in self._chunks.items()}

    def _work(self) -> None:
        from threadpoolctl import threadpool_limits  # noqa: PLC0415 - as identify's pool

        # BLAS on one thread, as identify computes: its batched products round by thread count
        with threadpool_limits(limits=1, user_api="blas"):
            while True:
                with self._cond:
                    while not (self._fresh or self._closed):
                        self._cond.wait()
                    if self._closed:
                        return
                    latest, self._fresh = dict(self._latest), False
                for progress in latest.values():
                    try:
                        self.advance(progress)
                    except Exception:  # noqa: BLE001 - identify computes these chunks itself
                        self._plans[progress.settings.name] = _Plan.dead()

    def advance(self, progress: ClockProgress) -> None:
        """Make every chunk whose samples are all on the clock (the worker's job per offer)."""
        name = progress.settings.name
        plan = self._plans.get(name)
        if plan is None:
            plan = self._plans[name] = _Plan.of(progress, self.hop_s)
        chunks = self._chunks.setdefault(name, [])
        size = spectral.CHUNK
        setup = plan.setup
        while setup is not None:
            number = len(chunks)
            start = plan.start_index[number * size : (number + 1) * size]
            if start.size < size or int(start[-1]) + setup.length > progress.done:
                return
            with self._cond:
                if self._closed:
                    return
            lo, hi = np.searchsorted(plan.rows, [number * size, (number + 1) * size])
            s = progress.settings
            u, y = progress.values[s.input_signal], progress.values[s.output_signal]
            chunks.append(setup.chunk(u, y, start, plan.rows[lo:hi] - number * size))


@dataclass(frozen=True)
class _Plan:
    """One subsystem's covered windows as predicted, and the rows its chunks keep."""

    setup: SpectralSetup | None
    start_index: NDArray[np.int64]
    """First samples of the covered windows, predicted (the first ones are the final ones)."""
    rows: NDArray[np.int64]
    """Covered windows (counted among them) whose spectra the chunks keep."""

    @classmethod
    def dead(cls) -> _Plan:
        """A plan that makes nothing."""
        return cls(None, np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64))

    @classmethod
    def of(cls, progress: ClockProgress, hop_s: float) -> _Plan:
        """The windows `identify` will cut, as far as the first pass tells."""
        s = progress.settings
        times = estimate_times(progress.first_s, progress.last_s, hop_s)
        windows = make_windows(
            times,
            clock_start_s=progress.start_s,
            rate_hz=s.rate_hz,
            n_samples=progress.samples,
            window_s=s.window_s,
        )
        start = windows.start_index[windows.covered]
        if start.size == 0:
            return cls.dead()
        counts = range(max(start.size - KEEP_MARGIN, 1), start.size + KEEP_MARGIN + 1)
        rows = np.unique(np.concatenate([kept_rows(c) for c in counts]))
        return cls(SpectralSetup(s, windows.length), start, rows)
