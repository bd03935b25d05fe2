"""The one place that configures numba.

Every function in the integrator's inner loop is compiled with ``jit``: the readable
model functions *are* the fast path. ``cache=True`` keeps the machine code on disk, so only
the first run after an install or a change of the source pays the compilation (see the
benchmark, docs/benchmark.md). Set ``NUMBA_DISABLE_JIT=1`` to run the same code as plain Python
(slow, for debugging).

numba's disk cache checks only the source file of each function, not the files of the
jitted functions it calls, so an edit of (say) ``physics/flows.py`` would leave
``numerics.kernel.rhs`` running the old ``nozzle_flow`` from the cache. The cache therefore
lives in a folder named by a hash of the compiled code's sources (``COMPILED_SOURCES``: this
file and the ``physics`` and ``numerics`` subpackages, the only places with jitted code):
any edit there starts a fresh cache, while an edit of the solver, the studies or the CLI
keeps it. The folder is under
``RVMODEL_CACHE``, else ``NUMBA_CACHE_DIR``, else ``~/.cache/rvmodel``; it is used only if
no other user could have written it (numba's index files are pickles: see "trust" below
and docs/first-start.md), else a private temporary folder is.
"""

import hashlib
import os
import pickle
import shutil
import stat
import sys
import tempfile
import types
from pathlib import Path

import numba


def _base_dir() -> str:
    return (
        os.environ.get("RVMODEL_CACHE")
        or os.environ.get("NUMBA_CACHE_DIR")
        or os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "rvmodel")
    )


#: The folders (relative to the package) whose modules hold jitted code, besides this file.
COMPILED_SOURCES = ("physics", "numerics")


def _compiled_files() -> list[Path]:
    here = Path(__file__).parent
    files = [Path(__file__)]
    for sub in COMPILED_SOURCES:
        files += sorted((here / sub).glob("*.py"))
    return files


