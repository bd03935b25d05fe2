"""The dashboard's views: small classes, each owning one Bokeh figure and its named sources.

Every view reads one :class:`app.state.DashboardState`, keeps its ``ColumnDataSource``s up
to date in place (so the browser receives data patches, not new figures) and writes a CSV of
exactly those sources. Source names (``name=``) are unique in a page so that tests can find
them with ``Bokeh.documents[0].get_model_by_name(...)``.
"""

from __future__ import annotations

import io
import math
from typing import NamedTuple

import numpy as np
import pandas as pd
import panel as pn
from bokeh.core.property.vectorization import value
from bokeh.models import (
    ColorBar,
    ColumnDataSource,
    CustomJS,
    DataRange1d,
    GlyphRenderer,
    HoverTool,
    Label,
    LinearColorMapper,
    Range1d,
    Span,
)
from bokeh.palettes import Category10_10, Viridis256
from bokeh.plotting import figure

from rvmodel.parameters import P_ATM_BAR
from rvmodel.physics.section import section_of

from .safe import plain, plain_html
from .state import TABLE3_NOTE, DashboardState, measurement_note, run_label

C = Category10_10
PLOT_HEIGHT = 290
#: The cross-section's drawing area, px (square, to scale); it fits a 390 px wide phone.
SECTION_FRAME_PX = 240
TOOLS = "pan,wheel_zoom,box_zoom,reset,save"


def _empty(columns) -> dict:
    return {c: [] for c in columns}


def _browser_only_autorange(fig) -> None:
    """The browser fits the figure's data ranges to the data and keeps them to itself.

    BokehJS would send each new automatic range back to the server (one message per plot
    and run, while it paints); nothing on the server reads them.
    """
    for rng in (fig.x_range, fig.y_range):
        if isinstance(rng, DataRange1d):
            rng.syncable = False


def drop_unused_glyph_copies(fig) -> None:
    """Let BokehJS derive the not-selected and muted looks of ``fig``'s glyphs instead of sending copies.

    ``figure.line`` and its kin make two extra glyph models a renderer, drawn only when some
    points are selected or the renderer is muted. The single-run plots have no selection tool
    and their legends hide rather than mute, so the copies are never drawn; they were a
    twelfth of a page's Bokeh models, each of which every new session builds, themes and
    serialises. ``"auto"`` is Bokeh's own default for both.
    """
    for r in fig.renderers:
        if isinstance(r, GlyphRenderer):
            r.nonselection_glyph = "auto"
            r.muted_glyph = "auto"


def _legend_item(fig, renderer):
    """The legend entry of ``renderer`` in ``fig``."""
    for item in fig.legend.items:
        if renderer in item.renderers:
            return item
    raise LookupError("renderer has no legend entry")


#: Below this drawing width (px) a plot's legend is one column.
LEGEND_ONE_COLUMN_PX = 420


def legend_outside(fig, ncols: int = 3) -> None:
    """Move the figure's legend under the plot area (it never covers a curve); a click hides a line."""
    leg = fig.legend[0]
    if leg in fig.center:
        fig.center = [r for r in fig.center if r is not leg]
        fig.add_layout(leg, "below")
    leg.update(
        click_policy="hide",
        orientation="horizontal",
        ncols=ncols,
        label_text_font_size="9pt",
        background_fill_alpha=0.0,
        border_line_alpha=0.0,
        spacing=2,
        padding=2,
        margin=4,
        location="center",
    )
    # a narrow plot (a phone) gets one column, so that the legend never runs past the plot
    fig.js_on_change(
        "inner_width",
        CustomJS(
            args=dict(legend=leg, wide=ncols),
            code=f"const n = cb_obj.inner_width < {LEGEND_ONE_COLUMN_PX} ? 1 : wide;"
            " if (legend.ncols !== n) legend.ncols = n",
        ),
    )


def _show_if_data(item, source) -> None:
    """Hide an overlay and its legend entry while its source is empty (no pinned run, no trace).

    An empty renderer draws nothing, but the browser would still go through its paint on
    every new run; a hidden one it skips.
    """
    shown = len(next(iter(source.data.values()), [])) > 0
    item.visible = shown
    for r in item.renderers:
        r.visible = shown


def sources_frame(parts) -> pd.DataFrame:
    """Side-by-side frame of (prefix, source) pairs; empty sources are left out."""
    frames = []
    for prefix, src in parts:
        df = pd.DataFrame(dict(src.data))
        if len(df) == 0:
            continue
        frames.append(df.add_prefix(prefix) if prefix else df)
    if not frames:
        return pd.DataFrame()
    return pd.concat(frames, axis=1)


#: Most points of an uploaded trace drawn in a plot (the CSV export keeps all of them).
MAX_DRAWN_POINTS = 5000


def drawn_trace(trace: pd.DataFrame, cols) -> dict:
    """The columns of an uploaded trace to draw: every k-th point, at most MAX_DRAWN_POINTS."""
    step = max(1, math.ceil(len(trace) / MAX_DRAWN_POINTS))
    return {c: trace[c].to_numpy()[::step] for c in cols}


