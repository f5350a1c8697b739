"""Commands whose optional dependencies (pyproject extras) are not installed say so in one line."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from trfc.errors import TrfcError

EXTRAS = {"reports": ("plotly",), "viewer": ("viser",)}
"""The packages of each extra that a command imports."""


class MissingExtraError(TrfcError, ImportError):
    """A command needs an optional part of trfc that is not installed."""


@contextlib.contextmanager
def needs_extra(extra: str, command: str, *, enabled: bool = True) -> Iterator[None]:
    """Turn a missing package of `extra`, imported inside, into a `MissingExtraError`.

    Raises:
        MissingExtraError: ``<command> needs the <extra> extra: pip install 'trfc[<extra>]'``.
    """
    try:
        yield
    except ModuleNotFoundError as err:
        top = (err.name or "").split(".")[0]
        if not enabled or top not in EXTRAS[extra]:
            raise
        raise MissingExtraError(
            f"{command} needs the {extra} extra: pip install 'trfc[{extra}]'"
        ) from err
