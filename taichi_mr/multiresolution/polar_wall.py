"""A body-fitted polar level on the wall of a circular body: remeshed particles uniform
in log-polar coordinates, no-slip by a vorticity flux, the velocity by Schwarz.

The particles sit on the nodes (rho_i, theta_j) of an :class:`Annulus` of a log-polar
map, r_i = R e^(i drho) from the wall r = R to r = R_o, so the radial spacing grows
geometrically away from the wall and the cells keep their aspect ratio dtheta / drho.
A step of dt is viscous splitting (Koumoutsakos, Leonard & Pepin 1994):

1. **Advection.** Runge-Kutta (Heun's by default) in physical space through the
   stage loop every model shares, each stage's velocity from the
   Schwarz solve of :class:`~taichi_mr.velocity.body_fitted.AroundCircle` (the annulus
   with psi = 0 on the wall, the lattice outside r = a with the level's vorticity
   beyond it), read at the particles with the remeshing kernel (:meth:`gather`); then
   remeshing in (rho, theta) with M'4, the stencil's share beyond the wall folded back
   onto its mirror nodes (circulation kept) and the share beyond R_o booked as
   released.
2. **No-slip.** The velocity of the advected field slips along the wall by u_s(theta);
   a vortex sheet of that strength is the flux that cancels it: diffused into the fluid
   over the step as the boundary condition -nu d omega / dr = u_s / dt at r = R (the
   sheet's vorticity next to a no-through wall changes the wall's slip by minus its
   strength and leaves the flow beyond it unchanged). No-through is the solve's own
   wall condition.
3. **Diffusion** with that flux, exact in time for the lattice operator: per Fourier
   mode m in theta the conservative three-point radial operator (finite volumes of
   area A_i per unit angle, the wall node's a half cell), A dw/dt = nu (K - m^2 A / r^2)
   w + R q, is symmetric in the A-weighted product, so its exponential over dt comes
   from one tridiagonal eigendecomposition per mode (``scipy.linalg.eigh_tridiagonal``,
   computed once); the flux, constant over the step, enters through L^-1 (e^{L dt} - 1).
   omega = 0 on r = R_o.

The body is at rest and the circulation at infinity zero (Kelvin), so the fluid's
circulation stays what the wall gives it: the flux's mean is the slip's mean, minus
the fluid's circulation over the wall's length.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft
import scipy.sparse as sparse
from scipy.linalg import eigh_tridiagonal

from ..errors import SceneError
from ..kernels.remeshing import get_remesh_kernel
from ..lattice.mapping import Polar
from ..stepping.runge_kutta import get_runge_kutta
from ..stepping.stages import push_through_stages
from ..velocity.body_fitted import AroundCircle
from ..velocity.schwarz import Annulus, Region, interpolate_points


class PolarWallLevel:
    """Particles on the log-polar lattice of ``shape`` (radii, angles) from the wall of a
    circular body at rest (``center``, ``radius``) to ``outer``, in a ``free_stream``
    with viscosity ``viscosity``; ``circle`` and ``lattice`` are the Schwarz solve's
    Cartesian part (a :class:`Region` that contains r <= outer)."""

    def __init__(self, center, radius: float, outer: float, shape, viscosity: float,
                 free_stream=(1.0, 0.0), circle: float | None = None,
                 lattice: Region | None = None, tol: float = 1e-10, scheme: str = "rk2"):
        if not viscosity > 0:
            raise SceneError(f"a polar wall level needs a viscosity > 0, not {viscosity!r}.")
        self.annulus = Annulus(Polar(center, radius, outer, logarithmic=True), tuple(shape))
        self.center = np.asarray(center, dtype=float)
        self.radius, self.outer, self.viscosity = float(radius), float(outer), viscosity
        circle = radius + 0.4 * (outer - radius) if circle is None else circle
        if lattice is None:
            h = (outer - radius) / 80
            n = int(np.ceil(2 * (outer + 10 * h) / h)) + 1
            lattice = Region(h, tuple(self.center - h * (n - 1) / 2), (n, n))
        self.velocity_solve = AroundCircle(self.annulus, lattice, circle,
                                           free_stream=free_stream, tol=tol)
        self.lattice, self.circle = lattice, circle
        rho = self.annulus.reference_radii
        self.drho = rho[1] - rho[0]
        self.dtheta = 2 * np.pi / shape[1]
        r = self.annulus.radii
        middle = np.concatenate([[r[0]], (r[1:] + r[:-1]) / 2, [r[-1]]])
        self.areas = (middle[1:] ** 2 - middle[:-1] ** 2) / 2       # per unit angle
        self.volumes = self.areas[:, None] * self.dtheta * np.ones(shape)
        self.omega = np.zeros(shape)
        self.nodes = self.annulus.nodes(np.ones(shape, dtype=bool)).reshape(*shape, 2)
        self.kernel = get_remesh_kernel("mp4")
        self.scheme = get_runge_kutta(scheme)
        self._push = None
        self.released = 0.0
        self.time, self.steps = 0.0, 0
        self._warm = None
        self._modes = self._diffusion_modes(r, middle)
        self._near, self._to_lattice = self._lattice_weights()

    # -- velocity ---------------------------------------------------------------------
    def _lattice_weights(self):
        """The nodes of the Cartesian lattice with R < r < R_o, and the weights that give
        the level's vorticity there (the annulus' interpolation), tapered to 0 from
        r = (R + a) / 2 down to the wall (inside the circle r = a it changes nothing)."""
        X, Y = np.meshgrid(self.lattice.x, self.lattice.y, indexing="ij")
        r = np.hypot(X - self.center[0], Y - self.center[1])
        near = (r > self.radius) & (r < self.outer)
        points = np.stack([X[near], Y[near]], axis=1)
        return near, sparse.diags(self.taper(points)) @ self.interpolation_matrix(points)

    def interpolation_matrix(self, points: np.ndarray) -> sparse.csr_matrix:
        """(points, nodes) weights of the annulus' Lagrange interpolation at physical
        ``points`` on it (a field's values there are this times its raveled nodes)."""
        (ci, vi), (cj, vj) = (_padded_rows(w) for w in self.annulus.weights(points))
        ntheta = self.annulus.shape[1]
        columns = ci[:, :, None] * ntheta + cj[:, None, :]
        values = vi[:, :, None] * vj[:, None, :]
        rows = np.broadcast_to(np.arange(len(points))[:, None, None], values.shape)
        return sparse.csr_matrix((values.ravel(), (rows.ravel(), columns.ravel())),
                                 shape=(len(points), self.annulus.shape[0] * ntheta))

    def gather(self, field: np.ndarray, points: np.ndarray) -> np.ndarray:
        """A smooth field on the nodes at physical ``points`` (n, 2) by the remeshing
        kernel in (rho, theta), the adjoint of :meth:`remesh`: two rows beyond each
        circle are extrapolated quadratically, points beyond them clamped."""
        ghosts = 2
        padded = np.concatenate([
            6 * field[:1] - 8 * field[1:2] + 3 * field[2:3],
            3 * field[:1] - 3 * field[1:2] + field[2:3], field,
            3 * field[-1:] - 3 * field[-2:-1] + field[-3:-2],
            6 * field[-1:] - 8 * field[-2:-1] + 3 * field[-3:-2]])
        index = self.reference_indices(points)
        index[:, 0] = np.clip(index[:, 0] + ghosts, 1, padded.shape[0] - 2 - 1e-9)
        s = self.kernel.support
        offsets = np.arange(2 * s)
        base = np.floor(index).astype(int) - (s - 1)
        i = np.clip(base[:, 0, None] + offsets, 0, padded.shape[0] - 1)
        j = (base[:, 1, None] + offsets) % padded.shape[1]
        wi = self.kernel.weight_numpy(index[:, 0, None] - (base[:, 0, None] + offsets))
        wj = self.kernel.weight_numpy(index[:, 1, None] - (base[:, 1, None] + offsets))
        return np.einsum("pa,pb,pab->p", wi, wj, padded[i[:, :, None], j[:, None, :]])

    def taper(self, points: np.ndarray) -> np.ndarray:
        """1 beyond the circle r = a, a smooth step down to 0 at r = (R + a) / 2: what
        of the level's vorticity a Cartesian lattice takes (inside the circle its
        vorticity changes nothing, and the wall's layer is not resolved there)."""
        r = np.hypot(*(np.asarray(points) - self.center).T)
        inner = (self.radius + self.circle) / 2
        ramp = np.clip((r - inner) / (self.circle - inner), 0, 1)
        return ramp**2 * (3 - 2 * ramp)

    def _lattice_vorticity(self, omega: np.ndarray) -> np.ndarray:
        """The level's vorticity on the Cartesian lattice's nodes (see
        :meth:`_lattice_weights`)."""
        out = np.zeros(self.lattice.shape)
        out[self._near] = self._to_lattice @ omega.ravel()
        return out

    def velocity(self, omega: np.ndarray):
        """(u, v) on the annulus' nodes of the vorticity ``omega`` on them; the solve's
        streamfunction is kept for :meth:`slip`."""
        (u, v), _, result = self.velocity_solve.solve(omega, self._lattice_vorticity(omega),
                                                      initial=self._warm)
        self._warm = result
        return u, v

    def slip(self, omega: np.ndarray) -> np.ndarray:
        """The tangential velocity on the wall (per angle) of ``omega``, from the finite
        volume of the wall's half cell: R u_theta(R) = -(A_0 omega_0 + r_1/2 (psi_1 -
        psi_0) / (r_1 - r_0)) (psi is constant on the wall), so the circulation the wall
        node gains lowers the slip by as much."""
        self.velocity(omega)
        return self.slip_of(omega, self._warm.streamfunctions[0])

    def slip_of(self, omega: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """The wall's slip (see :meth:`slip`) of the vorticity ``omega`` and the
        streamfunction ``psi`` of a solve on the annulus."""
        r = self.annulus.radii
        through = (r[0] + r[1]) / 2 * (psi[1] - psi[0]) / (r[1] - r[0])
        return -(self.areas[0] * omega[0] + through) / self.radius

    # -- remeshing --------------------------------------------------------------------
    def reference_indices(self, points: np.ndarray) -> np.ndarray:
        """Physical points (n, 2) in the lattice's index units (rho and theta over their
        spacings; theta in [0, ntheta))."""
        reference = self.annulus.mapping.inverse(points)
        return np.stack([(reference[:, 0] - self.annulus.reference_radii[0]) / self.drho,
                         reference[:, 1] / self.dtheta], axis=1)

    def remesh(self, points: np.ndarray, gamma: np.ndarray):
        """(circulation on the nodes, circulation released) from particles at physical
        ``points``: M'4 in (rho, theta), periodic in theta, folded back at the wall,
        released on and beyond the outer circle (where omega = 0)."""
        nr, ntheta = self.annulus.shape
        nodes, released = deposit(self.reference_indices(points), gamma, (nr - 1, ntheta),
                                  self.kernel, periodic=True, wall=True)
        return np.concatenate([nodes, np.zeros((1, ntheta))]), released

    # -- the stages of the push (the driver's tableau, one stage loop) ---------------
    def begin_push(self, velocity: np.ndarray) -> None:
        """Start a push from the nodes, ``velocity`` (nr, ntheta, 2) the first stage's
        there."""
        self._push = (self.nodes.reshape(-1, 2), (self.omega * self.volumes).ravel(),
                      [velocity.reshape(-1, 2)])
        self.positions = self._push[0]

    def displace(self, weights) -> None:
        """Move the particles to x_0 + sum_s weights[s] k_s (weights: dt times a row of
        the tableau); nothing outside a push."""
        if self._push is None:
            return
        x0, _, stages = self._push
        self.positions = self._inside(x0 + sum(c * k for c, k in zip(weights, stages)))

    def particles(self, omega: np.ndarray | None = None):
        """(positions (n, 2), circulations (n,)): at their stage positions during a push,
        else on the nodes (with ``omega``, or the level's vorticity)."""
        if self._push is not None:
            return self.positions, self._push[1]
        omega = self.omega if omega is None else omega
        return self.nodes.reshape(-1, 2), (omega * self.volumes).ravel()

    def rate(self) -> float:
        """The bound on the push's distortion of the lattice per unit time, from the first
        stage's velocity: the largest gradient, in index units, of the displacement
        (u_r / (r drho), u_theta / (r dtheta)) less the wall-aligned shear d/drho of
        the second (which moves each ring of particles along itself, as a whole)."""
        u = self._push[2][0].reshape(*self.annulus.shape, 2)
        t = self.annulus.angles
        r = self.annulus.radii[:, None]
        radial = (u[..., 0] * np.cos(t) + u[..., 1] * np.sin(t)) / (r * self.drho)
        around = (-u[..., 0] * np.sin(t) + u[..., 1] * np.cos(t)) / (r * self.dtheta)
        along = lambda f: (np.roll(f, -1, axis=1) - np.roll(f, 1, axis=1)) / 2   # noqa: E731
        across = np.gradient(radial, axis=0)
        return float(max((np.abs(across) + np.abs(along(radial))).max(),
                         np.abs(along(around)).max()))

    def stage_vorticity(self) -> np.ndarray:
        """The particles at their stage positions remeshed onto the nodes."""
        return self.remesh(self.positions, self._push[1])[0] / self.volumes

    def take_stage_velocity(self, velocity: np.ndarray) -> None:
        """Keep the velocity (nr, ntheta, 2) on the nodes, read at the particles, as the
        next stage's k."""
        self._push[2].append(np.stack([self.gather(velocity[..., k], self.positions)
                                       for k in (0, 1)], axis=1))

    def interpolate(self, field: np.ndarray, points: np.ndarray) -> np.ndarray:
        """A field on the nodes at physical ``points`` on the annulus (Lagrange)."""
        return interpolate_points(self.annulus, field, points)

    def end_push(self) -> np.ndarray:
        """The vorticity on the nodes after the push's final remeshing (the share beyond
        R_o booked as released)."""
        nodes, released = self.remesh(self.positions, self._push[1])
        self.released += released
        self._push = None
        return nodes / self.volumes

    def _advect(self, dt: float) -> np.ndarray:
        """The vorticity after the push (the level's own velocity solves) and remeshing."""
        solve = lambda omega: np.stack(self.velocity(omega), axis=-1)   # noqa: E731
        self.begin_push(solve(self.omega))
        push_through_stages(self.scheme, lambda row: self.displace(dt * np.asarray(row)),
                            lambda stage: self.take_stage_velocity(solve(self.stage_vorticity())))
        return self.end_push()

    def _radially(self, points: np.ndarray, low: float, high: float) -> np.ndarray:
        d = points - self.center
        r = np.hypot(d[:, 0], d[:, 1])
        d[r == 0] = (1.0, 0.0)          # the centre: any direction
        return self.center + d * (np.clip(r, low, high) / np.where(r > 0, r, 1.0))[:, None]

    def _inside(self, points: np.ndarray) -> np.ndarray:
        """Points pushed through the wall (by the push's time error) put back on it."""
        return self._radially(points, self.radius * (1 + 1e-12), np.inf)

    def clamped(self, points: np.ndarray) -> np.ndarray:
        """Points moved onto the annulus where they left it (to read it)."""
        return self._radially(points, self.radius * (1 + 1e-12), self.outer * (1 - 1e-12))

    # -- diffusion with the wall's flux -----------------------------------------------
    def _diffusion_modes(self, r: np.ndarray, middle: np.ndarray):
        """The eigenvalues (modes, n) and A^(1/2)-scaled eigenvectors (modes, n, n) of the
        radial operator of each Fourier mode on the nodes 0..nr-2 (omega = 0 on the outer
        circle)."""
        a = self.areas[:-1]
        k = middle[1:-1] / np.diff(r)                        # r_{i+1/2} / (r_{i+1} - r_i)
        stiffness = np.concatenate([[0.0], k[:-1]]) + k
        scale = 1 / np.sqrt(a)
        off = k[:-1] * scale[:-1] * scale[1:]
        values, vectors = [], []
        for m in range(self.annulus.shape[1] // 2 + 1):
            diagonal = -(stiffness + m**2 * a / r[:-1] ** 2) * scale**2
            w, v = eigh_tridiagonal(diagonal, off)
            values.append(w)
            vectors.append(v * scale[:, None])                  # columns: A^(-1/2) v
        return np.array(values), np.array(vectors)

    def diffuse(self, omega: np.ndarray, flux: np.ndarray, dt: float) -> np.ndarray:
        """Exact step of A dw/dt = nu L w + R q e_0 over dt for each Fourier mode: with
        w = S c, S = A^(-1/2) V (so S^T A S = 1), c = S^T A w evolves as
        dc/dt = nu Lambda c + S^T (R q e_0)."""
        values, vectors = self._modes
        spectrum = sfft.rfft(omega[:-1], axis=1).T                  # (modes, n)
        wall = sfft.rfft(flux) * self.radius
        c = np.einsum("mji,mj->mi", vectors, self.areas[:-1] * spectrum)
        rates = self.viscosity * values
        forced = np.where(rates != 0, np.expm1(rates * dt) / np.where(rates != 0, rates, 1),
                          dt)
        c = np.exp(rates * dt) * c + forced * vectors[:, 0, :] * wall[:, None]
        out = np.zeros_like(omega)
        out[:-1] = sfft.irfft(np.einsum("mij,mj->mi", vectors, c).T, n=omega.shape[1], axis=1)
        return out

    # -- the step ---------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance by ``dt``: advection and remeshing, the wall's flux, diffusion."""
        omega = self._advect(dt)
        self.omega = self.diffuse(omega, self.slip(omega) / dt, dt)
        self.time += dt
        self.steps += 1

    # -- diagnostics ------------------------------------------------------------------
    def holds(self, points: np.ndarray) -> np.ndarray:
        """Whether each physical point lies within the outer circle."""
        return np.hypot(*(np.asarray(points) - self.center).T) < self.outer

    def beyond_handoff(self) -> np.ndarray:
        """Mask of the nodes beyond the circle r = a (where a composite's Cartesian level
        takes the vorticity over)."""
        return np.hypot(*(self.nodes - self.center).transpose(2, 0, 1)) > self.circle

    def vorticity_at(self, points: np.ndarray) -> np.ndarray:
        """The vorticity at physical points (0 outside the annulus)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.zeros(len(points))
        inside = self.holds(points) & (np.hypot(*(points - self.center).T) >= self.radius)
        out[inside] = self.interpolate(self.omega, points[inside])
        return out

    def circulation(self) -> float:
        return float((self.omega * self.volumes).sum())

    def moments(self) -> dict:
        """Circulation, linear impulse (int y omega, -int x omega), int |x|^2 omega,
        enstrophy, extreme vorticity and nodes holding vorticity."""
        gamma = self.omega * self.volumes
        x, y = self.nodes[..., 0], self.nodes[..., 1]
        return {"circulation": float(gamma.sum()),
                "linear_impulse_x": float((gamma * y).sum()),
                "linear_impulse_y": -float((gamma * x).sum()),
                "angular_impulse": float((gamma * (x**2 + y**2)).sum()),
                "enstrophy": float((self.omega**2 * self.volumes).sum()),
                "max_vorticity": float(self.omega.max()),
                "min_vorticity": float(self.omega.min()),
                "nodes": int(np.count_nonzero(self.omega))}

    def impulse(self) -> np.ndarray:
        """The fluid's linear impulse (int y omega dA, -int x omega dA) about the centre."""
        gamma = self.omega * self.volumes
        d = self.nodes - self.center
        return np.array([(gamma * d[..., 1]).sum(), -(gamma * d[..., 0]).sum()])


def _padded_rows(matrix):
    """(columns, values), each (rows, widest row), of a sparse matrix's rows, padded
    with zero values."""
    matrix = sparse.csr_matrix(matrix)
    counts = np.diff(matrix.indptr)
    width = int(counts.max())
    slot = np.arange(matrix.nnz) - np.repeat(matrix.indptr[:-1], counts)
    row = np.repeat(np.arange(matrix.shape[0]), counts)
    columns = np.zeros((matrix.shape[0], width), dtype=np.int64)
    values = np.zeros((matrix.shape[0], width))
    columns[row, slot] = matrix.indices
    values[row, slot] = matrix.data
    return columns, values


def deposit(indices: np.ndarray, gamma: np.ndarray, shape, kernel, periodic: bool = False,
            wall: bool = False):
    """(circulation on the nodes, the share left out) of particles at
    fractional node ``indices`` (n, 2) of a grid of ``shape``, by the tensor product of
    ``kernel``: axis 1 periodic or not; along axis 0 a ``wall`` at node 0 folds the
    stencil's nodes beyond it onto their mirrors (circulation kept); nodes beyond the
    grid otherwise take the share left out."""
    s = kernel.support
    offsets = np.arange(2 * s)
    base = np.floor(indices).astype(int) - (s - 1)
    i, j = base[:, 0, None] + offsets, base[:, 1, None] + offsets
    wi = kernel.weight_numpy(indices[:, 0, None] - i)
    wj = kernel.weight_numpy(indices[:, 1, None] - j)
    if wall:
        i = np.abs(i)
    if periodic:
        j = j % shape[1]
    inside = ((i >= 0) & (i < shape[0]))[:, :, None] & ((j >= 0) & (j < shape[1]))[:, None, :]
    weight = gamma[:, None, None] * wi[:, :, None] * wj[:, None, :]
    left_out = float(weight[~inside].sum())
    flat = (np.clip(i, 0, shape[0] - 1)[:, :, None] * shape[1]
            + np.clip(j, 0, shape[1] - 1)[:, None, :])
    nodes = np.bincount(flat[inside], weight[inside], shape[0] * shape[1])
    return nodes.reshape(shape), left_out
