"""Anisotropic PSE diffusion on a mapped lattice (seed Eqs. 30-31), with explicit sub-steps
or Runge-Kutta-Legendre super-steps.

On a :class:`~taichi_mr.lattice.mapping.MappedLattice` (uniform spacing h in x_hat,
particles at x = F(x_hat)) the Laplacian is J div_hat(B grad_hat omega) (Eq. 30),
approximated as in Eq. 31:

    d omega_p / dt = nu eps^-4 J(x_p) sum_q v_hat (x_hat_p - x_hat_q)_i (x_hat_p - x_hat_q)_j
                     theta_eps(x_hat_p - x_hat_q) m_ij((x_hat_p + x_hat_q) / 2) (omega_q - omega_p),
    m = B - tr(B) / (d + 2) I,

with eps = core_ratio * h and theta from :mod:`taichi_mr.kernels.anisotropic_pse`
(normalised so that the operator is consistent, see there). Node midpoints lie on
the half lattice, where m is tabulated once (the map is static). Only pairs of nodes
of the lattice exchange, and the pair weight is symmetric, so with the physical
volumes v_p = v_hat / J(x_p) a step conserves sum_p v_p omega_p (the circulation) to
round-off. The pair sum is a Taichi kernel; :meth:`AnisotropicPSE.rate_numpy` is its
NumPy twin (one loop over the stencil), which also gives the Gershgorin bound on the
operator's spectrum used to choose the number of explicit sub-steps.
"""


import numpy as np
import taichi as ti

from ..kernels.anisotropic_pse import get_anisotropic_pse_kernel, lattice_theta
from ..lattice.mapping import MappedLattice
from ..stepping.legendre import rkl2_integrate
from ..stepping.runge_kutta import RungeKutta, get_runge_kutta
from ..stepping.timestep import diffusion_substeps


@ti.kernel
def _anisotropic_rate(omega: ti.types.ndarray(), rate: ti.types.ndarray(),
                      jdet: ti.types.ndarray(), m: ti.types.ndarray(),
                      offsets: ti.types.ndarray(), moments: ti.types.ndarray(),
                      periodic_x: ti.i32, periodic_y: ti.i32, scale: ti.f64):
    nx, ny = omega.shape[0], omega.shape[1]
    for i, j in ti.ndrange(nx, ny):
        total = 0.0
        for q in range(offsets.shape[0]):
            ii = i + offsets[q, 0]
            jj = j + offsets[q, 1]
            ki = 2 * i + offsets[q, 0]
            kj = 2 * j + offsets[q, 1]
            inside = True
            if periodic_x:
                ii = ii % nx
                ki = ki % (2 * nx)
            else:
                inside = inside and 0 <= ii < nx
            if periodic_y:
                jj = jj % ny
                kj = kj % (2 * ny)
            else:
                inside = inside and 0 <= jj < ny
            if inside:
                w = (moments[q, 0] * m[ki, kj, 0] + 2.0 * moments[q, 1] * m[ki, kj, 1]
                     + moments[q, 2] * m[ki, kj, 2])
                total += w * (omega[ii, jj] - omega[i, j])
        rate[i, j] = scale * jdet[i, j] * total


def _axis_pairs(n: int, d: int, periodic: bool):
    """(target, source, midpoint) node indices along one axis for the offset d."""
    if periodic:
        target = np.arange(n)
        return target, (target + d) % n, (2 * target + d) % (2 * n)
    target = np.arange(max(0, -d), min(n, n - d))
    return target, target + d, 2 * target + d


class AnisotropicPSE:
    """Explicit anisotropic PSE diffusion (Eq. 31) of the vorticity on a mapped lattice."""

    def __init__(self, lattice: MappedLattice, viscosity: float, kernel: str = "gaussian2",
                 core_ratio: float = 2.0, stepper: RungeKutta | None = None,
                 safety: float = 0.9, integrator: str = "substeps"):
        self.lattice = lattice
        self.viscosity = float(viscosity)
        self.kernel = get_anisotropic_pse_kernel(kernel)
        self.stepper = stepper or get_runge_kutta("rk4")
        self.safety = safety
        self.integrator = integrator
        self.epsilon = core_ratio * lattice.h
        self.scale = self.viscosity / self.epsilon**2
        stencil = lattice_theta(self.kernel, core_ratio)
        self.offsets = np.ascontiguousarray(stencil.offsets)
        self.moments = np.ascontiguousarray(stencil.moments)
        b = lattice.mapping.diffusion_tensor(lattice.reference_nodes(half=True))
        trace = (b[..., 0, 0] + b[..., 1, 1]) / 4.0          # tr(B) / (d + 2)
        self.m = np.ascontiguousarray(
            np.stack([b[..., 0, 0] - trace, b[..., 0, 1], b[..., 1, 1] - trace], axis=-1))
        self.jdet = np.ascontiguousarray(lattice.determinant())
        self.max_rate = self._gershgorin()
        self.bound = self.stepper.stability_bound()
        self.last_substeps = 0

    def _pairs(self):
        """Per stencil offset: target and source index grids and the pair weights."""
        n0, n1 = self.lattice.shape
        p0, p1 = self.lattice.periodic
        for (d0, d1), mom in zip(self.offsets, self.moments):
            t0, s0, k0 = _axis_pairs(n0, int(d0), p0)
            t1, s1, k1 = _axis_pairs(n1, int(d1), p1)
            mid = self.m[np.ix_(k0, k1)]
            weight = mom[0] * mid[..., 0] + 2 * mom[1] * mid[..., 1] + mom[2] * mid[..., 2]
            yield np.ix_(t0, t1), np.ix_(s0, s1), weight

    def rate_numpy(self, omega):
        """NumPy twin of the Taichi pair sum: d omega / dt on the nodes."""
        total = np.zeros(self.lattice.shape)
        for target, source, weight in self._pairs():
            total[target] += weight * (omega[source] - omega[target])
        return self.scale * self.jdet * total

    def _gershgorin(self) -> float:
        """A bound on the operator's spectral radius: max_p of |diagonal| + sum |off|."""
        absolute = np.zeros(self.lattice.shape)
        signed = np.zeros(self.lattice.shape)
        for target, _, weight in self._pairs():
            absolute[target] += np.abs(weight)
            signed[target] += weight
        return float((self.scale * self.jdet * (absolute + np.abs(signed))).max())

    def rate(self, omega):
        """d omega / dt on the nodes (the Taichi pair sum)."""
        omega = np.ascontiguousarray(omega, dtype=np.float64)
        out = np.empty_like(omega)
        p0, p1 = self.lattice.periodic
        _anisotropic_rate(omega, out, self.jdet, self.m, self.offsets, self.moments,
                          int(p0), int(p1), self.scale)
        return out

    def substeps(self, dt: float) -> int:
        """Sub-steps needed for a diffusion step of length dt."""
        return diffusion_substeps(dt, self.max_rate, self.bound, self.safety)

    def step(self, omega, dt: float):
        """The nodal vorticity diffused over dt (a new array); ``last_substeps`` the
        sub-steps taken (for RKL2, the rate evaluations)."""
        if self.integrator == "rkl2":
            omega, self.last_substeps = rkl2_integrate(
                np.asarray(omega, dtype=np.float64), self.rate, dt, self.max_rate, self.safety)
            return omega
        n = self.substeps(dt)
        self.last_substeps = n
        return self.stepper.integrate(lambda t, w: self.rate(w), omega, 0.0, dt, n)
