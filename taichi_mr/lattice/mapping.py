"""Global mappings x = F(x_hat) from a reference box to physical space (seed Sec. 4).

A mapped level holds particles on a uniform lattice in reference coordinates x_hat
and places them at x = F(x_hat) in physical space (Cottet, Koumoutsakos & Ould
Salihi 2000), so uniform particles in x_hat are variable-size particles in x. With

    DF_ik = d x_i / d x_hat_k,   A = DF^-1 (a_ij = d G_i / d x_j),   J = det A,

the seed's J is the Jacobian determinant of the inverse map G, so J = 1 / det DF and
the physical volume of a particle of reference volume v_hat is v = v_hat / J (seed:
v_p J(x_p) = v_hat_p). The Laplacian in x is J div_hat(B grad_hat omega) with
B = J^-1 A A^T (Eq. 30); for a 2x2 DF that is B = adj(DF) adj(DF)^T / det DF.

A map declares its reference box, which reference axes are periodic (the angle of a
polar map), F, DF and, where known in closed form, the inverse G; other maps invert
by Newton's method. Every map checks on construction that det DF is finite and
positive on its whole reference box, and refuses (SceneError) otherwise.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..errors import SceneError

_CHECK_SAMPLES = 129     # per axis, for the Jacobian check on the reference box


class Mapping:
    """Base class: a smooth orientation-preserving map F from a reference box to x."""

    name = "mapping"

    def __init__(self, reference_box, periodic=(None, None)):
        box = np.asarray(reference_box, dtype=float)
        if box.shape != (2, 2) or not np.all(np.isfinite(box)) or np.any(box[:, 1] <= box[:, 0]):
            raise SceneError(
                f"a reference box is ((lo_x, hi_x), (lo_y, hi_y)) with lo < hi, not "
                f"{reference_box!r}.")
        self.reference_box = box
        self.periodic = tuple(periodic)
        self._check_jacobian()

    # -- what a map defines -----------------------------------------------------
    def forward(self, xh):
        """Physical points F(x_hat) for reference points (..., 2)."""
        raise NotImplementedError

    def jacobian(self, xh):
        """DF (..., 2, 2), DF[..., i, k] = d x_i / d x_hat_k."""
        raise NotImplementedError

    def inverse(self, x, iterations: int = 50):
        """Reference points G(x) for physical points (..., 2) (Newton from the box centre)."""
        x = np.asarray(x, dtype=float)
        xh = np.broadcast_to(self.reference_box.mean(axis=1), x.shape).copy()
        for _ in range(iterations):
            residual = self.forward(xh) - x
            step = np.linalg.solve(self.jacobian(xh), residual[..., None])[..., 0]
            xh -= step
            if np.all(np.abs(step) <= 1e-15 * (1 + np.abs(xh))):
                return xh
        raise SceneError(f"the {self.name} map could not be inverted by Newton's method "
                         f"in {iterations} iterations.")

    # -- derived quantities -------------------------------------------------------
    def determinant(self, xh):
        """The seed's J = det(dG/dx) = 1 / det DF at reference points."""
        d = self.jacobian(xh)
        return 1.0 / (d[..., 0, 0] * d[..., 1, 1] - d[..., 0, 1] * d[..., 1, 0])

    def diffusion_tensor(self, xh):
        """B = J^-1 A A^T (seed Eq. 30) at reference points, shape (..., 2, 2)."""
        d = self.jacobian(xh)
        det = d[..., 0, 0] * d[..., 1, 1] - d[..., 0, 1] * d[..., 1, 0]
        adj = np.empty_like(d)
        adj[..., 0, 0] = d[..., 1, 1]
        adj[..., 1, 1] = d[..., 0, 0]
        adj[..., 0, 1] = -d[..., 0, 1]
        adj[..., 1, 0] = -d[..., 1, 0]
        return adj @ np.swapaxes(adj, -1, -2) / det[..., None, None]

    def _check_jacobian(self) -> None:
        axes = [np.linspace(lo, hi, _CHECK_SAMPLES) for lo, hi in self.reference_box]
        xh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        d = self.jacobian(xh)
        det = d[..., 0, 0] * d[..., 1, 1] - d[..., 0, 1] * d[..., 1, 0]
        bad = ~(np.isfinite(det) & (det > 0))
        if bad.any():
            at = xh[bad][0]
            raise SceneError(
                f"the {self.name} map has a Jacobian determinant {det[bad][0]:.3g} (not "
                f"positive) at reference point ({at[0]:.4g}, {at[1]:.4g}), so it is not an "
                "orientation-preserving invertible map of its reference box.")


