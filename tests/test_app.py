"""The dashboard without a server: build it, move widgets, read the plots' data sources."""

from __future__ import annotations

import io
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `app` is a directory of the repository, not an installed package
    sys.path.insert(0, str(ROOT))

from conftest import FakeDoc  # noqa: E402

import rvmodel  # noqa: E402
from app.compute import SessionRunner, cached_simulate  # noqa: E402
from app.dashboard import Dashboard  # noqa: E402
from app.state import FAST_RUN_S, PRESETS, DashboardState  # noqa: E402

GOOD_TRACE = (ROOT / "measured" / "example_trace.csv").read_bytes()
BAD_TRACE = b"crank_angle_deg,torque_Nm\n0,0.1\n5,abc\n10,0.3\n"


def snapshot(dash: Dashboard) -> dict:
    """Copies of every plot source's data."""
    out = {}
    for view in [dash.torque, dash.components, dash.speeds, dash.pressures, dash.pv, dash.section]:
        for name, src in vars(view).items():
            if name.endswith("source"):
                out[src.name] = {k: np.array(v, dtype=object).copy() for k, v in src.data.items()}
    return out


def same(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        if a[k].keys() != b[k].keys():
            return False
        for c in a[k]:
            x, y = a[k][c], b[k][c]
            if x.shape != y.shape or not all(
                np.array_equal(np.asarray(p, dtype=float), np.asarray(q, dtype=float), equal_nan=True)
                if not isinstance(p, str)
                else p == q
                for p, q in zip(x, y, strict=True)
            ):
                return False
    return True


def read_csv(text: str) -> pd.DataFrame:
    return pd.read_csv(io.StringIO(text), comment="#")


def test_builds_with_named_sources_and_data(dash):
    assert dash.state.error == ""
    n = len(dash.state.result.frame)
    assert n == 361
    for name in ["torque", "components", "speed", "pressure"]:
        src = dash.plots[name].source
        assert src.name == name
        assert len(src.data["crank_angle_deg"]) == n
    assert len(dash.pv.source.data["volume_cm3"]) == 2 * n
    assert dash.template() is not None
    # every crank-angle plot shares one x range, and has a hover tool
    figs = [dash.torque.figure, dash.components.figure, dash.speeds.figure, dash.pressures.figure]
    assert all(f.x_range is dash.x_range for f in figs)
    assert all(any(t.__class__.__name__ == "HoverTool" for t in f.tools) for f in figs + [dash.pv.figure])


def test_higher_inlet_pressure_raises_peak_torque(dash):
    w = dash.controls.widgets["inlet_pressure_bar_g"]
    w.value = 2.0
    low = np.max(dash.torque.source.data["output_torque_Nm"])
    w.value = 4.0
    high = np.max(dash.torque.source.data["output_torque_Nm"])
    assert dash.state.result.params.inlet_pressure_bar_g == 4.0
    assert high > low * 1.3
    assert np.max(dash.components.source.data["gas_torque_Nm"]) > low


def test_type_ii_moves_the_peak(dash):
    """Paper §5.3, Fig. 12: at 600 rpm, 5 bar(g) Type-II keeps the peak value but moves it earlier."""
    dash.state.apply_preset("Fig. 11: 600 rpm, 5 bar(g), no flywheel")
    d = dash.torque.source.data
    angle_i = d["crank_angle_deg"][np.argmax(d["output_torque_Nm"])]
    torque_i = np.array(d["output_torque_Nm"])
    dash.controls.widgets["variant"].value = "II"
    d = dash.torque.source.data
    angle_ii = d["crank_angle_deg"][np.argmax(d["output_torque_Nm"])]
    assert dash.state.result.params.variant == "II"
    assert angle_ii < angle_i
    assert np.max(np.abs(np.array(d["output_torque_Nm"]) - torque_i)) > 0.1


def test_speed_plot_shows_cylinder_swinging_about_rotor(dash):
    d = dash.speeds.source.data
    cyl, rot = np.array(d["cylinder_speed_rpm"]), np.array(d["rotor_speed_rpm"])
    assert np.ptp(cyl) > np.ptp(rot)  # Fig. 8: the cylinder speed swings about ±17 %
    assert 0.25 < np.ptp(cyl) / np.mean(cyl) < 0.7  # k alone gives 0.34; the rotor speed varies too


def test_csv_downloads_hold_exactly_the_plotted_data(dash):
    dash.state.load_trace(GOOD_TRACE, "example_trace.csv")
    dash.state.pin()
    dash.controls.widgets["flywheel_inertia_kgm2"].value = 2e-3
    for view in [dash.torque, dash.components, dash.speeds, dash.pressures, dash.pv]:
        text = view.download.callback().getvalue()
        assert not text.startswith("#")  # a plain CSV: the settings are in the file name
        df = pd.read_csv(io.StringIO(text))
        expected = view.frame()
        assert list(df.columns) == list(expected.columns)
        for col in df.columns:
            if not pd.api.types.is_numeric_dtype(df[col]):
                assert list(df[col]) == list(expected[col])
            else:
                assert np.allclose(df[col], expected[col], equal_nan=True, rtol=1e-12)
        # and the frame is the sources' data, column for column
        main = view.source.data
        for col in main:
            assert np.array_equal(np.asarray(expected[col][: len(main[col])]), np.asarray(main[col]))
        assert view.download.filename.endswith("240rpm_3barg_typeI_fly0.002kgm2_clr0mm.csv")
    torque = read_csv(dash.torque.download.callback().getvalue())
    assert {"pinned_output_torque_Nm", "trace_torque_Nm"} <= set(torque.columns)
    assert torque["trace_torque_Nm"].notna().sum() == len(dash.state.trace)
    # the cross-section CSV holds the outlines drawn
    sec = read_csv(dash.section.download.callback().getvalue())
    assert set(sec["part"]) == {"suction", "discharge", "slot", "rotor", "vane"}
    assert len(sec[sec.part == "suction"]) == len(dash.section.chamber_source.data["xs"][0])
    # the whole-run CSV is rvmodel's frame, as a plain CSV
    run = pd.read_csv(dash.controls.run_download.callback())
    assert list(run.columns) == list(dash.state.result.frame.columns) and len(run) == 361


def test_bad_upload_shows_message_and_changes_nothing(dash):
    before = snapshot(dash)
    up = dash.controls.upload
    up.filename = "bad.csv"
    up.value = BAD_TRACE
    assert dash.controls.upload_alert.visible
    assert dash.controls.upload_alert.alert_type == "danger"
    assert "line 3" in dash.controls.upload_alert.object and "bad.csv" in dash.controls.upload_alert.object
    assert dash.state.trace is None
    assert same(before, snapshot(dash))
    # a good file overlays the trace; a bad one afterwards keeps it
    up.filename = "example_trace.csv"
    up.value = GOOD_TRACE
    assert dash.controls.upload_alert.alert_type == "success"
    n = len(dash.torque.trace_source.data["torque_Nm"])
    assert n > 10 and len(dash.speeds.trace_source.data["speed_rpm"]) == n
    with_trace = snapshot(dash)
    up.filename = "bad2.csv"
    up.value = b"\xff\xfe not utf-8"
    assert "bad2.csv" in dash.controls.upload_alert.object
    assert same(with_trace, snapshot(dash))
    dash.controls.clear_trace.clicks += 1
    assert len(dash.torque.trace_source.data["torque_Nm"]) == 0


def test_rejected_parameters_keep_last_plots(dash):
    before = snapshot(dash)
    dash.controls.advanced_widgets["rotor_radius_mm"].value = 36.0  # larger than the bore
    assert "rotor_radius_mm" in dash.state.error and dash.state.error_count == 1
    assert dash.controls.error_alert.visible
    assert same(before, snapshot(dash))
    dash.controls.advanced_widgets["rotor_radius_mm"].value = 29.0
    assert dash.state.error == "" and not dash.controls.error_alert.visible


def test_model_error_keeps_last_plots():
    calls = []

    def simulate(p):
        calls.append(p)
        if p.inlet_pressure_bar_g > 4:
            raise rvmodel.ConvergenceError("no periodic state")
        return cached_simulate(p)

    dash = Dashboard(simulate=simulate)
    before = snapshot(dash)
    dash.controls.widgets["inlet_pressure_bar_g"].value = 5.0
    assert dash.state.error.startswith("Model error: no periodic state")
    assert same(before, snapshot(dash))
    assert dash.state.result.params.inlet_pressure_bar_g == 3.0


def test_a_lower_view_that_fails_to_build_is_named_and_the_rest_works(monkeypatch, caplog):
    # before: the exception left the page without its lower half and said nothing in it
    def broken(self, state):
        raise RuntimeError("no <b>glyph</b> today")

    from app.views import PVPlot

    monkeypatch.setattr(PVPlot, "__init__", broken)
    dash = Dashboard()
    alert = [o for o in dash.side.objects if getattr(o, "name", "") == "deferred_failed"]
    assert len(alert) == 1 and alert[0].alert_type == "danger"
    assert "RuntimeError" in alert[0].object and "<b>" not in alert[0].object  # shown as text
    assert dash.lower_row.objects == [] and "could not be built" in caplog.text
    # the controls and the output torque still work
    peak = max(dash.torque.source.data["output_torque_Nm"])
    dash.controls.widgets["inlet_pressure_bar_g"].value = 4.0
    assert max(dash.torque.source.data["output_torque_Nm"]) > peak


def test_presets_set_controls_in_one_run():
    calls = []
    dash = Dashboard(simulate=lambda p: calls.append(p) or cached_simulate(p))
    assert len(PRESETS) == 9
    for name, values in PRESETS.items():
        n = len(calls)
        dash.controls.preset.value = name
        assert len(calls) == n + 1, name
        for k, v in values.items():
            assert getattr(dash.state.result.params, k) == v
            assert dash.controls.widgets[k].value == v
        assert dash.controls.preset.value == name  # the box shows the active preset


def test_pin_overlays_previous_run(dash):
    dash.controls.pin_button.clicks += 1
    pinned = np.array(dash.torque.source.data["output_torque_Nm"])
    dash.controls.widgets["flywheel_inertia_kgm2"].value = 2e-3
    assert np.array_equal(dash.torque.pinned_source.data["output_torque_Nm"], pinned)
    assert not np.array_equal(dash.torque.source.data["output_torque_Nm"], pinned)
    assert len(dash.speeds.pinned_source.data["rotor_speed_rpm"]) == 361
    assert "pinned" in dash.summary.pane.object
    dash.controls.unpin_button.clicks += 1
    assert len(dash.torque.pinned_source.data["output_torque_Nm"]) == 0


def test_player_moves_cursor_and_cross_section(dash):
    dash.player.value = 200
    assert dash.state.crank_angle_deg == 200
    for view in [dash.torque, dash.components, dash.speeds, dash.pressures]:
        assert view.cursor.location == 200
    row = dash.state.result.frame.iloc[200]
    assert dash.pv.cursor_source.data["volume_cm3"][0] == row["suction_volume_cm3"]
    d = dash.section.chamber_source.data
    assert d["pressure_bar"] == [row["suction_pressure_bar"], row["discharge_pressure_bar"]]
    xs_200 = np.array(d["xs"][0])
    dash.player.value = 250
    assert len(dash.section.chamber_source.data["xs"][0]) == len(xs_200)
    assert not np.allclose(dash.section.chamber_source.data["xs"][0], xs_200)


def test_clearance_slider(dash):
    dash.controls.widgets["slot_clearance_mm"].value = 0.02
    assert dash.state.error == ""
    assert dash.state.result.params.slot_clearance_mm == 0.02
    knocks = dash.state.result.summary["knocks_per_rev"]
    assert knocks > 0
    assert f"{knocks:.0f} knocks per revolution" in dash.controls.clearance_note.object
    dash.controls.widgets["slot_clearance_mm"].value = 0.0
    assert dash.controls.clearance_note.object == "Clearance 0: rigid vane."


def test_not_periodic_knocking_is_said():
    """A run whose knocking does not repeat says so next to the clearance slider."""
    import dataclasses

    import rvmodel
    from app.state import knocking_note
    from rvmodel.solver import DEFAULT_POLICY

    # a knock pattern that has not settled (forced: stop after 2 revolutions, accept any books)
    policy = dataclasses.replace(DEFAULT_POLICY, not_periodic_books_factor=1e12)
    res = rvmodel.simulate(
        rvmodel.Parameters(slot_clearance_mm=0.02, speed_rpm=120, max_revolutions=2, steady_tol=1e-9), policy=policy
    )
    assert res.summary["periodic"] is False
    assert "does not repeat" in knocking_note(res)


def test_sessions_are_independent():
    a, b = Dashboard(), Dashboard()
    torque_b = np.array(b.torque.source.data["output_torque_Nm"])
    a.controls.widgets["inlet_pressure_bar_g"].value = 4.5
    a.player.value = 10
    assert b.state.inlet_pressure_bar_g == 3.0 and b.state.crank_angle_deg == 90
    assert np.array_equal(b.torque.source.data["output_torque_Nm"], torque_b)


def _drag(widget, value):
    """What the browser sends while a slider is dragged: value, without value_throttled."""
    widget._process_events({"value": value})


def test_slow_model_updates_on_release_only():
    def slow(p):
        res = cached_simulate(p)
        summary = dict(res.summary, runtime_s=1.0)
        return type("R", (), dict(frame=res.frame, summary=summary, params=res.params, to_csv=res.to_csv))()

    dash = Dashboard(simulate=slow)
    w = dash.controls.widgets["inlet_pressure_bar_g"]
    _drag(w, 3.5)
    assert w.value == 3.5 and dash.state.inlet_pressure_bar_g == 3.0
    w._process_events({"value_throttled": 3.5})
    assert dash.state.result.params.inlet_pressure_bar_g == 3.5


def _timed_as(runtime_s):
    """A model that returns rvmodel's result with its runtime_s set (s): no clock decides the test."""

    def model(p):
        res = cached_simulate(p)
        summary = dict(res.summary, runtime_s=runtime_s)
        return type("R", (), dict(frame=res.frame, summary=summary, params=res.params, to_csv=res.to_csv))()

    return model


def test_fast_model_follows_the_drag():
    dash = Dashboard(simulate=_timed_as(0.5 * FAST_RUN_S))
    w = dash.controls.widgets["speed_rpm"]
    w.value = 250.0
    assert dash.state.fast
    _drag(w, 300.0)
    assert dash.state.result.params.speed_rpm == 300.0


def test_the_first_slow_run_does_not_decide_fast():
    """The quickest of the last three runs decides: one compiling run does not stop the drag for long."""
    runtimes = iter([30.0, 0.05, 0.05, 0.05, 0.2, 0.2, 0.2])

    def model(p):
        return _timed_as(next(runtimes))(p)

    dash = Dashboard(simulate=model)  # the compiling run
    assert not dash.state.fast
    for speed in (241.0, 242.0, 243.0):
        dash.state.speed_rpm = speed
        assert dash.state.fast
    for speed in (244.0, 245.0, 246.0):  # three slow runs in a row: no longer fast
        dash.state.speed_rpm = speed
    assert not dash.state.fast


def test_runner_collapses_requests_made_while_running(dash):
    import time

    doc = FakeDoc()
    calls = []
    run = dash.state.run
    dash.state.run = lambda p, **kw: calls.append(p.inlet_pressure_bar_g) or run(p, **kw)
    dash.state.runner = SessionRunner(doc)
    for bar in (3.3, 3.6, 3.9):  # a drag: the first runs, the other two collapse into 3.9
        dash.state.inlet_pressure_bar_g = bar
        assert dash.state.computing
    shown = []
    deadline = time.time() + 60
    while dash.state.computing and time.time() < deadline:
        doc.run()
        if dash.state.result.params.inlet_pressure_bar_g not in shown:
            shown.append(dash.state.result.params.inlet_pressure_bar_g)
        time.sleep(0.01)
    assert not dash.state.computing
    assert calls == [3.3, 3.9]
    assert shown[-2:] == [3.3, 3.9]  # in order, the intermediate one shown while dragging
    # a refused value is reported at once, without a run
    dash.state.cylinder_radius_mm = 20.0
    assert "cylinder_radius_mm" in dash.state.error and not dash.state.computing


def test_results_are_cached_per_parameter_set():
    p = rvmodel.Parameters().replace(inlet_pressure_bar_g=2.7)
    assert cached_simulate(p) is cached_simulate(rvmodel.Parameters().replace(inlet_pressure_bar_g=2.7))
    assert cached_simulate(p) is not cached_simulate(p.replace(speed_rpm=250.0))


def test_state_has_no_panel_dependency():
    import ast

    for name in ["state.py"]:
        tree = ast.parse((ROOT / "app" / name).read_text())
        imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        imported |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert "panel" not in imported and "bokeh" not in imported


def test_state_alone_runs_the_model():
    s = DashboardState()
    s.update()
    assert s.result.summary["peak_output_torque_Nm"] > 0


# --- parameter files (issue 7: "Load parameter file" in Advanced) ---------------------------
def test_load_parameter_file_sets_controls_and_base():
    from app.state import DashboardState

    st = DashboardState()
    st.update()
    text = "speed_rpm = 120\ninlet_cutoff_deg = 190.5\nrtol = 1e-6\n"
    assert st.load_params(text.encode(), "fit.toml")
    assert st.params_ok and "fit.toml: loaded" in st.params_message
    assert st.speed_rpm == 120.0 and st.inlet_cutoff_deg == 190.5
    p = st.parameters()
    assert p.rtol == 1e-6  # a field without a control comes from the file
    assert st.result.params.speed_rpm == 120.0 and st.result.params.rtol == 1e-6


def test_bad_parameter_file_changes_nothing():
    from app.state import DashboardState

    st = DashboardState()
    st.update()
    before = st.result
    assert not st.load_params(b"speed_rpm = 120\nmotor_a1 = 4\n", "<b>bad</b>.toml")
    assert not st.params_ok and ":2:" in st.params_message and "motor_a1" in st.params_message
    assert st.speed_rpm == rvmodel.Parameters().speed_rpm and st.result is before


# --- what a first page sends (every new session builds, themes and serialises it) -------------
def _page_models(dash) -> set:
    """The Bokeh models of the served page (the template's document) of ``dash``."""
    from bokeh.document import Document
    from panel.io.state import set_curdoc

    doc = Document()
    with set_curdoc(doc):
        dash.template().server_doc(doc)
    return set(doc.models)


def _widget_models(widget, models) -> set:
    return {m for m in models if m in {v[0] for v in widget._models.values()}}


def test_the_advanced_fields_and_the_studies_controls_are_sent_when_first_opened(dash):
    # before: the collapsed card's 30 fields and the hidden Studies tab were in every first
    # page (97 and 21 Bokeh models, 14 % of the page's work)
    c = dash.controls
    first = _page_models(dash)
    advanced = [*c.advanced_widgets.values(), c.params_upload]
    assert c.advanced.collapsed and not c.advanced.objects
    assert all(not _widget_models(w, first) for w in advanced)
    assert not _widget_models(dash.studies.run_button, first)
    # the widgets exist and follow the state meanwhile
    dash.state.radial_gap_um = 30.0
    assert c.advanced_widgets["radial_gap_um"].value == 30.0

    c.advanced.collapsed = False  # the card opened in the page
    assert set(c.advanced.objects) >= set(advanced)
    dash.tabs.active = 1  # the Studies tab chosen
    studies_tab = dash.tabs.objects[1]
    assert dash.studies.run_button in list(studies_tab.select(type(dash.studies.run_button)))
    opened = _page_models(dash)
    assert all(_widget_models(w, opened) for w in advanced) and _widget_models(dash.studies.run_button, opened)
    # filled once: closing and opening again keeps the same objects
    objs = list(c.advanced.objects)
    c.advanced.collapsed = True
    c.advanced.collapsed = False
    dash.tabs.active = 0
    dash.tabs.active = 1
    assert list(c.advanced.objects) == objs and len(dash.tabs.objects[1].objects) == 1


def test_single_run_plots_send_no_unused_glyph_copies(dash):
    # figure.line and its kin add a not-selected and a muted copy of each glyph; no single-run
    # plot selects or mutes (legends hide), so Bokeh's "auto" stands for both
    from bokeh.models import GlyphRenderer

    renderers = [r for v in dash.plots.values() for r in v.figure.renderers if isinstance(r, GlyphRenderer)]
    assert len(renderers) >= 20
    assert all(r.nonselection_glyph == "auto" and r.muted_glyph == "auto" for r in renderers)
    assert all(v.figure.legend[0].click_policy == "hide" for v in dash.plots.values() if v.figure.legend)
    assert not any(t.__class__.__name__ in ("TapTool", "BoxSelectTool", "LassoSelectTool", "PolySelectTool")
                   for v in dash.plots.values() for t in v.figure.tools)  # fmt: skip
