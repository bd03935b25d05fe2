"""Periodic steady state of the expander: revolutions are run until they repeat (docs/model.md §6).

One revolution integrates both chambers from θ = 0 to 2π. At 2π the vane passes the
tangency line: the suction pocket becomes the discharge chamber of the next revolution
and a new pocket is born with inlet gas in the dead volume V₀ (docs/model.md §2). The run
stops when the change still to come (estimated from the cycle-to-cycle changes of the
revolution's books, mean speed, end speed and output-torque extremes, and with a clearance
of the knock pattern; see :func:`marks` and :func:`_distance_to_periodic`) is below
``steady_tol``; the number of revolutions and that residual are reported. The last
revolution is handed to :class:`rvmodel.Result` as a public record, :class:`rvmodel.run.Run`.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from . import _aside
from .cancel import CancelToken, RunCancelled, RunTimeout, timeout_message
from .numerics import expander
from .numerics import rosenbrock as I
from .numerics.bdf import integrate_bdf
from .numerics.layout import (
    AUX,
    COUNT,
    EXTREME,
    FRICTION,
    LEAK,
    LOAD,
    N_AUX,
    N_DYN_CLEARANCE,
    N_DYN_RIGID,
    N_STATE,
    PARAM,
    PARAM_TABLE,
    STATE,
    STATE_TABLE,
    STATUS,
    SWITCH,
    VARIANT,
    pack,
)  # fmt: skip
from .numerics.problem import outputs, settings
from .parameters import P_ATM_BAR, Parameters
from .physics import fluid
from .physics.contact import damping_ratio
from .physics.flows import tangency_seal_length
from .physics.geometry import TWO_PI, chamber_volumes, kinematic_ratio
from .result import PhysicsError, Result
from .run import Run

#: Output rows per revolution (1° steps, 0..360° inclusive).
N_OUT = 360
#: The integration method: the variable-order BDF (rvmodel.numerics.bdf), chosen on the measurements
#: in docs/numerics.md (NR-2): a default revolution takes 4 508 right-hand sides
#: against Rodas4's 9 232 (about half the time), within the same bounds of the LSODA reference
#: (tests/test_bdf.py). Its revolutions repeat only to 1-5e-5 in the cycle's marks (Rodas4's
#: to 1e-6-1e-5), a factor 2-5 below the default steady_tol; a tighter steady_tol is reached
#: by tightening rtol (simulate's noise retry). "rodas4" (the default before) is as accurate
#: and repeats better; "ros2" is the method before Rodas4, kept for the warm-up and the
#: benchmark; "rodas5p" for comparisons.
DEFAULT_METHOD = "bdf"
METHODS = ("rodas4", "bdf", "rodas5p", "ros2")
#: Hold the flows' directions over each step (rosenbrock, "Flow reversals"); False only to
#: compare (the benchmark's "free flows" line).
HOLD_FLOWS = True


class ConvergenceError(RuntimeError):
    """The periodic steady state was not reached (or the integration failed).

    Attributes: ``residual`` (estimated distance to the periodic state when it stopped),
    ``revolutions``, ``noise_limited`` (the revolutions repeated only to the integration
    noise of a tolerance too coarse for ``steady_tol``: a tighter ``rtol`` can reach it) and
    ``rhs_evaluations`` (what the run had cost when it stopped).
    """

    def __init__(self, message, residual=float("nan"), revolutions=0, noise_limited=False, rhs_evaluations=0):
        super().__init__(message)
        self.residual = residual
        self.revolutions = revolutions
        self.noise_limited = noise_limited
        self.rhs_evaluations = rhs_evaluations


class RunStopped(RuntimeError):
    """The integration was stopped from outside (its ``stop`` flag was set)."""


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
        # the shaft member only in the equation of motion (docs/model.md §5)
        fw = p.flywheel_inertia_kgm2
        self.i_rotor = p.rotor_inertia_kgm2 + (fw if p.variant == "I" else 0.0)
        self.i_cyl = p.cylinder_inertia_kgm2 + (fw if p.variant == "II" else 0.0)
        j_m = p.motor_inertia_kgm2
        # with a slot clearance the motor rotor sits behind the transducer coupling's
        # compliance (its own degree of freedom): a vane impact (≈ 3 kHz) is far above the
        # coupling's resonance (≈ 0.2-0.5 kHz) and does not shake the motor rotor. The rigid
        # vane has no such excitation: there J_m is coupled rigidly (docs/model.md §5).
        self.coupled = p.slot_clearance_mm > 0.0 and j_m > 0.0 and p.load == "motor"
        self.p_back = (p.outlet_pressure_bar if p.slot_back_pressure_bar is None else p.slot_back_pressure_bar) * 1e5

        deg = np.pi / 180.0
        gap_r = p.radial_gap_um * 1e-6
        a = (p.motor_a1, p.motor_a2, p.motor_a3, p.motor_a4, p.motor_a5, p.motor_a6)
        rigid_jm = 0.0 if self.coupled else j_m
        shaft = self.i_rotor if p.variant == "I" else self.i_cyl
        j_eff = j_m * shaft / (j_m + shaft) if self.coupled else 0.0
        k_t = p.coupling_stiffness_Nm_rad if self.coupled else 0.0
        values = dict(
            RR=self.r_r, RC=self.r_c, L=self.length, TV=self.t_vane, V0=self.v0,
            AIN=p.inlet_area_mm2 * 1e-6, THIO=p.inlet_open_deg * deg, THIC=p.inlet_cutoff_deg * deg,
            AD=p.discharge_area_mm2 * 1e-6, RAMP=p.port_ramp_deg * deg,
            PIN=self.p_in, TIN=self.t_in, HIN=self.h_in, POUT=self.p_out, TOUT=self.t_out, HOUT=self.h_out,
            LEAK=getattr(LEAK, p.leakage_model.upper()), GAPR=gap_r, GAPE=p.end_gap_um * 1e-6,
            CDLEAK=p.leak_flow_coefficient, LTAN=tangency_seal_length(gap_r, self.r_r, self.r_c),
            HT=SWITCH.ON if p.heat_transfer else SWITCH.OFF, TWALL=p.wall_temperature_K,
            XI=p.friction_xi, ZETA=p.friction_zeta_Nms, FRICTION=getattr(FRICTION, p.friction_form.upper()),
            LOAD=getattr(LOAD, p.load.upper()), W0=self.omega_set,
            IR=self.i_rotor + (rigid_jm if p.variant == "I" else 0.0),
            IC=self.i_cyl + (rigid_jm if p.variant == "II" else 0.0),
            VARIANT=getattr(VARIANT, p.variant), CLEAR=0.5 * p.slot_clearance_mm * mm,  # c: the gap on each side
            KC=p.contact_stiffness_N_m, ZETAC=damping_ratio(p.contact_restitution), JM=j_m, PBACK=self.p_back,
            COUPLED=SWITCH.ON if self.coupled else SWITCH.OFF, KT=k_t,
            CT=2.0 * p.coupling_damping_ratio * np.sqrt(k_t * j_eff) if self.coupled else 0.0,
            **{f"A{i + 1}": ai for i, ai in enumerate(a)},
        )  # fmt: skip
        #: the parameter vector (layout.PARAM); PARAM.W0 holds the set speed, the motor's
        #: zero-torque speed of each revolution is the controller's (see simulate)
        P = pack(PARAM_TABLE, values)
        self.P = P
        self.clearance = p.slot_clearance_mm > 0.0
        # error-scale floors: newborn pocket mass, inlet temperature, set speed
        self.k0 = kinematic_ratio(0.0, self.r_r, self.r_c)
        m0 = self.rho_in * self.v0
        floors = dict(MS=m0, TS=self.t_in, MD=m0, TD=self.t_in, W=self.omega_set, PHI=1e-6, WC=self.omega_set,
                      PSI=1e-4, WM=self.omega_set)  # fmt: skip
        self.floor = np.array([floors[row[0]] for row in STATE_TABLE[:N_DYN_CLEARANCE]])
        self.n_dyn = N_DYN_CLEARANCE if p.slot_clearance_mm > 0.0 else N_DYN_RIGID
        # the shaft member turns at the set speed (Type-II: the cylinder, ω = ω_c / k)
        self.omega_start = (
            self.omega_set / self.k0 if p.variant == "II" and p.load == "constant_speed" else self.omega_set
        )

    def breaks(self):
        """Angles (rad) in (0, 2π) where a port schedule has a corner: the steps end there."""
        th_o, th_c, r = self.P[PARAM.THIO], self.P[PARAM.THIC], self.P[PARAM.RAMP]
        corners = {th_o, th_o + r, th_c - r, th_c, r, TWO_PI - r}
        return np.array(sorted(x for x in corners if 0.0 < x < TWO_PI))

    def volumes_at_zero(self):
        v_s, _, v_d, _ = chamber_volumes(0.0, self.r_r, self.r_c, self.length, self.t_vane, self.v0)
        return v_s, v_d


def _newborn_pocket(s: Setup, y):
    """The hand-over rule at θ = 0: the new suction pocket holds inlet gas in its volume (docs/model.md §2)."""
    v_s, _ = s.volumes_at_zero()
    y[STATE.MS], y[STATE.TS] = s.rho_in * v_s, s.t_in


def _initial_state(s: Setup):
    _, v_d = s.volumes_at_zero()
    y = np.zeros(N_STATE)
    _newborn_pocket(s, y)
    y[STATE.MD], y[STATE.TD] = s.rho_out * v_d, s.t_in  # first guess: an expanded pocket at the outlet
    y[STATE.W] = s.omega_start
    y[STATE.WC] = s.omega_start * s.k0
    y[STATE.WM] = y[STATE.WC] if s.params.variant == "II" else y[STATE.W]  # the motor turns with the shaft
    return y


def _next_state(s: Setup, y_end):
    """Start of the next revolution: the suction pocket becomes the discharge chamber."""
    y = np.zeros(N_STATE)
    _newborn_pocket(s, y)
    y[STATE.MD], y[STATE.TD] = y_end[STATE.MS], y_end[STATE.TS]
    y[STATE.W] = y_end[STATE.W]
    y[STATE.PHI], y[STATE.WC] = y_end[STATE.PHI], y_end[STATE.WC]
    y[STATE.PSI], y[STATE.WM] = y_end[STATE.PSI], y_end[STATE.WM]
    if s.params.load == "constant_speed" and not s.clearance:
        # the ideal controller holds the shaft speed exactly: the integration's drift of the
        # rotor speed over a revolution (to the step tolerance) is not carried into the next
        y[STATE.W] = s.omega_start
    return y


#: Most knocks stored per revolution (more are counted, not stored).
MAX_EVENTS = 256
#: Attempted steps recorded per revolution in ``Run.trace`` (angle, step, error, worst state).
MAX_TRACE = 20000


def _method_name(method):
    """The method's name (DEFAULT_METHOD for None); ValueError for a name not in METHODS."""
    name = DEFAULT_METHOD if method is None else method
    if name not in METHODS:
        raise ValueError(f"unknown integration method {name!r} (one of {', '.join(METHODS)})")
    return name


