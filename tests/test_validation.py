"""rvmodel.studies.validation: the six Table-3 cases with one parameter set, the paper's error sign."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import rvmodel
from rvmodel.io.measured import load_table3
from rvmodel.studies import validation
from rvmodel.studies.validation import MODEL_COLUMNS, ModelColumn, case_parameters, error_pct, validate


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


def test_validate_in_threads_gives_the_same_table():
    """Threads share the runs (the compiled integrator releases the GIL); the table is the same."""
    one = validate(columns=[MODEL_COLUMNS[0]])
    two = validate(columns=[MODEL_COLUMNS[0]], workers=2)
    pd.testing.assert_frame_equal(two, one)


@pytest.mark.parametrize("workers", [0, -1, 1.5])
def test_validate_refuses_a_bad_thread_count(workers):
    with pytest.raises(ValueError, match="workers"):
        validate(workers=workers)


def test_calibrated_defaults_reach_the_readme_figures():
    """The validation table (docs/validation.md) (calibrated defaults): at least 5 of 6 peaks within ±10 %."""
    df = validate(columns=[MODEL_COLUMNS[0]])
    within = int((df["error_pct"].abs() <= 10.0).sum())
    assert within >= 5
    assert (df["error_pct"].abs() <= 15.0).all()


@pytest.mark.slow
def test_defaults_are_the_calibration_result():
    """`rvmodel calibrate` (the defaults' fit) from the defaults' fixed fields returns the defaults'
    fitted values (within a tenth of their 1-sigma), none of them on a bound."""
    from rvmodel.studies import calibrate

    rep = calibrate.calibrate(loo=False)
    p = rvmodel.Parameters()
    for name in calibrate.DEFAULT_FIT:
        assert abs(rep.values[name] - getattr(p, name)) < 0.1 * rep.sigma[name], name
    assert rep.on_bound == []
    assert rep.within_10_pct() >= 5


# --- the paper's qualitative findings with the defaults -------------------------------------------
@pytest.fixture(scope="module")
def table3_runs():
    p = rvmodel.Parameters()
    return {(n, b): rvmodel.simulate(case_parameters(p, n, b)) for n, b in ((120, 2), (120, 3), (236, 2), (240, 3),
                                                                            (360, 2), (360, 3))}  # fmt: skip


def _amplitude(col):
    return 0.5 * float(np.ptp(col))


def test_low_speed_output_is_expansion_driven(table3_runs):
    """§4.3: at 120 rpm the output follows the expansion (gas) torque; the inertia torques are small."""
    for bar in (2, 3):
        f = table3_runs[120, bar].frame
        assert _amplitude(f.cylinder_inertia_torque_Nm) < 0.2 * f.gas_torque_Nm.max()
        assert np.corrcoef(f.gas_torque_Nm, f.output_torque_Nm)[0, 1] > 0.9


def test_cylinder_inertia_torque_grows_with_speed(table3_runs):
    """§4.3: the cylinder inertia torque grows with speed. Under the calibrated soft motor the
    120 rpm value carries the rotor's speed ripple (±13 %), so it grows ≈ 3.7× from 120 to 360 rpm
    rather than the 9× of speed² (docs/validation.md: which findings hold); at constant speed it is speed²."""
    for bar in (2, 3):
        a = [_amplitude(table3_runs[n, bar].frame.cylinder_inertia_torque_Nm) for n in (120, 236 if bar == 2 else 240,
                                                                                          360)]  # fmt: skip
        assert a[0] < a[1] < a[2]
        assert 2.5 < a[2] / a[0] < 9.5
    p = rvmodel.Parameters(load="constant_speed", inlet_pressure_bar_g=3.0)
    c120, c360 = (_amplitude(rvmodel.simulate(p.replace(speed_rpm=n)).frame.cylinder_inertia_torque_Nm)
                  for n in (120.0, 360.0))  # fmt: skip
    assert c360 / c120 == pytest.approx(9.0, rel=0.05)


def test_mean_output_torque_positive_at_all_table3_cases(table3_runs):
    assert all(r.summary["mean_output_torque_Nm"] > 0.05 for r in table3_runs.values())


def test_flywheel_lowers_the_peak_and_lifts_the_minimum():
    """Fig. 11: 600 rpm, 5 bar(g), Type-I, with and without a flywheel."""
    p = rvmodel.Parameters(speed_rpm=600.0, inlet_pressure_bar_g=5.0)
    a, b = (rvmodel.simulate(p.replace(flywheel_inertia_kgm2=fw)).summary for fw in (0.0, 2e-3))
    assert b["peak_output_torque_Nm"] < 0.9 * a["peak_output_torque_Nm"]
    assert b["min_output_torque_Nm"] > a["min_output_torque_Nm"] + 0.1
    assert b["mean_output_torque_Nm"] == pytest.approx(a["mean_output_torque_Nm"], rel=0.02)


def test_type2_output_is_steadier_than_type1():
    """Fig. 12: at 600 rpm, 5 bar(g) the cylinder-shaft machine gives a steadier output torque."""
    p = rvmodel.Parameters(speed_rpm=600.0, inlet_pressure_bar_g=5.0)
    one, two = (rvmodel.simulate(p.replace(variant=v)).frame.output_torque_Nm for v in ("I", "II"))
    assert two.std() < 0.8 * one.std()
    assert np.ptp(two) < np.ptp(one)
