"""The velocity of nested levels by free-space solves, level by level.

The vorticity is the sum of the levels' fields. Each level's particles are deposited
once a stage, at their own spacing, onto the level's velocity box. From the finest
level to the coarsest, a level's box then also receives the content of the finer box
restricted to its spacing (:meth:`InterlevelKernels.restrict`), so that the box of
level l holds G_l, the field of level l and every finer level at the spacing of level
l, and level 0's box holds everything. Each box is solved in free space: K_l G_l. From
the coarsest level to the finest, the velocity of level l on its box is

    u_l = K_l G_l + P (u_{l-1} - K_{l-1} R G_l),

its own solve plus the far field of the coarser levels: the coarser velocity less the
part that level l and the finer levels make at the coarser spacing (the solve of the
*hole*, the restricted G_l on its own box at the coarser spacing), interpolated at the
nodes of level l (P, the prolongation, the adjoint of the restriction R). Every
particle reads the velocity of its own level's box with the weights of its deposit.

So each particle is scattered and gathered once a stage, as on a uniform level, and
the particles of a level see the finer levels' vorticity at their own spacing and the
coarser levels' at the coarser spacing (where that vorticity is smooth: the
refinement's detail criterion). With P the adjoint of R the velocity is pairwise
antisymmetric: the pair of levels k < l meets through K_k only, level l's particles
deposited by R^(l-k) and read by P^(l-k), and the linear impulse is kept to round-off.

The coarsest level solved (the *root*) is level 0 unless a finer level's box that
holds every particle transforms fewer nodes (late in the elliptical vortex the finest
level holds nearly all of them): the particles of the levels coarser than the root are
then deposited onto the root's box with their own, wider kernel and read it back with
the same weights, and have no box of their own.

:class:`NestedVelocity` holds what the solves need between stages: the boxes' margins
and the levels' largest displacements (which the model's push sets), the solvers and
their cached kernels. :class:`~taichi_mr.multiresolution.nested_schwarz.NestedSchwarz`
solves the same levels as Schwarz subdomains instead.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..backend import scatter_by_tiles
from ..lattice import support
from ..operators.advection import velocity_bounds
from ..operators.interlevel import interlevel_kernels
from ..velocity.freespace import FreeSpaceSolver, box_size


class Geometry(NamedTuple):
    """The boxes of a step's velocity solves: node rectangles (i0, j0, nx, ny), each in
    its level's units; None for levels it has none for."""
    boxes: list     # per level its velocity box; with the Schwarz solver, its patches
    holes: list     # per level l > root the box of its hole, in level l - 1 units
    nodes: list     # per level the active nodes (i0, j0, i1, j1), or None
    root: int = 0   # the coarsest level solved: the coarser ones are carried to it


