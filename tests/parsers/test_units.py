"""Unit conversion of the torque signal (steer_torque) to N m."""

import pytest
from trfc.errors import ChannelError
from trfc.parsers.units import factor_to_si


@pytest.mark.parametrize(
    ("unit", "factor"), [("N m", 1.0), ("Nm", 1.0), ("N·m", 1.0), ("Ncm", 0.01), ("kNm", 1e3)]
)
def test_torque_units_convert_to_newton_metres(unit, factor):
    assert factor_to_si(unit, "N m", what="steer_torque") == factor


def test_a_torque_in_an_unknown_unit_names_the_fix():
    with pytest.raises(ChannelError, match=r"steer_torque is in 'lbf ft'.*give a scale"):
        factor_to_si("lbf ft", "N m", what="steer_torque")
