"""Isotropic PSE diffusion on a level (seed Eq. 11), with explicit sub-steps.

d omega_p / dt = sum_q W_q m_{p+q} (omega_{p+q} - omega_p), with the stencil W of
:func:`taichi_mr.kernels.pse.lattice_stencil` (already scaled by nu / eps^2) and m the
activity mask: only pairs of active nodes exchange, so every exchange is symmetric
and a diffusion step conserves circulation to round-off. The rates gather from a dense
box over the nodes the stencils reach (the source copied onto it once per stage, the
connectivity sum_q W_q m_{p+q} computed once per step), not through the level's
pointer lookups, and apply the stencil as its separable factors
(:class:`taichi_mr.kernels.pse.LatticeStencil`): 1D filters along y at every box node,
then along x at the active nodes (the node's exchange with itself, in both sums,
cancels). Before diffusing, the support is dilated by one block so that vorticity can
spread. Each step is split into as many sub-steps of the chosen Runge-Kutta scheme as
its real stability interval requires, or (integrator ``"rkl2"``) in
Runge-Kutta-Legendre super-steps whose stages grow with the square root of the
stiffness (:mod:`taichi_mr.stepping.legendre`), their stages combined on dense copies.
"""


import numpy as np
import taichi as ti

from ..backend import real_dtype
from ..kernels.pse import get_pse_kernel, lattice_stencil
from ..lattice import support
from ..lattice.boxes import KeptBox
from ..lattice.level import four
from ..stepping.legendre import rkl2_integrate
from ..stepping.runge_kutta import RungeKutta
from ..stepping.timestep import diffusion_substeps
from .advection import COEFFICIENTS


@ti.kernel
def _copy_to_box(omega: ti.template(), source: ti.template(), box: ti.types.ndarray(),
                 i0: ti.i32, j0: ti.i32):
    """box[i - i0, j - j0] = source[i, j] at the level's active nodes."""
    for i, j in omega:
        box[i - i0, j - j0] = source[i, j]


@ti.kernel
def _copy_from_box(omega: ti.template(), box: ti.types.ndarray(), i0: ti.i32, j0: ti.i32):
    """omega[i, j] = box[i - i0, j - j0] at the level's active nodes."""
    for i, j in omega:
        omega[i, j] = box[i - i0, j - j0]


@ti.func
def _wrapped(k, n, periodic: ti.template()):
    """(index, inside) of node k on an axis of n box nodes: wrapped on a periodic
    lattice (always inside); else k itself and whether it lies in [0, n) (beyond the
    box lie nodes no active node reaches, or nodes beyond the index range, which hold
    nothing and must not be read)."""
    inside = True
    if ti.static(periodic):
        k = k % n
    else:
        inside = 0 <= k < n
    return k, inside


@ti.func
def _taps(filters: ti.template(), d: ti.template(), radius: ti.template(),
          terms: ti.template()):
    """The filters' values at offset d, as a vector over the terms."""
    return ti.Vector([filters[j, d + radius] for j in ti.static(range(terms))])


@ti.kernel
def _filter_rows(values: ti.types.ndarray(), out: ti.types.ndarray(),
                 filters: ti.types.ndarray(), coupling: ti.types.ndarray(),
                 radius: ti.template(), terms: ti.template(), periodic: ti.template()):
    """out[i, a, b] = sum_j coupling[i, j] sum_d filters[j, d + radius] values[a, b + d]
    at every node of a dense box: the y half of the separable stencil (bounds checked
    only within ``radius`` of the box's edges)."""
    nx, ny = values.shape[0], values.shape[1]
    for a, b in ti.ndrange(nx, ny):
        sums = ti.Vector.zero(ti.f64, terms)
        if radius <= b < ny - radius:
            for d in ti.static(range(-radius, radius + 1)):
                sums += _taps(filters, d, radius, terms) * ti.cast(values[a, b + d], ti.f64)
        else:
            for d in ti.static(range(-radius, radius + 1)):
                jj, inside = _wrapped(b + d, ny, periodic)
                if inside:
                    sums += _taps(filters, d, radius, terms) * ti.cast(values[a, jj], ti.f64)
        for i in ti.static(range(terms)):
            coupled = 0.0
            for j in ti.static(range(terms)):
                coupled += coupling[i, j] * sums[j]
            out[i, a, b] = coupled


