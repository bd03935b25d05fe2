#!/usr/bin/env bash
# Set up a virtual environment with Python >= 3.12 and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
python -m pip install -q -e ".[test]" -c constraints.txt  # the tested versions are the pinned ones (Dockerfile)
python -m pytest "$@"
