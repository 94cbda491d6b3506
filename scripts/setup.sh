#!/usr/bin/env bash
# Installs what mpcfolio's build, demo and tests need when it is missing. Safe to run twice.
set -euo pipefail

# Debian packages the build and tests need: MuJoCo 2.2.2 (headers and library) and a C
# compiler for our shim and the C peer of the benchmarks; a single-node Slurm for the cluster
# executor's tests (scripts/slurm-local.sh starts it in a private directory); headless Chromium
# to screenshot the HTML reports in the tests.
# python3-venv and python3-dev: the Python package (built into a venv for its tests; the
# workspace build links its extension against libpython).
APT_PACKAGES=(pkg-config libmujoco-dev gcc slurmctld slurmd slurm-client munge chromium python3-venv python3-dev)
# Python packages the tests use to check our files from the Python side.
PIP_PACKAGES=(numpy scipy)

log() { printf 'setup: %s\n' "$*"; }

if ! command -v cargo >/dev/null 2>&1; then
    log "cargo is missing: install a Rust toolchain (rustup) first"
    exit 1
fi

missing=()
for p in "${APT_PACKAGES[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    log "installing Debian packages: ${missing[*]}"
    # Keep dpkg from starting system services (munge, slurmctld): tests start private ones.
    policy=/usr/sbin/policy-rc.d
    created_policy=""
    if [ ! -e "$policy" ]; then
        printf '#!/bin/sh\nexit 101\n' | $sudo tee "$policy" >/dev/null
        $sudo chmod 755 "$policy"
        created_policy=1
    fi
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
    [ -z "$created_policy" ] || $sudo rm -f "$policy"
fi

if command -v python3 >/dev/null 2>&1; then
    for p in "${PIP_PACKAGES[@]}"; do
        if ! python3 -c "import $p" >/dev/null 2>&1; then
            log "installing Python package: $p"
            python3 -m pip install -q --disable-pip-version-check "$p" \
                || python3 -m pip install -q --disable-pip-version-check --break-system-packages "$p"
        fi
    done
else
    log "python3 is missing: the NumPy cross-checks will be skipped"
fi
# The Gym robot models (not committed; verified by SHA-256 when loaded).
if command -v python3 >/dev/null 2>&1; then
    bash "$(dirname "$0")/fetch-gym-assets.sh"
else
    log "python3 is missing: cannot fetch the Gym robot models (MuJoCo benchmarks unavailable)"
fi
log "ready"
