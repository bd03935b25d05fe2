"""Load benchmark of the dashboard: the real `panel serve app` driven by websocket clients.

    python scripts/load_bench.py             # the full run (about 5-8 minutes on 2 cores)
    python scripts/load_bench.py --quick     # a smoke run (tests/test_load_smoke.py, ~25 s)

The clients are ``bokeh.client`` sessions (the same websocket protocol as a browser, without a
browser's rendering, so they do not eat the server's cores), one thread each. A client
changes a committed control (the advanced field ``inlet_area_mm2``, which commits on every
change, as a slider does on release) to a value no one has run before, and times the change
until the output-torque source in its document holds new data: the release→update time
of a browser, without the browser's repaint.

Measured, each with 1, 4 and 8 concurrent clients: median and worst release→update time;
the same while two more sessions keep running a case over the run budget (clearance
0.2 mm, both inertias 1e-9 kg m², 60 rpm, 8 bar(g): minutes per run without a budget);
then the server's resident memory over 500 parameter sets and over 100 sessions opened
and closed, and its CPU use after the slow sessions have gone (their runs must stop).
The server runs with ``--check-unused-sessions 1000 --unused-session-lifetime 1000`` so
that closed sessions are cleaned up within seconds (Bokeh's defaults take ~15-30 s).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from rvmodel.io.safe_write import write_atomic  # the one safe-write path (symlinks, FIFOs, modes kept)

ROOT = Path(__file__).resolve().parents[1]
SLOW_FIELDS = {"rotor_inertia_kgm2": 1e-9, "cylinder_inertia_kgm2": 1e-9}
SLOW_SLIDERS = {"Slot clearance, mm": 0.2, "Speed, rev/min": 60.0, "Inlet pressure, bar (gauge)": 8.0}
_values = itertools.count(1)
_lock = threading.Lock()


def fresh_area() -> float:
    """An inlet area (mm²) no run has used: a new parameter set each time (no cache hit)."""
    with _lock:
        return 12.0 + 1e-4 * next(_values)


# --- the server ---------------------------------------------------------------------------
class Server:
    def __init__(self, budget_s: float):
        panel = Path(sys.executable).with_name("panel")
        cmd = [str(panel) if panel.exists() else sys.executable, *([] if panel.exists() else ["-m", "panel"])]
        cmd += ["serve", "app", "--port", "0", "--address", "127.0.0.1",
                "--websocket-max-message-size", "67108864",
                "--check-unused-sessions", "1000", "--unused-session-lifetime", "1000",
                *os.environ.get("LB_EXTRA", "").split()]  # fmt: skip
        self.log_path = Path(os.environ.get("TMPDIR", "/tmp")) / f"load_bench_{os.getpid()}.log"
        self.log = open(self.log_path, "w")
        env = dict(os.environ, RVMODEL_RUN_BUDGET_S=str(budget_s))
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True, env=env)  # fmt: skip
        deadline = time.time() + 90
        self.url = None
        while self.url is None:
            if time.time() > deadline or self.proc.poll() is not None:
                raise RuntimeError("panel serve did not start:\n" + self.log_path.read_text())
            m = re.search(r"Bokeh app running at: (http://127\.0\.0\.1:\d+/app)", self.log_path.read_text())
            self.url = m.group(1) if m else None
            time.sleep(0.1)

    def rss_mb(self) -> float:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return float("nan")

    def cpu_s(self) -> float:
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def stop(self):
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.log.close()


# --- a client -------------------------------------------------------------------------------
class Client:
    """One session over the websocket (bokeh.client), used from one thread at a time."""

    def __init__(self, url: str):
        import panel.models  # noqa: F401  (registers Panel's Bokeh models, which the document uses)
        from bokeh.client import pull_session
        from tornado.ioloop import IOLoop

        self.session = pull_session(url=url, io_loop=IOLoop())
        self.doc = self.session.document
        self._watch_results()
        self._document_ready()
        self._open_card_and_tab()

    def _document_ready(self):
        """Send the "document_ready" event a browser sends once the page is rendered (Panel
        holds the session's changes until then), the way BokehJS sends UI events."""
        from bokeh.document.events import MessageSentEvent
        from bokeh.events import DocumentReady

        self.doc.callbacks.trigger_on_change(MessageSentEvent(self.doc, "bokeh_event", DocumentReady()))

    def _open_card_and_tab(self, timeout: float = 60.0):
        """Open the Advanced card and the Studies tab once, as a visitor does before using their
        controls: the dashboard sends those controls only then (app.dashboard.fill_when_first_shown).
        Back on the single-run tab afterwards."""

        def first(type_name):
            return next(m for m in self.doc.models if type(m).__name__ == type_name)

        def has(type_name):
            return any(type(m).__name__ == type_name for m in self.doc.models)

        tabs, card = first("Tabs"), first("Card")
        card.collapsed = False
        tabs.active = 1

        def filled():
            return len(card.children) > 1 and has("MultiChoice")  # (a card's first child is its header)

        self.run_until(filled, timeout)
        if not filled():
            raise RuntimeError("the Advanced card or the Studies tab did not fill")
        tabs.active = 0

    def model(self, type_name: str, title_start: str):
        for m in self.doc.models:
            if type(m).__name__ == type_name and str(getattr(m, "title", "") or "").startswith(title_start):
                return m
        raise LookupError(f"{type_name} {title_start!r}")

    def _watch_results(self):
        """Record each time the output-torque source receives new data (a result applied).

        (The "computing…" status line shows only for runs longer than 0.25 s, so it is no
        signal for quick ones.)
        """
        self.result_events: list[float] = []
        torque = self.doc.get_model_by_name("torque")
        torque.on_change("data", lambda attr, old, new: self.result_events.append(time.perf_counter()))

    def set_and_wait(self, model, value, timeout=60.0) -> float:
        """Set a control; seconds until the page shows the new result (nan on timeout).

        The server applies a result to every plot's source in one tick (one message); the
        output-torque source is the first in it.
        """
        n0 = len(self.result_events)
        t0 = time.perf_counter()
        model.value = value

        def shown() -> bool:
            return len(self.result_events) > n0

        self.run_until(shown, timeout)
        return self.result_events[n0] - t0 if shown() else float("nan")

    def run_until(self, predicate, timeout: float) -> None:
        """Process the server's messages until ``predicate()`` (bokeh.client's own loop).

        A public round trip (``force_roundtrip``) would drop the document patches that
        arrive while it waits for its reply, so this runs the connection's loop itself
        (a private method of bokeh.client), with a timer that stops it after ``timeout``.
        """
        conn = self.session._connection
        handle = conn.io_loop.call_later(timeout, conn.io_loop.stop)
        try:
            conn._loop_until(predicate)
        finally:
            conn.io_loop.remove_timeout(handle)

    def close(self):
        self.session.close()


def _spinner(client, name):
    """The Advanced spinner of the parameter ``name``, found by its label (words and unit)."""
    return client.model("Spinner", control_label(name))


def control_label(name: str) -> str:
    """The dashboard's label of a parameter's control, from the app's own declarations."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from app.state import label

    return label(name)


def run_clients(url: str, n: int, updates: int) -> list[float]:
    """n concurrent clients, each making ``updates`` committed changes; all latencies (s)."""
    clients = [Client(url) for _ in range(n)]
    latencies: list[float] = []
    barrier = threading.Barrier(n)

    def work(c):
        area = _spinner(c, "inlet_area_mm2")
        barrier.wait()
        for _ in range(updates):
            dt = c.set_and_wait(area, fresh_area())
            with _lock:
                latencies.append(dt)
            time.sleep(0.2)  # a user's pace: a change every few tenths of a second

    threads = [threading.Thread(target=work, args=(c,)) for c in clients]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for c in clients:
        c.close()
    return latencies


class SlowSessions:
    """Sessions that keep a case over the run budget running until stopped."""

    def __init__(self, url: str, n: int = 2):
        self.clients = [Client(url) for _ in range(n)]
        self.stop_flag = threading.Event()
        self.threads = [threading.Thread(target=self._work, args=(c,)) for c in self.clients]
        for t in self.threads:
            t.start()
        time.sleep(3.0)  # let the slow runs start

    def _work(self, c: Client):
        area = _spinner(c, "inlet_area_mm2")
        for _ in range(3):  # fast runs first: then the sliders apply while being moved (state.fast)
            c.set_and_wait(area, fresh_area())
        for name, value in SLOW_FIELDS.items():
            _spinner(c, name).value = value
        for title, value in SLOW_SLIDERS.items():
            c.model("Slider", title).value = value
        k = 0
        while not self.stop_flag.wait(0.5):
            c.session.force_roundtrip()  # sends the changes (the server's patches are not needed here)
            k += 1
            if k % 40 == 0:  # every ~20 s (the budget): a new over-budget case
                c.model("Slider", "Inlet pressure, bar (gauge)").value = 7.9 if k % 80 else 8.0

    def close(self):
        self.stop_flag.set()
        for t in self.threads:
            t.join()
        for c in self.clients:
            c.close()


def summary(lat: list[float]) -> dict:
    ok = [x for x in lat if x == x]
    return dict(
        n=len(lat),
        timeouts=len(lat) - len(ok),
        median_ms=round(1e3 * statistics.median(ok), 1) if ok else None,
        worst_ms=round(1e3 * max(ok), 1) if ok else None,
    )


def load_average() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 2 clients, 3 updates, no memory runs")
    ap.add_argument("--budget", type=float, default=20.0, help="run budget of the server, s (default 20)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    counts, updates = ((2,), 3) if args.quick else ((1, 4, 8), 10)
    out: dict = {"load_average_before": load_average(), "cores": os.cpu_count()}
    server = Server(args.budget)
    try:
        Client(server.url).close()  # the first session waits for the warm-up compilation
        for n in counts:
            out[f"{n}_clients"] = summary(run_clients(server.url, n, updates))
            print(n, "clients:", out[f"{n}_clients"], flush=True)
        slow = SlowSessions(server.url, 1 if args.quick else 2)
        cpu0, t0 = server.cpu_s(), time.time()
        for n in counts:
            out[f"{n}_clients_with_slow"] = summary(run_clients(server.url, n, updates))
            print(n, "clients, with slow sessions:", out[f"{n}_clients_with_slow"], flush=True)
        out["server_cpu_with_slow_sessions"] = round((server.cpu_s() - cpu0) / (time.time() - t0), 2)
        print("server CPU (cores busy) while the slow sessions ran:", out["server_cpu_with_slow_sessions"])
        slow.close()
        # closed sessions are cleaned up (a 1 s check) and their runs cancelled; then the CPU is
        # measured (a smoke run only checks that it is measured: shorter waits)
        settle_s, measure_s = (2.0, 1.0) if args.quick else (4.0, 3.0)
        time.sleep(settle_s)
        cpu0, t0 = server.cpu_s(), time.time()
        time.sleep(measure_s)
        out["server_cpu_after_slow_sessions_closed"] = round((server.cpu_s() - cpu0) / (time.time() - t0), 3)
        print("server CPU (cores busy) after the slow sessions closed:", out["server_cpu_after_slow_sessions_closed"])
        if not args.quick:
            c = Client(server.url)
            area = _spinner(c, "inlet_area_mm2")
            rss = [server.rss_mb()]
            for i in range(500):
                c.set_and_wait(area, fresh_area())
                if (i + 1) % 100 == 0:
                    rss.append(server.rss_mb())
            c.close()
            out["rss_mb_over_500_parameter_sets"] = [round(x, 1) for x in rss]
            print("RSS over 500 parameter sets (MB, every 100):", out["rss_mb_over_500_parameter_sets"])
            rss = [server.rss_mb()]
            for i in range(100):
                Client(server.url).close()
                if (i + 1) % 25 == 0:
                    time.sleep(3.0)
                    rss.append(server.rss_mb())
            out["rss_mb_over_100_sessions"] = [round(x, 1) for x in rss]
            print("RSS over 100 opened and closed sessions (MB, every 25):", out["rss_mb_over_100_sessions"])
    finally:
        server.stop()
    out["load_average_after"] = load_average()
    print(json.dumps(out, indent=2))
    if args.json:
        write_atomic(args.json, json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
