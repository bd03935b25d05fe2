"""The start from the shipped table of periodic states (rvmodel.periodic_start, docs/numerics.md NR-14)."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

import rvmodel
from rvmodel import periodic_start as ps
from rvmodel import solver
from rvmodel.parameters import Parameters

CASES = {
    "rigid": dict(),
    "type-II": dict(variant="II"),
    "flywheel": dict(flywheel_inertia_kgm2=0.05),
    "clearance": dict(slot_clearance_mm=0.02, speed_rpm=120.0, inlet_pressure_bar_g=2.0),
    "off-grid": dict(inlet_pressure_bar_g=2.3, speed_rpm=170.0),
}


#: The solver without the table: the run of before (cold start, warm-up, revolutions to repetition).
COLD = dataclasses.replace(solver.DEFAULT_POLICY, table_start=False)


def _cold(p: Parameters):
    """The run of before: cold start, warm-up, revolutions to repetition."""
    return rvmodel.simulate(p, policy=COLD)


def _gap(a, b) -> float:
    """Largest difference of peak torque (on the torque swing), indicated work, mass per
    revolution and mean speed (relative)."""
    s, t = a.summary, b.summary
    swing = t["peak_output_torque_Nm"] - t["min_output_torque_Nm"]
    on_swing = abs(s["peak_output_torque_Nm"] - t["peak_output_torque_Nm"]) / swing
    rel = [abs(s[k] / t[k] - 1.0) for k in ("indicated_work_J", "mass_per_rev_g", "mean_speed_rpm")]
    return max(on_swing, *rel)


@pytest.fixture(scope="module")
def pairs():
    """name -> (table-started run, cold run) at the defaults' tolerances."""
    return {name: (rvmodel.simulate(Parameters(**kw)), _cold(Parameters(**kw))) for name, kw in CASES.items()}


@pytest.mark.parametrize("name", list(CASES))
def test_the_table_start_lands_on_the_periodic_state_of_a_cold_start(pairs, name):
    table, cold = pairs[name]
    assert table.summary["table_started"] and table.summary["warmup_revolutions"] == 0
    assert not cold.summary["table_started"] and cold.summary["warmup_revolutions"] >= 1
    assert _gap(table, cold) < table.params.steady_tol


@pytest.mark.parametrize("name", list(CASES))
def test_the_table_start_costs_fewer_right_hand_sides(pairs, name):
    table, cold = pairs[name]
    assert table.summary["rhs_evaluations"] < cold.summary["rhs_evaluations"]


def test_the_default_point_needs_fewer_accurate_revolutions(pairs):
    """At the defaults the start is near enough for the one-revolution check: one revolution
    (two without it, the stopping rule's least then)."""
    table, cold = pairs["rigid"]
    assert cold.summary["warmup_revolutions"] == 1 and table.summary["warmup_revolutions"] == 0
    assert table.summary["revolutions"] == 1 < cold.summary["revolutions"]
    two = rvmodel.simulate(Parameters(), policy=TWO)
    assert two.summary["revolutions"] == 2


# --- the one-revolution check (solver.SteadyPolicy.one_revolution, docs/numerics.md NR-15) ---------

#: The table start judged by two revolutions at least (the solver before the one-revolution check).
TWO = dataclasses.replace(solver.DEFAULT_POLICY, one_revolution=False)
#: Rigid-vane points on and off the nodes, both variants, flywheels; each with whether the
#: one-revolution check is expected to stop it after one revolution (measured: a large
#: flywheel makes the output-torque extremes follow the speed level strongly, and the check
#: then hands over to the second revolution).
ONE_REVOLUTION_CASES = {
    "defaults": (dict(), True),
    "type-II": (dict(variant="II"), True),
    "120 rpm 2 bar(g)": (dict(speed_rpm=120.0, inlet_pressure_bar_g=2.0), True),
    "off-grid 2.3 bar(g) 170 rpm": (dict(inlet_pressure_bar_g=2.3, speed_rpm=170.0), True),
    "0.5 bar(g) 60 rpm": (dict(inlet_pressure_bar_g=0.5, speed_rpm=60.0), True),
    "flywheel 0.05": (dict(flywheel_inertia_kgm2=0.05), False),
}


def _tight(p: Parameters):
    """Revolutions to repetition from the cold start at tight tolerances: the periodic state."""
    return rvmodel.simulate(p.replace(rtol=1e-7, steady_tol=1e-6, max_revolutions=200), policy=COLD)


