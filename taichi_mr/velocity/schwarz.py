"""Domain-decomposed velocity solves: overlapping subdomains and the Schwarz iteration.

Each :class:`Subdomain` is a region of its own lattice (a :class:`Region`, a rectangle of
nodes: spacing h, origin of node (0, 0), shape; or an :class:`Annulus`) with a fast local
solver of -Laplace(psi) = omega on it:

- :class:`FreeSpacePatch`, the unbounded FFT solve (the outermost domain; it takes no
  boundary data);
- :class:`DirichletPatch`, a sine-transform solve (five-point or Mehrstellen) with psi
  given on the patch's boundary nodes;
- :class:`AnnulusPatch`, a polar Dirichlet solve on an :class:`Annulus` (the polar
  lattice of a :class:`~taichi_mr.lattice.mapping.Polar` map), psi given on its circles;
- :class:`SplitPatch`, psi = Phi + phi for a nested level: Phi the free-space potential of
  the level's own source chi omega, where omega is the patch's vorticity extended by a
  halo (the level's own values where it has them, the parent's interpolated beyond) and
  chi a window, 1 on the patch, falling smoothly to 0 across the halo; phi the harmonic
  rest, from its boundary values by the Mehrstellen sine transform (sixth order on
  harmonic functions). The boundary values of phi are the parent's psi less the
  parent's own potential of chi omega_parent (a free-space solve on the parent's lattice
  around the patch): linearity cancels whatever the parent's lattice makes of the
  vorticity inside the patch, so a child does not inherit its parent's under-resolution.
  What is left, the potential of (1 - chi) times the parent's vorticity, is smooth and
  harmonic in the patch; its accuracy is set by how well the parent resolves the window
  (the halo width, in parent spacings).

The boundary nodes of a Dirichlet patch take their data from another subdomain whose
interior contains them (the finest one; ties go to the one they lie deepest in), by
sixth-order Lagrange interpolation (injection where the nodes coincide), or, where no
subdomain contains them, from the outer boundary data. The Schwarz iteration
(:func:`schwarz_solve`) alternates the local solves (multiplicative: each subdomain in
turn takes the newest data of the others) or runs them all from the previous iterate
(additive) until the change of psi at the exchanged nodes, which lie in the overlaps,
falls below a tolerance relative to max |psi|. For two subdomains the error contracts by
a factor rho per multiplicative iteration (by sqrt(rho) per additive one); rho falls
with the overlap width delta like exp(-2 pi delta / H) across a strip of height H.

:func:`solve_nested` is the entry point for nested levels (the AMR hierarchy): level 0
unbounded, each finer level a patch, or several disjoint patches, inside the previous
one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import numpy as np
import scipy.fft as sfft
import scipy.sparse as sparse
from scipy.spatial import cKDTree
from scipy.special import erfc

from ..errors import NumericalError, SceneError
from ..lattice.mapping import Polar
from .dirichlet import AnnulusSolver, DirichletSolver, first_derivative
from .freespace import FreeSpaceSolver

INTERPOLATION_ORDER = 6      # Lagrange points per axis for data passed between lattices
DERIVATIVE_ACCURACY = 8      # finite-difference order of the velocity of Dirichlet patches
EDGE_TOLERANCE = 1e-8        # vorticity allowed on the coarse level's edge, of its maximum
TAPER_STEEPNESS = 8.5       # erfc(8.5 / 2) / 2 = 9e-10 at the ends of the taper
_COINCIDE = 1e-9             # a node within this many spacings of another is the same node
KERNEL_CACHE = 32            # free-space kernels kept (per spacing and box shape)


@dataclass(frozen=True)
class Region:
    """A rectangle of nodes of a lattice: spacing ``h``, node (0, 0) at ``origin``, ``shape``
    nodes (axis 0 is x, axis 1 is y)."""

    h: float
    origin: tuple
    shape: tuple

    @property
    def x(self) -> np.ndarray:
        return self.origin[0] + self.h * np.arange(self.shape[0])

    @property
    def y(self) -> np.ndarray:
        return self.origin[1] + self.h * np.arange(self.shape[1])

    @property
    def upper(self) -> tuple:
        """Coordinates of the last node."""
        return (self.origin[0] + self.h * (self.shape[0] - 1),
                self.origin[1] + self.h * (self.shape[1] - 1))

    def ring(self) -> np.ndarray:
        """Boolean (nx, ny) mask of the boundary nodes."""
        mask = np.zeros(self.shape, dtype=bool)
        mask[[0, -1], :] = True
        mask[:, [0, -1]] = True
        return mask

    def nodes(self, mask: np.ndarray) -> np.ndarray:
        """(n, 2) coordinates of the nodes selected by ``mask``."""
        i, j = np.nonzero(mask)
        return np.stack([self.origin[0] + self.h * i, self.origin[1] + self.h * j], axis=1)

    def depth(self, points: np.ndarray) -> np.ndarray:
        """Distance of each point inside the rectangle to its edge (negative outside)."""
        (x0, y0), (x1, y1) = self.origin, self.upper
        px, py = points[:, 0], points[:, 1]
        return np.minimum.reduce([px - x0, x1 - px, py - y0, y1 - py])

    def weights(self, points: np.ndarray):
        """Sparse Lagrange weights (per axis) of the (n, 2) ``points`` from the nodes."""
        return (lagrange_matrix(self.origin[0], self.h, self.shape[0], points[:, 0]),
                lagrange_matrix(self.origin[1], self.h, self.shape[1], points[:, 1]))

    def grown(self, nodes: int) -> Region:
        """The rectangle with ``nodes`` more nodes on every side."""
        return Region(self.h, (self.origin[0] - nodes * self.h, self.origin[1] - nodes * self.h),
                      (self.shape[0] + 2 * nodes, self.shape[1] + 2 * nodes))

    def describe(self) -> str:
        (x0, y0), (x1, y1) = self.origin, self.upper
        return f"h = {self.h:.4g}, [{x0:.4g}, {x1:.4g}] x [{y0:.4g}, {y1:.4g}]"


@dataclass(frozen=True)
class Annulus:
    """The polar lattice of a :class:`~taichi_mr.lattice.mapping.Polar` map: nodes uniform
    in its reference coordinates, rho_i = rho_0 + drho i (i < shape[0], the last on the
    outer circle) and theta_j = 2 pi j / shape[1], so at radii r_i = R(rho_i) (uniform, or
    stretched geometrically by a log-polar map); ``h`` is the mean radial spacing."""

    mapping: Polar
    shape: tuple

    @property
    def h(self) -> float:
        inner, outer = self.radii[[0, -1]]
        return (outer - inner) / (self.shape[0] - 1)

    @property
    def reference_radii(self) -> np.ndarray:
        """rho_i, uniform."""
        (first, last), _ = self.mapping.reference_box
        return np.linspace(first, last, self.shape[0])

    @property
    def radii(self) -> np.ndarray:
        """r_i = R(rho_i)."""
        return self.mapping.radius(self.reference_radii)[0]

    @property
    def angles(self) -> np.ndarray:
        return 2 * np.pi * np.arange(self.shape[1]) / self.shape[1]

    def ring(self) -> np.ndarray:
        """Boolean (nr, ntheta) mask of the nodes on the two circles."""
        mask = np.zeros(self.shape, dtype=bool)
        mask[[0, -1], :] = True
        return mask

    def nodes(self, mask: np.ndarray) -> np.ndarray:
        i, j = np.nonzero(mask)
        return self.mapping.forward(np.stack([self.reference_radii[i], self.angles[j]], axis=1))

    def depth(self, points: np.ndarray) -> np.ndarray:
        """Radial distance of each point inside the annulus to its circles (negative
        outside)."""
        r = np.hypot(*(np.asarray(points) - self.mapping.center).T)
        inner, outer = self.radii[[0, -1]]
        return np.minimum(r - inner, outer - r)

    def weights(self, points: np.ndarray):
        """Sparse Lagrange weights in rho and, periodic, in theta of the (n, 2) ``points``."""
        reference = self.mapping.inverse(points)
        nr, ntheta = self.shape
        k = INTERPOLATION_ORDER
        step = 2 * np.pi / ntheta
        rho = self.reference_radii
        wr = lagrange_matrix(rho[0], rho[1] - rho[0], nr, reference[:, 0])
        around = lagrange_matrix(-k * step, step, ntheta + 2 * k, reference[:, 1]).tocoo()
        wt = sparse.csr_matrix((around.data, (around.row, (around.col - k) % ntheta)),
                               shape=(len(points), ntheta))
        return wr, wt

    def describe(self) -> str:
        inner, outer = self.radii[[0, -1]]
        return (f"annulus {inner:.4g} <= r <= {outer:.4g} about ({self.mapping.center[0]:.4g}, "
                f"{self.mapping.center[1]:.4g}), mean dr = {self.h:.4g}")


def lagrange_matrix(x0: float, h: float, n: int, targets: np.ndarray,
                    order: int = INTERPOLATION_ORDER) -> sparse.csr_matrix:
    """Sparse (len(targets), n) weights of ``order``-point Lagrange interpolation from the
    nodes x0 + h k, k < n, to ``targets`` inside them (centred stencils, shifted inwards
    near the ends; exact injection at coinciding nodes)."""
    targets = np.asarray(targets, dtype=float)
    t = (targets - x0) / h
    nearest = np.rint(t)
    coincide = np.abs(t - nearest) < _COINCIDE
    outside = (t < -_COINCIDE) | (t > n - 1 + _COINCIDE)
    if outside.any() or n < order:
        raise SceneError(f"a point at {targets[outside][0] if outside.any() else x0:.4g} cannot "
                         f"be interpolated ({order} points) from the lattice [{x0:.4g}, "
                         f"{x0 + h * (n - 1):.4g}] of {n} nodes: it must lie inside.")
    centred = np.clip(np.floor(t).astype(int) - (order // 2 - 1), 0, n - order)
    base = np.where(coincide, nearest.astype(int), centred)
    columns = np.where(coincide[:, None], base[:, None], base[:, None] + np.arange(order))
    weights = np.zeros(columns.shape)
    weights[coincide, 0] = 1.0
    between = ~coincide
    offset = t[between] - base[between]
    for m in range(order):
        w = np.ones(len(offset))
        for k in range(order):
            if k != m:
                w *= (offset - k) / (m - k)
        weights[between, m] = w
    rows = np.repeat(np.arange(len(t)), order)
    return sparse.csr_matrix((weights.ravel(), (rows, columns.ravel())), shape=(len(t), n))


def interpolate_grid(region: Region, values: np.ndarray, x: np.ndarray,
                     y: np.ndarray) -> np.ndarray:
    """``values`` on the nodes of ``region`` interpolated to the grid x (m) by y (k): (m, k)."""
    wx = lagrange_matrix(region.origin[0], region.h, region.shape[0], x)
    wy = lagrange_matrix(region.origin[1], region.h, region.shape[1], y)
    return np.asarray(wx @ (wy @ values.T).T)


def interpolate_points(region, values: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``values`` on the nodes of ``region`` interpolated to the (n, 2) ``points``."""
    wx, wy = region.weights(points)
    return np.asarray(wy.multiply(wx @ values).sum(axis=1)).ravel()


