"""The result of one simulated operating point: per-angle frame, summary, CSV export."""

from __future__ import annotations

import dataclasses
import functools
import io
import math
import os
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pandas as pd

from .io.safe_write import write_atomic
from .numerics.layout import AUX, PARAM, STATE
from .physics.dynamics import slot_displacement, torque_components
from .physics.geometry import TWO_PI

#: Per-angle columns guaranteed in ``Result.frame`` (docs/api.md), in this order.
FRAME_COLUMNS = (
    "crank_angle_deg", "time_s", "rotor_speed_rpm", "cylinder_speed_rpm", "output_torque_Nm",
    "gas_torque_Nm", "rotor_inertia_torque_Nm", "cylinder_inertia_torque_Nm", "friction_torque_Nm",
    "suction_pressure_bar", "discharge_pressure_bar", "suction_volume_cm3", "discharge_volume_cm3",
    "suction_temperature_K", "discharge_temperature_K", "contact_force_N", "motor_torque_Nm",
)  # fmt: skip

RPM = 60.0 / TWO_PI


class PhysicsError(RuntimeError):
    """A result that violates physics (NaN, mass or energy not closing, efficiency > 1)."""


class BooksNotClosed(PhysicsError):
    """The mass or the energy books of the revolution do not close within BOOKS_TOL.

    Attributes: ``books`` (``"mass"`` or ``"energy"``) and ``error`` (the balance error, a
    fraction). The solver answers it by running the point again at a tighter ``rtol``
    (:func:`rvmodel.simulate`); a subclass of PhysicsError, so ``except PhysicsError`` sees it.
    """

    def __init__(self, message, books: str = "", error: float = float("nan")):
        super().__init__(message)
        self.books = books
        self.error = error


class SummaryError(ValueError):
    """A summary that does not match SUMMARY_FIELDS (a missing or undeclared name, a wrong type)."""


#: Largest |mass_balance_error| and |energy_balance_error| (fractions) a result may have.
BOOKS_TOL = 0.01


class SummaryField(NamedTuple):
    """One declared figure of ``Result.summary``: its name, unit, Python type, meaning and source.

    ``source``: who computes it: ``books`` (the last revolution's mass, energy and work
    books), ``knocks`` (its vane-knocking statistics), ``controller`` (the steady-state
    controller: revolutions, counts, residual) or ``accuracy`` (the tolerance it took).
    """

    name: str
    unit: str
    type: type
    meaning: str
    source: str


