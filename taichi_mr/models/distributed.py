"""One uniform level over many MPI ranks (``multiresolution.mode = "uniform"`` under
``mpiexec -n P``, P > 1).

The level's rows are cut into P slabs of whole blocks
(:class:`~taichi_mr.parallel.rows.Rows`) holding about as many particles each, again
at every step; each rank holds the particles of its slab, in a level of the full
index range whose other blocks stay inactive. A step is the serial
one (:class:`~.uniform.UniformModel`) with its dense boxes distributed by rows:

- P2M: each rank deposits its particles onto the rows their stencils reach, and the
  chunks are summed into the ranks that hold those rows of the velocity box
  (:func:`~taichi_mr.parallel.rows.add_rows`);
- the free-space solve on the box's rows, its transposes by mpi4py-fft
  (:class:`~taichi_mr.parallel.solves.DistributedFreeSpace`);
- M2P: each rank reads the velocity rows its particles' stencils reach
  (:func:`~taichi_mr.parallel.rows.take_rows`, the ghost rows);
- the remesh (tensor or split): deposits summed into the slabs' owners, so that particles that crossed
  a cut move to their new rank with their circulation;
- bodies: every rank penalizes the velocity of the bodies' window (which it reads
  whole: a small part of the box) and adds the curl to its own rows, so that every
  rank has the same forces;
- diffusion by the heat kernel on the same kind of distributed box; release, the
  time step's bounds and every diagnostic by global reductions, so that every rank
  takes the same step and reports the same numbers.

The results are the serial run's to round-off (the same boxes, spectra and
kernels; only the order of some sums differs). On a periodic lattice the windows
of rows and columns wrap. Not distributed yet: PSE diffusion, refused with one
sentence.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from ..backend import default_threads, scatter_by_tiles
from ..diagnostics import combine_index_moments, level_moments
from ..errors import SceneError
from ..lattice import support
from ..operators.advection import displace_level, velocity_bounds
from ..operators.transfer import transfer_kernels
from ..parallel.rows import Rows, add_rows, balanced_rows, even_rows, take_rows
from ..parallel.solves import DistributedBoxSolver, DistributedHeatKernel, global_bounds
from ..parallel.world import world
from .uniform import UniformModel


def refuse_undistributed(scene) -> None:
    """SceneError naming the setting of ``scene`` that cannot run on many ranks."""
    if scene.get("flow.viscosity") > 0 and scene.get("discretization.diffusion") == "pse":
        raise SceneError(f"discretization.diffusion = 'pse' does not run on "
                         f"{world().size} MPI ranks yet; run it on one process, or "
                         "choose 'heat-kernel' (docs/parallel.md).")


class DistributedUniformModel(UniformModel):
    """The particles of one uniform level (unbounded or periodic), held by the ranks'
    row slabs."""

    def __init__(self, scene, clock):
        refuse_undistributed(scene)
        self.world = world()
        self.owned = None
        super().__init__(scene, clock)

    def _assemble(self, scene) -> None:
        super()._assemble(scene)
        self.distributed = DistributedBoxSolver(self.world, self.solver, default_threads())
        # on a periodic lattice each rank's windows are deposited and read without
        # wrapping, their overhang folded back: rows by the routing, columns here
        self.period = self.level.shape[0] if self.periodic else None
        self.window_transfer = transfer_kernels(self.kernel.name, False) \
            if self.periodic else self.transfer
        self._own(self.support_box())

    def lattice_diffusion(self, scene, level):
        """The heat kernel on the ranks' slabs (None for an inviscid scene)."""
        if not self.viscosity > 0:
            return None
        return DistributedHeatKernel(level, self.viscosity, self.threshold or 0.0,
                                     default_threads(), self.world, lambda: self.owned)

    # -- who holds which rows -------------------------------------------------------------
    def _cut(self, box) -> None:
        """Cut the level's rows into slabs of whole blocks holding about as many
        particles each (even over ``box`` without any): the ranks' rows from the next
        remesh on, which moves the particles there."""
        level = self.level
        counts = np.zeros(level.blocks[0])
        found = support.active_block_map(level)
        if found is not None:
            b0, _, flags = found
            counts[b0:b0 + len(flags)] = flags.sum(axis=1)
        self.owned = balanced_rows(self.world.sum(counts), self.world.size, level.block)
        if self.owned is None:
            block, (i0, _, nx, _) = level.block, box
            cuts = even_rows(i0 // block * block, i0 + nx, self.world.size, block).bounds
            self.owned = Rows((0,) + cuts[1:-1] + (level.shape[0],))

    def _own(self, box) -> None:
        """:meth:`_cut`, and keep only this rank's rows of the field that every rank
        holds whole (once sampled or restored)."""
        self._cut(box)
        bounds = support.active_node_bounds(self.level)
        if bounds is not None:
            first, end = self.owned.of(self.world.rank)
            values = support.read_dense(self.level, bounds[0], bounds[1],
                                        bounds[2] - bounds[0], bounds[3] - bounds[1])
            values[:max(first - bounds[0], 0)] = 0.0
            values[max(end - bounds[0], 0):] = 0.0
            support.replace_from_box(self.level, values, bounds[0], bounds[1])

    def active_bounds(self):
        """The node range of every rank's support blocks (None without any)."""
        return global_bounds(self.world, support.active_node_bounds(self.level))

    def _reach(self) -> int:
        """Nodes beyond its particles a stencil reaches (at the largest displacement)."""
        return self.kernel.support + int(np.ceil(self._largest_displacement)) + 1

    def _window(self, box) -> tuple:
        """(first, end): the box rows this rank's particles' stencils reach (beyond
        the lattice's on a periodic one)."""
        i0, _, nx, _ = box
        bounds = support.active_node_bounds(self.level)
        if bounds is None:
            return i0, i0
        first, end = bounds[0] - self._reach(), bounds[2] + self._reach()
        return (first, end) if self.periodic else (max(first, i0), min(end, i0 + nx))

    def _deposit(self, box, axis: int | None = None):
        """P2M of this rank's particles onto the box rows they reach (along ``axis``
        only for a sweep of the split remesh): (values, first row)."""
        i0, j0, nx, ny = box
        first, end = self._window(box)
        pad = self._reach() if self.periodic else 0
        values = np.zeros((end - first, ny + 2 * pad))
        if end > first:
            self.window_transfer.deposit_level_to_box(
                self.level, values, first, j0 - pad, end - first, ny + 2 * pad,
                self._largest_displacement, scatter_by_tiles() and not self.periodic, axis)
        if pad:                          # the columns beyond the lattice wrap
            values[:, pad:2 * pad] += values[:, ny + pad:]
            values[:, ny:ny + pad] += values[:, :pad]
            values = np.ascontiguousarray(values[:, pad:ny + pad])
        return values, first

    def _reach_rows(self, box, rows, component):
        """(first, j0, values): the rows of the box field ``component`` (this rank's
        rows of ``rows``) that this rank's particles' stencils reach, from column j0
        (the lattice's columns wrapped beyond it on a periodic one)."""
        i0, j0, nx, ny = box
        first, end = self._window(box)
        read = take_rows(self.world, component, rows, first - i0, end - i0, self.period)
        if not self.periodic:
            return first, j0, read
        pad = self._reach()
        return first, j0 - pad, np.concatenate([read[:, ny - pad:], read, read[:, :pad]],
                                               axis=1)

    # -- the step -------------------------------------------------------------------------
    def _stage_velocity(self, box, stage: int):
        """The velocity at this rank's particles (their current displacement); returns
        (u, v) on its rows of the velocity box."""
        i0, j0, nx, ny = box
        timers = self.timers
        rows = self.distributed.rows(nx, ny)
        with timers("p2m"):
            values, first = self._deposit(box)
            held = add_rows(self.world, values, first - i0, rows, self.period)
        with timers("fft"):
            u, v = self.distributed.velocity(held, nx, ny)
        self._add_free_stream(u, v)
        with timers("m2p"):
            self._interpolate_rows(box, u, v, stage)
        return u, v

    def _interpolate_rows(self, box, u, v, stage: int) -> None:
        """M2P of (u, v), this rank's rows of the box, at its particles as the stage's
        velocity (reading the rows their stencils reach)."""
        rows = self.distributed.rows(*box[2:])
        (first, j0, u_read), (_, _, v_read) = (self._reach_rows(box, rows, w) for w in (u, v))
        if len(u_read):
            self.window_transfer.interpolate_box_to_level(
                self.level, self.level.storage.stage_velocity[stage], u_read, v_read,
                first, j0, *u_read.shape, self._largest_displacement)

    def _interpolate_along(self, component, box, axis: int, stage: int) -> None:
        """The line interpolation of the split remesh from the rows the particles reach."""
        first, j0, read = self._reach_rows(box, self.distributed.rows(*box[2:]), component)
        if len(read):
            s = self.level.storage
            self.window_transfer.interpolate_box_to_level_along(
                s.omega, s.displacement, s.stage_velocity[stage], read, first, j0,
                *read.shape, axis)

    def rate(self) -> float:
        """||grad u||_inf over every rank's rows (each difference reads one ghost row),
        or the larger gradient the bodies' penalization makes."""
        with self.timers("support"):
            box = self.support_box()
            self._cut(box)
        self._largest_displacement = 0.0
        self._step_velocity = self._stage_velocity(box, 0)
        with self.timers("cfl"):
            nx, ny = box[2:]
            rows = self.distributed.rows(nx, ny)
            first, end = rows.of(self.world.rank)
            first, end = (first - 1, end + 1) if self.periodic else (max(first - 1, 0),
                                                                     min(end + 1, nx))
            u, v = (take_rows(self.world, w, rows, first, end, self.period)
                    for w in self._step_velocity)
            if self.periodic:           # one wrapped column each side
                u, v = (np.concatenate([w[:, -1:], w, w[:, :1]], axis=1) for w in (u, v))
            gradient, speed = velocity_bounds(u, v, *u.shape, self.h, False)
            gradient, self._speed = self.world.max(gradient), self.world.max(speed)
            if self.bodies is not None:
                gradient = self.wall_bounded(gradient,
                                             self.bodies.rate(*self._at_bodies(box)))
        self._step_box = box
        return gradient

    def _at_bodies(self, box):
        """(u, v, rows box): the step's first velocity on the box rows of the bodies'
        window, on every rank."""
        i0, j0, nx, ny = box
        rows = self.distributed.rows(nx, ny)
        w0, _, w1, _ = self.bodies.penalization.window
        first, end = max(w0, i0), min(w1, i0 + nx)
        return (*(take_rows(self.world, w, rows, first - i0, end - i0)
                  for w in self._step_velocity), (first, j0, end - first, ny))

    def _penalize(self, box, dt: float) -> None:
        """Penalize on every rank the velocity of the bodies' window (which each rank
        reads whole); each adds the curl to its own rows, and takes the penalized
        velocity into its rows of the box and at its particles."""
        i0, j0, nx, ny = box
        u, v = self._step_velocity
        window_u, window_v, window = self._at_bodies(box)
        with self.timers("bodies"):
            self.bodies.apply(self.level, window_u, window_v, window, dt,
                              self.owned.of(self.world.rank))
        r0, r1 = self.distributed.rows(nx, ny).of(self.world.rank)
        first, end = max(r0, window[0] - i0), min(r1, window[0] - i0 + window[2])
        for held, penalized in ((u, window_u), (v, window_v)):
            if end > first:
                held[first - r0:end - r0] = penalized[first - (window[0] - i0):
                                                      end - (window[0] - i0)]
        with self.timers("m2p"):
            self._largest_displacement = 0.0
            self._interpolate_rows(box, u, v, 0)

    def _displace(self, coefficients) -> float:
        """The push on every rank; the largest displacement over all of them (so that
        every rank refuses a step together)."""
        with self.timers("push"):
            largest = displace_level(self.level, coefficients, self._max_displacement(),
                                     self.clock.where(), self.world.max)
        self._largest_displacement = largest
        return largest

    def _remesh(self, box, axis: int | None = None) -> None:
        """Remesh every rank's particles into the slabs' owners."""
        i0, j0, nx, ny = box
        values, first = self._deposit(box, axis)
        owned = self.owned.clipped(i0, i0 + nx)
        mine = add_rows(self.world, values, first, owned, self.period)
        start, stop = owned.of(self.world.rank)
        low, high = min(first, start), max(first + len(values), stop)
        if high > low:
            replaced = np.zeros((high - low, ny))
            replaced[start - low:stop - low] = mine
            support.replace_from_box(self.level, replaced, low, j0)

    def _release(self) -> None:
        if self.periodic:
            return
        peak = self.world.max(support.level_peak(self.level))
        support.book_released(self.released,
                              support.release_quiet_blocks(self.level, self.threshold,
                                                           reference=peak,
                                                           window=self.window),
                              self.clock.where())

    # -- evaluation: the same on every rank --------------------------------------------------
    def particle_count(self) -> int:
        """Particles held by all ranks."""
        return int(self.world.sum(super().particle_count()))

    def moments(self) -> dict:
        """Moments of the whole field."""
        return level_moments(self.level, partial(combine_index_moments, self.world))

    def released_ledger(self) -> dict:
        """What every rank's release has freed."""
        return {key: self.world.sum(value) for key, value in self.released.items()}

    def streamfunction_energy(self) -> float:
        """E = 1/2 int psi omega, by the distributed streamfunction."""
        i0, j0, nx, ny = box = self.support_box()
        self._largest_displacement = 0.0
        values, first = self._deposit(box)
        held = add_rows(self.world, values, first - i0, self.distributed.rows(nx, ny),
                        self.period)
        psi = self.distributed.streamfunction(held, nx, ny)
        return 0.5 * self.world.sum(float((psi * held).sum())) * self.h**2

    def vorticity_at(self, points) -> np.ndarray:
        """The whole field's vorticity at physical points, on every rank."""
        return self.world.sum(super().vorticity_at(points))

    def _deposit_to_box(self, work, box) -> None:
        """P2M of every rank's particles onto the whole box, on every rank (for
        :meth:`velocity_at`)."""
        super()._deposit_to_box(work, box)
        work[:] = self.world.sum(work)

    def read_field(self, i0: int, j0: int, nx: int, ny: int) -> np.ndarray:
        """The whole field's vorticity on the nodes, on every rank."""
        return self.world.sum(super().read_field(i0, j0, nx, ny))

    # -- state ----------------------------------------------------------------------------
    def state(self) -> dict:
        """The serial model's state of the whole field (the same on every rank)."""
        state = super().state()
        bounds = self.active_bounds() or (0, 0, 0, 0)
        blocks = np.concatenate(self.world.gather(support.active_blocks(self.level)))
        state["level"] |= {
            "box": np.asarray(bounds, dtype=np.int64),
            "blocks": blocks[np.lexsort((blocks[:, 1], blocks[:, 0]))],
            "vorticity": self.read_field(bounds[0], bounds[1], bounds[2] - bounds[0],
                                         bounds[3] - bounds[1])}
        state["released"] = self.released_ledger()
        return state

    def restore(self, state: dict) -> None:
        """Take a state of the whole field (written on any number of ranks)."""
        super().restore(state)
        if not self.world.root:
            self.released = support.empty_ledger()
        self._own(self.support_box())