def _loaded_solver(h: float, omega: np.ndarray, workers: int):
    """A free-space solver of spacing ``h`` and its workspace holding ``omega``."""
    solver = FreeSpaceSolver(h, workers=workers, cache_size=KERNEL_CACHE)
    work = solver.workspace(*omega.shape)
    work[...] = omega
    return solver, work


def _free_streamfunction(h: float, omega: np.ndarray, workers: int) -> np.ndarray:
    """psi of ``omega`` on its own nodes, unbounded."""
    nx, ny = omega.shape
    solver, work = _loaded_solver(h, omega, workers)
    return solver.streamfunction(work, nx, ny)[:nx, :ny].copy()


def free_space(h: float, omega: np.ndarray, workers: int):
    """(psi, u, v) of ``omega`` on its own nodes, unbounded."""
    nx, ny = omega.shape
    solver, work = _loaded_solver(h, omega, workers)
    psi = solver.streamfunction(work, nx, ny)[:nx, :ny].copy()
    u, v = solver.velocity(work, nx, ny)
    return psi, u[:nx, :ny].copy(), v[:nx, :ny].copy()


def _gradient_velocity(psi: np.ndarray, h: float):
    """(d psi/dy, -d psi/dx) by finite differences."""
    return (first_derivative(psi, h, axis=1, accuracy=DERIVATIVE_ACCURACY),
            -first_derivative(psi, h, axis=0, accuracy=DERIVATIVE_ACCURACY))


