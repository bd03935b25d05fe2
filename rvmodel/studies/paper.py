"""The data behind the paper's Table 3 and Figures 6, 7, 8, 10, 11 and 12, from the current model.

``rvmodel paper --out DIR`` (or :func:`write_paper`) writes into DIR:

- ``table3.csv``: the peak output torques of Table 3, measured, the paper's model and this
  model (rigid vane and with the validation slot clearance), :func:`rvmodel.studies.validation.validate`;
- one CSV per figure panel (``fig06a.csv`` ... ``fig12b.csv``), with the columns of the
  dashboard's CSV export of the matching plot and ``#`` header lines naming the figure, the
  panel, the operating point and every parameter;
- ``README.md``: which file is which figure and panel;
- ``index.html``: every panel drawn with Bokeh in one standalone page (BokehJS inlined: no
  server and no network needed), with the measured and the paper's Table-3 peaks on Fig. 6.

The operating points are the paper's. Where the paper does not give them they are choices,
said in the README and the files: Fig. 10's inlet pressures (1-5 bar(g); the paper names
only the speeds) and Fig. 11's flywheel (2e-3 kg m², about the cylinder's own inertia, as
the dashboard's preset). The points run through :func:`rvmodel.sweep` (all local cores, or
a Dask cluster); a point that fails is reported in its panel's file, the rest is written.

References
----------
.. [1] "Torque Characteristics of the Revolving Vane Air Expander", Machines 2020, 8(3), 58,
   doi:10.3390/machines8030058, Table 3, Figs. 6-8, 10-12.
"""

from __future__ import annotations

import errno
import html
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..io.measured import load_table3
from ..parameters import Parameters

__all__ = ["PANELS", "Panel", "Run", "paper_panels", "write_paper", "OUTPUT_TORQUE", "COMPONENTS", "SPEEDS"]

#: Columns of the dashboard's CSV export per plot (app/views.py: TorquePlot, ComponentsPlot, SpeedPlot).
OUTPUT_TORQUE = ("crank_angle_deg", "output_torque_Nm")
COMPONENTS = (
    "crank_angle_deg",
    "gas_torque_Nm",
    "cylinder_inertia_torque_Nm",
    "rotor_inertia_torque_Nm",
    "friction_torque_Nm",
    "output_torque_Nm",
)
SPEEDS = ("crank_angle_deg", "rotor_speed_rpm", "cylinder_speed_rpm")
GAS_TORQUE = ("crank_angle_deg", "gas_torque_Nm")

#: Fig. 10: the paper names the speeds of the panels, not the inlet pressures (a choice here).
FIG10_SPEEDS_RPM = (240.0, 360.0, 480.0, 600.0)
FIG10_INLET_BAR_G = (1.0, 2.0, 3.0, 4.0, 5.0)
#: Fig. 11: the paper does not give the flywheel; about the cylinder's inertia (the dashboard's preset).
FIG11_FLYWHEEL_KGM2 = (0.0, 2e-3)
DESIGN_POINT = dict(speed_rpm=600.0, inlet_pressure_bar_g=5.0)  # paper §5.2-5.3


@dataclass(frozen=True)
class Run:
    """One operating point of a panel: its changes to the base parameters and its curve label."""

    changes: tuple  # ((field, value), ...), hashable
    suffix: str = ""  # column suffix in a panel with several runs ("" for one run)
    label: str = ""

    @property
    def params(self) -> dict:
        return dict(self.changes)


@dataclass(frozen=True)
class Panel:
    """One panel of a figure: its runs and the per-angle columns it shows."""

    figure: str  # "6"
    panel: str  # "a" ("" for a one-panel figure)
    title: str
    columns: tuple
    runs: tuple
    what: str  # what the plot shows, for README.md
    y_label: str
    table3: dict | None = field(default=None, hash=False, compare=False)

    @property
    def name(self) -> str:
        return f"fig{int(self.figure):02d}{self.panel}"

    @property
    def filename(self) -> str:
        return f"{self.name}.csv"


def _run(**changes) -> Run:
    return Run(tuple(sorted(changes.items())))


def _label(p: dict) -> str:
    text = f"Type-{p.get('variant', 'I')}, {p['speed_rpm']:g} rpm, {p['inlet_pressure_bar_g']:g} bar(g)"
    if p.get("flywheel_inertia_kgm2"):
        text += f", flywheel {p['flywheel_inertia_kgm2']:g} kg m²"
    return text