def run_revolution(s: Setup, y0, omega_zero=None, h_init=1e-3, revolution=0, rtol=None, method=None,
                   stop=None, hold_flows=None) -> Run:  # fmt: skip
    """Integrate one revolution from ``y0`` (state at θ = 0) and return its record.

    ``omega_zero``: the motor's zero-torque speed for this revolution (rad/s; default the set
    speed); ``rtol`` and ``method`` default to the parameters' and DEFAULT_METHOD; ``stop``:
    an int64 array (1,) checked once per step, non-zero stops the integration (RunStopped);
    ``hold_flows``: hold the flows' directions over each step (rosenbrock, "Flow reversals";
    default HOLD_FLOWS).
    """
    P = s.P.copy()
    P[PARAM.W0] = s.omega_set if omega_zero is None else omega_zero
    rtol = s.params.rtol if rtol is None else rtol
    name = _method_name(method)
    hold_flows = HOLD_FLOWS if hold_flows is None else hold_flows
    out_y = np.empty((N_OUT + 1, N_STATE))
    out_aux = np.empty((N_OUT + 1, N_AUX))
    events = np.zeros((MAX_EVENTS, 2))
    counts = np.zeros(COUNT.N, dtype=np.int64)
    extremes = np.zeros(EXTREME.N)
    trace = np.full((MAX_TRACE, 4), np.nan)
    stop = np.zeros(1, dtype=np.int64) if stop is None else stop
    y0 = np.array(y0, dtype=float)
    if name == "bdf":  # on a cold start compiled by a second process (rvmodel._aside)
        if not _aside.wait(stop):
            raise RunStopped(f"stopped in revolution {revolution}")
    else:
        _aside.wait_rhs(stop)  # the right-hand side that process compiled first
    st = settings(TWO_PI, N_OUT, rtol, s.floor, s.n_dyn, h_init, s.breaks(), hold_flows, stop)
    out = outputs(out_y, out_aux, events, counts, extremes, trace)
    args = expander.args(P, s.tab, s.n_dyn)
    if name == "bdf":
        status = integrate_bdf(y0, st, args, out)
    else:
        status = I.integrate(y0, st, args, I.method_args(I.METHOD_NAMES.get(name, I.METHOD_RODAS4)), out)
    if status == STATUS.STOPPED:
        raise RunStopped(f"stopped in revolution {revolution}")
    if status != STATUS.OK:
        what = ("a chamber state or the speed left its physical range" if status == STATUS.RANGE
                else "the step size underflowed")  # fmt: skip
        raise ConvergenceError(
            f"integration failed in revolution {revolution}: {what} (if the speed fell to zero the expander "
            "stalls: the gas torque cannot drive this load and inertia)",
            revolutions=revolution,
        )
    n_ev = int(counts[COUNT.EVENTS])
    n_try = int(counts[COUNT.STEPS] + counts[COUNT.REJECTED])
    return Run(
        setup=s, y0=y0, P=P, theta=np.linspace(0.0, TWO_PI, N_OUT + 1), y=out_y, aux=out_aux,
        events=events[: min(n_ev, MAX_EVENTS)].copy(), n_events=n_ev,
        counts={name.lower(): int(counts[i]) for i, name in enumerate(COUNT._fields[:-1])},
        f_max=float(extremes[EXTREME.F_MAX]), t_max=float(extremes[EXTREME.T_MAX]),
        t_min=float(extremes[EXTREME.T_MIN]), h_last=float(extremes[EXTREME.H_LAST]),
        method=name, rtol=float(rtol), trace=trace[: min(n_try, MAX_TRACE)].copy(),
    )  # fmt: skip