_F = SummaryField
#: The summary, declared once: ``Result.summary`` has exactly these keys in this order and
#: types (checked when a Result is built), the CSV header (``# summary.name = value``) and
#: the JSON (``rvmodel simulate --json``) follow it, and docs/api.md's table is made from it
#: (:func:`summary_table_markdown`; tests/test_solver.py compares the two).
SUMMARY_FIELDS = (
    _F("peak_output_torque_Nm", "N·m", float, "largest output (transducer) torque over every step and row", "books"),
    _F("min_output_torque_Nm", "N·m", float, "smallest output torque over every step and row", "books"),
    _F("mean_output_torque_Nm", "N·m", float, "shaft work over 2π", "books"),
    _F("shaft_power_W", "W", float, "shaft work over the revolution's time", "books"),
    _F("mean_speed_rpm", "rpm", float, "one revolution over its time", "books"),
    _F("min_rotor_speed_rpm", "rpm", float, "lowest rotor speed on the 1° rows", "books"),
    _F("max_rotor_speed_rpm", "rpm", float, "highest rotor speed on the 1° rows", "books"),
    _F("mass_flow_g_s", "g/s", float, "mass in (inlet and newborn pocket) over the revolution's time", "books"),
    _F("mass_per_rev_g", "g", float, "mass in per revolution", "books"),
    _F("mass_balance_error", "1", float, "(mass in − mass out) / mass in over the revolution", "books"),
    _F("leakage_per_rev_g", "g", float, "mass leaked from suction to discharge per revolution", "books"),
    _F("indicated_work_J", "J", float, "gas work on the vane per revolution", "books"),
    _F("shaft_work_J", "J", float, "work delivered to the load per revolution", "books"),
    _F("friction_work_J", "J", float, "work lost to friction per revolution", "books"),
    _F("impact_loss_J", "J", float, "work the vane-slot contact law dissipates per revolution (clearance)", "books"),
    _F("squeeze_loss_J", "J", float, "work the slot's squeeze film dissipates per revolution (clearance)", "books"),
    _F("heat_J", "J", float, "heat from the walls into the gas per revolution", "books"),
    _F("energy_balance_error", "1", float, "first law of both chambers, ΔU + W − (H_in − H_out) − Q, over |W|",
       "books"),
    _F("isentropic_efficiency", "1", float, "shaft work over the isentropic work of the mass in (0 if driven)",
       "books"),
    _F("indicated_efficiency", "1", float, "indicated work over the isentropic work of the mass in", "books"),
    _F("driven", "—", bool, "the load drives the machine: it gives no work", "books"),
    _F("min_gas_temperature_K", "K", float, "lowest chamber gas temperature on the 1° rows", "books"),
    _F("max_gas_temperature_K", "K", float, "highest chamber gas temperature on the 1° rows", "books"),
    _F("max_gas_density_kg_m3", "kg/m³", float, "highest chamber gas density on the 1° rows", "books"),
    _F("motor_zero_torque_speed_rpm", "rpm", float, "the motor's zero-torque speed the controller set", "books"),
    _F("knocks_per_rev", "1/rev", float, "vane knocks in the revolution (0 for the rigid vane)", "knocks"),
    _F("max_contact_force_N", "N", float, "largest vane-slot contact force over every step and row", "knocks"),
    _F("max_impact_speed_m_s", "m/s", float, "largest approach speed of a stored knock", "knocks"),
    _F("knock_angles_deg", "°", list, "crank angle of each stored knock", "knocks"),
    _F("periodic", "—", bool, "the revolutions repeat to steady_tol (False: knocking that does not settle)",
       "controller"),
    _F("peak_output_torque_spread_Nm", "N·m", float, "range of the peak over the last revolutions (0 if periodic)",
       "controller"),
    _F("rejected_steps", "1", int, "rejected steps over the accurate revolutions", "controller"),
    _F("rhs_evaluations", "1", int, "right-hand sides over all revolutions, warm-up and runs retried included",
       "controller"),
    _F("warmup_revolutions", "1", int, "cheap warm-up revolutions before the accurate ones", "controller"),
    _F("warm_started", "—", bool, "started from an earlier result (simulate(p, start=res))", "controller"),
    _F("table_started", "—", bool, "started from the shipped table of periodic states (docs/numerics.md NR-14)",
       "controller"),
    _F("revolutions", "1", int, "accurate revolutions run", "controller"),
    _F("residual", "1", float, "estimated relative change still to come to the periodic state", "controller"),
    _F("steps", "1", int, "accepted steps over all revolutions, warm-up included", "controller"),
    _F("runtime_s", "s", float, "wall time of the simulation", "controller"),
    _F("integration_method", "—", str, "integration method of the accurate revolutions", "controller"),
    _F("rtol_used", "1", float, "relative tolerance the result was integrated with", "accuracy"),
    _F("accuracy_retries", "1", int, "runs repeated at a tighter rtol before this one", "accuracy"),
    _F("retries", "1", int, "the same as accuracy_retries (the name before)", "accuracy"),
)  # fmt: skip
del _F
SUMMARY_NAMES = tuple(f.name for f in SUMMARY_FIELDS)


def _type_ok(value, kind) -> bool:
    if kind is float:
        return isinstance(value, float)
    if kind is int:  # a bool is an int to Python, not to the declaration
        return isinstance(value, int) and not isinstance(value, bool)
    return type(value) is kind


