"""Check that built HTML pages load nothing from the internet (exit 1 if one does).

Usage::

    python scripts/check_offline.py docs/_build/html               # static scan of every page and stylesheet
    python scripts/check_offline.py docs/_build/html --browser     # also open pages in headless chromium

The static scan reads every ``.html`` file for resources a browser fetches by itself
(``<script src>``, ``<link href>`` of a stylesheet, icon or preload, ``<img>``, ``<source>``,
``<iframe>``, ``<video>``, ``<audio>``, ``<object data>``, ``srcset``, inline ``style``/``<style>``
``url(...)`` and ``@import``) and every ``.css`` file for ``url(...)`` and ``@import``: any of
them that names another host (``http:``, ``https:``, ``//host``) is reported. Links a reader
clicks (``<a href>``, e.g. the paper's DOI) are allowed. ``--browser`` then loads the pages
named by ``--pages`` (default: every page at the top level) from ``file://`` in Debian's
chromium (Playwright) and fails on any request that is not a ``file:`` or ``data:`` address (and on a
``file:`` the build lacks),
which also catches what scripts load at run time (MathJax's fonts and extensions).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

REMOTE = re.compile(r"^\s*(?:[a-z][a-z0-9+.-]*:)?//", re.I)
CSS_URL = re.compile(r"""url\(\s*['"]?([^'")\s]+)|@import\s+['"]([^'"]+)""", re.I)
LOADING_RELS = {"stylesheet", "icon", "shortcut", "preload", "prefetch", "modulepreload", "manifest",
                "apple-touch-icon", "preconnect", "dns-prefetch"}  # fmt: skip


def _remote(url: str) -> bool:
    u = url.strip()
    return bool(REMOTE.match(u)) and not u.lower().startswith(("file:", "data:"))


class _Loads(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.found: list[tuple[str, str]] = []
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        a = {k: (v or "") for k, v in attrs}
        urls = []
        if tag in ("script", "img", "iframe", "source", "video", "audio", "embed", "track", "input"):
            urls.append(a.get("src", ""))
        if tag == "video":
            urls.append(a.get("poster", ""))
        if tag == "object":
            urls.append(a.get("data", ""))
        if tag == "link" and set(a.get("rel", "").lower().split()) & LOADING_RELS:
            urls.append(a.get("href", ""))
        for part in a.get("srcset", "").split(","):
            urls.append(part.strip().split(" ")[0])
        urls += [m[0] or m[1] for m in CSS_URL.findall(a.get("style", ""))]
        self.found += [(tag, u) for u in urls if u and _remote(u)]
        self._in_style = tag == "style"

    def handle_endtag(self, tag):
        if tag == "style":
            self._in_style = False

    def handle_data(self, data):
        if self._in_style:
            self.found += [("style", m[0] or m[1]) for m in CSS_URL.findall(data) if _remote(m[0] or m[1])]


def scan(root: Path) -> list[str]:
    problems = []
    for path in sorted(root.rglob("*")):
        if path.suffix == ".html":
            parser = _Loads()
            parser.feed(path.read_text(errors="replace"))
            problems += [f"{path.relative_to(root)}: <{tag}> loads {url}" for tag, url in parser.found]
        elif path.suffix == ".css":
            for m in CSS_URL.findall(path.read_text(errors="replace")):
                url = m[0] or m[1]
                if _remote(url):
                    problems.append(f"{path.relative_to(root)}: loads {url}")
    return problems


def browse(root: Path, pages: list[str]) -> list[str]:
    from playwright.sync_api import sync_playwright

    chromium = os.environ.get("RVMODEL_CHROMIUM", "/usr/bin/chromium")
    problems = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=["--headless", "--no-sandbox", "--disable-gpu"])
        page = browser.new_page()
        seen: list[str] = []

        def route(r):
            url = r.request.url
            if url.startswith(("file:", "data:", "blob:")):
                r.continue_()
            else:
                seen.append(url)
                r.abort()

        page.route("**/*", route)
        missing: list[str] = []
        page.on("requestfailed", lambda r: missing.append(r.url) if r.url.startswith("file:") else None)
        for name in pages:
            seen.clear()
            missing.clear()
            page.goto((root / name).resolve().as_uri())
            page.wait_for_load_state("load")
            page.wait_for_timeout(1500)  # MathJax typesets after load and fetches its fonts then
            problems += [f"{name}: the page requested {u}" for u in seen]
            problems += [f"{name}: a file the page needs is missing: {u}" for u in missing]
        browser.close()
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--browser", action="store_true", help="also load pages in headless chromium")
    ap.add_argument("--pages", nargs="*", help="pages for --browser (default: every top-level page)")
    args = ap.parse_args(argv)
    if not (args.root / "index.html").exists():
        print(f"check_offline: no {args.root / 'index.html'}", file=sys.stderr)
        return 1
    problems = scan(args.root)
    n_pages = sum(1 for _ in args.root.rglob("*.html"))
    if args.browser:
        pages = args.pages or sorted(p.name for p in args.root.glob("*.html"))
        problems += browse(args.root, pages)
    for p in problems:
        print("check_offline:", p, file=sys.stderr)
    if not problems:
        print(f"check_offline: {n_pages} pages load nothing from another host" + (" (also in chromium)" if args.browser else ""))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
