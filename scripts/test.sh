#!/usr/bin/env bash
# Set up a virtual environment with Python >= 3.12 and run the whole test suite.
# The tests run in three worker processes (pytest-xdist; RVMODEL_TEST_WORKERS=N for another
# number, 0 for one process): on two cores a third worker runs while the browser tests wait on
# their servers (docs/testing.md), and a worker that runs out of tests takes some of another's
# (--dist worksteal). The 25
# slowest tests are listed at the end (--durations); a test that hangs fails with its name
# after pyproject's pytest-timeout limit. Extra arguments go to pytest
# (e.g. `bash scripts/test.sh -m "not browser" -x`).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
# the tested versions are the pinned ones (Dockerfile); installed again only when the project's
# declaration or the pins changed since the last install into this environment (5 s saved a run)
stamp=.venv/.rvmodel-test-install
want="$(cat pyproject.toml constraints.txt | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    rm -f "$stamp"
    python -m pip install -q -e ".[test]" -c constraints.txt
    echo "$want" > "$stamp"
fi
# compile the model once into numba's disk cache (a no-op when it is there), so that the
# workers load it instead of each compiling the same code at once: the two processes of a cold
# start (rvmodel._aside: the right-hand side, then the BDF loop) and, beside them in this one,
# the Rosenbrock loop (method rodas4, which the cold-start and rtol tests need) once the
# right-hand side is in the cache; then the default point, which loads the BDF loop. Each
# piece compiles once.
python -c "
import rvmodel
from rvmodel import _aside
_aside.start()
try:
    rvmodel.simulate(rvmodel.Parameters(), method='rodas4')
finally:
    _aside.wait()  # (the children end before this process does, whatever happened)
rvmodel.simulate(rvmodel.Parameters())" || echo "the model did not run; the tests will say why" >&2
python -m pytest -n "${RVMODEL_TEST_WORKERS:-3}" --dist worksteal --durations=25 "$@"
