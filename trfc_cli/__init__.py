"""trfc: tire-road friction coefficient from steering and in-wheel-motor natural frequencies.

The package holds the estimation pipeline (signals -> windows -> natural frequencies -> μ ->
fused μ), the drive-log simulator and the `trfc` command. Importing it is cheap: heavy
modules are imported where they are used.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("trfc")
except PackageNotFoundError:  # pragma: no cover - only when run from a bare source tree
    __version__ = "0+unknown"

__all__ = ["__version__"]
