"""Parameter files outside the bounds (issue 18: N1, N7, N10, N12's byte-order mark and FIFO).

Every bad file is refused with one line naming the file, the line and the problem, before
the TOML parser sees it; every file within the bounds parses in little memory. The checks
are on behaviour and memory (tracemalloc), never on wall-clock time.
"""

from __future__ import annotations

import os
import threading
import tracemalloc

import pytest

from rvmodel import Parameters
from rvmodel.io import paramfile
from rvmodel.io.paramfile import ParameterFileError


def _refused(text, match, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ParameterFileError) as exc:
        paramfile.read(path)
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg, msg
    assert match in msg, msg
    return msg


def _peak_mb(fn) -> float:
    tracemalloc.start()
    try:
        fn()
    except ParameterFileError:
        pass
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


# --- N1: a deep dotted key --------------------------------------------------------------
def test_deep_dotted_key_is_refused_before_parsing(tmp_path, monkeypatch):
    """Seen failing on the old code: 16 kB took 260 MB in the parser and ended in "tables are not allowed"."""
    def no_parse(*a, **k):
        raise AssertionError("the TOML parser must not see a file outside the bounds")

    text = ".".join(["a"] * 2000) + " = 1\n"  # 4 kB: within the line limit, 2000 parts
    monkeypatch.setattr(paramfile.tomllib, "loads", no_parse)
    msg = _refused("speed_rpm = 240\n" + text, ":2: a dotted key of more than", tmp_path)
    assert len(msg) < 300


def test_deep_dotted_key_costs_little_memory():
    """The old parser took ~260 MB for this 16 kB file (quadratic in depth); now refused at once."""
    text = ".".join(["a"] * 8000) + " = 1\n"
    assert _peak_mb(lambda: paramfile.loads(text, source="bomb.toml")) < 5


@pytest.mark.parametrize("parts", [2, 3, 4])
def test_dotted_keys_within_the_bound_reach_the_parser(parts):
    key = ".".join(["speed_rpm"] * parts)
    with pytest.raises(ParameterFileError, match="tables are not allowed"):
        paramfile.loads(f"{key} = 1\n")


def test_quoted_dots_and_floats_are_not_key_parts():
    p = paramfile.loads('# a.b.c.d.e.f in a comment\nspeed_rpm = 240.5\nvariant = "II" # x.y.z.w.v\n')
    assert p.speed_rpm == 240.5 and p.variant == "II"
    with pytest.raises(ParameterFileError, match="unknown parameter"):
        paramfile.loads('"a.b.c.d.e.f" = 1\n')  # one quoted key: not deep


def test_deep_table_header_is_refused():
    with pytest.raises(ParameterFileError, match=r"<parameters>:2: a dotted key"):
        paramfile.loads("speed_rpm = 240\n[a.b.c.d.e.f]\nx = 1\n")


# --- N7: nesting and long integers ------------------------------------------------------
@pytest.mark.parametrize(
    "value",
    ["[" * 1000 + "]" * 1000, "{a=" * 1000 + "1" + "}" * 1000, "[" * 9 + "]" * 9, "[{a=" * 5 + "1" + "}]" * 5],
)
def test_deep_nesting_is_one_line(tmp_path, value):
    """Seen failing on the old code: RecursionError (a traceback in the CLI, no message in the page)."""
    _refused(f"speed_rpm = 240\nx = {value}\n", ":2: arrays or inline tables nested more than", tmp_path)


def test_nesting_within_the_bound_reaches_the_parser():
    with pytest.raises(ParameterFileError, match="arrays are not allowed"):
        paramfile.loads("speed_rpm = " + "[" * 8 + "]" * 8 + "\n")


@pytest.mark.parametrize("number", ["9" * 400, "1" + "_0" * 300, "0x" + "f" * 400, "1." + "0" * 400])
def test_long_numbers_are_one_line(tmp_path, number):
    """Seen failing on the old code for the 400-digit integer: OverflowError traceback."""
    _refused(f"\nspeed_rpm = {number}\n", ":2: a number of", tmp_path)


def test_numbers_within_the_bound_and_big_values_are_range_errors():
    with pytest.raises(ParameterFileError, match=r":1: speed_rpm = .* out of range"):
        paramfile.loads("speed_rpm = " + "9" * 40 + "\n")
    with pytest.raises(ParameterFileError, match=":1: speed_rpm"):
        paramfile.loads("speed_rpm = 1e999\n")  # inf


def test_digits_inside_strings_and_comments_are_text():
    with pytest.raises(ParameterFileError, match="variant"):
        paramfile.loads(f'variant = "{"9" * 400}"\n')
    assert paramfile.loads(f"# {'9' * 400}\nspeed_rpm = 1_2_0\n").speed_rpm == 120.0


# --- lines, size, statements --------------------------------------------------------------
def test_long_line_is_refused_with_its_number(tmp_path):
    _refused("speed_rpm = 240\n\n# " + "x" * 5000 + "\n", ":3: line of 5002 characters", tmp_path)


