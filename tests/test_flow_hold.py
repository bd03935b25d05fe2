"""Flow directions held over a step (kernel.rhs ``lock``, integrator "Flow reversals").

Where a port flow or the leakage changes sign, the enthalpy it carries switches from one
side's to the other's: the right-hand side is continuous there but its slope jumps. The
integrator holds each direction over a step so that its stages see one smooth function.
"""

import numpy as np
import pytest

from rvmodel.numerics import layout as L
from rvmodel.numerics.kernel import FREE, rhs
from rvmodel.physics import fluid
from rvmodel.solver import Setup, run_revolution


@pytest.fixture
def prototype(simulated):
    """The default prototype's run record with Rodas4: the start the bounds were measured from."""
    return simulated(method="rodas4").run


def _eval(run, theta, y, lock):
    tab = run.tables
    dy, aux = np.empty(L.N_STATE), np.empty(L.N_AUX)
    st_s, st_d = np.empty(fluid.NQ), np.empty(fluid.NQ)
    rhs(theta, y, run.P, tab.grid, tab.props, tab.transport, dy, aux, st_s, st_d, lock)
    return dy, aux, st_d


def _lock(**held):
    lock = FREE.copy()
    for path, code in held.items():
        lock[getattr(L.LOCK, path)] = getattr(L.FLOW, code)
    return lock


def test_holding_the_free_directions_changes_nothing(prototype):
    """Held as the pressure differences say, every flow gives the free right-hand side, bit for bit."""
    run = prototype
    for deg in (5, 30, 120, 200, 300, 355):
        y = run.y[deg].copy()
        dy_free, aux, _ = _eval(run, np.radians(deg), y, FREE)
        p_in, p_out = run.P[L.PARAM.PIN], run.P[L.PARAM.POUT]
        held = _lock(
            INLET="FORWARD" if p_in >= aux[L.AUX.PS] else "BACKWARD",
            OUTLET="FORWARD" if aux[L.AUX.PD] >= p_out else "BACKWARD",
            LEAK="FORWARD" if aux[L.AUX.PS] >= aux[L.AUX.PD] else "BACKWARD",
        )
        dy_held, _, _ = _eval(run, np.radians(deg), y, held)
        np.testing.assert_array_equal(dy_held, dy_free)


def test_a_held_outflow_carries_the_chamber_enthalpy_into_a_backflow(prototype):
    """Discharge chamber below p_out (backflow): held as an outflow, the inflowing gas carries the
    chamber's enthalpy instead of the outlet's; only dT_d/dθ and the outlet's enthalpy book change,
    by the hand-computed amounts ṁ (h_out − h_d) / (m c_v ω) and ṁ (h_out − h_d) / ω."""
    run = prototype
    deg = 300
    y = run.y[deg].copy()
    y[L.STATE.MD] *= 0.99  # 1 % less gas at the same volume: about 1 kPa below p_out
    theta = np.radians(deg)
    dy_free, aux, st_d = _eval(run, theta, y, FREE)
    m_out = aux[L.AUX.MOUT]
    assert aux[L.AUX.PD] < run.P[L.PARAM.POUT] and m_out < 0.0
    dy_held, aux_held, _ = _eval(run, theta, y, _lock(OUTLET="FORWARD"))
    np.testing.assert_array_equal(aux_held, aux)  # the flows themselves are the same
    w = y[L.STATE.W]
    dh = run.P[L.PARAM.HOUT] - st_d[fluid.IH]
    assert abs(dh) > 1e3  # the outlet gas is warmer than the expanded chamber gas
    expected_dt = m_out * dh / (y[L.STATE.MD] * st_d[fluid.ICV] * w)  # the missing −ṁ Δh, per m c_v ω
    assert dy_held[L.STATE.TD] - dy_free[L.STATE.TD] == pytest.approx(expected_dt, rel=1e-9)
    assert dy_held[L.STATE.H_OUT] - dy_free[L.STATE.H_OUT] == pytest.approx(m_out * -dh / w, rel=1e-9)
    changed = np.flatnonzero(dy_held != dy_free)
    assert set(changed) == {L.STATE.TD, L.STATE.H_OUT}


def test_holding_flows_is_the_same_solution_with_fewer_steps(prototype):
    """One Rodas4 revolution from the periodic start, held and free: the same books and pressures
    to the integration tolerance, and the held one needs at least a quarter fewer right-hand
    sides (measured: 9 300 against 15 300, the free one's step control rejecting steps at
    every stage that crosses a reversal). BDF's cost does not change (4 700 either way)."""
    run = prototype
    s, y0, w0 = Setup(run.parameters), run.y0, run.P[L.PARAM.W0]
    held = run_revolution(s, y0, w0, method="rodas4", hold_flows=True)
    free = run_revolution(s, y0, w0, method="rodas4", hold_flows=False)
    for i in (L.STATE.W_GAS, L.STATE.M_IN, L.STATE.M_OUT, L.STATE.H_IN, L.STATE.H_OUT, L.STATE.W_LOAD):
        assert held.y[-1, i] == pytest.approx(free.y[-1, i], rel=2e-5), L.STATE_TABLE[i][0]
    p_in = run.P[L.PARAM.PIN]
    for col in (L.AUX.PS, L.AUX.PD):
        assert np.sqrt(np.mean((held.aux[:, col] - free.aux[:, col]) ** 2)) < 5e-5 * p_in
    assert held.counts["rhs"] < 0.75 * free.counts["rhs"]
    assert held.counts["rejected"] < 0.5 * free.counts["rejected"]
