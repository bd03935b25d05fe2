"""Server hooks picked up by ``panel serve app``: warm the model up once per process.

rvmodel compiles its kernels with numba on the first run (a few seconds). Doing that, and
caching the default operating point, when the server starts means the first visitor does not
wait for it. It runs on a thread so that the server starts answering at once.
"""

import logging
import threading

log = logging.getLogger(__name__)


def on_server_loaded(server_context):
    from .compute import warm_up

    threading.Thread(target=warm_up, name="rvmodel-warm-up", daemon=True).start()
