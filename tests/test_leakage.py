"""Internal leakage (rvmodel.physics.flows.internal_leakage) against hand-computed flows, and per revolution.

The leakage paths of paper §2.2: the rotor–cylinder tangency gap (gap δ_r, width l, the
equivalent seal length L_t of flows.tangency_seal_length) and the two vane end-face gaps
(gap δ_e, width R_rc − R_r, length the vane thickness t). Two laws:

- ``fanno``: friction-dominated isothermal channel flow per path, p_u² − p_d² = G² R T 4 f L / D_h,
  D_h = 2δ, f = max(24/Re, 0.079 Re^(-1/4)), capped at the choked nozzle flux;
- ``nozzle``: one isentropic nozzle through the gap areas, C_d (δ_r l + 2 δ_e (R_rc − R_r)).

The expected values are written out here in plain numpy from those formulas (not through
rvmodel.physics.flows), so that a scaled or dropped path fails. The per-revolution figure is the
summary's leakage_per_rev_g against the same formulas applied to the run's own chamber
states and integrated over the revolution's time.
"""

from __future__ import annotations

import numpy as np
import pytest

from rvmodel.numerics import layout as L
from rvmodel.physics import flows, fluid
from rvmodel.physics.fluid import KAPPA_AIR as K
from rvmodel.physics.fluid import R_AIR
from rvmodel.solver import Setup

# the prototype's leakage geometry (m): l = 25 mm, t = 4 mm, δ_r = δ_e = 20 µm, R_r = 29 mm, R_c = 35 mm
LENGTH, T_VANE, GAP, R_R, R_C = 25e-3, 4e-3, 20e-6, 29e-3, 35e-3
VANE_OUT = 4e-3  # R_rc − R_r at some angle (m)
MU = 1.85e-5  # Pa s
CD = 0.6


def _choked_flux(p_u, t_u):
    """G* = p_u √(κ/(R T_u)) (2/(κ+1))^((κ+1)/(2(κ−1))), kg/(m² s)."""
    return p_u * np.sqrt(K / (R_AIR * t_u)) * (2.0 / (K + 1.0)) ** ((K + 1.0) / (2.0 * (K - 1.0)))


def _nozzle(area, p_u, t_u, p_d):
    r = max(p_d / p_u, (2.0 / (K + 1.0)) ** (K / (K - 1.0)))
    return area * p_u * np.sqrt(2.0 * K / ((K - 1.0) * R_AIR * t_u) * (r ** (2.0 / K) - r ** ((K + 1.0) / K)))


def _channel(p_u, t_u, p_d, gap, width, length, mu):
    """One channel's Fanno-type flow (kg/s): the smaller of the laminar and Blasius fluxes, capped."""
    dp2 = p_u**2 - p_d**2
    d_h = 2.0 * gap
    g_lam = gap**2 * dp2 / (24.0 * mu * length * R_AIR * t_u)  # plane Poiseuille
    g = g_lam
    if g_lam * d_h / mu > (24.0 / 0.079) ** (4.0 / 3.0):  # Re where 24/Re = 0.079 Re^(-1/4)
        g = min(g, (dp2 * d_h**1.25 / (4.0 * 0.079 * R_AIR * t_u * length * mu**0.25)) ** (1.0 / 1.75))
    return min(g, _choked_flux(p_u, t_u)) * gap * width


def _leak(kind, p_s, t_s, p_d, t_d, vane_out, seal_length, mu, gap_r=GAP, gap_e=GAP):
    """Hand-computed internal leakage s → d (kg/s), either direction."""
    sign, (p_u, t_u, p_dn) = (1.0, (p_s, t_s, p_d)) if p_s >= p_d else (-1.0, (p_d, t_d, p_s))
    if kind == "nozzle":
        return sign * _nozzle(CD * (gap_r * LENGTH + 2.0 * gap_e * vane_out), p_u, t_u, p_dn)
    return sign * (_channel(p_u, t_u, p_dn, gap_r, LENGTH, seal_length, mu)
                   + 2.0 * _channel(p_u, t_u, p_dn, gap_e, vane_out, T_VANE, mu))  # fmt: skip


def _model(kind, p_s, t_s, p_d, t_d, seal_length, mu, gap_r=GAP, gap_e=GAP):
    code = getattr(L.LEAK, kind.upper())
    return flows.internal_leakage(code, p_s, t_s, p_d, t_d, VANE_OUT, LENGTH, T_VANE, gap_r, gap_e, seal_length, CD,
                                  mu)  # fmt: skip


