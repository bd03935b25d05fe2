"""Benchmark: ``python -m rvmodel.bench`` (not a timed test; its output is docs/benchmark.md).

Prints

- warm: the median wall time of one operating point (default parameters, real gas) over
  ``--repeats`` calls, after one warm-up call, each line in ``--processes`` fresh processes
  (subprocesses, one after the other; the median over all their calls and the range of
  the processes' medians: on this shared machine one process can run a third slower than
  the next, and a long one was seen to slow by a third after some hundred runs, 25 → 33 ms
  a clearance point), for the default integrator (BDF) with and without
  the solver's cheap warm-up revolutions, the earlier solver (Rodas4 after one
  warm-up revolution at rtol 1e-3), the same with the flows' directions free in every stage
  (the solver before they were held over each step, with its two warm-up revolutions) and,
  side by side in the same run, the methods it is compared with (Rodas4, ROS2, the
  integrator before Rodas4, and Rodas5P); and started from a nearby result
  (``simulate(p, start=res)``);
- scipy's LSODA on the same compiled right-hand side (``kernel.rhs``) over the last
  revolution of the default point, from the same start state (``res.run``), against the
  compiled integrator: wall time, right-hand-side evaluations and the ratio;
- cold: the wall time of the first ``simulate`` in a fresh process (a subprocess), from
  ``import rvmodel`` to the returned Result, and the whole process including interpreter
  start-up — with numba's on-disk cache warm (the normal case after the first run on a
  machine) and, unless ``--no-empty-cache``, with empty caches (``NUMBA_CACHE_DIR`` and
  ``RVMODEL_CACHE`` pointed at a new temporary folder: compilation plus the property tables);
- warm with a 20 µm slot clearance (vane knocking) at 120 rpm, 2 bar(g);
- validate: the wall time of :func:`rvmodel.studies.validation.validate`, warm: the rigid model's six
  Table-3 cases in one thread and in one per core, and the whole ``rvmodel validate`` (rigid
  and clearance model, one thread per core);
- calibrate: the whole ``rvmodel calibrate`` process (the defaults' fit to Table 3 and its six
  leave-one-out refits, one thread per core), from interpreter start to exit, numba's cache
  warm, in fresh processes one after the other, with the number of model runs it made;
- with ``--nojit``: one revolution of the same operating point with ``NUMBA_DISABLE_JIT=1``
  (the same code as plain Python) against the compiled one — the reason numba is a
  dependency;
- first and last, the machine's speed (:func:`speed_probe_s`): a quiet machine is not always a
  fast one (one 2-core machine here took 0.35 s in some hours and 1.07 s in others for the
  same probe, with no steal time counted), so two runs' times compare only where their
  probes agree.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

_COLD = """
import json, time
t0 = time.perf_counter()
import rvmodel
t1 = time.perf_counter()
rvmodel.simulate(rvmodel.Parameters())
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_simulate_s": t2 - t1}))
"""

_ONE_REV = """
import json, time
import rvmodel
from rvmodel.numerics.layout import PARAM
from rvmodel.solver import Setup, run_revolution
run = rvmodel.simulate(rvmodel.Parameters()).run  # compiles (or loads) and warms up
s = Setup(run.parameters)
t = time.perf_counter()
run_revolution(s, run.y0, run.P[PARAM.W0])
print(json.dumps({"revolution_s": time.perf_counter() - t}))
"""


def _subprocess(code: str, env_extra: dict | None = None) -> tuple[object, float]:
    """Run ``code`` in a fresh interpreter; (the JSON of its last output line, the wall time in s)."""
    env = dict(os.environ)
    env.update(env_extra or {})
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t
    return json.loads(out.stdout.strip().splitlines()[-1]), wall


def bench_policy(warmup: bool = True, hold: bool = True, warmup_rtol: float | None = None, table: bool = True,
                 one_revolution: bool = True):  # fmt: skip
    """The steady-state policy of a benchmark line (rvmodel.solver.SteadyPolicy).

    ``warmup=False``: without the solver's cheap warm-up revolutions (the earlier solver:
    ``warmup_max`` and ``warmup_max_clearance`` 0); ``hold=False``: without holding the
    flows' directions over each step (the solver before, ``hold_flows=False``, with the two
    warm-up revolutions it had then); ``warmup_rtol``: the warm-up's tolerance instead of the
    solver's, one warm-up revolution, with a clearance on the clearance model (1e-3: the
    solver before the loose warm-up); ``table=False``: without the start from the shipped
    table of periodic states (the cold start and warm-up of before; the earlier solvers'
    lines are all without it); ``one_revolution=False``: a start from the table judged by two
    revolutions at least (the solver before the one-revolution check, docs/numerics.md NR-15).
    """
    from dataclasses import replace

    from rvmodel.solver import DEFAULT_POLICY

    changes: dict = dict(hold_flows=hold, table_start=table, one_revolution=one_revolution)
    if not warmup:
        changes.update(warmup_max=0, warmup_max_clearance=0)
    elif not hold:
        changes.update(warmup_max=2, warmup_max_clearance=2)
    if warmup_rtol is not None:  # the warm-up before: one revolution at this rtol, on the model itself
        changes.update(warmup_rtol=warmup_rtol, warmup_on_rigid_vane=False)
        if hold and warmup:
            changes.update(warmup_max=1, warmup_max_clearance=1)
    return replace(DEFAULT_POLICY, **changes)


def warm_time(repeats: int = 20, method: str | None = None, warmup: bool = True, start=None, hold=True,
              warmup_rtol: float | None = None, table: bool = True, one_revolution: bool = True,
              **changes):  # fmt: skip
    """Wall times (s) of ``repeats`` warm calls of ``simulate(Parameters(**changes), method=method, start=start)``.

    ``warmup``, ``hold``, ``warmup_rtol``, ``table``, ``one_revolution``: the solver's policy
    (:func:`bench_policy`).
    Returns (times, summary of the last call).
    """
    import rvmodel

    p = rvmodel.Parameters(**changes)
    policy = bench_policy(warmup, hold, warmup_rtol, table, one_revolution)
    rvmodel.simulate(p, method=method, start=start, policy=policy)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        res = rvmodel.simulate(p, method=method, start=start, policy=policy)
        times.append(time.perf_counter() - t)
    return times, res.summary


_WARM = """
import json
from rvmodel.bench import warm_time
times, s = warm_time(**json.loads({kwargs!r}))
print(json.dumps([times, {{k: s[k] for k in ("warmup_revolutions", "revolutions", "rhs_evaluations")}}]))
"""


def warm_time_fresh(repeats: int, processes: int = 3, **kwargs):
    """:func:`warm_time` in ``processes`` fresh processes one after the other (the numba cache
    warm): (all times, the per-process medians, the summary's counts of the last)."""
    times, medians = [], []
    for _ in range(processes):
        out, _ = _subprocess(_WARM.format(kwargs=json.dumps(dict(repeats=repeats, **kwargs))))
        times += out[0]
        medians.append(statistics.median(out[0]))
    return times, medians, out[1]


def _revolutions(summary) -> str:
    return (f"{summary['warmup_revolutions']} warm-up + {summary['revolutions']} revolutions, "
            f"{summary['rhs_evaluations']} rhs")  # fmt: skip


def lsoda_against_compiled(rtol: float = 1e-5, repeats: int = 5, method: str | None = None, **changes) -> dict:
    """One revolution of the periodic state, scipy LSODA against the compiled integrator.

    Both integrate ``kernel.rhs`` (compiled) from the start state of the last revolution of
    ``simulate`` (``res.run``) with the same parameter vector. Returns the best wall times (s),
    right-hand-side evaluations and the indicated work of each.
    """
    import numpy as np
    from scipy.integrate import solve_ivp

    import rvmodel
    from rvmodel.numerics.kernel import FREE, rhs
    from rvmodel.numerics.layout import N_AUX, N_DYN_RIGID, N_STATE, PARAM, STATE
    from rvmodel.physics import fluid
    from rvmodel.solver import Setup, run_revolution

    run = rvmodel.simulate(rvmodel.Parameters(**changes)).run
    s, y0, P = Setup(run.parameters), run.y0, run.P
    tab = run.tables
    dy, aux = np.empty(N_STATE), np.empty(N_AUX)
    st_s, st_d = np.empty(fluid.NQ), np.empty(fluid.NQ)

    def f(theta, y):
        rhs(float(theta), np.ascontiguousarray(y), P, tab.grid, tab.props, tab.transport, dy, aux, st_s, st_d, FREE)
        return dy.copy()

    atol = 1e-3 * rtol * np.maximum(np.abs(run.y).max(axis=0), 1e-30)
    atol[N_DYN_RIGID : STATE.T] = 1e-12
    best_l = best_c = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        sol = solve_ivp(f, (0.0, 2 * np.pi), y0, method="LSODA", rtol=rtol, atol=atol, first_step=1e-6)
        best_l = min(best_l, time.perf_counter() - t)
        t = time.perf_counter()
        again = run_revolution(s, y0, P[PARAM.W0], rtol=rtol, method=method)
        best_c = min(best_c, time.perf_counter() - t)
    return dict(lsoda_s=best_l, lsoda_rhs=int(sol.nfev), lsoda_work_J=float(sol.y[STATE.W_GAS, -1]),
                compiled_s=best_c, compiled_rhs=again.counts["rhs"], compiled_work_J=float(again.y[-1, STATE.W_GAS]),
                method=again.method)  # fmt: skip


def validate_time(repeats: int = 3, rigid_only: bool = False, workers: int = 1) -> list[float]:
    from .studies.validation import MODEL_COLUMNS, validate

    columns = MODEL_COLUMNS[:1] if rigid_only else MODEL_COLUMNS
    validate(columns=columns, workers=workers)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        validate(columns=columns, workers=workers)
        times.append(time.perf_counter() - t)
    return times


def least_cpu_seconds(fn, tries: int = 3) -> float:
    """The least CPU time (s) of this process over ``tries`` calls of ``fn()``.

    ``time.process_time`` counts only this process's CPU, so other processes on the same
    cores change it little, unlike a wall clock (the tests' cost-scaling checks use it too).
    """
    best = float("inf")
    for _ in range(tries):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def speed_probe_s(n: int = 10_000_000, tries: int = 3) -> float:
    """The machine's speed now: the least CPU time (s) of ``tries`` runs of a fixed piece of
    plain Python (the sum of n squares); larger is slower. CPU time, so other processes on
    the machine do not lengthen it; a host that gives this machine less speed does."""
    return least_cpu_seconds(lambda: sum(i * i for i in range(n)), tries)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rvmodel.bench", description="rvmodel benchmark")
    ap.add_argument("--repeats", type=int, default=20, help="warm repeats (at least 10; default 20)")
    ap.add_argument("--no-empty-cache", action="store_true", help="skip the cold run with empty caches")
    ap.add_argument("--nojit", action="store_true", help="also time one revolution with NUMBA_DISABLE_JIT=1")
    ap.add_argument("--processes", type=int, default=3, help="fresh processes for each warm line (default 3)")
    args = ap.parse_args(argv)
    repeats = max(10, args.repeats)
    args.processes = max(1, args.processes)

    load = ", load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()) if hasattr(os, "getloadavg") else ""
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs{load} (other processes slow every figure); "
          f"speed probe {speed_probe_s():.3f} s (larger: a slower machine now)")  # fmt: skip
    _print_cold(args.no_empty_cache)
    _print_warm(repeats, args.processes)
    _print_started_and_lsoda(repeats)
    _print_validate()
    _print_calibrate()
    if args.nojit:
        _print_nojit()
    print(f"speed probe at the end {speed_probe_s():.3f} s")
    return 0


