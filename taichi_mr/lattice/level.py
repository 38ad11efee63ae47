"""A level: the particles of one lattice, held in a sparse Taichi field.

After every remesh the particles of a level *are* the nodes of a regular lattice of
spacing ``h``; node (i, j) sits at ``origin + (i, j) * h``. The nodes live in leaf
blocks (``block`` x ``block``) under a ``pointer`` SNode: only blocks that carry
vorticity are allocated. An unbounded level has a finite index range (``capacity``
nodes per axis) inside which its support grows and shrinks; a periodic level is the
whole box, every block active.

Per node the level stores the vorticity ``omega`` (circulation over h^2), the
particle displacement from its node in units of h, the Runge-Kutta stage velocities
(as many as the scheme has stages), the PSE stage rates (as many again, none when the
flow is inviscid) and an activity mask (a remesh goes through a dense box, see
:func:`taichi_mr.lattice.support.replace_from_box`). Per block it keeps a flag
``block_refined``: in a hierarchy of nested levels, 1 where a finer level owns the
block's area. The storage is taken from a pool (see :mod:`taichi_mr.backend`).
"""


from dataclasses import dataclass

import numpy as np
import taichi as ti

from ..backend import ensure_initialized, real_dtype, tree_pool
from ..errors import SceneError

MAX_STAGES = 4


def node_storage(stages: int, viscous: bool) -> dict:
    """The ``stages`` and ``rates`` a level of a ``stages``-stage scheme keeps per node:
    no PSE rates for an inviscid flow."""
    return {"stages": stages, "rates": stages if viscous else 0}


def four(fields: list) -> tuple:
    """Stage fields as the kernels take them, always four: ``fields`` padded with its
    first (the coefficients of the padding are zero)."""
    return tuple(fields) + (fields[0],) * (MAX_STAGES - len(fields))


@ti.kernel
def _deactivate_cells(pointer: ti.template()):
    ti.loop_config(serialize=True)
    for bi, bj in pointer:
        ti.deactivate(pointer, [bi, bj])


def deactivate_blocks(block_pointer) -> None:
    """Free every leaf block under a block pointer (Taichi zero-fills them for reuse).

    Coarse pointer cells stay allocated (a few hundred bytes each): deactivating a
    coarse cell only recycles the cell itself, so the blocks it points to would never
    return to Taichi's free list and the pool would grow with every reuse. (The
    segmentation faults once blamed on deactivation came from the host pool
    outgrowing 1 GiB; see taichi_mr.backend.)
    """
    _deactivate_cells(block_pointer)


def _element_bytes(field) -> int:
    """Bytes of one element of a scalar or vector field."""
    scalar = {ti.f64: 8, ti.f32: 4, ti.i32: 4, ti.u8: 1}[field.dtype]
    return scalar * (field.n if isinstance(field, ti.MatrixField) else 1)


def _group(blocks: tuple) -> int:
    """Blocks per side of a coarse pointer cell (the largest of 8, 4, 2, 1 that fits)."""
    return next(g for g in (8, 4, 2, 1) if blocks[0] % g == 0 and blocks[1] % g == 0)