SEAL = flows.tangency_seal_length(GAP, R_R, R_C)


def test_seal_length_of_the_prototype_by_hand():
    # (3π/8) √(2 R_eq δ), 1/R_eq = 1/29 mm − 1/35 mm: R_eq = 169.17 mm, √(2 · 0.16917 · 20e-6) = 2.6013 mm
    assert SEAL == pytest.approx(3 * np.pi / 8 * 2.6013e-3, rel=1e-4)


def test_nozzle_leakage_choked_by_hand():
    """4 bar → 1 bar: p_d/p_u = 0.25 < 0.528, choked.

    A = 0.6 (20 µm · 25 mm + 2 · 20 µm · 4 mm) = 3.96e-7 m²; G* = 4e5 √(1.4/(287.05 · 300))
    · 0.5787 = 933.6 kg/(m² s) (κ = 1.4); ṁ = A G* = 3.697e-4 kg/s.
    """
    got = _model("nozzle", 4e5, 300.0, 1e5, 290.0, SEAL, 0.0)
    assert got == pytest.approx(_leak("nozzle", 4e5, 300.0, 1e5, 290.0, VANE_OUT, SEAL, 0.0), rel=1e-12)
    assert got == pytest.approx(3.697e-4, rel=1e-3)


@pytest.mark.parametrize("ratio", [0.6, 0.9, 0.99])
def test_nozzle_leakage_unchoked_by_hand(ratio):
    p_s = 3e5
    got = _model("nozzle", p_s, 300.0, ratio * p_s, 280.0, SEAL, 0.0)
    assert got == pytest.approx(_leak("nozzle", p_s, 300.0, ratio * p_s, 280.0, VANE_OUT, SEAL, 0.0), rel=1e-12)
    assert got < _leak("nozzle", p_s, 300.0, 0.2 * p_s, 280.0, VANE_OUT, SEAL, 0.0)  # below the choked flow
    # and backwards: the discharge side's state upstream
    back = _model("nozzle", ratio * p_s, 280.0, p_s, 300.0, SEAL, 0.0)
    assert back == pytest.approx(-got, rel=1e-12)


def test_fanno_leakage_laminar_by_hand():
    """1.2 → 1.1 bar through 20 µm gaps: laminar (Re ≈ 20) in all three paths, unchoked.

    Tangency gap: w δ³ (p_u² − p_d²)/(24 μ L R T) = 25e-3 · 8e-15 · 2.3e9 / (24 · 1.85e-5 · L_t · 287.05 · 300);
    each end face the same with width 4 mm and length 4 mm.
    """
    p_s, p_d, t = 1.2e5, 1.1e5, 300.0
    tangency = LENGTH * GAP**3 * (p_s**2 - p_d**2) / (24 * MU * SEAL * R_AIR * t)
    end_face = VANE_OUT * GAP**3 * (p_s**2 - p_d**2) / (24 * MU * T_VANE * R_AIR * t)
    got = _model("fanno", p_s, t, p_d, t, SEAL, MU)
    assert got == pytest.approx(tangency + 2 * end_face, rel=1e-12)
    re = tangency / (GAP * LENGTH) * 2 * GAP / MU
    assert re < 100
    assert got == pytest.approx(_leak("fanno", p_s, t, p_d, t, VANE_OUT, SEAL, MU), rel=1e-12)
    # each path counts: without the end faces, or without the tangency gap, the flow is another
    assert _model("fanno", p_s, t, p_d, t, SEAL, MU, gap_e=0.0) == pytest.approx(tangency, rel=1e-12)
    assert _model("fanno", p_s, t, p_d, t, SEAL, MU, gap_r=0.0) == pytest.approx(2 * end_face, rel=1e-12)


