"""Calibration (rvmodel.studies.calibrate, `rvmodel calibrate`): recovery of known parameters from data the
model made itself, within the reported uncertainty; leave-one-out; priors and bounds; --params."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import rvmodel
from rvmodel import Parameters, cli
from rvmodel.io import paramfile
from rvmodel.studies import calibrate
from rvmodel.studies.calibrate import Data, Prior, parse_prior

# a cheap operating point family for synthetic data (the Table-3 speeds and pressures)
CASES = [
    dict(speed_rpm=s, inlet_pressure_bar_g=p)
    for s, p in ((120.0, 2.0), (120.0, 3.0), (240.0, 2.0), (240.0, 3.0), (360.0, 2.0), (360.0, 3.0))
]
TRUE = dict(inlet_cutoff_deg=185.0, motor_a1=-0.3)


def _synthetic_peaks(true: dict, noise: np.ndarray) -> Data:
    base = Parameters().replace(**true)
    peaks = [rvmodel.simulate(base.replace(**c)).summary["peak_output_torque_Nm"] for c in CASES]
    meas = np.array(peaks) * (1.0 + noise)
    return Data("peak", [f"{c['speed_rpm']:g}/{c['inlet_pressure_bar_g']:g}" for c in CASES], CASES,
                [np.array([m]) for m in meas], [float(m) for m in meas], source="synthetic")  # fmt: skip


@pytest.fixture(scope="module")
def synthetic():
    noise = np.random.default_rng(7).normal(0.0, 0.02, len(CASES))  # 2 % scatter, fixed seed
    return _synthetic_peaks(TRUE, noise)


@pytest.fixture(scope="module")
def recovery(synthetic):
    return calibrate.calibrate(Parameters(), ("inlet_cutoff_deg", "motor_a1"), synthetic, priors={}, loo=True)


@pytest.mark.slow
def test_recovers_known_parameters_within_reported_sigma(recovery):
    rep = recovery
    for name, true in TRUE.items():
        assert math.isfinite(rep.sigma[name]) and rep.sigma[name] > 0
        assert abs(rep.values[name] - true) < 3.0 * rep.sigma[name], (name, rep.values[name], rep.sigma[name])
    # and the fit is far better than the 5 % data_sd assumed: the model made the data
    assert np.abs(rep.cases["error_pct"]).max() < 5.0
    assert rep.on_bound == []
    assert rep.correlation.shape == (2, 2) and rep.correlation.loc["motor_a1", "motor_a1"] == pytest.approx(1.0)
    assert rep.condition_number >= 1.0


def test_leave_one_out_on_synthetic_data_predicts_the_left_out_case(recovery):
    rep = recovery
    assert list(rep.loo["left_out"]) == list(rep.cases["case"])
    # with 2 % noise, a prediction of a left-out case stays near the noise level
    assert rep.loo_rms_pct == pytest.approx(float(np.sqrt(np.mean(rep.loo["error_pct"] ** 2))))
    assert rep.loo_rms_pct < 8.0
    assert {"fit_inlet_cutoff_deg", "fit_motor_a1"} <= set(rep.loo.columns)


@pytest.mark.slow
def test_leave_one_out_in_threads_gives_the_same_table(synthetic):
    """Each left-out fit has a problem of its own (a fork of the full fit's: cache and warm starts
    copied before any fit runs): in threads or not, the same table.

    (Four cases and one parameter keep it cheap. The fits are sensitive: a start that differs
    in the last digit moves a prediction by up to 1 %, so only equal starts compare.)"""
    data = synthetic.subset([0, 1, 2, 3])
    prob = calibrate._Problem(Parameters(), ["inlet_cutoff_deg"], data, {}, calibrate.DATA_SD, None)
    u_opt = np.array([0.5])
    prob.residuals(u_opt)  # the full fit's runs at u_opt, which every fork starts from
    before = prob.runs
    serial, rms_serial = calibrate._leave_one_out(prob, data, u_opt, workers=1)
    runs = prob.runs - before
    threaded, rms_threaded = calibrate._leave_one_out(prob, data, u_opt, workers=2)
    pd_testing = pytest.importorskip("pandas.testing")
    pd_testing.assert_frame_equal(threaded, serial)
    assert rms_threaded == rms_serial and runs > 0 and prob.runs == before + 2 * runs


@pytest.mark.slow
def test_threads_give_the_same_fit(synthetic):
    """The cases of an evaluation in two threads: the same report as in one (one parameter, four cases)."""
    data = synthetic.subset([0, 1, 2, 3])
    one = calibrate.calibrate(Parameters(), ["inlet_cutoff_deg"], data, priors={}, loo=False, workers=1)
    two = calibrate.calibrate(Parameters(), ["inlet_cutoff_deg"], data, priors={}, loo=False, workers=2)
    assert two.values == one.values and two.sigma == one.sigma and two.runs == one.runs
    pytest.importorskip("pandas.testing").assert_frame_equal(two.cases, one.cases)


def test_report_is_json_and_text(recovery):
    d = json.loads(json.dumps(recovery.to_dict(), allow_nan=False))
    assert set(d["fitted"]) == set(TRUE) and d["leave_one_out_rms_pct"] is not None
    text = recovery.to_text()
    assert "leave-one-out RMS" in text and "condition number" in text and "correlation" in text


def _trace_file(tmp_path, p: Parameters, step=5):
    f = rvmodel.simulate(p).frame.iloc[::step]
    path = tmp_path / "trace.csv"
    path.write_text("# synthetic trace from rvmodel\ncrank_angle_deg,torque_Nm\n"
                    + "".join(f"{a:g},{t:.6g}\n" for a, t in zip(f.crank_angle_deg, f.output_torque_Nm,
                                                                  strict=True)))  # fmt: skip
    return path


@pytest.mark.slow
def test_trace_fit_recovers_the_cut_off_and_flags_a_bound(tmp_path):
    p = Parameters(speed_rpm=240.0, inlet_pressure_bar_g=3.0, inlet_cutoff_deg=175.0)
    data = calibrate.trace_data(_trace_file(tmp_path, p), 3.0, 240.0)
    rep = calibrate.calibrate(Parameters(), ["inlet_cutoff_deg"], data, priors={}, loo=True)
    assert rep.values["inlet_cutoff_deg"] == pytest.approx(175.0, abs=max(0.5, 3 * rep.sigma["inlet_cutoff_deg"]))
    assert rep.loo is None  # one case: nothing to leave out
    # a trace made with a slope outside the plausible range ends on its bound, flagged
    q = Parameters(speed_rpm=240.0, inlet_pressure_bar_g=3.0, motor_a1=-0.02)
    data = calibrate.trace_data(_trace_file(tmp_path, q), 3.0, 240.0)
    rep = calibrate.calibrate(Parameters(), ["motor_a1"], data, priors={}, loo=False)
    assert rep.on_bound == ["motor_a1"] and rep.values["motor_a1"] == pytest.approx(-0.05, abs=1e-3)
    assert "ON A BOUND" in rep.to_text()


def test_prior_pulls_an_unidentified_parameter(tmp_path):
    """The inlet area barely moves a 240 rpm trace: with a tight prior the fit stays at the prior."""
    p = Parameters(speed_rpm=240.0, inlet_pressure_bar_g=3.0)
    data = calibrate.trace_data(_trace_file(tmp_path, p, step=10), 3.0, 240.0)
    rep = calibrate.calibrate(Parameters(), ["inlet_area_mm2"], data, priors={"inlet_area_mm2": Prior(12.0, 0.5)},
                              loo=False)  # fmt: skip
    assert abs(rep.values["inlet_area_mm2"] - 12.0) < 1.5


@pytest.mark.parametrize(
    "text, ok",
    [("motor_a1=-0.18±0.05", (-0.18, 0.05)), ("motor_a1 = -0.18 +- 0.05", (-0.18, 0.05)),
     ("motor_a1=-0.18", None), ("motor_a1=a±1", None), ("motor_a1=1±0", None), ("nope=1±1", None)],
)  # fmt: skip
def test_parse_prior(text, ok):
    if ok is None:
        with pytest.raises(ValueError):
            parse_prior(text)
    else:
        name, pr = parse_prior(text)
        assert name == "motor_a1" and (pr.mean, pr.sd) == ok


def test_bounds_are_the_plausible_ranges():
    lo, hi, prov = Parameters.plausible_range("motor_a1")
    assert (lo, hi) == (-0.9, -0.05) and "docs/model.md" in prov
    with pytest.raises(ValueError, match="no plausible range"):
        calibrate.calibrate(Parameters(), ["friction_xi"], priors={})
    with pytest.raises(ValueError, match="not a fitted parameter"):
        calibrate.calibrate(Parameters(), ["inlet_cutoff_deg"], priors={"motor_a1": Prior(-0.2, 0.1)})
    with pytest.raises(ValueError, match="only numeric"):
        calibrate.calibrate(Parameters(), ["variant"], priors={})


def test_cli_calibrate_out_then_simulate_params_round_trip(tmp_path, capsys):
    p = Parameters(speed_rpm=240.0, inlet_pressure_bar_g=3.0, inlet_cutoff_deg=190.0)
    trace = _trace_file(tmp_path, p, step=10)
    out, rep_json = tmp_path / "fit.toml", tmp_path / "rep.json"
    code = cli.main(
        [
            "calibrate",
            "--trace",
            str(trace),
            "--inlet-bar-g",
            "3",
            "--speed-rpm",
            "240",
            "--fit",
            "inlet_cutoff_deg",
            "--no-priors",
            "--out",
            str(out),
            "--json",
            str(rep_json),
        ]
    )
    text, err = capsys.readouterr()
    assert code == 0, err
    assert "inlet_cutoff_deg" in text
    fitted = paramfile.read(out)
    report = json.loads(rep_json.read_text())
    assert fitted.inlet_cutoff_deg == pytest.approx(report["fitted"]["inlet_cutoff_deg"]["value"])
    # calibrate -> file -> simulate gives the same peak as the fitted parameter set itself
    csv = tmp_path / "sim.json"
    code = cli.main(["simulate", "--params", str(out), "--inlet-bar-g", "3", "--speed-rpm", "240", "--json",
                     str(csv)])  # fmt: skip
    capsys.readouterr()
    assert code == 0
    expected = rvmodel.simulate(fitted.replace(speed_rpm=240.0, inlet_pressure_bar_g=3.0)).summary
    assert json.loads(csv.read_text())["peak_output_torque_Nm"] == pytest.approx(expected["peak_output_torque_Nm"],
                                                                                 rel=1e-9)  # fmt: skip


@pytest.mark.parametrize("command", ["simulate", "validate", "calibrate"])
def test_bad_parameter_file_exit_2_one_line(tmp_path, capsys, command):
    bad = tmp_path / "bad.toml"
    bad.write_text("speed_rpm = 240\nmotor_a1 = 3\n")
    code = cli.main([command, "--params", str(bad)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and ":2:" in err and "motor_a1" in err


@pytest.mark.parametrize(
    "argv, words",
    [(["calibrate", "--fit", "nope"], "unknown parameter"),
     (["calibrate", "--prior", "motor_a1=1"], "MEAN±SD"),
     (["calibrate", "--trace", "x.csv"], "--inlet-bar-g"),
     (["calibrate", "--speed-rpm", "3"], "belong to --trace")],
)  # fmt: skip
def test_cli_calibrate_bad_arguments(capsys, argv, words):
    code = cli.main(argv)
    _, err = capsys.readouterr()
    assert code == 2 and words in err and err.count("\n") == 1


@pytest.mark.slow
def test_near_singular_jacobian_uses_a_profile(tmp_path, monkeypatch):
    """Where the scaled Jacobian's condition number is above PROFILE_CONDITION, σ comes from a
    profile: the discharge area hardly moves a 240 rpm trace, so its profile σ spans the range."""
    monkeypatch.setattr(calibrate, "PROFILE_POINTS", 5)
    p = Parameters(speed_rpm=240.0, inlet_pressure_bar_g=3.0)
    data = calibrate.trace_data(_trace_file(tmp_path, p, step=10), 3.0, 240.0)
    rep = calibrate.calibrate(Parameters(), ["inlet_cutoff_deg", "discharge_area_mm2"], data, priors={}, loo=False)
    assert rep.condition_number > calibrate.PROFILE_CONDITION
    assert set(rep.sigma_method.values()) == {"profile"}
    lo, hi, _ = Parameters.plausible_range("discharge_area_mm2")
    assert rep.sigma["discharge_area_mm2"] > 0.2 * (hi - lo)  # barely determined
    c_lo, c_hi, _ = Parameters.plausible_range("inlet_cutoff_deg")
    assert rep.sigma["inlet_cutoff_deg"] < 0.1 * (c_hi - c_lo)  # well determined
    assert rep.values["inlet_cutoff_deg"] == pytest.approx(p.inlet_cutoff_deg, abs=2.0)


def test_the_table3_fit_moves_off_its_start_where_the_table_of_periodic_states_applies():
    """The Table-3 fit starts at the fitted parameters' defaults, the one point near the optimum
    where the shipped table of periodic states applies. The fit's runs are all judged the same
    way (calibrate.CALIBRATION_POLICY): with the one-revolution check there the objective
    jumped at its start by about 3e-5 of the torque, and the fit came back on its start to the
    last digit. It must move (the optimum lies 0.15° and 0.0014 N·m·s/rad away)."""
    start = Parameters()
    rep = calibrate.calibrate(start, ("inlet_cutoff_deg", "motor_a1"), loo=False)
    assert rep.values["inlet_cutoff_deg"] != start.inlet_cutoff_deg
    assert rep.values["motor_a1"] != start.motor_a1
    assert calibrate.CALIBRATION_POLICY.one_revolution is False
