"""`rvmodel calibrate` with the issue-22 sub-models: the supply line's restriction as a fitted
parameter (its plausible range as bounds, σ, the report), from data the model made itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rvmodel
from rvmodel import Parameters
from rvmodel.studies import calibrate
from rvmodel.studies.calibrate import Data

CASES = [dict(speed_rpm=s, inlet_pressure_bar_g=p) for s, p in ((120.0, 2.0), (120.0, 3.0), (360.0, 2.0), (360.0, 3.0))]
TRUE_AREA_MM2 = 3.0


@pytest.fixture(scope="module")
def report():
    base = Parameters(supply_line=True, supply_plenum_volume_cm3=50.0)
    peaks = [
        rvmodel.simulate(base.replace(supply_area_mm2=TRUE_AREA_MM2, **c)).summary["peak_output_torque_Nm"]
        for c in CASES
    ]
    data = Data("peak", [f"{c['speed_rpm']:g}/{c['inlet_pressure_bar_g']:g}" for c in CASES], CASES,
                [np.array([m]) for m in peaks], [float(m) for m in peaks], source="synthetic")  # fmt: skip
    # the fit starts from a line of any area: the grid spans the plausible range
    return calibrate.calibrate(base.replace(supply_area_mm2=20.0), ("supply_area_mm2",), data, priors={}, loo=False)


def test_supply_area_is_fitted_within_its_plausible_range(report):
    lo, hi, why = Parameters.plausible_range("supply_area_mm2")
    assert report.bounds["supply_area_mm2"][:2] == (lo, hi) and why
    assert lo <= report.values["supply_area_mm2"] <= hi
    sigma = report.sigma["supply_area_mm2"]
    assert math.isfinite(sigma) and sigma > 0
    assert abs(report.values["supply_area_mm2"] - TRUE_AREA_MM2) < max(3 * sigma, 0.1)
    assert np.abs(report.cases["error_pct"]).max() < 0.5  # the model made the data


def test_report_names_the_new_parameter(report):
    text = report.to_text()
    assert "supply_area_mm2" in text and "regulator" in text  # the range's provenance
    d = report.to_dict()
    assert d["fitted"]["supply_area_mm2"]["low"] == Parameters.plausible_range("supply_area_mm2")[0]