class FreeSpacePatch:
    """The unbounded solve of a region's vorticity (Vico-Greengard-Ferrando FFT)."""

    needs_boundary = False

    def __init__(self, region: Region, omega: np.ndarray, workers: int = 1):
        self._psi, self._u, self._v = free_space(region.h, omega, workers)

    def solve(self, boundary: np.ndarray | None = None) -> np.ndarray:
        """psi on the region's nodes (no boundary data is taken)."""
        return self._psi

    def velocity(self, psi: np.ndarray):
        """(u, v) on the region's nodes (spectral)."""
        return self._u, self._v


class DirichletPatch:
    """A sine-transform Dirichlet solve of the region's vorticity (``order`` 2 or 4)."""

    needs_boundary = True

    def __init__(self, region: Region, omega: np.ndarray, order: int = 4, workers: int = 1):
        self.h = region.h
        self.omega = omega
        self._solver = DirichletSolver(region.h, *region.shape, order=order, workers=workers)

    def solve(self, boundary: np.ndarray) -> np.ndarray:
        """psi on the region's nodes for Dirichlet data on the boundary nodes of ``boundary``."""
        return self._solver.solve(self.omega, boundary)

    def velocity(self, psi: np.ndarray):
        """(u, v) by eighth-order finite differences of psi."""
        return _gradient_velocity(psi, self.h)