class Identity(Mapping):
    """x = x_hat on a box: the uniform Cartesian level."""

    name = "identity"

    def forward(self, xh):
        return np.array(xh, dtype=float)

    def jacobian(self, xh):
        xh = np.asarray(xh, dtype=float)
        return np.broadcast_to(np.eye(2), xh.shape[:-1] + (2, 2)).copy()

    def inverse(self, x, iterations: int = 50):
        return np.array(x, dtype=float)


class Affine(Mapping):
    """x = M x_hat + offset: a uniform anisotropic (sheared, stretched) lattice."""

    name = "affine"

    def __init__(self, matrix, offset, reference_box):
        self.matrix = np.asarray(matrix, dtype=float).reshape(2, 2)
        self.offset = np.asarray(offset, dtype=float).reshape(2)
        super().__init__(reference_box)

    def forward(self, xh):
        return np.asarray(xh, dtype=float) @ self.matrix.T + self.offset

    def jacobian(self, xh):
        xh = np.asarray(xh, dtype=float)
        return np.broadcast_to(self.matrix, xh.shape[:-1] + (2, 2)).copy()

    def inverse(self, x, iterations: int = 50):
        return (np.asarray(x, dtype=float) - self.offset) @ np.linalg.inv(self.matrix).T


class SinhClustering:
    """A 1D map of [lo, hi] onto itself that clusters points about ``center``.

    x = center + alpha sinh(beta (xi - xi_c)), beta = 2 strength / (hi - lo), with
    alpha and xi_c fixed by x(lo) = lo and x(hi) = hi. The spacing dx/dxi =
    alpha beta cosh(beta (xi - xi_c)) is smallest at x = center; strength 0 is the
    identity. The inverse is xi = xi_c + asinh((x - center) / alpha) / beta.
    """

    def __init__(self, center: float, strength: float):
        self.center = float(center)
        self.strength = float(strength)
        if not (math.isfinite(self.strength) and self.strength >= 0):
            raise SceneError(f"a sinh clustering strength must be >= 0, not {strength!r}.")

    def fit(self, lo: float, hi: float):
        """(alpha, beta, xi_c) for the interval [lo, hi] (SceneError if center is outside)."""
        c = self.center
        if not lo < c < hi:
            raise SceneError(f"a clustering centre {c:g} must lie inside ({lo:g}, {hi:g}).")
        if self.strength == 0:
            return None
        beta = 2 * self.strength / (hi - lo)

        def mismatch(xi_c):   # x(lo) = lo, given x(hi) = hi
            return ((hi - c) * math.sinh(beta * (lo - xi_c))
                    - (lo - c) * math.sinh(beta * (hi - xi_c)))

        xi_c = brentq(mismatch, lo, hi, xtol=1e-15 * (hi - lo), rtol=1e-15)
        alpha = (hi - c) / math.sinh(beta * (hi - xi_c))
        return alpha, beta, xi_c


