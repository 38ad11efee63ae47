"""A remeshed vortex particle level under a static global mapping (seed Sec. 4, Eqs. 29-31).

The particles of the level are the nodes of a uniform lattice of spacing h in the
reference box of a map x = F(x_hat) (:class:`~taichi_mr.lattice.mapping.MappedLattice`),
so their physical sizes vary with the map: a map that clusters nodes about a vortex
core resolves it with the particles a uniform lattice spends everywhere. A particle
carries Gamma_p = omega_p v_p with v_p = h^2 / J(x_p). One step of length dt:

1. velocity of the Gaussian blobs (core delta_p = blob_ratio sqrt(v_p), Eq. 29) at the
   particles' physical positions, by the direct sum or the FMM
   (:func:`taichi_mr.velocity.fmm.blob_velocity`);
2. Heun's RK2 push in physical space, x* = x + dt u(x), x_new = x + dt (u(x) + u(x*)) / 2;
3. back to the reference box through the inverse map, x_hat = G(x_new) (static maps);
4. remeshing of Gamma in x_hat onto the lattice with a registered kernel (M'4 by
   default), which conserves the circulation exactly and the moments of the reference
   density omega / J in x_hat; what lands on nodes beyond a bounded reference box is
   counted in ``lost_circulation``;
5. particles whose |omega| falls below ``threshold`` times max |omega| are released
   (their circulation is counted in ``lost_circulation`` too), as a uniform level
   releases its quiet blocks;
6. for viscosity > 0, the anisotropic PSE of Eq. 31 in x_hat
   (:class:`taichi_mr.operators.anisotropic_diffusion.AnisotropicPSE`).

Remeshing (particle to mesh) and :meth:`MappedLevelSolver.vorticity_at` (mesh to
particle: x_hat = G(x), then interpolation of the nodal vorticity in x_hat with the same
kernel) are one pair built on one stencil function. The remesh is vectorised NumPy
(a bincount over the width^2 weights of each particle): at the sizes this level is
meant for (10^3-10^4 particles) it takes milliseconds, against the velocity's tenths
of a second.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError
from ..kernels.remeshing import get_remesh_kernel
from ..lattice.mapping import MappedLattice, Mapping
from ..operators.anisotropic_diffusion import AnisotropicPSE
from ..velocity.fmm import VELOCITY_METHODS, blob_velocity, fmm_precision


class MappedLevelSolver:
    """Vortex particles on a mapped lattice: step, sample, and report moments.

    Parameters
    ----------
    mapping : Mapping
        The static map x = F(x_hat); its reference box is the extent of the level, and
        the vorticity must stay negligible near the edges of a bounded box.
    h : float
        Reference spacing; it must divide each side of the reference box.
    viscosity : float
        Kinematic viscosity nu >= 0 (0: no diffusion operator is built).
    vorticity : callable
        Initial vorticity omega(x, y) of physical coordinates (NumPy arrays in and out),
        sampled at the nodes.
    velocity_method : str
        ``"direct"`` (O(N^2) Taichi sum, the reference) or ``"fmm"`` (pyfmmlib).
    accuracy : float
        Relative accuracy asked of the FMM (ignored by ``"direct"``).
    threshold : float
        Particles below this fraction of max |omega| are released after each remesh.
    blob_ratio : float
        Blob core delta_p = blob_ratio * sqrt(v_p) of the mollified Biot-Savart kernel.
    core_ratio : float
        PSE core eps = core_ratio * h in reference coordinates.
    remesh_kernel, pse_kernel : str
        Registered names (:mod:`taichi_mr.kernels.remeshing`,
        :mod:`taichi_mr.kernels.anisotropic_pse`).
    """

    def __init__(self, mapping: Mapping, h: float, viscosity: float, vorticity,
                 velocity_method: str = "fmm", accuracy: float = 1e-10,
                 threshold: float = 0.0, blob_ratio: float = 1.5, core_ratio: float = 1.0,
                 remesh_kernel: str = "mp4", pse_kernel: str = "gaussian2",
                 pse_integrator: str = "substeps"):
        if velocity_method not in VELOCITY_METHODS:
            raise SceneError(f"unknown velocity method {velocity_method!r}; known: "
                             f"{', '.join(VELOCITY_METHODS)}.")
        if velocity_method == "fmm":
            fmm_precision(accuracy)
        if not (math.isfinite(viscosity) and viscosity >= 0):
            raise SceneError(f"the viscosity must be >= 0, not {viscosity!r}.")
        if not blob_ratio > 0:
            raise SceneError(f"the blob ratio must be > 0, not {blob_ratio!r}.")
        self.h = float(h)
        self.viscosity = float(viscosity)
        self.velocity_method = velocity_method
        self.accuracy = accuracy
        self.blob_ratio = float(blob_ratio)
        self.threshold = float(threshold)
        self.kernel = get_remesh_kernel(remesh_kernel)
        self.pse_kernel, self.core_ratio = pse_kernel, core_ratio
        self.pse_integrator = pse_integrator
        self._set_mapping(mapping)
        x, y = self.nodes[..., 0], self.nodes[..., 1]
        self.omega = np.array(np.broadcast_to(vorticity(x, y), self.lattice.shape), dtype=float)
        self.time = 0.0
        self.steps = 0
        self.lost_circulation = 0.0

    def _set_mapping(self, mapping: Mapping) -> None:
        """Place the lattice under ``mapping``: nodes, volumes and the diffusion operator."""
        self.mapping = mapping
        self.lattice = MappedLattice(mapping, self.h)
        self.nodes = self.lattice.physical_nodes()
        self.volumes = self.lattice.volumes()
        self.diffusion = (AnisotropicPSE(self.lattice, self.viscosity, self.pse_kernel,
                                         self.core_ratio, integrator=self.pse_integrator)
                          if self.viscosity > 0 else None)

    # -- particles ----------------------------------------------------------------
    def active(self) -> np.ndarray:
        """Mask of the nodes whose particle has nonzero circulation (a vorticity so
        small that omega times the volume is 0 carries none)."""
        return self.omega * self.volumes != 0

    def _blobs(self):
        """Positions, circulations and cores of the particles with nonzero circulation."""
        active = self.active()
        gamma = self.omega[active] * self.volumes[active]
        return (self.nodes[active], gamma,
                self.blob_ratio * np.sqrt(self.volumes[active]))

    def particles(self):
        """(physical positions (n, 2), circulations (n,)) of the nonzero particles."""
        positions, gamma, _ = self._blobs()
        return positions, gamma

    def _velocity(self, positions, circulations, cores, targets=None):
        return blob_velocity(positions, circulations, cores, targets,
                             self.velocity_method, self.accuracy)

    def velocity_at(self, points):
        """Velocity (m, 2) induced by the level's blobs at physical points (m, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        positions, gamma, cores = self._blobs()
        if len(gamma) == 0:
            return np.zeros_like(points)
        return self._velocity(positions, gamma, cores, points)

    def step(self, dt: float) -> None:
        """Advance by dt: push (RK2), map back, remesh in x_hat, diffuse (see the module)."""
        if not (math.isfinite(dt) and dt >= 0):
            raise SceneError(f"a step needs dt >= 0, not {dt!r}.")
        x0, gamma, cores = self._blobs()
        if len(gamma):
            u0 = self._velocity(x0, gamma, cores)
            u1 = self._velocity(x0 + dt * u0, gamma, cores)
            x = x0 + 0.5 * dt * (u0 + u1)
            self.omega = self._remesh(self.mapping.inverse(x), gamma) / self.volumes
            self.release_quiet()
        if self.diffusion is not None:
            self.omega = self.diffusion.step(self.omega, dt)
        self.time += dt
        self.steps += 1

    def release_quiet(self) -> None:
        """Zero the particles below ``threshold`` max |omega|; their circulation is
        counted in ``lost_circulation``."""
        quiet = np.abs(self.omega) < self.threshold * np.abs(self.omega).max()
        if quiet.any():
            self.lost_circulation += float((self.omega[quiet] * self.volumes[quiet]).sum())
            self.omega[quiet] = 0.0

    # -- the P2M / M2P pair in reference coordinates --------------------------------
    def _stencil(self, xh):
        """Node indices (m, w, 1), (m, 1, w) of points at xh, the weights (m, w, w) of
        the nodes inside the lattice, and the weights (m, w, w) of the stencil nodes
        that lie beyond a bounded reference box (their index is clipped; None when every
        node lies inside)."""
        index = self.lattice.index_coordinates(xh)
        width = self.kernel.width
        axes = []
        for k in range(2):
            base = np.floor(index[:, k]).astype(np.int64) - (self.kernel.support - 1)
            nodes = base[:, None] + np.arange(width)
            weights = self.kernel.weight_numpy(index[:, k, None] - nodes)
            n = self.lattice.shape[k]
            inside = np.ones(nodes.shape, dtype=bool)
            if self.lattice.periodic[k]:
                nodes = nodes % n
            else:
                inside = (nodes >= 0) & (nodes < n)
                nodes = np.clip(nodes, 0, n - 1)
            axes.append((nodes, weights, inside))
        (i, wi, ini), (j, wj, inj) = axes
        weight = wi[:, :, None] * wj[:, None, :]
        if ini.all() and inj.all():
            return i[:, :, None], j[:, None, :], weight, None
        inside = ini[:, :, None] & inj[:, None, :]
        return (i[:, :, None], j[:, None, :], np.where(inside, weight, 0.0),
                np.where(inside, 0.0, weight))

    def _remesh(self, xh, gamma):
        """Circulation on the nodes from particles at reference points xh (P2M); the
        circulation the stencils put on nodes beyond a bounded box is counted in
        ``lost_circulation`` as it leaves."""
        i, j, weight, beyond = self._stencil(xh)
        flat = np.broadcast_to(i * self.lattice.shape[1] + j, weight.shape)
        nodes = np.bincount(flat.ravel(), (gamma[:, None, None] * weight).ravel(),
                            self.lattice.shape[0] * self.lattice.shape[1])
        if beyond is not None:
            self.lost_circulation += float((gamma[:, None, None] * beyond).sum())
        return nodes.reshape(self.lattice.shape)

    def vorticity_at(self, points):
        """Vorticity at physical points (m, 2): x_hat = G(x), then M2P in x_hat."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        i, j, weight, _ = self._stencil(self.mapping.inverse(points))
        return (weight * self.omega[i, j]).sum(axis=(1, 2))

    # -- diagnostics ------------------------------------------------------------------
    def moments(self) -> dict:
        """Circulation, linear and angular impulse, enstrophy, extreme vorticity, J_mn."""
        gamma = self.omega * self.volumes
        x, y = self.nodes[..., 0], self.nodes[..., 1]
        total = float(gamma.sum())
        sx, sy = float((gamma * x).sum()), float((gamma * y).sum())
        if total != 0:
            xc, yc = sx / total, sy / total
            j20 = float((gamma * (x - xc) ** 2).sum())
            j11 = float((gamma * (x - xc) * (y - yc)).sum())
            j02 = float((gamma * (y - yc) ** 2).sum())
        else:
            j20 = j11 = j02 = math.nan
        return {
            "circulation": total,
            "linear_impulse_x": sy,
            "linear_impulse_y": -sx,
            "angular_impulse": float((gamma * (x**2 + y**2)).sum()),
            "enstrophy": float((self.omega**2 * self.volumes).sum()),
            "max_vorticity": float(self.omega.max()),
            "min_vorticity": float(self.omega.min()),
            "particles": int(np.count_nonzero(gamma)),
            "J20": j20, "J11": j11, "J02": j02,
        }
