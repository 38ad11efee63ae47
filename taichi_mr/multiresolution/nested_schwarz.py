"""The velocity of nested levels as the subdomains of a Schwarz iteration
(``velocity.solver = "schwarz"`` in ``multiresolution.mode = "amr"``).

Level 0's patch is unbounded; each finer level has one patch per cluster of its blocks
(disjoint), each a split patch (free-space solve of its own windowed vorticity plus a
sine-transform harmonic rest) with boundary data from its parent
(:func:`~taichi_mr.velocity.schwarz.solve_nested`); a particle reads the finest patch
holding its deposit, with that deposit's weights. Each solve starts from the previous
one where the patches keep their shapes.
"""

from __future__ import annotations

import numpy as np

from ..backend import scatter_by_tiles
from ..lattice import support
from ..velocity.schwarz import INTERPOLATION_ORDER, Level as PatchLevel, solve_nested
from .nested_velocity import Geometry, NestedVelocity, rounded_box
from .patches import clusters, disjoint_boxes


def ratios(k: int, target: int):
    """(up, down): how many times level ``target`` is finer, or coarser, than level k."""
    return (2 ** (target - k), 1) if k <= target else (1, 2 ** (k - target))


class NestedSchwarz(NestedVelocity):
    """Stage velocities of a hierarchy's particles from Schwarz patches: ``halo`` the
    overlap (nodes), ``mode`` the variant, ``tol`` and ``max_iterations`` the
    iteration's stop. Counts the solves and iterations of the run, and the most
    iterations and largest residual of the last step."""

    def __init__(self, hierarchy, transfer, timers, workers: int, halo: int, mode: str,
                 tol: float, max_iterations: int):
        self.halo, self.mode, self.tol, self.max_iterations = halo, mode, tol, max_iterations
        self._warm = None           # the last Schwarz result, the next solve's start
        self._solves = []           # (iterations, residual) of this step's solves
        self.last = (0, 0.0)
        self.solves = self.iteration_total = 0
        super().__init__(hierarchy, transfer, timers, workers)

    def _build_solvers(self) -> None:
        """None: each solve builds the solvers of its patches."""

    def start_step(self) -> None:
        """Forget the solves of the step before."""
        self._solves = []

    def finish_step(self) -> None:
        """Book this step's solves: their most iterations and largest residual, and
        the run's totals."""
        if self._solves:
            iterations, residuals = zip(*self._solves)
            self.last = (max(iterations), max(residuals))
            self.solves += len(iterations)
            self.iteration_total += sum(iterations)

    def diagnostics(self) -> dict:
        """The last step's most iterations and largest final residual over its solves
        (one per Runge-Kutta stage), and the mean iterations per solve of the run."""
        return {"schwarz_iterations": self.last[0], "schwarz_residual": self.last[1],
                "schwarz_iterations_mean": self.iteration_total / max(self.solves, 1)}

    def state(self) -> dict:
        """The run's solve and iteration counts."""
        return {"schwarz": {"solves": self.solves, "iteration_total": self.iteration_total}}

    def restore(self, state: dict) -> None:
        """Take the counts of :meth:`state` from a model's state."""
        self.solves = int(state["schwarz"]["solves"])
        self.iteration_total = int(state["schwarz"]["iteration_total"])

    def _layout(self, nodes, root: int | None) -> Geometry:
        """The patches of every level (no holes, no root)."""
        return Geometry(self._patches(), None, nodes)

    def solve(self, geometry: Geometry, stage: int):
        """The stage velocity of each level's particles from the finest patch holding
        their deposit (:meth:`_take_patches`); returns the patches' velocities."""
        patches = geometry.boxes
        fields = self._schwarz_fields(patches, geometry.nodes)
        with self.timers("m2p"):
            for k, level in enumerate(self.hierarchy.levels):
                self._take_patches(k, level.storage.stage_velocity[stage], patches, fields)
        return fields

    def boxes(self, geometry: Geometry, fields):
        """(level, box, (u, v)) of every patch of every level, coarsest level first."""
        for l, (boxes, field) in enumerate(zip(geometry.boxes, fields)):
            yield from ((l, box, uv) for box, uv in zip(boxes, field))

    def _patches(self):
        """Schwarz patches per level, lists of boxes (i0, j0, nx, ny) in level-l units:
        one per cluster of the level's blocks grown by their reach and of the regions
        the finer patches need (each grown by the overlap with a Lagrange stencil to
        spare), patches within that overlap and stencil of each other merged
        (:mod:`.multiresolution.patches`); level 0 one patch holding everything (empty
        lists: no particles from that level on)."""
        count = len(self.hierarchy)
        halo = self.halo
        spare = INTERPOLATION_ORDER // 2 + 1
        patches = [[] for _ in range(count)]
        needs = []          # regions (level-l units, half open) the finer patches need
        for l in range(count - 1, -1, -1):
            level = self.hierarchy.levels[l]
            held = clusters(support.active_block_map(level), level.block, self.margins[l],
                            halo + spare) + needs
            patches[l] = disjoint_boxes(held, halo + spare if l else None,
                                        lambda *r: rounded_box(*r, nodes=True))
            needs = [((pi0 - halo) // 2 - spare, (pj0 - halo) // 2 - spare,
                      -(-(pi0 + pnx - 1 + halo) // 2) + spare + 1,
                      -(-(pj0 + pny - 1 + halo) // 2) + spare + 1)
                     for pi0, pj0, pnx, pny in patches[l]]
        return patches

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
        halo = self.halo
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
                    self._deposit(work, l, grown, nodes)
                    x0, y0 = level.node_positions(i0, j0)
                    tier.append(PatchLevel(level.h, (float(x0), float(y0)), work, grow))
                tiers.append(tier)
        warm = self._warm
        if warm is not None and ([p.shape for p in warm.streamfunctions]
                                 != [patch.region.shape for tier in tiers for patch in tier]):
            warm = None
        with self.timers("schwarz"):
            velocities, result = solve_nested(
                tiers, halo=halo, mode=self.mode, tol=self.tol,
                max_iterations=self.max_iterations, initial=warm,
                min_overlap=self.kernel.support * self.hierarchy.levels[-1].h,
                workers=self.workers)
        self._warm = result
        self._solves.append((result.schwarz_iterations, result.schwarz_residual))
        fields = [[tuple(np.ascontiguousarray(a) for a in uv) for uv in tier]
                  for tier in velocities]
        return fields + [[] for _ in range(len(patches) - len(fields))]

    def _deposit(self, work, target: int, box, nodes) -> None:
        """Deposit every level's particles onto the dense ``box`` of level ``target``,
        each with the kernel at the coarser of the two spacings."""
        for k, level in enumerate(self.hierarchy.levels):
            self.interlevel.deposit_level_to_box(
                level, work, *box, *ratios(k, target), self.largest[k],
                scatter_by_tiles(), nodes[k])
