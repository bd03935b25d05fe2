"""The dashboard's state: one ``param.Parameterized`` per browser session, no Panel imports.

It holds the operating point the user chose (the parameters the controls edit), the last good
model result, a pinned run, an uploaded measured trace and the messages the page shows. It
calls :func:`rvmodel.simulate` (through a cache supplied by the app) and holds no physics.
The views in :mod:`app.views` read it; :mod:`app.main` only assembles.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable

import param

import rvmodel
from rvmodel.io import measured
from rvmodel.parameters import MAIN

from .docs_links import link_docs

log = logging.getLogger(__name__)

DEFAULTS = rvmodel.Parameters()
_DESCRIBE = {d["name"]: d for d in rvmodel.Parameters.describe()}

#: The controls the page offers, as rvmodel declares them (rvmodel.Parameters field metadata).
CONTROLS = rvmodel.Parameters.controls()
#: The main controls (sliders / a switch); values go unchanged into rvmodel.Parameters.
MAIN_FIELDS = tuple(rvmodel.Parameters.controls(MAIN))
#: The parameters the paper does not give, shown in the "advanced" section, by group.
ADVANCED_GROUPS: dict[str, tuple[str, ...]] = {
    g: tuple(n for n, c in CONTROLS.items() if c.group == g) for g in dict.fromkeys(c.group for c in CONTROLS.values())
}
del ADVANCED_GROUPS[MAIN]
ADVANCED_NAMES = tuple(n for names in ADVANCED_GROUPS.values() for n in names)
MODEL_FIELDS = MAIN_FIELDS + ADVANCED_NAMES


def describe(name: str) -> dict:
    """rvmodel's description of a parameter (name, default, unit, provenance, allowed, doc)."""
    return _DESCRIBE[name]


#: Unit spellings of rvmodel's declarations as a page shows them.
_UNIT_TEXT = {"mm^2": "mm²", "kg m^2": "kg m²", "m^2": "m²"}
#: Name suffixes that only repeat the unit (``radial_gap_um`` is "Radial gap, µm").
_UNIT_SUFFIXES = ("_mm2", "_kgm2", "_Nms", "_mm", "_um", "_deg", "_bar", "_K", "_W", "_Nm")
#: Symbols the declarations' docs use for a field (``friction_xi`` is "Friction ξ").
_SYMBOLS = {"xi": "ξ", "zeta": "ζ"}


def unit_text(name: str) -> str:
    """The unit of a field as the page shows it ("" for a dimensionless one)."""
    unit = describe(name)["unit"]
    return "" if unit in ("-", "") else _UNIT_TEXT.get(unit, unit)


def label(name: str) -> str:
    """The control's label: the declared one (main controls), else words from the name, unit.

    ``inlet_area_mm2`` reads "Inlet area, mm²", ``friction_zeta_Nms`` "Friction ζ, N m s/rad":
    the field's name without the unit suffix, in words, then the declared unit.
    """
    c, unit = CONTROLS[name], unit_text(name)
    if c.label:
        return c.label
    stem = name
    for suffix in _UNIT_SUFFIXES:
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    words = [_SYMBOLS.get(w, w) for w in stem.split("_")]
    text = " ".join(words)
    text = text[0].upper() + text[1:]
    return f"{text}, {unit}" if unit else text


def help_text(name: str) -> str:
    """The help text of a field's control: the declared hint (main controls), else rvmodel's
    doc, unit, allowed range and source (its docs citations as links to the served docs)."""
    c, d = CONTROLS[name], describe(name)
    if c.group == MAIN and c.hint:
        return c.hint
    return (
        f"{d['doc']} Unit: {d['unit']}. Allowed by rvmodel: {d['allowed']}. "
        f"Source: {link_docs(d['provenance'])}."
    )


def _param(name: str) -> param.Parameter:
    """The state's parameter for a model field, generated from its rvmodel declaration.

    Main controls get the offered range as hard bounds (the sliders' ends); an advanced
    field gets it as soft bounds only: rvmodel's validation decides what is allowed there
    and its message is shown when it refuses a value. An advanced number may be None for
    a moment: a cleared number field, which the state puts back (:meth:`DashboardState._on_model_change`).
    """
    c = CONTROLS[name]
    default = getattr(DEFAULTS, name)
    common = dict(doc=help_text(name), label=label(name))
    if isinstance(default, bool):
        return param.Boolean(default, **common)
    if isinstance(default, str):
        return param.Selector(default=default, objects=list(describe(name)["choices"]), **common)
    if c.group == MAIN:
        return param.Number(float(default), bounds=c.soft, step=c.step, **common)
    return param.Number(float(default), softbounds=c.soft, step=c.step, allow_None=True, **common)


