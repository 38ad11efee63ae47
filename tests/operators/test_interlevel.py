"""Inter-level deposits onto dense boxes: the tiled pass without atomics.

On the CPU the composite deposits of a hierarchy run over tiles of blocks in four
colour passes, each tile serially (``InterlevelKernels.deposit_level_to_box`` with
``coloured``). It must give the atomic deposit's box (to round-off: the summation order
differs), and the tile width must keep two tiles of one colour from writing to the
same node for any displacement up to the bound.
"""

import math

import numpy as np
import pytest

from taichi_mr.lattice import support
from taichi_mr.lattice.level import Level
from taichi_mr.operators.advection import displace
from taichi_mr.operators.interlevel import interlevel_kernels
from taichi_mr.operators.transfer import transfer_kernels

N = 256
BLOCK = 8


def _displaced_level(largest: float, seed: int = 1) -> Level:
    """A level with random vorticity on two separate patches of blocks and random
    displacements of up to ``largest`` spacings per axis."""
    rng = np.random.default_rng(seed)
    level = Level(0.1, (0.0, 0.0), shape=(N, N), block=BLOCK)
    support.write_dense(level, rng.normal(0.3, 1.0, size=(72, 40)), 40, 64)
    support.write_dense(level, rng.normal(-0.2, 1.0, size=(24, 56)), 152, 120)
    s = level.storage
    shift = [np.ascontiguousarray(rng.uniform(-largest, largest, size=(N, N)))
             for _ in range(2)]
    transfer_kernels("mp6", False).interpolate_box_to_level(level, s.stage_velocity[0],
                                                            *shift, 0, 0, N, N, 0.0)
    displace(s.omega, s.displacement, *s.stage_velocity, np.array([1.0, 0, 0, 0]))
    return level


@pytest.mark.parametrize("largest", [0.0, 2.3, 7.9])
@pytest.mark.parametrize("up, down", [(1, 1), (1, 2), (1, 4), (2, 1), (4, 1)])
def test_tiled_deposit_equals_atomic_deposit(largest, up, down):
    """Tiles and atomics give the same box for deposits onto the same, a coarser and a
    finer lattice, and the deposit keeps the circulation."""
    level = _displaced_level(largest)
    try:
        ops = interlevel_kernels("mp6", 4)
        scale = up / down
        i0, j0 = int(-20 * scale), int(-20 * scale)
        nx = ny = int((N + 40) * scale)
        boxes = []
        for coloured in (True, False):
            box = np.zeros((nx, ny))
            ops.deposit_level_to_box(level, box, i0, j0, nx, ny, up, down, largest,
                                     coloured)
            boxes.append(box)
        tiled, atomic = boxes
        assert np.abs(atomic).max() > 0.1
        assert np.abs(tiled - atomic).max() <= 1e-13 * np.abs(atomic).max()
        # the circulation of the particles, in the box's units
        expected = support.read_dense(level, 0, 0, N, N).sum() * scale**2
        assert tiled.sum() == pytest.approx(expected, rel=1e-12)
    finally:
        level.close()


def test_a_deposit_finer_than_the_kernels_were_built_for_is_refused():
    level = _displaced_level(1.0)
    try:
        with pytest.raises(ValueError, match="max_ratio"):
            interlevel_kernels("mp6", 2).deposit_level_to_box(
                level, np.zeros((8, 8)), 0, 0, 8, 8, 4, 1, 1.0, True)
    finally:
        level.close()


