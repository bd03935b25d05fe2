"""chambers.temperature_rate against hand-computed cases (docs/model.md §3)."""

import pytest

from rvmodel.physics.chambers import temperature_rate
from rvmodel.physics.fluid import CV_IDEAL, KAPPA_AIR, R_AIR


def test_closed_ideal_gas_compression():
    """An ideal gas in a closed volume: dT/dt = −(κ−1) T V̇/V (adiabatic, no flow)."""
    m, v, t = 1e-3, 1e-3, 300.0  # kg, m³, K: ρ = 1 kg/m³
    p = m / v * R_AIR * t  # Pa; ideal gas: T(∂p/∂T)_ρ = p
    v_dot = -0.01  # m³/s
    expected = -(KAPPA_AIR - 1.0) * t * v_dot / v  # = 1200 K/s
    assert temperature_rate(m, v, CV_IDEAL, p, v_dot, 0.0, 0.0, 0.0) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(1200.0)


def test_heat_into_a_rigid_volume():
    """Q̇ alone: m c_v dT/dt = Q̇ (2 W into 1 g: 2/(1e-3 c_v) K/s)."""
    m, v, t = 1e-3, 1e-3, 300.0
    p = m / v * R_AIR * t
    assert temperature_rate(m, v, CV_IDEAL, p, 0.0, 0.0, 2.0, 0.0) == pytest.approx(2.0 / (1e-3 * CV_IDEAL), rel=1e-12)


def test_outflow_at_constant_density_keeps_temperature():
    """Gas leaving as fast as the volume shrinks (dV/dt = v dm/dt) does no work on what stays: dT/dt = 0."""
    m, v, t = 2e-3, 1e-3, 320.0
    p = m / v * R_AIR * t
    m_dot = -0.5  # kg/s out
    v_dot = v / m * m_dot  # the density stays
    assert temperature_rate(m, v, CV_IDEAL, p, v_dot, m_dot, 0.0, 0.0) == pytest.approx(0.0, abs=1e-9)


def test_hot_inflow_warms():
    """Inflow at h_in > h: m c_v dT/dt = ṁ(h_in − h) − p(−v ṁ) (filling a rigid volume)."""
    m, v, t = 1e-3, 1e-3, 300.0
    p = m / v * R_AIR * t
    m_dot = 0.01
    excess = m_dot * CV_IDEAL * KAPPA_AIR * 10.0  # inflow 10 K hotter: ṁ c_p ΔT
    expected = (excess + p * v / m * m_dot) / (m * CV_IDEAL)
    assert temperature_rate(m, v, CV_IDEAL, p, 0.0, m_dot, 0.0, excess) == pytest.approx(expected, rel=1e-12)
