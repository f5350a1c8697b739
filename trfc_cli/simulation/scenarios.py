"""Friction profiles and the named scenarios of the paper and of the calibration runs."""

from __future__ import annotations

import math
from dataclasses import dataclass

from trfc.errors import UsageError


@dataclass(frozen=True)
class MuStep:
    """Friction from `start_s` until the next step."""

    start_s: float
    """When this friction begins [s]."""
    mu: float
    """Tire-road friction coefficient [1]."""


@dataclass(frozen=True)
class Scenario:
    """A named drive: friction profile, duration and speed."""

    name: str
    """Name used with ``--scenario``."""
    description: str
    """One line for the help text."""
    profile: tuple[MuStep, ...]
    """Friction steps, the first at 0 s."""
    duration_s: float
    """Length of the drive [s]."""
    speed_mps: float
    """Constant vehicle speed [m/s]."""


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "paper",
            "the paper's Sec. 5 run: μ 0.8 for 0-9 s, 0.2 for 9-18 s, 15 m/s",
            (MuStep(0.0, 0.8), MuStep(9.0, 0.2)),
            18.0,
            15.0,
        ),
        Scenario(
            "snow",
            "calibration run on compacted snow: μ 0.2 for 20 s at 15 m/s",
            (MuStep(0.0, 0.2),),
            20.0,
            15.0,
        ),
        Scenario(
            "cement",
            "calibration run on cement: μ 0.8 for 20 s at 15 m/s",
            (MuStep(0.0, 0.8),),
            20.0,
            15.0,
        ),
        Scenario(
            "three-step",
            "μ 0.9 for 0-8 s, 0.15 for 8-16 s, 0.4 for 16-24 s, 15 m/s",
            (MuStep(0.0, 0.9), MuStep(8.0, 0.15), MuStep(16.0, 0.4)),
            24.0,
            15.0,
        ),
    )
}
"""Built-in scenarios by name."""


def parse_mu_profile(items: list[str]) -> tuple[MuStep, ...]:
    """Parse ``--mu`` values such as ``["0.8", "0.2@9"]`` (μ, optionally ``@`` start [s]).

    The first item without ``@`` starts at 0 s. Steps are sorted by start time.

    Raises:
        UsageError: a value is not a number, μ is outside (0, 2], or two steps share a start.
    """
    steps: list[MuStep] = []
    for item in items:
        mu_text, _, start_text = item.partition("@")
        try:
            mu = float(mu_text)
            start = float(start_text) if start_text else 0.0
        except ValueError:
            raise UsageError(
                f"--mu {item!r}: expected MU or MU@START_S, e.g. 0.8 or 0.2@9"
            ) from None
        if not (math.isfinite(mu) and 0 < mu <= 2):  # noqa: PLR2004 - physical bound on μ
            raise UsageError(f"--mu {item!r}: μ must be in (0, 2]")
        if not (math.isfinite(start) and start >= 0):
            raise UsageError(f"--mu {item!r}: the start time must be ≥ 0 s")
        steps.append(MuStep(start, mu))
    steps.sort(key=lambda s: s.start_s)
    starts = [s.start_s for s in steps]
    if len(set(starts)) != len(starts):
        raise UsageError(f"--mu: two steps start at the same time ({starts})")
    if not steps or steps[0].start_s != 0:
        raise UsageError("--mu: the profile needs a step at 0 s (a value without @START_S)")
    return tuple(steps)
