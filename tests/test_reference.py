"""The model against references: the closed-form ideal cycle (docs/model.md §8) and a slow,
tight-tolerance scipy integration of the same right-hand side (docs/model.md §9).

Closed form. An ideal-gas, adiabatic, lossless, constant-speed run with wide-open ports
(400 mm² inlet, 900 mm² discharge, 1° ramps, cut-off 163°) is compared with the ideal cycle of one pocket
(tests/_reference.py: ideal_cycle_work). What separates the two: the 1° cut-off ramp (the
effective cut-off is slightly before θ_ic, where the closing port starts to throttle), the
finite port areas (a small pressure drop while filling, a blow-down spread over the first
degrees of discharge) and the integration tolerance. Measured at 120 rpm (rtol 1e-6):
−0.060 % (2 bar g) and −0.048 % (3 bar g); at 240 rpm about −0.1 %; the error grows with the
ramp width (−0.15 % at 2°, 240 rpm) and with speed, as throttling does, and always has the sign
of a loss. The test tolerance is 0.3 %.

Slow reference. The compiled default path (BDF, rtol 1e-5) against scipy LSODA (rtol 1e-8)
on rvmodel.numerics.kernel.rhs from the same start state (res.run): measured pressure-trace RMS
0.9-1.4e-5 p_in, indicated work 0.3-0.7e-5, mass per revolution 0.7-3.5e-5 (the three
REF_CASES; Rodas4, the default before: 0.6-1.3e-5, 0.8-1.1e-5, 0.6-1.1e-4); the bounds are
those the ROS2 integrator met before (issue 8).
"""

import numpy as np
import pytest
from _reference import fast_last_revolution, ideal_cycle_work, reference_revolution

import rvmodel
from rvmodel import Parameters
from rvmodel.numerics import layout as L
from rvmodel.parameters import P_ATM_BAR
from rvmodel.physics import geometry

IDEAL = dict(gas="ideal", heat_transfer=False, leakage_model="none", friction_xi=0.0, friction_zeta_Nms=0.0,
             load="constant_speed", inlet_area_mm2=400.0, discharge_area_mm2=900.0, port_ramp_deg=1.0,
             speed_rpm=120.0, rtol=1e-6, inlet_cutoff_deg=163.0, dead_volume_cm3=0.1,
             chamber_length_mm=25.0)  # fmt: skip
# (the closed-form checks and docs/model.md's 12 cm³-intake magnitudes are for Table 2's stated
# l = 25 mm, where 12 cm³ is an intake short of the 30.2 cm³ crescent)
CLOSED_FORM_TOL = 3e-3


@pytest.fixture
def ideal_runs(simulated):
    """Runs of the ideal cycle with changes, shared by the session (conftest)."""
    return lambda **kw: simulated(**{**IDEAL, **kw})


@pytest.mark.parametrize("p_gauge", [2.0, 3.0])
def test_ideal_cycle_indicated_work_closed_form(ideal_runs, p_gauge):
    r = ideal_runs(inlet_pressure_bar_g=p_gauge)
    w_ref, v1, v2, p2 = ideal_cycle_work(r.params)
    assert v2 / v1 == pytest.approx(2.63, abs=0.02)  # built-in volume ratio with the vane correction
    w = r.summary["indicated_work_J"]
    assert w == pytest.approx(w_ref, rel=CLOSED_FORM_TOL)
    # the error has the sign of throttling: the real port can only lose work
    assert w < w_ref * (1 + 1e-4)
    # lossless and at constant speed: the shaft gets all of it, and the mean cylinder inertia torque is 0
    s = r.summary
    assert s["friction_work_J"] == 0.0 and s["heat_J"] == 0.0 and s["leakage_per_rev_g"] == 0.0
    assert s["mean_output_torque_Nm"] == pytest.approx(w / (2 * np.pi), rel=1e-6)