def test_size_is_bounded_for_text_and_bytes(tmp_path):
    big = "# x\n" * (paramfile.MAX_BYTES // 4 + 1)
    _refused(big, "larger than", tmp_path)
    with pytest.raises(ParameterFileError, match="larger than"):
        paramfile.loads(big)
    with pytest.raises(ParameterFileError, match="larger than"):
        paramfile.loads(big.encode())


def test_too_many_statements():
    text = "".join(f"k{i} = 1\n" for i in range(paramfile.MAX_STATEMENTS + 1))
    with pytest.raises(ParameterFileError, match=f":{paramfile.MAX_STATEMENTS + 1}: more than"):
        paramfile.loads(text)


def test_a_full_parameter_file_is_well_within_the_bounds(tmp_path):
    path = tmp_path / "all.toml"
    comments = {n: "fitted, 1-sigma 0.0123 (Laplace)" for n in Parameters().to_dict()}
    header = ["rvmodel calibrate --fit " + ",".join(Parameters().to_dict()) + " against Table 3"]
    text = paramfile.write(path, Parameters(), comments, header)
    assert len(text.encode()) * 8 < paramfile.MAX_BYTES
    assert max(map(len, text.splitlines())) * 2 < paramfile.MAX_LINE_CHARS
    assert paramfile.read(path) == Parameters()


_STATEMENTS = getattr(paramfile, "MAX_STATEMENTS", 1000)


def _fill(unit, head, tail):
    n = (min(paramfile.MAX_BYTES, 1 << 16) - 100 - len(head) - len(tail)) // len(unit)
    return head + unit * n + tail


WORST = {  # the costliest shapes a file within every bound can take
    "array of ints": _fill("1,\n", "x = [\n", "1]\n"),
    "array of strings": _fill('"",\n', "x = [\n", '""]\n'),
    "array of inline tables": _fill("{},\n", "x = [\n", "{}]\n"),
    "nested to the bound": _fill("[[[[[[[]]]]]]],\n", "x = [\n", "[]]\n"),
    "multi-line string": _fill("aaaaaaa\n", 'x = """', '"""\n'),
    "dotted keys": "".join(f"a{i}.b.c.d = 1\n" for i in range(_STATEMENTS)),
    "tables": "".join(f"[a{i}.b.c.d]\n" for i in range(_STATEMENTS)),
    "comments": _fill("#" * 63 + "\n", "", ""),
}


@pytest.mark.parametrize("name", list(WORST))
def test_worst_files_within_the_bounds_cost_little_memory(name):
    """Within the bounds the parser's memory stays far below 100 MB (measured ≤ 9 MB)."""
    text = WORST[name]
    assert len(text.encode()) <= paramfile.MAX_BYTES
    assert _peak_mb(lambda: paramfile.loads(text, source=name)) < 50


def test_parser_errors_are_caught_as_a_last_guard(monkeypatch):
    for exc in (RecursionError("deep"), MemoryError(), OverflowError("big")):
        def boom(*a, _e=exc, **k):
            raise _e

        monkeypatch.setattr(paramfile.tomllib, "loads", boom)
        with pytest.raises(ParameterFileError, match="not a valid parameter file"):
            paramfile.loads("speed_rpm = 1\n", source="f.toml")


# --- N10: messages quote a bounded part of the file ---------------------------------------
@pytest.mark.parametrize(
    "text",
    [
        "k" * 4000 + " = 1\n",
        'variant = "' + "x" * 4000 + '"\n',
        'speed_rpm = "' + "x" * 4000 + '"\n',
        '"' + "k" * 4000 + '" = 1\n',
        "[" + "t" * 4000 + "]\n",
    ],
)
def test_messages_do_not_repeat_the_input(text):
    """Seen failing on the old code: a 4 kB key gave a 4 kB message (1 MB for a 1 MB key)."""
    with pytest.raises(ParameterFileError) as exc:
        paramfile.loads(text, source="f.toml")
    msg = str(exc.value)
    assert len(msg) < 300 and "\n" not in msg and msg.startswith("f.toml:"), msg


def test_a_long_source_name_is_shortened():
    with pytest.raises(ParameterFileError) as exc:
        paramfile.loads("x = 1\n", source="n" * 5000 + ".toml")
    assert len(str(exc.value)) < 400


# --- N12: byte-order mark, FIFO, folders ---------------------------------------------------
def test_byte_order_mark_is_allowed(tmp_path):
    """Seen failing on the old code: "Invalid statement (at line 1, column 1)"."""
    path = tmp_path / "notepad.toml"
    path.write_bytes("\ufeffspeed_rpm = 120\r\nvariant = \"II\"\r\n".encode())
    p = paramfile.read(path)
    assert p.speed_rpm == 120.0 and p.variant == "II"
    assert paramfile.loads("\ufeffspeed_rpm = 130\n").speed_rpm == 130.0


def test_fifo_without_writer_does_not_block(tmp_path):
    """Seen failing on the old code: open() of a FIFO with no writer blocks for ever."""
    fifo = tmp_path / "p.toml"
    os.mkfifo(fifo)
    out = {}

    def target():
        try:
            paramfile.read(fifo)
        except ParameterFileError as exc:
            out["msg"] = str(exc)

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(20)
    if t.is_alive():  # unblock the reader so the test process can end
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        pytest.fail("reading a FIFO blocked")
    assert "not a regular file" in out["msg"] and str(fifo) in out["msg"]


def test_folder_is_refused(tmp_path):
    with pytest.raises(ParameterFileError, match="cannot read: a folder"):
        paramfile.read(tmp_path)
