"""The one place that knows dolfinx versions (0.5.2 on Debian 12, 0.9.0 on Debian 13).

Every API difference the package meets is wrapped here; no other module branches on the
dolfinx version.
"""
from __future__ import annotations

import functools
import os
from pathlib import Path

import dolfinx
import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.io
import dolfinx.jit
import dolfinx.mesh
import numpy as np
import ufl

from fenics_fiber import jit_cache, signals

VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])
LEGACY = VERSION < (0, 7)  # 0.5.x API


def jit_cache_dir() -> Path:
    """Where FFCx keeps this package's compiled forms and elements (_own_jit_cache)."""
    options = dolfinx.jit.get_parameters() if LEGACY else dolfinx.jit.get_options()
    return Path(options["cache_dir"])


def _own_jit_cache():
    """Make <XDG_CACHE_HOME or ~/.cache>/fenics_fiber/jit dolfinx's default JIT cache in this
    process. dolfinx's own default (.../fenics) is shared by every FEniCSx program and grows
    with all of them, and FFCx lists the whole directory at each lookup (several listings per
    form: ~45 ms per form with 45,000 files there, against the ~0.6 s a whole small run
    spends on its own numbers); this package's forms alone are a few hundred modules. A
    cache_dir in dolfinx's JSON option files still takes priority."""
    defaults = (dolfinx.jit.DOLFINX_DEFAULT_JIT_PARAMETERS if LEGACY
                else dolfinx.jit.DOLFINX_DEFAULT_JIT_OPTIONS)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    defaults["cache_dir"] = (base / "fenics_fiber" / "jit", defaults["cache_dir"][1])


def _uninterrupted(compile_):
    """dolfinx's JIT entry point with Ctrl-C, SIGTERM and alarms held while it compiles (a
    fraction of a second): an interrupt raised inside FFCx would leave the cache entry
    unfinished for the rest of this process (fenics_fiber.jit_cache).

    A form or element compiled once in this process is reused by its UFL signature (FFCx's
    own cache key): FFCx's lookup in its disk cache lists the whole cache directory
    (~0.05 s per lookup where the cache holds ~45,000 files), and a process that runs many
    scenes (a study, the tests) asks for the same few forms again and again."""
    compiled = {}

    @functools.wraps(compile_)
    def compile_held(comm, ufl_object, *args, **kwargs):
        key = _signature(ufl_object)
        if key is not None:
            key = (key, repr(args), repr(sorted(kwargs.items())))
            if key in compiled:
                return compiled[key]
        with signals.held():
            result = compile_(comm, ufl_object, *args, **kwargs)
        if key is not None:
            compiled[key] = result
        return result
    return compile_held


def _signature(ufl_object) -> str | None:
    """The UFL signature of a form or (0.5) element; None for what is not remembered."""
    if isinstance(ufl_object, ufl.Form):
        return "form " + ufl_object.signature()
    if LEGACY and isinstance(ufl_object, ufl.FiniteElementBase):
        return "element " + repr(ufl_object)
    return None


# before any compile of this process: the package's own JIT cache, this process's lock on it,
# stale entries removed; then every compile (forms, expressions, elements: each release calls
# dolfinx.jit.ffcx_jit through the module) held against interrupts
_own_jit_cache()
jit_cache.hold(jit_cache_dir())
dolfinx.jit.ffcx_jit = _uninterrupted(dolfinx.jit.ffcx_jit)


def line_mesh(comm, points: np.ndarray, cells: np.ndarray):
    """A 1D mesh of straight 2-node intervals embedded in 2D (gdim = 2)."""
    if LEGACY:
        cell = ufl.Cell("interval", geometric_dimension=2)
        domain = ufl.Mesh(ufl.VectorElement("Lagrange", cell, 1))
    else:
        import basix.ufl
        domain = ufl.Mesh(basix.ufl.element("Lagrange", "interval", 1, shape=(2,)))
    x = np.ascontiguousarray(points[:, :2], dtype=np.float64)
    c = np.ascontiguousarray(cells, dtype=np.int64)
    return dolfinx.mesh.create_mesh(comm, c, x, domain)


