"""Deposits and interpolations between the nested levels of a hierarchy.

Levels share one origin and halve their spacing level by level, so node i of a level
sits where node 2i of the next finer level sits. A node value w of a level of spacing
h_s stands for a particle of circulation w h_s^2; the deposits here remesh such
particles with the remeshing kernel W at the *coarser* of the two spacings:

    onto a coarser lattice (ratio r = h_c / h_f):
        w_c[n] += w_f / r^2 * W(n - p_c)        (p_c: the particle in coarse index units)
    onto a finer lattice (prolongation):
        w_f[n] += w_c * W((n - p_f) / r)         (p_f: the particle in fine index units)

Both conserve the circulation and the moments the kernel conserves (0-2 for M'4):
sampling a kernel of unit spacing at spacing 1/r sums to r per axis, and its first and
second moments vanish at any shift. Prolongation of particles sitting on their nodes
is the kernel interpolation of the coarse field at the fine nodes, so prolonged values
are smooth samples of the coarse field, never a comb.

These deposits carry the particles of a level coarser than the nested solver's root
onto the root's dense box for its velocity solve. The velocity goes back to the
particles with the same weights (``take_box_to_level``, the adjoint: a particle of
node value w deposits w h_s^2 / h_t^2 times weights that sum to one onto a box of
spacing h_t, and reads the box's field with those weights), so that two particles act
on each other through a box with equal and opposite effect; the Schwarz solver reads
its patches so too. (The split of the field between levels works on dense arrays with
lifting; see :mod:`taichi_mr.multiresolution.hierarchy`.) All kernels are built once
per remeshing kernel; the ratios are run-time arguments.

On dense boxes, ``restrict`` deposits every node value of a fine box as a particle on
its node onto a coarser box, and ``prolong`` interpolates a coarser box's fields at
the fine nodes (its adjoint, times r^2), both one axis at a time (2 S r - 1 and 2 S
weights per node and axis, not (2 S)^2 per particle). The nested solver passes each
level's box content to the next coarser level restricted, and the coarser far field
back prolonged.
"""


import functools

import numpy as np
import taichi as ti

from ..kernels.finite import is_finite
from ..lattice import support
from ..kernels.remeshing import RemeshKernel, get_remesh_kernel
from . import tiles


@functools.lru_cache(maxsize=None)
def interlevel_kernels(kernel_name: str, max_ratio: int = 2) -> "InterlevelKernels":
    """The inter-level kernels for one remeshing kernel and spacing ratios up to
    ``max_ratio`` between the levels they join (cached)."""
    return InterlevelKernels(get_remesh_kernel(kernel_name), max_ratio)


