#!/usr/bin/env bash
# Set up a virtual environment with Python >= 3.12 and run the whole test suite.
# The 25 slowest tests are listed at the end (--durations); a test that hangs fails with its
# name after pyproject's pytest-timeout limit. Extra arguments go to pytest
# (e.g. `bash scripts/test.sh -m "not browser" -x`).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
python -m pip install -q -e ".[test]" -c constraints.txt  # the tested versions are the pinned ones (Dockerfile)
python -m pytest --durations=25 "$@"
