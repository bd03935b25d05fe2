"""Periodic steady state of the expander: revolutions are run until they repeat (PHYSICS.md §6).

One revolution integrates both chambers from θ = 0 to 2π. At 2π the vane passes the
tangency line: the suction pocket becomes the discharge chamber of the next revolution
and a new pocket is born with inlet gas in the dead volume V₀ (PHYSICS.md §2). The run
stops when the change still to come (estimated from the cycle-to-cycle changes of the
revolution's books, mean speed, end speed and output-torque extremes, and with a clearance
of the knock pattern; see :meth:`Revolution.marks` and :func:`_distance_to_periodic`) is
below ``steady_tol``; the number of revolutions and that residual are reported.
"""

from __future__ import annotations

import time

import numpy as np

from . import fluid
from . import kernel as K
from .contact import damping_ratio
from .flows import tangency_seal_length
from .geometry import TWO_PI, chamber_volumes, kinematic_ratio
from .integrator import integrate
from .parameters import P_ATM_BAR, Parameters
from .result import PhysicsError, Result

#: Output rows per revolution (1° steps, 0..360° inclusive).
N_OUT = 360


class ConvergenceError(RuntimeError):
    """The periodic steady state was not reached (or the integration failed).

    Attributes: ``residual`` (estimated distance to the periodic state when it stopped),
    ``revolutions``.
    """

    def __init__(self, message, residual=float("nan"), revolutions=0):
        super().__init__(message)
        self.residual = residual
        self.revolutions = revolutions


