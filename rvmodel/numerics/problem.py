"""What a step loop (``bdf``, ``rosenbrock``) is given: the problem, its settings, its outputs.

A step loop is written once, as a template, and built for one problem by :func:`build`:

- **the problem** (:func:`make_problem`): the right-hand side and the hooks through which a
  problem's own parts reach the loop: the positivity check of a stage, the flows' held
  directions (the expander's "Flow reversals", rosenbrock), and what is recorded at the
  start, at output rows, inside a step and at its end (the expander's torque and contact
  force extremes, its vane knocks). :func:`plain_problem` fills every hook but the
  right-hand side with one that does nothing: a textbook problem y' = f(t, y).
- **the settings** (:class:`Settings`): interval, output grid, tolerances, the corners the
  steps end at, the stop flag; and the problem's own arguments ``args`` (for the expander
  its parameter vector and property tables), handed unchanged to each hook.
- **the outputs** (:class:`Outputs`): output rows, events, counts, extremes, trace.
- **the workspace** (:class:`Workspace`, :func:`make_workspace`): the arrays every loop
  needs, set up in one place.

The right-hand side is called as ``rhs(t, y, a1, a2, a3, a4, dy, aux, w1, w2, lock)``: four
argument slots, the 4-tuple ``problem.rhs_args(args)`` (made once a loop call), ``dy``
receives dy/dt, ``aux`` the problem's outputs at (t, y) (layout.AUX for the expander; any
length, the output rows hold them), two work arrays (the 2-tuple ``problem.scratch()``),
``lock`` an int64 array the loop passes back unchanged (filled by ``problem.hold``;
``problem.free_lock()`` is the one that holds nothing). A problem that needs fewer slots
ignores the rest (plain_problem). Why fixed slots (kernel.rhs's own signature) and not
``rhs(t, y, args, dy, aux, scratch, lock)`` as at first: the expander's rhs is then kernel.rhs
itself, called from the loops' inner loops (a Jacobian's columns, the Newton iterations,
the stages) with arrays taken out of their tuples once, as directly as before the loops
took a problem. A wrapper inlined between them took and dropped a reference count of each
array it was handed or unpacked, around every call (numba keeps them across a call; counted
with gdb: 26 NRT_incref/decref a Jacobian column against main's 12, 110k against 62k a
BDF loop call); spreading the tuples into the call (``*rhs_args``) builds tuples, no cheaper.

Why a factory and not an argument: a jitted function passed as an argument is its own
numba type, and numba 0.68 writes such a specialization to the disk cache but never finds
it again in another process (the key holds the function's per-process identity; measured:
a miss in every new process), and a function that closes over a jitted one is compiled
afresh in every process (numba issue 6264). :func:`build` instead makes a copy of the
template whose *globals* hold the problem (``PB``): numba takes a global jitted function
as a constant, as it took ``kernel.rhs`` before, so the compiled code and its cost are those
of a loop that calls the right-hand side directly, and the cache finds it again (the cache
file is named by the template's file and the qualified name given to :func:`build`: each
problem needs its own name).
"""

from __future__ import annotations

import types
from collections import namedtuple

import numba
import numpy as np
from numba.core import types as nbtypes
from numba.experimental import structref
from numba.extending import overload

from .._jit import borrowed, inline_jit, jit

#: The hooks of a problem (all jitted; see the module docstring for ``rhs``):
#: ``pack_args(args)`` the form of the problem's arguments that the loop hands to every hook
#: (called once a loop call; the expander: a record, expander.Args);
#: ``rhs_args(args)`` the tuple of the problem's arguments that rhs takes (see above; once a call);
#: ``physical(y)`` whether a state may be passed to rhs (a stage that is not rejects the step);
#: ``hold(aux, args, lock)`` fill ``lock`` for the next step from the outputs at its start;
#: ``scratch()`` the work arrays of rhs; ``free_lock()`` a writable lock that holds nothing;
#: ``new_aux()`` an empty output vector;
#: ``observe_start(t, y, aux, args, extremes, contact)`` at the first row;
#: ``observe_row(aux, extremes)`` at an output row inside a step;
#: ``observe_inside(aux, extremes)`` at a sample inside a step (see ``in_contact``);
#: ``observe_end(t, y, aux, args, extremes, counts, events, contact)`` at an accepted step's end;
#: ``in_contact(aux, args, contact)`` whether the step just taken is to be sampled inside
#: (the expander: in contact at either end); ``contact_depth(t, y, args)`` the quantity whose
#: bulge over a step decides that for BDF (the expander: the vane's penetration, m).
HOOKS = ("pack_args", "rhs_args", "rhs", "physical", "hold", "scratch", "free_lock", "new_aux", "observe_start",
         "observe_row", "observe_inside", "observe_end", "in_contact", "contact_depth")  # fmt: skip


