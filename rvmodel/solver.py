"""Periodic steady state of the expander: revolutions are run until they repeat (docs/model.md §6).

One revolution integrates both chambers from θ = 0 to 2π. At 2π the vane passes the
tangency line: the suction pocket becomes the discharge chamber of the next revolution
and a new pocket is born with inlet gas in the dead volume V₀ (docs/model.md §2). The run
stops when the change still to come (estimated from the cycle-to-cycle changes of the
revolution's books, mean speed, end speed and output-torque extremes, and with a clearance
of the knock pattern; see :func:`marks` and :func:`_distance_to_periodic`) is below
``steady_tol``; the number of revolutions and that residual are reported. The last
revolution is handed to :class:`rvmodel.Result` as a public record, :class:`rvmodel.run.Run`.

The steady-state controller in named steps (:func:`simulate_at_rtol`): the start (a warm
start from an earlier result, or a cold start with cheap warm-up revolutions,
:func:`_warm_up`), the accurate revolutions (:func:`_accurate_revolution`), the
periodicity check after each (:class:`_Periodicity`) and the result's assembly
(:func:`_assemble`); around them the accuracy control (:func:`_simulate`: a tighter
``rtol`` where the books do not close, :class:`rvmodel.result.BooksNotClosed`, or where the
revolutions repeat only to the integration noise, :class:`NoiseLimited`). Its tolerances and
limits are one record, :class:`SteadyPolicy` (``simulate(p, policy=...)``).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import _aside, periodic_start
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
    N_DYN,
    N_DYN_CLEARANCE,
    N_DYN_RIGID,
    N_DYN_SUPPLY,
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
from .physics.contact import damping_ratio, squeeze_coefficient
from .physics.flows import tangency_seal_length
from .physics.geometry import TWO_PI, chamber_volumes, kinematic_ratio
from .result import BooksNotClosed, PhysicsError, Result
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


@dataclass(frozen=True)
class SteadyPolicy:
    """How the steady-state controller reaches and judges the periodic state: its tolerances and limits.

    ``simulate(p, policy=...)`` takes one (default :data:`DEFAULT_POLICY`, the measured
    choices below); ``dataclasses.replace(DEFAULT_POLICY, warmup_max=0)`` changes one. What
    belongs to the operating point (``rtol``, ``steady_tol``, ``max_revolutions``) is in
    :class:`Parameters`. Tolerances are relative (unit 1) unless a unit is named.

    **Warm-up** (docs/numerics.md NR-8): a cold start under the motor load first runs
    revolutions with a cheap, loose method (ROS2, a W-method that keeps its Jacobian for a
    few steps) until the mean speed of one is within ``warmup_speed_tol`` of the set speed,
    at most ``warmup_max``. They bring the speed level and the motor's setting, the slowest
    marks, close to the periodic state; the stopping rule then judges only the revolutions at
    the requested method and rtol, so the result is that of a run without warm-up to within
    steady_tol (tests/test_solver.py). One warm-up revolution is best (measured with Rodas4
    at the prototype, Type-II at 2 bar(g) and 120 rpm, a 0.01 kg·m² flywheel, 120 rpm, 360 rpm
    at 2 bar(g) and a 20 µm clearance: 344 k / 307 k / 325 k right-hand sides in all with no /
    one / two). Its tolerance matters little to where the accurate revolutions start (its mean
    speed is 6 % off the set one from a cold start at any of them) but much to what it costs:
    ROS2 from a cold start takes 6 400 right-hand sides at rtol 1e-3, 4 200 at 3e-3 and 1 450
    at 1e-2. Whole points with BDF (right-hand sides at warm-up rtol 1e-3 / 3e-3 / 1e-2):
    prototype 20 816 / 18 741 / 15 628, Type-II 2 bar(g) 120 rpm 22 182 / 20 455 / 20 286,
    flywheel 24 699 / 20 832 / 20 029, 120 rpm 26 632 / 24 402 / 20 069, 360 rpm 2 bar(g)
    16 077 / 14 853 / 14 459. With a slot clearance the warm-up runs on the rigid vane (the
    same machine with no slot gap) and hands its state over with the vane centred in its slot
    (:func:`clearance_start`): ROS2 resolves the contact ringing poorly and dearly (4 000-7 000
    right-hand sides a revolution at rtol 3e-3, and at 1e-2 a start that costs the accurate
    revolutions more knocks), and the knock pattern is the accurate revolutions' to settle
    anyway. There a second warm-up revolution saves an accurate one. Five clearance cases
    (20 µm at 120 rpm 2 bar(g), at the prototype's point and Type-II; 50 µm at 120 rpm
    2 bar(g); 10 µm at 360 rpm), right-hand sides a point: two warm-up revolutions on the
    clearance model at 3e-3 53 221, 38 873, 46 523, 78 948, 35 031 (252 596 in all; they had
    beaten one, 312 175 against 369 294, before bdf.PEAK_BULGE); two on the rigid vane
    42 811, 31 715, 34 474, 75 108, 29 680 (213 788). For the rigid vane a second warm-up
    revolution does not pay (1 300-2 700 more in four of the six cases above). At constant
    speed (no speed or motor state to settle) the accurate revolutions converge in two
    anyway: no warm-up there.

    **Accuracy control**: a run whose mass or energy books do not close at the requested
    ``rtol`` is run again with ``rtol`` divided by ``rtol_tighten``, down to ``rtol_floor``,
    before it is refused (e.g. an early cut-off at 3 bar(g): 1.05 % at rtol 1e-5, 0.00 % at
    1e-7). A run that does not reach the periodic state at an rtol above ``noise_factor`` ×
    steady_tol, with a residual below ``noise_residual`` × rtol (its step noise exceeds the
    cycle-to-cycle change it is judged by), is also retried tighter; at the defaults (rtol
    1e-5, steady_tol 1e-4) it is refused as before. BDF's revolutions repeat to 1-5 × rtol
    (measured at 1e-5 in six cases, and 2.2 × at rtol 1e-2). Such a run stops once its
    residual has stayed in that band for ``noise_stall`` revolutions in a row rather than
    after max_revolutions (steady_tol 1e-6 at the defaults: 7 revolutions at rtol 1e-5, then
    the run at 1e-6, instead of 40 first).
    """

    #: hold the flows' directions over each step (rosenbrock, "Flow reversals"); False only to
    #: compare (the benchmark's "free flows" line)
    hold_flows: bool = True
    #: first step of a revolution started afresh (each warm-up one, the first accurate one), rad;
    #: later accurate revolutions start with the step the one before ended on
    first_step_rad: float = 1e-3
    #: integration method of the warm-up revolutions (one of METHODS)
    warmup_method: str = "ros2"
    #: their relative tolerance; a point at an rtol no tighter than this runs no warm-up
    warmup_rtol: float = 1e-2
    #: the warm-up ends once a revolution's mean speed is this close to the set speed (relative)
    warmup_speed_tol: float = 1e-3
    #: most warm-up revolutions for the rigid vane (0: none)
    warmup_max: int = 1
    #: most warm-up revolutions with a slot clearance (0: none)
    warmup_max_clearance: int = 2
    #: with a slot clearance warm up on the rigid vane; False: on the clearance model itself
    #: (the solver before; for the benchmark)
    warmup_on_rigid_vane: bool = True
    #: start a run under the motor load from the shipped table of periodic states where it
    #: applies (rvmodel.periodic_start; docs/numerics.md NR-14: at the defaults 0 + 2
    #: revolutions, 9 196 right-hand sides, against 1 + 3 and 15 057 from the cold start; with
    #: ``one_revolution`` 0 + 1, 4 622);
    #: False: the cold start and warm-up (the table's own runs, tests and the benchmark)
    table_start: bool = True
    #: judge the first revolution from the table by the state it hands on (rigid vane): its
    #: periodic-state residual is how far the revolution moves the carried-over state
    #: (periodic_start.COLUMNS), each column weighted by the table's bound of how strongly
    #: the marks follow it (periodic_start.start_sensitivity), times ``one_revolution_safety``.
    #: Below steady_tol the run stops after that one revolution, else it goes on as without
    #: (docs/numerics.md NR-15). Not with a slot clearance, nor at an rtol coarse for
    #: steady_tol (above ``noise_factor`` × steady_tol). False: at least two accurate
    #: revolutions, as before
    one_revolution: bool = True
    #: the factor on that linear estimate (unit 1): the bound is the largest over the
    #: interpolation stencil's nodes, and this covers what the first-order estimate leaves out
    one_revolution_safety: float = 2.0
    #: smallest contraction ratio trusted by :func:`_distance_to_periodic`. Measured against
    #: runs at rtol 1e-8 and steady_tol 1e-6 (defaults, Type-II, flywheel 0.01 kg·m², 120 rpm
    #: 2 bar(g), 360 rpm, 20 µm clearance, constant speed): 0.2 needs 4/5/6/4/4/5/2 revolutions,
    #: 0.1 4/4/5/4/4/5/2, both within 9e-5 of the tight runs (peak torque, indicated work, mass
    #: per revolution, mean speed; the integration error at rtol 1e-5 is most of it); 0.05 stops
    #: one case early (1.5e-4).
    q_floor: float = 0.1
    #: with a clearance, a run whose books have settled to this multiple of ``steady_tol`` but
    #: whose knock pattern has not is reported as not periodic; anything worse raises
    not_periodic_books_factor: float = 100.0
    #: revolutions over which a not-periodic result's peak-torque spread is taken
    spread_revolutions: int = 5
    #: the accuracy retry divides rtol by this (see above)
    rtol_tighten: float = 10.0
    #: and stops before an rtol below this
    rtol_floor: float = 1e-8
    #: most accuracy retries
    rtol_retries: int = 6
    #: an rtol above this × steady_tol is coarse: its integration noise may exceed steady_tol
    noise_factor: float = 0.1
    #: a coarse run's residual below this × rtol is at its integration noise
    noise_residual: float = 10.0
    #: revolutions in a row at the integration noise after which a coarse run gives up (NoiseLimited)
    noise_stall: int = 5

    def __post_init__(self):
        if self.warmup_method not in METHODS:
            raise ValueError(f"warmup_method {self.warmup_method!r} is not one of {', '.join(METHODS)}")
        counts = ("warmup_max", "warmup_max_clearance", "spread_revolutions", "rtol_retries", "noise_stall")
        bad = [n for n in counts if not (isinstance(getattr(self, n), int) and getattr(self, n) >= 0)]
        bad += [f.name for f in dataclasses.fields(self)
                if f.type == "float" and not getattr(self, f.name) > 0.0]  # fmt: skip
        if bad or self.rtol_tighten <= 1.0:
            raise ValueError(f"SteadyPolicy: {', '.join(bad) or 'rtol_tighten'} out of range")


#: The measured policy (SteadyPolicy's defaults): what ``simulate`` uses without ``policy=``.
DEFAULT_POLICY = SteadyPolicy()
#: run_revolution's default for ``hold_flows`` (the controller passes its policy's).
HOLD_FLOWS = DEFAULT_POLICY.hold_flows


class ConvergenceError(RuntimeError):
    """The periodic steady state was not reached (or the integration failed).

    Attributes: ``residual`` (estimated distance to the periodic state when it stopped),
    ``revolutions``, ``noise_limited`` (True for a :class:`NoiseLimited`) and
    ``rhs_evaluations`` (what the run had cost when it stopped).
    """

    def __init__(self, message, residual=float("nan"), revolutions=0, noise_limited=False, rhs_evaluations=0):
        super().__init__(message)
        self.residual = residual
        self.revolutions = revolutions
        self.noise_limited = noise_limited
        self.rhs_evaluations = rhs_evaluations


class NoiseLimited(ConvergenceError):
    """The revolutions repeat only to the integration noise of an ``rtol`` too coarse for ``steady_tol``.

    A tighter ``rtol`` can reach the periodic state: :func:`simulate` retries (SteadyPolicy,
    accuracy control). ``noise_limited`` is True.
    """

    def __init__(self, message, residual=float("nan"), revolutions=0, rhs_evaluations=0):
        super().__init__(message, residual, revolutions, noise_limited=True, rhs_evaluations=rhs_evaluations)


class RunStopped(RuntimeError):
    """The integration was stopped from outside (its ``stop`` flag was set)."""


class Setup:
    """SI quantities and the parameter vector derived from :class:`Parameters` (internal).

    Deterministic in the parameters: ``Setup(run.parameters)`` is the set-up a revolution
    ``run`` was integrated with.
    """

    def __init__(self, p: Parameters):
        self.params = p
        self.tab = fluid.tables(p.gas)
        self._si_quantities(p)
        self._inertias(p)
        # the supply line (physics.supply): A_sup = 0 in P turns it off
        self.supply_area = p.supply_area_mm2 * 1e-6 if p.supply_line else 0.0
        self.supply = self.supply_area > 0.0
        #: the parameter vector (layout.PARAM); PARAM.W0 holds the set speed, the motor's
        #: zero-torque speed of each revolution is the controller's (see simulate)
        self.P = pack(PARAM_TABLE, self._parameter_values(p))
        self.clearance = p.slot_clearance_mm > 0.0
        self.k0 = kinematic_ratio(0.0, self.r_r, self.r_c)
        self.floor = self._error_floors()
        self.n_dyn = N_DYN_CLEARANCE if p.slot_clearance_mm > 0.0 else N_DYN_RIGID
        if self.supply:  # the plenum's two states follow the clearance model's
            self.n_dyn = N_DYN_SUPPLY
        # the shaft member turns at the set speed (Type-II: the cylinder, ω = ω_c / k)
        self.omega_start = (
            self.omega_set / self.k0 if p.variant == "II" and p.load == "constant_speed" else self.omega_set
        )

    def _si_quantities(self, p: Parameters):
        """Lengths (m), volumes (m³), reservoir states (Pa, K, kg/m³, J/kg), set speed (rad/s)."""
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
        self.p_back = (p.outlet_pressure_bar if p.slot_back_pressure_bar is None else p.slot_back_pressure_bar) * 1e5

    def _inertias(self, p: Parameters):
        """The members' inertias (kg·m²) and whether the motor rotor has its own degree of freedom."""
        # i_rotor, i_cyl: the members on the expander side of the torque transducer (the
        # flywheel sits there, paper §5.2); the motor rotor J_m lies beyond it and adds to
        # the shaft member only in the equation of motion (docs/model.md §5)
        fw = p.flywheel_inertia_kgm2
        self.i_rotor = p.rotor_inertia_kgm2 + (fw if p.variant == "I" else 0.0)
        self.i_cyl = p.cylinder_inertia_kgm2 + (fw if p.variant == "II" else 0.0)
        # with a slot clearance the motor rotor sits behind the transducer coupling's
        # compliance (its own degree of freedom): a vane impact (≈ 3 kHz) is far above the
        # coupling's resonance (≈ 0.2-0.5 kHz) and does not shake the motor rotor. The rigid
        # vane has no such excitation: there J_m is coupled rigidly (docs/model.md §5).
        self.coupled = p.slot_clearance_mm > 0.0 and p.motor_inertia_kgm2 > 0.0 and p.load == "motor"

    def _parameter_values(self, p: Parameters) -> dict:
        """The parameter vector's slots by name (layout.PARAM_TABLE), SI units."""
        mm, deg = 1e-3, np.pi / 180.0
        gap_r = p.radial_gap_um * 1e-6
        j_m = p.motor_inertia_kgm2
        a = (p.motor_a1, p.motor_a2, p.motor_a3, p.motor_a4, p.motor_a5, p.motor_a6)
        rigid_jm = 0.0 if self.coupled else j_m
        shaft = self.i_rotor if p.variant == "I" else self.i_cyl
        j_eff = j_m * shaft / (j_m + shaft) if self.coupled else 0.0
        k_t = p.coupling_stiffness_Nm_rad if self.coupled else 0.0
        return dict(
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
            SQZ=squeeze_coefficient(p.squeeze_viscosity_Pa_s, p.squeeze_flank_depth_mm * mm, self.length),
            HMIN=p.squeeze_film_min_um * 1e-6, HCA=p.contact_hc_damping_s_m,
            ASUP=self.supply_area, VPL=p.supply_plenum_volume_cm3 * 1e-6,
        )  # fmt: skip

    def _error_floors(self) -> np.ndarray:
        """Error-scale floors of the dynamic states: newborn pocket mass, inlet temperature, set speed."""
        m0 = self.rho_in * self.v0
        floors = dict(MS=m0, TS=self.t_in, MD=m0, TD=self.t_in, W=self.omega_set, PHI=1e-6, WC=self.omega_set,
                      PSI=1e-4, WM=self.omega_set, PM=self.rho_in * self.params.supply_plenum_volume_cm3 * 1e-6,
                      PT=self.t_in)  # fmt: skip
        return np.array([floors[row[0]] for row in STATE_TABLE[:N_DYN]])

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


