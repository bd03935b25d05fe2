"""Vane knocking: the vane–slot clearance as a second degree of freedom (docs/model.md §7)."""

import dataclasses

import numpy as np
import pytest

import rvmodel
from rvmodel import solver
from rvmodel.numerics.layout import AUX, N_MOTOR, PARAM, STATE
from rvmodel.physics import contact, fluid
from rvmodel.physics.geometry import kinematic_ratio, vane_length

BASE = rvmodel.Parameters(inlet_pressure_bar_g=2.0, speed_rpm=120.0)


@pytest.fixture(scope="module")
def runs():
    """Rigid and clearance runs shared by the tests (Type-I and Type-II, 120 and 360 rpm)."""
    out = {}
    for variant in ("I", "II"):
        for speed in (120.0, 360.0):
            for c in (0.0, 0.001, 0.02):
                p = BASE.replace(variant=variant, speed_rpm=speed, slot_clearance_mm=c)
                out[variant, speed, c] = rvmodel.simulate(p)
    return out


@pytest.mark.parametrize("variant", ["I", "II"])
def test_small_clearance_tends_to_rigid(runs, variant):
    rigid = runs[variant, 120.0, 0.0]
    tiny = runs[variant, 120.0, 0.001]
    peak_r = rigid.summary["peak_output_torque_Nm"]
    peak_c = tiny.summary["peak_output_torque_Nm"]
    assert abs(peak_c - peak_r) / abs(peak_r) < 0.02
    # the whole trace, not only the peak, and the cylinder now follows k(θ) through the contact.
    # the transducer torque: with the clearance the motor rotor sits behind the compliant
    # coupling (a degree of freedom of its own), the rigid vane couples it rigidly; the two agree
    assert np.allclose(tiny.frame.output_torque_Nm, rigid.frame.output_torque_Nm, atol=0.02 * abs(peak_r))
    assert np.allclose(tiny.frame.motor_speed_rpm, rigid.frame.motor_speed_rpm, rtol=0.01)
    assert np.allclose(tiny.frame.cylinder_speed_rpm, rigid.frame.cylinder_speed_rpm, rtol=0.01)


def test_zero_clearance_is_the_rigid_model(runs):
    r = runs["I", 120.0, 0.0]
    assert r.summary["knocks_per_rev"] == 0
    assert (r.frame.contact_force_N == 0).all()
    k = kinematic_ratio(np.radians(r.frame.crank_angle_deg.to_numpy()), 0.029, 0.035)
    assert np.allclose(r.frame.cylinder_speed_rpm / r.frame.rotor_speed_rpm, k, rtol=1e-12)


@pytest.mark.parametrize("variant", ["I", "II"])
def test_knocks_at_20um_and_120rpm(runs, variant):
    r = runs[variant, 120.0, 0.02]
    s = r.summary
    assert s["knocks_per_rev"] > 0
    assert s["max_contact_force_N"] > 0 and s["max_impact_speed_m_s"] > contact.KNOCK_SPEED_MIN
    assert len(s["knock_angles_deg"]) == s["knocks_per_rev"]
    assert all(0.0 <= a <= 360.0 for a in s["knock_angles_deg"])
    assert s["periodic"] is True
    # speeds really are two degrees of freedom now: the ratio departs from k(θ) somewhere
    k = r.frame.kinematic_ratio
    assert np.max(np.abs(r.frame.cylinder_speed_rpm / r.frame.rotor_speed_rpm - k)) > 1e-4


def test_contact_force_sign_and_gap(runs):
    for key in [("I", 120.0, 0.02), ("II", 360.0, 0.02)]:
        f = runs[key].frame
        c_um = 0.5 * key[2] * 1e3
        s = f.vane_slot_offset_um.to_numpy()
        force = f.contact_force_N.to_numpy()
        inside = np.abs(s) <= c_um
        assert (force[inside] == 0).all()
        # signed by the wall: the force has the sign of the offset (never pulls)
        assert (force * np.sign(s) >= 0).all()