def paper_panels() -> list[Panel]:
    """Every panel of Table 3's figures and the design study, in the paper's order."""
    panels = []
    cases = load_table3().to_dict(orient="records")
    letters = "abcdef"
    specs = (
        ("6", "Calculated and measured output torques", OUTPUT_TORQUE, "output torque, N·m",
         "output torque over one revolution; the measured and the paper's calculated Table-3 peaks in the header"),
        ("7", "Torque components", COMPONENTS, "torque, N·m",
         "gas (expansion), cylinder and rotor inertia, friction torques and the output torque"),
        ("8", "Variation in rotation speeds", SPEEDS, "speed, rev/min",
         "rotor and cylinder speeds over one revolution (rigid vane)"),
    )  # fmt: skip
    for fig, title, cols, y_label, what in specs:
        for letter, case in zip(letters, cases, strict=True):
            run = _run(speed_rpm=case["speed_rpm"], inlet_pressure_bar_g=case["inlet_bar_g"])
            where = f"{case['speed_rpm']:g} rev/min, {case['inlet_bar_g']:g} bar(g)"
            panels.append(Panel(fig, letter, f"{title}: {where}", cols, (run,), what, y_label,
                                table3=case if fig == "6" else None))  # fmt: skip
    for letter, speed in zip("abcd", FIG10_SPEEDS_RPM, strict=False):
        runs = tuple(
            Run(_run(speed_rpm=speed, inlet_pressure_bar_g=bar).changes, f"_{bar:g}barg", f"{bar:g} bar(g)")
            for bar in FIG10_INLET_BAR_G
        )
        panels.append(Panel("10", letter, f"Variation of expansion torques: {speed:g} rev/min", GAS_TORQUE, runs,
                            "gas (expansion) torque at inlet pressures 1-5 bar(g) (pressures: a choice, the paper "
                            "names only the speed)", "gas torque, N·m"))  # fmt: skip
    runs = tuple(
        Run(_run(**DESIGN_POINT, flywheel_inertia_kgm2=fw).changes, f"_flywheel_{fw:g}kgm2",
            "no flywheel" if fw == 0 else f"flywheel {fw:g} kg m² (assumed)")
        for fw in FIG11_FLYWHEEL_KGM2
    )  # fmt: skip
    panels.append(Panel("11", "", "Effect of rotor inertia on output torque: Type-I, 600 rev/min, 5 bar(g)",
                        OUTPUT_TORQUE, runs, "output torque without and with a flywheel on the rotor shaft "
                        "(its inertia: a choice, the paper does not give it)", "output torque, N·m"))  # fmt: skip
    type2 = _run(**DESIGN_POINT, variant="II")
    panels.append(Panel("12", "a", "Type-II expander: output torque, 600 rev/min, 5 bar(g)", OUTPUT_TORQUE,
                        (type2,), "output torque of the Type-II expander (shaft on the cylinder)",
                        "output torque, N·m"))  # fmt: skip
    panels.append(Panel("12", "b", "Type-II expander: torque components, 600 rev/min, 5 bar(g)", COMPONENTS,
                        (type2,), "torque components of the Type-II expander", "torque, N·m"))  # fmt: skip
    return panels


PANELS = paper_panels()


# --- computing ------------------------------------------------------------------------------
def _compute(panels, base: Parameters, client=None, workers=None):
    """{Run.changes: per-angle frame (its summary in ``attrs``) or error text} for every distinct point."""
    from .sweeps import STATUS_OK, sweep

    keys = list(dict.fromkeys(run.changes for p in panels for run in p.runs))
    with tempfile.TemporaryDirectory(prefix="rvmodel-paper-") as tmp:
        table = sweep([dict(k) for k in keys], base, client=client, workers=workers, per_angle=tmp)
        out = {}
        for key, row in zip(keys, table.to_dict(orient="records"), strict=True):
            if row["status"] == STATUS_OK:
                frame = pd.read_csv(Path(tmp) / row["per_angle_file"], comment="#")
                frame.attrs["peak_output_torque_Nm"] = row["peak_output_torque_Nm"]
                out[key] = frame
            else:
                out[key] = row["error"]
    return out


def _panel_frame(panel: Panel, results) -> tuple[pd.DataFrame, list[str]]:
    """The panel's columns (one set per run, suffixed when there are several) and its errors."""
    cols = {}
    errors = []
    for run in panel.runs:
        res = results[run.changes]
        if isinstance(res, str):
            errors.append(f"{_label(run.params)}: {res}")
            continue
        cols.setdefault("crank_angle_deg", res["crank_angle_deg"])
        for c in panel.columns[1:]:
            cols[c + run.suffix] = res[c]
    return pd.DataFrame(cols), errors


