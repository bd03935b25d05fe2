"""Links from the dashboard's help texts into the documentation the app serves itself.

rvmodel's texts (a parameter's provenance, for example) cite the documentation by its source
file and section, ``docs/model.md §5``. In a help tooltip such a name would be shown as text
(or, worse, turned into a link to a web site by the Markdown renderer). :func:`link_docs`
turns each citation into a Markdown link to the built page the server itself serves from
``app/static/docs/`` (``bash scripts/docs.sh`` builds it there; the container image has it),
so a help link opens offline, on the same server.
"""

from __future__ import annotations

import re

#: Where `panel serve app` serves app/static/docs (Bokeh serves an app directory's static/ folder).
DOCS_URL = "/app/static/docs/"

_CITATION = re.compile(r"\bdocs/([a-z0-9][a-z0-9_-]*)\.md(?:\s*(§\s*(\d+)))?")


def docs_url(page: str, section: int | None = None) -> str:
    """URL of a documentation page (``"model"``) and, optionally, its numbered section."""
    anchor = f"#{page}-s{section}" if section is not None else ""
    return f"{DOCS_URL}{page}.html{anchor}"


def link_docs(text: str) -> str:
    """``text`` with every ``docs/<page>.md [§N]`` turned into a Markdown link to the served page."""

    def link(m: re.Match) -> str:
        page, sect = m.group(1), m.group(3)
        label = f"{page} §{sect}" if sect else page
        return f"[docs: {label}]({docs_url(page, int(sect) if sect else None)})"

    return _CITATION.sub(link, text)
