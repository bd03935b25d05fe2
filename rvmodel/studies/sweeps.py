"""Sweeps: many operating points, one table, on this process, the local cores or a Dask cluster.

(The module is ``sweeps`` so that ``rvmodel.sweep`` can be the function.)

::

    import rvmodel
    table = rvmodel.sweep({"inlet_pressure_bar_g": [2, 3, 4], "speed_rpm": [120, 240]})

One row per point, in the order of the grid (the last field varies fastest): ``point``
(its number), the parameters that vary, ``status`` (``ok``, ``error`` or ``cancelled``),
``error`` (the one-line message of a failed point, empty otherwise) and every scalar of
:attr:`rvmodel.Result.summary`. A point that fails (a refused parameter set, no periodic
steady state, a physics check) is recorded with its message and the sweep goes on; its
summary columns are empty (NaN).

Where the points run (the table is the same, point by point; only ``runtime_s`` differs):

- ``workers=1``: one after the other in this process.
- default: a process pool over all local cores (``os.cpu_count()``). Each worker process
  loads the compiled model and the property tables from the disk cache of
  :mod:`rvmodel._jit` (``~/.cache/rvmodel``), so it does not recompile: its start takes
  ≈ 1-2 s (imports and the cache), not the ≈ 10-30 s of a compilation. The pool is kept
  for the next sweeps of the process (:func:`close_shared_pool` ends it), so only the
  first pays that start; a sweep that is cancelled or fails closes it.
- ``executor=``: any :class:`concurrent.futures.Executor` of the caller (kept open).
- ``client=``: a :class:`distributed.Client` (or a scheduler address ``tcp://HOST:PORT``):
  the points go to a Dask cluster as tasks of ``batch_size`` points each and the rows come
  back as the tasks finish (``distributed.as_completed``). The workers need rvmodel
  installed, the same version.

A sweep is cancelled by setting ``cancel`` (a :class:`threading.Event`): points not yet
started are not run (pending tasks are cancelled on the pool or the cluster) and are
recorded with status ``cancelled``; a task already running finishes its batch, unless it
runs in a pool made with ``process_pool(cancel_flags=...)`` through an executor that sets
its slot's flag (the dashboard's: the running point stops within a step, see
:func:`in_cancel_slot`). ``point_timeout_s`` gives every point a time budget: a point
over it stops and is recorded as an error (``RunTimeout: this case needs more than …``).
"""

from __future__ import annotations

import atexit
import errno
import itertools
import math
import multiprocessing
import os
import threading
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures import as_completed as futures_as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..parameters import Parameters

__all__ = [
    "sweep",
    "grid_points",
    "read_points",
    "run_batch",
    "SweepProgress",
    "close_shared_pool",
    "STATUS_OK",
    "STATUS_ERROR",
    "STATUS_CANCELLED",
]

STATUS_OK, STATUS_ERROR, STATUS_CANCELLED = "ok", "error", "cancelled"

#: Most points of one sweep unless the caller says otherwise (``max_points``; the CLI's
#: ``--max-points``): 10^5 points take about 1.5 h on 4 cores and a table of ~50 MB.
MAX_POINTS = 100_000

#: Summary entries that are not one number per point (left out of the table).
_NOT_SCALAR = ("knock_angles_deg",)


# --- the points ---------------------------------------------------------------------------
class GridError(ValueError):
    """A grid refused before any point runs: too many points, or a value no point could take."""


def grid_points(
    grid: Mapping[str, Iterable] | Iterable[Mapping] | pd.DataFrame, max_points: int | None = None
) -> tuple[list[str], list[dict]]:
    """The points of a grid: (names of the varying fields, list of {field: value}).

    ``grid`` is a mapping {field: values} (the full factorial, the last field varying
    fastest), a list of {field: value} dicts, or a DataFrame with one point per row.
    Raises ValueError for an unknown field name or an empty axis, and GridError (a
    ValueError) for more than ``max_points`` points (None: no cap), counted before the
    points are made.
    """
    if isinstance(grid, pd.DataFrame):
        names, points = _frame_points(grid, max_points)
    elif isinstance(grid, Mapping):
        names, points = _factorial_points(grid, max_points)
    else:
        names, points = _listed_points(grid, max_points)
    for name in names:
        Parameters.field_type(name)  # ValueError: unknown parameter
    if max_points is not None:
        check_size(len(points), max_points)
    return names, points


