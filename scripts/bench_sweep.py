"""Benchmark of rvmodel.sweep: points per second of a 200-point sweep, and `rvmodel paper`.

    python scripts/bench_sweep.py [--points 200] [--rounds 3]

Three engines on the same grid (inlet 1-6 bar(g) x 120-600 rpm): one process (workers=1),
the local process pool over all cores, and a Dask cluster of one worker process per core
(distributed.LocalCluster with processes). The pool and the cluster are started and warmed
up first (their start-up is timed once, separately), and the engines take turns, round after
round, so that the load of other jobs on a shared machine falls on all of them alike; the
median of the rounds is reported. With each rate, the CPU seconds per point of every process
the engine uses (this one, the pool's workers, the cluster's scheduler, nannies and workers;
psutil's accounting): on a machine shared with other jobs the wall rate tells the load, the
CPU per point tells the engine's overhead, and cores / (CPU per point) is the rate the cores
would give unshared. Then the default `rvmodel.sweep(grid)` twice (its first call starts the
kept process pool, the second reuses it) and `rvmodel paper` into a temporary folder. The
load average is printed before and after.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
import time

import psutil  # a dependency of distributed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    import numpy as np
    from distributed import Client, LocalCluster

    import rvmodel
    from rvmodel.studies.paper import write_paper
    from rvmodel.studies.sweeps import close_shared_pool, process_pool

    n_speed = 10
    n_p = math.ceil(args.points / n_speed)
    grid = {"inlet_pressure_bar_g": np.linspace(1.0, 6.0, n_p), "speed_rpm": np.linspace(120.0, 600.0, n_speed)}
    n = n_p * n_speed
    cores = os.cpu_count() or 1
    print(f"{n} points, {cores} cores, load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    rvmodel.simulate()  # fill the compile cache once
    warm = {"speed_rpm": [200.0] * cores * 2}

    t0 = time.perf_counter()
    pool = process_pool(cores)
    rvmodel.sweep(warm, executor=pool, batch_size=1)
    me = psutil.Process()
    pool_procs = me.children(recursive=True)
    print(f"process pool start-up (spawn, import, first point from the cache): {time.perf_counter() - t0:.2f} s")
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    rvmodel.sweep(warm, client=client, batch_size=1)
    print(f"Dask LocalCluster start-up: {time.perf_counter() - t0:.2f} s")
    seen = {p.pid for p in pool_procs}
    cluster_procs = [p for p in me.children(recursive=True) if p.pid not in seen]

    engines = {
        "one process (workers=1)": {"workers": 1},
        f"local process pool ({cores} workers)": {"executor": pool},
        f"Dask cluster ({cores} worker processes)": {"client": client},
    }
    # the processes each engine uses (the cluster's scheduler runs in this one)
    procs = {"one process (workers=1)": [me], f"local process pool ({cores} workers)": [me, *pool_procs],
             f"Dask cluster ({cores} worker processes)": [me, *cluster_procs]}  # fmt: skip
    rates: dict[str, list[float]] = {k: [] for k in engines}
    medians: dict[str, list[float]] = {k: [] for k in engines}
    cpu: dict[str, list[float]] = {k: [] for k in engines}
    try:
        for _ in range(args.rounds):
            for label, engine in engines.items():
                c0, t0 = _cpu_s(procs[label]), time.perf_counter()
                table = rvmodel.sweep(grid, **engine)
                dt = time.perf_counter() - t0
                cpu[label].append((_cpu_s(procs[label]) - c0) / n)
                assert (table["status"] == "ok").all(), table["error"].unique()
                rates[label].append(n / dt)
                medians[label].append(float(table["runtime_s"].median()))
    finally:
        client.close()
        cluster.close()
        pool.shutdown()
    one = statistics.median(rates["one process (workers=1)"])
    for label in engines:
        r = statistics.median(rates[label])
        runs = ", ".join(f"{x:.1f}" for x in rates[label])
        c = statistics.median(cpu[label])
        print(f"{label:<34} {r:6.2f} points/s (rounds: {runs}), speed-up {r / one:.2f}x, "
              f"per point median {statistics.median(medians[label]) * 1e3:.0f} ms, "
              f"CPU {c * 1e3:.1f} ms/point (unshared cores: {cores / c:.0f} points/s)")  # fmt: skip
    for call in ("first", "second"):
        t0 = time.perf_counter()
        rvmodel.sweep(grid)  # the default engine: the kept pool of all cores
        dt = time.perf_counter() - t0
        print(f"rvmodel.sweep(grid), default pool, {call} call: {dt:.2f} s ({n / dt:.1f} points/s)")
    close_shared_pool()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_paper(tmp)
        print(f"rvmodel paper: {time.perf_counter() - t0:.1f} s")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


def _cpu_s(procs) -> float:
    """User + system CPU seconds of ``procs`` so far (a process gone counts nothing)."""
    total = 0.0
    for p in procs:
        try:
            t = p.cpu_times()
        except psutil.Error:
            continue
        total += t.user + t.system
    return total


if __name__ == "__main__":
    main()
