"""Measured data: the paper's Table 3 and a user's own measured torque trace.

The file format of a measured trace is documented in ``measured/README.md``; in short: UTF-8
CSV, optional ``#`` comment lines (``# key: value`` lines are metadata), one header row with
``crank_angle_deg,torque_Nm`` and optionally ``speed_rpm``, then at least two data rows of
finite numbers. Angles may be any finite number of degrees; they are wrapped into [0, 360)
and the rows sorted by the wrapped angle.

References
----------
.. [1] "Torque Characteristics of the Revolving Vane Air Expander", Machines 2020, 8(3), 58,
   doi:10.3390/machines8030058. Table 3.
"""

from __future__ import annotations

import csv
import functools
import io
import math
import os
import re
import stat
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = [
    "MeasuredDataError",
    "MAX_TRACE_BYTES",
    "MAX_TRACE_LINES",
    "MAX_TRACE_COLUMNS",
    "MAX_LINE_CHARS",
    "TRACE_COLUMNS",
    "load_table3",
    "load_trace",
    "nearest_table3_case",
]

#: Largest trace accepted by :func:`load_trace`, bytes (5 MB = 5 * 2**20 bytes).
MAX_TRACE_BYTES = 5 * 2**20

#: Most lines (comments and blank lines included) of a trace: 1° steps over a thousand
#: revolutions are 360 000 rows, far more than a plot can show.
MAX_TRACE_LINES = 400_000
#: Most columns of a trace's header (three are used; the rest are allowed and ignored).
MAX_TRACE_COLUMNS = 64
#: Longest line of a trace (characters); below csv's own field limit of 131 072.
MAX_LINE_CHARS = 10_000

#: Required and optional columns of a measured trace, in output order.
TRACE_COLUMNS = ("crank_angle_deg", "torque_Nm", "speed_rpm")
_REQUIRED = TRACE_COLUMNS[:2]

# Resolved from this file, not via importlib.resources, so that the module also works when
# loaded on its own; setuptools installs package data as plain files beside the module.
_TABLE3_PATH = Path(__file__).resolve().parent.parent / "data" / "table3_peak_torque.csv"
_TABLE3_COLUMNS = ["speed_rpm", "inlet_bar_g", "measured_peak_Nm", "paper_peak_Nm", "paper_error_pct"]
_META = re.compile(r"#\s*([A-Za-z_][\w.\-]*)\s*:\s*(.*?)\s*$")


class MeasuredDataError(ValueError):
    """A measured-data file is malformed; the message names the line and the problem."""


def load_table3() -> pd.DataFrame:
    """Return the paper's Table 3: measured and calculated peak output torque.

    Returns
    -------
    pandas.DataFrame
        Six rows, in the paper's order (Fig. 6a-f), with columns

        - ``speed_rpm`` : float, rev/min, average operating speed
        - ``inlet_bar_g`` : float, bar (gauge), inlet pressure
        - ``measured_peak_Nm`` : float, N m, measured peak output torque
        - ``paper_peak_Nm`` : float, N m, peak output torque calculated by the paper's model
        - ``paper_error_pct`` : float, %, the paper's error column as printed,
          100 (measured - calculated) / measured

    Notes
    -----
    Read from the package data file ``rvmodel/data/table3_peak_torque.csv``, a copy of
    ``measured/table3_peak_torque.csv`` (a test checks that the two are identical).
    """
    return _table3().copy()


@functools.lru_cache(maxsize=1)
def _table3() -> pd.DataFrame:
    """Table 3 read once per process (callers get copies; the dashboard looks it up on every run)."""
    df = pd.read_csv(_TABLE3_PATH)
    if list(df.columns) != _TABLE3_COLUMNS or len(df) != 6:
        raise MeasuredDataError(f"{_TABLE3_PATH}: unexpected layout {list(df.columns)}, {len(df)} rows")
    return df.astype(float)


def nearest_table3_case(speed_rpm: float, inlet_bar_g: float) -> dict:
    """Return the row of Table 3 nearest to an operating point.

    Parameters
    ----------
    speed_rpm : float
        Mean shaft speed, rev/min.
    inlet_bar_g : float
        Inlet pressure, bar (gauge).

    Returns
    -------
    dict
        The nearest row of :func:`load_table3` as ``{column: float}``; ties go to the row
        that comes first in the paper's table.

    Notes
    -----
    Distance is Euclidean in normalised coordinates, speed / (120 rev/min) and
    pressure / (1 bar): one step of the paper's test grid counts the same on either axis.
    """
    if not (math.isfinite(speed_rpm) and math.isfinite(inlet_bar_g)):
        raise ValueError(f"speed_rpm={speed_rpm!r} and inlet_bar_g={inlet_bar_g!r} must be finite")
    df = _table3()  # read only here
    dist = np.hypot((df["speed_rpm"] - speed_rpm) / 120.0, (df["inlet_bar_g"] - inlet_bar_g) / 1.0)
    row = df.iloc[int(np.argmin(dist.to_numpy()))]
    return {k: float(v) for k, v in row.items()}


