"""The one declared layout of the compiled code's vectors: state, parameters, auxiliary outputs.

The compiled kernel and integrator take plain float arrays (numba). Every slot of those
arrays is declared once here, in a table of name, unit and meaning; the index constants,
the packing of the parameter vector from :class:`rvmodel.Parameters` (``pack``) and the
unpacking of the output arrays for :class:`rvmodel.Result` (``unpack``) are generated from
the tables. Nothing else writes a slot number.

Each index namespace is a namedtuple of consecutive ints (``STATE.MS == 0``, …) with the
count as ``N``; numba freezes a global namedtuple as a constant, so ``y[STATE.MS]`` compiles
to a literal index and ``np.empty(STATE.N)`` works. Choices travel as named integer codes
(``LEAK.FANNO``, ``VARIANT.II``), never as floats compared with 1.5.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from ..physics.flows import LEAK as _FLOW_LEAK


def slots(name: str, table):
    """Index namespace for ``table`` (rows whose first item is the slot name): a namedtuple
    instance of consecutive ints, plus ``N`` (the number of slots)."""
    names = [row if isinstance(row, str) else row[0] for row in table]
    if len(set(names)) != len(names):
        raise ValueError(f"{name}: duplicate slot names")
    return namedtuple(name, [*names, "N"])(*range(len(names)), len(names))


def codes(name: str, choices):
    """Named integer codes for a choice (``codes("LEAK", ["NONE", "FANNO"]).FANNO == 1``)."""
    return namedtuple(name, list(choices))(*range(len(choices)))


# --- the state vector y (dy/dθ integrated over a revolution) --------------------------------
STATE_TABLE = (
    # name, unit, meaning
    ("MS", "kg", "suction (expansion) chamber gas mass"),
    ("TS", "K", "suction chamber gas temperature"),
    ("MD", "kg", "discharge chamber gas mass"),
    ("TD", "K", "discharge chamber gas temperature"),
    ("W", "rad/s", "rotor speed ω"),
    ("PHI", "rad", "cylinder lead over the rigid-vane position φ = θ_c − (θ − γ) (clearance model)"),
    ("WC", "rad/s", "cylinder speed ω_c (clearance model; rigid vane: integrates k'ω² + kθ̈)"),
    ("PSI", "rad", "twist ψ of the transducer coupling (clearance model with a motor inertia)"),
    ("WM", "rad/s", "motor rotor speed ω_m behind the coupling (clearance model with a motor inertia)"),
    ("PM", "kg", "gas mass in the supply plenum (supply line only)"),
    ("PT", "K", "gas temperature in the supply plenum (supply line only)"),
    ("T", "s", "time since the revolution began"),
    # the books: integrals over the revolution
    ("M_IN", "kg", "mass in through the inlet port"),
    ("M_OUT", "kg", "mass out through the discharge port"),
    ("H_IN", "J", "enthalpy in through the inlet port"),
    ("H_OUT", "J", "enthalpy out through the discharge port"),
    ("W_GAS", "J", "indicated work of the two chambers, ∮(p_s dV_s + p_d dV_d)"),
    ("Q", "J", "heat into the gas"),
    ("W_FRIC", "J", "friction work"),
    ("W_LOAD", "J", "work delivered to the load"),
    ("M_LEAK", "kg", "internal leakage suction → discharge"),
    ("W_IMPACT", "J", "work the vane-slot contact law dissipates, ∫(F − Kδ) dδ (clearance model)"),
    ("W_SQUEEZE", "J", "work the slot's squeeze film dissipates, ∫ c_sq ṡ² dt (clearance model)"),
)
STATE = slots("STATE", STATE_TABLE)
#: The right-hand side depends on the first N_DYN_RIGID states (rigid vane), the first
#: N_DYN_CLEARANCE (with a slot clearance) or the first N_DYN_SUPPLY (with the supply line,
#: with or without a clearance); the others are pure integrals.
N_DYN_RIGID = STATE.W + 1
N_DYN_CLEARANCE = STATE.WM + 1
N_DYN_SUPPLY = STATE.PT + 1
N_DYN = N_DYN_SUPPLY
#: Masses, temperatures and the rotor speed must stay positive: the first N_POSITIVE states.
N_POSITIVE = STATE.W + 1

# --- choices --------------------------------------------------------------------------------
LEAK = _FLOW_LEAK  # flows.internal_leakage's kind, declared with it
LOAD = codes("LOAD", ["MOTOR", "CONSTANT_SPEED"])
VARIANT = codes("VARIANT", ["I", "II"])
FRICTION = codes("FRICTION", ["ABS", "PAPER"])
SWITCH = codes("SWITCH", ["OFF", "ON"])
#: Flow directions the right-hand side may be told to hold (integrator, "Flow
#: reversals"): FREE takes each flow's direction from its sign, FORWARD / BACKWARD hold it.
FLOW = codes("FLOW", ["FREE", "FORWARD", "BACKWARD"])
#: The flows whose direction decides which enthalpy they carry (and, for the leakage, whose
#: viscosity the channel law takes): a kink in the right-hand side where they change sign.
#: Forward is inlet → s, d → outlet, s → d, i.e. down the pressure differences
#: p_in − p_s, p_d − p_out, p_s − p_d.
LOCK = slots("LOCK", ["INLET", "OUTLET", "LEAK"])

# --- the parameter vector P (SI, built once per run by the solver) ---------------------------
PARAM_TABLE = (
    # name, unit, meaning
    ("RR", "m", "rotor radius R_r"),
    ("RC", "m", "cylinder radius R_c"),
    ("L", "m", "chamber length l"),
    ("TV", "m", "vane thickness t"),
    ("V0", "m^3", "dead volume V₀ of each chamber"),
    ("AIN", "m^2", "largest inlet port area"),
    ("THIO", "rad", "inlet opening angle"),
    ("THIC", "rad", "inlet cut-off angle"),
    ("AD", "m^2", "largest discharge port area"),
    ("RAMP", "rad", "port ramp Δ"),
    ("PIN", "Pa", "inlet reservoir pressure"),
    ("TIN", "K", "inlet reservoir temperature"),
    ("HIN", "J/kg", "inlet reservoir enthalpy"),
    ("POUT", "Pa", "outlet reservoir pressure"),
    ("TOUT", "K", "outlet reservoir temperature (for backflow)"),
    ("HOUT", "J/kg", "outlet reservoir enthalpy"),
    ("LEAK", "code", "leakage model (LEAK)"),
    ("GAPR", "m", "radial gap at the tangency line"),
    ("GAPE", "m", "vane end-face gap"),
    ("CDLEAK", "-", "flow coefficient of the nozzle leakage model"),
    ("LTAN", "m", "equivalent channel length of the tangency gap"),
    ("HT", "code", "heat transfer (SWITCH)"),
    ("TWALL", "K", "wall temperature"),
    ("XI", "-", "friction ξ"),
    ("ZETA", "N m s/rad", "friction ζ"),
    ("FRICTION", "code", "friction form (FRICTION)"),
    ("LOAD", "code", "load model (LOAD)"),
    ("W0", "rad/s", "motor zero-torque speed ω₀ (set by the solver's controller each revolution)"),
    ("IR", "kg m^2", "rotor-side inertia in the equation of motion (flywheel, and a rigidly coupled J_m, for Type-I)"),
    (
        "IC",
        "kg m^2",
        "cylinder-side inertia in the equation of motion (flywheel, and a rigidly coupled J_m, for Type-II)",
    ),
    ("VARIANT", "code", "shaft on the rotor or the cylinder (VARIANT)"),
    ("CLEAR", "m", "vane-slot gap c on each side (0: rigid vane)"),
    ("KC", "N/m", "contact stiffness"),
    ("ZETAC", "-", "contact damping ratio"),
    ("JM", "kg m^2", "motor rotor inertia J_m beyond the torque transducer"),
    ("PBACK", "Pa", "slot back-space pressure"),
    ("COUPLED", "code", "motor rotor behind the compliant coupling (SWITCH; slot clearance and J_m > 0)"),
    ("KT", "N m/rad", "coupling stiffness"),
    ("CT", "N m s/rad", "coupling damping"),
    ("A1", "N m/(rad/s)", "motor coefficient a₁ (Eq. 23)"),
    ("A2", "N m/(rad/s)^2", "motor coefficient a₂"),
    ("A3", "N m/(rad/s)^3", "motor coefficient a₃"),
    ("A4", "N m/(rad/s)^4", "motor coefficient a₄"),
    ("A5", "N m/(rad/s)^5", "motor coefficient a₅"),
    ("A6", "N m/(rad/s)^6", "motor coefficient a₆"),
    ("SQZ", "N s m^2", "squeeze-film coefficient μ L b³ of the slot flank (0: dry slot)"),
    ("HMIN", "m", "smallest squeeze-film thickness (the flanks' roughness)"),
    ("HCA", "s/m", "Hunt–Crossley damping factor α of the contact (0: Kelvin–Voigt only)"),
    ("ASUP", "m^2", "effective area of the supply line's restriction (0: no supply line)"),
    ("VPL", "m^3", "supply plenum volume between the restriction and the inlet port"),
)
PARAM = slots("PARAM", PARAM_TABLE)
#: The motor polynomial's coefficients a₁…a₆ are the slice P[PARAM.A1 : PARAM.A1 + N_MOTOR].
N_MOTOR = PARAM.A6 - PARAM.A1 + 1

# --- auxiliary outputs of the right-hand side ------------------------------------------------
AUX_TABLE = (
    ("PS", "Pa", "suction chamber pressure"),
    ("PD", "Pa", "discharge chamber pressure"),
    ("VS", "m^3", "suction chamber volume"),
    ("VD", "m^3", "discharge chamber volume"),
    ("MG", "N m", "gas torque M_g (with the slot back-space term)"),
    ("MF", "N m", "friction torque M_f"),
    ("LOAD", "N m", "torque in the transducer shaft, J_m ω̇_shaft − M_m (the output torque)"),
    ("ALPHA", "rad/s^2", "rotor angular acceleration"),
    ("K", "-", "kinematic ratio k"),
    ("KP", "1/rad", "dk/dθ"),
    ("MIN", "kg/s", "inlet port flow"),
    ("MOUT", "kg/s", "discharge port flow"),
    ("MLEAK", "kg/s", "internal leakage suction → discharge"),
    ("QS", "W", "heat into the suction chamber gas"),
    ("QD", "W", "heat into the discharge chamber gas"),
    ("ALPHA_C", "rad/s^2", "cylinder angular acceleration"),
    ("FC", "N", "contact force, signed by the slot wall"),
    ("MOTOR", "N m", "the motor's torque −M_m"),
    ("PUP", "Pa", "pressure upstream of the inlet port (the reservoir's, or the supply plenum's)"),
)
AUX = slots("AUX", AUX_TABLE)

# --- integrator outputs ------------------------------------------------------------------------
COUNT = slots("COUNT", ["STEPS", "REJECTED", "JACOBIANS", "RHS", "EVENTS"])
EXTREME = slots("EXTREME", ["H_LAST", "F_MAX", "T_MAX", "T_MIN"])
STATUS = codes("STATUS", ["OK", "RANGE", "STEP_UNDERFLOW", "STOPPED"])

N_STATE = STATE.N
N_AUX = AUX.N
N_PARAM = PARAM.N


def pack(table, values: dict) -> np.ndarray:
    """A float vector in the order of ``table`` from ``values`` (slot name → value).

    Every slot must be given, and nothing else: a missing or unknown name raises KeyError.
    """
    names = [row[0] for row in table]
    missing = [n for n in names if n not in values]
    extra = [n for n in values if n not in names]
    if missing or extra:
        raise KeyError(f"pack: missing {missing}, unknown {extra}")
    return np.array([float(values[n]) for n in names])


def unpack(table, arr) -> dict:
    """Slot name → column (``arr[..., i]``) for an array whose last axis follows ``table``."""
    arr = np.asarray(arr)
    return {row[0]: arr[..., i] for i, row in enumerate(table)}


def describe(table) -> list[tuple[int, str, str, str]]:
    """(index, name, unit, meaning) rows, for documentation and tests."""
    return [(i, *row) for i, row in enumerate(table)]
