"""The dashboard in a real browser (Playwright driving Debian's chromium, headless).

Run in CI (never skipped there, see conftest.py). The plots' data are read in the page from
the named Bokeh data sources, ``Bokeh.documents[0].get_model_by_name(name).data``.
The timings printed here (and written with the screenshot, conftest.screenshot_dir) are
the figures quoted in docs/dashboard-guide.md ("Response times"); ``python scripts/screenshots.py``
writes them and the screenshot to docs/. A plain test run changes no tracked file.
"""

from __future__ import annotations

import io
import json
import os
import statistics
from pathlib import Path

import pandas as pd
import pytest
from conftest import SCREENSHOTS_ENV

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[1]
SCREENSHOT = "dashboard.png"  # in conftest.screenshot_dir
TIMINGS = "dashboard_timings.json"
FIRST_LOAD_TIMEOUT_MS = 120_000  # the first page of a fresh server waits for numba to compile the model
STEPS = 7  # slider steps timed (the median is the figure quoted)

JS_DATA = "name => { const m = Bokeh.documents[0].get_model_by_name(name); return m ? m.data : null }"
#: JS: whether the page shows a run: the output torque drawn and the plots below it arrived
#: (the dashboard sends those once the browser has shown the rest: app.dashboard, Dashboard._fill_deferred).
JS_HAS_PLOT = """() => {
  const d = window.Bokeh && Bokeh.documents && Bokeh.documents[0];
  if (!d) return false;
  const s = d.get_model_by_name('torque');
  const pv = d.get_model_by_name('pv');
  return !!(s && s.data.output_torque_Nm && s.data.output_torque_Nm.length === 361
            && pv && pv.data.volume_cm3 && pv.data.volume_cm3.length > 0);
}"""
JS_SLIDER = """title => {
  for (const m of Bokeh.documents[0].all_models)
    if (m.type === 'Slider' && m.title === title) return m.value;
  return null;
}"""


def open_dashboard(page, url):
    page.goto(url)
    page.wait_for_function(JS_HAS_PLOT, timeout=FIRST_LOAD_TIMEOUT_MS, polling="raf")
    # one more frame so the canvas has been painted with the data
    return page.evaluate("() => new Promise(r => requestAnimationFrame(() => r(performance.now())))")


#: JS: ``findFileInput(accept)``, the page's file input accepting ``accept`` (through shadow roots), or null.
JS_FIND_FILE_INPUT = """const findFileInput = accept => {
  const find = root => {
    for (const el of root.querySelectorAll("*")) {
      if (el.tagName === "INPUT" && el.type === "file" && (el.accept || "").includes(accept)) return el
      const inner = el.shadowRoot && find(el.shadowRoot)
      if (inner) return inner
    }
    return null
  }
  return find(document)
}"""
#: Whether the page's upload size guard watches the file input accepting ``accept``.
JS_GUARDED = f"""accept => {{
  {JS_FIND_FILE_INPUT}
  const input = findFileInput(accept)
  return !!(input && input.rvmodelGuard)
}}"""


def open_advanced(page):
    """Open the Advanced card, as a user does to reach its fields: the dashboard sends them
    when the card is first opened (app.dashboard.fill_when_first_shown)."""
    page.get_by_text("Advanced: parameters the paper does not give").click()
    page.locator('input[type=file][accept^=".toml"]').wait_for(state="attached")
    # Playwright sets files without the press that opens a file dialog: wait for the size
    # guard (app/upload_guard.py) to have found the new input, as a user's click would
    page.wait_for_function(JS_GUARDED, arg=".toml")


def data(page, name):
    return page.evaluate(JS_DATA, name)


def peak(page):
    return max(data(page, "torque")["output_torque_Nm"])


def press_on_slider(page, index, key="ArrowRight"):
    """Keyboard on a slider handle: one step, committed like a mouse release."""
    handle = page.locator(".noUi-handle").nth(index)
    handle.focus()
    page.keyboard.press(key)