#: The model fields the page offers, as param parameters generated from rvmodel's declarations
#: (param's own class factory: the state below inherits them).
ModelFields = param.parameterized_class("ModelFields", {name: _param(name) for name in MODEL_FIELDS})


#: Presets: the paper's six Table-3 operating points (Fig. 6a-f) and its design cases.
TABLE3_PRESETS = {
    f"Table 3 / Fig. 6{letter}: {rpm} rpm, {bar} bar(g)": dict(speed_rpm=float(rpm), inlet_pressure_bar_g=float(bar))
    for letter, rpm, bar in (
        ("a", 120, 2),
        ("b", 120, 3),
        ("c", 236, 2),
        ("d", 240, 3),
        ("e", 360, 2),
        ("f", 360, 3),
    )
}
#: The paper does not give the flywheel of Fig. 11; 2e-3 kg m² (about the cylinder's inertia) is a choice.
DESIGN_PRESETS = {
    "Fig. 11: 600 rpm, 5 bar(g), no flywheel": dict(
        speed_rpm=600.0, inlet_pressure_bar_g=5.0, variant="I", flywheel_inertia_kgm2=0.0
    ),
    "Fig. 11: flywheel 2e-3 kg m² (assumed)": dict(
        speed_rpm=600.0, inlet_pressure_bar_g=5.0, variant="I", flywheel_inertia_kgm2=2e-3
    ),
    "Fig. 12: 600 rpm, 5 bar(g), Type-II": dict(
        speed_rpm=600.0, inlet_pressure_bar_g=5.0, variant="II", flywheel_inertia_kgm2=0.0
    ),
}
PRESETS = {
    name: {"variant": "I", "flywheel_inertia_kgm2": 0.0, "slot_clearance_mm": 0.0, **values}
    for name, values in {**TABLE3_PRESETS, **DESIGN_PRESETS}.items()
}

#: What the preset box shows when the controls match no preset.
CUSTOM = "custom"


def preset_of(values: dict, base=DEFAULTS) -> str:
    """The name of the preset the model fields ``values`` are at, else :data:`CUSTOM`.

    A preset names five main settings; the other fields must be at the package defaults
    (a loaded parameter file or a moved advanced field makes the point "custom").
    """
    if base != DEFAULTS:
        return CUSTOM
    for name, preset in PRESETS.items():
        want = {n: getattr(DEFAULTS, n) for n in MODEL_FIELDS} | preset
        if all(values.get(n) == v for n, v in want.items()):
            return name
    return CUSTOM


#: Where the prototype's torque was measured (paper §3, Table 3): speed, pressure as tested.
#: Table 3 holds one figure per point, the peak output torque; the project has no measured curves.
TABLE3_NOTE = (
    "Measured data: Table 3 of the paper gives one number per operating point, the peak output torque "
    "of the Type-I prototype at 120, 236/240 and 360 rpm with 2 and 3 bar(g) (§3–4). Only the peaks are "
    "drawn as measured, and only at those six points; an uploaded trace is drawn as points."
)


def measured_case(p: rvmodel.Parameters) -> dict | None:
    """The Table-3 row measured at ``p``'s operating point, or None (no measurement there).

    The prototype was a Type-I expander without a flywheel, run at the six speed/pressure
    pairs of Table 3; any other point, variant or flywheel has no measurement.
    """
    if p.variant != "I" or p.flywheel_inertia_kgm2 != 0:
        return None
    case = measured.nearest_table3_case(p.speed_rpm, p.inlet_pressure_bar_g)
    if abs(case["speed_rpm"] - p.speed_rpm) < 1e-9 and abs(case["inlet_bar_g"] - p.inlet_pressure_bar_g) < 1e-9:
        return case
    return None


