"""Geometry and kinematics (rvmodel.physics.geometry) against closed forms, finite differences and quadrature.

Prototype of the paper's Table 2; docs/model.md §1.
"""

import numpy as np
import pytest
from scipy.integrate import quad

from rvmodel.physics import geometry as G

RR, RC, L, TV, V0 = 29e-3, 35e-3, 25e-3, 4e-3, 0.1e-6
EPS = RC - RR
THETA = np.linspace(0.0, 2.0 * np.pi, 721)
H = 1e-6  # central-difference step (rad); truncation error ~h², round-off ~1e-16/h


def _cdiff(f, theta, h=H):
    return (f(theta + h) - f(theta - h)) / (2.0 * h)


def test_vane_length_end_points():
    assert G.vane_length(0.0, RR, RC) == pytest.approx(RR, rel=1e-14)
    assert G.vane_length(np.pi, RR, RC) == pytest.approx(RC + EPS, rel=1e-14)
    assert G.vane_length(2.0 * np.pi, RR, RC) == pytest.approx(RR, rel=1e-14)


def test_vane_length_is_distance_to_bore():
    """R_rc(θ) is the distance from O_r along the vane direction to the bore circle |x − O_c| = R_c."""
    rrc = G.vane_length(THETA, RR, RC)
    # O_r at the origin, O_c at distance ε opposite to the tangency point (θ = 0 points to it)
    x = rrc * np.cos(THETA) + EPS
    y = rrc * np.sin(THETA)
    np.testing.assert_allclose(np.hypot(x, y), RC, rtol=1e-13)


def test_kinematic_ratio_two_forms_agree():
    """k = R_rc/(R_c cos γ) (Eq. 20 factor) equals 1 − ε cos θ/(R_c cos γ)."""
    g = G.gamma(THETA, RR, RC)
    k_a = G.vane_length(THETA, RR, RC) / (RC * np.cos(g))
    k_b = 1.0 - EPS * np.cos(THETA) / (RC * np.cos(g))
    np.testing.assert_allclose(k_a, k_b, rtol=1e-13)
    np.testing.assert_allclose(G.kinematic_ratio(THETA, RR, RC), k_a, rtol=1e-13)


def test_kinematic_ratio_range_prototype():
    k = G.kinematic_ratio(np.linspace(0, 2 * np.pi, 100001), RR, RC)
    assert k.min() == pytest.approx(RR / RC, abs=1e-9)
    assert k.max() == pytest.approx((RC + EPS) / RC, abs=1e-9)
    assert round(k.min(), 3) == 0.829 and round(k.max(), 3) == 1.171
    assert G.kinematic_ratio(0.0, RR, RC) == pytest.approx(RR / RC, rel=1e-14)
    assert G.kinematic_ratio(np.pi, RR, RC) == pytest.approx((RC + EPS) / RC, rel=1e-14)


def test_kinematic_ratio_is_derivative_of_cylinder_angle():
    """k = d(θ − γ)/dθ numerically, and the mean of k over a revolution is 1 (θ_c gains 2π)."""
    fd = _cdiff(lambda t: G.cylinder_angle(t, RR, RC), THETA)
    np.testing.assert_allclose(G.kinematic_ratio(THETA, RR, RC), fd, atol=1e-8)
    assert G.cylinder_angle(2 * np.pi, RR, RC) - G.cylinder_angle(0.0, RR, RC) == pytest.approx(2 * np.pi)
    mean_k = quad(lambda t: G.kinematic_ratio(t, RR, RC), 0, 2 * np.pi)[0] / (2 * np.pi)
    assert mean_k == pytest.approx(1.0, rel=1e-12)


def test_kinematic_ratio_derivative_vs_finite_difference():
    fd = _cdiff(lambda t: G.kinematic_ratio(t, RR, RC), THETA)
    kp = G.kinematic_ratio_derivative(THETA, RR, RC)
    scale = np.abs(kp).max()
    assert scale > 0.1  # k swings ±17 %: k' is of order ε/R_c
    np.testing.assert_allclose(kp, fd, atol=1e-7 * scale)


def test_vane_length_derivative_vs_finite_difference():
    fd = _cdiff(lambda t: G.vane_length(t, RR, RC), THETA)
    d = G.vane_length_derivative(THETA, RR, RC)
    np.testing.assert_allclose(d, fd, atol=1e-7 * EPS)


