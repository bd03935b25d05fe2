"""Assembly of the dashboard: controls, plots and the page template over one state.

``Dashboard()`` builds everything for one session and runs the model once, synchronously,
so the first page already shows plots. Under ``panel serve`` :meth:`Dashboard.serve`
additionally moves later model runs off the event loop and turns model errors into
notifications. Nothing here is created at import time: every session gets its own objects.
"""

from __future__ import annotations

import io
import logging
from functools import cached_property, partial

import panel as pn
import param
from bokeh.models import CustomJS, PrintfTickFormatter, Range1d

from rvmodel.io import paramfile
from rvmodel.io.measured import MAX_TRACE_BYTES, MAX_TRACE_COLUMNS, MAX_TRACE_LINES

from . import warmup
from .compute import SessionRunner, cached_simulate
from .lessons import BY_TITLE
from .safe import plain, plain_html
from .state import (
    ADVANCED_GROUPS,
    ADVANCED_NAMES,
    CONTROLS,
    CUSTOM,
    DEFAULTS,
    MAIN_FIELDS,
    PRESETS,
    DashboardState,
    parse_params,
    run_label,
)
from .studies import StudiesView
from .upload_guard import UploadGuard
from .views import (
    ComponentsPlot,
    ContactPlot,
    PressurePlot,
    PVPlot,
    SectionView,
    SpeedPlot,
    SummaryView,
    TorquePlot,
    file_tag,
    plain_csv,
)

log = logging.getLogger(__name__)

LESSON_PROMPT = "Choose a lesson…"
#: Width of the cross-section and summary column, px (fits a 390 px phone with the page's margins).
SIDE_PX = 300
#: Advanced values are shown to four significant digits (the state keeps the exact value).
ADVANCED_FORMAT = "%.4g"
#: Below this page width (px) the sidebar starts collapsed and, when opened, sits above the plots.
NARROW_PX = 900
#: The page's own CSS: on a narrow screen the sidebar and the plots stack, and the page scrolls
#: as a whole.
PAGE_CSS = """
@media screen and (max-width: NARROWpx) {
  #content { display: block; height: auto; }
  #sidebar { width: auto !important; max-width: none; height: auto; border-right: 0; }
  #sidebar.hidden { display: none; }
  #main { height: auto; overflow: visible; padding: 0 6px; }
  #header .app-header { min-width: 0; overflow: hidden; }
  #header .title { font-size: 1.05em; white-space: nowrap; overflow: hidden; text-overflow: ellipsis; }
}
""".replace("NARROW", str(NARROW_PX))
#: Run in the page once it is ready: a narrow window starts with the sidebar collapsed.
COLLAPSE_WHEN_NARROW_JS = (
    f'if (window.innerWidth <= {NARROW_PX} && typeof closeNav === "function") closeNav()'
)
#: The look of plots that show an older run than the controls ask for.
STALE_STYLES = {"opacity": "0.35", "filter": "grayscale(60%)"}
FRESH_STYLES = {"opacity": "1"}
#: The busy indicator shows for a run still going after this (s); quicker runs just update the plots.
BUSY_DELAY_S = 0.25
#: The words on the Type-I/II switch (the one main control that is a choice).
VARIANT_OPTIONS = {"Type-I (rotor shaft)": "I", "Type-II (cylinder shaft)": "II"}


#: BokehJS (3.10) rewrites the text of each renderer's position stylesheet on every paint,
#: also when it has not changed; each rewrite makes the browser restyle, and the next
#: visual-property read (``getComputedStyle``, bokeh/bokeh#15286) pays for it: about half
#: the paint time of a plot. This skips writes of the text a sheet already holds (the
#: result is the same) and does nothing if BokehJS changes its internals.
SKIP_UNCHANGED_STYLESHEET_JS = """
try {
  const S = Bokeh.require("core/dom").InlineStyleSheet
  const write = S && S.prototype._update
  if (typeof write === "function" && !write.rvmodel_skips_unchanged) {
    const guarded = function (css) { if (this.el.textContent !== css) write.call(this, css) }
    guarded.rvmodel_skips_unchanged = true
    S.prototype._update = guarded
  }
} catch (err) {
  console.warn("rvmodel: stylesheet guard not installed", err)
}
"""


