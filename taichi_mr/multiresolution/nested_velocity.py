"""The velocity of nested levels by free-space solves, level by level.

The vorticity is the sum of the levels' fields. The box of level l receives every
particle whose node lies in the level's *cut* (a rectangle around the level's support,
nested in the coarser cuts), deposited at level l's spacing (coarser particles with
their own, wider kernel: the field they stand for); its free-space solve gives their
velocity exactly at that resolution. The particles outside the cut act through the
coarser level: the coarser box's velocity less that of the cut's particles deposited
at the coarser spacing (the hole). A particle sums these pieces over the levels whose
cut holds it, each read with the weights of its deposit onto that box, so the velocity
is pairwise antisymmetric and the linear impulse is kept to round-off. A finer level's
particles reach a coarser lattice through their deposit on their own lattice, whose
node values are deposited in turn (restriction), and read a coarser piece through its
interpolation at their own nodes (prolongation, the adjoint): each particle is
scattered and gathered once a stage, as on a uniform level; for particles on their
nodes (the first stage) this is the direct deposit.

:class:`NestedVelocity` holds what the solves need between stages: the boxes' margins
and the levels' largest displacements (which the model's push sets), the solvers and
their cached kernels. :class:`~taichi_mr.multiresolution.nested_schwarz.NestedSchwarz`
solves the same levels as Schwarz subdomains instead.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..backend import scatter_by_tiles
from ..lattice import support
from ..operators.advection import velocity_bounds
from ..operators.interlevel import interlevel_kernels
from ..velocity.freespace import FreeSpaceSolver, box_size

# Distance (coarsest-level nodes) between a level's support and the edge of its cut.
CUT_MARGIN = 6
UNBOUNDED = 2**30
NOTHING = (0, 0, 0, 0)      # an empty cut
EVERYTHING = (-UNBOUNDED, -UNBOUNDED, UNBOUNDED, UNBOUNDED)


def scaled(bounds, r: int) -> np.ndarray:
    """A rectangle of level-0 nodes in the units of a level r times finer (int32)."""
    return np.array([max(v * r, -UNBOUNDED) if v < 0 else min(v * r, UNBOUNDED)
                     for v in bounds], dtype=np.int32)


class Geometry(NamedTuple):
    """The boxes of a step's velocity solves: node rectangles (i0, j0, nx, ny), each in
    its level's units unless said otherwise; None for levels it has none for."""
    cuts: list      # per level, (i0, j0, i1, j1) in level-0 units; None with Schwarz
    boxes: list     # per level its velocity box; with the Schwarz solver, its patches
    holes: list     # per level l > 0 the hole, in level l - 1 units
    own: list       # per level l > 0 the box of its particles' own deposit and reads
    nodes: list     # per level the active nodes (i0, j0, i1, j1), or None
    root: int = 0   # the coarsest level solved: its box holds every particle


def ratios(k: int, target: int):
    """(up, down): how many times level ``target`` is finer, or coarser, than level k."""
    return (2 ** (target - k), 1) if k <= target else (1, 2 ** (k - target))