def measurement_note(p: rvmodel.Parameters) -> str:
    """One line on the measurement at ``p``: the Table-3 peak drawn, or that none exists and the nearest."""
    case = measured.nearest_table3_case(p.speed_rpm, p.inlet_pressure_bar_g)
    where = f"{case['speed_rpm']:g} rpm, {case['inlet_bar_g']:g} bar(g)"
    if measured_case(p) is not None:
        return (
            f"Measured here: the prototype's peak output torque, {case['measured_peak_Nm']:.3f} N·m "
            f"(Table 3, {where}); the paper calculated {case['paper_peak_Nm']:.3f} N·m."
        )
    why = "" if p.variant == "I" and p.flywheel_inertia_kgm2 == 0 else " (the prototype was Type-I, no flywheel)"
    return (
        f"No measurement exists at this point{why}. The nearest measured point is Table 3, {where}: "
        f"peak {case['measured_peak_Nm']:.3f} N·m. It is not drawn."
    )


#: A model run faster than this (s) lets the plots follow a slider while it is dragged.
FAST_RUN_S = 0.15


def knocking_note(res) -> str:
    """One line on the vane knocking of a result ("" for the rigid vane)."""
    s = res.summary
    if res.params.slot_clearance_mm <= 0:
        return ""
    text = (
        f"Vane knocking: {s['knocks_per_rev']:.0f} knocks per revolution, largest contact force "
        f"{s['max_contact_force_N']:.0f} N, impact speed up to {s['max_impact_speed_m_s'] * 1e3:.0f} mm/s."
    )
    if not s.get("periodic", True):
        text += (
            f" The knocking does not repeat from one revolution to the next: the plots show the last of "
            f"{s['revolutions']} revolutions; its peak varies by {s['peak_output_torque_spread_Nm']:.3f} N·m."
        )
    return text


def parse_params(data: bytes | str, filename: str) -> rvmodel.Parameters | str:
    """A parameter file's set over the page's defaults, or the one-line message why it is not
    loaded. Thread-safe and bounded (rvmodel.io.paramfile): the dashboard runs it off the event
    loop. Never raises: any failure is a message, so it always replaces the previous one."""
    from rvmodel.io import paramfile

    try:
        return paramfile.loads(data, DEFAULTS, filename)
    except paramfile.ParameterFileError as exc:
        return f"Not loaded: {exc}"
    except Exception as exc:  # noqa: BLE001 - a bug, not the file: still one line in the page
        log.exception("parameter file %r", filename[:200])
        return f"Not loaded: {filename[:200]}: {type(exc).__name__}"


def run_label(p: rvmodel.Parameters) -> str:
    """Short human description of an operating point, for legends and file headers."""
    text = f"Type-{p.variant}, {p.speed_rpm:g} rpm, {p.inlet_pressure_bar_g:g} bar(g)"
    if p.flywheel_inertia_kgm2:
        text += f", flywheel {p.flywheel_inertia_kgm2:g} kg m²"
    if p.slot_clearance_mm:
        text += f", clearance {p.slot_clearance_mm:g} mm"
    return text