class SplitPatch:
    """psi = Phi + phi on a region: Phi the free-space potential of ``source`` (on the region
    grown by ``halo`` nodes), phi harmonic with the boundary data less ``offset`` (the
    donor's share of ``source``), by the Mehrstellen sine transform (sixth order)."""

    needs_boundary = True

    def __init__(self, region: Region, source: np.ndarray, halo: int, offset: np.ndarray,
                 workers: int = 1):
        self.h = region.h
        inner = (slice(halo, halo + region.shape[0]), slice(halo, halo + region.shape[1]))
        self._phi0, u, v = (a[inner].copy() for a in free_space(region.h, source, workers))
        self._phi0_velocity = (u, v)
        self._offset = offset
        self._harmonic = DirichletSolver(region.h, *region.shape, order=4, workers=workers)
        self._zero = np.zeros(region.shape)

    def solve(self, boundary: np.ndarray) -> np.ndarray:
        """psi on the region's nodes for Dirichlet data on the boundary nodes of ``boundary``."""
        return self._phi0 + self._harmonic.solve(self._zero, boundary - self._offset)

    def velocity(self, psi: np.ndarray):
        """(u, v): spectral for Phi, eighth-order finite differences for phi."""
        du, dv = _gradient_velocity(psi - self._phi0, self.h)
        return self._phi0_velocity[0] + du, self._phi0_velocity[1] + dv