def _panel_csv(panel: Panel, base: Parameters, frame: pd.DataFrame, errors: list[str], results) -> str:
    """A panel's CSV: ``#`` lines (figure, runs, Table-3 case, errors, the other parameters), then the frame."""
    fig = f"Figure {panel.figure}{panel.panel}"
    lines = [f"# rvmodel paper: {fig}, {panel.title}", f"# figure = {panel.figure}", f"# panel = {panel.panel or '-'}"]
    lines.append(f"# title = {panel.title}")
    lines += _run_lines(panel, base)
    if panel.table3 is not None:
        lines += _table3_lines(panel.table3, results[panel.runs[0].changes])
    lines += [f"# error = {e}" for e in errors]
    values = [base.replace(**run.params).to_dict() for run in panel.runs]
    varying = {k for k in values[0] if len({v[k] for v in values}) > 1}  # named in the `# run_...` lines
    lines += [f"# {k} = {v}" for k, v in values[0].items() if k not in varying]
    body = frame.to_csv(index=False, float_format="%.6g", lineterminator="\n") if len(frame.columns) else ""
    return "\n".join(lines) + "\n" + body


def _run_lines(panel: Panel, base: Parameters) -> list[str]:
    """``# run = ...`` for a panel of one run, else ``# run_<suffix> = ...`` per run."""
    if len(panel.runs) == 1:
        return [f"# run = {_label(base.replace(**panel.runs[0].params).to_dict())}"]
    return [f"# run{run.suffix} = {_label(base.replace(**run.params).to_dict())}" for run in panel.runs]


def _table3_lines(case: dict, res) -> list[str]:
    """The Table-3 case of a panel, and the model's peak (N m) when its run did not fail."""
    lines = [
        f"# table3_case = {case['speed_rpm']:g} rpm, {case['inlet_bar_g']:g} bar(g)",
        f"# table3_measured_peak_Nm = {case['measured_peak_Nm']}",
        f"# table3_paper_peak_Nm = {case['paper_peak_Nm']}",
    ]
    if not isinstance(res, str):
        lines.append(f"# model_peak_output_torque_Nm = {res.attrs['peak_output_torque_Nm']:.6g}")
    return lines


def _readme(panels, table3_ok: bool, base: Parameters) -> str:
    changed = {k: v for k, v in base.to_dict().items() if v != getattr(Parameters(), k)}
    lines = [
        "# The paper's Table 3 and Figures 6-8, 10-12, regenerated by rvmodel",
        "",
        'Source: "Torque Characteristics of the Revolving Vane Air Expander", *Machines* 2020, 8(3), 58,',
        "doi:10.3390/machines8030058. Written by `rvmodel paper` with the current model and "
        + (f"the default parameters changed by {changed}." if changed else "its default parameters."),
        "Open `index.html` in a browser (standalone: no server, no network) to see every panel.",
        "",
        "Each CSV starts with `#` lines (figure, panel, operating point, every parameter); read it with",
        "`pandas.read_csv(path, comment='#')`. The columns are those of the dashboard's CSV export of",
        "the same plot; a panel with several runs has one column per run, with the suffix named in its",
        "`# run_<suffix>` header line.",
        "",
        "| file | figure | panel | shows | columns |",
        "|---|---|---|---|---|",
        "| `table3.csv` | Table 3 | - | peak output torque of the six test cases: measured, the paper's model, this "
        "model (rigid vane; with a 0.02 mm slot clearance) and the errors 100 (measured - model) / measured"
        + ("" if table3_ok else " (NOT WRITTEN: the validation failed)")
        + " | `speed_rpm, inlet_bar_g, measured_peak_Nm, paper_peak_Nm, model_peak_Nm, error_pct, ...` |",
    ]
    for p in panels:
        runs = "; ".join(_label(base.replace(**r.params).to_dict()) for r in p.runs)
        cols = ", ".join(p.columns) if len(p.runs) == 1 else f"crank_angle_deg, {p.columns[1]}_<run>"
        lines.append(f"| `{p.filename}` | Fig. {p.figure} | {p.panel or '-'} | {p.what} ({runs}) | `{cols}` |")
    lines += [
        "",
        "Choices where the paper gives no number: Fig. 10's inlet pressures "
        f"({', '.join(f'{b:g}' for b in FIG10_INLET_BAR_G)} bar(g)); Fig. 11's flywheel "
        f"({FIG11_FLYWHEEL_KGM2[1]:g} kg m², about the cylinder's inertia).",
        "",
    ]
    return "\n".join(lines)


