"""Parameters: validation of every bad input (issue item 7), immutability, documentation."""

import dataclasses
import math
import re

import numpy as np
import pytest

from rvmodel import Parameters
from rvmodel.parameters import P_ATM_BAR


def _raises(field_name, value, allowed_pattern, **kw):
    """ValueError whose message names the field, the value and the allowed range."""
    with pytest.raises(ValueError) as info:
        Parameters(**kw)
    msg = str(info.value)
    assert field_name in msg, msg
    assert repr(value) in msg or f"{value:g}" in msg, msg
    assert "allowed" in msg, msg
    assert re.search(allowed_pattern, msg), msg
    return msg


def test_defaults_valid_and_describe_the_prototype():
    p = Parameters()
    assert (p.rotor_radius_mm, p.cylinder_radius_mm, p.chamber_length_mm) == (29.0, 35.0, 10.0)  # docs/model.md §1
    assert (p.vane_length_mm, p.vane_thickness_mm) == (16.0, 4.0)
    # Table 1: ξ = 0.3, ζ = 5.0e-3 per (rev/s) (no unit printed; docs/validation.md)
    assert (p.friction_xi, p.friction_zeta_Nms) == (0.3, pytest.approx(5.0e-3 / (2 * np.pi)))
    assert p.pressure_ratio == pytest.approx((P_ATM_BAR + p.inlet_pressure_bar_g) / p.outlet_pressure_bar)


@pytest.mark.parametrize("r_r", [35.0, 36.0, 50.0])
def test_rotor_not_smaller_than_cylinder(r_r):
    _raises("rotor_radius_mm", r_r, r"cylinder_radius_mm", rotor_radius_mm=r_r)


@pytest.mark.parametrize("length", [12.0, 11.9, 5.0])
def test_vane_shorter_than_largest_protrusion(length):
    # 2ε = 2(35 − 29) = 12 mm
    _raises("vane_length_mm", length, r"> ?12", vane_length_mm=length)


def test_inlet_pressure_not_above_outlet():
    _raises("inlet_pressure_bar_g", 0.0, r"\(0, 20\]", inlet_pressure_bar_g=0.0)
    _raises("inlet_pressure_bar_g", -0.5, r"\(0, 20\]", inlet_pressure_bar_g=-0.5)
    msg = _raises(
        "inlet_pressure_bar_g",
        2.0,
        r"> ?2\.48675|> ?2\.487",
        inlet_pressure_bar_g=2.0,
        outlet_pressure_bar=3.5,
    )
    assert "outlet_pressure_bar" in msg
    _raises(
        "inlet_pressure_bar_g",
        1.0,
        r"inlet_pressure_bar_g >",
        inlet_pressure_bar_g=1.0,
        outlet_pressure_bar=P_ATM_BAR + 1.0,
    )  # equal: not above


@pytest.mark.parametrize("speed", [0.0, -1.0, -240.0])
def test_speed_not_positive(speed):
    _raises("speed_rpm", speed, r"\(0, 3000\]", speed_rpm=speed)


@pytest.mark.parametrize("name", ["rotor_inertia_kgm2", "cylinder_inertia_kgm2", "flywheel_inertia_kgm2"])
def test_negative_inertia(name):
    _raises(name, -1e-4, r"[\[(]0, 1\]", **{name: -1e-4})


@pytest.mark.parametrize("name", ["rotor_inertia_kgm2", "cylinder_inertia_kgm2"])
def test_zero_member_inertia(name):
    _raises(name, 0.0, r"\(0, 1\]", **{name: 0.0})


@pytest.mark.parametrize(
    "name,value,allowed",
    [
        ("slot_clearance_mm", -0.01, r"\[0, 0\.5\]"),
        ("radial_gap_um", -1.0, r"\[0, 500\]"),
        ("end_gap_um", -5.0, r"\[0, 500\]"),
    ],
)
def test_negative_clearance(name, value, allowed):
    _raises(name, value, allowed, **{name: value})


NUMERIC_FIELDS = ["inlet_pressure_bar_g", "speed_rpm", "rotor_radius_mm", "cylinder_radius_mm",
                  "vane_length_mm", "dead_volume_cm3", "inlet_area_mm2", "friction_xi",
                  "cylinder_inertia_kgm2", "slot_clearance_mm", "motor_a1", "rtol"]  # fmt: skip


@pytest.mark.parametrize("name", NUMERIC_FIELDS)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_rejected(name, value):
    with pytest.raises(ValueError) as info:
        Parameters(**{name: value})
    msg = str(info.value)
    assert name in msg and repr(value) in msg and "allowed" in msg, msg


def test_nan_via_replace_rejected():
    with pytest.raises(ValueError, match="speed_rpm = nan"):
        Parameters().replace(speed_rpm=float("nan"))


@pytest.mark.parametrize(
    "name,value",
    [
        ("variant", "III"),
        ("variant", "i"),
        ("gas", "perfect"),
        ("load", "brake"),
        ("leakage_model", "fano"),
        ("friction_form", "signed"),
    ],
)
def test_wrong_choice_strings(name, value):
    with pytest.raises(ValueError) as info:
        Parameters(**{name: value})
    msg = str(info.value)
    assert name in msg and repr(value) in msg and "allowed" in msg, msg
    for choice in dataclasses.fields(Parameters)[[f.name for f in dataclasses.fields(Parameters)].index(name)].metadata[
        "choices"
    ]:
        assert choice in msg


