"""Every name and default value trfc uses, defined once.

The library's settings dataclasses take their defaults from here, and so do the `trfc`
command's options (their ``--help`` shows these values). This module imports nothing, so
the CLI can read it without loading numpy or scipy.

Numbers that belong to one subsystem's identification (bands, clocks, windows,
thresholds) live with it in `trfc.identification.settings` (`STEERING`, `WHEEL`); the
identification benchmark chose them (docs/identification.md).
"""

from __future__ import annotations

# --- names -------------------------------------------------------------------------------

METHODS = ("ct", "arx", "spectral", "rls")
"""Natural-frequency methods, in the order their columns are written (the registry
`trfc.identification.methods.ESTIMATORS` holds one estimator per name)."""
DEFAULT_METHOD = "ct"
"""The method whose f0 feeds μ: the most accurate in the identification benchmark."""
DEFAULT_METHODS = ("ct", "arx", "spectral")
"""Methods `trfc analyze` runs unless told (rls on request: it adds a fifth of the run time
and the same information as ct with a different memory)."""

SUBSYSTEMS = {"steering": "steer", "wheel": "wheel"}
"""The two subsystems and the stem of their results columns (``f0_steer_hz``)."""
ESTIMATES = {"steering": "lateral", "wheel": "longitudinal"}
"""Which friction estimate each subsystem's natural frequency gives."""

FUSIONS = ("adaptive", "paper")
"""Fusions of lateral and longitudinal μ: uncertainty-weighted and step-aware, or eq. 26."""
DEFAULT_FUSION = "adaptive"
"""The fusion that goes into ``mu_fused``."""

# --- fusion and the lateral restart ------------------------------------------------------

TAU0_S = 0.5
"""Time constant of eq. 26's complementary filters [s] (the paper's)."""
LATERAL_RESTART_S = 0.6
"""After a friction step the wheel estimate shows, the lateral fit restarts from the step
once this much data is in [s]; 0 keeps the paper's sliding windows."""

# --- simulation --------------------------------------------------------------------------

VEHICLE = "paper"
"""Vehicle parameter preset of the simulator (the paper's Table 1)."""
DURATION_S = 20.0
"""Length of a simulated drive without a scenario [s]."""
SPEED_MPS = 15.0
"""Vehicle speed of a simulated drive without a scenario [m/s]."""
STEER_RATE_HZ = 250.0
"""Simulated sample rate of assist-motor current and column speed [Hz]."""
WHEEL_RATE_HZ = 1000.0
"""Simulated sample rate of in-wheel-motor current and wheel speed [Hz]."""
VEHICLE_RATE_HZ = 100.0
"""Simulated sample rate of vehicle speed, yaw rate and the friction reference [Hz]."""
JITTER = 0.05
"""Simulated timestamp jitter: standard deviation in sample periods [1]."""
OUTPUT_NOISE = 0.02
"""Simulated speed-sensor noise: standard deviation relative to the noise-free signal's [1]."""
CURRENT_NOISE = 0.01
"""Simulated current-sensor noise: standard deviation relative to the current's [1]."""
ENCODINGS = ("json", "ros2")
"""MCAP message encodings the simulator writes."""

# --- dashboard ---------------------------------------------------------------------------

HOST = "127.0.0.1"
"""Address the dashboard serves on (loopback)."""
PORT = 8080
"""Port the dashboard tries first (the next free one if taken)."""

# --- colours (report and dashboard) ------------------------------------------------------

COLOURS = {
    "lateral": "#1f77b4",
    "longitudinal": "#ff7f0e",
    "fused": "#2ca02c",
    "fused_paper": "#9467bd",
    "reference": "#444444",
    "compare": "#d62728",
    "cursor": "#000000",
}
"""Colour of each estimate in every figure."""
METHOD_COLOURS = {"ct": "#2ca02c", "arx": "#1f77b4", "spectral": "#ff7f0e", "rls": "#9467bd"}
"""Colour of each method's f0 in every figure."""