def rounded_box(i0, j0, i1, j1, nodes=False):
    """(i0, j0, nx, ny) of a box holding [i0, i1) x [j0, j1), its sides on the FFT
    ladder of :func:`box_size`, or (``nodes``) its sides less one node: a sine
    transform of n nodes is as fast as an FFT of 2 (n - 1) points."""
    extra = int(nodes)
    nx, ny = box_size(i1 - i0 - extra) + extra, box_size(j1 - j0 - extra) + extra
    return i0 - (nx - (i1 - i0)) // 2, j0 - (ny - (j1 - j0)) // 2, nx, ny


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

    def geometry(self, root: int | None = None) -> Geometry:
        """The cuts (level-0 units), velocity boxes, hole boxes (level l-1 units) and own
        boxes of the levels. The coarsest level solved (``root``; by default the one
        whose boxes hold the fewest nodes, see :meth:`_plan`); None when no level holds
        particles. Raises CapacityError when a level's margin leaves its index range."""
        nodes = [support.active_node_bounds(level) for level in self.hierarchy.levels]
        self.hierarchy.check_room(self.margins, nodes)
        if all(n is None for n in nodes):
            return None
        return self._layout(nodes, root)

    def _layout(self, nodes, root: int | None) -> Geometry:
        """The cuts, nested in each other around the finer levels' supports, and the
        plan from ``root`` (by default the cheapest)."""
        count = len(nodes)
        cuts = [None] * count
        cuts[0] = EVERYTHING
        for l in range(1, count):
            b = self.hierarchy.bounds(0, first=l, nodes=nodes)   # levels l and finer
            if b is None:
                break
            cut = (b[0] - CUT_MARGIN, b[1] - CUT_MARGIN, b[2] + CUT_MARGIN, b[3] + CUT_MARGIN)
            prev = cuts[l - 1]
            cuts[l] = (max(cut[0], prev[0]), max(cut[1], prev[1]),
                       min(cut[2], prev[2]), min(cut[3], prev[3]))
        if root is not None:
            return self._plan(root, cuts, nodes)
        plans = [self._plan(r, cuts, nodes) for r in range(self._finest(cuts) + 1)]
        return min(reversed(plans), key=lambda g: sum(
            box[2] * box[3] for box in g.boxes + g.holes if box is not None))

    def _plan(self, root: int, cuts, nodes) -> Geometry:
        """The boxes of a solve from level ``root``: its box holds every particle (those
        of coarser levels deposited with their own, wider kernel), each finer level's
        box its cut, each finer level's hole its cut at the coarser spacing. From level
        0 the coarse far field reaches the finer levels through the holes; from a finer
        root, where the coarser particles are few and near the finer levels (late in the
        elliptical vortex: filaments of level 0 around the fine level), one box at the
        root's spacing replaces the coarser boxes and holes, often with fewer nodes, and
        solves the coarser particles more finely."""
        count = len(self.hierarchy)
        S = self.kernel.support
        cuts = list(cuts)
        cuts[root] = cuts[0]
        own = [None] + [self.particle_box(l, nodes[l], rounded=False)
                        if l > root or l == root == self._finest(cuts) else None
                        for l in range(1, count)]
        boxes = [None] * count
        holes = [None] * count
        need = None         # region (level-l units) the box of level l must also hold
        for l in range(count - 1, root - 1, -1):
            if cuts[l] is None:
                continue
            reach = max(self.margins[k] * 2 ** (l - k) for k in range(l + 1))
            if l == root:
                region = self.hierarchy.bounds(l, nodes=nodes)
            else:
                r = 2**l
                region = tuple(c * r for c in cuts[l])
            i0, j0 = region[0] - reach, region[1] - reach
            i1, j1 = region[2] + reach, region[3] + reach
            if need is not None:
                i0, j0 = min(i0, need[0]), min(j0, need[1])
                i1, j1 = max(i1, need[2]), max(j1, need[3])
            boxes[l] = rounded_box(i0, j0, i1, j1)
            if l > root:
                # the stencils at level l-1's spacing of every particle in the cut, and
                # the coarse nodes the own boxes of levels l and finer reach
                moved = max(math.ceil((self.margins[k] - S - 1) * 2.0 ** (l - 1 - k))
                            for k in range(count))
                c = [v * 2 ** (l - 1) for v in cuts[l]]
                edge = moved + S + 1
                hole = [c[0] - edge, c[1] - edge, c[2] + edge, c[3] + edge]
                for k in range(l, count):
                    if own[k] is not None:
                        gi0, gj0, gnx, gny = own[k]
                        d = 2 ** (k - l + 1)
                        hole = [min(hole[0], gi0 // d - S), min(hole[1], gj0 // d - S),
                                max(hole[2], (gi0 + gnx - 1) // d + S + 1),
                                max(hole[3], (gj0 + gny - 1) // d + S + 1)]
                holes[l] = rounded_box(*hole)
                hi0, hj0, hnx, hny = holes[l]
                need = (hi0, hj0, hi0 + hnx, hj0 + hny)
        return Geometry(cuts, boxes, holes, own, nodes, root)

    @staticmethod
    def _finest(cuts) -> int:
        """The finest level with particles (the last with a cut)."""
        return max(l for l, cut in enumerate(cuts) if cut is not None)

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


    def _deposit(self, work, target: int, box, cut, exclude=None, below=None,
                 nodes=None) -> None:
        """Deposit every level's (or every level below ``below``'s) particles with nodes
        in ``cut`` but not in ``exclude`` (level-0 units) onto the dense ``box`` of level
        ``target`` (``nodes``: the levels' active nodes, if known)."""
        for k, level in enumerate(self.hierarchy.levels[:below]):
            self.interlevel.deposit_level_to_box(
                level, work, *box, scaled(cut, 2**k), scaled(exclude or NOTHING, 2**k),
                *ratios(k, target), self.largest[k], scatter_by_tiles(),
                None if nodes is None else nodes[k])

    def _deposits(self, geometry: Geometry):
        """Box and hole vorticity of every level. The hole of level l (every particle in
        its cut, at level l-1's spacing) is also the part of level l-1's box those
        particles make. The particles of a level l > 0 reach the coarser holes as their
        deposit on their own lattice (their own box) deposited in turn, node by node,
        onto the coarser lattice (:meth:`InterlevelKernels.restrict`): one scatter of
        each particle, not one per coarser level. The finest level's own box is part of
        its velocity box; the particles of the coarser levels are deposited directly."""
        cuts, boxes, holes, own, nodes, _ = geometry
        count = len(self.hierarchy)
        levels = self.hierarchy.levels
        own_works = [None] * count
        for k in range(1, count):
            if own[k] is not None:
                own_works[k] = np.zeros(own[k][2:])
                self.transfer.deposit_level_to_box(levels[k], own_works[k], *own[k],
                                                   self.largest[k], scatter_by_tiles(),
                                                   bounds=nodes[k])
        works, hole_works = [None] * count, [None] * count
        for l in range(count - 1, -1, -1):
            if boxes[l] is None:
                continue
            i0, j0, nx, ny = boxes[l]
            if holes[l] is not None:
                hole = self.hole_solvers[l].workspace(*holes[l][2:])
                for k in range(l, count):
                    if own_works[k] is not None:
                        self.interlevel.restrict(own_works[k], own[k], hole, holes[l],
                                                 2 ** (k - l + 1))
                self._deposit(hole, l - 1, holes[l], cuts[l], below=l, nodes=nodes)
                hole_works[l] = hole
            work = self.solvers[l].workspace(nx, ny)
            finer = l + 1 < count and boxes[l + 1] is not None
            if finer:
                self._deposit(work, l, boxes[l], cuts[l], cuts[l + 1], below=l + 1,
                              nodes=nodes)
                hi0, hj0, hnx, hny = holes[l + 1]
                work[hi0 - i0:hi0 - i0 + hnx, hj0 - j0:hj0 - j0 + hny] += hole_works[l + 1]
            else:
                # the finest level with particles: all of them are in its cut
                mine = own_works[l] is not None
                self._deposit(work, l, boxes[l], cuts[l], below=l if mine else l + 1,
                              nodes=nodes)
                if mine:
                    gi0, gj0, gnx, gny = own[l]
                    work[gi0 - i0:gi0 - i0 + gnx, gj0 - j0:gj0 - j0 + gny] += own_works[l]
            works[l] = work
        return works, hole_works

    def solve(self, geometry: Geometry, stage: int):
        """The stage velocity of each level's particles for their current displacements:
        the sum of the pieces of every level whose cut holds the particle (see
        :meth:`_add_pieces`). At the first stage, returns the velocity boxes of every
        level (for the time step and :meth:`velocity_at`)."""
        fields, pieces = self._nested_fields(geometry, stage == 0)
        with self.timers("m2p"):
            for k, level in enumerate(self.hierarchy.levels):
                self._add_pieces(k, level.storage.stage_velocity[stage], geometry, pieces)
        return fields

    def _add_pieces(self, k: int, velocity, geometry: Geometry, pieces) -> None:
        """Set the velocity of level k's particles to the sum over the levels j whose
        cut holds them of level j's piece: its own solve (j the finest such level) or
        its far field on the hole of level j + 1 (coarser ones), each interpolated with
        the weights the particle's deposit onto that box has. The pieces of coarser
        levels are summed on the particles' own box first (``own``, see
        :meth:`_nested_fields`), which they read with the weights of their own deposit.
        Every pair of particles then acts on each other through the same boxes with
        adjoint deposit and interpolation, so the velocity is pairwise antisymmetric and
        the linear impulse is kept."""
        cuts, boxes, holes = geometry[:3]
        near, far, own = pieces
        level = self.hierarchy.levels[k]
        if own[k] is None:
            velocity.fill(0)
        else:
            self.transfer.interpolate_box_to_level(level, velocity, *own[k],
                                                   *geometry.own[k], self.largest[k])
        s = level.storage
        add = self.interlevel.add_box_to_level
        r = 2**k
        for j in range(max(k, geometry.root), len(near)):
            if near[j] is None:
                break
            finer = j + 1 < len(near) and near[j + 1] is not None
            if j == k and not finer and own[k] is not None:
                break       # the finest level's own solve is in its own box
            add(s.omega, s.displacement, velocity, *near[j], *boxes[j], scaled(cuts[j], r),
                scaled(cuts[j + 1] if finer else NOTHING, r), *ratios(k, j))
            if finer:
                add(s.omega, s.displacement, velocity, *far[j + 1], *holes[j + 1],
                    scaled(cuts[j + 1], r), scaled(NOTHING, r), *ratios(k, j))

    def _nested_fields(self, geometry: Geometry, complete: bool):
        """The pieces the particles take (free-space solves level by level): each
        level's own solve (near), on the hole of every level l finer than the root the
        far field of level l - 1's own solve (that solve less the hole's), and on the
        own box of every such level with particles the far fields of the holes of the
        levels up to it interpolated at its nodes, with its own solve if it is the
        finest (own). With ``complete`` also every level's velocity box: the root's
        solve, and on the own box of a finer level its solve plus those far fields;
        else None for the finer levels."""
        cuts, boxes, holes, own_boxes = geometry[:4]
        levels = self.hierarchy.levels
        count = len(levels)
        fields, near, far, own = ([None] * count for _ in range(4))
        with self.timers("p2m"):
            works, hole_works = self._deposits(geometry)
        for l in range(count):
            if boxes[l] is None:
                continue
            near[l] = self._free_space(self.solvers[l], works[l], *boxes[l][2:])
            if holes[l] is not None:
                hi0, hj0, hnx, hny = holes[l]
                hu, hv = self._free_space(self.hole_solvers[l], hole_works[l], hnx, hny)
                a, b = hi0 - boxes[l - 1][0], hj0 - boxes[l - 1][1]
                far[l] = tuple(np.ascontiguousarray(c[a:a + hnx, b:b + hny] - h[:hnx, :hny])
                               for c, h in zip(near[l - 1], (hu, hv)))
        fields[geometry.root] = near[geometry.root]
        with self.timers("m2p"):
            for l in range(1, count):
                if own_boxes[l] is None:
                    continue
                i0, j0, nx, ny = own_boxes[l]
                finest = l + 1 == count or near[l + 1] is None
                if finest or complete:
                    a, b = i0 - boxes[l][0], j0 - boxes[l][1]
                    solve = tuple(np.ascontiguousarray(c[a:a + nx, b:b + ny])
                                  for c in near[l])
                sums = solve if finest else (np.zeros((nx, ny)), np.zeros((nx, ny)))
                for m in range(geometry.root + 1, l + 1):
                    self.interlevel.prolong(far[m], holes[m], sums, own_boxes[l],
                                            (0, 0, nx, ny), 2 ** (l - m + 1))
                own[l] = sums
                if complete and l > geometry.root:
                    fields[l] = sums if finest else tuple(f + g for f, g in zip(sums, solve))
        return fields, (near, far, own)

    def _free_space(self, solver, work, nx: int, ny: int):
        """(u, v) of a box from its free-space solver, the kernels of a new box shape
        booked apart."""
        with self.timers("kernels"):
            solver.prepare(nx, ny)
        with self.timers("fft"):
            return solver.velocity(work, nx, ny)

    def boxes(self, geometry: Geometry, fields):
        """(level, box, (u, v)) of every velocity box, coarsest level first: the root's
        box and the own boxes of the finer levels."""
        for l, field in enumerate(fields):
            if field is not None:
                yield l, geometry.boxes[l] if l == geometry.root else geometry.own[l], field

    def valid_region(self, m: int, cuts, box):
        """Where level m's velocity ``box`` is accurate (level-m units): inside its cut,
        away from the cut's edge where the far field's sources sit, and inside the box
        but for the interpolation stencil."""
        S = self.kernel.support
        i0, j0, nx, ny = box
        edge = CUT_MARGIN * 2**m / 2
        c = np.asarray(cuts[m], dtype=float) * 2**m
        return (max(c[0] + edge, i0 + S), max(c[1] + edge, j0 + S),
                min(c[2] - edge, i0 + nx - S - 1), min(c[3] - edge, j0 + ny - S - 1))

    def bounds(self, geometry: Geometry, fields):
        """Largest velocity gradient and speed over every level's velocity box."""
        gradient = speed = 0.0
        for l, box, (u, v) in self.boxes(geometry, fields):
            g, v = velocity_bounds(u, v, box[2], box[3], self.hierarchy.levels[l].h, False)
            gradient, speed = max(gradient, g), max(speed, v)
        return gradient, speed
