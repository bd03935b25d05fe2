"""Refuse an oversized upload in the browser, before it is read and sent.

A browser sends an uploaded file in one websocket message (base64, 4/3 of its size). A
file over the server's websocket limit (20 MiB by default, 64 MiB with the flag the
Dockerfile sets) closes the connection: the session dies without a word. So the page
checks a chosen file's size first: a file input whose ``accept`` names one of
:data:`LIMITS` and a file over its limit is not read; instead a short JSON note (name,
size) goes to the server through a hidden text field, and the app shows the same message
as for an oversized file that did arrive. The server still checks every upload itself.
"""

from __future__ import annotations

import json

import panel as pn
from bokeh.models import CustomJS

from rvmodel.io import paramfile
from rvmodel.io.measured import MAX_TRACE_BYTES

TAG = "rvmodel-upload-guard"
#: (the ``accept`` extension of a file input, its largest file in bytes)
LIMITS = ((".csv", MAX_TRACE_BYTES), (".toml", paramfile.MAX_BYTES))

_JS = """
(() => {
  const LIMITS = %(limits)s, TAG = %(tag)s
  const guard = () => {
    for (const doc of Bokeh.documents)
      for (const m of doc.all_models) if (m.tags && m.tags.includes(TAG)) return m
    return null
  }
  let seq = 0
  const attach = input => {
    if (input.rvmodelGuard) return
    input.rvmodelGuard = true
    // capture at the target runs before BokehJS's own listener, which reads the file
    input.addEventListener("change", ev => {
      const rule = LIMITS.find(([ext]) => (input.accept || "").includes(ext))
      const files = Array.from(input.files || [])
      const size = files.reduce((s, f) => s + f.size, 0)
      if (!rule || size <= rule[1]) return
      ev.stopImmediatePropagation()
      const name = files.length ? files[0].name.slice(0, 200) : ""
      input.value = ""
      const g = guard()
      if (g) g.value = JSON.stringify({accept: rule[0], name, size, seq: ++seq})
    }, true)
  }
  const scan = root => {
    for (const el of root.querySelectorAll("*")) {
      if (el.tagName === "INPUT" && el.type === "file") attach(el)
      if (el.shadowRoot) scan(el.shadowRoot)
    }
  }
  scan(document)
  setInterval(() => scan(document), 400)  // inputs rendered later (a card opened)
  // and at once before any press or key (capture, at the document: these cross shadow roots),
  // so that an input shown since the last scan is guarded before its file dialog opens
  for (const type of ["pointerdown", "keydown"]) document.addEventListener(type, () => scan(document), true)
})()
"""


class UploadGuard:
    """The hidden field the page reports refused files through; ``on_refused(accept, name, size)``."""

    def __init__(self, on_refused):
        self.on_refused = on_refused
        self.field = pn.widgets.TextInput(value="", visible=False, tags=[TAG], max_length=1000)
        self.field.param.watch(self._on_note, "value")

    def install(self, doc) -> None:
        """Add the size check to a served session's page."""
        code = _JS % {"limits": json.dumps([list(r) for r in LIMITS]), "tag": json.dumps(TAG)}
        doc.js_on_event("document_ready", CustomJS(code=code))

    def _on_note(self, event) -> None:
        text = event.new or ""
        if not text or len(text) > 1000:
            return
        try:
            note = json.loads(text)
            accept, name, size = str(note["accept"]), str(note["name"])[:200], int(note["size"])
        except (ValueError, KeyError, TypeError):
            return  # not from the guard's script: nothing to show
        if accept in dict(LIMITS) and size >= 0:
            self.on_refused(accept, name, size)
