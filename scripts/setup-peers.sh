#!/usr/bin/env bash
# setup-peers.sh - install the Python peer (SMAC3 + ConfigSpace + pyrfr) used
# by bench/peers/ into a dedicated virtualenv.
#
# Idempotent: apt packages are installed only if missing (with one
# `apt-get update` first), the venv is created only if absent, and pip runs
# only when the venv does not already hold exactly the pinned versions of
# bench/peers/requirements.txt.  Safe to run any number of times.
#
# Usage:  scripts/setup-peers.sh [--force]
# Env:    PEERS_VENV  venv location   (default /opt/mpcfolio-peers/venv)
#         PYTHON      base interpreter (default python3, must be >= 3.9)
# Prints the venv's python path last; run the peer scripts with it, e.g.
#   /opt/mpcfolio-peers/venv/bin/python bench/peers/smac_bench.py --help
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
REQ="$ROOT/bench/peers/requirements.txt"
PEERS_VENV="${PEERS_VENV:-/opt/mpcfolio-peers/venv}"
PYTHON="${PYTHON:-python3}"
FORCE=0
[[ "${1:-}" == "--force" ]] && FORCE=1

# Build-time pins: pyrfr's setup.py is built against these (no build isolation).
PIP_PIN="pip==24.3.1"
SETUPTOOLS_PIN="setuptools==84.2.1"
WHEEL_PIN="wheel==0.48.0"

say() { echo "[setup-peers] $*"; }
t0=$(date +%s)

# ---- 1. apt packages (swig + a C++ compiler build pyrfr) --------------------
need_apt=()
have_pkg() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }
for pkg in swig g++; do
    have_pkg "$pkg" || need_apt+=("$pkg")
done
# Python headers / venv support only matter if the base interpreter lacks them
# (the Debian system python does; pyenv builds ship both).
if ! "$PYTHON" -c 'import sysconfig,os,sys; sys.exit(0 if os.path.exists(os.path.join(sysconfig.get_paths()["include"],"Python.h")) else 1)'; then
    have_pkg python3-dev || need_apt+=(python3-dev)
fi
if ! "$PYTHON" -c 'import venv, ensurepip' 2>/dev/null; then
    have_pkg python3-venv || need_apt+=(python3-venv)
fi
if ((${#need_apt[@]})); then
    SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
    say "apt: installing missing packages: ${need_apt[*]}"
    log="$(mktemp)"
    if ! { $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
           $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}"; } >"$log" 2>&1; then
        cat "$log"; say "ERROR: apt-get failed"; exit 1
    fi
    grep -E '^Setting up' "$log" | sed 's/^/[setup-peers]   /' || true
    rm -f "$log"
else
    say "apt: swig, g++ already installed - skipped"
fi

# ---- 2. virtualenv -----------------------------------------------------------
VPY="$PEERS_VENV/bin/python"
if [[ -x "$VPY" ]] && "$VPY" -c 'import sys' 2>/dev/null; then
    say "venv: $PEERS_VENV exists - reused"
else
    say "venv: creating $PEERS_VENV with $("$PYTHON" --version 2>&1)"
    mkdir -p "$(dirname "$PEERS_VENV")"
    "$PYTHON" -m venv "$PEERS_VENV"
fi

# ---- 3. pinned Python packages -----------------------------------------------
# Installed == every 'name==version' line of requirements.txt matches
# importlib.metadata, and the compiled pyrfr extension imports.
check_installed() {
    "$VPY" - "$REQ" <<'PY'
import sys, re
from importlib import metadata
bad = []
for line in open(sys.argv[1]):
    line = line.split("#", 1)[0].strip()
    if not line:
        continue
    name, want = line.split("==")
    try:
        have = metadata.version(name)
    except metadata.PackageNotFoundError:
        have = None
    if have != want:
        bad.append(f"{name}: want {want}, have {have}")
try:
    import pyrfr.regression, smac, ConfigSpace  # noqa: F401
except Exception as e:  # broken build or missing package
    bad.append(f"import failed: {e!r}")
if bad:
    print("\n".join(bad))
    sys.exit(1)
PY
}
if [[ $FORCE -eq 0 ]] && check_installed >/dev/null 2>&1; then
    say "pip: pinned packages already installed - skipped"
else
    say "pip: installing pinned packages from ${REQ#$ROOT/} (pyrfr compiles, ~1 min)"
    "$VPY" -m pip install -q --disable-pip-version-check "$PIP_PIN" "$SETUPTOOLS_PIN" "$WHEEL_PIN"
    "$VPY" -m pip install -q --disable-pip-version-check --no-build-isolation -r "$REQ"
    if ! check_installed; then
        say "ERROR: installed environment does not match $REQ"; exit 1
    fi
fi

"$VPY" -c 'import smac, ConfigSpace, pyrfr; from importlib.metadata import version as v; print("[setup-peers] versions: smac", v("smac"), "| ConfigSpace", v("ConfigSpace"), "| pyrfr", v("pyrfr"), "| scikit-learn", v("scikit-learn"), "| numpy", v("numpy"))'
say "done in $(( $(date +%s) - t0 )) s"
say "peer python: $VPY"
