"""Freed memory handed back to the operating system between the phases of an analysis.

glibc's allocator keeps what a phase freed (the parsed pieces of a long CSV, the resampling's
buffers, the methods' per-window frames) in its heaps, and each thread that allocated has
heaps of its own: reading on several threads, then identifying on two, left some 100 MiB of
a 2-hour log's peak freed but resident (issue 16, target 4; docs/memory.md). `release`
returns it (``malloc_trim``), so the next phase starts from what is really held. It changes
no value, only where freed pages are; elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import functools
from collections.abc import Callable


@functools.cache
def _trim() -> Callable[[int], int] | None:
    """The C library's ``malloc_trim`` (glibc), or None where it has none."""
    import ctypes  # noqa: PLC0415 - start-up: only when an analysis runs

    try:
        trim: Callable[[int], int] = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):  # not glibc (musl, macOS, Windows)
        return None
    return trim


def release() -> bool:
    """Return the freed memory of every heap to the system; whether any was returned."""
    trim = _trim()
    return bool(trim(0)) if trim is not None else False
