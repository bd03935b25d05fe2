"""Tests of rvmodel.io.measured: the paper's tables and the measured-trace loader."""

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
MEASURED = ROOT / "measured"

try:
    from rvmodel.io import measured
except ImportError:  # the package __init__ may import modules still being written
    _spec = importlib.util.spec_from_file_location("rvmodel_measured", ROOT / "rvmodel" / "measured.py")
    measured = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(measured)

MeasuredDataError = measured.MeasuredDataError

# Table 3 of the paper, typed in from the paper text.
PAPER_TABLE3 = [
    (120, 2, 0.540, 0.731, -35.4),
    (120, 3, 0.873, 0.928, -6.3),
    (236, 2, 0.533, 0.506, 5.1),
    (240, 3, 0.718, 0.678, 5.6),
    (360, 2, 0.401, 0.490, -22.2),
    (360, 3, 0.543, 0.498, 8.3),
]

GOOD = "# inlet_bar_g: 3\n# a note: not metadata\ncrank_angle_deg,torque_Nm\n0,0.1\n90,0.5\n180,-0.2\n"


# --- the paper's tables -----------------------------------------------------------------


def test_table3_matches_paper():
    df = measured.load_table3()
    assert list(df.columns) == [
        "speed_rpm",
        "inlet_bar_g",
        "measured_peak_Nm",
        "paper_peak_Nm",
        "paper_error_pct",
    ]
    np.testing.assert_array_equal(df.to_numpy(), np.array(PAPER_TABLE3, dtype=float))


def test_table3_error_column_is_measured_minus_calculated_over_measured():
    df = measured.load_table3()
    err = 100 * (df.measured_peak_Nm - df.paper_peak_Nm) / df.measured_peak_Nm
    np.testing.assert_allclose(err, df.paper_error_pct, atol=0.05 + 1e-9)
    # the other convention (divide by the calculated value) does not reproduce the column
    other = 100 * (df.measured_peak_Nm - df.paper_peak_Nm) / df.paper_peak_Nm
    assert np.max(np.abs(other - df.paper_error_pct)) > 5


def test_table3_package_copy_is_identical():
    shipped = ROOT / "rvmodel" / "data" / "table3_peak_torque.csv"
    assert shipped.read_bytes() == (MEASURED / "table3_peak_torque.csv").read_bytes()


def test_tables_1_and_2_match_paper():
    t1 = pd.read_csv(MEASURED / "table1_friction.csv").set_index("coefficient")["value"]
    assert t1.to_dict() == {"xi": 0.3, "zeta": 5.0e-3}
    t2 = pd.read_csv(MEASURED / "table2_dimensions.csv").set_index("quantity")
    assert t2["value"].to_dict() == {
        "rotor radius": 29.0,
        "cylinder inner radius": 35.0,
        "chamber length": 25.0,
        "vane length": 16.0,
        "vane width": 4.0,
        "working volume": 12.0,
    }
    assert list(t2["unit"]) == ["mm"] * 5 + ["cm3"]


@pytest.mark.parametrize(
    "speed, pressure, expected",
    [
        (120, 2, (120, 2)),
        (240, 3, (240, 3)),
        (236, 3, (240, 3)),
        (180, 2, (236, 2)),  # 56/120 from 236 beats 60/120 from 120
        (1000, 10, (360, 3)),
        (130, 2.6, (120, 3)),
    ],
)
def test_nearest_table3_case(speed, pressure, expected):
    row = measured.nearest_table3_case(speed, pressure)
    assert (row["speed_rpm"], row["inlet_bar_g"]) == expected
    assert set(row) == {"speed_rpm", "inlet_bar_g", "measured_peak_Nm", "paper_peak_Nm", "paper_error_pct"}


def test_nearest_table3_case_rejects_nan():
    with pytest.raises(ValueError):
        measured.nearest_table3_case(float("nan"), 2)


# --- loading a good trace -----------------------------------------------------------------


def _check_good(df):
    assert list(df.columns) == ["crank_angle_deg", "torque_Nm"]
    np.testing.assert_array_equal(df.crank_angle_deg, [0, 90, 180])
    np.testing.assert_array_equal(df.torque_Nm, [0.1, 0.5, -0.2])
    assert df.attrs["metadata"] == {"inlet_bar_g": "3"}
    assert df.attrs["wrapped"] is False


def test_good_trace_from_path_str_and_bytes(tmp_path):
    path = tmp_path / "trace.csv"
    path.write_text(GOOD, encoding="utf-8")
    for source in (path, str(path), GOOD, GOOD.encode(), GOOD.replace("\n", "\r\n").encode()):
        _check_good(measured.load_trace(source))


def test_bom_spaces_extra_and_reordered_columns():
    text = "\ufefftorque_Nm , time_s, speed_rpm ,crank_angle_deg\n0.1, x, 240, 0\n\n0.2,y,241,5\n"
    df = measured.load_trace(text.encode("utf-8"))
    assert list(df.columns) == ["crank_angle_deg", "torque_Nm", "speed_rpm"]
    np.testing.assert_array_equal(df.to_numpy(), [[0, 0.1, 240], [5, 0.2, 241]])