class TraceColumns:
    """The trace part of a CSV: all points of the uploaded trace (the plot may draw fewer)."""

    def __init__(self, state: DashboardState, source: ColumnDataSource):
        self.state, self.source = state, source

    @property
    def data(self) -> dict:
        tr = self.state.trace
        cols = list(self.source.data)
        if tr is None or not len(next(iter(self.source.data.values()), [])):
            return _empty(cols)
        return {c: tr[c].to_numpy() for c in cols}


def file_tag(state: DashboardState) -> str:
    """The shown run's five main settings for a file name: ``240rpm_3barg_typeI_fly0kgm2_clr0mm``."""
    if state.result is None:
        return "no-run"
    p = state.result.params
    return (
        f"{p.speed_rpm:g}rpm_{p.inlet_pressure_bar_g:g}barg_type{p.variant}"
        f"_fly{p.flywheel_inertia_kgm2:g}kgm2_clr{p.slot_clearance_mm:g}mm"
    )


def plain_csv(frame: pd.DataFrame) -> str:
    """A CSV any reader takes without options: one header row, then the rows.

    No comment lines (what the run was is in the file name and in the parameter-file
    download); a text cell a spreadsheet would run as a formula gets a leading apostrophe.
    """
    out = frame.copy()
    for col in out.columns:
        if out[col].dtype == object:
            out[col] = [_cell(v) for v in out[col]]
    return out.to_csv(index=False, lineterminator="\n")


def _cell(v):
    from .safe import FORMULA_START

    return "'" + v if isinstance(v, str) and v.lstrip(" ").startswith(FORMULA_START) else v


#: The "what this shows" line under a plot.
HELP_STYLE = {"font-size": "85%", "opacity": "0.8"}


class PlotView(pn.viewable.Viewer):
    """Base of the plot views: a figure, its sources, a CSV download."""

    title = "plot"
    slug = "plot"
    #: "What this shows": one or two sentences under the plot.
    HELP = ""

    def __init__(self, state: DashboardState, **params):
        super().__init__(**params)
        self.state = state
        self.download = pn.widgets.FileDownload(
            callback=self._csv_file,
            filename=f"{self.slug}.csv",
            label=f"CSV: {self.title}",
            embed=False,
            color="light",
            sizing_mode="stretch_width",
        )

    # what goes into the CSV, in order: (column prefix, source)
    def csv_parts(self):
        raise NotImplementedError

    def frame(self) -> pd.DataFrame:
        return sources_frame(self.csv_parts())

    def csv(self) -> str:
        """The plotted data as a plain CSV (one header row: the sources' columns)."""
        return plain_csv(self.frame())

    def _csv_file(self):
        self.download.filename = f"{self.slug}_{file_tag(self.state)}.csv"
        return io.StringIO(self.csv())

    def help_pane(self):
        return pn.pane.Markdown(
            f"*What this shows:* {self.HELP}", styles=HELP_STYLE, margin=(0, 10), name=f"help_{self.slug}"
        )

    def __panel__(self):
        return pn.Column(
            pn.pane.Bokeh(self.figure, sizing_mode="stretch_width"),
            self.help_pane(),
            self.download,
            sizing_mode="stretch_width",
            min_width=280,
            styles={"flex": "1 1 480px"},
        )


class Series(NamedTuple):
    """One line of a crank-angle plot: a column of ``Result.frame`` and how it is drawn.

    ``hover`` is the (name, format) of its row in the plot's tooltip (None: not shown);
    ``pinned`` the legend label of the pinned run's line (None: no pinned line; ``{run}``
    in it becomes the pinned run's description). A tuple: ``series[0]`` is the column.
    """

    column: str
    label: str
    color: str
    width: float = 2.0
    dash: str = "solid"
    hover: tuple[str, str] | None = None
    pinned: str | None = None


class TraceSeries(NamedTuple):
    """The column of an uploaded measured trace a plot draws as points against crank angle."""

    column: str
    label: str = "uploaded trace"
    color: str = C[3]
    size: int = 4


def _same(a, b) -> bool:
    """True if two source columns hold the same values (ragged columns element by element)."""
    if len(a) != len(b):
        return False
    if len(a) and isinstance(a[0], (list, tuple, np.ndarray)):
        return all(_same(x, y) for x, y in zip(a, b, strict=True))
    x, y = np.asarray(a), np.asarray(b)
    try:
        return bool(np.array_equal(x, y, equal_nan=x.dtype.kind == "f"))
    except (TypeError, ValueError):
        return False


def set_columns(source: ColumnDataSource, data: dict) -> list[str]:
    """Put ``data`` into ``source``, sending the browser only the columns that changed.

    A source whose columns or length change is replaced whole. Returns the names sent.
    """
    old = source.data
    if set(old) != set(data) or any(len(old[k]) != len(v) for k, v in data.items()):
        source.data = data
        return list(data)
    changed = {k: v for k, v in data.items() if not _same(old[k], v)}
    if changed:
        source.data.update(changed)
    return list(changed)