def marks(run: Run):
    """Quantities whose repetition defines the periodic state, with their scales.

    ``books``: integrals over the revolution (inlet mass, indicated and shaft work, time)
    and the end speed. Not the end state of the pocket: it carries the step-size noise of
    the stiff, nearly empty discharge chamber (~5e-4 relative at rtol 1e-5), the integrals
    do not (~1e-6). For the rigid vane also the output-torque extremes, on the scale of the
    torque swing. ``knocks`` (clearance only, a separate verdict): the knock count, the end
    position of the vane in its slot (on the scale of the gap) and the end cylinder speed.
    Not the torque extremes: with knocking they are spikes whose sampled height jitters with
    the steps.
    """
    end = run.y[-1]
    swing = max(run.t_max - run.t_min, 1e-6)
    w_gas = end[STATE.W_GAS]
    books = [end[STATE.M_IN], w_gas, end[STATE.W_LOAD], end[STATE.W], end[STATE.T]]
    books_scale = [abs(end[STATE.M_IN]), abs(w_gas) + 1e-3, abs(w_gas) + 1e-3, abs(end[STATE.W]), end[STATE.T]]
    if not run.setup.clearance:
        torque, torque_scale = [run.t_max, run.t_min], [swing, swing]
        return (np.array(books + torque), np.array(books_scale + torque_scale)), None
    gap_angle = run.P[PARAM.CLEAR] / run.setup.r_c
    knocks = [float(run.n_events), end[STATE.PHI], end[STATE.WC]]
    knocks_scale = [0.5, gap_angle, abs(end[STATE.W])]
    return (np.array(books), np.array(books_scale)), (np.array(knocks), np.array(knocks_scale))


