"""Command line: ``rvmodel simulate | validate | params | calibrate | sweep | paper`` (also ``python -m rvmodel``).

::

    rvmodel simulate --inlet-bar-g 3 --speed-rpm 240 --variant I --flywheel-kgm2 0 \\
                     --clearance-mm 0 [--set FIELD=VALUE ...] [--csv FILE] [--json FILE]
    rvmodel validate [--json FILE]     # the paper's Table 3: measured, paper, this model, errors
    rvmodel params [--json FILE]       # every parameter: name, default, unit, provenance, range
    rvmodel sweep FIELD=START:STOP:N FIELD=V1,V2 ... [--points FILE.csv] [--set F=V ...]
                  [--params FILE] [--dask tcp://HOST:PORT [--dask-timeout S]] [--per-angle DIR]
                  [--max-points N] --out TABLE.csv
    rvmodel paper --out DIR            # data + index.html behind Table 3 and Figs. 6-8, 10-12

Units are those of the :class:`~rvmodel.Parameters` field names (bar gauge, rev/min, kg m^2,
mm). ``--set`` takes any field by its Python name; the value is parsed by the field's type
(numbers, ``true``/``false`` for switches, the listed words for choices).

Bad arguments, invalid parameters, a run that does not converge or takes longer than its
``--timeout`` (default :data:`DEFAULT_TIMEOUT_S`), a sweep grid over ``--max-points`` (default
100 000) or with a value no point could take (NaN, inf, out of range, an unknown word), a
``--dask`` address that does not answer like a Dask scheduler, and unwritable output files
end with one line ``rvmodel: error: ...`` on stderr and exit status 2, before anything runs
where that can be known. Everything is
computed before any file is written, and files are written to a temporary name and moved
into place, so no output file is ever half-written or clobbered by a failed run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys

from .cancel import RunTimeout
from .io.safe_write import probe_writable, write_files_atomic
from .parameters import Parameters

__all__ = ["main", "build_parser", "parse_set"]

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

#: A run's time limit when ``--timeout`` is not given (s): a default run takes ≈ 0.1 s, the
#: slowest allowed ones tens of seconds; a run stuck for longer ends with exit 2, not never.
DEFAULT_TIMEOUT_S = 600.0
#: How long ``--dask ADDRESS`` waits for the scheduler's first words (s; ``--dask-timeout``).
DASK_TIMEOUT_S = 10.0

#: Dedicated ``simulate`` options and the Parameters field each one sets.
_OPTIONS = {
    "inlet_bar_g": "inlet_pressure_bar_g",
    "speed_rpm": "speed_rpm",
    "variant": "variant",
    "flywheel_kgm2": "flywheel_inertia_kgm2",
    "clearance_mm": "slot_clearance_mm",
}


class CliError(Exception):
    """A user error: printed as one line on stderr, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage block
        raise CliError(message)


# --- parsing ---------------------------------------------------------------------------
def parse_set(item: str) -> tuple[str, object]:
    """Parse one ``--set FIELD=VALUE`` by the field's type; raise CliError if malformed."""
    if "=" not in item:
        raise CliError(f"--set {_shown(item)!r}: expected FIELD=VALUE, e.g. --set inlet_area_mm2=20")
    name, _, text = item.partition("=")
    name, text = name.strip(), text.strip()
    if not name:
        raise CliError(f"--set {_shown(item)!r}: expected FIELD=VALUE with a field name before '='")
    try:
        Parameters.field_type(name)
    except ValueError as exc:
        raise CliError(f"--set {_shown(item)!r}: {exc}") from None
    try:
        return name, Parameters.parse_value(name, text)
    except ValueError as exc:
        what = "has no value after '='" if str(exc) == "no value" else str(exc)
        raise CliError(f"--set {_shown(item)!r}: {name} {what}") from None


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number of seconds")
    return value