class Overlays:
    """The pinned run and the uploaded trace over a crank-angle plot: the one helper for all.

    It reads the plot's table: a pinned line for each :class:`Series` with a ``pinned``
    label (in the plot's ``PINNED`` style, the series' colour unless the style names one),
    and the points of the plot's :class:`TraceSeries` when the uploaded trace has that
    column. Sources are ``<source>_pinned`` and ``<source>_trace``; their legend entries
    hide while they are empty. The trace is sent once per upload, never with a new run.
    """

    def __init__(self, plot: CrankPlot):
        self.plot, self.state = plot, plot.state
        f = plot.figure
        self.pinned_series = tuple(s for s in plot.SERIES if s.pinned)
        self.pinned_source = self.trace_source = None
        self._pinned_items: list = []
        self._trace_item = None
        if self.pinned_series:
            cols = ("crank_angle_deg", *(s.column for s in self.pinned_series))
            self.pinned_source = ColumnDataSource(_empty(cols), name=f"{plot.SOURCE}_pinned")
            for s in self.pinned_series:
                style = {"color": s.color, **plot.PINNED}
                r = f.line(
                    "crank_angle_deg", s.column, source=self.pinned_source, legend_label=_idle(s.pinned), **style
                )
                self._pinned_items.append((s, _legend_item(f, r)))
            self.state.param.watch(self._update_pinned, ["pinned"])
            self._update_pinned()
        t = plot.TRACE
        if t is not None:
            self.trace_source = ColumnDataSource(_empty(("crank_angle_deg", t.column)), name=f"{plot.SOURCE}_trace")
            r = f.scatter(
                "crank_angle_deg", t.column, source=self.trace_source, size=t.size, color=t.color, legend_label=t.label
            )
            self._trace_item = _legend_item(f, r)
            self.state.param.watch(self._update_trace, ["trace"])
            self._update_trace()

    def _update_pinned(self, *events):
        pin = self.state.pinned
        cols = list(self.pinned_source.data)
        self.pinned_source.data = _empty(cols) if pin is None else {c: pin.frame[c].to_numpy() for c in cols}
        for s, item in self._pinned_items:
            _show_if_data(item, self.pinned_source)
            if "{run}" in s.pinned:
                item.label = value(s.pinned.format(run=run_label(pin.params)) if pin is not None else _idle(s.pinned))

    def _update_trace(self, *events):
        tr = self.state.trace
        cols = ("crank_angle_deg", self.plot.TRACE.column)
        ok = tr is not None and cols[1] in tr.columns
        self.trace_source.data = drawn_trace(tr, cols) if ok else _empty(cols)
        _show_if_data(self._trace_item, self.trace_source)

    def csv_parts(self):
        parts = []
        if self.pinned_source is not None:
            parts.append(("pinned_", self.pinned_source))
        if self.trace_source is not None:
            parts.append(("trace_", TraceColumns(self.state, self.trace_source)))
        return parts

def _idle(label: str) -> str:
    """The legend label of a pinned line while nothing is pinned (its entry is hidden then)."""
    return "pinned run" if "{run}" in label else label


class CrankPlot(PlotView):
    """A plot over crank angle 0-360°, declared by a table of series, with a cursor at the player's angle.

    A subclass gives ``SOURCE`` (the main source's name), ``Y_LABEL``, ``SERIES`` (one
    :class:`Series` per line, drawn from ``Result.frame``), optionally ``TRACE`` (the
    uploaded trace's column it shows), ``PINNED`` (the pinned lines' style), ``HOVER_ON``
    (the series the tooltip follows) and ``ZERO_LINE``; :class:`Overlays` draws the pinned
    run and the trace. ``add_extras``/``update_extras`` draw what is not a series.
    """

    height = PLOT_HEIGHT
    SOURCE = "plot"
    Y_LABEL = ""
    SERIES: tuple[Series, ...] = ()
    TRACE: TraceSeries | None = None
    PINNED: dict = {}
    HOVER_ON = 0
    ZERO_LINE = False
    FIGURE_NAME: str | None = None

    #: The main source's columns: the crank angle, then the series' (set for each subclass).
    COLS: tuple[str, ...] = ("crank_angle_deg",)

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.COLS = ("crank_angle_deg", *(s.column for s in cls.SERIES))

    def __init__(self, state, x_range: Range1d, **params):
        super().__init__(state, **params)
        self.figure = self._make_figure(x_range)
        state.param.watch(self._move_cursor, "crank_angle_deg")
        self.columns = self.COLS
        self.source = ColumnDataSource(_empty(self.columns), name=self.SOURCE)
        self._draw_series()
        self.overlays = Overlays(self)
        for name in ("pinned_source", "trace_source"):  # the overlays' sources, where the table asks for them
            if getattr(self.overlays, name) is not None:
                setattr(self, name, getattr(self.overlays, name))
        self.add_extras()
        self._finish_legend()
        drop_unused_glyph_copies(self.figure)
        state.param.watch(self._update, ["result"])
        self._update()

    def _make_figure(self, x_range: Range1d):
        """The figure on the shared crank-angle range, with the cursor line and the zero line."""
        f = figure(
            title=self.title,
            height=self.height,
            sizing_mode="stretch_width",
            x_range=x_range,
            x_axis_label="crank (rotor) angle θ, deg",
            y_axis_label=self.Y_LABEL,
            tools=TOOLS,
            toolbar_location="right",
        )
        if self.FIGURE_NAME:
            f.name = self.FIGURE_NAME
        _browser_only_autorange(f)
        f.xaxis.ticker = list(range(0, 361, 45))
        self.cursor = Span(
            location=self.state.crank_angle_deg,
            dimension="height",
            line_color="#444",
            line_dash="dotted",
            line_width=1.5,
        )
        f.add_layout(self.cursor)
        if self.ZERO_LINE:
            f.add_layout(Span(location=0, dimension="width", line_color="#999", line_width=1))
        return f

    def _draw_series(self) -> None:
        """One line per entry of SERIES from the main source, and the hover tool on one of them."""
        f = self.figure
        self.renderers = [
            f.line(
                "crank_angle_deg",
                s.column,
                source=self.source,
                color=s.color,
                line_width=s.width,
                line_dash=s.dash,
                legend_label=s.label,
            )
            for s in self.SERIES
        ]
        f.add_tools(
            HoverTool(
                renderers=[self.renderers[self.HOVER_ON]],
                mode="vline",
                tooltips=[("θ", "@crank_angle_deg{0}°")]
                + [(s.hover[0], f"@{s.column}{s.hover[1]}") for s in self.SERIES if s.hover],
            )
        )

    def _move_cursor(self, event):
        self.cursor.location = event.new

    #: Columns of the legend under the plot.
    LEGEND_COLUMNS = 3

    def _finish_legend(self):
        legend_outside(self.figure, self.LEGEND_COLUMNS)

    def add_extras(self) -> None:
        """Draw what is not a series (reference lines); called once, after the overlays."""

    def update_extras(self, res) -> None:
        """Bring the extras up to date with a new result."""

    def _update(self, *events):
        res = self.state.result
        if res is None:
            return
        set_columns(self.source, {c: res.frame[c].to_numpy() for c in self.columns})
        self.update_extras(res)

    def csv_parts(self):
        return [("", self.source), *self.overlays.csv_parts()]

