"""Table 3 with the issue-22 sub-models as further model columns (docs/validation.md quotes it).

Columns: the rigid vane (the defaults), the 20 µm clearance of ``rvmodel validate`` (dry
slot), the same clearance with a squeeze film (VG 32 oil, 0.028 Pa s, over a wetted flank of
FLANK_MM), and the rigid vane behind a supply line (SUPPLY_MM2 into 50 cm³). One parameter
set for all six cases; nothing refitted here (``rvmodel calibrate`` does that).

    PYTHONPATH=. python scripts/validation_columns.py [FLANK_MM] [SUPPLY_MM2]
"""

from __future__ import annotations

import sys

from rvmodel.studies.validation import MODEL_COLUMNS, ModelColumn, validate

FLANK_MM = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
SUPPLY_MM2 = float(sys.argv[2]) if len(sys.argv) > 2 else 2.0


def _film(p):
    return p.replace(slot_clearance_mm=0.02, squeeze_viscosity_Pa_s=0.028, squeeze_flank_depth_mm=FLANK_MM)


def _supply(p):
    return p.replace(slot_clearance_mm=0.0, supply_line=True, supply_area_mm2=SUPPLY_MM2, supply_plenum_volume_cm3=50.0)


COLUMNS = [
    *MODEL_COLUMNS,
    ModelColumn("film_model_peak_Nm", "film_error_pct", _film),
    ModelColumn("supply_model_peak_Nm", "supply_error_pct", _supply),
]
NAMES = {"error_pct": "rigid", "clearance_error_pct": "20 µm, dry", "film_error_pct": f"20 µm + film ({FLANK_MM:g} mm)",
         "supply_error_pct": f"rigid + supply ({SUPPLY_MM2:g} mm²)"}  # fmt: skip


def main():
    t = validate(columns=COLUMNS, workers=2)
    errors = [c.error_column for c in COLUMNS]
    print("| rpm | bar(g) | measured N·m | " + " | ".join(f"{NAMES[e]} N·m (error %)" for e in errors) + " |")
    print("|" + "---|" * (3 + len(errors)))
    for _, r in t.iterrows():
        cells = [f"{r[c.peak_column]:.3f} ({r[c.error_column]:+.1f})" for c in COLUMNS]
        print(f"| {r.speed_rpm:g} | {r.inlet_bar_g:g} | {r.measured_peak_Nm:.3f} | " + " | ".join(cells) + " |")
    within = [int((t[e].abs() <= 10.0).sum()) for e in errors]
    print("| within ±10 % | | | " + " | ".join(f"{n} of 6" for n in within) + " |")


if __name__ == "__main__":
    main()