def initial_state(s: Setup):
    """The cold start (layout.STATE at θ = 0): a newborn pocket, an expanded pocket at the outlet, the set speed."""
    _, v_d = s.volumes_at_zero()
    y = np.zeros(N_STATE)
    _newborn_pocket(s, y)
    y[STATE.MD], y[STATE.TD] = s.rho_out * v_d, s.t_in  # first guess: an expanded pocket at the outlet
    y[STATE.W] = s.omega_start
    y[STATE.WC] = s.omega_start * s.k0
    y[STATE.WM] = y[STATE.WC] if s.params.variant == "II" else y[STATE.W]  # the motor turns with the shaft
    if s.supply:  # the plenum starts at the reservoir state
        y[STATE.PM], y[STATE.PT] = s.rho_in * s.P[PARAM.VPL], s.t_in
    return y


#: The name before (rvmodel._aside_child and tests/test_jit.py start from it).
_initial_state = initial_state


def _next_state(s: Setup, y_end):
    """Start of the next revolution: the suction pocket becomes the discharge chamber."""
    y = np.zeros(N_STATE)
    _newborn_pocket(s, y)
    y[STATE.MD], y[STATE.TD] = y_end[STATE.MS], y_end[STATE.TS]
    y[STATE.W] = y_end[STATE.W]
    y[STATE.PHI], y[STATE.WC] = y_end[STATE.PHI], y_end[STATE.WC]
    y[STATE.PSI], y[STATE.WM] = y_end[STATE.PSI], y_end[STATE.WM]
    y[STATE.PM], y[STATE.PT] = y_end[STATE.PM], y_end[STATE.PT]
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
    if name == "bdf":  # on a cold start compiled by a child process (rvmodel._aside)
        if not _aside.wait(stop):
            raise RunStopped(f"stopped in revolution {revolution}")
    else:
        _aside.wait_rhs(stop)  # the right-hand side, which another child compiles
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


