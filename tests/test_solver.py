"""Periodic steady state (rvmodel.simulate): conservation, torque closure, kinematics, trends, outputs.

Each invariant is checked twice where possible: against the solver's own books (summary) and
independently from the per-angle frame columns.
"""

import dataclasses
import io
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import rvmodel
from rvmodel import Parameters
from rvmodel.physics import fluid, geometry
from rvmodel.result import FRAME_COLUMNS
from rvmodel.solver import ConvergenceError

RPM = 60.0 / (2.0 * np.pi)
SUMMARY_KEYS = ("peak_output_torque_Nm", "min_output_torque_Nm", "mean_output_torque_Nm", "shaft_power_W",
                "mean_speed_rpm", "mass_flow_g_s", "indicated_work_J", "revolutions", "residual",
                "knocks_per_rev", "runtime_s")  # fmt: skip
# adiabatic, leak-free, constant speed: the "clean" cycle of docs/model.md §9
CLEAN = dict(heat_transfer=False, leakage_model="none", load="constant_speed")


@pytest.fixture(scope="module")
def base(prototype):
    """The default prototype (conftest: one run for the session)."""
    return prototype


@pytest.fixture(scope="module")
def runs(simulated):
    """Simulations keyed by the parameter changes, shared by the session (conftest)."""
    return simulated


VARIANTS = [dict(), dict(flywheel_inertia_kgm2=5e-3), dict(variant="II"),
            dict(variant="II", flywheel_inertia_kgm2=5e-3)]  # fmt: skip
VARIANT_IDS = ["I", "I+flywheel", "II", "II+flywheel"]


def _rho(p_bar, t, gas="real"):
    return np.array([fluid.density_from_pT(p * 1e5, x, gas) for p, x in zip(np.atleast_1d(p_bar), np.atleast_1d(t),
                                                                          strict=True)])  # fmt: skip


# --- mass ------------------------------------------------------------------------------------------


def test_mass_balance_summary(base):
    assert abs(base.summary["mass_balance_error"]) < 1e-3


def test_mass_balance_from_frame(base):
    """Recompute the books from the frame: trapezoid ∫ṁ dt of the flow columns, and chamber masses ρ(p, T)V.

    The 1° frame resolves the port blow-down only roughly, so the trapezoid sums carry a few
    per cent; the chamber-state books (pocket mass at hand-over) are tighter.
    """
    f, s = base.frame, base.summary
    t = f.time_s.to_numpy()
    m_in_flow = np.trapezoid(f.inlet_mass_flow_g_s, t)
    m_out_flow = np.trapezoid(f.discharge_mass_flow_g_s, t)
    m_leak = np.trapezoid(f.leakage_mass_flow_g_s, t)
    # chamber masses (g) from the frame's pressure, temperature and volume, through CoolProp
    ms = _rho(f.suction_pressure_bar, f.suction_temperature_K) * f.suction_volume_cm3.to_numpy() * 1e-3
    md = _rho(f.discharge_pressure_bar, f.discharge_temperature_K) * f.discharge_volume_cm3.to_numpy() * 1e-3
    # periodic hand-over: the pocket leaving suction at 360° is the one entering discharge at 0°
    assert md[0] == pytest.approx(ms[-1], rel=1e-3)
    # suction chamber books: born + in − leak = pocket at 360°, against the summary
    m_per_rev = s["mass_per_rev_g"]
    assert ms[-1] == pytest.approx(m_per_rev - s["leakage_per_rev_g"], rel=2e-3)
    # the flow columns, trapezoid in time on the 1° grid. They are the rates of the
    # integrated flows between output angles (the instantaneous port flow of a chamber held
    # a few Pa from a reservoir jitters with the step noise; measured 2-6 % off when the
    # columns held it), so the trapezoid sums agree to the 1° grid's resolution of the
    # port openings: tolerance 1 % of the mass per revolution.
    tol = 0.01 * m_per_rev
    assert m_in_flow == pytest.approx(m_per_rev - ms[0], abs=tol)
    assert m_leak == pytest.approx(s["leakage_per_rev_g"], abs=tol)
    assert ms[0] + m_in_flow - m_leak == pytest.approx(ms[-1], abs=tol)
    # discharge books: what enters at 0° plus leakage leaves through the port or stays in V0
    assert md[0] + m_leak - m_out_flow == pytest.approx(md[-1], abs=tol)
    # in = out from the flow columns alone
    assert ms[0] + m_in_flow == pytest.approx(m_out_flow + md[-1], abs=tol)
    assert s["mass_flow_g_s"] == pytest.approx(m_per_rev * s["mean_speed_rpm"] / 60.0, rel=1e-9)


# --- energy ----------------------------------------------------------------------------------------


def test_energy_balance_summary(base):
    """The first law closes to a few times what the integrator leaves at rtol 1e-5.

    Measured with BDF (the default): 3.1e-5 at the defaults, 6.1e-5 Type-II, 7.8e-5 with a
    20 µm clearance (Rodas4: 5.6e-4, 2.0e-4, 3.9e-4); a 1 % error put into the energy
    equation's flow-work term T(∂p/∂T)(dV/dt − v dm/dt) (chambers.temperature_rate) gives
    0.87 % at the defaults (1.0-1.1 % with Rodas4) and fails here (tried).
    """
    assert abs(base.summary["energy_balance_error"]) < 2.5e-4


