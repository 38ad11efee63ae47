"""Scatters of a level by tiles without atomics (:mod:`taichi_mr.operators.tiles`).

On the CPU the P2M of a level onto a dense box (the remesh's and the velocity solve's)
runs over tiles of blocks in colour passes, each tile serially. They must give the
atomic scatter's values (to round-off: the summation order differs), the tile width
must keep two tiles of one colour from writing to the same node, and a periodic
lattice is tiled whole, in an even number of tiles per coloured axis, or not at all.
"""

import math

import numpy as np
import pytest

from taichi_mr.kernels.remeshing import REMESH_KERNELS
from taichi_mr.lattice import support
from taichi_mr.lattice.level import Level
from taichi_mr.operators import tiles
from taichi_mr.operators.advection import displace
from taichi_mr.operators.transfer import transfer_kernels

KERNELS = sorted(REMESH_KERNELS)
N = 256          # the lattice of test_interlevel.py: the pooled tree is reused
BLOCK = 8


def _displaced_level(periodic: bool, largest: float, seed: int = 2) -> Level:
    """A level with random vorticity on two patches of blocks (a periodic level's
    blocks all active) and random displacements of up to ``largest`` spacings per
    axis."""
    rng = np.random.default_rng(seed)
    level = Level(0.1, (0.0, 0.0), shape=(N, N), periodic=periodic, block=BLOCK)
    if periodic:
        support.activate_all_blocks(level)
    corner = 0 if periodic else 24
    support.write_dense(level, rng.normal(0.3, 1.0, size=(72, 40)), corner, corner)
    support.write_dense(level, rng.normal(-0.2, 1.0, size=(24, 56)), 152, 120)
    s = level.storage
    shift = [np.ascontiguousarray(rng.uniform(-largest, largest, size=(N, N)))
             for _ in range(2)]
    transfer_kernels("mp4", periodic).interpolate_box_to_level(
        level, s.stage_velocity[0], *shift, 0, 0, N, N, 0.0)
    displace(s.omega, s.displacement, *s.stage_velocity, np.array([1.0, 0, 0, 0]))
    return level


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("largest", [0.7, 7.9])
def test_tiled_deposit_equals_the_atomic_one(name, periodic, largest):
    """The P2M onto a dense box (the whole lattice when periodic, indices wrapping)
    gives the atomic result and keeps the circulation, with tiles one block wide and
    several blocks wide."""
    level = _displaced_level(periodic, largest)
    try:
        ops = transfer_kernels(name, periodic)
        layout = ops.scatter_tiles(level, largest)
        assert layout is not None
        assert layout.width[0] >= ops.tile_width(BLOCK, largest)
        # one block wide exactly when a block holds twice the reach of the writes
        # (Lambda_6,4's support of 4 needs two blocks of 8 even for small moves)
        reach = math.ceil(largest) + REMESH_KERNELS[name].support
        assert (layout.width[0] > 1) == (2 * reach > BLOCK)
        i0, j0, nx, ny = (0, 0, N, N) if periodic else (8, 4, N - 8, N - 4)
        boxes = []
        for tiled in (True, False):
            box = np.zeros((nx, ny))
            ops.deposit_level_to_box(level, box, i0, j0, nx, ny, largest, tiled)
            boxes.append(box)
        tiled, atomic = boxes
        assert np.abs(atomic).max() > 0.1
        assert np.abs(tiled - atomic).max() <= 1e-13 * np.abs(atomic).max()
        omega = support.read_dense(level, 0, 0, N, N)
        assert tiled.sum() == pytest.approx(omega.sum(), rel=1e-12)
    finally:
        level.close()


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("block", [4, 8, 16])
@pytest.mark.parametrize("largest", [0.0, 0.5, 2.3, 7.9, 11.2])
def test_tiles_of_one_colour_never_write_to_the_same_node(name, block, largest):
    """The nodes a tile's particles reach (positions in [0, tile) + [-largest, largest],
    the kernel's stencil from floor(p) - (support - 1) to floor(p) + support) and those
    of the next tile of its colour, two tiles on, are disjoint."""
    ops = transfer_kernels(name, False)
    kernel_support = ops.kernel.support
    width = ops.tile_width(block, largest) * block
    last_written = math.floor(width - 1 + largest) + kernel_support
    first_written_two_on = math.floor(2 * width - largest) - (kernel_support - 1)
    assert last_written < first_written_two_on


@pytest.mark.parametrize("blocks, width, axis, expected", [
    ((16, 16), 1, -1, ((1, 1), (16, 16))),
    ((16, 16), 3, -1, ((4, 4), (4, 4))),       # widened to an even count
    ((10, 12), 3, -1, ((5, 3), (2, 4))),
    ((25, 16), 2, 1, ((1, 2), (25, 8))),       # along axis 1 only: axis 0 untiled
    ((25, 16), 2, -1, None),                   # 25 blocks: no even tiling
    ((16, 16), 9, -1, None),                   # fewer than two tiles
])
def test_periodic_lattices_are_tiled_whole_in_even_numbers(blocks, width, axis, expected):
    layout = tiles.periodic_tiles(blocks, width, axis)
    if expected is None:
        assert layout is None
    else:
        assert (layout.width, layout.count, layout.first) == (*expected, (0, 0))


def test_a_periodic_level_that_cannot_be_tiled_is_remeshed_with_atomics():
    """Two blocks per axis and tiles two blocks wide: the tiled remesh falls back to
    atomic additions."""
    level = Level(0.1, (0.0, 0.0), shape=(32, 32), periodic=True)
    try:
        support.activate_all_blocks(level)
        support.write_dense(level, np.ones((1, 1)), 31, 0)
        ops = transfer_kernels("mp4", True)
        assert ops.scatter_tiles(level, 7.5) is None
        level.storage.displacement[31, 0] = [0.5, -0.25]
        remeshed = np.zeros((32, 32))
        ops.deposit_level_to_box(level, remeshed, 0, 0, 32, 32, 7.5, True)
        assert remeshed.sum() == pytest.approx(1.0, rel=1e-14)
        assert remeshed[0, 0] != 0 and remeshed[30, 31] != 0    # wrapped on both axes
    finally:
        level.close()
