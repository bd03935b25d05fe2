"""The dashboard for a classroom (issue 17, items 3-6), without a browser.

The browser side (layouts, the request log, downloads in chromium) is in
test_browser_classroom.py.
"""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `app` is a directory of the repository, not an installed package
    sys.path.insert(0, str(ROOT))

import rvmodel  # noqa: E402
from app import state as app_state  # noqa: E402
from app.dashboard import Dashboard  # noqa: E402
from app.lessons import LESSONS  # noqa: E402
from rvmodel.io import measured, paramfile  # noqa: E402


@pytest.fixture
def dash():
    return Dashboard()


# --- 3. honest data ---------------------------------------------------------------------------
@pytest.mark.parametrize("row", measured.load_table3().to_dict("records"), ids=lambda r: f"{r['speed_rpm']:g}")
def test_measured_peak_drawn_at_each_table3_point(row):
    p = rvmodel.Parameters(speed_rpm=row["speed_rpm"], inlet_pressure_bar_g=row["inlet_bar_g"])
    assert app_state.measured_case(p)["measured_peak_Nm"] == row["measured_peak_Nm"]
    assert app_state.measurement_note(p).startswith("Measured here")


@pytest.mark.parametrize(
    "kw",
    [
        dict(speed_rpm=600.0, inlet_pressure_bar_g=5.0),
        dict(speed_rpm=600.0, inlet_pressure_bar_g=5.0, variant="II"),
        dict(speed_rpm=240.0, inlet_pressure_bar_g=3.0, flywheel_inertia_kgm2=2e-3),  # not the prototype
        dict(speed_rpm=241.0, inlet_pressure_bar_g=3.0),
    ],
)
def test_no_measured_peak_away_from_table3(kw):
    p = rvmodel.Parameters(**kw)
    assert app_state.measured_case(p) is None
    note = app_state.measurement_note(p)
    assert note.startswith("No measurement exists at this point") and "nearest measured point" in note


def test_torque_plot_hides_the_table3_lines_at_600_rpm(dash):
    # on the old code the 360 rpm, 3 bar(g) peak was drawn as "measured" here
    dash.state.apply_preset("Fig. 11: 600 rpm, 5 bar(g), no flywheel")
    assert all(len(v) == 0 for v in dash.torque.ref_source.data.values())
    assert not any(item.visible for item in dash.torque._ref_items)
    assert "No measurement exists" in dash.torque.measurement.object
    dash.state.apply_preset("Table 3 / Fig. 6b: 120 rpm, 3 bar(g)")
    assert list(dash.torque.ref_source.data["measured_peak_Nm"]) == [0.873, 0.873]
    assert all(item.visible for item in dash.torque._ref_items)


# --- 4. lessons -------------------------------------------------------------------------------
def test_there_are_six_or_more_lessons_each_citing_the_paper():
    assert len(LESSONS) >= 6
    for lesson in LESSONS:
        sentences = [x for x in re.split(r"(?<=[.!?])\s+", lesson.text) if x]
        assert 3 <= len(sentences) <= 8, (lesson.title, len(sentences))
        assert re.search(r"§\d|Fig\. \d|Table 3", lesson.text), lesson.title
        rvmodel.Parameters().replace(**lesson.settings)  # the model accepts them
        if lesson.pin is not None:
            rvmodel.Parameters().replace(**lesson.pin)


@pytest.mark.parametrize("lesson", LESSONS, ids=lambda x: x.title.split(".")[0])
def test_opening_a_lesson_sets_controls_pins_and_shows_text(dash, lesson):
    dash.controls.lesson.value = lesson.title
    s = dash.state
    for name, v in lesson.settings.items():
        assert getattr(s.result.params, name) == v, name
        if name in dash.controls.widgets:
            assert dash.controls.widgets[name].value == v
    assert dash.lesson_card.visible and dash.lesson_text.object == lesson.text
    if lesson.pin is None:
        assert s.pinned is None
    else:
        assert all(getattr(s.pinned.params, n) == v for n, v in lesson.pin.items())
        assert len(dash.torque.pinned_source.data["output_torque_Nm"]) == 361
    assert (dash.player.direction == 1) == lesson.play
    dash.close_lesson.clicks += 1
    assert not dash.lesson_card.visible and dash.controls.lesson.value.startswith("Choose")


def test_knocking_lesson_draws_a_marker_at_each_knock(dash):
    dash.open_lesson("6. Vane knocking")
    res = dash.state.result
    knocks = dash.contact.knock_source.data
    assert len(knocks["crank_angle_deg"]) == res.summary["knocks_per_rev"] > 0
    assert max(abs(f) for f in dash.contact.source.data["contact_force_N"]) > 0
    assert dash.contact._knock_item.visible
    dash.open_lesson("1. How the expander works")  # rigid vane: no markers
    assert len(dash.contact.knock_source.data["crank_angle_deg"]) == 0 and not dash.contact._knock_item.visible