def _default(name):
    return Parameters.__dataclass_fields__[name].default


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(
        prog="rvmodel",
        description="Revolving vane air expander model (rigid vane, Type-I and Type-II).",
    )
    sub = ap.add_subparsers(
        dest="command", metavar="{simulate,validate,params,calibrate,sweep,paper}", parser_class=_Parser
    )
    _add_simulate_parser(sub)
    _add_validate_parser(sub)
    _add_calibrate_parser(sub)
    par = sub.add_parser("params", help="list every parameter: name, default, unit, provenance, range")
    par.add_argument("--json", metavar="FILE", help="write the list as JSON")
    _add_study_parsers(sub)
    return ap


def _add_simulate_parser(sub) -> None:
    sim = sub.add_parser("simulate", help="one operating point at periodic steady state")
    sim.add_argument(
        "--inlet-bar-g",
        type=float,
        metavar="BAR",
        help=f"inlet pressure, bar gauge (default {_default('inlet_pressure_bar_g'):g})",
    )
    sim.add_argument(
        "--speed-rpm",
        type=float,
        metavar="RPM",
        help=f"mean shaft speed, rev/min (default {_default('speed_rpm'):g})",
    )
    sim.add_argument(
        "--variant",
        choices=("I", "II"),
        help=f"I: shaft on the rotor, II: shaft on the cylinder (default {_default('variant')})",
    )
    sim.add_argument(
        "--flywheel-kgm2",
        type=float,
        metavar="KGM2",
        help=f"flywheel inertia on the shaft, kg m^2 (default {_default('flywheel_inertia_kgm2'):g})",
    )
    sim.add_argument(
        "--clearance-mm",
        type=float,
        metavar="MM",
        help=f"vane-slot clearance, mm; 0 = rigid vane (default {_default('slot_clearance_mm'):g})",
    )
    sim.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="any Parameters field by its Python name (see `rvmodel params`); repeatable",
    )
    _add_params_option(sim)
    sim.add_argument("--csv", metavar="FILE", help="write the per-angle frame as CSV ('-': standard output)")
    sim.add_argument("--json", metavar="FILE", help="write the summary as JSON ('-': standard output)")
    sim.add_argument("--timeout", type=_seconds, default=DEFAULT_TIMEOUT_S, metavar="SECONDS",
                     help=f"stop a run that takes longer (exit 2; default {DEFAULT_TIMEOUT_S:g})")  # fmt: skip


def _add_validate_parser(sub) -> None:
    val = sub.add_parser("validate", help="compare with the paper's Table 3 (six cases, one parameter set)")
    val.add_argument("--json", metavar="FILE", help="write the six cases as a JSON list")
    val.add_argument("--timeout", type=_seconds, default=DEFAULT_TIMEOUT_S, metavar="SECONDS",
                     help=f"time budget of each of the runs (default {DEFAULT_TIMEOUT_S:g})")  # fmt: skip
    _add_params_option(val)
    val.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                     help="change a field of the one parameter set, e.g. --set chamber_length_mm=25")  # fmt: skip
    val.add_argument("--loo", action="store_true",
                     help="also print the leave-one-out RMS error of the default calibration "
                          "(six refits, 10-30 s)")  # fmt: skip


def _add_calibrate_parser(sub) -> None:
    cal = sub.add_parser("calibrate", help="fit parameters to Table 3 or a measured trace, with uncertainty",
                         formatter_class=_CalibrateHelp)  # fmt: skip
    cal.add_argument("--fit", metavar="NAME[,NAME...]", help="the fields to fit (default: {default_fit})")
    cal.add_argument(
        "--prior",
        action="append",
        default=[],
        metavar="NAME=MEAN±SD",
        help="Gaussian prior on a fitted field (also NAME=MEAN+-SD); repeatable. Without any "
        "--prior the defaults' priors apply (motor_a1=-0.18±0.1); --no-priors drops them",
    )
    cal.add_argument("--no-priors", action="store_true", help="no priors at all")
    cal.add_argument("--trace", metavar="FILE", help="fit this measured trace (measured/README.md format)")
    cal.add_argument("--inlet-bar-g", type=float, metavar="BAR", help="the trace's inlet pressure, bar gauge")
    cal.add_argument("--speed-rpm", type=float, metavar="RPM", help="the trace's mean speed, rev/min")
    _add_params_option(cal)
    cal.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                     help="change a fixed field of the base set, e.g. --set chamber_length_mm=25")  # fmt: skip
    cal.add_argument("--no-loo", action="store_true", help="skip the leave-one-out table")
    cal.add_argument("--workers", type=int, metavar="N",
                     help="cores: the cases of an evaluation and the leave-one-out fits in N threads "
                          "(default: all cores; 1 = all in this process)")  # fmt: skip
    cal.add_argument("--out", metavar="FILE.toml", help="write the fitted parameter set (read it with --params)")
    cal.add_argument("--json", metavar="FILE", help="write the full report as JSON")


