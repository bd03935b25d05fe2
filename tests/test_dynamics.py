"""dynamics and contact: the equations of motion against hand-computed values (docs/model.md §6, §7)."""

import numpy as np
import pytest

from rvmodel.physics.contact import contact_force, effective_mass
from rvmodel.physics.dynamics import clearance_dynamics, rigid_acceleration, rigid_dynamics


def test_rigid_acceleration_hand_computed():
    """(I_r + I_c k²) θ̈ = M − M_load − I_c k k' ω²."""
    drive, load, w, k, kp, i_r, i_c = 1.0, 0.4, 25.0, 1.1, 0.15, 2e-4, 1.5e-3
    expected = (1.0 - 0.4 - 1.5e-3 * 1.1 * 0.15 * 625.0) / (2e-4 + 1.5e-3 * 1.21)  # 0.4453125 / 2.015e-3
    assert rigid_acceleration(drive, load, w, k, kp, i_r, i_c) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(221.0, rel=1e-3)  # rad/s²


def test_rigid_dynamics_constant_speed_type2_holds_the_cylinder():
    """Type-II at constant shaft speed: ω_c = kω fixed, so θ̈ = −k'ω²/k and θ̈_c = kθ̈ + k'ω² = 0."""
    w, k, kp = 25.0, 0.9, 0.12
    alpha, alpha_c, load_shaft, load_theta = rigid_dynamics(0.8, w, k, kp, 2e-4, 1.5e-3, True, True, np.zeros(6), 0.0)
    assert alpha == pytest.approx(-kp * w * w / k)
    assert alpha_c == pytest.approx(0.0, abs=1e-12)
    assert load_theta == pytest.approx(k * load_shaft)


def test_effective_mass_hand_computed():
    """1/m = a_c²/I_c + a_r²/I_r: levers 35 mm and 30 mm on 1.5e-3 and 2e-4 kg·m²."""
    m = effective_mass(0.035, 0.030, 1.5e-3, 2e-4)
    assert m == pytest.approx(1.0 / (0.035**2 / 1.5e-3 + 0.030**2 / 2e-4))
    assert m == pytest.approx(1.0 / 5.316667, rel=1e-6)  # 0.816667 + 4.5 (1/kg)


def test_contact_force_is_zero_in_the_gap_and_never_pulls():
    c, k, d = 10e-6, 5e7, 100.0
    assert contact_force(5e-6, 1.0, c, k, d) == 0.0
    assert contact_force(12e-6, 0.0, c, k, d) == pytest.approx(k * 2e-6)  # 100 N
    assert contact_force(-12e-6, 0.0, c, k, d) == pytest.approx(k * 2e-6)  # either wall
    assert contact_force(12e-6, -10.0, c, k, d) == 0.0  # separating fast: no pull


def test_clearance_dynamics_free_flight_and_contact_levers():
    """In free flight the members move on their own; in contact Q_r/Q_c = −R_rc/(R_c cos γ)."""
    r_r, r_c, theta = 0.029, 0.035, 0.0  # at θ = 0: R_rc = R_r, R_c cos γ = R_c
    i_r, i_c = 2e-4, 1.5e-3
    k = 1.0 - (r_c - r_r) / r_c  # the kinematic ratio at θ = 0; ω_c = kω: no slot-normal speed
    args = (r_r, r_c, r_r, k, i_r, i_c, False, False, np.array([-0.2, 0, 0, 0, 0, 0]), 25.0, 10e-6, 5e7, 0.1)
    a, a_c, load, _, f, _ = clearance_dynamics(theta, 0.5, 25.0, 0.0, 25.0 * k, *args)
    assert f == 0.0 and a_c == 0.0
    assert a == pytest.approx((0.5 - load) / i_r)
    phi = 12e-6 / r_c  # the vane 2 µm into the wall at s > 0
    a2, a_c2, load2, _, f2, _ = clearance_dynamics(theta, 0.5, 25.0, phi, 25.0 * k, *args)
    assert f2 == pytest.approx(5e7 * 2e-6, rel=1e-6)
    q_r = i_r * a2 - (0.5 - load2)
    q_c = i_c * a_c2
    assert q_r / q_c == pytest.approx(-r_r / r_c, rel=1e-9)