def _frame_points(grid: pd.DataFrame, max_points: int | None) -> tuple[list[str], list[dict]]:
    """One point per row of a DataFrame."""
    check_size(len(grid), max_points)
    points = [{k: _plain(v) for k, v in row.items()} for row in grid.to_dict(orient="records")]
    return list(grid.columns), points


def _factorial_points(grid: Mapping[str, Iterable], max_points: int | None) -> tuple[list[str], list[dict]]:
    """The full factorial of {field: values}, the last field varying fastest (size checked first)."""
    names = list(grid)
    axes = []
    for name in names:
        values = grid[name]
        values = [values] if isinstance(values, (str, bytes, int, float, bool)) else list(values)
        if not values:
            raise ValueError(f"{name}: no values to sweep")
        axes.append([_plain(v) for v in values])
    check_size(math.prod(len(a) for a in axes), max_points)  # before the points are made
    return names, [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes)]


def _listed_points(grid: Iterable[Mapping], max_points: int | None) -> tuple[list[str], list[dict]]:
    """A list (or generator) of {field: value}: at most max_points + 1 taken, to count them."""
    some = grid if max_points is None else itertools.islice(grid, max_points + 1)
    points = [{k: _plain(v) for k, v in dict(p).items()} for p in some]
    return list(dict.fromkeys(k for p in points for k in p)), points


def check_size(n: int, max_points: int | None = MAX_POINTS) -> None:
    """Refuse a grid of ``n`` points over ``max_points`` (GridError, one line)."""
    if max_points is not None and n > max_points:
        raise GridError(f"the grid has {n} points, more than the {max_points} allowed "
                        "(fewer points, or raise the cap: --max-points N)")  # fmt: skip


def check_values(names: list[str], points: list[dict]) -> None:
    """Refuse a value that no point could take: NaN, infinite, out of its field's range, not
    one of a choice's words, a wrong type (GridError naming the field and value). Checks
    across fields (e.g. a rotor larger than the cylinder) stay per point: that point fails.
    """
    seen: set = set()
    for point in points:
        for name, value in point.items():
            key = (name, type(value), value if value == value else "nan")
            if key in seen:
                continue
            seen.add(key)
            try:
                Parameters.check_value(name, value)
            except ValueError as exc:
                raise GridError(" ".join(str(exc).split())) from None


