"""Running window statistics: pandas' numbers without pandas (`identification.rolling`).

The gates and the fusion used ``pandas.Series(x).rolling(...)``; these functions replace it
and must give the same numbers: the mean to the last bit (it is pandas' own sequence of
float operations), the median and the maximum as equal values (order statistics; only the
sign of a zero may differ, and every caller compares absolute values or differences).
"""

import numpy as np
import pandas as pd
import pytest
from trfc.identification import rolling

SEEDS = range(40)


def _series(seed: int) -> np.ndarray:
    """A series with what the rolling functions must handle: NaN, ±inf, signed zeros, runs of
    one value (pandas' mean returns that value exactly there) and long gaps."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 2500))
    x = rng.normal(size=n) * 10 ** rng.uniform(-3, 3)
    if seed % 2:
        x = np.abs(x)  # all positive: pandas clamps a negative round-off mean to 0
    x[rng.random(n) < 0.1] = np.nan
    x[rng.random(n) < 0.02] = np.inf
    x[rng.random(n) < 0.02] = -np.inf
    x[rng.random(n) < 0.05] = 0.0
    x[rng.random(n) < 0.05] = -0.0
    if n > 400:
        x[100:250] = 0.3
        x[300:380] = np.nan
    return x


def _same_values(mine: np.ndarray, theirs: np.ndarray) -> None:
    np.testing.assert_array_equal(mine, theirs)  # NaN where NaN; 0.0 == -0.0


@pytest.mark.parametrize("seed", SEEDS)
def test_the_centred_mean_is_pandas_to_the_bit(seed):
    x = _series(seed)
    window = int(np.random.default_rng(seed).integers(1, 300))
    theirs = pd.Series(x).rolling(window, min_periods=1, center=True).mean().to_numpy()
    assert rolling.centred_mean(x, window).tobytes() == theirs.tobytes()


def test_the_centred_mean_of_a_long_series_is_pandas_to_the_bit(monkeypatch):
    """Beyond `MEAN_SAMPLES` pandas computes it (its import is then small beside the loop)."""
    x = _series(3)
    monkeypatch.setattr(rolling, "MEAN_SAMPLES", 10)
    theirs = pd.Series(x).rolling(50, min_periods=1, center=True).mean().to_numpy()
    assert rolling.centred_mean(x, 50).tobytes() == theirs.tobytes()


@pytest.mark.parametrize("seed", SEEDS)
def test_the_centred_max_is_pandas(seed):
    x = _series(seed)
    window = int(np.random.default_rng(seed).integers(1, 600))
    theirs = pd.Series(x).rolling(window, min_periods=1, center=True).max().to_numpy()
    _same_values(rolling.centred_max(x, window), theirs)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("long_window", [False, True])
def test_the_trailing_median_is_pandas(seed, long_window):
    """Short windows are sorted whole, long ones kept in one sorted list."""
    x = _series(seed)
    rng = np.random.default_rng(seed)
    window = int(rng.integers(65, 1500) if long_window else rng.integers(1, 65))
    least = int(rng.integers(1, window + 1))
    theirs = pd.Series(x).rolling(window, min_periods=least).median().to_numpy()
    _same_values(rolling.trailing_median(x, window, min_periods=least), theirs)


def test_the_trailing_median_of_a_long_series_is_pandas(monkeypatch):
    x = _series(5)
    monkeypatch.setattr(rolling, "MEDIAN_SAMPLES", 10)
    theirs = pd.Series(x).rolling(200, min_periods=3).median().to_numpy()
    _same_values(rolling.trailing_median(x, 200, min_periods=3), theirs)


def test_a_trailing_median_needing_more_values_than_its_window_is_refused_as_by_pandas():
    with pytest.raises(ValueError, match="min_periods 5 must be <= window 4"):
        rolling.trailing_median(np.ones(10), 4, min_periods=5)
    with pytest.raises(ValueError, match="min_periods 5 must be <= window 4"):
        pd.Series(np.ones(10)).rolling(4, min_periods=5).median()


def test_empty_series():
    empty = np.empty(0)
    assert rolling.trailing_median(empty, 3, min_periods=1).size == 0
    assert rolling.centred_max(empty, 3).size == 0
    assert rolling.centred_mean(empty, 3).size == 0


@pytest.mark.parametrize("seed", SEEDS[:10])
def test_forward_fill_and_shift_are_pandas(seed):
    x = _series(seed)
    np.testing.assert_array_equal(rolling.forward_filled(x), pd.Series(x).ffill().to_numpy())
    for periods in (0, 1, 7, x.size, x.size + 3):
        theirs = pd.Series(x).shift(periods).to_numpy()
        np.testing.assert_array_equal(rolling.shifted(x, periods), theirs)
