"""User text is data, never markup: escaping for the page and neutralising for CSV files.

Text from an uploaded file, its name, or a parameter may contain HTML (``<iframe srcdoc=…>``,
``<details ontoggle=…>``), Markdown, or a spreadsheet formula (``=HYPERLINK(…)``).
:func:`plain` makes it safe for the Markdown/HTML panes of the page (and the notifications,
which render HTML); :func:`header_text` for the ``# name = value`` header lines of the
exported CSVs.
"""

from __future__ import annotations

import html
import re

#: Characters Markdown would interpret; each is shown literally after a backslash.
_MARKDOWN = re.compile(r"([\\`*_{}\[\]()#+\-!|~])")
#: First characters that make a spreadsheet cell a formula (OWASP "CSV injection").
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def plain(text) -> str:
    """``text`` for a Markdown or HTML pane: shown literally, never parsed as markup."""
    one_line = " ".join(str(text).splitlines())
    return html.escape(_MARKDOWN.sub(r"\\\1", one_line), quote=True)


def plain_html(text) -> str:
    """``text`` for an HTML pane or an HTML notification (no Markdown involved)."""
    return html.escape(" ".join(str(text).splitlines()), quote=True)


def header_line(name: str, value) -> str:
    """A ``# name = value`` header line of an exported CSV, with :func:`header_text` applied."""
    return header_text(f"# {name} = {value}")


def header_text(line) -> str:
    """A header line for an exported CSV: one line, and no cell a spreadsheet would execute.

    Line breaks of every kind (``str.splitlines``: \\n, \\r, form feed, U+2028, …) become
    spaces; double quotes become single ones (a quote could open a quoted cell); and each
    comma-separated piece that would start a cell with ``= + - @`` (after spaces) gets a
    leading apostrophe, which spreadsheets show instead of evaluating the formula. The
    line itself starts with ``#``.
    """
    text = " ".join(str(line).splitlines()).replace('"', "'")
    pieces = text.split(",")
    return ",".join(
        "'" + piece if i > 0 and piece.lstrip(" ").startswith(FORMULA_START) else piece
        for i, piece in enumerate(pieces)
    )