class AnnulusPatch:
    """A polar Dirichlet solve of the vorticity on an :class:`Annulus` (spectral in theta,
    second order in r), psi given on its two circles."""

    needs_boundary = True

    def __init__(self, region: Annulus, omega: np.ndarray):
        self.region = region
        self.omega = omega
        self._solver = AnnulusSolver(region.radii, region.shape[1])

    def solve(self, boundary: np.ndarray) -> np.ndarray:
        """psi on the annulus' nodes for Dirichlet data on the circles of ``boundary``."""
        return self._solver.solve(self.omega, boundary)

    def velocity(self, psi: np.ndarray):
        """Cartesian (u, v) on the annulus' nodes: u_r = dpsi/dtheta / r (spectral),
        u_theta = -dpsi/dr (eighth-order differences in rho, over dR/drho)."""
        ntheta = self.region.shape[1]
        m = np.arange(ntheta // 2 + 1)
        if ntheta % 2 == 0:
            m[-1] = 0                  # no Nyquist derivative
        u_r = sfft.irfft(1j * m * sfft.rfft(psi, axis=1), n=ntheta, axis=1)
        u_r /= self.region.radii[:, None]
        rho = self.region.reference_radii
        stretch = self.region.mapping.radius(rho)[1][:, None]
        u_theta = -first_derivative(psi, rho[1] - rho[0], axis=0,
                                    accuracy=DERIVATIVE_ACCURACY) / stretch
        c, s = np.cos(self.region.angles), np.sin(self.region.angles)
        return u_r * c - u_theta * s, u_r * s + u_theta * c


@dataclass
class Subdomain:
    """A region of a lattice with its local solver; ``name`` appears in messages."""

    region: Region
    local: object
    name: str = ""


@dataclass
class _Donor:
    index: int            # the subdomain giving the data
    nodes: np.ndarray     # positions in the receiver's boundary-node list
    wx: sparse.csr_matrix
    wy: sparse.csr_matrix


@dataclass
class _Receiver:
    mask: np.ndarray                       # boundary nodes of the receiver
    donors: list
    outer: np.ndarray                      # positions taking outer data
    outer_values: np.ndarray
    interface: np.ndarray                  # coordinates of the exchanged boundary nodes


@dataclass
class SchwarzResult:
    """What a Schwarz solve returns: psi per subdomain, the residual history (the change of
    psi at the exchanged overlap nodes per iteration, relative to max |psi|), whether it
    converged, and the exchanged data (for a warm start)."""

    streamfunctions: list
    residuals: list
    converged: bool
    interface: list

    @property
    def schwarz_iterations(self) -> int:
        """Number of iterations run."""
        return len(self.residuals)

    @property
    def schwarz_residual(self) -> float:
        """The last residual."""
        return self.residuals[-1] if self.residuals else 0.0


def geometric_rate(residuals: Sequence[float], skip: int = 2) -> float:
    """Contraction factor per iteration, fitted by least squares to log(residual) after the
    first ``skip`` iterations (zero residuals are left out)."""
    r = np.asarray(residuals[skip:], dtype=float)
    k = np.arange(len(r))[r > 0]
    if len(k) < 3:
        raise ValueError("a rate needs at least three nonzero residuals")
    slope = np.polyfit(k, np.log(r[r > 0]), 1)[0]
    return float(np.exp(slope))


def _label(subdomains, i) -> str:
    return subdomains[i].name or f"subdomain {i}"


def _couple(subdomains: Sequence[Subdomain], boundary, min_overlap: float) -> list:
    """For each subdomain, where its boundary data come from; checks coverage and overlaps."""
    receivers = []
    for i, sub in enumerate(subdomains):
        if not sub.local.needs_boundary:
            receivers.append(None)
            continue
        mask = sub.region.ring()
        points = sub.region.nodes(mask)
        best = np.full(len(points), -1)
        best_h = np.full(len(points), np.inf)
        best_depth = np.zeros(len(points))
        for j, other in enumerate(subdomains):
            if j == i:
                continue
            depth = other.region.depth(points)
            better = (depth > _COINCIDE * other.region.h) & (
                (other.region.h < best_h * (1 - 1e-12))
                | ((np.abs(other.region.h - best_h) <= 1e-12 * best_h) & (depth > best_depth)))
            best = np.where(better, j, best)
            best_h = np.where(better, other.region.h, best_h)
            best_depth = np.where(better, depth, best_depth)
        outer = np.nonzero(best < 0)[0]
        if len(outer) and boundary is None:
            raise SceneError(f"{len(outer)} boundary nodes of {_label(subdomains, i)} "
                             f"({sub.region.describe()}) lie in no other subdomain and no outer "
                             "boundary data were given: the subdomains do not cover the domain.")
        outer_values = (np.asarray(boundary(points[outer, 0], points[outer, 1]), dtype=float)
                        if len(outer) else np.zeros(0))
        donors = []
        for j in np.unique(best[best >= 0]):
            nodes = np.nonzero(best == j)[0]
            region = subdomains[j].region
            donors.append(_Donor(int(j), nodes, *region.weights(points[nodes])))
        receivers.append(_Receiver(mask, donors, outer, outer_values,
                                   points[best >= 0]))
    donors = {d.index for r in receivers if r is not None for d in r.donors}
    for i, receiver in enumerate(receivers):
        if len(subdomains) > 1 and receiver is not None and not receiver.donors \
                and i not in donors:
            raise SceneError(f"{_label(subdomains, i)} ({subdomains[i].region.describe()}) "
                             "overlaps no other subdomain.")
    _check_overlaps(subdomains, receivers, min_overlap)
    return receivers


def _check_overlaps(subdomains, receivers, min_overlap: float):
    """Each exchange's overlap: the distance from the receiving nodes to where the donor
    itself takes data (its exchanged nodes, or the edge of an unbounded box)."""
    for i, receiver in enumerate(receivers):
        if receiver is None:
            continue
        points = subdomains[i].region.nodes(receiver.mask)
        for donor in receiver.donors:
            region = subdomains[donor.index].region
            theirs = receivers[donor.index]
            if theirs is None:
                width = region.depth(points[donor.nodes]).min()
            elif len(theirs.interface):
                width = cKDTree(theirs.interface).query(points[donor.nodes])[0].min()
            else:
                continue
            if width <= min_overlap:
                raise SceneError(
                    f"the overlap of {_label(subdomains, i)} with {_label(subdomains, donor.index)}"
                    f" is {width:.4g} ({width / subdomains[i].region.h:.3g} h), not wider than the "
                    f"required {min_overlap:.4g} (the kernel support): widen the overlap.")


def _gather(receiver: _Receiver, psi: list) -> np.ndarray:
    """The receiver's boundary data from the current psi of its donors: an array of its
    shape whose boundary nodes hold the data."""
    values = np.empty(int(receiver.mask.sum()))
    values[receiver.outer] = receiver.outer_values
    for donor in receiver.donors:
        values[donor.nodes] = np.asarray(
            donor.wy.multiply(donor.wx @ psi[donor.index]).sum(axis=1)).ravel()
    data = np.zeros(receiver.mask.shape)
    data[receiver.mask] = values
    return data


MODES = ("multiplicative", "additive")


def schwarz_solve(subdomains: Sequence[Subdomain],
                  boundary: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None, *,
                  mode: str = "multiplicative", tol: float = 1e-8, max_iterations: int = 100,
                  min_overlap: float = 0.0, initial: SchwarzResult | None = None
                  ) -> SchwarzResult:
    """Overlapping Schwarz iteration over ``subdomains`` (solved in the given order in the
    multiplicative mode), with outer Dirichlet data ``boundary(x, y)`` where no subdomain
    gives it, until the relative change of psi at the exchanged nodes is <= ``tol``.

    Raises SceneError for overlaps not wider than ``min_overlap`` or uncovered boundary
    nodes, and NumericalError when the iteration diverges (the change grows three times
    in a row, or is not finite) or has not converged in ``max_iterations``. ``initial``, a
    previous result on the same subdomains, warm-starts the iteration.
    """
    if mode not in MODES:
        raise SceneError(f"unknown Schwarz mode {mode!r}; known: {', '.join(MODES)}.")
    receivers = _couple(subdomains, boundary, min_overlap)
    shapes = [sub.region.shape for sub in subdomains]
    if initial is not None:
        if [p.shape for p in initial.streamfunctions] != shapes:
            raise SceneError("the warm start comes from other subdomains than these.")
        psi = [p.copy() for p in initial.streamfunctions]
        data = list(initial.interface)
    else:
        psi = [np.zeros(shape) for shape in shapes]
        data = [None] * len(subdomains)
    residuals = []
    solved = [False] * len(subdomains)          # solved in this call
    valued = [initial is not None] * len(subdomains)   # holds a psi to give as data
    for _ in range(max_iterations):
        if mode == "additive":
            fresh = [None if r is None else _gather(r, psi)
                     for i, r in enumerate(receivers)]
            fresh_ready = [r is None or all(valued[d.index] for d in r.donors)
                           for r in receivers]
        change, ready = 0.0, True
        for i, receiver in enumerate(receivers):
            if receiver is None:
                if not solved[i]:
                    psi[i] = subdomains[i].local.solve(None)
                    solved[i] = valued[i] = True
                continue
            if mode == "additive":
                new, ready = fresh[i], ready and fresh_ready[i]
            else:
                ready = ready and all(valued[d.index] for d in receiver.donors)
                new = _gather(receiver, psi)
            old = 0.0 if data[i] is None else data[i]
            change = max(change, np.abs(new - old).max())
            if solved[i] and np.array_equal(new, old):
                continue
            data[i] = new
            psi[i] = subdomains[i].local.solve(new)
            solved[i] = valued[i] = True
        scale = max(np.abs(p).max() for p in psi)
        residuals.append(change / scale if scale > 0 else change)
        if not np.isfinite(residuals[-1]):
            raise NumericalError(f"the Schwarz iteration produced a non-finite streamfunction "
                                 f"at iteration {len(residuals)}.")
        if ready and residuals[-1] <= tol:
            return SchwarzResult(psi, residuals, True, data)
        if len(residuals) >= 4 and all(residuals[-k] > residuals[-k - 1] for k in (1, 2, 3)):
            raise NumericalError(f"the Schwarz iteration diverges: the change in the overlaps "
                                 f"grew from {residuals[-4]:.3g} to {residuals[-1]:.3g} over "
                                 "three iterations.")
    raise NumericalError(f"the Schwarz iteration did not converge in {max_iterations} "
                         f"iterations (residual {residuals[-1]:.3g} > tol {tol:.3g}).")


def _overlap_columns(split: int, overlap: int) -> tuple:
    """First and last node column shared by the two halves of :func:`side_by_side`."""
    return split - overlap // 2, split + overlap - overlap // 2


def side_by_side(region: Region, omega: np.ndarray, split: int, overlap: int,
                 order: int = 4) -> list:
    """Two Dirichlet subdomains of ``region`` (``omega`` on its nodes), left and right of
    node column ``split`` of axis 0, overlapping by ``overlap`` node spacings."""
    lo, hi = _overlap_columns(split, overlap)
    if overlap < 1 or lo < 1 or hi > region.shape[0] - 2:
        raise SceneError(f"an overlap of {overlap} nodes about column {split} does not fit "
                         f"in {region.shape[0]} columns.")
    subdomains = []
    for name, (a, b) in (("left", (0, hi)), ("right", (lo, region.shape[0] - 1))):
        part = Region(region.h, (region.origin[0] + a * region.h, region.origin[1]),
                      (b - a + 1, region.shape[1]))
        subdomains.append(Subdomain(part, DirichletPatch(part, omega[a:b + 1].copy(), order),
                                    name))
    return subdomains


def side_by_side_rate(region: Region, split: int, overlap: int, order: int = 4) -> float:
    """Predicted multiplicative contraction factor of :func:`side_by_side`: the slowest
    discrete mode sin(pi j / (ny-1)) is discrete-harmonic in x as sinh(mu i), cosh mu =
    2 - c (five-point) or (5 - 2c) / (2 + c) (Mehrstellen), c = cos(pi / (ny-1))."""
    c = np.cos(np.pi / (region.shape[1] - 1))
    mu = np.arccosh(2 - c if order == 2 else (5 - 2 * c) / (2 + c))
    n = region.shape[0] - 1
    a, b = _overlap_columns(split, overlap)
    return float(np.sinh(mu * a) * np.sinh(mu * (n - b))
                 / (np.sinh(mu * b) * np.sinh(mu * (n - a))))


class Level(NamedTuple):
    """One nested level: spacing, origin (x0, y0) of its patch's node (0, 0), and vorticity
    on the patch's nodes grown by ``halo`` nodes on every side (the level's own values in
    its overlap with the parent; 0: on the patch only)."""

    h: float
    origin: tuple
    omega: np.ndarray
    halo: int = 0

    @property
    def region(self) -> Region:
        """The patch."""
        nx, ny = self.omega.shape
        return Region(self.h, self.origin, (nx - 2 * self.halo, ny - 2 * self.halo))

    def grown(self, nodes: int) -> np.ndarray:
        """The level's own vorticity on its patch grown by min(nodes, halo) nodes."""
        cut = self.halo - min(nodes, self.halo)
        return self.omega[cut:self.omega.shape[0] - cut, cut:self.omega.shape[1] - cut]


def taper(t: np.ndarray) -> np.ndarray:
    """Smooth step from 0 (t <= 0) to 1 (t >= 1): an error function whose ends are within
    1e-9 of 0 and 1, so its spectrum decays like a Gaussian."""
    t = np.clip(np.asarray(t, dtype=float), 0.0, 1.0)
    return 0.5 * erfc(TAPER_STEEPNESS * (0.5 - t))


def window(region: Region, halo: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The window on the grid x by y that is 1 on ``region`` and falls smoothly to 0 across
    a halo of ``halo`` of its nodes."""
    width = halo * region.h
    (x0, y0), (x1, y1) = region.origin, region.upper
    wx = taper((np.minimum(x - x0, x1 - x) + width) / width)
    wy = taper((np.minimum(y - y0, y1 - y) + width) / width)
    return wx[:, None] * wy[None, :]


def _split_patch(region, level, parent_region, parent_omega, halo, workers):
    """A SplitPatch whose source is the level's vorticity with a halo, its own where it has
    one and the parent's (interpolated) beyond, windowed; its offset removes the parent's
    own version of that source."""
    extended = region.grown(halo)
    own = level.grown(halo)
    if own.shape == extended.shape:
        values = own.copy()
    else:
        values = interpolate_grid(parent_region, parent_omega, extended.x, extended.y)
        k = halo - level.halo
        values[k:k + own.shape[0], k:k + own.shape[1]] = own
    source = values * window(region, halo, extended.x, extended.y)
    hp = parent_region.h
    lo = np.floor((np.array(extended.origin) - parent_region.origin) / hp).astype(int) - 1
    hi = np.ceil((np.array(extended.upper) - parent_region.origin) / hp).astype(int) + 2
    lo, hi = np.maximum(lo, 0), np.minimum(hi, parent_region.shape)
    box = Region(hp, tuple(np.array(parent_region.origin) + hp * lo), tuple(hi - lo))
    parent_share = parent_omega[lo[0]:hi[0], lo[1]:hi[1]] * window(region, halo, box.x, box.y)
    offset = np.zeros(region.shape)
    ring = region.ring()
    psi = _free_streamfunction(hp, np.ascontiguousarray(parent_share), workers)
    offset[ring] = interpolate_points(box, psi, region.nodes(ring))
    return SplitPatch(region, source, halo, offset, workers)


PATCH_SOLVERS = {
    "split": _split_patch,
    "mehrstellen": lambda region, level, *_args, workers: DirichletPatch(region, level.grown(0),
                                                                         4, workers),
    "five-point": lambda region, level, *_args, workers: DirichletPatch(region, level.grown(0),
                                                                        2, workers),
}


def _as_level(level, n: int) -> Level:
    """A checked :class:`Level` of tier ``n`` from ``(h, origin, omega[, halo])``."""
    h, origin, omega, *rest = level
    halo = int(rest[0]) if rest else 0
    omega = np.ascontiguousarray(omega, dtype=float)
    if halo < 0 or (n == 0 and halo):
        raise SceneError(f"level {n}: a halo of {halo} nodes is given, but level 0 takes "
                         "none and a finer level a halo >= 0.")
    if omega.ndim != 2 or min(omega.shape) < 3 + 2 * halo:
        raise SceneError(f"level {n}: omega must be a 2D array of at least 3 x 3 nodes "
                         f"beyond its halo of {halo}, not of shape {omega.shape}.")
    if not np.all(np.isfinite(omega)):
        raise SceneError(f"level {n}: omega is not finite everywhere.")
    if not h > 0:
        raise SceneError(f"level {n}: the spacing h must be positive, not {h!r}.")
    return Level(float(h), (float(origin[0]), float(origin[1])), omega, halo)


def _is_patch(entry) -> bool:
    """Whether ``entry`` is one patch ``(h, origin, omega[, halo])`` rather than a list."""
    return len(entry) > 0 and np.isscalar(entry[0])


def _as_tiers(levels) -> list:
    """The levels as tiers of patches: level n is one patch or a list of patches."""
    tiers = []
    for n, entry in enumerate(levels):
        patches = [entry] if _is_patch(entry) else list(entry)
        if not patches:
            raise SceneError(f"level {n} has no patch.")
        if n == 0 and len(patches) > 1:
            raise SceneError("level 0 is one unbounded patch holding all the vorticity, "
                             f"not {len(patches)}.")
        tiers.append([_as_level(patch, n) for patch in patches])
    if not tiers:
        raise SceneError("solve_nested needs at least one level.")
    return tiers


def _parent(region: Region, parents: list, n: int, k: int) -> int:
    """The patch of level n - 1 that holds patch k of level n strictly inside it."""
    corners = np.array([region.origin, region.upper])
    for j, parent in enumerate(parents):
        if region.h < parent.h and parent.depth(corners).min() > 0:
            return j
    where = f"level {n}" + (f" patch {k}" if k else "")
    raise SceneError(f"{where} ({region.describe()}) is not a finer patch strictly inside "
                     f"a patch of level {n - 1} ({'; '.join(p.describe() for p in parents)}).")


def solve_nested(levels, *, patch_solver: str = "split", halo: int = 48,
                 min_overlap: float = 0.0, mode: str = "multiplicative", tol: float = 1e-10,
                 max_iterations: int = 20, initial: SchwarzResult | None = None,
                 workers: int = 1):
    """Velocity on nested levels. Each level is one patch ``(h, (x0, y0), omega)`` with
    omega on its nodes (or a :class:`Level` with a halo of its own vorticity), or a list
    of such patches of one spacing (disjoint patches of one level): level 0 is one
    unbounded patch that holds all the vorticity, every patch of a further level is finer
    than and strictly inside a patch of the previous level, its parent. Returns
    (velocities, SchwarzResult), velocities shaped like ``levels``: (u, v) on the nodes
    of each patch given alone, a list of them for a level given as a list.

    ``patch_solver`` names the finer levels' local solver (:data:`PATCH_SOLVERS`: "split"
    with a ``halo`` of parent vorticity, or a plain "mehrstellen" / "five-point" Dirichlet
    solve); ``min_overlap`` is the least margin between a patch and its parent's edge.
    """
    tiers = _as_tiers(levels)
    if patch_solver not in PATCH_SOLVERS:
        raise SceneError(f"unknown patch solver {patch_solver!r}; known: "
                         f"{', '.join(PATCH_SOLVERS)}.")
    coarse = tiers[0][0]
    edge = np.abs(coarse.omega[coarse.region.ring()]).max()
    if edge > EDGE_TOLERANCE * np.abs(coarse.omega).max():
        raise SceneError(f"the vorticity reaches the edge of level 0 (|omega| = "
                         f"{edge / np.abs(coarse.omega).max():.2g} of its maximum there): "
                         "level 0 must cover all the vorticity.")
    subdomains = [Subdomain(coarse.region, FreeSpacePatch(coarse.region, coarse.omega, workers),
                            "level 0")]
    for n in range(1, len(tiers)):
        parents = [lv.region for lv in tiers[n - 1]]
        for k, level in enumerate(tiers[n]):
            region = level.region
            j = _parent(region, parents, n, k)
            parent = parents[j]
            grown = region.grown(halo)
            name = f"level {n}" + (f" patch {k}" if len(tiers[n]) > 1 else "")
            if patch_solver == "split" and \
                    parent.depth(np.array([grown.origin, grown.upper])).min() < 0:
                raise SceneError(
                    f"{name} needs a halo of {halo} of its nodes inside level {n - 1} "
                    f"({parent.describe()}), but reaches [{grown.origin[0]:.4g}, "
                    f"{grown.upper[0]:.4g}] x [{grown.origin[1]:.4g}, {grown.upper[1]:.4g}]: "
                    "leave a wider margin or a smaller halo.")
            local = PATCH_SOLVERS[patch_solver](region, level, parent, tiers[n - 1][j].grown(0),
                                                halo, workers=workers)
            subdomains.append(Subdomain(region, local, name))
    result = schwarz_solve(subdomains, mode=mode, tol=tol, max_iterations=max_iterations,
                           min_overlap=min_overlap, initial=initial)
    flat = iter([sub.local.velocity(psi)
                 for sub, psi in zip(subdomains, result.streamfunctions)])
    velocities = [next(flat) if _is_patch(entry) else [next(flat) for _ in entry]
                  for entry in levels]
    return velocities, result


def composite_vorticity(levels, h: float):
    """The composite vorticity of nested ``levels`` (as in :func:`solve_nested`) on a
    uniform lattice of spacing ``h`` over level 0: each patch's values interpolated
    (sixth order) where no finer patch exists. Returns (Region, omega)."""
    levels = [patch for tier in _as_tiers(levels) for patch in tier]
    coarse = levels[0].region
    ratio = levels[0].h / h
    if abs(ratio - round(ratio)) > 1e-9:
        raise SceneError(f"the spacing {h:.4g} does not divide level 0's {levels[0].h:.4g}.")
    shape = tuple(int(round(ratio)) * (n - 1) + 1 for n in coarse.shape)
    uniform = Region(h, coarse.origin, shape)
    omega = np.zeros(shape)
    for level in levels:
        region = level.region
        (x0, y0), (x1, y1) = region.origin, region.upper
        ix = np.nonzero((uniform.x >= x0 - _COINCIDE * h) & (uniform.x <= x1 + _COINCIDE * h))[0]
        iy = np.nonzero((uniform.y >= y0 - _COINCIDE * h) & (uniform.y <= y1 + _COINCIDE * h))[0]
        omega[np.ix_(ix, iy)] = interpolate_grid(region, level.grown(0), uniform.x[ix],
                                                 uniform.y[iy])
    return uniform, omega
