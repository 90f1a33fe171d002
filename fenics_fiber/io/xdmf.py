"""XDMF time series of the beam state: written with dolfinx, read back with h5py alone."""
from __future__ import annotations

import ctypes
import errno
import os
import shutil
from pathlib import Path

import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.io
import ufl

from fenics_fiber import compat

FULL_DISK_BYTES = 1 << 20     # less free space than this after a failed write: the disk is full


class BeamXDMF:
    """u (P1 vector), theta (P1) and axial force EA*eps (DG0) per accepted state.

    u and theta are interpolated to the mesh vertices (P1: XDMF stores vertex data). The axial
    force is the cell average with the beam's own 2-point Gauss rule: with reduced integration
    the strains are accurate only at the Gauss (Barlow) points, and the cell midpoint carries a
    spurious zero-energy oscillation (1e3 x the true force in a slender cantilever). The
    'time' of each step is the caller's: it must increase from step to step (the load path
    length of a single beam, the load parameter of a network branch).
    """

    def __init__(self, path: Path, mesh, forms, cell_fields: dict | None = None):
        """cell_fields: name -> callable returning one value per local cell (DG0 output)."""
        self.mesh = mesh
        self.path = Path(path)
        self.file = dolfinx.io.XDMFFile(mesh.comm, str(path), "w")
        self.file.write_mesh(mesh)
        self.u = dolfinx.fem.Function(compat.function_space(mesh, "Lagrange", 1, (2,)), name="u")
        self.theta = dolfinx.fem.Function(compat.function_space(mesh, "Lagrange", 1), name="theta")
        V0 = compat.function_space(mesh, "DG", 0)
        self.N = dolfinx.fem.Function(V0, name="axial_force")
        w = forms.w
        self._u_expr = compat.interpolation_expression(ufl.as_vector([w[0], w[1]]),
                                                       self.u.function_space)
        self._theta_expr = compat.interpolation_expression(w[2], self.theta.function_space)
        v0 = ufl.TestFunction(V0)
        self._N_form = compat.form(forms.axial_force * v0 * forms.dx)
        self._length = dolfinx.fem.petsc.assemble_vector(compat.form(v0 * forms.dx)).array.copy()
        self._cell_dof = compat.dg0_cell_dofs(V0)
        self._extra = {name: (dolfinx.fem.Function(V0, name=name), fn)
                       for name, fn in (cell_fields or {}).items()}

    def write(self, t: float):
        """Append the current state at time t; a failed HDF5 write is an OSError naming the
        file (ENOSPC when the disk is full)."""
        try:
            self._write(t)
        except RuntimeError as err:
            raise _write_error(self.path, err) from None

    def _write(self, t: float):
        self.u.interpolate(self._u_expr)
        self.theta.interpolate(self._theta_expr)
        integral = dolfinx.fem.petsc.assemble_vector(self._N_form)
        self.N.x.array[:len(self._length)] = integral.array / self._length
        integral.destroy()
        for f, fn in self._extra.values():
            f.x.array[self._cell_dof] = fn()
        for f in (self.u, self.theta, self.N, *(f for f, _ in self._extra.values())):
            self.file.write_function(f, t)

    def close(self):
        """Close the file; a failed HDF5 write is an OSError naming it."""
        try:
            self.file.close()
        except RuntimeError as err:
            raise _write_error(self.path, err) from None


def _write_error(path: Path, err: RuntimeError) -> OSError:
    h5 = Path(path).with_suffix(".h5")
    full = shutil.disk_usage(h5.parent).free < FULL_DISK_BYTES
    return OSError(errno.ENOSPC if full else errno.EIO,
                   os.strerror(errno.ENOSPC) if full else f"HDF5 write failed ({err})", str(h5))


def silence_hdf5_errors():
    """Stop the HDF5 C library (the one dolfinx loaded) from printing its error stack to
    stderr: a failed write reaches the user as one line (BeamXDMF.write), not ~20 lines of
    diagnostics."""
    with open("/proc/self/maps") as maps:
        libs = {line.split()[-1] for line in maps if "libhdf5" in line and ".so" in line
                and "_hl" not in line}
    for lib in libs:
        try:
            ctypes.CDLL(lib).H5Eset_auto2(ctypes.c_int64(0), None, None)   # H5E_DEFAULT
        except (OSError, AttributeError):
            pass


def read_xdmf(path: Path) -> dict:
    """The mesh and every time series of a dolfinx XDMF file, read with h5py (no dolfinx):
    {"x": (n, 2), "cells": (m, k), "series": {name: [(time, array), ...]}}."""
    import xml.etree.ElementTree as ET

    import h5py
    path = Path(path)
    root = ET.parse(path).getroot()
    out = {"series": {}}
    with h5py.File(path.with_suffix(".h5")) as h5:
        out["x"] = h5["/Mesh/mesh/geometry"][:, :2]
        out["cells"] = h5["/Mesh/mesh/topology"][:]
        for grid in root.iter("Grid"):
            if grid.get("GridType") != "Collection":
                continue
            items = []
            for step in grid.findall("Grid"):
                t = float(step.find("Time").get("Value"))
                item = step.find("Attribute").find("DataItem").text.split(":")[1]
                items.append((t, h5[item][:]))
            out["series"][grid.get("Name")] = items
    return out