@pytest.mark.parametrize("kw", VARIANTS, ids=VARIANT_IDS)
def test_indicated_work_is_loop_integral_of_p_dV(runs, kw):
    """∮p dV of the frame's pressure and volume columns (both chambers) equals indicated_work_J."""
    r = runs(**kw)
    f = r.frame
    w = np.trapezoid(f.suction_pressure_bar * 1e5, f.suction_volume_cm3 * 1e-6) + np.trapezoid(
        f.discharge_pressure_bar * 1e5, f.discharge_volume_cm3 * 1e-6
    )
    assert w == pytest.approx(r.summary["indicated_work_J"], rel=1e-2)
    # and the gas torque column integrates to the same work
    w_torque = np.trapezoid(f.gas_torque_Nm * (f.kinematic_ratio if kw.get("variant") == "II" else 1.0),
                            np.radians(f.crank_angle_deg))  # fmt: skip
    assert w_torque == pytest.approx(r.summary["indicated_work_J"], rel=1e-2)


@pytest.mark.parametrize("kw", VARIANTS, ids=VARIANT_IDS)
def test_shaft_work_is_indicated_minus_friction(runs, kw):
    """Over a periodic revolution the kinetic energy returns: W_shaft = W_ind − W_friction."""
    s = runs(**kw).summary
    assert s["shaft_work_J"] == pytest.approx(s["indicated_work_J"] - s["friction_work_J"], rel=1e-3)
    assert s["mean_output_torque_Nm"] == pytest.approx(s["shaft_work_J"] / (2 * np.pi), rel=1e-9)
    assert s["shaft_power_W"] == pytest.approx(s["shaft_work_J"] * s["mean_speed_rpm"] / 60, rel=1e-6)
    assert 0 < s["isentropic_efficiency"] < s["indicated_efficiency"] < 1


def test_closed_pocket_isentropic_ideal(runs):
    """First law of the closed pocket (inlet shut after 163°, adiabatic, leak-free): p V^κ = const."""
    r = runs(gas="ideal", inlet_cutoff_deg=163.0, **CLEAN)
    f = r.frame[r.frame.crank_angle_deg >= r.params.inlet_cutoff_deg + 1.0]
    pvk = f.suction_pressure_bar * f.suction_volume_cm3**fluid.KAPPA_AIR
    assert pvk.max() / pvk.min() - 1.0 < 1e-4
    # the pocket really expands (volume ratio ≈ 2.6) and cools
    assert f.suction_volume_cm3.iloc[-1] / f.suction_volume_cm3.iloc[0] > 2.4
    assert f.suction_temperature_K.iloc[-1] < 0.75 * r.params.inlet_temperature_K


def test_closed_pocket_isentropic_real(runs):
    """Same with the real gas: the CoolProp entropy s(p, T) of the closed pocket stays constant."""
    import CoolProp.CoolProp as CP

    r = runs(**CLEAN)
    f = r.frame[r.frame.crank_angle_deg >= r.params.inlet_cutoff_deg + 1.0]
    st = CP.AbstractState("HEOS", "Air")
    s = []
    for p, t in zip(f.suction_pressure_bar, f.suction_temperature_K, strict=True):
        st.update(CP.PT_INPUTS, p * 1e5, t)
        s.append(st.smass())
    assert np.ptp(s) < 1e-4 * fluid.R_AIR  # J/(kg K)


def test_closed_pocket_first_law_with_heat(runs):
    """Real gas with heat transfer, leak-free: ΔU = ∫Q̇ dt − ∫p dV for the closed pocket (frame columns)."""
    import CoolProp.CoolProp as CP

    r = runs(leakage_model="none", load="constant_speed")
    f = r.frame[r.frame.crank_angle_deg >= r.params.inlet_cutoff_deg + 1.0]
    st = CP.AbstractState("HEOS", "Air")
    u = []
    for p, t, v in zip(f.suction_pressure_bar, f.suction_temperature_K, f.suction_volume_cm3, strict=True):
        st.update(CP.PT_INPUTS, p * 1e5, t)
        u.append(st.umass() * st.rhomass() * v * 1e-6)
    q = np.trapezoid(f.suction_heat_W, f.time_s)
    w = np.trapezoid(f.suction_pressure_bar * 1e5, f.suction_volume_cm3 * 1e-6)
    assert abs(q) > 0.05 * w  # heat transfer is on and matters
    assert u[-1] - u[0] == pytest.approx(q - w, rel=1e-3)


# --- torques and kinematics ------------------------------------------------------------------------


@pytest.mark.parametrize("kw", VARIANTS, ids=VARIANT_IDS)
def test_torque_components_close(runs, kw):
    f = runs(**kw).frame
    closing = (f.gas_torque_Nm - f.friction_torque_Nm - f.rotor_inertia_torque_Nm - f.cylinder_inertia_torque_Nm
               - f.output_torque_Nm)  # fmt: skip
    assert np.abs(closing).max() < 1e-9 * max(1.0, f.gas_torque_Nm.abs().max())


@pytest.mark.parametrize("kw", VARIANTS, ids=VARIANT_IDS)
def test_motor_torque_is_the_motor_curve(runs, kw):
    """Independent of the torque bookkeeping: −M_m(ω_shaft) = −a₁(ω_shaft − ω₀) (Eq. 23, linear)."""
    r = runs(**kw)
    f, s, p = r.frame, r.summary, r.params
    shaft = f.cylinder_speed_rpm if p.variant == "II" else f.rotor_speed_rpm
    expected = -p.motor_a1 * (shaft - s["motor_zero_torque_speed_rpm"]) / RPM
    # cylinder_speed_rpm is an integrated state (drifts ~1e-6 from k ω within the step tolerance)
    np.testing.assert_allclose(f.motor_torque_Nm, expected, atol=1e-3 * f.motor_torque_Nm.abs().max())


# --- the rig's drive train: transducer torque T = J_m ω̇_shaft − M_m (docs/model.md §5) --------------


def _shaft_acceleration(r):
    """ω̇ of the shaft member (rad/s²) from the inertia-torque columns and the expander-side inertias."""
    f, p = r.frame, r.params
    fw = p.flywheel_inertia_kgm2
    if p.variant == "I":
        return f.rotor_inertia_torque_Nm.to_numpy() / (p.rotor_inertia_kgm2 + fw)
    return f.cylinder_inertia_torque_Nm.to_numpy() / (p.cylinder_inertia_kgm2 + fw)