# --- the standalone page --------------------------------------------------------------------
_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")
_LABELS = {
    "output_torque_Nm": "output",
    "gas_torque_Nm": "gas",
    "cylinder_inertia_torque_Nm": "cylinder inertia",
    "rotor_inertia_torque_Nm": "rotor inertia",
    "friction_torque_Nm": "friction",
    "rotor_speed_rpm": "rotor",
    "cylinder_speed_rpm": "cylinder",
}


def _figure(panel: Panel, frame: pd.DataFrame, errors: list[str]):
    """The Bokeh figure of one panel: its runs' lines, Table 3's peaks, a failure note."""
    from bokeh.models import Span
    from bokeh.plotting import figure

    title = f"Fig. {panel.figure}{panel.panel}: {panel.title.split(': ', 1)[-1]}"
    f = figure(title=title, width=420, height=290, x_range=(0, 360), tools="pan,wheel_zoom,box_zoom,reset,save",
               x_axis_label="crank (rotor) angle θ, deg", y_axis_label=panel.y_label, name=panel.name)  # fmt: skip
    f.xaxis.ticker = list(range(0, 361, 90))
    f.title.text_font_size = "10pt"
    if len(frame.columns):
        _draw_runs(f, panel, frame)
    if panel.table3 is not None:
        case = panel.table3
        for y, color, dash, label in (
            (case["measured_peak_Nm"], _COLORS[2], "dashed", f"measured peak {case['measured_peak_Nm']:.3f} N·m"),
            (case["paper_peak_Nm"], _COLORS[1], "dotdash", f"paper's model peak {case['paper_peak_Nm']:.3f} N·m"),
        ):
            f.line([0, 360], [y, y], color=color, line_dash=dash, line_width=1.5, legend_label=label)
    f.add_layout(Span(location=0, dimension="width", line_color="#999", line_width=1))
    if errors:
        from bokeh.models import Label

        f.add_layout(Label(x=10, y=10, x_units="screen", y_units="screen", text_color="#b00",
                           text="failed: " + "; ".join(errors)[:120], text_font_size="8pt"))  # fmt: skip
    if f.legend:
        f.legend.label_text_font_size = "7.5pt"
        f.legend.background_fill_alpha = 0.6
        f.legend.spacing = 0
        f.legend.padding = 3
        f.legend.click_policy = "hide"
    return f


def _draw_runs(f, panel: Panel, frame: pd.DataFrame) -> None:
    """One line per run and column of ``frame``; the output torque dashed black among components."""
    from bokeh.models import ColumnDataSource

    src = ColumnDataSource(frame, name=f"{panel.name}_data")
    k = 0
    for run in panel.runs:
        for c in panel.columns[1:]:
            col = c + run.suffix
            if col not in frame:
                continue
            label = run.label if len(panel.runs) > 1 else _LABELS.get(c, c)
            dashed = c == "output_torque_Nm" and len(panel.columns) > 2
            f.line("crank_angle_deg", col, source=src, line_width=2, color="black" if dashed else _COLORS[k % 8],
                   line_dash="dashed" if dashed else "solid", legend_label=label)  # fmt: skip
            k += 1


def _cell(column: str, v) -> str:
    if not isinstance(v, float):
        return str(v)
    return f"{v:.1f}" if column.endswith("_pct") else f"{v:.3f}" if column.endswith("_Nm") else f"{v:g}"


def _table3_div(table: pd.DataFrame | None, error: str | None):
    from bokeh.models import Div

    if table is None:
        return Div(text=f"<p style='color:#b00'>Table 3 could not be computed: {html.escape(error or '')}</p>")
    cols = list(table.columns)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(_cell(c, v))}</td>" for c, v in zip(cols, row, strict=True)) + "</tr>"
        for row in table.itertuples(index=False)
    )
    style = ("<style>.t3{border-collapse:collapse;font:12px sans-serif}.t3 td,.t3 th{padding:2px 8px;"
             "border-bottom:1px solid #ddd;text-align:right}</style>")  # fmt: skip
    return Div(text=f"{style}<table class='t3'><tr>{head}</tr>{body}</table>", name="table3")