@pytest.mark.parametrize("name", list(ONE_REVOLUTION_CASES))
def test_one_revolution_lands_on_the_periodic_state_of_revolutions_to_repetition(name):
    """Where the check stops after one revolution, that revolution is the periodic state to
    within steady_tol: against the table start judged by two revolutions and against tight
    revolutions to repetition from the cold start (peak torque on the swing, indicated work,
    mass per revolution, mean speed). Where it does not stop, the run is the two-revolution
    run, bit for bit."""
    changes, stops = ONE_REVOLUTION_CASES[name]
    p = Parameters(**changes)
    one, two = rvmodel.simulate(p), rvmodel.simulate(p, policy=TWO)
    assert (one.summary["revolutions"] == 1) is stops
    assert one.summary["residual"] < p.steady_tol
    if stops:
        assert one.summary["rhs_evaluations"] < 0.6 * two.summary["rhs_evaluations"]
        assert _gap(one, two) < p.steady_tol
        assert _gap(one, _tight(p)) < p.steady_tol
    else:
        _assert_same_run(one, two)


def _assert_same_run(a, b):
    """The same run: every row and every summary figure but the wall time."""
    np.testing.assert_array_equal(a.run.y, b.run.y)
    assert {k: v for k, v in a.summary.items() if k != "runtime_s"} == {
        k: v for k, v in b.summary.items() if k != "runtime_s"}  # fmt: skip


@pytest.mark.parametrize("steady_tol", [3e-6, 1e-6])
def test_no_one_revolution_check_at_an_rtol_coarse_for_steady_tol(steady_tol):
    """At rtol 1e-5 a steady_tol below 1e-6 / noise_factor is coarse: the revolutions may repeat
    only to the integration noise, which the one-revolution estimate does not hold, so the run
    is the one without the check (and its accuracy retry), summary and rows alike."""
    p = Parameters(steady_tol=steady_tol)
    one, two = rvmodel.simulate(p), rvmodel.simulate(p, policy=TWO)
    assert one.summary["revolutions"] > 1
    _assert_same_run(one, two)


def test_the_check_is_offered_only_to_the_rigid_vane_from_the_table():
    """The one-revolution check's sensitivities reach the controller for a table start of the
    rigid vane only: not with a slot clearance, nor from the cold start."""
    def offered(p, policy=solver.DEFAULT_POLICY):
        return solver._begin(p, None, None, None, policy)[1].sensitivity is not None

    assert offered(Parameters())
    assert not offered(Parameters(slot_clearance_mm=0.02))
    assert not offered(Parameters(), COLD)
    assert not offered(Parameters(), TWO)


def test_the_one_revolution_estimate_bounds_what_a_second_revolution_shows():
    """From starts moved off the periodic state in the speed level (the sensitive columns):
    the one-revolution estimate is at least the change of the marks that a second revolution
    shows, and it grows with the move; a move of 1e-4 is not passed off as periodic."""
    p = Parameters()
    s = solver.Setup(p)
    sens = ps.start_sensitivity(s)
    judge = solver._Periodicity(s, solver.DEFAULT_POLICY, sens)
    y0, omega_zero = ps.table_start(s)
    estimates = []
    for move in (3e-5, 1e-4, 3e-4):
        y = y0.copy()
        y[[solver.STATE.W, solver.STATE.WC, solver.STATE.WM]] *= 1.0 + move
        solver._newborn_pocket(s, y)
        first = solver.run_revolution(s, y, omega_zero * (1.0 + move), 1e-3, 1)
        estimate = judge._moved_state(first)
        y_next, omega_next, _ = solver._advance(s, first, omega_zero * (1.0 + move))
        second = solver.run_revolution(s, y_next, omega_next, first.h_last, 2)
        shown = solver.marks(second).change_of_books(solver.marks(first))
        assert estimate >= shown
        estimates.append(estimate)
    assert estimates[0] < estimates[1] < estimates[2] and estimates[1] > p.steady_tol


def test_without_sensitivities_in_the_table_two_revolutions_judge_as_before():
    """A table without the sensitivities (one made before them), or with a node of the stencil
    missing (NaN), gives no one-revolution check."""
    table = ps.load()
    s = solver.Setup(Parameters())
    assert ps.start_sensitivity(s, {**table, "sensitivity": None}) is None
    assert ps.start_sensitivity(s, table) is not None
    holed = {v: a.copy() for v, a in table["sensitivity"].items()}
    i, j, k = (ps._weights(nodes, x)[0] for nodes, x in zip(table["node_lists"], ps.coordinates(s.params), strict=True))
    holed["I"][i + 1, j + 1, k, 2] = np.nan
    assert ps.start_sensitivity(s, {**table, "sensitivity": holed}) is None
    assert ps.start_sensitivity(solver.Setup(Parameters(slot_clearance_mm=0.02)), table) is not None
    r = rvmodel.simulate(Parameters(slot_clearance_mm=0.02, speed_rpm=120.0, inlet_pressure_bar_g=2.0))
    assert r.summary["revolutions"] >= 2  # a clearance is always judged by its knock pattern's repetition


