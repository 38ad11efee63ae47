"""The particle-to-mesh (P2M) and mesh-to-particle (M2P) pair on a level.

Both use the same remeshing kernel W as a tensor product. With positions p in
lattice index units and node n:

    P2M (deposit):     q_n += w_p * W(p_x - n_x) W(p_y - n_y)
    M2P (interpolate): f(p)  = sum_n f_n * W(p_x - n_x) W(p_y - n_y)

P2M with a kernel that conserves moments 0..m conserves the circulation and the
moments of the vorticity up to order m (linear and angular impulse for M'4). M2P
with the same kernel reproduces polynomials up to degree m. The pair is adjoint:
sum_n q_n f_n = sum_p w_p f(p).

Targets are a dense box (an ndarray covering nodes [i0, i0 + nx) x [j0, j0 + ny),
the input of the FFT solvers and of the remesh, see
:meth:`taichi_mr.Simulation._remesh_through_box`) or the level's sparse field
(indices wrap modulo the lattice shape when the level is periodic). The scatter of a
level's particles onto a box comes in two variants: parallel over particles with
atomic additions, and over tiles of blocks in colour passes without atomics, in a
fixed summation order (:mod:`.tiles`). All kernels are built once per (remeshing
kernel, periodicity) and compiled once per field they are given.

Line variants serve the dimension-split scheme (Magni & Cottet 2012; Cottet, Etancelin,
Perignon & Picard 2014): particles displaced along one axis only are remeshed with
the 1D kernel along that axis (``deposit_level_to_box(..., axis=a)``, the same node sum
as the tensor product, whose other factor is W(0) = 1, with ``width`` instead of
``width^2`` terms), and M2P along one axis (``interpolate_box_to_level_along``) gives
the push its stage velocities on the line. Tile colours then alternate along that
axis only.

All remeshing kernels are interpolating (W(0) = 1, W(k) = 0 for nonzero integers k),
so when every particle of a level sits on its node (largest displacement 0, as at the
first Runge-Kutta stage) P2M onto a box of that level is a copy of the vorticity onto
the box nodes and M2P a read of the box at the nodes: ``deposit_level_to_box`` and
``interpolate_box_to_level`` then take one pass without stencils (the same values as
the full transfers, to the bit for finite fields).
"""


import functools

import numpy as np
import taichi as ti

from ..backend import real_dtype, scatter_by_tiles
from ..kernels.finite import is_finite
from ..kernels.remeshing import RemeshKernel, get_remesh_kernel
from ..lattice import support
from . import tiles


@functools.lru_cache(maxsize=None)
def transfer_kernels(kernel_name: str, periodic: bool) -> "TransferKernels":
    """The transfer kernels for one remeshing kernel and periodicity (cached)."""
    return TransferKernels(get_remesh_kernel(kernel_name), periodic)


