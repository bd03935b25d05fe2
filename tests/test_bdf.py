"""The variable-order BDF integrator (rvmodel.numerics.bdf): its pieces, and against the LSODA reference."""

import math

import numpy as np
import pytest
from _reference import reference_revolution

import rvmodel
from rvmodel.numerics import bdf
from rvmodel.numerics import layout as L
from rvmodel.solver import Setup, run_revolution


def test_coefficients_are_the_bdf_formulas():
    """l₀ of BDF1-5 is 1, 2/3, 6/11, 12/25, 60/137, l₁ = 1, and l_q q! = l₀ (Nordsieck form)."""
    np.testing.assert_allclose(bdf.EL[1:, 0], [1.0, 2 / 3, 6 / 11, 12 / 25, 60 / 137], rtol=1e-14)
    for q in range(1, bdf.MAX_ORDER + 1):
        assert bdf.EL[q, 1] == 1.0
        assert bdf.EL[q, q] * math.factorial(q) == pytest.approx(bdf.EL[q, 0], rel=1e-14)
        assert not bdf.EL[q, q + 1 :].any()


def _nordsieck(coeffs, t, h, q):
    """Nordsieck array z_j = h^j p^(j)(t)/j! of the polynomial Σ c_k t^k (lowest first)."""
    p = np.polynomial.Polynomial(coeffs)
    return np.array([[h**j * p.deriv(j)(t) / math.factorial(j)] for j in range(q + 1)])


@pytest.mark.parametrize("q", [1, 3, 5])
def test_predict_rescale_and_interpolate_are_exact_for_polynomials(q):
    coeffs = np.arange(1.0, q + 2.0)  # degree q
    z = _nordsieck(coeffs, 0.3, 0.1, q)
    bdf._predict(z, q, 1)
    np.testing.assert_allclose(z, _nordsieck(coeffs, 0.4, 0.1, q), rtol=1e-12)
    bdf._rescale(z, q, 0.5, 1)
    np.testing.assert_allclose(z, _nordsieck(coeffs, 0.4, 0.05, q), rtol=1e-12)
    out = np.empty(1)
    bdf._nordsieck_state(-0.6, z, q, out)  # 0.6 of the step back: t = 0.4 − 0.03
    assert out[0] == pytest.approx(np.polynomial.Polynomial(coeffs)(0.37), rel=1e-12)


CASES = {
    "prototype": dict(),
    "type2_2bar": dict(variant="II", inlet_pressure_bar_g=2.0, speed_rpm=120.0),
    "ideal_clean": dict(gas="ideal", heat_transfer=False, leakage_model="none", load="constant_speed"),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_bdf_revolution_against_lsoda(case):
    """From the periodic start state, one BDF revolution meets the bounds Rodas4 meets
    (tests/test_reference.py); measured 3e-6-1.4e-5 p_in, 5e-6-2e-5 and 1e-5-5e-5."""
    run = rvmodel.simulate(rvmodel.Parameters(**CASES[case]), method="rodas4").run
    s, y0, P = Setup(run.parameters), run.y0, run.P
    r = run_revolution(s, y0, P[L.PARAM.W0], method="bdf")
    _, Y, AUX, _ = reference_revolution(s, y0, P, method="LSODA", rtol=1e-8, scale=np.abs(r.y).max(axis=0))
    p_in = P[L.PARAM.PIN]
    rms = max(np.sqrt(np.mean((AUX[:, x] - r.aux[:, x]) ** 2)) / p_in for x in (L.AUX.PS, L.AUX.PD))
    assert rms < 1.5e-4
    assert abs(r.y[-1, L.STATE.W_GAS] / Y[-1, L.STATE.W_GAS] - 1) < 6e-5
    m = r.y[-1, L.STATE.M_IN] + y0[L.STATE.MS]
    assert abs(m / (Y[-1, L.STATE.M_IN] + y0[L.STATE.MS]) - 1) < 4e-4
    # the mass books close to round-off: the integrals take the Newton iteration's linear update
    mass_in = r.y[-1, L.STATE.M_IN] - r.y[-1, L.STATE.M_LEAK] - (r.y[-1, L.STATE.MS] - y0[L.STATE.MS])
    assert abs(mass_in) < 1e-10 * r.y[-1, L.STATE.M_IN]
    assert r.counts["rhs"] < run.counts["rhs"]  # fewer right-hand sides than Rodas4's revolution


def test_bdf_operating_point_agrees_with_rodas4():
    p = rvmodel.Parameters()
    a, b = rvmodel.simulate(p, method="rodas4"), rvmodel.simulate(p, method="bdf")
    assert b.summary["integration_method"] == "bdf"
    for k in ("peak_output_torque_Nm", "indicated_work_J", "mass_per_rev_g", "mean_speed_rpm"):
        assert b.summary[k] == pytest.approx(a.summary[k], rel=3 * p.steady_tol), k
    assert b.summary["rhs_evaluations"] < 0.8 * a.summary["rhs_evaluations"]


def test_bdf_with_a_slot_clearance_knocks_as_rodas4():
    p = rvmodel.Parameters(slot_clearance_mm=0.02, speed_rpm=120.0, inlet_pressure_bar_g=2.0)
    a, b = rvmodel.simulate(p, method="rodas4"), rvmodel.simulate(p, method="bdf")
    assert b.summary["knocks_per_rev"] == a.summary["knocks_per_rev"]
    assert b.summary["max_contact_force_N"] == pytest.approx(a.summary["max_contact_force_N"], rel=0.05)


@pytest.mark.parametrize("name", ["euler", "", "BDF"])
def test_an_unknown_method_is_refused_before_anything_runs(name, monkeypatch):
    from rvmodel import solver

    ran = []
    monkeypatch.setattr(solver, "_warm_up", lambda *a: ran.append(1))
    with pytest.raises(ValueError, match=f"unknown integration method '{name}'"):
        rvmodel.simulate(rvmodel.Parameters(), method=name)
    assert not ran