class Setup:
    """SI quantities and the parameter vector derived from :class:`Parameters` (internal)."""

    def __init__(self, p: Parameters):
        self.params = p
        self.tab = fluid.tables(p.gas)
        mm = 1e-3
        self.r_r, self.r_c = p.rotor_radius_mm * mm, p.cylinder_radius_mm * mm
        self.length, self.t_vane = p.chamber_length_mm * mm, p.vane_thickness_mm * mm
        self.v0 = p.dead_volume_cm3 * 1e-6
        self.p_in = (P_ATM_BAR + p.inlet_pressure_bar_g) * 1e5
        self.p_out = p.outlet_pressure_bar * 1e5
        self.t_in = p.inlet_temperature_K
        self.t_out = p.inlet_temperature_K  # outlet reservoir (ambient) for backflow: assumption
        self.rho_in = fluid.density_from_pT(self.p_in, self.t_in, p.gas)
        self.rho_out = fluid.density_from_pT(self.p_out, self.t_out, p.gas)
        self.h_in = fluid.state(self.tab, self.rho_in, self.t_in)[fluid.IH]
        self.h_out = fluid.state(self.tab, self.rho_out, self.t_out)[fluid.IH]
        self.omega_set = p.speed_rpm * TWO_PI / 60.0
        # i_rotor, i_cyl: the members on the expander side of the torque transducer (the
        # flywheel sits there, paper §5.2); the motor rotor J_m lies beyond it and adds to
        # the shaft member only in the equation of motion (PHYSICS.md §5)
        fw = p.flywheel_inertia_kgm2
        self.i_rotor = p.rotor_inertia_kgm2 + (fw if p.variant == "I" else 0.0)
        self.i_cyl = p.cylinder_inertia_kgm2 + (fw if p.variant == "II" else 0.0)
        j_m = p.motor_inertia_kgm2
        # with a slot clearance the motor rotor sits behind the transducer coupling's
        # compliance (its own degree of freedom): a vane impact (≈ 3 kHz) is far above the
        # coupling's resonance (≈ 0.2-0.5 kHz) and does not shake the motor rotor. The rigid
        # vane has no such excitation: there J_m is coupled rigidly (PHYSICS.md §5).
        self.coupled = p.slot_clearance_mm > 0.0 and j_m > 0.0 and p.load == "motor"
        self.p_back = (p.outlet_pressure_bar if p.slot_back_pressure_bar is None else p.slot_back_pressure_bar) * 1e5

        P = np.zeros(K.N_PARAM)
        P[K.P_RR], P[K.P_RC], P[K.P_L], P[K.P_TV], P[K.P_V0] = (
            self.r_r, self.r_c, self.length, self.t_vane, self.v0)  # fmt: skip
        deg = np.pi / 180.0
        P[K.P_AIN] = p.inlet_area_mm2 * 1e-6
        P[K.P_THIO] = p.inlet_open_deg * deg
        P[K.P_THIC] = p.inlet_cutoff_deg * deg
        P[K.P_AD] = p.discharge_area_mm2 * 1e-6
        P[K.P_RAMP] = p.port_ramp_deg * deg
        P[K.P_PIN], P[K.P_TIN], P[K.P_HIN] = self.p_in, self.t_in, self.h_in
        P[K.P_POUT], P[K.P_TOUT], P[K.P_HOUT] = self.p_out, self.t_out, self.h_out
        P[K.P_LEAK] = {"none": K.LEAK_NONE, "fanno": K.LEAK_FANNO, "nozzle": K.LEAK_NOZZLE}[p.leakage_model]
        P[K.P_GAPR] = p.radial_gap_um * 1e-6
        P[K.P_GAPE] = p.end_gap_um * 1e-6
        P[K.P_CDLEAK] = p.leak_flow_coefficient
        P[K.P_LTAN] = tangency_seal_length(P[K.P_GAPR], self.r_r, self.r_c)
        P[K.P_HT] = 1.0 if p.heat_transfer else 0.0
        P[K.P_TWALL] = p.wall_temperature_K
        P[K.P_XI], P[K.P_ZETA] = p.friction_xi, p.friction_zeta_Nms
        P[K.P_FSIGNED] = 1.0 if p.friction_form == "paper" else 0.0
        P[K.P_LOADKIND] = K.LOAD_MOTOR if p.load == "motor" else K.LOAD_CONSTANT_SPEED
        P[K.P_W0] = self.omega_set
        rigid_jm = 0.0 if self.coupled else j_m
        P[K.P_IR] = self.i_rotor + (rigid_jm if p.variant == "I" else 0.0)
        P[K.P_IC] = self.i_cyl + (rigid_jm if p.variant == "II" else 0.0)
        P[K.P_JM] = j_m
        if self.coupled:
            shaft = self.i_rotor if p.variant == "I" else self.i_cyl
            j_eff = j_m * shaft / (j_m + shaft)
            P[K.P_COUPLED] = 1.0
            P[K.P_KT] = p.coupling_stiffness_Nm_rad
            P[K.P_CT] = 2.0 * p.coupling_damping_ratio * np.sqrt(p.coupling_stiffness_Nm_rad * j_eff)
        P[K.P_PBACK] = self.p_back
        P[K.P_VARIANT] = 1.0 if p.variant == "I" else 2.0
        P[K.P_A1 : K.P_A1 + 6] = [p.motor_a1, p.motor_a2, p.motor_a3, p.motor_a4, p.motor_a5, p.motor_a6]
        P[K.P_CLEAR] = 0.5 * p.slot_clearance_mm * mm  # c: the gap on each side
        P[K.P_KC] = p.contact_stiffness_N_m
        P[K.P_ZETAC] = damping_ratio(p.contact_restitution)
        self.P = P
        self.clearance = p.slot_clearance_mm > 0.0
        # error-scale floors: newborn pocket mass, inlet temperature, set speed
        self.k0 = kinematic_ratio(0.0, self.r_r, self.r_c)
        m0 = self.rho_in * self.v0
        self.floor = np.array([m0, self.t_in, m0, self.t_in, self.omega_set, 1e-6, self.omega_set, 1e-4,
                               self.omega_set])  # fmt: skip
        self.n_dyn = K.N_DYN_CLEARANCE if p.slot_clearance_mm > 0.0 else K.N_DYN_RIGID
        # the shaft member turns at the set speed (Type-II: the cylinder, ω = ω_c / k)
        self.omega_start = (
            self.omega_set / self.k0 if p.variant == "II" and p.load == "constant_speed" else self.omega_set
        )

    def volumes_at_zero(self):
        v_s, _, v_d, _ = chamber_volumes(0.0, self.r_r, self.r_c, self.length, self.t_vane, self.v0)
        return v_s, v_d


