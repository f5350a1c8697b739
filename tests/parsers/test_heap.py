"""Freed memory handed back between phases (`trfc.parsers.heap.release`)."""

import platform

import pytest
from trfc.parsers import heap


@pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only"
)
def test_freed_heap_memory_is_returned():
    # 64 KiB pieces come from the heap (below glibc's mmap threshold), not from mmap: freed,
    # they stay resident until trimmed; all but the last freed, so the heap's top cannot
    # shrink by itself and only malloc_trim hands the pages back
    pieces = [bytearray(64 << 10) for _ in range(400)]
    last = pieces[-1]
    del pieces
    assert heap.release() is True
    assert len(last) == 64 << 10


def test_without_malloc_trim_nothing_happens(monkeypatch):
    monkeypatch.setattr(heap, "_trim", lambda: None)
    assert heap.release() is False
