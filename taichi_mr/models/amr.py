"""The remeshed vortex method on nested levels (``multiresolution.mode = "amr"``).

A :class:`~taichi_mr.multiresolution.hierarchy.Hierarchy` holds the levels; the
vorticity is the sum of their fields. One step:

1. velocity for every Runge-Kutta stage from nested free-space solves, level by level
   (:class:`~taichi_mr.multiresolution.nested_velocity.NestedVelocity`), or with
   ``velocity.solver = "schwarz"`` from the levels as Schwarz subdomains
   (:class:`~taichi_mr.multiresolution.nested_schwarz.NestedSchwarz`);
2. the push and remesh of each level on its own lattice (tensor product, or the
   dimension-split sweeps, each level in its own box's midpoint velocity);
3. diffusion of each level's share with its own operator (diffusion is linear and
   each share is smooth): the heat kernel or PSE, as ``discretization.diffusion``
   says;
4. synchronisation: values move to the level owning their node (restriction and
   prolongation, conservative): without it, the coarse share that the flow strains
   into filaments stays on the coarse level until the next adaptation (on the
   elliptical vortex study of docs/convergence.md the aspect-ratio history error 1.8x
   larger, for 5% less time);
5. every ``adapt_every`` steps, refinement by multiresolution detail, which splits
   the field for the new flags in place of step 4 (the split keeps the composite
   field, and the detail is measured on the composite);
6. release of quiet blocks per level, with the ledger.

All levels take the same step (the Lagrangian CFL step does not depend on h).

With a free stream, it is added to every level's velocity. With bodies, the region
around them (their penalization window and ``bodies.refine_band`` finest spacings
beyond) stays refined down to the finest level whatever its detail, and the bodies are
penalized there as on a uniform level (:class:`~taichi_mr.bodies.forcing.BodyForcing`):
the finest level's first-stage velocity is penalized before the push, the curl of the
change joins its vorticity, and the penalized velocity pushes its first stage. No
coarser level holds vorticity there (the synchronisation gives it all to the finest
level), so no other level needs the term.
"""

from __future__ import annotations

import math

import numpy as np

from ..backend import default_threads, real_dtype
from ..bodies.forces import vorticity_totals
from ..bodies.forcing import BodyForcing
from ..diagnostics import dense_moments, summed_moments
from ..errors import SceneError
from ..lattice import support
from ..lattice.boxes import KeptBox, margin_for
from ..lattice.level import node_storage
from ..multiresolution.hierarchy import Hierarchy
from ..multiresolution.nested_schwarz import NestedSchwarz
from ..multiresolution.nested_velocity import NestedVelocity
from ..operators.advection import displace_level
from ..operators.transfer import remesh_through_box, transfer_kernels
from ..scenes.initial import total_vorticity
from ..stepping.runge_kutta import get_runge_kutta
from ..stepping.split import split_transport
from ..stepping.stages import push_through_stages
from ..velocity.freespace import free_space_energy
from ..velocity.fmm import blob_velocity
from .uniform import sample_initial_support, support_box
from .protocol import ExportGrid
from .vorticity import VorticityModel


def check_nested_scene(scene, kernel) -> None:
    """SceneError unless the scene's choices are ones nested levels support."""
    if scene.get("domain.kind") == "periodic":
        raise SceneError("multiresolution.mode 'amr' needs domain.kind = 'unbounded'.")
    if scene.get("velocity.solver") not in ("auto", "freespace", "schwarz"):
        raise SceneError("multiresolution.mode 'amr' solves the velocity with 'auto' "
                         "(free space, level by level) or 'schwarz'; set velocity.solver "
                         "to one of them.")
    if scene.get("velocity.solver") == "schwarz":
        if scene.get("discretization.remesh_scheme") == "split":
            raise SceneError("discretization.remesh_scheme 'split' on nested levels needs "
                             "velocity.solver = 'auto' (free space, level by level).")
        overlap = scene.get("velocity.schwarz_overlap")
        if overlap <= kernel.support:
            raise SceneError(
                f"velocity.schwarz_overlap ({overlap} nodes) must be wider than the "
                f"support of the remeshing kernel {kernel.name!r} "
                f"({kernel.support} nodes).")
    refine = scene.get("multiresolution.refine_tolerance")
    coarsen = scene.get("multiresolution.coarsen_tolerance")
    if not coarsen < refine:
        raise SceneError(
            f"multiresolution.coarsen_tolerance ({coarsen:g}) must be smaller than "
            f"multiresolution.refine_tolerance ({refine:g}).")


