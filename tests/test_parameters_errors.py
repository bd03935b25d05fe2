"""Every bad Parameters input is a ValueError naming the right field."""

from __future__ import annotations

import pytest

import rvmodel
from rvmodel import Parameters


def test_unknown_name_is_a_value_error():
    # on the old main: TypeError from the dataclass __init__
    with pytest.raises(ValueError, match="unknown parameter 'unknown'"):
        Parameters(unknown=1)


def test_too_many_positional_values_is_a_value_error():
    with pytest.raises(ValueError):
        Parameters(*range(200))


@pytest.mark.parametrize("field", ["speed_rpm", "max_revolutions", "inlet_pressure_bar_g"])
def test_huge_integer_is_a_value_error(field):
    # on the old main: OverflowError (int too large to convert to float)
    with pytest.raises(ValueError, match=field):
        Parameters(**{field: 10**400})


def test_replace_with_huge_integer_is_a_value_error():
    with pytest.raises(ValueError, match="speed_rpm"):
        Parameters().replace(speed_rpm=-(10**400))


def _refused(**kw) -> bool:
    try:
        Parameters(**kw)
    except ValueError:
        return True
    return False


def test_too_thick_vane_names_the_vane():
    # on the old main the message named dead_volume_cm3, which the user had not touched
    thick = next(t for t in (20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0) if _refused(vane_thickness_mm=t))
    with pytest.raises(ValueError) as info:
        Parameters(vane_thickness_mm=thick)
    msg = str(info.value)
    assert msg.startswith(f"vane_thickness_mm = {thick}")
    # the allowed thickness it states is allowed, and a little more is not
    t_max = float(msg.split("vane_thickness_mm <= ")[1].split(",")[0])
    Parameters(vane_thickness_mm=t_max * 0.99)
    with pytest.raises(ValueError):
        Parameters(vane_thickness_mm=t_max * 1.05)


def test_too_small_dead_volume_still_names_the_dead_volume():
    with pytest.raises(ValueError) as info:
        Parameters(dead_volume_cm3=0.0001)
    assert str(info.value).startswith("dead_volume_cm3 = ")


def test_signature_still_lists_the_fields():
    import inspect

    assert "speed_rpm" in inspect.signature(rvmodel.Parameters).parameters