@ti.func
def _filter_column(rows: ti.template(), a, b, filters: ti.template(),
                   radius: ti.template(), terms: ti.template(), periodic: ti.template()):
    """sum_i sum_d filters[i, d + radius] rows[i, a + d, b]: the x half of the separable
    stencil at node (a, b) of the box, after :func:`_filter_rows`."""
    nx = rows.shape[1]
    total = ti.Vector.zero(ti.f64, terms)
    if radius <= a < nx - radius:
        for d in ti.static(range(-radius, radius + 1)):
            total += _taps(filters, d, radius, terms) * ti.Vector(
                [rows[i, a + d, b] for i in ti.static(range(terms))])
    else:
        for d in ti.static(range(-radius, radius + 1)):
            ii, inside = _wrapped(a + d, nx, periodic)
            if inside:
                total += _taps(filters, d, radius, terms) * ti.Vector(
                    [rows[i, ii, b] for i in ti.static(range(terms))])
    return total.sum()


@ti.kernel
def _pse_connectivity(omega: ti.template(), rows: ti.types.ndarray(),
                      connected: ti.types.ndarray(), filters: ti.types.ndarray(),
                      i0: ti.i32, j0: ti.i32, radius: ti.template(), terms: ti.template(),
                      periodic: ti.template()):
    """connected = sum_q W_q m_{p+q} at the active nodes, on a dense box from (i0, j0),
    from the mask's filtered rows."""
    for i, j in omega:
        connected[i - i0, j - j0] = _filter_column(rows, i - i0, j - j0, filters, radius,
                                                   terms, periodic)


@ti.kernel
def _pse_rate(omega: ti.template(), source: ti.types.ndarray(), rows: ti.types.ndarray(),
              connected: ti.types.ndarray(), rate: ti.template(),
              filters: ti.types.ndarray(), i0: ti.i32, j0: ti.i32, radius: ti.template(),
              terms: ti.template(), periodic: ti.template()):
    """The PSE rate at the active nodes from a dense box of the source (from node
    (i0, j0)), its filtered rows and the nodes' connectivity."""
    for i, j in omega:
        a, b = i - i0, j - j0
        total = _filter_column(rows, a, b, filters, radius, terms, periodic)
        rate[i, j] = total - connected[a, b] * source[a, b]


@ti.func
def _combination(omega: ti.template(), r0: ti.template(), r1: ti.template(),
                 r2: ti.template(), r3: ti.template(), c: ti.template(), i, j):
    """omega + sum_k c_k r_k at node (i, j)."""
    return (omega[i, j] + c[0] * r0[i, j] + c[1] * r1[i, j] + c[2] * r2[i, j]
            + c[3] * r3[i, j])


@ti.kernel
def _combine(omega: ti.template(), r0: ti.template(), r1: ti.template(),
             r2: ti.template(), r3: ti.template(), c: COEFFICIENTS):
    """omega += sum_k c_k r_k (a Runge-Kutta step's end)."""
    for i, j in omega:
        omega[i, j] = _combination(omega, r0, r1, r2, r3, c, i, j)


@ti.kernel
def _combine_to_box(omega: ti.template(), r0: ti.template(), r1: ti.template(),
                    r2: ti.template(), r3: ti.template(), c: COEFFICIENTS,
                    box: ti.types.ndarray(), i0: ti.i32, j0: ti.i32):
    """box[i - i0, j - j0] = omega + sum_k c_k r_k at the level's active nodes (a
    Runge-Kutta stage's source)."""
    for i, j in omega:
        box[i - i0, j - j0] = _combination(omega, r0, r1, r2, r3, c, i, j)


