"""Compliant thermal inclusion: a linear-elastic triangulated disk with a thermal eigenstrain,
tied to the fibers at the attachment nodes by rigid cross-links (displacement and rotation).

The disk (P1 triangles, plane stress, Young's modulus E = stiffness_ratio * EA / L_f^2 for a
unit thickness, Poisson ratio nu) is linear, so it enters the fiber problem exactly through
its condensed stiffness at the attachment nodes ("ports"): with delta = u_disk - u_th, where
u_th = -eps_r (X - c) is its free (stress-free) thermal contraction, the disk energy is
1/2 delta^T K delta; the cross-links demand C delta = q - q_th, with q the fiber (u_x, u_y,
theta) at the ports and C picking the disk displacement there and its infinitesimal rotation
(the area-weighted mean of (du_y/dx - du_x/dy)/2 over the triangles at the node). Minimising
over the disk gives the port energy 1/2 (q - q_th)^T S (q - q_th), S = (C K_g^-1 C^T)^-1,
with the disk's rigid motion fixed by a gauge (its centre and the y-displacement of one
interior node): the free matrix exerts no net force or moment on it, so this only picks the
frame. As the stiffness ratio grows, q -> q_th: the rigid-inclusion limit.
"""
from __future__ import annotations

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg
import ufl
from petsc4py import PETSc
from scipy.spatial import cKDTree

from fenics_fiber import compat
from fenics_fiber.network.graph import Network
from fenics_fiber.solver.stability import to_scipy


def disk_mesh(net: Network, comm, size: float | None = None):
    """The inclusion disk as a P1 triangle mesh whose boundary passes the attachment nodes."""
    from fenics_fiber.network.mesh import build_model, gmsh_session
    with gmsh_session() as gmsh:
        arcs, surface = build_model(gmsh, net, 1, fibers=False, order=1, inclusion_size=size)
        gmsh.model.addPhysicalGroup(2, [surface], tag=1)
        mesh = compat.gmshio().model_to_mesh(gmsh.model, comm, 0, gdim=2)[0]
        gmsh.model.remove()
    return mesh


def port_stiffness(net: Network, ratio: float, EA: float, nu: float, comm,
                   size: float | None = None) -> np.ndarray:
    """S (3 n_a x 3 n_a) in the order (u_x, u_y, theta) of net.attachment."""
    mesh = disk_mesh(net, comm, size)
    V = compat.function_space(mesh, "Lagrange", 1, (2,))
    E = ratio * EA
    lam = E * nu / (1 - nu**2)            # plane stress
    mu = E / (2 * (1 + nu))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)

    def eps(w):
        return ufl.sym(ufl.grad(w))
    a = (lam * ufl.tr(eps(u)) * ufl.tr(eps(v)) + 2 * mu * ufl.inner(eps(u), eps(v))) * ufl.dx
    A = dolfinx.fem.petsc.assemble_matrix(compat.form(a))
    A.assemble()
    K = to_scipy(A).tocsc()
    X = V.tabulate_dof_coordinates()[:, :2]
    n = len(X)
    # rotation functional per node: area-weighted mean over its triangles
    tri = compat.geometry_dofmap(mesh)
    xg = mesh.geometry.x[:, :2]
    node_of_geom = cKDTree(X).query(xg)[1]
    R = scipy.sparse.lil_matrix((n, 2 * n))
    weight = np.zeros(n)
    for t in tri:
        nodes = node_of_geom[t]
        P = X[nodes]
        J = np.array([P[1] - P[0], P[2] - P[0]]).T
        area = 0.5 * abs(np.linalg.det(J))
        grads = np.linalg.solve(J.T, np.array([[-1, 1, 0], [-1, 0, 1]], float))  # (2, 3)
        for i in nodes:
            for k, j in enumerate(nodes):
                R[i, 2 * j + 1] += 0.5 * area * grads[0, k]    # + d u_y / dx
                R[i, 2 * j] -= 0.5 * area * grads[1, k]        # - d u_x / dy
        weight[nodes] += area
    R = scipy.sparse.diags(1.0 / np.maximum(weight, 1e-300)) @ R.tocsr()
    ports = cKDTree(X).query(net.nodes[net.attachment])[1]
    rows = []
    for p in ports:
        ex = np.zeros(2 * n)
        ex[2 * p] = 1.0
        ey = np.zeros(2 * n)
        ey[2 * p + 1] = 1.0
        rows += [ex, ey, R[p].toarray().ravel()]
    C = np.array(rows)
    # gauge: the centre node (both components) and one interior node off the centre (u_y)
    centre = int(np.argmin(np.hypot(*(X - net.center).T)))
    r = np.hypot(*(X - net.center).T)
    inner = np.flatnonzero((r > 0.25 * net.radius) & (r < 0.75 * net.radius))
    other = int(inner[np.argmin(np.abs((X[inner] - net.center)[:, 1]))])
    fixed = {2 * centre, 2 * centre + 1, 2 * other + 1}
    free = np.array([i for i in range(2 * n) if i not in fixed])
    Kg = K[free][:, free]
    lu = scipy.sparse.linalg.splu(Kg.tocsc())
    Z = lu.solve(np.ascontiguousarray(C[:, free].T))
    M = C[:, free] @ Z
    return scipy.linalg.inv(0.5 * (M + M.T))


class PortEnergy:
    """The condensed disk as an energy term (solver/problem.py EnergyTerm):
    1/2 (q - q_th(lam))^T S (q - q_th(lam)) at the port dofs q."""

    def __init__(self, dofs: np.ndarray, S: np.ndarray, target):
        """dofs: the (u_x, u_y, theta) dofs of the ports; target(lam): q_th at load lam."""
        self.dofs, self.S, self.target = dofs, S, target

    def add_residual(self, x, b, lam: float):
        """b += S (q - q_th)."""
        b.setValues(self.dofs, self.S @ (x.getValues(self.dofs) - self.target(lam)),
                    addv=PETSc.InsertMode.ADD_VALUES)
        b.assemble()

    def add_jacobian(self, x, A, lam: float):
        """A += S."""
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        A.setValues(self.dofs, self.dofs, self.S, addv=PETSc.InsertMode.ADD_VALUES)
        A.assemble()

    def pattern(self):
        """The ports never change."""
        return None

    def entries(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols): every pair of port dofs."""
        return np.repeat(self.dofs, len(self.dofs)), np.tile(self.dofs, len(self.dofs))

    def penalised_dofs(self) -> np.ndarray:
        """None: the disk is an elastic body of the model, not a penalty."""
        return np.zeros(0, dtype=np.int32)

    def energy(self, x, lam: float) -> float:
        """The disk's strain energy."""
        d = x.getValues(self.dofs) - self.target(lam)
        return float(0.5 * d @ self.S @ d)
