"""Parameter files: a parameter set as ``name = value`` lines (TOML).

Written by ``rvmodel calibrate --out FIT.toml`` or by hand, read by ``rvmodel simulate |
validate | calibrate --params FIT.toml`` and by the dashboard ("Load parameter file")::

    # rvmodel parameter set (TOML); names are rvmodel.Parameters fields
    inlet_cutoff_deg = 201.5        # calibrated, 1-sigma 3.1
    motor_a1 = -0.18
    variant = "I"
    slot_back_pressure_bar = "none" # None: the outlet pressure

Top-level keys only, each a :class:`~rvmodel.Parameters` field; numbers, ``true``/``false``,
strings for the choices, ``"none"`` where a field allows None. Fields not named keep the
value of ``base`` (the package defaults unless given). A UTF-8 byte-order mark (as Windows
Notepad writes) is allowed. A malformed file raises :class:`ParameterFileError` (a
ValueError) whose one-line message names the file, the line and the problem.

Bounds: a file is checked before it is parsed (:data:`MAX_BYTES`, :data:`MAX_LINE_CHARS`,
:data:`MAX_KEY_PARTS`, :data:`MAX_NESTING`, :data:`MAX_DIGITS`, :data:`MAX_STATEMENTS`), in
time linear in its size, so that any file within them parses in well under a second and a
few MB: the TOML parser's cost grows with the square of a dotted key's depth and it
recurses once per level of nesting. Errors of the parser itself (recursion, overflow,
memory) become a ParameterFileError too. Messages quote at most :data:`MAX_SHOWN`
characters of the file.
"""

from __future__ import annotations

import os
import re
import stat
import tomllib
from collections.abc import Iterable

import numpy as np

from ..parameters import Parameters

__all__ = ["ParameterFileError", "read", "loads", "write", "dumps"]

#: Largest parameter file read (bytes): a parameter set of every field is about 3 kB.
MAX_BYTES = 1 << 16
#: Longest line (characters); a field's line is under 100, a header comment a few hundred.
MAX_LINE_CHARS = 4096
#: Most parts of a dotted key (``a.b.c``) or table name; parameter files use one.
MAX_KEY_PARTS = 4
#: Deepest nesting of arrays and inline tables (``[[[...]]]``, ``{a={...}}``); files use none.
MAX_NESTING = 8
#: Most digits (and underscores) in one number: a float has at most 17 significant digits.
MAX_DIGITS = 40
#: Most statements (``=`` signs and table headers outside strings and comments); 46 fields.
MAX_STATEMENTS = 1000
#: Characters of the file's own text quoted in a message (a key, a value, a file name).
MAX_SHOWN = 60


class ParameterFileError(ValueError):
    """A parameter file that cannot be used; the message names the file, line and field."""


def _shown(text: str, limit: int = MAX_SHOWN) -> str:
    """``text`` as quoted in a message: on one line, at most ``limit`` characters."""
    text = str(text)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _error(where: str, message: str) -> ParameterFileError:
    """One line (whitespace collapsed), never much longer than a screen line or two."""
    text = " ".join(f"{where}: {message}".split())
    return ParameterFileError(_shown(text, 400))


# strings and comments, which may hold any characters: blanked out before the bounds are
# counted (each alternative is linear: no nested quantifier can backtrack)
_STRINGS_AND_COMMENTS = re.compile(
    r'"""(?:[^"\\]|\\.|"(?!""))*"""'
    r"|'''(?:[^']|'(?!''))*'''"
    r'|"(?:[^"\\\n]|\\.)*"'
    r"|'[^'\n]*'"
    r"|#[^\n]*",
    re.S,
)
_NOT_DOT = re.compile(r"[^.=,{}\[\]\n]+")
_NOT_BRACKET = re.compile(r"[^\[\]{}\n]+")
_LONG_NUMBER = re.compile(rf"0[xX][0-9A-Fa-f_]{{{MAX_DIGITS + 1},}}|[0-9_]{{{MAX_DIGITS + 1},}}")
_STATEMENT = re.compile(r"=|^[ \t]*\[", re.M)


def _blank(m: re.Match) -> str:
    s = m.group()
    return "" if s.startswith("#") else '""' + "\n" * s.count("\n")  # keep the line numbers


