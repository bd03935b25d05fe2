"""The fuzz corpus of malformed measured traces (tests/data/fuzz/), run in CI.

Each file of the corpus is listed in ``expected.csv`` with the line its message must name
and a part of the message (an empty line: the file loads). Large hostile files are made
here rather than kept in the repository. Every file must give a MeasuredDataError (never
another exception), name the right line, and cost well under a second.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import pytest

from rvmodel import measured
from rvmodel.measured import MeasuredDataError, load_trace

CORPUS = Path(__file__).parent / "data" / "fuzz"
with open(CORPUS / "expected.csv", newline="") as f:
    EXPECTED = list(csv.DictReader(f))


def test_corpus_is_complete():
    listed = {row["file"] for row in EXPECTED}
    present = {p.name for p in CORPUS.glob("*.csv")} - {"expected.csv"}
    assert listed == present


@pytest.mark.parametrize("row", EXPECTED, ids=[r["file"] for r in EXPECTED])
def test_corpus_file(row):
    data = (CORPUS / row["file"]).read_bytes()
    if not row["line"]:
        assert len(load_trace(data)) >= 2
        return
    t0 = time.perf_counter()
    with pytest.raises(MeasuredDataError) as info:
        load_trace(data)
    assert time.perf_counter() - t0 < 1.0
    msg = str(info.value)
    assert f"line {row['line']}" in msg, msg
    assert row["message"] in msg, msg


def _timed_error(data: bytes, budget_s: float = 1.0) -> str:
    t0 = time.perf_counter()
    with pytest.raises(MeasuredDataError) as info:
        load_trace(data)
    elapsed = time.perf_counter() - t0
    assert elapsed < budget_s, f"took {elapsed:.1f} s"
    return str(info.value)


def test_40000_column_header_is_refused_at_once():
    # on the old main: a quadratic duplicate check, 22.7 s on the event loop
    header = "crank_angle_deg,torque_Nm," + ",".join(f"c{i}" for i in range(40_000))
    msg = _timed_error((header + "\n0,1" + ",0" * 40_000 + "\n").encode(), 0.5)
    assert msg.startswith("line 1:")


def test_many_columns_within_the_line_length_are_refused_by_count():
    header = "crank_angle_deg,torque_Nm," + ",".join(f"c{i}" for i in range(200))
    msg = _timed_error((header + "\n").encode())
    assert "line 1" in msg and "columns" in msg


def test_field_over_the_csv_limit_is_reported_with_its_line():
    # on the old main: an uncaught _csv.Error "field larger than field limit (131072)"
    data = b"crank_angle_deg,torque_Nm\n0,1\n10,2\n20," + b"9" * 200_000 + b"\n"
    msg = _timed_error(data)
    assert "line 4" in msg


def test_field_over_the_csv_limit_in_quotes_is_reported():
    data = b'crank_angle_deg,torque_Nm\n0,1\n10,"' + b"x" * 9_000 + b'"\n20,3\n'
    msg = _timed_error(data)
    assert "line 3" in msg


def test_too_many_rows_are_refused_before_parsing():
    rows = b"0,1\n" * (measured.MAX_TRACE_LINES + 10)
    msg = _timed_error(b"crank_angle_deg,torque_Nm\n" + rows, 0.5)
    assert "lines" in msg


def test_a_large_valid_trace_loads_quickly():
    n = 300_000
    text = "crank_angle_deg,torque_Nm\n" + "".join(f"{i * 360 / n:.4f},{(i % 17) * 0.01:.2f}\n" for i in range(n))
    t0 = time.perf_counter()
    df = load_trace(text.encode())
    assert len(df) == n
    assert time.perf_counter() - t0 < 5.0


def test_over_5_mb_is_refused():
    msg = _timed_error(b"crank_angle_deg,torque_Nm\n" + b"#" * (6 * 2**20) + b"\n")
    assert "5 MB" in msg


@pytest.mark.parametrize("sep", ["\x0c", "\x0b", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029"])
def test_line_numbers_ignore_characters_str_splitlines_splits_on(sep):
    text = f"# a{sep}b\n# c{sep}d\ncrank_angle_deg,torque_Nm\n0,1\n10,x\n"
    msg = _timed_error(text.encode())
    assert msg.startswith("line 5:"), msg