def rounded_box(i0, j0, i1, j1, nodes=False):
    """(i0, j0, nx, ny) of a box holding [i0, i1) x [j0, j1), its sides on the FFT
    ladder of :func:`box_size` and its first node even (so that the coarser nodes it
    reaches depend on its shape only), or (``nodes``) its sides less one node and its
    first node anywhere: a sine transform of n nodes is as fast as an FFT of 2 (n - 1)
    points."""
    out = []
    for lo, hi in ((i0, i1), (j0, j1)):
        if nodes:
            n = box_size(hi - lo - 1) + 1
            out.append((lo - (n - (hi - lo)) // 2, n))
            continue
        lo -= lo % 2
        n = box_size(hi - lo)
        shift = (n - (hi - lo)) // 2
        out.append((lo - shift + shift % 2, n))
    (i0, nx), (j0, ny) = out
    return i0, j0, nx, ny


def union(bounds, other):
    """The bounding rectangle (i0, j0, i1, j1) of two, either of which may be None."""
    if bounds is None or other is None:
        return other if bounds is None else bounds
    return (min(bounds[0], other[0]), min(bounds[1], other[1]), max(bounds[2], other[2]),
            max(bounds[3], other[3]))


class NestedVelocity:
    """Stage velocities of a hierarchy's particles by nested free-space solves (see the
    module docstring). ``margins``: per level the box margin (nodes), which holds every
    stage position of a step; ``largest``: per level the largest displacement of its
    particles (spacings), set by the push."""

    def __init__(self, hierarchy, transfer, timers, workers: int):
        self.hierarchy = hierarchy
        self.kernel = transfer.kernel
        self.transfer = transfer
        self.timers = timers
        self.workers = workers
        levels = hierarchy.levels
        self.interlevel = interlevel_kernels(self.kernel.name, 2 ** (len(levels) - 1))
        self.margins = [0] * len(levels)
        self.largest = [0.0] * len(levels)
        self.stream = None          # the FreeStream added to every level's velocity, or None
        self._build_solvers()

    def _build_solvers(self) -> None:
        """A free-space solver per level, and per level l > 0 one for its hole at the
        spacing of level l - 1."""
        levels = self.hierarchy.levels
        self.solvers = [FreeSpaceSolver(level.h, self.workers, cache_size=32)
                        for level in levels]
        self.hole_solvers = [None] + [FreeSpaceSolver(level.h, self.workers, cache_size=32)
                                      for level in levels[:-1]]

    def start_step(self) -> None:
        """Called before the solves of a step (nothing to do here)."""

    def finish_step(self) -> None:
        """Called after the solves of a step (nothing to do here)."""

    def diagnostics(self) -> dict:
        """The solver's own diagnostics columns (none here)."""
        return {}

    def state(self) -> dict:
        """What a restart of the solver needs (nothing here)."""
        return {}

    def restore(self, state: dict) -> None:
        """Take the :meth:`state` in a model's state (nothing here)."""

    def geometry(self, root: int | None = None, extra=None) -> Geometry | None:
        """The velocity and hole boxes of the levels from the coarsest level solved
        (``root``; by default the one whose solves transform the fewest nodes); None
        when no level holds particles. ``extra``: per level index a node rectangle
        (i0, j0, i1, j1) its particles' nodes are taken to cover too (where a body's
        penalization makes new ones). Raises CapacityError when a level's margin
        leaves its index range."""
        nodes = [support.active_node_bounds(level) for level in self.hierarchy.levels]
        for l, rectangle in (extra or {}).items():
            nodes[l] = union(nodes[l], rectangle)
        self.hierarchy.check_room(self.margins, nodes)
        if all(n is None for n in nodes):
            return None
        return self._layout(nodes, root)

    def _layout(self, nodes, root: int | None) -> Geometry:
        """The plan from ``root``, or the one of least transformed nodes."""
        if root is not None:
            return self._plan(nodes, root)
        finest = max(l for l, n in enumerate(nodes) if n is not None)
        plans = [self._plan(nodes, r) for r in range(finest + 1)]
        return min(plans, key=lambda g: sum(b[2] * b[3] for b in g.boxes[g.root:] + g.holes
                                            if b is not None))

    def _plan(self, nodes, root: int) -> Geometry:
        """From the finest level with particles to the root: each velocity box holds
        its level's particles with their margin and the hole of the next finer level,
        each hole the coarser nodes its box reaches (by restriction, and so by
        prolongation); the root's box also the deposits, with their own kernel, of the
        levels coarser than the root (which have no box)."""
        count = len(nodes)
        boxes, holes = [None] * count, [None] * count
        need = None         # the region (i0, j0, i1, j1) the next box must also hold
        for k in range(root):
            if nodes[k] is not None:
                i0, j0, nx, ny = self.particle_box(k, nodes[k], rounded=False)
                r = 2 ** (root - k)
                need = union(need, (i0 * r, j0 * r, (i0 + nx) * r, (j0 + ny) * r))
        finest = max(l for l, n in enumerate(nodes) if n is not None)
        coarser, need = need, None
        for l in range(finest, root - 1, -1):
            if l == root:
                need = union(need, coarser)
            if nodes[l] is not None:
                i0, j0, nx, ny = self.particle_box(l, nodes[l], rounded=False)
                need = union(need, (i0, j0, i0 + nx, j0 + ny))
            boxes[l] = rounded_box(*need)
            if l > root:
                holes[l] = self.coarse_reach(boxes[l])
                i0, j0, nx, ny = holes[l]
                need = (i0, j0, i0 + nx, j0 + ny)
        return Geometry(boxes, holes, nodes, root)

    def coarse_reach(self, box):
        """The box of the nodes of the lattice twice coarser that the kernel joins to the
        nodes of ``box`` (i0, j0, nx, ny)."""
        i0, j0, nx, ny = box
        (a0, a1), (b0, b1) = (self.interlevel.coarse_reach(i0, i0 + nx, 2),
                              self.interlevel.coarse_reach(j0, j0 + ny, 2))
        return a0, b0, a1 - a0, b1 - b0

    def particle_box(self, l: int, nodes, rounded: bool = True):
        """The box of level l's active nodes and margin, which holds every particle's
        stencil; its sides rounded up on the box-size ladder (``rounded``) so that it
        keeps its shape over many steps; None without particles."""
        if nodes is None:
            return None
        m = self.margins[l]
        nx, ny = nodes[2] - nodes[0] + 2 * m, nodes[3] - nodes[1] + 2 * m
        if rounded:
            nx, ny = box_size(nx), box_size(ny)
        return nodes[0] - m, nodes[1] - m, nx, ny

    def solve(self, geometry: Geometry, stage: int):
        """Set the stage velocity of each level's particles for their current
        displacements from its level's box, or below the root from the root's box with
        the weights of their deposit onto it (see the module docstring), the free
        stream included; returns the velocity (u, v) of every level's box (None for the
        levels without one)."""
        fields = self._fields(geometry)
        if self.stream is not None:
            for field in fields:
                if field is not None:
                    field[0][...] += self.stream.now[0]
                    field[1][...] += self.stream.now[1]
        root = geometry.root
        with self.timers("m2p"):
            for l, level in enumerate(self.hierarchy.levels):
                if geometry.nodes[l] is None:
                    continue        # no particle to move
                velocity = level.storage.stage_velocity[stage]
                if l < root:
                    velocity.fill(0)
                    s = level.storage
                    self.interlevel.take_box_to_level(s.omega, s.displacement, velocity,
                                                      *fields[root], *geometry.boxes[root],
                                                      2 ** (root - l), 1)
                    continue
                self.transfer.interpolate_box_to_level(level, velocity, *fields[l],
                                                       *geometry.boxes[l], self.largest[l])
        return fields

    def _sources(self, geometry: Geometry):
        """(boxes, holes): per level from the root the vorticity G_l of its box (its
        particles' deposit plus its hole's content; at the root also the coarser
        levels' particles, deposited with their own kernel) and of its hole (R G_l)."""
        boxes, holes, nodes, root = geometry
        levels = self.hierarchy.levels
        works, hole_works = [None] * len(levels), [None] * len(levels)
        for l in range(len(levels) - 1, root - 1, -1):
            if boxes[l] is None:
                continue
            work = self.solvers[l].workspace(*boxes[l][2:])
            if nodes[l] is not None:    # first: for particles on their nodes, a copy
                self.transfer.deposit_level_to_box(levels[l], work, *boxes[l],
                                                   self.largest[l], scatter_by_tiles(),
                                                   bounds=nodes[l])
            if l + 1 < len(levels) and hole_works[l + 1] is not None:
                hi0, hj0 = holes[l + 1][:2]
                hole = hole_works[l + 1]
                work[hi0 - boxes[l][0]:hi0 - boxes[l][0] + hole.shape[0],
                     hj0 - boxes[l][1]:hj0 - boxes[l][1] + hole.shape[1]] += hole
            if l > root:
                hole_works[l] = self.hole_solvers[l].workspace(*holes[l][2:])
                self.interlevel.restrict(work, boxes[l], hole_works[l], holes[l], 2)
            works[l] = work
        for k in range(root):
            self.interlevel.deposit_level_to_box(
                levels[k], works[root], *boxes[root], 2 ** (root - k), 1, self.largest[k],
                scatter_by_tiles(), nodes[k])
        return works, hole_works

    def _fields(self, geometry: Geometry) -> list:
        """The velocity (u, v) on every level's box from the root to the finest: its own
        solve plus the prolonged far field of the coarser levels."""
        boxes, holes, _, root = geometry
        with self.timers("p2m"):
            works, hole_works = self._sources(geometry)
        fields = [None] * len(boxes)
        for l in range(root, len(boxes)):
            box = boxes[l]
            if box is None:
                break
            nx, ny = box[2:]
            fields[l] = tuple(np.ascontiguousarray(c[:nx, :ny]) for c in
                              self._free_space(self.solvers[l], works[l], nx, ny))
            if l == root:
                continue
            hi0, hj0, hnx, hny = holes[l]
            hole = self._free_space(self.hole_solvers[l], hole_works[l], hnx, hny)
            a, b = hi0 - boxes[l - 1][0], hj0 - boxes[l - 1][1]
            far = tuple(np.ascontiguousarray(c[a:a + hnx, b:b + hny] - h[:hnx, :hny])
                        for c, h in zip(fields[l - 1], hole))
            with self.timers("m2p"):
                self.interlevel.prolong(far, holes[l], fields[l], box, (0, 0, nx, ny), 2)
        return fields

    def _free_space(self, solver, work, nx: int, ny: int):
        """(u, v) of a box from its free-space solver, the kernels of a new box shape
        booked apart."""
        with self.timers("kernels"):
            solver.prepare(nx, ny)
        with self.timers("fft"):
            return solver.velocity(work, nx, ny)

    def boxes(self, geometry: Geometry, fields):
        """(level, box, (u, v)) of every velocity box solved, coarsest level first (the
        boxes below the root hold restrictions, partial sums near their edges)."""
        for l in range(geometry.root, len(fields)):
            if fields[l] is not None:
                yield l, geometry.boxes[l], fields[l]

    def valid_region(self, box):
        """Where a velocity box is accurate (its level's units): all of it but the
        interpolation stencil at its edges."""
        S = self.kernel.support
        i0, j0, nx, ny = box
        return (i0 + S, j0 + S, i0 + nx - S - 1, j0 + ny - S - 1)

    def bounds(self, geometry: Geometry, fields):
        """Largest velocity gradient and speed over every level's velocity box."""
        gradient = speed = 0.0
        for l, box, (u, v) in self.boxes(geometry, fields):
            g, v = velocity_bounds(u, v, box[2], box[3], self.hierarchy.levels[l].h, False)
            gradient, speed = max(gradient, g), max(speed, v)
        return gradient, speed
