"""The dashboard is declared, not written out: widgets from rvmodel's parameter declarations,
plots from tables of series with one overlay helper, the drawing from rvmodel.section."""

from __future__ import annotations

import ast
import sys
from dataclasses import fields
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import rvmodel  # noqa: E402
from app import state as app_state  # noqa: E402
from app.dashboard import Dashboard  # noqa: E402
from rvmodel.parameters import MAIN, Control  # noqa: E402

DESCRIBE = {d["name"]: d for d in rvmodel.Parameters.describe()}


@pytest.fixture(scope="module")
def dash():
    return Dashboard()


# --- widgets from the declarations ------------------------------------------------------------
def test_every_declared_control_has_its_widget(dash):
    """Each field with a Control gets a widget with the declared range, step and unit; no others."""
    declared = rvmodel.Parameters.controls()
    assert declared, "rvmodel declares the dashboard's controls"
    main = {n for n, c in declared.items() if c.group == MAIN}
    assert set(dash.controls.widgets) == main
    assert set(dash.controls.advanced_widgets) == set(declared) - main
    for name, c in declared.items():
        assert isinstance(c, Control)
        d = DESCRIBE[name]
        default = getattr(rvmodel.Parameters(), name)
        if c.group == MAIN:
            w = dash.controls.widgets[name]
            assert w.label == c.label
            if isinstance(default, float):
                assert (w.start, w.end, w.step, w.format) == (*c.soft, c.step, c.format), name
            else:
                assert sorted(w.options.values()) == sorted(d["choices"]), name
            continue
        w = dash.controls.advanced_widgets[name]
        unit = d["unit"]
        assert w.label == (name if unit in ("-", "") else f"{name} ({unit})"), name
        if isinstance(default, bool):
            assert type(w).__name__ == "Checkbox", name
        elif isinstance(default, str):
            assert list(w.options) == list(d["choices"]), name
            assert d["allowed"] in w.description
        else:
            assert w.step == c.step, name
            assert w.placeholder == f"{c.soft[0]:g} … {c.soft[1]:g}", name
            assert f"Unit: {unit}." in w.description and d["allowed"] in w.description, name


def test_state_parameters_follow_the_declarations():
    """The state holds exactly the declared fields: main ranges as bounds, advanced ones as soft bounds."""
    declared = rvmodel.Parameters.controls()
    assert set(app_state.MODEL_FIELDS) == set(declared)
    cls = app_state.DashboardState
    for name, c in declared.items():
        prm = cls.param[name]
        if c.soft is not None:
            bounds = prm.bounds if c.group == MAIN else prm.softbounds
            assert tuple(bounds) == c.soft, name
            assert prm.step == c.step, name
    # a Control on a field the page cannot show would be a declaration without a widget
    assert all(f.metadata["control"] is None or f.name in declared for f in fields(rvmodel.Parameters))


def test_app_declares_no_parameter_itself():
    """No field name of Parameters is given a param declaration, range or step in app/ by hand."""
    names = {f.name for f in fields(rvmodel.Parameters)}
    for path in (ROOT / "app").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", "") in ("Number", "Selector", "Boolean"):
                owner = getattr(node.func.value, "id", "")
                parent_assign = [
                    n
                    for n in ast.walk(tree)
                    if isinstance(n, ast.Assign) and node in ast.walk(n.value) and len(n.targets) == 1
                ]
                targets = {getattr(a.targets[0], "id", None) for a in parent_assign}
                assert owner != "param" or not (targets & names), (path.name, targets & names)
    text = (ROOT / "app" / "state.py").read_text()
    assert "softbounds=(" not in text and "AdvancedField" not in text
