"""The particle push: displacements from Runge-Kutta stage velocities.

Positions are kept as displacements from the particle's node in units of h, so the
push never loses digits to the node coordinates. The velocity-gradient norm of a
lattice box gives the Lagrangian CFL step.
"""

import math

import numpy as np
import taichi as ti

from ..errors import NumericalError
from ..kernels.finite import is_finite
from ..lattice.level import four

# Runge-Kutta coefficients as kernels take them: a float64 array (a vector argument
# costs a kernel launch three times as much)
COEFFICIENTS = ti.types.ndarray(dtype=ti.f64, ndim=1)


@ti.kernel
def displace(omega: ti.template(), displacement: ti.template(), k0: ti.template(),
             k1: ti.template(), k2: ti.template(), k3: ti.template(),
             c: COEFFICIENTS) -> ti.f64:
    """displacement = sum_s c_s k_s on every particle; returns max |component|
    (infinity when any displacement is NaN or infinite)."""
    largest = 0.0
    for i, j in omega:
        d = c[0] * k0[i, j] + c[1] * k1[i, j] + c[2] * k2[i, j] + c[3] * k3[i, j]
        displacement[i, j] = d
        size = ti.cast(ti.max(ti.abs(d[0]), ti.abs(d[1])), ti.f64)
        if not is_finite(size):
            size = ti.math.inf
        ti.atomic_max(largest, size)
    return largest


@ti.kernel
def _gradient_norm(u: ti.types.ndarray(), v: ti.types.ndarray(), nx: ti.i32, ny: ti.i32,
                   h: ti.f64, periodic: ti.template()) -> ti.types.vector(2, ti.f64):
    """Parallel over rows, each row reduced serially: one atomic per row, not per node;
    the differences are divided by their spacing once a row."""
    largest = 0.0
    fastest = 0.0
    for i in range(nx):
        row_largest = 0.0
        row_fastest = 0.0
        for j in range(ny):
            row_fastest = ti.max(row_fastest, ti.abs(u[i, j]), ti.abs(v[i, j]))
        ip, im = i + 1, i - 1
        first, last = 1, ny - 1         # central differences on the interior only
        if ti.static(periodic):
            ip, im = (i + 1) % nx, (i + nx - 1) % nx
            first, last = 0, ny
        elif i == 0 or i == nx - 1:
            last = first
        for j in range(first, last):
            jp, jm = j + 1, j - 1
            if ti.static(periodic):
                jp = ti.select(j == ny - 1, 0, j + 1)
                jm = ti.select(j == 0, ny - 1, j - 1)
            du = ti.abs(u[ip, j] - u[im, j]) + ti.abs(u[i, jp] - u[i, jm])
            dv = ti.abs(v[ip, j] - v[im, j]) + ti.abs(v[i, jp] - v[i, jm])
            row = ti.max(du, dv)
            if not is_finite(row):
                row = ti.math.inf
            row_largest = ti.max(row_largest, row)
        ti.atomic_max(largest, row_largest / (2 * h))  # the differences' spacing 2h
        ti.atomic_max(fastest, row_fastest)
    return ti.Vector([largest, fastest])


def velocity_bounds(u, v, nx: int, ny: int, h: float, periodic: bool):
    """(max of the infinity norm of grad u (central differences), max velocity
    component) over the box."""
    gradient, speed = _gradient_norm(u, v, nx, ny, h, periodic)
    return float(gradient), float(speed)


def displace_level(level, coefficients, limit: float, where: str, combine=None) -> float:
    """Set a level's displacements to sum_s c_s k_s (in spacings) and return the largest
    component (over every rank by ``combine``, where ranks hold parts of the level:
    it gets inf for a non-finite one); refuse moves beyond ``limit`` spacings or non-finite ones
    (NumericalError naming ``where``, e.g. 'step 3, t = 0.1')."""
    s = level.storage
    c = np.zeros(4)
    c[:len(coefficients)] = coefficients
    largest = displace(s.omega, s.displacement, *four(s.stage_velocity), c)
    if combine is not None:
        largest = combine(largest if math.isfinite(largest) else math.inf)
    if not largest <= limit:
        if not math.isfinite(largest):
            raise NumericalError(f"non-finite particle displacement at {where}: the "
                                 "velocity field has blown up.")
        raise NumericalError(
            f"particles would move {largest:.1f} spacings in one step (at most "
            f"{limit:.0f} allowed) at {where}; lower time.dt or time.lagrangian_cfl.")
    return largest