class TorquePlot(CrankPlot):
    """Output torque, the nearest Table-3 measured and paper peaks, a pinned run and a trace."""

    title = "Output torque"
    slug = "output_torque"
    HELP = (
        "the torque the expander gives its output shaft over one revolution of the rotor (the crank angle θ), "
        "as the brake's torque transducer sees it; its mean times the speed is the shaft power. "
        "A pinned run is drawn dashed grey. Click a legend entry to hide its line."
    )
    LEGEND_COLUMNS = 2
    height = 360
    SOURCE = "torque"
    FIGURE_NAME = "torque_figure"
    Y_LABEL = "output torque, N·m"
    ZERO_LINE = True
    SERIES = (Series("output_torque_Nm", "model", C[0], 2.5, hover=("output", "{0.000} N·m"), pinned="pinned: {run}"),)
    PINNED = dict(color="#888", line_width=2, line_dash="dashed")
    TRACE = TraceSeries("torque_Nm")
    #: The Table-3 peaks as horizontal lines: (column, legend label, colour, dash).
    REFERENCES = (
        ("measured_peak_Nm", "measured peak (Table 3)", C[2], "dashed"),  # the point: in the note below
        ("paper_peak_Nm", "paper's calculated peak", C[1], "dotdash"),
    )

    def add_extras(self):
        self.measurement = pn.pane.Markdown("", margin=(0, 10), name="measurement_note", styles={"font-size": "90%"})
        f = self.figure
        cols = ("crank_angle_deg", *(r[0] for r in self.REFERENCES))
        self.ref_source = ColumnDataSource(_empty(cols), name="torque_table3")
        self._ref_items = []
        for col, label, color, dash in self.REFERENCES:
            r = f.line(
                "crank_angle_deg",
                col,
                source=self.ref_source,
                color=color,
                line_width=1.5,
                line_dash=dash,
                legend_label=label,
            )
            self._ref_items.append(_legend_item(f, r))

    def update_extras(self, res):
        """The Table-3 peaks only where they were measured; elsewhere a line of text says so."""
        case = self.state.measured_case()
        if case is None:
            set_columns(self.ref_source, _empty(self.ref_source.data))
        else:
            set_columns(
                self.ref_source,
                dict(
                    crank_angle_deg=np.array([0.0, 360.0]),
                    measured_peak_Nm=np.full(2, case["measured_peak_Nm"]),
                    paper_peak_Nm=np.full(2, case["paper_peak_Nm"]),
                ),
            )
        for item in self._ref_items:
            _show_if_data(item, self.ref_source)
        self.figure.title.text = f"{self.title}: {run_label(res.params)}"
        self.measurement.object = plain(measurement_note(res.params))

    def __panel__(self):
        return pn.Column(
            pn.pane.Bokeh(self.figure, sizing_mode="stretch_width"),
            self.measurement,
            pn.pane.Markdown(plain(TABLE3_NOTE), styles=HELP_STYLE, margin=(0, 10), name="table3_note"),
            self.help_pane(),
            self.download,
            sizing_mode="stretch_width",
            min_width=280,
            styles={"flex": "2 1 520px"},
        )