def make_problem(name: str, **hooks) -> types.ModuleType:
    """A problem for the loops: a namespace with one attribute per hook of :data:`HOOKS`.

    A module object, not a namedtuple: numba inlines a function marked ``inline="always"``
    (``_jit.inline_jit``) where the call names it through a global module's attribute
    (``PB.hold(...)``), as it inlined the direct calls before; through a tuple's field it
    compiles each hook on its own and calls it (measured: 33 functions compiled on a cold
    start instead of 24)."""
    missing = set(HOOKS) - set(hooks)
    unknown = set(hooks) - set(HOOKS)
    if missing or unknown:
        raise TypeError(f"problem {name}: missing hooks {sorted(missing)}, unknown {sorted(unknown)}")
    pb = types.ModuleType(name, f"The hooks of the problem {name} (rvmodel.numerics.problem).")
    pb.__dict__.update(hooks)
    return pb


#: theta_end (end of the interval, from 0), n_out (output intervals; rows at j·d_out),
#: d_out = theta_end / n_out, rtol, floor (magnitude floors of the error scale, per
#: dynamic state), nd (leading states the Newton iteration and the Jacobian span; the others
#: are integrals of them), h_init (first step), breaks (sorted abscissae where the
#: right-hand side has a corner: steps end there), hold (bool: call ``problem.hold`` after
#: each step), stop (int64 (1,), non-zero stops the run), max_order (the highest order a
#: multistep loop may take: BDF's 5, bdf.MAX_ORDER, unless a test holds it lower).
Settings = namedtuple("Settings", "theta_end n_out d_out rtol floor nd h_init breaks hold stop max_order")

#: y (n_out + 1, n), aux (n_out + 1, n_aux) the output rows; events (max_events, 2);
#: counts int64 (layout.COUNT.N); extremes (layout.EXTREME.N); trace (max_tries, 4).
Outputs = namedtuple("Outputs", "y aux events counts extremes trace")

def record(name: str, fields: str, module: str):
    """A record of arrays that the loops hand from piece to piece: a numba structref (one
    pointer), with the attributes ``fields`` (space-separated), built in jitted code as
    ``name(*fields)``; the proxy class (its numba type is ``module.<name>Type``, which the
    caller must bind under that name: the disk cache pickles it by name).

    Why not a namedtuple (as at first): numba hands a tuple to an inlined helper by copying
    it, an incref and a decref of every array in it; the loops' pieces get four records a
    step (Workspace holds 17 arrays), and the BDF loop ran ×1.3 slower than with plain arrays
    (2.68 against 2.04 ms a call at the default point; 421 NRT_incref in its IR against 151).
    A structref is handed on as one reference. Without the compiler (NUMBA_DISABLE_JIT=1) a
    namedtuple of the same fields."""
    if numba.config.DISABLE_JIT:
        return namedtuple(name, fields), None
    typ = type(name + "Type", (nbtypes.StructRef,), {"__module__": module})
    structref.register(typ)
    proxy = type(name, (structref.StructRefProxy,), {"__module__": module})
    _constructor(proxy, typ, fields.split(), module)
    return proxy, typ


def _constructor(proxy, typ, fields, module):
    """``proxy(*fields)`` in jitted code: a new ``typ`` with each field set, a small function
    compiled once a record type (numba's own ``structref.define_constructor`` makes it in a
    namespace without a module name, which the compile listeners of tests/test_first_start.py
    cannot name; inlined (``inline="always"``) it left the expander's loops wrong: a revolution
    failed, left the physical range)."""
    params = ", ".join(fields)
    body = "".join(f"\n        r.{k} = {k}" for k in fields)
    source = (f"def make({params}):\n    t = typ(list(zip({list(fields)!r}, [{params}])))\n"
              f"    def impl({params}):\n        r = new(t){body}\n        return r\n    return impl\n")  # fmt: skip
    scope = {"typ": typ, "new": structref.new, "__name__": module}
    exec(source, scope)  # noqa: S102 (the source is built here from the field names)
    overload(proxy)(scope["make"])