class Marks(NamedTuple):
    """What of one revolution must repeat in the periodic state, with the scales (see :func:`marks`).

    ``books``: inlet mass (kg), indicated work (J), shaft work (J), end speed (rad/s), the
    revolution's time (s), and for the rigid vane the output-torque extremes (N·m);
    ``knocks`` (clearance only, else None): the knock count, the vane's end angle in its slot
    (rad), the end cylinder speed (rad/s). Each ``*_scale`` holds what a change is measured
    against.
    """

    books: np.ndarray
    books_scale: np.ndarray
    knocks: np.ndarray | None
    knocks_scale: np.ndarray | None
    #: the revolution's time, s
    period_s: float

    @property
    def mean_speed_rad_s(self) -> float:
        """Mean rotor speed over the revolution, rad/s."""
        return TWO_PI / self.period_s

    def change_of_books(self, before: Marks) -> float:
        """Largest change of the books since ``before``, each on its scale."""
        return _change(self.books, before.books, self.books_scale)

    def change_of_knocks(self, before: Marks) -> float:
        """Largest change of the knock pattern since ``before`` (0 for the rigid vane)."""
        return 0.0 if self.knocks is None else _change(self.knocks, before.knocks, self.knocks_scale)


def _change(new, old, scale) -> float:
    return float(np.max(np.abs(new - old) / scale))