_NM = "{0.000} N·m"


class ComponentsPlot(CrankPlot):
    """Torque components (paper Figs. 7, 12b)."""

    title = "Torque components"
    slug = "torque_components"
    HELP = (
        "the parts the output torque is made of (paper §4.3, Fig. 7): output = gas − friction − rotor inertia − "
        "cylinder inertia. The gas torque comes from the chamber pressures on the vane; an inertia torque is "
        "what it takes to speed a part up (negative while it slows down and gives its energy back)."
    )
    SOURCE = "components"
    Y_LABEL = "torque, N·m"
    ZERO_LINE = True
    SERIES = (
        Series("gas_torque_Nm", "gas", C[0], hover=("gas", _NM)),
        Series("cylinder_inertia_torque_Nm", "cylinder inertia", C[1], hover=("cylinder inertia", _NM)),
        Series("rotor_inertia_torque_Nm", "rotor inertia", C[2], hover=("rotor inertia", _NM)),
        Series("friction_torque_Nm", "friction", C[4], hover=("friction", _NM)),
        Series("output_torque_Nm", "output", "black", dash="dashed", hover=("output", _NM)),
    )
    HOVER_ON = -1


class SpeedPlot(CrankPlot):
    """Rotor and cylinder speed over the revolution (paper Fig. 8), pinned run and trace."""

    title = "Rotor and cylinder speed"
    slug = "speeds"
    HELP = (
        "how fast rotor and cylinder turn at each angle (paper §4.4, Fig. 8). The vane couples them through "
        "the offset centres, so the cylinder runs faster and slower than the rotor once a revolution."
    )
    SOURCE = "speed"
    Y_LABEL = "speed, rev/min"
    SERIES = (
        Series("rotor_speed_rpm", "rotor", C[0], 2.5, hover=("rotor", "{0.0} rpm"), pinned="rotor (pinned)"),
        Series(
            "cylinder_speed_rpm", "cylinder", C[1], 2.5, hover=("cylinder", "{0.0} rpm"), pinned="cylinder (pinned)"
        ),
    )
    PINNED = dict(line_width=1.5, line_dash="dashed", alpha=0.6)
    TRACE = TraceSeries("speed_rpm")


class ContactPlot(CrankPlot):
    """The vane's contact force on the slot wall, a marker at each knock (paper §4.4)."""

    title = "Vane contact force and knocks"
    slug = "contact_force"
    SOURCE = "contact"
    FIGURE_NAME = "contact_figure"
    Y_LABEL = "contact force, N"
    ZERO_LINE = True
    SERIES = (
        Series("contact_force_N", "contact force", C[4], 2.0, hover=("force", "{0.0} N"), pinned="pinned run"),
    )
    PINNED = dict(color="#888", line_width=1.5, line_dash="dashed")
    HELP = (
        "with a slot clearance the vane can leave one slot wall and hit the other: the force between vane "
        "and slot, and a red marker at each knock (re-contact). The paper saw this ringing in its "
        "measurements and could not model it (§4.4, Fig. 9). With no clearance (a rigid vane) the model "
        "has no contact to resolve and the force is drawn as zero."
    )

    def add_extras(self):
        self.knock_source = ColumnDataSource(_empty(("crank_angle_deg", "contact_force_N")), name="contact_knocks")
        r = self.figure.scatter(
            "crank_angle_deg",
            "contact_force_N",
            source=self.knock_source,
            size=9,
            marker="inverted_triangle",
            color=C[3],
            legend_label="knock",
        )
        self._knock_item = _legend_item(self.figure, r)

    def update_extras(self, res):
        angles = np.asarray(res.summary.get("knock_angles_deg", []), dtype=float) % 360.0
        fr = res.frame
        force = np.interp(angles, fr["crank_angle_deg"], fr["contact_force_N"]) if len(angles) else angles
        set_columns(self.knock_source, dict(crank_angle_deg=angles, contact_force_N=force))
        _show_if_data(self._knock_item, self.knock_source)

    def csv_parts(self):
        return [("", self.source), ("knock_", self.knock_source), *self.overlays.csv_parts()]


class PressurePlot(CrankPlot):
    """Suction and discharge chamber pressures against crank angle; dotted: inlet and outlet."""

    title = "Chamber pressures"
    slug = "pressures"
    HELP = (
        "the pressure in the two chambers (absolute). The suction chamber fills from the inlet until the "
        "cut-off (vertical dashed line), then the trapped air expands; the discharge chamber empties to the "
        "outlet. Dotted lines: inlet and outlet pressure."
    )
    SOURCE = "pressure"
    Y_LABEL = "pressure, bar (absolute)"
    SERIES = (
        Series("suction_pressure_bar", "suction / expansion chamber", C[3], 2.5, hover=("suction", "{0.000} bar")),
        Series("discharge_pressure_bar", "discharge chamber", C[9], 2.5, hover=("discharge", "{0.000} bar")),
    )

    def add_extras(self):
        self.cutoff_span = Span(location=0, dimension="height", line_color=C[3], line_dash="dashed", line_width=1)
        self.figure.add_layout(self.cutoff_span)
        self.inlet_span = Span(location=P_ATM_BAR, dimension="width", line_color=C[3], line_dash="dotted")
        self.outlet_span = Span(location=P_ATM_BAR, dimension="width", line_color=C[9], line_dash="dotted")
        self.figure.add_layout(self.inlet_span)
        self.figure.add_layout(self.outlet_span)

    def update_extras(self, res):
        self.inlet_span.location = res.params.inlet_pressure_bar_abs
        self.cutoff_span.location = res.params.inlet_cutoff_deg
        self.outlet_span.location = res.params.outlet_pressure_bar

