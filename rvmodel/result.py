"""The result of one simulated operating point: per-angle frame, summary, CSV export."""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass, field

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


@dataclass
class Result:
    """One operating point at periodic steady state.

    Attributes
    ----------
    params : Parameters
    frame : pandas.DataFrame, one row per crank-angle degree 0..360 (see FRAME_COLUMNS;
        torques are referred to the output shaft, pressures absolute)
    summary : dict of scalars (units in the key names)
    run : rvmodel.run.Run, the last revolution as integrated (state at start, parameter
        vector, per-angle arrays, step counts)
    """

    params: object
    frame: pd.DataFrame
    summary: dict = field(default_factory=dict)
    #: the record of the last revolution (rvmodel.run.Run), or None for a result built otherwise
    run: object = field(default=None, repr=False, compare=False)

    @classmethod
    def from_run(cls, run, revolutions, residual, steps, runtime_s, extra):
        """Build the frame and summary from the last revolution's record (rvmodel.run.Run)."""
        s, rev = run.setup, run
        p = s.params
        out_y, out_aux = rev.y, rev.aux
        theta = np.linspace(0.0, TWO_PI, out_y.shape[0])
        w = out_y[:, STATE.W]
        k = out_aux[:, AUX.K]
        gas, fric, rot, cyl, out = torque_components(
            out_aux[:, AUX.MG], out_aux[:, AUX.MF], out_aux[:, AUX.ALPHA], out_aux[:, AUX.ALPHA_C], k,
            s.i_rotor, s.i_cyl, p.variant,
        )  # fmt: skip
        # rigid vane: ω_c = k ω exactly; with a clearance the cylinder's own state
        w_cyl = out_y[:, STATE.WC] if s.clearance else k * w
        # the brake motor's rotor: the shaft's speed, or its own behind the coupling
        w_motor = out_y[:, STATE.WM] if s.coupled else (w_cyl if p.variant == "II" else w)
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
            "vane_slot_offset_um": slot_displacement(theta, out_y[:, STATE.PHI], out_y[:, STATE.WC], w, s.r_r, s.r_c)[0]
            * 1e6,
            "kinematic_ratio": k,
            # flows as the rate of the integrated mass between output angles: the
            # instantaneous port flow of a chamber held at a few Pa from a reservoir carries
            # the step noise of that stiff balance, its integral does not
            "inlet_mass_flow_g_s": np.gradient(out_y[:, STATE.M_IN], out_y[:, STATE.T]) * 1e3,
            "discharge_mass_flow_g_s": np.gradient(out_y[:, STATE.M_OUT], out_y[:, STATE.T]) * 1e3,
            "leakage_mass_flow_g_s": np.gradient(out_y[:, STATE.M_LEAK], out_y[:, STATE.T]) * 1e3,
            "suction_heat_W": out_aux[:, AUX.QS],
            "discharge_heat_W": out_aux[:, AUX.QD],
        }
        # one float block: built (and checked) in a tenth of the time of 25 separate columns
        frame = pd.DataFrame(np.column_stack(list(columns.values())), columns=list(columns))
        summary = _books(s, rev, out)
        summary.update(_knocks(rev))
        summary.update(extra)
        summary.update(revolutions=int(revolutions), residual=float(residual), steps=int(steps),
                       runtime_s=float(runtime_s))  # fmt: skip
        summary.update(integration_method=run.method)
        res = cls(p, frame, summary, run)
        res.check()
        return res

    # ------------------------------------------------------------------------------
    def check(self):
        """Raise PhysicsError if any output is NaN or the books do not close."""
        num = self.frame.select_dtypes("number")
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
        if abs(self.summary["mass_balance_error"]) > 0.01:
            raise PhysicsError(f"mass books do not close: {self.summary['mass_balance_error']:.3%}")
        if abs(self.summary["energy_balance_error"]) > 0.01:
            raise PhysicsError(f"energy books do not close: {self.summary['energy_balance_error']:.3%}")
        if self.summary["isentropic_efficiency"] > 1.0:
            raise PhysicsError(f"isentropic efficiency {self.summary['isentropic_efficiency']:.3f} > 1")

    def header_lines(self) -> list[str]:
        lines = ["# rvmodel result: revolving vane expander, periodic steady state"]
        lines += [f"# {k} = {v}" for k, v in self.params.to_dict().items()]
        lines += [f"# summary.{k} = {v:.6g}" if isinstance(v, float) else f"# summary.{k} = {v}"
                  for k, v in self.summary.items()]  # fmt: skip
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


def _books(s, rev, output_torque):
    """Mass, energy and work books of the last revolution (units in the keys).

    ``mass_balance_error`` is (in − out)/in per revolution, in counting the newborn pocket and
    out the residual in the closing discharge dead volume. The integrator keeps the mass
    books to round-off within a revolution, so this measures how well the revolution repeats
    (the pocket leaving suction against the one that entered discharge): "mass in = mass
    out at steady state". ``energy_balance_error`` is the first law of the two chambers over
    the revolution, ΔU + W − (H_in − H_out) − Q, over the indicated work |W| (not over H_in,
    whose size depends on the property tables' reference state).
    """
    out_y, out_aux = rev.y, rev.aux
    from .physics import fluid

    start, end = out_y[0], out_y[-1]
    t_rev = end[STATE.T]
    m_born = start[STATE.MS]  # the newborn pocket: inlet gas in the dead volume
    m_in = end[STATE.M_IN] + m_born
    m_out = end[STATE.M_OUT] + end[STATE.MD]  # the residual in the closing discharge dead volume goes out too

    # first law of the two chambers over the revolution: ΔU + W = H_in − H_out + Q
    def u(m, rho, T):
        return m * fluid.state(s.tab, rho, T)[fluid.IU]

    v_s0, v_d0 = out_aux[0, AUX.VS], out_aux[0, AUX.VD]
    v_s1, v_d1 = out_aux[-1, AUX.VS], out_aux[-1, AUX.VD]
    u0 = u(start[STATE.MS], start[STATE.MS] / v_s0, start[STATE.TS]) + u(
        start[STATE.MD], start[STATE.MD] / v_d0, start[STATE.TD]
    )
    u1 = u(end[STATE.MS], end[STATE.MS] / v_s1, end[STATE.TS]) + u(end[STATE.MD], end[STATE.MD] / v_d1, end[STATE.TD])
    h_net = end[STATE.H_IN] - end[STATE.H_OUT]
    w_ind = end[STATE.W_GAS]
    q = end[STATE.Q]
    energy_err = (u1 - u0 + w_ind - h_net - q) / max(abs(w_ind), abs(q), 1e-12)
    w_shaft = end[STATE.W_LOAD]
    dh_is = fluid.isentropic_enthalpy_drop(s.tab, s.p_in, s.t_in, s.p_out)  # J/kg, ideal work per kg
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