class DashboardState(ModelFields):
    """Operating point, last good result, pinned run and uploaded trace of one session.

    Changing any model parameter calls :meth:`request_update`: synchronously by default
    (unit tests, scripts), or through ``runner`` (the served app runs the model on a worker
    thread and applies the result on the session's event loop, see :mod:`app.compute`).
    A parameter set the model rejects, or a model error, sets :attr:`error` and bumps
    :attr:`error_count`; :attr:`result` keeps the last good run.
    """

    # --- the model parameters the page offers: inherited from ModelFields ---------------

    # --- view state -------------------------------------------------------------------
    crank_angle_deg = param.Integer(90, bounds=(0, 359), label="Crank angle, deg")

    # --- outputs (set by the state itself, read by the views) -------------------------
    result = param.Parameter(None, doc="Last good rvmodel.Result.")
    pinned = param.Parameter(None, doc="A pinned rvmodel.Result overlaid on the plots, or None.")
    trace = param.Parameter(None, doc="Uploaded measured trace (DataFrame of rvmodel.io.measured.load_trace).")
    trace_name = param.String("")
    upload_message = param.String("", doc="Result of the last upload, shown in the page.")
    upload_ok = param.Boolean(True)
    params_message = param.String("", doc="Result of the last parameter-file load (plain text).")
    params_ok = param.Boolean(True)
    error = param.String("", doc="Message of the last failed run; empty after a good run.")
    error_count = param.Integer(0, doc="Number of failed runs so far (a change means: notify).")
    note = param.String("", doc="Remark on the shown run (e.g. rigid model used for a clearance).")
    computing = param.Boolean(False)
    lesson = param.String("", doc="Title of the lesson the page shows; empty when none is open.")
    model_runtime_s = param.Number(None, allow_None=True, doc="rvmodel's runtime of the shown result.")

    def __init__(self, simulate: Callable | None = None, **params):
        super().__init__(**params)
        self._simulate = simulate or rvmodel.simulate
        #: the parameters the controls do not edit come from here (a loaded parameter file)
        self.base = DEFAULTS
        self.runner: Callable[[DashboardState], None] | None = None
        self._runtimes: deque[float] = deque(maxlen=3)
        self._putting_back = False
        self.param.watch(self._on_model_change, list(MODEL_FIELDS))

    # --- model parameters ---------------------------------------------------------------
    def model_values(self) -> dict:
        """The model parameters as the controls hold them, {field: value}."""
        return {name: getattr(self, name) for name in MODEL_FIELDS}

    def parameters(self) -> rvmodel.Parameters:
        """rvmodel.Parameters of the controls; raises ValueError (rvmodel's message) if refused."""
        return self.base.replace(**self.model_values())

    @property
    def fast(self) -> bool:
        """True if the model is fast enough to follow a slider while it is dragged.

        Judged by the quickest of the last three runs shown (rvmodel's own runtime_s), so
        the first run of a process, which compiles the model's kernels, does not count
        against it for long.
        """
        return bool(self._runtimes) and min(self._runtimes) < FAST_RUN_S

    # --- running the model --------------------------------------------------------------
    def run(self, p: rvmodel.Parameters, cancel=None, timeout_s: float | None = None):
        """Run the model for ``p``; thread-safe (touches no state). Returns (result, note).

        ``cancel`` (an rvmodel.CancelToken) and ``timeout_s`` go to the simulate function
        (rvmodel's: it stops with RunCancelled / RunTimeout). The note reports the vane
        knocking of a run with a slot clearance, and says so when the knocking did not
        settle into a repeating pattern (rvmodel's ``periodic``): the plots then show the
        last revolution of several different ones.
        """
        kwargs = {}
        if cancel is not None:
            kwargs["cancel"] = cancel
        if timeout_s is not None:
            kwargs["timeout_s"] = timeout_s
        res = self._simulate(p, **kwargs)
        return res, knocking_note(res)

    def apply(self, res, note: str = "") -> None:
        """Show a good result."""
        runtime = res.summary.get("runtime_s")
        if runtime is not None:
            self._runtimes.append(float(runtime))
        self.param.update(
            result=res,
            note=note,
            error="",
            model_runtime_s=float(runtime) if runtime is not None else None,
        )

    def fail(self, exc: BaseException) -> None:
        """Report a refused parameter set or a model error; the last good result stays."""
        kind = "Parameters refused" if isinstance(exc, ValueError) else "Model error"
        self.param.update(error=f"{kind}: {exc}", error_count=self.error_count + 1)

    def update(self) -> None:
        """Run the model for the current controls now (synchronously) and show the result."""
        try:
            p = self.parameters()
            res, note = self.run(p)
        except (ValueError, RuntimeError, ArithmeticError) as exc:
            self.fail(exc)
            return
        except Exception as exc:  # a bug in the model must not take the page down
            log.exception("rvmodel.simulate failed")
            self.fail(RuntimeError(f"{type(exc).__name__}: {exc}"))
            return
        self.apply(res, note)

    def request_update(self) -> None:
        if self.runner is None:
            self.update()
        else:
            self.runner(self)

    def _on_model_change(self, *events) -> None:
        cleared = [e for e in events if e.new is None]
        if cleared:
            self._put_back(cleared)
        if self._putting_back or len(cleared) == len(events):
            return
        self.request_update()

    def _put_back(self, cleared) -> None:
        """A cleared number field (None) goes back to its value, with a message; no run for it."""
        self._putting_back = True
        try:
            self.param.update({e.name: e.old for e in cleared})
        finally:
            self._putting_back = False
        e = cleared[0]
        self.fail(ValueError(f"{self.param[e.name].label} needs a value; it is back at {e.old:g}"))

    # --- presets, reset, lessons, pin, upload -------------------------------------------
    def apply_preset(self, name: str) -> None:
        """Set the controls to one of :data:`PRESETS` (one model run)."""
        self.param.update(**PRESETS[name])

    def active_preset(self) -> str:
        """The preset the controls are at, or :data:`CUSTOM`."""
        return preset_of(self.model_values(), self.base)

    def reset(self) -> None:
        """Back to the start: package defaults for every field, nothing pinned, no lesson (one run)."""
        self.base = DEFAULTS
        self.param.update(pinned=None, lesson="", params_message="", params_ok=True)
        changed = {n: getattr(DEFAULTS, n) for n in MODEL_FIELDS if getattr(self, n) != getattr(DEFAULTS, n)}
        if changed:
            self.param.update(**changed)
        else:
            self.request_update()

    def pending_label(self) -> str:
        """The operating point the controls now ask for (what a running run will show)."""
        try:
            return run_label(self.parameters())
        except ValueError:
            return "settings the model refuses"

    def lesson_values(self, settings: dict) -> dict:
        """All model fields for a lesson's ``settings``: the defaults, then the settings."""
        return {n: getattr(DEFAULTS, n) for n in MODEL_FIELDS} | settings

    def parameter_file(self) -> str:
        """The shown run's full parameter set in rvmodel's parameter-file format (TOML)."""
        from rvmodel.io import paramfile

        if self.result is None:
            return ""
        return paramfile.dumps(self.result.params, header=[f"rvmodel dashboard: {run_label(self.result.params)}"])

    def pin(self) -> None:
        """Pin the shown run so that the next runs are drawn over it."""
        if self.result is not None:
            self.pinned = self.result

    def unpin(self) -> None:
        self.pinned = None

    def load_trace(self, data: bytes | str, filename: str = "upload.csv") -> bool:
        """Overlay a measured trace (format of measured/README.md).

        A malformed file sets :attr:`upload_message` to rvmodel's line-numbered message and
        changes nothing else (a trace shown before stays). Returns True on success.
        """
        try:
            df = measured.load_trace(data)
        except measured.MeasuredDataError as exc:
            self.upload_failed(filename, exc)
            return False
        self.show_trace(df, filename)
        return True

    def upload_failed(self, filename: str, exc) -> None:
        """Report a file that was not loaded (the trace shown before stays)."""
        self.param.update(upload_ok=False, upload_message=f"{filename} was not loaded: {exc}")

    def show_trace(self, df, filename: str) -> None:
        """Overlay a parsed trace (rvmodel.io.measured.load_trace's frame)."""
        cols = ", ".join(df.columns)
        self.param.update(
            trace=df,
            trace_name=filename,
            upload_ok=True,
            upload_message=f"{filename}: {len(df)} points ({cols}) overlaid.",
        )

    def load_params(self, data: bytes | str, filename: str = "parameters.toml") -> bool:
        """Load a parameter file (``rvmodel calibrate --out``; rvmodel.io.paramfile format).

        Its values become the controls' values and the base of the fields the page has no
        control for; one model run follows. A bad file changes nothing and sets
        :attr:`params_message` to rvmodel's one-line message (file, line, field).
        """
        return self.apply_params(parse_params(data, filename), filename)

    def apply_params(self, parsed: rvmodel.Parameters | str, filename: str) -> bool:
        """Apply what :func:`parse_params` gave: a parameter set, or the message that replaces
        the previous one (the file is then not loaded)."""
        if isinstance(parsed, str):
            self.param.update(params_ok=False, params_message=parsed)
            return False
        p = parsed
        changed = [n for n in p.to_dict() if getattr(p, n) != getattr(DEFAULTS, n)]
        self.base = p
        controls = {n: getattr(p, n) for n in MODEL_FIELDS if getattr(p, n) != getattr(self, n)}
        self.param.update(
            params_ok=True, params_message=f"{filename}: loaded ({len(changed)} values differ from the defaults)."
        )
        if controls:
            self.param.update(**controls)  # one model run (the watchers see one batch)
        else:
            self.request_update()  # only fields without a control changed
        return True

    def clear_trace(self) -> None:
        self.param.update(trace=None, trace_name="", upload_ok=True, upload_message="")

    def table3_case(self) -> dict | None:
        """The paper's Table-3 row nearest to the shown run (measured and paper peaks)."""
        if self.result is None:
            return None
        p = self.result.params
        return measured.nearest_table3_case(p.speed_rpm, p.inlet_pressure_bar_g)

    def measured_case(self) -> dict | None:
        """The Table-3 row measured at the shown run's point, or None (see :func:`measured_case`)."""
        return None if self.result is None else measured_case(self.result.params)
