"""Poisson solve on a rectangle of lattice nodes with Dirichlet data, by fast sine transforms.

Solves -Laplace(psi) = omega on the nodes (i, j), 0 <= i < nx, 0 <= j < ny, of a lattice
of spacing h (axis 0 is x, axis 1 is y), with psi given on the boundary nodes (i in
{0, nx-1} or j in {0, ny-1}). The stencils below are diagonalised by the type-I discrete
sine transform on the (nx-2) x (ny-2) interior nodes: with c_x = cos(pi p / (nx-1)),
c_y = cos(pi q / (ny-1)), p, q >= 1, the eigenvalues of -h^2 L are

    five-point,  order 2:   4 - 2 c_x - 2 c_y
    Mehrstellen, order 4:   (20 - 8 c_x - 8 c_y - 4 c_x c_y) / 6

The Mehrstellen (compact nine-point) stencil L9 = [4 (E+W+N+S) + (NE+NW+SE+SW) - 20 C]
/ (6 h^2) equals Laplace + (h^2/12) Laplace^2 + O(h^4), and its h^4 terms are multiples
of the Laplacian (Collatz): with the right-hand side omega + (h^2/12) L5 omega it is
fourth-order accurate, and on harmonic functions (omega = 0) sixth-order accurate. The
boundary values enter through the stencil's reach onto the boundary nodes and are moved
to the right-hand side. :func:`first_derivative` gives the velocity of a solution by
high-order finite differences (one-sided near the edges).

:class:`AnnulusSolver` is the same problem on the polar lattice of an annulus, psi given
on its two circles: Fourier modes in theta (spectral), conservative second-order
differences in r, one tridiagonal solve per mode.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.fft as sfft

ORDERS = (2, 4)


class DirichletSolver:
    """-Laplace(psi) = omega on an nx x ny node rectangle of spacing ``h``, psi given on
    its boundary nodes; ``order`` 2 (five-point) or 4 (Mehrstellen, 6 on harmonic psi)."""

    name = "dirichlet"

    def __init__(self, h: float, nx: int, ny: int, order: int = 4, workers: int = 1):
        if order not in ORDERS:
            raise ValueError(f"order must be one of {ORDERS}, not {order!r}")
        if nx < 3 or ny < 3:
            raise ValueError(f"a Dirichlet rectangle needs at least 3 x 3 nodes, not {nx} x {ny}")
        self.h = float(h)
        self.shape = (nx, ny)
        self.order = order
        self.workers = workers
        cx = np.cos(np.pi * np.arange(1, nx - 1) / (nx - 1))[:, None]
        cy = np.cos(np.pi * np.arange(1, ny - 1) / (ny - 1))[None, :]
        if order == 2:
            eigen = 4 - 2 * cx - 2 * cy
        else:
            eigen = (20 - 8 * cx - 8 * cy - 4 * cx * cy) / 6
        self._inverse_eigen = 1.0 / eigen

    def stencil(self, psi: np.ndarray) -> np.ndarray:
        """h^2 times the discrete Laplacian of the (nx, ny) array ``psi`` on its interior nodes."""
        cross = psi[2:, 1:-1] + psi[:-2, 1:-1] + psi[1:-1, 2:] + psi[1:-1, :-2]
        centre = psi[1:-1, 1:-1]
        if self.order == 2:
            return cross - 4 * centre
        diagonal = psi[2:, 2:] + psi[2:, :-2] + psi[:-2, 2:] + psi[:-2, :-2]
        return (4 * cross + diagonal - 20 * centre) / 6

    def solve(self, omega: np.ndarray, boundary: np.ndarray) -> np.ndarray:
        """psi on all nodes, for vorticity ``omega`` (nx, ny; its boundary values are used by
        the order-4 right-hand side) and Dirichlet data on the boundary nodes of ``boundary``
        (nx, ny; its interior is ignored)."""
        if omega.shape != self.shape or boundary.shape != self.shape:
            raise ValueError(f"arrays of shape {omega.shape} and {boundary.shape} given to a "
                             f"Dirichlet solver of shape {self.shape}")
        psi = np.array(boundary, dtype=float)
        psi[1:-1, 1:-1] = 0.0
        rhs = self.h**2 * omega[1:-1, 1:-1]
        if self.order == 4:
            o = omega
            rhs = rhs + self.h**2 / 12 * (o[2:, 1:-1] + o[:-2, 1:-1] + o[1:-1, 2:]
                                          + o[1:-1, :-2] - 4 * o[1:-1, 1:-1])
        rhs += self.stencil(psi)
        spectrum = sfft.dstn(rhs, type=1, workers=self.workers) * self._inverse_eigen
        psi[1:-1, 1:-1] = sfft.idstn(spectrum, type=1, workers=self.workers)
        return psi


class AnnulusSolver:
    """-Laplace(psi) = omega on the nodes (r_i, theta_j) of an annulus, ``radii`` r_0 < r_1
    < ... (uniform or stretched), theta_j = 2 pi j / ntheta, psi given on the circles i = 0
    and nr - 1. Each Fourier mode m solves the conservative three-point form
    -(r_{i+1/2} (psi_{i+1} - psi_i) / (r_{i+1} - r_i) - r_{i-1/2} (psi_i - psi_{i-1})
    / (r_i - r_{i-1})) / (r_i d_i) + m^2 psi_i / r_i^2 = omega_i, r_{i+-1/2} the midpoints,
    d_i = (r_{i+1} - r_{i-1}) / 2: second order on radii that are a smooth map of uniform
    ones."""

    def __init__(self, radii: np.ndarray, ntheta: int):
        radii = np.asarray(radii, dtype=float)
        nr = len(radii)
        if nr < 3 or ntheta < 4 or not radii[0] > 0 or np.any(np.diff(radii) <= 0):
            raise ValueError(f"an annulus needs increasing radii > 0, at least 3 of them, and "
                             f"4 angles, not radii from {radii[0]!r}, {nr} x {ntheta}")
        self.shape = (nr, ntheta)
        r = radii[1:-1, None]
        below, above = np.diff(radii)[:-1, None], np.diff(radii)[1:, None]
        span = (below + above) / 2
        self.lower = -(r - below / 2) / (r * span * below)
        self.upper = -(r + above / 2) / (r * span * above)
        diagonal = -(self.lower + self.upper) + np.arange(ntheta // 2 + 1)[None, :] ** 2 / r**2
        # forward sweep of the Thomas algorithm, which depends on the geometry only
        self._pivot = np.empty_like(diagonal)
        self._ratio = np.empty_like(diagonal)
        pivot = diagonal[0]
        for i in range(nr - 2):
            if i:
                pivot = diagonal[i] - self.lower[i] * self._ratio[i - 1]
            self._pivot[i] = pivot
            self._ratio[i] = self.upper[i] / pivot

    def solve(self, omega: np.ndarray, boundary: np.ndarray) -> np.ndarray:
        """psi on all nodes for vorticity ``omega`` (nr, ntheta) and psi on the circles of
        ``boundary`` (its rows 0 and nr - 1)."""
        nr, ntheta = self.shape
        rhs = sfft.rfft(omega[1:-1], axis=1)
        ends = sfft.rfft(boundary[[0, -1]], axis=1)
        rhs[0] -= self.lower[0] * ends[0]
        rhs[-1] -= self.upper[-1] * ends[1]
        for i in range(nr - 2):
            previous = rhs[i - 1] if i else 0.0
            rhs[i] = (rhs[i] - self.lower[i] * previous) / self._pivot[i]
        for i in range(nr - 4, -1, -1):
            rhs[i] -= self._ratio[i] * rhs[i + 1]
        psi = np.array(boundary, dtype=float)
        psi[1:-1] = sfft.irfft(rhs, n=ntheta, axis=1)
        return psi


@lru_cache(maxsize=None)
def _difference_weights(accuracy: int) -> np.ndarray:
    """Weights w[i, k] of the first derivative at node i of an (accuracy+1)-node stencil
    from its node k (rows: the node's position in the stencil)."""
    n = accuracy + 1
    offsets = np.arange(n)
    weights = np.empty((n, n))
    powers = np.arange(n)[:, None]
    for i in range(n):
        vandermonde = (offsets - i)[None, :].astype(float) ** powers
        rhs = (powers[:, 0] == 1).astype(float)
        weights[i] = np.linalg.solve(vandermonde, rhs)
    return weights


def first_derivative(f: np.ndarray, h: float, axis: int, accuracy: int = 8) -> np.ndarray:
    """d f / d(axis) on the nodes of ``f`` by finite differences of even order ``accuracy``:
    centred where the stencil fits, one-sided with as many nodes near the ends."""
    if accuracy % 2 or accuracy < 2:
        raise ValueError(f"accuracy must be an even order >= 2, not {accuracy!r}")
    g = np.moveaxis(np.asarray(f, dtype=float), axis, 0)
    n = g.shape[0]
    if n <= accuracy:
        raise ValueError(f"{n} nodes along axis {axis} are too few for order {accuracy}")
    w = _difference_weights(accuracy)
    half = accuracy // 2
    out = np.zeros_like(g)
    for k in range(accuracy + 1):
        out[half:n - half] += w[half, k] * g[k:n - accuracy + k]
    for i in range(half):
        out[i] = np.tensordot(w[i], g[:accuracy + 1], axes=1)
        out[n - 1 - i] = np.tensordot(w[accuracy - i], g[n - accuracy - 1:], axes=1)
    return np.moveaxis(out / h, 0, axis)
