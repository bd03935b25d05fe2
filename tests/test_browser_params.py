"""The "Load parameter file" upload in a real browser (issue 18: N1, N7): a hostile file's
one-line message replaces the previous one and the session lives (Playwright, chromium)."""

from __future__ import annotations

import pytest
from test_browser import open_dashboard

pytestmark = pytest.mark.browser


def test_bad_parameter_files_replace_the_message_and_the_session_lives(app_server, new_page, tmp_path):
    # on the old main a 1000-deep array gave a RecursionError in the callback: the previous
    # file's message stayed; a 32 kB dotted key blocked the event loop 3.5 s (and took 1 GB)
    page, errors = new_page()
    open_dashboard(page, app_server.url)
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