def check_summary(summary: dict) -> None:
    """Raise SummaryError unless ``summary`` has exactly the SUMMARY_FIELDS names, each of its declared type."""
    missing = [n for n in SUMMARY_NAMES if n not in summary]
    extra = [n for n in summary if n not in SUMMARY_NAMES]
    wrong = [f"{f.name} is {type(summary[f.name]).__name__}, declared {f.type.__name__}"
             for f in SUMMARY_FIELDS if f.name in summary and not _type_ok(summary[f.name], f.type)]  # fmt: skip
    problems = ([f"missing {missing}"] if missing else []) + ([f"undeclared {extra}"] if extra else []) + wrong
    if problems:
        raise SummaryError("the summary does not match rvmodel.result.SUMMARY_FIELDS: " + "; ".join(problems))


def assemble_summary(*parts: dict) -> dict:
    """The summary from its parts (books, knocks, the controller's figures), in SUMMARY_FIELDS order.

    A name given by two parts is refused here; a missing or undeclared one by the Result's
    check of the declaration (:func:`check_summary`).
    """
    merged: dict = {}
    for part in parts:
        twice = merged.keys() & part.keys()
        if twice:
            raise SummaryError(f"summary fields given twice: {sorted(twice)}")
        merged.update(part)
    ordered = {n: merged.pop(n) for n in SUMMARY_NAMES if n in merged}
    ordered.update(merged)  # undeclared names last, for check_summary to name
    return ordered


def summary_table_markdown() -> str:
    """The summary's table for docs/api.md (name, unit, type, meaning, source), made from SUMMARY_FIELDS."""
    rows = ["| name | unit | type | meaning | source |", "|---|---|---|---|---|"]
    rows += [
        f"| `{f.name}` | {f.unit} | {f.type.__name__} | {f.meaning.replace('|', chr(92) + '|')} | {f.source} |"
        for f in SUMMARY_FIELDS
    ]  # (a "|" in a meaning escaped for the table)
    return "\n".join(rows) + "\n"