def _advance(s: Setup, run: Run, omega_zero: float):
    """Start state and motor setting of the next revolution after ``run``.

    Returns (y0, omega_zero, omega_mean): the suction pocket becomes the discharge chamber;
    under the motor load the frequency controller shifts the zero-torque speed until the
    mean speed is the set one, and the next revolution starts on the corrected speed level
    too, so that the speed profile does not have to drift there through the shaft inertia.
    """
    omega_mean = TWO_PI / run.y[-1][STATE.T]
    y0 = _next_state(s, run.y[-1])
    if s.params.load == "motor":
        omega_zero += s.omega_set - omega_mean
        for i in (STATE.W, STATE.WC, STATE.WM):
            y0[i] *= s.omega_set / omega_mean
    return y0, omega_zero, omega_mean


#: Warm-up: a cold start under the motor load first runs revolutions with a cheap, loose
#: method (ROS2, a W-method that keeps its Jacobian for a few steps) until the mean speed of
#: one is within WARMUP_TOL of the set speed, at most WARMUP_MAX. They bring the speed level
#: and the motor's setting, the slowest marks, close to the periodic state; the stopping
#: rule then judges only the revolutions at the requested method and rtol, so the result is
#: that of a run without warm-up to within steady_tol (tests/test_solver.py). One warm-up
#: revolution is best (measured with Rodas4 at the prototype, Type-II at 2 bar(g) and
#: 120 rpm, a 0.01 kg·m² flywheel, 120 rpm, 360 rpm at 2 bar(g) and a 20 µm clearance:
#: 344 k / 307 k / 325 k right-hand sides in all with no / one / two). Its tolerance
#: matters little to where the accurate revolutions start (its mean speed is 6 % off the set
#: one from a cold start at any of them) but much to what it costs: ROS2 from a cold start
#: takes 6 400 right-hand sides at rtol 1e-3, 4 200 at 3e-3 and 1 450 at 1e-2. Whole points
#: with BDF (right-hand sides at WARMUP_RTOL 1e-3 / 3e-3 / 1e-2): prototype 20 816 / 18 741 /
#: 15 628, Type-II 2 bar(g) 120 rpm 22 182 / 20 455 / 20 286, flywheel 24 699 / 20 832 /
#: 20 029, 120 rpm 26 632 / 24 402 / 20 069, 360 rpm 2 bar(g) 16 077 / 14 853 / 14 459.
#: With a slot clearance the warm-up runs on the rigid vane (the same machine with no slot
#: gap) and hands its state over with the vane centred in its slot (:func:`_clearance_start`):
#: ROS2 resolves the contact ringing poorly and dearly (4 000-7 000 right-hand sides a
#: revolution at rtol 3e-3, and at 1e-2 a start that costs the accurate revolutions more
#: knocks), and the knock pattern is the accurate revolutions' to settle anyway. There a
#: second warm-up revolution saves an accurate one (WARMUP_MAX_CLEARANCE). Five clearance
#: cases (20 µm at 120 rpm 2 bar(g), at the prototype's point and Type-II; 50 µm at 120 rpm
#: 2 bar(g); 10 µm at 360 rpm), right-hand sides a point: two warm-up revolutions on the
#: clearance model at 3e-3 53 221, 38 873, 46 523, 78 948, 35 031 (252 596 in all; they had
#: beaten one, 312 175 against 369 294, before bdf.PEAK_BULGE); two on the rigid vane
#: 42 811, 31 715, 34 474, 75 108, 29 680 (213 788). For the rigid vane a second
#: warm-up revolution does not pay (1 300-2 700 more in four of the six cases above). At
#: constant speed (no speed or motor state to settle) the accurate revolutions converge in
#: two anyway: no warm-up there.
WARMUP_METHOD = "ros2"
WARMUP_RTOL = 1e-2
WARMUP_TOL = 1e-3
WARMUP_MAX = 1
WARMUP_MAX_CLEARANCE = 2
#: False: a clearance run warms up on its own model (the solver before; for the benchmark).
WARMUP_ON_RIGID_VANE = True


