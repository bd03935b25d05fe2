"""Server hooks picked up by ``panel serve app``: prepare the model once per process.

rvmodel compiles its kernels with numba on the first run after an install (20-60 s) and
loads them from its disk cache afterwards. :mod:`app.warmup` does that in a separate,
niced process started here, so that the server answers pages, static files and other
sessions at once meanwhile (the compiler holds the interpreter: on a thread of the server
itself it stalled every page for the whole compilation).
"""

import logging

log = logging.getLogger(__name__)


def on_server_loaded(server_context):
    from .compute import warm_up
    from .warmup import start

    start(then=warm_up)