class OfflineFast(pn.theme.Fast):
    """Panel's Fast design without its Google-Fonts stylesheet.

    The template's ``font_url=""`` drops the template's own font link, but Panel adds the
    design's "font" resource to every page all the same; a classroom may be offline, so this
    design has none (the text falls back to the browser's sans-serif). Panel finds a design's
    files under its class name in lower case, hence the name "Fast" below.
    """

    _resources = {**pn.theme.Fast._resources, "font": {}}


OfflineFast.__name__ = OfflineFast.__qualname__ = "Fast"


class Slider(pn.widgets.FloatSlider):
    """A FloatSlider whose browser events are handled at once, and whose release commits
    where the slider is now.

    Panel waits 20 ms (``_debounce``, which subclasses may set) before it processes a
    widget's first change from the browser, to batch further changes. For these sliders
    the wait only delays every run by 20 ms: the runner already merges the requests of a
    drag (one run in flight per session, the newest pending one next).

    Quick key presses can deliver the release (``value_throttled``) of an earlier press
    after the newer value; Panel's link would then set the state to the older value and
    push it back to the slider. The release is taken at the slider's current value instead
    (the last value wins).
    """

    _debounce = 0

    def _process_events(self, events: dict) -> None:
        if "value_throttled" in events:
            events = {**events, "value_throttled": events.get("value", self.value)}
        super()._process_events(events)


def _served_doc():
    """The current document if it is a served session's (``panel serve``), else None (tests,
    a document of one's own)."""
    doc = pn.state.curdoc
    return doc if doc is not None and doc.session_context is not None else None


def fill_when_first_shown(holder, make_objects, watched, name: str, shown) -> None:
    """Put ``make_objects()`` into the empty layout ``holder`` the first time ``watched.<name>``
    takes a value for which ``shown(value)`` is true (a card opened, a tab chosen).

    Every session builds, themes and serialises a Bokeh model for each thing in its page
    before the page is sent; a collapsed card or a hidden tab would cost that too although
    most visitors never open them (the Advanced card and the Studies tab were 14 % of a
    first page's work). Their Panel objects exist from the start, linked to the state as
    usual; only the models wait. Once filled, the holder stays filled.
    """

    def fill(event) -> None:
        if shown(event.new) and not holder.objects:
            watched.param.unwatch(watcher)
            holder.objects = list(make_objects())

    watcher = watched.param.watch(fill, name)


