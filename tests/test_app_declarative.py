"""The dashboard is declared, not written out: widgets from rvmodel's parameter declarations,
plots from tables of series with one overlay helper, the drawing from rvmodel.physics.section."""

from __future__ import annotations

import ast
import sys
from dataclasses import fields
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import rvmodel  # noqa: E402
from app import state as app_state  # noqa: E402
from app.dashboard import Dashboard  # noqa: E402
from rvmodel.parameters import MAIN, Control  # noqa: E402

DESCRIBE = {d["name"]: d for d in rvmodel.Parameters.describe()}


@pytest.fixture(scope="module")
def dash():
    return Dashboard()


# --- widgets from the declarations ------------------------------------------------------------
def test_every_declared_control_has_its_widget(dash):
    """Each field with a Control gets a widget with the declared range, step and unit; no others."""
    declared = rvmodel.Parameters.controls()
    assert declared, "rvmodel declares the dashboard's controls"
    main = {n for n, c in declared.items() if c.group == MAIN}
    assert set(dash.controls.widgets) == main
    assert set(dash.controls.advanced_widgets) == set(declared) - main
    for name, c in declared.items():
        assert isinstance(c, Control)
        d = DESCRIBE[name]
        default = getattr(rvmodel.Parameters(), name)
        if c.group == MAIN:
            w = dash.controls.widgets[name]
            assert w.label == c.label
            if isinstance(default, float):
                assert (w.start, w.end, w.step, w.format) == (*c.soft, c.step, c.format), name
            else:
                assert sorted(w.options.values()) == sorted(d["choices"]), name
            continue
        w = dash.controls.advanced_widgets[name]
        unit, shown = d["unit"], app_state.unit_text(name)  # the label: words from the name, then the unit
        assert w.label == app_state.label(name) and (not shown or w.label.endswith(f", {shown}")), name
        if isinstance(default, bool):
            assert type(w).__name__ == "Checkbox", name
        elif isinstance(default, str):
            assert list(w.options) == list(d["choices"]), name
            assert d["allowed"] in w.description
        else:
            assert w.step == c.step, name
            assert w.placeholder == f"{c.soft[0]:g} … {c.soft[1]:g}", name
            assert f"Unit: {unit}." in w.description and d["allowed"] in w.description, name


def _other_value(prm, value):
    """A value of the state's parameter ``prm`` other than ``value`` (within its offered range)."""
    import param

    if isinstance(prm, param.Boolean):
        return not value
    if isinstance(prm, param.Selector):
        return next(o for o in prm.objects if o != value)
    lo, hi = prm.bounds if prm.bounds is not None else prm.softbounds
    return lo if value != lo else hi


def test_widgets_and_state_follow_each_other():
    """Every parameter widget is linked to the state both ways (Panel's from_param links):
    the state moves the widget, and the widget, committed, moves the state."""
    from app.dashboard import Controls

    def refuse(p):  # no model run is needed here: a refused run leaves the links alone
        raise ValueError("not run in this test")

    state = app_state.DashboardState(simulate=refuse)
    c = Controls(state)
    for name, w in {**c.widgets, **c.advanced_widgets}.items():
        default = getattr(app_state.DEFAULTS, name)
        other = _other_value(state.param[name], default)
        setattr(state, name, other)
        assert w.value == other, name
        w.value = default  # from Python this also sets value_throttled: a committed value
        assert getattr(state, name) == default, name


def test_state_parameters_follow_the_declarations():
    """The state holds exactly the declared fields: main ranges as bounds, advanced ones as soft bounds."""
    declared = rvmodel.Parameters.controls()
    assert set(app_state.MODEL_FIELDS) == set(declared)
    cls = app_state.DashboardState
    for name, c in declared.items():
        prm = cls.param[name]
        if c.soft is not None:
            bounds = prm.bounds if c.group == MAIN else prm.softbounds
            assert tuple(bounds) == c.soft, name
            assert prm.step == c.step, name
    # a Control on a field the page cannot show would be a declaration without a widget
    assert all(f.metadata["control"] is None or f.name in declared for f in fields(rvmodel.Parameters))


