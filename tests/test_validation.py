"""rvmodel.validation: the six Table-3 cases with one parameter set, the paper's error sign."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import rvmodel
from rvmodel import validation
from rvmodel.measured import load_table3
from rvmodel.validation import MODEL_COLUMNS, ModelColumn, error_pct, validate


class _Fake:
    """Stands in for simulate(): records the parameters, returns a peak from them."""

    def __init__(self):
        self.calls = []

    def __call__(self, p):
        self.calls.append(p)
        peak = 0.1 * p.inlet_pressure_bar_g + 1e-3 * p.speed_rpm + 10.0 * p.slot_clearance_mm

        class R:
            summary = {"peak_output_torque_Nm": peak}

        return R()


def test_error_sign_is_the_papers():
    t = load_table3()
    # the paper's printed error column is reproduced by 100 (measured - calculated) / measured
    np.testing.assert_allclose(error_pct(t["measured_peak_Nm"], t["paper_peak_Nm"]), t["paper_error_pct"], atol=0.06)
    assert error_pct(0.540, 0.731) == pytest.approx(-35.37, abs=0.01)  # over-prediction is negative


def test_one_parameter_set_for_all_cases(monkeypatch):
    fake = _Fake()
    monkeypatch.setattr(validation, "simulate", fake)
    base = rvmodel.Parameters(inlet_area_mm2=12.0, motor_a1=-0.3, heat_transfer=False)
    df = validate(base)
    t = load_table3()
    assert len(fake.calls) == 12  # rigid and clearance model, six cases each
    assert all(p.slot_clearance_mm == 0.0 for p in fake.calls[:6])
    assert all(p.slot_clearance_mm == validation.VALIDATION_CLEARANCE_MM for p in fake.calls[6:])
    for p, (_, row) in zip(fake.calls[:6], t.iterrows(), strict=True):
        assert (p.speed_rpm, p.inlet_pressure_bar_g) == (row["speed_rpm"], row["inlet_bar_g"])
        # every other field is the one set passed in
        assert p.replace(speed_rpm=base.speed_rpm, inlet_pressure_bar_g=base.inlet_pressure_bar_g) == base
    expect = 0.1 * t["inlet_bar_g"] + 1e-3 * t["speed_rpm"]
    np.testing.assert_allclose(df["model_peak_Nm"], expect)
    np.testing.assert_allclose(df["error_pct"], 100 * (t["measured_peak_Nm"] - expect) / t["measured_peak_Nm"])


def test_columns_and_order(monkeypatch):
    monkeypatch.setattr(validation, "simulate", _Fake())
    df = validate()
    assert list(df.columns) == [
        "speed_rpm",
        "inlet_bar_g",
        "measured_peak_Nm",
        "paper_peak_Nm",
        "model_peak_Nm",
        "error_pct",
        "clearance_model_peak_Nm",
        "clearance_error_pct",
    ]
    pd.testing.assert_frame_equal(
        df[["speed_rpm", "inlet_bar_g", "measured_peak_Nm", "paper_peak_Nm"]],
        load_table3()[["speed_rpm", "inlet_bar_g", "measured_peak_Nm", "paper_peak_Nm"]],
    )


def test_a_further_model_column_is_one_line(monkeypatch):
    fake = _Fake()
    monkeypatch.setattr(validation, "simulate", fake)
    wide = ModelColumn(
        "wide_clearance_peak_Nm", "wide_clearance_error_pct", lambda p: p.replace(slot_clearance_mm=0.05)
    )
    df = validate(columns=[MODEL_COLUMNS[0], wide])
    assert list(df.columns)[-4:] == [
        "model_peak_Nm",
        "error_pct",
        "wide_clearance_peak_Nm",
        "wide_clearance_error_pct",
    ]
    assert len(fake.calls) == 12
    assert all(p.slot_clearance_mm == 0.0 for p in fake.calls[:6])
    assert all(p.slot_clearance_mm == 0.05 for p in fake.calls[6:])
    np.testing.assert_allclose(df["wide_clearance_peak_Nm"] - df["model_peak_Nm"], 0.5)


def test_params_clearance_is_used_by_the_clearance_column(monkeypatch):
    fake = _Fake()
    monkeypatch.setattr(validation, "simulate", fake)
    validate(rvmodel.Parameters(slot_clearance_mm=0.05))
    assert all(p.slot_clearance_mm == 0.0 for p in fake.calls[:6])  # the rigid column stays rigid
    assert all(p.slot_clearance_mm == 0.05 for p in fake.calls[6:])


def test_validate_runs_the_model():
    """The real model: each row is the simulate() peak of its case, with the defaults."""
    df = validate()
    assert len(df) == 6
    assert np.isfinite(df.to_numpy()).all()
    row = df.iloc[3]  # 240 rpm, 3 bar(g)
    p = rvmodel.Parameters(speed_rpm=240.0, inlet_pressure_bar_g=3.0)
    assert row["model_peak_Nm"] == pytest.approx(rvmodel.simulate(p).summary["peak_output_torque_Nm"], rel=1e-9)
    # physical sanity: a higher inlet pressure gives a higher peak at the same speed
    assert df.iloc[1]["model_peak_Nm"] > df.iloc[0]["model_peak_Nm"]
    assert df.iloc[5]["model_peak_Nm"] > df.iloc[4]["model_peak_Nm"]


def test_calibrated_defaults_reach_the_readme_figures():
    """The README's validation table (calibrated defaults): regression guard on the fit."""
    df = validate()
    within = int((df["error_pct"].abs() <= 10.0).sum())
    assert within >= 2
    assert (df["error_pct"].abs() <= 65.0).all()
