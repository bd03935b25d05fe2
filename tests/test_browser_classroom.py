"""The dashboard as a classroom meets it (issue 17, items 2-6), in a real browser.

Playwright drives Debian's chromium (conftest.py: never skipped under CI=true). Each test
reads the page's Bokeh models (``Bokeh.documents[0]``) and the DOM. Screenshots go to a
temporary folder, never into the repository; set RVMODEL_SCREENSHOTS=DIR to keep them.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest
from test_browser import JS_DATA, JS_SLIDER, open_advanced, open_dashboard

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.lessons import LESSONS  # noqa: E402
from app.state import DEFAULTS, label  # noqa: E402

pytestmark = pytest.mark.browser

#: The six screen sizes of the issue: (width, height, least output-torque plot width px).
SIZES = [(1920, 1080, 480), (1366, 768, 480), (1280, 720, 480), (1024, 768, 480), (800, 1000, 480), (390, 844, 300)]
NARROW_PX = 900  # app.dashboard.NARROW_PX: the sidebar starts collapsed at or below it
SLIDERS = ("inlet_pressure_bar_g", "speed_rpm", "flywheel_inertia_kgm2", "slot_clearance_mm")

JS_LAYOUT = """() => {
  const doc = Bokeh.documents[0];
  const width = name => { const v = Bokeh.index.find_one(doc.get_model_by_name(name));
                          return v ? Math.round(v.el.getBoundingClientRect().width) : null };
  const wrappers = [...document.querySelectorAll('#main .pn-wrapper')]
    .map(e => e.scrollWidth - e.clientWidth);
  return {
    scrollWidth: document.documentElement.scrollWidth, bodyScrollWidth: document.body.scrollWidth,
    innerWidth: window.innerWidth, wrapperOverflow: Math.max(0, ...wrappers),
    torque: width('torque_figure'), contact: width('contact_figure'),
    sidebarHidden: document.getElementById('sidebar').classList.contains('hidden'),
    presetCut: presetCut(),
  };
  // px by which the longest preset name is wider than the preset box's text area (0: fits)
  function presetCut() {
    let m = null;
    for (const x of doc.all_models) if (x.type.endsWith('Select') && (x.title || '').startsWith('Preset')) m = x;
    const sel = Bokeh.index.find_one(m).shadow_el.querySelector('select');
    if (!sel.clientWidth) return null;  // not on screen (the collapsed sidebar)
    const cs = getComputedStyle(sel), ctx = document.createElement('canvas').getContext('2d');
    ctx.font = cs.font;
    const room = sel.clientWidth - parseFloat(cs.paddingLeft) - parseFloat(cs.paddingRight);
    return Math.max(0, ...[...sel.options].map(o => Math.ceil(ctx.measureText(o.text).width - room)));
  }
}"""
#: The labels of the legend entries a figure shows (visible ones only).
JS_LEGEND = """name => {
  const f = Bokeh.documents[0].get_model_by_name(name); const out = [];
  for (const l of [...f.below, ...f.center, ...f.right, ...f.above, ...f.left]) {
    if (l.type !== 'Legend') continue;
    for (const it of l.items) {
      if (it.visible === false || !it.renderers.some(r => r.visible)) continue;
      const lab = it.label; out.push(typeof lab === 'string' ? lab : (lab && lab.value) || '');
    }
  }
  return out;
}"""
#: Set a widget's value in the page, as a user's choice would (it goes to the server).
JS_SET = """([type, title, value]) => {
  for (const m of Bokeh.documents[0].all_models)
    if (m.type.endsWith(type) && m.title === title) { m.value = value; return true }
  return false;
}"""
JS_MODEL = "([name, attr]) => { const m = Bokeh.documents[0].get_model_by_name(name); return m ? m[attr] : null }"
JS_PLAYER = "() => { for (const m of Bokeh.documents[0].all_models) if (m.type.endsWith('Player')) return m.value }"
JS_VARIANT = """() => { for (const m of Bokeh.documents[0].all_models)
  if (m.type.endsWith('RadioButtonGroup') && m.labels[0].startsWith('Type-I')) return m.active; return null }"""


@pytest.fixture(scope="session")
def shots(tmp_path_factory):
    """The folder for the screenshots (outside the repository)."""
    folder = Path(os.environ.get("RVMODEL_SCREENSHOTS") or tmp_path_factory.mktemp("screenshots"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"screenshots in {folder}")
    return folder


def data(page, name):
    return page.evaluate(JS_DATA, name)


def choose(page, title, value, type_="Select"):
    assert page.evaluate(JS_SET, [type_, title, value]), f"no {type_} titled {title!r}"


def wait_title(page, text, timeout=60_000):
    """Until the torque plot's title names the run (the new result has landed)."""
    page.wait_for_function(
        "t => Bokeh.documents[0].get_model_by_name('torque_figure').title.text.includes(t)",
        arg=text,
        timeout=timeout,
        polling=200,
    )


