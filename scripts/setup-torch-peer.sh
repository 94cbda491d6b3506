#!/usr/bin/env bash
# setup-torch-peer.sh - install PyTorch (CPU use) into its own virtualenv for the MLP
# training benchmark (bench/peers/torch_mlp.py, run by `cargo bench -p mpcfolio-sysid
# --bench mlp_train`).
#
# Idempotent: the venv is created only if absent and pip runs only when the venv does not
# already import the pinned torch and numpy. Safe to run any number of times.
#
# PyPI serves no CPU-only torch wheel for Linux x86_64 (the "+cpu" builds live on PyTorch's
# own index, which this project's machines cannot reach). The PyPI wheel is a CUDA build that
# runs on the CPU, but it imports only with its NVIDIA runtime wheels present (cuBLAS, cuDNN,
# ...; `--no-deps` fails with "libcublasLt.so not found"), so the venv is ~5.5 GB. The
# benchmark uses the CPU only, with one thread.
#
# Usage:  scripts/setup-torch-peer.sh [--force]
# Env:    TORCH_PEER_VENV  venv location    (default /opt/mpcfolio-peers/torch-venv)
#         PYTHON           base interpreter (default python3, 3.10-3.13)
# Prints the venv's python path last.
set -euo pipefail

TORCH_PEER_VENV="${TORCH_PEER_VENV:-/opt/mpcfolio-peers/torch-venv}"
PYTHON="${PYTHON:-python3}"
TORCH_PIN="torch==2.15.0"
NUMPY_PIN="numpy==2.4.6"
FORCE=0
[[ "${1:-}" == "--force" ]] && FORCE=1

say() { echo "[setup-torch-peer] $*"; }
t0=$(date +%s)

VPY="$TORCH_PEER_VENV/bin/python"
if [[ -x "$VPY" ]] && "$VPY" -c 'import sys' 2>/dev/null; then
    say "venv: $TORCH_PEER_VENV exists - reused"
else
    say "venv: creating $TORCH_PEER_VENV with $("$PYTHON" --version 2>&1)"
    mkdir -p "$(dirname "$TORCH_PEER_VENV")"
    "$PYTHON" -m venv "$TORCH_PEER_VENV"
fi

check_installed() {
    "$VPY" - "${TORCH_PIN#*==}" "${NUMPY_PIN#*==}" <<'PY'
import sys
from importlib import metadata
want_torch, want_numpy = sys.argv[1], sys.argv[2]
try:
    assert metadata.version("torch").split("+")[0] == want_torch
    assert metadata.version("numpy") == want_numpy
    import torch
    torch.set_num_threads(1)
    x = torch.ones(4, 4, dtype=torch.float64)
    assert float((x @ x).sum()) == 64.0
except Exception as e:  # missing, wrong version or broken install
    print(repr(e))
    sys.exit(1)
PY
}

if [[ $FORCE -eq 0 ]] && check_installed >/dev/null 2>&1; then
    say "pip: $TORCH_PIN and $NUMPY_PIN already installed - skipped"
else
    say "pip: installing $TORCH_PIN $NUMPY_PIN from PyPI (~5.5 GB with the CUDA runtime wheels)"
    "$VPY" -m pip install -q --disable-pip-version-check "$TORCH_PIN" "$NUMPY_PIN"
    if ! check_installed; then
        say "ERROR: torch does not import or run in $TORCH_PEER_VENV"; exit 1
    fi
fi

"$VPY" -c 'import torch, numpy; print("[setup-torch-peer] versions: torch", torch.__version__, "| numpy", numpy.__version__, "| cpu capability", torch.backends.cpu.get_cpu_capability())'
say "done in $(( $(date +%s) - t0 )) s"
say "peer python: $VPY"