def test_wrong_types_rejected():
    for kw in (dict(speed_rpm="240"), dict(heat_transfer="yes"), dict(max_revolutions=2.5),
               dict(inlet_pressure_bar_g=True)):  # fmt: skip
        with pytest.raises(ValueError, match=next(iter(kw))):
            Parameters(**kw)


def test_numpy_scalars_accepted():
    p = Parameters(max_revolutions=np.int64(20), speed_rpm=np.float32(120.0))
    assert p.max_revolutions == 20
    assert type(p.max_revolutions) is int and type(p.speed_rpm) is float


def test_unknown_field_in_replace():
    with pytest.raises(ValueError, match="spede_rpm"):
        Parameters().replace(spede_rpm=100.0)


def test_replace_validates_and_keeps_original():
    p = Parameters()
    q = p.replace(speed_rpm=120.0, variant="II")
    assert (q.speed_rpm, q.variant) == (120.0, "II")
    assert (p.speed_rpm, p.variant) == (240.0, "I")
    with pytest.raises(ValueError, match="speed_rpm"):
        p.replace(speed_rpm=-5.0)


def test_immutable():
    p = Parameters()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.speed_rpm = 100.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.variant = "II"  # type: ignore[misc]


def test_describe_lists_every_field_with_unit_and_provenance():
    rows = Parameters.describe()
    names = [f.name for f in dataclasses.fields(Parameters)]
    assert [r["name"] for r in rows] == names
    defaults = Parameters().to_dict()
    for r in rows:
        assert r["unit"].strip(), r
        assert r["provenance"].strip(), r
        assert r["doc"].strip(), r
        assert r["allowed"].strip(), r
        assert r["default"] == defaults[r["name"]]


# docs/model.md marks these as not given by the paper (assumptions the code must expose as such).
ASSUMED = ["dead_volume_cm3", "inlet_area_mm2", "inlet_open_deg", "inlet_cutoff_deg", "discharge_area_mm2",
           "port_ramp_deg", "radial_gap_um", "end_gap_um", "rotor_inertia_kgm2", "cylinder_inertia_kgm2",
           "motor_a1", "inlet_temperature_K", "wall_temperature_K", "contact_stiffness_N_m",
           "contact_restitution", "motor_inertia_kgm2", "slot_back_pressure_bar", "coupling_stiffness_Nm_rad",
           "coupling_damping_ratio"]  # fmt: skip


def test_assumptions_documented_as_such():
    rows = {r["name"]: r for r in Parameters.describe()}
    for name in ASSUMED:
        prov = rows[name]["provenance"].lower()
        assert "assumption" in prov or "calibrated" in prov, (name, prov)
    # and nothing that is an assumption claims the paper as its only source
    for name, r in rows.items():
        prov = r["provenance"].lower()
        if "assumption" in prov:
            assert not prov.startswith("paper table"), (name, prov)


def test_defaults_within_their_own_ranges():
    """Every documented default passes its own validation and the describe() range text."""
    for r in Parameters.describe():
        m = re.fullmatch(r"([\[(])(\S+), (\S+)([\])])", r["allowed"])
        if not m:
            continue
        lo, hi, v = float(m.group(2)), float(m.group(3)), float(r["default"])
        assert lo < v if m.group(1) == "(" else lo <= v, r
        assert v < hi if m.group(4) == ")" else v <= hi, r


def test_dead_volume_too_small_for_vane_correction_rejected():
    with pytest.raises(ValueError, match="dead_volume_cm3"):
        Parameters(dead_volume_cm3=0.0005)


def test_every_plausible_range_has_a_provenance_and_contains_the_default():
    for r in Parameters.describe():
        rng = Parameters.plausible_range(r["name"])
        if rng is None:
            continue
        lo, hi, prov = rng
        assert lo < hi and prov, r["name"]
        d = r["default"]
        assert lo <= d <= hi, (r["name"], d, rng)


def test_none_is_accepted_only_where_declared():
    assert Parameters(slot_back_pressure_bar=None).slot_back_pressure_bar is None
    with pytest.raises(ValueError, match="speed_rpm"):
        Parameters(speed_rpm=None)


def test_declared_controls_offer_only_allowed_values():
    """A field's Control (how the dashboard offers it) stays inside what rvmodel allows:
    the offered range within the field's range and around its default, a step that fits
    (combinations, e.g. of the geometry, are rvmodel's to refuse)."""
    from rvmodel.parameters import MAIN, Control

    controls = Parameters.controls()
    assert set(Parameters.controls(MAIN)) == {
        "inlet_pressure_bar_g",
        "speed_rpm",
        "variant",
        "flywheel_inertia_kgm2",
        "slot_clearance_mm",
    }
    rows = {r["name"]: r for r in Parameters.describe()}
    for name, c in controls.items():
        assert isinstance(c, Control) and c.group, name
        r = rows[name]
        if c.soft is None:
            assert r["choices"] is not None or isinstance(r["default"], bool), name
            continue
        lo, hi = c.soft
        assert lo < hi and 0 < c.step <= hi - lo, name
        assert r["low"] <= lo and hi <= r["high"], (name, c.soft, r["allowed"])
        assert lo <= r["default"] <= hi, (name, c.soft, r["default"])
        if c.group == MAIN:
            assert c.label and c.hint and c.format, name