#: y, ynew, f0, fnew (n,): the state and dy at a step's start and end; ydense, dy (n,): an
#: interpolated state and its dy; aux: the outputs at the step end; lock: the held
#: directions; free: a lock that holds nothing; ytmp, f1, aux_tmp: a stage's state, dy and
#: outputs; scratch: the right-hand side's work arrays; rhs_args: its arguments (pb.rhs_args);
#: jac (n, nd + 1), lu (nd, nd), piv (nd,): the Jacobian (last column ∂f/∂t), the iteration matrix's factors and pivots;
#: contact (2,): what ``observe_end`` keeps from one step end to the next.
_WS_FIELDS = "y ynew f0 fnew ydense dy aux lock free ytmp f1 aux_tmp scratch rhs_args jac lu piv contact"
Workspace, WorkspaceType = record("Workspace", _WS_FIELDS, __name__)


# A loop takes its settings and outputs as plain tuples and names them inside (named_settings,
# named_outputs): numba keys its disk cache on the argument types, a namedtuple type pickles
# its class by reference, and rvmodel's check of the cache (_jit._check_index) unpickles the
# keys while _jit is being imported, before this module can be: it would find every such
# entry damaged and have it compiled again (seen: every process recompiled both loops).
def settings(theta_end, n_out, rtol, floor, nd, h_init, breaks, hold, stop, max_order=5) -> tuple:
    """The fields of :class:`Settings` as the loops take them (a plain tuple), with
    d_out = theta_end / n_out."""
    return tuple(Settings(float(theta_end), int(n_out), float(theta_end) / int(n_out), float(rtol), floor, int(nd),
                          float(h_init), breaks, bool(hold), stop, int(max_order)))  # fmt: skip


def outputs(y, aux, events, counts, extremes, trace) -> tuple:
    """The fields of :class:`Outputs` as the loops take them (a plain tuple)."""
    return tuple(Outputs(y, aux, events, counts, extremes, trace))


#: The loops' own forms of :class:`Settings` and :class:`Outputs` (records: see :func:`record`).
SettingsRecord, SettingsRecordType = record("SettingsRecord", " ".join(Settings._fields), __name__)
OutputsRecord, OutputsRecordType = record("OutputsRecord", " ".join(Outputs._fields), __name__)


@inline_jit
def named_settings(t):
    """:class:`Settings` (as a record) from the plain tuple of :func:`settings`."""
    return SettingsRecord(t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], t[8], t[9], t[10])


@inline_jit
def named_outputs(t):
    """:class:`Outputs` (as a record) from the plain tuple of :func:`outputs`."""
    return OutputsRecord(t[0], t[1], t[2], t[3], t[4], t[5])


@inline_jit
def make_workspace(pb, y0, nd, args):
    """The arrays of :class:`Workspace` for a loop on problem ``pb`` from ``y0`` (``args``: the
    problem's arguments as the hooks get them, whose ``pb.rhs_args`` the workspace keeps).

    The free lock is a writable array made here (pb.free_lock), passed to rhs wherever it runs
    free: a global constant array is read-only to numba, a type of its own, and rhs would be
    compiled twice (once for each lock type; ~20 s of a cold start). For the same reason of
    compile cost the loops copy arrays with loops rather than slice assignments (whose shape
    check compiles numba's error-message formatting), and their helpers are inlined
    (``inline_jit``): each separately compiled helper would link, optimise and emit a copy of
    rhs again (measured: docs/first-start.md). So are the purely numerical helpers that run
    at every step or Newton iteration (norms, the prediction and rescaling of the Nordsieck
    array, the LU solve, the step clipping): compiled apart they made every warm run about
    10 % slower. Those called less often (the order change, the dense-output state, the
    Rosenbrock method's own step rules) are plain ``jit`` functions, compiled once each
    (docs/first-start.md, "What the first compile costs").
    """
    n = y0.shape[0]
    return Workspace(y0.copy(), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), pb.new_aux(),
                     pb.free_lock(), pb.free_lock(), np.empty(n), np.empty(n), pb.new_aux(), pb.scratch(),
                     pb.rhs_args(args), np.empty((n, nd + 1)), np.empty((nd, nd)), np.empty(nd, dtype=np.int64),
                     np.zeros(2))  # fmt: skip


