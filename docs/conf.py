"""Sphinx configuration: MyST Markdown pages, the PyData theme, math rendered offline."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:0] = [str(HERE / "_ext"), str(ROOT)]

import rvmodel  # noqa: E402  (the API reference and the generated pages import it)

project = "rvmodel"
author = "the rvmodel authors"
copyright = "the rvmodel authors, MIT licence"
release = version = getattr(rvmodel, "__version__", "0.1.0")

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "generated",  # docs/_ext/generated.py: parameter table, CLI reference, validation and benchmark pages
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_generated", "data", "README.md", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]

# API reference from the numpydoc docstrings
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {}
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
napoleon_use_ivar = True  # "Attributes" sections as fields: no second entry beside a documented field

# Math offline: MathJax 3 from the pinned sphinx-mathjax-offline wheel, copied into _static
# (only the CHTML component and its fonts); no page loads anything from another host.
mathjax_path = "mathjax/tex-chtml.js"


def _copy_mathjax(app, exc):
    if exc is not None or app.builder.format != "html":
        return
    import importlib.util

    spec = importlib.util.find_spec("sphinx-mathjax-offline")
    src = Path(spec.origin).parent / "static" / "mathjax"
    dst = Path(app.outdir) / "_static" / "mathjax"
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src / "tex-chtml.js", dst / "tex-chtml.js")
    fonts = Path("output") / "chtml" / "fonts" / "woff-v2"
    shutil.copytree(src / fonts, dst / fonts, dirs_exist_ok=True)


def setup(app):
    app.connect("build-finished", _copy_mathjax)


html_theme = "pydata_sphinx_theme"
html_title = "rvmodel"
html_static_path = []
html_sidebars = {"**": []}  # one level of pages: no empty "Section Navigation" column
html_last_updated_fmt = None
html_show_sourcelink = False
html_copy_source = False
html_theme_options = {
    "navbar_end": ["theme-switcher", "navbar-icon-links"],
    "icon_links": [],
    "show_toc_level": 2,
    "navigation_with_keys": False,
    "footer_start": ["copyright"],
    "footer_end": [],
    "secondary_sidebar_items": ["page-toc"],
}
html_context = {"default_mode": "light"}