def _print_cold(no_empty_cache: bool):
    """The cold lines: the first simulate in a fresh process, numba's cache warm and (unless told not) empty."""
    cold, wall = _subprocess(_COLD)
    print(
        f"cold, numba cache warm : first simulate {cold['first_simulate_s'] * 1e3:8.0f} ms "
        f"(import rvmodel {cold['import_s'] * 1e3:.0f} ms; whole process {wall * 1e3:.0f} ms)"
    )
    if not no_empty_cache:
        with tempfile.TemporaryDirectory(prefix="rvmodel-bench-") as tmp:
            env = {
                "NUMBA_CACHE_DIR": os.path.join(tmp, "numba"),
                "RVMODEL_CACHE": os.path.join(tmp, "rvmodel"),
            }
            cold0, wall0 = _subprocess(_COLD, env)
        print(
            f"cold, empty caches     : first simulate {cold0['first_simulate_s'] * 1e3:8.0f} ms "
            f"(import rvmodel {cold0['import_s'] * 1e3:.0f} ms; whole process {wall0 * 1e3:.0f} ms)"
        )


def _print_warm(repeats: int, processes: int):
    """The warm lines: each method and policy at the default point and the 20 µm clearance point."""
    from .solver import DEFAULT_METHOD

    methods = [DEFAULT_METHOD] + [m for m in ("rodas4", "bdf", "ros2", "rodas5p") if m != DEFAULT_METHOD]
    cases = [("one operating point (default, real gas)", {}, "4"),
             ("20 µm slot clearance (120 rpm, 2 bar g)", dict(slot_clearance_mm=0.02, speed_rpm=120.0,
                                                            inlet_pressure_bar_g=2.0), "12")]  # fmt: skip
    for label, changes, target in cases:
        # (method, warm-up, held flows, warm-up rtol, table start, one-revolution check): the
        # default (from the table of periodic states), the table judged by two revolutions at
        # least (before the one-revolution check), then without the table (the cold start and
        # warm-up of before), without either, the earlier solver (Rodas4 after a warm-up at rtol
        # 1e-3) and before the held flows, then each other method with the cold start and
        # today's warm-up
        runs = [(DEFAULT_METHOD, True, True, None, True, True), (DEFAULT_METHOD, True, True, None, True, False),
                (DEFAULT_METHOD, True, True, None, False, True), (DEFAULT_METHOD, False, True, None, False, True),
                ("rodas4", True, True, 1e-3, False, True), ("rodas4", True, False, 1e-3, False, True)]  # fmt: skip
        for m, warmup, hold, w_rtol, table, one in runs + [(x, True, True, None, False, True) for x in methods[1:]]:
            if changes and (m == "rodas5p" or not one):  # (no one-revolution check with a clearance)
                continue
            times, medians, summary = warm_time_fresh(repeats, processes, method=m, warmup=warmup, hold=hold,
                                                      warmup_rtol=w_rtol, table=table, one_revolution=one,
                                                      **changes)  # fmt: skip
            tag = (f"{m}{'' if table else ', cold start'}{'' if one else ', two revolutions at least'}"
                   f"{'' if warmup else ', no warm-up'}{'' if hold else ', free flows'}"
                   f"{f', warm-up {w_rtol:g}' if w_rtol else ''}")  # fmt: skip
            print(
                f"warm, {label}, {tag:45s}: median {statistics.median(times) * 1e3:.1f} ms over "
                f"{len(medians)} x {repeats} (per process {min(medians) * 1e3:.1f}-{max(medians) * 1e3:.1f}; "
                f"min {min(times) * 1e3:.1f}; {_revolutions(summary)})  target <= {target} ms"
            )


