"""Both step loops (rvmodel.numerics.bdf, rvmodel.numerics.rosenbrock) on textbook problems
with known answers, built for them by the same factory as for the expander (numerics.problem).

- y' = λy (Dahlquist's test equation, exact solution e^{λt}): the measured order of
  convergence. Rosenbrock methods at a fixed step (steps end at equally spaced ``breaks``;
  a tolerance so loose that every step passes and none is shortened): the error at t = 1
  falls as h^p, p = 2 (ROS2), 4 (Rodas4), 5 (Rodas5P). BDF with its order held at q (the
  settings' ``max_order``): the error falls as N^-q in the number of steps N over a range
  of tolerances (an adaptive method's order: h ∝ tol^(1/(q+1)) and error ∝ tol^(q/(q+1))).
- Robertson's chemical kinetics (Robertson 1966; Hairer & Wanner II, §IV.1), stiff, on
  t ∈ [0, 40], and Van der Pol's oscillator with μ = 1000 (Hairer & Wanner's scaled form,
  ε = 1/μ², t ∈ [0, 2]), against scipy's Radau at rtol 1e-10, computed here: the largest
  error, on each state's scale rtol·(|y| + floor), stays within a bound of the tolerance.

Each test was seen failing with a planted wrong tableau coefficient or error constant (the
report of the change says which).
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rvmodel.numerics import bdf, rosenbrock
from rvmodel.numerics.layout import COUNT, EXTREME, STATUS
from rvmodel.numerics.problem import outputs, plain_problem, settings

DAHLQUIST, ROBERTSON, VAN_DER_POL = 0, 1, 2
LAMBDA = -1.0  # y' = λy
EPS_VDP = 1e-6  # 1/μ², μ = 1000


@numba.njit
def textbook_rhs(t, y, args, a2, a3, a4, dy, aux, w1, w2, lock):
    """dy/dt of the problem args[0] (DAHLQUIST, ROBERTSON, VAN_DER_POL), in the loops' slots
    (problem.plain_problem: a2-a4, w1, w2 unused)."""
    kind = args[0]
    if kind == DAHLQUIST:
        dy[0] = LAMBDA * y[0]
    elif kind == ROBERTSON:
        dy[0] = -0.04 * y[0] + 1e4 * y[1] * y[2]
        dy[1] = 0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] * y[1]
        dy[2] = 3e7 * y[1] * y[1]
    else:
        dy[0] = y[1]
        dy[1] = ((1.0 - y[0] * y[0]) * y[1] - y[0]) / EPS_VDP


TEXTBOOK = plain_problem("textbook", textbook_rhs)
INTEGRATE = rosenbrock.make_integrate(TEXTBOOK, "integrate_textbook")
INTEGRATE_BDF = bdf.make_integrate_bdf(TEXTBOOK, "integrate_bdf_textbook")


def solve(method, kind, y0, t_end, rtol, floor, n_out=1, h_init=1e-6, breaks=(), max_order=bdf.MAX_ORDER):
    """Rows at t = j t_end/n_out and the counts of one run of ``method`` ("bdf" or a tableau)."""
    y0 = np.array(y0, dtype=float)
    n = y0.size
    st = settings(t_end, n_out, rtol, np.array(floor, dtype=float), n, h_init, np.array(breaks, dtype=float), False,
                  np.zeros(1, dtype=np.int64), max_order)  # fmt: skip
    counts = np.zeros(COUNT.N, dtype=np.int64)
    out = outputs(np.empty((n_out + 1, n)), np.empty((n_out + 1, 1)), np.zeros((1, 2)), counts, np.zeros(EXTREME.N),
                  np.zeros((0, 4)))  # fmt: skip
    args = (kind, 0.0)
    if method == "bdf":
        status = INTEGRATE_BDF(y0, st, args, out)
    else:
        status = INTEGRATE(y0, st, args, rosenbrock.method_args(rosenbrock.METHOD_NAMES[method]), out)
    assert status == STATUS.OK
    return out[0], counts


# --- y' = λy: orders of convergence ----------------------------------------------------------
#: method: (its order p, the numbers of fixed steps over t ∈ [0, 1]: asymptotic, above round-off)
ROSENBROCK_ORDERS = {"ros2": (2, (32, 64, 128)), "rodas4": (4, (8, 16, 32)), "rodas5p": (5, (4, 8, 16))}


@pytest.mark.parametrize("method", list(ROSENBROCK_ORDERS))
def test_dahlquist_rosenbrock_order_at_a_fixed_step(method):
    """Halving the step divides the error at t = 1 by 2^p: measured 1.87-1.93 (ROS2), 4.01
    (Rodas4); Rodas5P 5.8-5.9 (more than its 5 on this linear problem: its stability function
    follows e^z further than the method's order conditions ask), so for it p is a lower bound."""
    order, n_steps = ROSENBROCK_ORDERS[method]
    errors = []
    for n in n_steps:
        h = 1.0 / n
        rows, counts = solve(method, DAHLQUIST, [1.0], 1.0, 1e3, [1.0], h_init=h, breaks=np.arange(1, n) * h)
        assert counts[COUNT.STEPS] == n and counts[COUNT.REJECTED] == 0  # really the fixed step
        errors.append(abs(rows[-1, 0] - np.exp(LAMBDA)))
    measured = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    print(f"{method}: errors {errors}, orders {measured}")
    assert np.all(measured > order - 0.2), measured
    if method != "rodas5p":
        assert np.all(measured < order + 0.2), measured


BDF_RTOLS = np.logspace(-4, -10, 7)


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
def test_dahlquist_bdf_order_held_fixed(order):
    """With the order held at q (max_order), the error at t = 10 against the steps taken falls
    as N^-q over the four tightest tolerances (1e-7 … 1e-10; the looser ones spend a good part
    of their steps in the start at order 1). Measured slopes: 1.00, 2.00, 3.04, 4.16, 5.35."""
    t_end = 10.0
    steps, errors = [], []
    for rtol in BDF_RTOLS[: 5 if order == 1 else None]:  # order 1: 1.5 million steps at 1e-10
        rows, counts = solve("bdf", DAHLQUIST, [1.0], t_end, rtol, [1e-12], max_order=order)
        steps.append(counts[COUNT.STEPS])
        errors.append(abs(rows[-1, 0] / np.exp(LAMBDA * t_end) - 1.0))
    slope = -np.polyfit(np.log(steps[-4:]), np.log(errors[-4:]), 1)[0]
    print(f"BDF order {order}: steps {steps}, errors {np.array(errors)}, slope {slope:.2f}")
    assert abs(slope - order) < 0.45, slope


# --- stiff problems against a tight reference -------------------------------------------------
#: The tolerances of the stiff tests: each figure is the mean over them (one tolerance alone can
#: land on a lucky or an unlucky step sequence).
STIFF_RTOLS = (1e-5, 1e-6, 1e-7)


def _reference(kind, y0, t_end, t_eval, atol):
    """scipy's Radau at rtol 1e-10 on the same right-hand side (its plain-Python form)."""

    def f(t, y):
        dy = np.empty(len(y0))
        textbook_rhs.py_func(t, y, (kind, 0.0), 0.0, 0.0, 0.0, dy, None, None, None, None)
        return dy

    return solve_ivp(f, (0.0, t_end), y0, method="Radau", rtol=1e-10, atol=atol, t_eval=t_eval).y.T


def _mean_scaled_error(method, kind, y0, t_end, floor, n_out, ref):
    """Mean over STIFF_RTOLS of the largest error over the rows, each on rtol·(|y| + floor)."""
    figures = []
    for rtol in STIFF_RTOLS:
        rows, counts = solve(method, kind, y0, t_end, rtol, floor, n_out=n_out)
        figures.append(float(np.max(np.abs(rows - ref) / (rtol * (np.abs(ref) + np.asarray(floor))))))
    print(f"{method}: largest error / (rtol scale) {np.round(figures, 3)}, mean {np.mean(figures):.3g}")
    return np.mean(figures), rows


ROBERTSON_Y0, ROBERTSON_FLOOR, ROBERTSON_T = [1.0, 0.0, 0.0], [1e-4, 1e-8, 1e-4], 40.0
#: method: bound on the mean figure, about 1.6 times the measured one (0.96, 3.27, 3.02, 38.7)
ROBERTSON_BOUNDS = {"bdf": 1.6, "rodas4": 5.0, "rodas5p": 5.0, "ros2": 60.0}


@pytest.mark.parametrize("method", list(ROBERTSON_BOUNDS))
def test_robertson_against_radau(method):
    n_out = 40
    ref = _reference(ROBERTSON, ROBERTSON_Y0, ROBERTSON_T, np.linspace(0.0, ROBERTSON_T, n_out + 1), 1e-16)
    figure, rows = _mean_scaled_error(method, ROBERTSON, ROBERTSON_Y0, ROBERTSON_T, ROBERTSON_FLOOR, n_out, ref)
    assert figure < ROBERTSON_BOUNDS[method]
    assert abs(rows[-1].sum() - 1.0) < 1e-12  # the kinetics conserve y1 + y2 + y3 (a linear invariant)


VDP_Y0, VDP_FLOOR, VDP_T = [2.0, -0.66], [1.0, 1.0], 2.0
#: as ROBERTSON_BOUNDS (measured 4.43, 0.095, 0.46, 3.02)
VDP_BOUNDS = {"bdf": 6.5, "rodas4": 0.16, "rodas5p": 0.75, "ros2": 4.5}


@pytest.mark.parametrize("method", list(VDP_BOUNDS))
def test_van_der_pol_stiff_against_radau(method):
    """The end state at t = 2 (after the first relaxation jump) of the scaled form, ε = 1e-6."""
    ref = _reference(VAN_DER_POL, VDP_Y0, VDP_T, [0.0, VDP_T], 1e-12)
    figure, _ = _mean_scaled_error(method, VAN_DER_POL, VDP_Y0, VDP_T, VDP_FLOOR, 1, ref)
    assert figure < VDP_BOUNDS[method]