def _initial_state(s: Setup):
    v_s, v_d = s.volumes_at_zero()
    y = np.zeros(K.N_STATE)
    y[K.Y_MS], y[K.Y_TS] = s.rho_in * v_s, s.t_in
    y[K.Y_MD], y[K.Y_TD] = s.rho_out * v_d, s.t_in  # first guess: an expanded pocket at the outlet
    y[K.Y_W] = s.omega_start
    y[K.Y_WC] = s.omega_start * s.k0
    y[K.Y_WM] = y[K.Y_WC] if s.params.variant == "II" else y[K.Y_W]  # the motor turns with the shaft
    return y


def _next_state(s: Setup, y_end):
    """Start of the next revolution: the suction pocket becomes the discharge chamber."""
    v_s, _ = s.volumes_at_zero()
    y = np.zeros(K.N_STATE)
    y[K.Y_MS], y[K.Y_TS] = s.rho_in * v_s, s.t_in
    y[K.Y_MD], y[K.Y_TD] = y_end[K.Y_MS], y_end[K.Y_TS]
    y[K.Y_W] = y_end[K.Y_W]
    y[K.Y_PHI], y[K.Y_WC] = y_end[K.Y_PHI], y_end[K.Y_WC]
    y[K.Y_PSI], y[K.Y_WM] = y_end[K.Y_PSI], y_end[K.Y_WM]
    return y


#: Most knocks stored per revolution (more are counted, not stored).
MAX_EVENTS = 256


class Revolution:
    """Output of one integrated revolution (internal)."""

    def __init__(self, out_y, out_aux, n_steps, h, events, n_events, f_max, t_max, t_min):
        self.y, self.aux, self.n_steps, self.h = out_y, out_aux, n_steps, h
        self.events, self.n_events, self.f_max = events, n_events, f_max
        self.t_max, self.t_min = t_max, t_min  # output torque extremes at every step end (N·m)

    def marks(self, s: Setup):
        """Quantities whose repetition defines the periodic state, with their scales.

        ``books``: integrals over the revolution (inlet mass, indicated and shaft work, time)
        and the end speed. Not the end state of the pocket: it carries the step-size noise of
        the stiff, nearly empty discharge chamber (~5e-4 relative at rtol 1e-5), the
        integrals do not (~1e-6). For the rigid vane also the output-torque extremes, on the
        scale of the torque swing. ``knocks`` (clearance only, a separate verdict): the knock
        count, the end position of the vane in its slot (on the scale of the gap) and the end
        cylinder speed. Not the torque extremes: with knocking they are spikes whose sampled
        height jitters with the steps.
        """
        end = self.y[-1]
        swing = max(self.t_max - self.t_min, 1e-6)
        books = [end[K.A_MIN], end[K.A_WGAS], end[K.A_LOAD], end[K.Y_W], end[K.Y_T]]
        books_scale = [abs(end[K.A_MIN]), abs(end[K.A_WGAS]) + 1e-3, abs(end[K.A_WGAS]) + 1e-3, abs(end[K.Y_W]),
                       end[K.Y_T]]  # fmt: skip
        torque, torque_scale = [self.t_max, self.t_min], [swing, swing]
        if not s.clearance:
            return (np.array(books + torque), np.array(books_scale + torque_scale)), None
        gap_angle = s.P[K.P_CLEAR] / s.r_c
        knocks = [float(self.n_events), end[K.Y_PHI], end[K.Y_WC]]
        knocks_scale = [0.5, gap_angle, abs(end[K.Y_W])]
        return (np.array(books), np.array(books_scale)), (np.array(knocks), np.array(knocks_scale))


