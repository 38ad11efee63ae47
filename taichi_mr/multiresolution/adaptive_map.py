"""Adaptive global mappings (AGM, seed Eqs. 32-33; Bergdorf, Cottet & Koumoutsakos 2005).

The map from reference coordinates x_hat to physical space is a tensor product of
uniform cubic B-splines on a coarse lattice of map nodes X_j (spacing H per axis),

    x = F(x_hat, t) = sum_j mu_j(t) phi_j(x_hat),   phi_j(x_hat) = prod_a B3((x_hat_a - X_j,a) / H_a),

(Eq. 32). The node values mu_j are control points: mu_j = X_j is the identity (cubic
B-splines reproduce linear functions). The Jacobian DF comes from the basis
derivatives, and dF/dt = sum_j V_j phi_j for node velocities V_j = d mu_j / dt (Eq. 33).
A particle that moves with physical velocity u moves in reference space with

    d x_hat / dt = DF^-1 (u - dF/dt),

so nothing needs the inverse map (:meth:`AdaptiveMap.transport`).

**Walls.** Each axis has one ghost node beyond each end of its reference interval
[lo, hi]. The map keeps the box fixed: on the wall nodes the normal component is the
wall coordinate, the ghost is its odd reflection (mu_-1 = 2 lo - mu_1) and the
tangential components are reflected evenly. Then F(lo) = lo, F is odd about the wall
(F'' = 0 there) and a field extended by odd images beyond a wall in x_hat is the odd
image of the field in x. Node velocities obey the same rules with wall value 0.

**Adaptation.** :class:`MapAdaptation` gives the node velocity of Eq. 33 as a
fraction beta of the flow velocity at the node plus a relaxation, on a time scale tau,
towards control points that equidistribute a monitor M of the solution (arc-length
sqrt(1 + (alpha u_x)^2) or curvature sqrt(1 + alpha |u_xx|)): one de Boor step on the
interval averages of M, smoothed in index space and capped at ``max_ratio`` times
their minimum (:func:`equidistribute`). In 2D the step is taken along every map line
of each axis and the targets are filtered across the lines (:meth:`MapAdaptation.
line_target`). :class:`MapGuard` bounds the map: a positive Jacobian, a bounded
stretch and a bounded grading of its local scale (det DF)^(1/d); the solvers
re-initialise the map when a bound would be crossed.
"""

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from scipy.spatial import cKDTree

from .. import backend
from ..errors import SceneError
from ..kernels.bspline import SUPPORT as BSPLINE_SUPPORT
from ..kernels.bspline import combine_kernel
from ..kernels.registry import Registry
from ..stepping.runge_kutta import get_runge_kutta

