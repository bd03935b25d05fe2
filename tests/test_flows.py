"""Port nozzles and leakage channels (rvmodel.physics.flows) against closed forms (docs/model.md §4, §9)."""

import numpy as np
import pytest
from scipy.integrate import quad

from rvmodel.physics import flows
from rvmodel.physics.fluid import KAPPA_AIR as KAPPA
from rvmodel.physics.fluid import R_AIR

A = 20e-6  # m²
T_U = 300.0
MU = 1.85e-5  # Pa s, air at 300 K


def _choked(area, p, t):
    k = KAPPA
    return area * p * np.sqrt(k / (R_AIR * t)) * (2.0 / (k + 1.0)) ** ((k + 1.0) / (2.0 * (k - 1.0)))


def _unchoked(area, pu, tu, pd):
    k = KAPPA
    r = pd / pu
    return area * pu * np.sqrt(2 * k / ((k - 1) * R_AIR * tu) * (r ** (2 / k) - r ** ((k + 1) / k)))


@pytest.mark.parametrize("pd", [0.0, 0.5e5, 1.01325e5, 2.0e5])
def test_nozzle_choked_closed_form(pd):
    pu = 4.01325e5  # p_d/p_u ≤ 0.498 < r_crit = 0.528: choked
    assert flows.nozzle_flow(A, pu, T_U, pd, 290.0) == pytest.approx(_choked(A, pu, T_U), rel=1e-12)


@pytest.mark.parametrize("r", [0.6, 0.8, 0.95, 0.999])
def test_nozzle_unchoked_closed_form(r):
    pu = 3e5
    assert flows.nozzle_flow(A, pu, T_U, r * pu, 280.0) == pytest.approx(_unchoked(A, pu, T_U, r * pu), rel=1e-12)


def test_nozzle_critical_ratio_is_continuous():
    k = KAPPA
    r_crit = (2 / (k + 1)) ** (k / (k - 1))
    pu = 3e5
    below = flows.nozzle_flow(A, pu, T_U, pu * r_crit * (1 - 1e-9), T_U)
    above = flows.nozzle_flow(A, pu, T_U, pu * r_crit * (1 + 1e-9), T_U)
    assert below == pytest.approx(above, rel=1e-7)
    assert below == pytest.approx(_choked(A, pu, T_U), rel=1e-7)


@pytest.mark.parametrize(
    "p1,t1,p2,t2", [(3e5, 300, 1e5, 250), (1.2e5, 350, 1.19e5, 300), (2e5, 300, 2e5 * (1 - 2e-5), 300)]
)
def test_nozzle_antisymmetric(p1, t1, p2, t2):
    forward = flows.nozzle_flow(A, p1, t1, p2, t2)
    assert forward > 0.0
    assert flows.nozzle_flow(A, p2, t2, p1, t1) == -forward


def test_nozzle_regularised_near_zero_dp():
    """Zero at Δp = 0, continuous, a finite slope there (no √Δp), and continuous where the regularisation
    takes over at p_d/p_u = R_LINEAR (docs/model.md §4, §9)."""
    p = 2e5
    assert flows.nozzle_flow(A, p, T_U, p, T_U) == 0.0
    dps = np.array([1e-4, 1e-3, 1e-2])  # far inside the regularised band (1 − R_LINEAR) p = 20 Pa
    assert dps.max() < 1e-3 * (1 - flows.R_LINEAR) * p
    m = np.array([flows.nozzle_flow(A, p + d, T_U, p, T_U) for d in dps])
    slope = m / dps
    np.testing.assert_allclose(slope, slope[0], rtol=2e-3)  # ṁ ∝ Δp near 0: finite slope
    assert np.isfinite(slope[0]) and slope[0] > 0
    # the unregularised law would have ṁ ∝ √Δp, i.e. a slope growing like 1/√Δp
    raw = np.array([_unchoked(A, p + d, T_U, p) for d in dps]) / dps
    assert raw[0] / raw[-1] > 5
    # both directions
    m_neg = flows.nozzle_flow(A, p - 1e-3, T_U, p, T_U)
    assert m_neg == pytest.approx(-flows.nozzle_flow(A, p, T_U, p - 1e-3, T_U), rel=1e-12)
    assert m_neg == pytest.approx(-m[1], rel=1e-6)
    # the regularisation meets the nozzle law at p_d/p_u = R_LINEAR
    r = flows.R_LINEAR
    just_reg = flows.nozzle_flow(A, p, T_U, p * r * (1 + 1e-12), T_U)
    just_noz = flows.nozzle_flow(A, p, T_U, p * r * (1 - 1e-12), T_U)
    assert just_reg == pytest.approx(just_noz, rel=1e-6)
    assert just_noz == pytest.approx(_unchoked(A, p, T_U, p * r), rel=1e-6)
    # and is monotonic across the band
    pd = p * (1 - np.linspace(0.0, 3 * (1 - r), 301))
    mm = np.array([flows.nozzle_flow(A, p, T_U, x, T_U) for x in pd])
    assert (np.diff(mm) > 0).all()


