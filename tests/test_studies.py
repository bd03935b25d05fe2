"""The dashboard's Studies view (app/studies.py): the request bound, a background sweep on the
process pool or on Dask (RVMODEL_DASK_SCHEDULER), cancelling stops the tasks, a click opens
the point in the single-run view; and in the browser: a 2 x 3 study to a heat map and a click."""

from __future__ import annotations

import io
import re
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import queued_tasks

from app import studies
from app.dashboard import Dashboard
from app.state import DashboardState

ROOT = Path(__file__).resolve().parents[1]
SCREENSHOT = "studies.png"  # in conftest.screenshot_dir (docs/ by scripts/screenshots.py)


def _local():
    return {"workers": 1}


def _wait(state, timeout=120):
    state.thread.join(timeout)
    assert not state.thread.is_alive()


def _new_state(**params):
    return studies.StudyState(studies.study_fields(DashboardState), run_engine=_local, **params)


def test_a_request_is_bounded_and_checked():
    s = _new_state(n1=21, n2=20)
    with pytest.raises(ValueError, match="420 points requested; a study runs at most 400"):
        s.axes()
    assert not s.start(DashboardState().parameters())
    assert s.message.startswith("Not started: 420 points") and not s.running
    s = _new_state(param2="inlet_pressure_bar_g")
    with pytest.raises(ValueError, match="two different parameters"):
        s.axes()
    s = _new_state(param2=studies.NONE, n1=400)
    assert len(s.axes()["inlet_pressure_bar_g"]) == 400
    s.bounds = {"speed_rpm": (60.0, 1200.0)}
    s.param.update(param1="speed_rpm", start1=60.0, stop1=2000.0)
    with pytest.raises(ValueError, match="speed_rpm: the single-run view takes 60 to 1200"):
        s.axes()


def test_study_runs_in_the_background_and_gives_the_table():
    s = _new_state(start1=2.0, stop1=3.0, n1=2, start2=120.0, stop2=360.0, n2=3)
    seen = []
    s.param.watch(lambda e: seen.append(e.new), "done")
    assert s.start(DashboardState().parameters())
    assert s.running
    _wait(s)
    assert not s.running and s.done == 6 and s.failed == 0 and s.message == "Done: 6 points, 0 failed."
    assert seen[-1] == 6 and len(seen) >= 2  # progress arrived point by point
    frame = s.frame()
    assert frame["x"].tolist() == [2, 2, 2, 3, 3, 3] and frame["y"].tolist() == [120, 240, 360] * 2
    assert np.isfinite(frame["peak_output_torque_Nm"]).all()
    assert s.point(4) == {"inlet_pressure_bar_g": 3.0, "speed_rpm": 240.0}
    table = pd.read_csv(io.StringIO(s.csv()), comment="#")
    assert table["peak_output_torque_Nm"].tolist() == pytest.approx(frame["peak_output_torque_Nm"].tolist())
    assert s.csv().startswith("# rvmodel dashboard: study\n# rvmodel sweep")


def _cancel_after(s, n, timeout=120):
    deadline = time.time() + timeout
    while s.done < n and time.time() < deadline:
        time.sleep(0.02)
    s.cancel()
    _wait(s)


def test_cancelled_study_on_the_process_pool_stops_its_tasks():
    s = studies.StudyState(studies.study_fields(DashboardState), param1="speed_rpm", start1=100.0, stop1=400.0,
                           n1=200, param2=studies.NONE)  # fmt: skip
    assert s.start(DashboardState().parameters())
    _cancel_after(s, 2)
    assert s.message.startswith("Cancelled:") and not s.running
    done = s.done
    assert 2 <= done < 40
    assert (s.table["status"] == "cancelled").sum() == 200 - done
    # the shared pool's queue holds nothing of it: the next study starts at once
    assert queued_tasks(studies.engine()["executor"]) == 0
    s.param.update(n1=2)
    assert s.start(DashboardState().parameters())
    _wait(s)
    assert s.done == 2


def test_cancelled_study_on_dask_stops_its_tasks(monkeypatch):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:  # fmt: skip
        monkeypatch.setenv(studies.DASK_ENV, cluster.scheduler_address)
        assert "Dask cluster at tcp://127.0.0.1:" in studies.engine_name()
        client = studies.engine()["client"]
        assert client.scheduler.address == cluster.scheduler_address
        s = studies.StudyState(studies.study_fields(DashboardState), param1="speed_rpm", start1=100.0,
                               stop1=400.0, n1=200, param2=studies.NONE)  # fmt: skip
        assert s.start(DashboardState().parameters())
        _cancel_after(s, 2)
        done = s.done
        assert 2 <= done < 60 and s.table.attrs["cancelled"]
        deadline = time.time() + 10

        def tasks():
            return client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))

        while tasks() and time.time() < deadline:
            time.sleep(0.05)
        assert tasks() == 0  # nothing left queued or held on the cluster
        time.sleep(0.5)
        assert s.done == done
        client.close()


