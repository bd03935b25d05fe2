"""A start near the periodic state, interpolated in a table shipped with the package (docs/numerics.md NR-14).

The state that carries over from one revolution to the next under the motor load is small:
the suction pocket's end (which becomes the next discharge chamber, MD and TD), the rotor
speed W (and the integrals WC, WM of the rigid vane) and the frequency controller's setting,
the motor's zero-torque speed ω₀. ``rvmodel/data/periodic_states.npz`` holds those of the
periodic state, in dimensionless form (:data:`COLUMNS`), on a grid over the parameters that
move them most: inlet pressure, set speed and flywheel inertia, per variant; the other
parameters at the values it was made with (``scripts/periodic_table.py`` makes it by running
the model). :func:`table_start` interpolates it (cubic in each axis): the start depends only
on the parameters, never on what ran before. The table also holds, per node, how strongly a
revolution's marks follow each carried-over quantity (:func:`start_sensitivity`): with it the
solver can judge a first revolution from the table by how far it moves that state
(solver.SteadyPolicy.one_revolution).
"""

from __future__ import annotations

import json
import math
from bisect import bisect_left
from dataclasses import fields
from functools import lru_cache
from pathlib import Path

import numpy as np

from .numerics.layout import STATE
from .parameters import P_ATM_BAR

#: The shipped table (resolved from this file, as rvmodel.io.measured does).
TABLE_PATH = Path(__file__).resolve().parent / "data" / "periodic_states.npz"
#: The carried-over quantities, each with the scale that makes it dimensionless: the
#: discharge chamber's mass on inlet gas filling its volume at θ = 0, its temperature on the
#: inlet's, the speeds and the motor's zero-torque speed (column "OMEGA_ZERO") on the set speed.
COLUMNS = ("MD", "TD", "W", "WC", "WM", "OMEGA_ZERO")
_STATE_INDEX = [getattr(STATE, c) for c in COLUMNS[:-1]]
#: The table's axes: inlet pressure (bar(g)), set speed (rev/min) and flywheel inertia
#: (kg·m²), each interpolated in the coordinate of :func:`coordinates`.
AXES = ("inlet_pressure_bar_g", "speed_rpm", "flywheel_inertia_kgm2")
#: Parameters the table is not made over and whose value it is not keyed on: the numerics
#: (the start is a first guess whatever the tolerances) and those of the slot clearance (a
#: clearance run starts from the rigid vane's state, solver.clearance_start).
NOT_KEYED = ("rtol", "steady_tol", "max_revolutions", "slot_clearance_mm", "contact_stiffness_N_m",
             "contact_restitution", "coupling_stiffness_Nm_rad", "coupling_damping_ratio",
             "slot_back_pressure_bar")  # fmt: skip


def scales(s) -> np.ndarray:
    """Scales of :data:`COLUMNS` for the solver's Setup ``s``: kg, K, rad/s × 4."""
    _, v_d = s.volumes_at_zero()
    w = s.omega_set
    return np.array([s.rho_in * v_d, s.t_in, w, w, w, w])


#: Inertia scale of the flywheel axis, kg·m² (about the defaults' shaft member with the motor rotor).
FLYWHEEL_SCALE_KGM2 = 1e-3


def coordinates(params) -> tuple[float, float, float]:
    """Interpolation coordinates of ``params`` along :data:`AXES`: ln of the absolute inlet
    pressure (bar), ln of the speed (rev/min) and I_f / (I_f + FLYWHEEL_SCALE_KGM2) for the
    flywheel inertia I_f (0 to 1; the speed swing goes about as 1 / inertia). The same for
    both variants: the nodes are shared."""
    fw = params.flywheel_inertia_kgm2
    p_abs = params.inlet_pressure_bar_g + P_ATM_BAR
    return math.log(p_abs), math.log(params.speed_rpm), fw / (fw + FLYWHEEL_SCALE_KGM2)


def row(s, y0, omega_zero: float) -> np.ndarray:
    """The table row (:data:`COLUMNS`, dimensionless) of a start (y0, omega_zero in rad/s) for Setup ``s``."""
    return np.append(np.asarray(y0)[_STATE_INDEX], omega_zero) / scales(s)


def key(params) -> dict:
    """What a table is keyed on besides its axes: the variant and the parameters not in
    :data:`AXES` or :data:`NOT_KEYED` (JSON-comparable values)."""
    return {k: getattr(params, k) for k in _keyed(type(params))}


@lru_cache(maxsize=2)
def _keyed(cls) -> tuple:
    skip = set(AXES) | set(NOT_KEYED)
    return tuple(f.name for f in fields(cls) if f.name not in skip)


