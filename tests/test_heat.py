"""heat.heat_flow against the Liu & Zhou correlation evaluated by hand (docs/model.md §4)."""

import pytest

from rvmodel.physics.heat import heat_flow


def test_heat_flow_hand_computed():
    rho, t, v, a, w = 2.0, 280.0, 4e-6, 2e-3, 25.0  # kg/m³, K, m³, m², rad/s
    t_wall, mu, k, r_mean, cp = 300.0, 1.8e-5, 0.026, 0.032, 1005.0
    dh = 4 * v / a  # 8 mm
    u = w * dh / 2  # 0.1 m/s
    re = rho * u * dh / mu  # 88.9
    pr = cp * mu / k  # 0.696
    h = 0.025 * k / dh * re**0.8 * pr**0.4 * (1 + 1.77 * dh / r_mean)
    assert dh == pytest.approx(8e-3) and re == pytest.approx(88.888889, rel=1e-6)
    assert heat_flow(rho, t, v, a, w, t_wall, mu, k, r_mean, cp) == pytest.approx(h * a * (t_wall - t), rel=1e-12)


def test_heat_flows_from_hot_to_cold_and_vanishes_at_the_wall_temperature():
    args = (2.0, 280.0, 4e-6, 2e-3, 25.0)
    rest = (1.8e-5, 0.026, 0.032, 1005.0)
    assert heat_flow(*args, 300.0, *rest) > 0.0  # a cold gas is warmed
    assert heat_flow(*args, 260.0, *rest) < 0.0
    assert heat_flow(*args, 280.0, *rest) == 0.0
    assert heat_flow(2.0, 280.0, 0.0, 2e-3, 25.0, 300.0, *rest) == 0.0  # no volume, no heat