class AdaptiveMap:
    """x = F(x_hat) = sum_j mu_j phi_j(x_hat) on a reference box (Eq. 32), any dimension.

    ``bounds`` is ((lo, hi), ...) per axis, ``cells`` the number of map cells per axis;
    ``coefficients`` (cells_0 + 3, ..., cells_d-1 + 3, d) the node values mu including
    the ghost nodes (default: the identity). Points are arrays (..., d).
    """

    def __init__(self, bounds, cells, coefficients=None):
        self.bounds = np.asarray(bounds, dtype=float).reshape(-1, 2)
        self.cells = tuple(int(c) for c in np.atleast_1d(cells))
        if len(self.cells) != self.dim or np.any(self.bounds[:, 1] <= self.bounds[:, 0]):
            raise SceneError(f"an adaptive map needs one cell count and one interval lo < hi "
                             f"per axis, not cells {cells!r} on {bounds!r}.")
        for a, c in enumerate(self.cells):
            if c < BSPLINE_SUPPORT:
                raise SceneError(
                    f"the map lattice has {c} cells on axis {a}, fewer than the "
                    f"{BSPLINE_SUPPORT} a cubic B-spline spans; use at least "
                    f"{BSPLINE_SUPPORT} map cells.")
        self.spacing = (self.bounds[:, 1] - self.bounds[:, 0]) / np.asarray(self.cells)
        self.nodes = [lo + np.arange(-1, c + 2) * h
                      for (lo, _), c, h in zip(self.bounds, self.cells, self.spacing)]
        if coefficients is None:
            grids = np.meshgrid(*self.nodes, indexing="ij")
            coefficients = np.stack(grids, axis=-1)
        coefficients = np.array(coefficients, dtype=float)
        if coefficients.shape != self.coefficient_shape:
            raise SceneError(f"map coefficients must have shape {self.coefficient_shape}, "
                             f"not {coefficients.shape}.")
        self.coefficients = self.reflect(coefficients)

    @property
    def dim(self) -> int:
        """Number of axes."""
        return len(self.bounds)

    @property
    def coefficient_shape(self):
        """Shape of the node-value array, ghost nodes included."""
        return tuple(c + 3 for c in self.cells) + (self.dim,)

    def reflect(self, values, homogeneous: bool = False):
        """Node values with the wall rules imposed (wall value 0 when ``homogeneous``)."""
        values = np.array(values, dtype=float)
        for a, (lo, hi) in enumerate(self.bounds):
            v = np.moveaxis(values, a, 0)          # a view: writes go to ``values``
            walls = (0.0, 0.0) if homogeneous else (lo, hi)
            for wall, node, ghost, inner in ((walls[0], 1, 0, 2), (walls[1], -2, -1, -3)):
                v[node, ..., a] = wall
                v[ghost] = v[inner]
                v[ghost, ..., a] = 2 * wall - v[inner, ..., a]
        return values

    def with_coefficients(self, coefficients) -> "AdaptiveMap":
        """A map on the same lattice with other node values."""
        return AdaptiveMap(self.bounds, self.cells, coefficients)

    def moved(self, node_velocity, dt: float) -> "AdaptiveMap":
        """The map after the nodes moved for dt with velocity V: mu + dt V."""
        return self.with_coefficients(self.coefficients + dt * np.asarray(node_velocity))

    # -- evaluation -------------------------------------------------------------
    def _combine(self, coefficients, xh, derivative_axis: Optional[int] = None):
        """sum_j c_j phi_j(x_hat) (or its derivative along one axis), shape (..., d).

        Only the 4^d nodes whose splines cover a point contribute: a Taichi kernel
        (:func:`taichi_mr.kernels.bspline.combine_kernel`) gathers them per point, so the cost is
        O(4^d) per point whatever the map lattice."""
        backend.ensure_initialized()
        xh = np.asarray(xh, dtype=float)
        flat = np.ascontiguousarray(xh.reshape(-1, self.dim))
        coefficients = np.asarray(coefficients, dtype=float)
        width = coefficients.shape[-1]
        out = np.zeros((len(flat), width))
        if len(flat):
            nodes = coefficients.shape[:-1]
            strides = [int(np.prod(nodes[a + 1:])) for a in range(self.dim)]
            combine_kernel(self.dim)(
                flat, np.ascontiguousarray(coefficients.reshape(-1, width)),
                self.bounds[:, 0].tolist(), self.spacing.tolist(), list(self.cells), strides,
                -1 if derivative_axis is None else int(derivative_axis), out)
        return out.reshape(xh.shape[:-1] + (width,))

    def forward(self, xh):
        """Physical points F(x_hat), shape (..., d)."""
        return self._combine(self.coefficients, xh)

    def jacobian(self, xh):
        """DF (..., d, d), DF[..., i, k] = d x_i / d x_hat_k."""
        return np.stack([self._combine(self.coefficients, xh, k) for k in range(self.dim)],
                        axis=-1)

    def determinant(self, xh):
        """det DF at reference points (the physical volume of a unit reference volume)."""
        return np.linalg.det(self.jacobian(xh))

    def velocity(self, xh, node_velocity):
        """dF/dt (..., d) at fixed x_hat for node velocities V (coefficient shape)."""
        return self._combine(np.asarray(node_velocity, dtype=float), xh)

    def reference_velocity(self, xh, u, node_velocity):
        """DF^-1 (u - dF/dt): the reference-space velocity of particles moving with u."""
        rhs = np.asarray(u, dtype=float) - self.velocity(xh, node_velocity)
        return np.linalg.solve(self.jacobian(xh), rhs[..., None])[..., 0]

    def transport(self, xh, u, node_velocity, dt: float, substeps: int = 1):
        """Reference positions after dt for particles of constant physical velocity u.

        The map moves during the step as mu + t V; RK4 in ``substeps`` steps.
        """
        def rate(t, y):
            return self.moved(node_velocity, t).reference_velocity(y, u, node_velocity)

        return get_runge_kutta("rk4").integrate(rate, xh, 0.0, dt, substeps)

    # -- inverse ------------------------------------------------------------------
    def inverse(self, x, iterations: int = 30):
        """Reference points x_hat with F(x_hat) = x (Newton's method).

        1D: x (n,) for a monotone map, from a table lookup. 2D: x (..., 2), from the
        nearest of F's values on a lattice of 8 samples per map cell (a k-d tree), so
        Newton starts within a fraction of a map cell of the root. The box maps onto
        itself, so a point outside it has no preimage: it is returned as it is (the map
        continued by the identity beyond its walls).
        """
        x = np.asarray(x, dtype=float)
        if self.dim == 1:
            return self._inverse_1d(x, iterations)
        points = x.reshape(-1, self.dim)
        out = points.copy()
        inside = np.all((points >= self.bounds[:, 0]) & (points <= self.bounds[:, 1]), axis=1)
        if inside.any():
            out[inside] = self._newton(points[inside], iterations)
        return out.reshape(x.shape)

    def _newton(self, points, iterations: int):
        axes = [np.linspace(lo, hi, 8 * c + 1) for (lo, hi), c in zip(self.bounds, self.cells)]
        table = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, self.dim)
        xh = table[cKDTree(self.forward(table)).query(points)[1]]
        scale = float(np.max(self.bounds[:, 1] - self.bounds[:, 0]))
        for _ in range(iterations):
            step = np.linalg.solve(self.jacobian(xh), (self.forward(xh) - points)[..., None])
            xh = np.clip(xh - step[..., 0], self.bounds[:, 0], self.bounds[:, 1])
            if np.all(np.abs(step) <= 1e-14 * scale):
                return xh
        raise SceneError(f"the adaptive map could not be inverted in {iterations} Newton "
                         "iterations (is it folded, or are the points outside its box?).")

    def _inverse_1d(self, x, iterations: int):
        lo, hi = self.bounds[0]
        table = np.linspace(lo, hi, 8 * self.cells[0] + 1)
        xh = np.interp(x, self.forward(table[:, None])[:, 0], table)
        for _ in range(iterations):
            step = ((self.forward(xh[..., None])[..., 0] - x)
                    / self.jacobian(xh[..., None])[..., 0, 0])
            xh = np.clip(xh - step, lo, hi)
            if np.all(np.abs(step) <= 1e-14 * (hi - lo)):
                return xh
        raise SceneError(f"the adaptive map could not be inverted in {iterations} Newton "
                         "iterations (is it monotone?).")