def test_app_declares_no_parameter_itself():
    """No field name of Parameters is given a param declaration, range or step in app/ by hand."""
    names = {f.name for f in fields(rvmodel.Parameters)}
    for path in (ROOT / "app").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", "") in ("Number", "Selector", "Boolean"):
                owner = getattr(node.func.value, "id", "")
                parent_assign = [
                    n
                    for n in ast.walk(tree)
                    if isinstance(n, ast.Assign) and node in ast.walk(n.value) and len(n.targets) == 1
                ]
                targets = {getattr(a.targets[0], "id", None) for a in parent_assign}
                assert owner != "param" or not (targets & names), (path.name, targets & names)
    text = (ROOT / "app" / "state.py").read_text()
    assert "softbounds=(" not in text and "AdvancedField" not in text


# --- plots from tables of series, one overlay helper ------------------------------------------
def _crank_plots(dash):
    from app.views import CrankPlot

    plots = [v for v in dash.plots.values() if isinstance(v, CrankPlot)]
    assert len(plots) == 5  # torque, components, speed, pressure, contact force
    return plots


def test_every_crank_plot_draws_its_table_and_overlays_through_the_helper(dash):
    from app.views import Overlays

    dash.state.load_trace((ROOT / "measured" / "example_trace.csv").read_bytes(), "example_trace.csv")
    dash.state.pin()
    for view in _crank_plots(dash):
        assert isinstance(view.overlays, Overlays), type(view).__name__
        main = [r for r in view.figure.renderers if r.data_source is view.source]
        assert [r.glyph.y for r in main] == [s.column for s in view.SERIES]
        assert list(view.source.data) == ["crank_angle_deg", *(s.column for s in view.SERIES)]
        pinned = [s for s in view.SERIES if s.pinned]
        if pinned:  # a pinned line per series marked pinned, from the helper's source
            assert view.pinned_source is view.overlays.pinned_source
            lines = [r for r in view.figure.renderers if r.data_source is view.pinned_source]
            assert [r.glyph.y for r in lines] == [s.column for s in pinned]
            assert len(view.pinned_source.data["crank_angle_deg"]) == 361
        else:
            assert view.overlays.pinned_source is None and not hasattr(view, "pinned_source")
        if view.TRACE is not None:
            assert view.trace_source is view.overlays.trace_source
            assert len(view.trace_source.data[view.TRACE.column]) > 0
    dash.state.unpin()
    dash.state.clear_trace()


def test_no_plot_writes_its_own_overlay():
    """Only Overlays watches the pinned run and the trace: no plot repeats it (the summary table may)."""
    import inspect

    from app import views

    for name, cls in inspect.getmembers(views, inspect.isclass):
        if cls.__module__ != views.__name__ or not issubclass(cls, views.PlotView):
            continue
        src = inspect.getsource(cls)
        for needle in ('"pinned"', '"trace"', "_update_pinned", "_update_trace", "drawn_trace("):
            assert needle not in src, (name, needle)


def test_only_changed_columns_are_sent(dash):
    """A new run re-sends the changed columns only (not the crank angles, not the Table-3 lines)."""
    from bokeh.document import Document
    from bokeh.document.events import ColumnDataChangedEvent

    doc = Document()
    for view in _crank_plots(dash):
        doc.add_root(view.figure)
    doc.add_root(dash.pv.figure)
    doc.add_root(dash.section.figure)
    events = []
    doc.on_change(lambda e: events.append(e))
    dash.controls.widgets["inlet_pressure_bar_g"].value = 3.1
    sent = {e.model.name: set(e.cols or ()) for e in events if isinstance(e, ColumnDataChangedEvent)}
    assert sent["torque"] == {"output_torque_Nm"}
    assert "crank_angle_deg" not in sent["speed"] and "pocket_angle_deg" not in sent["pv"]
    assert "chamber" not in sent["pv"]
    # 3.1 bar(g) was not measured: the Table-3 lines are taken away (issue 17, honest data)
    assert not any(len(v) for v in dash.torque.ref_source.data.values())
    assert "section_parts" not in sent and "section_points" not in sent  # same angle, same geometry
    assert "pressure_bar" in sent["section_chambers"] and sent["section_chambers"] <= {"pressure_bar", "volume_cm3"}
    for name in ("torque_pinned", "torque_trace", "speed_trace"):
        assert name not in sent
    for view in _crank_plots(dash):
        doc.remove_root(view.figure)
    doc.remove_root(dash.pv.figure)
    doc.remove_root(dash.section.figure)
    dash.controls.widgets["inlet_pressure_bar_g"].value = 3.0