def release_to_plot_ms(page, index, key="ArrowRight", frames=None):
    """ms from a key step on a slider (the slider moves at the press) to the repainted torque plot with new data.

    Measured from Python: the frame after the page shows new torque data, seen through
    Playwright's polling, then one more animation frame (this includes Playwright's round
    trip). With a list ``frames``, also appends the page's own figure: from the release to
    the end of the first animation frame after the whole update message was applied (all
    plots painted in it), taken in the page without a round trip.
    """
    page.evaluate("""() => {
      window.__rv = {};
      // from the key press: a key step moves the slider at keydown, and a run may start (and,
      // on a busy machine, be drawn) before the keyup (seen: drawn 10-18 ms before it)
      document.addEventListener('keydown', () => { window.__rv.t0 = performance.now() },
                                {capture: true, once: true});
      const src = Bokeh.documents[0].get_model_by_name('torque');
      window.__rv.before = JSON.stringify(src.data.output_torque_Nm);
      const changed = () => {
        src.change.disconnect(changed);
        // after the rest of the message (a microtask), then the next frame: the paints of all
        // plots were requested before this callback, so it runs after them
        queueMicrotask(() => requestAnimationFrame(() => { window.__rv.painted = performance.now() }));
      };
      src.change.connect(changed);
    }""")
    press_on_slider(page, index, key)
    page.wait_for_function(
        "() => window.__rv.t0 !== undefined && JSON.stringify(Bokeh.documents[0].get_model_by_name('torque')"
        ".data.output_torque_Nm) !== window.__rv.before",
        timeout=30_000,
        polling="raf",
    )
    t1 = page.evaluate("() => new Promise(r => requestAnimationFrame(() => r(performance.now())))")
    if frames is not None:
        page.wait_for_function("() => window.__rv.painted !== undefined", timeout=10_000)
        frames.append(page.evaluate("() => window.__rv.painted - window.__rv.t0"))
    return t1 - page.evaluate("() => window.__rv.t0")


@pytest.fixture(scope="module")
def timings(screenshot_dir):
    out = {}
    yield out
    if out:
        (screenshot_dir / TIMINGS).write_text(json.dumps(out, indent=2) + "\n")


def test_page_loads_without_errors_and_screenshot(app_server, new_page, timings, screenshot_dir):
    page, errors = new_page(viewport={"width": 1600, "height": 1400})
    open_dashboard(page, app_server.url)  # the first visit of a fresh server compiles the model
    if os.environ.get(SCREENSHOTS_ENV):  # the docs' page-load figure (scripts/screenshots.py): three
        loads = []  # more visits, timed; every other browser test opens a page of its own too
        for _ in range(3):
            page2, errors2 = new_page()
            loads.append(open_dashboard(page2, app_server.url))
            assert errors2 == []
            page2.close()
        timings["page_load_to_first_plot_ms"] = [round(t) for t in loads]
        print(f"page load to first plot: {loads} ms")
    for name in ["torque", "torque_table3", "components", "speed", "pressure", "pv", "section_chambers"]:
        assert data(page, name) is not None, name
    assert len(data(page, "section_chambers")["xs"]) == 2
    assert page.locator("text=Pin this run").count() == 1
    page.wait_for_timeout(500)
    page.screenshot(path=str(screenshot_dir / SCREENSHOT), full_page=True)
    assert (screenshot_dir / SCREENSHOT).read_bytes().startswith(b"\x89PNG")
    assert errors == [], errors


