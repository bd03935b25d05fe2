"""A class on one server: the real `panel serve app` driven by 30 websocket sessions at once.

    python scripts/class_load.py                      # the class: 30 sessions, 5 of them run 100-point studies
    python scripts/class_load.py --quick              # a smoke run: 6 sessions, 2 studies of 20 points
    python scripts/class_load.py --markdown docs/class-load.md   # also write the figures as a MyST page
    python scripts/class_load.py --gone-only --json F # only the browser-gone check (tests/test_fair_scheduling.py)

Bounded: the server listens on 127.0.0.1 only, on a free port, and is stopped at the end;
every wait has a limit (``--max-seconds`` for the whole study phase).

The sessions are ``bokeh.client`` sessions (the websocket protocol of a browser, without
its rendering), in a few client processes (``--client-procs``) so that the clients' own
Python does not queue behind one lock; they share the machine's cores with the server, as
students' browsers do not. Each session has an inlet area of its own (20.01 + 0.01·k mm²), so
no two sessions share a result and a plot from another session would be seen:

- **slider sessions** (the rest): click a slider (inlet pressure or speed, in turn) to a value
  this session has not had (the "value" change and the release, ``value_throttled``, as a
  browser sends them), time the release until the output-torque plot's data arrives, then
  think for a while (``--think``, default 1–3 s, uniform); until every study has finished,
  and then ``--after-s`` (30 s) more without any study, for comparison.
- **study sessions** (``--studies``): a study of ``--points`` points (inlet pressure × speed),
  timed from the "Run study" click until every point is in the study plot's data.

Afterwards, with the timed phase over: cross-talk, a sample of each session's plots
(``--check`` per session, all of them with ``--check 0``) recomputed here with
``rvmodel.simulate`` for that session's own parameters, and 3 points of each study; then
the browser-gone check: two new sessions start work that would run for minutes (a study of
slow points and a slow single run), their websockets are closed, and the server's CPU (all
its processes: the pool workers too) is sampled until it is idle.

The output ends with a self-contained Markdown table (``--markdown FILE`` writes it as a
page) and, with ``--json FILE``, the figures as JSON.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import queue
import random
import re
import signal
import statistics
import subprocess
import sys
import time
import traceback
from pathlib import Path

from rvmodel.io.safe_write import write_atomic  # the one safe-write path (symlinks, FIFOs, modes kept)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from load_bench import Client, control_label  # noqa: E402  (the websocket client of the first round's benchmark)

#: Slider fields clicked by the slider sessions: (slider title, step, low, high).
SLIDERS = (("Inlet pressure, bar (gauge)", 0.1, 1.0, 7.0), ("Speed, rev/min", 1.0, 120.0, 900.0))
#: Values the dashboard accepts that take minutes per run without a budget (tests/test_cancel.py).
SLOW_FIELDS = {"rotor_inertia_kgm2": 1e-9, "cylinder_inertia_kgm2": 1e-9}
SLOW_SLIDERS = {"Slot clearance, mm": 0.2, "Speed, rev/min": 60.0, "Inlet pressure, bar (gauge)": 8.0}


def area_of(k: int) -> float:
    return round(20.0 + 0.01 * (k + 1), 4)  # (20 mm² is the default: no change, no run)


# --- the server ---------------------------------------------------------------------------
class Server:
    """`panel serve app` on 127.0.0.1 with the README's options (Bokeh's session defaults:
    a closed page's session is discarded 15-30 s later, so the browser-gone check is honest)."""

    def __init__(self, extra: list[str]):
        panel = Path(sys.executable).with_name("panel")
        cmd = [str(panel)] if panel.exists() else [sys.executable, "-m", "panel"]
        cmd += ["serve", "app", "--port", "0", "--address", "127.0.0.1",
                "--websocket-max-message-size", "67108864", *extra]  # fmt: skip
        self.log_path = Path(os.environ.get("TMPDIR", "/tmp")) / f"class_load_{os.getpid()}.log"
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.time() + 120
        self.url = None
        try:
            while self.url is None:
                if time.time() > deadline or self.proc.poll() is not None:
                    raise RuntimeError("panel serve did not start:\n" + self.log_path.read_text())
                m = re.search(r"Bokeh app running at: (http://127\.0\.0\.1:\d+/app)", self.log_path.read_text())
                self.url = m.group(1) if m else None
                time.sleep(0.1)
        except BaseException:  # (stopped while it started: leave no server behind)
            self.stop()
            raise

    def cpu_s(self) -> float:
        """CPU seconds used so far by the server's processes (its process group: the pool too)."""
        total = 0
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == self.proc.pid:  # field 5, pgrp
                total += int(fields[11]) + int(fields[12])
        return total / os.sysconf("SC_CLK_TCK")

    def cores_busy(self, seconds: float) -> float:
        c0, t0 = self.cpu_s(), time.perf_counter()
        time.sleep(seconds)
        return (self.cpu_s() - c0) / (time.perf_counter() - t0)

    def stop(self):
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(timeout=15)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.log.close()


