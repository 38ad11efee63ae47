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
the input of the FFT solvers) or the level's sparse field (indices wrap modulo the
lattice shape when the level is periodic). The remesh onto the sparse field comes in two
variants: parallel over particles with atomic additions, and in passes over block
colours without atomics (blocks whose indices agree modulo a period that grows with
the largest displacement cannot touch the same node). All kernels are built once per
(remeshing kernel, periodicity) and compiled once per field they are given.
"""


import functools
import math

import numpy as np
import taichi as ti

from ..backend import real_dtype
from ..kernels.finite import is_finite
from ..kernels.remeshing import RemeshKernel, get_remesh_kernel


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
        weight = kernel.weight

        @ti.func
        def stencil(origin, offset):
            """Base node and per-axis weights of the position origin + offset (index
            units; origin integer). Splitting off the integer node keeps the fraction
            exact: no digits are lost to the node index."""
            whole = ti.floor(offset)
            base = origin + ti.cast(whole, ti.i32) - (support - 1)
            frac = (offset - whole) + (support - 1)
            wx = ti.Vector.zero(real, width)
            wy = ti.Vector.zero(real, width)
            for a in ti.static(range(width)):
                wx[a] = weight(frac[0] - a)
                wy[a] = weight(frac[1] - a)
            return base, wx, wy

        @ti.func
        def node(base, a: ti.template(), b: ti.template(), i0, j0, nx, ny):
            ii = base[0] + a - i0
            jj = base[1] + b - j0
            if ti.static(periodic):
                ii = ii % nx
                jj = jj % ny
            return ii, jj

        @ti.func
        def deposit(target: ti.template(), strength, origin, offset, i0, j0, nx, ny,
                    atomic: ti.template() = True):
            base, wx, wy = stencil(origin, offset)
            for a, b in ti.static(ti.ndrange(width, width)):
                ii, jj = node(base, a, b, i0, j0, nx, ny)
                if ti.static(atomic):
                    target[ii, jj] += strength * wx[a] * wy[b]
                else:   # the caller guarantees no other thread writes here
                    target[ii, jj] = target[ii, jj] + strength * wx[a] * wy[b]

        @ti.func
        def interpolate(source: ti.template(), origin, offset, i0, j0, nx, ny):
            base, wx, wy = stencil(origin, offset)
            value = 0.0 * offset[0]
            for a, b in ti.static(ti.ndrange(width, width)):
                ii, jj = node(base, a, b, i0, j0, nx, ny)
                value += source[ii, jj] * wx[a] * wy[b]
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
                                 nx: ti.i32, ny: ti.i32):
            for i, j in omega:
                w = omega[i, j]
                if w != 0 or not is_finite(w):   # NaN must propagate, not vanish
                    deposit(box, w, ti.Vector([i, j]), displacement[i, j], i0, j0, nx, ny)

        @ti.kernel
        def remesh_level(omega: ti.template(), displacement: ti.template(),
                         target: ti.template(), nx: ti.i32, ny: ti.i32):
            for i, j in omega:
                w = omega[i, j]
                if w != 0 or not is_finite(w):   # NaN must propagate, not vanish
                    deposit(target, w, ti.Vector([i, j]), displacement[i, j], 0, 0, nx, ny)

        @ti.func
        def deposit_block(bi, bj, omega: ti.template(), displacement: ti.template(),
                          target: ti.template(), i0, j0, nx, ny, block: ti.template()):
            """Deposit one block's particles, serially and without atomics."""
            for a, b in ti.ndrange(block, block):
                i = bi * block + a
                j = bj * block + b
                w = omega[i, j]
                if w != 0 or not is_finite(w):
                    deposit(target, w, ti.Vector([i, j]), displacement[i, j], i0, j0, nx, ny,
                            False)

        @ti.kernel
        def remesh_level_coloured(pointer: ti.template(), omega: ti.template(),
                                  displacement: ti.template(), target: ti.template(),
                                  nx: ti.i32, ny: ti.i32, block: ti.template(),
                                  period: ti.i32, ci: ti.i32, cj: ti.i32):
            for bi, bj in pointer:
                if bi % period == ci and bj % period == cj:
                    deposit_block(bi, bj, omega, displacement, target, 0, 0, nx, ny, block)

        @ti.kernel
        def deposit_level_to_box_coloured(pointer: ti.template(), omega: ti.template(),
                                          displacement: ti.template(),
                                          box: ti.types.ndarray(), i0: ti.i32, j0: ti.i32,
                                          nx: ti.i32, ny: ti.i32, block: ti.template(),
                                          period: ti.i32, ci: ti.i32, cj: ti.i32):
            for bi, bj in pointer:
                if bi % period == ci and bj % period == cj:
                    deposit_block(bi, bj, omega, displacement, box, i0, j0, nx, ny, block)

        @ti.kernel
        def interpolate_box_to_level(omega: ti.template(), displacement: ti.template(),
                                     velocity: ti.template(), u: ti.types.ndarray(),
                                     v: ti.types.ndarray(), i0: ti.i32, j0: ti.i32,
                                     nx: ti.i32, ny: ti.i32):
            for i, j in omega:
                node, offset = ti.Vector([i, j]), displacement[i, j]
                velocity[i, j] = ti.Vector([interpolate(u, node, offset, i0, j0, nx, ny),
                                            interpolate(v, node, offset, i0, j0, nx, ny)])

        @ti.kernel
        def interpolate_box_to_points(points: ti.types.ndarray(), out: ti.types.ndarray(),
                                      u: ti.types.ndarray(), v: ti.types.ndarray(),
                                      i0: ti.i32, j0: ti.i32, nx: ti.i32, ny: ti.i32):
            for k in range(points.shape[0]):
                p = ti.Vector([points[k, 0], points[k, 1]])
                zero = ti.Vector([0, 0])
                out[k, 0] = interpolate(u, zero, p, i0, j0, nx, ny)
                out[k, 1] = interpolate(v, zero, p, i0, j0, nx, ny)

        @ti.kernel
        def interpolate_field_to_points(points: ti.types.ndarray(), out: ti.types.ndarray(),
                                        source: ti.template(), nx: ti.i32, ny: ti.i32):
            for k in range(points.shape[0]):
                p = ti.Vector([points[k, 0], points[k, 1]])
                zero = ti.Vector([0, 0])
                out[k] = 0.0
                if ti.static(periodic) or inside(p, nx, ny):
                    out[k] = interpolate(source, zero, p, 0, 0, nx, ny)

        @ti.kernel
        def deposit_points_to_field(points: ti.types.ndarray(), strengths: ti.types.ndarray(),
                                    target: ti.template(), nx: ti.i32, ny: ti.i32) -> ti.i32:
            missed = 0
            for k in range(points.shape[0]):
                p = ti.Vector([points[k, 0], points[k, 1]])
                zero = ti.Vector([0, 0])
                if ti.static(periodic) or inside(p, nx, ny):
                    deposit(target, strengths[k], zero, p, 0, 0, nx, ny)
                else:
                    missed += 1
            return missed

        self.deposit_level_to_box = deposit_level_to_box
        self.remesh_level = remesh_level
        self._remesh_level_coloured = remesh_level_coloured
        self._deposit_level_to_box_coloured = deposit_level_to_box_coloured

        self.interpolate_box_to_level = interpolate_box_to_level
        self.interpolate_box_to_points = interpolate_box_to_points
        self.interpolate_field_to_points = interpolate_field_to_points
        self.deposit_points_to_field = deposit_points_to_field

    def colour_period(self, level, max_displacement: float) -> int:
        """Blocks per colour period k such that blocks whose indices agree modulo k never
        write to the same node after moving up to ``max_displacement`` nodes; 0 when
        a periodic lattice's block count is not a multiple of k (use atomics then)."""
        reach = 2 * (math.ceil(max_displacement) + self.kernel.support) - 2
        period = 2 + reach // level.block
        if level.periodic and (level.blocks[0] % period or level.blocks[1] % period):
            return 0
        return period

    def remesh_level_by_colours(self, level, period: int) -> None:
        """Remesh a level into its scratch field in period^2 passes over block colours,
        without atomics and in a fixed summation order (so bit-reproducibly)."""
        s = level.storage
        for ci in range(period):
            for cj in range(period):
                self._remesh_level_coloured(s.pointer, s.omega, s.displacement, s.scratch,
                                            level.shape[0], level.shape[1], level.block,
                                            period, ci, cj)

    def deposit_level_to_box_by_colours(self, level, box, i0, j0, nx, ny, period) -> None:
        """P2M of a level's particles onto a dense box, by block colours (no atomics)."""
        s = level.storage
        for ci in range(period):
            for cj in range(period):
                self._deposit_level_to_box_coloured(s.pointer, s.omega, s.displacement, box,
                                                    i0, j0, nx, ny, level.block, period,
                                                    ci, cj)

def _real(array) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float64)


def deposit_particles(level, positions: np.ndarray, circulations: np.ndarray,
                      kernel: str = "mp4") -> None:
    """P2M: remesh particles (physical positions, circulations) onto ``level``.

    Adds circulation / h^2 to the level's vorticity; raises ValueError if a particle's
    stencil leaves the lattice's index range.
    """
    ops = transfer_kernels(kernel, level.periodic)
    p = _real(level.to_index_units(positions))
    strengths = _real(np.asarray(circulations) / level.h**2)
    missed = ops.deposit_points_to_field(p, strengths, level.omega, *level.shape)
    if missed:
        raise ValueError(f"{missed} particles lie outside the lattice's index range")


def interpolate_vorticity(level, points: np.ndarray, kernel: str = "mp4") -> np.ndarray:
    """M2P: the level's vorticity interpolated at physical ``points`` (n, 2)."""
    ops = transfer_kernels(kernel, level.periodic)
    p = _real(level.to_index_units(points).reshape(-1, 2))
    out = np.zeros(len(p))
    ops.interpolate_field_to_points(p, out, level.omega, *level.shape)
    return out
