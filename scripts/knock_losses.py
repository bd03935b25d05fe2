"""Knocking with and without the lubricated slot's losses, against the paper's §4.4 (issue 22).

For a 20 µm slot clearance at 120/240/360 rpm and 2/3 bar(g), with the package defaults
otherwise: knocks per revolution, the largest impact speed and slot-normal force, the
impact and squeeze-film losses per revolution, the peak output torque and its change over
the rigid vane (the knocking's effect on the peak). docs/validation.md quotes the output.

    PYTHONPATH=. python scripts/knock_losses.py [--markdown]
"""

from __future__ import annotations

import sys

import rvmodel

CLEARANCE_MM = 0.02
SPEEDS = (120.0, 240.0, 360.0)
PRESSURES = (2.0, 3.0)
#: The slot models compared: today's dry Kelvin–Voigt contact, the Hunt–Crossley term at the
#: top of its metal range, and squeeze films from a light oil on a narrow wetted band to a
#: VG 32 oil on the default 5 mm flank.
MODELS = {
    "dry, e = 0.7 (today)": {},
    "+ Hunt-Crossley alpha = 0.32 s/m": dict(contact_hc_damping_s_m=0.32),
    "+ film VG 10 (0.009 Pa s), 1 mm": dict(squeeze_viscosity_Pa_s=0.009, squeeze_flank_depth_mm=1.0),
    "+ film VG 32 (0.028 Pa s), 5 mm": dict(squeeze_viscosity_Pa_s=0.028, squeeze_flank_depth_mm=5.0),
}


def rows(base: rvmodel.Parameters | None = None):
    """One dict per (model, pressure, speed): the knock statistics and the peak (units in the keys)."""
    base = rvmodel.Parameters() if base is None else base
    out = []
    for bar in PRESSURES:
        for speed in SPEEDS:
            p = base.replace(speed_rpm=speed, inlet_pressure_bar_g=bar)
            rigid = rvmodel.simulate(p).summary["peak_output_torque_Nm"]
            for name, change in MODELS.items():
                s = rvmodel.simulate(p.replace(slot_clearance_mm=CLEARANCE_MM, **change)).summary
                peak = s["peak_output_torque_Nm"]
                out.append(dict(model=name, bar_g=bar, rpm=speed, knocks_per_rev=s["knocks_per_rev"],
                                impact_speed_mm_s=1e3 * s["max_impact_speed_m_s"],
                                max_force_N=s["max_contact_force_N"], impact_loss_mJ=1e3 * s["impact_loss_J"],
                                squeeze_loss_mJ=1e3 * s["squeeze_loss_J"], peak_Nm=peak, rigid_peak_Nm=rigid,
                                peak_change_pct=100.0 * (peak - rigid) / rigid, periodic=s["periodic"]))  # fmt: skip
    return out


def markdown(table) -> str:
    head = ("| model | bar(g) | rpm | knocks/rev | impact speed mm/s | max force N | impact loss mJ | "
            "film loss mJ | peak N·m | rigid N·m | Δ peak % |")  # fmt: skip
    lines = [head, "|" + "---|" * 11]
    for r in table:
        lines.append(
            f"| {r['model']} | {r['bar_g']:g} | {r['rpm']:g} | {r['knocks_per_rev']:g}{'' if r['periodic'] else '*'} | "
            f"{r['impact_speed_mm_s']:.1f} | {r['max_force_N']:.1f} | {r['impact_loss_mJ']:.3f} | "
            f"{r['squeeze_loss_mJ']:.3f} | {r['peak_Nm']:.3f} | {r['rigid_peak_Nm']:.3f} | "
            f"{r['peak_change_pct']:+.1f} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown(rows()))
    print("\n(* knock pattern not periodic within max_revolutions)" if "--markdown" in sys.argv else "")