@pytest.mark.parametrize("kw", VARIANTS, ids=VARIANT_IDS)
def test_transducer_torque_is_motor_plus_motor_inertia(runs, kw):
    """Row by row: output (transducer) = −M_m + J_m ω̇_shaft, with ω̇ from the columns."""
    r = runs(**kw)
    f, p = r.frame, r.params
    assert p.motor_inertia_kgm2 > 0
    expected = f.motor_torque_Nm.to_numpy() + p.motor_inertia_kgm2 * _shaft_acceleration(r)
    np.testing.assert_allclose(f.output_torque_Nm, expected, rtol=0, atol=1e-9)
    # and J_m matters: the two columns differ by more than round-off
    assert np.abs(f.output_torque_Nm - f.motor_torque_Nm).max() > 1e-3


@pytest.mark.parametrize("kw", [dict(), dict(variant="II")], ids=["I", "II"])
def test_zero_motor_inertia_output_is_minus_motor_torque(runs, kw):
    f = runs(motor_inertia_kgm2=0.0, **kw).frame
    np.testing.assert_allclose(f.output_torque_Nm, f.motor_torque_Nm, rtol=0, atol=1e-12)


def test_motor_inertia_slows_the_shaft_ripple(runs):
    """J_m adds to the shaft member: the rotor-speed swing shrinks as J_m grows."""
    swing = [runs(motor_inertia_kgm2=j).frame.rotor_speed_rpm.pipe(lambda s: s.max() - s.min())
             for j in (0.0, 8.5e-4, 3.3e-3)]  # fmt: skip
    assert swing[0] > swing[1] > swing[2]


@pytest.mark.parametrize("variant", ["I", "II"])
def test_motor_inertia_changes_nothing_at_constant_speed(runs, variant):
    a = runs(load="constant_speed", variant=variant, motor_inertia_kgm2=0.0)
    b = runs(load="constant_speed", variant=variant, motor_inertia_kgm2=3e-3)
    np.testing.assert_allclose(a.frame.output_torque_Nm, b.frame.output_torque_Nm, rtol=0, atol=1e-9)
    assert a.summary["peak_output_torque_Nm"] == pytest.approx(b.summary["peak_output_torque_Nm"], abs=1e-9)


# --- the vane slot's back space (docs/model.md §5) --------------------------------------------------


def test_back_space_pressure_adds_its_vane_term_to_the_gas_torque(runs):
    """At constant speed the chambers do not feel the back space: the gas torques differ by
    exactly p_back t l dR_rc/dθ, row by row."""
    a = runs(load="constant_speed", slot_back_pressure_bar=0.0)
    b = runs(load="constant_speed", slot_back_pressure_bar=2.5)
    p = b.params
    theta = np.radians(b.frame.crank_angle_deg.to_numpy())
    drrc = geometry.vane_length_derivative(theta, p.rotor_radius_mm * 1e-3, p.cylinder_radius_mm * 1e-3)
    expected = 2.5e5 * p.vane_thickness_mm * 1e-3 * p.chamber_length_mm * 1e-3 * drrc
    np.testing.assert_allclose(b.frame.gas_torque_Nm - a.frame.gas_torque_Nm, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.frame.suction_pressure_bar, a.frame.suction_pressure_bar, rtol=1e-12)


@pytest.mark.parametrize("p_back", [None, 0.0, 3.0])
def test_energy_books_close_with_any_back_space_pressure(runs, p_back):
    r = runs(slot_back_pressure_bar=p_back)
    s = r.summary
    assert abs(s["energy_balance_error"]) < 2e-3
    assert abs(s["mass_balance_error"]) < 1e-3
    # the back space does no work over a revolution: the gas torque's work is the indicated work
    f = r.frame
    w_gas = np.trapezoid(f.gas_torque_Nm, np.radians(f.crank_angle_deg))
    assert w_gas == pytest.approx(s["indicated_work_J"], rel=5e-3)


def test_back_space_default_is_the_outlet_pressure(runs):
    a = runs()
    b = runs(slot_back_pressure_bar=Parameters().outlet_pressure_bar)
    np.testing.assert_allclose(a.frame.output_torque_Nm, b.frame.output_torque_Nm, rtol=0, atol=1e-12)


@pytest.mark.parametrize("kw", VARIANTS, ids=VARIANT_IDS)
def test_inertia_torques_match_speed_derivatives(runs, kw):
    """I_r dω/dt and I_c dω_c/dt from the speed columns (np.gradient in time) match the inertia torques."""
    r = runs(**kw)
    f, p = r.frame, r.params
    fw = p.flywheel_inertia_kgm2
    i_r = p.rotor_inertia_kgm2 + (fw if p.variant == "I" else 0.0)
    i_c = p.cylinder_inertia_kgm2 + (fw if p.variant == "II" else 0.0)
    t = f.time_s.to_numpy()
    alpha = np.gradient(f.rotor_speed_rpm.to_numpy() / RPM, t)
    alpha_c = np.gradient(f.cylinder_speed_rpm.to_numpy() / RPM, t)
    k = f.kinematic_ratio.to_numpy()
    if p.variant == "I":
        rot, cyl = i_r * alpha, i_c * alpha_c * k
    else:
        rot, cyl = i_r * alpha / k, i_c * alpha_c
    inner = slice(5, -5)  # one-sided differences at the ends
    scale_r = np.abs(f.rotor_inertia_torque_Nm).max()
    scale_c = np.abs(f.cylinder_inertia_torque_Nm).max()
    assert scale_c > 0.01
    np.testing.assert_allclose(rot[inner], f.rotor_inertia_torque_Nm.to_numpy()[inner], atol=0.05 * scale_r)
    np.testing.assert_allclose(cyl[inner], f.cylinder_inertia_torque_Nm.to_numpy()[inner], atol=0.05 * scale_c)


