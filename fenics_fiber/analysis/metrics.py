"""Memory metrics of a fiber network around an inclusion (definitions: docs/metrics.md).

Pure numpy/scipy on saved states: nothing here solves or needs dolfinx. Lengths in L_f, the
inclusion centre c and radius R; every position and distance is Lagrangian (reference
configuration) unless a docstring says "deformed". For a fiber (segment) f: reference midpoint
X_f, r_f = |X_f - c| - R. Radial bins of width dr: bin j covers [j dr, (j+1) dr) and is plotted
at r_j = (j + 1/2) dr; a region of size h is the annulus 0 <= r < h.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import griddata
from scipy.spatial import cKDTree

REGIONS = (2.0, 1.0, 0.5)  # L_f: sizes h of the regions of interest beyond the inclusion
DR = 0.5                  # L_f: bin width
SAMPLE_SPACING = 0.05     # L_f: largest spacing of the material points along a fiber
BANDWIDTH = 0.25          # L_f: Gaussian kernel of the density estimate
KERNEL_CUT = 5.0          # bandwidths: the kernel is zero beyond
KDE_CHUNK = 4096          # density probe points per neighbour search
GRID = 64                 # points per side of the heterogeneity grid


# ---------------------------------------------------------------------------- radial profiles
def bin_edges(r_max: float, dr: float = DR) -> np.ndarray:
    """Radial bin edges 0, dr, ..., r_max (L_f from the inclusion surface)."""
    return np.arange(0.0, r_max + 0.5 * dr, dr)


def bin_centres(edges: np.ndarray) -> np.ndarray:
    """Centres of radial bins."""
    return 0.5 * (edges[1:] + edges[:-1])


def annulus_areas(center, radius: float, half_width: float, edges: np.ndarray,
                  n_angles: int = 7200, holes=()) -> np.ndarray:
    """Area of each annulus R + edges[j] <= |x - c| < R + edges[j+1], clipped to the square
    |x|, |y| <= half_width (exact along each of n_angles rays: rho_max(theta) to the edge),
    less the disks `holes` ((centre, radius) pairs inside the square: the other inclusions;
    exact lens areas)."""
    theta = (np.arange(n_angles) + 0.5) * 2 * np.pi / n_angles
    d = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    c = np.asarray(center, float)
    with np.errstate(divide="ignore"):
        t = np.where(d > 0, (half_width - c) / d, np.where(d < 0, (-half_width - c) / d,
                                                           np.inf))
    rho_max = t.min(axis=1)
    rho = np.minimum(radius + edges[:, None], rho_max[None, :])          # (bins + 1, angles)
    area = 0.5 * (rho[1:] ** 2 - rho[:-1] ** 2).sum(axis=1) * (2 * np.pi / n_angles)
    for h, r in holes:
        area -= np.diff(disk_overlap(radius + edges, r, np.hypot(*(np.asarray(h, float) - c))))
    return area


def disk_overlap(r1, r2: float, d: float):
    """Area of the intersection of disks of radii r1 (array) and r2 whose centres are d
    apart."""
    r1 = np.asarray(r1, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.arccos(np.clip((d * d + r1 * r1 - r2 * r2) / (2 * d * r1), -1, 1))
        b = np.arccos(np.clip((d * d + r2 * r2 - r1 * r1) / (2 * d * r2), -1, 1))
    lens = (r1 * r1 * (a - np.sin(2 * a) / 2) + r2 * r2 * (b - np.sin(2 * b) / 2))
    return np.where(d >= r1 + r2, 0.0, np.where(d <= np.abs(r1 - r2),
                                                np.pi * np.minimum(r1, r2) ** 2, lens))


def binned_sum(values: np.ndarray, r: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Sum of `values` in each radial bin of r."""
    j = np.digitize(r, edges) - 1
    ok = (j >= 0) & (j < len(edges) - 1)
    return np.bincount(j[ok], weights=values[ok], minlength=len(edges) - 1)