def _print_started_and_lsoda(repeats: int):
    """A warm start from the 250 rpm result; scipy's LSODA against the compiled integrators."""
    import rvmodel

    from .solver import DEFAULT_METHOD

    near = rvmodel.simulate(rvmodel.Parameters(speed_rpm=250.0))
    times, summary = warm_time(repeats, start=near, table=False)  # where it applies the table wins over start
    print(
        f"warm, one operating point started from the 250 rpm result (simulate(p, start=res)): median "
        f"{statistics.median(times) * 1e3:.1f} ms (min {min(times) * 1e3:.1f}; {_revolutions(summary)})"
    )
    for m in dict.fromkeys((DEFAULT_METHOD, "rodas4", "bdf")):
        cmp = lsoda_against_compiled(method=m)
        print(
            f"one revolution, rtol 1e-5: scipy LSODA on the compiled rhs {cmp['lsoda_s'] * 1e3:.1f} ms "
            f"({cmp['lsoda_rhs']} rhs), compiled {cmp['method']} {cmp['compiled_s'] * 1e3:.1f} ms "
            f"({cmp['compiled_rhs']} rhs): LSODA/compiled = {cmp['lsoda_s'] / cmp['compiled_s']:.1f}x; "
            f"indicated work differs by {cmp['compiled_work_J'] / cmp['lsoda_work_J'] - 1:+.1e}"
        )


