"""The declared layout of the compiled vectors (rvmodel.numerics.layout) and the public run record (res.run)."""

import threading

import numpy as np
import pytest

import rvmodel
from rvmodel import solver
from rvmodel.numerics import layout as L
from rvmodel.solver import RunStopped, Setup


@pytest.mark.parametrize("table", [L.STATE_TABLE, L.PARAM_TABLE, L.AUX_TABLE], ids=["STATE", "PARAM", "AUX"])
def test_every_slot_says_what_it_holds_and_in_which_unit(table):
    for name, unit, meaning in table:
        assert name.isidentifier() and name.isupper(), name
        assert unit.strip() and meaning.strip(), name


def test_a_repeated_slot_name_is_refused():
    # (the indices themselves are consecutive by construction of layout.slots)
    with pytest.raises(ValueError, match="duplicate slot names"):
        L.slots("X", [("A", "m", "a"), ("B", "m", "b"), ("A", "kg", "again")])


def test_pack_needs_every_slot_and_nothing_else():
    values = {row[0]: float(i) for i, row in enumerate(L.PARAM_TABLE)}
    np.testing.assert_array_equal(L.pack(L.PARAM_TABLE, values), np.arange(L.PARAM.N))
    with pytest.raises(KeyError, match="missing"):
        L.pack(L.PARAM_TABLE, {k: v for k, v in values.items() if k != "RR"})
    with pytest.raises(KeyError, match="unknown"):
        L.pack(L.PARAM_TABLE, {**values, "NOT_A_SLOT": 1.0})


def test_setup_packs_the_parameters_by_name():
    p = rvmodel.Parameters(leakage_model="nozzle", variant="II", heat_transfer=False, friction_form="paper",
                           load="constant_speed", inlet_pressure_bar_g=2.0)  # fmt: skip
    P = Setup(p).P
    assert P[L.PARAM.LEAK] == L.LEAK.NOZZLE and P[L.PARAM.VARIANT] == L.VARIANT.II
    assert P[L.PARAM.HT] == L.SWITCH.OFF and P[L.PARAM.FRICTION] == L.FRICTION.PAPER
    assert P[L.PARAM.LOAD] == L.LOAD.CONSTANT_SPEED
    assert P[L.PARAM.PIN] == pytest.approx((rvmodel.P_ATM_BAR + 2.0) * 1e5)
    assert P[L.PARAM.RR] == pytest.approx(p.rotor_radius_mm * 1e-3)
    np.testing.assert_array_equal(
        P[L.PARAM.A1 : L.PARAM.A1 + L.N_MOTOR], [p.motor_a1, p.motor_a2, p.motor_a3, p.motor_a4, p.motor_a5, p.motor_a6]
    )


@pytest.fixture
def base(prototype):
    return prototype


def test_run_record_is_the_last_revolution(base):
    run, s = base.run, base.summary
    np.testing.assert_array_equal(run.y[0], run.y0)
    assert run.y.shape == (361, L.STATE.N) and run.aux.shape == (361, L.AUX.N)
    st, out = run.state(), run.outputs()
    np.testing.assert_allclose(base.frame.suction_temperature_K, st["TS"])
    np.testing.assert_allclose(base.frame.suction_pressure_bar, out["PS"] * 1e-5)
    assert s["indicated_work_J"] == st["W_GAS"][-1]
    # the controller's zero-torque speed of the last revolution, not a mutated setup slot
    assert s["motor_zero_torque_speed_rpm"] == pytest.approx(run.params()["W0"] * 60 / (2 * np.pi))
    s0 = Setup(run.parameters)
    assert s0.P[L.PARAM.W0] == pytest.approx(s0.omega_set)
    assert run.counts["steps"] > 0 and run.counts["rhs"] > run.counts["steps"]
    assert len(run.trace) == run.counts["steps"] + run.counts["rejected"]
    assert (run.trace[:, 2] <= 1.0).sum() == run.counts["steps"]  # accepted steps have error ≤ 1
    assert s["integration_method"] == run.method == solver.DEFAULT_METHOD


def test_old_and_new_integrators_agree(base):
    """ROS2 (the integrator before Rodas4) and the default method give the same operating point to the tolerance."""
    old = rvmodel.simulate(rvmodel.Parameters(), method="ros2").summary
    new = base.summary
    for key in ("indicated_work_J", "peak_output_torque_Nm"):
        assert new[key] == pytest.approx(old[key], rel=2e-4), key
    # the shaft work is ≈ 5 % of the indicated work (what friction and the motor leave): on that scale
    assert new["shaft_work_J"] == pytest.approx(old["shaft_work_J"], abs=2e-4 * new["indicated_work_J"])
    # each within 4e-4 of the LSODA reference (tests/test_reference.py), so within 1e-3 of each other
    assert new["mass_per_rev_g"] == pytest.approx(old["mass_per_rev_g"], rel=1e-3)


def test_stop_flag_stops_the_integration():
    stop = np.zeros(1, dtype=np.int64)
    timer = threading.Timer(0.01, lambda: stop.__setitem__(0, 1))
    timer.start()
    with pytest.raises(RunStopped):
        rvmodel.simulate(rvmodel.Parameters(slot_clearance_mm=0.02, rtol=1e-8), stop=stop)
    timer.cancel()