def _read_text(source: str | bytes | os.PathLike) -> str:
    """Return the text of ``source`` (path, CSV text or bytes), checking size and encoding."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
    elif isinstance(source, str) and ("\n" in source or "\r" in source):
        data = source.encode("utf-8", errors="surrogatepass")
    elif isinstance(source, (str, os.PathLike)):
        path = Path(source)
        try:
            st = path.stat()
        except OSError as exc:
            raise MeasuredDataError(f"cannot read {str(path)!r}: {exc.strerror or exc}") from exc
        if not stat.S_ISREG(st.st_mode):  # a FIFO with no writer would block the read for ever
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a FIFO, device or socket)"
            raise MeasuredDataError(f"cannot read {str(path)!r}: {kind}")
        size = st.st_size
        if size > MAX_TRACE_BYTES:
            raise MeasuredDataError(f"file is {size / 2**20:.1f} MB, larger than the 5 MB limit")
        data = path.read_bytes()
    else:
        raise TypeError(f"source must be a path, CSV text or bytes, not {type(source).__name__}")
    if len(data) > MAX_TRACE_BYTES:
        raise MeasuredDataError(f"file is {len(data) / 2**20:.1f} MB, larger than the 5 MB limit")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise MeasuredDataError(f"line {line}: not UTF-8 text (byte 0x{data[exc.start]:02x})") from exc


def _count_lines(text: str) -> int:
    """Lines as numbered in messages: ends of line are \n, \r\n or \r (not form feed, U+2028)."""
    return text.count("\n") + text.count("\r") - text.count("\r\n") + (not text.endswith(("\n", "\r")))


def _lines(text: str):
    """(line number, line without its end) for every line; the same line breaks as _count_lines."""
    for lineno, line in enumerate(io.StringIO(text, newline=""), start=1):
        yield lineno, line.rstrip("\r\n")


def load_trace(source: str | bytes | os.PathLike) -> pd.DataFrame:
    """Read a measured torque trace (format: ``measured/README.md``).

    Parameters
    ----------
    source : str, bytes or os.PathLike
        A file path; or the CSV text itself (a ``str`` containing a line break); or the raw
        bytes of the file (as uploaded to the dashboard). At most 5 MB,
        :data:`MAX_TRACE_LINES` lines, :data:`MAX_TRACE_COLUMNS` columns and
        :data:`MAX_LINE_CHARS` characters per line.

    Returns
    -------
    pandas.DataFrame
        Columns ``crank_angle_deg`` (degrees, wrapped into [0, 360)), ``torque_Nm`` (N m)
        and, if the file has it, ``speed_rpm`` (rev/min), all float, sorted by crank angle
        (stable, so rows with equal angles keep the file's order). ``attrs["metadata"]`` holds
        the ``# key: value`` comment lines as a dict of str; ``attrs["wrapped"]`` is True if
        any angle lay outside [0, 360).

    Raises
    ------
    MeasuredDataError
        If the file is empty, too large, not UTF-8, has no header or misses a required
        column, has a row with the wrong number of fields, a value that is not a finite
        number, a line the CSV reader cannot parse, or fewer than two data rows. The
        message names the line number (1-based, counting every line of the file; lines end
        at \n, \r\n or \r only) where one applies.

    Notes
    -----
    Every check is linear in the size of the file, and the limits are checked before the
    rows are parsed, so a hostile file costs at most a fraction of a second.
    """
    text = _read_text(source)
    n_lines = _check_size(text)
    metadata: dict[str, str] = {}
    header: list[str] | None = None
    header_line = 0
    cols: dict[str, int] = {}
    rows: list[list[float]] = []
    for lineno, fields in _records(text, metadata):
        if header is None:
            header, header_line = fields, lineno
            cols = _header_columns(header, lineno)
        else:
            rows.append(_row(fields, len(header), cols, lineno))
    if header is None:
        raise MeasuredDataError(f"line {n_lines}: no header row (only comments or blank lines)")
    if len(rows) < 2:
        raise MeasuredDataError(
            f"line {n_lines}: {len(rows)} data row(s) after the header on line {header_line}; at least 2 are needed"
        )
    return _trace(rows, cols, metadata)


def _check_size(text: str) -> int:
    """The number of lines of a trace's text, checked against an empty file and the line limit."""
    if not text.strip():
        raise MeasuredDataError("line 1: file is empty")
    n_lines = _count_lines(text)
    if n_lines > MAX_TRACE_LINES:
        raise MeasuredDataError(f"file has {n_lines} lines, more than the {MAX_TRACE_LINES} allowed")
    return n_lines


def _records(text: str, metadata: dict[str, str]):
    """(line number, stripped CSV fields) of every line that is not blank or a comment.

    The ``# key: value`` comment lines go into ``metadata``. A line over
    :data:`MAX_LINE_CHARS` or one the CSV reader refuses raises, naming the line.
    """
    for lineno, line in _lines(text):
        if len(line) > MAX_LINE_CHARS:
            raise MeasuredDataError(
                f"line {lineno}: {len(line)} characters, more than the {MAX_LINE_CHARS} allowed per line"
            )
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            if (m := _META.match(stripped)) is not None:
                metadata[m.group(1)] = m.group(2)
            continue
        try:
            parsed = list(csv.reader([stripped], strict=True))
        except csv.Error as exc:
            raise MeasuredDataError(f"line {lineno}: {exc}") from None
        yield lineno, [f.strip() for f in (parsed[0] if parsed else [])]


def _header_columns(header: list[str], lineno: int) -> dict[str, int]:
    """{column: index} of the trace's columns in the header row; checks its size, the required
    columns and that no column repeats."""
    if len(header) > MAX_TRACE_COLUMNS:
        raise MeasuredDataError(
            f"line {lineno}: header has {len(header)} columns, more than the {MAX_TRACE_COLUMNS} allowed"
        )
    for name in _REQUIRED:
        if name not in header:
            hint = " (fields must be separated by commas)" if len(header) == 1 else ""
            found = ", ".join(repr(h[:80] + ("…" if len(h) > 80 else "")) for h in header[:10])
            raise MeasuredDataError(
                f"line {lineno}: header has no column {name!r}{hint}; found {found}"
                + (f" and {len(header) - 10} more" if len(header) > 10 else "")
            )
    seen: set[str] = set()
    for h in header:  # linear: a set, not header.count()
        if h in seen:
            raise MeasuredDataError(f"line {lineno}: header repeats column {h[:40]!r}")
        seen.add(h)
    return {name: header.index(name) for name in TRACE_COLUMNS if name in header}


def _row(fields: list[str], n_fields: int, cols: dict[str, int], lineno: int) -> list[float]:
    """The trace's values of one data row, in the order of ``cols``."""
    if len(fields) != n_fields:
        raise MeasuredDataError(f"line {lineno}: expected {n_fields} fields as in the header, found {len(fields)}")
    return [_number(fields[i], name, lineno) for name, i in cols.items()]


def _number(text: str, name: str, lineno: int) -> float:
    """A field as a finite float: plain ASCII decimal notation only."""
    try:
        # ASCII and no "_": float() alone would take 1_0 and other scripts' digits (٣)
        if not text.isascii() or "_" in text:
            raise ValueError
        value = float(text)
    except ValueError:
        shown = text[:40] + ("…" if len(text) > 40 else "")
        raise MeasuredDataError(f"line {lineno}: {name} {shown!r} is not a number") from None
    if not math.isfinite(value):
        raise MeasuredDataError(f"line {lineno}: {name} {text!r} is not finite")
    return value


def _trace(rows: list[list[float]], cols: dict[str, int], metadata: dict[str, str]) -> pd.DataFrame:
    """The trace's frame: angles wrapped into [0, 360) and sorted (stable), metadata in attrs."""
    df = pd.DataFrame(rows, columns=list(cols), dtype=float)
    angle = df["crank_angle_deg"].to_numpy()
    wrapped = np.mod(angle, 360.0)
    wrapped[wrapped >= 360.0] = 0.0  # np.mod(-1e-17, 360) rounds to 360.0
    df["crank_angle_deg"] = wrapped
    df = df.sort_values("crank_angle_deg", kind="stable", ignore_index=True)
    df.attrs["metadata"] = metadata
    df.attrs["wrapped"] = bool(np.any((angle < 0.0) | (angle >= 360.0)))
    return df
