"""The integrators' error control (rvmodel.numerics.bdf and .rosenbrock) on a problem with a known solution.

The ideal gas in the closed pocket (inlet shut at 163°, adiabatic, leak-free, constant speed)
expands isentropically until the discharge opens: T V^(κ−1) and p V^κ stay at their value
at the cut-off, exactly. Their drift over 164°-355° of one revolution is the global error of
the integration there, and it follows the tolerance the step control works to.

The accuracy tests average over four tolerances (2.5e-6 … 2e-5; one tolerance alone can land
on a lucky or an unlucky step sequence), each figure divided by its rtol:

- the closed pocket's drift. Rodas4: 1.7e-4; with its error estimate halved 5.4e-4 (seen);
  the bound 3e-4 lies a factor 1.8 from each. BDF: 4.0, bound 5.5; with its error estimate
  halved 9.3 (seen), but only 4.9 when the periodic start comes from a less accurate Rodas4
  run, so the figure is not a steady one for BDF;
- for BDF, the suction pressure over the whole revolution against a reference accurate far
  below the tolerances (Rodas4 at rtol 1e-10, which keeps the pocket isentropic to 1e-9):
  the largest error over p_max, 2.1-3.0 per rtol (mean 2.4); with the error estimate halved
  3.0-8.2 (mean 5.9, seen; 6.6 with a less accurate start). The bound 4 lies a factor
  1.5-1.7 from each.
"""

from __future__ import annotations

import numpy as np
import pytest

import rvmodel
from rvmodel.numerics import layout as L
from rvmodel.physics import fluid
from rvmodel.solver import Setup, run_revolution

CLOSED = dict(gas="ideal", heat_transfer=False, leakage_model="none", load="constant_speed", inlet_cutoff_deg=163.0)
RTOLS = (2.5e-6, 5e-6, 1e-5, 2e-5)
#: method: (bound on the mean drift / rtol, measured figure)
BOUNDS = {"bdf": (5.5, 4.0), "rodas4": (3.0e-4, 1.7e-4)}


@pytest.fixture(scope="module")
def periodic():
    """The periodic start of the closed-pocket case (an accurate Rodas4 run)."""
    return rvmodel.simulate(rvmodel.Parameters(**CLOSED, rtol=1e-8), method="rodas4").run


def _drift(run, method, rtol):
    """Largest relative change of T V^(κ−1) and of p V^κ of the suction pocket over 164-355°."""
    r = run_revolution(Setup(run.parameters), run.y0, run.P[L.PARAM.W0], method=method, rtol=rtol)
    deg = np.linspace(0.0, 360.0, r.y.shape[0])
    closed = (deg >= 164.0) & (deg <= 355.0)
    v = r.aux[closed, L.AUX.VS]
    tv = r.y[closed, L.STATE.TS] * v ** (fluid.KAPPA_AIR - 1.0)
    pv = r.aux[closed, L.AUX.PS] * v**fluid.KAPPA_AIR
    assert np.ptp(r.y[closed, L.STATE.MS]) < 1e-6 * r.y[closed, L.STATE.MS].max()  # really closed
    assert v[-1] / v[0] > 2.4  # and really expanding
    return max(tv.max() / tv.min() - 1.0, pv.max() / pv.min() - 1.0)


#: bound on BDF's mean largest suction-pressure error (over p_max) per rtol; measured 2.4
BDF_PRESSURE_BOUND = 4.0


@pytest.mark.parametrize("method", list(BOUNDS))
def test_closed_pocket_stays_isentropic_to_the_tolerance(periodic, method):
    figure = np.mean([_drift(periodic, method, rtol) / rtol for rtol in RTOLS])
    bound, measured = BOUNDS[method]
    print(f"{method}: mean drift / rtol = {figure:.3g} (measured {measured:g}, bound {bound:g})")
    assert figure < bound
    # the drift is the integration's, not a floor of the problem: a tighter tolerance shrinks it
    assert _drift(periodic, method, 1e-8) < 0.1 * _drift(periodic, method, 1e-5)


def test_bdf_pressure_over_the_revolution_to_the_tolerance(periodic):
    s, y0, w0 = Setup(periodic.parameters), periodic.y0, periodic.P[L.PARAM.W0]
    ref = run_revolution(s, y0, w0, method="rodas4", rtol=1e-10)
    deg = np.linspace(0.0, 360.0, ref.y.shape[0])
    closed = (deg >= 164.0) & (deg <= 355.0)
    tv = ref.y[closed, L.STATE.TS] * ref.aux[closed, L.AUX.VS] ** (fluid.KAPPA_AIR - 1.0)
    assert tv.max() / tv.min() - 1.0 < 1e-9  # the reference keeps the known solution far below any rtol here
    p_ref = ref.aux[:, L.AUX.PS]
    figures = []
    for rtol in RTOLS:
        r = run_revolution(s, y0, w0, method="bdf", rtol=rtol)
        figures.append(np.abs(r.aux[:, L.AUX.PS] - p_ref).max() / p_ref.max() / rtol)
    print(f"bdf: largest suction-pressure error / rtol = {np.round(figures, 2)}, mean {np.mean(figures):.3g}")
    assert np.mean(figures) < BDF_PRESSURE_BOUND