class Controls(pn.viewable.Viewer):
    """Sliders, presets, the advanced section, pin, upload and the whole-run download.

    The parameter widgets are Panel's, made from the state's parameters (``from_param``),
    which rvmodel's declarations generate (:data:`app.state.ModelFields`): label with unit,
    range, step and help text come from there, and Panel links each widget to the state both
    ways. Sliders commit to the state on release (``value_throttled``), and while being
    dragged when the last model run was fast (``state.fast``); presets and other code that
    set the state move the widgets.
    """

    def __init__(self, state: DashboardState, **params):
        super().__init__(**params)
        self.state = state
        #: the main controls and the advanced section's fields, {field: widget}
        self.widgets = {name: self._main_widget(name) for name in MAIN_FIELDS}
        self.advanced_widgets = {name: self._advanced_widget(name) for name in ADVANCED_NAMES}
        self.clearance_note = pn.pane.Markdown("", styles={"color": "#a15c00", "font-size": "85%"}, margin=(0, 10))
        self._build_choosers()
        self._build_advanced()
        self._build_compare()
        self._build_upload()
        self._build_export()
        self._build_status()
        state.param.watch(self._show_computing, "computing")
        state.param.watch(self._show_error, ["error"])
        state.param.watch(self._show_note, ["note", "slot_clearance_mm"])
        state.param.watch(self._show_pin, ["pinned"])
        state.param.watch(self._show_upload, ["upload_message", "upload_ok", "trace"])
        self._show_computing()
        self._show_note()
        self._show_error()

    # --- the parameter widgets, from the state's declared parameters ----------------------
    def _main_widget(self, name: str) -> pn.widgets.Widget:
        """A slider for a number, a switch for the variant (the one main choice)."""
        prm = self.state.param[name]
        if isinstance(prm, param.Selector):
            options = {k: v for k, v in VARIANT_OPTIONS.items() if v in prm.objects}
            return pn.widgets.RadioButtonGroup.from_param(
                prm, options=options, color="primary", variant="outline", sizing_mode="stretch_width"
            )
        w = Slider.from_param(prm, throttled=True, format=CONTROLS[name].format, sizing_mode="stretch_width")
        w.param.watch(partial(self._on_drag, name), "value")
        return w

    def _on_drag(self, name: str, event) -> None:
        """While a slider is dragged (no release yet) the state follows if the model is fast."""
        if self.state.fast:
            setattr(self.state, name, event.new)

    def _advanced_widget(self, name: str) -> pn.widgets.Widget:
        """A checkbox, a list of choices or a number field (the soft range as its hint, not a limit)."""
        prm = self.state.param[name]
        if isinstance(prm, param.Boolean):
            return pn.widgets.Checkbox.from_param(prm)
        if isinstance(prm, param.Selector):
            return pn.widgets.Select.from_param(prm, options=list(prm.objects), sizing_mode="stretch_width")
        lo, hi = prm.softbounds
        # start/end None: Panel would take the soft range as the field's limits; rvmodel decides
        return pn.widgets.FloatInput.from_param(
            prm,
            start=None,
            end=None,
            placeholder=f"{lo:g} … {hi:g}",
            format=PrintfTickFormatter(format=ADVANCED_FORMAT),
            sizing_mode="stretch_width",
        )

    # --- the rest of the sidebar -----------------------------------------------------------
    def _build_choosers(self) -> None:
        """The preset box (active preset or "custom"), the lessons and the reset button."""
        self.preset = pn.widgets.Select(
            label="Preset (paper's cases)",
            options=[CUSTOM, *PRESETS],
            value=self.state.active_preset(),
            sizing_mode="stretch_width",
            description="The paper's operating point the controls are at; 'custom' once a control moves off it.",
        )
        self._showing_preset = False
        self.preset.param.watch(self._on_preset, "value")
        self.state.param.watch(self._show_preset, [*MAIN_FIELDS, *ADVANCED_NAMES])
        self.lesson = pn.widgets.Select(
            label="Lessons (guided)",
            options=[LESSON_PROMPT, *BY_TITLE],
            value=LESSON_PROMPT,
            sizing_mode="stretch_width",
            description="Short lessons from the paper: each sets the controls and explains what the plots show.",
        )
        self.reset_button = pn.widgets.Button(
            label="Reset", color="light", width=80, description="Everything back to the defaults"
        )
        self.reset_button.on_click(lambda e: self.reset())
        self.state.param.watch(self._show_lesson, "lesson")

    def _build_advanced(self) -> None:
        """The collapsed card: the parameter file upload, then the advanced fields by group."""
        self.params_upload = pn.widgets.FileInput(
            accept=".toml,text/plain", multiple=False, sizing_mode="stretch_width", label="Load parameter file",
            description="A parameter set from `rvmodel calibrate --out FIT.toml` (name = value lines).",
        )  # fmt: skip
        # onlychanged=False: the same file chosen again is read again (and its message shown again)
        self.params_upload.param.watch(self._on_params_upload, "value", onlychanged=False)
        self._params_seq = 0
        # plain text (never markup): the message quotes the file's name and content
        self.params_text = pn.pane.Str("", name="params_message", styles={"font-size": "85%"}, margin=(0, 10))
        self.state.param.watch(self._show_params, ["params_message", "params_ok"])
        items = [
            pn.pane.Markdown("**Parameter file**", margin=(6, 10, 0, 10)),
            self.params_upload,
            self.params_text,
            *[
                item
                for group, names in ADVANCED_GROUPS.items()
                for item in (
                    pn.pane.Markdown(f"**{group}**", margin=(6, 10, 0, 10)),
                    *(self.advanced_widgets[n] for n in names),
                )
            ],
        ]
        self.advanced = pn.Card(
            title="Advanced: parameters the paper does not give", collapsed=True, sizing_mode="stretch_width"
        )
        # its fields go into the page when the card is first opened
        fill_when_first_shown(self.advanced, lambda: items, self.advanced, "collapsed", lambda c: not c)

    def _build_compare(self) -> None:
        state = self.state
        self.pin_button = pn.widgets.Button(label="Pin this run", color="primary", sizing_mode="stretch_width")
        self.unpin_button = pn.widgets.Button(label="Unpin", color="light", sizing_mode="stretch_width", disabled=True)
        self.pin_button.on_click(lambda e: state.pin())
        self.unpin_button.on_click(lambda e: state.unpin())
        self.pinned_text = pn.pane.Markdown("", styles={"font-size": "85%", "color": "#666"}, margin=(0, 10))

    def _build_upload(self) -> None:
        self.upload = pn.widgets.FileInput(
            accept=".csv,text/csv", multiple=False, sizing_mode="stretch_width", label="Measured trace (CSV)"
        )
        # onlychanged=False: the same file uploaded again is read again
        self.upload.param.watch(self._on_upload, "value", onlychanged=False)
        # a file over its limit is refused in the page, before it is read (app.upload_guard)
        self.upload_guard = UploadGuard(self._on_refused_upload)
        self.upload_alert = pn.pane.Alert(
            "",
            alert_type="success",
            visible=False,
            sizing_mode="stretch_width",
            margin=(0, 10),
            name="upload_message",
        )
        self.clear_trace = pn.widgets.Button(
            label="Remove trace", color="light", disabled=True, sizing_mode="stretch_width"
        )
        self.clear_trace.on_click(lambda e: self.state.clear_trace())

    def _build_export(self) -> None:
        self.params_download = pn.widgets.FileDownload(
            callback=self._params_file,
            filename="parameters.toml",
            label="Parameter file: this run (all parameters)",
            embed=False,
            color="light",
            sizing_mode="stretch_width",
            description="The full parameter set of the shown run; Advanced → Load parameter file reads it back.",
        )
        self.run_download = pn.widgets.FileDownload(
            callback=self._run_csv,
            filename="run.csv",
            label="CSV: whole run (all columns)",
            embed=False,
            color="primary",
            sizing_mode="stretch_width",
        )

    def _build_status(self) -> None:
        """The busy indicator, its words and the model's error."""
        #: called with True/False when the busy indicator shows/hides (the page's stale marking)
        self.busy_hooks: list = []
        self.spinner = pn.indicators.LoadingSpinner(
            value=False,
            size=18,
            color="primary",
            margin=(8, 4, 0, 10),
        )
        self.status = pn.pane.Markdown("", margin=(2, 4), styles={"font-size": "85%"})
        self.error_alert = pn.pane.Alert(
            "",
            alert_type="danger",
            visible=False,
            sizing_mode="stretch_width",
            margin=(0, 10),
            name="model_error",
        )

    # --- callbacks ---------------------------------------------------------------------
    def _on_preset(self, event) -> None:
        if event.new in PRESETS and not self._showing_preset:
            self.state.apply_preset(event.new)

    def _show_preset(self, *events) -> None:
        """The preset box names the preset the controls are at, or "custom"."""
        self._showing_preset = True
        try:
            self.preset.value = self.state.active_preset()
        finally:
            self._showing_preset = False

    def _show_lesson(self, *events) -> None:
        want = self.state.lesson or LESSON_PROMPT
        if self.lesson.value != want:
            self.lesson.value = want

    def reset(self) -> None:
        """Defaults everywhere: the controls, the advanced fields, no pin, no lesson (the
        widgets follow the state through their links)."""
        self.state.reset()

    def _on_upload(self, event) -> None:
        data = event.new
        if data is None:
            return
        name = self.upload.filename or "upload.csv"
        if isinstance(name, list):
            name = name[0] if name else "upload.csv"
        self.upload.clear()  # the browser's file field, so that the same file can be chosen again
        if len(data) > MAX_TRACE_BYTES:
            self.state.upload_failed(name, f"file is {len(data) / 2**20:.1f} MB, larger than the 5 MB limit")
            return
        runner = self.state.runner
        if isinstance(runner, SessionRunner):
            self.upload_alert.param.update(object=plain(f"reading {name}…"), alert_type="info", visible=True)
            runner.upload(self.state, data, name)  # parsed on a worker thread
        else:
            self.state.load_trace(data, name)

    def _on_refused_upload(self, accept: str, name: str, size: int) -> None:
        if accept == ".csv":
            self.state.upload_failed(name, f"file is {size / 2**20:.1f} MB, larger than the 5 MB limit")
        else:
            self._params_seq += 1  # supersedes a file still being read
            self.state.apply_params(f"Not loaded: {name}: larger than {paramfile.MAX_BYTES} bytes; "
                                    "not a parameter file", name)  # fmt: skip

    def _on_params_upload(self, event) -> None:
        """Parse the file off the event loop (a worker thread), apply it on the loop; the
        newest upload wins and its message replaces the previous one."""
        data = event.new
        if data is None:
            return
        name = self.params_upload.filename or "parameters.toml"
        if isinstance(name, list):
            name = name[0] if name else "parameters.toml"
        self.params_upload.clear()  # so that the same file can be chosen again
        runner = self.state.runner
        if not isinstance(runner, SessionRunner):  # no served session (tests, notebooks): here
            self._apply_params(parse_params(data, name), name)
            return
        self._params_seq += 1
        seq = self._params_seq
        self.state.param.update(params_ok=True, params_message=f"reading {name}…")
        future = runner.executor.submit(parse_params, data, name)
        doc = runner.doc

        def done(f):
            if runner.closed:
                return
            try:
                doc.add_next_tick_callback(partial(self._params_parsed, doc, seq, f, name))
            except Exception:  # noqa: BLE001 - the session has gone
                pass

        future.add_done_callback(done)

    def _params_parsed(self, doc, seq, future, name) -> None:
        from panel.io.state import set_curdoc

        if seq != self._params_seq:
            return  # a newer upload supersedes this one
        with set_curdoc(doc):
            self._apply_params(future.result(), name)  # parse_params never raises

    def _apply_params(self, parsed, name) -> None:
        self.state.apply_params(parsed, name)  # the widgets follow the state through their links

    def _show_params(self, *events) -> None:
        self.params_text.object = self.state.params_message
        self.params_text.styles = {"font-size": "85%", "color": "#1a7f37" if self.state.params_ok else "#b42318"}

    def _run_csv(self):
        res = self.state.result
        self.run_download.filename = f"run_{file_tag(self.state)}.csv"
        return io.StringIO(plain_csv(res.frame) if res is not None else "")

    def _params_file(self):
        self.params_download.filename = f"parameters_{file_tag(self.state)}.toml"
        return io.StringIO(self.state.parameter_file())

    def _show_computing(self, *events) -> None:
        """The busy indicator; in a served page only for a run still going after BUSY_DELAY_S.

        A quick run (most are) then changes nothing in the page but the plots: showing and
        hiding the spinner for it would re-lay out the sidebar twice per slider step.
        """
        doc = _served_doc()
        if self.state.computing and doc is not None:
            doc.add_timeout_callback(partial(self._show_if_busy, doc), int(BUSY_DELAY_S * 1000))
            return
        self._set_busy(self.state.computing)

    def _show_if_busy(self, doc) -> None:
        from panel.io.state import set_curdoc

        with set_curdoc(doc):
            self._set_busy(self.state.computing)

    def _set_busy(self, busy: bool) -> None:
        if self.spinner.visible != busy:
            self.spinner.param.update(value=busy, visible=busy)
            self.status.object = "computing…" if busy else ""
            for hook in self.busy_hooks:
                hook(busy)

    def _show_error(self, *events) -> None:
        self.error_alert.object = plain(self.state.error)
        self.error_alert.visible = bool(self.state.error)

    def _show_note(self, *events) -> None:
        if self.state.note:
            self.clearance_note.object = plain(self.state.note)
        elif self.state.slot_clearance_mm == 0:
            self.clearance_note.object = "Clearance 0: rigid vane."
        else:
            self.clearance_note.object = ""

    def _show_pin(self, *events) -> None:
        pin = self.state.pinned
        self.unpin_button.disabled = pin is None
        self.pinned_text.object = plain(f"Pinned: {run_label(pin.params)}") if pin is not None else ""

    def _show_upload(self, *events) -> None:
        s = self.state
        self.upload_alert.object = plain(s.upload_message)
        self.upload_alert.alert_type = "success" if s.upload_ok else "danger"
        self.upload_alert.visible = bool(s.upload_message)
        self.clear_trace.disabled = s.trace is None

    def __panel__(self):
        w = self.widgets
        return pn.Column(
            pn.Row(self.spinner, self.status, pn.HSpacer(), self.reset_button, height=36, sizing_mode="stretch_width"),
            self.error_alert,
            self.lesson,
            self.preset,
            w["inlet_pressure_bar_g"],
            w["speed_rpm"],
            w["flywheel_inertia_kgm2"],
            w["variant"],
            w["slot_clearance_mm"],
            self.clearance_note,
            self.advanced,
            pn.pane.Markdown("**Compare**", margin=(8, 10, 0, 10)),
            pn.Row(self.pin_button, self.unpin_button, sizing_mode="stretch_width"),
            self.pinned_text,
            pn.pane.Markdown("**Measured trace** (CSV, format of measured/README.md)", margin=(8, 10, 0, 10)),
            pn.pane.Markdown(
                f"At most {MAX_TRACE_BYTES // 2**20} MB, {MAX_TRACE_LINES:,} lines and {MAX_TRACE_COLUMNS} columns; "
                "large traces are thinned for drawing, the CSV export keeps every point.",
                styles={"font-size": "80%", "color": "#666"},
                margin=(0, 10),
                name="upload_limits",
            ),
            self.upload,
            self.upload_alert,
            self.upload_guard.field,
            self.clear_trace,
            pn.pane.Markdown("**Export**", margin=(8, 10, 0, 10)),
            self.run_download,
            self.params_download,
            sizing_mode="stretch_width",
        )