# --- 2. layouts that fit ------------------------------------------------------------------
@pytest.mark.parametrize(("width", "height", "least"), SIZES, ids=[f"{w}x{h}" for w, h, _ in SIZES])
def test_layout_fits_the_screen(app_server, new_page, shots, width, height, least):
    page, errors = new_page(viewport={"width": width, "height": height})
    open_dashboard(page, app_server.url)
    page.wait_for_timeout(800)  # the layout settles (sidebar collapse, legend columns)
    m = page.evaluate(JS_LAYOUT)
    print(f"{width}x{height}: {m}")
    page.screenshot(path=str(shots / f"size_{width}x{height}.png"))
    page.screenshot(path=str(shots / f"size_{width}x{height}_full.png"), full_page=True)
    assert m["scrollWidth"] <= width and m["bodyScrollWidth"] <= width, m  # no horizontal scrolling
    assert m["wrapperOverflow"] <= 1, m  # nor inside the main card
    assert m["torque"] >= least and m["contact"] >= least, m
    assert m["torque"] <= width, m
    assert m["presetCut"] == (None if width <= NARROW_PX else 0), m  # every preset's name shows whole
    assert m["sidebarHidden"] == (width <= NARROW_PX), m  # the sidebar collapses on its own when narrow
    if width <= NARROW_PX:  # plots stack: the cross-section/summary column is below the torque plot
        top = page.evaluate("""() => { const d = Bokeh.documents[0];
          const r = n => Bokeh.index.find_one(d.get_model_by_name(n)).el.getBoundingClientRect();
          return [r('torque_figure').bottom, r('section_and_summary').top] }""")
        assert top[1] >= top[0] - 1, top
    assert errors == [], errors


def test_dark_theme_screenshot(app_server, new_page, shots):
    page, errors = new_page(viewport={"width": 1366, "height": 768})
    open_dashboard(page, app_server.url + "?theme=dark")
    page.wait_for_timeout(800)
    page.screenshot(path=str(shots / "dark_1366x768.png"))
    # the summary table takes its text colour from the theme: light text on the dark page
    color = page.evaluate("""() => { const walk = root => { for (const e of root.querySelectorAll('*')) {
        if (e.id === 'rv-summary') return getComputedStyle(e).color;
        if (e.shadowRoot) { const c = walk(e.shadowRoot); if (c) return c } } return null };
      return walk(document) }""")
    rgb = [int(x) for x in re.findall(r"\d+", color)[:3]]
    assert sum(rgb) / 3 > 150, color
    assert errors == [], errors


# --- 3. honest data -----------------------------------------------------------------------
def test_no_measured_line_where_nothing_was_measured(app_server, new_page):
    """On the old code the 600 rpm, 5 bar(g) presets drew the 360 rpm, 3 bar(g) peak as "measured"."""
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    assert any("measured" in t for t in page.evaluate(JS_LEGEND, "torque_figure"))  # 240 rpm, 3 bar(g): Table 3
    choose(page, "Preset (paper's cases)", "Fig. 12: 600 rpm, 5 bar(g), Type-II")
    wait_title(page, "600 rpm, 5 bar(g)")
    shown = page.evaluate(JS_LEGEND, "torque_figure")
    assert not any("measured" in t.lower() or "peak" in t.lower() for t in shown), shown
    assert data(page, "torque_table3")["measured_peak_Nm"] == []
    page.get_by_text("No measurement exists at this point").wait_for()
    assert "360 rpm, 3 bar(g)" in page.get_by_text("No measurement exists at this point").inner_text()
    page.get_by_text("Table 3 of the paper gives one number per operating point").wait_for()
    assert errors == [], errors


# --- 4. lessons ---------------------------------------------------------------------------
JS_PINNED_ROWS = "() => Bokeh.documents[0].get_model_by_name('torque_pinned').data.output_torque_Nm.length"


