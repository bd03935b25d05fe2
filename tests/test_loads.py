"""loads: friction (Eq. 22 as read in docs/model.md §5) and the motor polynomial (Eq. 23)."""

import numpy as np
import pytest

from rvmodel.physics.loads import friction_torque, motor_torque


def test_motor_torque_polynomial_hand_computed():
    coeffs = np.array([-0.2, 0.01, -0.001, 0.0, 0.0, 1e-6])
    dw = 3.0  # rad/s above the zero-torque speed
    expected = -0.2 * 3 + 0.01 * 9 - 0.001 * 27 + 1e-6 * 729  # -0.536271
    assert motor_torque(28.0, 25.0, coeffs) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(-0.536271)
    assert motor_torque(25.0, 25.0, coeffs) == 0.0  # zero torque at ω₀
    assert motor_torque(25.0 + dw, 25.0, coeffs[:1]) == pytest.approx(-0.6)  # braking above ω₀ for a₁ < 0


def test_friction_opposes_motion_and_the_paper_form_is_signed():
    assert friction_torque(-2.0, 25.0, 0.3, 5e-3, False) == pytest.approx(0.3 * 2.0 + 5e-3 * 25.0)
    assert friction_torque(-2.0, 25.0, 0.3, 5e-3, True) == pytest.approx(-0.6 + 0.125)
    assert friction_torque(2.0, 25.0, 0.3, 5e-3, True) == friction_torque(2.0, 25.0, 0.3, 5e-3, False)