def function_space(mesh, family: str, degree: int, shape: tuple = ()):
    """Lagrange/DG space; shape=() scalar, (n,) vector with n components."""
    if LEGACY:
        if shape:
            el = ufl.VectorElement(family, mesh.ufl_cell(), degree, dim=shape[0])
        else:
            el = ufl.FiniteElement(family, mesh.ufl_cell(), degree)
        return dolfinx.fem.FunctionSpace(mesh, el)
    return dolfinx.fem.functionspace(mesh, (family, degree, shape))


def quadrature_space(mesh, degree: int):
    """Scalar quadrature space at the points of the default rule of this degree (the points
    of `dx` with metadata quadrature_degree = degree)."""
    if LEGACY:
        el = ufl.FiniteElement("Quadrature", mesh.ufl_cell(), degree, quad_scheme="default")
        return dolfinx.fem.FunctionSpace(mesh, el)
    import basix.ufl
    el = basix.ufl.quadrature_element(mesh.topology.cell_name(), value_shape=(), degree=degree)
    return dolfinx.fem.functionspace(mesh, el)


def quadrature_expression(expr, Q, degree: int):
    """A compiled dolfinx Expression of `expr` at the points of quadrature space Q."""
    if LEGACY:       # 0.5's quadrature element has no interpolation points: the rule's own
        import basix
        points, _ = basix.make_quadrature(basix.CellType.interval, degree)
    else:
        points = interpolation_points(Q)
    return dolfinx.fem.Expression(expr, points)


def set_at_quadrature_points(target, expression):
    """target (a quadrature-space Function) <- a quadrature_expression on the local cells."""
    Q = target.function_space
    n = Q.mesh.topology.index_map(Q.mesh.topology.dim).size_local
    cells = np.arange(n, dtype=np.int32)
    values = expression.eval(cells) if LEGACY else expression.eval(Q.mesh, cells)
    target.x.array[cell_dofs(Q)] = np.asarray(values).reshape(n, -1)
    target.x.scatter_forward()


def petsc_vec(u):
    """The PETSc vector behind a dolfinx Function."""
    return u.vector if LEGACY else u.x.petsc_vec


def _options(form_options: dict | None, jit_options: dict | None) -> dict:
    if LEGACY:
        return {"form_compiler_params": form_options or {}, "jit_params": jit_options or {}}
    return {"form_compiler_options": form_options or {}, "jit_options": jit_options or {}}


def form(expr, form_options=None, jit_options=None):
    """dolfinx.fem.form with the options under either release's keyword names."""
    return dolfinx.fem.form(expr, **_options(form_options, jit_options))


def nonlinear_problem_kwargs(form_options=None, jit_options=None) -> dict:
    """NonlinearProblem's form and JIT option keywords of this release."""
    return _options(form_options, jit_options)


def locate_vertex_dofs(V, vertices: np.ndarray) -> np.ndarray:
    """Dofs of (sub)space V at mesh vertices (parent-space numbering for subspaces)."""
    mesh = V.mesh
    mesh.topology.create_connectivity(0, mesh.topology.dim)
    return dolfinx.fem.locate_dofs_topological(V, 0, np.asarray(vertices, dtype=np.int32))


def interpolation_points(V):
    """The element's interpolation points (a method in 0.5, a property later)."""
    pts = V.element.interpolation_points
    return pts() if callable(pts) else pts


def interpolation_expression(expr, V):
    """A compiled dolfinx Expression of the UFL `expr` at V's interpolation points: made
    once, then `target.interpolate(it)` at each use (a compile is a JIT-cache lookup, ~0.05 s
    where the cache holds many entries)."""
    return dolfinx.fem.Expression(expr, interpolation_points(V))