def read_points(path: str | os.PathLike) -> pd.DataFrame:
    """Points from a CSV file: a header of ``Parameters`` field names, one point per row.

    ``#`` lines are comments. Switches are ``true``/``false``, choices their words
    (``variant`` ``I``/``II``). Raises ValueError naming the file for an unknown column,
    an empty file or a value of the wrong kind.
    """
    import stat

    try:
        st = os.stat(path)
    except OSError as exc:
        raise ValueError(f"{os.fspath(path)}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a FIFO, device or socket)"
        raise ValueError(f"{os.fspath(path)}: cannot read: {kind}")
    if st.st_size > MAX_POINTS_BYTES:
        raise ValueError(f"{os.fspath(path)}: {st.st_size / 2**20:.1f} MB, larger than the "
                         f"{MAX_POINTS_BYTES // 2**20} MB allowed for a points file")  # fmt: skip
    try:
        df = pd.read_csv(path, comment="#", skipinitialspace=True, dtype=str, keep_default_na=False)
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ValueError(f"{os.fspath(path)}: not a CSV table of points ({' '.join(str(exc).split())})") from None
    if df.empty:
        raise ValueError(f"{os.fspath(path)}: no points (a header of parameter names, then one row per point)")
    out = {}
    for col in df.columns:
        name = col.strip()
        try:
            ftype = Parameters.field_type(name)
        except ValueError as exc:
            raise ValueError(f"{os.fspath(path)}: column {name[:60]!r}: {' '.join(str(exc)[:200].split())}") from None
        out[name] = [_parse(ftype, name, text.strip(), path, i + 2) for i, text in enumerate(df[col])]
    return pd.DataFrame(out)


#: Largest points file (bytes): 10^5 points of a few fields are a few MB.
MAX_POINTS_BYTES = 32 << 20

def _parse(ftype, name, text, path, line):
    where = f"{os.fspath(path)}:{line}: {name}"
    if ftype is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(f"{where}: {text!r} must be true or false")
        return text.lower() == "true"
    if ftype in (int, float):
        try:
            # ASCII and no "_": float() alone would take 1_0 and other scripts' digits (٣)
            if not text.isascii() or "_" in text:
                raise ValueError
            value = float(text)
        except ValueError:
            raise ValueError(f"{where}: {text[:40]!r} is not a number") from None
        return int(value) if ftype is int and value.is_integer() else value
    return text


def _plain(v):
    """numpy scalars as plain Python values (pickled small, printed plainly)."""
    return v.item() if isinstance(v, np.generic) else v


# --- one batch of points (runs in a worker) -----------------------------------------------
def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_batch(
    base: dict, batch: list[tuple[int, dict]], per_angle: bool = False, timeout_s: float | None = None
) -> list[tuple[int, dict, str | None]]:
    """Run ``batch`` [(point number, {field: value})] over the parameters ``base`` (a dict).

    Returns [(point number, row, per-angle CSV text or None)]. Never raises for a point:
    a failure becomes a row with status ``error`` and the exception's one-line message.
    ``timeout_s``: each point's time budget (s; None: none). A module-level function so
    that process pools and Dask workers import it by name.
    """
    from ..cancel import CancelToken, RunCancelled, RunTimeout
    from ..solver import simulate

    out = []
    for index, changes in batch:
        flag = _slot_flag()
        token = CancelToken(flag) if flag is not None else None
        try:
            if token is None and timeout_s is None:
                res = simulate(Parameters(**{**base, **changes}))
            else:
                res = simulate(Parameters(**{**base, **changes}), timeout_s=timeout_s, cancel=token)
        except Exception as exc:  # noqa: BLE001 - every failure is recorded, the sweep goes on
            if isinstance(exc, RunTimeout) and flag is not None:
                flag[0] = 0  # the budget set the shared flag, not the parent: the next point runs
            elif isinstance(exc, RunCancelled) and not isinstance(exc, RunTimeout):
                out.append((index, {"status": STATUS_CANCELLED, "error": "stopped: the sweep was cancelled"}, None))
                continue
            out.append((index, {"status": STATUS_ERROR, "error": _one_line(exc)}, None))
            continue
        row = {"status": STATUS_OK, "error": ""}
        row.update({k: v for k, v in res.summary.items() if k not in _NOT_SCALAR})
        out.append((index, row, res.to_csv(None) if per_angle else None))
    return out


def _safe_run_batch(base, batch, per_angle, timeout_s=None):
    """run_batch, but a failure of the batch itself (not of a point) fails its points."""
    try:
        return run_batch(base, batch, per_angle, timeout_s)
    except Exception as exc:  # noqa: BLE001
        msg = _one_line(exc)
        return [(i, {"status": STATUS_ERROR, "error": msg}, None) for i, _ in batch]


#: In a worker of a pool made with ``cancel_flags``: the shared int64 flags, and the slot
#: of the task running now (set by :func:`in_cancel_slot`).
_CANCEL_FLAGS = None
_SLOT: int | None = None


def _worker_init(niceness: int = 0, cancel_flags=None) -> None:
    """Process-pool worker start: lower the priority if asked (the dashboard's pool)."""
    global _CANCEL_FLAGS
    if cancel_flags is not None:
        _CANCEL_FLAGS = np.frombuffer(cancel_flags, dtype=np.int64)
    if niceness:
        try:
            os.nice(niceness)
        except OSError:
            pass


def process_pool(workers: int | None = None, niceness: int = 0, cancel_flags=None) -> ProcessPoolExecutor:
    """A process pool for sweeps: ``workers`` processes (default: all cores), started fresh.

    Started with "spawn": a forked child of a process with threads (a server) can
    deadlock; a spawned one imports rvmodel and loads the compiled model from the disk cache.
    ``cancel_flags``: shared int64 flags (``cancel_flag_array(n)``), one per task slot: a
    task submitted as ``in_cancel_slot(slot, fn, ...)`` stops its running point when the
    parent sets ``flags[slot] = 1``.
    """
    return ProcessPoolExecutor(
        max_workers=workers or os.cpu_count() or 1,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(niceness, cancel_flags),
    )


def cancel_flag_array(n: int):
    """``n`` int64 cancel flags in memory shared with the workers of a spawned pool (all 0)."""
    return multiprocessing.get_context("spawn").RawArray("q", n)


def in_cancel_slot(slot: int, fn, *args):
    """In a pool worker: ``fn(*args)`` with its points' cancel tokens on the shared flag ``slot``."""
    global _SLOT
    _SLOT = slot
    try:
        return fn(*args)
    finally:
        _SLOT = None


def _slot_flag():
    """The shared flag of the task running in this worker (a length-1 view), or None."""
    if _CANCEL_FLAGS is None or _SLOT is None:
        return None
    return _CANCEL_FLAGS[_SLOT : _SLOT + 1]


# --- progress -----------------------------------------------------------------------------
@dataclass
class SweepProgress:
    """Counts of a running sweep, passed to ``on_progress`` after every finished batch."""

    total: int
    done: int = 0
    failed: int = 0
    rows: list = field(default_factory=list, repr=False)  # [(point number, row)] finished so far


class _Bar:
    """The tqdm bar of a sweep: points done, failures and the rate (points/s)."""

    def __init__(self, total: int, enabled: bool):
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, unit="pt", desc="sweep", dynamic_ncols=True, mininterval=0.5)
            self.bar.set_postfix(failed=0)

    def update(self, n: int, failed: int):
        if self.bar is not None:
            self.bar.set_postfix(failed=failed, refresh=False)
            self.bar.update(n)

    def close(self):
        if self.bar is not None:
            self.bar.close()