@pytest.mark.parametrize("kw", VARIANTS, ids=VARIANT_IDS)
def test_cylinder_speed_ratio_is_kinematic_ratio(runs, kw):
    f = runs(**kw).frame
    p = runs(**kw).params
    k = geometry.kinematic_ratio(np.radians(f.crank_angle_deg.to_numpy()), p.rotor_radius_mm * 1e-3,
                                 p.cylinder_radius_mm * 1e-3)  # fmt: skip
    # ω_c is integrated as a state of its own (for the clearance model), so it matches k ω to the step tolerance
    np.testing.assert_allclose(f.cylinder_speed_rpm / f.rotor_speed_rpm, k, rtol=2e-5)
    np.testing.assert_allclose(f.kinematic_ratio, k, rtol=1e-12)


def test_cylinder_inertia_torque_magnitude(runs):
    """docs/model.md §8: amplitude ≈ I_c (ε/R_c) ω² (order of magnitude) at constant speed."""
    r = runs(speed_rpm=360.0, **CLEAN)
    p = r.params
    w = p.speed_rpm / RPM
    amp = p.cylinder_inertia_kgm2 * (6.0 / 35.0) * w**2
    got = r.frame.cylinder_inertia_torque_Nm.abs().max()
    assert 0.5 * amp < got < 2.0 * amp


# --- gas model -------------------------------------------------------------------------------------


def test_real_and_ideal_gas_agree_at_2_bar_g(runs):
    real = runs(inlet_pressure_bar_g=2.0).summary
    ideal = runs(inlet_pressure_bar_g=2.0, gas="ideal").summary
    for key in ("peak_output_torque_Nm", "mean_output_torque_Nm", "indicated_work_J"):
        assert ideal[key] == pytest.approx(real[key], rel=1e-2), key
    assert ideal["mass_per_rev_g"] == pytest.approx(real["mass_per_rev_g"], rel=1e-2)


# --- loads and speed -------------------------------------------------------------------------------


def test_constant_speed_load_holds_rotor_speed(runs):
    r = runs(load="constant_speed")
    f, p = r.frame, r.params
    np.testing.assert_allclose(f.rotor_speed_rpm, p.speed_rpm, rtol=1e-12)
    assert r.summary["mean_speed_rpm"] == pytest.approx(p.speed_rpm, rel=1e-9)
    assert (f.rotor_inertia_torque_Nm == 0.0).all()


def test_constant_speed_load_holds_shaft_speed_type2(runs):
    """docs/model.md §5: the ideal speed controller holds the shaft speed; the Type-II shaft is the cylinder.

    (The rotor speed is integrated from θ̈ = −k'ω²/k, so the cylinder speed is constant to the
    integration tolerance: measured 1.1e-5 with BDF, 1e-8 with Rodas4; each revolution starts on
    the set speed.)
    """
    r = runs(load="constant_speed", variant="II")
    f = r.frame
    assert f.cylinder_speed_rpm.iloc[0] == pytest.approx(r.params.speed_rpm, rel=1e-12)
    np.testing.assert_allclose(f.cylinder_speed_rpm, r.params.speed_rpm, rtol=2 * r.params.rtol)
    tight = rvmodel.simulate(r.params, method="rodas4").frame  # the Rosenbrock method holds it closer
    np.testing.assert_allclose(tight.cylinder_speed_rpm, r.params.speed_rpm, rtol=1e-6)
    assert f.rotor_speed_rpm.max() / f.rotor_speed_rpm.min() > 1.3  # the rotor swings by 1/k
    assert r.summary["mean_speed_rpm"] == pytest.approx(r.params.speed_rpm, rel=1e-4)
    assert (f.cylinder_inertia_torque_Nm.abs() < 1e-3 * f.gas_torque_Nm.abs().max()).all()


@pytest.mark.parametrize("speed", [120.0, 240.0, 360.0])
def test_motor_load_mean_speed_is_set_speed(runs, speed):
    r = runs(speed_rpm=speed)
    f = r.frame
    assert r.summary["mean_speed_rpm"] == pytest.approx(speed, rel=1e-3)
    t_rev = f.time_s.iloc[-1] - f.time_s.iloc[0]
    assert 60.0 / t_rev == pytest.approx(speed, rel=1e-3)
    # the speed genuinely fluctuates under the motor load, around the set speed
    assert f.rotor_speed_rpm.min() < speed < f.rotor_speed_rpm.max()


def test_flywheel_reduces_speed_fluctuation(runs):
    def swing(**kw):
        s = runs(**kw).summary
        return s["max_rotor_speed_rpm"] - s["min_rotor_speed_rpm"]

    assert swing(flywheel_inertia_kgm2=5e-3) < 0.95 * swing()
    assert swing(flywheel_inertia_kgm2=2e-2) < 0.6 * swing(flywheel_inertia_kgm2=5e-3)


def test_periodic_state_reported(base):
    s, f, p = base.summary, base.frame, base.params
    assert isinstance(s["revolutions"], int) and 1 <= s["revolutions"] <= p.max_revolutions
    assert 0.0 <= s["residual"] < p.steady_tol
    # independently: the last revolution repeats (speed at 0° and 360°)
    assert f.rotor_speed_rpm.iloc[-1] == pytest.approx(f.rotor_speed_rpm.iloc[0], rel=1e-3)
    # the hand-over: the discharge chamber at 0° holds the suction pocket of 360°
    assert f.discharge_pressure_bar.iloc[0] == pytest.approx(f.suction_pressure_bar.iloc[-1], rel=1e-3)
    assert f.discharge_temperature_K.iloc[0] == pytest.approx(f.suction_temperature_K.iloc[-1], rel=1e-3)