@dataclass
class Result:
    """One operating point at periodic steady state.

    Attributes
    ----------
    params : Parameters
    frame : pandas.DataFrame, one row per crank-angle degree 0..360 (see FRAME_COLUMNS;
        torques are referred to the output shaft, pressures absolute)
    summary : dict of scalars, exactly the names, units and types of SUMMARY_FIELDS (checked
        when a Result is built: SummaryError)
    run : rvmodel.run.Run, the last revolution as integrated (state at start, parameter
        vector, per-angle arrays, step counts)
    """

    params: object
    frame: pd.DataFrame
    summary: dict = field(default_factory=dict)
    #: the record of the last revolution (rvmodel.run.Run), or None for a result built otherwise
    run: object = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        check_summary(self.summary)

    @classmethod
    def from_run(cls, run, controller: dict):
        """Build the frame and summary from the last revolution's record (rvmodel.run.Run).

        ``controller``: the summary figures of sources ``controller`` and ``accuracy`` in
        SUMMARY_FIELDS (revolutions, counts, residual, tolerance); the books and knocks come
        from ``run``. The result is checked (:meth:`check`) before it is returned.
        """
        frame, output_torque = _frame(run)
        summary = assemble_summary(_books(run, output_torque), _knocks(run), controller)
        res = cls(run.parameters, frame, summary, run)
        res.check()
        return res

    def amended(self, params=None, **figures) -> Result:
        """A copy with ``params`` and the given summary figures replaced (checked against SUMMARY_FIELDS)."""
        unknown = [n for n in figures if n not in SUMMARY_NAMES]
        if unknown:
            raise SummaryError(f"undeclared summary fields {unknown}")
        return dataclasses.replace(self, params=self.params if params is None else params,
                                   summary={**self.summary, **figures})  # fmt: skip

    # ------------------------------------------------------------------------------
    def check(self):
        """Raise PhysicsError if any output is NaN (BooksNotClosed if the books do not close)."""
        floats = all(dt.kind == "f" for dt in self.frame.dtypes)  # as _frame builds it: skip pandas' selection
        num = self.frame if floats else self.frame.select_dtypes("number")
        if not np.isfinite(num.to_numpy()).all():
            bad = [c for c in num if not np.isfinite(num[c]).all()]
            raise PhysicsError(f"non-finite values in {bad}")
        for k, v in self.summary.items():
            if isinstance(v, float) and not math.isfinite(v):
                raise PhysicsError(f"summary {k} is {v}")
        from .physics.fluid import RHO_MAX, T_MAX, T_MIN

        t_lo, t_hi = self.summary["min_gas_temperature_K"], self.summary["max_gas_temperature_K"]
        if t_lo < T_MIN or t_hi > T_MAX or self.summary["max_gas_density_kg_m3"] > RHO_MAX:
            raise PhysicsError(
                f"the chamber gas leaves the range of the property tables ({T_MIN:g}-{T_MAX:g} K, up to "
                f"{RHO_MAX:g} kg/m^3): {t_lo:.1f}-{t_hi:.1f} K, {self.summary['max_gas_density_kg_m3']:.3g} kg/m^3"
                + (" (air condenses near 80 K): the expansion is too deep; raise inlet_temperature_K or lower "
                   "the pressure ratio" if t_lo < T_MIN else "")
            )  # fmt: skip
        for books in ("mass", "energy"):
            error = self.summary[f"{books}_balance_error"]
            if abs(error) > BOOKS_TOL:
                raise BooksNotClosed(f"{books} books do not close: {error:.3%}", books, error)
        if self.summary["isentropic_efficiency"] > 1.0:
            raise PhysicsError(f"isentropic efficiency {self.summary['isentropic_efficiency']:.3f} > 1")

    def header_lines(self) -> list[str]:
        """The CSV file's ``# name = value`` lines: every parameter, then the summary (SUMMARY_FIELDS)."""
        lines = ["# rvmodel result: revolving vane expander, periodic steady state"]
        lines += [f"# {k} = {v}" for k, v in self.params.to_dict().items()]
        for name in SUMMARY_NAMES:  # the declared figures, in their order
            v = self.summary[name]
            lines.append(f"# summary.{name} = {v:.6g}" if isinstance(v, float) else f"# summary.{name} = {v}")
        return lines

    def to_csv(self, path: str | os.PathLike | None = None, columns=None) -> str:
        """Write the per-angle frame as CSV with a ``# name = value`` header.

        The file is written to a temporary name and moved into place, so a failure never
        leaves a half-written file. Returns the CSV text.
        """
        frame = self.frame if columns is None else self.frame[list(columns)]
        buf = io.StringIO()
        buf.write("\n".join(self.header_lines()) + "\n")
        frame.to_csv(buf, index=False, float_format="%.6g", lineterminator="\n")
        text = buf.getvalue()
        if path is not None:
            write_atomic(path, text)
        return text