def test_nozzle_monotonic_in_downstream_pressure():
    pu = 3e5
    pd = np.linspace(0.0, 1.2 * pu, 2001)
    m = np.array([flows.nozzle_flow(A, pu, T_U, x, T_U) for x in pd])
    assert (np.diff(m) <= 1e-15).all()


def test_nozzle_zero_area():
    assert flows.nozzle_flow(0.0, 3e5, T_U, 1e5, T_U) == 0.0
    assert flows.nozzle_flow(-1e-6, 3e5, T_U, 1e5, T_U) == 0.0


def test_port_ramp_shape():
    deg = np.pi / 180
    f = [flows.ramp(x * deg, 0.0, 163 * deg, 10 * deg) for x in (-1, 0, 5, 10, 100, 153, 158, 163, 170)]
    np.testing.assert_allclose(f, [0, 0, 0.5, 1, 1, 1, 0.5, 0, 0], atol=1e-12)


def test_channel_flow_laminar_branch():
    """Small gap, long channel, small Δp: plane Poiseuille flow of a compressible isothermal gas."""
    gap, width, length = 5e-6, 25e-3, 5e-3
    pu, pd = 1.2e5, 1.1e5
    ref = width * gap**3 * (pu**2 - pd**2) / (24.0 * MU * length * R_AIR * T_U)
    got = flows.channel_flow(pu, T_U, pd, T_U, gap, width, length, MU)
    assert got == pytest.approx(ref, rel=1e-12)
    # Reynolds number really laminar
    re = (got / (gap * width)) * 2 * gap / MU
    assert re < 100


def test_channel_flow_capped_by_choked_nozzle():
    gap, width, length = 200e-6, 25e-3, 1e-5
    pu, pd = 5e5, 1e5
    got = flows.channel_flow(pu, T_U, pd, T_U, gap, width, length, MU)
    assert got == pytest.approx(_choked(gap * width, pu, T_U), rel=1e-12)


def test_channel_flow_monotonic_antisymmetric_and_zero():
    gap, width, length = 20e-6, 25e-3, 2e-3
    pd = 1.01325e5
    pu = np.linspace(pd, 10e5, 3001)
    m = np.array([flows.channel_flow(x, T_U, pd, T_U, gap, width, length, MU) for x in pu])
    assert m[0] == 0.0
    assert (np.diff(m) > 0).all()
    for x in (1.5e5, 4e5):
        assert flows.channel_flow(pd, T_U, x, T_U, gap, width, length, MU) == -flows.channel_flow(
            x, T_U, pd, T_U, gap, width, length, MU
        )
    assert flows.channel_flow(4e5, T_U, pd, T_U, 0.0, width, length, MU) == 0.0
    assert flows.channel_flow(4e5, T_U, pd, T_U, gap, 0.0, length, MU) == 0.0


def test_channel_flow_continuous_across_laminar_turbulent_switch():
    """min(laminar, Blasius) is continuous: no jump as the pressure difference grows."""
    gap, width, length = 100e-6, 25e-3, 20e-3
    pd = 1e5
    pu = np.linspace(1.01e5, 4e5, 30001)  # spans the switch at Re ≈ 2040
    m = np.array([flows.channel_flow(x, T_U, pd, T_U, gap, width, length, MU) for x in pu])
    re = m / (gap * width) * 2 * gap / MU
    assert re[0] < 2040 < re[-1]
    step = np.abs(np.diff(m))
    # a jump would show as a step larger than both its neighbours; a kink (slope change) is allowed
    assert (step[1:-1] <= np.maximum(step[:-2], step[2:]) * (1 + 1e-3)).all()


@pytest.mark.parametrize("gap", [5e-6, 20e-6, 50e-6])
def test_tangency_seal_length_vs_quadrature(gap):
    """Equivalent length L with δ³ ∫dx/h³ over h = δ + x²/(2 R_eq), 1/R_eq = 1/R_r − 1/R_c."""
    rr, rc = 29e-3, 35e-3
    r_eq = 1.0 / (1.0 / rr - 1.0 / rc)
    x_scale = np.sqrt(2 * r_eq * gap)
    integral = 2 * quad(lambda x: 1.0 / (gap + x * x / (2 * r_eq)) ** 3, 0.0, np.inf, epsrel=1e-12)[0]
    ref = gap**3 * integral
    assert flows.tangency_seal_length(gap, rr, rc) == pytest.approx(ref, rel=1e-8)
    assert ref < 5 * x_scale  # the seal is short: a few times √(2 R_eq δ)
