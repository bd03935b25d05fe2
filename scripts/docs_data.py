"""Record the output of rvmodel's own commands for the documentation pages.

Usage (in the set-up virtual environment)::

    python scripts/docs_data.py validation    # rvmodel validate / calibrate, both chamber lengths (≈ 1-3 min)
    python scripts/docs_data.py bench         # python -m rvmodel.bench, with the machine and date (≈ 5-10 min)
    python scripts/docs_data.py all

Each command's standard output (and its ``--json`` report) is written unchanged to
``docs/data/``, with a small ``*.meta.json`` beside it: the command line, the date, the
machine, the commit. The pages ``docs/validation.md`` and ``docs/benchmark.md`` are built
from these files by ``docs/_ext/generated.py``; nothing in them is typed by hand.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from rvmodel.io.safe_write import write_atomic  # the one safe-write path (symlinks, FIFOs, modes kept)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data"

#: The inertias of the l = 25 mm reading (mass estimates scaled with the chamber length).
L25 = ["--set", "chamber_length_mm=25", "--set", "rotor_inertia_kgm2=2.3e-4", "--set", "cylinder_inertia_kgm2=2.4e-3"]


def machine() -> dict:
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f"{kb / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    load = " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else ""
    return dict(
        cpu=cpu, cores=os.cpu_count(), memory=mem, system=f"{platform.system()} {platform.release()}",
        python=platform.python_version(), load_average_before=load,
    )  # fmt: skip


def commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return ""


def record(name: str, argv: list[str], json_out: bool = True) -> None:
    """Run ``argv``, write its stdout to ``docs/data/NAME.txt`` (and its --json to NAME.json)."""
    DATA.mkdir(parents=True, exist_ok=True)
    shown = " ".join(argv).replace(f"{sys.executable} -m rvmodel.bench", "python -m rvmodel.bench")
    shown = shown.replace(f"{sys.executable} -m rvmodel", "rvmodel")
    shown = re.sub(re.escape(tempfile.gettempdir()) + r"/[^/ ]+/", "", shown)  # --out fit25.toml, not its temp folder
    meta = dict(command=shown, date=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
                machine=machine(), commit=commit())  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        cmd = list(argv)
        if json_out:
            cmd += ["--json", str(Path(tmp) / "out.json")]
        print("$", " ".join(argv), file=sys.stderr, flush=True)
        t0 = _dt.datetime.now()
        run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if run.returncode != 0:
            sys.exit(f"docs_data: {' '.join(argv)} failed ({run.returncode}):\n{run.stderr}")
        meta["wall_s"] = round((_dt.datetime.now() - t0).total_seconds(), 1)
        write_atomic(DATA / f"{name}.txt", run.stdout)
        if json_out:
            write_atomic(DATA / f"{name}.json", (Path(tmp) / "out.json").read_text())
    write_atomic(DATA / f"{name}.meta.json", json.dumps(meta, indent=2) + "\n")


def validation() -> None:
    rv = [sys.executable, "-m", "rvmodel"]
    record("validate", rv + ["validate", "--loo"])
    record("calibrate", rv + ["calibrate"])
    with tempfile.TemporaryDirectory() as tmp:
        fit25 = str(Path(tmp) / "fit25.toml")
        record("calibrate_l25", rv + ["calibrate", *L25, "--out", fit25])
        record("validate_l25", rv + ["validate", "--params", fit25])


def bench() -> None:
    record("bench", [sys.executable, "-m", "rvmodel.bench", "--repeats", "10", "--no-empty-cache"], json_out=False)


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "all"
    if what not in ("validation", "bench", "all"):
        sys.exit(__doc__)
    if what in ("validation", "all"):
        validation()
    if what in ("bench", "all"):
        bench()