@lru_cache(maxsize=4)
def load(path: str = str(TABLE_PATH)):
    """The table: dict of ``nodes`` (one coordinate array per axis), ``values`` per variant
    ("I", "II": array (n_p, n_speed, n_flywheel, len(COLUMNS)), NaN where the model did not
    settle), ``sensitivity`` per variant (same shape: each column's bound made by
    ``scripts/periodic_table.py``, see :func:`start_sensitivity`; None in a table made before
    it) and ``key`` (:func:`key` of the parameters it was made with). None if absent."""
    if not Path(path).exists():
        return None
    with np.load(path, allow_pickle=False) as f:
        nodes = [f[f"nodes_{i}"] for i in range(len(AXES))]
        values = {v: f[f"values_{v}"] for v in ("I", "II")}
        sens = {v: f[f"sensitivity_{v}"] for v in ("I", "II")} if "sensitivity_I" in f.files else None
        return dict(nodes=nodes, node_lists=[n.tolist() for n in nodes], values=values, sensitivity=sens,
                    key=json.loads(str(f["key"])), columns=tuple(f["columns"]))  # fmt: skip


def _weights(nodes, x: float):
    """Cubic Lagrange weights on the four nodes around ``x`` (fewer on a shorter axis): (first
    index, weights); None outside [nodes[0], nodes[-1]]. Plain floats: a lookup costs tens of
    microseconds, not the hundreds numpy's small-array calls take."""
    n = len(nodes)
    if not nodes[0] <= x <= nodes[-1]:
        return None
    m = min(4, n)
    i = min(max(bisect_left(nodes, x) - m // 2, 0), n - m)
    xs = nodes[i : i + m]
    w = []
    for j in range(m):
        wj = 1.0
        for k in range(m):
            if k != j:
                wj *= (x - xs[k]) / (xs[j] - xs[k])
        w.append(wj)
    return i, w


def _stencil(table, values: np.ndarray, x):
    """The nodes of ``values`` (an array on the table's grid) around coordinates ``x`` that the
    interpolation uses, and the weights of each axis: (block, (wi, wj, wk)); None outside the
    table's range."""
    stencil = [_weights(nodes, xi) for nodes, xi in zip(table["node_lists"], x, strict=True)]
    if any(w is None for w in stencil):
        return None
    (i, wi), (j, wj), (k, wk) = stencil
    return values[i : i + len(wi), j : j + len(wj), k : k + len(wk)], (wi, wj, wk)


def interpolate(table, variant: str, x) -> np.ndarray | None:
    """The table's row at coordinates ``x`` (:func:`coordinates`), or None outside its range or
    where a node of the stencil is missing (NaN)."""
    found = _stencil(table, table["values"][variant], x)
    if found is None:
        return None
    block, (wi, wj, wk) = found
    out = np.asarray(wi) @ block.reshape(len(wi), -1)  # one axis after the other
    out = np.asarray(wj) @ out.reshape(len(wj), -1)
    out = np.asarray(wk) @ out.reshape(len(wk), -1)
    return None if not np.all(np.isfinite(out)) else out


def _applies(table, p) -> bool:
    return table is not None and p.load == "motor" and key(p) == {**table["key"], "variant": p.variant}


def state_from_row(s, r) -> tuple[np.ndarray, float]:
    """The start (y0 at θ = 0, omega_zero in rad/s) of a table row ``r`` (:data:`COLUMNS`,
    dimensionless) for Setup ``s``: the inverse of :func:`row`, with the newborn pocket left at zero."""
    values = np.asarray(r) * scales(s)
    y0 = np.zeros(STATE.N)
    y0[_STATE_INDEX] = values[:-1]
    return y0, float(values[-1])


def table_start(s, table=None):
    """Start state at θ = 0 and motor setting (y0, omega_zero in rad/s) for the solver's Setup ``s``.

    ``y0`` holds the rigid vane's state (the solver hands it to the clearance model with its
    own rule) with the newborn pocket left at zero (the solver fills it). None where the
    table does not apply: no table, a constant-speed load (no speed or motor state to
    settle), parameters outside its axes' range or other than it was made with (:func:`key`).
    """
    table = load() if table is None else table
    p = s.params
    if not _applies(table, p):
        return None
    r = interpolate(table, p.variant, coordinates(p))
    return None if r is None else state_from_row(s, r)


def start_sensitivity(s, table=None) -> np.ndarray | None:
    """How strongly a revolution's marks follow each column of its start, for Setup ``s``: the
    largest of the table's :data:`COLUMNS`-wise bounds over the nodes of the interpolation
    stencil (a bound, not an interpolation: it can change fast where the indicated work is
    near zero). The marks' change per unit change of a column (dimensionless, both on the
    scales of solver.marks and :func:`scales`). None where :func:`table_start` gives no start
    or the table holds no sensitivities."""
    table = load() if table is None else table
    p = s.params
    if not _applies(table, p) or table.get("sensitivity") is None:
        return None
    found = _stencil(table, table["sensitivity"][p.variant], coordinates(p))
    if found is None:
        return None
    bound = found[0].reshape(-1, len(COLUMNS)).max(axis=0)
    return bound if np.all(np.isfinite(bound)) else None