# -- adaptation ----------------------------------------------------------------
@dataclass(frozen=True)
class Monitor:
    """A monitor function M(u_x, u_xx; alpha) >= 1 whose integral the map equidistributes."""

    name: str
    function: Callable
    reference: str


MONITORS = Registry("map monitor")
MONITORS.register(Monitor(
    "arc-length", lambda ux, uxx, alpha: np.sqrt(1 + (alpha * ux) ** 2),
    "arc length of the graph of alpha u (Huang & Russell 2011, Sec. 2.4)"))
MONITORS.register(Monitor(
    "curvature", lambda ux, uxx, alpha: np.sqrt(1 + alpha * np.abs(uxx)),
    "|u_xx|^(1/2): equidistributes the linear interpolation error (Huang & Russell 2011)"))


def _smooth(values, passes: int):
    """``passes`` sweeps of the (1, 2, 1) / 4 filter, ends reflected evenly."""
    for _ in range(passes):
        padded = np.concatenate([values[:1], values, values[-1:]])
        values = 0.25 * padded[:-2] + 0.5 * padded[1:-1] + 0.25 * padded[2:]
    return values


def equidistribute(mu, x, monitor, smoothing: int, max_ratio: float):
    """One de Boor step: control points that split int M into equal parts.

    ``mu`` are increasing control points wall to wall, ``x`` increasing physical
    points covering them and ``monitor`` M there. The interval averages of M over
    [mu_j, mu_j+1] (trapezoid rule), filtered ``smoothing`` times and capped at
    ``max_ratio`` times their minimum, define a piecewise constant monitor; the
    returned points split its integral into len(mu) - 1 equal parts.
    """
    cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (monitor[1:] + monitor[:-1])
                                                  * np.diff(x))])
    average = np.diff(np.interp(mu, x, cumulative)) / np.diff(mu)
    average = _smooth(average, smoothing)
    average = np.minimum(average, max_ratio * average.min())
    level = np.concatenate([[0.0], np.cumsum(average * np.diff(mu))])
    return np.interp(np.linspace(0.0, level[-1], len(mu)), level, mu)


