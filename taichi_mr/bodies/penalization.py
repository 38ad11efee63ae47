"""Brinkman penalization of the bodies on a lattice level (Angot, Bruneau & Fabrie 1999;
in vortex methods Coquerelle & Cottet 2008, Gazzola et al. 2011).

The no-slip and no-through conditions are imposed as the forcing lambda chi (u_s - u)
of the velocity, with chi the bodies' mollified characteristic function
(:mod:`.geometry`) and u_s = 0 for bodies at rest. One step of it is implicit in time,

    u_lambda = u / (1 + lambda dt chi),

stable for any lambda dt; the vorticity takes its curl, omega += curl(u_lambda - u),
by fourth-order central differences. Everything happens on the window of nodes that
holds the bodies, their mollified band and the stencils' reach, in NumPy: it is a
small part of the lattice (about 2 10^4 nodes for a cylinder at D / h = 128).

The force on each body is the momentum the step takes out of the fluid,
F = sum (u - u_lambda) h^2 / dt, over the nodes where its chi is the larger share.
"""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from ..lattice import support
from ..operators.advection import velocity_bounds
from .geometry import mollified_characteristic

#: Nodes beyond the mollified band in the window: the curl's stencil reach (2) and one.
WINDOW_PAD = 3


def central_difference(f: np.ndarray, axis: int, h: float) -> np.ndarray:
    """Fourth-order central difference of f along ``axis`` (zero beyond the array)."""
    p = np.pad(f, [(2, 2) if a == axis else (0, 0) for a in range(2)])
    n = f.shape[axis]

    def shifted(k):
        return np.take(p, np.arange(2 + k, 2 + k + n), axis=axis)

    return (8 * (shifted(1) - shifted(-1)) - (shifted(2) - shifted(-2))) / (12 * h)


class Penalization:
    """The penalization of ``bodies`` (:mod:`.geometry`) on ``level``, with factor
    ``factor`` (lambda) and mollification half-width ``half_width`` (physical units)."""

    def __init__(self, bodies, factor: float, half_width: float, level):
        self.bodies = list(bodies)
        self.factor = factor
        self.half_width = half_width
        self.h = level.h
        pad = half_width + WINDOW_PAD * level.h
        lows, highs = [], []
        for body in self.bodies:
            x0, y0, x1, y1 = body.bounds(pad)
            lows.append(level.to_index_units(np.array([[x0, y0]]))[0])
            highs.append(level.to_index_units(np.array([[x1, y1]]))[0])
        i0, j0 = np.floor(np.min(lows, axis=0)).astype(int)
        i1, j1 = np.ceil(np.max(highs, axis=0)).astype(int) + 1
        if min(i0, j0) < 0 or i1 > level.shape[0] or j1 > level.shape[1]:
            raise SceneError(
                "a body does not fit the lattice's index range (domain.capacity = "
                f"{level.shape[0]} nodes per axis, h = {level.h:g}); raise "
                "domain.capacity or move the body towards domain.origin.")
        self.window = (int(i0), int(j0), int(i1), int(j1))
        x, y = level.node_positions(np.arange(i0, i1)[:, None], np.arange(j0, j1)[None, :])
        self.chi_of = [mollified_characteristic(b.signed_distance(x, y), half_width)
                       for b in self.bodies]
        self.chi = np.minimum(np.sum(self.chi_of, axis=0), 1.0)
        owner = np.argmax(self.chi_of, axis=0)
        self._owned = [(owner == n) & (self.chi > 0) for n in range(len(self.bodies))]

    def _window_slices(self, box):
        i0, j0, i1, j1 = self.window
        return (slice(i0 - box[0], i1 - box[0]), slice(j0 - box[1], j1 - box[1]))

    def rate(self, u, v, box) -> float:
        """||grad u||_inf on the window once the velocity in the bodies is removed
        (u (1 - chi), the limit lambda dt -> inf): the gradient the penalization
        makes, which bounds the step like the flow's own."""
        a = self._window_slices(box)
        hard_u = np.ascontiguousarray(u[a] * (1 - self.chi))
        hard_v = np.ascontiguousarray(v[a] * (1 - self.chi))
        return velocity_bounds(hard_u, hard_v, *self.chi.shape, self.h, False)[0]

    def apply(self, level, u, v, box, dt: float) -> np.ndarray:
        """Penalize the velocity (u, v) on the dense ``box`` (the total velocity, changed
        in place to u_lambda) over an interval ``dt``, add the curl of the change to the
        level's vorticity, and return the force on each body, (n_bodies, 2)."""
        a = self._window_slices(box)
        damping = 1.0 / (1.0 + self.factor * dt * self.chi) - 1.0
        du = u[a] * damping
        dv = v[a] * damping
        u[a] += du
        v[a] += dv
        curl = central_difference(dv, 0, self.h) - central_difference(du, 1, self.h)
        support.add_dense(level, curl, self.window[0], self.window[1])
        area = self.h**2 / dt
        return np.array([[-du[owned].sum() * area, -dv[owned].sum() * area]
                         for owned in self._owned])
