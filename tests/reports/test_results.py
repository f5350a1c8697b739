"""results.csv: significant digits, empty cells, text columns as they are."""

import math

import numpy as np
import pandas as pd
from hypothesis import given
from hypothesis import strategies as st
from trfc.reports.results import significant, write_csv


def _digits(text: str) -> int:
    """Significant digits of a number's shortest representation."""
    mantissa = text.lower().lstrip("-").split("e")[0].replace(".", "").lstrip("0")
    return len(mantissa.rstrip("0")) or 1


@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_significant_rounds_to_nine_digits(value):
    (r,) = significant(np.array([value]), 9)
    assert _digits(repr(float(r))) <= 9
    expected = float(f"{value:.9g}")
    if expected == 0 or value == 0:
        assert r == expected
    else:  # %.9g itself, or one unit in the 9th digit next to it at a near tie
        unit = 10.0 ** (math.floor(math.log10(abs(expected))) - 8)
        assert abs(r - expected) <= 1.000001 * unit


def test_significant_keeps_nan_inf_and_zero():
    out = significant(np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 5e-324, 1.23456789012e300]), 9)
    assert np.isnan(out[0]) and out[1] == np.inf and out[2] == -np.inf
    assert out[3] == 0 and math.copysign(1, out[4]) == -1
    assert out[5] == 5e-324 and out[6] == 1.23456789e300


def test_csv_has_empty_cells_for_nan_and_unquoted_text(tmp_path):
    table = pd.DataFrame(
        {
            "time_s": [0.05, 0.1, 3600.05],
            "mu_fused": [0.123456789123, np.nan, 1.0 / 3.0],
            "flags": pd.array(["", "gap|low_excitation", "not_covered"], dtype="string"),
        }
    )
    path = tmp_path / "r.csv"
    write_csv(table, path)
    assert path.read_text() == (
        "time_s,mu_fused,flags\n"
        "0.05,0.123456789,\n"
        "0.1,,gap|low_excitation\n"
        "3600.05,0.333333333,not_covered\n"
    )