@dataclass(frozen=True)
class MapAdaptation:
    """The node velocity of Eq. 33: V = beta u(mu) + (mu* - mu) / tau (1D).

    ``monitor`` names a registered :class:`Monitor` with scale ``alpha``; mu* are the
    control points equidistributing its interval averages after ``smoothing`` filter
    passes and a cap at ``max_ratio`` times their minimum. ``flow_fraction`` beta = 1
    is Eq. 33 as printed (nodes follow the flow); 0 is pure equidistribution.
    """

    monitor: str = "arc-length"
    alpha: float = 0.1
    relaxation_time: float = 0.02
    flow_fraction: float = 0.0
    smoothing: int = 4
    max_ratio: float = 20.0

    def __post_init__(self):
        MONITORS.get_named(self.monitor)
        for name, lower in (("alpha", 0.0), ("flow_fraction", 0.0)):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= lower):
                raise SceneError(f"adaptation {name} must be finite and >= {lower:g}, "
                                 f"not {value!r}.")
        if not (math.isfinite(self.relaxation_time) and self.relaxation_time > 0):
            raise SceneError(f"adaptation relaxation_time must be > 0, not "
                             f"{self.relaxation_time!r}.")
        if not (math.isfinite(self.max_ratio) and self.max_ratio >= 1):
            raise SceneError(f"adaptation max_ratio must be >= 1, not {self.max_ratio!r}.")
        if not (isinstance(self.smoothing, int) and self.smoothing >= 0):
            raise SceneError(f"adaptation smoothing must be a whole number >= 0, not "
                             f"{self.smoothing!r}.")

    def monitor_values(self, u_x, u_xx):
        """M at the particles from the physical derivatives u_x, u_xx."""
        return MONITORS.get_named(self.monitor).function(u_x, u_xx, self.alpha)

    def target(self, amap: AdaptiveMap, x, monitor):
        """One equidistribution step: the control points mu* for the current 1D map.

        ``x`` are increasing physical points covering the domain (walls included),
        ``monitor`` M there (see :func:`equidistribute`).
        """
        out = amap.coefficients.copy()
        out[1:-1, 0] = equidistribute(amap.coefficients[1:-1, 0], x, monitor,
                                      self.smoothing, self.max_ratio)
        return amap.reflect(out)

    def line_target(self, amap: AdaptiveMap, monitor: Callable,
                    samples_per_cell: int = 16):
        """One equidistribution step of a 2D map, line by line.

        Along every map line of each axis (the reference line through a row of map
        nodes, wall to wall) the nodes' components along that axis are moved by one
        de Boor step (:func:`equidistribute`) on the monitor sampled along the line;
        the targets are then filtered ``smoothing`` times across the lines, which
        bounds the shear between neighbouring lines. ``monitor(xh)`` gives M at
        reference points (..., 2) of ``amap``.
        """
        out = amap.coefficients.copy()
        for a in range(2):
            b = 1 - a
            along = np.linspace(*amap.bounds[a], samples_per_cell * amap.cells[a] + 1)
            across = amap.nodes[b][1:-1]                      # wall line to wall line
            xh = np.empty((len(across), len(along), 2))
            xh[..., a], xh[..., b] = along[None, :], across[:, None]
            x = np.maximum.accumulate(amap.forward(xh)[..., a], axis=1)
            m = monitor(xh)
            lines = np.moveaxis(out, a, 0)[1:-1, 1:-1, a].T   # (line, node along a)
            targets = np.stack([equidistribute(mu, xl, ml, self.smoothing, self.max_ratio)
                                for mu, xl, ml in zip(lines, x, m)])
            np.moveaxis(out, a, 0)[1:-1, 1:-1, a] = _smooth(targets, self.smoothing).T
        return amap.reflect(out)

    def equidistributed(self, amap: AdaptiveMap, monitor_at: Callable,
                        iterations: int = 40) -> AdaptiveMap:
        """A fresh map: de Boor steps from the identity, M re-evaluated by ``monitor_at``.

        ``monitor_at`` returns the monitor at physical points: increasing points x
        (n,) in 1D, points (..., 2) in 2D (line by line, :meth:`line_target`).
        """
        fresh = AdaptiveMap(amap.bounds, amap.cells)
        if amap.dim == 2:
            for _ in range(iterations):
                fresh = fresh.with_coefficients(self.line_target(
                    fresh, lambda xh, current=fresh: monitor_at(current.forward(xh))))
            return fresh
        lo, hi = amap.bounds[0]
        x = np.linspace(lo, hi, 64 * amap.cells[0] + 1)
        for _ in range(iterations):
            fresh = fresh.with_coefficients(self.target(fresh, x, monitor_at(x)))
        return fresh

    def line_node_velocity(self, amap: AdaptiveMap, monitor: Callable, flow=None):
        """2D: V = beta u(mu) + (mu* - mu) / tau, mu* from :meth:`line_target`.

        ``monitor(xh)`` as in :meth:`line_target`; ``flow`` the flow velocity at the
        map nodes (coefficient shape), needed when ``flow_fraction`` > 0.
        """
        velocity = (self.line_target(amap, monitor) - amap.coefficients) / self.relaxation_time
        if self.flow_fraction > 0:
            velocity = velocity + self.flow_fraction * np.asarray(flow, dtype=float)
        return amap.reflect(velocity, homogeneous=True)

    def node_velocity(self, amap: AdaptiveMap, x, u, monitor):
        """V = beta u(mu) + (mu* - mu) / tau at the map nodes (walls and ghosts reflected).

        ``x``, ``u``, ``monitor``: increasing physical points covering the domain and
        the solution and monitor there.
        """
        flow = self.flow_fraction * np.interp(amap.coefficients[:, 0], x, u)[:, None]
        relax = (self.target(amap, x, monitor) - amap.coefficients) / self.relaxation_time
        return amap.reflect(flow + relax, homogeneous=True)