# --- engines ------------------------------------------------------------------------------
def _batches(points: list[dict], size: int) -> list[list[tuple[int, dict]]]:
    numbered = list(enumerate(points))
    return [numbered[i : i + size] for i in range(0, len(numbered), size)]


#: Tasks per worker that :func:`_auto_batch_size` aims at: the last tasks to finish leave
#: the other workers idle for at most about a quarter of one worker's share.
TASKS_PER_WORKER = 4
#: Most points in one automatic task: ≈ 0.3 s of warm points (≈ 10 ms each), so progress
#: and a cancel (a running task finishes its batch) stay prompt.
MAX_BATCH_POINTS = 32


def _auto_batch_size(n_points: int, n_workers: int) -> int:
    """Points per task: about TASKS_PER_WORKER tasks per worker, at most MAX_BATCH_POINTS.

    A warm point takes ≈ 10 ms; a task costs ≈ 1 ms on a process pool and 5-20 ms of CPU
    (scheduler, worker, client) on Dask, on the same cores as the points. Before, the rule
    was 8 tasks per worker of at most 4 points, when a point took ≈ 50 ms: a 200-point sweep
    on 2 Dask workers spent ~40 % more CPU than the points needed (50 tasks); now 8 tasks.
    """
    per_task = math.ceil(n_points / (TASKS_PER_WORKER * max(1, n_workers)))
    return max(1, min(MAX_BATCH_POINTS, per_task))


def _run_local(base, batches, per_angle, cancel, timeout_s=None):
    for batch in batches:
        if cancel.is_set():
            return
        yield run_batch(base, batch, per_angle, timeout_s)


