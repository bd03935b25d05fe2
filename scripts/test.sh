#!/usr/bin/env bash
# Set up a virtual environment with Python >= 3.12 and run the whole test suite.
# The tests run in two worker processes (pytest-xdist; RVMODEL_TEST_WORKERS=N for another
# number, 0 for one process): a 2-core machine's second core runs the other half, and a worker
# that runs out of tests takes some of the other's (--dist worksteal). The 25
# slowest tests are listed at the end (--durations); a test that hangs fails with its name
# after pyproject's pytest-timeout limit. Extra arguments go to pytest
# (e.g. `bash scripts/test.sh -m "not browser" -x`).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
python -m pip install -q -e ".[test]" -c constraints.txt  # the tested versions are the pinned ones (Dockerfile)
# compile the model once into numba's disk cache (a no-op when it is there), so that the two
# workers load it instead of both compiling the same code at once
python -c "import rvmodel; rvmodel.simulate(rvmodel.Parameters())" || echo "the model did not run; the tests will say why" >&2
python -m pytest -n "${RVMODEL_TEST_WORKERS:-2}" --dist worksteal --durations=25 "$@"
