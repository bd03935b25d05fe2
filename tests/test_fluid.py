"""Air properties (rvmodel.physics.fluid): tables against direct CoolProp AbstractState calls (docs/model.md §3)."""

import CoolProp.CoolProp as CP
import numpy as np
import pytest

from rvmodel.physics import fluid

RNG = np.random.default_rng(20200858)
N_SAMPLES = 400
RHO = RNG.uniform(0.5, 25.0, N_SAMPLES)
TEMP = RNG.uniform(200.0, 400.0, N_SAMPLES)


@pytest.fixture(scope="module")
def real():
    return fluid.tables("real")


@pytest.fixture(scope="module")
def ideal():
    return fluid.tables("ideal")


@pytest.fixture(scope="module")
def coolprop_ref():
    st = CP.AbstractState("HEOS", "Air")
    out = np.empty((N_SAMPLES, fluid.NQ))
    for n, (r, t) in enumerate(zip(RHO, TEMP, strict=True)):
        st.update(CP.DmassT_INPUTS, r, t)
        out[n, fluid.IP] = st.p()
        out[n, fluid.IU] = st.umass()
        out[n, fluid.IH] = st.hmass()
        out[n, fluid.ICV] = st.cvmass()
        out[n, fluid.ITDPDT] = t * st.first_partial_deriv(CP.iP, CP.iT, CP.iDmass)
    return out


def _interp(tab):
    return np.array([fluid.state(tab, r, t) for r, t in zip(RHO, TEMP, strict=True)])


def test_real_tables_match_coolprop(real, coolprop_ref):
    """p, c_v, T(∂p/∂T)_ρ within 0.1 % relative; u and h within 0.1 % of c_v T (their zero is arbitrary)."""
    got = _interp(real)
    ref = coolprop_ref
    for q, name in ((fluid.IP, "p"), (fluid.ICV, "c_v"), (fluid.ITDPDT, "T dp/dT")):
        rel = np.abs(got[:, q] / ref[:, q] - 1.0)
        assert rel.max() < 1e-3, f"{name}: largest relative error {rel.max():.2e}"
    scale = ref[:, fluid.ICV] * TEMP
    for q, name in ((fluid.IU, "u"), (fluid.IH, "h")):
        err = np.abs(got[:, q] - ref[:, q]) / scale
        assert err.max() < 1e-3, f"{name}: largest error {err.max():.2e} of c_v T"
    # differences from a reference state (what the energy balance uses)
    du_got = got[:, fluid.IU] - got[0, fluid.IU]
    du_ref = ref[:, fluid.IU] - ref[0, fluid.IU]
    assert np.abs(du_got - du_ref).max() < 1e-3 * np.abs(du_ref).max()


def test_real_tables_thermodynamic_consistency(real):
    """h − u = p/ρ holds for the interpolated states (to interpolation error)."""
    got = _interp(real)
    lhs = got[:, fluid.IH] - got[:, fluid.IU]
    np.testing.assert_allclose(lhs, got[:, fluid.IP] / RHO, rtol=1e-3)


def test_ideal_tables_are_exactly_ideal_gas(ideal):
    got = _interp(ideal)
    np.testing.assert_allclose(got[:, fluid.IP], RHO * fluid.R_AIR * TEMP, rtol=1e-12)
    np.testing.assert_allclose(got[:, fluid.ITDPDT], RHO * fluid.R_AIR * TEMP, rtol=1e-12)
    np.testing.assert_allclose(got[:, fluid.IU], fluid.CV_IDEAL * TEMP, rtol=1e-12)
    np.testing.assert_allclose(got[:, fluid.IH], fluid.CP_IDEAL * TEMP, rtol=1e-12)
    np.testing.assert_allclose(got[:, fluid.ICV], fluid.CV_IDEAL, rtol=1e-12)
    assert fluid.CP_IDEAL - fluid.CV_IDEAL == pytest.approx(fluid.R_AIR, rel=1e-14)
    assert fluid.R_AIR == pytest.approx(287.1, abs=0.1)  # CoolProp: M = 28.9586 g/mol


@pytest.mark.parametrize("p_bar", [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
@pytest.mark.parametrize("t", [250.0, 300.0, 350.0])
def test_real_vs_ideal_density_within_0p6_percent(p_bar, t):
    rho_real = fluid.density_from_pT(p_bar * 1e5, t, "real")
    rho_ideal = fluid.density_from_pT(p_bar * 1e5, t, "ideal")
    assert rho_ideal == pytest.approx(p_bar * 1e5 / (fluid.R_AIR * t), rel=1e-14)
    assert abs(rho_real / rho_ideal - 1.0) < 6e-3


def test_density_from_pT_inverts_tables(real):
    """The tabulated p at (ρ(p, T), T) returns p: reservoir states and chamber states agree."""
    for p, t in ((1.01325e5, 300.0), (4.01325e5, 300.0), (2.5e5, 250.0)):
        rho = fluid.density_from_pT(p, t, "real")
        assert fluid.state(real, rho, t)[fluid.IP] == pytest.approx(p, rel=2e-4)


def test_transport_properties_match_coolprop(real):
    st = CP.AbstractState("HEOS", "Air")
    for t in (220.0, 300.0, 390.0):
        st.update(CP.DmassT_INPUTS, 2.0, t)
        mu, k = fluid.transport_at(real.transport, t)
        assert mu == pytest.approx(st.viscosity(), rel=1e-3)
        assert k == pytest.approx(st.conductivity(), rel=1e-3)


def test_unknown_gas_kind_rejected():
    with pytest.raises(ValueError, match="perfect"):
        fluid.tables("perfect")
