"""The drive-log simulator: the paper's steering and in-wheel-motor models with known friction.

Modules, in data-flow order: `vehicle` (parameter sets), `models` (state space, transfer
functions, natural frequencies, stability), `excitation` (motor currents), `integrate`
(exact piecewise-linear integration), `scenarios` (μ profiles), `simulate` (sensors and the
whole run), `writers` (MCAP and CSV output).
"""