class StretchedCartesian(Mapping):
    """x = (f_x(x_hat), f_y(y_hat)): per-axis sinh clustering of a box onto itself."""

    name = "stretched"

    def __init__(self, reference_box, x: SinhClustering | None = None,
                 y: SinhClustering | None = None):
        box = np.asarray(reference_box, dtype=float)
        if box.shape != (2, 2):
            raise SceneError(f"a reference box is ((lo_x, hi_x), (lo_y, hi_y)), not "
                             f"{reference_box!r}.")
        self.clusterings = (x, y)
        self._fits = [c.fit(*box[k]) if c is not None else None
                      for k, c in enumerate(self.clusterings)]
        super().__init__(box)

    def _axis(self, k, xi, derivative: bool):
        fit = self._fits[k]
        if fit is None:
            return np.ones_like(xi) if derivative else xi
        alpha, beta, xi_c = fit
        c = self.clusterings[k].center
        if derivative:
            return alpha * beta * np.cosh(beta * (xi - xi_c))
        return c + alpha * np.sinh(beta * (xi - xi_c))

    def forward(self, xh):
        xh = np.asarray(xh, dtype=float)
        return np.stack([self._axis(k, xh[..., k], False) for k in range(2)], axis=-1)

    def jacobian(self, xh):
        xh = np.asarray(xh, dtype=float)
        d = np.zeros(xh.shape[:-1] + (2, 2))
        d[..., 0, 0] = self._axis(0, xh[..., 0], True)
        d[..., 1, 1] = self._axis(1, xh[..., 1], True)
        return d

    def inverse(self, x, iterations: int = 50):
        x = np.array(x, dtype=float)
        for k, fit in enumerate(self._fits):
            if fit is not None:
                alpha, beta, xi_c = fit
                c = self.clusterings[k].center
                x[..., k] = xi_c + np.arcsinh((x[..., k] - c) / alpha) / beta
        return x


class Polar(Mapping):
    """x = center + R(rho) (cos theta, sin theta) on an annulus inner <= r <= outer.

    Reference coordinates (rho, theta), theta periodic with period 2 pi; R(rho) = rho
    (polar) or R(rho) = exp(rho) (log-polar, conformal: B is the identity). The origin
    is a singular point of the map (det DF = R R' vanishes there), so the annulus must
    exclude it: inner > 0.
    """

    def __init__(self, center, inner: float, outer: float, logarithmic: bool = False):
        if not (math.isfinite(inner) and inner > 0):
            raise SceneError(
                f"a polar map needs an inner radius > 0 (got {inner!r}): the origin of the "
                "map is singular and this solver has no special treatment for it.")
        if not outer > inner:
            raise SceneError(f"a polar map needs outer > inner, not {outer!r} <= {inner!r}.")
        self.center = np.asarray(center, dtype=float).reshape(2)
        self.logarithmic = bool(logarithmic)
        self.name = "log-polar" if logarithmic else "polar"
        radial = (math.log(inner), math.log(outer)) if logarithmic else (inner, outer)
        super().__init__((radial, (0.0, 2 * math.pi)), periodic=(None, 2 * math.pi))

    def radius(self, rho):
        """(R(rho), dR/drho)."""
        return (np.exp(rho), np.exp(rho)) if self.logarithmic else (rho, np.ones_like(rho))

    def forward(self, xh):
        xh = np.asarray(xh, dtype=float)
        r, _ = self.radius(xh[..., 0])
        return self.center + np.stack([r * np.cos(xh[..., 1]), r * np.sin(xh[..., 1])], axis=-1)

    def jacobian(self, xh):
        xh = np.asarray(xh, dtype=float)
        r, dr = self.radius(xh[..., 0])
        c, s = np.cos(xh[..., 1]), np.sin(xh[..., 1])
        d = np.empty(xh.shape[:-1] + (2, 2))
        d[..., 0, 0] = dr * c
        d[..., 0, 1] = -r * s
        d[..., 1, 0] = dr * s
        d[..., 1, 1] = r * c
        return d

    def inverse(self, x, iterations: int = 50):
        d = np.asarray(x, dtype=float) - self.center
        r = np.hypot(d[..., 0], d[..., 1])
        rho = np.log(r) if self.logarithmic else r
        return np.stack([rho, np.mod(np.arctan2(d[..., 1], d[..., 0]), 2 * math.pi)], axis=-1)