def _check_bounds(text: str, source: str) -> None:
    """Refuse a file outside the bounds (module docstring), naming the line; linear time."""
    lines = text.split("\n")
    if max(map(len, lines)) > MAX_LINE_CHARS:
        i = next(i for i, line in enumerate(lines) if len(line) > MAX_LINE_CHARS)
        raise _error(f"{source}:{i + 1}",
                     f"line of {len(lines[i])} characters, more than the {MAX_LINE_CHARS} allowed")  # fmt: skip
    del lines
    skeleton = _STRINGS_AND_COMMENTS.sub(_blank, text)  # the structure: keys, values, brackets

    def line_at(s: str, pos: int) -> int:
        return s.count("\n", 0, pos) + 1

    dots = _NOT_DOT.sub("", skeleton)
    m = re.search(rf"\.{{{MAX_KEY_PARTS},}}", dots)
    if m is not None:
        raise _error(f"{source}:{line_at(dots, m.start())}",
                     f"a dotted key of more than {MAX_KEY_PARTS} parts (a.b.c...); "
                     "write name = value lines")  # fmt: skip
    brackets = _NOT_BRACKET.sub("", skeleton)
    if brackets.strip("\n"):
        codes = np.frombuffer(brackets.encode("ascii"), dtype=np.uint8)
        step = np.zeros(256, dtype=np.int64)
        step[[ord("["), ord("{")]] = 1
        step[[ord("]"), ord("}")]] = -1
        depth = np.cumsum(step[codes])
        if depth.max() > MAX_NESTING:
            pos = int(np.argmax(depth > MAX_NESTING))
            raise _error(f"{source}:{line_at(brackets, pos)}",
                         f"arrays or inline tables nested more than {MAX_NESTING} deep; "
                         "write name = value lines")  # fmt: skip
    m = _LONG_NUMBER.search(skeleton)
    if m is not None:
        raise _error(f"{source}:{line_at(skeleton, m.start())}",
                     f"a number of {len(m.group())} digits, more than the {MAX_DIGITS} allowed")  # fmt: skip
    n = 0
    for n, m in enumerate(_STATEMENT.finditer(skeleton), start=1):
        if n > MAX_STATEMENTS:
            raise _error(f"{source}:{line_at(skeleton, m.start())}",
                         f"more than {MAX_STATEMENTS} statements; a parameter set has "
                         f"{len(Parameters.__dataclass_fields__)} fields")  # fmt: skip


_KEY_LINE = re.compile(r"^[ \t]*([A-Za-z0-9_-]+)[ \t]*=", re.M)


def _key_lines(text: str) -> dict[str, int]:
    """{bare key: the line it is first set on}, in one pass."""
    out: dict[str, int] = {}
    line, last = 1, 0
    for m in _KEY_LINE.finditer(text):
        line += text.count("\n", last, m.start())
        last = m.start()
        out.setdefault(m.group(1), line)
    return out


