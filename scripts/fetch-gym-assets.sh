#!/usr/bin/env bash
# Fetches the Gym MuJoCo robot models (gym==0.26.2 from PyPI, MIT licence with Roboti LLC's
# attribution, copied beside them) into the asset cache. Safe to run twice.
# Destination: $MPCFOLIO_GYM_ASSETS, else ${XDG_CACHE_HOME:-~/.cache}/mpcfolio/gym-0.26.2.
set -euo pipefail

VERSION=0.26.2
SDIST_SHA256=e0d882f4b54f0c65f203104c24ab8a38b039f1289986803c7d02cdbe214fbcc4
dest="${MPCFOLIO_GYM_ASSETS:-${XDG_CACHE_HOME:-$HOME/.cache}/mpcfolio/gym-$VERSION}"
files=(ant half_cheetah hopper humanoid humanoidstandup inverted_double_pendulum
       inverted_pendulum pusher reacher swimmer walker2d)

complete=1
for f in "${files[@]}"; do [ -f "$dest/$f.xml" ] || complete=0; done
if [ "$complete" = 1 ] && [ -f "$dest/LICENSE.md" ]; then
    echo "gym assets: present in $dest"
    exit 0
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
echo "gym assets: downloading gym==$VERSION (source distribution) from PyPI"
python3 -m pip download -q --disable-pip-version-check --no-deps --no-binary :all: \
    "gym==$VERSION" -d "$work"
tarball="$work/gym-$VERSION.tar.gz"
echo "$SDIST_SHA256  $tarball" | sha256sum -c --quiet -
tar -xzf "$tarball" -C "$work"
mkdir -p "$dest"
for f in "${files[@]}"; do
    cp "$work/gym-$VERSION/gym/envs/mujoco/assets/$f.xml" "$dest/"
done
cp "$work/gym-$VERSION/LICENSE.md" "$dest/LICENSE.md"
echo "gym assets: installed in $dest"