def test_contact_force_law():
    rng = np.random.default_rng(1)
    c = 1e-5
    for _ in range(2000):
        s, sd = rng.normal(0, 2e-5), rng.normal(0, 0.05)
        f = contact.contact_force(s, sd, c, 1e8, 100.0)
        assert f >= 0.0
        if abs(s) <= c:
            assert f == 0.0
    # elastic limit and restitution mapping
    assert contact.damping_ratio(1.0) == 0.0
    z = contact.damping_ratio(0.7)
    assert np.isclose(np.exp(-z * np.pi / np.sqrt(1 - z * z)), 0.7)


@pytest.mark.parametrize("variant", ["I", "II"])
def test_torque_components_close_with_clearance(runs, variant):
    f = runs[variant, 120.0, 0.02].frame
    closed = f.gas_torque_Nm - f.friction_torque_Nm - f.rotor_inertia_torque_Nm - f.cylinder_inertia_torque_Nm
    assert np.allclose(closed, f.output_torque_Nm, atol=1e-9)


def _mechanical_energy(s, y, aux):
    """Kinetic + contact + gas internal energy (J) along a revolution's output rows; the kinetic
    energy with the equation-of-motion inertias (the motor rotor J_m on the shaft member), the
    gas energy less the work the slot's back space (at p_back) does on the vane, p_back t l R_rc."""
    tab = s.tab
    theta = np.linspace(0, 2 * np.pi, y.shape[0])
    ke = 0.5 * s.P[PARAM.IR] * y[:, STATE.W] ** 2 + 0.5 * s.P[PARAM.IC] * y[:, STATE.WC] ** 2
    # the motor rotor behind the coupling spring (with a clearance and J_m > 0)
    ke = ke + 0.5 * s.P[PARAM.JM] * y[:, STATE.WM] ** 2 * s.coupled
    coupling_pe = 0.5 * s.P[PARAM.KT] * y[:, STATE.PSI] ** 2
    lever = np.sqrt(s.r_c**2 - ((s.r_c - s.r_r) * np.sin(theta)) ** 2)
    delta = np.maximum(np.abs(lever * y[:, STATE.PHI]) - s.P[PARAM.CLEAR], 0.0)
    pe = 0.5 * s.P[PARAM.KC] * delta**2 + coupling_pe
    u = np.array(
        [
            m_s * fluid.state(tab, m_s / v_s, t_s)[fluid.IU] + m_d * fluid.state(tab, m_d / v_d, t_d)[fluid.IU]
            for m_s, t_s, m_d, t_d, v_s, v_d in zip(
                y[:, STATE.MS],
                y[:, STATE.TS],
                y[:, STATE.MD],
                y[:, STATE.TD],
                aux[:, AUX.VS],
                aux[:, AUX.VD],
                strict=True,
            )
        ]
    )
    u = u - s.P[PARAM.PBACK] * s.P[PARAM.TV] * s.P[PARAM.L] * vane_length(theta, s.r_r, s.r_c)
    return ke, pe, u


@pytest.mark.parametrize("variant", ["I", "II"])
def test_energy_conserved_without_losses(variant):
    """No gas flow, no friction, no load, elastic contact: rotor + cylinder + contact (+ the sealed,
    adiabatic gas, whose pressure work is exchanged with the rotor) keep their energy."""
    p = rvmodel.Parameters(
        variant=variant, speed_rpm=240.0, slot_clearance_mm=0.02, contact_restitution=1.0,
        gas="ideal", heat_transfer=False, leakage_model="none", friction_xi=0.0, friction_zeta_Nms=0.0,
        chamber_length_mm=1.0, dead_volume_cm3=10.0, outlet_pressure_bar=0.1, inlet_pressure_bar_g=0.01,
        rtol=1e-7, coupling_damping_ratio=0.0,
    )  # fmt: skip
    s = solver.Setup(p)
    assert s.coupled  # the motor rotor behind the elastic coupling takes part in the energy
    s.P[PARAM.AIN] = 0.0  # sealed chambers
    s.P[PARAM.AD] = 0.0
    s.P[PARAM.A1 : PARAM.A1 + N_MOTOR] = 0.0  # no load
    y0 = solver.initial_state(s)
    y0[STATE.WC] = y0[STATE.W] * kinematic_ratio(0.0, s.r_r, s.r_c)
    y0[STATE.WM] = y0[STATE.WC] if variant == "II" else y0[STATE.W]
    rev = solver.run_revolution(s, y0)
    ke, pe, u = _mechanical_energy(s, rev.y, rev.aux)
    total = ke + pe + u
    drift = np.max(np.abs(total - total[0]))
    assert drift < 0.005 * ke[0]  # the criterion: 0.5 % of the mechanical energy
    assert rev.n_events > 0  # the test exercised impacts (the cylinder must follow k(θ))
    # stronger: 0.5 % of the energy the contact moved in and out of the cylinder (a 2 % error
    # in the lever ratio Q_r/Q_c fails this, not the criterion above)
    exchanged = np.ptp(0.5 * s.i_cyl * rev.y[:, STATE.WC] ** 2)
    assert drift < 0.005 * exchanged


