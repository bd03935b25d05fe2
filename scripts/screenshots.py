"""Make the documentation's screenshots and the dashboard's response times, on purpose.

Usage (in the set-up virtual environment, with chromium installed)::

    python scripts/screenshots.py            # writes docs/dashboard.png, docs/paper.png,
                                             # docs/studies.png, docs/dashboard_timings.json
    python scripts/screenshots.py --out DIR  # somewhere else

It runs the browser tests that take them (tests/test_browser.py, tests/test_paper.py and the
Studies tab's test of tests/test_studies.py) with ``RVMODEL_SCREENSHOTS`` set to the folder;
a plain test run saves them in its temporary folder and changes no tracked file. The
timings follow the machine's load (written beside them as ``load_average_before_after``):
make them on an idle machine.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = [
    "tests/test_browser.py::test_page_loads_without_errors_and_screenshot",
    "tests/test_browser.py::test_pressure_slider_changes_plotted_torque",
    "tests/test_browser.py::test_mouse_drag_then_release",
    "tests/test_paper.py::test_index_html_opens_without_errors_and_screenshot",
    "tests/test_studies.py::test_browser_study_heat_map_and_click",
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs", help="folder to write to (default: docs/)")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, RVMODEL_SCREENSHOTS=str(out), CI="true")  # CI: fail rather than skip without chromium
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *TESTS], cwd=ROOT, env=env)
    if proc.returncode == 0:
        for p in sorted(out.glob("*.png")) + sorted(out.glob("dashboard_timings.json")):
            print(f"wrote {p}")
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