def test_convergence_error_carries_residual():
    with pytest.raises(ConvergenceError) as info:
        rvmodel.simulate(Parameters(max_revolutions=2, steady_tol=1e-9))
    err = info.value
    assert math.isfinite(err.residual) and err.residual > 1e-9
    assert f"{err.residual:.3g}" in str(err)
    assert err.revolutions == 2


# --- trends ----------------------------------------------------------------------------------------


def test_indicated_work_rises_with_inlet_pressure(runs):
    w = [runs(inlet_pressure_bar_g=pg, **CLEAN).summary["indicated_work_J"] for pg in (2.0, 3.0, 4.0)]
    assert w[0] < w[1] < w[2]


def test_indicated_work_falls_slightly_with_speed(runs):
    w = np.array([runs(speed_rpm=n, **CLEAN).summary["indicated_work_J"] for n in (120.0, 240.0, 360.0)])
    assert w[0] > w[1] > w[2]
    assert w[2] > 0.95 * w[0]  # slightly: port throttling only


def test_leakage_and_heat_change_the_cycle_in_the_right_direction(runs):
    clean = runs(**CLEAN).summary
    leaky = runs(heat_transfer=False, load="constant_speed").summary
    assert leaky["leakage_per_rev_g"] > 0
    assert clean["leakage_per_rev_g"] == 0
    assert leaky["indicated_work_J"] < clean["indicated_work_J"]
    assert leaky["mass_per_rev_g"] > clean["mass_per_rev_g"]  # leakage passes more air per revolution


# --- outputs ---------------------------------------------------------------------------------------


def test_frame_has_all_columns_and_rows(base):
    f = base.frame
    for c in FRAME_COLUMNS:
        assert c in f.columns, c
    assert len(f) >= 360
    assert f.crank_angle_deg.iloc[0] == 0.0 and f.crank_angle_deg.iloc[-1] == pytest.approx(360.0)
    assert (np.diff(f.crank_angle_deg) > 0).all()
    assert (np.diff(f.time_s) > 0).all()
    assert (f.contact_force_N == 0.0).all()  # rigid vane
    assert (f.suction_volume_cm3 > 0).all() and (f.discharge_volume_cm3 > 0).all()
    # the suction chamber never exceeds the inlet pressure by more than a trace (the half-vane correction
    # shrinks V_s by 0.8 % of V0 over the first 8°, pushing the newborn pocket back through the opening port)
    assert f.suction_pressure_bar.max() <= (1.01325 + base.params.inlet_pressure_bar_g) * (1 + 1e-4)


def test_summary_has_all_keys(base):
    for k in SUMMARY_KEYS:
        assert k in base.summary, k


@pytest.mark.parametrize("where", ["frame", "summary", "mass books", "energy books"])
def test_result_check_refuses_nan_and_open_books(base, where):
    """Every result passes Result.check on construction; here the check itself is seen to refuse
    (a NaN in a column or a summary figure, books open by more than 1 %)."""
    import copy

    from rvmodel.result import BooksNotClosed, PhysicsError

    bad = copy.copy(base)
    bad.frame, bad.summary = base.frame.copy(), dict(base.summary)
    if where == "frame":
        bad.frame.loc[100, "output_torque_Nm"] = float("nan")
    elif where == "summary":
        bad.summary["indicated_work_J"] = float("inf")
    elif where == "mass books":
        bad.summary["mass_balance_error"] = 0.011
    else:
        bad.summary["energy_balance_error"] = -0.011
    base.check()  # the real one passes
    refusal = BooksNotClosed if "books" in where else PhysicsError
    with pytest.raises(refusal, match="non-finite|is inf|do not close") as info:
        bad.check()
    if "books" in where:  # typed: which books, by how much
        assert info.value.books == where.split()[0] and abs(info.value.error) == pytest.approx(0.011)


# --- the declared summary (rvmodel.result.SUMMARY_FIELDS) ---------------------------------------


def test_the_summary_is_the_declared_one(base, runs):
    """Every result's summary has exactly the declared names, in the declared order and types;
    the CSV header lists them in that order (with and without a clearance)."""
    from rvmodel.result import SUMMARY_FIELDS, SUMMARY_NAMES

    for res in (base, runs(slot_clearance_mm=0.02, speed_rpm=120.0, inlet_pressure_bar_g=2.0)):
        assert tuple(res.summary) == SUMMARY_NAMES
        for f in SUMMARY_FIELDS:
            assert isinstance(res.summary[f.name], f.type), f.name
        header = [line.split(" = ")[0] for line in res.header_lines() if line.startswith("# summary.")]
        assert tuple(header) == tuple(f"# summary.{n}" for n in SUMMARY_NAMES)
    assert len(set(SUMMARY_NAMES)) == len(SUMMARY_NAMES)
    sources = ("books", "knocks", "controller", "accuracy")
    assert all(f.unit and f.meaning and f.source in sources for f in SUMMARY_FIELDS)


@pytest.mark.parametrize("plant", ["missing", "extra", "wrong type", "bool for int"])
def test_a_result_off_its_declaration_is_refused_on_construction(base, plant):
    from rvmodel.result import Result, SummaryError

    summary = dict(base.summary)
    if plant == "missing":
        del summary["shaft_power_W"]
    elif plant == "extra":
        summary["torque_ripple_Nm"] = 0.1
    elif plant == "wrong type":
        summary["revolutions"] = 3.0
    else:
        summary["steps"] = True
    with pytest.raises(SummaryError, match="SUMMARY_FIELDS") as info:
        Result(base.params, base.frame, summary, base.run)
    assert {"missing": "shaft_power_W", "extra": "torque_ripple_Nm", "wrong type": "revolutions",
            "bool for int": "steps"}[plant] in str(info.value)  # fmt: skip
    Result(base.params, base.frame, dict(base.summary), base.run)  # the real one is accepted
    with pytest.raises(SummaryError, match="undeclared"):
        base.amended(torque_ripple_Nm=0.1)