def _warms_up(p: Parameters) -> bool:
    """Whether a cold start of ``p`` runs warm-up revolutions: not at constant speed (nothing
    to settle) nor at an rtol no tighter than WARMUP_RTOL (nothing cheaper)."""
    return p.load == "motor" and p.rtol < WARMUP_RTOL


def _warm_up(s: Setup, y0, omega_zero: float, stop):
    """Cheap revolutions from a cold start (see WARMUP_METHOD); returns (y0, omega_zero, revolutions, steps, rhs).

    With a slot clearance they run on the rigid vane and ``y0`` is replaced by its cold
    start. A warm-up revolution that fails (a loose step can leave the physical range) ends
    the warm-up: the accurate revolutions then start from the last good state.
    """
    n = steps = rhs_calls = 0
    if not _warms_up(s.params):
        return y0, omega_zero, 0, 0, 0
    rigid = s.clearance and WARMUP_ON_RIGID_VANE
    sw = Setup(s.params.replace(slot_clearance_mm=0.0)) if rigid else s
    y = _initial_state(sw) if rigid else y0
    run = None  # the last warm-up revolution that did not fail
    for n in range(1, (WARMUP_MAX_CLEARANCE if s.clearance else WARMUP_MAX) + 1):
        try:
            run = run_revolution(sw, y, omega_zero, 1e-3, n, rtol=WARMUP_RTOL, method=WARMUP_METHOD, stop=stop)
        except ConvergenceError:
            n -= 1
            break
        steps += run.counts["steps"]
        rhs_calls += run.counts["rhs"]
        y, omega_zero, omega_mean = _advance(sw, run, omega_zero)
        if abs(omega_mean - s.omega_set) < WARMUP_TOL * s.omega_set:
            break
    if rigid:
        y = _clearance_start(s, y, run)
    return y, omega_zero, n, steps, rhs_calls


def _clearance_start(s: Setup, y_rigid, run):
    """The slot-clearance model's start from a rigid-vane state ``y_rigid`` at θ = 0.

    The gas and the rotor speed as they are; the vane centred in its slot (φ = 0); the
    cylinder at the rigid kinematics' speed k(0) ω; the motor rotor at the shaft's speed; the
    transducer coupling twisted to carry the transducer torque of the rigid revolution
    ``run`` at its end (ψ = M_t / K_t; untwisted without it or without a coupling).
    """
    y = np.array(y_rigid, dtype=float)
    y[STATE.PHI] = 0.0
    y[STATE.WC] = y[STATE.W] * s.k0
    y[STATE.WM] = y[STATE.WC] if s.params.variant == "II" else y[STATE.W]
    y[STATE.PSI] = run.aux[-1, AUX.LOAD] / s.P[PARAM.KT] if (s.coupled and run is not None) else 0.0
    return y