# --- a session's actions --------------------------------------------------------------------
def _event(c: Client, event) -> None:
    """Send a UI event (a button click, document ready) as BokehJS does."""
    from bokeh.document.events import MessageSentEvent

    c.doc.callbacks.trigger_on_change(MessageSentEvent(c.doc, "bokeh_event", event))


def _release(c: Client, slider, value: float) -> None:
    """A click on a slider's track: its "value" and, at once, the release ("value_throttled")."""
    from bokeh.document.events import ModelChangedEvent

    slider.value = value
    c.doc.callbacks.trigger_on_change(ModelChangedEvent(c.doc, slider, "value_throttled", value))


def _by_class(c: Client, css: str):
    for m in c.doc.models:
        if css in (getattr(m, "css_classes", None) or []):
            return m
    raise LookupError(css)


def _button(c: Client, label: str):
    for m in c.doc.models:
        if type(m).__name__ == "Button" and getattr(m, "label", None) == label:
            return m
    raise LookupError(label)


def _torque(c: Client):
    import numpy as np

    return np.asarray(c.doc.get_model_by_name("torque").data["output_torque_Nm"], dtype=float)


def _set_area(c: Client, k: int) -> None:
    dt = c.set_and_wait(c.model("Spinner", control_label("inlet_area_mm2")), area_of(k), timeout=120)
    if dt != dt:
        raise RuntimeError(f"session {k}: no result for its inlet area")


def _study_points(c: Client) -> int:
    src = c.doc.get_model_by_name("study")
    if src is None:
        return 0
    return sum(s in ("ok", "error") for s in src.data.get("status", []))


def start_study(c: Client, n1: int, n2: int) -> None:
    for css, value in (("study-n1", n1), ("study-n2", n2)):
        _by_class(c, css).value = value
    c.session.force_roundtrip()
    from bokeh.events import ButtonClick

    _event(c, ButtonClick(_button(c, "Run study")))


def run_slider_session(c: Client, k: int, stop, think: tuple[float, float], rng: random.Random) -> list[dict]:
    """Click sliders until ``stop`` is set; one record per release."""
    records = []
    used: set[tuple] = set()
    values = {"Inlet pressure, bar (gauge)": 3.0, "Speed, rev/min": 240.0}  # the dashboard's defaults
    sliders = {title: c.model("Slider", title) for title, *_ in SLIDERS}
    i = 0
    while not stop.is_set():
        title, step, lo, hi = SLIDERS[i % len(SLIDERS)]
        i += 1
        while True:
            v = round(lo + step * rng.randrange(int(round((hi - lo) / step)) + 1), 6)
            key = (title, v, *values.values())
            if v != values[title] and key not in used:
                break
        used.add(key)
        values[title] = v
        n0 = len(c.result_events)
        t0 = time.perf_counter()
        _release(c, sliders[title], v)
        c.run_until(lambda n0=n0: len(c.result_events) > n0, 60.0)
        dt = c.result_events[n0] - t0 if len(c.result_events) > n0 else float("nan")
        # the plot as it stands once this release has been answered (a later patch of the
        # same result is part of it; the data are compared after the timed phase)
        records.append(dict(session=k, latency_s=dt, at=time.time(), pressure=values["Inlet pressure, bar (gauge)"],
                            speed=values["Speed, rev/min"], torque=_torque(c).tolist()))  # fmt: skip
        time.sleep(rng.uniform(*think))  # thinking (what the server sends meanwhile waits in the socket)
    return records