@inline_jit
def borrowed_workspace(ws):
    """A :class:`Workspace` of borrowed views of ``ws``'s arrays (``_jit.borrowed``: handing
    it on and reading its fields counts no references to them). ``ws`` must stay alive while
    it is used: a loop uses ``ws`` itself after its last step."""
    b = borrowed
    return Workspace(b(ws.y), b(ws.ynew), b(ws.f0), b(ws.fnew), b(ws.ydense), b(ws.dy), b(ws.aux), b(ws.lock),
                     b(ws.free), b(ws.ytmp), b(ws.f1), b(ws.aux_tmp), (b(ws.scratch[0]), b(ws.scratch[1])),
                     (b(ws.rhs_args[0]), b(ws.rhs_args[1]), b(ws.rhs_args[2]), b(ws.rhs_args[3])), b(ws.jac),
                     b(ws.lu), b(ws.piv), b(ws.contact))  # fmt: skip


@inline_jit
def borrowed_settings(st):
    """The settings record with its arrays borrowed (the caller's arrays: alive over the loop call)."""
    b = borrowed
    return SettingsRecord(st.theta_end, st.n_out, st.d_out, st.rtol, b(st.floor), st.nd, st.h_init, b(st.breaks),
                          st.hold, b(st.stop), st.max_order)  # fmt: skip


@inline_jit
def borrowed_outputs(out):
    """The outputs record with its arrays borrowed (the caller's arrays: alive over the loop call)."""
    b = borrowed
    return OutputsRecord(b(out.y), b(out.aux), b(out.events), b(out.counts), b(out.extremes), b(out.trace))


def build(template, problem, qualname: str, **constants):
    """The jitted step loop ``template`` (a plain function) for ``problem``: a copy of the
    template whose globals hold ``PB = problem`` (and ``constants``), named ``qualname``
    (which names its disk-cache file: one name per problem). See the module docstring."""
    namespace = dict(template.__globals__, PB=problem, **constants)
    fn = types.FunctionType(template.__code__, namespace, template.__name__, template.__defaults__)
    fn.__qualname__ = qualname
    fn.__name__ = qualname
    fn.__doc__ = template.__doc__
    return jit(fn)


# --- the hooks of a problem with no parts of its own (plain_problem) ------------------------
@inline_jit
def _always_physical(y):
    return True


@inline_jit
def _no_hold(aux, args, lock):
    pass


@inline_jit
def _no_scratch():
    return (np.empty(1), np.empty(1))


@inline_jit
def _one_lock():
    return np.zeros(1, dtype=np.int64)


@inline_jit
def _no_aux():
    return np.zeros(1)


@inline_jit
def _no_start(t, y, aux, args, extremes, contact):
    pass


@inline_jit
def _no_row(aux, extremes):
    pass


@inline_jit
def _no_end(t, y, aux, args, extremes, counts, events, contact):
    pass


@inline_jit
def _never(aux, args, contact):
    return False


@inline_jit
def _zero_depth(t, y, args):
    return 0.0


@inline_jit
def _same(args):
    return args


@inline_jit
def _first_slot(args):
    return (args, 0.0, 0.0, 0.0)


def plain_problem(name: str, rhs, physical=_always_physical) -> types.ModuleType:
    """A problem y' = f(t, y) with nothing of its own: ``rhs(t, y, args, a2, a3, a4, dy, aux,
    w1, w2, lock)`` jitted (``args`` the loop's, the other slots 0.0; two work arrays of one
    slot; aux has one slot, unused unless rhs writes it), optionally a positivity check
    ``physical(y)``; no held directions, nothing observed."""
    return make_problem(name, pack_args=_same, rhs_args=_first_slot, rhs=rhs, physical=physical, hold=_no_hold,
                        scratch=_no_scratch, free_lock=_one_lock, new_aux=_no_aux, observe_start=_no_start,
                        observe_row=_no_row, observe_inside=_no_row, observe_end=_no_end, in_contact=_never,
                        contact_depth=_zero_depth)  # fmt: skip
