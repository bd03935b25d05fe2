"""Cross-section coordinates (rvmodel.physics.section) against the model's own geometry."""

import numpy as np
import pytest

from rvmodel.physics import geometry
from rvmodel.physics.section import cross_section, polygon_area

# Prototype, paper Table 2 (SI).
RR, RC, L, T, VANE = 29e-3, 35e-3, 25e-3, 4e-3, 16e-3
ANGLES = np.radians([0.0, 1.0, 30.0, 90.0, 163.0, 180.0, 250.0, 330.0, 359.0])


def _inside(poly, pt):
    """Point in convex polygon (corners in order), either orientation."""
    x, y = poly
    cross = [(x[(i + 1) % 4] - x[i]) * (pt[1] - y[i]) - (y[(i + 1) % 4] - y[i]) * (pt[0] - x[i]) for i in range(4)]
    return all(c >= -1e-12 for c in cross) or all(c <= 1e-12 for c in cross)


@pytest.mark.parametrize("theta", ANGLES)
def test_wall_point_on_bore_at_cylinder_angle(theta):
    s = cross_section(theta, RR, RC, VANE, T)
    w = s.wall_point
    assert np.hypot(*w) == pytest.approx(RC, rel=1e-12)
    # polar angle of W from O_c, measured from +y counter-clockwise, is θ_c = θ − γ
    ang = np.arctan2(-w[0], w[1])
    expected = geometry.cylinder_angle(theta, RR, RC)
    assert np.angle(np.exp(1j * (ang - expected))) == pytest.approx(0.0, abs=1e-12)
    assert s.theta_c == pytest.approx(float(expected))
    # W is R_rc from the rotor centre (Eq. 11)
    assert np.hypot(*(w - s.rotor_centre)) == pytest.approx(float(geometry.vane_length(theta, RR, RC)))


@pytest.mark.parametrize("theta", ANGLES)
def test_vane_crosses_bore_inside_slot(theta):
    s = cross_section(theta, RR, RC, VANE, T, slot_clearance=0.1e-3)
    assert _inside(s.vane, s.wall_point)
    assert _inside(s.slot, s.wall_point)
    # the slot axis (mid-line of its long sides) passes through W
    mid0 = 0.5 * (s.slot[:, 0] + s.slot[:, 3])
    mid1 = 0.5 * (s.slot[:, 1] + s.slot[:, 2])
    d, e = mid1 - mid0, s.wall_point - mid0
    assert abs(d[0] * e[1] - d[1] * e[0]) / np.hypot(*d) < 1e-12
    # the vane tip is beyond the bore and inside the slot; the vane root is on the rotor
    tip = 0.5 * (s.vane[:, 1] + s.vane[:, 2])
    assert np.hypot(*tip) > RC
    assert _inside(s.slot, tip)
    root = s.vane[:, 0]
    assert np.hypot(*(root - s.rotor_centre)) == pytest.approx(RR)
    # slot width = thickness + clearance
    assert np.hypot(*(s.slot[:, 0] - s.slot[:, 3])) == pytest.approx(T + 0.1e-3)


def test_tangency_and_circles():
    s = cross_section(0.7, RR, RC, VANE, T)
    assert np.allclose(np.hypot(*s.bore), RC)
    assert np.allclose(np.hypot(s.rotor[0], s.rotor[1] - (RC - RR)), RR)
    # the rotor touches the bore at T
    assert np.hypot(*(s.tangency - s.rotor_centre)) == pytest.approx(RR)
    assert np.hypot(*s.tangency) == pytest.approx(RC)
    assert np.all(np.hypot(*s.cylinder_outer) > RC + VANE)


@pytest.mark.parametrize("deg", [20, 45, 90, 135, 163, 200, 270, 315, 340])
def test_chamber_areas_match_model_volumes(deg):
    """Polygon area × length = the model's chamber volumes (Eq. 12-13 with the vane taken out).

    Within 1 % plus 0.01 cm³: the model takes the vane out as a strip (t/2)(R_rc − R_r) per
    chamber, which is a few thousandths of a cm³ off the exact shape next to the tangency point.
    """
    theta = np.radians(deg)
    s = cross_section(theta, RR, RC, VANE, T, n=721)
    v_s, _, v_d, _ = geometry.chamber_volumes(theta, RR, RC, L, T, 0.0)
    for poly, v in ((s.suction, float(v_s)), (s.discharge, float(v_d))):
        assert polygon_area(poly) * L == pytest.approx(v, rel=0.01, abs=1e-8)
    # the two chambers plus the vane part in between fill the crescent
    crescent = np.pi * (RC**2 - RR**2)
    vane_between = T * (float(geometry.vane_length(theta, RR, RC)) - RR)
    total = polygon_area(s.suction) + polygon_area(s.discharge) + vane_between
    assert total == pytest.approx(crescent, rel=0.01)


def test_suction_grows_through_the_revolution():
    areas = [polygon_area(cross_section(np.radians(d), RR, RC, VANE, T).suction) for d in range(10, 351, 20)]
    assert np.all(np.diff(areas) > 0)


def test_chamber_empty_next_to_the_tangency_point():
    s = cross_section(np.radians(0.5), RR, RC, VANE, T)
    assert s.suction.shape == (2, 0)
    assert s.discharge.shape[1] > 100
    s = cross_section(np.radians(359.5), RR, RC, VANE, T)
    assert s.discharge.shape == (2, 0)


def test_angle_wraps_and_bad_geometry():
    a = cross_section(np.radians(30), RR, RC, VANE, T)
    b = cross_section(np.radians(390), RR, RC, VANE, T)
    assert np.allclose(a.suction, b.suction)
    with pytest.raises(ValueError):
        cross_section(0.0, RC, RR, VANE, T)


def test_section_of_parameters_and_radii():
    import rvmodel
    from rvmodel.physics.section import section_of

    p = rvmodel.Parameters(slot_clearance_mm=0.05)
    s = section_of(p, 90.0)
    ref = cross_section(np.radians(90.0), 29e-3, 35e-3, 16e-3, 4e-3, slot_clearance=0.05e-3)
    assert np.allclose(s.suction, ref.suction) and np.allclose(s.slot, ref.slot)
    assert s.bore_radius == pytest.approx(35e-3)
    assert np.allclose(np.hypot(*s.cylinder_outer), s.outer_radius)
    assert s.outer_radius > s.bore_radius + 16e-3
