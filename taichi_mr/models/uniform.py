"""The remeshed vortex method on one uniform level (``multiresolution.mode = "uniform"``).

One step (seed Sec. 2):

1. velocity at the particles for every Runge-Kutta stage: the particles are
   deposited (P2M) onto a dense box around the support, the box's Poisson problem is
   solved by FFT, and the velocity is interpolated back (M2P); at the first stage the
   particles sit on the nodes, and both transfers are copies (no stencils);
2. the push: displacement = dt * sum_s b_s k_s;
3. remeshing of the circulation onto the lattice (activating the blocks it reaches);
4. diffusion (only when the viscosity is positive): the exact exponential of the
   lattice Laplacian, or PSE (``discretization.diffusion``);
5. release of blocks whose vorticity fell below the support threshold, with a ledger
   of what they carried.

With a free stream, it is added to every stage's velocity. With bodies
(:class:`~taichi_mr.bodies.forcing.BodyForcing`) the first stage's velocity is
penalized before the push, the curl of the change joins the vorticity, and the
penalized velocity pushes the particles' first stage (no further solve).

Only the pieces a scene needs are built: no diffusion operator when nu = 0, no body
term without bodies.
"""

from __future__ import annotations

import math

import numpy as np

from ..backend import default_threads, real_dtype, scatter_by_tiles
from ..bodies.forces import vorticity_totals
from ..bodies.forcing import BodyForcing
from ..diagnostics import level_moments
from ..errors import CapacityError, SceneError
from ..lattice import support
from ..lattice.boxes import KeptBox, check_capacity, margin_for
from ..lattice.level import Level, node_storage
from ..operators.advection import displace_level, velocity_bounds
from ..operators.transfer import interpolate_vorticity, remesh_through_box, transfer_kernels
from ..scenes.initial import total_vorticity
from ..stepping.runge_kutta import get_runge_kutta
from ..stepping.split import split_transport
from ..stepping.stages import push_through_stages
from ..velocity.freespace import FreeSpaceSolver, box_size
from ..velocity.fmm import blob_velocity
from ..velocity.periodic import PeriodicSolver
from .protocol import ExportGrid
from .vorticity import VorticityModel

MARGIN_BLOCKS = 1


def lattice_solver(scene, h: float, periodic: bool, workers: int):
    """The velocity solver of a uniform level that ``velocity.solver`` names."""
    name = scene.get("velocity.solver")
    if name == "auto":
        name = "periodic" if periodic else "freespace"
    if name == "periodic" and not periodic:
        raise SceneError("velocity.solver 'periodic' needs domain.kind = 'periodic'.")
    if name in ("freespace", "direct") and periodic:
        raise SceneError(f"velocity.solver {name!r} needs domain.kind = 'unbounded'.")
    if name == "direct":
        raise SceneError("velocity.solver 'direct' is a reference for velocity_at(); "
                         "choose 'freespace' to run a simulation.")
    if name not in ("freespace", "periodic"):
        raise SceneError(f"velocity.solver {name!r} is not a solver of a uniform level "
                         "(it serves multiresolution.mode 'amr' for 'schwarz', 'mapped' "
                         "and 'agm' for 'fmm'); choose 'auto', 'freespace' or "
                         "'periodic'.")
    if name == "periodic":
        return PeriodicSolver(h, workers)
    return FreeSpaceSolver(h, workers, cache_size=8)


def periodic_level(scene, h: float, **storage) -> Level:
    """The level that fills the periodic box of ``domain.origin`` and ``domain.size``
    (``storage``: its ``stages`` and ``rates``, see :class:`Level`)."""
    shape = []
    for length in scene.get("domain.size"):
        n = length / h
        if abs(n - round(n)) > 1e-9 * n or round(n) < 8:
            raise SceneError(
                f"domain.size {length:g} must be a whole number (>= 8) of "
                f"discretization.h = {h:g}.")
        shape.append(int(round(n)))
    block = next(b for b in (16, 8, 4, 2, 1) if shape[0] % b == 0 and shape[1] % b == 0)
    return Level(h, tuple(scene.get("domain.origin")), tuple(shape), periodic=True,
                 block=block, **storage)