def test_the_lessons_one_after_another_set_controls_and_show_text(app_server, new_page, shots):
    """A class goes through the lessons in order in one page: each lesson's text, its controls,
    its pinned comparison (cleared when the next lesson opens), the turning cross-section of the
    first and the knocks of the clearance lesson."""
    page, errors = new_page(viewport={"width": 1366, "height": 900})
    open_dashboard(page, app_server.url)
    for lesson in LESSONS:
        choose(page, "Lessons (guided)", lesson.title)
        first_words = " ".join(lesson.text.split()[:6])
        page.get_by_text(first_words).first.wait_for(timeout=60_000)
        s = lesson.settings
        want = {label(n): s.get(n, getattr(DEFAULTS, n)) for n in SLIDERS}
        # the controls follow the lesson (the title can be the previous lesson's when both
        # show the same speed and pressure, so the sliders are waited for, then checked)
        page.wait_for_function(
            f"w => Object.entries(w).every(([t, v]) => Math.abs(({JS_SLIDER})(t) - v) < 1e-9)", arg=want,
            timeout=60_000,
        )
        wait_title(page, f"{s['speed_rpm']:g} rpm, {s['inlet_pressure_bar_g']:g} bar(g)")
        for title, value in want.items():
            assert page.evaluate(JS_SLIDER, title) == pytest.approx(value), title
        assert page.evaluate(JS_VARIANT) == (1 if s.get("variant") == "II" else 0)
        sentences = [x for x in re.split(r"(?<=[.!?])\s+", lesson.text) if x]
        assert 3 <= len(sentences) <= 8, sentences
        if lesson.pin is not None:  # opening the lesson cleared the last one's pin (same patch as its text)
            page.wait_for_function(f"() => ({JS_PINNED_ROWS})() === 361", timeout=60_000)
        else:
            assert page.evaluate(JS_PINNED_ROWS) == 0, lesson.title
        if lesson.play:  # the cross-section turns: the crank-angle player plays, the drawing follows
            first = page.evaluate(JS_PLAYER)
            page.wait_for_function(f"() => ({JS_PLAYER})() !== {first}", timeout=10_000)
            xs = "() => JSON.stringify(Bokeh.documents[0].get_model_by_name('section_chambers').data.xs[0])"
            before = page.evaluate(xs)
            page.wait_for_function(f"() => ({xs})() !== {before!r}", timeout=10_000)
        if lesson.title.startswith("6."):
            # the contact-force plot with a marker at each knock (0.05 mm clearance)
            page.wait_for_function(
                "() => Bokeh.documents[0].get_model_by_name('contact_knocks').data.crank_angle_deg.length > 0",
                timeout=60_000,
            )
            knocks = data(page, "contact_knocks")
            assert all(0 <= a <= 360 for a in knocks["crank_angle_deg"])
            assert "knock" in page.evaluate(JS_LEGEND, "contact_figure")
            assert max(abs(f) for f in data(page, "contact")["contact_force_N"]) > 0
        page.screenshot(path=str(shots / f"lesson_{lesson.title.split('.')[0]}.png"))
    assert errors == [], errors