def _run_executor(executor: Executor, base, batches, per_angle, cancel, timeout_s=None):
    budget = () if timeout_s is None else (timeout_s,)  # (no budget: the call of before)
    futures = [executor.submit(_safe_run_batch, base, batch, per_angle, *budget) for batch in batches]
    try:
        pending = set(futures)
        while pending:
            if cancel.is_set():
                return
            # wake up now and then to see a cancel while every worker is busy
            try:
                for f in futures_as_completed(pending, timeout=0.2):
                    pending.discard(f)
                    yield f.result()
                    if cancel.is_set():
                        return
            except TimeoutError:
                continue
    finally:
        for f in futures:
            f.cancel()


def _run_dask(client, base, batches, per_angle, cancel, timeout_s=None):
    from distributed import as_completed

    # pure=False: every submission runs (a re-run after a model change must not reuse a result)
    n = len(batches)
    budget = () if timeout_s is None else ([timeout_s] * n,)
    futures = client.map(_safe_run_batch, [base] * n, batches, [per_angle] * n, *budget, pure=False)
    batch_of = {f.key: batch for f, batch in zip(futures, batches, strict=True)}
    try:
        stream = as_completed(futures, with_results=False)
        while not cancel.is_set():
            done = stream.next_batch(block=False)
            if not done:
                if stream.is_empty():
                    return
                cancel.wait(0.05)
                continue
            for f in done:
                try:
                    yield f.result()
                except Exception as exc:  # noqa: BLE001 - the task itself failed (e.g. its workers kept dying)
                    msg = _one_line(exc)
                    yield [(i, {"status": STATUS_ERROR, "error": msg}, None) for i, _ in batch_of[f.key]]
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)  # the scheduler drops them; a running task finishes its batch
        for f in futures:
            f.release()  # the results are here: let the cluster forget them


#: How long a scheduler address may take to answer like a Dask scheduler (s).
PROBE_TIMEOUT_S = 10.0
#: The longest first message a Dask scheduler sends on a new connection (its handshake:
#: a few hundred bytes); a peer announcing more is not one.
_MAX_HANDSHAKE_BYTES = 1 << 16


def probe_scheduler(address: str, timeout_s: float = PROBE_TIMEOUT_S) -> None:
    """Check that ``address`` answers like a Dask scheduler within ``timeout_s``.

    A Dask server sends its handshake (a short msgpack message) as soon as a connection is
    made; a silent port, an HTTP server (the dashboard's own port) or any other peer does
    not. Raises TimeoutError or ConnectionError with a one-line message otherwise, instead
    of the Client's hang or its traceback (it would allocate what the peer's first 8
    bytes announce). Addresses other than ``tcp://`` (or a bare ``HOST:PORT``) are left to
    the Client.
    """
    import socket
    import time

    host_port = _tcp_host_port(address)
    if host_port is None:
        return
    deadline = time.monotonic() + timeout_s

    def left() -> float:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError(f"no answer like a Dask scheduler's within {timeout_s:g} s")
        return remaining

    try:
        sock = socket.create_connection(host_port, timeout=left())
    except TimeoutError:
        raise TimeoutError(f"cannot reach the scheduler within {timeout_s:g} s") from None
    except OSError as exc:
        raise ConnectionError(f"cannot reach the scheduler ({exc.strerror or exc})") from None
    try:
        _check_handshake(sock, left, timeout_s)
    finally:
        sock.close()


def _tcp_host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of ``tcp://HOST:PORT`` or ``HOST:PORT``; None for another scheme;
    ValueError for a malformed address."""
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    if scheme != "tcp":
        return None
    host, colon, port_text = rest.rstrip("/").rpartition(":")
    host = host.strip("[]")
    if not colon or not host or not port_text.isascii() or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ValueError(f"not an address tcp://HOST:PORT ({address[:80]!r})")
    return host, int(port_text)


def _check_handshake(sock, left: Callable[[], float], timeout_s: float) -> None:
    """Read the peer's first message (8-byte length, then a msgpack dict naming ``python``)."""
    import struct

    def read(n: int) -> bytes:
        data = b""
        while len(data) < n:
            sock.settimeout(left())
            try:
                chunk = sock.recv(n - len(data))
            except TimeoutError:
                raise TimeoutError(f"no answer like a Dask scheduler's within {timeout_s:g} s") from None
            if not chunk:
                raise ConnectionError("the peer closed the connection: not a Dask scheduler")
            data += chunk
        return data

    (size,) = struct.unpack("<Q", read(8))
    if not 16 <= size <= _MAX_HANDSHAKE_BYTES:
        raise ConnectionError("the peer does not speak Dask's protocol (not a Dask scheduler)")
    body = read(size)
    try:
        from distributed.protocol import loads as dask_loads
        from distributed.protocol.utils import unpack_frames

        msg = dask_loads(unpack_frames(body), deserialize=False)
    except Exception:  # noqa: BLE001 - any garbage: not a scheduler
        msg = None
    if not isinstance(msg, dict) or "python" not in msg:
        raise ConnectionError("the peer does not speak Dask's protocol (not a Dask scheduler)")


