#!/usr/bin/env bash
# Set up a virtual environment with Python >= 3.12 and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
python -m pip install -q -e ".[test]"
python -m pytest "$@"