def test_knocking_effect_versus_speed(runs):
    """The paper (§4.4) observes that knocking distorts the torque peak most at low speed.

    What this model finds with a 20 µm clearance at the calibrated defaults (transducer torque,
    peaks over every integration step; the motor rotor behind the compliant coupling): the
    peak rises by ≈ 2 % (2 bar g) and ≈ 0.5 % (3 bar g) at 120 rpm but by ≈ 17 % and ≈ 13.5 % at
    360 rpm — the other way round from the paper: the impacts grow with speed (largest contact
    force ≈ 13-15 N at 120 rpm, ≈ 20 N at 360 rpm) and ring in the drive train. This test pins
    the finding so that a change to it is seen.
    """

    def effect(speed, bar):
        p = BASE.replace(speed_rpm=speed, inlet_pressure_bar_g=bar)
        rigid = rvmodel.simulate(p).summary["peak_output_torque_Nm"]
        clear = rvmodel.simulate(p.replace(slot_clearance_mm=0.02)).summary["peak_output_torque_Nm"]
        return (clear - rigid) / rigid

    e2 = {n: effect(n, 2.0) for n in (120.0, 360.0)}
    e3 = {n: effect(n, 3.0) for n in (120.0, 360.0)}
    assert all(0.0 <= e < 0.25 for e in (*e2.values(), *e3.values()))
    assert e2[120.0] < 0.05 and e3[120.0] < 0.05  # small at low speed
    assert e2[360.0] > 2 * e2[120.0] and e3[360.0] > 2 * e3[120.0]  # grows with speed: unlike the paper
    f120 = runs["I", 120.0, 0.02].summary["max_contact_force_N"]
    f360 = runs["I", 360.0, 0.02].summary["max_contact_force_N"]
    assert 0.2 < f120 / f360 < 5.0  # the impacts are of similar strength at both speeds


def test_constant_speed_drive_with_clearance():
    r = rvmodel.simulate(BASE.replace(load="constant_speed", slot_clearance_mm=0.02))
    assert np.allclose(r.frame.rotor_speed_rpm, 120.0, rtol=1e-9)
    assert r.summary["periodic"] and r.summary["knocks_per_rev"] > 0
    r2 = rvmodel.simulate(BASE.replace(load="constant_speed", slot_clearance_mm=0.02, variant="II"))
    assert np.allclose(r2.frame.cylinder_speed_rpm, 120.0, rtol=1e-9)
    assert r2.summary["periodic"] and r2.summary["knocks_per_rev"] > 0
    # the frame's 1° rows under-sample the knocks: the summary's peak covers every step
    assert r2.summary["peak_output_torque_Nm"] >= r2.frame.output_torque_Nm.max()


def test_not_repeating_knocking_is_reported_not_hidden():
    """A clearance run whose knock pattern has not settled within max_revolutions, while its
    books have, says so (periodic False and the spread of the peak) instead of raising or
    passing one revolution off as the answer; one whose books have not settled raises."""
    with pytest.raises(rvmodel.ConvergenceError) as info:  # books far from settled: an error
        rvmodel.simulate(BASE.replace(slot_clearance_mm=0.02, max_revolutions=2, steady_tol=1e-9))
    assert np.isfinite(info.value.residual)
    # the reporting path, forced: stop after 2 revolutions and accept any books
    accept_any_books = dataclasses.replace(solver.DEFAULT_POLICY, not_periodic_books_factor=1e12)
    p = BASE.replace(slot_clearance_mm=0.02, max_revolutions=2, steady_tol=1e-9)
    r = rvmodel.simulate(p, policy=accept_any_books)
    assert r.summary["periodic"] is False
    assert r.summary["revolutions"] == 2
    assert r.summary["peak_output_torque_spread_Nm"] > 0
    assert np.isfinite(r.summary["residual"]) and r.summary["residual"] > 1e-9
    # the rigid model under the same settings raises with its residual (issue: no silent answer)
    with pytest.raises(rvmodel.ConvergenceError):
        rvmodel.simulate(BASE.replace(max_revolutions=2, steady_tol=1e-9))