class PVPlot(PlotView):
    """p-V indicator diagram of one gas pocket over its two revolutions."""

    title = "p–V indicator diagram"
    slug = "pv_diagram"
    HELP = (
        "one pocket of air followed through filling, expansion and discharge (two revolutions): the area "
        "inside the loop is the work the air does on the vane per cycle."
    )
    COLS = ("pocket_angle_deg", "chamber", "volume_cm3", "pressure_bar")

    def __init__(self, state, **params):
        super().__init__(state, **params)
        self.figure = figure(
            title=self.title,
            height=PLOT_HEIGHT,
            sizing_mode="stretch_width",
            x_axis_label="chamber volume, cm³",
            y_axis_label="pressure, bar (absolute)",
            tools=TOOLS,
        )
        _browser_only_autorange(self.figure)
        self.source = ColumnDataSource(_empty(self.COLS), name="pv")
        self.cursor_source = ColumnDataSource(_empty(("volume_cm3", "pressure_bar", "chamber")), name="pv_cursor")
        line = self.figure.line(
            "volume_cm3",
            "pressure_bar",
            source=self.source,
            color=C[0],
            line_width=2.5,
            legend_label="one pocket: suction then discharge",
        )
        self.figure.scatter(
            "volume_cm3",
            "pressure_bar",
            source=self.cursor_source,
            size=9,
            color=C[3],
            legend_label="chambers at the cursor",
        )
        self.figure.add_tools(
            HoverTool(
                renderers=[line],
                tooltips=[
                    ("pocket age", "@pocket_angle_deg{0}°"),
                    ("chamber", "@chamber"),
                    ("V", "@volume_cm3{0.00} cm³"),
                    ("p", "@pressure_bar{0.000} bar"),
                ],
            )
        )
        legend_outside(self.figure, 2)
        drop_unused_glyph_copies(self.figure)
        state.param.watch(self._update, ["result"])
        state.param.watch(self._update_cursor, ["crank_angle_deg"])
        self._update()

    def _update(self, *events):
        res = self.state.result
        if res is None:
            return
        fr = res.frame
        ang = fr["crank_angle_deg"].to_numpy()
        set_columns(
            self.source,
            dict(
                pocket_angle_deg=np.concatenate([ang, ang + 360.0]),
                chamber=np.array(["suction"] * len(fr) + ["discharge"] * len(fr)),
                volume_cm3=np.concatenate([fr["suction_volume_cm3"], fr["discharge_volume_cm3"]]),
                pressure_bar=np.concatenate([fr["suction_pressure_bar"], fr["discharge_pressure_bar"]]),
            ),
        )
        self._update_cursor()

    def _update_cursor(self, *events):
        res = self.state.result
        if res is None:
            return
        row = res.frame.iloc[int(self.state.crank_angle_deg)]
        set_columns(
            self.cursor_source,
            dict(
                volume_cm3=[row["suction_volume_cm3"], row["discharge_volume_cm3"]],
                pressure_bar=[row["suction_pressure_bar"], row["discharge_pressure_bar"]],
                chamber=["suction", "discharge"],
            ),
        )

    def csv_parts(self):
        return [("", self.source)]


