"""Work done ahead on a second thread: MCAP chunks read, decompressed and checked early.

The MCAP readers read, decompress and CRC-check the next chunks while parsing the ones
before: zstd, lz4, ISA-L's CRC-32, SHA-256 and file reads release the GIL, so a worker thread that
does them overlaps the main thread's parsing (numpy, mostly) on a second core. `Ahead` runs
a producer on that thread and hands its items to the caller in the order they were made,
holding at most `budget` bytes of them (and at least one item) so memory stays bounded
whatever the file. The producer's exception, or its return value, reaches the caller at
the point where it was raised or returned: after every item made before it, so the caller
sees exactly what a serial loop would. If the caller stops early (an error in its own
work, or it breaks off), the producer is told to stop at its next item and joined.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Generic, TypeVar

T = TypeVar("T")
R = TypeVar("R")

BUDGET_BYTES = 48 << 20
"""Bytes of items made ahead and not yet taken, at most (beyond a single larger item)."""
_IN_CALLING_THREAD: ContextVar[bool] = ContextVar("trfc_mcap_in_calling_thread", default=False)


@contextmanager
def in_calling_thread() -> Iterator[None]:
    """MCAP reads within do all their work in the calling thread, no worker started.

    For a caller that runs many analyses side by side (`trfc batch`'s workers,
    ``analyze_log(threads=1)``), and for comparing the two ways (the results are the same).
    """
    token = _IN_CALLING_THREAD.set(True)
    try:
        yield
    finally:
        _IN_CALLING_THREAD.reset(token)


_LINEAR_AHEAD: ContextVar[bool] = ContextVar("trfc_mcap_linear_ahead", default=False)


@contextmanager
def linear_ahead() -> Iterator[None]:
    """Linear MCAP reads within work their chunks ahead on a worker thread too.

    Off by default: on the quiet 2-core machine (`bench_speed`, same run, medians) the
    thread cost more than it saved wherever the chunks are read in order: the JSON MCAP
    read 0.80x the serial one's wall time, the 1-hour ROS 2 analyze 0.96x. The selective
    read's pool for chunks decompressed whole stays on (analyze of the mixed bag 1.14x).
    """
    token = _LINEAR_AHEAD.set(True)
    try:
        yield
    finally:
        _LINEAR_AHEAD.reset(token)


def threads_allowed() -> bool:
    """Whether reads may start a worker thread (not within `in_calling_thread`)."""
    return not _IN_CALLING_THREAD.get()


class _Stopped(BaseException):
    """Raised in the producer when the caller no longer wants its items."""


class Ahead(Generic[T, R]):
    """The items `produce` hands to its `put` argument, made on a worker thread.

    Iterate over it for the items; then `result` is what `produce` returned. `put(item,
    size)` takes the item's size [bytes] for the budget. Use as a context manager (or call
    `close`) so the worker is joined however the caller's loop ends.
    """

    def __init__(
        self, produce: Callable[[Callable[[T, int], None]], R], *, budget: int = BUDGET_BYTES
    ) -> None:
        """Start `produce` on a worker thread (its items wait until taken, `budget` bytes)."""
        self._budget = budget
        self._items: deque[tuple[T, int]] = deque()
        self._held = 0
        self._done = False
        self._stopped = False
        self._error: BaseException | None = None
        self._result: R | None = None
        self._cond = threading.Condition()
        self._thread = threading.Thread(
            target=self._run, args=(produce,), name="mcap-ahead", daemon=True
        )
        self._thread.start()

    @property
    def result(self) -> R | None:
        """What `produce` returned (None until the items have run out)."""
        return self._result

    def _run(self, produce: Callable[[Callable[[T, int], None]], R]) -> None:
        try:
            result = produce(self._put)
        except _Stopped:
            return
        except BaseException as err:  # noqa: BLE001 - handed to the caller, raised there
            with self._cond:
                self._error, self._done = err, True
                self._cond.notify_all()
            return
        with self._cond:
            self._result, self._done = result, True
            self._cond.notify_all()

    def _put(self, item: T, size: int) -> None:
        with self._cond:
            while not self._stopped and self._items and self._held + size > self._budget:
                self._cond.wait()
            if self._stopped:
                raise _Stopped
            self._items.append((item, size))
            self._held += size
            self._cond.notify_all()

    def __iter__(self) -> Iterator[T]:
        """The items in the order they were made; the producer's error raised after them."""
        while True:
            with self._cond:
                while not self._items and not self._done:
                    self._cond.wait()
                if not self._items:
                    if self._error is not None:
                        error, self._error = self._error, None
                        raise error
                    return
                item, size = self._items.popleft()
                self._held -= size
                self._cond.notify_all()
            yield item

    def close(self) -> None:
        """Stop the producer (if still running) and wait for its thread to end."""
        with self._cond:
            self._stopped = True
            self._items.clear()
            self._held = 0
            self._cond.notify_all()
        self._thread.join()

    def __enter__(self) -> Ahead[T, R]:
        """The running producer."""
        return self

    def __exit__(self, *_: object) -> None:
        """`close`."""
        self.close()


def items_ahead(items: Iterator[T], size: Callable[[T], int]) -> Callable[..., None]:
    """A producer for `Ahead` that puts each of `items` (`size(item)` bytes) in turn."""

    def produce(put: Callable[[T, int], None]) -> None:
        for item in items:
            put(item, size(item))

    return produce


@contextmanager
def worked_ahead(items: Iterator[T], size: Callable[[T], int]) -> Iterator[Iterator[T]]:
    """`items`, made on a worker thread (`Ahead`) within `linear_ahead` only."""
    if not (threads_allowed() and _LINEAR_AHEAD.get()):
        yield items
        return
    with Ahead(items_ahead(items, size)) as ahead:
        yield iter(ahead)