def nested_velocity(scene, hierarchy, transfer, timers) -> NestedVelocity:
    """The velocity machinery ``velocity.solver`` names for the hierarchy."""
    workers = default_threads()
    if scene.get("velocity.solver") != "schwarz":
        return NestedVelocity(hierarchy, transfer, timers, workers)
    return NestedSchwarz(hierarchy, transfer, timers, workers,
                         halo=scene.get("velocity.schwarz_overlap"),
                         mode=scene.get("velocity.schwarz_variant"),
                         tol=scene.get("velocity.schwarz_tolerance"),
                         max_iterations=scene.get("velocity.schwarz_max_iterations"))


class AmrModel(VorticityModel):
    """The particles of a hierarchy of nested levels of spacing h / 2^l and their step."""

    def __init__(self, scene, clock):
        super().__init__(scene, clock)
        self.scheme = get_runge_kutta(scene.get("time.scheme"))
        self.adapt_every = scene.get("multiresolution.adapt_every")
        check_nested_scene(scene, self.kernel)
        self.split = scene.get("discretization.remesh_scheme") == "split"
        block = scene.get("discretization.block")
        capacity = int(math.ceil(scene.get("domain.capacity") / block) * block)
        self.hierarchy = Hierarchy(self.h, scene.get("domain.origin"), capacity,
                                   scene.get("multiresolution.levels"), block,
                                   self.kernel.name, scene.get("multiresolution.buffer"),
                                   **node_storage(self.scheme.stages, self.lattice_pse(scene)))
        try:
            self._assemble(scene)
        except BaseException:
            self.close()        # a refused scene gives its pooled lattices back
            raise

    def _assemble(self, scene) -> None:
        levels = self.hierarchy.levels
        self.transfer = transfer_kernels(self.kernel.name, False)
        self.diffusions = []
        if self.viscosity > 0:
            self.diffusions = [self.lattice_diffusion(scene, level) for level in levels]
        self.velocity = nested_velocity(scene, self.hierarchy, self.transfer, self.timers)
        self.velocity.margins = [self._margin_for(0.0, 0.0, levels[0].h)] * len(levels)
        self._remesh_boxes = [KeptBox(real_dtype()) for _ in levels]
        self._step_geometry = None
        self._speed = 0.0
        self.adaptations = 0
        self._adapt_args = (scene.get("multiresolution.refine_tolerance"),
                            scene.get("multiresolution.coarsen_tolerance"),
                            scene.get("multiresolution.indicator"))
        self.released = support.empty_ledger()
        self.velocity.stream = self.stream
        self.bodies = None
        self._step_fields = None
        if scene.bodies:
            self.bodies = BodyForcing(scene, levels[-1], self.clock)
            self._body_band = scene.get("bodies.refine_band") * levels[-1].h
            self.hierarchy.require(self.bodies.near(self._body_band))
        if self.window is not None:
            self.hierarchy.measure_inside(self.window)
        if self.vortices:
            sample_initial_support(levels[0], self.vortices, self.velocity.margins[0])
        self._release()
        vortices = self.vortices
        self.hierarchy.initialize(lambda x, y: total_vorticity(vortices, x, y),
                                  *self._adapt_args)
        self._release()
        self.released = support.empty_ledger()
        self.initial = self.moments()

    @property
    def levels(self) -> list:
        """The hierarchy's levels, coarsest first."""
        return self.hierarchy.levels

    def _margin_for(self, speed: float, dt: float, h: float) -> int:
        """Margin in pairs of nodes (a coarse level's, doubled, widens every finer box)."""
        return margin_for(speed, dt, h, self.kernel.support, self.split, granularity=2)

    # -- the step -----------------------------------------------------------------------
    def _displace_all(self, coefficients_of, nodes) -> None:
        """Set the displacements of every level with particles (``nodes``: their active
        nodes, None for an empty level) to ``coefficients_of(level)``, sum_s c_s k_s."""
        S = self.kernel.support
        velocity = self.velocity
        where = self.clock.where()
        for l, level in enumerate(self.levels):
            if nodes[l] is None:
                velocity.largest[l] = 0.0
                continue
            with self.timers("push"):
                velocity.largest[l] = displace_level(level, coefficients_of(level),
                                                     velocity.margins[l] - S - 1, where)

    def nodal_velocity(self, geometry=None):
        """(geometry, fields): the velocity of the particles on their nodes (the first
        stage of a step) from the solves of ``geometry`` (default: the current one),
        kept as every level's first stage velocity; ``fields`` the velocity boxes.
        (None, None) when no level holds particles. The free stream: at the clock's time."""
        self.stream_at(self.clock.time)
        if geometry is None:
            with self.timers("support"):
                geometry = self._geometry()
            if geometry is None:
                return None, None
        self._displace_all(lambda level: [], geometry.nodes)
        return geometry, self.velocity.solve(geometry, 0)

    def _geometry(self):
        """The boxes of the step's solves; the finest level's also hold the bodies'
        penalization window (the penalization makes particles there). The split scheme
        solves from level 0, so that every level's particles read a box of their own
        (see :class:`~taichi_mr.multiresolution.nested_velocity.NestedVelocity`)."""
        extra = None
        if self.bodies is not None:
            extra = {len(self.levels) - 1: self.bodies.window(self.levels[-1].block)}
        return self.velocity.geometry(root=0 if self.split else None, extra=extra)

    def rate(self) -> float:
        """||grad u||_inf over every level's velocity box (the first stage's velocity,
        which the step keeps), or the larger gradient the bodies' penalization makes."""
        self.velocity.start_step()
        geometry, fields = self.nodal_velocity()
        self._step_geometry, self._step_fields = geometry, fields
        if geometry is None:
            return 0.0              # no vorticity, no velocity: the step is the identity
        with self.timers("cfl"):
            gradient, self._speed = self.velocity.bounds(geometry, fields)
            if self.bodies is not None:
                l = len(self.levels) - 1
                gradient = self.wall_bounded(gradient,
                                             self.bodies.rate(*fields[l], geometry.boxes[l]))
        return gradient

    def advance(self, dt: float) -> None:
        """The rest of the step begun by :meth:`rate` (see the module docstring)."""
        if self._step_geometry is None:
            self.rate()
            if self._step_geometry is None:     # no vorticity: the step is the identity
                return
        geometry, self._step_geometry = self._step_geometry, None
        velocity = self.velocity
        # margins only grow, so the boxes keep their shapes
        margins = [self._margin_for(self._speed, dt, level.h) for level in self.levels]
        if margins != velocity.margins and any(m > n for m, n in zip(margins, velocity.margins)):
            velocity.margins = [max(m, n) for m, n in zip(margins, velocity.margins)]
            with self.timers("support"):
                geometry = self._geometry()
            self._step_fields = self.nodal_velocity(geometry)[1]
        fields, self._step_fields = self._step_fields, None
        if self.bodies is not None:
            self._penalize(geometry, fields, dt)
        def displace(row):
            self._displace_all(lambda level: dt / level.h * row, geometry.nodes)

        if self.split:
            split_transport(self.scheme, displace,
                            self.staged(lambda: velocity.solve(geometry, 1), dt, 0.5),
                            lambda fields, axis, stage: self._line_velocity(
                                geometry, fields, axis, stage),
                            lambda axis: self._remesh(geometry, axis))
        else:
            push_through_stages(self.scheme, displace,
                                self.staged(lambda stage: velocity.solve(geometry, stage), dt))
            self._remesh(geometry)
        if self.diffusions and dt > 0:
            with self.timers("diffusion"):
                for diffusion in self.diffusions:
                    diffusion.step(dt)
        if (self.clock.step + 1) % self.adapt_every == 0:
            with self.timers("adapt"):      # new flags, then the split for them
                if self.bodies is not None and self.bodies.penalization.moving:
                    self.hierarchy.require(self.bodies.near(self._body_band,
                                                            self.adapt_every * dt))
                self.hierarchy.adapt(*self._adapt_args)
                self.adaptations += 1
        else:
            with self.timers("synchronize"):
                self.hierarchy.synchronize()
        with self.timers("support"):
            self.carry_released(dt)
            self._release()
        velocity.finish_step()
        if self.bodies is not None:
            with self.timers("bodies"):
                self.bodies.record_impulse(vorticity_totals(summed_moments(self.levels),
                                                            self.released))

    def _line_velocity(self, geometry, fields, axis: int, stage: int) -> None:
        """Stage ``stage`` of every level's particles: the component along ``axis`` of
        its own level's velocity box, interpolated along the line (split sweeps)."""
        with self.timers("m2p"):
            for l, level in enumerate(self.levels):
                if geometry.nodes[l] is not None:
                    s = level.storage
                    self.transfer.interpolate_box_to_level_along(
                        s.omega, s.displacement, s.stage_velocity[stage], fields[l][axis],
                        *geometry.boxes[l], axis)

    def _remesh(self, geometry, axis: int | None = None) -> None:
        """Remesh every level's particles through its box (along ``axis`` only in a
        split sweep, after which the active nodes are the sweep's, not the step's)."""
        with self.timers("remesh"):
            for l, level in enumerate(self.levels):
                box = self.velocity.particle_box(l, geometry.nodes[l])
                if box is not None:
                    remesh_through_box(self.transfer, level, self.velocity.largest[l], box,
                                       self._remesh_boxes[l].zeroed(box[2:]), axis,
                                       bounds=None if axis is not None else geometry.nodes[l])

    def _penalize(self, geometry, fields, dt: float) -> None:
        """Penalize the finest level's first-stage velocity on the bodies (adding the
        curl of the change to its vorticity) and make it the velocity of that level's
        first stage, the new particles' included."""
        l = len(self.levels) - 1
        level, box, (u, v) = self.levels[l], geometry.boxes[l], fields[l]
        with self.timers("bodies"):
            self.bodies.apply(level, u, v, box, dt)
        with self.timers("m2p"):
            self.transfer.interpolate_box_to_level(level, level.storage.stage_velocity[0],
                                                   u, v, *box, 0.0)

    def _release(self) -> None:
        # level_peak fills the block peaks that release_quiet_blocks compares
        reference = max(support.level_peak(level) for level in self.levels)
        for level in self.levels:
            support.book_released(
                self.released,
                support.release_quiet_blocks(level, self.threshold, reference, self.window),
                self.clock.where())

    # -- evaluation ---------------------------------------------------------------------
    def level_particles(self) -> list:
        """Particles held per level: the nodes of its active blocks."""
        return [support.active_block_count(level) * level.block**2 for level in self.levels]

    def particle_count(self) -> int:
        """Particles held by every level."""
        return sum(self.level_particles())

    def _finest_box(self):
        """(level index, box) of the finest level's dense box holding all vorticity."""
        l = len(self.hierarchy) - 1
        # wide enough for the coarsest level's prolonged field (support * 2^l nodes)
        reach = self.kernel.support * 2**l
        return l, self.hierarchy.block_box(l, margin_blocks=1 + reach // self.levels[0].block)

    def composite(self):
        """(x, y, omega) of the composite vorticity sampled on the finest level's nodes
        over the box of the support."""
        l, box = self._finest_box()
        level = self.levels[l]
        if box is None:
            return np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))
        values = self.hierarchy.composite(l, box)
        i0, j0, nx, ny = box
        x, y = level.node_positions(np.arange(i0, i0 + nx)[:, None],
                                    np.arange(j0, j0 + ny)[None, :])
        return np.broadcast_to(x, values.shape), np.broadcast_to(y, values.shape), values

    lattice_vorticity = composite

    def support_box(self):
        """Level 0's dense box around its support (:func:`.uniform.support_box`)."""
        return support_box(self.levels[0], self.velocity.margins[0],
                           bounds=support.active_node_bounds(self.levels[0]))

    def moments(self) -> dict:
        """Moments of the composite vorticity on the finest level's nodes."""
        l, box = self._finest_box()
        level = self.levels[l]
        if box is None:
            return dense_moments(np.zeros((1, 1)), level.h, *level.origin)
        values = self.hierarchy.composite(l, box)
        x0, y0 = level.node_positions(box[0], box[1])
        return dense_moments(values, level.h, float(x0), float(y0))

    def vorticity_at(self, points) -> np.ndarray:
        """The composite vorticity at points (n, 2): the finest level's kernel
        interpolation of the composite field's samples on its nodes."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        l, box = self._finest_box()
        out = np.zeros((len(points), 2))
        if box is None or not len(points):
            return out[:, 0]
        S = self.kernel.support
        i0, j0, nx, ny = box
        i0, j0, nx, ny = i0 - S, j0 - S, nx + 2 * S, ny + 2 * S
        values = np.ascontiguousarray(self.hierarchy.composite(l, (i0, j0, nx, ny)))
        p = self.levels[l].to_index_units(points)
        inside = ((p[:, 0] >= i0 + S) & (p[:, 0] < i0 + nx - S - 1)
                  & (p[:, 1] >= j0 + S) & (p[:, 1] < j0 + ny - S - 1))
        if inside.any():
            got = np.zeros((int(inside.sum()), 2))
            self.transfer.interpolate_box_to_points(np.ascontiguousarray(p[inside]), got,
                                                    values, values, i0, j0, nx, ny)
            out[inside] = got
        return out[:, 0]

    def export_grids(self) -> list:
        """One grid per level (``fields_level_<l>.xdmf``): the composite field on the
        nodes of that level's active blocks, so that ParaView shows the levels."""
        h = self.hierarchy
        return [ExportGrid(f"_level_{l}", level,
                           lambda level=level: support.active_node_bounds(level),
                           lambda box, l=l: h.composite(l, box))
                for l, level in enumerate(h.levels)]

    def level_outlines(self) -> list:
        """The refined areas figures outline (:meth:`Hierarchy.outlines`)."""
        return self.hierarchy.outlines()

    def particle_nodes(self):
        """(level, i, j, omega) per level with particles: the node indices and values of
        its nonzero particles, in the order of :meth:`particles`."""
        for level in self.levels:
            box = support.active_node_bounds(level)
            if box is None:
                continue
            i0, j0, i1, j1 = box
            values = support.read_dense(level, i0, j0, i1 - i0, j1 - j0)
            ii, jj = np.nonzero(values)
            yield level, ii + i0, jj + j0, values[ii, jj]

    def particles(self):
        """(positions (n, 2), circulations (n,)) of every level's nonzero particles."""
        positions, strengths = [], []
        for level, i, j, omega in self.particle_nodes():
            x, y = level.node_positions(i, j)
            positions.append(np.stack([x, y], axis=1))
            strengths.append(omega * level.h**2)
        if not positions:
            return np.zeros((0, 2)), np.zeros(0)
        return np.concatenate(positions), np.concatenate(strengths)

    def velocity_at(self, points) -> np.ndarray:
        """Velocity (n, 2) at physical points: from the finest level whose velocity box
        holds the point, the blobs' sum (FMM) over all particles beyond the coarsest box."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        velocity = self.velocity
        geometry, fields = self.nodal_velocity()
        out = np.zeros((len(points), 2))
        if geometry is None:
            return out + (self.free_stream or 0.0)
        done = np.zeros(len(points), dtype=bool)
        for l, box, (u, v) in reversed(list(velocity.boxes(geometry, fields))):
            p = self.levels[l].to_index_units(points)
            r = velocity.valid_region(box)
            inside = ((p[:, 0] >= r[0]) & (p[:, 0] < r[2]) & (p[:, 1] >= r[1]) & (p[:, 1] < r[3]))
            pick = inside & ~done
            if pick.any():
                values = np.zeros((int(pick.sum()), 2))
                self.transfer.interpolate_box_to_points(
                    np.ascontiguousarray(p[pick]), values, u, v, *box)
                out[pick] = values
                done |= pick
        if not done.all():
            positions, gamma = self.particles()
            out[~done] = blob_velocity(positions, gamma, self.h, points[~done])
            if self.free_stream is not None:
                out[~done] += self.free_stream
        return out

    def streamfunction_energy(self) -> float:
        """E = 1/2 int psi omega of the composite field (finest-level solve)."""
        return free_space_energy(self.composite()[2], self.levels[-1].h)

    def diagnostics(self, energy: bool = True) -> dict:
        """The vorticity diagnostics (the energy None unless ``energy``;
        ``diffusion_substeps`` the most of any level's PSE), particles per level, the
        bodies' forces and the velocity solver's own (Schwarz: its iterations)."""
        extra = {f"particles_level_{l}": n for l, n in enumerate(self.level_particles())}
        if self.bodies is not None:
            extra |= self.bodies.diagnostics()
        extra |= self.velocity.diagnostics()
        return self._diagnostics(self.moments(),
                                 self.streamfunction_energy() if energy else None,
                                 self.released["circulation"],
                                 max((d.last_substeps for d in self.diffusions), default=0),
                                 extra)

    # -- state ----------------------------------------------------------------------------
    def state(self) -> dict:
        """Box margins, ledger, initial moments, counters, the bodies' force history,
        the velocity solver's counters, and per level its blocks, vorticity and
        refinement flags (displacements and stage values are recomputed every step)."""
        state = {"margins": np.asarray(self.velocity.margins, dtype=np.int64),
                 "released": dict(self.released), "initial": dict(self.initial),
                 "adaptations": self.adaptations,
                 "diffusion_substeps": np.asarray([d.last_substeps for d in self.diffusions],
                                                  dtype=np.int64),
                 "levels": self.hierarchy.state()}
        if self.bodies is not None:
            state["bodies"] = self.bodies.state()
        return state | self.velocity.state()

    def restore(self, state: dict) -> None:
        """Take the state :meth:`state` gave (SceneError when its levels differ)."""
        self.hierarchy.restore(state["levels"])
        self.velocity.margins = [int(m) for m in state["margins"]]
        self.released = dict(state["released"])
        self.initial = dict(state["initial"])
        self.adaptations = int(state["adaptations"])
        for diffusion, substeps in zip(self.diffusions, state["diffusion_substeps"]):
            diffusion.last_substeps = int(substeps)
        if self.bodies is not None:
            self.bodies.restore(state["bodies"])
        self.velocity.restore(state)

    def close(self) -> None:
        """Give every level's storage back; the model is unusable afterwards."""
        if self.hierarchy is not None:
            self.hierarchy.close()
            self.hierarchy = None