class SectionView(PlotView):
    """The machine's cross-section to scale at the cursor angle, chambers shaded by pressure."""

    title = "Cross-section at the cursor angle"
    slug = "cross_section"
    HELP = (
        "the machine to scale at the cursor angle (paper §2, Fig. 1): the rotor (light grey) turns about O_r, "
        "the cylinder about O_c; the vane, fixed to the rotor, slides in the cylinder's slot and splits the "
        "crescent into the suction and the discharge chamber, coloured by pressure. Press play to turn it."
    )

    def __init__(self, state, **params):
        super().__init__(state, **params)
        self._make_sources()
        self._draw()
        self._add_scale_and_labels()
        drop_unused_glyph_copies(self.figure)
        state.param.watch(self._update, ["result"])
        state.param.watch(self._update_angle, ["crank_angle_deg"])
        self._update()

    def _make_sources(self) -> None:
        """The figure and the named sources the drawing reads (body, chambers, parts, points)."""
        # Equal frame width and height with equal ranges: drawn to scale.
        self.figure = figure(
            title=self.title,
            frame_width=SECTION_FRAME_PX,
            frame_height=SECTION_FRAME_PX,
            x_range=Range1d(-50, 50),
            y_range=Range1d(-50, 50),
            tools="pan,wheel_zoom,reset,save",
            x_axis_label="x, mm",
            y_axis_label="y, mm",
            toolbar_location="below",
        )
        self.figure.grid.visible = False
        self.mapper = LinearColorMapper(palette=Viridis256, low=P_ATM_BAR, high=P_ATM_BAR + 3.0)
        self.body_source = ColumnDataSource(dict(x=[0.0], y=[0.0], inner=[1.0], outer=[1.0]), name="section_body")
        self.chamber_source = ColumnDataSource(
            dict(
                xs=[[], []],
                ys=[[], []],
                chamber=["suction", "discharge"],
                pressure_bar=[np.nan, np.nan],
                volume_cm3=[np.nan, np.nan],
            ),
            name="section_chambers",
        )
        self.parts_source = ColumnDataSource(
            dict(
                xs=[[], [], []],
                ys=[[], [], []],
                part=["slot", "rotor", "vane"],
                color=["white", "#c9ccd1", "#30343a"],
            ),
            name="section_parts",
        )
        self.points_source = ColumnDataSource(dict(x=[], y=[], label=[]), name="section_points")

    def _draw(self) -> None:
        """The cylinder body, the chambers shaded by pressure (with their hover), the parts, the points."""
        f = self.figure
        f.annulus(
            "x",
            "y",
            inner_radius="inner",
            outer_radius="outer",
            source=self.body_source,
            fill_color="#8d939b",
            line_color="#555",
        )
        chambers = f.patches(
            "xs",
            "ys",
            source=self.chamber_source,
            fill_color={"field": "pressure_bar", "transform": self.mapper},
            line_color="#333",
            fill_alpha=0.9,
        )
        f.patches("xs", "ys", source=self.parts_source, fill_color="color", line_color="#333")
        f.scatter("x", "y", source=self.points_source, size=6, color="#d62728")
        f.text("x", "y", text="label", source=self.points_source, text_font_size="8pt", x_offset=4, y_offset=-2)
        f.add_tools(
            HoverTool(
                renderers=[chambers],
                tooltips=[
                    ("chamber", "@chamber"),
                    ("p", "@pressure_bar{0.000} bar"),
                    ("V", "@volume_cm3{0.00} cm³"),
                ],
            )
        )

    def _add_scale_and_labels(self) -> None:
        """The pressure colour bar below, and the angle and pressure labels in the frame."""
        f = self.figure
        f.add_layout(
            ColorBar(
                color_mapper=self.mapper,
                title="chamber pressure, bar (abs)",
                label_standoff=4,
                title_text_font_size="8pt",
                major_label_text_font_size="8pt",
                orientation="horizontal",
                height=8,
                width=SECTION_FRAME_PX - 60,
            ),
            "below",
        )
        # dark text on a light box: readable in the light and the dark theme
        box = dict(text_font_size="8pt", text_color="#222", background_fill_color="white", background_fill_alpha=0.75)
        self.angle_label = Label(x=4, y=4, x_units="screen", y_units="screen", text="", **box)
        self.pressure_label = Label(x=4, y=SECTION_FRAME_PX - 16, x_units="screen", y_units="screen", text="", **box)
        f.add_layout(self.angle_label)
        f.add_layout(self.pressure_label)

    def _update(self, *events):
        res = self.state.result
        if res is None:
            return
        p = res.params
        self.mapper.update(low=p.outlet_pressure_bar, high=p.inlet_pressure_bar_abs)
        self._update_angle()

    def section(self):
        """rvmodel's cross-section (metres) of the shown run at the cursor angle."""
        return section_of(self.state.result.params, self.state.crank_angle_deg)

    def _update_angle(self, *events):
        """Draw rvmodel.physics.section's outlines (mm); only the columns that changed are sent."""
        res = self.state.result
        if res is None:
            return
        s = self.section()
        k = 1e3  # m -> mm
        outer = s.outer_radius * k
        set_columns(self.body_source, dict(x=[0.0], y=[0.0], inner=[s.bore_radius * k], outer=[outer]))
        lim = outer * 1.08  # a margin around the drawing
        for rng in (self.figure.x_range, self.figure.y_range):
            if (rng.start, rng.end) != (-lim, lim):
                rng.update(start=-lim, end=lim)
        row = res.frame.iloc[int(self.state.crank_angle_deg)]
        set_columns(
            self.chamber_source,
            dict(
                xs=[s.suction[0] * k, s.discharge[0] * k],
                ys=[s.suction[1] * k, s.discharge[1] * k],
                chamber=["suction", "discharge"],
                pressure_bar=[float(row["suction_pressure_bar"]), float(row["discharge_pressure_bar"])],
                volume_cm3=[float(row["suction_volume_cm3"]), float(row["discharge_volume_cm3"])],
            ),
        )
        set_columns(
            self.parts_source,
            dict(
                xs=[s.slot[0] * k, s.rotor[0] * k, s.vane[0] * k],
                ys=[s.slot[1] * k, s.rotor[1] * k, s.vane[1] * k],
                part=["slot", "rotor", "vane"],
                color=["white", "#c9ccd1", "#30343a"],
            ),
        )
        set_columns(
            self.points_source,
            dict(
                x=[s.tangency[0] * k, s.rotor_centre[0] * k, 0.0],
                y=[s.tangency[1] * k, s.rotor_centre[1] * k, 0.0],
                label=["T", "O_r", "O_c"],
            ),
        )
        self.angle_label.text = f"θ = {self.state.crank_angle_deg}°, θ_c = {math.degrees(s.theta_c):.1f}°"
        self.pressure_label.text = (
            f"p_s = {row['suction_pressure_bar']:.2f}, p_d = {row['discharge_pressure_bar']:.2f} bar"
        )

    def frame(self) -> pd.DataFrame:
        """Outline points, long format: part, x_mm, y_mm."""
        rows = []
        for src, key in ((self.chamber_source, "chamber"), (self.parts_source, "part")):
            for name, xs, ys in zip(src.data[key], src.data["xs"], src.data["ys"], strict=True):
                rows.append(pd.DataFrame(dict(part=name, x_mm=np.asarray(xs, float), y_mm=np.asarray(ys, float))))
        return pd.concat(rows, ignore_index=True)

    def csv_parts(self):
        return []