class TransferKernels:
    """Taichi kernels of the P2M/M2P pair for one remeshing kernel."""

    def __init__(self, kernel: RemeshKernel, periodic: bool):
        self.kernel = kernel
        self.periodic = periodic
        real = real_dtype()
        support = kernel.support
        width = kernel.width
        weights = kernel.stencil_weights

        @ti.func
        def stencil(origin, offset):
            """Base node and per-axis weights of the position origin + offset (index
            units; origin integer). Splitting off the integer node keeps the fraction
            exact: no digits are lost to the node index."""
            whole = ti.floor(offset)
            base = origin + ti.cast(whole, ti.i32) - (support - 1)
            frac = offset - whole
            return base, weights(frac[0]), weights(frac[1])

        @ti.func
        def line_stencil(origin, offset, axis: ti.template()):
            """Base node and weights of the position origin + offset[axis] e_axis (the
            other component of the offset is ignored)."""
            whole = ti.floor(offset[axis])
            base = ti.Vector([origin[0], origin[1]])
            base[axis] += ti.cast(whole, ti.i32) - (support - 1)
            return base, weights(offset[axis] - whole)

        @ti.func
        def wrap(k, n):
            """Node k of a periodic axis of n nodes, for -n <= k < 2 n (a stencil never
            reaches further: a step moves particles by n / 4 at most): two selects
            instead of an integer modulo, which costs more than the node's sum."""
            return ti.select(k < 0, k + n, ti.select(k >= n, k - n, k))

        @ti.func
        def axis_nodes(first):
            """Box indices first + c, c = 0 .. width - 1, of a stencil along an axis."""
            return ti.Vector([first + c for c in ti.static(range(width))])

        @ti.func
        def wrapped_nodes(first, n):
            """The same along a periodic axis of n nodes, wrapped."""
            return ti.Vector([wrap(first + c, n) for c in ti.static(range(width))])

        @ti.func
        def on_nodes(action: ti.template(), base, i0, j0, nx, ny, args: ti.template(),
                     dense: ti.template() = True):
            """action(rows, cols, *args) with the box rows and columns of the stencil
            from node ``base``. On a periodic lattice a stencil into a ``dense`` box
            wraps them only where it crosses the box's edge: straight indices step by
            constant strides, so that a stencil's addresses are one address and
            constant offsets, where wrapped ones cost an address a node (a fifth of a
            periodic M2P). Into a sparse field, where every node is a lookup anyway,
            every stencil wraps (one body to compile instead of two)."""
            first_i = base[0] - i0
            first_j = base[1] - j0
            if ti.static(not periodic):
                action(axis_nodes(first_i), axis_nodes(first_j), *args)
            elif ti.static(not dense):
                action(wrapped_nodes(first_i, nx), wrapped_nodes(first_j, ny), *args)
            elif (first_i < 0 or first_j < 0 or first_i + width > nx
                    or first_j + width > ny):
                action(wrapped_nodes(first_i, nx), wrapped_nodes(first_j, ny), *args)
            else:
                action(axis_nodes(first_i), axis_nodes(first_j), *args)

        @ti.func
        def add_stencil(rows, cols, target: ti.template(), strength, wx, wy,
                        atomic: ti.template()):
            for a in ti.static(range(width)):
                row = strength * wx[a] * wy
                if ti.static(atomic):
                    for b in ti.static(range(width)):
                        target[rows[a], cols[b]] += row[b]
                else:
                    # a row's values are all read before any is written: the compiler
                    # cannot tell that the box aliases nothing, and would otherwise
                    # read each value only after the previous write
                    old = ti.Vector([target[rows[a], cols[b]]
                                     for b in ti.static(range(width))])
                    for b in ti.static(range(width)):
                        target[rows[a], cols[b]] = old[b] + row[b]

        @ti.func
        def deposit(target: ti.template(), strength, origin, offset, i0, j0, nx, ny,
                    atomic: ti.template() = True, dense: ti.template() = True):
            base, wx, wy = stencil(origin, offset)
            on_nodes(add_stencil, base, i0, j0, nx, ny, (target, strength, wx, wy, atomic),
                     dense)

        @ti.func
        def add_line(rows, cols, target: ti.template(), strength, w, atomic: ti.template(),
                     axis: ti.template()):
            for a in ti.static(range(width)):
                tiles.add(target, rows[a * (1 - axis)], cols[a * axis], strength * w[a],
                          atomic)

        @ti.func
        def deposit_line(target: ti.template(), strength, origin, offset, i0, j0, nx, ny,
                         atomic: ti.template(), axis: ti.template()):
            base, w = line_stencil(origin, offset, axis)
            on_nodes(add_line, base, i0, j0, nx, ny, (target, strength, w, atomic, axis))

        @ti.func
        def scatter(target: ti.template(), strength, origin, offset, i0, j0, nx, ny,
                    atomic: ti.template(), axis: ti.template()):
            """P2M of one particle: tensor product (axis < 0) or along ``axis``."""
            if ti.static(axis < 0):
                deposit(target, strength, origin, offset, i0, j0, nx, ny, atomic)
            else:
                deposit_line(target, strength, origin, offset, i0, j0, nx, ny, atomic, axis)

        @ti.func
        def sum_stencil(rows, cols, source: ti.template(), wx, wy, value: ti.template()):
            for a, b in ti.static(ti.ndrange(width, width)):
                value += source[rows[a], cols[b]] * wx[a] * wy[b]

        @ti.func
        def interpolate(source: ti.template(), origin, offset, i0, j0, nx, ny,
                        dense: ti.template() = True):
            base, wx, wy = stencil(origin, offset)
            value = 0.0 * offset[0]
            on_nodes(sum_stencil, base, i0, j0, nx, ny, (source, wx, wy, value), dense)
            return value

        @ti.func
        def sum_pair(rows, cols, u: ti.template(), v: ti.template(), wx, wy,
                     value: ti.template()):
            for a in ti.static(range(width)):
                row = ti.Vector([0.0, 0.0]) * wx[0]
                for b in ti.static(range(width)):
                    ii, jj = rows[a], cols[b]
                    row += ti.Vector([u[ii, jj], v[ii, jj]]) * wy[b]
                value += row * wx[a]

        @ti.func
        def interpolate_pair(u: ti.template(), v: ti.template(), origin, offset, i0, j0,
                             nx, ny):
            """The vector (u, v) at a position: one stencil for both components, summed
            along y first, row by row (separable: width^2 + width products a component)."""
            base, wx, wy = stencil(origin, offset)
            value = ti.Vector([0.0, 0.0]) * offset[0]
            on_nodes(sum_pair, base, i0, j0, nx, ny, (u, v, wx, wy, value))
            return value

        @ti.func
        def sum_line(rows, cols, source: ti.template(), w, value: ti.template(),
                     axis: ti.template()):
            for a in ti.static(range(width)):
                value += source[rows[a * (1 - axis)], cols[a * axis]] * w[a]

        @ti.func
        def interpolate_line(source: ti.template(), origin, offset, i0, j0, nx, ny,
                             axis: ti.template()):
            base, w = line_stencil(origin, offset, axis)
            value = 0.0 * offset[0]
            on_nodes(sum_line, base, i0, j0, nx, ny, (source, w, value, axis))
            return value

        @ti.func
        def inside(p, nx, ny):
            """True when the whole stencil of p lies in [0, nx) x [0, ny)."""
            base = ti.cast(ti.floor(p), ti.i32) - (support - 1)
            return (base[0] >= 0 and base[1] >= 0 and base[0] + width <= nx
                    and base[1] + width <= ny)

        @ti.kernel
        def deposit_level_to_box(omega: ti.template(), displacement: ti.template(),
                                 box: ti.types.ndarray(), i0: ti.i32, j0: ti.i32,
                                 nx: ti.i32, ny: ti.i32, axis: ti.template()):
            for i, j in omega:
                w = omega[i, j]
                if w != 0 or not is_finite(w):   # NaN must propagate, not vanish
                    scatter(box, w, ti.Vector([i, j]), displacement[i, j], i0, j0, nx, ny,
                            True, axis)

        @ti.kernel
        def copy_level_to_box(omega: ti.template(), box: ti.types.ndarray(), i0: ti.i32,
                              j0: ti.i32):
            for i, j in omega:
                w = omega[i, j]
                if w != 0 or not is_finite(w):
                    box[i - i0, j - j0] = w

        @ti.func
        def deposit_block(bi, bj, omega: ti.template(), displacement: ti.template(),
                          target: ti.template(), i0, j0, nx, ny, block: ti.template(),
                          axis: ti.template()):
            """Deposit one block's particles, serially and without atomics."""
            for a, b in ti.ndrange(block, block):
                i = bi * block + a
                j = bj * block + b
                w = omega[i, j]
                if w != 0 or not is_finite(w):
                    scatter(target, w, ti.Vector([i, j]), displacement[i, j], i0, j0, nx, ny,
                            False, axis)

        @ti.kernel
        def deposit_level_to_box_tiled(pointer: ti.template(), omega: ti.template(),
                                       displacement: ti.template(), box: ti.types.ndarray(),
                                       i0: ti.i32, j0: ti.i32, nx: ti.i32, ny: ti.i32,
                                       block: ti.template(),
                                       layout: tiles.INTEGERS,
                                       axis: ti.template(), colour: ti.i32):
            tiles.visit_tiles(pointer, layout, colour, axis, deposit_block,
                              (omega, displacement, box, i0, j0, nx, ny, block, axis))

        @ti.kernel
        def interpolate_box_to_level(omega: ti.template(), displacement: ti.template(),
                                     velocity: ti.template(), u: ti.types.ndarray(),
                                     v: ti.types.ndarray(), i0: ti.i32, j0: ti.i32,
                                     nx: ti.i32, ny: ti.i32):
            for i, j in omega:
                velocity[i, j] = interpolate_pair(u, v, ti.Vector([i, j]), displacement[i, j],
                                                  i0, j0, nx, ny)

        @ti.kernel
        def read_box_at_nodes(omega: ti.template(), velocity: ti.template(),
                              u: ti.types.ndarray(), v: ti.types.ndarray(), i0: ti.i32,
                              j0: ti.i32):
            for i, j in omega:
                velocity[i, j] = ti.Vector([u[i - i0, j - j0], v[i - i0, j - j0]])

        @ti.kernel
        def interpolate_box_to_level_along(omega: ti.template(), displacement: ti.template(),
                                           velocity: ti.template(),
                                           component: ti.types.ndarray(), i0: ti.i32,
                                           j0: ti.i32, nx: ti.i32, ny: ti.i32,
                                           axis: ti.template()):
            for i, j in omega:
                # particles without strength stay put: a sweep's remesh activates whole
                # blocks, whose empty nodes may lie beyond the box's margin
                value = 0.0 * omega[i, j]
                if omega[i, j] != 0 or not is_finite(omega[i, j]):
                    value = interpolate_line(component, ti.Vector([i, j]),
                                             displacement[i, j], i0, j0, nx, ny, axis)
                velocity[i, j] = value * ti.Vector.unit(2, axis, real)

        @ti.kernel
        def interpolate_box_to_points(points: ti.types.ndarray(), out: ti.types.ndarray(),
                                      u: ti.types.ndarray(), v: ti.types.ndarray(),
                                      i0: ti.i32, j0: ti.i32, nx: ti.i32, ny: ti.i32):
            for k in range(points.shape[0]):
                p = ti.Vector([points[k, 0], points[k, 1]])
                value = interpolate_pair(u, v, ti.Vector([0, 0]), p, i0, j0, nx, ny)
                out[k, 0] = value[0]
                out[k, 1] = value[1]

        @ti.kernel
        def interpolate_field_to_points(points: ti.types.ndarray(), out: ti.types.ndarray(),
                                        source: ti.template(), nx: ti.i32, ny: ti.i32):
            for k in range(points.shape[0]):
                p = ti.Vector([points[k, 0], points[k, 1]])
                zero = ti.Vector([0, 0])
                out[k] = 0.0
                if ti.static(periodic) or inside(p, nx, ny):
                    out[k] = interpolate(source, zero, p, 0, 0, nx, ny, False)

        @ti.kernel
        def deposit_points_to_field(points: ti.types.ndarray(), strengths: ti.types.ndarray(),
                                    target: ti.template(), nx: ti.i32, ny: ti.i32) -> ti.i32:
            missed = 0
            for k in range(points.shape[0]):
                p = ti.Vector([points[k, 0], points[k, 1]])
                zero = ti.Vector([0, 0])
                if ti.static(periodic) or inside(p, nx, ny):
                    deposit(target, strengths[k], zero, p, 0, 0, nx, ny, True, False)
                else:
                    missed += 1
            return missed

        self._deposit_level_to_box = deposit_level_to_box
        self._copy_level_to_box = copy_level_to_box
        self._deposit_level_to_box_tiled = deposit_level_to_box_tiled

        self._interpolate_box_to_level = interpolate_box_to_level
        self._read_box_at_nodes = read_box_at_nodes
        self.interpolate_box_to_level_along = interpolate_box_to_level_along
        self.interpolate_box_to_points = interpolate_box_to_points
        self.interpolate_field_to_points = interpolate_field_to_points
        self.deposit_points_to_field = deposit_points_to_field

    def scatter_tiles(self, level, largest: float, axis: int | None = None,
                      bounds=None) -> "tiles.Tiles | None":
        """The tiles of a scatter without atomics of ``level``'s particles, moved up to
        ``largest`` nodes (along ``axis`` only for a line remesh); None where the
        scatter must use atomics (see :func:`.tiles.level_tiles`, which takes
        ``bounds``)."""
        return tiles.level_tiles(level, self.tile_width(level.block, largest), _axis(axis),
                                 bounds)

    def tile_width(self, block: int, largest: float) -> int:
        """Blocks per side of the tiles of a scatter of particles moved up to
        ``largest`` nodes: each writes up to the kernel's support beyond its position."""
        return tiles.tile_width(block, largest, self.kernel.support)

    def deposit_level_to_box(self, level, box, i0, j0, nx, ny, largest: float,
                             tiled: bool, axis: int | None = None, bounds=None) -> None:
        """P2M of a level's particles, displaced by at most ``largest`` nodes, onto a
        dense box (a periodic level's: the whole lattice, indices wrapping): the tensor
        product, or with ``axis`` = 0 or 1 the 1D kernel along that axis (for particles
        displaced along it only). A copy when they sit on their nodes (``largest`` =
        0); else with ``tiled`` (on the CPU) by tiles without atomics, in a fixed
        summation order (bit-reproducibly), where the lattice allows; else with atomic
        additions. ``bounds``: the level's active nodes, if known."""
        line = _axis(axis)
        s = level.storage
        if largest == 0:
            self._copy_level_to_box(s.omega, box, i0, j0)
            return
        layout = self.scatter_tiles(level, largest, axis, bounds) if tiled else None
        if layout is None:
            self._deposit_level_to_box(s.omega, s.displacement, box, i0, j0, nx, ny, line)
        else:
            tiles.launch_colours(self._deposit_level_to_box_tiled, line, s.pointer, s.omega,
                                 s.displacement, box, i0, j0, nx, ny, level.block,
                                 layout.packed(), line)

    def interpolate_box_to_level(self, level, velocity, u, v, i0, j0, nx, ny,
                                 largest: float) -> None:
        """M2P of the box velocity (u, v) into ``velocity`` at a level's particles,
        displaced by at most ``largest`` nodes: a read at the nodes when they sit on
        them (``largest`` = 0)."""
        s = level.storage
        if largest == 0:
            self._read_box_at_nodes(s.omega, velocity, u, v, i0, j0)
        else:
            self._interpolate_box_to_level(s.omega, s.displacement, velocity, u, v, i0, j0,
                                           nx, ny)