@pytest.mark.parametrize("down", [1, 2, 4])
@pytest.mark.parametrize("largest", [0.0, 0.5, 3.0, 11.2])
def test_tiles_of_one_colour_never_write_to_the_same_node(down, largest):
    """The nodes a tile's particles reach (positions in [0, tile) + [-largest, largest]
    source spacings, the kernel's support in target spacings around them) and those of
    the next tile of its colour, two tiles on, are disjoint."""
    ops = interlevel_kernels("mp6", 4)
    kernel_support = ops.kernel.support
    width = ops.tile_width(BLOCK, largest, down) * BLOCK

    def reached(first: float, last: float) -> tuple:
        """Smallest and largest target node (source units) a particle in [first, last]
        writes to."""
        low = (math.floor(first / down) - (kernel_support - 1)) * down
        high = (math.floor(last / down) + kernel_support) * down
        return low, high

    _, high = reached(0 - largest, width - 1 + largest)
    low, _ = reached(2 * width - largest, 3 * width - 1 + largest)
    assert high < low


@pytest.mark.parametrize("down", [2, 4])
def test_restriction_is_the_deposit_of_particles_on_their_nodes(down):
    """Node values restricted onto a coarser box equal the particles on those nodes
    deposited onto it one by one (to round-off), and the restriction conserves their
    circulation."""
    level = _displaced_level(0.0)
    try:
        ops = interlevel_kernels("mp6", 4)
        c0, n = -20 // down, (N + 40) // down
        direct = np.zeros((n, n))
        ops.deposit_level_to_box(level, direct, c0, c0, n, n, 1, down, 0.0, True)
        restricted = np.zeros((n, n))
        ops.restrict(support.read_dense(level, 0, 0, N, N), (0, 0, N, N), restricted,
                     (c0, c0, n, n), down)
        assert np.abs(direct).max() > 0.01
        assert np.abs(restricted - direct).max() <= 1e-14 * np.abs(direct).max()
        omega = support.read_dense(level, 0, 0, N, N)
        assert restricted.sum() * down**2 == pytest.approx(omega.sum(), rel=1e-12)
    finally:
        level.close()


@pytest.mark.parametrize("down", [2, 4])
def test_prolongation_is_the_read_of_particles_on_their_nodes(down):
    """A coarser box's fields prolonged onto the nodes equal what particles sitting on
    them read from the box with their deposit's weights, and prolongation is the
    restriction's adjoint (times down^2)."""
    level = _displaced_level(0.0)
    rng = np.random.default_rng(7)
    try:
        ops = interlevel_kernels("mp6", 4)
        c0, n = -20 // down, (N + 40) // down
        coarse = tuple(np.ascontiguousarray(rng.normal(size=(n, n))) for _ in range(2))
        s = level.storage
        velocity = s.stage_velocity[1]
        velocity.fill(0)
        ops.take_box_to_level(s.omega, s.displacement, velocity, *coarse, c0, c0, n, n, 1,
                              down)
        read = velocity.to_numpy()
        fine = (np.zeros((N, N)), np.zeros((N, N)))
        ops.prolong(coarse, (c0, c0, n, n), fine, (0, 0, N, N), (0, 0, N, N), down)
        held = support.read_dense(level, 0, 0, N, N) != 0
        for axis in range(2):
            assert np.abs(fine[axis][held] - read[:N, :N, axis][held]).max() <= 1e-13
        values = rng.normal(size=(N, N))
        restricted = np.zeros((n, n))
        ops.restrict(values, (0, 0, N, N), restricted, (c0, c0, n, n), down)
        assert (values * fine[0]).sum() == pytest.approx(
            down**2 * (restricted * coarse[0]).sum(), rel=1e-12)
    finally:
        level.close()


def test_transfers_beyond_the_coarse_box_are_refused():
    ops = interlevel_kernels("mp6", 4)
    with pytest.raises(ValueError, match="beyond the coarse box"):
        ops.restrict(np.ones((16, 16)), (0, 0, 16, 16), np.zeros((8, 8)), (0, 0, 8, 8), 2)
    with pytest.raises(ValueError, match="beyond the coarse box"):
        ops.prolong((np.zeros((8, 8)),) * 2, (0, 0, 8, 8), (np.zeros((16, 16)),) * 2,
                    (0, 0, 16, 16), (0, 0, 16, 16), 2)