def warm_start(result: Result, params: Parameters):
    """Start state and motor setting (y0, omega_zero) for ``params`` from an earlier ``result``.

    The periodic state of a nearby operating point is a better first guess than the cold
    start (calibration, a dragged slider): the speeds are scaled to the new set speed and
    the motor's setting shifted by the change of the set speed. Returns None where the two
    runs do not share a state layout (a different variant, load or clearance switch).
    """
    run = getattr(result, "run", None)
    if run is None:
        return None
    old = run.setup.params
    same = (old.variant, old.load, old.slot_clearance_mm > 0.0) == (
        params.variant, params.load, params.slot_clearance_mm > 0.0)  # fmt: skip
    if not same:
        return None
    ratio = params.speed_rpm / old.speed_rpm
    y0 = run.y0.copy()
    for i in (STATE.W, STATE.WC, STATE.WM):
        y0[i] *= ratio
    omega_zero = run.P[PARAM.W0] + (params.speed_rpm - old.speed_rpm) * TWO_PI / 60.0
    return y0, float(omega_zero)


#: With a clearance, a run whose books have settled to this multiple of ``steady_tol`` but
#: whose knock pattern has not is reported as not periodic; anything worse raises.
NOT_PERIODIC_BOOKS_FACTOR = 100.0


def _change(new, old):
    return float(np.max(np.abs(new[0] - old[0]) / new[1]))


#: Smallest contraction ratio q trusted by :func:`_distance_to_periodic`. Measured against
#: runs at rtol 1e-8 and steady_tol 1e-6 (defaults, Type-II, flywheel 0.01 kg·m², 120 rpm
#: 2 bar(g), 360 rpm, 20 µm clearance, constant speed): 0.2 needs 4/5/6/4/4/5/2 revolutions,
#: 0.1 4/4/5/4/4/5/2, both within 9e-5 of the tight runs (peak torque, indicated work, mass
#: per revolution, mean speed; the integration error at rtol 1e-5 is most of it); 0.05 stops
#: one case early (1.5e-4).
Q_FLOOR = 0.1


def _distance_to_periodic(change, last_change):
    """Estimated remaining change to the periodic state, from two cycle-to-cycle changes.

    Where the changes shrink geometrically by q = change/last_change < 0.5, the rest of the
    series sums to change·q/(1 − q) (Aitken), less than the last change; otherwise (slow or
    noisy convergence) the last change itself. q is taken as at least Q_FLOOR: the ratio
    wanders from one revolution to the next (0.02-0.13 measured at the defaults), and a
    lucky small one must not stop the run early.
    """
    if last_change is None or last_change <= 0.0:
        return change
    q = max(change / last_change, Q_FLOOR)
    return change * q / (1.0 - q) if q < 0.5 else change


#: Accuracy control: a run whose mass or energy books do not close at the requested ``rtol``
#: is run again with ``rtol`` divided by RTOL_TIGHTEN, down to RTOL_FLOOR, before it is
#: refused (e.g. an early cut-off at 3 bar(g): 1.05 % at rtol 1e-5, 0.00 % at 1e-7).
RTOL_TIGHTEN = 10.0
RTOL_FLOOR = 1e-8
RTOL_RETRIES = 6
#: A run that does not reach the periodic state at an rtol above RTOL_NOISE_FACTOR ×
#: steady_tol, with a residual below RTOL_NOISE_RESIDUAL × rtol (its step noise exceeds the
#: cycle-to-cycle change it is judged by), is also retried tighter; at the defaults (rtol
#: 1e-5, steady_tol 1e-4) it is refused as before. BDF's revolutions repeat to 1-5 × rtol
#: (measured at 1e-5 in six cases, and 2.2 × at rtol 1e-2). Such a run stops once its
#: residual has stayed in that band for NOISE_STALL revolutions in a row rather than after
#: max_revolutions (steady_tol 1e-6 at the defaults: 7 revolutions at rtol 1e-5, then the
#: run at 1e-6, instead of 40 first).
RTOL_NOISE_FACTOR = 0.1
RTOL_NOISE_RESIDUAL = 10.0
NOISE_STALL = 5


