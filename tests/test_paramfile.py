"""Parameter files (rvmodel.io.paramfile): round trip of every field, and every bad file -> one line."""

from __future__ import annotations

import pytest

from rvmodel import Parameters
from rvmodel.io import paramfile
from rvmodel.io.paramfile import ParameterFileError


def test_round_trip_of_every_field(tmp_path):
    p = Parameters().replace(variant="II", inlet_cutoff_deg=201.25, heat_transfer=False, max_revolutions=12,
                             slot_back_pressure_bar=0.5, leakage_model="nozzle")  # fmt: skip
    path = tmp_path / "p.toml"
    paramfile.write(path, p, comments={"inlet_cutoff_deg": "fitted"}, header=["two\nlines"])
    assert paramfile.read(path) == p
    text = path.read_text()
    assert "inlet_cutoff_deg = 201.25  # fitted" in text
    assert "# two\n# lines" in text  # a newline in a header cannot start a key line


def test_none_round_trips_and_partial_files_keep_the_base(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('slot_back_pressure_bar = "none"\nspeed_rpm = 120\n')
    base = Parameters(slot_back_pressure_bar=2.0, inlet_pressure_bar_g=2.0)
    p = paramfile.read(path, base)
    assert p.slot_back_pressure_bar is None and p.speed_rpm == 120.0 and p.inlet_pressure_bar_g == 2.0
    assert isinstance(p.speed_rpm, float)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("speed_rpm = 240\nno_such_field = 1\n", ":2: unknown parameter 'no_such_field'"),
        ("speed_rpm = 240\n\nmotor_a1 = 0.5\n", ":3: motor_a1 = 0.5 is out of range"),
        ('variant = "III"\n', ":1: variant = 'III' is not allowed"),
        ('speed_rpm = "fast"\n', ":1: speed_rpm = 'fast': must be a number"),
        ("speed_rpm = 240\nspeed_rpm 300\n", ":2: not a valid parameter file"),
        ("[parameters]\nspeed_rpm = 1\n", "parameters: tables are not allowed"),
        ("heat_transfer = 1\n", ":1: heat_transfer = 1 must be true or false"),
    ],
)
def test_bad_files_name_line_and_field(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParameterFileError) as exc:
        paramfile.read(path)
    msg = str(exc.value)
    assert expected in msg and str(path) in msg and "\n" not in msg


def test_unreadable_and_binary_files(tmp_path):
    with pytest.raises(ParameterFileError, match="cannot read"):
        paramfile.read(tmp_path / "missing.toml")
    b = tmp_path / "b.toml"
    b.write_bytes(b"\xff\xfe\x00speed")
    with pytest.raises(ParameterFileError, match="not UTF-8"):
        paramfile.read(b)
