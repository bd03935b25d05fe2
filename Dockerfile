# The rvmodel dashboard: `panel serve app` in a container.
# Build and run (see the README, "Dashboard" > "Docker"):
#   docker build -t rvmodel .
#   docker run --init -p 5006:5006 -e RVMODEL_ORIGIN=localhost:5006 rvmodel
# The install steps are the README's (`. scripts/venv.sh && pip install -q -e .`: a .venv
# with Python >= 3.12, then the package); the server and browser tests run exactly this
# `panel serve app` command on the same app/ directory.
FROM python:3.12-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    RVMODEL_CACHE=/srv/rvmodel/.cache

WORKDIR /srv/rvmodel
RUN useradd --create-home --uid 1000 rv
COPY pyproject.toml README.md ./
COPY rvmodel ./rvmodel
COPY measured ./measured
COPY scripts ./scripts
COPY app ./app

# The README's set-up: scripts/venv.sh makes .venv with a Python >= 3.12, then the package
# (which pulls in panel, bokeh, numpy, scipy, pandas, CoolProp, numba).
RUN bash -c ". scripts/venv.sh && pip install -q -e ." && chown -R rv /srv/rvmodel/app
ENV PATH=/srv/rvmodel/.venv/bin:$PATH
# Compile the model and build the real-gas tables once, into the image (else the first
# visitor of every new container waits ~30 s for numba).
RUN python -c "import rvmodel; rvmodel.simulate(rvmodel.Parameters()); rvmodel.simulate(rvmodel.Parameters(slot_clearance_mm=0.02))" \
    && chown -R rv /srv/rvmodel/.cache

USER rv
EXPOSE 5006
# The browser's websocket must come from an allowed origin: the host:port that users type in
# their address bar. Set RVMODEL_ORIGIN to it (e.g. expander.lab.example:5006, or * for any
# host on a trusted network). Default: localhost:5006, for `docker run -p 5006:5006`.
ENV RVMODEL_ORIGIN=localhost:5006
CMD ["sh", "-c", "exec panel serve app --address 0.0.0.0 --port 5006 --allow-websocket-origin \"$RVMODEL_ORIGIN\""]
