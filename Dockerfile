# The rvmodel dashboard: `panel serve app` in a container, with the documentation site it links to.
# Build and run (see docs/container.md):
#   docker build -t rvmodel .
#   docker run --init -p 5006:5006 -e RVMODEL_ORIGIN=localhost:5006 rvmodel
#   docker run --init --read-only --tmpfs /tmp -p 5006:5006 rvmodel      # read-only root file system
# The install steps are the README's (`. scripts/venv.sh && pip install -q -e .`: a .venv
# with Python >= 3.12, then the package), with the exact versions of constraints.txt
# (generated from pyproject.toml by scripts/constraints.py); the server and browser tests
# run exactly this `panel serve app` command on the same app/ directory.
# The base image is a build argument. Default: the official image by an exact version tag (not a
# floating `3.13-slim`), the same interpreter constraints.txt was made on. Any image with a Python
# >= 3.12 (and its venv module) and `useradd` will do: CI builds on one made from Debian's packages
# (scripts/container.sh), e.g. `podman build --build-arg BASE=localhost/rvmodel-python .`.
ARG BASE=python:3.13.0-slim-bookworm
FROM ${BASE}

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_CONSTRAINT=/srv/rvmodel/constraints.txt \
    RVMODEL_CACHE=/srv/rvmodel/.cache

WORKDIR /srv/rvmodel
RUN useradd --create-home --uid 1000 rv
COPY constraints.txt pyproject.toml README.md ./
COPY rvmodel ./rvmodel
COPY measured ./measured
COPY scripts ./scripts
COPY app ./app

# The README's set-up: scripts/venv.sh makes .venv with a Python >= 3.12, then the package
# (which pulls in panel, bokeh, numpy, scipy, pandas, CoolProp, numba), pinned by PIP_CONSTRAINT.
RUN bash -c ". scripts/venv.sh && pip install -q -e ."
ENV PATH=/srv/rvmodel/.venv/bin:$PATH
# Compile the model and build the real-gas tables once, into the image (else the first
# visitor of every new container waits ~30 s for numba).
RUN python -c "import rvmodel; rvmodel.simulate(rvmodel.Parameters()); rvmodel.simulate(rvmodel.Parameters(slot_clearance_mm=0.02))" \
    && chown -R rv /srv/rvmodel/.cache
# The documentation site, built with warnings as errors into app/static/docs, where the dashboard
# serves it (/app/static/docs/; its help links open it, no internet needed); the docs tools are
# removed again in the same layer (scripts/docs.sh --image).
COPY docs ./docs
RUN bash scripts/docs.sh --image
# The code is root's and read-only for the runtime user: a compromised session cannot change
# the app. Only the cache is the user's; with --read-only (or another --user) rvmodel copies it
# to a temporary folder (--tmpfs /tmp) at start-up instead.
RUN chown -R root:root /srv/rvmodel/app /srv/rvmodel/rvmodel /srv/rvmodel/measured /srv/rvmodel/scripts /srv/rvmodel/docs \
    && chmod -R a-w,a+rX /srv/rvmodel/app /srv/rvmodel/rvmodel /srv/rvmodel/measured /srv/rvmodel/scripts /srv/rvmodel/docs

USER rv
EXPOSE 5006
# The browser's websocket must come from an allowed origin: the host:port that users type in
# their address bar. Set RVMODEL_ORIGIN to it (e.g. expander.lab.example:5006, or * for any
# host on a trusted network). Default: localhost:5006, for `docker run -p 5006:5006`.
ENV RVMODEL_ORIGIN=localhost:5006
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:5006/liveness', timeout=4)"]
# --websocket-max-message-size: above the 5 MB upload limit (a base64 upload is 4/3 of the
# file), so that an oversized file gets a message instead of closing the session.
CMD ["sh", "-c", "exec panel serve app --address 0.0.0.0 --port 5006 --allow-websocket-origin \"$RVMODEL_ORIGIN\" --websocket-max-message-size 67108864 --liveness"]
