"""Uniform cubic B-splines, the basis of the adaptive global maps, evaluated in Taichi.

B3(s) = (4 - 6 s^2 + 3 |s|^3) / 6 for |s| < 1, (2 - |s|)^3 / 6 for 1 <= |s| < 2, 0
beyond: a partition of unity on the integers that reproduces linear functions. The
constants are written so that every literal is exact in f32 too, since Taichi types
literals with the process's default precision; the arithmetic is f64 throughout.

:func:`combine_kernel` gives the kernel that evaluates a tensor-product spline sum_j c_j prod_a B3(s_a - j_a) (or
its derivative along one axis) at many points, gathering per point the 4^d nodes
whose splines cover it, in parallel over the points.
"""

import functools
import itertools

import taichi as ti

SUPPORT = 4              # a cubic B-spline spans 4 cells


@ti.func
def bspline3(s):
    """B3(s)."""
    a = ti.abs(s)
    value = ti.cast(0, ti.f64)
    if a < 1:
        value = (4 - 6 * a * a + 3 * a * a * a) / 6
    elif a < 2:
        value = (2 - a) * (2 - a) * (2 - a) / 6
    return value


@ti.func
def bspline3_derivative(s):
    """dB3/ds."""
    a = ti.abs(s)
    value = ti.cast(0, ti.f64)
    if a < 1:
        value = (3 * a * a - 4 * a) / 2
    elif a < 2:
        value = -(2 - a) * (2 - a) / 2
    if s < 0:
        value = -value
    return value


@functools.cache
def combine_kernel(dim: int):
    """The evaluation kernel for ``dim`` dimensions (compiled once per dimension):
    ``kernel(points, coefficients, lower, spacing, cells, strides, derivative_axis,
    out)`` sets out[m, c] = sum_j coefficients[j, c] phi_j(points[m]) (d phi_j / d x_axis
    when ``derivative_axis`` >= 0), for map cells of width ``spacing`` from ``lower``;
    node j = (j_0, ..., j_d-1), stored at row sum_a j_a strides[a], sits at
    lower + (j - 1) spacing (one ghost node below every axis)."""
    real = ti.types.vector(dim, ti.f64)
    index = ti.types.vector(dim, ti.i32)
    nodes = list(itertools.product(range(SUPPORT), repeat=dim))

    @ti.kernel
    def kernel(points: ti.types.ndarray(dtype=ti.f64, ndim=2),
               coefficients: ti.types.ndarray(dtype=ti.f64, ndim=2),
               lower: real, spacing: real, cells: index, strides: index,
               derivative_axis: ti.i32, out: ti.types.ndarray(dtype=ti.f64, ndim=2)):
        for m in range(points.shape[0]):
            first = ti.Vector([0] * dim, dt=ti.i32)
            weight = ti.Matrix([[0.0] * SUPPORT for _ in range(dim)], dt=ti.f64)
            for a in ti.static(range(dim)):
                s = (points[m, a] - lower[a]) / spacing[a]
                cell = ti.min(ti.max(ti.cast(ti.floor(s), ti.i32), 0), cells[a] - 1)
                first[a] = cell
                for k in ti.static(range(SUPPORT)):
                    offset = s - ti.cast(cell + k - 1, ti.f64)
                    if a == derivative_axis:
                        weight[a, k] = bspline3_derivative(offset) / spacing[a]
                    else:
                        weight[a, k] = bspline3(offset)
            for c in range(out.shape[1]):
                total = ti.cast(0, ti.f64)
                for node in ti.static(nodes):
                    w = ti.cast(1, ti.f64)
                    row = 0
                    for a in ti.static(range(dim)):
                        w *= weight[a, node[a]]
                        row += (first[a] + node[a]) * strides[a]
                    total += w * coefficients[row, c]
                out[m, c] = total

    return kernel