# --- 5. readable state ----------------------------------------------------------------------
def test_preset_box_shows_active_preset_or_custom(dash):
    c = dash.controls
    assert c.preset.value == "Table 3 / Fig. 6d: 240 rpm, 3 bar(g)"
    c.widgets["speed_rpm"].value = 250.0
    assert c.preset.value == app_state.CUSTOM
    c.preset.value = "Fig. 12: 600 rpm, 5 bar(g), Type-II"
    assert dash.state.variant == "II" and c.preset.value == "Fig. 12: 600 rpm, 5 bar(g), Type-II"
    c.advanced_widgets["inlet_cutoff_deg"].value = 170.0  # an advanced field off its default
    assert c.preset.value == app_state.CUSTOM


def test_reset_puts_everything_back(dash):
    c = dash.controls
    dash.open_lesson("5. Type-I or Type-II")
    c.advanced_widgets["radial_gap_um"].value = 30.0
    c.reset_button.clicks += 1
    s = dash.state
    assert s.parameters() == app_state.DEFAULTS and s.result.params == app_state.DEFAULTS
    assert s.pinned is None and s.lesson == "" and not dash.lesson_card.visible
    assert c.advanced_widgets["radial_gap_um"].value == 20.0
    assert c.preset.value.startswith("Table 3 / Fig. 6d")


def test_stale_marking_follows_the_busy_indicator(dash):
    s = dash.state
    s.computing = True  # not served: at once
    assert dash.stale.visible and "computing Type-I, 240 rpm" in dash.stale.object.replace("\\", "")
    assert float(dash.plot_area.styles["opacity"]) < 0.5
    s.computing = False
    assert not dash.stale.visible and dash.plot_area.styles["opacity"] == "1"


def test_advanced_labels_are_words_with_units_and_values_rounded(dash):
    w = dash.controls.advanced_widgets
    assert w["inlet_area_mm2"].label == "Inlet area, mm²"
    assert w["friction_zeta_Nms"].label == "Friction ζ, N m s/rad"
    assert w["rotor_inertia_kgm2"].label == "Rotor inertia, kg m²"
    for name, widget in w.items():
        assert "_" not in widget.label, name  # no Python field names
    assert w["friction_zeta_Nms"].format.format == "%.4g"  # 0.0007957747154594768 shows as 0.0007958
    assert w["friction_zeta_Nms"].value == app_state.DEFAULTS.friction_zeta_Nms  # the value itself is exact


def test_legends_sit_outside_the_plot_area(dash):
    for view in [*dash.plots.values()]:
        fig = view.figure
        legends = [x for x in fig.center if type(x).__name__ == "Legend"]
        assert legends == [], type(view).__name__
    assert any(type(x).__name__ == "Legend" for x in dash.torque.figure.below)


def test_every_plot_has_a_what_this_shows_help(dash):
    for name, view in dash.plots.items():
        assert len(view.HELP) > 40, name
        assert view.help_pane().object.startswith("*What this shows:*")


# --- 6. exports -------------------------------------------------------------------------------
def test_every_csv_is_plain_and_named_by_the_five_settings(dash):
    dash.state.pin()
    dash.state.param.update(slot_clearance_mm=0.02, flywheel_inertia_kgm2=1e-3)
    downloads = [v.download for v in dash.plots.values()] + [dash.summary.download, dash.controls.run_download]
    for d in downloads:
        text = d.callback().getvalue()
        df = pd.read_csv(io.StringIO(text))  # no options
        assert not text.startswith("#") and len(df) > 0 and not any(str(c).startswith("#") for c in df.columns)
        assert d.filename.endswith("_240rpm_3barg_typeI_fly0.001kgm2_clr0.02mm.csv"), d.filename
    # a rigid and a 0.05 mm run no longer share a file name
    dash.state.slot_clearance_mm = 0.05
    dash.torque.download.callback()
    assert dash.torque.download.filename.endswith("clr0.05mm.csv")


def test_parameter_file_download_loads_back(dash):
    dash.state.apply_preset("Fig. 12: 600 rpm, 5 bar(g), Type-II")
    dash.controls.advanced_widgets["inlet_cutoff_deg"].value = 170.0
    text = dash.controls.params_download.callback().getvalue()
    assert dash.controls.params_download.filename == "parameters_600rpm_5barg_typeII_fly0kgm2_clr0mm.toml"
    shown = dash.state.result.params
    assert paramfile.loads(text) == shown  # rvmodel's own reader
    other = Dashboard()
    other.controls.params_upload.filename = "parameters.toml"
    other.controls.params_upload.value = text.encode()
    assert other.state.result.params == shown
    assert other.controls.advanced_widgets["inlet_cutoff_deg"].value == 170.0
    assert other.controls.widgets["speed_rpm"].value == 600.0