def client_process(url, specs, think, study_grid, go, stop, out: mp.Queue, seed: int, max_s: float):
    """A client process: its sessions, one thread each ((k, "study" | "slider") in ``specs``)."""
    import threading

    rng = random.Random(seed)
    try:
        clients = {}
        for k, _kind in specs:
            c = clients[k] = Client(url)
            _set_area(c, k)
        out.put(("ready", [k for k, _ in specs]))
        go.wait()

        def work(k, kind):
            c = clients[k]
            try:
                if kind == "study":
                    t0 = time.perf_counter()
                    start_study(c, *study_grid)
                    total = study_grid[0] * study_grid[1]
                    c.run_until(lambda: _study_points(c) >= total or stop.is_set(), max_s)
                    done = _study_points(c)
                    out.put(("study", dict(session=k, points=done, total=total, seconds=time.perf_counter() - t0)))
                    stop.wait(max_s)
                else:
                    recs = run_slider_session(c, k, stop, think, random.Random(rng.random()))
                    out.put(("sliders", recs))
            except Exception:
                out.put(("error", f"session {k}: {traceback.format_exc()}"))

        threads = [threading.Thread(target=work, args=spec) for spec in specs]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        for k, kind in specs:  # the study's plot data, for the cross-talk check
            if kind == "study":
                src = clients[k].doc.get_model_by_name("study")
                data = {c: list(src.data[c]) for c in ("x", "y", "status", "peak_output_torque_Nm")} if src else {}
                out.put(("study_data", dict(session=k, data=data)))
        for c in clients.values():
            c.close()
    except Exception:
        out.put(("error", traceback.format_exc()))
    out.put(("exit", None))


# --- checks after the timed phase -------------------------------------------------------------
def check_sliders(records: list[dict], per_session: int, rng: random.Random) -> dict:
    """Recompute a sample of each session's plots with rvmodel.simulate (its own parameters)."""
    import numpy as np

    import rvmodel

    by_session: dict[int, list] = {}
    for r in records:
        if r["latency_s"] == r["latency_s"]:
            by_session.setdefault(r["session"], []).append(r)
    checked = mismatched = 0
    examples = []
    for k, recs in sorted(by_session.items()):
        sample = recs if per_session <= 0 else rng.sample(recs, min(per_session, len(recs)))
        for r in sample:
            p = rvmodel.Parameters(inlet_area_mm2=area_of(k), inlet_pressure_bar_g=r["pressure"], speed_rpm=r["speed"])
            want = rvmodel.simulate(p).frame["output_torque_Nm"].to_numpy()
            got = np.asarray(r["torque"])
            checked += 1
            if got.shape != want.shape or not np.allclose(got, want, rtol=1e-9, atol=1e-12):
                mismatched += 1
                if len(examples) < 3:
                    examples.append(dict(session=k, pressure=r["pressure"], speed=r["speed"]))
    return dict(checked=checked, mismatched=mismatched, examples=examples)


def check_studies(study_data: list[dict], rng: random.Random) -> dict:
    import math

    import rvmodel

    checked = mismatched = 0
    for item in study_data:
        data, k = item["data"], item["session"]
        ok = [i for i, s in enumerate(data.get("status", [])) if s == "ok"]
        for i in rng.sample(ok, min(3, len(ok))):
            p = rvmodel.Parameters(inlet_area_mm2=area_of(k), inlet_pressure_bar_g=float(data["x"][i]),
                                   speed_rpm=float(data["y"][i]))  # fmt: skip
            want = rvmodel.simulate(p).summary["peak_output_torque_Nm"]
            checked += 1
            mismatched += not math.isclose(float(data["peak_output_torque_Nm"][i]), want, rel_tol=1e-9)
    return dict(checked=checked, mismatched=mismatched)


