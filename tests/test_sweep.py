"""rvmodel.sweep and ``rvmodel sweep``: the same table in-process, on a process pool, on an
in-process Dask LocalCluster and on a real ``dask scheduler`` with two ``dask worker``
processes on 127.0.0.1; failures recorded; cancellation; the command line."""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import queued_tasks

import rvmodel
from rvmodel.cli import main
from rvmodel.studies import sweeps

# 2 x 2 points of the Table-3 range: the four tables must agree point by point
GRID = {"inlet_pressure_bar_g": [2.0, 3.0], "speed_rpm": [120.0, 240.0]}
# a refused parameter set (rotor as large as the cylinder) and one that does not converge
FAILING = [
    {"speed_rpm": 240.0, "rotor_radius_mm": 29.0},
    {"speed_rpm": 240.0, "rotor_radius_mm": 36.0},
    {"speed_rpm": 240.0, "max_revolutions": 2},
]


def _comparable(df: pd.DataFrame) -> pd.DataFrame:
    """The table without the one column that may differ between runs (wall time)."""
    return df.drop(columns=["runtime_s"])


def _scheduler_tasks(client) -> int:
    return client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))


def _scheduler_forgets(client, timeout=10.0) -> bool:
    """True once the scheduler holds no task of ours (released or cancelled) any more."""
    deadline = time.time() + timeout
    while _scheduler_tasks(client) and time.time() < deadline:
        time.sleep(0.05)
    return _scheduler_tasks(client) == 0


@pytest.fixture(scope="module")
def local_table():
    rvmodel.simulate()  # warm the compile cache, so that the pools' workers only load it
    return rvmodel.sweep(GRID, workers=1)


def test_local_table_layout(local_table):
    df = local_table
    assert list(df.columns[:5]) == ["point", "inlet_pressure_bar_g", "speed_rpm", "status", "error"]
    assert df["point"].tolist() == [0, 1, 2, 3]
    # grid order: the last field varies fastest
    assert df[["inlet_pressure_bar_g", "speed_rpm"]].values.tolist() == [[2, 120], [2, 240], [3, 120], [3, 240]]
    assert (df["status"] == "ok").all() and (df["error"] == "").all()
    summary = rvmodel.simulate(rvmodel.Parameters(inlet_pressure_bar_g=3.0, speed_rpm=120.0)).summary
    scalars = [k for k, v in summary.items() if not isinstance(v, list)]
    assert set(scalars) <= set(df.columns)
    assert "knock_angles_deg" not in df.columns
    for k in scalars:
        if k != "runtime_s":
            assert df.loc[2, k] == summary[k], k
    assert df.attrs["varying"] == ["inlet_pressure_bar_g", "speed_rpm"]


def _compile_counts_of_a_point(point: dict) -> tuple[int, int]:
    """In a pool worker: run one point; (cache hits, cache misses) of rvmodel's compiled functions."""
    from numba.core.registry import CPUDispatcher

    rvmodel.simulate(rvmodel.Parameters(**point))
    seen = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("rvmodel"):
            for fn in vars(mod).values():
                if isinstance(fn, CPUDispatcher):
                    seen[id(fn)] = fn.stats
    return sum(sum(s.cache_hits.values()) for s in seen.values()), sum(
        sum(s.cache_misses.values()) for s in seen.values()
    )


def test_process_pool_gives_the_same_table_without_recompiling(local_table):
    pooled = rvmodel.sweep(GRID, workers=2, batch_size=1)
    pd.testing.assert_frame_equal(_comparable(pooled), _comparable(local_table))
    # a spawned worker loads the compiled model from the disk cache (about 0.4 s) and compiles
    # nothing (10-40 s): numba's own counts, not a clock
    with sweeps.process_pool(1) as executor:
        hits, misses = executor.submit(_compile_counts_of_a_point, {"speed_rpm": 120.0}).result()
    assert hits > 0 and misses == 0


def test_local_cluster_gives_the_same_table(local_table):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        table = rvmodel.sweep(GRID, client=client, batch_size=1)
        assert _scheduler_forgets(client)
    pd.testing.assert_frame_equal(_comparable(table), _comparable(local_table))


