"""The first round's safe-write checks over every format rvmodel writes (issue 18, item 4).

CSV, JSON, Parquet, TOML, HTML and PNG all go through rvmodel.io.safe_write.write_files_atomic:
a FIFO is written, not replaced; a symlink is followed and stays a link; an existing
file keeps its mode, a new one gets the umask's; a full disk names the file and leaves the
old one (and no temporary file); a device node stays a device. Only files under tmp_path.
"""

from __future__ import annotations

import errno
import json
import os
import stat
import threading

import pandas as pd
import pytest

from rvmodel import Parameters, cli
from rvmodel.io import paramfile
from rvmodel.io.safe_write import write_atomic
from rvmodel.studies import paper, sweeps

root_only = pytest.mark.skipif(os.geteuid() != 0, reason="mknod of a device node needs root")
PNG = b"\x89PNG\r\n\x1a\n" + b"\x00" * 64  # what page.screenshot() gives, as far as writing goes


def _table():
    df = pd.DataFrame({"point": [0], "speed_rpm": [240.0], "status": ["ok"], "error": [""]})
    df.attrs.update(base={"variant": "I"}, varying=["speed_rpm"], cancelled=False)
    return df


def _csv(path):
    sweeps.write_table(_table(), path)


def _parquet(path):
    pytest.importorskip("pyarrow")
    sweeps.write_table(_table(), path)


def _json(path):
    cli._write_all([(str(path), cli._json_text({"a": 1}))])


def _toml(path):
    paramfile.write(path, Parameters())


def _html(path):
    paper.write_folder(path.parent, [(path.name, "<!DOCTYPE html>\n<html></html>\n")])


def _png(path):
    write_atomic(path, PNG)


WRITERS = {"csv": _csv, "json": _json, "parquet": _parquet, "toml": _toml, "html": _html, "png": _png}


@pytest.fixture(params=list(WRITERS))
def fmt(request):
    return request.param


def _write(fmt, path):
    WRITERS[fmt](path)


def test_fifo_is_written_not_replaced(tmp_path, fmt):
    fifo = tmp_path / f"out.{fmt}"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    _write(fmt, fifo)
    reader.join(10)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and got and got[0]


def test_symlink_is_followed_and_stays_a_link(tmp_path, fmt):
    real = tmp_path / "data" / f"real.{fmt}"
    real.parent.mkdir()
    real.write_bytes(b"old")
    link = tmp_path / f"link.{fmt}"
    link.symlink_to(real)
    _write(fmt, link)
    assert link.is_symlink() and real.read_bytes() != b"old"


def test_mode_of_an_existing_file_is_kept(tmp_path, fmt):
    target = tmp_path / f"out.{fmt}"
    target.write_bytes(b"old")
    target.chmod(0o640)
    _write(fmt, target)
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640 and target.read_bytes() != b"old"


def test_new_file_gets_the_umask_mode(tmp_path, fmt):
    old = os.umask(0o027)
    try:
        _write(fmt, tmp_path / f"new.{fmt}")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / f"new.{fmt}").st_mode) == 0o640


def test_disk_full_names_the_file_and_keeps_the_old_one(tmp_path, fmt, monkeypatch):
    import rvmodel.result as result

    target = tmp_path / f"out.{fmt}"
    target.write_bytes(b"old")

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(result.os, "fsync", full)
    with pytest.raises((OSError, cli.CliError)) as info:
        _write(fmt, target)
    assert str(target) in str(info.value) or getattr(info.value, "filename", None) == str(target)
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == [target.name]


@root_only
def test_a_null_device_stays_a_device(tmp_path, fmt):
    null = tmp_path / f"null.{fmt}"
    os.mknod(null, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    _write(fmt, null)
    assert stat.S_ISCHR(os.stat(null).st_mode) and [p.name for p in tmp_path.iterdir()] == [null.name]


def test_bytes_to_standard_output(capsysbinary):
    write_atomic("-", PNG)
    assert capsysbinary.readouterr().out == PNG


def test_paper_folder_refuses_a_file_and_odd_names(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(NotADirectoryError):
        paper.write_folder(f, [("index.html", "x")])
    for name in (os.path.join("..", "x.html"), "", "a/b.csv", ".."):  # a parent-folder name is refused
        with pytest.raises(ValueError, match="not a plain file name"):
            paper.write_folder(tmp_path / "p", [(name, "x")])
    assert not (tmp_path / "p").exists()


def test_json_of_the_cli_goes_through_the_same_path(tmp_path):
    target = tmp_path / "o.json"
    _json(target)
    assert json.loads(target.read_text()) == {"a": 1}