def unbounded_level(scene, h: float, **storage) -> Level:
    """The square level of ``domain.capacity`` nodes per axis centred on
    ``domain.origin`` (``storage`` as for :func:`periodic_level`)."""
    block = scene.get("discretization.block")
    capacity = int(math.ceil(scene.get("domain.capacity") / block) * block)
    center = scene.get("domain.origin")
    origin = (center[0] - capacity // 2 * h, center[1] - capacity // 2 * h)
    return Level(h, origin, (capacity, capacity), periodic=False, block=block, **storage)


def sample_initial_support(level, vortices, margin: int) -> None:
    """Write the vortices' vorticity on the nodes of the rectangle that holds their
    extents (SceneError when it and ``margin`` nodes around it do not fit the level's
    index range)."""
    lows, highs = [], []
    for n, vortex in enumerate(vortices):
        extent = vortex.extent()
        if extent is None:
            raise SceneError(
                f"initial.vortex[{n}] of kind {vortex.kind!r} fills space and needs "
                "domain.kind = 'periodic'.")
        c = np.asarray(vortex.center)
        lows.append(c - extent)
        highs.append(c + extent)
    low = level.to_index_units(np.min(lows, axis=0)[None])[0]
    high = level.to_index_units(np.max(highs, axis=0)[None])[0]
    if not (low.min() >= 0 and high.max() <= max(level.shape)):   # also catches inf/NaN
        raise SceneError(
            "the initial vorticity does not fit the lattice's index range "
            f"(domain.capacity = {level.shape[0]} nodes per axis, h = {level.h:g}); "
            "raise domain.capacity or shrink the vortices.")
    i0, j0 = np.floor(low).astype(int) - 1
    i1, j1 = np.ceil(high).astype(int) + 2
    try:
        check_capacity(level, (i0, j0, i1, j1), margin)
    except CapacityError as err:     # at the start: the scene's lattice is too small
        raise SceneError(str(err)) from None
    x, y = level.node_positions(np.arange(i0, i1)[:, None], np.arange(j0, j1)[None, :])
    support.write_dense(level, total_vorticity(vortices, x, y), int(i0), int(j0),
                        threshold=0.0)


def sample_periodic(level, vortices) -> None:
    """Write the vortices' vorticity on every node of a periodic level (SceneError when
    it is not periodic in the box)."""
    nx, ny = level.shape
    x, y = level.node_positions(np.arange(nx + 1)[:, None], np.arange(ny + 1)[None, :])
    values = total_vorticity(vortices, x, y)
    scale = max(np.abs(values).max(), 1e-300)
    gap = max(np.abs(values[-1, :] - values[0, :]).max(),
              np.abs(values[:, -1] - values[:, 0]).max())
    if gap > 1e-10 * scale:
        raise SceneError(
            "the initial vorticity is not periodic in the domain box (it differs "
            f"by {gap / scale:.1e} of its peak across the box edges); choose a "
            "periodic initial condition or a larger box.")
    support.activate_all_blocks(level)
    support.write_dense(level, values[:nx, :ny], 0, 0, threshold=-1.0)


def wrap_points(level, points):
    """Physical points moved into a periodic level's box."""
    origin = np.asarray(level.origin)
    size = np.asarray(level.shape) * level.h
    return origin + np.mod(points - origin, size)


def support_box(level, margin: int, extra=None, bounds=None):
    """(i0, j0, nx, ny) of the dense box holding a level's support (``bounds``, its
    active nodes; a block at the lattice's centre when it has none) and the node
    rectangle ``extra`` with ``margin`` nodes around them, its sides on the FFT ladder
    (CapacityError when the margin leaves the index range)."""
    if bounds is None:
        c = level.shape[0] // 2
        bounds = (c, c, c + level.block, c + level.block)
    check_capacity(level, bounds, margin)
    i0, j0, i1, j1 = bounds
    if extra is not None:
        i0, j0 = min(i0, extra[0]), min(j0, extra[1])
        i1, j1 = max(i1, extra[2]), max(j1, extra[3])
    nx = box_size(i1 - i0 + 2 * margin)
    ny = box_size(j1 - j0 + 2 * margin)
    return (i0 - margin - (nx - (i1 - i0 + 2 * margin)) // 2,
            j0 - margin - (ny - (j1 - j0 + 2 * margin)) // 2, nx, ny)


class UniformModel(VorticityModel):
    """The particles of one uniform (sparse or periodic) level and their step."""

    def __init__(self, scene, clock):
        super().__init__(scene, clock)
        self.scheme = get_runge_kutta(scene.get("time.scheme"))
        self.split = scene.get("discretization.remesh_scheme") == "split"
        self.periodic = scene.get("domain.kind") == "periodic"
        pse = self.lattice_pse(scene)
        self.level = (periodic_level if self.periodic else unbounded_level)(
            scene, self.h, **node_storage(self.scheme.stages, pse))
        try:
            self._assemble(scene)
        except BaseException:
            self.close()        # a refused scene gives its pooled lattice back
            raise

    def _assemble(self, scene) -> None:
        """Everything after the lattice: operators, ledger, the initial field."""
        self.transfer = transfer_kernels(self.kernel.name, self.periodic)
        self._remesh_box = KeptBox(real_dtype())
        self.solver = lattice_solver(scene, self.h, self.periodic, default_threads())
        self.diffusion = self.lattice_diffusion(scene, self.level)
        self.margin = MARGIN_BLOCKS * self.level.block
        self._largest_displacement = 0.0
        self._step_box = None
        self._speed = 0.0
        self.released = support.empty_ledger()
        self.bodies = self._body_forcing(scene)
        self._step_velocity = None
        if self.periodic:
            sample_periodic(self.level, self.vortices)
        elif self.vortices:
            sample_initial_support(self.level, self.vortices, self.margin)
            self._release()
            self.released = support.empty_ledger()
        self.initial = self.moments()

    def _body_forcing(self, scene):
        """The bodies' penalization on the level (None without bodies)."""
        return BodyForcing(scene, self.level, self.clock) if scene.bodies else None

    # -- geometry of the velocity box ---------------------------------------------------
    def support_box(self, extra=None):
        """(i0, j0, nx, ny) of the dense box holding the support (and the node rectangle
        ``extra``) with the margin, its sides on the FFT ladder; the whole lattice of a
        periodic level."""
        if self.periodic:
            return 0, 0, self.level.shape[0], self.level.shape[1]
        if self.bodies is not None:
            window = self.bodies.window(self.level.block)
            extra = window if extra is None else (
                min(extra[0], window[0]), min(extra[1], window[1]),
                max(extra[2], window[2]), max(extra[3], window[3]))
        return support_box(self.level, self.margin, extra, self.active_bounds())

    def active_bounds(self):
        """(i0, j0, i1, j1): the node range of the support's blocks (None without any)."""
        return support.active_node_bounds(self.level)

    def _max_displacement(self) -> float:
        if self.periodic:
            return min(self.level.shape) / 4
        return self.margin - self.kernel.support - 1

    def _margin_for(self, speed: float, dt: float) -> int:
        block = self.level.block
        return margin_for(speed, dt, self.h, self.kernel.support, self.split,
                          granularity=block, least=MARGIN_BLOCKS * block)

    # -- the step -----------------------------------------------------------------------
    def _stage_velocity(self, box, stage: int):
        """Solve for the velocity of the particles at their current displacement."""
        s = self.level.storage
        i0, j0, nx, ny = box
        timers = self.timers
        with timers("p2m"):
            work = self.solver.workspace(nx, ny)
            self._deposit_to_box(work, box)
        with timers("kernels"):         # once per new box shape, then from the cache
            self.solver.prepare(nx, ny)
        with timers("fft"):
            u, v = self.solver.velocity(work, nx, ny)
        self._add_free_stream(u, v)
        with timers("m2p"):
            self.transfer.interpolate_box_to_level(self.level, s.stage_velocity[stage], u, v,
                                                   i0, j0, nx, ny, self._largest_displacement)
        return u, v

    def _add_free_stream(self, u, v) -> None:
        """Add the free stream (if any) to box velocities, in place."""
        if self.free_stream is not None:
            u += self.free_stream[0]
            v += self.free_stream[1]

    def _deposit_to_box(self, work, box) -> None:
        """P2M of the particles (at their current displacement) onto the dense box."""
        self.transfer.deposit_level_to_box(self.level, work, *box,
                                           self._largest_displacement, scatter_by_tiles())

    def _displace(self, coefficients) -> float:
        with self.timers("push"):
            largest = displace_level(self.level, coefficients, self._max_displacement(),
                                     self.clock.where())
        self._largest_displacement = largest
        return largest

    def rate(self) -> float:
        """||grad u||_inf of the current field (the first stage's velocity, which the
        step keeps), or the larger gradient the bodies' penalization makes."""
        with self.timers("support"):
            box = self.support_box()
        # the remesh put the particles on their nodes, where the first stage's transfers
        # are copies that do not read the displacement
        self._largest_displacement = 0.0
        u, v = self._stage_velocity(box, 0)
        with self.timers("cfl"):
            gradient, self._speed = velocity_bounds(u, v, box[2], box[3], self.h,
                                                    self.periodic)
            if self.bodies is not None:
                gradient = self.wall_bounded(gradient, self.bodies.rate(u, v, box))
        self._step_box = box
        self._step_velocity = u, v
        return gradient

    def advance(self, dt: float) -> None:
        """The rest of the step begun by :meth:`rate`: stages, push, remesh, diffusion,
        release."""
        if self._step_box is None:
            self.rate()
        box, self._step_box = self._step_box, None
        if not self.periodic:
            margin = self._margin_for(self._speed, dt)
            if margin > self.margin:
                self.margin = margin
                with self.timers("support"):
                    box = self.support_box()
                self.stream_at(self.clock.time)
                self._step_velocity = self._stage_velocity(box, 0)
        if self.bodies is not None:
            self._penalize(box, dt)
        scale = dt / self.h
        if self.split:
            self._split_push_and_remesh(box, scale, dt)
        else:
            push_through_stages(self.scheme, lambda row: self._displace(scale * row),
                                self.staged(lambda stage: self._stage_velocity(box, stage),
                                            dt))
            with self.timers("remesh"):
                self._remesh(box)
        if self.diffusion is not None and dt > 0:
            with self.timers("diffusion"):
                self.diffusion.step(dt)
        with self.timers("support"):
            self.carry_released(dt)
            self._release()
        if self.bodies is not None:
            with self.timers("bodies"):
                self.bodies.record_impulse(vorticity_totals(self.moments(),
                                                            self.released_ledger()))

    def _penalize(self, box, dt: float) -> None:
        """Penalize the first stage's velocity on the bodies (adding the curl of the
        change to the vorticity) and make it the velocity of the particles' first
        stage, the new ones' included."""
        u, v = self._step_velocity
        with self.timers("bodies"):
            self.bodies.apply(self.level, u, v, box, dt)
        with self.timers("m2p"):
            self.transfer.interpolate_box_to_level(
                self.level, self.level.storage.stage_velocity[0], u, v, *box, 0.0)

    def _split_push_and_remesh(self, box, scale: float, dt: float) -> None:
        """Dimension-split transport (:mod:`~taichi_mr.stepping.split`) in the velocity
        box's midpoint field (the stream's at t + dt / 2), interpolated along each
        sweep's lines."""
        def line_velocity(velocity, axis: int, stage: int) -> None:
            with self.timers("m2p"):
                self._interpolate_along(velocity[axis], box, axis, stage)

        def remesh(axis: int) -> None:
            with self.timers("remesh"):
                self._remesh(box, axis)

        split_transport(self.scheme, lambda row: self._displace(scale * row),
                        self.staged(lambda: self._stage_velocity(box, 1), dt, 0.5),
                        line_velocity, remesh)

    def _interpolate_along(self, component, box, axis: int, stage: int) -> None:
        """The box velocity's ``component`` along ``axis`` at the particles, as the
        stage's velocity along that axis (the other one zero)."""
        s = self.level.storage
        self.transfer.interpolate_box_to_level_along(
            s.omega, s.displacement, s.stage_velocity[stage], component, *box, axis)

    def _remesh(self, box, axis: int | None = None) -> None:
        """Remesh the particles through a dense box on the step's ``box`` (along
        ``axis`` only for a sweep of the split scheme)."""
        remesh_through_box(self.transfer, self.level, self._largest_displacement, box,
                           self._remesh_box.zeroed(box[2:]), axis)

    def _release(self) -> None:
        if self.periodic:
            return
        support.book_released(self.released,
                              support.release_quiet_blocks(self.level, self.threshold,
                                                           window=self.window),
                              self.clock.where())

    # -- evaluation ---------------------------------------------------------------------
    def particle_count(self) -> int:
        """Particles held: the nodes of the active blocks."""
        return support.active_block_count(self.level) * self.level.block**2

    def moments(self) -> dict:
        """Moments of the vorticity (see :func:`taichi_mr.diagnostics.level_moments`)."""
        return level_moments(self.level)

    def released_ledger(self) -> dict:
        """What the release has freed: circulation and moments (:mod:`.lattice.support`)."""
        return self.released

    def diagnostics(self, energy: bool = True) -> dict:
        """The vorticity diagnostics (the energy None unless ``energy``), the elliptical
        vortex's where the scene has one."""
        return self._diagnostics(self.moments(),
                                 self.streamfunction_energy() if energy else None,
                                 self.released_ledger()["circulation"],
                                 self.diffusion.last_substeps if self.diffusion else 0,
                                 self.bodies.diagnostics() if self.bodies else None)

    def vorticity_at(self, points) -> np.ndarray:
        """Vorticity interpolated (with the remeshing kernel) at physical points (n, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.periodic:
            points = wrap_points(self.level, points)
        return interpolate_vorticity(self.level, points, self.kernel.name)

    def velocity_at(self, points) -> np.ndarray:
        """Velocity (n, 2) at physical points from the lattice solve of the current field
        (the blobs' sum by the FMM for points far beyond the support)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        level = self.level
        if self.periodic:
            points = wrap_points(level, points)
        p = level.to_index_units(points)
        extra = None
        if not self.periodic and len(p):
            low = np.floor(p.min(axis=0)).astype(int) - self.kernel.support - 1
            high = np.ceil(p.max(axis=0)).astype(int) + self.kernel.support + 2
            extra = (low[0], low[1], high[0], high[1])
            bounds = self.active_bounds()
            if bounds is not None:
                span = max(high[0] - low[0], high[1] - low[1])
                if span > 4 * max(bounds[2] - bounds[0], bounds[3] - bounds[1], 256):
                    positions, gamma = self.particles()
                    return self._with_stream(
                        blob_velocity(positions, gamma, self.h, points))
        box = self.support_box(extra)
        self._displace([])
        i0, j0, nx, ny = box
        work = self.solver.workspace(nx, ny)
        self._deposit_to_box(work, box)
        u, v = self.solver.velocity(work, nx, ny)
        out = np.zeros((len(p), 2))
        self.transfer.interpolate_box_to_points(np.ascontiguousarray(p), out, u, v,
                                                i0, j0, nx, ny)
        return self._with_stream(out)

    def _with_stream(self, velocity):
        """The vortices' velocity (n, 2) plus the free stream at the clock's time."""
        self.stream_at(self.clock.time)
        if self.free_stream is not None:
            velocity += self.free_stream
        return velocity

    def lattice_vorticity(self):
        """(x, y, omega): node coordinates and vorticity on the dense box of the support."""
        i0, j0, nx, ny = self.support_box()
        values = self.read_field(i0, j0, nx, ny)
        x, y = self.level.node_positions(np.arange(i0, i0 + nx)[:, None],
                                         np.arange(j0, j0 + ny)[None, :])
        return np.broadcast_to(x, values.shape), np.broadcast_to(y, values.shape), values

    def export_grids(self) -> list:
        """The grid field exports write: the level (:class:`ExportGrid`)."""
        return [ExportGrid("", self.level, self.active_bounds,
                           lambda box: self.read_field(*box))]

    def read_field(self, i0: int, j0: int, nx: int, ny: int) -> np.ndarray:
        """The vorticity on nodes [i0, i0 + nx) x [j0, j0 + ny), 0 where inactive."""
        return support.read_dense(self.level, i0, j0, nx, ny)

    def particles(self):
        """(positions (n, 2), circulations (n,)) of the particles with nonzero strength."""
        i0, j0, nx, ny = self.support_box()
        values = self.read_field(i0, j0, nx, ny)
        ii, jj = np.nonzero(values)
        x, y = self.level.node_positions(ii + i0, jj + j0)
        return np.stack([x, y], axis=1), values[ii, jj] * self.h**2

    def streamfunction_energy(self) -> float:
        """E = 1/2 int psi omega (the conserved kinetic energy of the unbounded flow)."""
        i0, j0, nx, ny = self.support_box()
        self._displace([])
        work = self.solver.workspace(nx, ny)
        self._deposit_to_box(work, (i0, j0, nx, ny))
        omega = work[:nx, :ny].copy()
        psi = self.solver.streamfunction(work, nx, ny)[:nx, :ny]
        return 0.5 * float((psi * omega).sum()) * self.h**2

    # -- state ----------------------------------------------------------------------------
    def state(self) -> dict:
        """What persists between steps: the box margin (it grows with the flow speed and
        never shrinks), the ledger, the initial moments, the PSE's last sub-steps, the
        bodies' force history and the lattice (displacements and stage values are
        recomputed every step)."""
        state = {"margin": self.margin, "released": dict(self.released),
                 "initial": dict(self.initial),
                 "diffusion_substeps": self.diffusion.last_substeps if self.diffusion else 0,
                 "level": support.level_state(self.level)}
        if self.bodies is not None:
            state["bodies"] = self.bodies.state()
        return state

    def restore(self, state: dict) -> None:
        """Take the state :meth:`state` gave (SceneError when its lattice differs)."""
        support.restore_level(self.level, state["level"])
        self.margin = int(state["margin"])
        self.released = dict(state["released"])
        self.initial = dict(state["initial"])
        if self.diffusion is not None:
            self.diffusion.last_substeps = int(state["diffusion_substeps"])
        if self.bodies is not None:
            self.bodies.restore(state["bodies"])

    def close(self) -> None:
        """Give the lattice storage back; the model is unusable afterwards."""
        if self.level is not None:
            self.level.close()
            self.level = None
