"""The version of trfc: the one place it is written (pyproject.toml reads it from here).

A literal, not `importlib.metadata.version`: importing the metadata machinery costs a
third of `trfc --help`'s start-up.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
