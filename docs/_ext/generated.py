"""Pages generated from the code and from the commands' own output (a Sphinx extension).

At ``builder-inited`` this writes ``docs/_generated/*.md`` (not tracked), which the pages
include:

- ``parameters.md``: every field of :class:`rvmodel.Parameters` (name, unit, default, allowed
  range, plausible range, provenance), from ``Parameters.describe()``;
- ``cli.md``: every sub-command of ``rvmodel`` with its options, from the argument parser
  (``rvmodel.cli.build_parser``);
- ``validation-*.md``: tables built from ``docs/data/validate*.json`` and
  ``docs/data/calibrate*.json``, with the commands' text output, recorded by
  ``python scripts/docs_data.py validation``;
- ``benchmark.md``: ``python -m rvmodel.bench``'s output with the machine and the date,
  recorded by ``python scripts/docs_data.py bench``.

Run as a script (``python docs/_ext/generated.py``) it writes the files without Sphinx.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1]
OUT = DOCS / "_generated"
DATA = DOCS / "data"


def _cell(text) -> str:
    """A Markdown table cell: pipes escaped, no line breaks, ``*``/``_`` kept literal."""
    s = "" if text is None else str(text)
    s = s.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")
    for ch in "*_`<>[]$":
        s = s.replace(ch, "\\" + ch)
    return s


def _num(v) -> str:
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return str(v)
    if isinstance(v, int):
        return str(v)
    return f"{v:g}"


def parameters_md() -> str:
    from rvmodel import Parameters

    rows = Parameters.describe()
    out = [
        "| name | unit | default | allowed | plausible range (source) | provenance |",
        "|---|---|---|---|---|---|",
    ]
    for d in rows:
        allowed = d["allowed"] if not d["choices"] else ", ".join(map(str, d["choices"]))
        out.append(
            "| " + " | ".join([f"`{d['name']}`", _cell(d["unit"]), _cell(_num(d["default"])), _cell(allowed),
                               _cell(d["plausible"]), _cell(d["provenance"])]) + " |"  # fmt: skip
        )
    out += ["", f"{len(rows)} parameters. Each field's own help text (`doc`):", ""]
    for d in rows:
        out.append(f"`{d['name']}`\n: {_cell(d['doc'])}\n")
    return "\n".join(out) + "\n"


def cli_md() -> str:
    from rvmodel.cli import build_parser

    os.environ["COLUMNS"] = "100"  # argparse wraps to the terminal's width: the same page everywhere
    ap = build_parser()
    out = ["```text", ap.format_help().rstrip(), "```", ""]
    for action in ap._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                out += [f"## `rvmodel {name}`", "", _cell(helps.get(name, "")), ""]
                out += ["```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(out)


def _load(name: str):
    path = DATA / name
    return json.loads(path.read_text()) if path.exists() else None


def _meta_line(name: str) -> str:
    meta = _load(f"{name}.meta.json")
    if not meta:
        return f"*(no recorded output `docs/data/{name}.txt`: run `python scripts/docs_data.py`)*"
    m = meta["machine"]
    return (
        f"Recorded by `python scripts/docs_data.py` on {meta['date']} at commit `{meta['commit']}`: "
        f"`{_shown(meta['command'])}`, {meta['wall_s']} s, on {m['cores']} cores "
        f"({m['cpu'] or 'CPU not named'}, {m['memory']}), load average {m['load_average_before']} before."
    )


def _shown(command: str) -> str:
    """The command as a user types it (older records name the interpreter's path)."""
    command = re.sub(r"/tmp/[^/ ]+/", "", command)
    for prefix in (" -m rvmodel.bench", " -m rvmodel"):
        head, sep, tail = command.partition(prefix)
        if sep and "/" in head:
            return ("python -m rvmodel.bench" if prefix.endswith("bench") else "rvmodel") + tail
    return command


def _text_block(name: str) -> str:
    path = DATA / f"{name}.txt"
    body = path.read_text().rstrip() if path.exists() else "(not recorded)"
    return "```text\n" + body + "\n```\n"


def _f(v, nd=3) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def validation_table_md() -> str:
    v10, v25 = _load("validate.json"), _load("validate_l25.json")
    if not v10:
        return _meta_line("validate") + "\n"
    head = ["speed rpm", "inlet bar(g)", "measured N·m", "paper's model N·m", "paper's error %",
            "l = 10 mm N·m", "error %"]  # fmt: skip
    if v25:
        head += ["l = 25 mm N·m", "error %"]
    head += ["10 mm, clearance N·m", "error %"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    within = {k: 0 for k in ("paper", "l10", "l25", "cl")}
    for i, r in enumerate(v10):
        paper_err = 100.0 * (r["measured_peak_Nm"] - r["paper_peak_Nm"]) / r["measured_peak_Nm"]
        cells = [f"{r['speed_rpm']:g}", f"{r['inlet_bar_g']:g}", _f(r["measured_peak_Nm"]), _f(r["paper_peak_Nm"]),
                 _f(paper_err, 1), _f(r["model_peak_Nm"]), f"**{_f(r['error_pct'], 1)}**"]  # fmt: skip
        within["paper"] += abs(paper_err) <= 10
        within["l10"] += abs(r["error_pct"]) <= 10
        if v25:
            q = v25[i]
            cells += [_f(q["model_peak_Nm"]), _f(q["error_pct"], 1)]
            within["l25"] += abs(q["error_pct"]) <= 10
        cells += [_f(r["clearance_model_peak_Nm"]), _f(r["clearance_error_pct"], 1)]
        within["cl"] += abs(r["clearance_error_pct"]) <= 10
        out.append("| " + " | ".join(cells) + " |")
    n = len(v10)
    last = ["within ±10 %", "", "", "", f"{within['paper']} of {n}", "", f"**{within['l10']} of {n}**"]
    if v25:
        last += ["", f"{within['l25']} of {n}"]
    last += ["", f"{within['cl']} of {n}"]
    out.append("| " + " | ".join(last) + " |")
    return "\n".join(out) + "\n"


def calibration_summary_md(name: str) -> str:
    rep = _load(f"{name}.json")
    if not rep:
        return _meta_line(name) + "\n"
    out = ["| fitted parameter | value | 1σ | σ from | plausible range (its source) | on its bound |",
           "|---|---|---|---|---|---|"]
    for k, f in rep.get("fitted", {}).items():
        s = f.get("sigma")
        rng = f"{f['low']:g} … {f['high']:g} ({f['range_provenance']})"
        out.append(f"| `{k}` | {f['value']:.5g} | {'∞' if s is None else f'{s:.3g}'} | {_cell(f['sigma_method'])} "
                   f"| {_cell(rng)} | {'**yes**' if f['on_bound'] else 'no'} |")  # fmt: skip
    extra = []
    for key, label in (("condition_number", "condition number of the scaled Jacobian"),
                       ("chi2_reduced", "reduced χ²"), ("leave_one_out_rms_pct", "leave-one-out RMS error, %"),
                       ("runs", "model runs")):  # fmt: skip
        if rep.get(key) is not None:
            val = rep[key]
            extra.append(f"| {label} | {val:.3g} |" if isinstance(val, float) else f"| {label} | {val} |")
    if extra:
        out += ["", "| figure | value |", "|---|---|", *extra]
    return "\n".join(out) + "\n"


def dashboard_timings_md() -> str:
    """The browser test's timings (docs/dashboard_timings.json, written by tests/test_browser.py)."""
    path = DOCS / "dashboard_timings.json"
    if not path.exists():
        return "*(no docs/dashboard_timings.json: run the browser tests)*\n"
    t = json.loads(path.read_text())

    def ms(v):
        return ", ".join(f"{x:g}" for x in v) if isinstance(v, list) else f"{v:g}"

    rows = [
        ("page load → first plot", "page_load_to_first_plot_ms", None),
        ("slider release → updated plot (seen from Python)", "slider_release_to_plot_ms",
         "slider_release_to_plot_median_ms"),
        ("slider release → painted frame (timed in the page)", "slider_release_to_painted_frame_ms",
         "slider_release_to_painted_frame_median_ms"),
        ("mouse drag → release → plot", "mouse_release_to_plot_ms", None),
    ]  # fmt: skip
    out = ["| what | each run, ms | median, ms |", "|---|---|---|"]
    for label, key, med in rows:
        if key in t:
            out.append(f"| {label} | {ms(t[key])} | {'' if med is None or med not in t else ms(t[med])} |")
    loads = t.get("load_average_before_after")
    if loads:
        out += ["", f"Load average (1, 5, 15 min) before and after: {loads[0]} → {loads[-1]}."]
    return "\n".join(out) + "\n"


_WARM = re.compile(r"^warm, (?P<what>.+?)\s*: median (?P<ms>[\d.]+) ms.*?(?:; (?P<revs>[^;()]*revolutions), (?P<rhs>\d+) rhs)?\)"
                   r"(?:\s+target <= (?P<target>\d+) ms)?$")
_VALIDATE = re.compile(r"^validate, (?P<what>.+?): median (?P<ms>[\d.]+) ms.*?(?:target <= (?P<target>\d+) ms)?$")
_REV = re.compile(r"^one revolution, rtol 1e-5: scipy LSODA on the compiled rhs (?P<lsoda>[\d.]+) ms \((?P<lrhs>\d+) rhs\), "
                  r"compiled (?P<m>\w+) (?P<ms>[\d.]+) ms \((?P<rhs>\d+) rhs\)")


def bench_table_md() -> str:
    """The benchmark's lines as one table (parsed from docs/data/bench.txt; the full output follows it)."""
    path = DATA / "bench.txt"
    if not path.exists():
        return ""
    out = ["| what | median, ms | right-hand sides | revolutions | target, ms |", "|---|---|---|---|---|"]
    for line in path.read_text().splitlines():
        if m := _WARM.match(line):
            out.append(f"| warm: {_cell(m['what'])} | {m['ms']} | {m['rhs'] or ''} | {_cell(m['revs'] or '')} "
                       f"| {m['target'] or ''} |")  # fmt: skip
        elif m := _VALIDATE.match(line):
            out.append(f"| validate: {_cell(m['what'])} | {m['ms']} | | | {m['target'] or ''} |")
        elif m := _REV.match(line):
            out.append(f"| one revolution, compiled {m['m']} | {m['ms']} | {m['rhs']} | 1 | |")
            out.append(f"| one revolution, scipy LSODA on the compiled right-hand side (beside {m['m']}) "
                       f"| {m['lsoda']} | {m['lrhs']} | 1 | |")  # fmt: skip
    return "\n".join(out) + "\n" if len(out) > 2 else ""


def write_all() -> list[Path]:
    OUT.mkdir(exist_ok=True)
    pages = {
        "parameters.md": parameters_md(),
        "cli.md": cli_md(),
        "validation-table.md": validation_table_md(),
        "calibration-l10.md": calibration_summary_md("calibrate"),
        "calibration-l25.md": calibration_summary_md("calibrate_l25"),
        "dashboard-timings.md": dashboard_timings_md(),
        "bench-table.md": bench_table_md(),
    }
    for name in ("validate", "validate_l25", "calibrate", "calibrate_l25", "bench"):
        pages[f"{name}-output.md"] = _meta_line(name) + "\n\n" + _text_block(name)
    written = []
    for name, text in pages.items():
        path = OUT / name
        if not path.exists() or path.read_text() != text:  # unchanged files keep Sphinx's cache valid
            path.write_text(text)
        written.append(path)
    return written


def _on_builder_inited(app):
    write_all()


def setup(app):
    app.connect("builder-inited", _on_builder_inited)
    return {"parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":
    for p in write_all():
        print(p)
