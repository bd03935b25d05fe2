"""Guided lessons: short explanations from the paper, each with a setting of the controls.

A :class:`Lesson` is data only: the main settings it shows (the other fields at rvmodel's
defaults), an optional comparison run to pin under it, whether the cross-section plays, and
its text. The text is this project's own, citing the paper (Aw et al., "Torque
characteristics of the revolving vane air expander") by section and figure, and it claims
only what the plots of the lesson show. No Panel here: the dashboard opens a lesson
(:meth:`app.dashboard.Dashboard.open_lesson`); the tests check that each lesson's settings
are accepted by the model.
"""

from __future__ import annotations

from typing import NamedTuple


class Lesson(NamedTuple):
    """One lesson: a title, what it sets, what it pins beside it, its text (Markdown)."""

    title: str
    settings: dict
    text: str
    #: the comparison run pinned under the lesson's run (main settings), or None
    pin: dict | None = None
    #: a short name of the pinned run for the text ("120 rpm")
    pin_name: str = ""
    #: the cross-section turns (the crank-angle player plays) while the lesson is open
    play: bool = False
    #: the plots the lesson is about (the page's plot names), for the guide and the tests
    plots: tuple[str, ...] = ()


_RIGID = dict(variant="I", flywheel_inertia_kgm2=0.0, slot_clearance_mm=0.0)