def test_example_trace_loads():
    df = measured.load_trace(MEASURED / "example_trace.csv")
    assert list(df.columns) == ["crank_angle_deg", "torque_Nm", "speed_rpm"]
    assert len(df) == 72 and df.attrs["metadata"]["inlet_bar_g"] == "3"
    assert "SYNTHETIC" in (MEASURED / "example_trace.csv").read_text().splitlines()[0]


def test_angles_wrap_modulo_360_and_sort():
    text = "crank_angle_deg,torque_Nm\n370,1\n-10,2\n360,3\n720,4\n5,5\n1e-17,6\n-1e-17,7\n"
    df = measured.load_trace(text)
    np.testing.assert_allclose(df.crank_angle_deg, [0, 0, 0, 1e-17, 5, 10, 350])
    np.testing.assert_array_equal(df.torque_Nm, [3, 4, 7, 6, 5, 1, 2])  # stable for ties
    assert df.crank_angle_deg.between(0, 360, inclusive="left").all()
    assert df.attrs["wrapped"] is True


# --- malformed traces ---------------------------------------------------------------------

BAD = [
    ("", "line 1: file is empty"),
    ("  \n\n", "line 1: file is empty"),
    ("# only a comment\n\n", "line 2: no header row"),
    ("crank_angle_deg,torque\n0,1\n1,2\n", "line 1: header has no column 'torque_Nm'"),
    ("# c\ntorque_Nm,speed_rpm\n0,1\n1,2\n", "line 2: header has no column 'crank_angle_deg'"),
    (
        "crank_angle_deg;torque_Nm\n0;1\n1;2\n",
        "line 1: header has no column 'crank_angle_deg' (fields must be separated by commas)",
    ),
    ("crank_angle_deg,torque_Nm,torque_Nm\n0,1,1\n1,2,2\n", "line 1: header repeats column 'torque_Nm'"),
    ("crank_angle_deg,torque_Nm\n0,1\n1\n", "line 3: expected 2 fields as in the header, found 1"),
    ("crank_angle_deg,torque_Nm\n0,1\n1,2,3\n", "line 3: expected 2 fields as in the header, found 3"),
    ("# a\n# b\ncrank_angle_deg,torque_Nm\n0,1\n1,2\n\n2,abc\n", "line 7: torque_Nm 'abc' is not a number"),
    ("crank_angle_deg,torque_Nm\n0,1\n,2\n", "line 3: crank_angle_deg '' is not a number"),
    ("crank_angle_deg,torque_Nm\n0,1\n1,2 # note\n", "line 3: torque_Nm '2 # note' is not a number"),
    ("crank_angle_deg,torque_Nm\n0,nan\n1,2\n", "line 2: torque_Nm 'nan' is not finite"),
    ("crank_angle_deg,torque_Nm\n0,1\ninf,2\n", "line 3: crank_angle_deg 'inf' is not finite"),
    (
        "crank_angle_deg,torque_Nm,speed_rpm\n0,1,240\n1,2,-Infinity\n",
        "line 3: speed_rpm '-Infinity' is not finite",
    ),
    ("crank_angle_deg,torque_Nm\n", "line 1: 0 data row(s) after the header on line 1"),
    (
        "crank_angle_deg,torque_Nm\n0,1\n# end\n",
        "line 3: 1 data row(s) after the header on line 1; at least 2",
    ),
]


@pytest.mark.parametrize("text, message", BAD)
def test_malformed_trace_raises_with_line_number(text, message, tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    for source in (text.encode(), path):
        with pytest.raises(MeasuredDataError) as info:
            measured.load_trace(source)
        assert message in str(info.value)
    assert issubclass(MeasuredDataError, ValueError)


def test_non_utf8_bytes_name_the_line():
    data = b"# ok\ncrank_angle_deg,torque_Nm\n0,1\n" + "1,2 # \xb0C\n".encode("latin-1")
    with pytest.raises(MeasuredDataError, match=r"^line 4: not UTF-8 text"):
        measured.load_trace(data)


def test_too_large(tmp_path):
    data = b"crank_angle_deg,torque_Nm\n" + b"1,1\n" * (measured.MAX_TRACE_BYTES // 4)
    assert len(data) > 5 * 2**20
    path = tmp_path / "big.csv"
    path.write_bytes(data)
    for source in (data, path):
        with pytest.raises(MeasuredDataError, match="larger than the 5 MB limit"):
            measured.load_trace(source)


def test_missing_file_and_bad_type(tmp_path):
    with pytest.raises(MeasuredDataError, match="cannot read"):
        measured.load_trace(tmp_path / "nope.csv")
    with pytest.raises(TypeError):
        measured.load_trace(42)
