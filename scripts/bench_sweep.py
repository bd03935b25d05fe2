"""Benchmark of rvmodel.sweep: points per second of a 200-point sweep, and `rvmodel paper`.

    python scripts/bench_sweep.py [--points 200] [--rounds 3]

Three engines on the same grid (inlet 1-6 bar(g) x 120-600 rpm): one process (workers=1),
the local process pool over all cores, and a Dask cluster of one worker process per core
(distributed.LocalCluster with processes). The pool and the cluster are started and warmed
up first (their start-up is timed once, separately), and the engines take turns, round after
round, so that the load of other jobs on a shared machine falls on all of them alike; the
median of the rounds is reported. Then `rvmodel paper` into a temporary folder. The load
average is printed before and after.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    import numpy as np
    from distributed import Client, LocalCluster

    import rvmodel
    from rvmodel.studies.paper import write_paper
    from rvmodel.studies.sweeps import process_pool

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
    print(f"process pool start-up (spawn, import, first point from the cache): {time.perf_counter() - t0:.2f} s")
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    rvmodel.sweep(warm, client=client, batch_size=1)
    print(f"Dask LocalCluster start-up: {time.perf_counter() - t0:.2f} s")

    engines = {
        "one process (workers=1)": {"workers": 1},
        f"local process pool ({cores} workers)": {"executor": pool},
        f"Dask cluster ({cores} worker processes)": {"client": client},
    }
    rates: dict[str, list[float]] = {k: [] for k in engines}
    medians: dict[str, list[float]] = {k: [] for k in engines}
    try:
        for _ in range(args.rounds):
            for label, engine in engines.items():
                t0 = time.perf_counter()
                table = rvmodel.sweep(grid, **engine)
                dt = time.perf_counter() - t0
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
        print(f"{label:<34} {r:6.2f} points/s (rounds: {runs}), speed-up {r / one:.2f}x, "
              f"per point median {statistics.median(medians[label]) * 1e3:.0f} ms")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_paper(tmp)
        print(f"rvmodel paper: {time.perf_counter() - t0:.1f} s")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