class LatticeStorage:
    """The Taichi tree behind a level (pooled; never destroyed).

    Blocks hang under a two-level pointer hierarchy (coarse cells of ``group`` x
    ``group`` blocks), so that listing the active blocks costs in proportion to the
    support, not to the capacity of the index range. Within a block each node field
    is its own dense array (structure of arrays): a kernel that reads the vorticity
    streams 8 bytes a node, not the 41 to 121 bytes of a node's whole state.

    ``stages`` stage velocities (1 to 4) and ``rates`` PSE stage rates (0 to 4) per node.
    """

    def __init__(self, blocks: tuple, block: int, stages: int, rates: int):
        real = real_dtype()
        builder = ti.FieldsBuilder()
        group = _group(blocks)
        coarse = (blocks[0] // group, blocks[1] // group)
        self.omega = ti.field(real)
        self.displacement = ti.Vector.field(2, real)
        self.stage_velocity = [ti.Vector.field(2, real) for _ in range(stages)]
        self.stage_rate = [ti.field(real) for _ in range(rates)]
        self.mask = ti.field(ti.u8)
        self.coarse_pointer = builder.pointer(ti.ij, coarse)
        self.pointer = self.coarse_pointer.pointer(ti.ij, (group, group))
        for node_field in (self.omega, self.displacement, *self.stage_velocity,
                           *self.stage_rate, self.mask):
            self.pointer.dense(ti.ij, (block, block)).place(node_field)
        self.block_peak = ti.field(real)
        self.block_flag = ti.field(ti.i32)
        self.block_refined = ti.field(ti.u8)
        builder.dense(ti.ij, blocks).place(self.block_peak, self.block_flag,
                                           self.block_refined)
        self.tree = builder.finalize()

    def node_fields(self) -> list:
        """Every field placed in the blocks: the particle state."""
        return [self.omega, self.displacement, *self.stage_velocity, *self.stage_rate,
                self.mask]

    def node_bytes(self) -> int:
        """Bytes per node of :meth:`node_fields` (what one more particle stores)."""
        return sum(_element_bytes(field) for field in self.node_fields())

    def clear(self) -> None:
        """Deactivate every block (values of pointer leaves are freed, not kept) and
        clear the refinement flags."""
        deactivate_blocks(self.pointer)
        self.block_refined.fill(0)


@dataclass
class Level:
    """One particle lattice: spacing, origin, index in a hierarchy, extent, storage.

    ``shape`` is the number of nodes per axis of the index range. For a periodic level
    it is the box divided by h; for an unbounded level it is the capacity. ``stages``
    and ``rates``: the stage velocities and PSE stage rates a node keeps (the stages
    of the scheme; the rates 0 for an inviscid flow).
    """

    h: float
    origin: tuple
    shape: tuple
    periodic: bool = False
    index: int = 0
    block: int = 16
    mapping: object = None   # identity; mapped levels arrive with the mapping issue
    stages: int = MAX_STAGES
    rates: int = MAX_STAGES

    def __post_init__(self):
        if not (self.h > 0 and np.isfinite(self.h)):
            raise SceneError(f"discretization.h must be a positive number, not {self.h!r}.")
        if any(n % self.block for n in self.shape):
            raise SceneError(
                f"lattice shape {self.shape} is not a multiple of the block size {self.block}.")
        ensure_initialized()
        self.blocks = (self.shape[0] // self.block, self.shape[1] // self.block)
        if not (1 <= self.stages <= MAX_STAGES and 0 <= self.rates <= MAX_STAGES):
            raise ValueError(f"a level keeps 1 to {MAX_STAGES} stage velocities and 0 to "
                             f"{MAX_STAGES} rates, not {self.stages} and {self.rates}.")
        self._pool_key = ("level", self.blocks, self.block, real_dtype(), self.stages,
                          self.rates)
        self.storage = tree_pool.acquire(
            self._pool_key,
            lambda: LatticeStorage(self.blocks, self.block, self.stages, self.rates))
        self.origin = (float(self.origin[0]), float(self.origin[1]))

    # -- geometry ---------------------------------------------------------------
    def node_positions(self, i, j):
        """Physical coordinates of nodes (i, j) (arrays broadcast)."""
        return self.origin[0] + np.asarray(i) * self.h, self.origin[1] + np.asarray(j) * self.h

    def to_index_units(self, points: np.ndarray) -> np.ndarray:
        """Physical points (n, 2) in lattice index units (node (i, j) is (i, j))."""
        points = np.asarray(points, dtype=float)
        return (points - np.asarray(self.origin)) / self.h

    @property
    def omega(self):
        return self.storage.omega

    def close(self) -> None:
        """Return the storage to the pool; the level is unusable afterwards."""
        if self.storage is not None:
            tree_pool.release(self._pool_key, self.storage)
            self.storage = None