@pytest.mark.parametrize("variant", ["I", "II"])
def test_clearance_with_flywheel(variant):
    p = BASE.replace(variant=variant, slot_clearance_mm=0.02, flywheel_inertia_kgm2=5e-3)
    r = rvmodel.simulate(p)
    rigid = rvmodel.simulate(p.replace(slot_clearance_mm=0.0))
    assert r.summary["periodic"] and r.summary["knocks_per_rev"] > 0
    assert abs(r.summary["mean_speed_rpm"] - 120.0) < 0.1
    # knocking changes the books only by the contact's own losses: shaft work within 2 %
    assert r.summary["shaft_work_J"] == pytest.approx(rigid.summary["shaft_work_J"], rel=0.02)
    assert abs(r.summary["mass_balance_error"]) < 1e-3 and abs(r.summary["energy_balance_error"]) < 5e-3


@pytest.mark.parametrize("variant", ["I", "II"])
def test_transducer_torque_is_motor_torque_plus_motor_inertia_behind_the_coupling(runs, variant):
    """With a clearance the motor rotor is its own degree of freedom behind the coupling:
    transducer torque = J_m dω_m/dt − M_m(ω_m) (ω̇_m from the motor-speed column, central
    differences), and the motor rotor turns with the shaft on the average."""
    r = runs[variant, 120.0, 0.02]
    f, p = r.frame, r.params
    t = f.time_s.to_numpy()
    alpha_m = np.gradient(f.motor_speed_rpm.to_numpy() * 2 * np.pi / 60, t)
    expected = f.motor_torque_Nm.to_numpy() + p.motor_inertia_kgm2 * alpha_m
    inner = slice(3, -3)
    scale = f.output_torque_Nm.abs().max()
    err = np.abs(f.output_torque_Nm.to_numpy() - expected)[inner]
    assert np.quantile(err, 0.9) < 0.03 * scale  # differences of 1° rows resolve the ≈ 290 Hz mode roughly
    shaft = f.cylinder_speed_rpm if variant == "II" else f.rotor_speed_rpm
    assert f.motor_speed_rpm.mean() == pytest.approx(shaft.mean(), rel=1e-3)


