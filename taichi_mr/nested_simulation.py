"""The remeshed vortex method on nested levels (``multiresolution.mode = "amr"``).

A :class:`~taichi_mr.multiresolution.hierarchy.Hierarchy` holds the levels; the
vorticity is the sum of their fields. One step:

1. velocity for every Runge-Kutta stage, level by level from the coarsest: the box of
   level l receives every particle whose node lies in the level's *cut* (a rectangle
   around the level's support, nested in the coarser cuts), deposited at level l's
   spacing (coarser particles with their own, wider kernel: the field they stand
   for); its free-space solve gives their velocity exactly at that resolution. The
   particles outside the cut act through the coarser level: the coarser box's
   velocity less that of the cut's particles deposited at the coarser spacing (the
   hole). A particle sums these pieces over the levels whose cut holds it, each read
   with the weights of its deposit onto that box, so the velocity is pairwise
   antisymmetric and the linear impulse is kept to round-off. A finer level's
   particles reach a coarser lattice through their deposit on their own lattice,
   whose node values are deposited in turn (restriction), and read a coarser piece
   through its interpolation at their own nodes (prolongation, the adjoint): each
   particle is scattered and gathered once a stage, as on a uniform level; for
   particles on their nodes (the first stage) this is the direct deposit. With
   ``velocity.solver = "schwarz"`` the levels are instead the subdomains of a Schwarz
   iteration (:func:`~taichi_mr.velocity.schwarz.solve_nested`): level 0's patch
   unbounded, each finer level one patch per cluster of its blocks (disjoint), each a
   split patch (free-space solve of its own windowed vorticity plus a sine-transform
   harmonic rest) with boundary data from its parent; a particle reads the finest
   patch holding its deposit, with that deposit's weights;
2. the push and remesh of each level on its own lattice;
3. synchronisation: values move to the level owning their node (restriction and
   prolongation, conservative);
4. every ``adapt_every`` steps, refinement by multiresolution detail;
5. release of quiet blocks per level, with the ledger.

All levels take the same step (the Lagrangian CFL step does not depend on h).
"""

from __future__ import annotations

import math
import time as wallclock
from typing import NamedTuple

import numpy as np

from . import backend
from .diagnostics import dense_moments
from .errors import SceneError
from .lattice import support
from .lattice.boxes import KeptBox
from .multiresolution.hierarchy import Hierarchy
from .multiresolution.patches import clusters, disjoint_boxes
from .operators.advection import velocity_bounds
from .operators.diffusion import IsotropicPSE
from .operators.interlevel import interlevel_kernels
from .operators.transfer import transfer_kernels
from .scenes.initial import total_vorticity
from .simulation import Simulation, register_mode
from .velocity.freespace import FreeSpaceSolver, box_size
from .velocity.nbody import biot_savart
from .velocity.schwarz import INTERPOLATION_ORDER, Level as PatchLevel, solve_nested

# Distance (coarsest-level nodes) between a level's support and the edge of its cut.
CUT_MARGIN = 6
UNBOUNDED = 2**30
NOTHING = (0, 0, 0, 0)      # an empty cut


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