def test_a_click_opens_the_point_in_the_single_run_view():
    db = Dashboard()
    view = db.studies
    view.state._engine = _local
    view.state.param.update(start1=2.0, stop1=3.0, n1=2, start2=120.0, stop2=360.0, n2=3)
    db.tabs.active = 1
    view.start()
    _wait(view.state)
    assert len(view.source.data["x"]) == 6
    assert np.isfinite(view.source.data["peak_output_torque_Nm"]).all()
    assert [f.name for f, *_ in view._figures] == ["study_peak_output_torque_Nm", "study_mean_output_torque_Nm"]
    mapper = view._figures[0][2]
    assert mapper.low == pytest.approx(np.min(view.source.data["peak_output_torque_Nm"]))
    view.source.selected.indices = [5]  # what a tap in the browser sends
    assert (db.state.inlet_pressure_bar_g, db.state.speed_rpm) == (3.0, 360.0)
    assert db.state.result.params.speed_rpm == 360.0
    assert db.tabs.active == 0
    assert view.source.selected.indices == []


def test_one_parameter_draws_lines_and_exports_csv():
    db = Dashboard()
    view = db.studies
    view.state._engine = _local
    view.state.param.update(param1="speed_rpm", param2=studies.NONE)
    assert (view.state.start1, view.state.stop1) == (60.0, 1200.0)  # a new parameter: the slider's range
    assert view.inputs["n2"].disabled
    view.state.param.update(start1=150.0, stop1=450.0, n1=3, outputs=["shaft_power_W"])
    view.start()
    _wait(view.state)
    ((fig, out, mapper),) = view._figures
    assert out == "shaft_power_W" and mapper is None
    kinds = sorted(type(r.glyph).__name__ for r in fig.renderers)
    assert kinds == ["Line", "Scatter"]
    assert fig.xaxis.axis_label == "Speed, rev/min"
    assert not view.download.disabled
    text = view._csv_file().read()
    assert view.download.filename == "study_speed_rpm.csv"
    table = pd.read_csv(io.StringIO(text), comment="#")
    assert table["speed_rpm"].tolist() == [150.0, 300.0, 450.0]
    assert table["shaft_power_W"].tolist() == pytest.approx(view.source.data["shaft_power_W"].tolist())
    view.source.selected.indices = [0]
    assert db.state.result.params.speed_rpm == 150.0


def test_messages_are_escaped():
    db = Dashboard()
    view = db.studies
    view.state.param.update(message="<img src=x onerror=alert(1)>", first_error="<b>bold</b>", total=3)
    assert "<img" not in view.status.object and "&lt;img src=x onerror=alert(1)&gt;" in view.status.object
    assert "&lt;b&gt;bold&lt;/b&gt;" in view.status.object


# --- in the browser -------------------------------------------------------------------------
JS_STUDY = "() => { const s = Bokeh.documents[0].get_model_by_name('study'); return s ? s.data : null }"