def marks(run: Run) -> Marks:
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
    if not run.clearance:
        torque, torque_scale = [run.t_max, run.t_min], [swing, swing]
        return Marks(np.array(books + torque), np.array(books_scale + torque_scale), None, None, end[STATE.T])
    gap_angle = run.P[PARAM.CLEAR] / run.P[PARAM.RC]
    knocks = [float(run.n_events), end[STATE.PHI], end[STATE.WC]]
    knocks_scale = [0.5, gap_angle, abs(end[STATE.W])]
    return Marks(np.array(books), np.array(books_scale), np.array(knocks), np.array(knocks_scale), end[STATE.T])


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


@dataclass
class _Tally:
    """Accepted and rejected steps and right-hand sides over the revolutions run so far."""

    steps: int = 0
    rejected: int = 0
    rhs: int = 0

    def add(self, run: Run, rejected: bool = True):
        self.steps += run.counts["steps"]
        self.rhs += run.counts["rhs"]
        if rejected:
            self.rejected += run.counts["rejected"]


@dataclass
class _Start:
    """Where the accurate revolutions start: state at θ = 0 (layout.STATE), the motor's zero-torque speed (rad/s)."""

    y0: np.ndarray
    omega_zero: float
    warmup_revolutions: int = 0
    warm_started: bool = False
    table_started: bool = False
    tally: _Tally = field(default_factory=_Tally)
    #: for a table start that may be judged after one revolution: the marks' sensitivity to
    #: each carried-over column (periodic_start.start_sensitivity), else None
    sensitivity: np.ndarray | None = None


