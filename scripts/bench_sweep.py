"""Benchmark of rvmodel.sweep: points per second of a 200-point sweep, and `rvmodel paper`.

    python scripts/bench_sweep.py [--points 200]

One process (workers=1), the local process pool (all cores; once as `rvmodel.sweep`
starts it, once already started and warm) and a Dask cluster of one worker process per core
(distributed.LocalCluster with processes, started and warm), each on the same grid (inlet
1-6 bar(g) x 120-600 rpm), after one warm-up run that fills the compile cache; then
`rvmodel paper` into a temporary folder. Prints the load average before and after, since
the machine's other jobs change the figures.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=200)
    args = ap.parse_args()
    import numpy as np

    import rvmodel
    from rvmodel.paper import write_paper

    n_speed = 10
    n_p = math.ceil(args.points / n_speed)
    grid = {"inlet_pressure_bar_g": np.linspace(1.0, 6.0, n_p), "speed_rpm": np.linspace(120.0, 600.0, n_speed)}
    n = n_p * n_speed
    cores = os.cpu_count() or 1
    print(f"{n} points, {cores} cores, load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    rvmodel.simulate()  # fill the compile cache once
    rates = {}

    def timed(label, **engine):
        t0 = time.perf_counter()
        table = rvmodel.sweep(grid, **engine)
        dt = time.perf_counter() - t0
        bad = int((table["status"] != "ok").sum())
        rates[label] = n / dt
        slowest, median = table["runtime_s"].max(), table["runtime_s"].median()
        print(
            f"{label:<34} {dt:7.2f} s  {n / dt:6.2f} points/s  ({bad} failed; per point: median "
            f"{median * 1e3:.0f} ms, slowest {slowest:.2f} s)"
        )

    timed("one process (workers=1)", workers=1)
    timed(f"local process pool ({cores} workers)")  # includes starting the workers
    from rvmodel.sweeps import process_pool

    with process_pool(cores) as pool:
        rvmodel.sweep({"speed_rpm": [200.0] * cores * 2}, executor=pool, batch_size=1)  # workers up and warm
        timed("  the same pool, started and warm", executor=pool)
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            client.run(lambda: __import__("rvmodel").simulate() and None)  # workers start, load the model
            timed(f"Dask cluster ({cores} worker processes)", client=client)
    one = rates["one process (workers=1)"]
    for label, r in rates.items():
        print(f"speed-up over one process, {label}: {r / one:.2f}x")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_paper(tmp)
        print(f"rvmodel paper: {time.perf_counter() - t0:.1f} s")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