@pytest.mark.browser
def test_browser_study_heat_map_and_click(app_server, new_page, screenshot_dir):
    from test_browser import open_dashboard

    page, errors = new_page(viewport={"width": 1600, "height": 1100})
    open_dashboard(page, app_server.url)
    page.locator(".bk-tab", has_text="Studies").click()
    page.get_by_text(f"At most {studies.MAX_POINTS} points per study").wait_for()

    def fill(cls, value):
        box = page.locator(f".{cls} input")
        box.fill(str(value))
        box.press("Enter")

    fill("study-start1", 2)
    fill("study-stop1", 3)
    fill("study-n1", 2)
    fill("study-start2", 120)
    fill("study-stop2", 360)
    fill("study-n2", 3)
    page.get_by_role("button", name="Run study").click()
    page.get_by_text(re.compile(r"^\d / 6$")).wait_for(timeout=60_000)  # progress: "k / 6 points"
    assert page.locator(".study-progress progress").is_visible()
    page.wait_for_function(
        "() => { const s = Bokeh.documents[0].get_model_by_name('study');"
        " return s && s.data.status.filter(v => v === 'ok').length === 6 }",
        timeout=120_000,
    )
    page.get_by_text("Done: 6 points, 0 failed.").wait_for(timeout=10_000)
    data = page.evaluate(JS_STUDY)
    page.locator(".bk-tab.bk-active", has_text="Studies").wait_for(timeout=1_000)
    assert data["x"] == [2, 2, 2, 3, 3, 3] and data["y"] == [120, 240, 360] * 2
    page.wait_for_timeout(500)
    page.screenshot(path=str(screenshot_dir / SCREENSHOT))
    # click the heat-map cell (2 bar(g), 360 rpm) where the browser draws it
    xy = page.evaluate("""() => {
      const fig = Bokeh.documents[0].get_model_by_name('study_peak_output_torque_Nm');
      const views = [];
      const walk = v => { views.push(v); for (const c of (v.child_views || [])) walk(c) };
      for (const v of Object.values(Bokeh.index)) walk(v);
      const view = views.find(v => v.model === fig);
      const r = view.canvas_view.el.getBoundingClientRect();
      return [r.left + view.frame.x_scale.compute(2.0), r.top + view.frame.y_scale.compute(360.0)];
    }""")
    page.mouse.click(*xy)
    page.wait_for_function(
        "() => Bokeh.documents[0].get_model_by_name('torque_figure').title.text.includes('360 rpm, 2 bar(g)')"
        " && Bokeh.documents[0].get_model_by_name('torque').data.output_torque_Nm.length === 361",
        timeout=30_000,
    )
    page.locator(".bk-tab.bk-active", has_text="Single run").wait_for(timeout=5_000)
    assert errors == [], errors


@pytest.mark.browser
def test_browser_other_sessions_keep_working_and_cancel_stops(app_server, new_page):
    from test_browser import open_dashboard, release_to_plot_ms
    from test_browser_classroom import choose, wait_title

    a, errors_a = new_page()
    b, errors_b = new_page()
    open_dashboard(a, app_server.url)
    open_dashboard(b, app_server.url)
    # points slow enough that the study is still running at the cancel: 400 points (the most a
    # study takes) around a 0.02 mm slot clearance, 25-60 ms each; rigid points from the table
    # start cost 5-10 ms, and a 180-point rigid study was seen to end before the cancel
    choose(a, "Slot clearance, mm", 0.02, type_="Slider")
    wait_title(a, "clearance 0.02 mm")
    a.locator(".bk-tab", has_text="Studies").click()
    a.locator(".study-n1 input").fill("200")
    a.locator(".study-n1 input").press("Enter")
    a.locator(".study-n2 input").fill("2")
    a.locator(".study-n2 input").press("Enter")
    a.get_by_role("button", name="Run study").click()
    a.get_by_text(re.compile(r"^[1-9]\d* / 400$")).wait_for(timeout=60_000)  # points are arriving
    # meanwhile another session's single run answers a slider as usual
    ms = release_to_plot_ms(b, 1)
    print(f"slider release to plot in another session while a study runs: {ms:.0f} ms")
    assert ms < 10_000
    a.get_by_role("button", name="Cancel").click()
    a.get_by_text(re.compile(r"Cancelled: \d+ of 400 points run")).wait_for(timeout=30_000)
    done = a.evaluate("() => Bokeh.documents[0].get_model_by_name('study').data.status.filter(s => s === 'ok').length")
    print(f"cancelled after {done} of 400 points")
    assert 0 < done < 400
    a.wait_for_timeout(1500)
    again = a.evaluate("() => Bokeh.documents[0].get_model_by_name('study').data.status.filter(s => s === 'ok').length")
    assert again == done  # nothing more arrives after the cancel
    assert a.locator("button", has_text="Run study").is_enabled()
    assert errors_a == [] and errors_b == []


def test_a_broken_pool_is_replaced(monkeypatch):
    """A pool worker killed under a running study: the study says so, the next one gets a new pool."""
    import os
    import signal

    fair = studies.fair_pool()
    s = studies.StudyState(studies.study_fields(DashboardState), param1="speed_rpm", start1=100.0, stop1=400.0,
                           n1=100, param2=studies.NONE)  # fmt: skip
    assert s.start(DashboardState().parameters())
    deadline = time.time() + 60
    while s.done < 1 and time.time() < deadline:
        time.sleep(0.02)
    first = fair._pool  # the process pool under the sessions' fair shares
    os.kill(next(iter(first._processes)), signal.SIGKILL)
    _wait(s)
    assert s.message.startswith("The study failed: BrokenProcessPool")
    assert fair._pool is not first
    s.param.update(n1=2)
    assert s.start(DashboardState().parameters())
    _wait(s)
    assert s.done == 2 and s.message == "Done: 2 points, 0 failed."