def _warms_up(p: Parameters, policy: SteadyPolicy) -> bool:
    """Whether a cold start of ``p`` runs warm-up revolutions: not at constant speed (nothing
    to settle) nor at an rtol no tighter than the warm-up's (nothing cheaper)."""
    return p.load == "motor" and p.rtol < policy.warmup_rtol


def _warm_up(s: Setup, y0, omega_zero: float, stop, policy: SteadyPolicy) -> _Start:
    """Cheap revolutions from a cold start (SteadyPolicy, warm-up): where the accurate ones start.

    With a slot clearance they run on the rigid vane and ``y0`` is replaced by its cold
    start. A warm-up revolution that fails (a loose step can leave the physical range) ends
    the warm-up: the accurate revolutions then start from the last good state. Their
    rejected steps are not counted (``rejected_steps`` is the accurate revolutions', as before).
    """
    n, tally = 0, _Tally()
    if not _warms_up(s.params, policy):
        return _Start(y0, omega_zero)
    rigid = s.clearance and policy.warmup_on_rigid_vane
    sw = Setup(s.params.replace(slot_clearance_mm=0.0)) if rigid else s
    y = initial_state(sw) if rigid else y0
    run = None  # the last warm-up revolution that did not fail
    for n in range(1, (policy.warmup_max_clearance if s.clearance else policy.warmup_max) + 1):
        try:
            run = run_revolution(sw, y, omega_zero, policy.first_step_rad, n, rtol=policy.warmup_rtol,
                                 method=policy.warmup_method, stop=stop, hold_flows=policy.hold_flows)  # fmt: skip
        except ConvergenceError:
            n -= 1
            break
        tally.add(run, rejected=False)
        y, omega_zero, omega_mean = _advance(sw, run, omega_zero)
        if abs(omega_mean - s.omega_set) < policy.warmup_speed_tol * s.omega_set:
            break
    if rigid:
        y = clearance_start(s, y, run)
    return _Start(y, omega_zero, warmup_revolutions=n, tally=tally)


def clearance_start(s: Setup, y_rigid, run):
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
    runs do not share a state layout (a different variant, load, clearance or supply-line switch).
    """
    run = getattr(result, "run", None)
    if run is None:
        return None
    old = run.parameters
    same = (old.variant, old.load, old.slot_clearance_mm > 0.0, old.supply_line) == (
        params.variant, params.load, params.slot_clearance_mm > 0.0, params.supply_line)  # fmt: skip
    if not same:
        return None
    ratio = params.speed_rpm / old.speed_rpm
    y0 = run.y0.copy()
    for i in (STATE.W, STATE.WC, STATE.WM):
        y0[i] *= ratio
    omega_zero = run.P[PARAM.W0] + (params.speed_rpm - old.speed_rpm) * TWO_PI / 60.0
    return y0, float(omega_zero)


def _distance_to_periodic(change, last_change, q_floor=DEFAULT_POLICY.q_floor):
    """Estimated remaining change to the periodic state, from two cycle-to-cycle changes.

    Where the changes shrink geometrically by q = change/last_change < 0.5, the rest of the
    series sums to change·q/(1 − q) (Aitken), less than the last change; otherwise (slow or
    noisy convergence) the last change itself. q is taken as at least ``q_floor``
    (SteadyPolicy.q_floor): the ratio wanders from one revolution to the next (0.02-0.13
    measured at the defaults), and a lucky small one must not stop the run early.
    """
    if last_change is None or last_change <= 0.0:
        return change
    q = max(change / last_change, q_floor)
    return change * q / (1.0 - q) if q < 0.5 else change


def simulate(
    params: Parameters | None = None,
    *,
    method: str | None = None,
    stop=None,
    timeout_s: float | None = None,
    cancel: CancelToken | None = None,
    start: Result | None = None,
    policy: SteadyPolicy | None = None,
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

    ``policy``: the steady-state controller's tolerances and limits (:class:`SteadyPolicy`;
    default :data:`DEFAULT_POLICY`).
    """
    if timeout_s is not None and not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
        raise ValueError(f"timeout_s = {timeout_s!r} must be a positive number of seconds")
    if timeout_s is None and cancel is None:
        return _simulate(params, method=method, stop=stop, start=start, policy=policy)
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
        return _simulate(params, method=method, stop=token.flag, start=start, policy=policy)
    except RunStopped as exc:
        if token.reason == "timeout":
            raise RunTimeout(timeout_message(timeout_s), timeout_s) from exc
        raise RunCancelled(str(exc)) from exc
    finally:
        if timer is not None:
            timer.cancel()


