"""Signals on uniform clocks -> windows -> natural frequencies [Hz] and damping, per method."""