# --- the lubricated slot's losses (issue 22): Hunt–Crossley term and squeeze film ---------------
def _free_vane(v0, mass, c, stiffness, damping, alpha=0.0, squeeze=0.0, film_min=1e-6, impacts=2, dt=2e-8):
    """A free vane of ``mass`` (kg) between two walls ±c (m), thrown at ``v0`` (m/s): RK4 in time
    with the model's force laws (physics.contact). Returns the speeds after each impact (as it
    leaves a wall), the energy lost (J) and the losses the two books integrate (J)."""

    def accel(s, v):
        f = contact.contact_force(s, v, c, stiffness, damping, alpha)
        normal = (1.0 if s >= 0.0 else -1.0) * f + contact.squeeze_damping(s, v, c, squeeze, film_min) * v
        loss_c = contact.contact_loss_power(s, v, c, stiffness, f)
        loss_s = contact.squeeze_damping(s, v, c, squeeze, film_min) * v * v
        return -normal / mass, loss_c, loss_s

    def deriv(x):
        a, lc, ls = accel(x[0], x[1])
        return np.array([x[1], a, lc, ls])

    x = np.array([0.0, v0, 0.0, 0.0])
    out, in_contact = [], False
    for _ in range(200_000):
        k1 = deriv(x)
        k2 = deriv(x + 0.5 * dt * k1)
        k3 = deriv(x + 0.5 * dt * k2)
        k4 = deriv(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        touching = abs(x[0]) > c
        if in_contact and not touching:
            out.append(abs(x[1]))
            if len(out) == impacts:
                break
        in_contact = touching
    spring = 0.5 * stiffness * max(abs(x[0]) - c, 0.0) ** 2
    lost = 0.5 * mass * (v0**2 - x[1] ** 2) - spring
    return np.array(out), lost, x[2], x[3]


def test_free_vane_loses_per_impact_what_its_restitution_says():
    """Kelvin–Voigt: each impact returns e times the speed (the contact never pulls: where the
    dashpot would, the vane leaves a little early, at the clipped law's e' = 0.718 for e = 0.7);
    Hunt–Crossley: 1 − e² = (4/3) α v, the loss growing with the impact speed; and the energy
    the vane loses is what the impact book integrates."""
    m, k, c = 1.0, 5e7, 10e-6
    e = 0.7
    damping = 2.0 * contact.damping_ratio(e) * np.sqrt(k * m)
    v, lost, book, film = _free_vane(0.05, m, c, k, damping)
    e_clipped = contact.clipped_restitution(e)
    assert e < e_clipped < e + 0.03
    assert v[0] / 0.05 == pytest.approx(e_clipped, rel=2e-3) and v[1] / v[0] == pytest.approx(e_clipped, rel=2e-3)
    assert book == pytest.approx(lost, rel=1e-6) and film == 0.0
    for v0 in (0.05, 0.2):  # pure Hunt–Crossley (no dashpot): the faster impact loses more
        alpha = 0.3
        v, lost, book, _ = _free_vane(v0, m, c, k, 0.0, alpha=alpha, impacts=1)
        assert v[0] / v0 == pytest.approx(contact.hunt_crossley_restitution(alpha, v0), abs=3e-3)
        assert book == pytest.approx(lost, rel=1e-5)
    assert contact.hunt_crossley_restitution(0.3, 0.2) < contact.hunt_crossley_restitution(0.3, 0.05) < 1.0


def test_squeeze_film_slows_the_vane_bounded_and_booked():
    """The closing film takes energy before and in contact, its force stays finite as the gap
    closes (h ≥ h_min), and the squeeze book holds exactly that loss."""
    m, k, c = 1.0, 5e7, 10e-6
    sq = contact.squeeze_coefficient(0.03, 1e-3, 10e-3)
    assert sq == pytest.approx(0.03 * 10e-3 * 1e-9)
    assert contact.squeeze_damping(20e-6, 1.0, c, sq, 1e-6) == pytest.approx(sq / 1e-18)  # in contact: h = h_min
    assert contact.squeeze_damping(0.0, 1.0, c, sq, 1e-6) == pytest.approx(sq / 11e-6**3)
    assert contact.squeeze_damping(5e-6, -1.0, c, sq, 1e-6) == pytest.approx(sq / 16e-6**3)  # the film behind
    assert contact.squeeze_damping(5e-6, 1.0, c, 0.0, 1e-6) == 0.0  # dry slot
    # a thin film (μ L b³ = 1e-13 N s m², h_min = 3 µm) that lets the vane reach the wall
    v, lost, book, film = _free_vane(0.05, m, c, k, 0.0, squeeze=1e-13, film_min=3e-6, impacts=1)
    assert book == 0.0 and film == pytest.approx(lost, rel=1e-6)
    assert 0.3 * 0.05 < v[0] < 0.9 * 0.05  # elastic contact, yet the film took energy


def test_zero_losses_are_the_clearance_model_exactly():
    """α = 0 and a dry slot give the Kelvin–Voigt force to the last bit; a vanishing film and α
    change the run by nothing measurable; the contact law's loss is booked (> 0) with e < 1."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        s, sd = rng.normal(0, 2e-5), rng.normal(0, 0.05)
        f = contact.contact_force(s, sd, 1e-5, 1e8, 100.0, 0.0)
        delta, dd = abs(s) - 1e-5, (sd if s >= 0 else -sd)
        assert f == (max(1e8 * delta + 100.0 * dd, 0.0) if delta > 0 else 0.0)
    p = BASE.replace(slot_clearance_mm=0.02)
    today = rvmodel.simulate(p).summary
    tiny = rvmodel.simulate(p.replace(squeeze_viscosity_Pa_s=1e-12, contact_hc_damping_s_m=1e-9)).summary
    assert tiny["peak_output_torque_Nm"] == pytest.approx(today["peak_output_torque_Nm"], rel=1e-4)
    assert tiny["knocks_per_rev"] == today["knocks_per_rev"]
    assert today["squeeze_loss_J"] == 0.0 and today["impact_loss_J"] > 0.0


def _sealed_revolution(**losses):
    """One revolution of the sealed, frictionless, unloaded machine of
    test_energy_conserved_without_losses (elastic contact unless ``losses`` say otherwise):
    its mechanical + gas energy (J) along the rows, and the run."""
    p = rvmodel.Parameters(
        speed_rpm=240.0, slot_clearance_mm=0.02, contact_restitution=1.0,
        gas="ideal", heat_transfer=False, leakage_model="none", friction_xi=0.0, friction_zeta_Nms=0.0,
        chamber_length_mm=1.0, dead_volume_cm3=10.0, outlet_pressure_bar=0.1, inlet_pressure_bar_g=0.01,
        rtol=1e-7, coupling_damping_ratio=0.0,
    ).replace(**losses)  # fmt: skip
    s = solver.Setup(p)
    s.P[PARAM.AIN] = 0.0
    s.P[PARAM.AD] = 0.0
    s.P[PARAM.A1 : PARAM.A1 + N_MOTOR] = 0.0
    rev = solver.run_revolution(s, solver._initial_state(s))
    return sum(_mechanical_energy(s, rev.y, rev.aux)), rev


@pytest.mark.parametrize(
    "losses",
    [
        dict(contact_restitution=0.6, contact_hc_damping_s_m=0.3),
        dict(squeeze_viscosity_Pa_s=0.01, squeeze_flank_depth_mm=1.0),
    ],
    ids=["contact", "squeeze"],
)
def test_energy_books_close_with_the_losses(losses):
    """Rotor, cylinder, contact and gas lose what the impact and squeeze books hold: with the
    books the energy drifts no more than the elastic, lossless run's (integration error), and
    the loss is many times that drift."""
    elastic, _ = _sealed_revolution()
    drift_elastic = np.max(np.abs(elastic - elastic[0]))
    energy, rev = _sealed_revolution(**losses)
    booked = rev.y[:, STATE.W_IMPACT] + rev.y[:, STATE.W_SQUEEZE]
    total = energy + booked
    assert booked[-1] > 20 * drift_elastic  # a loss well above the integration error
    assert np.max(np.abs(total - total[0])) < 1.5 * drift_elastic + 0.01 * booked[-1]
    assert np.max(np.abs(energy - energy[0])) > 0.9 * booked[-1]  # without the books it would not close
    assert (np.diff(booked) >= -1e-6 * booked[-1]).all()  # losses only (to the interpolation of the rows)


def test_a_thick_squeeze_film_holds_the_vane_at_every_speed():
    """VG 32 over 5 mm (μ L b³ ≈ 3.5e-11 N s m²): no knock at 120 or 360 rpm, and at 360 rpm the
    peak is that of a vane without play behind the same compliant coupling (a 1 µm clearance):
    what stays of the dry model's rise is the drive train's, not the vane's (docs/validation.md)."""
    film = dict(slot_clearance_mm=0.02, squeeze_viscosity_Pa_s=0.028, squeeze_flank_depth_mm=5.0)
    for speed in (120.0, 360.0):
        s = rvmodel.simulate(BASE.replace(speed_rpm=speed, **film)).summary
        assert s["knocks_per_rev"] == 0 and s["squeeze_loss_J"] > 0.0 and s["impact_loss_J"] < 1e-9
    p = BASE.replace(speed_rpm=360.0, inlet_pressure_bar_g=3.0)
    held = rvmodel.simulate(p.replace(**film)).summary["peak_output_torque_Nm"]
    tight = rvmodel.simulate(p.replace(slot_clearance_mm=0.001)).summary["peak_output_torque_Nm"]
    dry = rvmodel.simulate(p.replace(slot_clearance_mm=0.02)).summary["peak_output_torque_Nm"]
    assert held == pytest.approx(tight, rel=5e-3) and dry > 1.05 * held