def test_the_start_is_deterministic():
    """The same parameters give bit-identical results whatever ran before in the process."""
    p = Parameters(inlet_pressure_bar_g=2.3, speed_rpm=170.0)
    first = rvmodel.simulate(p)
    rvmodel.simulate(Parameters(variant="II", speed_rpm=400.0))
    rvmodel.simulate(p.replace(inlet_pressure_bar_g=5.0), start=first)
    again = rvmodel.simulate(p)
    np.testing.assert_array_equal(first.run.y0, again.run.y0)
    np.testing.assert_array_equal(first.run.y, again.run.y)
    assert first.summary["rhs_evaluations"] == again.summary["rhs_evaluations"]


def test_a_nearby_result_seeds_a_run_only_where_the_table_does_not_apply():
    """Where the table applies its start is nearer than a nearby result's: ``start`` is then
    ignored and the result is the table-started one, bit for bit; elsewhere (here a motor
    slope other than the table's) the nearby result seeds the run as before."""
    p = Parameters()
    r = rvmodel.simulate(p, start=rvmodel.simulate(p.replace(speed_rpm=250.0)))
    assert r.summary["table_started"] and not r.summary["warm_started"]
    np.testing.assert_array_equal(r.run.y, rvmodel.simulate(p).run.y)
    q = p.replace(motor_a1=-0.3)
    r = rvmodel.simulate(q, start=rvmodel.simulate(q.replace(speed_rpm=250.0)))
    assert r.summary["warm_started"] and not r.summary["table_started"]


@pytest.mark.parametrize(
    "change",
    [dict(load="constant_speed", speed_rpm=360.0), dict(speed_rpm=2000.0), dict(inlet_pressure_bar_g=12.0),
     dict(flywheel_inertia_kgm2=0.5), dict(inlet_cutoff_deg=90.0), dict(gas="ideal"), dict(motor_a1=-0.3)],
    ids=["constant-speed", "fast", "high-pressure", "big-flywheel", "other-cutoff", "other-gas", "other-motor"],
)  # fmt: skip
def test_no_table_start_where_it_does_not_apply(change):
    try:
        p = Parameters(**change)
    except ValueError:
        pytest.skip(f"not a valid parameter set here: {change}")
    assert ps.table_start(solver.Setup(p)) is None


def test_a_constant_speed_run_starts_as_before():
    """No speed or motor state to settle at constant speed: no table start, no warm-up (NR-8)."""
    r = rvmodel.simulate(Parameters(load="constant_speed", speed_rpm=360.0, inlet_pressure_bar_g=3.0))
    assert not r.summary["table_started"] and r.summary["warmup_revolutions"] == 0


def test_no_table_no_start(tmp_path):
    assert ps.load(str(tmp_path / "none.npz")) is None


def test_a_missing_node_gives_no_start():
    """A stencil holding a point the model could not settle (NaN) gives no start."""
    table = ps.load()
    s = solver.Setup(Parameters())
    values = {v: a.copy() for v, a in table["values"].items()}
    values["I"][...] = np.nan
    assert ps.table_start(s, {**table, "values": values}) is None
    assert ps.table_start(s, table) is not None


def _script():
    path = Path(__file__).resolve().parent.parent / "scripts" / "periodic_table.py"
    spec = importlib.util.spec_from_file_location("periodic_table", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("variant, node", [("I", (5, 7, 0)), ("II", (3, 3, 3))])
def test_the_shipped_table_holds_periodic_states_of_the_current_model(variant, node):
    """Grid points re-solved as scripts/periodic_table.py solves them: a stale table (the model
    changed since it was made) fails here, as it would silently cost revolutions."""
    script = _script()
    table = ps.load()
    change = {a: script.GRID[i][j] for i, (a, j) in enumerate(zip(ps.AXES, node, strict=True))}
    p = Parameters(variant=variant, **change)
    fresh = script.periodic_row(p)
    np.testing.assert_allclose(table["values"][variant][node], fresh, rtol=0, atol=script.CHECK_TOL)
    # the marks' sensitivities, made as the script makes them (from the shipped row)
    sens = script.sensitivity_row(p, table["values"][variant][node])
    np.testing.assert_allclose(table["sensitivity"][variant][node], sens, rtol=0.05, atol=1e-3)
    assert sens.max() > 0.1  # the speed level moves the marks: a bound of zero would be a broken table
    assert table["columns"] == ps.COLUMNS
    assert table["key"] == ps.key(Parameters())


def test_the_interpolation_is_exact_on_the_nodes_and_cubic_between():
    """Cubic Lagrange weights reproduce a cubic; on a node they pick that node."""
    nodes = np.array([0.0, 0.5, 1.5, 2.0, 3.5, 4.0])
    for x in (0.0, 0.7, 1.5, 3.9, 4.0):
        i, w = ps._weights(nodes, x)
        xs = nodes[i : i + len(w)]
        assert w @ (xs**3 - 2 * xs) == pytest.approx(x**3 - 2 * x, abs=1e-12)
    assert ps._weights(nodes, 4.01) is None and ps._weights(nodes, -0.01) is None