def test_swept_area_rate_vs_finite_difference_and_definition():
    fd = _cdiff(lambda t: G.swept_area_integral(t, RR, RC, L), THETA)
    ds = G.swept_area_rate(THETA, RR, RC, L)
    np.testing.assert_allclose(ds, fd, atol=1e-7 * ds.max())
    rrc = G.vane_length(THETA, RR, RC)
    np.testing.assert_allclose(ds, 0.5 * L * (rrc**2 - RR**2), rtol=1e-13, atol=1e-20)


def test_crescent_volume():
    s_full = G.swept_area_integral(2.0 * np.pi, RR, RC, L)
    assert s_full == pytest.approx(np.pi * (RC**2 - RR**2) * L, rel=1e-13)
    assert G.crescent_volume(RR, RC, L) == pytest.approx(np.pi * (RC**2 - RR**2) * L, rel=1e-15)
    assert s_full * 1e6 == pytest.approx(30.16, abs=0.005)  # cm³, docs/model.md §1


@pytest.mark.parametrize("theta", np.linspace(0.0, 2.0 * np.pi, 13))
def test_swept_volume_vs_quadrature(theta):
    """The closed form of S(θ) equals the quadrature of (l/2)(R_rc² − R_r²) (no stray θ: Eq. 13 typo)."""
    ref = quad(lambda t: 0.5 * L * (G.vane_length(t, RR, RC) ** 2 - RR**2), 0.0, theta, epsabs=1e-16, epsrel=1e-12)[0]
    assert G.swept_area_integral(theta, RR, RC, L) == pytest.approx(ref, rel=1e-10, abs=1e-16)


def test_suction_discharge_and_vane_volume_constant():
    v_s, dv_s, v_d, dv_d = G.chamber_volumes(THETA, RR, RC, L, TV, V0)
    vane = TV * L * (G.vane_length(THETA, RR, RC) - RR)
    total = v_s + v_d + vane - 2.0 * V0
    np.testing.assert_allclose(total, np.pi * (RC**2 - RR**2) * L, rtol=1e-13)
    # the derivatives: dV_s + dV_d = −t l dR_rc/dθ
    np.testing.assert_allclose(dv_s + dv_d, -TV * L * G.vane_length_derivative(THETA, RR, RC), atol=1e-18)


def test_chamber_volume_derivatives_vs_finite_difference():
    def vs(t):
        return G.chamber_volumes(t, RR, RC, L, TV, V0)[0]

    def vd(t):
        return G.chamber_volumes(t, RR, RC, L, TV, V0)[2]

    _, dv_s, _, dv_d = G.chamber_volumes(THETA, RR, RC, L, TV, V0)
    scale = np.abs(dv_s).max()
    np.testing.assert_allclose(dv_s, _cdiff(vs, THETA), atol=1e-7 * scale)
    np.testing.assert_allclose(dv_d, _cdiff(vd, THETA), atol=1e-7 * scale)


def test_chamber_volumes_end_points_and_handover():
    """A pocket is born in V₀ at θ = 0 and the suction volume at 2π is the discharge volume at 0."""
    v_s0, _, v_d0, _ = G.chamber_volumes(0.0, RR, RC, L, TV, V0)
    v_s1, _, v_d1, _ = G.chamber_volumes(2 * np.pi, RR, RC, L, TV, V0)
    assert v_s0 == pytest.approx(V0, rel=1e-9)
    assert v_d1 == pytest.approx(V0, rel=1e-6)
    assert v_s1 == pytest.approx(v_d0, rel=1e-12)
    # The half-vane correction grows like θ² and S like θ³, so V_s dips slightly below V₀ just
    # after birth (by 0.00079 cm³ at θ ≈ 7.9° for the prototype); with the default V₀ it stays positive.
    th = np.linspace(0.0, 2.0 * np.pi, 20001)
    v_s, _, v_d, _ = G.chamber_volumes(th, RR, RC, L, TV, V0)
    assert v_s.min() > 0.99 * V0 and v_d.min() > 0.99 * V0
    assert (v_s - V0).min() == pytest.approx(-0.000787e-6, rel=0.01)


def test_angle_at_working_volume():
    """12 cm³ working volume: θ ≈ 163° without the vane correction, ≈ 166° with it (docs/model.md §1)."""
    th_plain = np.degrees(G.angle_at_swept_volume(12e-6, RR, RC, L))
    th_vane = np.degrees(G.angle_at_swept_volume(12e-6, RR, RC, L, vane_thickness=TV))
    assert th_plain == pytest.approx(163.0, abs=0.5)
    assert th_vane == pytest.approx(166.0, abs=0.5)
    assert th_vane > th_plain
    # and the root is a root
    assert G.chamber_volumes(np.radians(th_vane), RR, RC, L, TV, 0.0)[0] == pytest.approx(12e-6, rel=1e-9)
