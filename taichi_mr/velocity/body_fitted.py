"""The velocity around a circular body: a polar annulus on its wall joined by Schwarz to a
Cartesian lattice outside a circle.

The fluid outside a circular body of radius R is covered twice (the two-subdomain case
of the review's Figure 4):

- an :class:`~taichi_mr.velocity.schwarz.Annulus` R <= r <= R_o about the body's centre,
  uniform or stretched in r, solved by :class:`~taichi_mr.velocity.schwarz.AnnulusPatch`
  with psi on the wall given (no-through: psi = U_b y - V_b x for a body translating at
  (U_b, V_b), 0 at rest) and psi on r = R_o taken from the lattice;
- a Cartesian lattice outside the circle r = a, R < a < R_o (:class:`Exterior`), solved
  by :class:`ExteriorPatch`: psi = Phi + H, Phi the unbounded lattice solve (the
  Vico-Greengard-Ferrando FFT) of the lattice's vorticity plus the free stream, H
  harmonic outside the circle, H = g - Phi on it for the data g taken from the annulus.
  Outside a circle a harmonic function is c_0 + b_0 log(r / a) + sum_n (a / r)^|n|
  (c_n e^{i n theta}), so H is exact from the Fourier coefficients of its data (as many
  as the circle's samples), and b_0 sets the circulation at infinity: psi ~ -Gamma_inf
  log(r) / (2 pi), Gamma_inf (Kelvin: 0 for a body and fluid started from rest) the sum
  of the fluid's vorticity and the body's bound circulation. What the lattice holds
  inside the circle changes nothing outside it (the data and b_0 absorb it), so a
  caller may extend the vorticity there in any smooth way.

The annulus' interior and the circle r = a exchange data (sixth-order Lagrange
interpolation in each lattice) by :func:`~taichi_mr.velocity.schwarz.schwarz_solve`; an
iteration contracts Fourier mode n of the error by A_n E_n, E_n = (a / R_o)^n the
exterior's decay and A_n = sinh(n L_a) / sinh(n L_o) the annulus' (L = log(r / R);
A_0 = L_a / L_o, E_0 = 1), so mode 0 is the slowest (:func:`predicted_rate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

from ..errors import SceneError
from .schwarz import (INTERPOLATION_ORDER, Annulus, AnnulusPatch, Region, SchwarzResult,
                      Subdomain, free_space, interpolate_points, schwarz_solve)


def _offsets(region: Region, center) -> np.ndarray:
    """The lattice's nodes relative to ``center``, as complex numbers (nx, ny)."""
    return (region.x[:, None] - center[0]) + 1j * (region.y[None, :] - center[1])


@dataclass(frozen=True)
class Exterior:
    """A Cartesian lattice (``lattice``) outside the circle r = ``radius`` about ``center``,
    taking psi on ``samples`` equispaced points of that circle; psi is given to others
    in the ring ``exchange`` = (r_in, r_out) (elsewhere only the velocity is computed)."""

    lattice: Region
    center: tuple
    radius: float
    samples: int
    exchange: tuple

    @property
    def h(self) -> float:
        return self.lattice.h

    @property
    def shape(self) -> tuple:
        return self.lattice.shape

    @property
    def angles(self) -> np.ndarray:
        return 2 * np.pi * np.arange(self.samples) / self.samples

    def ring(self) -> np.ndarray:
        """Mask of the circle's samples (all of them)."""
        return np.ones(self.samples, dtype=bool)

    def nodes(self, mask: np.ndarray) -> np.ndarray:
        t = self.angles[mask]
        return np.asarray(self.center) + self.radius * np.stack([np.cos(t), np.sin(t)], axis=1)

    def depth(self, points: np.ndarray) -> np.ndarray:
        """Distance of each point to the edge of the exchange ring outside the circle and
        inside the lattice (negative outside)."""
        r = np.hypot(*(np.asarray(points) - self.center).T)
        low, high = max(self.radius, self.exchange[0]), self.exchange[1]
        return np.minimum.reduce([self.lattice.depth(points), r - low, high - r])

    def weights(self, points: np.ndarray):
        return self.lattice.weights(points)

    def describe(self) -> str:
        return (f"lattice {self.lattice.describe()} outside r = {self.radius:.4g} about "
                f"({self.center[0]:.4g}, {self.center[1]:.4g})")