# --- 5. readable state --------------------------------------------------------------------
@pytest.fixture(scope="module")
def slow_server(tmp_path_factory):
    """The dashboard with every model run but the defaults' slowed by 5 s (a test app around app.dashboard)."""
    folder = tmp_path_factory.mktemp("slowapp") / "slowapp"
    folder.mkdir()
    (folder / "main.py").write_text(
        textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        import panel as pn
        from app.compute import cached_simulate
        from rvmodel import Parameters
        from app.dashboard import Dashboard

        def slow(p, **kwargs):
            if p != Parameters():  # the page's first run (the defaults) is not slowed
                time.sleep(5.0)
            return cached_simulate(p, **kwargs)

        pn.extension(notifications=True, sizing_mode="stretch_width")
        Dashboard(simulate=slow).serve().template().servable(title="slow")
        """)
    )
    log_path = folder.parent / "panel.log"
    log = open(log_path, "w")
    script = Path(sys.executable).with_name("panel")
    proc = subprocess.Popen(
        [str(script), "serve", str(folder), "--port", "0", "--address", "127.0.0.1"],
        cwd=folder.parent,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        url = None
        deadline = time.time() + 60
        while url is None and time.time() < deadline:
            m = re.search(r"Bokeh app running at: (http://127\.0\.0\.1:\d+/slowapp)", log_path.read_text())
            url = m.group(1) if m else None
            time.sleep(0.1)
        assert url, log_path.read_text()
        yield url
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=10)
        log.close()


def test_plots_are_marked_stale_during_a_slow_run(slow_server, new_page, shots):
    page, errors = new_page(viewport={"width": 1366, "height": 768})
    open_dashboard(page, slow_server)
    banner = page.get_by_text("Out of date: computing")
    assert banner.count() == 0 or not banner.is_visible()
    handle = page.locator(".noUi-handle").nth(1)  # speed
    handle.focus()
    page.keyboard.press("ArrowRight")
    banner.wait_for(state="visible", timeout=5_000)
    page.screenshot(path=str(shots / "stale_1366x768.png"))  # first: the run lasts only a few seconds
    styles = page.evaluate(JS_MODEL, ["plot_area", "styles"])
    assert float(styles["opacity"]) < 0.5, styles
    assert "241 rpm" in banner.inner_text()  # the pending settings are named
    assert "241 rpm" not in page.evaluate(JS_MODEL, ["torque_figure", "title"]).get("text", "")
    wait_title(page, "241 rpm")
    banner.wait_for(state="hidden", timeout=10_000)
    assert float(page.evaluate(JS_MODEL, ["plot_area", "styles"])["opacity"]) == 1
    assert errors == [], errors


def test_preset_box_shows_active_preset_and_reset(app_server, new_page):
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    preset = (
        "([t]) => { for (const m of Bokeh.documents[0].all_models)"
        " if (m.type.endsWith('Select') && m.title === t) return m.value }"
    )
    assert page.evaluate(preset, ["Preset (paper's cases)"]) == "Table 3 / Fig. 6d: 240 rpm, 3 bar(g)"
    handle = page.locator(".noUi-handle").nth(1)
    handle.focus()
    page.keyboard.press("ArrowRight")
    wait_title(page, "241 rpm")
    page.wait_for_function(f"() => ({preset})(['Preset (paper\\'s cases)']) === 'custom'")
    page.get_by_role("button", name="Reset").click()
    wait_title(page, "240 rpm")
    page.wait_for_function(f"() => ({preset})(['Preset (paper\\'s cases)']).startsWith('Table 3 / Fig. 6d')")
    assert errors == [], errors


# --- 6. offline, plain CSV, parameter file --------------------------------------------------
def test_no_request_leaves_the_server(app_server, new_page):
    page, errors = new_page(viewport={"width": 1366, "height": 768})
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    open_dashboard(page, app_server.url)
    page.wait_for_timeout(1000)
    local = re.compile(r"^(https?|wss?)://127\.0\.0\.1[:/]|^blob:http://127\.0\.0\.1[:/]|^data:")
    outside = [u for u in requests if not local.match(u)]
    assert requests and outside == [], outside
    assert errors.blocked == [], errors.blocked
    assert errors == [], errors


def test_csv_is_plain_and_named_by_the_five_settings(app_server, new_page, tmp_path):
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    plotted = data(page, "torque")
    with page.expect_download() as dl:
        page.get_by_role("button", name="CSV: Output torque").click()
    assert dl.value.suggested_filename == "output_torque_240rpm_3barg_typeI_fly0kgm2_clr0mm.csv"
    path = tmp_path / dl.value.suggested_filename
    dl.value.save_as(path)
    df = pd.read_csv(path)  # no options
    assert list(df.columns) == list(plotted) and len(df) == 361
    assert df["output_torque_Nm"].tolist() == pytest.approx(plotted["output_torque_Nm"], rel=1e-12)
    with page.expect_download() as dl:
        page.get_by_role("button", name="CSV: whole run (all columns)").click()
    path = tmp_path / dl.value.suggested_filename
    dl.value.save_as(path)
    run = pd.read_csv(path)
    assert "contact_force_N" in run.columns and len(run) == 361
    assert errors == [], errors


def test_parameter_file_download_loads_back(app_server, new_page, tmp_path):
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    choose(page, "Preset (paper's cases)", "Fig. 12: 600 rpm, 5 bar(g), Type-II")
    wait_title(page, "Type-II, 600 rpm, 5 bar(g)")
    open_advanced(page)
    choose(page, label("inlet_cutoff_deg"), 170.0, "")  # a FloatInput
    page.wait_for_function(
        "() => Bokeh.documents[0].get_model_by_name('torque_figure').title.text.includes('Type-II')"
    )
    page.wait_for_timeout(1500)
    shown = data(page, "torque")["output_torque_Nm"]
    with page.expect_download() as dl:
        page.get_by_role("button", name="Parameter file: this run (all parameters)").click()
    name = dl.value.suggested_filename
    assert name == "parameters_600rpm_5barg_typeII_fly0kgm2_clr0mm.toml"
    path = tmp_path / name
    dl.value.save_as(path)
    assert "inlet_cutoff_deg = 170.0" in path.read_text()
    page.get_by_role("button", name="Reset").click()
    wait_title(page, "Type-I, 240 rpm, 3 bar(g)")
    page.locator('input[type=file][accept^=".toml"]').set_input_files(str(path))
    page.get_by_text(f"{name}: loaded").wait_for()
    wait_title(page, "Type-II, 600 rpm, 5 bar(g)")
    page.wait_for_function(
        "v => { const d = Bokeh.documents[0].get_model_by_name('torque').data.output_torque_Nm;"
        " return d.every((x, i) => Math.abs(x - v[i]) < 1e-12) }",
        arg=shown,
        timeout=30_000,
    )
    assert page.evaluate(JS_SLIDER, label("speed_rpm")) == 600
    assert errors == [], errors