def test_fanno_leakage_choked_by_hand():
    """8 bar → 1 bar through 200 µm gaps: the channel laws exceed the choked flux, which caps each path."""
    p_s, p_d, t, gap = 8e5, 1e5, 300.0, 200e-6
    seal = flows.tangency_seal_length(gap, R_R, R_C)
    g_star = _choked_flux(p_s, t)
    lam = gap**2 * (p_s**2 - p_d**2) / (24 * MU * T_VANE * R_AIR * t)
    assert lam > g_star  # the cap is what decides
    got = _model("fanno", p_s, t, p_d, t, seal, MU, gap_r=gap, gap_e=gap)
    expected = _leak("fanno", p_s, t, p_d, t, VANE_OUT, seal, MU, gap_r=gap, gap_e=gap)
    assert got == pytest.approx(expected, rel=1e-12)
    capped = g_star * gap * (LENGTH + 2 * VANE_OUT)
    assert got <= capped * (1 + 1e-12)


def test_fanno_leakage_turbulent_by_hand():
    """3 bar → 1 bar through 50 µm gaps: the tangency path is turbulent (Blasius), below the cap."""
    p_s, p_d, t, gap = 3e5, 1e5, 300.0, 50e-6
    seal = flows.tangency_seal_length(gap, R_R, R_C)
    got = _model("fanno", p_s, t, p_d, t, seal, MU, gap_r=gap, gap_e=gap)
    assert got == pytest.approx(_leak("fanno", p_s, t, p_d, t, VANE_OUT, seal, MU, gap_r=gap, gap_e=gap), rel=1e-12)
    g_lam = gap**2 * (p_s**2 - p_d**2) / (24 * MU * seal * R_AIR * t)
    assert g_lam * 2 * gap / MU > (24 / 0.079) ** (4 / 3)  # really past the laminar branch


# --- the per-revolution figure -----------------------------------------------------------------
def _leak_of_the_run(res):
    """The hand-computed leakage ṁ (kg/s) at each output row of a run, from its chamber states."""
    run, p = res.run, res.params
    s = Setup(run.parameters)
    theta = np.radians(res.frame.crank_angle_deg.to_numpy())
    eps = s.r_c - s.r_r
    vane_out = np.sqrt(s.r_c**2 - (eps * np.sin(theta)) ** 2) - eps * np.cos(theta) - s.r_r  # Eq. 11
    p_s, p_d = run.aux[:, L.AUX.PS], run.aux[:, L.AUX.PD]
    t_s, t_d = run.y[:, L.STATE.TS], run.y[:, L.STATE.TD]
    gap_r, gap_e = p.radial_gap_um * 1e-6, p.end_gap_um * 1e-6
    seal = flows.tangency_seal_length(gap_r, s.r_r, s.r_c)
    out = np.empty(theta.size)
    for i in range(theta.size):
        mu = fluid.transport_at(s.tab.transport, t_s[i] if p_s[i] >= p_d[i] else t_d[i])[0]
        sign, (pu, tu, pdn) = (1.0, (p_s[i], t_s[i], p_d[i])) if p_s[i] >= p_d[i] else (-1.0, (p_d[i], t_d[i], p_s[i]))
        if p.leakage_model == "nozzle":
            out[i] = sign * _nozzle(p.leak_flow_coefficient * (gap_r * s.length + 2 * gap_e * vane_out[i]), pu, tu, pdn)
        else:
            out[i] = sign * (_channel(pu, tu, pdn, gap_r, s.length, seal, mu)
                             + 2 * _channel(pu, tu, pdn, gap_e, vane_out[i], s.t_vane, mu))  # fmt: skip
    return out


@pytest.mark.parametrize("model", ["fanno", "nozzle"])
def test_leakage_per_revolution_is_the_hand_computed_flow_integrated(simulated, model):
    """The summary's leakage per revolution (g) = ∫ ṁ_leak dt of the hand-computed flow over the
    run's own chamber states (1° rows, trapezoid). Measured agreement: 2.6e-5 (fanno) and 1e-7
    (nozzle); the bound 1e-3 fails a leakage law off by 1 % (10 % moves the figure by about 9 %)."""
    res = simulated(leakage_model=model)
    mdot = _leak_of_the_run(res)
    # row by row against the kernel's own output (where the flow is not near its zero crossing)
    kernel = res.run.aux[:, L.AUX.MLEAK]
    big = np.abs(mdot) > 0.05 * np.abs(mdot).max()
    np.testing.assert_allclose(kernel[big], mdot[big], rtol=1e-6)
    per_rev_g = np.trapezoid(mdot, res.frame.time_s.to_numpy()) * 1e3
    assert res.summary["leakage_per_rev_g"] > 0
    assert res.summary["leakage_per_rev_g"] == pytest.approx(per_rev_g, rel=1e-3)
