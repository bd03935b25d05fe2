"""The command line (rvmodel.cli): contracts of docs/cli.md, and every bad input -> exit 2, one line."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import rvmodel
from rvmodel import cli, solver
from rvmodel.io.measured import load_table3

SUMMARY_KEYS = {
    "peak_output_torque_Nm",
    "min_output_torque_Nm",
    "mean_output_torque_Nm",
    "shaft_power_W",
    "mean_speed_rpm",
    "mass_flow_g_s",
    "indicated_work_J",
    "revolutions",
    "residual",
    "knocks_per_rev",
    "runtime_s",
}
VALIDATE_KEYS = {
    "speed_rpm",
    "inlet_bar_g",
    "measured_peak_Nm",
    "paper_peak_Nm",
    "model_peak_Nm",
    "error_pct",
}
PRECIOUS = "precious content, must survive a failed run\n"


def run(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# --- simulate ------------------------------------------------------------------------
def test_simulate_csv_matches_python_api(tmp_path, capsys):
    path = tmp_path / "run.csv"
    argv = [
        "simulate",
        "--inlet-bar-g",
        "2",
        "--speed-rpm",
        "200",
        "--variant",
        "II",
        "--flywheel-kgm2",
        "1e-3",
        "--clearance-mm",
        "0",
        "--set",
        "inlet_area_mm2=15",
        "--set",
        "heat_transfer=false",
        "--csv",
        str(path),
    ]
    code, out, err = run(argv, capsys)
    assert code == 0, err
    assert err == ""
    p = rvmodel.Parameters(
        inlet_pressure_bar_g=2.0,
        speed_rpm=200.0,
        variant="II",
        flywheel_inertia_kgm2=1e-3,
        slot_clearance_mm=0.0,
        inlet_area_mm2=15.0,
        heat_transfer=False,
    )
    api = rvmodel.simulate(p).frame
    csv = pd.read_csv(path, comment="#")
    assert list(csv.columns) == list(api.columns)
    assert len(csv) == len(api) >= 361
    np.testing.assert_allclose(csv.to_numpy(float), api.to_numpy(float), rtol=2e-5, atol=1e-9)
    # the header records the parameters actually run
    header = [ln for ln in path.read_text().splitlines() if ln.startswith("#")]
    assert "# variant = II" in header and "# heat_transfer = False" in header
    assert "peak_output_torque_Nm" in out  # readable summary on stdout


def test_simulate_json_summary(tmp_path, capsys):
    path = tmp_path / "summary.json"
    code, out, err = run(["simulate", "--speed-rpm", "240", "--inlet-bar-g", "3", "--json", str(path)], capsys)
    assert code == 0, err
    summary = json.loads(path.read_text())
    assert SUMMARY_KEYS <= set(summary)
    api = rvmodel.simulate(rvmodel.Parameters(speed_rpm=240.0, inlet_pressure_bar_g=3.0)).summary
    for k in SUMMARY_KEYS - {"runtime_s"}:
        assert summary[k] == pytest.approx(api[k], rel=1e-9, abs=1e-12), k
    # the stdout summary shows the same peak
    line = next(ln for ln in out.splitlines() if ln.split()[:1] == ["peak_output_torque_Nm"])
    assert float(line.split()[1]) == pytest.approx(summary["peak_output_torque_Nm"], rel=1e-5)


def test_simulate_defaults_are_parameters_defaults(tmp_path, capsys):
    path = tmp_path / "s.json"
    code, _, err = run(["simulate", "--json", str(path)], capsys)
    assert code == 0, err
    api = rvmodel.simulate(rvmodel.Parameters()).summary
    assert json.loads(path.read_text())["peak_output_torque_Nm"] == pytest.approx(api["peak_output_torque_Nm"])


def test_parse_set_by_field_type():
    assert cli.parse_set("heat_transfer=false") == ("heat_transfer", False)
    assert cli.parse_set("heat_transfer=True") == ("heat_transfer", True)
    assert cli.parse_set("max_revolutions=12") == ("max_revolutions", 12)
    name, value = cli.parse_set("inlet_area_mm2=1.5e1")
    assert (name, value) == ("inlet_area_mm2", 15.0) and isinstance(value, float)
    assert cli.parse_set("gas=ideal") == ("gas", "ideal")


# --- bad input: exit 2, one stderr line naming the field, no file written --------------
BAD = [
    (["--speed-rpm", "-5"], "speed_rpm"),
    (["--speed-rpm", "0"], "speed_rpm"),
    (["--speed-rpm", "nan"], "speed_rpm"),
    (["--speed-rpm", "abc"], "--speed-rpm"),
    (["--inlet-bar-g", "-0.5"], "inlet_pressure_bar_g"),
    (["--variant", "III"], "--variant"),
    (["--flywheel-kgm2", "-1"], "flywheel_inertia_kgm2"),
    (["--clearance-mm", "-0.01"], "slot_clearance_mm"),
    (["--set", "rotor_radius_mm=35"], "rotor_radius_mm"),
    (["--set", "rotor_radius_mm=40"], "rotor_radius_mm"),
    (["--set", "vane_length_mm=10"], "vane_length_mm"),
    (["--set", "rotor_inertia_kgm2=-1e-4"], "rotor_inertia_kgm2"),
    (["--set", "cylinder_inertia_kgm2=nan"], "cylinder_inertia_kgm2"),
    (["--set", "radial_gap_um=-1"], "radial_gap_um"),
    (["--set", "outlet_pressure_bar=5"], "inlet_pressure_bar_g"),
    (["--set", "no_such_field=1"], "no_such_field"),
    (["--set", "inlet_area_mm2"], "inlet_area_mm2"),  # malformed: no '='
    (["--set", "inlet_area_mm2="], "inlet_area_mm2"),
    (["--set", "=3"], "FIELD=VALUE"),
    (["--set", "inlet_area_mm2=big"], "inlet_area_mm2"),
    (["--set", "heat_transfer=maybe"], "heat_transfer"),
    (["--set", "max_revolutions=2.5"], "max_revolutions"),
    (["--set", "gas=steam"], "gas"),
    (["--speed-rpm", "240", "--set", "speed_rpm=120"], "speed_rpm"),  # given twice
    (["--no-such-option"], "--no-such-option"),
]


def _outputs(tmp_path):
    csv, js = tmp_path / "out.csv", tmp_path / "out.json"
    return csv, js, ["--csv", str(csv), "--json", str(js)]


def _assert_one_error_line(err, needle):
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("rvmodel: error: "), err
    assert needle in lines[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize("args, needle", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_exit_2_one_line_no_file(args, needle, tmp_path, capsys):
    csv, js, out_args = _outputs(tmp_path)
    code, out, err = run(["simulate", *args, *out_args], capsys)
    assert code == 2
    _assert_one_error_line(err, needle)
    assert not csv.exists() and not js.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary leftovers either


@pytest.mark.parametrize("args, needle", BAD[:3] + BAD[15:17], ids=["speed-5", "speed0", "nan", "unknown", "malformed"])
def test_bad_input_does_not_clobber_existing_files(args, needle, tmp_path, capsys):
    csv, js, out_args = _outputs(tmp_path)
    csv.write_text(PRECIOUS)
    js.write_text(PRECIOUS)
    code, _, err = run(["simulate", *args, *out_args], capsys)
    assert code == 2
    _assert_one_error_line(err, needle)
    assert csv.read_text() == PRECIOUS and js.read_text() == PRECIOUS


def test_convergence_error_exit_2_keeps_existing_file(tmp_path, capsys):
    """A real non-converging run: two revolutions cannot meet a 1e-9 tolerance."""
    csv, js, out_args = _outputs(tmp_path)
    csv.write_text(PRECIOUS)
    code, _, err = run(["simulate", "--set", "max_revolutions=2", "--set", "steady_tol=1e-9", *out_args], capsys)
    assert code == 2
    _assert_one_error_line(err, "ConvergenceError")
    assert "residual" in err
    assert csv.read_text() == PRECIOUS and not js.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


@pytest.mark.parametrize(
    "exc",
    [
        NotImplementedError("slot_clearance_mm > 0 (vane knocking) is not implemented yet"),
        solver.ConvergenceError("no periodic steady state after 40 revolutions\n(residual 0.3)", residual=0.3),
        rvmodel.result.PhysicsError("mass books do not close: 2%"),
    ],
    ids=["not-implemented", "convergence-multiline", "physics"],
)
def test_model_errors_exit_2_one_line(exc, tmp_path, capsys, monkeypatch):
    def fail(params, **kwargs):  # the CLI passes its default --timeout
        raise exc

    monkeypatch.setattr(solver, "simulate", fail)
    csv, js, out_args = _outputs(tmp_path)
    js.write_text(PRECIOUS)
    code, _, err = run(["simulate", "--clearance-mm", "0.02", *out_args], capsys)
    assert code == 2
    _assert_one_error_line(err, str(exc).split()[0])
    assert js.read_text() == PRECIOUS and not csv.exists()


def test_nan_in_summary_is_not_written(tmp_path, capsys, monkeypatch):
    real = solver.simulate

    def nan_summary(params, **kwargs):
        res = real(params, **kwargs)
        return dataclasses.replace(res, summary={**res.summary, "shaft_power_W": float("nan")})

    monkeypatch.setattr(solver, "simulate", nan_summary)
    csv, js, out_args = _outputs(tmp_path)
    code, _, err = run(["simulate", *out_args], capsys)
    assert code == 2
    _assert_one_error_line(err, "NaN")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("where", ["missing-folder", "directory", "second-file"])
def test_unwritable_output_exit_2_nothing_written(where, tmp_path, capsys):
    good = tmp_path / "good.csv"
    if where == "missing-folder":
        args, needle = ["--csv", str(tmp_path / "nope" / "x.csv")], "nope"
    elif where == "directory":
        (tmp_path / "adir").mkdir()
        args, needle = ["--json", str(tmp_path / "adir")], "adir"
    else:  # the CSV could be written, the JSON cannot: neither is
        args, needle = ["--csv", str(good), "--json", str(tmp_path / "nope" / "x.json")], "nope"
    code, _, err = run(["simulate", *args], capsys)
    assert code == 2
    _assert_one_error_line(err, needle)
    assert not good.exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write read-only folders")
def test_read_only_folder(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, _, err = run(["simulate", "--csv", str(ro / "x.csv")], capsys)
    finally:
        ro.chmod(0o700)
    assert code == 2
    _assert_one_error_line(err, "x.csv")


def test_no_command_exit_2(capsys):
    code, _, err = run([], capsys)
    assert code == 2 and "usage" in err


# --- params --------------------------------------------------------------------------
def test_params_lists_every_field(tmp_path, capsys):
    path = tmp_path / "params.json"
    code, out, err = run(["params", "--json", str(path)], capsys)
    assert code == 0, err
    names = [f.name for f in dataclasses.fields(rvmodel.Parameters)]
    rows = json.loads(path.read_text())
    assert [r["name"] for r in rows] == names
    for r in rows:
        assert {"name", "default", "unit", "provenance", "allowed"} <= set(r)
        assert r["default"] == getattr(rvmodel.Parameters(), r["name"])
        assert r["unit"] and r["provenance"] and r["allowed"]
    text_names = [ln.split()[0] for ln in out.splitlines()[1:]]
    assert text_names == names


# --- validate ------------------------------------------------------------------------
def test_validate_json(tmp_path, capsys):
    path = tmp_path / "validate.json"
    code, out, err = run(["validate", "--json", str(path)], capsys)
    assert code == 0, err
    rows = json.loads(path.read_text())
    assert isinstance(rows, list) and len(rows) == 6
    table = load_table3()
    for r, (_, t) in zip(rows, table.iterrows(), strict=True):
        assert VALIDATE_KEYS <= set(r)
        assert (r["speed_rpm"], r["inlet_bar_g"], r["measured_peak_Nm"], r["paper_peak_Nm"]) == (
            t["speed_rpm"],
            t["inlet_bar_g"],
            t["measured_peak_Nm"],
            t["paper_peak_Nm"],
        )
        assert r["model_peak_Nm"] > 0
        assert r["error_pct"] == pytest.approx(
            100 * (r["measured_peak_Nm"] - r["model_peak_Nm"]) / r["measured_peak_Nm"]
        )
    assert "within ±10 %" in out
    for r in rows:  # the table on stdout shows the same model peaks
        assert f"{r['model_peak_Nm']:.3f}".rstrip("0") in out


# --- the installed entry points ------------------------------------------------------
def _console_script():
    exe = Path(sys.executable).with_name("rvmodel")
    return str(exe) if exe.exists() else shutil.which("rvmodel")


@pytest.mark.skipif(_console_script() is None, reason="console script rvmodel not installed")
@pytest.mark.slow
def test_console_script_subprocess(tmp_path):
    exe = _console_script()
    ok = subprocess.run([exe, "params", "--json", str(tmp_path / "p.json")], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert len(json.loads((tmp_path / "p.json").read_text())) == len(dataclasses.fields(rvmodel.Parameters))
    bad = subprocess.run(
        [exe, "simulate", "--speed-rpm", "-5", "--csv", str(tmp_path / "x.csv")],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2
    _assert_one_error_line(bad.stderr, "speed_rpm")
    assert not (tmp_path / "x.csv").exists()


def test_python_m_rvmodel(tmp_path):
    bad = subprocess.run(
        [sys.executable, "-m", "rvmodel", "simulate", "--set", "nope=1"], capture_output=True, text=True
    )
    assert bad.returncode == 2
    _assert_one_error_line(bad.stderr, "nope")
