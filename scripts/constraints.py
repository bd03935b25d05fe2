"""Write constraints.txt: the exact versions of rvmodel's run-time dependencies (from pyproject).

Usage (in the set-up virtual environment, after `pip install -e .`)::

    python scripts/constraints.py            # writes constraints.txt at the repository root
    python scripts/constraints.py --check    # exit 1 if constraints.txt is out of date

It starts from ``[project] dependencies`` of pyproject.toml and follows every requirement of
the installed distributions (markers evaluated for this interpreter; extras not followed),
pinning each to its installed version. The Docker image installs with ``-c constraints.txt``
so that an image built later gets the same versions as the tested environment.
"""

from __future__ import annotations

import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "constraints.txt"
_NAME = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)")


def _canon(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _marker_ok(req: str) -> bool:
    if ";" not in req:
        return True
    marker = req.split(";", 1)[1]
    if "extra" in marker:
        return False
    try:
        from packaging.markers import Marker
    except ImportError:  # packaging comes with pip's environment in practice
        return True
    return Marker(marker).evaluate()


def closure() -> dict[str, str]:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    todo = [_NAME.match(d).group(1) for d in deps]
    pins: dict[str, str] = {}
    while todo:
        name = _canon(todo.pop())
        if name in pins:
            continue
        dist = metadata.distribution(name)
        pins[name] = dist.version
        for req in dist.requires or []:
            if _marker_ok(req):
                todo.append(_NAME.match(req).group(1))
    return dict(sorted(pins.items()))


def text() -> str:
    head = [
        "# Exact versions of rvmodel's run-time dependencies, generated from pyproject.toml by",
        f"# scripts/constraints.py on Python {sys.version_info.major}.{sys.version_info.minor}; "
        "used by the Dockerfile.",
    ]
    return "\n".join(head + [f"{k}=={v}" for k, v in closure().items()]) + "\n"


if __name__ == "__main__":
    new = text()
    if "--check" in sys.argv:
        old = OUT.read_text() if OUT.exists() else ""
        strip = lambda t: [line for line in t.splitlines() if not line.startswith("#")]  # noqa: E731
        sys.exit(0 if strip(old) == strip(new) else 1)
    from rvmodel.result import write_atomic  # the project's one safe-write path

    write_atomic(OUT, new)
    print(f"wrote {OUT} ({new.count('==')} packages)")