LESSONS: tuple[Lesson, ...] = (
    Lesson(
        "1. How the expander works",
        dict(_RIGID, speed_rpm=240.0, inlet_pressure_bar_g=3.0),
        (
            "Two parts turn, on centres a few millimetres apart: the rotor (light grey, centre O_r) inside "
            "the cylinder (centre O_c) (paper §2, Figs. 1–2). The vane is fixed to the rotor and slides in a "
            "slot in the cylinder, so the rotor carries the cylinder round with it. Vane and tangency line T "
            "split the crescent between the two into two chambers. Behind the vane the suction chamber fills "
            "with compressed air from the inlet until the inlet closes at the cut-off (the dashed line in the "
            "pressure plot; the paper gives no cut-off angle, this one is the model's); from there the trapped "
            "air expands and pushes the vane on. Ahead of the vane the discharge chamber pushes the air of the "
            "previous cycle out to the outlet. Watch the cross-section turn: yellow is high pressure, dark "
            "blue low."
        ),
        play=True,
        plots=("section", "pressure", "pv"),
    ),
    Lesson(
        "2. Where the torque comes from",
        dict(_RIGID, speed_rpm=360.0, inlet_pressure_bar_g=3.0),
        (
            "The output torque of this expander is not steady like a turbine's: it swings over every "
            "revolution. The torque-components plot splits it up as the paper does (§4.3, Fig. 7): output = "
            "gas − friction − rotor inertia − cylinder inertia. The gas torque is positive in the first half "
            "turn, while the air expands, and negative in the second, when the vane pushes the spent air "
            "out. What a user gets is the mean, the summary's mean output torque, and it stays positive. At "
            "120 rpm (pinned, dashed grey in the torque plot) the output stays closer to the gas torque; at "
            "360 rpm the inertia torques are no longer small and reshape it. Compare the two curves and "
            "their peaks in the summary."
        ),
        pin=dict(_RIGID, speed_rpm=120.0, inlet_pressure_bar_g=3.0),
        pin_name="120 rpm, 3 bar(g)",
        plots=("components", "torque"),
    ),
    Lesson(
        "3. Why the speeds vary",
        dict(_RIGID, speed_rpm=360.0, inlet_pressure_bar_g=3.0),
        (
            "The cylinder does not just turn with the rotor. Their centres are offset by the eccentricity "
            "R_c − R_r, so the vane's lever arm on the cylinder changes over the turn, and the cylinder's "
            "speed is the rotor's times a kinematic ratio that rises above and falls below 1 once a "
            "revolution (§2.3, §4.4, Fig. 8). The speed plot shows it at 360 rpm, with the pinned 120 rpm "
            "run dashed. Speeding the heavier cylinder up and slowing it down takes torque: in the "
            "components plot the cylinder-inertia torque swings about three times as far at 360 rpm as at "
            "120 rpm, while the gas torque is about the same. That is why the paper asks for a higher inlet pressure "
            "at higher speed (§4.3, §5.1)."
        ),
        pin=dict(_RIGID, speed_rpm=120.0, inlet_pressure_bar_g=3.0),
        pin_name="120 rpm, 3 bar(g)",
        plots=("speed", "components"),
    ),
    Lesson(
        "4. A flywheel on the rotor",
        dict(_RIGID, speed_rpm=600.0, inlet_pressure_bar_g=5.0, flywheel_inertia_kgm2=2e-3),
        (
            "The prototype takes its work from the rotor, which is much lighter than the cylinder it drives "
            "(§5.2). A flywheel on the rotor shaft stores angular momentum; here it is 2×10⁻³ kg m², a value "
            "this project chose, because the paper does not give the one of its Fig. 11. Compared with the "
            "pinned run without a flywheel, the peak output torque is lower and the negative dip shallower: "
            "the torque is steadier. The mean output torque in the summary barely moves: a flywheel adds no "
            "power, it only spreads the same work more evenly over the turn. 600 rpm and 5 bar(g) lie outside "
            "the tested range, so there is no measurement to compare with."
        ),
        pin=dict(_RIGID, speed_rpm=600.0, inlet_pressure_bar_g=5.0),
        pin_name="no flywheel",
        plots=("torque",),
    ),
    Lesson(
        "5. Type-I or Type-II",
        dict(_RIGID, speed_rpm=600.0, inlet_pressure_bar_g=5.0, variant="II"),
        (
            "In a Type-II machine the shaft and its load sit on the cylinder instead of the rotor; nothing "
            "else changes (§5.3, Fig. 12). Compare it with the pinned Type-I run of Fig. 11 at the same 600 "
            "rpm and 5 bar(g): the peak output torque is of the same size but comes earlier, at the end of "
            "the expansion half-turn (the paper: in the first half) instead of three quarters into the turn, "
            "and the negative dip almost disappears. The paper explains it by "
            "the heavy cylinder: on the output side its inertia helps carry the machine through instead of "
            "having to be driven by the rotor. The components plot shows the new split. No Type-II machine "
            "was measured, so this is the model's prediction only."
        ),
        pin=dict(_RIGID, speed_rpm=600.0, inlet_pressure_bar_g=5.0),
        pin_name="Type-I",
        plots=("torque", "components"),
    ),
    Lesson(
        "6. Vane knocking",
        dict(_RIGID, speed_rpm=120.0, inlet_pressure_bar_g=2.0, slot_clearance_mm=0.05),
        (
            "The prototype's vane had some play in its slot, a manufacturing tolerance (§4.4). Because the "
            "cylinder runs ahead of and behind the rotor in turn, the push between vane and slot wall reverses "
            "during the revolution; with a clearance the vane then crosses the gap and strikes the other wall. "
            "The contact-force plot marks each of these knocks, here with 0.05 mm of clearance. Each impact "
            "rings through the output torque; compare it with the pinned rigid vane (dashed grey). The "
            "paper's own model had no clearance; it blames knocking for its largest misses in Table 3, −35 % "
            "at 120 rpm and −22 % at 360 rpm, both at 2 bar(g), and reports it weaker at higher speed (§4.4, "
            "Fig. 9). Try 0.02 mm, or 240 rpm."
        ),
        pin=dict(_RIGID, speed_rpm=120.0, inlet_pressure_bar_g=2.0),
        pin_name="rigid vane",
        plots=("contact", "torque"),
    ),
    Lesson(
        "7. The model against the rig",
        dict(_RIGID, speed_rpm=240.0, inlet_pressure_bar_g=3.0),
        (
            "What was measured on the prototype, as far as this project has it, is one number per operating "
            "point: the peak output torque of Table 3, at 120, 236/240 and 360 rpm with 2 and 3 bar(g) "
            "(§3–4.2). The torque plot draws that peak, and the paper's calculated peak, only at those six "
            "presets. A peak says nothing about the shape or the timing of the curve, so a model can match "
            "it and still be wrong elsewhere. The paper reports its calculated peaks within ±10 % at 3 "
            "bar(g), and large misses at 2 bar(g). Torque does not simply follow pressure either: in Table "
            "3 the 3-bar peak is about 1.35 times the 2-bar one at 240 and 360 rpm, but 1.6 times at 120 "
            "rpm. Step through the Table-3 presets and compare."
        ),
        plots=("torque",),
    ),
)

BY_TITLE = {lesson.title: lesson for lesson in LESSONS}
