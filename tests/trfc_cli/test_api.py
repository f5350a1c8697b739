"""The public API: `import trfc` is cheap, names resolve, in-memory logs analyse like files."""

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import trfc
from trfc.errors import ChannelError, LogFormatError

from tests.helpers import simulated


def test_import_loads_no_numerical_library():
    code = (
        "import sys, trfc; "
        "print(sorted(m for m in ('numpy', 'scipy', 'pandas', 'pyarrow') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_every_public_name_resolves():
    for name in trfc.__all__:
        assert getattr(trfc, name) is not None, name
    assert sorted(dir(trfc)) == sorted(trfc.__all__)
    with pytest.raises(AttributeError, match="module 'trfc' has no attribute 'nope'"):
        _ = trfc.nope


def _as_frame(log):
    """The simulated wheel and steering signals on the wheel clock, as a user's DataFrame."""
    t = log.signals["wheel_speed"].time_s
    columns = {"time_s": t}
    for name in ("steer_current", "steer_speed", "wheel_current", "wheel_speed", "mu_ref"):
        s = log.signals[name]
        columns[name] = np.interp(t, s.time_s, s.values)
    return pd.DataFrame(columns)


def test_dataframe_log_gives_the_simulated_friction():
    log, _ = simulated(profile=((0.0, 0.8),), duration_s=12.0, noise=0.02, seed=3)
    frame = _as_frame(log)
    analysis = trfc.analyze(trfc.log_from_frame(frame, name="drive7"))
    assert analysis.input_sha256 is None and analysis.log.name == "drive7"
    file_like = trfc.analyze(log)
    # the same signals on another clock (linear interpolation to the wheel's 1 kHz): the
    # steady fused μ agrees within 0.02, well inside the calibration's own uncertainty
    a = np.nanmedian(analysis.table["mu_fused"].to_numpy()[-100:])
    b = np.nanmedian(file_like.table["mu_fused"].to_numpy()[-100:])
    assert abs(a - b) < 0.02


def test_arrays_log_keeps_each_clock_and_drops_nan():
    t = np.arange(5) * 0.1
    log = trfc.log_from_arrays(
        {"steer_current": (t, [1.0, np.nan, 3.0, 4.0, 5.0]), "mu_ref": (t[:2], [0.8, 0.8])},
        name="bench",
    )
    assert log.path is None and log.format == "memory" and log.name == "bench"
    assert log.signals["steer_current"].time_s.tolist() == [0.0, 0.2, 0.30000000000000004, 0.4]
    assert log.signals["steer_current"].unit == "A"
    assert log.signals["mu_ref"].values.size == 2


@pytest.mark.parametrize(
    ("signals", "error", "message"),
    [
        (
            {"steer_amps": ([0.0], [1.0])},
            ChannelError,
            r"^x: 'steer_amps' is not a canonical signal; use one of steer_current, ",
        ),
        (
            {"speed": ([0.0, 1.0], [1.0])},
            LogFormatError,
            r"^x: speed has 2 times and 1 values; give one time a value$",
        ),
        (
            {"speed": ([0.0, 1.0], [np.nan, np.nan])},
            LogFormatError,
            r"^x: speed has no values, only NaN$",
        ),
        (
            {"speed": ([0.0, np.inf], [1.0, 2.0])},
            LogFormatError,
            r"^x: speed has a time that is not a finite number$",
        ),
        (
            {"speed": ([1.0, 0.0], [1.0, 2.0])},
            LogFormatError,
            r"^x: speed times must increase; sort them first$",
        ),
    ],
)
def test_arrays_errors(signals, error, message):
    with pytest.raises(error, match=message):
        trfc.log_from_arrays(signals, name="x")


def test_frame_errors():
    with pytest.raises(
        ChannelError, match=r"^df: no time column 'time_s'; columns: t, speed; pass time_column=$"
    ):
        trfc.log_from_frame(pd.DataFrame({"t": [0.0], "speed": [1.0]}), name="df")
    with pytest.raises(
        ChannelError,
        match=r"^df: no column is a canonical signal \(steer_current, .*\); rename the columns first$",
    ):
        trfc.log_from_frame(pd.DataFrame({"time_s": [0.0], "v": [1.0]}), name="df")


def test_in_memory_log_without_subsystems_names_itself():
    log = trfc.log_from_arrays({"speed": ([0.0, 1.0], [10.0, 10.0])}, name="only-speed")
    with pytest.raises(LogFormatError, match=r"^only-speed: no subsystem can be identified"):
        trfc.analyze(log)
