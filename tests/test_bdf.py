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


# --- the expander's numbers stay as they were before the loops took a problem ---------------
#: (changes of Parameters, warm-up revolutions, revolutions, right-hand sides, steps) per point,
#: as main gave them at 3ad008d, before the step loops were built per problem (issue 20): the
#: loops' pieces and records must not change a single floating-point operation of the expander's
PINNED = {
    "default": ({}, 1, 3, 15057, 2125),
    "type2": ({"variant": "II"}, 1, 3, 15367, 2189),
    "flywheel": ({"flywheel_inertia_kgm2": 0.05}, 1, 14, 64574, 9399),
    "clearance_20um": ({"slot_clearance_mm": 0.02, "speed_rpm": 120, "inlet_pressure_bar_g": 2.0}, 2, 3, 42811, 6935),
    "constant_speed": ({"load": "constant_speed", "speed_rpm": 360, "inlet_pressure_bar_g": 3.0}, 0, 2, 7898, 1133),
}


@pytest.mark.parametrize("case", list(PINNED))
def test_right_hand_sides_steps_and_revolutions_per_point_are_pinned(case):
    import dataclasses

    from rvmodel.solver import DEFAULT_POLICY

    changes, warm, revs, n_rhs, steps = PINNED[case]
    # from the cold start and warm-up, as at 3ad008d (the table start, since, is pinned in test_solver)
    cold = dataclasses.replace(DEFAULT_POLICY, table_start=False)
    s = rvmodel.simulate(rvmodel.Parameters(**changes), policy=cold).summary
    got = (s["warmup_revolutions"], s["revolutions"], s["rhs_evaluations"], s["steps"])
    assert got == (warm, revs, n_rhs, steps)


_TWICE = """
import json
from numba.core import event
seen = []
class L(event.Listener):
    def on_start(self, ev):
        seen.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev): pass
event.register("numba:compile", L())
import dataclasses
import rvmodel
from rvmodel.numerics import bdf, rosenbrock
from rvmodel.solver import DEFAULT_POLICY
# the cold start: its warm-up runs the Rosenbrock loop, the accurate revolutions the BDF one
cold = dataclasses.replace(DEFAULT_POLICY, table_start=False)
r = rvmodel.simulate(rvmodel.Parameters(), method="{method}", policy=cold)
print(json.dumps({{"compiled": seen, "rhs": r.summary["rhs_evaluations"],
                  "bdf_hits": sum(bdf.integrate_bdf.stats.cache_hits.values()),
                  "rb_hits": sum(rosenbrock.integrate.stats.cache_hits.values())}}))
"""


@pytest.mark.slow
def test_the_loops_built_for_the_expander_load_from_the_disk_cache_in_a_new_process():
    """numerics.problem.build: a second process with the same cache compiles neither loop
    (a loop that took its problem as an argument, or closed over it, would be compiled again
    in every process; so would one whose argument types name rvmodel's own classes).

    On the suite's own cache: the first process fills what is missing (or compiles nothing
    when the suite has filled it already), the second must compile nothing at all."""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ)
    runs = []
    for _ in range(2):
        proc = subprocess.run([sys.executable, "-c", _TWICE.format(method="bdf")], env=env, capture_output=True,
                              text=True, timeout=900)  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert "damaged" not in proc.stderr
        runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert runs[1]["compiled"] == [] and runs[1]["bdf_hits"] == 1 and runs[1]["rb_hits"] == 1
    assert runs[0]["rhs"] == runs[1]["rhs"]