@pytest.mark.parametrize("p_gauge", [2.0, 3.0])
def test_ideal_cycle_mass_closed_form(ideal_runs, p_gauge):
    """Mass per revolution: inlet density times V₁ (the pocket at cut-off), as the ideal cycle."""
    r = ideal_runs(inlet_pressure_bar_g=p_gauge)
    _, v1, _, _ = ideal_cycle_work(r.params)
    p_in = (P_ATM_BAR + p_gauge) * 1e5
    rho_in = p_in / (287.1154896 * r.params.inlet_temperature_K)
    assert r.summary["mass_per_rev_g"] == pytest.approx(rho_in * v1 * 1e3, rel=CLOSED_FORM_TOL)
    assert abs(r.summary["mass_balance_error"]) < 1e-4
    # relative to the indicated work (stricter than the former H_in scale, ≈ 6× larger here)
    assert abs(r.summary["energy_balance_error"]) < 5e-3


def test_ideal_cycle_pressure_trace(ideal_runs):
    """The pressure traces follow the ideal cycle away from the port ramps (within 0.5 % of p_in)."""
    r = ideal_runs(inlet_pressure_bar_g=2.0)
    f, p = r.frame, r.params
    _, v1, _, _ = ideal_cycle_work(p)
    p_in = P_ATM_BAR + p.inlet_pressure_bar_g
    th = f.crank_angle_deg.to_numpy()
    ps = f.suction_pressure_bar.to_numpy()
    vs = f.suction_volume_cm3.to_numpy() * 1e-6
    filling = (th > 3) & (th < p.inlet_cutoff_deg - 2)
    expanding = th > p.inlet_cutoff_deg + 1
    np.testing.assert_allclose(ps[filling], p_in, atol=5e-3 * p_in)
    np.testing.assert_allclose(ps[expanding], p_in * (v1 / vs[expanding]) ** 1.4, atol=5e-3 * p_in)
    discharging = (th > 5) & (th < 355)
    np.testing.assert_allclose(f.discharge_pressure_bar.to_numpy()[discharging], p.outlet_pressure_bar,
                               atol=5e-3 * p_in)  # fmt: skip


@pytest.mark.parametrize("p_gauge,torque", [(2.0, 0.53), (3.0, 0.87)])
def test_physics_md_magnitudes_for_12_cm3_intake(ideal_runs, p_gauge, torque):
    """docs/model.md §8: a 12 cm³ intake gives a mean gas torque of 0.53 N·m (2 bar g) and 0.87 N·m (3 bar g)."""
    p = Parameters(**IDEAL)
    cut = np.degrees(geometry.angle_at_swept_volume(12e-6, p.rotor_radius_mm * 1e-3, p.cylinder_radius_mm * 1e-3,
                                                    p.chamber_length_mm * 1e-3, p.vane_thickness_mm * 1e-3,
                                                    p.dead_volume_cm3 * 1e-6))  # fmt: skip
    r = ideal_runs(inlet_pressure_bar_g=p_gauge, inlet_cutoff_deg=float(cut))
    mean_gas = np.trapezoid(r.frame.gas_torque_Nm, np.radians(r.frame.crank_angle_deg)) / (2 * np.pi)
    assert mean_gas == pytest.approx(torque, abs=0.01)
    assert r.summary["indicated_work_J"] == pytest.approx(ideal_cycle_work(r.params)[0], rel=CLOSED_FORM_TOL)
    assert 2.0 <= r.frame.gas_torque_Nm.max() <= 3.2  # "peak gas torque of 2-3 N·m"


# --- the slow reference: scipy on the same right-hand side ------------------------------------------

#: Fast path (rtol 1e-5) against LSODA (rtol 1e-8): the bounds the ROS2 integrator met before
#: Rodas4 replaced it (issue 8); measured with BDF and Rodas4 in the module docstring.
PRESSURE_RMS_TOL = 1.5e-4  # of p_in
WORK_TOL = 6e-5  # indicated work per revolution, relative
MASS_TOL = 4e-4  # mass per revolution, relative

REF_CASES = {
    "prototype": dict(),  # real gas, heat transfer, Fanno leakage, motor load, 3 bar(g), 240 rpm
    "type2_2bar": dict(variant="II", inlet_pressure_bar_g=2.0, speed_rpm=120.0),
    "ideal_clean": dict(gas="ideal", heat_transfer=False, leakage_model="none", load="constant_speed"),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(REF_CASES), ids=list(REF_CASES))