def _aspect_ratio(jacobian, det):
    """s_1 / s_2, the ratio of the singular values of 2x2 matrices of determinant det."""
    frobenius = (jacobian**2).sum(axis=(-2, -1))
    largest = 0.5 * (frobenius + np.sqrt(np.maximum(frobenius**2 - 4 * det**2, 0.0)))
    return largest / np.abs(det)


@dataclass(frozen=True)
class MapGuard:
    """Bounds on a map sampled at the particle lattice.

    With s = (det DF)^(1/d) the local scale of the map (F' in 1D), the Jacobian must
    be positive, the stretch max s / min s at most ``max_stretch`` and the grading
    |s_i+1 - s_i| / min(s_i, s_i+1) between neighbouring particles along each axis at
    most ``max_grading``. In 2D the aspect ratio of the particles, the ratio of the
    singular values of DF, must stay at most ``max_aspect``: a shear (a map wound up by
    a differential rotation) keeps det DF but not the aspect.
    """

    max_stretch: float = 50.0
    max_grading: float = 0.35
    max_aspect: float = 30.0

    def __post_init__(self):
        if not (math.isfinite(self.max_stretch) and self.max_stretch > 1):
            raise SceneError(f"guard max_stretch must be > 1, not {self.max_stretch!r}.")
        if not (math.isfinite(self.max_grading) and self.max_grading > 0):
            raise SceneError(f"guard max_grading must be > 0, not {self.max_grading!r}.")
        if not (math.isfinite(self.max_aspect) and self.max_aspect >= 1):
            raise SceneError(f"guard max_aspect must be >= 1, not {self.max_aspect!r}.")

    def violation(self, amap: AdaptiveMap, xh) -> Optional[str]:
        """None if the map is within bounds at the reference lattice xh, else why not.

        ``xh``: reference points (n,) in 1D, a lattice (n0, n1, 2) in 2D.
        """
        xh = np.asarray(xh, dtype=float)
        points = xh[:, None] if amap.dim == 1 else xh
        jacobian = amap.jacobian(points)
        det = np.linalg.det(jacobian)
        if not np.all(np.isfinite(det) & (det > 0)):
            k = np.unravel_index(np.argmin(np.where(np.isfinite(det), det, -np.inf)),
                                 det.shape)
            return (f"the map Jacobian is {det[k]:.3g} (not positive) at x_hat = "
                    f"{np.array2string(points[k], precision=4)}")
        scale = det ** (1.0 / amap.dim)
        stretch = scale.max() / scale.min()
        if stretch > self.max_stretch:
            return (f"the map stretch (largest over smallest local scale) = {stretch:.3g} "
                    f"exceeds {self.max_stretch:g}")
        if amap.dim == 2:
            aspect = _aspect_ratio(jacobian, det)
            if aspect.max() > self.max_aspect:
                k = np.unravel_index(np.argmax(aspect), aspect.shape)
                return (f"the particle aspect ratio {aspect[k]:.3g} at x_hat = "
                        f"{np.array2string(points[k], precision=4)} exceeds "
                        f"{self.max_aspect:g}")
        for axis in range(amap.dim):
            grading = (np.abs(np.diff(scale, axis=axis))
                       / np.minimum(np.delete(scale, 0, axis), np.delete(scale, -1, axis)))
            if grading.max() > self.max_grading:
                k = np.unravel_index(np.argmax(grading), grading.shape)
                return (f"the map grading {grading[k]:.3g} at x_hat = "
                        f"{np.array2string(points[k], precision=4)} exceeds "
                        f"{self.max_grading:g}")
        return None
