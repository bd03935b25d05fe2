"""Draw the package's layers as docs/layers.svg, from the code's own imports.

    python scripts/layers.py            # writes docs/layers.svg
    python scripts/layers.py --check    # exit 1 if docs/layers.svg is not what the code gives

The layers and the import graph are those of tests/test_layers.py (one definition: that test
fails when the code breaks them, this script draws them). Each band is a layer, top to
bottom as the imports go; each box a module; the arrows between bands
carry the number of imports from one layer to the next ones below.
"""

from __future__ import annotations

import argparse
import html
import importlib.util
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "layers.svg"

#: What each layer is for, as the picture says it.
ROLE = {
    "base": "numba set-up, cancel flags, safe writes, Table 3",
    "physics": "one physical sub-model a module",
    "numerics": "state layout, right-hand side, step loops",
    "records": "Parameters, Run, Result",
    "solver": "periodic steady state",
    "files": "parameter files",
    "studies": "validation, calibration, sweeps, paper",
    "commands": "rvmodel CLI, benchmark, public names",
}


def _layers_module():
    spec = importlib.util.spec_from_file_location("test_layers", ROOT / "tests" / "test_layers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def svg() -> str:
    """The picture as SVG text (deterministic: the same code gives the same bytes)."""
    lay = _layers_module()
    modules = {n: p for n, p in lay._modules().items() if not n.endswith("__init__") or n == "__init__"}
    graph = lay._graph()
    bands: dict[int, list[str]] = {}
    for name in sorted(modules):
        bands.setdefault(lay._layer(name), []).append(name)
    flows = Counter()
    for name, deps in graph.items():
        if name not in modules:
            continue
        for d in deps:
            if d in modules and lay._layer(d) != lay._layer(name):
                flows[(lay._layer(name), lay._layer(d))] += 1
    width, band_h, gap, left = 1000, 58, 26, 230
    order = sorted(bands, reverse=True)  # top layer first
    y_of = {rank: 20 + i * (band_h + gap) for i, rank in enumerate(order)}
    height = 20 + len(order) * (band_h + gap) + 10
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">',
           '<defs><marker id="a" markerWidth="8" markerHeight="8" refX="8" refY="4" orient="auto">'
           '<path d="M0,0 L8,4 L0,8 z" fill="#555"/></marker></defs>']  # fmt: skip
    for rank in order:
        y = y_of[rank]
        name = lay.LAYERS[rank][0]
        out.append(f'<rect x="10" y="{y}" width="{width - 20}" height="{band_h}" rx="6" fill="#eef3f8" stroke="#9ab"/>')
        out.append(f'<text x="20" y="{y + 22}" font-weight="bold">{html.escape(name)}</text>')
        out.append(f'<text x="20" y="{y + 40}" fill="#456" font-size="10">{html.escape(ROLE.get(name, ""))}</text>')
        mods = bands[rank]
        box_w = (width - left - 20) / max(len(mods), 1)
        for i, m in enumerate(mods):
            x = left + i * box_w
            short = m.replace(".", "/") if m.startswith("io.") else m.split(".")[-1]
            out.append(f'<rect x="{x + 2:.1f}" y="{y + 8}" width="{box_w - 4:.1f}" height="{band_h - 16}" rx="3" '
                       f'fill="#fff" stroke="#bcd"/>')  # fmt: skip
            font = 11 if box_w > 90 else 9
            out.append(f'<text x="{x + box_w / 2:.1f}" y="{y + 33}" text-anchor="middle" font-size="{font}">'
                       f'{html.escape(short)}</text>')  # fmt: skip
    for rank in order[:-1]:
        below = sum(n for (a, b), n in flows.items() if a >= rank and b < rank)
        if below:
            y0 = y_of[rank] + band_h
            x = 100
            out.append(f'<line x1="{x}" y1="{y0 + 2}" x2="{x}" y2="{y0 + gap - 4}" stroke="#555" '
                       'marker-end="url(#a)"/>')  # fmt: skip
            out.append(f'<text x="{x + 8}" y="{y0 + gap / 2 + 4}" font-size="10" fill="#555">'
                       f'{below} imports cross down</text>')  # fmt: skip
    up = sum(n for (a, b), n in flows.items() if b > a)
    out.append(f'<text x="{width - 20}" y="{height - 4}" text-anchor="end" font-size="10" fill="#555">'
               f'imports that run up: {up}</text>')  # fmt: skip
    out.append("</svg>")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/layers.svg is out of date")
    args = ap.parse_args(argv)
    text = svg()
    if args.check:
        same = OUT.exists() and OUT.read_text(encoding="utf-8") == text
        print("docs/layers.svg is up to date" if same else "docs/layers.svg is out of date: run scripts/layers.py")
        return 0 if same else 1
    sys.path.insert(0, str(ROOT))
    from rvmodel.io.safe_write import write_atomic

    write_atomic(OUT, text)
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