def test_a_failed_dask_task_fails_its_points_only(local_table, monkeypatch):
    """A task that fails as a whole (its workers died, ...) is recorded for its points; the rest run."""
    distributed = pytest.importorskip("distributed")
    real = sweeps._safe_run_batch

    def flaky(base, batch, per_angle):
        if any(i == 1 for i, _ in batch):
            raise RuntimeError("worker lost")
        return real(base, batch, per_angle)

    monkeypatch.setattr(sweeps, "_safe_run_batch", flaky)
    with (
        distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        table = rvmodel.sweep(GRID, client=client, batch_size=1)
    assert table["status"].tolist() == ["ok", "error", "ok", "ok"]
    assert table.loc[1, "error"] == "RuntimeError: worker lost"
    ok = table["status"] == "ok"
    pd.testing.assert_frame_equal(_comparable(table[ok]), _comparable(local_table[ok]), check_dtype=False)


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A real `dask scheduler` and two `dask worker` processes on 127.0.0.1 (own process groups)."""
    pytest.importorskip("distributed")
    tmp = tmp_path_factory.mktemp("dask")
    scheduler_file = tmp / "scheduler.json"
    dask = Path(sys.executable).with_name("dask")
    cmd = [str(dask)] if dask.exists() else [sys.executable, "-m", "dask"]
    procs = []
    logs = []

    def start(args, name):
        log = open(tmp / f"{name}.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen([*cmd, *args], cwd=tmp, stdout=log, stderr=subprocess.STDOUT,
                                      start_new_session=True))  # fmt: skip

    try:
        start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
               "--scheduler-file", str(scheduler_file)], "scheduler")  # fmt: skip
        deadline = time.time() + 60
        while not scheduler_file.exists() and time.time() < deadline:
            time.sleep(0.1)
        assert scheduler_file.exists(), (tmp / "scheduler.log").read_text()
        for i in range(2):
            start(["worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1", "--no-dashboard",
                   "--host", "127.0.0.1", "--local-directory", str(tmp / f"w{i}")], f"worker{i}")  # fmt: skip
        from distributed import Client

        client = Client(scheduler_file=str(scheduler_file), timeout="30s")
        client.wait_for_workers(2, timeout=90)
        yield client
        client.close()
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        for log in logs:
            log.close()


def test_real_dask_cluster_gives_the_same_table(local_table, dask_cluster):
    client = dask_cluster
    assert len(client.scheduler_info()["workers"]) == 2
    assert client.scheduler.address.startswith("tcp://127.0.0.1:")
    table = rvmodel.sweep(GRID, client=client, batch_size=1)
    pd.testing.assert_frame_equal(_comparable(table), _comparable(local_table))
    assert _scheduler_forgets(client)
    # the points really ran in the two worker processes, not here
    hosts = client.run(os.getpid)
    assert len(set(hosts.values())) == 2 and os.getpid() not in hosts.values()


def test_cli_on_real_dask_cluster(local_table, dask_cluster, tmp_path, capsys):
    out = tmp_path / "sweep.csv"
    address = dask_cluster.scheduler.address
    argv = ["sweep", "inlet_pressure_bar_g=2:3:2", "speed_rpm=120,240", "--dask", address, "--out", str(out)]
    assert main([*argv, "--no-progress"]) == 0
    assert f"Dask {address}" in capsys.readouterr().out
    table = pd.read_csv(out, comment="#")
    expected = local_table.drop(columns=["runtime_s"])
    got = table[expected.columns]
    assert got["status"].tolist() == ["ok"] * 4
    for c in expected.columns:
        if not pd.api.types.is_numeric_dtype(expected[c]) or expected[c].dtype == bool:
            assert got[c].astype(object).fillna("").astype(str).tolist() == expected[c].astype(str).tolist(), c
            continue
        assert got[c].to_numpy(float) == pytest.approx(expected[c].to_numpy(float), rel=1e-9, abs=1e-12), c


@pytest.fixture(scope="module")
def pool():
    """A process pool shared by the tests below (``executor=``: the dashboard's way)."""
    with sweeps.process_pool(2) as executor:
        yield executor


def test_failing_points_are_recorded_and_the_sweep_goes_on(pool):
    for engine in ({"workers": 1}, {"executor": pool}):
        df = rvmodel.sweep(FAILING, batch_size=1, **engine)
        assert df["status"].tolist() == ["ok", "error", "error"], engine
        assert "ValueError: rotor_radius_mm = 36.0 must be smaller than cylinder_radius_mm" in df.loc[1, "error"]
        assert df.loc[2, "error"].startswith("ConvergenceError: no periodic steady state after 2 revolutions")
        assert "\n" not in "".join(df["error"])
        assert np.isnan(df.loc[1, "peak_output_torque_Nm"]) and df.loc[0, "peak_output_torque_Nm"] > 0
        # a failing point does not stop its batch either
        df2 = rvmodel.sweep(list(reversed(FAILING)), batch_size=3, **engine)
        assert df2["status"].tolist() == ["error", "error", "ok"]


def test_unknown_field_is_refused_before_running():
    with pytest.raises(ValueError, match="unknown parameter 'speed'"):
        rvmodel.sweep({"speed": [1, 2]}, workers=1)


def test_cancel_stops_the_remaining_points(pool):
    cancel = threading.Event()
    seen = []

    def on_progress(state):
        seen.append(state.done)
        if state.done >= 2:
            cancel.set()

    grid = {"speed_rpm": np.linspace(120, 360, 40)}
    df = rvmodel.sweep(grid, executor=pool, batch_size=1, on_progress=on_progress, cancel=cancel)
    assert df.attrs["cancelled"]
    n_ok = int((df["status"] == "ok").sum())
    assert 2 <= n_ok < 10
    assert (df["status"] == "cancelled").sum() == 40 - n_ok
    assert len(df) == 40
    # the pool's queue was emptied: a new sweep on it starts at once
    assert queued_tasks(pool) == 0
    assert rvmodel.sweep({"speed_rpm": [200.0]}, executor=pool)["status"].tolist() == ["ok"]


def test_per_angle_frames_and_progress_bar(tmp_path, capsys):
    df = rvmodel.sweep(FAILING[:2], workers=1, per_angle=tmp_path / "frames", progress=True)
    assert df["per_angle_file"].tolist() == ["point_00000.csv", ""]
    frame = pd.read_csv(tmp_path / "frames" / "point_00000.csv", comment="#")
    assert len(frame) == 361 and "output_torque_Nm" in frame
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == ["point_00000.csv"]
    err = capsys.readouterr().err
    assert re.search(r"sweep: 100%.*2/2.*failed=1", err), err


# --- the command line -------------------------------------------------------------------
def test_cli_grid_with_ranges_lists_and_set(tmp_path, capsys):
    out = tmp_path / "t.csv"
    argv = ["sweep", "inlet_pressure_bar_g=2:3:3", "variant=I,II", "--set", "speed_rpm=200", "--out", str(out)]
    assert main([*argv, "--workers", "1", "--no-progress"]) == 0
    text = out.read_text()
    assert "# speed_rpm = 200.0" in text and "# varying = inlet_pressure_bar_g, variant" in text
    df = pd.read_csv(io.StringIO(text), comment="#")
    assert df["inlet_pressure_bar_g"].tolist() == [2.0, 2.0, 2.5, 2.5, 3.0, 3.0]
    assert df["variant"].tolist() == ["I", "II"] * 3
    assert df["mean_speed_rpm"].tolist() == pytest.approx([200.0] * 6, rel=1e-4)
    assert "6 points, 0 failed" in capsys.readouterr().out


@pytest.mark.slow
def test_cli_points_file_parquet_and_per_angle(tmp_path):
    pytest.importorskip("pyarrow")
    pts = tmp_path / "points.csv"
    pts.write_text("# my points\nspeed_rpm,heat_transfer,variant\n150,true,I\n300,false,II\n")
    out = tmp_path / "t.parquet"
    assert main(["sweep", "--points", str(pts), "--out", str(out), "--per-angle", str(tmp_path / "pa"),
                 "--workers", "2", "--no-progress"]) == 0  # fmt: skip
    df = pd.read_parquet(out)
    assert df["speed_rpm"].tolist() == [150.0, 300.0]
    assert df["heat_transfer"].tolist() == [True, False]
    assert df["status"].tolist() == ["ok", "ok"]
    assert (tmp_path / "pa" / "point_00001.csv").read_text().count("\n") > 361


@pytest.mark.parametrize(
    "args, message",
    [
        (["speed_rpm=1:2"], "a range is START:STOP:N"),
        (["speed_rpm=1:2:x"], "N must be a whole number"),
        (["variant=I:II:2"], "variant is not a number"),
        (["speeed=1,2"], "unknown parameter 'speeed'"),
        (["speed_rpm=1,2", "speed_rpm=3"], "speed_rpm is given twice"),
        (["speed_rpm=1,2", "--set", "speed_rpm=3"], "speed_rpm is given twice"),
        (["max_revolutions=2:5:3"], "takes whole numbers"),
        ([], "one of the two"),
    ],
)
def test_cli_bad_arguments_exit_2_with_one_line(args, message, tmp_path, capsys):
    out = tmp_path / "never.csv"
    assert main(["sweep", *args, "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rvmodel: error: ") and message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_cli_bad_points_file(tmp_path, capsys):
    pts = tmp_path / "p.csv"
    pts.write_text("speed_rpm\n120\nfast\n")
    assert main(["sweep", "--points", str(pts), "--out", str(tmp_path / "o.csv")]) == 2
    assert f"{pts}:3: speed_rpm: 'fast' is not a number" in capsys.readouterr().err


@pytest.mark.slow
def test_console_script_sweep_with_progress(tmp_path):
    out = tmp_path / "t.csv"
    script = Path(sys.executable).with_name("rvmodel")
    proc = subprocess.run([str(script), "sweep", "speed_rpm=120:240:3", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "3/3" in proc.stderr and "failed=0" in proc.stderr  # tqdm: points done, failures, rate
    assert re.search(r"pt/s|s/pt", proc.stderr)
    assert len(pd.read_csv(out, comment="#")) == 3


def test_cli_params_file_is_the_base(tmp_path, capsys):
    pytest.importorskip("rvmodel.io.paramfile")
    fit = tmp_path / "fit.toml"
    fit.write_text('# a parameter set\ninlet_cutoff_deg = 170.0\nvariant = "II"\n')
    out = tmp_path / "t.csv"
    argv = ["sweep", "speed_rpm=150,300", "--params", str(fit), "--set", "inlet_pressure_bar_g=2.5", "--out", str(out)]
    assert main([*argv, "--workers", "1", "--no-progress"]) == 0
    text = out.read_text()
    assert "# inlet_cutoff_deg = 170.0" in text and "# variant = II" in text and "# inlet_pressure_bar_g = 2.5" in text
    got = pd.read_csv(io.StringIO(text), comment="#")
    base = rvmodel.Parameters(inlet_cutoff_deg=170.0, variant="II", inlet_pressure_bar_g=2.5)
    expected = rvmodel.sweep({"speed_rpm": [150.0, 300.0]}, base, workers=1)
    assert got["peak_output_torque_Nm"].tolist() == pytest.approx(expected["peak_output_torque_Nm"].tolist(), rel=1e-9)
    bad = tmp_path / "bad.toml"
    bad.write_text("speed_rpm = 240\nrotor_radius_mm = -3\n")
    assert main(["sweep", "speed_rpm=150", "--params", str(bad), "--out", str(tmp_path / "n.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rvmodel: error: ") and f"{bad}:2: rotor_radius_mm" in err and err.count("\n") == 1
    assert not (tmp_path / "n.csv").exists()


# --- chunks of points per task, the kept pool ----------------------------------------------
class _CountingExecutor:
    """An Executor in front of a pool that counts the tasks submitted and their points."""

    def __init__(self, inner):
        self.inner, self._max_workers, self.batches = inner, inner._max_workers, []

    def submit(self, fn, base, batch, *args):
        self.batches.append(len(batch))
        return self.inner.submit(fn, base, batch, *args)


def test_automatic_chunks_are_few_and_balanced():
    # about 4 tasks per worker, at most 32 points a task, at least 1
    assert sweeps._auto_batch_size(200, 2) == 25
    assert sweeps._auto_batch_size(10_000, 2) == sweeps.MAX_BATCH_POINTS == 32
    assert sweeps._auto_batch_size(3, 4) == 1
    assert sweeps._auto_batch_size(12, 2) == 2


def test_chunked_pool_sweep_equals_the_serial_one(pool):
    grid = {"inlet_pressure_bar_g": [2.0, 3.0, 4.0], "speed_rpm": [120.0, 240.0, 360.0, 480.0]}
    serial = rvmodel.sweep(grid, workers=1)
    counting = _CountingExecutor(pool)
    calls = []
    chunked = rvmodel.sweep(grid, executor=counting, on_progress=lambda s: calls.append(s.done))
    pd.testing.assert_frame_equal(_comparable(chunked), _comparable(serial))
    # 12 points on 2 workers: 6 tasks of 2 points, one progress call per finished task
    assert counting.batches == [2] * 6
    assert sorted(calls) == [2, 4, 6, 8, 10, 12]


def test_the_default_pool_is_kept_for_the_next_sweep(local_table):
    sweeps.close_shared_pool()
    try:
        first = rvmodel.sweep(GRID, workers=2)
        kept = sweeps._SHARED["pool"]
        pids = set(kept._processes)
        second = rvmodel.sweep(GRID, workers=2)
        assert sweeps._SHARED["pool"] is kept and set(kept._processes) == pids  # the same warm workers
        for table in (first, second):
            pd.testing.assert_frame_equal(_comparable(table), _comparable(local_table))
        # a cancelled sweep closes it: the next one starts a fresh pool
        cancel = threading.Event()
        cancel.set()
        rvmodel.sweep(GRID, workers=2, cancel=cancel)
        assert "pool" not in sweeps._SHARED
    finally:
        sweeps.close_shared_pool()