def _checked(params, start=None, policy=None) -> tuple[Parameters, SteadyPolicy]:
    """The parameters (defaults for None) and the policy (DEFAULT_POLICY for None), type-checked."""
    p = params if params is not None else Parameters()
    if not isinstance(p, Parameters):
        raise TypeError("simulate() takes an rvmodel.Parameters")
    if start is not None and not isinstance(start, Result):
        raise TypeError(f"start must be an rvmodel.Result of an earlier run, not {type(start).__name__}")
    policy = DEFAULT_POLICY if policy is None else policy
    if not isinstance(policy, SteadyPolicy):
        raise TypeError(f"policy must be an rvmodel.solver.SteadyPolicy, not {type(policy).__name__}")
    return p, policy


def _simulate(params: Parameters | None = None, *, method: str | None = None, stop=None, start=None,
              policy: SteadyPolicy | None = None) -> Result:  # fmt: skip
    """Periodic steady state of one operating point, with the accuracy control (see :func:`simulate_at_rtol`).

    Where the result's books do not close at ``params.rtol`` (:class:`rvmodel.result.BooksNotClosed`
    from :meth:`Result.check`), the run is repeated with a tighter tolerance (``rtol / 10``
    each time, down to 1e-8; SteadyPolicy) before it is refused; ``summary["rtol_used"]``
    and ``summary["accuracy_retries"]`` (also ``"retries"``) say what was needed. So is a run
    whose revolutions repeat only to the integration noise of an ``rtol`` too coarse for
    ``steady_tol`` (:class:`NoiseLimited`); ``summary["rhs_evaluations"]`` then includes the
    revolutions given up. Other errors (a failed integration among them) are not retried.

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
    p, policy = _checked(params, policy=policy)
    _method_name(method)
    t0 = time.perf_counter()
    rtol, spent = p.rtol, 0
    for retry in range(policy.rtol_retries + 1):
        last = retry == policy.rtol_retries or rtol / policy.rtol_tighten < policy.rtol_floor
        try:
            res = simulate_at_rtol(p if rtol == p.rtol else p.replace(rtol=rtol), method=method, stop=stop,
                                   start=start, policy=policy)  # fmt: skip
        except BooksNotClosed as exc:
            if last:
                raise _after_tightening(exc, rtol, retry) from None
        except PhysicsError as exc:
            raise _after_tightening(exc, rtol, retry) from None
        except NoiseLimited as exc:
            # revolutions that do not repeat, at a tolerance coarser than steady_tol allows and
            # with a residual at the level of that tolerance: the integration noise, not the
            # machine, keeps them apart; tighten and retry (not a failed integration)
            if last:
                raise
            spent += exc.rhs_evaluations
        else:
            return res.amended(params=p, rtol_used=float(rtol), accuracy_retries=retry, retries=retry,
                               runtime_s=time.perf_counter() - t0,
                               rhs_evaluations=res.summary["rhs_evaluations"] + spent)  # fmt: skip
        rtol /= policy.rtol_tighten
    raise AssertionError("unreachable")


def _after_tightening(exc: PhysicsError, rtol: float, retry: int) -> PhysicsError:
    """``exc`` (its type kept), its message saying the rtol it was refused at after a retry.

    The solver before raised a new, plain PhysicsError with that message; the exception itself
    is kept so that a caller can still tell a BooksNotClosed from another PhysicsError.
    """
    if retry:
        exc.args = (f"{exc} (after tightening rtol to {rtol:g})",)
    return exc


def simulate_at_rtol(params: Parameters | None = None, *, method: str | None = None, stop=None,
                     start: Result | None = None, policy: SteadyPolicy | None = None) -> Result:  # fmt: skip
    """Periodic steady state of one operating point.

    Parameters
    ----------
    params : Parameters, optional (defaults: the paper's prototype at 3 bar(g), 240 rpm)
    start : Result, optional: an earlier result (a nearby operating point) whose periodic
        state is the first guess (:func:`warm_start`); without it a cold start with a cheap
        warm-up (SteadyPolicy). Either way the result is the periodic state to within
        ``steady_tol``; a start from a result of another state layout is ignored.
    policy : SteadyPolicy, optional (DEFAULT_POLICY): the controller's tolerances and limits.

    Returns
    -------
    Result with ``.frame`` (one row per crank angle degree), ``.summary`` and ``.to_csv``.
    With a slot clearance whose knocking does not settle into a repeating pattern within
    ``max_revolutions`` (chaotic knocking) while the cycle's books (mass, work, speed) have
    settled to within ``not_periodic_books_factor`` × steady_tol, the result says so:
    ``summary["periodic"]`` is False and ``summary["peak_output_torque_spread_Nm"]`` gives
    the range of the peak over the last revolutions; the frame is then the last
    revolution, one of many different ones.

    Raises
    ------
    ValueError  for invalid parameters (raised by :class:`Parameters`).
    ConvergenceError  if the revolutions do not repeat within ``max_revolutions`` (for a
        clearance: if the books do not settle either) or the integration fails (e.g. the
        expander stalls); the message and ``.residual`` carry the residual.
        :class:`NoiseLimited` where they repeat only to the integration noise.
    rvmodel.result.BooksNotClosed  if the books of the last revolution do not close.
    """
    t0 = time.perf_counter()
    p, policy = _checked(params, start, policy)
    s, begin = _begin(p, method, stop, start, policy)
    judge = _Periodicity(s, policy, begin.sensitivity)
    y0, omega_zero, h, tally = begin.y0, begin.omega_zero, policy.first_step_rad, begin.tally
    for rev in range(1, p.max_revolutions + 1):  # noqa: B007 (rev is reported after the loop)
        run = _accurate_revolution(s, y0, omega_zero, h, rev, method, stop, policy, judge)
        h = run.h_last
        tally.add(run)
        if judge.settled(run, rev, tally):
            break
        y0, omega_zero, _ = _advance(s, run, omega_zero)
    judge.refuse_unsettled(tally)
    return _assemble(run, rev, judge, tally, begin, time.perf_counter() - t0)


def _begin(p: Parameters, method, stop, start, policy: SteadyPolicy) -> tuple[Setup, _Start]:
    """The set-up and the start of the accurate revolutions: the shipped table of periodic
    states where it applies (:mod:`rvmodel.periodic_start`, docs/numerics.md NR-14), else
    ``start`` (a warm start from an earlier result), else a warm-up from the cold start.

    The table's start is nearer than a nearby result's (measured: fewer revolutions in
    every pair tried), so ``start`` is used only where the table does not apply.
    """
    if start is None and _method_name(method) == "bdf" and _warms_up(p, policy):
        # a cold process: the right-hand side and the BDF loop compile in two more processes
        # (rvmodel._aside) while this one builds the property tables (and, for a warm-up,
        # compiles the Rosenbrock loop)
        _aside.start()
    s = Setup(p)
    table = periodic_start.table_start(s) if policy.table_start else None
    if table is not None:
        y0, omega_zero = table
        if s.clearance:
            y0 = clearance_start(s, y0, None)  # the rigid vane's state, handed over as after a warm-up
        _newborn_pocket(s, y0)
        # not with a clearance (its knock pattern is judged by repetition) nor at an rtol coarse
        # for steady_tol: the estimate holds no integration noise, and there the revolutions
        # may repeat only to that noise (the accuracy retry, SteadyPolicy)
        one = policy.one_revolution and not s.clearance and not p.rtol > policy.noise_factor * p.steady_tol
        return s, _Start(y0, omega_zero, table_started=True,
                         sensitivity=periodic_start.start_sensitivity(s) if one else None)  # fmt: skip
    warm = warm_start(start, p) if start is not None else None
    if warm is None:
        # omega_zero: the frequency controller's setting, the motor's zero-torque speed
        return s, _warm_up(s, initial_state(s), s.omega_set, stop, policy)
    y0, omega_zero = warm
    _newborn_pocket(s, y0)  # this run's inlet gas, not the earlier run's
    return s, _Start(y0, omega_zero, warm_started=True)


def _accurate_revolution(s, y0, omega_zero, h, rev, method, stop, policy, judge) -> Run:
    """One revolution at the requested method and rtol; a failed one carries the last residual."""
    try:
        return run_revolution(s, y0, omega_zero, h, rev, method=method, stop=stop, hold_flows=policy.hold_flows)
    except ConvergenceError as exc:
        exc.residual = judge.res_books  # the last cycle-to-cycle change before the failure
        raise


class _Periodicity:
    """The periodicity check: each accurate revolution's marks against the one before.

    ``res_books``, ``res_knocks``: the estimated change still to come of the books (with the
    mean speed's error under the motor load) and of the knock pattern; ``residual`` the larger.
    """

    def __init__(self, s: Setup, policy: SteadyPolicy, sensitivity: np.ndarray | None = None):
        self.s, self.p, self.policy = s, s.params, policy
        self.sensitivity = sensitivity  # the first revolution's one-revolution check (_Start.sensitivity)
        self.res_books = self.res_knocks = np.inf
        self.last_change = None
        self.before: Marks | None = None
        self.peaks: list[float] = []  # each revolution's peak output torque, N·m
        # an rtol coarse for steady_tol: its noise may exceed steady_tol
        self.coarse = self.p.rtol > policy.noise_factor * self.p.steady_tol
        self.in_noise = 0  # revolutions in a row whose residual is at the integration noise

    @property
    def residual(self) -> float:
        return max(self.res_books, self.res_knocks)

    @property
    def periodic(self) -> bool:
        return self.residual < self.p.steady_tol

    def _at_noise(self) -> bool:
        return self.coarse and self.res_books < self.policy.noise_residual * self.p.rtol

    def settled(self, run: Run, rev: int, tally: _Tally) -> bool:
        """Judge revolution ``rev``: True once periodic; NoiseLimited once stuck at the integration noise."""
        m = marks(run)
        self.peaks.append(run.t_max)
        omega_set = self.s.omega_set
        speed_error = abs(m.mean_speed_rad_s - omega_set) / omega_set if self.p.load == "motor" else 0.0
        if self.before is not None:
            change = max(m.change_of_books(self.before), speed_error)
            self.res_books = _distance_to_periodic(change, self.last_change, self.policy.q_floor)
            self.last_change = change
            self.res_knocks = m.change_of_knocks(self.before)
        elif self.sensitivity is not None:
            estimate = max(self._moved_state(run), speed_error)
            if estimate < self.p.steady_tol:  # (False for NaN)
                self.res_books, self.res_knocks = estimate, 0.0  # the rigid vane: no knock pattern
                return True
            # not settled: judged from the next revolution on exactly as without the check
        if self.periodic:
            return True
        self.in_noise = self.in_noise + 1 if self.res_knocks < self.p.steady_tol and self._at_noise() else 0
        if self.in_noise >= self.policy.noise_stall:
            raise NoiseLimited(
                f"the revolutions repeat only to the integration noise of rtol {self.p.rtol:g} (residual "
                f"{self.res_books:.3g} > steady_tol {self.p.steady_tol:g} for {self.in_noise} revolutions)",
                residual=self.res_books, revolutions=rev, rhs_evaluations=tally.rhs,
            )  # fmt: skip
        self.before = m
        return False

    def _moved_state(self, run: Run) -> float:
        """The one-revolution estimate of the change still to come in the marks: how far ``run``
        moved the carried-over state (the start it hands on against its own, on the table's
        scales), weighted by the marks' sensitivity to each column, times the safety factor.

        To first order the next revolution's marks would differ from this one's by the
        sensitivity times that move, the quantity the two-revolution comparison measures.
        """
        omega_zero = float(run.P[PARAM.W0])
        y_next, omega_next, _ = _advance(self.s, run, omega_zero)
        moved = np.abs(periodic_start.row(self.s, y_next, omega_next) - periodic_start.row(self.s, run.y0, omega_zero))
        return self.policy.one_revolution_safety * float(self.sensitivity @ moved)

    def refuse_unsettled(self, tally: _Tally):
        """After the last revolution: raise unless periodic (or, with a clearance, the books settled)."""
        books_settled = self.res_books < self.policy.not_periodic_books_factor * self.p.steady_tol
        if self.periodic or (self.s.clearance and books_settled):
            return
        error = NoiseLimited if self._at_noise() else ConvergenceError
        raise error(
            f"no periodic steady state after {self.p.max_revolutions} revolutions "
            f"(residual {self.res_books:.3g} > steady_tol {self.p.steady_tol:g})",
            residual=self.res_books, revolutions=self.p.max_revolutions, rhs_evaluations=tally.rhs,
        )  # fmt: skip


def _assemble(run: Run, rev: int, judge: _Periodicity, tally: _Tally, begin: _Start, runtime_s: float) -> Result:
    """The Result of the last revolution, with the controller's figures (SUMMARY_FIELDS' controller and accuracy)."""
    periodic = judge.periodic
    tail = judge.peaks[-judge.policy.spread_revolutions :]
    controller = dict(
        periodic=bool(periodic),
        peak_output_torque_spread_Nm=float(max(tail) - min(tail)) if not periodic else 0.0,
        rejected_steps=int(tally.rejected),  # over the accurate revolutions
        rhs_evaluations=int(tally.rhs),  # with the warm-up's (simulate adds those of runs it retried)
        warmup_revolutions=int(begin.warmup_revolutions),
        warm_started=begin.warm_started,
        table_started=begin.table_started,
        revolutions=int(rev),
        residual=float(judge.residual),
        steps=int(tally.steps),
        runtime_s=float(runtime_s),
        integration_method=run.method,
        # one run at one rtol; simulate's accuracy control amends these where it retried
        rtol_used=float(run.parameters.rtol),
        accuracy_retries=0,
        retries=0,
    )
    return Result.from_run(run, controller)
