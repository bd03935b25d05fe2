"""The dashboard in a real browser under hostile input: injection files, oversized uploads,
re-uploads and quick key presses (Playwright with Debian's chromium, like test_browser.py)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import pytest
from test_browser import JS_SLIDER, data, open_dashboard

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[1]
FUZZ = ROOT / "tests" / "data" / "fuzz"
EVIL_NAME = "<details open ontoggle=alert(7)>x.csv"
JS_MARKUP = """() => {
  // elements the injected markup would create, anywhere in the page (shadow roots included)
  const found = [];
  const walk = root => {
    for (const el of root.querySelectorAll('*')) {
      if (['IFRAME', 'DETAILS', 'SCRIPT', 'IMG'].includes(el.tagName)
          && el.closest('.bk-panel-models-markup-HTML, .markdown, div'))
        if (el.tagName !== 'SCRIPT' || (el.textContent || '').includes('alert')) found.push(el.tagName);
      if (el.shadowRoot) walk(el.shadowRoot);
    }
  };
  walk(document);
  return found;
}"""
JS_TITLE = """() => {
  for (const m of Bokeh.documents[0].all_models)
    if (m.type === 'Title' && m.text && m.text.startsWith('Output torque:')) return m.text;
  return null;
}"""


def _dialogs(page):
    seen = []
    page.on("dialog", lambda d: (seen.append(d.message), d.dismiss()))
    return seen


def _upload_message(page):
    return page.locator("[class*=alert]").filter(has_text="was not loaded")


def test_injection_uploads_show_text_and_run_nothing(app_server, new_page, tmp_path):
    page, errors = new_page()
    dialogs = _dialogs(page)
    open_dashboard(page, app_server.url)
    file_input = page.locator("input[type=file][accept*='.csv']")

    file_input.set_input_files(str(FUZZ / "inject_header.csv"))
    message = page.get_by_text("inject_header.csv was not loaded")
    message.wait_for()
    text = message.inner_text()
    assert '<iframe srcdoc="<script>parent.alert(document.domain)</script>"></iframe>' in text, text

    file_input.set_input_files(str(FUZZ / "inject_cell.csv"))
    page.get_by_text("inject_cell.csv was not loaded").wait_for()
    assert "<img src=x onerror=alert(1)>" in page.get_by_text("inject_cell.csv was not loaded").inner_text()

    evil = tmp_path / EVIL_NAME
    shutil.copy(ROOT / "measured" / "example_trace.csv", evil)
    file_input.set_input_files(str(evil))
    shown = page.get_by_text(f"{EVIL_NAME}:")
    shown.wait_for()
    assert EVIL_NAME in shown.inner_text()

    page.wait_for_timeout(500)  # give an injected handler (ontoggle, onerror) the time to fire
    assert dialogs == []
    assert page.evaluate(JS_MARKUP) == []
    assert errors == [], errors


def test_the_same_file_can_be_uploaded_again(app_server, new_page):
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    good = str(ROOT / "measured" / "example_trace.csv")
    has_trace = "() => Bokeh.documents[0].get_model_by_name('torque_trace').data.torque_Nm.length > 0"
    page.locator("input[type=file][accept*='.csv']").set_input_files(good)
    page.wait_for_function(has_trace)
    page.get_by_role("button", name="Remove trace").click()
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('torque_trace').data.torque_Nm.length === 0")
    page.locator("input[type=file][accept*='.csv']").set_input_files(good)
    page.wait_for_function(has_trace, timeout=10_000)
    assert errors == [], errors


def test_oversized_upload_gets_a_message_and_the_session_lives(app_server, new_page, tmp_path):
    # on the old main an upload over ~20 MB closed the websocket without a word
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    big = tmp_path / "big.csv"
    big.write_bytes(b"crank_angle_deg,torque_Nm\n" + b"0,1\n" * (20 * 2**20 // 4))
    page.locator("input[type=file][accept*='.csv']").set_input_files(str(big))
    page.get_by_text("larger than the 5 MB limit").wait_for(timeout=60_000)
    # still alive: a slider still updates the plot
    before = data(page, "torque")["output_torque_Nm"]
    handle = page.locator(".noUi-handle").nth(0)
    handle.focus()
    page.keyboard.press("ArrowLeft")
    page.wait_for_function(
        "b => JSON.stringify(Bokeh.documents[0].get_model_by_name('torque').data.output_torque_Nm) !== b",
        arg=__import__("json").dumps(before),
        timeout=30_000,
    )
    assert [e for e in errors if "websocket" in e.lower()] == [], errors


def test_quick_key_presses_end_with_plot_and_slider_on_the_same_value(app_server, new_page):
    # on the old main seven quick presses left the slider at 251 rpm and the plot at 254 rpm
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    handle = page.locator(".noUi-handle").nth(1)  # speed
    handle.focus()
    for _ in range(7):
        page.keyboard.press("ArrowRight", delay=5)
    deadline = time.time() + 30
    slider = title = None
    while time.time() < deadline:
        page.wait_for_timeout(300)
        slider = page.evaluate(JS_SLIDER, "Speed, rev/min")
        title = page.evaluate(JS_TITLE)
        busy = page.get_by_text("computing…").count() > 0
        if not busy and title and f", {slider:g} rpm," in title:
            break
    assert slider == 247.0, slider
    assert title is not None and ", 247 rpm," in title, (slider, title)
    assert errors == [], errors
