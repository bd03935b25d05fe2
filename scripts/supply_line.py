"""The supply line's effect on the 3-bar/2-bar peak ratio (issue 22; docs/validation.md quotes it).

The six Table-3 cases with the package defaults and a supply line of restriction area
A_sup (mm²) into a plenum V_pl (cm³) before the inlet port (physics.supply), against the
measured ratios (1.62 at 120 rpm, 1.35 at 236/240 and at 360 rpm).

    PYTHONPATH=. python scripts/supply_line.py
"""

from __future__ import annotations

import rvmodel
from rvmodel.io.measured import load_table3
from rvmodel.numerics.layout import AUX
from rvmodel.parameters import P_ATM_BAR

#: (A_sup mm², V_pl cm³): None = no supply line; the plausible range is 2-50 mm² (parameters.py).
LINES = ((None, 50.0), (50.0, 50.0), (10.0, 50.0), (2.0, 50.0), (2.0, 5.0), (2.0, 500.0), (1.0, 50.0), (0.5, 50.0))


def ratios(peaks: dict) -> list[float]:
    """3-bar/2-bar peak ratios at the three speed levels of Table 3 (120, 236/240, 360 rpm)."""
    by_level = {}
    for (speed, bar), v in peaks.items():
        by_level.setdefault(round(speed / 120.0), {})[bar] = v
    return [by_level[n][3.0] / by_level[n][2.0] for n in sorted(by_level)]


def main():
    t = load_table3()
    cases = list(zip(t.speed_rpm, t.inlet_bar_g, strict=True))
    measured = dict(zip(cases, t.measured_peak_Nm, strict=True))
    print("| A_sup mm² | V_pl cm³ | " + " | ".join(f"{s:g}/{b:g}" for s, b in cases)
          + " | ratio 120 | ratio 240 | ratio 360 | largest plenum sag, bar |")  # fmt: skip
    print("|" + "---|" * (len(cases) + 6))
    print("| measured | | " + " | ".join(f"{measured[c]:.3f}" for c in cases) + " | "
          + " | ".join(f"{r:.3f}" for r in ratios(measured)) + " | |")  # fmt: skip
    for area, volume in LINES:
        line = dict(supply_line=True, supply_area_mm2=area) if area is not None else {}
        base = rvmodel.Parameters(supply_plenum_volume_cm3=volume, **line)
        peaks, low = {}, []
        for speed, bar in cases:
            r = rvmodel.simulate(base.replace(speed_rpm=float(speed), inlet_pressure_bar_g=float(bar)))
            peaks[speed, bar] = r.summary["peak_output_torque_Nm"]
            low.append(P_ATM_BAR + bar - r.run.aux[:, AUX.PUP].min() / 1e5)  # the plenum's largest sag
        print(f"| {'none' if area is None else f'{area:g}'} | {volume:g} | "
              + " | ".join(f"{peaks[c]:.3f}" for c in cases) + " | "
              + " | ".join(f"{r:.3f}" for r in ratios(peaks)) + f" | {max(low):.3f} |")  # fmt: skip


if __name__ == "__main__":
    main()