def test_pressure_slider_changes_plotted_torque(app_server, new_page, timings):
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    before = peak(page)
    assert page.evaluate(JS_SLIDER, "Inlet pressure, bar (gauge)") == 3.0
    times = []
    load_before = os.getloadavg()
    frames = []
    for _ in range(STEPS):  # 3.0 -> 3.7 bar(g), new parameter sets (not cached), one step each
        times.append(release_to_plot_ms(page, 0, frames=frames))
    assert page.evaluate(JS_SLIDER, "Inlet pressure, bar (gauge)") == pytest.approx(3.0 + 0.1 * STEPS)
    after = peak(page)
    assert after > before
    timings["slider_release_to_plot_ms"] = [round(t) for t in times]
    timings["slider_release_to_plot_median_ms"] = round(statistics.median(times))
    # the same steps timed in the page (no Playwright round trip, no extra frame)
    timings["slider_release_to_painted_frame_ms"] = [round(t) for t in frames]
    timings["slider_release_to_painted_frame_median_ms"] = round(statistics.median(frames))
    assert all(0 < f <= t for f, t in zip(frames, times, strict=True)), (frames, times)
    # the machine's load beside the figure (1, 5, 15 min; 2 cores): timings follow it
    load_after = os.getloadavg()
    timings["load_average_before_after"] = [[round(x, 2) for x in load_before], [round(x, 2) for x in load_after]]
    print(f"slider release to updated plot: {times} ms, median {statistics.median(times):.0f} ms, load {load_after}")
    print(f"slider release to painted frame (in the page): {frames} ms, median {statistics.median(frames):.0f} ms")
    assert errors == [], errors


def test_mouse_drag_then_release(app_server, new_page, timings):
    """Drag the speed slider with the mouse; time from the release to the plot of the released value."""
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    handle = page.locator(".noUi-handle").nth(1)
    box = handle.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.evaluate("""() => { window.__rv = {};
      document.addEventListener('pointerup', () => { window.__rv.t0 = performance.now() },
                                {capture: true, once: true}); }""")
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(1, 11):  # about 2 s of dragging, 40 px to the right
        page.mouse.move(x + 4 * i, y)
        page.wait_for_timeout(200)
    page.mouse.up()
    speed = page.evaluate(JS_SLIDER, "Speed, rev/min")
    assert speed > 240
    page.wait_for_function(
        "s => window.__rv.t0 !== undefined && Bokeh.documents[0].get_model_by_name('torque_figure')"
        ".title.text.includes(`, ${s} rpm,`)",
        arg=speed,
        timeout=30_000,
        polling="raf",
    )
    t1 = page.evaluate("() => new Promise(r => requestAnimationFrame(() => r(performance.now())))")
    ms = t1 - page.evaluate("() => window.__rv.t0")
    timings["mouse_release_to_plot_ms"] = round(ms)
    print(f"mouse drag release to updated plot: {ms:.0f} ms (speed {speed} rpm)")
    assert errors == [], errors


def test_download_gives_plotted_csv(app_server, new_page, tmp_path):
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    plotted = data(page, "components")
    with page.expect_download() as dl:
        page.get_by_role("button", name="CSV: Torque components").click()
    path = tmp_path / "components.csv"
    dl.value.save_as(path)
    assert dl.value.suggested_filename == "torque_components_240rpm_3barg_typeI_fly0kgm2_clr0mm.csv"
    text = path.read_text()
    assert not text.startswith("#")  # a plain CSV (issue 17): the settings are in the file name
    df = pd.read_csv(io.StringIO(text), comment="#")
    assert list(df.columns) == list(plotted.keys())
    for col, values in plotted.items():
        assert df[col].tolist() == pytest.approx(list(values), rel=1e-12, abs=1e-15), col
    assert errors == [], errors


def test_upload_overlays_trace_and_bad_file_is_reported(app_server, new_page, tmp_path):
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    good = ROOT / "measured" / "example_trace.csv"
    page.locator('input[type=file][accept^=".csv"]').set_input_files(str(good))
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('torque_trace').data.torque_Nm.length > 0")
    trace = data(page, "torque_trace")
    expected = pd.read_csv(good, comment="#")
    assert len(trace["torque_Nm"]) == len(expected)
    assert sorted(trace["torque_Nm"]) == pytest.approx(sorted(expected["torque_Nm"]))
    plots = {n: data(page, n) for n in ["torque", "speed", "torque_trace", "speed_trace"]}

    bad = tmp_path / "broken.csv"
    bad.write_text("crank_angle_deg,torque_Nm\n0,0.1\n5,abc\n")
    page.locator('input[type=file][accept^=".csv"]').set_input_files(str(bad))
    message = page.get_by_text("broken.csv was not loaded")
    message.wait_for()
    assert "line 3" in message.inner_text()
    assert {n: data(page, n) for n in plots} == plots
    assert errors == [], errors