def simulate(
    params: Parameters | None = None,
    *,
    method: str | None = None,
    stop=None,
    timeout_s: float | None = None,
    cancel: CancelToken | None = None,
    start: Result | None = None,
) -> Result:
    """Periodic steady state of one operating point (see :func:`simulate_at_rtol`).

    ``start``: an earlier Result of a nearby operating point to start from (fewer
    revolutions; see :func:`warm_start`). The result agrees with a cold start to within
    ``steady_tol``, but not bit for bit: sweeps that must not depend on their order do not
    use it.

    ``timeout_s``: a time budget (s); beyond it the run stops within a step and raises
    :class:`rvmodel.RunTimeout` ("this case needs more than … s; try …"). ``cancel``: an
    :class:`rvmodel.CancelToken`; its ``cancel()`` (any thread) stops the run with
    :class:`rvmodel.RunCancelled`. Both work through the integrator's ``stop`` flag (the
    token's ``flag`` array); a timer cancels the token with the reason "timeout".
    """
    if timeout_s is not None and not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
        raise ValueError(f"timeout_s = {timeout_s!r} must be a positive number of seconds")
    if timeout_s is None and cancel is None:
        return _simulate(params, method=method, stop=stop, start=start)
    if stop is not None:
        raise ValueError("give either stop or timeout_s / cancel, not both")
    token = cancel if cancel is not None else CancelToken()
    timer = None
    if timeout_s is not None:
        timer = threading.Timer(timeout_s, token.cancel, args=("timeout",))
        timer.daemon = True
        timer.start()
    try:
        if token.cancelled:
            raise RunCancelled("run cancelled before it started")
        return _simulate(params, method=method, stop=token.flag, start=start)
    except RunStopped as exc:
        if token.reason == "timeout":
            raise RunTimeout(timeout_message(timeout_s), timeout_s) from exc
        raise RunCancelled(str(exc)) from exc
    finally:
        if timer is not None:
            timer.cancel()


def _simulate(params: Parameters | None = None, *, method: str | None = None, stop=None, start=None) -> Result:
    """Periodic steady state of one operating point (see :func:`simulate_at_rtol`).

    Where the result's books do not close at ``params.rtol`` (a :class:`PhysicsError` from
    :meth:`Result.check` about the mass or energy books), the run is repeated with a tighter
    tolerance (``rtol / 10`` each time, down to 1e-8) before it is refused; ``summary["rtol_used"]``
    and ``summary["accuracy_retries"]`` (also ``"retries"``) say what was needed. So is a run
    whose revolutions repeat only to the integration noise of an ``rtol`` too coarse for
    ``steady_tol`` (above RTOL_NOISE_FACTOR × steady_tol; ConvergenceError.noise_limited);
    ``summary["rhs_evaluations"]`` then includes the revolutions given up. Other errors (a
    failed integration among them) are not retried.

    ``method``: the integration method (``"bdf"``, variable-order BDF, the default; ``"rodas4"``,
    the default before, about twice BDF's time a revolution, whose revolutions repeat to 1e-6-1e-5
    where BDF's repeat to 1-5e-5 and whose shaft speed under a constant-speed load holds to
    1e-8 within a revolution where BDF's drifts by ~1e-5; ``"rodas5p"``; ``"ros2"``, the
    method before Rodas4, for comparisons).
    An unknown name raises ValueError before anything runs. ``stop``: an int64 array (1,) the integrator
    checks once per step; setting it non-zero from another thread stops the run
    (:class:`RunStopped`). The result's ``run`` attribute is the record of the last
    revolution (:class:`rvmodel.run.Run`).
    """
    p = params if params is not None else Parameters()
    if not isinstance(p, Parameters):
        raise TypeError("simulate() takes an rvmodel.Parameters")
    _method_name(method)
    t0 = time.perf_counter()
    rtol = p.rtol
    spent = 0
    for retry in range(RTOL_RETRIES + 1):
        try:
            res = simulate_at_rtol(p if rtol == p.rtol else p.replace(rtol=rtol), method=method, stop=stop, start=start)
        except PhysicsError as exc:
            if "books do not close" not in str(exc) or retry == RTOL_RETRIES or rtol / RTOL_TIGHTEN < RTOL_FLOOR:
                raise PhysicsError(f"{exc} (after tightening rtol to {rtol:g})" if retry else str(exc)) from None
            rtol /= RTOL_TIGHTEN
            continue
        except ConvergenceError as exc:
            # revolutions that do not repeat, at a tolerance coarser than steady_tol allows and
            # with a residual at the level of that tolerance: the integration noise, not the
            # machine, keeps them apart; tighten and retry (not a failed integration)
            if not exc.noise_limited or retry == RTOL_RETRIES or rtol / RTOL_TIGHTEN < RTOL_FLOOR:
                raise
            spent += exc.rhs_evaluations
            rtol /= RTOL_TIGHTEN
            continue
        res.params = p
        res.summary.update(rtol_used=float(rtol), accuracy_retries=retry, retries=retry,
                           runtime_s=time.perf_counter() - t0)  # fmt: skip
        res.summary["rhs_evaluations"] += spent  # with the runs given up at a coarser rtol
        return res
    raise AssertionError("unreachable")