def _axis(axis: int | None) -> int:
    """The compile-time axis argument of the line kernels: -1 for the tensor product."""
    if axis is None:
        return -1
    if axis not in (0, 1):
        raise ValueError(f"axis must be None, 0 or 1, not {axis!r}")
    return axis


def _real(array) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float64)


def _index_positions(level, points: np.ndarray) -> np.ndarray:
    """Physical points (n, 2) in the level's index units, wrapped into the lattice
    when it is periodic (the kernels wrap stencils, not positions)."""
    p = level.to_index_units(np.asarray(points).reshape(-1, 2))
    if level.periodic:
        p = np.mod(p, level.shape)
    return _real(p)


def deposit_particles(level, positions: np.ndarray, circulations: np.ndarray,
                      kernel: str = "mp4") -> None:
    """P2M: remesh particles (physical positions, circulations) onto ``level``.

    Adds circulation / h^2 to the level's vorticity (positions wrap on a periodic
    level); raises ValueError if a particle's stencil leaves the lattice's index range.
    """
    ops = transfer_kernels(kernel, level.periodic)
    p = _index_positions(level, positions)
    strengths = _real(np.asarray(circulations) / level.h**2)
    missed = ops.deposit_points_to_field(p, strengths, level.omega, *level.shape)
    if missed:
        raise ValueError(f"{missed} particles lie outside the lattice's index range")


