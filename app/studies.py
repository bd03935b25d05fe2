"""The "Studies" view: a sweep over one or two parameters, run in the background.

One or two parameters with their ranges (n points each, at most :data:`MAX_POINTS` in all per
request) and one or more outputs (summary scalars of :func:`rvmodel.simulate`); every other
parameter is the single-run view's. The sweep is :func:`rvmodel.sweep`, the same engine as
``rvmodel sweep``: on the Dask cluster named by ``RVMODEL_DASK_SCHEDULER`` when it is set,
otherwise on a process pool shared by the server's sessions in fair shares
(:mod:`app.fairshare`: the sessions' studies take turns point by point; its workers run at
a lower priority, so that the single-run views of other sessions stay quick). Every point
has a time budget (:data:`POINT_BUDGET_S`); a point over it is a failed point with that
message. Progress shows as the points finish; *Cancel* drops the points not yet started
and stops the running ones, and so does the browser going away (:func:`app.compute.watch_connection`).
One parameter: lines; two: a heat map per output. A click on a point opens that operating
point in the single-run view. The table downloads as CSV (the format of ``rvmodel sweep --out``).

A request the view cannot run (a number of points that is empty, below 1 or over
:data:`MAX_POINTS`, an empty end of a range) is named in the page as soon as it is typed,
and *Run study* then refuses it with that message (it never runs the previous values).

:class:`StudyState` holds the choices and the results (no Panel import, testable without a
server); :class:`StudiesView` draws it.
"""

from __future__ import annotations

import html
import io
import logging
import math
import os
import threading
import time
from collections.abc import Callable

import numpy as np
import pandas as pd
import param

import rvmodel
from rvmodel.studies import sweeps

from .fairshare import FairPool

log = logging.getLogger(__name__)

#: Most points of one study request (n1 x n2): a request is bounded, whoever sends it.
MAX_POINTS = 400
#: Time budget of one study point, s (``$RVMODEL_STUDY_POINT_BUDGET_S``; default: the single run's).
POINT_BUDGET_S = float(os.environ.get("RVMODEL_STUDY_POINT_BUDGET_S", "0") or 0) or None
#: Worker processes of the shared study pool (``$RVMODEL_STUDY_WORKERS``; default: the cores).
STUDY_WORKERS = int(os.environ.get("RVMODEL_STUDY_WORKERS", "0") or 0) or (os.cpu_count() or 1)
#: Environment variable naming a Dask scheduler ("tcp://HOST:PORT") for the studies.
DASK_ENV = "RVMODEL_DASK_SCHEDULER"
NONE = "(none)"
#: A study's page shows its first PROGRESS_FIRST points as they come, then is updated at most
#: every PROGRESS_INTERVAL_S (s) while it runs, and at the end (an update costs the server's
#: event loop ~5-10 ms: a class's studies at every point took it from the slider sessions).
PROGRESS_FIRST = 3
PROGRESS_INTERVAL_S = 1.0
#: Heat maps of at most this many cells have their values written on the cells.
MAX_LABELLED_CELLS = 64

#: The outputs offered: summary key, label, unit.
OUTPUTS = (
    ("peak_output_torque_Nm", "Peak output torque", "N·m"),
    ("min_output_torque_Nm", "Minimum output torque", "N·m"),
    ("mean_output_torque_Nm", "Mean output torque", "N·m"),
    ("shaft_power_W", "Shaft power", "W"),
    ("mass_flow_g_s", "Mass flow", "g/s"),
    ("isentropic_efficiency", "Isentropic efficiency", "-"),
    ("indicated_work_J", "Indicated work", "J"),
    ("leakage_per_rev_g", "Leakage per revolution", "g"),
    ("max_rotor_speed_rpm", "Largest rotor speed", "rpm"),
    ("knocks_per_rev", "Knocks per revolution", "-"),
    ("max_contact_force_N", "Largest contact force", "N"),
)
OUTPUT_LABELS = {k: f"{label}, {unit}" if unit != "-" else label for k, label, unit in OUTPUTS}


def study_fields(state_cls) -> list[str]:
    """The numeric parameters the single-run view holds (what a click can open)."""
    from .state import MODEL_FIELDS

    return [n for n in MODEL_FIELDS if isinstance(state_cls.param[n], param.Number)]


