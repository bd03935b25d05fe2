"""Entry point of ``panel serve app``: builds one dashboard per browser session.

Panel runs this file for every session with ``app/`` as a package (its ``__init__.py``), so
the relative import works; ``panel serve app/main.py`` (a bare file) falls back to the
absolute import with the repository root put on ``sys.path``. The model itself, rvmodel,
must be installed (``pip install -e .``).
"""

import panel as pn

try:
    from .dashboard import Dashboard
except ImportError:  # served as a single file, not as the app/ directory
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from app.dashboard import Dashboard

pn.extension(notifications=True, sizing_mode="stretch_width")

Dashboard().serve().template().servable(title="rvmodel dashboard")
