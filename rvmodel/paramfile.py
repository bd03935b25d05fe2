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
value of ``base`` (the package defaults unless given). A malformed file raises
:class:`ParameterFileError` (a ValueError) whose one-line message names the file, the line
and the field.
"""

from __future__ import annotations

import os
import re
import tomllib
from collections.abc import Iterable

from .parameters import Parameters

__all__ = ["ParameterFileError", "read", "write", "dumps"]

#: Largest parameter file read (bytes): a parameter set is a few kB.
MAX_BYTES = 1 << 20


class ParameterFileError(ValueError):
    """A parameter file that cannot be used; the message names the file, line and field."""


def _line_of(text: str, name: str) -> int:
    pattern = re.compile(rf"^\s*{re.escape(name)}\s*=")
    for i, line in enumerate(text.split("\n"), start=1):
        if pattern.match(line):
            return i
    return 0


def read(path: str | os.PathLike, base: Parameters | None = None) -> Parameters:
    """The parameter set in ``path``: ``base`` (default ``Parameters()``) with the file's values.

    Raises
    ------
    ParameterFileError  if the file cannot be read, is not TOML, names an unknown field, or
        a value is of the wrong type or out of range (``FILE:LINE: field: message``).
    """
    name = os.fspath(path)
    try:
        with open(name, "rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ParameterFileError(f"{name}: cannot read: {exc.strerror or exc}") from None
    return loads(raw, base, name)


def loads(text: str | bytes, base: Parameters | None = None, source: str = "<parameters>") -> Parameters:
    """As :func:`read`, from the file's text or bytes (an upload; ``source`` names it in messages)."""
    if isinstance(text, bytes):
        if len(text) > MAX_BYTES:
            raise ParameterFileError(f"{source}: larger than {MAX_BYTES} bytes; not a parameter file")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ParameterFileError(f"{source}: not UTF-8 text (byte {exc.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        where = f":{m.group(1)}" if m else ""
        raise ParameterFileError(f"{source}{where}: not a valid parameter file (TOML): {exc}") from None
    base = Parameters() if base is None else base
    changes = {}
    for key, value in data.items():
        line = _line_of(text, key)
        where = f"{source}:{line}" if line else source
        if isinstance(value, dict):
            raise ParameterFileError(f"{where}: {key}: tables are not allowed; write name = value lines")
        try:
            ftype = Parameters.field_type(key)
        except ValueError as exc:
            raise ParameterFileError(f"{where}: {exc}") from None
        if isinstance(value, str) and ftype is not str:
            try:
                value = Parameters.parse_value(key, value)
            except ValueError as exc:
                raise ParameterFileError(f"{where}: {key} = {value!r}: {exc}") from None
        elif ftype is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        changes[key] = value
    try:
        return base.replace(**changes)
    except ValueError as exc:
        combined = exc
    # name the line of the offending field: the first one refused on its own
    for key, value in changes.items():
        try:
            base.replace(**{key: value})
        except ValueError as exc:
            if key in str(exc):
                raise ParameterFileError(f"{source}:{_line_of(text, key)}: {exc}") from None
    raise ParameterFileError(f"{source}: {combined}") from None  # a combination (e.g. cut-off before opening)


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
    from .result import write_atomic

    text = dumps(params, comments, header, only)
    write_atomic(path, text)
    return text