# --- the engine, shared by the sessions of this server process ---------------------------
_ENGINE_LOCK = threading.Lock()
_FAIR: FairPool | None = None  # module level on purpose: one pool per server, holds no session object
_CLIENTS: dict[str, object] = {}


def fair_pool() -> FairPool:
    """The server's study pool, shared fairly by the sessions (made on first use)."""
    global _FAIR
    with _ENGINE_LOCK:
        if _FAIR is None:
            _FAIR = FairPool(STUDY_WORKERS, lambda flags: sweeps.process_pool(STUDY_WORKERS, 10, flags))
        return _FAIR


def engine() -> dict:
    """Keyword arguments for :func:`rvmodel.sweep`: a Dask client, or a session's share of the pool."""
    address = os.environ.get(DASK_ENV, "").strip()
    if address:
        with _ENGINE_LOCK:
            client = _CLIENTS.get(address)
            if client is None or client.status not in ("running", "connecting"):
                from distributed import Client

                client = _CLIENTS[address] = Client(address, timeout="10s")
            return {"client": client}
    return {"executor": fair_pool().session()}


def point_budget_s() -> float:
    """The time budget of one study point, s."""
    from .compute import RUN_BUDGET_S

    return POINT_BUDGET_S or RUN_BUDGET_S


def engine_name() -> str:
    address = os.environ.get(DASK_ENV, "").strip()
    if address:
        return f"the Dask cluster at {address}"
    return f"{STUDY_WORKERS} local worker processes shared by the sessions in turn"