def _calibrate_default():
    from .studies.calibrate import DEFAULT_FIT

    return DEFAULT_FIT


class _CalibrateHelp(argparse.HelpFormatter):
    """``rvmodel calibrate --help``: the default fit is filled in when the help is printed, not
    when the parser is built (importing the calibration loads scipy and the model, ≈ 1 s, which
    every other command, ``--help`` and ``params`` would otherwise pay)."""

    def _get_help_string(self, action):
        text = super()._get_help_string(action)
        if text and "{default_fit}" in text:
            text = text.replace("{default_fit}", ",".join(_calibrate_default()))
        return text


def _add_params_option(sub):
    sub.add_argument(
        "--params",
        metavar="FILE.toml",
        help="start from this parameter file (written by `rvmodel calibrate --out`, or by hand)",
    )


def _base_parameters(args) -> Parameters:
    if not getattr(args, "params", None):
        return Parameters()
    from .io.paramfile import read

    return read(args.params)  # ParameterFileError (a ValueError): one line naming file, line, field


def _parameters(args) -> Parameters:
    changes = {}
    for opt, field_name in _OPTIONS.items():
        value = getattr(args, opt, None)
        if value is not None:
            changes[field_name] = value
    for item in args.set:
        name, value = parse_set(item)
        if name in changes:
            raise CliError(f"--set {item!r}: {name} is given twice")
        changes[name] = value
    return _base_parameters(args).replace(**changes)  # ValueError names the field, value and range


# --- output ----------------------------------------------------------------------------
def _json_text(obj) -> str:
    try:
        return json.dumps(obj, indent=2, allow_nan=False) + "\n"
    except ValueError:
        raise RuntimeError("a result is NaN or infinite; nothing written") from None