def _dask_workers(client) -> int:
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # noqa: BLE001 - only a hint for the batch size
        return 1


# --- the sweep ----------------------------------------------------------------------------
def sweep(
    grid,
    base: Parameters | None = None,
    client=None,
    *,
    workers: int | None = None,
    executor: Executor | None = None,
    batch_size: int | None = None,
    per_angle: str | os.PathLike | None = None,
    progress: bool = False,
    on_progress: Callable[[SweepProgress], None] | None = None,
    cancel: threading.Event | None = None,
    max_points: int | None = MAX_POINTS,
    point_timeout_s: float | None = None,
) -> pd.DataFrame:
    """Simulate every point of ``grid`` over ``base``; one row per point (module docstring).

    (Long for its reference text and its 12 arguments; its steps are the functions below:
    the grid checked, the per-angle folder, the engine, the rows gathered, the table.)

    Parameters
    ----------
    grid : {field: values} (full factorial), a list of {field: value}, or a DataFrame of points
    base : Parameters for the fields the grid does not set (default ``Parameters()``)
    client : distributed.Client or scheduler address "tcp://HOST:PORT", optional
        Run on that Dask cluster (an address is connected to and closed afterwards).
    workers : int, optional
        Local processes when neither ``client`` nor ``executor`` is given: default all
        cores, 1 = in this process.
    executor : concurrent.futures.Executor, optional (left open)
    batch_size : points per task (default: about 4 tasks per worker, at most 32 points;
        in this process 1)
    per_angle : folder, optional
        Also write each good point's per-angle frame there as ``point_NNNNN.csv``
        (:meth:`Result.to_csv`, parameter header included); the table gets a
        ``per_angle_file`` column.
    progress : show a tqdm progress bar (points done, failures, rate) on stderr
    on_progress : called with a :class:`SweepProgress` after every finished batch
    cancel : threading.Event; set it to stop the sweep (points not run: status ``cancelled``)
    max_points : most points (default :data:`MAX_POINTS`; None: no cap)
    point_timeout_s : time budget of each point, s (default none); a point over it is an
        error row ``RunTimeout: this case needs more than … s; …``

    Returns
    -------
    pandas.DataFrame, one row per point in grid order; ``attrs`` holds ``base`` (a dict),
    ``varying`` (the field names) and ``cancelled`` (bool).

    Raises
    ------
    ValueError for an unknown field name or an invalid ``base``; GridError (a ValueError)
    for more than ``max_points`` points or a value no point could take (NaN, infinite, out
    of range, not an allowed word), all before anything runs.
    """
    base = base if base is not None else Parameters()
    if not isinstance(base, Parameters):
        raise TypeError("sweep(base=...) takes an rvmodel.Parameters")
    names, points = grid_points(grid, max_points)
    if not points:
        raise ValueError("the grid has no points")
    check_values(names, points)
    base_dict = base.to_dict()
    cancel = cancel if cancel is not None else threading.Event()
    folder = _per_angle_folder(per_angle)
    own_client = None
    if isinstance(client, str):
        from distributed import Client

        probe_scheduler(client)
        client = own_client = Client(client, timeout=f"{PROBE_TIMEOUT_S}s")
    write_errors: list[str] = []
    try:
        job = (base_dict, folder is not None, cancel, point_timeout_s)
        runs = _engine(points, job, client, executor, workers, batch_size)
        rows, written = _gather(runs, len(points), folder, progress, on_progress, cancel, write_errors)
    finally:
        if own_client is not None:
            own_client.close()
    table = _table(names, points, rows, written, folder, base_dict, cancel.is_set())
    if write_errors:
        table.attrs["per_angle_error"] = write_errors[0]
    return table


