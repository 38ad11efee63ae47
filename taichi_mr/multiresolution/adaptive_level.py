"""A remeshed vortex particle level on an adaptive global map (2D AGM, seed Eqs. 32-33).

The particles sit on a uniform lattice of spacing h in the reference box of an
:class:`~taichi_mr.multiresolution.adaptive_map.AdaptiveMap` x = F(x_hat, t), the
tensor cubic B-spline map whose node values mu_j move with velocities V_j (Eq. 33).
The box maps onto itself (its walls stay put), so the reference box is the physical
region the level covers, and the vorticity must stay negligible near its edges. A
particle carries Gamma_p = omega_p v_p, v_p = h^2 det DF(x_hat_p). One step of dt:

1. node velocities V (:meth:`MapAdaptation.line_node_velocity`): relaxation on the time
   scale tau towards the map that equidistributes the monitor, line by line, plus a
   fraction beta of the flow velocity at the nodes; the monitor is the registered
   function of |grad omega| / max |omega| (and |lap omega| / max |omega|), computed on
   the lattice in physical coordinates;
2. the guard (:class:`MapGuard`): if the moved map mu + dt V breaks a bound, the
   particles are first remeshed onto a fresh equidistributed map (a
   re-initialisation, logged and counted); if the moved fresh map still breaks it, the
   fresh map is held for the step;
3. Heun's RK2 push in reference space, d x_hat / dt = DF^-1 (u - dF/dt) on the map
   mu + t V (:meth:`AdaptiveMap.reference_velocity`), u the blob velocity of the
   particles at their physical positions (direct sum or FMM); no inverse map is needed;
4. remeshing of Gamma in x_hat onto the lattice, which then lies under the moved map:
   omega = Gamma / v with the new volumes. The sum of Gamma is conserved exactly
   (what lands beyond the box is counted in ``lost_circulation``), then the quiet
   particles are released as on a static map;
5. for viscosity > 0, the anisotropic PSE of Eq. 31 with B and J of the moved map.

Only a re-initialisation inverts the map (Newton, :meth:`AdaptiveMap.inverse`): the
particles' physical positions under the old map are found in the fresh map's reference
box and remeshed there, which conserves the circulation as a remesh does.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.ndimage import map_coordinates

from ..errors import NumericalError, SceneError
from ..lattice.mapping import CustomMapping, Identity, MappedLattice
from .adaptive_map import AdaptiveMap, MapAdaptation, MapGuard
from .mapped import MappedLevelSolver

log = logging.getLogger(__name__)

# Finite-difference step, in reference spacings, for the monitor of an analytic field.
_ANALYTIC_STEP = 0.25
_GENTLER = ("lower multiresolution.agm.alpha, max_ratio or flow_fraction, or raise "
            "smoothing")


def as_mapping(amap: AdaptiveMap) -> CustomMapping:
    """The 2D adaptive map as a :class:`~taichi_mr.lattice.mapping.Mapping`."""
    return CustomMapping(amap.forward, amap.jacobian, amap.bounds, inverse=amap.inverse)


class AdaptiveLevelSolver(MappedLevelSolver):
    """Vortex particles on a 2D adaptive global map (see the module docstring).

    ``box`` ((lo_x, hi_x), (lo_y, hi_y)) is the region, ``map_cells`` the map lattice
    (cells per axis, at least 4 and at most half the particle cells), ``adaptation``
    the :class:`MapAdaptation` and ``guard`` the :class:`MapGuard`; the other
    parameters are those of :class:`~taichi_mr.multiresolution.mapped.MappedLevelSolver`.
    """

    def __init__(self, box, h: float, viscosity: float, vorticity, map_cells,
                 adaptation: MapAdaptation, guard: MapGuard = MapGuard(), **kwargs):
        identity = AdaptiveMap(box, map_cells)
        for axis, ((lo, hi), cells) in enumerate(zip(identity.bounds, identity.cells)):
            if 2 * cells * h > (hi - lo) * (1 + 1e-12):
                raise SceneError(
                    f"the map lattice ({cells} cells on axis {axis}) must be coarser than "
                    f"the particles: at least 2 particle cells per map cell "
                    f"({(hi - lo) / h:.6g} particle cells here).")
        if adaptation.max_ratio >= guard.max_stretch:
            raise SceneError(
                f"adaptation max_ratio {adaptation.max_ratio:g} must be below the guard's "
                f"max_stretch {guard.max_stretch:g}, or a fresh map would break the guard.")
        self.adaptation, self.guard = adaptation, guard
        self.h = float(h)
        self.reinitialisations = 0
        self.reference = MappedLattice(Identity(identity.bounds), h).reference_nodes()
        self.map = adaptation.equidistributed(identity, self._analytic_monitor(vorticity))
        why = guard.violation(self.map, self.reference)
        if why is not None:
            raise SceneError(f"the adaptation parameters break the map guard at the start: "
                             f"{why}; {_GENTLER}.")
        super().__init__(as_mapping(self.map), h, viscosity, vorticity, **kwargs)

    # -- the map ------------------------------------------------------------------
    def set_map(self, amap: AdaptiveMap) -> None:
        """Put the lattice under ``amap`` (the vorticity values stay on their nodes)."""
        self.map = amap
        self._set_mapping(as_mapping(amap))

    def _set_mapping(self, mapping) -> None:
        """The static level's placement, and DF at the nodes (the monitor uses it)."""
        super()._set_mapping(mapping)
        self.lattice_jacobian = mapping.jacobian(self.reference)

    def _monitor_values(self, gradient, laplacian, peak: float):
        scale = peak if peak > 0 else 1.0
        return self.adaptation.monitor_values(gradient / scale, np.abs(laplacian) / scale)

    def _analytic_monitor(self, vorticity):
        """M at physical points (..., 2) of an analytic vorticity (central differences)."""
        step = _ANALYTIC_STEP * self.h

        def monitor_at(points):
            x, y = points[..., 0], points[..., 1]
            centre = vorticity(x, y)
            east, west = vorticity(x + step, y), vorticity(x - step, y)
            north, south = vorticity(x, y + step), vorticity(x, y - step)
            gradient = np.hypot(east - west, north - south) / (2 * step)
            laplacian = (east + west + north + south - 4 * centre) / step**2
            return self._monitor_values(gradient, laplacian, float(np.abs(centre).max()))
        return monitor_at

    def _physical_gradient(self, values):
        """DF^-T grad_hat(values) on the lattice: the physical gradient (n0, n1, 2)."""
        reference = np.stack(np.gradient(values, self.h), axis=-1)
        return np.linalg.solve(np.swapaxes(self.lattice_jacobian, -1, -2),
                               reference[..., None])[..., 0]

    def lattice_monitor(self):
        """The monitor M of the current vorticity at the lattice nodes (n0, n1)."""
        gradient = self._physical_gradient(self.omega)
        laplacian = (self._physical_gradient(gradient[..., 0])[..., 0]
                     + self._physical_gradient(gradient[..., 1])[..., 1])
        return self._monitor_values(np.linalg.norm(gradient, axis=-1), laplacian,
                                    float(np.abs(self.omega).max()))

    def _reference_monitor(self, monitor):
        """M at reference points of the current map, interpolated from the lattice."""
        def monitor_at(xh):
            index = self.lattice.index_coordinates(xh)
            return map_coordinates(monitor, np.moveaxis(index, -1, 0), order=1,
                                   mode="nearest")
        return monitor_at

    def node_velocity(self):
        """V of Eq. 33 for the current state (coefficient shape)."""
        flow = None
        if self.adaptation.flow_fraction > 0:
            flow = self.velocity_at(self.map.coefficients.reshape(-1, 2)).reshape(
                self.map.coefficients.shape)
        return self.adaptation.line_node_velocity(
            self.map, self._reference_monitor(self.lattice_monitor()), flow)

    def check_start(self, dt: float) -> None:
        """Refuse (SceneError) adaptation parameters whose first step of length dt would
        move the map across a guard bound."""
        why = self.guard.violation(self.map.moved(self.node_velocity(), dt), self.reference)
        if why is not None:
            raise SceneError(f"the adaptation parameters break the map guard in the first "
                             f"step (dt = {dt:.3g}): {why}; {_GENTLER}, or shorten the "
                             "step.")

    def reinitialise(self) -> None:
        """Remesh the particles onto a fresh equidistributed map (conservative)."""
        monitor = self._reference_monitor(self.lattice_monitor())
        old = self.map
        fresh = self.adaptation.equidistributed(
            old, lambda points: monitor(old.inverse(points)))
        why = self.guard.violation(fresh, self.reference)
        if why is not None:
            raise NumericalError(f"a fresh equidistributed map breaks the guard ({why}); "
                                 "lower multiresolution.agm.max_ratio or relax the guard.")
        positions, gamma, _ = self._blobs()
        self.set_map(fresh)
        self.omega = self._remesh(fresh.inverse(positions), gamma) / self.volumes
        self.reinitialisations += 1
        log.info("AGM map re-initialised at t = %.6g (step %d), #%d", self.time, self.steps,
                 self.reinitialisations)

    def _guarded_node_velocity(self, dt: float):
        """V for this step, re-initialising the map first if mu + dt V breaks the guard."""
        velocity = self.node_velocity()
        why = self.guard.violation(self.map.moved(velocity, dt), self.reference)
        if why is None:
            return velocity
        log.info("AGM guard at t = %.6g: %s", self.time, why)
        self.reinitialise()
        velocity = self.node_velocity()
        if self.guard.violation(self.map.moved(velocity, dt), self.reference) is not None:
            return np.zeros_like(velocity)      # hold the fresh map for this step
        return velocity

    # -- stepping -------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance by dt: map velocity and guard, push in x_hat, remesh, diffuse."""
        if not (np.isfinite(dt) and dt >= 0):
            raise SceneError(f"a step needs dt >= 0, not {dt!r}.")
        velocity = self._guarded_node_velocity(dt)
        moved = self.map.moved(velocity, dt)
        active = self.active()
        if active.any():
            xh0 = self.reference[active]
            x0, gamma, cores = self._blobs()
            w0 = self.map.reference_velocity(xh0, self._velocity(x0, gamma, cores), velocity)
            xh1 = xh0 + dt * w0
            u1 = self._velocity(moved.forward(xh1), gamma, cores)
            xh = xh0 + 0.5 * dt * (w0 + moved.reference_velocity(xh1, u1, velocity))
            self.set_map(moved)
            self.omega = self._remesh(xh, gamma) / self.volumes
            self.release_quiet()
        else:
            self.set_map(moved)
        if self.diffusion is not None:
            self.omega = self.diffusion.step(self.omega, dt)
        self.time += dt
        self.steps += 1
