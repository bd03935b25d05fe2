"""``rvmodel paper``: every listed file, the dashboard's columns, the headers, and the standalone
page in headless chromium (no console errors, no network; the screenshot goes to
conftest.screenshot_dir: docs/paper.png by ``python scripts/screenshots.py``)."""

from __future__ import annotations

import functools
import http.server
import re
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rvmodel.cli import main
from rvmodel.io.measured import load_table3
from rvmodel.io.safe_write import write_atomic
from rvmodel.studies import paper

ROOT = Path(__file__).resolve().parents[1]
SCREENSHOT = "paper.png"  # in conftest.screenshot_dir
EXPECTED = (
    ["table3.csv", "README.md", "index.html"]
    + [f"fig{n:02d}{x}.csv" for n in (6, 7, 8) for x in "abcdef"]
    + [f"fig10{x}.csv" for x in "abcd"]
    + ["fig11.csv", "fig12a.csv", "fig12b.csv"]
)


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    folder = tmp_path_factory.mktemp("paper") / "paper"  # created by the command
    assert main(["paper", "--out", str(folder)]) == 0
    return folder


def _read(path):
    text = path.read_text()
    header = dict(re.findall(r"^# ([\w.]+) = (.*)$", text, flags=re.M))
    return header, pd.read_csv(path, comment="#")


def test_every_listed_file_is_written(out):
    assert sorted(p.name for p in out.iterdir()) == sorted(EXPECTED)
    readme = (out / "README.md").read_text()
    for name in EXPECTED:
        if name != "README.md":
            assert f"`{name}`" in readme, name


def test_panels_have_the_dashboards_columns_and_headers(out):
    from app.views import ComponentsPlot, SpeedPlot, TorquePlot

    components = ("crank_angle_deg",) + tuple(s[0] for s in ComponentsPlot.SERIES)
    for letter, case in zip("abcdef", load_table3().to_dict(orient="records"), strict=True):
        for fig, cols in (("06", TorquePlot.COLS), ("07", components), ("08", SpeedPlot.COLS)):
            header, df = _read(out / f"fig{fig}{letter}.csv")
            assert tuple(df.columns) == tuple(cols), (fig, letter)
            assert len(df) == 361 and df["crank_angle_deg"].iloc[-1] == 360
            assert header["figure"] == str(int(fig)) and header["panel"] == letter
            assert float(header["speed_rpm"]) == case["speed_rpm"]
            assert float(header["inlet_pressure_bar_g"]) == case["inlet_bar_g"]
        header, df = _read(out / f"fig06{letter}.csv")
        assert float(header["table3_measured_peak_Nm"]) == case["measured_peak_Nm"]
        assert float(header["table3_paper_peak_Nm"]) == case["paper_peak_Nm"]
    header, df = _read(out / "fig10d.csv")
    assert list(df.columns) == ["crank_angle_deg"] + [f"gas_torque_Nm_{b:g}barg" for b in paper.FIG10_INLET_BAR_G]
    assert header["speed_rpm"] == "600.0" and "inlet_pressure_bar_g" not in header  # the varying field
    # more inlet pressure, more expansion torque
    peaks = df.drop(columns="crank_angle_deg").max().to_numpy()
    assert (peaks[1:] > peaks[:-1]).all()
    header, df = _read(out / "fig11.csv")
    assert list(df.columns) == [
        "crank_angle_deg",
        "output_torque_Nm_flywheel_0kgm2",
        "output_torque_Nm_flywheel_0.002kgm2",
    ]
    assert header["run_flywheel_0.002kgm2"].endswith("flywheel 0.002 kg m²")
    assert not np.allclose(df.iloc[:, 1], df.iloc[:, 2])  # two different runs, not one twice
    header, df = _read(out / "fig12b.csv")
    assert header["variant"] == "II" and tuple(df.columns) == components


def test_table3_matches_validate(out):
    from rvmodel.studies.validation import validate

    _, df = _read(out / "table3.csv")
    expected = validate()
    assert list(df.columns) == list(expected.columns)
    assert df["model_peak_Nm"].to_numpy() == pytest.approx(expected["model_peak_Nm"].to_numpy(), rel=1e-5)


@pytest.fixture
def served(out):
    """The output folder over HTTP on 127.0.0.1 (the browser fixtures admit only loopback hosts)."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(out))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_port}/index.html"
    server.shutdown()
    server.server_close()


@pytest.mark.browser
def test_index_html_opens_without_errors_and_screenshot(served, new_page, screenshot_dir):
    page, errors = new_page(viewport={"width": 1400, "height": 1000})
    page.goto(served)
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length === 1", timeout=30_000)
    doc = "Bokeh.documents[0]"
    names = [p.name for p in paper.PANELS]
    found = page.evaluate(f"names => names.filter(n => {doc}.get_model_by_name(n) !== null)", names)
    assert found == names
    assert page.evaluate(f"() => {doc}.get_model_by_name('fig06a_data').data.output_torque_Nm.length") == 361
    assert page.locator("text=Table 3: peak output torque").count() == 1
    legend = page.evaluate(f"""() => {{ const f = {doc}.get_model_by_name('fig06a');
        const leg = f.center.find(m => m.type === 'Legend'); return leg.items.map(i => i.label.value) }}""")
    assert "measured peak 0.540 N·m" in legend and "paper's model peak 0.731 N·m" in legend
    # every figure painted: one canvas per plot
    page.wait_for_timeout(1000)
    assert page.locator("canvas").count() >= len(names)
    write_atomic(screenshot_dir / SCREENSHOT, page.screenshot(full_page=True))  # PNG bytes through the one safe-write path
    assert errors == [], errors
    assert errors.blocked == []  # standalone: nothing fetched from outside
