#!/usr/bin/env bash
# Idempotent setup: Debian's FEniCSx stack, then .venv (system site packages) with the package
# installed editable under a constraints file (numpy pinned to the system's version, markdown-it-py
# to what the system's myst-parser needs); rerun when pyproject.toml or this file changes.
set -euo pipefail
cd "$(dirname "$0")/.."
DEBS="python3-dolfinx python3-gmsh python3-meshio python3-petsc4py python3-slepc4py python3-mpi4py python3-scipy
python3-matplotlib python3-h5py python3-venv python3-pytest python3-hypothesis python3-networkx openmpi-bin debootstrap
python3-sphinx python3-myst-parser python3-sphinx-rtd-theme python3-sphinx-gallery python3-numba"
missing=$(for p in $DEBS; do dpkg-query -W -f='${Status}\n' "$p" 2>/dev/null | grep -q "ok installed" || echo "$p"; done)
if [ -n "$missing" ]; then
    echo "setup: installing Debian packages: $missing"
    SUDO=$([ "$(id -u)" = 0 ] && echo "" || echo sudo)
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
fi
[ -x .venv/bin/python ] || /usr/bin/python3 -m venv --system-site-packages .venv
stamp=.venv/.fenics_fiber-setup
want=$(cat pyproject.toml tools/setup.sh | sha1sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    /usr/bin/python3 -c "import numpy; print('numpy==' + numpy.__version__)" > .venv/constraints.txt
    # Debian's myst-parser (the docs) needs markdown-it-py < 3; rich (via pyvista) would
    # otherwise put a 4.x into the venv, in front of the system's
    echo "markdown-it-py<3" >> .venv/constraints.txt
    .venv/bin/python -m pip install -q --disable-pip-version-check -c .venv/constraints.txt -e ".[dev]"
    echo "$want" > "$stamp"
fi