def test_fast_path_against_lsoda(case):
    res, s, y0, P, out_y, out_aux = fast_last_revolution(Parameters(**REF_CASES[case]))
    _, Y, AUX, nfev = reference_revolution(s, y0, P, method="LSODA", rtol=1e-8, scale=np.abs(out_y).max(axis=0))
    p_in = P[L.PARAM.PIN]
    rms = max(np.sqrt(np.mean((AUX[:, x] - out_aux[:, x]) ** 2)) / p_in for x in (L.AUX.PS, L.AUX.PD))
    w_err = abs(out_y[-1, L.STATE.W_GAS] / Y[-1, L.STATE.W_GAS] - 1)
    m_fast = out_y[-1, L.STATE.M_IN] + y0[L.STATE.MS]
    m_ref = Y[-1, L.STATE.M_IN] + y0[L.STATE.MS]
    m_err = abs(m_fast / m_ref - 1)
    print(f"{case}: pressure RMS {rms:.2e} p_in, indicated work {w_err:.2e}, mass per revolution {m_err:.2e}")
    # no worse than the ROS2 integrator before (issue 8): 1.5e-4, 6e-5, 4e-4
    assert rms < PRESSURE_RMS_TOL
    assert w_err < WORK_TOL
    assert m_err < MASS_TOL
    # the frame the user sees is the fast path's last revolution
    assert res.summary["indicated_work_J"] == pytest.approx(out_y[-1, L.STATE.W_GAS], rel=1e-12)
    assert res.summary["mass_per_rev_g"] == pytest.approx(m_fast * 1e3, rel=1e-12)
    # the end states agree too (speed, pocket mass and temperature)
    for i in (L.STATE.MS, L.STATE.TS, L.STATE.W, L.STATE.T):
        assert out_y[-1, i] == pytest.approx(Y[-1, i], rel=2e-3), i


@pytest.mark.slow
def test_lsoda_and_radau_agree():
    """The reference itself: two different stiff scipy integrators give the same revolution."""
    _, s, y0, P, out_y, _ = fast_last_revolution(Parameters(**REF_CASES["ideal_clean"]))
    scale = np.abs(out_y).max(axis=0)
    _, y_l, a_l, _ = reference_revolution(s, y0, P, method="LSODA", rtol=1e-8, scale=scale)
    with np.errstate(all="ignore"):
        _, y_r, a_r, _ = reference_revolution(s, y0, P, method="Radau", rtol=1e-8, scale=scale)
    assert y_l[-1, L.STATE.W_GAS] == pytest.approx(y_r[-1, L.STATE.W_GAS], rel=1e-6)
    assert y_l[-1, L.STATE.M_IN] == pytest.approx(y_r[-1, L.STATE.M_IN], rel=1e-6)
    np.testing.assert_allclose(a_l[:, L.AUX.PS], a_r[:, L.AUX.PS], rtol=1e-5)


@pytest.mark.slow
def test_fast_path_converges_with_rtol():
    """Tightening the fast path's rtol moves it towards the reference (the error is the integrator's)."""
    errs = []
    for rtol in (1e-4, 1e-6):
        _, s, y0, P, out_y, _ = fast_last_revolution(Parameters(**REF_CASES["ideal_clean"], rtol=rtol))
        _, Y, _, _ = reference_revolution(s, y0, P, method="LSODA", rtol=1e-9, scale=np.abs(out_y).max(axis=0))
        errs.append(abs(out_y[-1, L.STATE.M_IN] / Y[-1, L.STATE.M_IN] - 1))
    assert errs[1] < errs[0]
    assert errs[1] < 1e-4  # measured 4.4e-5 at l = 10 mm (1.5e-5 at 25 mm)


@pytest.mark.slow
def test_knocking_statistics_against_tight_run():
    """With a clearance the knock count and the largest contact force are within 2 % of a run
    at rtol 1e-7 (the steps resolve each impact; the 1° rows do not have to)."""
    p = Parameters(slot_clearance_mm=0.02, speed_rpm=120.0, inlet_pressure_bar_g=2.0)
    fast = rvmodel.simulate(p).summary
    tight = rvmodel.simulate(p.replace(rtol=1e-7)).summary
    print({k: (fast[k], tight[k]) for k in ("knocks_per_rev", "max_contact_force_N")})
    assert fast["knocks_per_rev"] == pytest.approx(tight["knocks_per_rev"], rel=0.02)
    assert fast["max_contact_force_N"] == pytest.approx(tight["max_contact_force_N"], rel=0.02)