def test_docs_summary_table_is_the_declaration():
    """docs/api.md's summary table is the one SUMMARY_FIELDS makes (regenerate it with
    ``python -c "from rvmodel.result import summary_table_markdown as t; print(t())"``)."""
    from rvmodel.result import summary_table_markdown

    text = (Path(__file__).resolve().parent.parent / "docs" / "api.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- summary-table: begin.*?-->\n(.*?)<!-- summary-table: end -->", text, re.S)
    assert m, "docs/api.md lost its summary-table markers"
    assert m.group(1) == summary_table_markdown()


# --- the steady-state controller: pinned counts, the policy --------------------------------------

#: Right-hand sides, steps and revolutions of two points (BDF; bench cases of
#: docs/benchmark.md): from the cold start and warm-up (main at 3ad008d, before the
#: architecture round: its refactoring left them exactly as they were), from the shipped
#: table of periodic states judged by two revolutions at least (docs/numerics.md NR-14) and
#: with the one-revolution check (the default policy since; NR-15: the first revolution is
#: the two-revolution run's first, bit for bit, so its counts are that run's first
#: revolution's). A change to the integrators or the controller that moves them must say so:
#: re-measure and re-pin, with the reason, in the same commit.
CLEARANCE_20UM = dict(slot_clearance_mm=0.02, speed_rpm=120.0, inlet_pressure_bar_g=2.0)
COLD_START = dict(table_start=False)
TWO_REVOLUTIONS = dict(one_revolution=False)
PINNED = {
    "default-cold": (dict(), COLD_START, dict(warmup_revolutions=1, revolutions=3, rhs_evaluations=15057, steps=2125)),
    "clearance-20um-cold": (CLEARANCE_20UM, COLD_START,
                            dict(warmup_revolutions=2, revolutions=3, rhs_evaluations=42811, steps=6935)),
    "default-table-two-revolutions": (dict(), TWO_REVOLUTIONS,
                                      dict(warmup_revolutions=0, revolutions=2, rhs_evaluations=9196, steps=1309)),
    "default-table": (dict(), None, dict(warmup_revolutions=0, revolutions=1, rhs_evaluations=4622, steps=639)),
    "clearance-20um-table": (CLEARANCE_20UM, None,
                             dict(warmup_revolutions=0, revolutions=3, rhs_evaluations=39691, steps=6531)),
}  # fmt: skip


@pytest.mark.parametrize("case", list(PINNED))
def test_pinned_revolutions_and_rhs_counts(runs, case):
    from rvmodel import solver

    changes, policy, pinned = PINNED[case]
    if policy is None:  # the default policy
        s = runs(**changes).summary
    else:
        s = rvmodel.simulate(Parameters(**changes), policy=dataclasses.replace(solver.DEFAULT_POLICY, **policy)).summary
    assert s["table_started"] is (policy is not COLD_START)
    assert {k: s[k] for k in pinned} == pinned


def test_the_policy_is_passed_in_not_patched(runs):
    """simulate(p, policy=...) changes the controller for that call only: from the cold start
    without a warm-up the default point takes more accurate revolutions than with it; the next
    default call is as before."""
    from rvmodel import solver

    cold = dataclasses.replace(solver.DEFAULT_POLICY, table_start=False)
    base = rvmodel.simulate(Parameters(), policy=cold).summary
    plain = rvmodel.simulate(Parameters(), policy=dataclasses.replace(cold, warmup_max=0))
    assert plain.summary["warmup_revolutions"] == 0 and plain.summary["revolutions"] > base["revolutions"]
    again = rvmodel.simulate(Parameters()).summary
    assert {k: again[k] for k in ("revolutions", "rhs_evaluations")} == {
        k: runs().summary[k] for k in ("revolutions", "rhs_evaluations")}  # fmt: skip


@pytest.mark.parametrize("bad", [dict(warmup_method="euler"), dict(warmup_max=-1), dict(q_floor=0.0),
                                 dict(rtol_tighten=1.0), dict(noise_stall=1.5)])  # fmt: skip
def test_a_policy_out_of_range_is_refused(bad):
    from rvmodel import solver

    with pytest.raises(ValueError, match="SteadyPolicy|warmup_method"):
        dataclasses.replace(solver.DEFAULT_POLICY, **bad)
    with pytest.raises(TypeError, match="policy must be"):
        rvmodel.simulate(Parameters(), policy=dict(warmup_max=0))


def test_without_retries_simulate_refuses_with_the_typed_error():
    """rtol_retries 0: the coarse point of the retry test is refused by type, not turned into another error."""
    from rvmodel import solver
    from rvmodel.result import BooksNotClosed

    with pytest.raises((BooksNotClosed, solver.NoiseLimited)):
        rvmodel.simulate(Parameters(rtol=1e-2), policy=dataclasses.replace(solver.DEFAULT_POLICY, rtol_retries=0))


def test_the_typed_refusals_are_the_old_ones_too():
    from rvmodel import solver
    from rvmodel.result import BooksNotClosed, PhysicsError

    assert issubclass(BooksNotClosed, PhysicsError) and issubclass(solver.NoiseLimited, rvmodel.ConvergenceError)
    assert solver.NoiseLimited("x").noise_limited and not rvmodel.ConvergenceError("x").noise_limited


def test_to_csv_round_trip(base, tmp_path):
    path = tmp_path / "run.csv"
    text = base.to_csv(path)
    assert path.read_text(encoding="utf-8") == text
    back = pd.read_csv(path, comment="#")
    assert list(back.columns) == list(base.frame.columns)
    assert len(back) == len(base.frame)
    for c in FRAME_COLUMNS:
        np.testing.assert_allclose(back[c], base.frame[c], rtol=1e-5, atol=1e-9)
    header = [line for line in text.splitlines() if line.startswith("#")]
    for name, value in base.params.to_dict().items():
        assert any(line.startswith(f"# {name} = {value}") for line in header), name
    assert any("indicated_work_J" in line for line in header)
    # also from a text buffer without a path
    assert pd.read_csv(io.StringIO(base.to_csv()), comment="#").shape == back.shape