# --- state ---------------------------------------------------------------------------------
class StudyState(param.Parameterized):
    """The choices and the results of one session's study (no Panel objects).

    ``dispatch(fn)`` runs ``fn`` where the session's objects may be changed (the served app
    passes the document's next-tick callback); by default at once, on the sweep's thread.
    """

    param1 = param.Selector(default="inlet_pressure_bar_g", objects=["inlet_pressure_bar_g"], label="Parameter 1")
    # no bounds on the request's numbers: a value out of range (or a cleared field) must
    # reach the state, to be named in the page and refused, not dropped by param
    start1 = param.Number(1.0, allow_None=True, label="from")
    stop1 = param.Number(5.0, allow_None=True, label="to")
    n1 = param.Integer(5, allow_None=True, label="points")
    param2 = param.Selector(default="speed_rpm", objects=[NONE, "speed_rpm"], label="Parameter 2")
    start2 = param.Number(120.0, allow_None=True, label="from")
    stop2 = param.Number(600.0, allow_None=True, label="to")
    n2 = param.Integer(5, allow_None=True, label="points")
    outputs = param.ListSelector(
        default=["peak_output_torque_Nm", "mean_output_torque_Nm"], objects=[k for k, *_ in OUTPUTS], label="Outputs"
    )

    running = param.Boolean(False)
    total = param.Integer(0)
    done = param.Integer(0)
    failed = param.Integer(0)
    message = param.String("")
    problem = param.String("", doc="What is wrong with the request as it stands ('' if it can run).")
    first_error = param.String("")
    rows = param.Parameter(None, doc="{point: row} finished so far (a new dict at each update).")
    table = param.Parameter(None, doc="The sweep's DataFrame when it has finished or been cancelled.")
    grid = param.Parameter(None, doc="The grid of the running or last study {field: values}.")

    def __init__(self, fields: list[str], dispatch: Callable | None = None, run_engine: Callable = engine, **params):
        choices = {k: params.pop(k) for k in ("param1", "param2") if k in params}
        super().__init__(**params)
        self.param.param1.objects = list(fields)
        self.param.param2.objects = [NONE, *fields]
        self.param.update(choices)
        self.bounds: dict[str, tuple] = {}
        self.dispatch = dispatch or (lambda fn: fn())
        self._engine = run_engine
        self._cancel: threading.Event | None = None
        self._executor = None  # the running study's share of the pool (to stop its points)
        self.thread: threading.Thread | None = None
        self.base: rvmodel.Parameters | None = None
        self.param.watch(self._check, ["param1", "param2", "start1", "stop1", "n1", "start2", "stop2", "n2", "outputs"])

    # --- the request ---------------------------------------------------------------------
    def axes(self) -> dict[str, np.ndarray]:
        """{field: values} of the request; ValueError (shown in the page) if it is not allowed."""
        axes = {self.param1: (self.start1, self.stop1, self.n1)}
        if self.param2 != NONE:
            if self.param2 == self.param1:
                raise ValueError("choose two different parameters (or none as the second)")
            axes[self.param2] = (self.start2, self.stop2, self.n2)
        for which, (_, _, k) in enumerate(axes.values(), 1):
            if k is None:
                raise ValueError(f"give the number of points of parameter {which} (1 to {MAX_POINTS})")
            if not 1 <= k <= MAX_POINTS:
                raise ValueError(f"{k} points of parameter {which}: give 1 to {MAX_POINTS}")
        n = math.prod(a[2] for a in axes.values())
        if n > MAX_POINTS:
            raise ValueError(f"{n} points requested; a study runs at most {MAX_POINTS} (n1 × n2)")
        out = {}
        for name, (lo, hi, k) in axes.items():
            if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"{name}: give both ends of the range")
            b = self.bounds.get(name)
            if b is not None and not (b[0] <= min(lo, hi) and max(lo, hi) <= b[1]):
                raise ValueError(f"{name}: the single-run view takes {b[0]:g} to {b[1]:g}")
            out[name] = np.linspace(lo, hi, k) if k > 1 else np.array([float(lo)])
        if not self.outputs:
            raise ValueError("choose at least one output")
        return out

    def _check(self, *events) -> None:
        """Name what is wrong with the request as soon as it is typed (``problem``)."""
        try:
            self.axes()
        except ValueError as exc:
            problem = str(exc)
        else:
            problem = ""
        stale = self.message.startswith("Not started") and not self.running  # said of the request before
        self.param.update(problem=problem, **({"message": ""} if stale else {}))

    def start(self, base: rvmodel.Parameters) -> bool:
        """Start the sweep over ``base`` in the background; False (and a message) if refused."""
        if self.running:
            return False
        try:
            axes = self.axes()
        except ValueError as exc:
            self.param.update(problem=str(exc), message=f"Not started: {exc}")
            return False
        total = math.prod(len(v) for v in axes.values())
        self.base = base
        self._cancel = threading.Event()
        kwargs = self._engine()
        self._executor = kwargs.get("executor")
        self.param.update(
            running=True, total=total, done=0, failed=0, rows={}, table=None, grid=axes, first_error="",
            message=f"Running {total} points on {engine_name()}…",
        )  # fmt: skip
        self.thread = threading.Thread(target=self._run, args=(axes, base, self._cancel, kwargs), daemon=True,
                                       name="rvmodel-study")  # fmt: skip
        self.thread.start()
        return True

    def cancel(self, why: str = "") -> None:
        """Stop the study: drop the points not started, stop the running ones (any thread)."""
        if self._cancel is not None and not self._cancel.is_set():
            self._cancel.set()
            stop = getattr(self._executor, "stop", None)
            if stop is not None:
                stop()  # the running points stop within an integrator step
            if self.running:
                self.dispatch(lambda: setattr(self, "message", why or "Cancelling: the running points are stopped…"))

    # --- on the sweep's thread -----------------------------------------------------------------
    def _run(self, axes, base, cancel, kwargs):
        last = [0.0]

        def progress(p: sweeps.SweepProgress):
            now = time.monotonic()
            if p.done > PROGRESS_FIRST and now - last[0] < PROGRESS_INTERVAL_S:
                return  # the next one (or the end) shows it: a class's studies must not flood the event loop
            last[0] = now
            rows = dict(p.rows)
            done, failed = p.done, p.failed
            err = next((r["error"] for _, r in p.rows if r["status"] == sweeps.STATUS_ERROR), "")
            self.dispatch(lambda: self.param.update(rows=rows, done=done, failed=failed, first_error=err))

        try:
            table = rvmodel.sweep(axes, base, batch_size=1, on_progress=progress, cancel=cancel,
                                  point_timeout_s=point_budget_s(), **kwargs)  # fmt: skip
        except Exception as exc:  # the engine itself failed (a lost cluster, ...): say so, keep serving
            log.exception("study failed")
            msg = f"The study failed: {type(exc).__name__}: {exc}"
            self.dispatch(lambda: self.param.update(running=False, message=msg))
            return
        ok = int((table["status"] == sweeps.STATUS_OK).sum())
        failed = int((table["status"] == sweeps.STATUS_ERROR).sum())
        if table.attrs.get("cancelled"):
            msg = f"Cancelled: {ok + failed} of {len(table)} points run ({failed} failed)."
        else:
            msg = f"Done: {len(table)} points, {failed} failed."

        def finish():
            rows = {int(r["point"]): r for r in table.to_dict(orient="records") if r["status"] != "cancelled"}
            self.param.update(table=table, rows=rows, done=ok + failed, failed=failed, running=False, message=msg)

        self.dispatch(finish)

    # --- reading the results -------------------------------------------------------------------
    def frame(self) -> pd.DataFrame:
        """The points of the grid so far: point, x[, y], status and every output (NaN until run)."""
        if self.grid is None:
            return pd.DataFrame()
        names = list(self.grid)
        _, points = sweeps.grid_points(self.grid)
        rows = self.rows or {}
        data = {"point": np.arange(len(points))}
        data["x"] = np.array([pt[names[0]] for pt in points], float)
        data["y"] = np.array([pt[names[1]] for pt in points], float) if len(names) > 1 else np.zeros(len(points))
        data["status"] = [rows.get(i, {}).get("status", "pending") for i in range(len(points))]
        for key, *_ in OUTPUTS:
            data[key] = np.array([_number(rows.get(i, {}).get(key)) for i in range(len(points))], float)
        for key, *_ in OUTPUTS:  # the values written on the heat-map cells
            data[f"{key}_text"] = ["" if math.isnan(v) else f"{v:.3g}" for v in data[key]]
        return pd.DataFrame(data)

    def point(self, index: int) -> dict:
        """{field: value} of the grid point ``index`` (what a click opens)."""
        names = list(self.grid)
        _, points = sweeps.grid_points(self.grid)
        return {n: float(points[index][n]) for n in names}

    def csv(self) -> str:
        if self.table is None:
            return ""
        return "# rvmodel dashboard: study\n" + sweeps.to_csv_text(self.table)