class ExteriorPatch:
    """psi = Phi + H on an :class:`Exterior`: Phi the unbounded solve of ``omega`` (on the
    lattice's nodes) plus the free stream (U, V), H harmonic outside the circle with the
    given data on it and the circulation at infinity ``circulation``."""

    needs_boundary = True

    def __init__(self, region: Exterior, omega: np.ndarray, circulation: float = 0.0,
                 free_stream=(0.0, 0.0), workers: int = 1):
        lattice = region.lattice
        self.region = region
        psi, u, v = free_space(lattice.h, omega, workers)
        X, Y = np.meshgrid(lattice.x, lattice.y, indexing="ij")
        self._phi = psi + free_stream[0] * Y - free_stream[1] * X
        self._phi_velocity = (u + free_stream[0], v + free_stream[1])
        self._phi_on_circle = interpolate_points(lattice, self._phi,
                                                 region.nodes(region.ring()))
        gamma = lattice.h**2 * float(np.sum(omega))
        self._log = (gamma - circulation) / (2 * np.pi)
        z = _offsets(lattice, region.center)
        self._outside = np.abs(z) > region.radius
        stencil = INTERPOLATION_ORDER * lattice.h
        low, high = region.exchange
        self._band = self._outside & (np.abs(z) >= low - stencil) & (np.abs(z) <= high + stencil)
        self._w_outside = region.radius / z[self._outside]
        self._w_band = region.radius / z[self._band]
        self._laurent = None

    def _coefficients(self, data: np.ndarray):
        """(c_0, f_1..f_N) with H = Re(c_0 + b_0 log(z / a) + sum f_n (a / z)^n)."""
        c = sfft.rfft(data - self._phi_on_circle) / len(data)
        f = 2 * np.conj(c[1:])
        if len(data) % 2 == 0:
            f[-1] /= 2                 # the Nyquist mode appears once
        return c[0].real, f

    def solve(self, boundary: np.ndarray) -> np.ndarray:
        """psi on the lattice's nodes (H on those about the exchange ring) for psi on the
        circle's samples ``boundary``."""
        c0, f = self._laurent = self._coefficients(boundary)
        w = self._w_band
        series = np.zeros_like(w)
        for coefficient in f[::-1]:
            series = (series + coefficient) * w
        psi = self._phi.copy()
        psi[self._band] += c0 - self._log * np.log(np.abs(w)) + series.real
        return psi

    def velocity(self, psi: np.ndarray):
        """(u, v) on the lattice's nodes outside the circle (zero inside), of the last
        solve: spectral for Phi, exact for H (dH/dz = (b_0 - sum n f_n w^n) / z)."""
        _, f = self._laurent
        w = self._w_outside
        series = np.zeros_like(w)
        for n in range(len(f), 0, -1):
            series = (series + n * f[n - 1]) * w
        derivative = (self._log - series) * w / self.region.radius
        u, v = (np.where(self._outside, component, 0.0) for component in self._phi_velocity)
        u[self._outside] -= derivative.imag
        v[self._outside] -= derivative.real
        return u, v


def predicted_rate(wall: float, circle: float, outer: float, modes: int = 64) -> float:
    """Contraction per multiplicative iteration of the annulus wall <= r <= outer and the
    lattice outside r = circle: the largest of A_n E_n over the Fourier modes."""
    la, lo = np.log(circle / wall), np.log(outer / wall)
    n = np.arange(1, modes + 1)
    rates = np.sinh(n * la) / np.sinh(n * lo) * (circle / outer) ** n
    return float(max(la / lo, rates.max()))


class AroundCircle:
    """The Schwarz solve of an annulus on a circular body's wall and a lattice outside the
    circle r = ``circle``: :meth:`solve` gives the velocity on both."""

    def __init__(self, annulus: Annulus, lattice: Region, circle: float, *,
                 circulation: float = 0.0, free_stream=(0.0, 0.0), body_velocity=(0.0, 0.0),
                 tol: float = 1e-10, max_iterations: int = 200, min_overlap: float = 0.0,
                 workers: int = 1):
        wall, outer = annulus.radii[[0, -1]]
        stencil = INTERPOLATION_ORDER * lattice.h
        if not wall < circle < outer - stencil:
            raise SceneError(
                f"the lattice's circle r = {circle:.4g} must lie between the wall r = "
                f"{wall:.4g} and the annulus' outer circle less the interpolation stencil "
                f"({outer - stencil:.4g}).")
        self.annulus = annulus
        self.exterior = Exterior(lattice, tuple(annulus.mapping.center), float(circle),
                                 annulus.shape[1], (outer - stencil, outer + lattice.h))
        self.circulation = float(circulation)
        self.free_stream = tuple(free_stream)
        self.body_velocity = tuple(body_velocity)
        self.tol, self.max_iterations = tol, max_iterations
        self.min_overlap, self.workers = min_overlap, workers

    def _wall(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """psi on the wall: the body's translation (no flow through it)."""
        cx, cy = self.annulus.mapping.center
        return self.body_velocity[0] * (y - cy) - self.body_velocity[1] * (x - cx)

    def solve(self, omega_annulus: np.ndarray, omega_lattice: np.ndarray,
              initial: SchwarzResult | None = None, free_stream=None):
        """((u, v) on the annulus' nodes, (u, v) on the lattice's nodes outside the circle,
        the :class:`SchwarzResult`) for the vorticity on each; ``initial`` warm-starts,
        ``free_stream`` replaces the one given at construction."""
        stream = self.free_stream if free_stream is None else tuple(free_stream)
        subdomains = [
            Subdomain(self.annulus, AnnulusPatch(self.annulus, omega_annulus), "annulus"),
            Subdomain(self.exterior, ExteriorPatch(self.exterior, omega_lattice,
                                                   self.circulation, stream,
                                                   self.workers), "lattice")]
        result = schwarz_solve(subdomains, self._wall, tol=self.tol,
                               max_iterations=self.max_iterations,
                               min_overlap=self.min_overlap, initial=initial)
        velocities = [sub.local.velocity(psi)
                      for sub, psi in zip(subdomains, result.streamfunctions)]
        return velocities[0], velocities[1], result
