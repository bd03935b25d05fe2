"""The "Load parameter file" upload in a real browser (issue 18: N1, N7): a hostile file's
one-line message replaces the previous one and the session lives (Playwright, chromium)."""

from __future__ import annotations

import json

import pytest
from test_browser import JS_FIND_FILE_INPUT, data, open_advanced, open_dashboard

pytestmark = pytest.mark.browser


def test_bad_parameter_files_replace_the_message_and_the_session_lives(app_server, new_page, tmp_path):
    # on the old main a 1000-deep array gave a RecursionError in the callback: the previous
    # file's message stayed; a 32 kB dotted key blocked the event loop 3.5 s (and took 1 GB)
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    open_advanced(page)
    upload = page.locator("input[type=file][accept*='.toml']")
    good = tmp_path / "good.toml"
    good.write_text("speed_rpm = 150\n")
    upload.set_input_files(str(good))
    page.get_by_text("good.toml: loaded").wait_for(state="attached", timeout=60_000)
    files = {
        "nested.toml": "speed_rpm = 120\nx = " + "[" * 1000 + "]" * 1000 + "\n",
        "dotted.toml": ".".join(["a"] * 2000) + " = 1\n",
        "bigint.toml": "speed_rpm = " + "9" * 400 + "\n",
    }
    expected = {"nested.toml": ":2: arrays or inline tables nested", "dotted.toml": ":1: a dotted key",
                "bigint.toml": ":1: a number of 400 digits"}  # fmt: skip
    for name, text in files.items():
        path = tmp_path / name
        path.write_text(text)
        upload.set_input_files(str(path))
        page.get_by_text(f"Not loaded: {name}{expected[name]}").wait_for(state="attached", timeout=60_000)
        assert page.get_by_text("good.toml: loaded").count() == 0
    # the same file again: read again (its message shown again after another one)
    upload.set_input_files(str(good))
    page.get_by_text("good.toml: loaded").wait_for(state="attached", timeout=60_000)
    assert [e for e in errors if "websocket" in e.lower()] == [], errors


@pytest.mark.parametrize("kind", ["trace", "params"])
def test_a_100_mb_upload_gets_a_message_and_the_session_lives(app_server, new_page, tmp_path, kind):
    # on the old main a 100 MB upload closed the websocket without a word (over the
    # 64 MiB message limit): the page checks the size before the file is read
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    big = tmp_path / ("big.csv" if kind == "trace" else "big.toml")
    with open(big, "wb") as f:
        f.truncate(100 * 2**20)  # sparse: 100 MB without writing them
    accept = ".csv" if kind == "trace" else ".toml"
    if kind == "params":
        open_advanced(page)
    page.locator(f"input[type=file][accept*='{accept}']").set_input_files(str(big))
    expected = "larger than the 5 MB limit" if kind == "trace" else "Not loaded: big.toml: larger than 65536 bytes"
    page.get_by_text(expected).wait_for(state="attached", timeout=60_000)
    # still alive: a slider still updates the plot
    before = data(page, "torque")["output_torque_Nm"]
    handle = page.locator(".noUi-handle").nth(0)
    handle.focus()
    page.keyboard.press("ArrowLeft")
    page.wait_for_function(
        "b => JSON.stringify(Bokeh.documents[0].get_model_by_name('torque').data.output_torque_Nm) !== b",
        arg=json.dumps(before),
        timeout=30_000,
    )
    assert [e for e in errors if "websocket" in e.lower()] == [], errors


def test_a_file_input_shown_later_is_guarded_from_the_first_press(app_server, new_page):
    # the Advanced card's upload is rendered when the card opens: the size guard must watch it
    # before its file dialog can open, not only at its next 400 ms scan
    page, errors = new_page()
    open_dashboard(page, app_server.url)
    open_advanced(page)
    guarded_by_press = page.evaluate(
        f"""() => {{
      {JS_FIND_FILE_INPUT}
      const input = findFileInput(".toml")
      delete input.rvmodelGuard  // as if the periodic scan had not reached it yet
      document.body.dispatchEvent(new PointerEvent("pointerdown", {{bubbles: true, composed: true}}))
      return input.rvmodelGuard === true
    }}"""
    )
    assert guarded_by_press
    assert errors == [], errors
