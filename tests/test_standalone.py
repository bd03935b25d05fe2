"""The project stands on its own: a short README, no links out of the repository, generated docs.

The documentation build itself (warnings as errors, no page loading anything from another host)
is a CI step: ``bash scripts/docs.sh --browser`` (``.ci/run``).
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README_LIMIT = 12 * 1024
TEXT_SUFFIXES = {".py", ".md", ".txt", ".toml", ".cfg", ".ini", ".sh", ".json", ".csv", ".yml", ".yaml",
                 ".html", ".js", ".css", ".rst", ""}  # fmt: skip


def _generated():
    spec = importlib.util.spec_from_file_location("docs_generated", DOCS / "_ext" / "generated.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _tracked_text_files() -> list[Path]:
    names = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True)
    out = []
    for name in names.stdout.splitlines():
        path = ROOT / name
        if path.suffix.lower() in TEXT_SUFFIXES and path.is_file():
            try:
                out.append((path, path.read_text(encoding="utf-8")))
            except UnicodeDecodeError:
                continue
    return out


def test_readme_is_a_short_front_page():
    size = len((ROOT / "README.md").read_bytes())
    assert size <= README_LIMIT, f"README.md is {size} bytes, more than {README_LIMIT}: move detail into docs/"


def test_readme_keeps_the_two_commands():
    readme = (ROOT / "README.md").read_text()
    assert ". scripts/venv.sh && pip install -q -e . && panel serve app" in readme
    assert "bash scripts/test.sh" in readme


#: Paths out of the repository: a parent folder, or the folders the project was written beside.
OUTSIDE = re.compile(r"(?<![\w.])\.\./|" + "|".join(["/wo" + "rk/", "shared" + "/spec", "shared" + "/seed"]))
#: A name that looks like a document of ours: a Markdown (or reST) file name, with its folders.
FILE_NAME = re.compile(r"(?<![\w/.-])((?:[\w-]+/)*\w[\w-]*\.(?:md|rst))\b")
#: An address whose "host" is a file name, as a Markdown renderer makes of a bare document name.
FILE_HOST = re.compile(r"https?://[\w.-]+\.(?:md|rst|py|txt|toml|csv|json)\b", re.I)


def test_no_tracked_file_points_outside_the_repository():
    bad = []
    for path, text in _tracked_text_files():
        for n, line in enumerate(text.splitlines(), 1):
            if OUTSIDE.search(line):
                bad.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:120]}")
    assert not bad, "links or paths out of the repository:\n" + "\n".join(bad)


def test_every_cited_document_is_in_the_repository():
    _generated().write_all()  # the pages the docs build generates (docs/_generated/) count as present
    bad = []
    for path, text in _tracked_text_files():
        for n, line in enumerate(text.splitlines(), 1):
            for m in FILE_HOST.finditer(line):
                bad.append(f"{path.relative_to(ROOT)}:{n}: {m.group(0)} is a file name, not an address")
            for m in FILE_NAME.finditer(line):
                name = m.group(1)
                bases = (path.parent, ROOT, DOCS, DOCS / "_generated")
                if not any((b / name).exists() for b in bases):
                    bad.append(f"{path.relative_to(ROOT)}:{n}: {name} is not a file of this repository")
    assert not bad, "citations of documents the repository does not have:\n" + "\n".join(bad)


def test_parameter_table_lists_every_parameter():
    from rvmodel import Parameters

    table = _generated().parameters_md()
    rows = [line for line in table.splitlines() if line.startswith("| `")]
    listed = [re.match(r"\| `([^`]+)`", row).group(1) for row in rows]
    names = [d["name"] for d in Parameters.describe()]
    assert listed == names, f"missing from the parameter table: {sorted(set(names) - set(listed))}"
    assert "(model-s1)=" in (DOCS / "model.md").read_text() and "_generated/parameters.md" in (
        DOCS / "model.md"
    ).read_text()


def test_cli_reference_lists_every_command_and_option():
    import argparse

    from rvmodel.cli import build_parser

    text = _generated().cli_md()
    ap = build_parser()
    for action in ap._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                assert f"## `rvmodel {name}`" in text
                for a in sub._actions:
                    for opt in a.option_strings:
                        assert opt in text, f"rvmodel {name} {opt} missing from the CLI reference"


def test_docs_links_point_at_pages_the_app_serves():
    from app.docs_links import DOCS_URL, link_docs
    from rvmodel import Parameters

    md = link_docs("assumption (docs/model.md §5); see docs/validation.md")
    assert md == (
        f"assumption ([docs: model §5]({DOCS_URL}model.html#model-s5)); "
        f"see [docs: validation]({DOCS_URL}validation.html)"
    )
    model = (DOCS / "model.md").read_text()
    for d in Parameters.describe():
        text = link_docs(d["provenance"] + " " + d["plausible"])
        for page, sect in re.findall(r"\]\(/app/static/docs/([\w-]+)\.html(?:#[\w-]+-s(\d+))?\)", text):
            assert (DOCS / f"{page}.md").exists(), page
            if sect:
                assert f"({page}-s{sect})=" in (DOCS / f"{page}.md").read_text(), (page, sect)
        assert ".md" not in re.sub(r"\]\([^)]*\)", "]()", text), f"{d['name']}: a bare .md citation: {text}"
    assert "(model-s9)=" in model


def test_readme_headline_is_the_recorded_validation():
    """The README's small table quotes the recorded `rvmodel validate --loo` output, not old figures."""
    rows = json.loads((DOCS / "data" / "validate.json").read_text())
    txt = (DOCS / "data" / "validate.txt").read_text()
    readme = (ROOT / "README.md").read_text()
    within = sum(abs(r["error_pct"]) <= 10 for r in rows)
    paper = [100 * (r["measured_peak_Nm"] - r["paper_peak_Nm"]) / r["measured_peak_Nm"] for r in rows]
    worst = max((r["error_pct"] for r in rows), key=abs)
    loo = re.search(r"leave-one-out RMS error[^:]*: ([\d.]+) %", txt).group(1)
    assert f"| rvmodel, rigid vane (the defaults) | {within} of 6 | {worst:.1f} % |" in readme
    assert f"| the paper's own model | {sum(abs(e) <= 10 for e in paper)} of 6 | {max(paper, key=abs):.1f} % |".replace(
        "-", "−"
    ) in readme
    assert f"RMS {loo} %" in readme


@pytest.mark.slow
def test_recorded_validation_is_current():
    """docs/data/validate.json (the Validation page) matches what the model gives now.

    If this fails after a change of the model, re-record: python scripts/docs_data.py validation
    """
    from rvmodel.studies.validation import validate

    rows = json.loads((DOCS / "data" / "validate.json").read_text())
    now = validate(workers=2).to_dict(orient="records")
    for old, new in zip(rows, now, strict=True):
        for key in ("model_peak_Nm", "clearance_model_peak_Nm"):
            assert new[key] == pytest.approx(old[key], rel=5e-3), (old["speed_rpm"], old["inlet_bar_g"], key)


@pytest.mark.slow
def test_validate_prints_the_leave_one_out_rms(monkeypatch, capsys):
    """`rvmodel validate --loo` prints the leave-one-out RMS (the refits themselves are calibrate's, tested there)."""
    import rvmodel.studies.validation
    from rvmodel.cli import main

    monkeypatch.setattr(rvmodel.studies.validation, "leave_one_out_rms_pct", lambda params, workers=1: 10.47)
    assert main(["validate", "--loo"]) == 0
    out = capsys.readouterr().out
    assert "leave-one-out RMS error (calibration refitted on five cases, predicting the sixth): 10.5 %" in out
