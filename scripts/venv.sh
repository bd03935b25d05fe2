# Sourced: find a Python >= 3.12, create .venv with it if missing, and activate it.
find_python() {
    for c in python3.13 python3.12 python3; do
        if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; sys.exit(sys.version_info < (3, 12))'; then
            command -v "$c"; return 0
        fi
    done
    if command -v pyenv >/dev/null 2>&1; then
        for v in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.1[2-9]' | sort -rV); do
            p="$(pyenv prefix "$v")/bin/python3"
            [ -x "$p" ] && { echo "$p"; return 0; }
        done
    fi
    echo "error: Python >= 3.12 not found (panel 1.10 needs it)" >&2; return 1
}
# pip itself pinned like every dependency (constraints.txt): a newer pip, resolver or wheel
# cache layout is a change to the set-up that has not been tested
PIP_VERSION=26.3.1
if [ ! -x .venv/bin/python ]; then
    PY="$(find_python)" && "$PY" -m venv .venv &&
        .venv/bin/python -m pip install -q "pip==$PIP_VERSION"
fi
. .venv/bin/activate
