#!/usr/bin/env bash
# Builds the Python package into a venv, as a user would (`pip install ./python`), and runs
# its pytest suite against the `mpcfolio` binary of this tree. Part of `make test`.
# Env: MPCFOLIO_PY_VENV  the venv (default target/python-venv; created when missing)
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${MPCFOLIO_PY_VENV:-target/python-venv}
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip
# The package's dependency and its `[test]` extras (pytest, and gymnasium, ConfigSpace and
# pandas, the peers the tests check against), then the package itself, rebuilt every time.
"$VENV/bin/python" -m pip install -q --disable-pip-version-check numpy pytest "gymnasium>=1.1" \
    "ConfigSpace>=1.0" pandas
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps ./python
# From outside the source tree, so that `import mpcfolio` is the installed package.
export MPCFOLIO_BIN="$PWD/target/release/mpcfolio"
cd "$VENV"
exec bin/python -m pytest -q -p no:cacheprovider "$OLDPWD/python/tests"