def _page(panels, frames, table3, table3_error, base_note: str) -> str:
    from bokeh.embed import components
    from bokeh.layouts import column, gridplot
    from bokeh.models import Div
    from bokeh.resources import Resources

    def heading(text, sub=""):
        return Div(text=f"<h2 style='margin:14px 0 2px'>{html.escape(text)}</h2>"
                        + (f"<p style='margin:0;color:#555'>{html.escape(sub)}</p>" if sub else ""))  # fmt: skip

    items = [
        Div(text="<h1>Torque characteristics of the revolving vane air expander, regenerated by rvmodel</h1>"
                 "<p>Machines 2020, 8(3), 58, doi:10.3390/machines8030058. Every curve is the current model; "
                 f"dashed lines on Fig. 6: the measured peak (Table 3) and the paper's calculated peak. "
                 f"{html.escape(base_note)}</p>", width=1300),
        heading("Table 3: peak output torque", "error = 100 (measured − model) / measured, %"),
        _table3_div(table3, table3_error),
    ]  # fmt: skip
    by_fig: dict[str, list] = {}
    for p in panels:
        by_fig.setdefault(p.figure, []).append(p)
    subtitles = {
        "6": "Calculated and measured output torques (paper Fig. 6a-f)",
        "7": "Torque components (paper Fig. 7a-f)",
        "8": "Variation in rotation speeds (paper Fig. 8a-f)",
        "10": "Variation of expansion torques at different speeds; inlet pressures are a choice (paper Fig. 10a-d)",
        "11": "Effect of rotor inertia (a flywheel) on output torque; the inertia is a choice (paper Fig. 11)",
        "12": "Type-II revolving vane expander (paper Fig. 12a-b)",
    }
    for fig, ps in by_fig.items():
        items.append(heading(f"Figure {fig}", subtitles.get(fig, "")))
        figs = [_figure(p, *frames[p.name]) for p in ps]
        items.append(gridplot(figs, ncols=3, toolbar_location="right"))
    # BokehJS itself inlined (``js_raw``), not ``file_html``'s resources: those also list the
    # ``__javascript__`` of every model class imported in this process (Panel's, in a server),
    # as relative URLs a standalone file cannot load
    script, div = components(column(*items))
    inline = Resources(mode="inline", components=["bokeh", "bokeh-widgets"])  # plots and Divs: no tables, no GL
    js = "".join(f'<script type="text/javascript">{code}</script>\n' for code in inline.js_raw)
    css = "".join(f"<style>{code}</style>\n" for code in inline.css_raw)
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        "<title>rvmodel: the paper's figures</title>\n"
        f"{css}{js}</head>\n<body>\n{div}\n{script}\n</body>\n</html>\n"
    )


def write_paper(out: str | os.PathLike, base: Parameters | None = None, client=None, workers=None):
    """Compute and write every file into ``out`` (created if missing); returns (paths, seconds).

    Everything is computed first and then written (each file to a temporary name, moved into
    place), so a failure leaves no half-written file.
    """
    from .validation import validate

    t0 = time.perf_counter()
    base = base if base is not None else Parameters()
    panels = PANELS
    results = _compute(panels, base, client=client, workers=workers)
    outputs = []
    frames = {}
    for p in panels:
        frame, errors = _panel_frame(p, results)
        frames[p.name] = (frame, errors)
        outputs.append((p.filename, _panel_csv(p, base, frame, errors, results)))
    table3, table3_error = None, None
    try:
        table3 = validate(base)
    except (ValueError, RuntimeError, ArithmeticError) as exc:
        table3_error = " ".join(str(exc).split())
    if table3 is not None:
        head = ["# rvmodel paper: Table 3, peak output torque comparisons (error = 100 (measured - model) / measured)"]
        head += [f"# {k} = {v}" for k, v in base.to_dict().items() if k not in ("speed_rpm", "inlet_pressure_bar_g")]
        outputs.append(("table3.csv", "\n".join(head) + "\n" + table3.to_csv(index=False, float_format="%.6g")))
    changed = {k: v for k, v in base.to_dict().items() if v != getattr(Parameters(), k)}
    note = f"Parameters changed from the defaults: {changed}." if changed else "Default parameters."
    outputs.append(("README.md", _readme(panels, table3 is not None, base)))
    outputs.append(("index.html", _page(panels, frames, table3, table3_error, note)))
    return write_folder(out, outputs), time.perf_counter() - t0


def write_folder(out: str | os.PathLike, outputs: list[tuple[str, str | bytes]]) -> list[Path]:
    """Write every (file name, text or bytes) into the folder ``out`` (made if missing) through
    the one safe-write path, all or nothing (:func:`rvmodel.io.safe_write.write_files_atomic`)."""
    from ..io.safe_write import write_files_atomic

    folder = Path(out)
    for name, _ in outputs:
        if not name or Path(name).name != name or name in (".", ".."):
            raise ValueError(f"{name!r}: not a plain file name")
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "not a folder", os.fspath(folder))
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / name for name, _ in outputs]
    write_files_atomic([(path, text) for path, (_, text) in zip(paths, outputs, strict=True)])
    return paths
