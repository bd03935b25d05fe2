#!/usr/bin/env bash
# Build the documentation site with warnings as errors, check that no page loads anything from
# another host, and copy it where the dashboard serves it (app/static/docs: /app/static/docs/).
#   bash scripts/docs.sh              # set-up (the `docs` extra, pinned) and build
#   bash scripts/docs.sh --browser    # also open every page in headless chromium (CI)
#   bash scripts/docs.sh --image      # the Dockerfile's step: the same build, then the docs tools
#                                     # uninstalled and the build folders removed (a small image)
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/venv.sh
image=0
if [ "${1:-}" = "--image" ]; then image=1; shift; python -m pip freeze --exclude-editable | sort > /tmp/rvmodel-runtime.txt; fi
extras=docs
case " $* " in *" --browser "*) extras=docs,test ;; esac  # the browser check uses Playwright
python -m pip install -q -e ".[$extras]" -c constraints.txt -c docs/constraints.txt
rm -rf docs/_build/html docs/_build/doctrees
python -m sphinx -W --keep-going -q -b html -d docs/_build/doctrees docs docs/_build/html
python scripts/check_offline.py docs/_build/html "$@"
rm -rf app/static/docs
mkdir -p app/static
cp -r docs/_build/html app/static/docs
if [ "$image" = 1 ]; then
    python -m pip freeze --exclude-editable | sort | comm -13 /tmp/rvmodel-runtime.txt - | cut -d= -f1 \
        | xargs -r python -m pip uninstall -q -y
    rm -rf docs/_build docs/_generated /tmp/rvmodel-runtime.txt
fi
echo "docs: docs/_build/html/index.html (served by the dashboard at /app/static/docs/index.html)"