# --- accuracy control: no false refusals --------------------------------------------------------


def test_books_that_do_not_close_are_retried_with_a_tighter_rtol():
    """A coarse rtol whose energy books do not close is run again tighter, not refused; the summary says so."""
    from rvmodel import solver
    from rvmodel.result import BooksNotClosed

    p = Parameters(rtol=1e-2)
    # the single-tolerance run is refused (Rodas4 and BDF at rtol 1e-2: their revolutions do not
    # repeat to steady_tol, BDF's to 2.2e-2; ROS2 repeated but its books did not close) with
    # one of the two refusals simulate answers by tightening ...
    with pytest.raises((BooksNotClosed, solver.NoiseLimited)):
        solver.simulate_at_rtol(p)
    r = rvmodel.simulate(p)  # ... the public one tightens and retries
    assert r.summary["accuracy_retries"] >= 1 and r.summary["rtol_used"] < 1e-2
    assert abs(r.summary["energy_balance_error"]) < 0.01
    assert r.params == p  # the result reports the parameters asked for


def test_a_run_stuck_at_its_integration_noise_stops_early_and_is_retried_tighter():
    """steady_tol 1e-6 at rtol 1e-5: the revolutions repeat only to BDF's noise (1-5e-5), so the
    run gives up after NOISE_STALL revolutions in that band, not after max_revolutions, and
    simulate retries it at rtol 1e-6, counting the revolutions given up."""
    from rvmodel import solver

    p = Parameters(steady_tol=1e-6)
    with pytest.raises(solver.NoiseLimited, match="only to the integration noise") as info:
        solver.simulate_at_rtol(p)
    assert isinstance(info.value, solver.ConvergenceError)  # old callers' except still catches it
    assert info.value.noise_limited and info.value.revolutions < p.max_revolutions
    r = rvmodel.simulate(p)
    assert r.summary["accuracy_retries"] == 1 and r.summary["rtol_used"] == pytest.approx(1e-6)
    assert r.summary["rhs_evaluations"] > info.value.rhs_evaluations


def test_a_run_that_closes_is_not_retried(base):
    assert base.summary["accuracy_retries"] == 0 and base.summary["rtol_used"] == Parameters().rtol


@pytest.mark.parametrize("kw", VARIANTS, ids=VARIANT_IDS)
def test_step_extremes_agree_with_the_transducer_rows(runs, kw):
    """The summary's output-torque extremes (every integration step, from the kernel's transducer
    torque) lie on the frame's rows (from the torque components) to within what 1° rows miss."""
    r = runs(**kw)
    f, s = r.frame, r.summary
    swing = f.output_torque_Nm.max() - f.output_torque_Nm.min()
    assert f.output_torque_Nm.max() <= s["peak_output_torque_Nm"] <= f.output_torque_Nm.max() + 0.01 * swing
    assert f.output_torque_Nm.min() - 0.01 * swing <= s["min_output_torque_Nm"] <= f.output_torque_Nm.min()


# --- warm-up and warm starts (issue 8: fewer revolutions to the periodic state) ----------------

WARM_CASES = [dict(), dict(flywheel_inertia_kgm2=0.01), dict(variant="II", inlet_pressure_bar_g=2.0, speed_rpm=120.0),
              dict(slot_clearance_mm=0.02, inlet_pressure_bar_g=2.0, speed_rpm=120.0)]  # fmt: skip
WARM_IDS = ["prototype", "flywheel", "II-2bar-120rpm", "clearance-20um"]


def _distance(a, b):
    """Largest difference of the cycle's figures: extremes and mean on the torque swing, the rest relative."""
    s, t = a.summary, b.summary
    swing = t["peak_output_torque_Nm"] - t["min_output_torque_Nm"]
    on_swing = [abs(s[k] - t[k]) / swing for k in ("peak_output_torque_Nm", "min_output_torque_Nm",
                                                    "mean_output_torque_Nm")]  # fmt: skip
    rel = [abs(s[k] / t[k] - 1) for k in ("indicated_work_J", "mass_per_rev_g", "mean_speed_rpm")]
    return max(on_swing + rel)


@pytest.fixture(scope="module")
def cold_runs(runs):
    """For each warm case: (default run with its warm-up, run without warm-up, tight-steady_tol run)."""
    from rvmodel import solver

    out = {}
    cold = dataclasses.replace(solver.DEFAULT_POLICY, table_start=False)  # the cold start and warm-up (NR-8)
    no_warm_up = dataclasses.replace(cold, warmup_max=0, warmup_max_clearance=0)
    for kw, name in zip(WARM_CASES, WARM_IDS, strict=True):
        plain = rvmodel.simulate(Parameters(**kw), policy=no_warm_up)
        # tight in both: revolutions repeat only to the integration noise (BDF: 1-5 × rtol)
        tight = rvmodel.simulate(Parameters(**kw, rtol=1e-7, steady_tol=1e-6, max_revolutions=80))
        out[name] = (rvmodel.simulate(Parameters(**kw), policy=cold), plain, tight)
    return out


@pytest.mark.parametrize("name", WARM_IDS)
def test_warm_up_reaches_the_periodic_state_of_a_tight_run(cold_runs, name):
    """The cheap warm-up revolutions change where the accurate ones start, not where they end:
    measured 1.3e-5-1.4e-4 from a run at rtol 1e-7 to steady_tol 1e-6 (BDF, the four cases),
    as close as a run without warm-up (1.9e-5-1.0e-4)."""
    warm, plain, tight = cold_runs[name]
    assert warm.summary["warmup_revolutions"] >= 1 and plain.summary["warmup_revolutions"] == 0
    assert _distance(warm, tight) < 3 * warm.params.steady_tol
    assert _distance(plain, tight) < 3 * warm.params.steady_tol
    # and it pays: fewer accurate revolutions and fewer right-hand sides in all
    assert warm.summary["revolutions"] < plain.summary["revolutions"]
    assert warm.summary["rhs_evaluations"] < plain.summary["rhs_evaluations"]


