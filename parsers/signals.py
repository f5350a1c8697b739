"""Canonical signal names and their SI units (docs/contracts.md).

Every reader delivers signals under these names and in these units, whatever the log called
them; everything downstream relies on nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CanonicalSignal:
    """A signal the pipeline knows by name."""

    name: str
    """Canonical name, e.g. ``steer_current``."""
    unit: str
    """SI unit of the values, e.g. ``A`` or ``rad/s``."""
    meaning: str
    """What the signal is, in a few words."""
    needed_for: str
    """Which estimate needs it (``lateral μ``, ``gating, optional``, ...)."""


CANONICAL_SIGNALS: dict[str, CanonicalSignal] = {
    s.name: s
    for s in (
        CanonicalSignal("steer_current", "A", "assist motor q-axis current", "lateral μ"),
        CanonicalSignal("steer_speed", "rad/s", "steering column angular speed", "lateral μ"),
        CanonicalSignal("wheel_current", "A", "in-wheel motor q-axis current", "longitudinal μ"),
        CanonicalSignal("wheel_speed", "rad/s", "angular speed of that wheel", "longitudinal μ"),
        CanonicalSignal("speed", "m/s", "vehicle longitudinal speed", "gating, optional"),
        CanonicalSignal("yaw_rate", "rad/s", "yaw rate", "gating, optional"),
        CanonicalSignal(
            "lateral_acceleration", "m/s^2", "lateral acceleration", "gating, optional"
        ),
        CanonicalSignal(
            "steering_angle", "rad", "steering-wheel (column) angle", "gating, optional"
        ),
        CanonicalSignal(
            "steer_torque",
            "N m",
            "torsion-bar (driver) torque on the column",
            "lateral μ, optional (second input of the column model)",
        ),
        CanonicalSignal("mu_ref", "1", "reference friction coefficient", "evaluation, optional"),
    )
}
"""Canonical signals by name, in the order of docs/contracts.md."""
