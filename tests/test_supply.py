"""The rig's supply line: restriction and plenum between the reservoir and the inlet port (issue 22)."""

import numpy as np
import pytest

import rvmodel
from rvmodel import solver
from rvmodel.numerics.layout import AUX, N_DYN_CLEARANCE, N_DYN_RIGID, N_DYN_SUPPLY, PARAM, STATE

BASE = rvmodel.Parameters(inlet_pressure_bar_g=3.0, speed_rpm=360.0)


@pytest.fixture(scope="module")
def runs():
    out = {None: rvmodel.simulate(BASE)}
    for area in (1e5, 5.0, 1.0):
        out[area] = rvmodel.simulate(
            BASE.replace(supply_line=True, supply_area_mm2=area, supply_plenum_volume_cm3=20.0)
        )
    return out


def test_off_by_default_and_no_new_state():
    """Off (the default) is the earlier model: no restriction in P, no plenum among the states
    the integrator controls, rigid or with a clearance."""
    assert rvmodel.Parameters().supply_line is False
    s = solver.Setup(BASE)
    assert s.P[PARAM.ASUP] == 0.0 and not s.supply and s.n_dyn == N_DYN_RIGID
    assert solver.Setup(BASE.replace(slot_clearance_mm=0.02)).n_dyn == N_DYN_CLEARANCE
    on = solver.Setup(BASE.replace(supply_line=True, supply_area_mm2=5.0))
    assert on.supply and on.n_dyn == N_DYN_SUPPLY and on.P[PARAM.ASUP] == pytest.approx(5e-6)
    assert on.P[PARAM.VPL] == pytest.approx(50e-6)


def test_infinite_restriction_is_the_reservoir(runs):
    """A restriction far wider than the port (10⁵ mm² against 20 mm²) feeds the port at the
    reservoir state: the same peak, mass flow and work as without the supply line."""
    off, wide = runs[None].summary, runs[1e5].summary
    for key in ("peak_output_torque_Nm", "mass_flow_g_s", "indicated_work_J", "shaft_work_J"):
        assert wide[key] == pytest.approx(off[key], rel=2e-4), key
    p_up = runs[1e5].run.aux[:, AUX.PUP]
    assert np.allclose(p_up, runs[None].run.P[PARAM.PIN], rtol=1e-4)
    assert np.all(runs[None].run.aux[:, AUX.PUP] == runs[None].run.P[PARAM.PIN])


def test_restriction_throttles_and_the_plenum_repeats(runs):
    """A narrower restriction lowers the plenum pressure, the mass flow and the peak (monotone);
    the plenum ends the revolution as it began (its mass in = the port's mass out), and the
    chambers' books still close."""
    p_res = runs[None].run.P[PARAM.PIN]
    flows = [runs[a].summary["mass_flow_g_s"] for a in (None, 1e5, 5.0, 1.0)]
    peaks = [runs[a].summary["peak_output_torque_Nm"] for a in (None, 1e5, 5.0, 1.0)]
    assert flows[1] > flows[2] > flows[3] and peaks[1] > peaks[2] > peaks[3]
    for area in (5.0, 1.0):
        r = runs[area]
        y = r.run.y
        p_up = r.run.aux[:, AUX.PUP]
        assert p_up.max() < p_res * (1 + 1e-4) and p_up.min() < 0.99 * p_res  # (refilled adiabatically: a hair above)
        assert y[-1, STATE.PM] == pytest.approx(y[0, STATE.PM], rel=2e-3)
        assert abs(r.summary["energy_balance_error"]) < 5e-3 and abs(r.summary["mass_balance_error"]) < 1e-3
    assert runs[1.0].run.aux[:, AUX.PUP].min() < runs[5.0].run.aux[:, AUX.PUP].min()


def test_supply_line_with_a_clearance():
    r = rvmodel.simulate(BASE.replace(supply_line=True, supply_area_mm2=5.0, slot_clearance_mm=0.02))
    assert r.summary["knocks_per_rev"] > 0 and abs(r.summary["energy_balance_error"]) < 5e-3


def test_no_warm_start_across_the_supply_switch(runs):
    """A result without the plenum's states cannot start a run with them (nor the other way)."""
    on = BASE.replace(supply_line=True, supply_area_mm2=5.0)
    assert solver.warm_start(runs[None], on) is None
    assert solver.warm_start(runs[5.0], BASE) is None
    y0, _ = solver.warm_start(runs[5.0], on.replace(supply_area_mm2=6.0))
    assert y0[STATE.PM] > 0.0