def run_revolution(s: Setup, y0, h_init=1e-3, revolution=0) -> Revolution:
    """Integrate one revolution from ``y0``."""
    out_y = np.empty((N_OUT + 1, K.N_STATE))
    out_aux = np.empty((N_OUT + 1, K.N_AUX))
    events = np.zeros((MAX_EVENTS, 2))
    status, n_steps, n_rej, h, n_ev, f_max, t_max, t_min = integrate(
        y0, TWO_PI, N_OUT, s.P, s.tab.grid, s.tab.props, s.tab.transport,
        s.params.rtol, s.floor, s.n_dyn, h_init, out_y, out_aux, events,
    )  # fmt: skip
    if status != 0:
        what = "a chamber state or the speed left its physical range" if status == 1 else "the step size underflowed"
        raise ConvergenceError(
            f"integration failed in revolution {revolution}: {what} (if the speed fell to zero the expander "
            "stalls: the gas torque cannot drive this load and inertia)",
            revolutions=revolution,
        )
    ev = events[: min(n_ev, MAX_EVENTS)].copy()
    return Revolution(out_y, out_aux, n_steps, h, ev, n_ev, f_max, t_max, t_min)


#: With a clearance, a run whose books have settled to this multiple of ``steady_tol`` but
#: whose knock pattern has not is reported as not periodic; anything worse raises.
NOT_PERIODIC_BOOKS_FACTOR = 100.0


def _change(new, old):
    return float(np.max(np.abs(new[0] - old[0]) / new[1]))


def _distance_to_periodic(change, last_change):
    """Estimated remaining change to the periodic state, from two cycle-to-cycle changes.

    Where the changes shrink geometrically by q = change/last_change < 0.5, the rest of the
    series sums to change·q/(1 − q) (Aitken), less than the last change; otherwise (slow or
    noisy convergence) the last change itself. q is taken as at least 0.2: the ratio
    wanders from one revolution to the next (0.02-0.13 measured at the defaults), and a
    lucky small one must not stop the run early. Saves a revolution in most runs (≈ 20 %).
    """
    if last_change is None or last_change <= 0.0:
        return change
    q = max(change / last_change, 0.2)
    return change * q / (1.0 - q) if q < 0.5 else change


#: Accuracy control: a run whose mass or energy books do not close at the requested ``rtol``
#: is run again with ``rtol`` divided by RTOL_TIGHTEN, down to RTOL_FLOOR, before it is
#: refused (e.g. an early cut-off at 3 bar(g): 1.05 % at rtol 1e-5, 0.00 % at 1e-7).
RTOL_TIGHTEN = 10.0
RTOL_FLOOR = 1e-8
RTOL_RETRIES = 6


def simulate(params: Parameters | None = None) -> Result:
    """Periodic steady state of one operating point (see :func:`simulate_at_rtol`).

    Where the result's books do not close at ``params.rtol`` (a :class:`PhysicsError` from
    :meth:`Result.check` about the mass or energy books), the run is repeated with a tighter
    tolerance (``rtol / 10`` each time, down to 1e-8) before it is refused; ``summary["rtol_used"]``
    and ``summary["accuracy_retries"]`` say what was needed. Other errors are not retried.
    """
    p = params if params is not None else Parameters()
    if not isinstance(p, Parameters):
        raise TypeError("simulate() takes an rvmodel.Parameters")
    t0 = time.perf_counter()
    rtol = p.rtol
    for retry in range(RTOL_RETRIES + 1):
        try:
            res = simulate_at_rtol(p if rtol == p.rtol else p.replace(rtol=rtol))
        except PhysicsError as exc:
            if "books do not close" not in str(exc) or retry == RTOL_RETRIES or rtol / RTOL_TIGHTEN < RTOL_FLOOR:
                raise PhysicsError(f"{exc} (after tightening rtol to {rtol:g})" if retry else str(exc)) from None
            rtol /= RTOL_TIGHTEN
            continue
        res.params = p
        res.summary.update(rtol_used=float(rtol), accuracy_retries=retry, runtime_s=time.perf_counter() - t0)
        return res
    raise AssertionError("unreachable")