class InterlevelKernels:
    """Taichi kernels of restriction, prolongation and composite box deposits."""

    def __init__(self, kernel: RemeshKernel, max_ratio: int = 2):
        self.kernel = kernel
        self.max_ratio = max_ratio
        support = kernel.support
        weight = kernel.weight

        axis_weights = kernel.stencil_weights    # the fixed stencil's, on one axis

        @ti.func
        def finer_weights(frac, up):
            """W((frac - a) / up), a = 0 .. 2 support up - 1: the weights on one axis of
            a particle's own kernel on a lattice ``up`` <= ``max_ratio`` times finer."""
            w = ti.Vector([0.0 * frac] * (2 * support * max_ratio))
            for a in range(2 * support * up):
                w[a] = weight((frac - a) / up)
            return w

        @ti.func
        def finer_stencil(node, offset, up, i0, j0):
            """Box index of the first node, fractional position and reach of the kernel
            of a particle (node + offset, source index units) on a box of a lattice
            ``up`` times finer: the source's kernel, whose reach grows with ``up``."""
            p = offset * up
            shift = ti.floor(p)
            reach = support * up
            base = node * up + ti.cast(shift, ti.i32) - (reach - 1) - ti.Vector([i0, j0])
            return base, p - shift + (reach - 1), reach

        @ti.func
        def coarser_stencil(node, offset, down, i0, j0):
            """Box index of the first node and fractional position of the kernel of a
            particle on a box of a lattice ``down`` times coarser (or of the same
            lattice, down = 1): the target's kernel."""
            n = node // down
            p = ((node - n * down) + offset) / down
            shift = ti.floor(p)
            base = n + ti.cast(shift, ti.i32) - (support - 1) - ti.Vector([i0, j0])
            return base, p - shift

        @ti.func
        def finer_deposit(target: ti.template(), w, node, offset, up, i0, j0, nx, ny,
                          atomic: ti.template()):
            """Deposit the particle of node value w onto a box of a lattice ``up`` times
            finer (the loops run at run time)."""
            base, frac, reach = finer_stencil(node, offset, up, i0, j0)
            wx, wy = finer_weights(frac[0], up), finer_weights(frac[1], up)
            for a in range(2 * reach):
                if wx[a] != 0:
                    for b in range(2 * reach):
                        ii = base[0] + a
                        jj = base[1] + b
                        if 0 <= ii < nx and 0 <= jj < ny:
                            tiles.add(target, ii, jj, w * wx[a] * wy[b], atomic)

        @ti.func
        def coarser_deposit(target: ti.template(), w, node, offset, down, i0, j0, nx, ny,
                            atomic: ti.template()):
            """Deposit the particle onto a box of a lattice ``down`` times coarser: a
            fixed stencil."""
            base, frac = coarser_stencil(node, offset, down, i0, j0)
            strength = w / (down * down)
            wx, wy = axis_weights(frac[0]), axis_weights(frac[1])
            for a in ti.static(range(2 * support)):
                for b in ti.static(range(2 * support)):
                    ii = base[0] + a
                    jj = base[1] + b
                    if 0 <= ii < nx and 0 <= jj < ny:
                        tiles.add(target, ii, jj, strength * wx[a] * wy[b], atomic)

        @ti.func
        def finer_gather(u: ti.template(), v: ti.template(), node, offset, up, i0, j0,
                         nx, ny):
            """The box fields at the particle with the weights of :func:`finer_deposit`
            over up^2 (its adjoint)."""
            base, frac, reach = finer_stencil(node, offset, up, i0, j0)
            wx, wy = finer_weights(frac[0], up), finer_weights(frac[1], up)
            su = 0.0 * frac[0]
            sv = 0.0 * frac[0]
            for a in range(2 * reach):
                if wx[a] != 0:
                    for b in range(2 * reach):
                        ii = base[0] + a
                        jj = base[1] + b
                        if 0 <= ii < nx and 0 <= jj < ny:
                            w = wx[a] * wy[b]
                            su += w * u[ii, jj]
                            sv += w * v[ii, jj]
            return ti.Vector([su, sv]) / (up * up)

        @ti.func
        def coarser_gather(u: ti.template(), v: ti.template(), node, offset, down, i0, j0,
                           nx, ny):
            """The box fields at the particle with the weights of :func:`coarser_deposit`
            times down^2 (its adjoint); on a box of the particle's own lattice, the node
            value when the particle sits on its node (the kernel is interpolating)."""
            su = 0.0 * offset[0]
            sv = 0.0 * offset[0]
            if down == 1 and offset[0] == 0 and offset[1] == 0:
                ii, jj = node[0] - i0, node[1] - j0
                if 0 <= ii < nx and 0 <= jj < ny:
                    su, sv = u[ii, jj], v[ii, jj]
            else:
                base, frac = coarser_stencil(node, offset, down, i0, j0)
                wx, wy = axis_weights(frac[0]), axis_weights(frac[1])
                for a in ti.static(range(2 * support)):
                    for b in ti.static(range(2 * support)):
                        ii = base[0] + a
                        jj = base[1] + b
                        if 0 <= ii < nx and 0 <= jj < ny:
                            w = wx[a] * wy[b]
                            su += w * u[ii, jj]
                            sv += w * v[ii, jj]
            return ti.Vector([su, sv])

        @ti.func
        def deposit_node(box: ti.template(), omega: ti.template(), displacement: ti.template(),
                         i, j, i0, j0, nx, ny, up, down, atomic: ti.template()):
            """Deposit the particle of node (i, j)."""
            w = omega[i, j]
            if w != 0 or not is_finite(w):
                if up > 1:
                    finer_deposit(box, w, ti.Vector([i, j]), displacement[i, j], up, i0, j0,
                                  nx, ny, atomic)
                else:
                    coarser_deposit(box, w, ti.Vector([i, j]), displacement[i, j], down, i0,
                                    j0, nx, ny, atomic)

        @ti.kernel
        def deposit_level_to_box(omega: ti.template(), displacement: ti.template(),
                                 box: ti.types.ndarray(), i0: ti.i32, j0: ti.i32,
                                 nx: ti.i32, ny: ti.i32, up: ti.i32, down: ti.i32):
            """Deposit the particles in parallel over particles with atomic additions."""
            for i, j in omega:
                deposit_node(box, omega, displacement, i, j, i0, j0, nx, ny, up, down, True)

        @ti.func
        def deposit_block(bi, bj, box: ti.template(), omega: ti.template(),
                          displacement: ti.template(), i0, j0, nx, ny, up, down,
                          block: ti.template()):
            """Deposit one block's particles serially and without atomics."""
            for a, b in ti.ndrange(block, block):
                deposit_node(box, omega, displacement, bi * block + a, bj * block + b, i0,
                             j0, nx, ny, up, down, False)

        @ti.kernel
        def deposit_tiles_to_box(pointer: ti.template(), omega: ti.template(),
                                 displacement: ti.template(), box: ti.types.ndarray(),
                                 i0: ti.i32, j0: ti.i32, nx: ti.i32, ny: ti.i32,
                                 up: ti.i32, down: ti.i32, block: ti.template(),
                                 layout: tiles.INTEGERS, colour: ti.i32):
            """The same deposit without atomics, over the tiles of ``colour`` of
            ``layout`` (:mod:`.tiles`)."""
            tiles.visit_tiles(pointer, layout, colour, -1, deposit_block,
                              (box, omega, displacement, i0, j0, nx, ny, up, down, block))

        def prolongation_weights(down):
            """W(p / down + S - 1 - k): the weight of the k-th coarse node of the stencil
            of a fine node of phase p (its index mod ``down``), as Python floats."""
            return [[float(kernel.weight_numpy(np.array(p / down + support - 1 - k)))
                     for k in range(2 * support)] for p in range(down)]

        def restriction_weights(down):
            """W((k + 1) / down - S): the weight of the k-th fine node from
            down (I - S) + 1 for coarse node I, as Python floats."""
            return [float(kernel.weight_numpy(np.array((k + 1) / down - support)))
                    for k in range(2 * support * down - 1)]

        @ti.func
        def axis_sum(source: ti.template(), weights: ti.template(), first, row,
                     axis: ti.template(), n):
            """sum_k weights[k] source[first + k, row] (``axis`` 0) or
            source[row, first + k] (``axis`` 1), over first + k in [0, n) (all k when
            n < 0), the weights compile-time constants."""
            out = 0.0 * source[0, 0]
            for k in ti.static(range(len(weights))):
                if n < 0 or 0 <= first + k < n:
                    if ti.static(axis == 0):
                        out += weights[k] * source[first + k, row]
                    else:
                        out += weights[k] * source[row, first + k]
            return out

        @ti.func
        def prolonged(source: ti.template(), n, base, row, axis: ti.template(),
                      down: ti.template()):
            """The interpolation at a fine node of index n (of ``down`` phases) of the
            coarse values source[base + k, row] (``axis`` 0) or source[row, base + k]
            (``axis`` 1)."""
            out = 0.0 * source[0, 0]
            for q in ti.static(range(down)):
                if n % down == q:
                    out = axis_sum(source, ti.static(prolongation_weights(down)[q]), base,
                                   row, axis, -1)
            return out

        @ti.kernel
        def prolong_box(cu: ti.types.ndarray(), cv: ti.types.ndarray(), ci0: ti.i32,
                        cj0: ti.i32, c0: ti.i32, tu: ti.types.ndarray(),
                        tv: ti.types.ndarray(), u: ti.types.ndarray(),
                        v: ti.types.ndarray(), fi0: ti.i32, fj0: ti.i32, a0: ti.i32,
                        b0: ti.i32, a1: ti.i32, b1: ti.i32, down: ti.template()):
            """u, v (a box of a lattice ``down`` times finer, from its node (fi0, fj0))
            += the coarse box fields cu, cv (from coarse node (ci0, cj0)) interpolated
            at the fine box's nodes [a0, a1) x [b0, b1) (box indices), one axis at a
            time: along x into tu, tv (a1 - a0 x the coarse columns from c0 that the
            y pass reads), then along y."""
            for a, c in ti.ndrange((a0, a1), tu.shape[1]):
                i = fi0 + a
                base = i // down - (support - 1) - ci0
                tu[a - a0, c] = prolonged(cu, i, base, c0 + c, 0, down)
                tv[a - a0, c] = prolonged(cv, i, base, c0 + c, 0, down)
            for a, b in ti.ndrange((a0, a1), (b0, b1)):
                j = fj0 + b
                base = j // down - (support - 1) - cj0 - c0
                # one iteration per node: no atomics
                u[a, b] = u[a, b] + prolonged(tu, j, base, a - a0, 1, down)
                v[a, b] = v[a, b] + prolonged(tv, j, base, a - a0, 1, down)

        @ti.kernel
        def restrict_box(fine: ti.types.ndarray(), fi0: ti.i32, fj0: ti.i32, nx: ti.i32,
                         ny: ti.i32, t: ti.types.ndarray(), coarse: ti.types.ndarray(),
                         ci0: ti.i32, cj0: ti.i32, a0: ti.i32, b0: ti.i32, a1: ti.i32,
                         b1: ti.i32, down: ti.template()):
            """coarse (a box of a lattice ``down`` times coarser, from its node
            (ci0, cj0)) += at its nodes [a0, a1) x [b0, b1) (box indices) every node
            value w of the fine box (from fine node (fi0, fj0)) deposited as a particle
            on its node, w / down^2 W(i / down - I) per axis (the adjoint of
            :func:`prolong_box` over down^2), the fine box's nodes [0, nx) x [0, ny),
            one axis at a time: along x into t (a1 - a0 x ny), then along y."""
            for a, j in ti.ndrange((a0, a1), ny):
                first = down * (ci0 + a - support) + 1 - fi0
                t[a - a0, j] = axis_sum(fine, ti.static(restriction_weights(down)), first,
                                        j, 0, nx)
            for a, b in ti.ndrange((a0, a1), (b0, b1)):
                first = down * (cj0 + b - support) + 1 - fj0
                coarse[a, b] = coarse[a, b] + axis_sum(
                    t, ti.static(restriction_weights(down)), first, a - a0, 1, ny) / (
                        down * down)

        @ti.func
        def within(base, width, nx, ny):
            """Whether the ``width`` x ``width`` stencil from ``base`` lies in the box."""
            return (base[0] >= 0 and base[1] >= 0 and base[0] + width <= nx
                    and base[1] + width <= ny)

        @ti.kernel
        def take_box_to_level(omega: ti.template(), displacement: ti.template(),
                              velocity: ti.template(), u: ti.types.ndarray(),
                              v: ti.types.ndarray(), i0: ti.i32, j0: ti.i32, nx: ti.i32,
                              ny: ti.i32, up: ti.i32, down: ti.i32):
            """velocity = (u, v) of the box at the particles whose whole deposit
            (:func:`deposit_level_to_box`) lies in the box, with the weights of that
            deposit (its adjoint); the other particles keep theirs."""
            for i, j in omega:
                w = omega[i, j]
                if w != 0 or not is_finite(w):
                    node = ti.Vector([i, j])
                    offset = displacement[i, j]
                    if up > 1:
                        base, _, reach = finer_stencil(node, offset, up, i0, j0)
                        if within(base, 2 * reach, nx, ny):
                            velocity[i, j] = finer_gather(u, v, node, offset, up, i0, j0,
                                                          nx, ny)
                    else:
                        base, _ = coarser_stencil(node, offset, down, i0, j0)
                        if within(base, 2 * support, nx, ny):
                            velocity[i, j] = coarser_gather(u, v, node, offset, down, i0,
                                                            j0, nx, ny)

        self.take_box_to_level = take_box_to_level
        self._deposit_atomic = deposit_level_to_box
        self._deposit_tiles = deposit_tiles_to_box
        self._prolong_box = prolong_box
        self._restrict_box = restrict_box

    def deposit_level_to_box(self, level, box, i0: int, j0: int, nx: int, ny: int,
                             up: int, down: int, largest: float, coloured: bool,
                             bounds=None) -> None:
        """Deposit the particles of ``level`` (displaced by at most ``largest`` of its
        spacings) onto the dense ``box`` of a lattice ``up`` times finer or ``down``
        times coarser: by tile colours without atomics and in a fixed summation order
        (``coloured``, on the CPU), or in parallel with atomic additions. Nothing is
        launched for a level without particles. ``bounds``: the level's active nodes,
        if known."""
        if up > self.max_ratio:
            raise ValueError(f"a deposit {up} times finer needs interlevel_kernels(..., "
                             f"max_ratio >= {up}), not {self.max_ratio}")
        s = level.storage
        if bounds is None:
            bounds = support.active_node_bounds(level)
        if bounds is None:
            return
        if not coloured:
            self._deposit_atomic(s.omega, s.displacement, box, i0, j0, nx, ny, up, down)
            return
        layout = tiles.tiles_over_bounds(bounds, level.block, level.blocks,
                                         self.tile_width(level.block, largest, down))
        tiles.launch_colours(self._deposit_tiles, -1, s.pointer, s.omega, s.displacement,
                             box, i0, j0, nx, ny, up, down, level.block, layout.packed())

    def prolong(self, coarse, coarse_box, fine, fine_box, window, down: int) -> None:
        """fine (u, v) += coarse (u, v) interpolated at the fine nodes ``window`` =
        (a0, b0, a1, b1) (indices of ``fine_box``) by the kernel at the coarse
        spacing (separably): the velocity a particle on its node reads from a box
        ``down`` times coarser. The boxes are (i0, j0, nx, ny), each in its own
        lattice's units; every such node's stencil must lie in ``coarse_box``."""
        (ci0, cj0, cnx, cny), (fi0, fj0) = coarse_box, fine_box[:2]
        a0, b0, a1, b1 = window
        if a1 <= a0 or b1 <= b0:
            return
        S = self.kernel.support      # fine node i reads coarse i // down - S + 1 ... + S
        c0, c1 = (fj0 + b0) // down - S + 1 - cj0, (fj0 + b1 - 1) // down + S + 1 - cj0
        if not (ci0 <= (fi0 + a0) // down - S + 1 and (fi0 + a1 - 1) // down + S < ci0 + cnx
                and 0 <= c0 and c1 <= cny):
            raise ValueError(f"fine nodes {window} of box {fine_box} read beyond the "
                             f"coarse box {coarse_box}")
        rows = tuple(np.empty((a1 - a0, c1 - c0)) for _ in range(2))
        self._prolong_box(*coarse, ci0, cj0, c0, *rows, *fine, fi0, fj0, a0, b0, a1, b1,
                          down)

    def restrict(self, fine, fine_box, coarse, coarse_box, down: int) -> None:
        """coarse += the node values of ``fine`` (its nodes ``fine_box`` = (i0, j0,
        nx, ny)) deposited as particles on their nodes onto the lattice ``down``
        times coarser (separably): the adjoint of :meth:`prolong`, over down^2. Every
        coarse node they reach must lie in ``coarse_box``."""
        fi0, fj0, nx, ny = fine_box
        ci0, cj0, cnx, cny = coarse_box
        (a0, a1), (b0, b1) = (self.coarse_reach(fi0, fi0 + nx, down),
                              self.coarse_reach(fj0, fj0 + ny, down))
        if not (ci0 <= a0 and a1 <= ci0 + cnx and cj0 <= b0 and b1 <= cj0 + cny):
            raise ValueError(f"the fine box {fine_box} reaches beyond the coarse box "
                             f"{coarse_box}")
        rows = np.empty((a1 - a0, ny))
        self._restrict_box(fine, fi0, fj0, nx, ny, rows, coarse, ci0, cj0, a0 - ci0,
                           b0 - cj0, a1 - ci0, b1 - cj0, down)

    def coarse_reach(self, i0: int, i1: int, down: int):
        """[I0, I1): the nodes of a lattice ``down`` times coarser that the kernel at
        its spacing joins to the fine nodes [i0, i1) (|i / down - I| < support)."""
        support = self.kernel.support
        return i0 // down - support + 1, -(-(i1 - 1) // down) + support

    def tile_width(self, block: int, largest: float, down: int) -> int:
        """Blocks per side of the tiles of :meth:`deposit_level_to_box`: a tile's
        particles, moved up to ``largest`` source spacings, write up to the kernel's
        support in target spacings (``down`` source spacings each on a coarser box) and
        one target spacing of rounding beyond the tile, so two tiles of one colour, a
        tile apart, never write to the same node when a tile is as wide as twice that."""
        return tiles.tile_width(block, largest, (self.kernel.support + 1) * down)