def _check_writable(path: str):
    """Fail before computing if ``path`` cannot be written (missing folder, a directory, ...)."""
    if path == "":
        raise CliError("cannot write '': empty file name")
    if path == "-":
        return  # standard output
    real = os.path.realpath(path)
    if os.path.exists(real) and not os.path.isfile(real) and not os.path.isdir(real):
        # a device or FIFO: written directly (never replaced), so only it must be writable
        if not os.access(real, os.W_OK):
            raise CliError(f"cannot write {path!r}: permission denied")
        return
    path = real
    folder = os.path.dirname(path) or "."
    if os.path.isdir(path):
        raise CliError(f"cannot write {path!r}: it is a directory")
    if not os.path.isdir(folder):
        raise CliError(f"cannot write {path!r}: folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise CliError(f"cannot write {path!r}: permission denied")
    try:
        probe_writable(path)  # the temporary file beside it can be made (not so in /proc)
    except OSError as exc:
        raise CliError(f"cannot write {path!r}: {exc.strerror or exc}") from None


def _check_folder(path: str, option: str) -> None:
    """Fail before computing if ``path`` cannot be a folder to write files into."""
    if path == "":
        raise CliError(f"{option} '': empty folder name")
    real = os.path.realpath(path)
    if os.path.exists(real):
        if not os.path.isdir(real):
            raise CliError(f"{option} {_shown(path)!r}: not a folder (a file of that name exists)")
        parent = real
    else:
        parent = os.path.dirname(real)
        while parent and not os.path.exists(parent):
            parent = os.path.dirname(parent)  # created with its parents: the first that exists
        if not os.path.isdir(parent):
            raise CliError(f"{option} {_shown(path)!r}: {parent!r} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CliError(f"{option} {_shown(path)!r}: permission denied")
    try:
        probe_writable(os.path.join(parent, "probe"))
    except OSError as exc:
        raise CliError(f"{option} {_shown(path)!r}: {exc.strerror or exc}") from None


def _write_all(outputs: list[tuple[str, str]]):
    """Write every (path, text) all-or-nothing (rvmodel.io.safe_write.write_files_atomic)."""
    if len({os.path.realpath(p) if p != "-" else p for p, _ in outputs}) != len(outputs):
        raise CliError("the same output file is given twice")
    try:
        write_files_atomic(outputs)
    except OSError as exc:
        where = exc.filename if exc.filename is not None else " and ".join(repr(p) for p, _ in outputs)
        raise CliError(f"cannot write {where!r}: {exc.strerror or exc}") from None


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _summary_text(p: Parameters, summary: dict) -> str:
    lines = [
        f"rvmodel simulate: Type-{p.variant}, inlet {p.inlet_pressure_bar_g:g} bar(g), "
        f"{p.speed_rpm:g} rev/min, "
        f"flywheel {p.flywheel_inertia_kgm2:g} kg m^2, slot clearance {p.slot_clearance_mm:g} mm, "
        f"{p.gas} gas, load {p.load}",
    ]
    width = max(len(k) for k in summary)
    lines += [f"  {k:<{width}}  {_fmt(v)}" for k, v in summary.items()]
    return "\n".join(lines)


def _table_text(rows: list[dict], columns: list[str]) -> str:
    cells = [[_fmt(r[c]) for c in columns] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(columns)]
    out = ["  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)).rstrip()]
    out += ["  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip() for row in cells]
    return "\n".join(out)


# --- commands --------------------------------------------------------------------------
def _cmd_simulate(args) -> int:
    from .solver import simulate

    p = _parameters(args)
    for path in (args.csv, args.json):
        if path is not None:
            _check_writable(path)
    res = simulate(p, timeout_s=args.timeout)
    outputs = []
    if args.csv is not None:
        outputs.append((args.csv, res.to_csv(None)))
    if args.json is not None:
        outputs.append((args.json, _json_text(res.summary)))
    _write_all(outputs)
    if "-" not in (args.csv, args.json):  # keep standard output machine-readable
        print(_summary_text(p, res.summary))
    return 0


def _cmd_validate(args) -> int:
    from .studies.validation import validate

    if args.json is not None:
        _check_writable(args.json)
    df = validate(_parameters(args), timeout_s=args.timeout, workers=os.cpu_count() or 1)
    rows = df.to_dict(orient="records")
    rows = [{k: (float(v) if isinstance(v, (int, float)) else v) for k, v in r.items()} for r in rows]
    if args.json is not None:
        _write_all([(args.json, _json_text(rows))])
        if args.json == "-":
            return 0
    shown = df.copy()
    shown["paper_error_pct"] = 100.0 * (shown["measured_peak_Nm"] - shown["paper_peak_Nm"]) / shown["measured_peak_Nm"]
    cols = list(df.columns) + ["paper_error_pct"]
    table = [
        {
            c: (round(float(r[c]), 1 if c.endswith("error_pct") else 3) if isinstance(r[c], float) else r[c])
            for c in cols
        }
        for r in shown.to_dict(orient="records")
    ]
    print("Peak output torque, paper Table 3 vs this model (error = 100 (measured - model) / measured):")
    print(_table_text(table, cols))
    errors = [c for c in df.columns if c.endswith("error_pct")]
    for c in errors:
        n = int((df[c].abs() <= 10.0).sum())
        print(f"{c}: {n} of {len(df)} within ±10 %")
    n_paper = int((shown["paper_error_pct"].abs() <= 10.0).sum())
    print(f"paper_error_pct: {n_paper} of {len(df)} within ±10 %")
    if args.loo:
        from .studies.validation import leave_one_out_rms_pct

        rms = leave_one_out_rms_pct(_parameters(args), workers=os.cpu_count() or 1)
        print(f"leave-one-out RMS error (calibration refitted on five cases, predicting the sixth): {rms:.1f} %")
    return 0


def _cmd_params(args) -> int:
    rows = Parameters.describe()
    if args.json is not None:
        _check_writable(args.json)
        _write_all([(args.json, _json_text(rows))])
        if args.json == "-":
            return 0
    print(_table_text(rows, ["name", "default", "unit", "allowed", "provenance", "plausible"]))
    return 0


def _cmd_calibrate(args) -> int:
    from .studies import calibrate as cal

    if args.workers is not None and args.workers < 1:
        raise CliError("--workers must be at least 1")
    base = _parameters(args)
    names = _fit_names(args.fit) if args.fit is not None else list(cal.DEFAULT_FIT)
    priors = _calibrate_priors(args, cal)
    data = _calibrate_data(args, cal)
    for path in (args.out, args.json):
        if path:
            _check_writable(path)
    from tqdm import tqdm

    with tqdm(desc="calibrate", unit=" runs", file=sys.stderr, disable=None, leave=False) as bar:
        rep = cal.calibrate(base, names, data, priors, loo=not args.no_loo, progress=bar,
                            workers=args.workers or os.cpu_count() or 1)  # fmt: skip
    _write_all(_calibrate_outputs(args, rep))
    print(rep.to_text())
    return 0


def _calibrate_priors(args, cal) -> dict | None:
    """``--prior`` / ``--no-priors``: the priors (None: the defaults' own)."""
    if args.prior:
        return dict(cal.parse_prior(t) for t in args.prior)
    return {} if args.no_priors else None


def _calibrate_data(args, cal):
    """``--trace FILE`` with its operating point, or None (Table 3)."""
    if args.trace:
        if args.inlet_bar_g is None or args.speed_rpm is None:
            raise CliError("--trace needs the trace's operating point: --inlet-bar-g BAR --speed-rpm RPM")
        return cal.trace_data(args.trace, args.inlet_bar_g, args.speed_rpm)
    if args.inlet_bar_g is not None or args.speed_rpm is not None:
        raise CliError("--inlet-bar-g and --speed-rpm belong to --trace")
    return None


def _calibrate_outputs(args, rep) -> list[tuple[str, str]]:
    """(path, text) of ``--out`` (the fitted parameter file) and ``--json`` (the report)."""
    from .io import paramfile

    outputs = []
    if args.out:
        comments = {n: f"fitted, 1-sigma {rep.sigma[n]:.3g} ({rep.sigma_method[n]})" for n in rep.names}
        header = [
            f"rvmodel calibrate --fit {','.join(rep.names)} against {rep.data_source}",
            f"{rep.within_10_pct()} of {len(rep.cases)} within ±10 %"
            + (f"; leave-one-out RMS {rep.loo_rms_pct:.1f} %" if rep.loo_rms_pct is not None else ""),
        ]
        outputs.append((args.out, paramfile.dumps(rep.params, comments, header)))
    if args.json:
        outputs.append((args.json, _json_text(rep.to_dict())))
    return outputs


def _fit_names(text: str) -> list[str]:
    """``--fit NAME[,NAME...]``: at least one known field, none twice."""
    names = [n.strip() for n in text.split(",")]
    if not any(names):
        raise CliError("--fit needs at least one field name, e.g. --fit inlet_cutoff_deg,motor_a1")
    if "" in names:
        raise CliError(f"--fit {_shown(text)!r}: an empty name between commas")
    for n in names:
        try:
            Parameters.field_type(n)
        except ValueError as exc:
            raise CliError(f"--fit: {exc}") from None
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise CliError(f"--fit: {', '.join(twice)} given twice")
    return names


def _shown(text: str, limit: int = 60) -> str:
    text = str(text)
    return text if len(text) <= limit else text[: limit - 1] + "…"


_COMMANDS = {"simulate": _cmd_simulate, "validate": _cmd_validate, "params": _cmd_params,
             "calibrate": _cmd_calibrate}  # fmt: skip


# --- studies: sweep and paper ------------------------------------------------------------
def _add_study_parsers(sub) -> None:
    _add_sweep_parser(sub)
    pa = sub.add_parser("paper", help="the data and figures behind the paper's Table 3 and Figs. 6-8, 10-12")
    pa.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV files, README.md and index.html")
    pa.add_argument("--dask", metavar="tcp://HOST:PORT", help="run the points on this Dask distributed scheduler")
    pa.add_argument("--dask-timeout", type=_seconds, default=DASK_TIMEOUT_S, metavar="SECONDS",
                    help=f"how long to wait for the scheduler to answer (default {DASK_TIMEOUT_S:g})")  # fmt: skip
    pa.add_argument("--workers", type=int, metavar="N", help="local processes (default: all cores)")


def _add_sweep_parser(sub) -> None:
    sw = sub.add_parser(
        "sweep",
        help="many operating points: a grid of ranges and lists, or a CSV of points, into one table",
        description="One row per point: the parameters that vary, status/error, every summary scalar.",
    )
    sw.add_argument(
        "axes",
        nargs="*",
        metavar="FIELD=SPEC",
        help="a Parameters field and its values: START:STOP:N (N evenly spaced, ends included) or V1,V2,...",
    )
    sw.add_argument(
        "--points", metavar="FILE.csv", help="points from a CSV file: a header of field names, one row each"
    )
    sw.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="a fixed parameter for every point"
    )
    _add_params_option(sw)
    sw.add_argument("--out", required=True, metavar="TABLE", help="the table: CSV, or Parquet if it ends in .parquet")
    sw.add_argument("--per-angle", metavar="DIR", help="also write each point's per-angle frame as DIR/point_NNNNN.csv")
    sw.add_argument("--dask", metavar="tcp://HOST:PORT", help="run on this Dask distributed scheduler")
    sw.add_argument("--dask-timeout", type=_seconds, default=DASK_TIMEOUT_S, metavar="SECONDS",
                    help=f"how long to wait for the scheduler to answer (default {DASK_TIMEOUT_S:g})")  # fmt: skip
    sw.add_argument("--max-points", type=int, default=None, metavar="N",
                    help="refuse a grid of more points (default 100000)")  # fmt: skip
    sw.add_argument(
        "--workers", type=int, metavar="N", help="local processes (default: all cores; 1 = in this process)"
    )
    sw.add_argument("--batch-size", type=int, metavar="N", help="points per task (default: automatic)")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def parse_axis(item: str, max_points: int | None = None) -> tuple[str, list]:
    """``FIELD=START:STOP:N`` (N evenly spaced values, both ends included) or ``FIELD=V1,V2,...``.

    Every value is checked against its field (finite, in range, an allowed word) and N
    against ``max_points`` before any value is made: CliError names the axis and the value.
    """
    if "=" not in item:
        raise CliError(f"{item!r}: expected FIELD=START:STOP:N or FIELD=V1,V2,... (e.g. speed_rpm=120:360:5)")
    name, _, spec = item.partition("=")
    name, spec = name.strip(), spec.strip()
    if ":" not in spec:
        return name, [_axis_value(item, name, v) for v in spec.split(",")]
    return name, _range_axis(item, name, spec, max_points)


def _range_axis(item: str, name: str, spec: str, max_points: int | None) -> list:
    """The values of ``START:STOP:N`` for the numeric field ``name``."""
    import numpy as np

    parts = spec.split(":")
    if len(parts) != 3:
        raise CliError(f"{item!r}: a range is START:STOP:N, e.g. {name}=1:6:11")
    try:
        ftype = Parameters.field_type(name)
    except ValueError as exc:
        raise CliError(f"{item!r}: {exc}") from None
    if ftype not in (int, float):
        raise CliError(f"{item!r}: {name} is not a number; give its values as a list V1,V2,...")
    start, stop = (_axis_value(item, name, v) for v in parts[:2])
    n = _range_count(item, parts[2].strip(), max_points)
    values = np.linspace(start, stop, n) if n > 1 else np.array([start])
    if ftype is int:
        if not np.all(values == np.round(values)):
            raise CliError(f"{item!r}: {name} takes whole numbers; {n} points from {start} to {stop} are not")
        return [int(v) for v in values]
    return [float(v) for v in values]


def _range_count(item: str, n_text: str, max_points: int | None) -> int:
    """N of a range: a whole number from 1 to the cap (``--max-points``)."""
    from .studies.sweeps import MAX_POINTS

    n = int(n_text) if n_text.isascii() and n_text.isdigit() and len(n_text) < 20 else 0
    if n < 1:
        raise CliError(f"{_shown(item)!r}: N must be a whole number of points >= 1")
    cap = MAX_POINTS if max_points is None else max_points
    if n > cap:
        raise CliError(f"{_shown(item)!r}: {n} points, more than the {cap} allowed "
                       "(fewer points, or raise the cap: --max-points N)")  # fmt: skip
    return n


def _axis_value(item: str, name: str, text: str):
    """One value of an axis, parsed by the field's type and checked against it."""
    value = parse_set(f"{name}={text}")[1]
    try:
        return Parameters.check_value(name, value)
    except ValueError as exc:
        raise CliError(f"{_shown(item)!r}: {_one_line(exc)}") from None


def _sweep_client(address: str | None, timeout_s: float = DASK_TIMEOUT_S):
    """A Client of the scheduler at ``address``, or CliError (one line) within ``timeout_s``."""
    if not address:
        return None
    from .studies import sweeps

    try:
        sweeps.probe_scheduler(address, timeout_s)
        from distributed import Client

        return Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise CliError(f"--dask {_shown(address)}: {_one_line(exc)}") from None
    except Exception as exc:  # noqa: BLE001 - anything a peer can make distributed raise: one line
        raise CliError(f"--dask {_shown(address)}: not a Dask scheduler ({type(exc).__name__})") from None


def _cmd_sweep(args) -> int:
    import time

    from .studies import sweeps as sw

    _check_sweep_counts(args)
    grid, names = _sweep_grid(args, sw)
    base = _sweep_base(args, names)
    max_points = args.max_points or sw.MAX_POINTS
    try:
        names, points = sw.grid_points(grid, max_points)  # the size before any point is made
        sw.check_values(names, points)  # NaN, inf, out of range, unknown words: before any point runs
    except ValueError as exc:
        raise CliError(_one_line(exc)) from None
    _check_sweep_outputs(args, sw)
    client = _sweep_client(args.dask, args.dask_timeout)
    t0 = time.perf_counter()
    try:
        table = sw.sweep(grid, base, client=client, workers=args.workers, batch_size=args.batch_size,
                         per_angle=args.per_angle, progress=not args.no_progress, max_points=max_points)  # fmt: skip
    finally:
        if client is not None:
            client.close()
    elapsed = time.perf_counter() - t0
    try:
        sw.write_table(table, args.out)
    except OSError as exc:
        raise CliError(f"cannot write {args.out!r}: {exc.strerror or exc}") from None
    return _sweep_report(args, table, elapsed)


def _check_sweep_counts(args) -> None:
    """``--max-points``, ``--workers``, ``--batch-size`` at least 1; a grid or a points file."""
    if args.max_points is not None and args.max_points < 1:
        raise CliError("--max-points must be at least 1")
    if bool(args.axes) == bool(args.points):
        raise CliError("give the grid as FIELD=SPEC arguments or as --points FILE.csv (one of the two)")


def _sweep_grid(args, sw) -> tuple[dict | object, list[str]]:
    """(grid, names of the varying fields) from ``--points FILE.csv`` or the FIELD=SPEC axes."""
    if args.points:
        grid = sw.read_points(args.points)
        return grid, list(grid.columns)
    axes: dict = {}
    for item in args.axes:
        name, values = parse_axis(item, args.max_points)
        if name in axes:
            raise CliError(f"{item!r}: {name} is given twice")
        axes[name] = values
    return axes, list(axes)


def _sweep_base(args, names: list[str]) -> Parameters:
    """The parameters every point starts from: ``--params`` and ``--set`` (not a varying field)."""
    fixed = {}
    for item in args.set:
        name, value = parse_set(item)
        if name in fixed or name in names:
            raise CliError(f"--set {item!r}: {name} is given twice")
        fixed[name] = value
    base = _base_parameters(args).replace(**fixed)
    if args.workers is not None and args.workers < 1:
        raise CliError("--workers must be at least 1")
    if args.batch_size is not None and args.batch_size < 1:
        raise CliError("--batch-size must be at least 1")
    return base


def _check_sweep_outputs(args, sw) -> None:
    """The table and the per-angle folder can be written (before any point runs)."""
    _check_writable(args.out)
    if args.per_angle is not None:
        _check_folder(args.per_angle, "--per-angle")
    if args.out.endswith(".parquet") and not sw.parquet_available():
        raise CliError(f"cannot write {args.out!r}: Parquet needs pyarrow (pip install pyarrow), or use .csv")


def _sweep_report(args, table, elapsed: float) -> int:
    """The one-line report; the exit status (2: per-angle files failed, 130: interrupted)."""
    n, status = len(table), table["status"]
    ran = int((status != "cancelled").sum())
    where = f"Dask {args.dask}" if args.dask else f"{args.workers or os.cpu_count()} local process(es)"
    print(
        f"rvmodel sweep: {n} points, {int((status == 'error').sum())} failed, {n - ran} not run, "
        f"{elapsed:.1f} s ({ran / elapsed:.2f} points/s, {where}) -> {args.out}"
    )
    if table.attrs.get("per_angle_error"):  # e.g. the per-angle folder's disk is full
        print(f"rvmodel: error: {table.attrs['per_angle_error']}; the table {args.out} lists the files written",
              file=sys.stderr)  # fmt: skip
        return EXIT_USAGE
    if table.attrs.get("cancelled"):
        print("rvmodel: sweep interrupted; the table holds the points run so far", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def _cmd_paper(args) -> int:
    from .studies.paper import write_paper

    _check_folder(args.out, "--out")
    client = _sweep_client(args.dask, args.dask_timeout)
    try:
        written, elapsed = write_paper(args.out, client=client, workers=args.workers)
    finally:
        if client is not None:
            client.close()
    print(f"rvmodel paper: {len(written)} files in {args.out} ({elapsed:.1f} s); open {args.out}/index.html")
    return 0


_COMMANDS.update(sweep=_cmd_sweep, paper=_cmd_paper)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            raise CliError("no command; usage: rvmodel {simulate,validate,params,calibrate,sweep,paper} "
                           "[options] (rvmodel --help: what each does)")  # fmt: skip
        return _COMMANDS[args.command](args)
    except BrokenPipeError:  # stdout closed early (e.g. `| head`): not an error of the run
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:  # Ctrl-C: one line, no traceback, the shell's 128 + SIGINT
        print("rvmodel: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except CliError as exc:
        msg = _one_line(exc)
    except NotImplementedError as exc:
        msg = f"not implemented: {_one_line(exc)}"
    except ValueError as exc:  # invalid parameters (names the field, value and range)
        msg = _one_line(exc)
    except RunTimeout as exc:
        msg = _one_line(exc)
    except RuntimeError as exc:  # ConvergenceError (with its residual), PhysicsError
        msg = f"{type(exc).__name__}: {_one_line(exc)}"
    except OSError as exc:
        msg = f"{exc.filename or ''}: {exc.strerror or exc}".lstrip(": ")
    print(f"rvmodel: error: {_short_message(msg)}", file=sys.stderr)
    return EXIT_USAGE


def _short_message(msg: str) -> str:
    """The message with quoted input of over 200 characters cut to 60 (what is wrong stays;
    file names, rarely that long, are kept whole)."""
    msg = re.sub(r"'([^'\n]{59})[^'\n]{142,}'", lambda m: f"'{m.group(1)}…'", msg)
    return _shown(msg, 1000)


if __name__ == "__main__":
    raise SystemExit(main())
