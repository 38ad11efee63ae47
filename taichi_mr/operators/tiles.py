"""Tiles of blocks: scatters without atomics on the CPU.

A scatter (P2M) writes each particle's kernel stencil around its displaced position,
so particles of neighbouring blocks write to the same nodes. The CPU scatters run
instead over tiles of blocks in a fixed colour pattern: 2 x 2 for writes that spread
along both axes, 2 x 1 (or 1 x 2) for writes along one axis only, whose tiles are one
block wide across it. A tile is at least twice as wide as the reach of its particles'
writes beyond it along a coloured axis, so two tiles of one colour, two tiles apart,
never write to the same node: the colours run in turn, one kernel launch each, the
tiles of one colour in parallel, each tile serially, in a summation order that does not
depend on the threads (bit-reproducible).

The layout (:class:`Tiles`) is computed on the Python side and passed to the kernels
as one packed vector; :func:`visit_tiles` runs a block's work over the active blocks
of one colour of a layout, at the top level of a kernel, and :func:`launch_colours`
launches such a kernel once per colour. The colour is a run-time argument, not an
unrolled loop: one compiled copy of the block's work serves every colour (unrolled,
the four copies quadrupled the compile time of every tiled kernel).
"""


import math
from dataclasses import dataclass

import numpy as np
import taichi as ti

from ..lattice import support

FIRST, COUNT, WIDTH, BLOCKS = 0, 2, 4, 6     # offsets of the packed layout's pairs
INTEGERS = ti.types.ndarray(dtype=ti.i32, ndim=1)   # layouts, rectangles: kernel arguments