def _print_validate():
    """rvmodel validate's wall time, in one thread and in one per core."""
    cores = os.cpu_count() or 1
    for workers in sorted({1, cores}):
        vt = validate_time(rigid_only=True, workers=workers)
        print(
            f"validate, rigid model (six Table-3 cases), {workers} thread(s): median "
            f"{statistics.median(vt) * 1e3:.0f} ms over {len(vt)}  target <= 100 ms"
        )
    vt = validate_time(workers=cores)
    print(
        f"validate, rigid + clearance model (12 runs, `rvmodel validate`, {cores} threads): median "
        f"{statistics.median(vt) * 1e3:.0f} ms"
    )


def calibrate_time(repeats: int = 3) -> tuple[list[float], int]:
    """Wall times (s) of ``repeats`` whole ``rvmodel calibrate`` processes, and its model runs."""
    times, runs = [], 0
    with tempfile.TemporaryDirectory(prefix="rvmodel-bench-") as tmp:
        report = os.path.join(tmp, "calibrate.json")
        for _ in range(repeats):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "rvmodel", "calibrate", "--json", report], capture_output=True,
                           check=True)  # fmt: skip
            times.append(time.perf_counter() - t)
            with open(report, encoding="utf-8") as f:
                runs = json.load(f)["runs"]
    return times, runs


def _print_calibrate():
    """The whole `rvmodel calibrate` process (interpreter start to exit), with its model runs."""
    ct, runs = calibrate_time()
    print(
        f"calibrate, whole process (`rvmodel calibrate`, {runs} model runs, {os.cpu_count() or 1} threads): "
        f"median {statistics.median(ct):.2f} s over {len(ct)} (min {min(ct):.2f})  target <= 4 s"
    )


def _print_nojit():
    """One revolution compiled against NUMBA_DISABLE_JIT=1."""
    jit, _ = _subprocess(_ONE_REV)
    nojit, _ = _subprocess(_ONE_REV, {"NUMBA_DISABLE_JIT": "1"})
    print(
        f"one revolution: compiled {jit['revolution_s'] * 1e3:.1f} ms, NUMBA_DISABLE_JIT=1 "
        f"{nojit['revolution_s']:.2f} s: speed-up {nojit['revolution_s'] / jit['revolution_s']:.0f}x"
    )


if __name__ == "__main__":
    raise SystemExit(main())