def _frame(run):
    """The per-angle frame of the revolution ``run`` and its output torque on the rows (N·m)."""
    p, out_y, out_aux = run.parameters, run.y, run.aux
    theta = np.linspace(0.0, TWO_PI, out_y.shape[0])
    w = out_y[:, STATE.W]
    k = out_aux[:, AUX.K]
    gas, fric, rot, cyl, out = torque_components(
        out_aux[:, AUX.MG], out_aux[:, AUX.MF], out_aux[:, AUX.ALPHA], out_aux[:, AUX.ALPHA_C], k,
        run.rotor_inertia_kgm2, run.cylinder_inertia_kgm2, p.variant,
    )  # fmt: skip
    # rigid vane: ω_c = k ω exactly; with a clearance the cylinder's own state
    w_cyl = out_y[:, STATE.WC] if run.clearance else k * w
    # the brake motor's rotor: the shaft's speed, or its own behind the coupling
    w_motor = out_y[:, STATE.WM] if run.coupled else (w_cyl if p.variant == "II" else w)
    r_r, r_c = run.P[PARAM.RR], run.P[PARAM.RC]
    flows = np.gradient(out_y[:, [STATE.M_IN, STATE.M_OUT, STATE.M_LEAK]], out_y[:, STATE.T], axis=0)  # kg/s
    columns = {
        "crank_angle_deg": np.degrees(theta),
        "time_s": out_y[:, STATE.T],
        "rotor_speed_rpm": w * RPM,
        "cylinder_speed_rpm": w_cyl * RPM,
        "motor_speed_rpm": w_motor * RPM,
        "output_torque_Nm": out,
        "gas_torque_Nm": gas,
        "rotor_inertia_torque_Nm": rot,
        "cylinder_inertia_torque_Nm": cyl,
        "friction_torque_Nm": fric,
        "suction_pressure_bar": out_aux[:, AUX.PS] * 1e-5,
        "discharge_pressure_bar": out_aux[:, AUX.PD] * 1e-5,
        "suction_volume_cm3": out_aux[:, AUX.VS] * 1e6,
        "discharge_volume_cm3": out_aux[:, AUX.VD] * 1e6,
        "suction_temperature_K": out_y[:, STATE.TS],
        "discharge_temperature_K": out_y[:, STATE.TD],
        "contact_force_N": out_aux[:, AUX.FC],
        # the motor's torque −M_m; output_torque_Nm is the transducer's, −M_m + J_m ω̇_shaft
        "motor_torque_Nm": out_aux[:, AUX.MOTOR],
        "vane_slot_offset_um": slot_displacement(theta, out_y[:, STATE.PHI], out_y[:, STATE.WC], w, r_r, r_c)[0] * 1e6,
        "kinematic_ratio": k,
        # flows as the rate of the integrated mass between output angles: the
        # instantaneous port flow of a chamber held at a few Pa from a reservoir carries
        # the step noise of that stiff balance, its integral does not
        "inlet_mass_flow_g_s": flows[:, 0] * 1e3,
        "discharge_mass_flow_g_s": flows[:, 1] * 1e3,
        "leakage_mass_flow_g_s": flows[:, 2] * 1e3,
        "suction_heat_W": out_aux[:, AUX.QS],
        "discharge_heat_W": out_aux[:, AUX.QD],
    }
    # one float block: built (and checked) in a tenth of the time of 25 separate columns,
    # under one column index made once (an index of strings takes pandas 0.1 ms to build)
    frame = pd.DataFrame(np.column_stack(list(columns.values())), columns=_frame_index(tuple(columns)))
    return frame, out


@functools.lru_cache(maxsize=4)
def _frame_index(names: tuple) -> pd.Index:
    """The frame's column index for ``names`` (immutable, so shared by every frame)."""
    return pd.Index(names)


def _first_law_error(rev) -> float:
    """The first law of the two chambers over the revolution, ΔU + W − (H_in − H_out) − Q, over max(|W|, |Q|)."""
    from .physics import fluid

    out_y, out_aux = rev.y, rev.aux
    start, end = out_y[0], out_y[-1]

    def u(m, rho, T):
        return m * fluid.state(rev.tables, rho, T)[fluid.IU]

    v_s0, v_d0 = out_aux[0, AUX.VS], out_aux[0, AUX.VD]
    v_s1, v_d1 = out_aux[-1, AUX.VS], out_aux[-1, AUX.VD]
    u0 = u(start[STATE.MS], start[STATE.MS] / v_s0, start[STATE.TS]) + u(
        start[STATE.MD], start[STATE.MD] / v_d0, start[STATE.TD]
    )
    u1 = u(end[STATE.MS], end[STATE.MS] / v_s1, end[STATE.TS]) + u(end[STATE.MD], end[STATE.MD] / v_d1, end[STATE.TD])
    h_net = end[STATE.H_IN] - end[STATE.H_OUT]
    w_ind, q = end[STATE.W_GAS], end[STATE.Q]
    return (u1 - u0 + w_ind - h_net - q) / max(abs(w_ind), abs(q), 1e-12)


