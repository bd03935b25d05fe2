"""The fuzz corpus of malformed measured traces (tests/data/fuzz/), run in CI.

Each file of the corpus is listed in ``expected.csv`` with the line its message must name
and a part of the message (an empty line: the file loads). Large hostile files are made
here rather than kept in the repository. Every file must give a MeasuredDataError (never
another exception) and name the right line. Cost is checked without a clock: a hostile
file is refused before its rows are parsed (the CSV reader is not called), and a complexity
blow-up (a quadratic header check, a huge trace) shows as a CPU-time ratio of 4n to n input
above linear (conftest.assert_linear).
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from conftest import assert_linear

from rvmodel.io import measured
from rvmodel.io.measured import MeasuredDataError, load_trace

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
    with pytest.raises(MeasuredDataError) as info:
        load_trace(data)
    msg = str(info.value)
    assert f"line {row['line']}" in msg, msg
    assert row["message"] in msg, msg


def _error(data: bytes) -> str:
    with pytest.raises(MeasuredDataError) as info:
        load_trace(data)
    return str(info.value)


@pytest.fixture
def csv_rows(monkeypatch):
    """The number of lines the CSV reader is given while the test runs (a list of one count)."""
    count = [0]
    real = csv.reader

    def counting(lines, *args, **kwargs):
        lines = list(lines)
        count[0] += len(lines)
        return real(lines, *args, **kwargs)

    monkeypatch.setattr(measured.csv, "reader", counting)
    return count


def _wide(n_columns: int) -> bytes:
    header = "crank_angle_deg,torque_Nm," + ",".join(f"c{i}" for i in range(n_columns))
    return (header + "\n0,1" + ",0" * n_columns + "\n").encode()


def test_40000_column_header_is_refused_at_once(csv_rows):
    # on the old main: a quadratic duplicate check, 22.7 s on the event loop
    msg = _error(_wide(40_000))
    assert msg.startswith("line 1:")
    assert csv_rows[0] == 0  # refused by its length, before the reader splits it


def test_wide_headers_cost_linear_time():
    # 10 000 and 40 000 columns: a quadratic check costs 16x, a linear one 4x (4.1x measured)
    assert_linear(lambda data: pytest.raises(MeasuredDataError, load_trace, data), _wide, 10_000)


def test_many_columns_within_the_line_length_are_refused_by_count():
    header = "crank_angle_deg,torque_Nm," + ",".join(f"c{i}" for i in range(200))
    msg = _error((header + "\n").encode())
    assert "line 1" in msg and "columns" in msg


def test_field_over_the_csv_limit_is_reported_with_its_line():
    # on the old main: an uncaught _csv.Error "field larger than field limit (131072)"
    data = b"crank_angle_deg,torque_Nm\n0,1\n10,2\n20," + b"9" * 200_000 + b"\n"
    msg = _error(data)
    assert "line 4" in msg


def test_field_over_the_csv_limit_in_quotes_is_reported():
    data = b'crank_angle_deg,torque_Nm\n0,1\n10,"' + b"x" * 9_000 + b'"\n20,3\n'
    msg = _error(data)
    assert "line 3" in msg


def test_too_many_rows_are_refused_before_parsing(csv_rows):
    rows = b"0,1\n" * (measured.MAX_TRACE_LINES + 10)
    msg = _error(b"crank_angle_deg,torque_Nm\n" + rows)
    assert "lines" in msg
    assert csv_rows[0] == 0


def _trace(n: int) -> bytes:
    return ("crank_angle_deg,torque_Nm\n" + "".join(f"{i * 360 / n:.4f},{(i % 17) * 0.01:.2f}\n" for i in range(n))).encode()


@pytest.mark.slow
def test_a_large_valid_trace_loads_every_row():
    n = 300_000
    df = load_trace(_trace(n))
    assert len(df) == n
    assert df.crank_angle_deg.is_monotonic_increasing and df.torque_Nm.iloc[16] == pytest.approx(0.16)


def test_a_valid_trace_loads_in_linear_time():
    # 20 000 and 80 000 rows: 4.6x measured (the sort is n log n)
    assert_linear(load_trace, _trace, 20_000, repeat=2)


def test_over_5_mb_is_refused(csv_rows):
    msg = _error(b"crank_angle_deg,torque_Nm\n" + b"#" * (6 * 2**20) + b"\n")
    assert "5 MB" in msg
    assert csv_rows[0] == 0


@pytest.mark.parametrize("sep", ["\x0c", "\x0b", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029"])
def test_line_numbers_ignore_characters_str_splitlines_splits_on(sep):
    text = f"# a{sep}b\n# c{sep}d\ncrank_angle_deg,torque_Nm\n0,1\n10,x\n"
    msg = _error(text.encode())
    assert msg.startswith("line 5:"), msg