def simulate_at_rtol(params: Parameters | None = None) -> Result:
    """Periodic steady state of one operating point.

    Parameters
    ----------
    params : Parameters, optional (defaults: the paper's prototype at 3 bar(g), 240 rpm)

    Returns
    -------
    Result with ``.frame`` (one row per crank angle degree), ``.summary`` and ``.to_csv``.
    With a slot clearance whose knocking does not settle into a repeating pattern within
    ``max_revolutions`` (chaotic knocking) while the cycle's books (mass, work, speed) have
    settled to within NOT_PERIODIC_BOOKS_FACTOR × steady_tol, the result says so:
    ``summary["periodic"]`` is False and ``summary["peak_output_torque_spread_Nm"]`` gives
    the range of the peak over the last revolutions; the frame is then the last
    revolution, one of many different ones.

    Raises
    ------
    ValueError  for invalid parameters (raised by :class:`Parameters`).
    ConvergenceError  if the revolutions do not repeat within ``max_revolutions`` (for a
        clearance: if the books do not settle either) or the integration fails (e.g. the
        expander stalls); the message and ``.residual`` carry the residual.
    """
    t0 = time.perf_counter()
    p = params if params is not None else Parameters()
    if not isinstance(p, Parameters):
        raise TypeError("simulate() takes an rvmodel.Parameters")
    s = Setup(p)
    y0 = _initial_state(s)
    motor = p.load == "motor"
    prev = None
    res_books = res_knocks = np.inf
    last_change = None
    h = 1e-3
    steps = 0
    peaks = []
    for rev in range(1, p.max_revolutions + 1):  # noqa: B007 (rev is reported after the loop)
        try:
            r = run_revolution(s, y0, h, rev)
        except ConvergenceError as exc:
            exc.residual = res_books  # the last cycle-to-cycle change before the failure
            raise
        h = r.h
        steps += r.n_steps
        books, knocks = r.marks(s)
        peaks.append(r.t_max)
        omega_mean = TWO_PI / books[0][4]
        speed_error = abs(omega_mean - s.omega_set) / s.omega_set if motor else 0.0
        if prev is not None:
            change = max(_change(books, prev[0]), speed_error)
            res_books = _distance_to_periodic(change, last_change)
            last_change = change
            res_knocks = _change(knocks, prev[1]) if knocks is not None else 0.0
        if motor:
            # the frequency controller: shift the zero-torque speed until the mean speed is the set one
            s.P[K.P_W0] += s.omega_set - omega_mean
        if max(res_books, res_knocks) < p.steady_tol:
            break
        prev = (books, knocks)
        y0 = _next_state(s, r.y[-1])
        if motor:
            # start the next revolution on the corrected speed level too, so that the speed
            # profile does not have to drift there through the shaft inertia (a flywheel)
            y0[K.Y_W] *= s.omega_set / omega_mean
            y0[K.Y_WC] *= s.omega_set / omega_mean
            y0[K.Y_WM] *= s.omega_set / omega_mean
    periodic = max(res_books, res_knocks) < p.steady_tol
    if not periodic and not (s.clearance and res_books < NOT_PERIODIC_BOOKS_FACTOR * p.steady_tol):
        raise ConvergenceError(
            f"no periodic steady state after {p.max_revolutions} revolutions "
            f"(residual {res_books:.3g} > steady_tol {p.steady_tol:g})",
            residual=res_books, revolutions=p.max_revolutions,
        )  # fmt: skip
    if motor:
        s.P[K.P_W0] -= s.omega_set - omega_mean  # report the zero-torque speed actually used
    tail = peaks[-5:]
    extra = dict(
        periodic=bool(periodic),
        peak_output_torque_spread_Nm=float(max(tail) - min(tail)) if not periodic else 0.0,
    )
    residual = max(res_books, res_knocks)
    return Result.from_run(s, r, rev, residual, steps, time.perf_counter() - t0, extra)