def _per_angle_folder(per_angle) -> Path | None:
    """The per-angle folder, made with its parents (None: no per-angle files)."""
    if per_angle is None:
        return None
    folder = Path(per_angle)
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "not a folder (a file of that name exists)", os.fspath(folder))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _engine(points, job, client, executor, workers, batch_size):
    """The batches' results as they come, from the engine the arguments choose (see sweep).

    ``job``: (base dict, keep the per-angle text, cancel event, point time budget).
    """
    if client is not None:
        size = batch_size or _auto_batch_size(len(points), _dask_workers(client))
        return _run_dask(client, job[0], _batches(points, size), *job[1:])
    if executor is not None:
        n = getattr(executor, "_max_workers", None) or os.cpu_count() or 1
        size = batch_size or _auto_batch_size(len(points), n)
        return _run_executor(executor, job[0], _batches(points, size), *job[1:])
    n = workers or os.cpu_count() or 1
    if n <= 1 or len(points) <= 1:
        return _run_local(job[0], _batches(points, batch_size or 1), *job[1:])
    return _collect_pool(n, job[0], _batches(points, batch_size or _auto_batch_size(len(points), n)), *job[1:])


#: The pool of ``sweep(workers=N)`` calls, kept between them (its workers keep the compiled
#: model and the property tables loaded): {"pool": ProcessPoolExecutor, "workers": N,
#: "busy": a sweep is using it}.
_SHARED: dict = {}
_SHARED_LOCK = threading.Lock()


def _checkout_pool(n: int) -> tuple[ProcessPoolExecutor, bool]:
    """(pool, shared): the kept pool of ``n`` workers, started on first use; a pool of its own
    for a sweep that runs while another sweep of this process holds the kept one.

    A spawned worker takes ≈ 1-2 s to import rvmodel and load the compiled model; keeping
    the pool makes that a cost of the first sweep only (a script of many small sweeps paid
    it at every call before). :func:`close_shared_pool` ends it (so does the interpreter's exit).
    """
    with _SHARED_LOCK:
        if _SHARED.get("busy"):
            return process_pool(n), False
        if _SHARED.get("workers") != n or getattr(_SHARED.get("pool"), "_broken", False):
            _close_shared_locked()
            _SHARED.update(pool=process_pool(n), workers=n)
        _SHARED["busy"] = True
        return _SHARED["pool"], True


def _checkin_pool(pool: ProcessPoolExecutor, shared: bool, keep: bool) -> None:
    """Give the pool back: kept if ``keep`` (the sweep ran to its end), else shut down."""
    if not shared:
        pool.shutdown(wait=True, cancel_futures=True)
        return
    with _SHARED_LOCK:
        _SHARED["busy"] = False
        if not keep:
            _close_shared_locked()


def close_shared_pool() -> None:
    """Shut the kept pool of ``sweep(workers=N)`` down (its workers exit); the next sweep starts one."""
    with _SHARED_LOCK:
        _close_shared_locked()


def _close_shared_locked() -> None:
    pool = _SHARED.pop("pool", None)
    _SHARED.clear()
    if pool is not None:
        pool.shutdown(wait=True, cancel_futures=True)


atexit.register(close_shared_pool)


def _collect_pool(n, base, batches, per_angle, cancel, timeout_s=None):
    pool, shared = _checkout_pool(n)
    finished = False
    try:
        yield from _run_executor(pool, base, batches, per_angle, cancel, timeout_s)
        finished = not cancel.is_set()
    finally:
        # cancelled, interrupted or failed: a batch may still run in a worker; the pool is
        # closed (waiting for it, as before) and the next sweep starts a fresh one
        _checkin_pool(pool, shared, keep=finished)


