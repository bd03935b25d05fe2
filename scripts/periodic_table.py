"""Make rvmodel/data/periodic_states.npz, the table of periodic states the solver starts from.

    python scripts/periodic_table.py [--out PATH] [--check]

Runs the model to its periodic state on the grid of :data:`GRID` (inlet pressure, speed,
flywheel inertia; Type-I and Type-II, motor load, every other parameter at its default) and
stores the carried-over state of the revolution that would come next in the dimensionless
form of rvmodel.periodic_start (docs/numerics.md NR-14). Each point runs at ``RTOL`` to
``STEADY_TOL``, from a cold start (so that no point depends on another or on the
shipped table). Beside each row it stores how strongly one revolution's marks
(solver.marks) follow each column of its start (:func:`sensitivity_row`), which the solver's
one-revolution check weighs the state's change with. A point the model
cannot settle (the expander stalls) is stored as NaN: the solver does not start from a
stencil that holds one. ``--check`` compares a new table with the shipped one instead of
writing it (exit status 1 beyond CHECK_TOL).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from rvmodel import periodic_start as ps
from rvmodel import solver
from rvmodel.numerics.layout import PARAM
from rvmodel.parameters import Parameters

#: Nodes of each axis (periodic_start.AXES): bar(g), rev/min, kg·m². The dashboard's soft
#: ranges (0.5-8 bar(g), 60-1200 rev/min, 0-0.01 kg·m²) and a flywheel up to 0.1 kg·m².
GRID = (
    (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 7.0, 8.0),
    (60.0, 80.0, 100.0, 120.0, 150.0, 180.0, 210.0, 240.0, 300.0, 360.0, 450.0, 600.0, 800.0, 1000.0, 1200.0),
    (0.0, 0.0005, 0.001, 0.002, 0.003, 0.005, 0.007, 0.01, 0.015, 0.02, 0.03, 0.05, 0.07, 0.1),
)
#: Tolerances of the runs that make the table: a tenth of the defaults' (the start should
#: be nearer the periodic state than a default run's own revolutions repeat).
RTOL = 1e-6
STEADY_TOL = 1e-5
MAX_REVOLUTIONS = 200
#: --check: largest difference (dimensionless) between a new table and the shipped one.
CHECK_TOL = 5e-5
#: Change of a column (dimensionless) in the finite differences of :func:`sensitivity_row`:
#: a hundred times the rows' own accuracy, small enough for the marks to follow linearly.
SENS_STEP = 1e-3
#: The solver's policy without the table: the table's rows come from cold starts.
COLD = dataclasses.replace(solver.DEFAULT_POLICY, table_start=False)


def periodic_row(p: Parameters) -> np.ndarray:
    """The table row of ``p``'s periodic state: the start of the revolution after the last one,
    from a cold start (not from the shipped table)."""
    try:
        r = solver.simulate(p.replace(rtol=RTOL, steady_tol=STEADY_TOL, max_revolutions=MAX_REVOLUTIONS), policy=COLD)
    except (solver.ConvergenceError, RuntimeError):
        return np.full(len(ps.COLUMNS), np.nan)
    s = solver.Setup(p)
    y0, omega_zero, _ = solver._advance(s, r.run, r.run.P[PARAM.W0])
    return ps.row(s, y0, omega_zero)


def sensitivity_row(p: Parameters, r: np.ndarray, step: float = SENS_STEP) -> np.ndarray:
    """For each column of the table row ``r`` (a periodic start of ``p``): the largest change
    of a revolution's marks (solver.marks: books and, for the rigid vane, the output-torque
    extremes, each on its scale) per unit change of that column, by forward differences of
    ``step`` from one revolution started at ``r``, at ``RTOL``. NaN for a NaN row."""
    if not np.all(np.isfinite(r)):
        return np.full(len(ps.COLUMNS), np.nan)
    s = solver.Setup(p.replace(rtol=RTOL))

    def marks_from(row):
        y0, omega_zero = ps.state_from_row(s, row)
        solver._newborn_pocket(s, y0)
        return solver.marks(solver.run_revolution(s, y0, omega_zero, solver.DEFAULT_POLICY.first_step_rad, 1))

    out = []
    try:
        base = marks_from(r)
        for i in range(len(r)):
            moved = r.copy()
            moved[i] += step
            m = marks_from(moved)
            out.append(float(np.max(np.abs(m.books - base.books) / base.books_scale)) / step)
    except solver.ConvergenceError:  # a start the model cannot run from: no bound, no one-revolution check
        return np.full(len(r), np.nan)
    return np.array(out)


def _variant_table(variant: str, grid) -> tuple[np.ndarray, np.ndarray, float]:
    """Rows and sensitivities of one variant on ``grid``, and the seconds it took."""
    base = Parameters()
    values = np.full((*map(len, grid), len(ps.COLUMNS)), np.nan)
    sens = np.full_like(values, np.nan)
    t0 = time.perf_counter()
    for idx in np.ndindex(*map(len, grid)):
        change = {a: grid[i][j] for i, (a, j) in enumerate(zip(ps.AXES, idx, strict=True))}
        p = base.replace(variant=variant, **change)
        values[idx] = periodic_row(p)
        sens[idx] = sensitivity_row(p, values[idx])
    return values, sens, time.perf_counter() - t0


def make(grid=GRID, log=print) -> dict:
    """The table (arrays for np.savez) on ``grid``."""
    base = Parameters()
    nodes = [np.array([ps.coordinates(base.replace(**{a: v}))[i] for v in axis]) for i, (a, axis) in
             enumerate(zip(ps.AXES, grid, strict=True))]  # fmt: skip
    out = {f"nodes_{i}": n for i, n in enumerate(nodes)}
    # the two variants in two processes (each point runs from a cold start: nothing is shared)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        jobs = {v: pool.submit(_variant_table, v, grid) for v in ("I", "II")}
        for variant, job in jobs.items():
            values, sens, seconds = job.result()
            log(f"Type-{variant}: {values[..., 0].size} points, {int(np.isnan(values[..., 0]).sum())} unsettled, "
                f"{seconds:.0f} s")  # fmt: skip
            out[f"values_{variant}"] = values
            out[f"sensitivity_{variant}"] = sens
    out["key"] = np.array(json.dumps(ps.key(base)))
    out["columns"] = np.array(ps.COLUMNS)
    out["grid"] = np.array(json.dumps(grid))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ps.TABLE_PATH))
    ap.add_argument("--check", action="store_true", help="compare with the shipped table, write nothing")
    a = ap.parse_args(argv)
    new = make()
    if a.check:
        old = ps.load(str(ps.TABLE_PATH))
        worst = max(float(np.nanmax(np.abs(new[f"values_{v}"] - old["values"][v]))) for v in ("I", "II"))
        same_gaps = all(np.array_equal(np.isnan(new[f"values_{v}"]), np.isnan(old["values"][v])) for v in ("I", "II"))
        print(f"largest difference from the shipped table: {worst:.3g} (tolerance {CHECK_TOL:g}); "
              f"{'the same' if same_gaps else 'other'} unsettled points")  # fmt: skip
        return 0 if worst <= CHECK_TOL and same_gaps else 1
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(a.out, **new)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
