"""Server hooks picked up by ``panel serve app``: prepare the model once per process.

rvmodel compiles its kernels with numba on the first run after an install (20-60 s) and
loads them from its disk cache afterwards. :mod:`app.warmup` does that in a separate,
niced process started here, so that the server answers pages, static files and other
sessions at once meanwhile (the compiler holds the interpreter: on a thread of the server
itself it stalled every page for the whole compilation).
"""

import gc
import logging

log = logging.getLogger(__name__)


def on_server_loaded(server_context):
    from . import dashboard  # noqa: F401  (what every session imports, imported once here)
    from .compute import warm_up
    from .warmup import start

    # Building a page creates enough objects to set off Python's full garbage collections,
    # each of which walks every object the process holds: with the imported modules' 200 000
    # objects that was 0.2-0.5 s in one page in ten. Those objects live as long as the
    # process, so they are moved out of the collector's walk before anything else is made (a
    # page's own cycles are still collected). Measured in one process, 25 page builds: gen-2
    # collection time 1.22 -> 0.40 s.
    gc.collect()
    gc.freeze()
    start(then=warm_up)
