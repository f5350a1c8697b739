"""Command-line argument syntax that only the `trfc` command has (``LOG:MU``)."""

from __future__ import annotations

import re
from pathlib import Path

from trfc.errors import UsageError

MU_SUFFIX_RANGE = (0.0, 2.0)
"""A μ after ':' must be in (low, high] [1]."""


def parse_log_spec(text: str) -> tuple[Path, float | None]:
    """``snow.csv:0.2`` → (snow.csv, 0.2); ``snow.csv`` → (snow.csv, None).

    A suffix that is not a number belongs to the path (``C:/logs/drive.mcap``).

    Raises:
        UsageError: the suffix is a number outside (0, 2].
    """
    head, sep, tail = text.rpartition(":")
    if sep and head and re.fullmatch(r"[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?", tail):
        mu = float(tail)
        low, high = MU_SUFFIX_RANGE
        if not low < mu <= high:
            raise UsageError(f"{text}: μ {mu:g} after ':' must be in ({low:g}, {high:g}]")
        return Path(head), mu
    return Path(text), None