@register_mode("amr")
class NestedSimulation(Simulation):
    """A simulation on a hierarchy of nested levels of spacing h / 2^l."""

    def _build_level(self):
        s = self.scene
        if self.periodic:
            raise SceneError("multiresolution.mode 'amr' needs domain.kind = 'unbounded'.")
        if s.get("discretization.remesh_scheme") != "tensor":
            raise SceneError("multiresolution.mode 'amr' remeshes with the tensor-product "
                             "scheme; set discretization.remesh_scheme = 'tensor'.")
        if s.get("velocity.solver") not in ("auto", "freespace", "schwarz"):
            raise SceneError("multiresolution.mode 'amr' solves the velocity with 'auto' "
                             "(free space, level by level) or 'schwarz'; set velocity.solver "
                             "to one of them.")
        self.schwarz = None
        if s.get("velocity.solver") == "schwarz":
            overlap = s.get("velocity.schwarz_overlap")
            if overlap <= self.kernel.support:
                raise SceneError(
                    f"velocity.schwarz_overlap ({overlap} nodes) must be wider than the "
                    f"support of the remeshing kernel {self.kernel.name!r} "
                    f"({self.kernel.support} nodes).")
            self.schwarz = {"halo": overlap, "mode": s.get("velocity.schwarz_variant"),
                            "tol": s.get("velocity.schwarz_tolerance"),
                            "max_iterations": s.get("velocity.schwarz_max_iterations")}
        refine = s.get("multiresolution.refine_tolerance")
        coarsen = s.get("multiresolution.coarsen_tolerance")
        if not coarsen < refine:
            raise SceneError(
                f"multiresolution.coarsen_tolerance ({coarsen:g}) must be smaller than "
                f"multiresolution.refine_tolerance ({refine:g}).")
        block = s.get("discretization.block")
        capacity = int(math.ceil(s.get("domain.capacity") / block) * block)
        self.hierarchy = Hierarchy(self.h, s.get("domain.origin"), capacity,
                                   s.get("multiresolution.levels"), block,
                                   self.kernel.name, s.get("multiresolution.buffer"))
        return self.hierarchy.levels[0]

    def _assemble(self) -> None:
        s = self.scene
        levels = self.hierarchy.levels
        self.transfer = transfer_kernels(self.kernel.name, False)
        self.interlevel = interlevel_kernels(self.kernel.name, 2 ** (len(levels) - 1))
        # Diffusion is linear and each level's share is smooth, so each level diffuses
        # its own share with its own PSE (and its own sub-steps).
        self.diffusions = []
        if self.viscosity > 0:
            self.diffusions = [IsotropicPSE(level, self.viscosity, s.get("discretization.pse_kernel"),
                                            s.get("discretization.pse_core_ratio"), self.stepper)
                               for level in levels]
        self.diffusion = self.diffusions[-1] if self.diffusions else None
        self.workers = backend.default_threads()
        if self.schwarz is None:
            self.solvers = [FreeSpaceSolver(level.h, self.workers, cache_size=32)
                            for level in levels]
            # the hole of level l is solved at the spacing of level l - 1
            self.hole_solvers = [None] + [FreeSpaceSolver(level.h, self.workers, cache_size=32)
                                          for level in levels[:-1]]
        self._warm = None           # the last Schwarz result, the next solve's start
        self._solves = []           # (iterations, residual) of this step's Schwarz solves
        self.schwarz_last = (0, 0.0)
        self.schwarz_solves = self.schwarz_iteration_total = 0
        self.margins = [self._margin_for(0.0, 0.0, granularity=2)] * len(levels)
        self.largest = [0.0] * len(levels)
        self._remesh_boxes = [KeptBox(backend.real_dtype()) for _ in levels]
        self._start_clock()
        self.adaptations = 0
        self._adapt_args = (s.get("multiresolution.refine_tolerance"),
                            s.get("multiresolution.coarsen_tolerance"),
                            s.get("multiresolution.indicator"))
        self._initialize()
        self._initial = self._moments()

    @property
    def margin(self) -> int:
        return self.margins[0]

    def _initialize(self) -> None:
        super()._initialize()           # level 0 sampled on the support
        vortices = self.vortices
        self.hierarchy.initialize(lambda x, y: total_vorticity(vortices, x, y),
                                  *self._adapt_args)
        self._release()
        self.released = dict.fromkeys(self.released, 0.0)

    # -- boxes ------------------------------------------------------------------------
    def _geometry(self, root: int | None = None) -> Geometry:
        """The cuts (level-0 units), velocity boxes, hole boxes (level l-1 units) and own
        boxes of the levels; with the Schwarz solver their patches. The coarsest level
        solved (``root``; by default the one whose boxes hold the fewest nodes, see
        :meth:`_plan`). Raises CapacityError when a level's margin leaves its index
        range."""
        levels = self.hierarchy.levels
        count = len(levels)
        nodes = [support.active_node_bounds(level) for level in levels]
        self.hierarchy.check_room(self.margins, nodes)
        if self.schwarz is not None:
            return Geometry(None, self._patches(), None, None, nodes)
        cuts = [None] * count
        cuts[0] = (-UNBOUNDED, -UNBOUNDED, UNBOUNDED, UNBOUNDED)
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
        own = [None] + [self._particle_box(l, nodes[l], rounded=False)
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
            boxes[l] = self._rounded(i0, j0, i1, j1)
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
                holes[l] = self._rounded(*hole)
                hi0, hj0, hnx, hny = holes[l]
                need = (hi0, hj0, hi0 + hnx, hj0 + hny)
        return Geometry(cuts, boxes, holes, own, nodes, root)

    @staticmethod
    def _finest(cuts) -> int:
        """The finest level with particles (the last with a cut)."""
        return max(l for l, cut in enumerate(cuts) if cut is not None)

    def _particle_box(self, l: int, nodes, rounded: bool = True):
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

    def _patches(self):
        """Schwarz patches per level, lists of boxes (i0, j0, nx, ny) in level-l units:
        one per cluster of the level's blocks grown by their reach and of the regions
        the finer patches need (each grown by the overlap with a Lagrange stencil to
        spare), patches within that overlap and stencil of each other merged
        (:mod:`.multiresolution.patches`); level 0 one patch holding everything (empty
        lists: no particles from that level on)."""
        count = len(self.hierarchy)
        halo = self.schwarz["halo"]
        spare = INTERPOLATION_ORDER // 2 + 1
        patches = [[] for _ in range(count)]
        needs = []          # regions (level-l units, half open) the finer patches need
        for l in range(count - 1, -1, -1):
            level = self.hierarchy.levels[l]
            held = clusters(support.active_block_map(level), level.block, self.margins[l],
                            halo + spare) + needs
            patches[l] = disjoint_boxes(held, halo + spare if l else None,
                                        lambda *r: self._rounded(*r, nodes=True))
            needs = [((pi0 - halo) // 2 - spare, (pj0 - halo) // 2 - spare,
                      -(-(pi0 + pnx - 1 + halo) // 2) + spare + 1,
                      -(-(pj0 + pny - 1 + halo) // 2) + spare + 1)
                     for pi0, pj0, pnx, pny in patches[l]]
        return patches

    @staticmethod
    def _rounded(i0, j0, i1, j1, nodes=False):
        """(i0, j0, nx, ny) of a box holding [i0, i1) x [j0, j1), its sides on the FFT
        ladder of :func:`box_size`, or (``nodes``) its sides less one node: a sine
        transform of n nodes is as fast as an FFT of 2 (n - 1) points."""
        extra = int(nodes)
        nx, ny = box_size(i1 - i0 - extra) + extra, box_size(j1 - j0 - extra) + extra
        return i0 - (nx - (i1 - i0)) // 2, j0 - (ny - (j1 - j0)) // 2, nx, ny

    def _deposit(self, work, target: int, box, cut, exclude=None, below=None,
                 nodes=None) -> None:
        """Deposit every level's (or every level below ``below``'s) particles with nodes
        in ``cut`` but not in ``exclude`` (level-0 units) onto the dense ``box`` of level
        ``target`` (``nodes``: the levels' active nodes, if known)."""
        for k, level in enumerate(self.hierarchy.levels[:below]):
            self.interlevel.deposit_level_to_box(
                level, work, *box, scaled(cut, 2**k), scaled(exclude or NOTHING, 2**k),
                *ratios(k, target), self.largest[k], self._tiled(),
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
                                                   self.largest[k], self._tiled(),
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

    def _solve(self, geometry: Geometry, stage: int):
        """The stage velocity of each level's particles for their current displacements:
        with the free-space solves the sum of the pieces of every level whose cut holds
        the particle (see :meth:`_add_pieces`), with the Schwarz solver the finest patch
        holding the particle's deposit (:meth:`_take_patches`). At the first stage,
        returns the velocity boxes of every level (for the time step and
        :meth:`velocity_at`)."""
        levels = self.hierarchy.levels
        if self.schwarz is None:
            fields, pieces = self._nested_fields(geometry, stage == 0)
            with self.timers("m2p"):
                for k, level in enumerate(levels):
                    self._add_pieces(k, level.storage.stage_velocity[stage], geometry,
                                     pieces)
            return fields
        patches = geometry.boxes
        fields = self._schwarz_fields(patches, geometry.nodes)
        with self.timers("m2p"):
            for k, level in enumerate(levels):
                self._take_patches(k, level.storage.stage_velocity[stage], patches, fields)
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

    def _take_patches(self, k: int, velocity, patches, fields) -> None:
        """Set the velocity of level k's particles from the finest Schwarz patch that
        holds their deposit, read with the weights of that deposit: every particle of
        level k lies in a patch of its level; finer patches, taken after, replace it."""
        s = self.hierarchy.levels[k].storage
        velocity.fill(0)
        for m in range(k, len(patches)):
            for box, uv in zip(patches[m], fields[m]):
                self.interlevel.take_box_to_level(s.omega, s.displacement, velocity, *uv,
                                                  *box, *ratios(k, m))

    def _schwarz_fields(self, patches, nodes):
        """(u, v) on every patch of every level (lists like ``patches``) from the Schwarz
        iteration, warm-started from the previous solve where the patches have the same
        shapes."""
        everything = (-UNBOUNDED, -UNBOUNDED, UNBOUNDED, UNBOUNDED)
        halo = self.schwarz["halo"]
        tiers = []
        with self.timers("p2m"):
            for l, boxes in enumerate(patches):
                if not boxes:
                    break
                grow = halo if l else 0
                level = self.hierarchy.levels[l]
                tier = []
                for i0, j0, nx, ny in boxes:
                    grown = (i0 - grow, j0 - grow, nx + 2 * grow, ny + 2 * grow)
                    work = np.zeros(grown[2:])
                    self._deposit(work, l, grown, everything, nodes=nodes)
                    x0, y0 = level.node_positions(i0, j0)
                    tier.append(PatchLevel(level.h, (float(x0), float(y0)), work, grow))
                tiers.append(tier)
        warm = self._warm
        if warm is not None and ([p.shape for p in warm.streamfunctions]
                                 != [patch.region.shape for tier in tiers for patch in tier]):
            warm = None
        c = self.schwarz
        with self.timers("schwarz"):
            velocities, result = solve_nested(
                tiers, halo=halo, mode=c["mode"], tol=c["tol"],
                max_iterations=c["max_iterations"], initial=warm,
                min_overlap=self.kernel.support * self.hierarchy.levels[-1].h,
                workers=self.workers)
        self._warm = result
        self._solves.append((result.schwarz_iterations, result.schwarz_residual))
        fields = [[tuple(np.ascontiguousarray(a) for a in uv) for uv in tier]
                  for tier in velocities]
        return fields + [[] for _ in range(len(patches) - len(fields))]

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

    def _boxes(self, geometry: Geometry, fields):
        """(level, box, (u, v)) of every velocity box, coarsest level first: level 0's
        box and the own boxes of the finer levels, or with the Schwarz solver every
        patch of every level."""
        for l, (boxes, field) in enumerate(zip(geometry.boxes, fields)):
            if self.schwarz is not None:
                yield from ((l, box, uv) for box, uv in zip(boxes, field))
            elif field is not None:
                yield l, boxes if l == geometry.root else geometry.own[l], field

    def _valid_region(self, m: int, cuts, box):
        """Where level m's velocity ``box`` is accurate (level-m units): inside its cut,
        away from the cut's edge where the far field's sources sit, and inside the box
        (a Schwarz patch: all of it but the interpolation stencil)."""
        S = self.kernel.support
        i0, j0, nx, ny = box
        if self.schwarz is not None:
            return (i0 + S, j0 + S, i0 + nx - S - 1, j0 + ny - S - 1)
        edge = CUT_MARGIN * 2**m / 2
        c = np.asarray(cuts[m], dtype=float) * 2**m
        return (max(c[0] + edge, i0 + S), max(c[1] + edge, j0 + S),
                min(c[2] - edge, i0 + nx - S - 1), min(c[3] - edge, j0 + ny - S - 1))

    def _bounds(self, geometry: Geometry, fields):
        """Largest velocity gradient and speed over every level's velocity box."""
        gradient = speed = 0.0
        for l, box, (u, v) in self._boxes(geometry, fields):
            g, v = velocity_bounds(u, v, box[2], box[3], self.hierarchy.levels[l].h, False)
            gradient, speed = max(gradient, g), max(speed, v)
        return gradient, speed

    def _displace_all(self, coefficients) -> None:
        S = self.kernel.support
        for l, level in enumerate(self.hierarchy.levels):
            self.largest[l] = self._displace_level(level, coefficients,
                                                   self.margins[l] - S - 1)

    def _velocity_gradient(self) -> float:
        geometry = self._geometry()
        self._displace_all([])
        return self._bounds(geometry, self._solve(geometry, 0))[0]

    def _remesh_level_through_box(self, l: int, nodes) -> None:
        """Remesh level l (active ``nodes``) through a dense box over its support and
        margin (which holds every particle's stencil), its sides rounded up on the
        box-size ladder so that the box keeps its shape, and its array, over many
        steps."""
        box = self._particle_box(l, nodes)
        if box is None:
            return
        self._remesh_through_box(self.hierarchy.levels[l], self.largest[l], box,
                                 self._remesh_boxes[l].zeroed(box[2:]), bounds=nodes)

    def step(self, dt: float | None = None, until: float | None = None) -> float:
        """Advance every level one step and return the dt taken."""
        started = wallclock.perf_counter()
        timers = self.timers
        levels = self.hierarchy.levels
        a, b = self.stepper.a, self.stepper.b
        self._solves = []
        with timers("support"):
            geometry = self._geometry()
        self._displace_all([])
        fields = self._solve(geometry, 0)
        with timers("cfl"):
            gradient, speed = self._bounds(geometry, fields)
        dt = self._choose_dt(gradient, dt, until)
        # margins in pairs of nodes, not whole blocks: a coarse level's margin, doubled,
        # widens every finer box (they only grow, so the boxes keep their shapes)
        margins = [self._margin_for(speed, dt, level.h, granularity=2) for level in levels]
        if margins != self.margins and any(m > n for m, n in zip(margins, self.margins)):
            self.margins = [max(m, n) for m, n in zip(margins, self.margins)]
            with timers("support"):
                geometry = self._geometry()
            self._solve(geometry, 0)
        for stage in range(1, self.stepper.stages):
            for l, level in enumerate(levels):
                self.largest[l] = self._displace_level(
                    level, dt / level.h * a[stage, :stage],
                    self.margins[l] - self.kernel.support - 1)
            self._solve(geometry, stage)
        with timers("remesh"):
            for l, level in enumerate(levels):
                self.largest[l] = self._displace_level(
                    level, dt / level.h * b, self.margins[l] - self.kernel.support - 1)
                self._remesh_level_through_box(l, geometry.nodes[l])
        if self.diffusions and dt > 0:
            with timers("diffusion"):
                for diffusion in self.diffusions:
                    diffusion.step(dt)
        with timers("synchronize"):
            self.hierarchy.synchronize()
        self.step_count += 1
        if self.step_count % self.scene.get("multiresolution.adapt_every") == 0:
            with timers("adapt"):
                self.hierarchy.adapt(*self._adapt_args)
                self.adaptations += 1
        with timers("support"):
            self._release()
            particles = self._particle_count()
        self.time += dt
        if self._solves:
            iterations, residuals = zip(*self._solves)
            self.schwarz_last = (max(iterations), max(residuals))
            self.schwarz_solves += len(iterations)
            self.schwarz_iteration_total += sum(iterations)
        self._record_step(dt, particles, started)
        return dt

    def _particle_count(self) -> int:
        return sum(self._level_particles())

    def _level_particles(self) -> list:
        return [support.active_block_count(level) * level.block**2
                for level in self.hierarchy.levels]

    def _release(self) -> None:
        threshold = self.scene.get("discretization.support_threshold")
        levels = self.hierarchy.levels
        reference = max(support.level_peak(level) for level in levels)
        for level in levels:
            self._book_released(support.release_quiet_blocks(level, threshold, reference))

    # -- evaluation -------------------------------------------------------------------
    def _finest_box(self):
        """(level index, box) of the finest level's dense box holding all vorticity."""
        l = len(self.hierarchy) - 1
        # wide enough for the prolonged field of the coarsest level (its kernel reaches
        # support * 2^l nodes of the finest level beyond its blocks)
        reach = self.kernel.support * 2**l
        return l, self.hierarchy.block_box(l, margin_blocks=1 + reach // self.level.block)

    def composite(self):
        """(x, y, omega) of the composite vorticity sampled on the finest level's nodes
        over the box of the support."""
        l, box = self._finest_box()
        level = self.hierarchy.levels[l]
        if box is None:
            return np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))
        values = self.hierarchy.composite(l, box)
        i0, j0, nx, ny = box
        x, y = level.node_positions(np.arange(i0, i0 + nx)[:, None],
                                    np.arange(j0, j0 + ny)[None, :])
        return np.broadcast_to(x, values.shape), np.broadcast_to(y, values.shape), values

    lattice_vorticity = composite

    def _moments(self) -> dict:
        l, box = self._finest_box()
        level = self.hierarchy.levels[l]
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
        p = self.hierarchy.levels[l].to_index_units(points)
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
        return [(f"_level_{l}", level, lambda box, l=l: h.composite(l, box))
                for l, level in enumerate(h.levels)]

    def level_outlines(self) -> list:
        """Per level l >= 1: (x, y, area) with area the blocks of level l - 1 that level l
        owns, at the block centres (x, y); figures draw its 0.5 contour."""
        out = []
        for l, flags in enumerate(self.hierarchy.refined):
            level = self.hierarchy.levels[l]
            rows, cols = np.nonzero(flags)
            if not len(rows):
                continue
            r0, c0 = max(rows.min() - 1, 0), max(cols.min() - 1, 0)
            area = flags[r0:rows.max() + 2, c0:cols.max() + 2]
            b = level.block
            x, y = level.node_positions((np.arange(area.shape[0])[:, None] + r0 + 0.5) * b,
                                        (np.arange(area.shape[1])[None, :] + c0 + 0.5) * b)
            out.append((*np.broadcast_arrays(x, y), area))
        return out

    def particle_nodes(self):
        """(level, i, j, omega) per level with particles: the node indices and values of
        its nonzero particles, in the order of :meth:`particles`."""
        for level in self.hierarchy.levels:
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
        """Velocity (n, 2) at physical points: from the finest level whose cut holds the
        point, the direct sum over all particles beyond the coarsest box."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        geometry = self._geometry()
        self._displace_all([])
        fields = self._solve(geometry, 0)
        out = np.zeros((len(points), 2))
        done = np.zeros(len(points), dtype=bool)
        for l, box, (u, v) in reversed(list(self._boxes(geometry, fields))):
            p = self.hierarchy.levels[l].to_index_units(points)
            r = self._valid_region(l, geometry.cuts, box)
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
            out[~done] = biot_savart(positions, gamma, points[~done], core=self.h)
        return out

    def streamfunction_energy(self) -> float:
        """E = 1/2 int psi omega of the composite field (finest-level solve)."""
        _, _, values = self.composite()
        if values.size == 0:
            return 0.0
        level = self.hierarchy.levels[-1]
        nx, ny = values.shape
        solver = FreeSpaceSolver(level.h)
        work = solver.workspace(nx, ny)
        work[:] = values
        psi = solver.streamfunction(work, nx, ny)[:nx, :ny]
        return 0.5 * float((psi * values).sum()) * level.h**2

    def _extra_diagnostics(self) -> dict:
        """Particles per level; with the Schwarz solver, the last step's most iterations
        and largest final residual over its velocity solves (one per Runge-Kutta stage),
        and the mean iterations per solve of the run."""
        out = {f"particles_level_{l}": n for l, n in enumerate(self._level_particles())}
        if self.schwarz is not None:
            out["schwarz_iterations"], out["schwarz_residual"] = self.schwarz_last
            out["schwarz_iterations_mean"] = (self.schwarz_iteration_total
                                              / max(self.schwarz_solves, 1))
        return out

    # -- checkpoints ------------------------------------------------------------------
    _CLOCK = ("time", "last_dt", "wall_time")
    _COUNTS = ("step_count", "particle_steps", "peak_particles", "adaptations")
    _SCHWARZ_COUNTS = ("schwarz_solves", "schwarz_iteration_total")

    def _save_fields(self, f) -> None:
        """Clock, counters, box margins, ledger, initial moments, and per level its
        blocks, vorticity and refinement flags (see :mod:`taichi_mr.io.checkpoint`)."""
        from .io.checkpoint import write_level
        for name in self._CLOCK + self._COUNTS + self._SCHWARZ_COUNTS:
            f.attrs[name] = getattr(self, name)
        f.attrs["levels"] = len(self.hierarchy)
        f.attrs["margins"] = np.asarray(self.margins, dtype=np.int64)
        f.create_group("released").attrs.update(self.released)
        f.create_group("initial").attrs.update(self._initial)
        for l, level in enumerate(self.hierarchy.levels):
            g = f.create_group(f"level_{l}")
            write_level(g, level)
            if l < len(self.hierarchy) - 1:
                g.create_dataset("refined", data=self.hierarchy.refined[l].astype(np.uint8))

    def _load_fields(self, f) -> None:
        """Restore what :meth:`_save_fields` wrote."""
        from .io.checkpoint import read_level
        count = len(self.hierarchy)
        if int(f.attrs["levels"]) != count:
            raise SceneError(f"holds {int(f.attrs['levels'])} levels, not the {count} its "
                             "scene builds.")
        flags = []
        for l, level in enumerate(self.hierarchy.levels):
            read_level(f[f"level_{l}"], level)
            if l < count - 1:
                flag = np.asarray(f[f"level_{l}"]["refined"][()], dtype=bool)
                if flag.shape != level.blocks:
                    raise SceneError("its refinement flags do not fit its levels.")
                flags.append(flag)
        self.hierarchy.set_refined(flags)
        for name in self._CLOCK:
            setattr(self, name, float(f.attrs[name]))
        for name in self._COUNTS:
            setattr(self, name, int(f.attrs[name]))
        for name in self._SCHWARZ_COUNTS:        # files of earlier versions have none
            setattr(self, name, int(f.attrs.get(name, 0)))
        self.margins = [int(m) for m in f.attrs["margins"]]
        self.released = {k: float(v) for k, v in f["released"].attrs.items()}
        self._initial = {k: v.item() for k, v in f["initial"].attrs.items()}

    def close(self) -> None:
        """Give every level's storage back; the simulation is unusable afterwards."""
        if not getattr(self, "_closed", True):
            self.hierarchy.close()
            self._closed = True