def _books(rev, output_torque):
    """Mass, energy and work books of the last revolution (units in the keys).

    ``mass_balance_error`` is (in − out)/in per revolution, in counting the newborn pocket and
    out the residual in the closing discharge dead volume. The integrator keeps the mass
    books to round-off within a revolution, so this measures how well the revolution repeats
    (the pocket leaving suction against the one that entered discharge): "mass in = mass
    out at steady state". ``energy_balance_error`` is the first law of the two chambers over
    the revolution, ΔU + W − (H_in − H_out) − Q, over the indicated work |W| (not over H_in,
    whose size depends on the property tables' reference state).
    """
    out_y, out_aux, tab = rev.y, rev.aux, rev.tables
    from .physics import fluid

    start, end = out_y[0], out_y[-1]
    t_rev = end[STATE.T]
    m_born = start[STATE.MS]  # the newborn pocket: inlet gas in the dead volume
    m_in = end[STATE.M_IN] + m_born
    m_out = end[STATE.M_OUT] + end[STATE.MD]  # the residual in the closing discharge dead volume goes out too

    w_ind = end[STATE.W_GAS]
    q = end[STATE.Q]
    energy_err = _first_law_error(rev)
    w_shaft = end[STATE.W_LOAD]
    # J/kg, the ideal work per kg from the inlet state to the outlet pressure
    dh_is = fluid.isentropic_enthalpy_drop(tab, *(float(rev.P[i]) for i in (PARAM.PIN, PARAM.TIN, PARAM.POUT)))
    return dict(
        # extremes over every integration step, not only the 1° rows: knocks are shorter (the
        # transducer torque is smooth at the rows' scale: with a slot clearance the motor
        # rotor sits behind the coupling's compliance, which a vane impact does not pass)
        peak_output_torque_Nm=float(max(output_torque.max(), rev.t_max)),
        min_output_torque_Nm=float(min(output_torque.min(), rev.t_min)),
        mean_output_torque_Nm=float(w_shaft / TWO_PI),
        shaft_power_W=float(w_shaft / t_rev),
        mean_speed_rpm=float(60.0 / t_rev),
        min_rotor_speed_rpm=float(out_y[:, STATE.W].min() * RPM),
        max_rotor_speed_rpm=float(out_y[:, STATE.W].max() * RPM),
        mass_flow_g_s=float(m_in / t_rev * 1e3),
        mass_per_rev_g=float(m_in * 1e3),
        mass_balance_error=float((m_in - m_out) / m_in),
        leakage_per_rev_g=float(end[STATE.M_LEAK] * 1e3),
        indicated_work_J=float(w_ind),
        shaft_work_J=float(w_shaft),
        friction_work_J=float(end[STATE.W_FRIC]),
        impact_loss_J=float(end[STATE.W_IMPACT]),  # the slot contact law's loss (clearance model)
        squeeze_loss_J=float(end[STATE.W_SQUEEZE]),  # the slot's squeeze film's loss (clearance model)
        heat_J=float(q),
        energy_balance_error=float(energy_err),
        # work out over the isentropic work of the air through it; 0 where the machine takes
        # work instead of giving it (``driven``), where the ratio means nothing
        isentropic_efficiency=float(w_shaft / (m_in * dh_is)) if dh_is > 0 and w_shaft > 0 else 0.0,
        indicated_efficiency=float(w_ind / (m_in * dh_is)) if dh_is > 0 and w_ind > 0 else 0.0,
        driven=bool(w_shaft <= 0.0),  # the load drives the machine: it gives no work
        min_gas_temperature_K=float(min(out_y[:, STATE.TS].min(), out_y[:, STATE.TD].min())),
        max_gas_temperature_K=float(max(out_y[:, STATE.TS].max(), out_y[:, STATE.TD].max())),
        max_gas_density_kg_m3=float(
            max((out_y[:, STATE.MS] / out_aux[:, AUX.VS]).max(), (out_y[:, STATE.MD] / out_aux[:, AUX.VD]).max())
        ),  # fmt: skip
        motor_zero_torque_speed_rpm=float(rev.P[PARAM.W0] * RPM),
    )


def _knocks(rev):
    """Vane-knocking statistics of the revolution (zero for the rigid vane)."""
    ev = rev.events
    return dict(
        knocks_per_rev=float(rev.n_events),
        max_contact_force_N=float(max(rev.f_max, np.abs(rev.aux[:, AUX.FC]).max())),
        max_impact_speed_m_s=float(ev[:, 1].max()) if len(ev) else 0.0,
        knock_angles_deg=[round(float(a), 2) for a in np.degrees(ev[:, 0])],
    )