SUMMARY_ROWS = (
    ("peak_output_torque_Nm", "Peak output torque", "N·m", "{:.3f}"),
    ("min_output_torque_Nm", "Minimum output torque", "N·m", "{:.3f}"),
    ("mean_output_torque_Nm", "Mean output torque", "N·m", "{:.3f}"),
    ("shaft_power_W", "Shaft power", "W", "{:.1f}"),
    ("mass_flow_g_s", "Mass flow", "g/s", "{:.2f}"),
    ("knocks_per_rev", "Knocks per revolution", "", "{:g}"),
    ("mean_speed_rpm", "Mean speed", "rpm", "{:.1f}"),
    ("runtime_s", "Model run time", "s", "{:.2f}"),
)


#: Colours from the page's theme (the Fast design tokens), so the table reads in the dark theme too.
SUMMARY_CSS = (
    ".rv-sum{border-collapse:collapse;font-size:90%;width:100%;color:var(--neutral-foreground-rest,inherit)}"
    ".rv-sum td,.rv-sum th{padding:2px 6px;text-align:right;"
    "border-bottom:1px solid var(--neutral-stroke-rest,rgba(128,128,128,.4))}"
    ".rv-sum th{font-weight:600;vertical-align:bottom}"
    ".rv-sum td:first-child,.rv-sum th:first-child{text-align:left}"
    ".rv-note{color:var(--accent-foreground-rest,#a15c00);font-size:88%;margin:2px 0}"
    ".rv-who{font-size:88%;margin:1px 0}"
)


def _fmt(fmt, v):
    if v is None:
        return "–"
    try:
        return fmt.format(v)
    except (TypeError, ValueError):
        return str(v)


class SummaryView(pn.viewable.Viewer):
    """Summary figures of the shown run (and of the pinned run beside them)."""

    def __init__(self, state: DashboardState, **params):
        super().__init__(**params)
        self.state = state
        # the table's CSS once, as a stylesheet: a <style> in every update would restyle the page
        self.pane = pn.pane.HTML("", sizing_mode="stretch_width", name="summary", stylesheets=[SUMMARY_CSS])
        self.download = pn.widgets.FileDownload(
            callback=self._csv_file,
            filename="summary.csv",
            embed=False,
            label="CSV: summary",
            color="light",
            sizing_mode="stretch_width",
        )
        state.param.watch(self._update, ["result", "pinned", "note"])
        self._update()

    def frame(self) -> pd.DataFrame:
        rows = []
        for key, label, unit, _ in SUMMARY_ROWS:
            row = dict(
                quantity=key,
                label=label,
                unit=unit,
                value=(self.state.result.summary.get(key) if self.state.result else None),
            )
            if self.state.pinned is not None:
                row["pinned_value"] = self.state.pinned.summary.get(key)
            rows.append(row)
        return pd.DataFrame(rows)

    def csv(self) -> str:
        return plain_csv(self.frame())

    def _csv_file(self):
        self.download.filename = f"summary_{file_tag(self.state)}.csv"
        return io.StringIO(self.csv())

    def _update(self, *events):
        """One row per quantity, a column for this run and one for the pinned run (narrow enough for a phone)."""
        res, pin = self.state.result, self.state.pinned
        if res is None:
            return
        runs = [("this run", res)] + ([("pinned", pin)] if pin is not None else [])
        head = "<th></th>" + "".join(f"<th>{name}</th>" for name, _ in runs)
        body = "".join(
            f"<tr><td>{label}{', ' + unit if unit else ''}</td>"
            + "".join(f"<td>{_fmt(fmt, r.summary.get(key))}</td>" for _, r in runs)
            + "</tr>"
            for key, label, unit, fmt in SUMMARY_ROWS
        )
        who = "".join(f"<p class='rv-who'><b>{name}:</b> {plain_html(run_label(r.params))}</p>" for name, r in runs)
        note = f"<p class='rv-note'>{plain_html(self.state.note)}</p>" if self.state.note else ""
        self.pane.object = f"{who}<table class='rv-sum' id='rv-summary'><tr>{head}</tr>{body}</table>{note}"

    def __panel__(self):
        return pn.Column(self.pane, pn.Row(self.download, width=200), sizing_mode="stretch_width")
