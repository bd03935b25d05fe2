"""Model parameters: one immutable record, every field with unit, default and provenance.

Defaults describe the paper's prototype (Table 1, Table 2). Values the paper does not give
are marked ``assumption`` (a physically argued estimate: a mass estimate, a catalogue motor
class, docs/model.md) or ``calibrated`` (fitted once, for all six Table-3 cases together, by
``rvmodel calibrate``: the inlet cut-off and the motor slope; see docs/validation.md).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field, fields

import numpy as np

P_ATM_BAR = 1.01325


@dataclass(frozen=True)
class Control:
    """How a front end (the dashboard) offers a field: a teaching choice, never a limit.

    The field's own ``lo``/``hi`` decide what is allowed; ``soft`` is the range offered
    (slider ends, or the hint of a number field), ``step`` the widget's step. ``group`` is
    ``"main"`` for the main controls or the heading of the advanced section the field is
    shown under. ``label``, ``hint`` and ``format`` are for the main controls (a short
    label with the unit, a one-line help text, the slider's number format); an advanced
    field is labelled by its name and unit and explained by its ``doc``.
    """

    group: str
    soft: tuple[float, float] | None = None
    step: float | None = None
    label: str | None = None
    hint: str | None = None
    format: str | None = None


MAIN = "main"
_FRICTION, _LEAKAGE, _PORTS = "Friction (Eq. 22)", "Leakage", "Ports"
_LOAD, _GAS, _GEOMETRY = "Inertias and load", "Gas and heat transfer", "Geometry (paper Table 2)"
#: The order in which a front end shows the groups (the dashboard's advanced section).
CONTROL_GROUPS = (MAIN, _FRICTION, _LEAKAGE, _PORTS, _LOAD, _GAS, _GEOMETRY)


def _f(
    default,
    unit,
    provenance,
    doc,
    lo=None,
    hi=None,
    lo_open=False,
    hi_open=False,
    choices=None,
    none_ok=False,
    plausible=None,
    control=None,
):
    return field(
        default=default,
        metadata=dict(
            unit=unit,
            provenance=provenance,
            doc=doc,
            lo=lo,
            hi=hi,
            lo_open=lo_open,
            hi_open=hi_open,
            choices=choices,
            none_ok=none_ok,  # None is a valid value (its meaning is in the doc)
            plausible=plausible,  # (low, high, provenance): the physically plausible range (calibration bounds)
            control=control,  # Control: how the dashboard offers the field (None: no control)
        ),
    )


@dataclass(frozen=True)
class Parameters:
    """All inputs of one operating point. Build with keywords, change with :meth:`replace`.

    Invalid values raise ``ValueError`` naming the field, the value and the allowed range.
    ``Parameters.describe()`` lists every field with unit, default and provenance.
    """

    # --- operating point -------------------------------------------------------------
    inlet_pressure_bar_g: float = _f(
        3.0,
        "bar (gauge)",
        "paper Table 3 (2 and 3 bar g)",
        "Inlet reservoir pressure above atmospheric (1.01325 bar); must exceed the outlet pressure.",
        0.0,
        20.0,
        lo_open=True,
        control=Control(
            MAIN,
            soft=(0.5, 8.0),
            step=0.1,
            label="Inlet pressure, bar (gauge)",
            hint="Inlet reservoir pressure above atmospheric. Paper: 2-3 bar(g) measured, 5 bar(g) design study.",
            format="0.0",
        ),
    )
    speed_rpm: float = _f(
        240.0,
        "rev/min",
        "paper Table 3 (120-360 rpm)",
        "Mean shaft speed. With the motor load the motor's zero-torque speed is "
        "adjusted (as the paper's frequency controller does) so that the cycle-mean "
        "shaft speed equals this value.",
        0.0,
        3000.0,
        lo_open=True,
        control=Control(
            MAIN,
            soft=(60.0, 1200.0),
            step=1.0,
            label="Speed, rev/min",
            hint="Mean shaft speed. Paper: 120-360 rpm measured, 240-600 rpm studied.",
            format="0",
        ),
    )
    variant: str = _f(
        "I",
        "-",
        "paper §2, §5.3",
        "'I': shaft, load and flywheel on the rotor (the prototype). "
        "'II': shaft on the cylinder, rotor driven through the vane slot.",
        choices=("I", "II"),
        control=Control(
            MAIN,
            label="Variant",
            hint="Type-I: shaft on the rotor (the prototype). Type-II: shaft on the cylinder (paper Fig. 12).",
        ),
    )
    flywheel_inertia_kgm2: float = _f(
        0.0,
        "kg m^2",
        "paper §5.2 (Fig. 11)",
        "Flywheel inertia added to the shaft member.",
        0.0,
        1.0,
        control=Control(
            MAIN,
            soft=(0.0, 0.01),
            step=1e-4,
            label="Flywheel inertia, kg m²",
            hint="Flywheel added to the shaft member (paper Fig. 11).",
            format="0.0000",
        ),
    )
    slot_clearance_mm: float = _f(
        0.0,
        "mm",
        "paper §4.4 (not modelled there)",
        "Total vane-slot clearance (c/2 each side). 0 = rigid vane.",
        0.0,
        0.5,
        control=Control(
            MAIN,
            soft=(0.0, 0.2),
            step=0.005,
            label="Slot clearance, mm",
            hint="Total vane-slot clearance; 0 = rigid vane. Causes vane knocking (paper §4.4).",
            format="0.000",
        ),
    )
    outlet_pressure_bar: float = _f(
        P_ATM_BAR,
        "bar (absolute)",
        "paper §3 (discharge to atmosphere)",
        "Outlet reservoir pressure.",
        0.1,
        20.0,
    )
    inlet_temperature_K: float = _f(300.0, "K", "assumption", "Inlet reservoir temperature.", 150.0, 600.0)

    # --- geometry (paper Table 2) ----------------------------------------------------
    rotor_radius_mm: float = _f(
        29.0, "mm", "paper Table 2", "Rotor radius R_r.", 1.0, 500.0, control=Control(_GEOMETRY, (10.0, 60.0), 0.5)
    )
    cylinder_radius_mm: float = _f(
        35.0,
        "mm",
        "paper Table 2",
        "Cylinder inner radius R_c.",
        1.0,
        500.0,
        control=Control(_GEOMETRY, (10.0, 70.0), 0.5),
    )
    chamber_length_mm: float = _f(
        10.0,
        "mm",
        "paper Table 2's working volume 12.0 cm^3 = crescent pi(R_c^2 - R_r^2) l (docs/model.md §1)",
        "Axial chamber length l. Table 2 contradicts itself: it states l = 25 mm, but its working volume "
        "12.0 cm^3 is the crescent volume for l = 10 mm (12.06 cm^3; 25 mm gives 30.2 cm^3). 10 mm is the "
        "reading that matches the measured peaks (docs/validation.md); 25 mm is one --set away.",
        1.0,
        500.0,
        control=Control(_GEOMETRY, (5.0, 100.0), 0.5),
    )
    vane_length_mm: float = _f(
        16.0,
        "mm",
        "paper Table 2",
        "Vane length; must exceed the largest protrusion 2(R_c - R_r).",
        0.1,
        500.0,
        control=Control(_GEOMETRY, (5.0, 40.0), 0.5),
    )
    vane_thickness_mm: float = _f(
        4.0,
        "mm",
        "paper Table 2 ('vane width')",
        "Vane thickness t.",
        0.1,
        50.0,
        control=Control(_GEOMETRY, (1.0, 10.0), 0.1),
    )
    slot_back_pressure_bar: float | None = _f(
        None,
        "bar (absolute)",
        "assumption: the slot's back space is vented to the outlet (docs/model.md §5)",
        "Pressure in the vane slot's back space, which takes the volume t l dR_rc the vane leaves the chambers: "
        "the vane term of the gas torque is -(p_s + p_d - 2 p_back)(t l/2) dR_rc/dθ. None = the outlet pressure; "
        "0 = the paper's implicit zero.",
        0.0,
        20.0,
        none_ok=True,
    )
    dead_volume_cm3: float = _f(
        0.1,
        "cm^3",
        "assumption (docs/model.md §1)",
        "Dead (port) volume V0 added to each chamber.",
        0.0,
        10.0,
        lo_open=True,
    )

    # --- ports (not given in the paper) ----------------------------------------------
    inlet_area_mm2: float = _f(
        20.0,
        "mm^2",
        "assumption: the middle of docs/model.md §2's 10-30 mm^2 (not identifiable from Table 3, docs/model.md §8)",
        "Largest effective inlet port area A_in,max.",
        0.0,
        500.0,
        lo_open=True,
        plausible=(10.0, 30.0, "docs/model.md §2: A_in,max of order 10-30 mm^2"),
        control=Control(_PORTS, (1.0, 100.0), 1.0),
    )
    inlet_open_deg: float = _f(0.0, "deg", "assumption", "Inlet port opening angle θ_io.", 0.0, 90.0)
    inlet_cutoff_deg: float = _f(
        182.59,
        "deg",
        "calibrated: `rvmodel calibrate` on Table 3, 1-sigma 7.1 (docs/validation.md)",
        "Inlet cut-off angle θ_ic (the paper gives none; it sets the built-in volume ratio S(2π)/S(θ_ic)).",
        20.0,
        350.0,
        plausible=(100.0, 260.0, "assumption: a built-in volume ratio between ≈ 8 and ≈ 1.1"),
        control=Control(_PORTS, (60.0, 300.0), 1.0),
    )
    discharge_area_mm2: float = _f(
        50.0,
        "mm^2",
        "assumption (docs/model.md §2)",
        "Largest effective discharge port area A_d,max.",
        0.0,
        1000.0,
        lo_open=True,
        plausible=(20.0, 100.0, "docs/model.md §2: A_d,max of order 50 mm^2"),
        control=Control(_PORTS, (5.0, 200.0), 1.0),
    )
    port_ramp_deg: float = _f(10.0, "deg", "assumption", "Opening/closing ramp Δ of both ports.", 0.1, 90.0)

    # --- leakage and heat transfer ---------------------------------------------------
    leakage_model: str = _f(
        "fanno",
        "-",
        "paper §2.2 (Fanno flow after Subiantoro et al.)",
        "'fanno' channel flow, 'nozzle' isentropic nozzle with a flow coefficient, or 'none'.",
        choices=("fanno", "nozzle", "none"),
        control=Control(_LEAKAGE),
    )
    radial_gap_um: float = _f(
        20.0,
        "µm",
        "assumption (10-30 µm)",
        "Radial rotor-cylinder gap at the tangency line.",
        0.0,
        500.0,
        plausible=(10.0, 30.0, "docs/model.md §4: clearances 10-30 µm"),
        control=Control(_LEAKAGE, (0.0, 100.0), 1.0),
    )
    end_gap_um: float = _f(
        20.0,
        "µm",
        "assumption (10-30 µm)",
        "Axial gap at each vane end face (the rotor end-face paths are not modelled separately).",
        0.0,
        500.0,
        plausible=(10.0, 30.0, "docs/model.md §4: clearances 10-30 µm"),
        control=Control(_LEAKAGE, (0.0, 100.0), 1.0),
    )
    leak_flow_coefficient: float = _f(
        0.6, "-", "assumption", "Flow coefficient of the 'nozzle' leakage model.", 0.0, 1.0
    )
    heat_transfer: bool = _f(
        True,
        "-",
        "paper §2.2 (Liu & Zhou correlation)",
        "Liu & Zhou heat transfer on; False = adiabatic chambers.",
        control=Control(_GAS),
    )
    wall_temperature_K: float = _f(300.0, "K", "assumption", "Chamber wall temperature.", 150.0, 600.0)

    # --- fluid -----------------------------------------------------------------------
    gas: str = _f(
        "real",
        "-",
        "paper §2.2 (REFPROP; CoolProp HEOS here)",
        "'real' (CoolProp Helmholtz EOS for air, tabulated) or 'ideal' (ideal gas).",
        choices=("real", "ideal"),
        control=Control(_GAS),
    )

    # --- friction (paper Eq. 22, Table 1) -------------------------------------------
    friction_xi: float = _f(
        0.3,
        "-",
        "paper Table 1",
        "ξ: friction torque per unit gas torque.",
        0.0,
        0.95,
        control=Control(_FRICTION, (0.0, 0.9), 0.01),
    )
    friction_zeta_Nms: float = _f(
        5.0e-3 / (2.0 * math.pi),
        "N m s/rad",
        "paper Table 1: ζ = 5.0e-3 with no unit given, read as N m per (rev/s) = 7.96e-4 N m s/rad; the reading "
        "per rad/s (5e-3 N m s/rad) leaves 4 of 6 Table-3 peaks and a fit drives ζ to zero (docs/validation.md)",
        "ζ: viscous friction torque per unit speed (Eq. 22 reads ζθ_r; taken as ζω). The paper gives no unit "
        "and says its ξ and ζ were chosen to fit its measurements.",
        0.0,
        1.0,
        plausible=(
            1e-4,
            1e-2,
            "assumption: Table 1's 5e-3 within a factor 2 up, to bearing-only friction "
            "(1e-4) down; the paper gives no unit for ζ",
        ),
        control=Control(_FRICTION, (0.0, 0.05), 5e-4),
    )
    friction_form: str = _f(
        "abs",
        "-",
        "docs/model.md §5 (departure from Eq. 22)",
        "'abs': M_f = ξ|M_g| + ζω (friction opposes motion; default). 'paper': the literal signed M_f = ξ M_g + ζω.",
        choices=("abs", "paper"),
        control=Control(_FRICTION),
    )

    # --- load (paper Eq. 23) ---------------------------------------------------------
    load: str = _f(
        "motor",
        "-",
        "paper §3 (induction motor brake)",
        "'motor': polynomial motor curve of (ω - ω_0); 'constant_speed': ideal speed controller.",
        choices=("motor", "constant_speed"),
        control=Control(_LOAD),
    )
    coupling_stiffness_Nm_rad: float = _f(
        300.0,
        "N m/rad",
        "assumption: torque transducer and two bellows couplings in series (small in-line transducers and "
        "couplings: 100-2000 N m/rad)",
        "Torsional stiffness of the drive train between the expander shaft and the motor rotor. Used only with a "
        "slot clearance and motor_inertia_kgm2 > 0: the motor rotor is then its own degree of freedom behind this "
        "spring, so a vane impact does not shake it (the rigid vane couples J_m rigidly).",
        1.0,
        1e6,
        plausible=(100.0, 2000.0, "assumption: small in-line torque transducers and bellows couplings"),
    )
    coupling_damping_ratio: float = _f(
        0.05,
        "-",
        "assumption: steel couplings, lightly damped (0.02-0.1)",
        "Damping ratio of the drive-train coupling's torsional mode (with a slot clearance only).",
        0.0,
        2.0,
    )
    motor_a1: float = _f(
        -0.1532,
        "N m/(rad/s)",
        "calibrated: `rvmodel calibrate` on Table 3 with the prior -0.18±0.1 of a 0.37 kW 4-pole motor "
        "(rated torque / rated slip speed, docs/model.md §5), 1-sigma 0.057 (docs/validation.md)",
        "Eq. 23 coefficient a1, the motor's torque-speed slope (negative: braking above the zero-torque speed).",
        -100.0,
        0.0,
        hi_open=True,
        plausible=(-0.9, -0.05, "docs/model.md §5: 4-pole motors of 0.18-0.75 kW (rated torque / rated slip)"),
        control=Control(_LOAD, (-5.0, -0.01), 0.01),
    )
    motor_a2: float = _f(0.0, "N m/(rad/s)^2", "assumption", "Eq. 23 coefficient a2.", -1e3, 1e3)
    motor_a3: float = _f(0.0, "N m/(rad/s)^3", "assumption", "Eq. 23 coefficient a3.", -1e3, 1e3)
    motor_a4: float = _f(0.0, "N m/(rad/s)^4", "assumption", "Eq. 23 coefficient a4.", -1e3, 1e3)
    motor_a5: float = _f(0.0, "N m/(rad/s)^5", "assumption", "Eq. 23 coefficient a5.", -1e3, 1e3)
    motor_a6: float = _f(0.0, "N m/(rad/s)^6", "assumption", "Eq. 23 coefficient a6.", -1e3, 1e3)

    # --- inertias (not given in the paper) -------------------------------------------
    rotor_inertia_kgm2: float = _f(
        1.0e-4,
        "kg m^2",
        "assumption: mass estimate at l = 10 mm (steel disc R 29 mm x 10 mm: 0.87e-4; shaft 15 mm x 150 mm: "
        "0.06e-4; vane: 0.05e-4)",
        "Rotor (with vane and shaft) moment of inertia I_r.",
        0.0,
        1.0,
        lo_open=True,
        plausible=(0.8e-4, 1.5e-4, "mass estimate at l = 10 mm, shaft length 100-250 mm"),
        control=Control(_LOAD, (1e-5, 5e-3), 1e-5),
    )
    cylinder_inertia_kgm2: float = _f(
        1.5e-3,
        "kg m^2",
        "assumption: mass estimate at l = 10 mm (steel ring R 35-50 mm x 10 mm: 0.59e-3; two end plates "
        "R 50 mm x 6 mm: 0.92e-3); docs/model.md §6 range 1.1-2.2e-3",
        "Cylinder (with its end plates) moment of inertia I_c. The paper says it is the heavier part.",
        0.0,
        1.0,
        lo_open=True,
        plausible=(1.1e-3, 2.2e-3, "docs/model.md §6: steel cylinder with end plates at l = 10 mm"),
        control=Control(_LOAD, (1e-4, 1e-2), 1e-4),
    )
    motor_inertia_kgm2: float = _f(
        8.5e-4,
        "kg m^2",
        "assumption: motor class 0.37 kW 4-pole IEC 71 induction motor (catalogue rotor inertia 7-9e-4) plus "
        "coupling halves 0.5e-4; docs/model.md §5 range 2e-4-3.3e-3 for 0.25-0.75 kW",
        "Inertia J_m of the brake motor's rotor and coupling, beyond the torque transducer (paper §3). It adds to "
        "the shaft member in the equation of motion; the transducer reads J_m dω/dt - M_m (output_torque_Nm). "
        "0 gives the paper's M_out = -M_m. No effect with load = 'constant_speed'.",
        0.0,
        1.0,
        plausible=(2e-4, 3.3e-3, "docs/model.md §5: catalogue rotor inertias of 0.25-0.75 kW motors"),
        control=Control(_LOAD, (0.0, 5e-3), 1e-5),
    )

    # --- vane-slot contact (beyond the paper, docs/model.md §7) -------------------------
    contact_stiffness_N_m: float = _f(
        5.0e7,
        "N/m",
        "assumption: the vane's bending stiffness 3EI/L^3 of a 4 x 10 mm steel vane over its protrusion L = "
        "8-12 mm (2e7-1.6e8)",
        "Contact stiffness K of the vane on a slot wall.",
        1e3,
        1e12,
    )
    contact_restitution: float = _f(
        0.7,
        "-",
        "assumption (lubricated steel, 0.5-0.8)",
        "Coefficient of restitution e of a vane-slot impact.",
        0.05,
        1.0,
    )

    # --- numerics --------------------------------------------------------------------
    rtol: float = _f(1e-5, "-", "numerics", "Relative tolerance of the step-size control.", 1e-10, 1e-2)
    steady_tol: float = _f(
        1e-4,
        "-",
        "numerics",
        "Cycle-to-cycle change (relative) below which the periodic state is reached.",
        1e-9,
        1e-1,
    )
    max_revolutions: int = _f(40, "-", "numerics", "Most revolutions run to reach the periodic state.", 2, 1000)

    # --- lubricated slot and the rig's supply line (beyond the paper; docs/model.md §4, §7) --
    # (appended after the numerics so that the earlier fields keep their positions)
    squeeze_viscosity_Pa_s: float = _f(
        0.0,
        "Pa s",
        "assumption: ISO VG 10-100 mineral oils at 40 °C (ISO 3448: 10-100 mm^2/s at ~870 kg/m^3, "
        "0.009-0.09 Pa s); 0 = a dry slot",
        "Viscosity of the oil film on the vane's flanks in the cylinder slot (with a slot clearance only). The film "
        "the vane closes is squeezed out, F = mu L b^3 (dh/dt)/h^3 over the flank (docs/model.md §7). 0: no film.",
        0.0,
        10.0,
        plausible=(0.0, 0.09, "a dry slot, to ISO 3448 grades VG 10-100 at 40 °C (0.009-0.09)"),
    )
    squeeze_flank_depth_mm: float = _f(
        5.0,
        "mm",
        "assumption: the vane's depth in the cylinder slot, 16 mm vane less its 0-12 mm protrusion (4-16 mm), "
        "partly wetted",
        "Wetted depth of the vane's flank in the slot (radial); the flank's other side is the chamber length. "
        "Used only with squeeze_viscosity_Pa_s > 0.",
        0.0,
        100.0,
        lo_open=True,
        plausible=(1.0, 10.0, "the vane's 4-16 mm depth in the slot, partly wetted"),
    )
    squeeze_film_min_um: float = _f(
        1.0,
        "µm",
        "assumption: combined roughness of two ground steel flanks (Ra 0.2-0.8 µm each)",
        "Smallest film thickness of the squeeze film: the film is the remaining gap plus this, so its force stays "
        "bounded as the gap closes and it damps the contact too. Used only with squeeze_viscosity_Pa_s > 0.",
        0.0,
        50.0,  # (a floor above the gap's scale means no film model)
        lo_open=True,
        plausible=(0.3, 3.0, "ground steel, Ra 0.2-0.8 µm per surface"),
    )
    contact_hc_damping_s_m: float = _f(
        0.0,
        "s/m",
        "assumption: Hunt & Crossley (1975) damping factor, 0.08-0.32 s/m for steel, bronze and ivory (as quoted by "
        "Marhefka & Orin 1999); 0 = Kelvin-Voigt only",
        "Hunt-Crossley term K alpha delta d(delta)/dt added to the contact force: a loss that grows with impact "
        "speed v (e ≈ 1 - (2/3) alpha v). With contact_restitution = 1 the contact is pure Hunt-Crossley.",
        0.0,
        100.0,
        plausible=(0.0, 0.32, "none, to Hunt & Crossley 1975 for metals (0.08-0.32)"),
    )
    supply_line: bool = _f(
        False,
        "-",
        "beyond the paper (issue 22): off = the paper's model",
        "Feed the inlet port through the rig's supply line: a restriction (supply_area_mm2) into a plenum "
        "(supply_plenum_volume_cm3) between the inlet reservoir and the port (docs/model.md §4). Off: the port is "
        "fed at the reservoir state, the paper's model exactly.",
    )
    supply_area_mm2: float = _f(
        10.0,
        "mm^2",
        "assumption: a 6-8 mm bore supply hose (28-50 mm^2) down to a miniature regulator (ISO 6358 sonic "
        "conductance C = 0.4-2 dm^3/(s bar), effective area S ≈ 5 C = 2-10 mm^2)",
        "Effective area of the supply line's restriction (regulator and hose) between the inlet reservoir and "
        "the plenum that feeds the inlet port. Used only with supply_line = true.",
        lo=0.0,
        lo_open=True,
        hi=1e6,
        plausible=(2.0, 50.0, "a miniature regulator's effective area to a 6-8 mm hose bore"),
    )
    supply_plenum_volume_cm3: float = _f(
        50.0,
        "cm^3",
        "assumption: a 1-2 m hose of 6-8 mm bore plus the inlet manifold (30-100 cm^3); 5-500 the range",
        "Volume between the supply restriction and the inlet port (hose, manifold). Used only with supply_line = true.",
        0.0,
        1e6,
        lo_open=True,
        plausible=(5.0, 500.0, "hose and manifold volumes"),
    )

    def __post_init__(self):
        for f in fields(self):
            value = _check_field(f, getattr(self, f.name))
            object.__setattr__(self, f.name, value)  # numpy scalars become plain int/float
        p_in = P_ATM_BAR + self.inlet_pressure_bar_g
        if not p_in > self.outlet_pressure_bar:
            raise ValueError(
                f"inlet_pressure_bar_g = {self.inlet_pressure_bar_g!r} gives an inlet pressure of {p_in:g} bar(a), "
                f"not above outlet_pressure_bar = {self.outlet_pressure_bar!r} (allowed: inlet_pressure_bar_g > "
                f"{self.outlet_pressure_bar - P_ATM_BAR:g})"
            )
        eps = self.cylinder_radius_mm - self.rotor_radius_mm
        if eps <= 0:
            raise ValueError(
                f"rotor_radius_mm = {self.rotor_radius_mm!r} must be smaller than cylinder_radius_mm = "
                f"{self.cylinder_radius_mm!r} (allowed: 0 < rotor_radius_mm < cylinder_radius_mm)"
            )
        if self.vane_length_mm <= 2.0 * eps:
            raise ValueError(
                f"vane_length_mm = {self.vane_length_mm!r} is shorter than the vane's largest protrusion "
                f"2(R_c - R_r) = {2 * eps:g} mm (allowed: vane_length_mm > {2 * eps:g})"
            )
        if self.vane_thickness_mm >= 2.0 * self.rotor_radius_mm:
            raise ValueError(
                f"vane_thickness_mm = {self.vane_thickness_mm!r} must be below the rotor diameter "
                f"{2 * self.rotor_radius_mm:g} mm"
            )
        dip = _volume_dip_cm3(self)
        if self.dead_volume_cm3 < 2.0 * dip and self._vane_is_the_change():
            t_max = _largest_vane_thickness_mm(self)
            raise ValueError(
                f"vane_thickness_mm = {self.vane_thickness_mm!r} is too thick for this geometry with dead_volume_cm3 = "
                f"{self.dead_volume_cm3!r}: the vane's half-volume makes the chamber volume dip {dip:.3g} cm^3 below "
                f"V0 near the tangency line (allowed: vane_thickness_mm <= {t_max:.3g}, or dead_volume_cm3 >= "
                f"{2.0 * dip:.3g})"
            )
        if self.dead_volume_cm3 < 2.0 * dip:
            raise ValueError(
                f"dead_volume_cm3 = {self.dead_volume_cm3!r} is too small for this geometry: the vane's half-volume "
                f"makes the chamber volume dip {dip:.3g} cm^3 below V0 near the tangency line "
                f"(allowed: dead_volume_cm3 >= {2.0 * dip:.3g})"
            )
        if not self.inlet_open_deg < self.inlet_cutoff_deg:
            raise ValueError(
                f"inlet_cutoff_deg = {self.inlet_cutoff_deg!r} must be after inlet_open_deg = "
                f"{self.inlet_open_deg!r} (allowed: inlet_open_deg < inlet_cutoff_deg <= 350)"
            )

    def _vane_is_the_change(self) -> bool:
        """True if the vane is thicker than the default while the dead volume is the default one."""
        d = type(self).__dataclass_fields__
        return (
            self.dead_volume_cm3 == d["dead_volume_cm3"].default
            and self.vane_thickness_mm > d["vane_thickness_mm"].default
        )

    # ------------------------------------------------------------------------------
    def replace(self, **changes) -> Parameters:
        """A copy with ``changes`` applied (validated). Unknown names raise ValueError."""
        names = {f.name for f in fields(self)}
        for k in changes:
            if k not in names:
                raise ValueError(f"unknown parameter {k!r} (see `rvmodel params` for the list)")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def describe(cls) -> list[dict]:
        """One dict per field: name, default, unit, provenance, allowed (text), low, high
        (numbers or None; see ``allowed`` for open/closed ends), choices, plausible (the
        physically plausible range, the calibration bounds, with its source; "" if none), doc."""
        out = []
        for f in fields(cls):
            m = f.metadata
            out.append(
                dict(
                    name=f.name,
                    default=f.default,
                    unit=m["unit"],
                    provenance=m["provenance"],
                    allowed=_range_text(m, f.type),
                    low=m["lo"],
                    high=m["hi"],
                    choices=m["choices"],
                    plausible=(
                        f"{m['plausible'][0]:g} … {m['plausible'][1]:g} ({m['plausible'][2]})" if m["plausible"] else ""
                    ),
                    doc=m["doc"],
                )  # fmt: skip
            )
        return out

    @classmethod
    def field_type(cls, name: str):
        for f in fields(cls):
            if f.name == name:
                return _field_python_type(f)
        raise ValueError(f"unknown parameter {name!r} (see `rvmodel params` for the list)")

    @classmethod
    def check_value(cls, name: str, value):
        """``value`` as field ``name`` takes it (type, choices, finite, range; not the checks
        across fields); raises ValueError naming the field and what is allowed."""
        cls.field_type(name)  # unknown name: ValueError
        return _check_field(cls.__dataclass_fields__[name], value)

    @classmethod
    def parse_value(cls, name: str, text: str):
        """Parse ``text`` as a value of field ``name`` by the field's type (for the CLI's
        ``--set`` and parameter files): numbers, ``true``/``false``, the listed words, and
        ``none`` where None is allowed. Raises ValueError with a message without the name."""
        ftype = cls.field_type(name)
        text = text.strip()
        if text == "":
            raise ValueError("no value")
        if text.lower() == "none" and cls.__dataclass_fields__[name].metadata["none_ok"]:
            return None
        if ftype is bool:
            if text.lower() not in ("true", "false"):
                raise ValueError("must be true or false")
            return text.lower() == "true"
        if ftype is int:
            try:
                return int(text)
            except ValueError:
                raise ValueError("must be an integer") from None
        if ftype is float:
            try:
                return float(text)
            except ValueError:
                raise ValueError("must be a number") from None
        return text

    @classmethod
    def controls(cls, group: str | None = None) -> dict[str, Control]:
        """{field: Control} of the fields a front end offers: by group (``CONTROL_GROUPS``),
        then in declaration order.

        ``group`` selects one group (``MAIN`` or an advanced heading); ``None`` gives all.
        The dashboard builds its controls from these (one declaration per parameter).
        """
        found = [(f.name, f.metadata["control"]) for f in fields(cls) if f.metadata["control"] is not None]
        found.sort(key=lambda item: CONTROL_GROUPS.index(item[1].group))  # stable: declaration order kept
        return {name: c for name, c in found if group is None or c.group == group}

    @classmethod
    def plausible_range(cls, name: str):
        """(low, high, provenance) of a field's physically plausible values (the calibration
        bounds), or None where none is declared."""
        cls.field_type(name)  # unknown names raise
        return cls.__dataclass_fields__[name].metadata["plausible"]

    @property
    def inlet_pressure_bar_abs(self) -> float:
        """Inlet reservoir pressure, absolute (bar)."""
        return P_ATM_BAR + self.inlet_pressure_bar_g

    @property
    def pressure_ratio(self) -> float:
        """Inlet over outlet absolute pressure (-)."""
        return (P_ATM_BAR + self.inlet_pressure_bar_g) / self.outlet_pressure_bar


_TYPES = {"float": float, "int": int, "str": str, "bool": bool, "float | None": float}


def _field_python_type(f):
    return _TYPES[f.type] if isinstance(f.type, str) else f.type


_FIELD_NAMES = frozenset(f.name for f in fields(Parameters))
_dataclass_init = Parameters.__init__


def _init(self, *args, **kwargs):
    """The dataclass __init__, with ValueError (not TypeError) for unknown or extra arguments."""
    for k in kwargs:
        if k not in _FIELD_NAMES:
            raise ValueError(f"unknown parameter {k!r} (see `rvmodel params` for the list)")
    if len(args) > len(_FIELD_NAMES):
        raise ValueError(f"Parameters takes at most {len(_FIELD_NAMES)} values, {len(args)} given")
    try:
        _dataclass_init(self, *args, **kwargs)
    except TypeError as exc:  # e.g. a field given both by position and by name
        raise ValueError(f"Parameters: {exc}") from None


_init.__doc__ = _dataclass_init.__doc__
_init.__signature__ = __import__("inspect").signature(_dataclass_init)
Parameters.__init__ = _init


def _largest_vane_thickness_mm(p) -> float:
    """Largest vane thickness (mm) whose volume dip the dead volume of ``p`` covers (bisection)."""
    import types

    def ok(t):
        q = types.SimpleNamespace(**{**p.to_dict(), "vane_thickness_mm": t})
        return p.dead_volume_cm3 >= 2.0 * _volume_dip_cm3(q)

    lo, hi = 0.0, p.vane_thickness_mm
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _range_text(m, ftype) -> str:
    if m["choices"]:
        return " | ".join(m["choices"])
    if ftype in ("bool", bool):
        return "true | false"
    lo = "(" if m["lo_open"] else "["
    hi = ")" if m["hi_open"] else "]"
    return f"{lo}{m['lo']:g}, {m['hi']:g}{hi}" + (" or none" if m.get("none_ok") else "")


def _volume_dip_cm3(p) -> float:
    """How far (cm³) the half-vane correction takes S(θ) − (t l/2)(R_rc − R_r) below zero.

    Near θ = 0 the vane's protrusion grows like θ² and the swept volume like θ³, so the
    chamber volume V_s = V₀ + S − (t l/2)(R_rc − R_r) dips below V₀ (and V_d near 2π);
    V₀ must be large enough to keep the chamber volume positive. Uses the geometry's pure
    Python functions (no compilation here: every Parameters() runs this, a dashboard page
    as it opens among them; _jit.plain).
    """
    from ._jit import plain
    from .physics import geometry

    theta = np.linspace(0.0, np.pi / 2.0, 2001)
    rr, rc = p.rotor_radius_mm * 1e-3, p.cylinder_radius_mm * 1e-3
    length, t = p.chamber_length_mm * 1e-3, p.vane_thickness_mm * 1e-3
    swept = plain(geometry.swept_area_integral)
    vane_length = plain(geometry.vane_length)
    s = swept(theta, rr, rc, length)
    vane = 0.5 * t * length * (vane_length(theta, rr, rc) - rr)
    return float(max(0.0, -(s - vane).min()) * 1e6)


def _check_field(f, value):
    """Validate one field; returns the value as the field's plain Python type."""
    m = f.metadata
    ftype = _field_python_type(f)
    if value is None and m["none_ok"]:
        return None
    if ftype is str:
        if value not in m["choices"]:
            raise ValueError(f"{f.name} = {value!r} is not allowed (allowed: {_range_text(m, ftype)})")
        return value
    if ftype is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{f.name} = {value!r} must be true or false")
        return bool(value)
    _check_number(f.name, value, m, ftype)
    _check_range(f.name, value, m, ftype)
    return int(value) if ftype is int else float(value)


def _check_number(name: str, value, m, ftype) -> None:
    """``value`` is a real number (not a bool), whole for an int field, and finite."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} = {value!r} must be a number (allowed: {_range_text(m, ftype)})")
    if ftype is int and int(value) != value:
        raise ValueError(f"{name} = {value!r} must be an integer (allowed: {_range_text(m, ftype)})")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an int too large for a float, e.g. 10**400
        finite = False
    if not finite:
        shown = (
            value if not isinstance(value, int) or abs(value) < 10**30 else f"an integer of {len(str(value))} digits"
        )
        raise ValueError(f"{name} = {shown} is not a finite number (allowed: {_range_text(m, ftype)})")


def _check_range(name: str, value, m, ftype) -> None:
    """``value`` lies within the field's declared range (open or closed at each end)."""
    lo, hi = m["lo"], m["hi"]
    bad_lo = lo is not None and (value <= lo if m["lo_open"] else value < lo)
    bad_hi = hi is not None and (value >= hi if m["hi_open"] else value > hi)
    if bad_lo or bad_hi:
        raise ValueError(f"{name} = {value!r} is out of range (allowed: {_range_text(m, ftype)} {m['unit']})")