class Dashboard(pn.viewable.Viewer):
    """The whole page over one :class:`DashboardState`."""

    def __init__(self, state: DashboardState | None = None, simulate=None, **params):
        super().__init__(**params)
        self.state = state if state is not None else DashboardState(simulate=simulate or cached_simulate)
        if self.state.result is None and warmup.ready():  # else serve() asks for it off the loop
            self.state.update()
        s = self.state
        self._build_views()
        self._build_player()
        s.param.watch(self._notify, "error_count")
        self._build_lesson_card()
        self.stale = pn.pane.Markdown("", name="stale_banner", visible=False, margin=(0, 10),
                                      styles={"font-weight": "600", "color": "#b35900"})  # fmt: skip
        self._stale_shown = False
        self.controls.busy_hooks.append(self._set_stale)  # shown and hidden with the busy indicator
        self.studies = StudiesView(s, on_open=self.open_point)
        # an explicit least width: the Studies controls (380 px) would otherwise set the least
        # width of the whole tab set and make a phone scroll sideways on the single-run tab too
        studies_tab = pn.Column(sizing_mode="stretch_width", min_width=280, styles={"overflow-x": "auto"})
        self.tabs = pn.Tabs(
            ("Single run", pn.Column(*self.main_area(), sizing_mode="stretch_width")),
            ("Studies", studies_tab),
            # static tabs: dynamic ones would re-create the single-run plots at every switch
            dynamic=False,
            sizing_mode="stretch_width",
        )
        # the Studies view goes into the page when its tab is first chosen
        fill_when_first_shown(studies_tab, lambda: [self.studies.panel()], self.tabs, "active", lambda a: a == 1)
        # the views after the output-torque plot: in a served page once the browser has shown
        # the rest (see above _fill_deferred); elsewhere at once
        if _served_doc() is not None:
            pn.state.onload(self._fill_deferred)
        else:
            self._fill_deferred()

    def _build_views(self) -> None:
        """The output-torque plot on the crank-angle range the plots share, and the controls.
        The other views are built at their first use (the properties below)."""
        s = self.state
        self.x_range = Range1d(0, 360, bounds=(0, 360))
        self.torque = TorquePlot(s, self.x_range)
        self.controls = Controls(s)

    # The views after the output-torque plot. Bokeh answers a new visitor's first request
    # only once it has built a model for everything in the page, and the server answers no
    # one else meanwhile; a served page therefore gets these views when the browser has shown
    # the rest (_fill_deferred): its first answer builds 151 models instead of 494. Each view
    # starts from the state's current result.
    @cached_property
    def section(self) -> SectionView:
        return SectionView(self.state)

    @cached_property
    def summary(self) -> SummaryView:
        return SummaryView(self.state)

    @cached_property
    def components(self) -> ComponentsPlot:
        return ComponentsPlot(self.state, self.x_range)

    @cached_property
    def speeds(self) -> SpeedPlot:
        return SpeedPlot(self.state, self.x_range)

    @cached_property
    def pressures(self) -> PressurePlot:
        return PressurePlot(self.state, self.x_range)

    @cached_property
    def contact(self) -> ContactPlot:
        return ContactPlot(self.state, self.x_range)

    @cached_property
    def pv(self) -> PVPlot:
        return PVPlot(self.state)

    def _fill_deferred(self) -> None:
        """Put the views after the output-torque plot into the page (once): the cross-section
        with its player and the summary beside it, the other plots below. If building them
        fails, the page says so where they would be (the controls and the output torque stay)
        and the server's log has the traceback."""
        if self.side.objects:
            return
        try:
            self._fill_deferred_views()
        except Exception as exc:
            log.exception("the dashboard's lower views could not be built")
            self.side.objects = [
                pn.pane.Alert(
                    "The cross-section, the summary and the plots below could not be built "
                    f"({plain(type(exc).__name__)}: {plain(str(exc)[:300])}). Reloading the page tries "
                    "again; the server's log has the details.",
                    alert_type="danger", name="deferred_failed",
                )
            ]  # fmt: skip

    def _fill_deferred_views(self) -> None:
        section = pn.Column(
            pn.pane.Bokeh(self.section.figure),
            self.player,
            self.section.help_pane(),
            self.section.download,
            width=SIDE_PX,
            width_policy="fixed",
            height_policy="fit",  # (not sizing_mode "fixed": Bokeh wants a height for it, W-1005)
        )
        self.side.objects = [section, self.summary]
        self.lower_row.objects = [self.components, self.speeds, self.pressures, self.contact, self.pv]

    def _build_player(self) -> None:
        """The player that turns the crank angle (the cross-section and the plots' cursor)."""
        s = self.state
        self.player = pn.widgets.Player(
            label="Crank angle, deg",
            start=0,
            end=359,
            step=3,
            value=s.crank_angle_deg,
            interval=120,
            loop_policy="loop",
            show_loop_controls=False,
            show_value=True,
            width=290,
            value_align="start",
        )
        self.player.param.watch(lambda e: setattr(s, "crank_angle_deg", int(e.new) % 360), "value")

    def _build_lesson_card(self) -> None:
        """The open lesson's title and text beside the plots, and its close button."""
        self.lesson_title = pn.pane.Markdown("", name="lesson_title", margin=(0, 10))
        self.lesson_text = pn.pane.Markdown("", name="lesson_text", margin=(0, 10), styles={"font-size": "105%"})
        self.close_lesson = pn.widgets.Button(label="Close lesson", color="light", width=120)
        self.close_lesson.on_click(lambda e: self.open_lesson(None))
        self.lesson_card = pn.Column(
            self.lesson_title,
            self.lesson_text,
            self.close_lesson,
            visible=False,
            min_width=300,
            sizing_mode="stretch_width",
            styles={"border-left": "4px solid #1f77b4", "padding-left": "6px", "max-width": "75em"},
            name="lesson_card",
        )
        self.controls.lesson.param.watch(self._on_lesson_select, "value")
        self.state.param.watch(self._on_lesson_closed, "lesson")

    def open_point(self, values: dict) -> None:
        """Show one operating point of a study in the single-run view (a click on a study plot)."""
        self.state.param.update(**values)
        self.tabs.active = 0

    @property
    def plots(self):
        """The plot views, by the name of their main data source."""
        return {
            "torque": self.torque,
            "components": self.components,
            "speed": self.speeds,
            "pressure": self.pressures,
            "contact": self.contact,
            "pv": self.pv,
            "section_chambers": self.section,
        }

    # --- lessons --------------------------------------------------------------------------
    def _on_lesson_select(self, event) -> None:
        if event.new in BY_TITLE and event.new != self.state.lesson:
            self.open_lesson(event.new)

    def _on_lesson_closed(self, event) -> None:
        if not event.new:  # closed, or a reset
            self.lesson_card.visible = False
            self.player.direction = 0

    def open_lesson(self, title: str | None) -> None:
        """Open a lesson: its settings (the rest at the defaults), its comparison pinned, its text.

        ``None`` closes the lesson (the controls stay where they are). The comparison is run
        like any other run: on a worker thread in a served page, then pinned.
        """
        s = self.state
        if title is None:
            s.lesson = ""
            return
        lesson = BY_TITLE[title]
        s.base = DEFAULTS
        s.param.update(lesson=title, pinned=None)
        self.lesson_title.object = f"**Lesson {plain(lesson.title)}**"
        self.lesson_text.object = lesson.text
        self.lesson_card.visible = True
        s.param.update(**s.lesson_values(lesson.settings))
        self.player.direction = 1 if lesson.play else 0
        if lesson.pin is not None:
            self._pin_run(title, DEFAULTS.replace(**s.lesson_values(lesson.pin)))

    def _pin_run(self, title: str, p) -> None:
        """Run ``p`` and pin it, if the lesson ``title`` is still open when it is done."""
        s = self.state

        def show(res) -> None:
            if s.lesson == title:
                s.pinned = res

        runner = s.runner
        if not isinstance(runner, SessionRunner):
            show(s.run(p)[0])
            return
        doc = runner.doc
        future = runner.executor.submit(s.run, p)

        def done(fut) -> None:
            if fut.exception() is None and not runner.closed:
                doc.add_next_tick_callback(partial(self._in_doc, doc, show, fut.result()[0]))

        future.add_done_callback(done)

    @staticmethod
    def _in_doc(doc, fn, *args) -> None:
        from panel.io.state import set_curdoc

        with set_curdoc(doc):
            fn(*args)

    # --- stale marking --------------------------------------------------------------------
    def _set_stale(self, stale: bool) -> None:
        """Dim the plots and name the run being computed (while the busy indicator shows)."""
        if stale:
            self.stale.object = plain(
                f"Out of date: computing {self.state.pending_label()}. "
                "The plots still show the previous run and are dimmed until the new one arrives."
            )
        if stale != self._stale_shown:
            self._stale_shown = stale
            self.stale.visible = stale
            self.plot_area.styles = STALE_STYLES if stale else FRESH_STYLES

    def serve(self) -> Dashboard:
        """Set up for a served session: run the model off the event loop from now on."""
        doc = _served_doc()
        if doc is not None:
            doc.js_on_event("document_ready", CustomJS(code=SKIP_UNCHANGED_STYLESHEET_JS))
            doc.js_on_event("document_ready", CustomJS(code=COLLAPSE_WHEN_NARROW_JS))
            self.controls.upload_guard.install(doc)
            self.state.runner = runner = SessionRunner(doc)
            if self.state.result is None:  # the model is being prepared (app.warmup)
                runner(self.state)
            # the browser has gone: stop its run (it would hold a worker for up to the budget)
            doc.on_session_destroyed(runner.close)
            self.studies.serve(doc)
            pn.state.on_session_destroyed(lambda ctx: self.studies.state.cancel())
        return self

    def _notify(self, event) -> None:
        notes = pn.state.notifications
        if notes is not None and self.state.error:
            notes.error(plain_html(self.state.error) + " — the plots show the last good run.", duration=8000)

    def main_area(self):
        """The open lesson on top, the stale marking, the plots, which wrap onto new lines as the page narrows.

        Each plot is at least 480 px wide where the page has room (300 px on a phone), so on a
        narrow page they stack in one column; the cross-section and the summary keep their size.
        """
        # the cross-section and summary column and the lower plots, filled by _fill_deferred
        self.side = pn.Column(width=SIDE_PX, width_policy="fixed", height_policy="fit", name="section_and_summary")
        self.lower_row = pn.FlexBox(gap="8px", sizing_mode="stretch_width", name="lower_plots")
        self.plot_area = pn.Column(
            pn.FlexBox(self.torque, self.side, gap="8px", sizing_mode="stretch_width"),
            self.lower_row,
            sizing_mode="stretch_width",
            name="plot_area",
        )
        return [self.lesson_card, self.stale, self.plot_area]

    def template(self):
        return pn.template.FastListTemplate(
            design=OfflineFast,
            title="Revolving vane air expander — torque dashboard (rvmodel)",
            sidebar=[self.controls],
            # the banner in the same card as the tabs: the template draws each main item as a card,
            # and a hidden banner of its own would leave an empty one on top
            main=[pn.Column(warmup.status_panel(), self.tabs, sizing_mode="stretch_width")],
            sidebar_width=340,
            accent="#1f77b4",
            header_background="#1f4e79",
            font_url="",  # no Google Fonts: the page must work offline (lab networks, Docker)
            # no header spinner: Panel spins it for every event of any session, for about 0.5 s,
            # and its animation costs the browser ~70 ms of CPU per slider step (measured);
            # the controls' own indicator shows for a run that takes longer than BUSY_DELAY_S
            busy_indicator=None,
            raw_css=[PAGE_CSS],
        )

    def __panel__(self):
        return pn.Row(pn.Column(self.controls, width=340), self.tabs)