class IsotropicPSE:
    """Explicit PSE diffusion of a level's vorticity with viscosity ``viscosity``: in
    sub-steps of ``stepper`` or (``integrator = "rkl2"``) in RKL2 super-steps."""

    def __init__(self, level, viscosity: float, kernel: str, core_ratio: float,
                 stepper: RungeKutta, safety: float = 0.9, integrator: str = "substeps"):
        if len(level.storage.stage_rate) < stepper.stages:
            raise ValueError(f"the level keeps {len(level.storage.stage_rate)} PSE stage "
                             f"rates; the {stepper.stages}-stage scheme needs "
                             f"{stepper.stages}.")
        self.level = level
        self.kernel = get_pse_kernel(kernel)
        self.stepper = stepper
        self.stencil = lattice_stencil(self.kernel, viscosity, level.h, core_ratio)
        self.filters = np.ascontiguousarray(self.stencil.filters)
        self.coupling = np.ascontiguousarray(self.stencil.coupling)
        self.max_rate = self.stencil.max_rate()
        self.bound = stepper.stability_bound()
        self.safety = safety
        self.integrator = integrator
        self.last_substeps = 0
        self._boxes = (KeptBox(real_dtype()), KeptBox(ti.u8), KeptBox(ti.f64),
                       KeptBox(ti.f64))

    def substeps(self, dt: float) -> int:
        """Explicit sub-steps of a diffusion step of dt."""
        return diffusion_substeps(dt, self.max_rate, self.bound, self.safety)

    def _prepare(self, box) -> tuple:
        """The dense boxes over ``box`` with the mask and the connectivity filled in,
        and the stencil's static arguments."""
        s = self.level.storage
        i0, j0, nx, ny = box
        values, mask, connected, rows = self._dense_boxes(nx, ny)
        shape = (self.stencil.radius, len(self.filters), self.level.periodic)
        _copy_to_box(s.omega, s.mask, mask, i0, j0)
        _filter_rows(mask, rows, self.filters, self.coupling, *shape)
        _pse_connectivity(s.omega, rows, connected, self.filters, i0, j0, *shape)
        return values, connected, rows, shape

    def _rkl2(self, dt: float, box) -> int:
        """RKL2 super-steps over dt on dense copies over ``box``; the rate evaluations."""
        s = self.level.storage
        i0, j0, nx, ny = box
        _, connected, rows, shape = self._prepare(box)
        rate_field = s.stage_rate[0]

        def rate(source):
            _filter_rows(source, rows, self.filters, self.coupling, *shape)
            _pse_rate(s.omega, source, rows, connected, rate_field, self.filters, i0, j0,
                      *shape)
            out = np.zeros_like(source)
            _copy_to_box(s.omega, rate_field, out, i0, j0)
            return out

        start = np.zeros((nx, ny))
        _copy_to_box(s.omega, s.omega, start, i0, j0)
        end, evaluations = rkl2_integrate(start, rate, dt, self.max_rate, self.safety)
        _copy_from_box(s.omega, end, i0, j0)
        return evaluations

    def _substeps(self, n: int, h: float, box) -> None:
        """n sub-steps of length h, the rates read from dense copies over ``box``."""
        s = self.level.storage
        rates = four(s.stage_rate)
        a, b = self.stepper.a, self.stepper.b
        i0, j0 = box[:2]
        values, connected, rows, shape = self._prepare(box)
        for _ in range(n):
            for k in range(self.stepper.stages):
                coefficients = np.zeros(4)
                coefficients[:k] = h * a[k, :k]
                if k == 0:
                    _copy_to_box(s.omega, s.omega, values, i0, j0)
                else:
                    _combine_to_box(s.omega, *rates, coefficients, values, i0, j0)
                _filter_rows(values, rows, self.filters, self.coupling, *shape)
                _pse_rate(s.omega, values, rows, connected, rates[k], self.filters, i0,
                          j0, *shape)
            coefficients = np.zeros(4)
            coefficients[:self.stepper.stages] = h * b
            _combine(s.omega, *rates, coefficients)

    def _dense_boxes(self, nx: int, ny: int) -> tuple:
        """Zeroed boxes (source, mask, connectivity, and the filtered rows of one of
        the first two for each term of the separable stencil) of nx x ny nodes, kept
        between steps while the box keeps its shape (:mod:`..lattice.boxes`)."""
        shapes = [(nx, ny)] * 3 + [(len(self.filters), nx, ny)]
        return tuple(box.zeroed(shape) for box, shape in zip(self._boxes, shapes))

    def _box(self):
        """(i0, j0, nx, ny): the nodes the stencils of the active nodes reach, within
        the index range (the whole lattice when periodic); None when none is active."""
        level = self.level
        bounds = support.held_nodes(level)
        if bounds is None:
            return None
        r = 0 if level.periodic else self.stencil.radius
        i0, j0 = max(bounds[0] - r, 0), max(bounds[1] - r, 0)
        i1, j1 = min(bounds[2] + r, level.shape[0]), min(bounds[3] + r, level.shape[1])
        return i0, j0, i1 - i0, j1 - j0

    def step(self, dt: float) -> int:
        """Diffuse the level's vorticity over dt; returns the number of sub-steps (for
        RKL2, of rate evaluations)."""
        level = self.level
        if not level.periodic:
            support.dilate_support(level)
        support.mark_active_nodes(level)
        box = self._box()
        if self.integrator == "rkl2":
            n = self._rkl2(dt, box) if box is not None and dt > 0 else 0
        else:
            n = self.substeps(dt)
            if box is not None:
                self._substeps(n, dt / n, box)
        self.last_substeps = n
        return n