def test_parameter_file_loads_and_bad_file_is_reported(app_server, new_page, tmp_path):
    """Advanced → "Load parameter file": a calibrate-style TOML file sets the controls and reruns;
    a bad one is reported (file, line, field) as plain text and changes nothing."""
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    open_advanced(page)
    before = peak(page)
    good = tmp_path / "fit.toml"
    good.write_text("# from rvmodel calibrate\ninlet_cutoff_deg = 150.0\n")
    page.locator('input[type=file][accept^=".toml"]').set_input_files(str(good))
    page.get_by_text("fit.toml: loaded").wait_for()
    page.wait_for_function(
        f"() => Math.max(...Bokeh.documents[0].get_model_by_name('torque').data.output_torque_Nm) != {before}"
    )
    after = data(page, "torque")
    bad = tmp_path / "<b>x<b>.toml"
    bad.write_text("speed_rpm = 240\nmotor_a1 = 5\n")
    page.locator('input[type=file][accept^=".toml"]').set_input_files(str(bad))
    msg = page.get_by_text("Not loaded:")
    msg.wait_for()
    text = msg.inner_text()
    assert ":2:" in text and "motor_a1" in text and "<b>x<b>.toml" in text  # shown literally
    assert data(page, "torque") == after
    assert errors == [], errors


def test_two_browser_contexts_keep_independent_state(app_server, new_page):
    a, errors_a = new_page()
    b, errors_b = new_page()
    open_dashboard(a, app_server.url)
    open_dashboard(b, app_server.url)
    torque_b = data(b, "torque")
    before_a = peak(a)
    for _ in range(5):  # 240 -> 235 rpm on a, one step at a time
        release_to_plot_ms(a, 1, "ArrowLeft")
    assert a.evaluate(JS_SLIDER, "Speed, rev/min") == 235
    assert peak(a) != before_a
    b.wait_for_timeout(300)
    assert b.evaluate(JS_SLIDER, "Speed, rev/min") == 240
    assert data(b, "torque") == torque_b
    assert errors_a == [] and errors_b == []


def test_refused_parameters_notify_and_keep_plots(app_server, new_page):
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    before = data(page, "torque")
    open_advanced(page)
    field = page.get_by_label("Rotor radius, mm")
    field.fill("36")
    field.press("Enter")
    note = page.locator(".notyf__message")
    note.wait_for(timeout=10_000)
    assert "rotor_radius_mm" in note.inner_text()
    assert data(page, "torque") == before
    assert errors == [], errors


def test_player_turns_the_cross_section(app_server, new_page):
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    xs = "JSON.stringify(Array.from(Bokeh.documents[0].get_model_by_name('section_chambers').data.xs[0]))"
    page.evaluate(f"() => {{ window.__x0 = {xs} }}")
    page.locator("button.play").click()
    page.wait_for_function(f"() => {xs} !== window.__x0", timeout=10_000)
    page.locator("button.pause").click()
    cursor = page.evaluate("""() => { for (const m of Bokeh.documents[0].all_models)
        if (m.type === 'Span' && m.dimension === 'height') return m.location; }""")
    assert cursor != 90  # the cursor on the crank-angle plots moved with the player
    assert errors == [], errors


def test_unchanged_stylesheets_are_not_rewritten(app_server, new_page):
    """The page installs the guard that keeps BokehJS from rewriting unchanged stylesheets on every
    paint (app.dashboard.SKIP_UNCHANGED_STYLESHEET_JS): the same text keeps the sheet, new text is written."""
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    result = page.evaluate("""() => {
      const S = Bokeh.require("core/dom").InlineStyleSheet;
      const sheet = new S(":host { left: 1px; }");
      const node = sheet.el.firstChild;
      sheet.replace(":host { left: 1px; }");
      const kept = sheet.el.firstChild === node;
      sheet.replace(":host { left: 2px; }");
      return {installed: S.prototype._update.rvmodel_skips_unchanged === true, kept,
              written: sheet.el.textContent.includes("2px")};
    }""")
    assert result == {"installed": True, "kept": True, "written": True}, result
    assert errors == [], errors
