"""Formats whose readers break the rule on purpose, to prove the harness notices (test_fuzz)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from tests.fuzz.formats import FuzzFormat, register


def _seeds(_: Path) -> list[bytes]:
    return [b"seed"]


def _raises(path: Path) -> object:
    return [][len(path.read_bytes())]  # IndexError: the traceback a reader must not give


def _hangs(_: Path) -> object:
    time.sleep(60)
    return None


def _eats_memory(_: Path) -> object:
    return np.ones(8 << 30, dtype=np.uint8)  # 8 GiB: beyond the worker's address space


def _dies(_: Path) -> object:
    import os  # noqa: PLC0415

    os._exit(3)


for name, read in (
    ("raises", _raises),
    ("hangs", _hangs),
    ("memory", _eats_memory),
    ("dies", _dies),
):
    register(FuzzFormat(name=name, suffix=".bin", seeds=_seeds, mutators=(), read=read))