def original_vertex_index(mesh) -> np.ndarray:
    """For each geometry node, its index in the points array given to line_mesh."""
    return np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)


def geometry_dofmap(mesh) -> np.ndarray:
    """(cells, nodes per cell) geometry node indices; the cell's vertices come first."""
    dm = mesh.geometry.dofmap
    if LEGACY:
        return np.asarray(dm.array).reshape(dm.num_nodes, -1)
    return np.asarray(dm)


def cell_dofs(V) -> np.ndarray:
    """(local cells, dofs per cell) dof (block) indices of V, in the element's local order."""
    dm = V.dofmap.list
    n = V.mesh.topology.index_map(V.mesh.topology.dim).size_local
    return np.asarray(dm.array if LEGACY else dm).reshape(-1, V.dofmap.dof_layout.num_dofs)[:n]


def dg0_cell_dofs(V0) -> np.ndarray:
    """For a DG0 space: the dof of each local cell."""
    return cell_dofs(V0)[:, 0]


def vertex_of_geometry_node(mesh) -> np.ndarray:
    """Map geometry node -> topology vertex (-1 for nodes that are not vertices)."""
    tdim = mesh.topology.dim
    mesh.topology.create_connectivity(tdim, 0)
    c2v = mesh.topology.connectivity(tdim, 0)
    g = geometry_dofmap(mesh)
    out = -np.ones(mesh.geometry.x.shape[0], dtype=np.int32)
    for c in range(g.shape[0]):
        v = c2v.links(c)
        out[g[c, :len(v)]] = v
    return out


def vertex_coordinates_by_vertex(mesh) -> np.ndarray:
    """(local vertices, 2) coordinates indexed by topology vertex."""
    g2v = vertex_of_geometry_node(mesh)
    n = mesh.topology.index_map(0).size_local + mesh.topology.index_map(0).num_ghosts
    out = np.empty((n, 2))
    ok = g2v >= 0
    out[g2v[ok]] = mesh.geometry.x[ok, :2]
    return out


def replace_newton_matrix(newton, problem, rows=None, cols=None):
    """Give dolfinx's NewtonSolver a fresh Jacobian matrix (both releases keep it in `_A` and
    take it with setJ): the form's own sparsity, and preallocated for the extra entries
    (rows, cols; local dof indices, serial) the energy terms add. Without that, PETSc
    reallocates a row at each new entry: 7.8 s for the first Jacobian of a 23 L_f network
    with its joints welded (4,181 welds), against 17 ms preallocated."""
    import dolfinx.fem.petsc
    import scipy.sparse
    from petsc4py import PETSc
    old = newton._A
    A = dolfinx.fem.petsc.create_matrix(problem.a)
    if rows is not None and len(rows):
        dolfinx.fem.petsc.assemble_matrix(A, problem.a, bcs=problem.bcs)
        A.assemble()
        indptr, indices, _ = A.getValuesCSR()
        n = A.getSize()[0]
        form = scipy.sparse.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))
        extra = scipy.sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        union = (form + extra).tocsr()
        union.sort_indices()
        B = PETSc.Mat().createAIJ(A.getSizes(), bsize=A.getBlockSize(), comm=A.comm,
                                  csr=(union.indptr.astype(PETSc.IntType),
                                       union.indices.astype(PETSc.IntType)))
        B.setLGMap(*A.getLGMap())
        A.destroy()
        A = B
    newton._A = A
    newton.setJ(problem.J, newton._A)
    old.destroy()


def gmshio():
    """dolfinx's gmsh interface module (0.5 needs the explicit submodule import)."""
    from dolfinx.io import gmshio as module
    return module


def versions() -> dict:
    """Versions of the numerical stack, for the provenance of every result."""
    from petsc4py import PETSc
    major, minor, sub = PETSc.Sys.getVersion()
    return {"dolfinx": dolfinx.__version__, "petsc": f"{major}.{minor}.{sub}",
            "ufl": ufl.__version__, "numpy": np.__version__}