def tile_width(block: int, largest: float, reach: int) -> int:
    """Blocks per side of a tile whose particles, moved up to ``largest`` nodes, write
    up to ``reach`` nodes beyond their position: two tiles of one colour, a tile apart,
    never write to the same node when a tile is as wide as twice that."""
    return max(1, -(-2 * (math.ceil(largest) + reach) // block))


def _pattern(axis: int) -> tuple:
    """Colours per axis: 2 along the axes a scatter's writes spread along (both for
    axis -1, the tensor product), 1 across a line scatter's axis."""
    return (2 if axis != 1 else 1, 2 if axis != 0 else 1)


def colours(axis: int) -> int:
    """Number of colour passes of a scatter along ``axis`` (-1: both axes)."""
    kx, ky = _pattern(axis)
    return kx * ky


@dataclass(frozen=True)
class Tiles:
    """Tiles of ``width`` blocks per axis, ``count`` of them per axis, the first at
    block ``first``, over a lattice of ``blocks`` blocks per axis."""

    first: tuple
    count: tuple
    width: tuple
    blocks: tuple

    def packed(self) -> np.ndarray:
        """The layout as the kernels take it (offsets FIRST, COUNT, WIDTH, BLOCKS): an
        int32 array (a vector argument costs a kernel launch three times as much)."""
        return np.array([*self.first, *self.count, *self.width, *self.blocks],
                        dtype=np.int32)


def tiles_over_bounds(bounds, block: int, blocks: tuple, width: int,
                      axis: int = -1) -> Tiles:
    """Tiles covering the node rectangle ``bounds`` (i0, j0, i1, j1; whole blocks):
    ``width`` blocks wide along the coloured axes, one block across a line scatter's
    axis."""
    widths = tuple(width if k == 2 else 1 for k in _pattern(axis))
    first = tuple(b // block for b in bounds[:2])
    count = tuple(-(-(b // block - f) // w) for b, f, w in zip(bounds[2:], first, widths))
    return Tiles(first, count, widths, tuple(blocks))


def periodic_tiles(blocks: tuple, width: int, axis: int = -1) -> Tiles | None:
    """Tiles covering a whole periodic lattice (indices wrap): along each coloured
    axis the narrowest tiles of at least ``width`` blocks that tile it in an even
    number (an odd number would put two tiles of one colour side by side across the
    wrap); None when there are none."""
    widths = []
    for n, k in zip(blocks, _pattern(axis)):
        fits = [w for w in range(width, n // 2 + 1) if n % (2 * w) == 0]
        if k == 2 and not fits:
            return None
        widths.append(fits[0] if k == 2 else 1)
    count = tuple(n // w for n, w in zip(blocks, widths))
    return Tiles((0, 0), count, tuple(widths), tuple(blocks))


def level_tiles(level, width: int, axis: int = -1, bounds=None) -> Tiles | None:
    """The tiles of a scatter of ``level``'s particles: over its active blocks
    (``bounds``: their :func:`~taichi_mr.lattice.support.active_node_bounds`, if
    known), or over the whole lattice when it is periodic; None when a periodic
    lattice cannot be tiled or no block is active (scatter with atomics then)."""
    if level.periodic:
        return periodic_tiles(level.blocks, width, axis)
    if bounds is None:
        bounds = support.active_node_bounds(level)
    if bounds is None:
        return None
    return tiles_over_bounds(bounds, level.block, level.blocks, width, axis)


def launch_colours(kernel, axis: int, *args) -> None:
    """kernel(*args, colour) for each colour of a scatter along ``axis`` in turn."""
    for colour in range(colours(axis)):
        kernel(*args, colour)


@ti.func
def add(target: ti.template(), ii, jj, value, atomic: ti.template()):
    """target[ii, jj] += value: an atomic addition, or a plain one where the caller
    guarantees that no other thread writes there (a tile's serial writes)."""
    if ti.static(atomic):
        target[ii, jj] += value
    else:
        target[ii, jj] = target[ii, jj] + value


@ti.func
def _tiles_of_colour_along(layout: ti.template(), colour, axis: ti.template()):
    """Tiles of ``colour`` per axis and the colour's index per axis."""
    kx, ky = ti.static(_pattern(axis))
    cx, cy = colour // ky, colour % ky
    return ((layout[COUNT] - cx + kx - 1) // kx, (layout[COUNT + 1] - cy + ky - 1) // ky,
            cx, cy)


@ti.func
def _tiles_of_colour(layout: ti.template(), colour, axis: ti.template()):
    """Number of tiles of ``colour`` (0 .. colours(axis) - 1) in ``layout``."""
    mx, my, _, _ = _tiles_of_colour_along(layout, colour, axis)
    return mx * my


@ti.func
def _tile_block(layout: ti.template(), colour, t, p, q, axis: ti.template()):
    """Block (p, q) of tile ``t`` (0 .. _tiles_of_colour - 1) of ``colour``."""
    kx, ky = ti.static(_pattern(axis))
    _, my, cx, cy = _tiles_of_colour_along(layout, colour, axis)
    tx, ty = cx + kx * (t // my), cy + ky * (t % my)
    return (layout[FIRST] + tx * layout[WIDTH] + p,
            layout[FIRST + 1] + ty * layout[WIDTH + 1] + q)


@ti.func
def _holds(pointer: ti.template(), layout: ti.template(), bi, bj):
    """Whether block (bi, bj) lies in the lattice and is active (the last tiles may
    reach beyond the lattice's blocks)."""
    active = False
    if bi < layout[BLOCKS] and bj < layout[BLOCKS + 1]:
        active = ti.is_active(pointer, [bi, bj])
    return active


@ti.func
def visit_tiles(pointer: ti.template(), layout: ti.template(), colour, axis: ti.template(),
                visit: ti.template(), args: ti.template()):
    """visit(bi, bj, *args) for every active block (bi, bj) of ``pointer`` in the tiles
    of ``colour`` (0 .. colours(axis) - 1) of the packed ``layout`` of a scatter along
    ``axis`` (-1: both axes): the tiles in parallel (when called at a kernel's top
    level), the blocks of a tile serially."""
    for t in range(_tiles_of_colour(layout, colour, axis)):
        for p, q in ti.ndrange(layout[WIDTH], layout[WIDTH + 1]):
            bi, bj = _tile_block(layout, colour, t, p, q, axis)
            if _holds(pointer, layout, bi, bj):
                visit(bi, bj, *args)
