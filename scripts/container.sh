#!/usr/bin/env bash
# Build the project's Dockerfile with podman on a base image made from Debian's packages, serve
# the image, check it, and clean up (CI calls this from .ci/run; run it as root).
#
#   bash scripts/container.sh              # build, serve, check /liveness, a dashboard page and a docs page
#   RVMODEL_KEEP_BASE=1 bash scripts/container.sh    # keep the base image for the next run
#
# Why this way: no image registry is reachable here, but Debian's archive is. So
#   1-2. debootstrap makes a minimal Debian trixie with python3 (3.13), venv, pip, CA certificates
#      and useradd, and podman imports it as the base image;
#   3. the Dockerfile is built on that (--build-arg BASE=...), with --isolation=chroot (the
#      default OCI runtime fails on cgroups here) and the host's CA bundle mounted for pip;
#   4. `podman run` cannot set its rlimits in this sandbox, so the image is served from its own
#      file system: podman mount, /proc and /dev bound in, chroot as the image's user, the
#      image's own CMD (port and address changed to a free loopback port);
#   5. /liveness is polled, the dashboard (/app) and a docs page (/app/static/docs/model.html)
#      are opened in headless chromium (a plot drawn, the equations typeset, nothing fetched
#      from another host), screenshots go to test-results/container-*.png.
# It prints the build time and the image size.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
MIRROR=${RVMODEL_DEBIAN_MIRROR:-http://deb.debian.org/debian}
SUITE=trixie
BASE=localhost/rvmodel-python
IMAGE=localhost/rvmodel:ci
WORK=$(mktemp -d /var/tmp/rvmodel-container.XXXXXX)
CERTS=/etc/ssl/certs
BUNDLE=$CERTS/ca-certificates.crt
cid="" mnt="" server_pid=""

log() { printf '[container %s] %s\n' "$(date +%H:%M:%S)" "$*"; }

cleanup() {
    set +e
    [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null
    if [ -n "$mnt" ]; then
        umount "$mnt/dev/pts" 2>/dev/null; umount "$mnt/dev" 2>/dev/null; umount "$mnt/proc" 2>/dev/null
    fi
    [ -n "$cid" ] && { podman umount "$cid" >/dev/null 2>&1; podman rm -f "$cid" >/dev/null 2>&1; }
    podman rmi -f "$IMAGE" >/dev/null 2>&1
    if [ "${RVMODEL_KEEP_BASE:-0}" != 1 ]; then podman rmi -f "$BASE" >/dev/null 2>&1; fi
    podman image prune -f >/dev/null 2>&1
    rm -rf "$WORK"
}
trap cleanup EXIT

t_start=$(date +%s)
if ! command -v podman >/dev/null || ! command -v debootstrap >/dev/null; then
    log "installing podman and debootstrap"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq podman debootstrap >/dev/null
fi

# 1-2. The base image (skipped when it is still there from an earlier run): a minimal trixie with
# the few packages the Dockerfile needs of its base, installed by debootstrap itself.
if ! podman image exists "$BASE"; then
    log "debootstrap $SUITE (minbase + python3, venv, pip, CA certificates, useradd) from $MIRROR"
    nice debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates,passwd \
        "$SUITE" "$WORK/rootfs" "$MIRROR" >"$WORK/debootstrap.log" 2>&1 || { tail -20 "$WORK/debootstrap.log"; exit 1; }
    rm -rf "$WORK/rootfs/var/cache/apt/archives/"*.deb "$WORK/rootfs/var/lib/apt/lists/"*  # debootstrap's downloads
    tar -C "$WORK/rootfs" -c . | podman import - "$BASE" >/dev/null 2>&1
    rm -rf "$WORK/rootfs"
fi
t_base=$(date +%s)

# 3. The project's image, from its Dockerfile.
log "building the Dockerfile on $BASE"
nice podman build -q --format docker --isolation=chroot --build-arg BASE="$BASE" \
    -v "$CERTS:$CERTS:ro" --env PIP_CERT="$BUNDLE" -t "$IMAGE" "$ROOT" >"$WORK/build.log" 2>&1 \
    || { tail -40 "$WORK/build.log"; exit 1; }
t_built=$(date +%s)
size=$(podman image inspect --format '{{.Size}}' "$IMAGE")
log "image built in $((t_built - t_base)) s (base image $((t_base - t_start)) s); size $((size / 1000000)) MB"

# 4. Serve it: the image's own command, from its file system.
cid=$(podman create "$IMAGE")
mnt=$(podman mount "$cid")
log "where the size is: $(du -sh "$mnt/usr" "$mnt/srv/rvmodel/.venv" "$mnt/srv/rvmodel/.cache" "$mnt/srv/rvmodel/app/static/docs" 2>/dev/null | sed "s|$mnt||" | awk '{printf "%s %s; ", $2, $1}')"
mount --bind /proc "$mnt/proc"
mount --bind /dev "$mnt/dev"
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
cmd=$(podman image inspect --format '{{index .Config.Cmd 2}}' "$IMAGE")
cmd=${cmd//--address 0.0.0.0/--address 127.0.0.1}
cmd=${cmd//--port 5006/--port $port}
workdir=$(podman image inspect --format '{{.Config.WorkingDir}}' "$IMAGE")
user=$(podman image inspect --format '{{.Config.User}}' "$IMAGE")
uid=$(chroot "$mnt" id -u "$user")
gid=$(chroot "$mnt" id -g "$user")
mapfile -t envs < <(podman image inspect --format '{{range .Config.Env}}{{println .}}{{end}}' "$IMAGE" | grep .)
envs+=("HOME=/home/$user" "RVMODEL_ORIGIN=127.0.0.1:$port")
log "serving the image's command as $user on 127.0.0.1:$port: $cmd"
env -i "${envs[@]}" chroot --userspec="$uid:$gid" "$mnt" sh -c "cd '$workdir' && $cmd" >"$WORK/server.log" 2>&1 &
server_pid=$!
for _ in $(seq 1 120); do
    if python3 -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$port/liveness', timeout=2)" 2>/dev/null; then
        break
    fi
    kill -0 "$server_pid" 2>/dev/null || { cat "$WORK/server.log"; exit 1; }
    sleep 1
done
python3 -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$port/liveness', timeout=2)" \
    || { log "no /liveness"; cat "$WORK/server.log"; exit 1; }
log "/liveness answers after $(( $(date +%s) - t_built )) s"

# 5. A real page render in chromium (Playwright from the project's test environment).
. scripts/venv.sh
python -m pip install -q -e ".[test]" -c constraints.txt >"$WORK/pip.log" 2>&1 \
    || { tail -20 "$WORK/pip.log"; exit 1; }  # Playwright, as scripts/test.sh installs it
mkdir -p test-results
python - "$port" <<'EOF'
import os
import sys

from playwright.sync_api import sync_playwright

port = sys.argv[1]
base = f"http://127.0.0.1:{port}"
local = (base, f"ws://127.0.0.1:{port}", "data:", "blob:")
chromium = os.environ.get("RVMODEL_CHROMIUM", "/usr/bin/chromium")
with sync_playwright() as pw:
    browser = pw.chromium.launch(executable_path=chromium, args=["--headless", "--no-sandbox", "--disable-gpu"])
    page = browser.new_page(viewport={"width": 1600, "height": 1200})
    blocked, errors = [], []

    def route(r):  # nothing leaves this machine: requests to other hosts are refused and listed
        if r.request.url.startswith(local):
            r.continue_()
        else:
            blocked.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{base}/app", timeout=120_000)
    page.wait_for_selector("canvas", timeout=120_000)  # a Bokeh plot drawn from a model result
    page.wait_for_timeout(3000)
    page.screenshot(path="test-results/container-dashboard.png")
    app_blocked, app_errors = list(blocked), [e for e in errors if "ERR_FAILED" not in e]
    blocked.clear(), errors.clear()
    page.goto(f"{base}/app/static/docs/model.html", timeout=60_000)  # the docs the help links open
    page.wait_for_selector("mjx-container", timeout=60_000)  # MathJax typeset the equations
    page.wait_for_timeout(1500)
    n_math = page.locator("mjx-container").count()
    page.screenshot(path="test-results/container-docs-model.png")
    browser.close()
assert not app_errors, f"dashboard console errors: {app_errors}"
assert not blocked and not errors, f"the docs page asked other hosts for {blocked}; errors {errors}"
if app_blocked:
    print(f"[container] note: the dashboard asked other hosts for {sorted(set(app_blocked))} (refused; it rendered)")
print(f"[container] dashboard rendered; docs model page with {n_math} typeset equations, nothing from another host")
EOF
log "done in $(( $(date +%s) - t_start )) s (build $((t_built - t_base)) s, image $((size / 1000000)) MB)"