def _number(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


# --- view ----------------------------------------------------------------------------------
def _escaped(text: str) -> str:
    return html.escape(text, quote=True)


def _label(state_cls, name: str) -> str:
    """The single-run view's label of a parameter ("Speed, rev/min", "inlet_area_mm2 (mm^2)")."""
    return state_cls.param[name].label or name


def _columns(frame: pd.DataFrame) -> dict:
    return {c: frame[c].to_numpy() for c in frame.columns}


def _in_doc(doc, fn):
    from panel.io.state import set_curdoc

    with set_curdoc(doc):
        fn()


class StudiesView:
    """Widgets, progress and plots over one :class:`StudyState` (built lazily by the dashboard)."""

    def __init__(self, dashboard_state, on_open: Callable[[dict], None], state: StudyState | None = None):
        import panel as pn

        self.pn = pn
        self.single = dashboard_state
        self.on_open = on_open
        cls = type(dashboard_state)
        fields = study_fields(cls)
        self.state = state or StudyState(fields)
        self.state.bounds = {n: cls.param[n].bounds for n in fields if cls.param[n].bounds is not None}
        s = self.state

        opts1 = {_label(cls, n): n for n in fields}
        self.param1 = pn.widgets.Select.from_param(s.param["param1"], options=opts1, sizing_mode="stretch_width")
        self.param2 = pn.widgets.Select.from_param(
            s.param["param2"], options={"(none: lines)": NONE, **opts1}, sizing_mode="stretch_width"
        )
        self.inputs = {
            n: (pn.widgets.IntInput if n.startswith("n") else pn.widgets.FloatInput).from_param(
                s.param[n], width=95, css_classes=[f"study-{n}"]
            )
            for n in ("start1", "stop1", "n1", "start2", "stop2", "n2")
        }
        self.outputs = pn.widgets.MultiChoice.from_param(
            s.param["outputs"], options={OUTPUT_LABELS[k]: k for k, *_ in OUTPUTS}, sizing_mode="stretch_width"
        )
        self.run_button = pn.widgets.Button(label="Run study", color="primary", width=140)
        self.cancel_button = pn.widgets.Button(label="Cancel", color="warning", width=100, disabled=True)
        self.progress = pn.indicators.Progress(value=0, max=1, sizing_mode="stretch_width", height=14, visible=False,
                                               css_classes=["study-progress"])  # tests find it by this
        self.status = pn.pane.HTML("", sizing_mode="stretch_width", name="study_status")
        self.download = pn.widgets.FileDownload(
            callback=self._csv_file, filename="study.csv", label="CSV: study table", embed=False, color="light",
            disabled=True, width=180,
        )  # fmt: skip
        self.plots = pn.Column(sizing_mode="stretch_width")
        self.source = None
        self._figures: list[tuple] = []  # (figure, output, color mapper or None)
        self.run_button.on_click(lambda e: self.start())
        self.cancel_button.on_click(lambda e: s.cancel())
        s.param.watch(self._on_param, ["param1", "param2"])
        s.param.watch(self._show_progress, ["running", "done", "failed", "total", "message", "first_error", "problem"])
        s.param.watch(self._update_data, ["rows"])
        self._on_param()
        self._show_progress()

    # --- actions -------------------------------------------------------------------------------
    def start(self) -> None:
        try:
            base = self.single.parameters()
        except ValueError as exc:
            self.state.message = f"Not started: the single-run parameters are refused: {exc}"
            return
        if self.state.start(base):
            self._build_plots()

    def _on_param(self, *events) -> None:
        """A newly chosen parameter: offer the single-run range (or ±50 % of its value)."""
        s, cls = self.state, type(self.single)
        for which in (1, 2):
            name = getattr(s, f"param{which}")
            if name == NONE or not any(e.name == f"param{which}" for e in events):
                continue
            prm = cls.param[name]
            lo, hi = prm.bounds or prm.softbounds or (None, None)
            if lo is None or hi is None:
                v = float(getattr(self.single, name))
                lo, hi = (0.5 * v, 1.5 * v) if v else (0.0, 1.0)
            s.param.update({f"start{which}": float(lo), f"stop{which}": float(hi)})
        for n in ("start2", "stop2", "n2"):
            self.inputs[n].disabled = s.param2 == NONE

    # --- progress ------------------------------------------------------------------------------
    def _show_progress(self, *events) -> None:
        s = self.state
        self.run_button.disabled = s.running
        self.cancel_button.disabled = not s.running
        self.download.disabled = s.table is None
        self.progress.visible = s.total > 0
        self.progress.max = max(s.total, 1)
        self.progress.value = min(s.done, s.total)
        parts = []
        if s.total:
            parts.append(f"<b>{s.done} / {s.total}</b> points" + (f", {s.failed} failed" if s.failed else ""))
        if s.message:
            parts.append(_escaped(s.message))
        if s.first_error:
            parts.append(f"<span style='color:#a00'>First failure: {_escaped(s.first_error)}</span>")
        if s.problem and not s.running and s.message != f"Not started: {s.problem}":
            parts.append(f"<span style='color:#a00'>Cannot run this: {_escaped(s.problem)}</span>")
        self.status.object = "<br>".join(parts)

    # --- plots ---------------------------------------------------------------------------------
    def _build_plots(self) -> None:
        from bokeh.models import ColorBar, ColumnDataSource, HoverTool, LinearColorMapper, TapTool
        from bokeh.palettes import Category10_10, Viridis256
        from bokeh.plotting import figure

        pn, s = self.pn, self.state
        frame = s.frame()
        if self.source is None:
            self.source = ColumnDataSource(_columns(frame), name="study")
            self.source.selected.on_change("indices", self._on_select)
        else:
            self.source.selected.indices = []
            self.source.data = _columns(frame)
        names = list(s.grid)
        cls = type(self.single)
        axis = [_label(cls, n) for n in names]
        figs = []
        for k, out in enumerate(s.outputs):
            mapper = None
            title = OUTPUT_LABELS[out]
            tips = [(axis[0], "@x{0.000}")] + ([(axis[1], "@y{0.000}")] if len(names) > 1 else [])
            tips += [(title, f"@{out}{{0.0000}}"), ("status", "@status")]
            if len(names) == 1:
                f = figure(title=title, height=300, sizing_mode="stretch_width", x_axis_label=axis[0],
                           y_axis_label=title, tools="pan,wheel_zoom,reset,save", name=f"study_{out}")  # fmt: skip
                f.line("x", out, source=self.source, color=Category10_10[k % 10], line_width=2)
                r = f.scatter("x", out, source=self.source, size=9, color=Category10_10[k % 10],
                              nonselection_alpha=0.5, selection_color="#d62728")  # fmt: skip
            else:
                xs, ys = s.grid[names[0]], s.grid[names[1]]
                dx = abs(xs[1] - xs[0]) if len(xs) > 1 else max(abs(xs[0]) * 0.1, 0.1)
                dy = abs(ys[1] - ys[0]) if len(ys) > 1 else max(abs(ys[0]) * 0.1, 0.1)
                mapper = LinearColorMapper(palette=Viridis256, nan_color="#e8e8e8")
                f = figure(title=title, height=340, sizing_mode="stretch_width", x_axis_label=axis[0],
                           y_axis_label=axis[1], tools="pan,wheel_zoom,reset,save", name=f"study_{out}",
                           x_range=(min(xs) - dx / 2, max(xs) + dx / 2),
                           y_range=(min(ys) - dy / 2, max(ys) + dy / 2))  # fmt: skip
                r = f.rect("x", "y", width=dx, height=dy, source=self.source, line_color="white",
                           fill_color={"field": out, "transform": mapper}, nonselection_fill_alpha=0.6,
                           selection_line_color="#d62728", selection_line_width=3)  # fmt: skip
                f.add_layout(ColorBar(color_mapper=mapper, width=10, title=title, title_text_font_size="8pt"), "right")
                f.grid.visible = False
                if len(xs) * len(ys) <= MAX_LABELLED_CELLS:
                    f.text("x", "y", text=f"{out}_text", source=self.source, text_align="center",
                           text_baseline="middle", text_font_size="9pt", text_color="#222",
                           background_fill_color="white", background_fill_alpha=0.75, padding=2)  # fmt: skip
            f.add_tools(HoverTool(renderers=[r], tooltips=tips), TapTool(renderers=[r]))
            figs.append((f, out, mapper))
        self._figures = figs
        hint = pn.pane.Markdown(
            "Click a point to open that operating point in the single-run view.",
            styles={"color": "#555", "font-size": "90%"},
        )
        self.plots.objects = [hint, *[pn.pane.Bokeh(f, sizing_mode="stretch_width") for f, *_ in figs]]
        self._update_mappers(frame)

    def _update_data(self, *events) -> None:
        if self.source is None or self.state.grid is None:
            return
        frame = self.state.frame()
        self.source.data = _columns(frame)
        self._update_mappers(frame)

    def _update_mappers(self, frame) -> None:
        for _, out, mapper in self._figures:
            values = frame[out].to_numpy()
            values = values[np.isfinite(values)]
            if mapper is not None and len(values):
                lo, hi = float(values.min()), float(values.max())
                mapper.low, mapper.high = (lo, hi) if hi > lo else (lo - 0.5, hi + 0.5)

    def _on_select(self, attr, old, new) -> None:
        if not new or self.state.grid is None:
            return
        index = int(new[0])
        self.source.selected.indices = []  # so that a second click on the same point opens it again
        if self.state.rows is None or index not in self.state.rows:
            return  # not run (yet): nothing to open
        self.on_open(self.state.point(index))

    def serve(self, doc) -> None:
        """Served session: apply the sweep's progress on the session's event loop."""
        from functools import partial

        state = self.state

        def dispatch(fn):
            try:
                doc.add_next_tick_callback(partial(_in_doc, doc, fn))
            except Exception:  # the session has gone: stop its sweep
                if state._cancel is not None:
                    state._cancel.set()

        state.dispatch = dispatch
        from .compute import watch_connection

        watch_connection(doc, lambda: state.cancel("Cancelled: the page was closed or lost its connection."))

    def _csv_file(self):
        names = "_".join(self.state.grid or ["study"])
        self.download.filename = f"study_{names}.csv"
        return io.StringIO(self.state.csv())

    def panel(self):
        pn = self.pn
        i = self.inputs
        controls = pn.Column(
            pn.pane.Markdown(
                "### Studies\nSweep one or two parameters (every other parameter as in the single run, "
                f"in the sidebar) and plot the outputs. **At most {MAX_POINTS} points per study** (n₁ × n₂); "
                f"it runs in the background on {_escaped(engine_name())}.",
                sizing_mode="stretch_width",
            ),
            self.param1,
            pn.Row(i["start1"], i["stop1"], i["n1"]),
            self.param2,
            pn.Row(i["start2"], i["stop2"], i["n2"]),
            self.outputs,
            pn.Row(self.run_button, self.cancel_button),
            self.progress,
            self.status,
            self.download,
            width=380,
            width_policy="fixed",
            height_policy="fit",  # (not sizing_mode "fixed": Bokeh wants a height for it, W-1005)
        )
        return pn.Row(controls, self.plots, sizing_mode="stretch_width")