def test_clearance_warm_up_hands_over_from_the_rigid_vane(cold_runs):
    """With a slot clearance the warm-up runs on the rigid vane; the hand-over centres the vane
    in its slot, turns the cylinder and the motor rotor at the rigid kinematics' speeds and
    twists the coupling to carry the rigid revolution's transducer torque at θ = 0."""
    from rvmodel import solver
    from rvmodel.numerics.layout import AUX, PARAM, STATE

    warm, policy = cold_runs["clearance-20um"][0], solver.DEFAULT_POLICY
    assert warm.summary["warmup_revolutions"] == policy.warmup_max_clearance
    s = solver.Setup(warm.params)
    rigid = solver.Setup(warm.params.replace(slot_clearance_mm=0.0))
    run = solver.run_revolution(rigid, solver.initial_state(rigid), rigid.omega_set, rtol=policy.warmup_rtol,
                                method=policy.warmup_method)  # fmt: skip
    y = solver.clearance_start(s, run.y[-1], run)
    assert y[STATE.PHI] == 0.0 and y[STATE.WC] == pytest.approx(s.k0 * y[STATE.W], rel=1e-15)
    assert y[STATE.WM] == y[STATE.W]  # Type-I: the motor turns with the rotor
    assert s.coupled and s.P[PARAM.KT] * y[STATE.PSI] == pytest.approx(run.aux[-1, AUX.LOAD], rel=1e-12)
    np.testing.assert_array_equal(y[: STATE.W + 1], run.y[-1][: STATE.W + 1])  # the gas and the rotor as they are
    # without a rigid revolution (the first warm-up revolution failed): the cold start
    np.testing.assert_array_equal(solver.clearance_start(s, solver.initial_state(rigid), None),
                                  solver.initial_state(s))  # fmt: skip


def test_no_warm_up_at_constant_speed(runs):
    r = runs(load="constant_speed")
    assert r.summary["warmup_revolutions"] == 0 and not r.summary["warm_started"]


@pytest.mark.parametrize("name", WARM_IDS)
def test_warm_start_from_a_nearby_point_gives_the_same_state_sooner(cold_runs, name):
    from rvmodel import solver

    cold = dataclasses.replace(solver.DEFAULT_POLICY, table_start=False)  # the table is preferred (NR-14)
    warm, plain, tight = cold_runs[name]
    p = warm.params
    near = rvmodel.simulate(p.replace(speed_rpm=1.1 * p.speed_rpm, inlet_pressure_bar_g=0.95 * p.inlet_pressure_bar_g))
    r = rvmodel.simulate(p, start=near, policy=cold)
    assert r.summary["warm_started"] and r.summary["warmup_revolutions"] == 0
    assert _distance(r, tight) < 3 * p.steady_tol
    assert r.summary["rhs_evaluations"] < plain.summary["rhs_evaluations"]
    assert r.params == p


def test_a_start_that_is_not_a_result_is_refused():
    with pytest.raises(TypeError, match="start must be an rvmodel.Result"):
        rvmodel.simulate(Parameters(), start="run.csv")


def test_warm_start_from_another_state_layout_is_ignored(runs):
    """A Type-II or clearance result cannot seed a Type-I rigid run: it starts cold, and says so."""
    from rvmodel import solver
    from rvmodel.solver import warm_start

    cold = dataclasses.replace(solver.DEFAULT_POLICY, table_start=False)  # the cold start of before (NR-8)
    base, other = Parameters(), runs(variant="II")
    assert warm_start(other, base) is None
    r = rvmodel.simulate(base, start=other, policy=cold)
    assert not r.summary["warm_started"] and r.summary["warmup_revolutions"] >= 1
    assert _distance(r, runs()) < 3 * base.steady_tol


def test_warm_start_scales_the_speeds_to_the_new_set_speed(runs):
    from rvmodel.numerics.layout import PARAM, STATE
    from rvmodel.solver import warm_start

    old = runs()
    y0, omega_zero = warm_start(old, Parameters(speed_rpm=360.0))
    assert y0[STATE.W] == pytest.approx(old.run.y0[STATE.W] * 1.5, rel=1e-12)
    assert omega_zero == pytest.approx(old.run.P[PARAM.W0] + 120.0 / RPM, rel=1e-12)


def test_warm_start_gives_the_newborn_pocket_this_runs_inlet_gas(runs, monkeypatch):
    """From a 2 bar(g) result, a 3 bar(g) run starts its first revolution with its new pocket at
    3 bar(g) (the hand-over rule), the rest of the state from the 2 bar(g) run."""
    from rvmodel import solver
    from rvmodel.numerics.layout import STATE

    first = []
    real = solver.run_revolution

    def spy(s, y0, *args, **kw):
        first.append(np.array(y0, dtype=float))
        return real(s, y0, *args, **kw)

    old = runs(inlet_pressure_bar_g=2.0)
    monkeypatch.setattr(solver, "run_revolution", spy)
    cold = dataclasses.replace(solver.DEFAULT_POLICY, table_start=False)  # the table is preferred (NR-14)
    rvmodel.simulate(Parameters(), start=old, policy=cold)
    cold = solver.initial_state(solver.Setup(Parameters()))
    for i in (STATE.MS, STATE.TS):
        assert first[0][i] == pytest.approx(cold[i], rel=1e-12)
    assert first[0][STATE.MD] == pytest.approx(old.run.y0[STATE.MD], rel=1e-12)