def simulate_at_rtol(params: Parameters | None = None, *, method: str | None = None, stop=None,
                     start: Result | None = None) -> Result:  # fmt: skip
    """Periodic steady state of one operating point.

    Parameters
    ----------
    params : Parameters, optional (defaults: the paper's prototype at 3 bar(g), 240 rpm)
    start : Result, optional: an earlier result (a nearby operating point) whose periodic
        state is the first guess (:func:`warm_start`); without it a cold start with a cheap
        warm-up (WARMUP_METHOD). Either way the result is the periodic state to within
        ``steady_tol``; a start from a result of another state layout is ignored.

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
    if start is not None and not isinstance(start, Result):
        raise TypeError(f"start must be an rvmodel.Result of an earlier run, not {type(start).__name__}")
    if start is None and _method_name(method) == "bdf" and _warms_up(p):
        _aside.start()  # both integrators are needed: the BDF one compiles beside this process
    s = Setup(p)
    motor = p.load == "motor"
    warm = warm_start(start, p) if start is not None else None
    steps = rejected = rhs_calls = warmup = 0
    if warm is not None:
        y0, omega_zero = warm
        _newborn_pocket(s, y0)  # this run's inlet gas, not the earlier run's
    else:
        # omega_zero: the frequency controller's setting, the motor's zero-torque speed
        y0, omega_zero, warmup, steps, rhs_calls = _warm_up(s, _initial_state(s), s.omega_set, stop)
    prev = None
    res_books = res_knocks = np.inf
    last_change = None
    h = 1e-3
    peaks = []
    coarse = p.rtol > RTOL_NOISE_FACTOR * p.steady_tol  # its noise may exceed steady_tol
    in_noise = 0  # revolutions in a row whose residual is at the integration noise
    for rev in range(1, p.max_revolutions + 1):  # noqa: B007 (rev is reported after the loop)
        try:
            run = run_revolution(s, y0, omega_zero, h, rev, method=method, stop=stop)
        except ConvergenceError as exc:
            exc.residual = res_books  # the last cycle-to-cycle change before the failure
            raise
        h = run.h_last
        steps += run.counts["steps"]
        rejected += run.counts["rejected"]
        rhs_calls += run.counts["rhs"]
        books, knocks = marks(run)
        peaks.append(run.t_max)
        omega_mean = TWO_PI / books[0][4]
        speed_error = abs(omega_mean - s.omega_set) / s.omega_set if motor else 0.0
        if prev is not None:
            change = max(_change(books, prev[0]), speed_error)
            res_books = _distance_to_periodic(change, last_change)
            last_change = change
            res_knocks = _change(knocks, prev[1]) if knocks is not None else 0.0
        if max(res_books, res_knocks) < p.steady_tol:
            break
        noise = coarse and res_knocks < p.steady_tol and res_books < RTOL_NOISE_RESIDUAL * p.rtol
        in_noise = in_noise + 1 if noise else 0
        if in_noise >= NOISE_STALL:
            raise ConvergenceError(
                f"the revolutions repeat only to the integration noise of rtol {p.rtol:g} (residual "
                f"{res_books:.3g} > steady_tol {p.steady_tol:g} for {in_noise} revolutions)",
                residual=res_books, revolutions=rev, noise_limited=True, rhs_evaluations=rhs_calls,
            )  # fmt: skip
        prev = (books, knocks)
        y0, omega_zero, _ = _advance(s, run, omega_zero)
    periodic = max(res_books, res_knocks) < p.steady_tol
    if not periodic and not (s.clearance and res_books < NOT_PERIODIC_BOOKS_FACTOR * p.steady_tol):
        raise ConvergenceError(
            f"no periodic steady state after {p.max_revolutions} revolutions "
            f"(residual {res_books:.3g} > steady_tol {p.steady_tol:g})",
            residual=res_books, revolutions=p.max_revolutions,
            noise_limited=coarse and res_books < RTOL_NOISE_RESIDUAL * p.rtol, rhs_evaluations=rhs_calls,
        )  # fmt: skip
    tail = peaks[-5:]
    extra = dict(
        periodic=bool(periodic),
        peak_output_torque_spread_Nm=float(max(tail) - min(tail)) if not periodic else 0.0,
        rejected_steps=int(rejected),  # over all revolutions, as "steps"
        rhs_evaluations=int(rhs_calls),  # with the warm-up's (simulate adds those of runs it retried)
        warmup_revolutions=int(warmup),
        warm_started=warm is not None,
    )
    residual = max(res_books, res_knocks)
    return Result.from_run(run, rev, residual, steps, time.perf_counter() - t0, extra)
