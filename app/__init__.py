"""The rvmodel dashboard, served by ``panel serve app`` (see docs/dashboard-guide.md).

Modules: :mod:`app.state` (the session state, no Panel), :mod:`app.compute` (cache and the
off-loop runner), :mod:`app.views` (one class per plot), :mod:`app.dashboard` (assembly),
``main.py`` (the entry point Panel runs per session).
"""