def binned_mean(values: np.ndarray, r: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean of the values of the fibers in each bin (nan for an empty bin)."""
    n = binned_sum(np.ones_like(values), r, edges)
    with np.errstate(invalid="ignore", divide="ignore"):
        return binned_sum(values, r, edges) / n


def areal_density(xi: np.ndarray, r: np.ndarray, edges: np.ndarray, areas: np.ndarray,
                  L_f: float = 1.0) -> np.ndarray:
    """psi(r_j) = (sum over fibers in bin j of xi_f / L_f) / (A_j / L_f^2): dimensionless
    (nan for a bin outside the domain)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return binned_sum(xi / L_f, r, edges) / (areas / L_f ** 2)


def region_mean(profile: np.ndarray, centres: np.ndarray, h: float) -> float:
    """Mean of a profile over the bins with r_j in [0.25 L_f, h] (dpsi_r, |dS/dr|_r)."""
    sel = (centres >= 0.25 - 1e-12) & (centres <= h + 1e-12)
    values = profile[sel]
    return float(np.nanmean(values)) if np.isfinite(values).any() else float("nan")


def gradient_magnitude(S: np.ndarray, dr: float = DR, L_f: float = 1.0) -> np.ndarray:
    """|dS/dr| L_f by central differences over the bins (one-sided at the two ends)."""
    return np.abs(np.gradient(S, dr)) * L_f


# ---------------------------------------------------------------------------- per fiber
def order_parameter(chord: np.ndarray, midpoint: np.ndarray, center) -> np.ndarray:
    """cos(2 phi_f), phi_f the angle between the (deformed) chord and the radial direction at
    the (deformed) chord midpoint: 1 radial, -1 circumferential."""
    radial = midpoint - np.asarray(center, float)
    cross = radial[:, 0] * chord[:, 1] - radial[:, 1] * chord[:, 0]
    dot = (radial * chord).sum(axis=1)
    phi = np.arctan2(cross, dot)
    return np.cos(2 * phi)


def band_mask(midpoints: np.ndarray, a, b, ra: float, rb: float, half_width: float,
              outside: bool = False) -> np.ndarray:
    """Segments whose reference midpoints lie in the band between the inclusions at a and b
    (radii ra, rb): between their surfaces along the line of centres (length
    g = |b - a| - ra - rb) and within half_width of it. outside: the two mirror bands of
    the same size beyond a and beyond b (the control)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = np.hypot(*(b - a))
    e = (b - a) / d
    rel = midpoints - a
    s = rel @ e
    g = d - ra - rb
    across = np.abs(rel[:, 0] * e[1] - rel[:, 1] * e[0]) < half_width
    if outside:
        return across & (((s < -ra) & (s > -ra - g)) | ((s > d + rb) & (s < d + rb + g)))
    return across & (s > ra) & (s < d - rb)


def axis_order(chord: np.ndarray, axis) -> np.ndarray:
    """cos(2 phi_f), phi_f the angle between the (deformed) chord and a fixed axis: 1 along
    it, -1 across."""
    axis = np.asarray(axis, float)
    cross = axis[0] * chord[:, 1] - axis[1] * chord[:, 0]
    return np.cos(2 * np.arctan2(cross, chord @ axis))


def segment_radius(midpoints: np.ndarray, center, radius: float) -> np.ndarray:
    """r_f: distance of each segment's reference midpoint from the inclusion surface (L_f)."""
    return np.hypot(*(midpoints - center).T) - radius


def force_threshold(N: np.ndarray, relative: float, floor: float) -> float:
    """The stated threshold of the force-sign statistics: max(relative max|N|, floor)."""
    return max(relative * float(np.abs(N).max(initial=0.0)), floor)


def tension_fraction(N: np.ndarray, lengths: np.ndarray, mask: np.ndarray,
                     threshold: float) -> float:
    """L_eff / L_t: reference length of the fibers with N_f > threshold over the region's."""
    L_t = lengths[mask].sum()
    return float(lengths[mask & (N > threshold)].sum() / L_t) if L_t > 0 else float("nan")


# ---------------------------------------------------------------------------- material points
def kde_density(points: np.ndarray, weights: np.ndarray, at: np.ndarray,
                bandwidth: float = BANDWIDTH) -> np.ndarray:
    """Gaussian kernel estimate of the fiber length per area (L_f / L_f^2) at `at`: each point
    carries its reference length `weights`; the kernel is cut at KERNEL_CUT bandwidths and
    rescaled to unit mass. The points of `at` are taken KDE_CHUNK at a time: the pairs within
    the cut of a dense contracted network ran to ~6 GB at once."""
    tree = cKDTree(points)
    scale = 2 * np.pi * bandwidth ** 2 * -np.expm1(-0.5 * KERNEL_CUT ** 2)
    rho = np.zeros(len(at))
    for start in range(0, len(at), KDE_CHUNK):
        chunk = at[start:start + KDE_CHUNK]
        pairs = cKDTree(chunk).sparse_distance_matrix(tree, KERNEL_CUT * bandwidth,
                                                      output_type="ndarray")
        k = np.exp(-0.5 * (pairs["v"] / bandwidth) ** 2) / scale
        rho[start:start + len(chunk)] = np.bincount(pairs["i"], weights=k * weights[pairs["j"]],
                                                    minlength=len(chunk))
    return rho


def heterogeneity(points: np.ndarray, u: np.ndarray, inside, box, n: int = GRID) -> float:
    """chi: spectral energy of the fluctuations of the displacement field u of the points.

    u is interpolated (linear, nearest outside the points' hull; nearest everywhere when the
    points have no 2D hull: fewer than 3, or all on one line) on an n x n grid over box =
    (xmin, xmax, ymin, ymax); grid nodes outside the region (inside(x) false) take the
    region's mean. chi = sum over k != 0 of |u_hat(k)|^2 / n^4, summed over both components,
    which by Parseval equals the grid variance of u (L_f^2)."""
    gx, gy = np.meshgrid(np.linspace(box[0], box[1], n), np.linspace(box[2], box[3], n))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    keep = inside(grid)
    chi = 0.0
    spread = points - points.mean(axis=0)
    flat = len(points) < 3 or np.linalg.svd(spread, compute_uv=False)[1] <= 1e-12 * max(
        1.0, float(np.abs(spread).max()))
    for comp in range(u.shape[1]):
        near = griddata(points, u[:, comp], grid, method="nearest")
        values = near.copy() if flat else griddata(points, u[:, comp], grid, method="linear")
        values = np.where(np.isnan(values), near, values)
        values[~keep] = values[keep].mean()
        spectrum = np.abs(np.fft.fft2(values.reshape(n, n))) ** 2 / n ** 4
        chi += float(spectrum.sum() - spectrum[0, 0])
    return chi


def incremental_stiffness(Xi: np.ndarray, W: np.ndarray, min_spacing: float = 0.0):
    """k = d^2 W / d Xi^2 on a sequence of states, by the three-point finite difference on an
    uneven grid (exact for a parabola); nan at the two ends and where neighbouring Xi are
    closer than min_spacing (defects below noise do not define a derivative)."""
    Xi, W = np.asarray(Xi, float), np.asarray(W, float)
    k = np.full(len(Xi), np.nan)
    for i in range(1, len(Xi) - 1):
        h1, h2 = Xi[i] - Xi[i - 1], Xi[i + 1] - Xi[i]
        if min(abs(h1), abs(h2), abs(h1 + h2)) <= min_spacing:
            continue
        k[i] = 2 * (h1 * W[i + 1] - (h1 + h2) * W[i] + h2 * W[i - 1]) / (h1 * h2 * (h1 + h2))
    return k


# ---------------------------------------------------------------------------- saved states
@dataclass
class FiberGeometry:
    """Reference data of a run (DIR/fibers.npz, written by network_run.NetworkModel)."""
    X: np.ndarray             # (blocks, 2) reference position of each dof block
    cell_blocks: np.ndarray   # (cells, k) dof blocks of each cell
    cell_segment: np.ndarray  # (cells,) segment of each cell
    seg_blocks: np.ndarray    # (segments, 2) dof blocks of each segment's end nodes
    seg_length: np.ndarray    # (segments,) reference length
    center: np.ndarray
    radius: float
    domain_size: float
    fiber_length: float
    centers: np.ndarray | None = None   # (k, 2) every inclusion when there are several
    radii: np.ndarray | None = None     # (k,) ... and their radii

    def inclusion_centers(self) -> np.ndarray:
        """(k, 2) every inclusion's centre (the first is the run's `center`)."""
        return np.atleast_2d(self.center if self.centers is None else self.centers)

    def inclusion_radii(self) -> np.ndarray:
        """(k,) every inclusion's radius (runs before inclusion.diameters: all `radius`)."""
        if self.radii is not None:
            return np.asarray(self.radii, float)
        return np.full(len(self.inclusion_centers()), self.radius)

    @classmethod
    def from_arrays(cls, d: dict) -> "FiberGeometry":
        """From the arrays of a fibers.npz (fenics_fiber.files.load_arrays)."""
        return cls(**{k: (float(v) if v.ndim == 0 else v) for k, v in d.items()})

    def __post_init__(self):
        mid = self.X[self.seg_blocks].mean(axis=1)
        self.seg_r = segment_radius(mid, self.center, self.radius)
        self._samples()

    def _samples(self):
        """Material points along every cell at spacing <= SAMPLE_SPACING, with the cell's
        Lagrange basis at each (through the dofs' own positions, so any degree works)."""
        Xc = self.X[self.cell_blocks]                                  # (cells, k, 2)
        a, b = Xc[:, 0], Xc[:, 1]                                      # basix: vertices first
        h = np.hypot(*(b - a).T)
        T = ((Xc - a[:, None]) * (b - a)[:, None]).sum(axis=2) / h[:, None] ** 2   # (cells, k)
        n = int(np.ceil(h.max() / SAMPLE_SPACING))
        t = (np.arange(n) + 0.5) / n
        k = T.shape[1]
        basis = np.ones((len(h), n, k))
        for j in range(k):
            for m in range(k):
                if m != j:
                    basis[:, :, j] *= ((t[None, :] - T[:, m, None])
                                       / (T[:, j, None] - T[:, m, None]))
        self.sample_basis = basis.reshape(-1, k)
        self.sample_blocks = np.repeat(self.cell_blocks, n, axis=0)
        self.sample_X = (a[:, None] + t[None, :, None] * (b - a)[:, None]).reshape(-1, 2)
        self.sample_weight = np.repeat(h / n, n)
        self.sample_r = np.hypot(*(self.sample_X - self.center).T) - self.radius

    def sample_displacement(self, w: np.ndarray) -> np.ndarray:
        """Displacement (sample points, 2) of the material sample points in state w."""
        u = w.reshape(-1, 3)[:, :2]
        return np.einsum("pk,pkd->pd", self.sample_basis, u[self.sample_blocks])


@dataclass
class FiberState:
    """One saved state (DIR/states/BRANCH/*.npz): dof vector w and per-segment xi, N, W."""
    w: np.ndarray
    xi: np.ndarray
    N: np.ndarray
    energy: np.ndarray

    @classmethod
    def from_arrays(cls, d: dict) -> "FiberState":
        """From the arrays of a saved state (fenics_fiber.files.load_arrays)."""
        return cls(d["w"], d["xi"], d["N"], d["energy"])

    def chords(self, geo: FiberGeometry):
        """Deformed chord vector and chord midpoint of every segment."""
        ends = geo.X[geo.seg_blocks] + self.w.reshape(-1, 3)[geo.seg_blocks, :2]
        return ends[:, 1] - ends[:, 0], ends.mean(axis=1)

    def chord_angles(self, geo: FiberGeometry):
        """(reference, deformed) chord angle of every segment, rad from +x in (-pi, pi]."""
        ref = geo.X[geo.seg_blocks[:, 1]] - geo.X[geo.seg_blocks[:, 0]]
        chord, _ = self.chords(geo)
        return np.arctan2(ref[:, 1], ref[:, 0]), np.arctan2(chord[:, 1], chord[:, 0])