def interpolate_vorticity(level, points: np.ndarray, kernel: str = "mp4") -> np.ndarray:
    """M2P: the level's vorticity interpolated at physical ``points`` (n, 2)."""
    ops = transfer_kernels(kernel, level.periodic)
    p = _index_positions(level, points)
    out = np.zeros(len(p))
    ops.interpolate_field_to_points(p, out, level.omega, *level.shape)
    return out


def remesh_through_box(transfer, level, largest: float, box, work, axis: int | None = None,
                       bounds=None) -> None:
    """Remesh a level's particles, moved up to ``largest`` nodes, through a zeroed dense
    box ``work`` (kept between steps, :mod:`.lattice.boxes`) on the nodes ``box`` =
    (i0, j0, nx, ny), which hold every particle's stencil (tensor product; with
    ``axis``, the 1D kernel along that axis for particles displaced along it only): P2M
    onto the box by ``transfer`` (its :class:`TransferKernels`), by tiles without
    atomics on the CPU (bit-reproducible), with atomics on the GPU or where a periodic
    lattice cannot be tiled; the box's blocks that hold vorticity then become the
    level's support and values. Half the time of a scatter into the sparse field,
    whose every write looks up (and activates) its block. ``bounds``: the level's
    active nodes, if known."""
    transfer.deposit_level_to_box(level, work, *box, largest, scatter_by_tiles(), axis,
                                  bounds)
    support.replace_from_box(level, work, *box[:2])