def _source_hash() -> str:
    h = hashlib.sha1(numba.__version__.encode())
    here = Path(__file__).parent
    for f in _compiled_files():
        h.update(f.relative_to(here).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    return os.path.join(_base_dir(), f"numba-{_source_hash()}")


def _writable(path: str) -> bool:
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        probe = os.path.join(path, f".write-test-{os.getpid()}")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError:
        return False
    return True


# --- trust: numba unpickles its cache index files, so a cache another local user could write
# runs their code as ours. A cache folder is used only if it is ours (or root's: root can run
# code as anyone anyway), a real folder (lstat: no symlink), and writable by nobody else;
# anything inside it that is not the same is removed before numba or heal_numba_cache reads
# it. Shared temporary folders are never trusted by name: the fallback is made private
# (mode 0700) and checked, and if its name is taken a fresh one is made by mkdtemp.
_TRUSTED_UIDS = {0}


def _owned(st: os.stat_result) -> bool:
    return st.st_uid == os.getuid() or st.st_uid in _TRUSTED_UIDS


def _others_write(st: os.stat_result) -> bool:
    """Whether anyone but the owner may write: others, or a group other than the user's own
    primary group (umask 002 with per-user groups makes every file group-writable)."""
    return bool(st.st_mode & 0o002 or (st.st_mode & 0o020 and st.st_gid != os.getgid()))


def _trusted_folder(path: str, private: bool = False) -> str | None:
    """None if ``path`` may hold a cache (see above), else why not. ``private``: the mode must
    give nothing at all to group and others, and a symbolic link is refused (the fallback in a
    shared temporary folder); otherwise (a folder the user named or their home's) a link is
    followed and its target checked."""
    try:
        st = os.lstat(path) if private else os.stat(path)
    except OSError as exc:
        return f"{exc.strerror}"
    if stat.S_ISLNK(st.st_mode):
        return "it is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a folder"
    if st.st_uid != os.getuid() and not (st.st_uid in _TRUSTED_UIDS and not private):
        return f"it belongs to uid {st.st_uid}, not to this user (uid {os.getuid()})"
    if (st.st_mode & 0o077) if private else _others_write(st):
        return f"its mode {stat.S_IMODE(st.st_mode):04o} lets other users {'in' if private else 'write to it'}"
    return None


def _untrusted_entries(path: str) -> list[str]:
    """The files and folders under ``path`` that another user could have written: not ours
    (nor root's), writable by group or others, or not a plain file or folder (links, FIFOs)."""
    bad = []
    for root, dirs, files in os.walk(path, followlinks=False):
        for name in dirs + files:
            full = os.path.join(root, name)
            try:
                st = os.lstat(full)
            except OSError:
                continue
            if not (stat.S_ISDIR(st.st_mode) or stat.S_ISREG(st.st_mode)) or not _owned(st) or _others_write(st):
                bad.append(full)
        dirs[:] = [d for d in dirs if os.path.join(root, d) not in bad]
    return bad


def _drop_untrusted(path: str) -> None:
    """Remove what :func:`_untrusted_entries` finds under ``path`` (one notice)."""
    bad = _untrusted_entries(path)
    for full in bad:
        try:
            if os.path.isdir(full) and not os.path.islink(full):
                shutil.rmtree(full)
            else:
                os.unlink(full)
        except OSError:
            pass
    if bad:
        notice(f"removed {len(bad)} cache entries in {path} that another user could have written")


def _private_fallback() -> str | None:
    """The temporary cache folder: ``<tmp>/rvmodel-cache-<uid>``, created 0700 and checked
    with lstat; if that name is taken by anything not private and ours, a fresh mkdtemp folder
    (private, but not kept between runs). None if neither can be made."""
    base = os.path.join(tempfile.gettempdir(), f"rvmodel-cache-{os.getuid()}")
    try:
        os.mkdir(base, 0o700)
    except FileExistsError:
        pass
    except OSError:
        return None
    why = _trusted_folder(base, private=True)
    if why is None:
        return base
    notice(f"not using the temporary cache folder {base}: {why}")
    try:
        return tempfile.mkdtemp(prefix=f"rvmodel-cache-{os.getuid()}-")
    except OSError:
        return None


def notice(text: str) -> None:
    """A one-line notice on standard error (damaged or unwritable caches)."""
    print(f"rvmodel: {text}", file=sys.stderr)


def _check_index(index: Path) -> bool:
    """True if a numba cache index and every data file it names load (unpickle)."""
    try:
        with open(index, "rb") as f:
            pickle.load(f)  # numba's version
            _stamp, overloads = pickle.loads(f.read())
        for name in overloads.values():
            with open(index.with_name(name), "rb") as f:
                data = f.read()
            # not unpickled (that would import rvmodel's modules while this one is being
            # imported): a complete pickle ends with the STOP opcode, a truncated one does not
            if data[-1:] != pickle.STOP:
                return False
    except FileNotFoundError:
        return True  # numba treats a missing data file as "not cached"
    except Exception:  # truncated, empty or garbled: pickle raises many kinds
        return False
    return True


def heal_numba_cache(path: str) -> list[str]:
    """Remove the entries of the compiled-code cache in ``path`` that do not load.

    numba would raise on them at the first call of the function, and again on every later
    run; removed, the function is compiled afresh (once) and cached again. Returns the
    names of the removed index files.
    """
    removed = []
    for index in sorted(Path(path).rglob("*.nbi")):
        if _check_index(index):
            continue
        stem = index.name[: -len(".nbi")]
        for f in index.parent.glob(stem + "*.nbc"):
            f.unlink(missing_ok=True)
        index.unlink(missing_ok=True)
        removed.append(index.name)
    return removed


def _seed(readonly: str, fallback: str) -> None:
    """Copy a read-only but filled cache (a --read-only container's image) to the fallback;
    only from a folder :func:`_trusted_folder` accepts, and only its trusted files."""
    try:
        if os.path.isdir(readonly) and _trusted_folder(readonly) is None:
            bad = set(_untrusted_entries(readonly))
            shutil.copytree(readonly, fallback, dirs_exist_ok=True, symlinks=True,
                            ignore=lambda d, names: [n for n in names if os.path.join(d, n) in bad])  # fmt: skip
        parent = os.path.dirname(readonly)
        if _trusted_folder(parent) is None:
            for table in Path(parent).glob("air-heos-*.npz"):
                st = table.lstat()
                if stat.S_ISREG(st.st_mode) and _owned(st) and not _others_write(st):
                    shutil.copy2(table, Path(fallback).parent / table.name)
    except OSError:
        pass  # then it is compiled and built afresh


def _configure_cache() -> str | None:
    """Point numba's cache at a writable folder; return it (None: no disk cache at all).

    The usual folder is under ``RVMODEL_CACHE``, ``NUMBA_CACHE_DIR`` or ``~/.cache``; if it
    cannot be written (a container run with ``--read-only`` or ``--user``, an unwritable
    HOME) or another user could write to it, a private temporary folder is used instead
    (:func:`_private_fallback`), with a one-line notice.
    """
    path = _cache_dir()
    writable = _writable(path)
    why = (_trusted_folder(os.path.dirname(path)) or _trusted_folder(path)) if writable else None
    if why is not None or not writable:
        base = _private_fallback()
        fallback = os.path.join(base, f"numba-{_source_hash()}") if base else None
        if fallback is None or not _writable(fallback):
            notice(f"cache folder {path} is not usable, nor a temporary one; compiling without a disk cache")
            return None
        if why is None:
            _seed(path, fallback)
        notice(f"cache folder {path} is {'not writable' if why is None else 'not safe (' + why + ')'}; using {fallback}")
        path = fallback
    _drop_untrusted(path)
    removed = heal_numba_cache(path)
    if removed:
        notice(f"the compiled-code cache in {path} was damaged ({len(removed)} entries); recompiling them")
    numba.config.CACHE_DIR = path
    return path


CACHE_DIR = _configure_cache()
#: Where the property tables are cached (beside the compiled code), or None.
CACHE_BASE = os.path.dirname(CACHE_DIR) if CACHE_DIR else None

# nogil: the dashboard runs the model on worker threads; without it each revolution would
# hold the GIL and the server's event loop would wait on it
jit = numba.njit(cache=CACHE_DIR is not None, nogil=True, error_model="numpy")

#: ``jit`` (the same options) for the functions kernel.rhs calls that take or pass arrays,
#: inlined into their callers by numba (not left to LLVM, which keeps them as calls). Every
#: array argument of rhs is reference-counted (an atomic increment and decrement, ~5 ns each,
#: ~10 arrays) unless numba's pruning pass can pair them up, and it cannot across a call that
#: may raise (its error exit skips the decrements); inlined, nothing is left to raise. The
#: functions stay ordinary dispatchers when called from Python. The step loops inline their
#: pieces and their per-step helpers the same way (numerics.problem.make_workspace says which).
inline_jit = numba.njit(cache=CACHE_DIR is not None, nogil=True, error_model="numpy", inline="always")


_PLAIN: dict = {}


def plain(fn):
    """The plain-Python (numpy) form of a jitted function, for a call from Python that must
    not compile anything: the function's ``py_func`` with every jitted function it calls
    replaced by that function's plain form in turn (``py_func`` alone would still call, and
    so compile, the jitted callees). Equal to the compiled form to round-off. A function
    that is not jitted (or ``NUMBA_DISABLE_JIT=1``) is returned as it is.

    Where: drawing and checking code that runs as a dashboard page opens (a compile there,
    on a first start, holds the server's interpreter; the model's own runs use the compiled
    code).
    """
    py = getattr(fn, "py_func", None)
    if py is None:
        return fn
    if fn in _PLAIN:
        return _PLAIN[fn]
    namespace = dict(py.__globals__)
    f = types.FunctionType(py.__code__, namespace, py.__name__, py.__defaults__, py.__closure__)
    f.__doc__, f.__qualname__ = py.__doc__, py.__qualname__
    _PLAIN[fn] = f
    for name in py.__code__.co_names:
        value = namespace.get(name)
        if isinstance(value, numba.core.dispatcher.Dispatcher):
            namespace[name] = plain(value)
    return f


def _borrowed_intrinsic():
    from numba.core import cgutils
    from numba.core import types as nbtypes
    from numba.core.imputils import impl_ret_borrowed
    from numba.extending import intrinsic

    @intrinsic
    def borrowed(typingctx, arr):
        """``arr`` as a view without its memory-info pointer (see :data:`borrowed`); any other
        value (a problem's argument slot need not be an array) as it is."""
        if not isinstance(arr, nbtypes.Array):
            def same(context, builder, signature, args):
                return impl_ret_borrowed(context, builder, signature.return_type, args[0])

            return arr(arr), same

        def codegen(context, builder, signature, args):
            src = context.make_array(arr)(context, builder, value=args[0])
            view = context.make_array(arr)(context, builder)
            for name in ("nitems", "itemsize", "data", "shape", "strides", "parent"):
                setattr(view, name, getattr(src, name))
            view.meminfo = cgutils.get_null_value(view.meminfo.type)
            return view._getvalue()

        return arr(arr), codegen

    return borrowed


#: ``borrowed(a)`` inside jitted code: the same array (data, shape, strides) without its
#: memory-info pointer, so that numba's reference counting of it does nothing (NRT_incref and
#: NRT_decref return at once on a null pointer: no atomic operation). For a step loop's work
#: arrays, handed to its inlined pieces many times a step, each hand-over otherwise an atomic
#: increment and decrement. Only for a view that does not outlive the array it borrows from
#: (here: the loop's local names while its records hold the arrays): never return one, nor
#: store it where it could outlive its owner (returned to Python, a view of an array made in
#: jitted code would have nothing keeping its memory). Plain Python (with
#: NUMBA_DISABLE_JIT=1): the array itself.
borrowed = (lambda a: a) if numba.config.DISABLE_JIT else _borrowed_intrinsic()
