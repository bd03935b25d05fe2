"""Safe writes: every file rvmodel writes goes through :func:`write_files_atomic`.

A regular file is written to a temporary name beside it and moved into place, so a failure
(a full disk, Ctrl-C) never leaves a half-written file and never destroys the old one;
standard output and special files (a FIFO, /dev/null) are written directly.
"""

from __future__ import annotations

import errno
import itertools
import os
import stat
import sys
import threading


def write_atomic(path, text: str | bytes):
    """Write ``text`` (str: UTF-8; bytes: as is) to ``path`` safely (see :func:`write_files_atomic`)."""
    write_files_atomic([(path, text)])


_TMP_COUNTER = itertools.count()


def _target(path) -> tuple[str, bool]:
    """(real path to write, whether it is written via a temporary file and a rename).

    ``-`` is standard output. A symlink is followed to its target (the link stays a link).
    An existing target that is not a regular file (a device such as /dev/null, a FIFO, a
    socket) is written directly, never replaced.
    """
    name = os.fspath(path)
    if isinstance(name, bytes):
        name = os.fsdecode(name)
    if name == "":
        raise OSError(errno.ENOENT, "empty file name", name)
    if name == "-":
        return name, False
    real = os.path.realpath(name)
    try:
        st = os.stat(real)
    except FileNotFoundError:
        return real, True
    return real, stat.S_ISREG(st.st_mode)


def _write_temp(real: str, text: str | bytes) -> str:
    """Write ``text`` to a new temporary file beside ``real`` with ``real``'s mode; return its name.

    The name is unique per process, thread and call, so concurrent writers of one path never
    share a temporary file; the last rename wins.
    """
    folder, base = os.path.split(real)
    tmp = os.path.join(folder, f".{base}.{os.getpid()}.{threading.get_ident()}.{next(_TMP_COUNTER)}.tmp")
    try:
        mode = stat.S_IMODE(os.stat(real).st_mode)
    except FileNotFoundError:
        mode = None  # a new file: 0o666 less the umask, as open() gives
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        raise _creation_error(exc, folder) from None
    try:
        with _open_fd(fd, text) as f:
            if mode is not None:
                os.fchmod(f.fileno(), mode)
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        _remove(tmp)
        raise
    return tmp


def _creation_error(exc: OSError, folder: str) -> OSError:
    """Why no new file can be made in ``folder``: ENOENT in a folder that exists means a
    kernel file system (/proc, /sys), whose files cannot be replaced."""
    if exc.errno == errno.ENOENT and os.path.isdir(folder or "."):
        return OSError(exc.errno, f"folder {folder!r} takes no new files (a kernel file system such as /proc or /sys)")
    return OSError(exc.errno, exc.strerror or str(exc))


def probe_writable(path) -> None:
    """Raise OSError (naming ``path``, with the reason) if :func:`write_files_atomic` could not
    write it: its temporary file cannot be made beside it. Checked before computing."""
    real, atomic = _target(path)
    if not atomic:
        return  # standard output or a special file: written directly
    folder = os.path.dirname(real)
    tmp = os.path.join(folder, f".{os.path.basename(real)}.{os.getpid()}.{threading.get_ident()}.probe.tmp")
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    except OSError as exc:
        raise _named(_creation_error(exc, folder), os.fspath(path)) from None
    _remove(tmp)


def _remove(tmp):
    try:
        os.remove(tmp)
    except OSError:
        pass


def _open_fd(fd_or_path, text: str | bytes):
    """A file object for ``text``: binary for bytes, UTF-8 text (no newline translation) for str."""
    if isinstance(text, (bytes, bytearray, memoryview)):
        return open(fd_or_path, "wb")
    return open(fd_or_path, "w", encoding="utf-8", newline="")


def _write_direct(real: str, text: str | bytes):
    if real == "-":
        if isinstance(text, (bytes, bytearray, memoryview)):
            sys.stdout.flush()
            sys.stdout.buffer.write(text)
            sys.stdout.buffer.flush()
        else:
            sys.stdout.write(text)
            sys.stdout.flush()
        return
    with _open_fd(real, text) as f:
        f.write(text)


def write_files_atomic(outputs):
    """Write every (path, text): regular files all-or-nothing, special files directly.

    The one safe-write path of rvmodel: every file it writes (CSV, JSON, Parquet, TOML,
    HTML, PNG) goes through it. ``text`` is a str (written as UTF-8) or bytes (as is).

    Regular files (and new ones) are written to a temporary file beside the target (a
    symlink is followed to its target), keeping the target's mode, and moved into place
    only when every temporary file is complete: a failure removes the temporary files and
    leaves every existing file as it was. A target that is not a regular file (``-`` for
    standard output, /dev/null, a FIFO) is written directly, after the regular files are in
    place, and never replaced. An empty path is an error. Raises OSError naming the path
    (e.g. "No space left on device").
    """
    targets = []
    for path, text in outputs:
        real, atomic = _target(path)
        targets.append((os.fspath(path), real, atomic, text))
    tmps = []
    try:
        for path, real, atomic, text in targets:
            if atomic:
                try:
                    tmps.append((_write_temp(real, text), real))
                except OSError as exc:
                    raise _named(exc, path) from None
        for tmp, real in tmps:
            os.replace(tmp, real)
        tmps = []
        for path, real, atomic, text in targets:
            if not atomic:
                try:
                    _write_direct(real, text)
                except OSError as exc:
                    raise _named(exc, path) from None
    finally:
        for tmp, _ in tmps:
            _remove(tmp)


def _named(exc: OSError, path: str) -> OSError:
    """The same error, naming the output path (not the temporary file, nor None)."""
    return type(exc)(exc.errno, exc.strerror or str(exc), path)
