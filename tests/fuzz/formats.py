"""The fuzzed formats: valid seeds built in code, mutators, and the reader each goes through.

A format is one `FuzzFormat` and one `register` line; MDF4 or CAN logs join the campaign by
registering theirs (seeds from their writers, the generic byte mutators, and any of their own).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

Mutator = Callable[[bytes, np.random.Generator], bytes]


@dataclass(frozen=True)
class FuzzFormat:
    """One fuzzed file format."""

    name: str
    """Short name, e.g. ``mcap``."""
    suffix: str
    """File-name ending the reader registry knows, e.g. ``.mcap``."""
    seeds: Callable[[Path], list[bytes]]
    """Valid files of the format, built in code (in a scratch folder it may use)."""
    mutators: tuple[Mutator, ...]
    """Format-aware mutations; the generic byte mutations are always added."""
    read: Callable[[Path], object] | None = field(default=None)
    """How an input is read; None means `trfc.parsers.registry.read_log` by suffix."""


FORMATS: dict[str, FuzzFormat] = {}
"""Registered formats by name, in registration order."""


def register(fmt: FuzzFormat) -> None:
    """Add `fmt` to the campaign."""
    FORMATS[fmt.name] = fmt


def flip_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    """XOR 1-8 random bytes (past any magic) with random non-zero values."""
    out = bytearray(data)
    if not out:
        return bytes(out)
    for pos in rng.integers(0, len(out), size=int(rng.integers(1, 9))):
        out[int(pos)] ^= int(rng.integers(1, 256))
    return bytes(out)


def insert_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    """Insert 1-64 random bytes (or a copy of a slice of the file) somewhere."""
    pos = int(rng.integers(0, len(data) + 1))
    if rng.random() < 0.5 and data:
        start = int(rng.integers(0, len(data)))
        piece = data[start : start + int(rng.integers(1, 256))]
    else:
        piece = rng.integers(0, 256, size=int(rng.integers(1, 65)), dtype=np.uint8).tobytes()
    return data[:pos] + piece + data[pos:]


def delete_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    """Delete a random range of 1-256 bytes."""
    if not data:
        return data
    pos = int(rng.integers(0, len(data)))
    return data[:pos] + data[pos + int(rng.integers(1, 257)) :]


def truncate(data: bytes, rng: np.random.Generator) -> bytes:
    """Cut the file at a random point."""
    return data[: int(rng.integers(0, len(data) + 1))]


GENERIC: tuple[Mutator, ...] = (flip_bytes, insert_bytes, delete_bytes, truncate)
"""Byte-level mutations every format gets."""


def mutate(fmt: FuzzFormat, seed: bytes, rng: np.random.Generator) -> bytes:
    """1-3 mutations of `seed`, each drawn from the format's own and the generic ones."""
    pool = (*fmt.mutators, *GENERIC)
    data = seed
    for _ in range(int(rng.integers(1, 4))):
        mutator = pool[int(rng.integers(0, len(pool)))]
        try:
            data = mutator(data, rng)
        except Exception:  # noqa: BLE001, S112 - a structure-aware mutator met a file an earlier mutation broke
            continue
    return data
