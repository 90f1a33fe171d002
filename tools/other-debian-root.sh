#!/usr/bin/env bash
# Build (once) and cache a root of the *other* Debian release, with its FEniCSx stack,
# so that `make test` covers both dolfinx 0.5.2 (Debian 12) and 0.9.0 (Debian 13).
# Usage: tools/other-debian-root.sh ROOT_DIR SUITE   (idempotent; prints ROOT_DIR when ready)
set -euo pipefail
root=$1
suite=$2
stamp="$root/.fenics_fiber_ready"
pkgs="python3-dolfinx python3-slepc4py python3-gmsh python3-meshio python3-pytest python3-hypothesis python3-scipy python3-matplotlib python3-h5py python3-networkx python3-numba openmpi-bin"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$pkgs" ]; then
    echo "$root"; exit 0
fi
command -v debootstrap >/dev/null || { apt-get update -qq; DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null; }
if [ ! -x "$root/usr/bin/apt-get" ]; then
    rm -rf "$root"; mkdir -p "$(dirname "$root")"
    debootstrap --variant=minbase "$suite" "$root" http://deb.debian.org/debian >&2
fi
cp /etc/resolv.conf "$root/etc/resolv.conf" 2>/dev/null || true
chroot "$root" /usr/bin/env DEBIAN_FRONTEND=noninteractive sh -c "apt-get update -qq && apt-get install -y -qq --no-install-recommends $pkgs" >&2
echo "$pkgs" > "$stamp"
echo "$root"