# --- the drawing from rvmodel.physics.section ----------------------------------------------------------
def test_drawing_equals_rvmodel_section(dash):
    import numpy as np

    from rvmodel.physics.section import section_of

    for angle in (0, 37, 90, 200, 359):
        dash.player.value = angle
        s = section_of(dash.state.result.params, angle)
        d = dash.section.chamber_source.data
        for got, want in zip(
            d["xs"] + d["ys"], [s.suction[0], s.discharge[0], s.suction[1], s.discharge[1]], strict=True
        ):
            assert np.allclose(got, np.asarray(want) * 1e3)
        parts = dash.section.parts_source.data
        for got, want in zip(parts["xs"], [s.slot[0], s.rotor[0], s.vane[0]], strict=True):
            assert np.allclose(got, np.asarray(want) * 1e3)
        body = dash.section.body_source.data
        assert body["inner"] == [s.bore_radius * 1e3] and body["outer"] == [s.outer_radius * 1e3]
    dash.player.value = 90


GEOMETRY_FIELDS = ("rotor_radius_mm", "cylinder_radius_mm", "vane_length_mm", "vane_thickness_mm", "slot_clearance_mm")
TRIG = {"sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "asin", "acos", "atan", "atan2", "sqrt", "hypot"}


def test_app_holds_no_geometry_formulas():
    """app/ computes no geometry: no trigonometry or roots, no arithmetic on the machine's dimensions."""
    for path in (ROOT / "app").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in TRIG | {"pi"}:
                raise AssertionError(f"{path.name}:{node.lineno}: {node.attr}")
            if isinstance(node, ast.BinOp):
                attrs = {n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute)}
                assert not attrs & set(GEOMETRY_FIELDS), f"{path.name}:{node.lineno}: {attrs & set(GEOMETRY_FIELDS)}"


# --- the busy indicator waits ----------------------------------------------------------------
def test_busy_indicator_shows_only_for_a_run_still_going(dash):
    """Served, "computing…" shows only for a run still going after BUSY_DELAY_S; a quick run
    changes nothing in the sidebar. Without a server (tests, scripts) it follows at once."""
    from panel.io.state import set_curdoc

    from app.dashboard import BUSY_DELAY_S

    class Doc:
        session_context = object()

        def __init__(self):
            self.timeouts = []

        def add_timeout_callback(self, cb, ms):
            self.timeouts.append((cb, ms))

    c = dash.controls
    doc = Doc()
    with set_curdoc(doc):
        dash.state.computing = True
        assert not c.spinner.visible and c.status.object == ""
        assert [ms for _, ms in doc.timeouts] == [int(BUSY_DELAY_S * 1000)]
        dash.state.computing = False  # a quick run: done before the delay
        doc.timeouts.pop()[0]()
        assert not c.spinner.visible and c.status.object == ""
        dash.state.computing = True  # a slow one: still going when the delay is over
        doc.timeouts.pop()[0]()
        assert c.spinner.visible and c.status.object == "computing…"
        dash.state.computing = False
        assert not c.spinner.visible and c.status.object == ""
    dash.state.computing = True  # not served: at once
    assert c.spinner.visible
    dash.state.computing = False
    assert not c.spinner.visible