def _open_regular(name: str):
    """Open ``name`` for reading without blocking on a FIFO; only regular files are read."""
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise _error(_shown(name, 200), f"cannot read: {exc.strerror or exc}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a FIFO, device or socket)"
        raise _error(_shown(name, 200), f"cannot read: {kind}")
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def read(path: str | os.PathLike, base: Parameters | None = None) -> Parameters:
    """The parameter set in ``path``: ``base`` (default ``Parameters()``) with the file's values.

    Raises
    ------
    ParameterFileError  if the file cannot be read (missing, a folder, a FIFO or device), is
        outside the bounds (module docstring), is not TOML, names an unknown field, or a
        value is of the wrong type or out of range (``FILE:LINE: field: message``).
    """
    name = os.fspath(path)
    with _open_regular(name) as f:
        try:
            raw = f.read(MAX_BYTES + 1)
        except OSError as exc:
            raise _error(_shown(name, 200), f"cannot read: {exc.strerror or exc}") from None
    return loads(raw, base, name)


def loads(text: str | bytes, base: Parameters | None = None, source: str = "<parameters>") -> Parameters:
    """As :func:`read`, from the file's text or bytes (an upload; ``source`` names it in messages)."""
    source = _shown(source, 200)
    text = _decoded(text, source)
    _check_bounds(text, source)
    data = _toml(text, source)
    lines = _key_lines(text)
    changes = {key: _field_value(key, value, source, lines.get(key, 0)) for key, value in data.items()}
    return _applied(Parameters() if base is None else base, changes, source, lines)


def _decoded(text: str | bytes, source: str) -> str:
    """The file's text: bytes decoded as UTF-8, the size checked, a byte-order mark dropped."""
    if isinstance(text, (bytes, bytearray, memoryview)):
        text = bytes(text)
        if len(text) > MAX_BYTES:
            raise _error(source, f"larger than {MAX_BYTES} bytes; not a parameter file")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = text[: exc.start].count(b"\n") + 1
            raise _error(f"{source}:{line}", f"not UTF-8 text (byte {exc.start})") from None
    elif len(text) > MAX_BYTES:
        raise _error(source, f"larger than {MAX_BYTES} characters; not a parameter file")
    return text.removeprefix("\ufeff")  # a byte-order mark (Windows Notepad)


def _toml(text: str, source: str) -> dict:
    """The TOML document of a bounded text (:func:`_check_bounds`), or a message with its line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        where = f"{source}:{m.group(1)}" if m else source
        raise _error(where, f"not a valid parameter file (TOML): {exc}") from None
    except (RecursionError, MemoryError, OverflowError, ValueError) as exc:  # bounded above; a last guard
        raise _error(source, f"not a valid parameter file (TOML): {type(exc).__name__}: {_shown(exc)}") from None


def _field_value(key: str, value, source: str, line: int):
    """One ``key = value`` of the file as the value for field ``key`` (words parsed, whole
    numbers of a float field as float); tables, arrays and unknown names refused."""
    where = f"{source}:{line}" if line else source
    shown_key = _shown(key)
    if isinstance(value, dict):
        raise _error(where, f"{shown_key}: tables are not allowed; write name = value lines")
    try:
        ftype = Parameters.field_type(key)
    except ValueError:
        raise _error(where, f"unknown parameter {shown_key!r} (see `rvmodel params` for the list)") from None
    if isinstance(value, list):
        raise _error(where, f"{key}: arrays are not allowed; write name = value lines")
    if isinstance(value, str) and ftype is not str:
        try:
            return Parameters.parse_value(key, value)
        except ValueError as exc:
            raise _error(where, f"{key} = {_shown(value)!r}: {exc}") from None
    if ftype is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)  # at most MAX_DIGITS digits: no OverflowError
    return value


def _applied(base: Parameters, changes: dict, source: str, lines: dict[str, int]) -> Parameters:
    """``base`` with the file's ``changes``; a refusal names the line of the field refused."""
    try:
        return base.replace(**changes)
    except (ValueError, TypeError, OverflowError) as exc:
        combined = exc
    # name the line of the offending field: the first one refused on its own
    for key, value in changes.items():
        try:
            base.replace(**{key: value})
        except (ValueError, TypeError, OverflowError) as exc:
            if key in str(exc):
                raise _error(f"{source}:{lines.get(key, 0)}", _quoting_less(str(exc), value)) from None
    raise _error(source, str(combined)) from None  # a combination (e.g. cut-off before opening)


def _quoting_less(message: str, value) -> str:
    """``message`` with a long string value quoted in it shortened (the rest of it kept)."""
    if isinstance(value, str) and len(value) > MAX_SHOWN:
        message = message.replace(repr(value), repr(_shown(value)))
    return message


def _toml_value(v) -> str:
    if v is None:
        return '"none"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def dumps(params: Parameters, comments: dict[str, str] | None = None, header: Iterable[str] = (),
          only: Iterable[str] | None = None) -> str:  # fmt: skip
    """The text of a parameter file for ``params``.

    ``comments``: a trailing comment per field (e.g. its uncertainty); ``header``: comment
    lines at the top; ``only``: the fields to write (default all, so the file stands alone).
    """
    comments = comments or {}
    names = list(only) if only is not None else list(params.to_dict())
    lines = ["# rvmodel parameter set (TOML): rvmodel.Parameters fields, read with --params FILE"]
    lines += [f"# {part}".rstrip() for line in header for part in str(line).replace("\r", " ").split("\n")]
    for name in names:
        v = getattr(params, name)
        c = comments.get(name)
        lines.append(f"{name} = {_toml_value(v)}" + (f"  # {c}" if c else ""))
    return "\n".join(lines) + "\n"


def write(path: str | os.PathLike, params: Parameters, comments: dict[str, str] | None = None,
          header: Iterable[str] = (), only: Iterable[str] | None = None) -> str:  # fmt: skip
    """Write :func:`dumps` to ``path`` (all or nothing); returns the text."""
    from .safe_write import write_atomic

    text = dumps(params, comments, header, only)
    write_atomic(path, text)
    return text
