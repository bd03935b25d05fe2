"""Writing output files: regular files atomically, special files directly, never replaced.

Uses only files under tmp_path (a FIFO, device nodes made with mknod when run as root, a
symlink), never the machine's own /dev/null or /dev/full.
"""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from rvmodel.cli import main
from rvmodel.io.safe_write import write_atomic, write_files_atomic

ROOT = Path(__file__).resolve().parents[1]
root_only = pytest.mark.skipif(os.geteuid() != 0, reason="mknod of a device node needs root")


def _mknod(path: Path, minor: int) -> Path:
    os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, minor))  # 1,3: null; 1,7: full
    return path


def test_fifo_is_written_not_replaced(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    write_atomic(fifo, "a,b\n1,2\n")
    reader.join(10)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert got == ["a,b\n1,2\n"]


@root_only
def test_cli_csv_to_a_null_device_keeps_the_device(tmp_path):
    # on the old main `rvmodel simulate --csv /dev/null` turned /dev/null into a regular file
    null = _mknod(tmp_path / "null", 3)
    assert main(["simulate", "--csv", str(null)]) == 0
    assert stat.S_ISCHR(os.stat(null).st_mode)
    assert list(tmp_path.iterdir()) == [null]  # no temporary file left beside it


@root_only
def test_disk_full_names_the_file_and_the_cause(tmp_path, capsys):
    # on the old main: "cannot write None" (or, for a device, the device replaced)
    full = _mknod(tmp_path / "full", 7)
    assert main(["simulate", "--csv", str(full)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert str(full) in err and "No space left on device" in err
    assert stat.S_ISCHR(os.stat(full).st_mode)


def test_disk_full_on_a_regular_file_names_it(tmp_path, monkeypatch):
    import errno

    import rvmodel.result as result

    target = tmp_path / "out.csv"
    target.write_text("old\n")

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(result.os, "fsync", full)
    with pytest.raises(OSError) as info:
        write_atomic(target, "new\n")
    assert info.value.filename == str(target) and info.value.errno == errno.ENOSPC
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_symlink_is_followed_and_stays_a_link(tmp_path):
    real = tmp_path / "data" / "real.csv"
    real.parent.mkdir()
    real.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    write_atomic(link, "new\n")
    assert link.is_symlink() and real.read_text() == "new\n"


def test_mode_of_an_existing_file_is_kept(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old\n")
    target.chmod(0o640)
    write_atomic(target, "new\n")
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640 and target.read_text() == "new\n"


def test_new_file_gets_the_umask_mode(tmp_path):
    old = os.umask(0o027)
    try:
        write_atomic(tmp_path / "new.csv", "x\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "new.csv").st_mode) == 0o640


def test_threads_writing_one_path_never_collide(tmp_path):
    # on the old main: one temporary name per process, 462 of 800 writes failed
    target = tmp_path / "out.csv"
    errors = []

    def worker(k):
        for i in range(100):
            try:
                write_atomic(target, f"{k},{i}\n" * 50)
            except OSError as exc:
                errors.append(exc)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    lines = set(target.read_text().splitlines())
    assert len(lines) == 1  # one whole write, not a mixture
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_empty_path_is_an_error(tmp_path):
    with pytest.raises(OSError):
        write_files_atomic([("", "x")])


def test_cli_empty_csv_path_exits_2(capsys):
    # on the old main `--csv ''` exited 0 and wrote nothing
    assert main(["simulate", "--csv", ""]) == 2
    assert "empty file name" in capsys.readouterr().err


def test_cli_dash_writes_standard_output(capsys):
    assert main(["simulate", "--csv", "-"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# rvmodel result") and "crank_angle_deg" in out
    assert "rvmodel simulate:" not in out  # the summary does not mix into the CSV


def test_a_failed_write_leaves_every_file_untouched(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "missing" / "b.csv"
    a.write_text("old\n")
    with pytest.raises(OSError):
        write_files_atomic([(a, "new\n"), (b, "new\n")])
    assert a.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["a.csv"]


def test_ctrl_c_exits_130_with_one_line():
    # on the old main: a 21-line traceback. The child says on stdout when the command has
    # begun its (minutes long) run; only then is Ctrl-C sent, so that a slow start (a busy
    # machine, the first import) does not decide the test.
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    code = (
        "import signal, sys\n"
        "import rvmodel.solver\n"
        "from rvmodel.cli import main\n"
        # a shell without job control starts background jobs with SIGINT ignored, and Python
        # keeps it so: restore the default handler, or the test depends on how it was started
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "real = rvmodel.solver.simulate\n"
        "def announced(*args, **kwargs):\n"
        "    print('ready', flush=True)\n"
        "    return real(*args, **kwargs)\n"
        "rvmodel.solver.simulate = announced\n"
        "sys.exit(main(['simulate', '--set=slot_clearance_mm=0.2', '--set=rotor_inertia_kgm2=1e-9',"
        " '--set=cylinder_inertia_kgm2=1e-9', '--speed-rpm=60', '--inlet-bar-g=8']))\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)  # fmt: skip
    try:
        assert proc.stdout.readline() == "ready\n", proc.stderr.read() if proc.poll() is not None else ""
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=600)  # a hang guard: stopped, the run ends within a step
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert err.strip().count("\n") == 0 and "interrupted" in err, err
