"""The CLI's edges (issue 18: N4, N5, N6, N11, N12 and what the first round left).

Every bad argument exits 2 with one line on stderr before any point runs, and nothing is
half-written. Checks are on behaviour; a subprocess timeout only guards against a hang.
"""

from __future__ import annotations

import errno
import os
import socket
import stat
import subprocess
import sys
import threading
import warnings
from pathlib import Path

import pandas as pd
import pytest

from rvmodel import cli
from rvmodel.io import measured
from rvmodel.io.measured import MeasuredDataError
from rvmodel.studies import sweeps

ROOT = Path(__file__).resolve().parents[1]


def _run(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(err: str, *parts: str):
    assert err.startswith("rvmodel: error: ") and err.count("\n") == 1, err
    for p in parts:
        assert p in err, err


@pytest.fixture
def no_points_run(monkeypatch):
    """Fail the test if any point of a sweep is simulated."""
    def refuse(*a, **k):
        raise AssertionError("a point ran although the grid should have been refused")

    monkeypatch.setattr(sweeps, "run_batch", refuse)
    monkeypatch.setattr(sweeps, "_safe_run_batch", refuse)


# --- N6, N11: grids refused before any point runs --------------------------------------------
@pytest.mark.parametrize(
    "axes, message",
    [
        (["speed_rpm=nan:300:3"], "speed_rpm = nan is not a finite number"),
        (["speed_rpm=100:inf:3"], "speed_rpm = inf is not a finite number"),
        (["variant=I,III"], "variant = 'III' is not allowed"),
        (["speed_rpm=100,nan"], "speed_rpm = nan is not a finite number"),
        (["speed_rpm=100:5000:3"], "speed_rpm = 5000.0 is out of range"),
        (["speed_rpm=100:300:100000000"], "100000000 points, more than the 100000 allowed"),
        (["speed_rpm=100:300:1000", "inlet_pressure_bar_g=1:5:1000"], "1000000 points, more than the 100000"),
        (["speed_rpm=100:300:99999999999999999999999"], "N must be a whole number"),
        (["speed_rpm=100:300:٣"], "N must be a whole number"),
    ],
)
def test_bad_grids_exit_2_before_any_point(axes, message, tmp_path, capsys, no_points_run):
    """Seen failing on the old code: nan/III exit 0 with error rows; 1e8 points a MemoryError."""
    out = tmp_path / "t.csv"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # `100:inf:3` printed a numpy RuntimeWarning
        code, _, err = _run(["sweep", *axes, "--out", str(out), "--workers", "1", "--no-progress"], capsys)
    assert code == 2
    _one_line(err, message)
    assert not out.exists()


def test_the_cap_can_be_raised_and_lowered(tmp_path, capsys, no_points_run):
    out = tmp_path / "t.csv"
    code, _, err = _run(["sweep", "speed_rpm=100:300:3", "--max-points", "2", "--out", str(out)], capsys)
    assert code == 2
    _one_line(err, "3 points, more than the 2 allowed")
    code, _, err = _run(["sweep", "speed_rpm=100:300:3", "--max-points", "0", "--out", str(out)], capsys)
    assert code == 2
    _one_line(err, "--max-points must be at least 1")


def test_points_file_over_the_cap_and_with_bad_values(tmp_path, capsys, no_points_run):
    pts = tmp_path / "p.csv"
    pts.write_text("speed_rpm\n" + "".join(f"{100 + i}\n" for i in range(5)))
    code, _, err = _run(["sweep", "--points", str(pts), "--max-points", "4", "--out", str(tmp_path / "o.csv")], capsys)
    assert code == 2
    _one_line(err, "5 points, more than the 4 allowed")
    pts.write_text("speed_rpm,variant\n100,I\n200,III\n")
    code, _, err = _run(["sweep", "--points", str(pts), "--out", str(tmp_path / "o.csv")], capsys)
    assert code == 2
    _one_line(err, "variant = 'III' is not allowed")


def test_python_api_refuses_before_running(no_points_run):
    with pytest.raises(sweeps.GridError, match="more than the 100000 allowed"):
        sweeps.sweep({"speed_rpm": range(1, 1001), "inlet_pressure_bar_g": [2.0] * 1000})
    with pytest.raises(sweeps.GridError, match="not a finite number"):
        sweeps.sweep({"speed_rpm": [240.0, float("nan")]}, workers=1)
    with pytest.raises(sweeps.GridError, match="more than the 3 allowed"):
        sweeps.sweep(({"speed_rpm": 100.0 + i} for i in range(10**9)), max_points=3)  # a generator is not drained


def test_points_across_fields_still_fail_per_point():
    # a rotor as large as the cylinder is refused only with the other fields: that point fails
    names, points = sweeps.grid_points([{"rotor_radius_mm": 36.0}])
    sweeps.check_values(names, points)


# --- N4: Parquet through the one safe-write path ---------------------------------------------
@pytest.fixture
def table():
    pytest.importorskip("pyarrow")
    df = pd.DataFrame({"point": [0, 1], "speed_rpm": [120.0, 240.0], "status": ["ok", "ok"], "error": ["", ""]})
    df.attrs.update(base={"variant": "I"}, varying=["speed_rpm"], cancelled=False)
    return df


def test_parquet_follows_a_symlink(tmp_path, table):
    """Seen failing on the old code: the link was replaced by a regular file."""
    real = tmp_path / "data" / "t.parquet"
    real.parent.mkdir()
    real.write_bytes(b"old")
    link = tmp_path / "link.parquet"
    link.symlink_to(real)
    sweeps.write_table(table, link)
    assert link.is_symlink()
    assert pd.read_parquet(real)["speed_rpm"].tolist() == [120.0, 240.0]


def test_parquet_keeps_the_mode_and_leaves_no_temporary_file(tmp_path, table):
    """Seen failing on the old code: the mode was reset to the umask's."""
    target = tmp_path / "t.parquet"
    target.write_bytes(b"old")
    target.chmod(0o600)
    sweeps.write_table(table, target)
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o600
    assert [p.name for p in tmp_path.iterdir()] == ["t.parquet"]


def test_parquet_into_a_fifo_is_written_not_replaced(tmp_path, table):
    """Seen failing on the old code: the FIFO was replaced by a regular file."""
    fifo = tmp_path / "t.parquet"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    sweeps.write_table(table, fifo)
    reader.join(10)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert got and got[0][:4] == b"PAR1"


def test_parquet_on_a_full_disk_leaves_the_old_file(tmp_path, table, monkeypatch):
    import rvmodel.result as result

    target = tmp_path / "t.parquet"
    target.write_bytes(b"old")

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(result.os, "fsync", full)
    with pytest.raises(OSError) as info:
        sweeps.write_table(table, target)
    assert info.value.filename == str(target)
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["t.parquet"]


# --- N5: --dask to something that is not a Dask scheduler --------------------------------------
def _server(reply: bytes | None):
    """A 127.0.0.1 listener: silent (reply None) or answering every connection with ``reply``."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            conns.append(c)
            if reply is not None:
                try:
                    c.sendall(reply)
                except OSError:
                    pass

    threading.Thread(target=serve, daemon=True).start()
    return srv, conns


@pytest.mark.parametrize(
    "reply, message",
    [
        (None, "no answer like a Dask scheduler's within 1 s"),
        (b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n", "not a Dask scheduler"),
        (b"\xff" * 64, "not a Dask scheduler"),
    ],
    ids=["silent", "http", "garbage"],
)
def test_dask_address_that_is_not_a_scheduler(reply, message, tmp_path):
    """Seen failing on the old code: a silent port hung > 60 s; a garbage peer, a 43-line traceback."""
    srv, conns = _server(reply)
    port = srv.getsockname()[1]
    out = tmp_path / "t.csv"
    argv = ["sweep", "speed_rpm=240", "--dask", f"tcp://127.0.0.1:{port}", "--dask-timeout", "1", "--out", str(out)]
    try:
        proc = subprocess.run([sys.executable, "-m", "rvmodel", *argv], capture_output=True, text=True, timeout=120)
    finally:
        srv.close()
        for c in conns:
            c.close()
    assert proc.returncode == 2, proc.stderr
    _one_line(proc.stderr, f"--dask tcp://127.0.0.1:{port}", message)
    assert not out.exists()


def test_dask_address_nobody_listens_on(capsys, tmp_path):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    srv.close()
    argv = ["sweep", "speed_rpm=240", "--dask", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "t.csv")]
    code, _, err = _run(argv, capsys)
    assert code == 2
    _one_line(err, "cannot reach the scheduler")


@pytest.mark.parametrize("address", ["tcp://127.0.0.1", "tcp://127.0.0.1:x", "tcp://:8786", "tcp://h:99999"])
def test_malformed_dask_addresses(address, capsys, tmp_path):
    code, _, err = _run(["sweep", "speed_rpm=240", "--dask", address, "--out", str(tmp_path / "t.csv")], capsys)
    assert code == 2
    _one_line(err, "not an address tcp://HOST:PORT")


def test_probe_accepts_a_real_scheduler():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp", host="127.0.0.1",
                                  scheduler_port=0, dashboard_address=None) as cluster:  # fmt: skip
        sweeps.probe_scheduler(cluster.scheduler_address, 10)


# --- N12 ----------------------------------------------------------------------------------------
def test_per_angle_on_a_full_disk_still_writes_the_table(tmp_path, capsys, monkeypatch):
    """Seen failing on the old code: an OSError from a per-angle file and no table at all."""
    real_write = sweeps._write_text

    def full(path, text):
        if "point_" in str(path):
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real_write(path, text)

    monkeypatch.setattr(sweeps, "_write_text", full)
    out = tmp_path / "t.csv"
    code, _, err = _run(["sweep", "speed_rpm=240,300", "--per-angle", str(tmp_path / "pa"), "--out", str(out),
                         "--workers", "1", "--no-progress"], capsys)  # fmt: skip
    assert code == 2
    _one_line(err, "No space left on device", "point_00000.csv", str(out))
    df = pd.read_csv(out, comment="#")
    assert df["status"].tolist() == ["ok", "ok"] and df["per_angle_file"].isna().all()


def test_per_angle_naming_a_file(tmp_path, capsys, no_points_run):
    """Seen failing on the old code: "pfile: File exists"."""
    pfile = tmp_path / "pfile"
    pfile.write_text("x")
    code, _, err = _run(["sweep", "speed_rpm=240", "--per-angle", str(pfile), "--out", str(tmp_path / "t.csv")], capsys)
    assert code == 2
    _one_line(err, "--per-angle", "not a folder")


@pytest.mark.parametrize("fit, message", [("", "--fit needs at least one field name"),
                                          (",", "--fit needs at least one field name"),
                                          ("motor_a1,,inlet_cutoff_deg", "an empty name"),
                                          ("motor_a1,motor_a1", "motor_a1 given twice"),
                                          ("nope", "unknown parameter 'nope'")])  # fmt: skip
def test_calibrate_fit_names(fit, message, capsys, monkeypatch):
    """Seen failing on the old code: --fit '' and a repeated name were accepted (a calibration ran)."""
    from rvmodel.studies import calibrate

    monkeypatch.setattr(calibrate, "calibrate", lambda *a, **k: pytest.fail("a calibration ran"))
    code, _, err = _run(["calibrate", "--fit", fit], capsys)
    assert code == 2
    _one_line(err, message)


@pytest.mark.parametrize("option", ["--params", "--trace", "--points"])
def test_a_fifo_as_input_does_not_block(option, tmp_path):
    """Seen failing on the old code: reading a FIFO with no writer blocked for ever."""
    fifo = tmp_path / "in"
    os.mkfifo(fifo)
    argv = {
        "--params": ["simulate", "--params", str(fifo)],
        "--trace": ["calibrate", "--trace", str(fifo), "--inlet-bar-g", "3", "--speed-rpm", "240"],
        "--points": ["sweep", "--points", str(fifo), "--out", str(tmp_path / "t.csv")],
    }[option]
    try:
        proc = subprocess.run([sys.executable, "-m", "rvmodel", *argv], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)  # let the blocked reader go
        os.close(fd)
        pytest.fail(f"{option} FIFO blocked")
    assert proc.returncode == 2
    _one_line(proc.stderr, str(fifo), "not a regular file")


# --- left from the first round ----------------------------------------------------------------
def test_proc_file_as_output_gives_the_reason(capsys):
    """Seen failing on the old code: "No such file or directory" for /proc/version, which exists."""
    if not os.path.isfile("/proc/version"):
        pytest.skip("no /proc")
    code, _, err = _run(["params", "--json", "/proc/version"], capsys)
    assert code == 2
    _one_line(err, "/proc/version", "takes no new files")
    assert "No such file" not in err


def test_no_command_is_one_line(capsys):
    """Seen failing on the old code: 20 lines of help."""
    code, out, err = _run([], capsys)
    assert code == 2 and out == ""
    _one_line(err, "usage: rvmodel {simulate,validate,params,calibrate,sweep,paper}")


@pytest.mark.parametrize("value", ["1_0", "١٢٠", "٣.٥", "１２", "1_000.5"])
def test_trace_numbers_are_ascii(value):
    """Seen failing on the old code: float() took 1_0 and Arabic-Indic digits."""
    text = f"crank_angle_deg,torque_Nm\n0,1\n{value},2\n"
    with pytest.raises(MeasuredDataError, match=f"line 3: crank_angle_deg '{value}' is not a number"):
        measured.load_trace(text)


@pytest.mark.parametrize("value", ["1_0", "١٢٠"])
def test_points_numbers_are_ascii(value, tmp_path):
    pts = tmp_path / "p.csv"
    pts.write_text(f"speed_rpm\n{value}\n", encoding="utf-8")
    with pytest.raises(ValueError, match=f"{pts}:2: speed_rpm: '{value}' is not a number"):
        sweeps.read_points(pts)


def test_trace_numbers_still_take_every_ascii_form():
    text = "crank_angle_deg,torque_Nm\n0,1\n+1.5e1,-2.\n.5, 3E-2\n"
    df = measured.load_trace(text)
    assert df["crank_angle_deg"].tolist() == [0.0, 0.5, 15.0]


def test_venv_script_pins_pip():
    """Seen failing on the old code: `pip install --upgrade pip`, whatever version is newest."""
    text = (ROOT / "scripts" / "venv.sh").read_text()
    assert "--upgrade pip" not in text and '"pip==$PIP_VERSION"' in text


def test_commands_have_a_default_time_limit(monkeypatch, capsys):
    """Seen failing on the old code: without --timeout a stuck run had no limit."""
    from rvmodel import solver

    seen = {}

    def fake(params, **kwargs):
        seen.update(kwargs)
        raise RuntimeError("stop here")

    monkeypatch.setattr(solver, "simulate", fake)
    _run(["simulate"], capsys)
    assert seen.get("timeout_s") == cli.DEFAULT_TIMEOUT_S > 0
    assert cli.build_parser().parse_args(["validate"]).timeout == cli.DEFAULT_TIMEOUT_S


# --- N7, N10 through the command line -----------------------------------------------------------
@pytest.mark.parametrize(
    "text, message",
    [
        ("x = " + "[" * 1000 + "]" * 1000 + "\n", ":1: arrays or inline tables nested more than 8"),
        ("speed_rpm = " + "9" * 400 + "\n", ":1: a number of 400 digits"),
        ("k" * 4000 + " = 1\n", ":1: unknown parameter"),
    ],
)
def test_hostile_parameter_files_are_one_line_in_the_cli(text, message, tmp_path, capsys):
    """Seen failing on the old code: a 23-line RecursionError/OverflowError traceback (exit 1)
    and a message repeating a 4 kB key."""
    path = tmp_path / "p.toml"
    path.write_text(text)
    code, _, err = _run(["simulate", "--params", str(path)], capsys)
    assert code == 2 and len(err) < 400
    _one_line(err, str(path), message)


def test_long_values_are_not_repeated_in_full(tmp_path, capsys):
    code, _, err = _run(["simulate", "--set", "variant=" + "x" * 100_000], capsys)
    assert code == 2 and len(err) < 400
    pts = tmp_path / "p.csv"
    pts.write_text("k" * 100_000 + "\n1\n")
    code, _, err = _run(["sweep", "--points", str(pts), "--out", str(tmp_path / "o.csv")], capsys)
    assert code == 2 and len(err) < 400
    _one_line(err, "unknown parameter")


def test_calibration_runs_have_a_time_limit(monkeypatch):
    from rvmodel import Parameters
    from rvmodel.cancel import RunTimeout
    from rvmodel.studies import calibrate

    seen = {}

    def stuck(params, **kwargs):
        seen.update(kwargs)
        raise RunTimeout("no result within the time limit", kwargs.get("timeout_s", float("nan")))

    monkeypatch.setattr(calibrate, "simulate", stuck)
    data = calibrate.table3_data()
    assert calibrate._evaluate(Parameters(), data, 0, None) == ((None, None), None)  # a failed case, not a hang
    assert seen["timeout_s"] == calibrate.RUN_TIMEOUT_S > 0