def browser_gone(server: Server, points: int, watch_s: float) -> dict:
    """Start work of minutes in two new sessions, close their websockets, time the CPU to idle."""
    from bokeh.events import ButtonClick

    a, b = Client(server.url), Client(server.url)
    # the pool's workers started (a first study): their start-up is not the session's work
    start_study(b, 1, 2)
    b.run_until(lambda: _study_points(b) >= 2, 300.0)
    for c in (a, b):
        for name, value in SLOW_FIELDS.items():
            c.model("Spinner", control_label(name)).value = value
        for title, value in SLOW_SLIDERS.items():
            _release(c, c.model("Slider", title), value)
        c.session.force_roundtrip()
    # a: a single run of minutes (stopped by its 20 s budget at the latest); b: a study of slow points
    _by_class(b, "study-n1").value = max(2, points // 10)
    _by_class(b, "study-n2").value = 10
    _by_class(b, "study-start1").value = 7.0
    _by_class(b, "study-stop1").value = 8.0
    _by_class(b, "study-start2").value = 60.0
    _by_class(b, "study-stop2").value = 70.0
    b.session.force_roundtrip()
    _event(b, ButtonClick(_button(b, "Run study")))
    b.session.force_roundtrip()
    busy = server.cores_busy(4.0)
    t_close = time.perf_counter()
    a.close()
    b.close()
    samples = []
    idle_at = None
    while time.perf_counter() - t_close < watch_s:
        c0, t0 = server.cpu_s(), time.perf_counter()
        time.sleep(0.5)
        load = (server.cpu_s() - c0) / (time.perf_counter() - t0)
        samples.append((round(t0 - t_close, 2), round(load, 3)))
        if idle_at is None and load < 0.1:
            idle_at = t0 - t_close  # the start of the first half second under 10 % of a core
        elif idle_at is not None and load >= 0.1:
            idle_at = None
        if idle_at is not None and time.perf_counter() - t_close - idle_at > 3.0:
            break
    after = server.cores_busy(3.0)
    return dict(cores_busy_before_close=round(busy, 2), idle_after_s=None if idle_at is None else round(idle_at, 1),
                cores_busy_after=round(after, 3), samples=samples)  # fmt: skip


# --- figures ------------------------------------------------------------------------------------
def percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    if not s:
        return float("nan")
    i = (len(s) - 1) * q
    lo, hi = int(i), min(int(i) + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (i - lo)


def latency_summary(lat: list[float]) -> dict:
    good = [x for x in lat if x == x]
    nan = float("nan")
    return dict(n=len(lat), timeouts=len(lat) - len(good), median_s=statistics.median(good) if good else nan,
                p95_s=percentile(good, 0.95), max_s=max(good) if good else nan)  # fmt: skip


def load_average() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def markdown(out: dict) -> str:
    s, st, x, g = out["sliders"], out["studies"], out["cross_talk"], out["browser_gone"]
    a = out.get("sliders_alone") or {"n": 0}
    times = [round(t["seconds"], 1) for t in st["each"]]
    ok = lambda b: "yes" if b else "**no**"  # noqa: E731
    rows = [
        ("Sessions", f"{out['sessions']} ({out['study_sessions']} running {out['points']}-point studies, "
                     f"{out['sessions'] - out['study_sessions']} moving sliders)"),
        ("Machine", f"{out['cores']} cores; load average (1, 5, 15 min) {out['load_before']} before, "
                    f"{out['load_during']} during, {out['load_after']} after"),
        ("Slider think time", f"{out['think'][0]:g}–{out['think'][1]:g} s between releases"),
        ("Timed phase", f"{out['timed_phase_s']:.0f} s (until the last study finished); the server's processes "
                        f"used {out['server_cores_busy_during']:.2f} cores on average"),
        ("Slider releases timed while the studies ran", f"{s['n']} ({s['timeouts']} without a plot within 60 s)"),
        ("Release → plot, median", f"{s['median_s']:.2f} s (target ≤ 1 s: {ok(s['median_s'] <= 1)})"),
        ("Release → plot, 95th percentile", f"{s['p95_s']:.2f} s (target ≤ 3 s: {ok(s['p95_s'] <= 3)})"),
        ("Release → plot, largest", f"{s['max_s']:.2f} s"),
        *([] if not a["n"] else [
            ("The same sliders alone afterwards",
             f"{a['n']} releases in {out['after_s']:g} s: median {a['median_s']:.2f} s, "
             f"p95 {a['p95_s']:.2f} s; the studies added {s['median_s'] - a['median_s']:+.2f} s to the median")]),
        ("Studies completed",
         f"{st['completed']} of {st['started']} (every one: {ok(st['completed'] == st['started'])})"),
        ("Study completion times", ", ".join(f"{t:g} s" for t in sorted(times)) or "none"),
        ("Cross-talk: slider plots recomputed",
         f"{x['sliders']['checked']} checked, {x['sliders']['mismatched']} differ"),
        ("Cross-talk: study points recomputed",
         f"{x['studies']['checked']} checked, {x['studies']['mismatched']} differ"),
        ("Browser gone: server CPU while the slow work ran", f"{g['cores_busy_before_close']:.2f} cores"),
        ("Browser gone: server CPU idle (< 0.1 core) after", "not within the watch" if g["idle_after_s"] is None
         else f"{g['idle_after_s']:.1f} s (target ≤ 5 s: {ok(g['idle_after_s'] <= 5)})"),
        ("Browser gone: server CPU afterwards (3 s)", f"{g['cores_busy_after']:.3f} cores"),
        ("Run", f"{out['date']}, `{out['command']}`, {out['wall_s']:.0f} s in all"),
    ]  # fmt: skip
    lines = ["| measure | result |", "| --- | --- |", *(f"| {a} | {b} |" for a, b in rows)]
    return "\n".join(lines) + "\n"


PAGE_HEAD = """# A class on one server: load measurement

Figures of `scripts/class_load.py` against the real `panel serve app` on this machine (issue 18,
"a class on one server"). The sessions are websocket clients (`bokeh.client`), each with an inlet
area of its own; slider sessions click a slider and time the release until the output-torque
plot's data arrive, study sessions run a study of inlet pressure × speed. The studies run on the
server's process pool in fair shares (the sessions take turns point by point, a lone study gets
every worker), at a lower CPU priority than the single runs; every study point has a time budget;
a session whose page has gone for 1 s has its run and its study stopped.

Re-run it with `python scripts/class_load.py --markdown docs/class-load.md` (the table below is
its output). The clients share the machine's cores with the server, which a class's own
computers would not: the figures are on the pessimistic side.

"""


def gone_only(args) -> dict:
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    out = dict(load_before=load_average())
    server = Server(args.serve_arg)
    try:
        Client(server.url).close()  # the warm-up
        out["idle_before"] = round(server.cores_busy(2.0), 3)
        out["browser_gone"] = browser_gone(server, 20, 30.0)
    finally:
        server.stop()
    out["load_after"] = load_average()
    print(json.dumps(out, indent=2))
    if args.json:
        write_atomic(args.json, json.dumps(out, indent=2) + "\n")
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 6 sessions, 2 studies of 20 points")
    ap.add_argument("--sessions", type=int, default=30)
    ap.add_argument("--studies", type=int, default=5, help="how many of the sessions run a study")
    ap.add_argument("--points", type=int, default=100, help="points per study (n1 x 10)")
    ap.add_argument("--think", type=float, nargs=2, default=(1.0, 3.0), metavar=("MIN", "MAX"))
    ap.add_argument("--client-procs", type=int, default=5)
    ap.add_argument("--check", type=int, default=8, help="plots recomputed per slider session (0: all)")
    ap.add_argument("--max-seconds", type=float, default=1200.0, help="limit of the study phase")
    ap.add_argument("--after-s", type=float, default=30.0,
                    help="the sliders go on alone this long after the studies (0: not)")  # fmt: skip
    ap.add_argument("--markdown", metavar="FILE", help="write the figures as a MyST page")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    ap.add_argument("--serve-arg", action="append", default=[], help="an extra `panel serve` option")
    ap.add_argument("--gone-only", action="store_true", help="only the browser-gone check")
    args = ap.parse_args(argv)
    if args.gone_only:
        return gone_only(args)
    if args.quick:
        args.sessions, args.studies, args.points, args.client_procs, args.after_s = 6, 2, 20, 2, 10.0
    n1 = max(1, args.points // 10)
    grid = (n1, 10)
    points = n1 * 10
    t_start = time.perf_counter()
    out: dict = dict(after_s=args.after_s, sessions=args.sessions, study_sessions=args.studies, points=points,
                     think=list(args.think),
                     cores=os.cpu_count(), load_before=load_average(),
                     date=time.strftime("%Y-%m-%d %H:%M %Z"),
                     command="python scripts/class_load.py "
                     + " ".join(argv if argv is not None else sys.argv[1:]))  # fmt: skip
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # stopped: still stop the server (finally)
    server = Server(args.serve_arg)
    procs = []
    try:
        Client(server.url).close()  # the first session waits for the server's warm-up
        print(f"server at {server.url}; idle CPU {server.cores_busy(2.0):.3f} cores", flush=True)
        ctx = mp.get_context("spawn")
        go, stop, q = ctx.Event(), ctx.Event(), ctx.Queue()
        kinds = {k: ("study" if k < args.studies else "slider") for k in range(args.sessions)}
        nproc = max(1, min(args.client_procs, args.sessions))
        for r in range(nproc):
            specs = [(k, kinds[k]) for k in range(args.sessions) if k % nproc == r]
            p = ctx.Process(target=client_process, daemon=True,
                            args=(server.url, specs, tuple(args.think), grid, go, stop, q, r,
                                  args.max_seconds))  # fmt: skip
            p.start()
            procs.append(p)
        ready, errors, studies, records, study_data, exited = 0, [], [], [], [], 0

        def take(timeout):
            nonlocal ready, exited
            kind, item = q.get(timeout=timeout)
            if kind == "ready":
                ready += len(item)
            elif kind == "study":
                studies.append(item)
                print(f"study of session {item['session']}: {item['points']}/{item['total']} points in "
                      f"{item['seconds']:.1f} s", flush=True)  # fmt: skip
            elif kind == "sliders":
                records.extend(item)
            elif kind == "study_data":
                study_data.append(item)
            elif kind == "error":
                errors.append(item)
                print("client error:", item, file=sys.stderr, flush=True)
            elif kind == "exit":
                exited += 1

        deadline = time.time() + 600
        while ready < args.sessions and not errors and time.time() < deadline:
            try:
                take(1.0)
            except queue.Empty:
                pass
        if ready < args.sessions:
            raise RuntimeError(f"only {ready} of {args.sessions} sessions opened: {errors}")
        print(f"{ready} sessions open; the timed phase starts", flush=True)
        t_go = time.perf_counter()
        cpu0 = server.cpu_s()
        go.set()
        deadline = time.time() + args.max_seconds
        load_samples = []
        while len(studies) < args.studies and time.time() < deadline and exited < nproc:
            try:
                take(5.0)
            except queue.Empty:
                load_samples.append(load_average())
        if args.studies == 0:
            time.sleep(60)
        out["load_during"] = load_average()
        out["server_cores_busy_during"] = round((server.cpu_s() - cpu0) / (time.perf_counter() - t_go), 2)
        out["timed_phase_s"] = round(time.perf_counter() - t_go, 1)
        studies_over = time.time()
        if args.after_s > 0:  # the same slider sessions without any study: what the studies cost them
            print(f"studies over; the sliders go on alone for {args.after_s:g} s", flush=True)
            time.sleep(args.after_s)
        stop.set()
        deadline = time.time() + 300
        while exited < nproc and time.time() < deadline:
            try:
                take(1.0)
            except queue.Empty:
                pass
        out["sliders"] = latency_summary([r["latency_s"] for r in records if r["at"] < studies_over])
        out["sliders_alone"] = latency_summary([r["latency_s"] for r in records if r["at"] >= studies_over])
        out["studies"] = dict(started=args.studies, completed=sum(s["points"] == s["total"] for s in studies),
                              each=sorted(studies, key=lambda s: s["session"]))  # fmt: skip
        print(f"timed phase {out['timed_phase_s']} s; sliders: {out['sliders']}", flush=True)
        rng = random.Random(1)
        out["cross_talk"] = dict(
            sliders=check_sliders(records, args.check, rng), studies=check_studies(study_data, rng)
        )
        print("cross-talk:", out["cross_talk"], flush=True)
        time.sleep(2.0)
        out["browser_gone"] = browser_gone(server, points, 30.0)
        print("browser gone:", {k: v for k, v in out["browser_gone"].items() if k != "samples"}, flush=True)
        out["client_errors"] = errors
    finally:
        stop_set = locals().get("stop")
        if stop_set is not None:
            stop_set.set()
        for p in procs:
            p.join(10)
            if p.is_alive():
                p.terminate()
        server.stop()
    out["load_after"] = load_average()
    out["wall_s"] = time.perf_counter() - t_start
    table = markdown(out)
    print()
    print(table)
    if args.markdown:
        write_atomic(args.markdown, PAGE_HEAD + table)
    if args.json:
        write_atomic(args.json, json.dumps(out, indent=2, default=float) + "\n")
    return out


if __name__ == "__main__":
    main()
