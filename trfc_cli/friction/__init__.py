"""Natural frequencies [Hz] of the friction modes -> μ per subsystem (calibration) -> fused μ."""