class CustomMapping(Mapping):
    """A map given by the user as functions F(x_hat) and DF(x_hat), optionally G(x)."""

    name = "custom"

    def __init__(self, forward, jacobian, reference_box, inverse=None, periodic=(None, None)):
        self._forward, self._jacobian, self._inverse = forward, jacobian, inverse
        super().__init__(reference_box, periodic)

    def forward(self, xh):
        return np.asarray(self._forward(np.asarray(xh, dtype=float)), dtype=float)

    def jacobian(self, xh):
        return np.asarray(self._jacobian(np.asarray(xh, dtype=float)), dtype=float)

    def inverse(self, x, iterations: int = 50):
        if self._inverse is None:
            return super().inverse(x, iterations)
        return np.asarray(self._inverse(np.asarray(x, dtype=float)), dtype=float)


class MappedLattice:
    """A uniform lattice of spacing h in a map's reference box: the nodes of a mapped level.

    On a bounded axis the n = (hi - lo) / h nodes sit at cell centres lo + (i + 1/2) h;
    on a periodic axis at lo + i h. ``midpoints(k)`` are the half-lattice points
    lo + (k / 2 + s) h (s = 1/2 bounded, 0 periodic) on which the midpoint of any two
    nodes i, i' lies, at k = i + i' (mod 2 n when periodic).
    """

    def __init__(self, mapping: Mapping, h: float):
        if not (math.isfinite(h) and h > 0):
            raise SceneError(f"the reference spacing must be > 0, not {h!r}.")
        self.mapping = mapping
        self.h = float(h)
        shape, shift = [], []
        for (lo, hi), period in zip(mapping.reference_box, mapping.periodic):
            n = (hi - lo) / h
            if abs(n - round(n)) > 1e-9 * n or round(n) < 4:
                raise SceneError(
                    f"the reference spacing {h:g} must divide the reference box side "
                    f"{hi - lo:g} into at least 4 cells ({n:.6g} here).")
            shape.append(int(round(n)))
            shift.append(0.0 if period is not None else 0.5)
        self.shape = tuple(shape)
        self.shift = tuple(shift)
        self.origin = tuple(float(lo) for lo, _ in mapping.reference_box)
        self.reference_volume = self.h ** 2

    @property
    def periodic(self):
        """Per axis, True where the reference axis is periodic."""
        return tuple(p is not None for p in self.mapping.periodic)

    def axis(self, k: int, half: bool = False):
        """Reference coordinates of the nodes (or the half-lattice points) along axis k."""
        n = self.shape[k]
        if half:
            count = 2 * n if self.periodic[k] else 2 * n - 1
            return self.origin[k] + (np.arange(count) / 2 + self.shift[k]) * self.h
        return self.origin[k] + (np.arange(n) + self.shift[k]) * self.h

    def reference_nodes(self, half: bool = False):
        """Reference coordinates (n0, n1, 2) of the nodes (or the half-lattice points)."""
        return np.stack(np.meshgrid(self.axis(0, half), self.axis(1, half), indexing="ij"),
                        axis=-1)

    def physical_nodes(self):
        """Physical positions F(x_hat) (n0, n1, 2) of the nodes."""
        return self.mapping.forward(self.reference_nodes())

    def determinant(self):
        """J = 1 / det DF (n0, n1) at the nodes."""
        return self.mapping.determinant(self.reference_nodes())

    def volumes(self):
        """Physical particle volumes v = v_hat / J (n0, n1)."""
        return self.reference_volume / self.determinant()

    def index_coordinates(self, xh):
        """Reference points in node units: (x_hat - origin) / h - shift, shape (..., 2)."""
        xh = np.asarray(xh, dtype=float)
        return (xh - np.asarray(self.origin)) / self.h - np.asarray(self.shift)