def _gather(runs, total, folder, progress, on_progress, cancel, write_errors: list | None = None):
    rows: dict[int, dict] = {}
    written: set[int] = set()
    state = SweepProgress(total=total)
    bar = _Bar(total, progress)
    write_errors = [] if write_errors is None else write_errors
    try:
        for results in runs:
            failed = 0
            for index, row, text in results:
                rows[index] = row
                failed += row["status"] == STATUS_ERROR
                if text is not None and folder is not None and not write_errors:
                    try:
                        _write_text(folder / _per_angle_name(index), text)
                    except OSError as exc:  # e.g. a full disk: no more per-angle files, the table still comes
                        write_errors.append(f"cannot write {exc.filename}: {exc.strerror or exc}")
                    else:
                        written.add(index)
                state.rows.append((index, row))
            state.done += len(results)
            state.failed += failed
            bar.update(len(results), state.failed)
            if on_progress is not None:
                on_progress(state)
    except KeyboardInterrupt:
        cancel.set()
    finally:
        close = getattr(runs, "close", None)
        if close is not None:
            close()  # cancels what is still pending (the engines' finally blocks)
        bar.close()
    return rows, written


def _per_angle_name(index: int) -> str:
    return f"point_{index:05d}.csv"


def _write_text(path: Path, text: str) -> None:
    from ..io.safe_write import write_atomic

    write_atomic(path, text)


def _table(names, points, rows, written, folder, base, cancelled) -> pd.DataFrame:
    records = []
    for i, point in enumerate(points):
        row = rows.get(i, {"status": STATUS_CANCELLED, "error": "not run: the sweep was cancelled"})
        rec = {"point": i, **{n: point.get(n, base[n]) for n in names}, **row}
        if folder is not None:
            rec["per_angle_file"] = _per_angle_name(i) if i in written else ""
        records.append(rec)
    df = pd.DataFrame.from_records(records)
    # a fixed column order: point, varying fields, status, error, [per_angle_file], summary
    lead = ["point", *names, "status", "error"] + (["per_angle_file"] if folder is not None else [])
    df = df[lead + [c for c in df.columns if c not in lead]]
    df.attrs.update(base=base, varying=list(names), cancelled=bool(cancelled))
    return df


def header_lines(table: pd.DataFrame) -> list[str]:
    """``# name = value`` lines for a sweep table's CSV: counts and the base parameters."""
    n = len(table)
    failed = int((table["status"] == STATUS_ERROR).sum()) if n else 0
    cancelled = int((table["status"] == STATUS_CANCELLED).sum()) if n else 0
    lines = [
        "# rvmodel sweep: one row per operating point (status ok | error | cancelled)",
        f"# points = {n}",
        f"# failed = {failed}",
        f"# cancelled = {cancelled}",
        f"# varying = {', '.join(table.attrs.get('varying', []))}",
    ]
    varying = set(table.attrs.get("varying", []))
    lines += [f"# {k} = {v}" for k, v in table.attrs.get("base", {}).items() if k not in varying]
    return lines


def to_csv_text(table: pd.DataFrame) -> str:
    """The sweep table as CSV text with a ``#`` header (read back with ``comment='#'``)."""
    body = table.to_csv(index=False, float_format="%.10g", lineterminator="\n")
    return "\n".join(header_lines(table)) + "\n" + body


def write_table(table: pd.DataFrame, path: str | os.PathLike) -> None:
    """Write a sweep table: Parquet if ``path`` ends in ``.parquet`` (needs pyarrow), else CSV.

    Written through :func:`rvmodel.io.safe_write.write_files_atomic` (never half-written; a
    symlink, FIFO or device stays what it is and an existing file keeps its mode).
    """
    from ..io.safe_write import write_atomic

    path = os.fspath(path)
    if path.endswith(".parquet"):
        # made in memory, then the one safe-write path (a symlink followed, a FIFO or device
        # written, never replaced, the mode kept); pandas keeps ``attrs`` in the metadata
        write_atomic(path, table.to_parquet(None, index=False))
    else:
        write_atomic(path, to_csv_text(table))


def parquet_available() -> bool:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True
