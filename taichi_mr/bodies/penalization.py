"""Brinkman penalization of the bodies on a lattice level (Angot, Bruneau & Fabrie 1999;
in vortex methods Coquerelle & Cottet 2008, Gazzola et al. 2011).

The no-slip and no-through conditions are imposed as the forcing lambda chi (u_s - u)
of the velocity, with chi the bodies' mollified characteristic function
(:mod:`.geometry`) and u_s the bodies' velocity. One step of it is implicit in time,

    u_lambda = (u + lambda dt chi u_s) / (1 + lambda dt chi),

stable for any lambda dt; the vorticity takes its curl, omega += curl(u_lambda - u),
by fourth-order central differences. Everything happens on the window of nodes that
holds the bodies, their mollified band and the stencils' reach, in NumPy: it is a
small part of the lattice (about 2 10^4 nodes for a cylinder at D / h = 128).

The force on each body is the momentum the step takes out of the fluid,
F = sum (u - u_lambda) h^2 / dt, over the nodes where its chi is the larger share, and
the torque about its centre the moment of those node forces, M = sum (x - x_c) x F.
"""

from __future__ import annotations

import numpy as np

from ..errors import CapacityError
from ..lattice import support
from ..operators.advection import velocity_bounds
from ..velocity.freespace import FreeSpaceSolver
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
    ``factor`` (lambda), mollification half-width ``half_width`` (physical units) and
    ``iterations`` penalizations a step (:meth:`apply`).
    :meth:`place` puts the bodies where they are at a time, with their wall velocity
    then (once for bodies at rest), and their ``inertia``: per body the area and the
    polar moment about its centre of its share of chi, (n_bodies, 2)."""

    def __init__(self, bodies, factor: float, half_width: float, level, iterations: int = 1):
        self.bodies = list(bodies)
        self.factor = factor
        self.iterations = iterations
        self._solver = None         # the window's free-space solver, for iterations > 1
        self.half_width = half_width
        self.level = level
        self.h = level.h
        self.moving = any(not b.motion.at_rest for b in self.bodies)
        # a motion that changes in time bounds the step by its whole course from the
        # start (at t = 0 a ramp or a sine is at rest)
        self.motion_rate = max([b.largest_rate(half_width) for b in self.bodies
                                if b.motion.profile != "impulsive"], default=0.0)
        self.window = None
        self._placed_at = None
        self.force_density = None   # (window, f_x, f_y) of the last apply

    def place(self, time: float) -> None:
        """The window, chi and the body velocity u_s on it for the bodies at ``time``
        (CapacityError when a body and its band leave the lattice's index range)."""
        if self.window is not None and (not self.moving or time == self._placed_at):
            return
        self._placed_at = time
        level = self.level
        bodies = [b.at(time) for b in self.bodies]
        pad = self.half_width + WINDOW_PAD * level.h
        corners = np.array([b.bounds(pad) for b in bodies])
        low = np.floor(level.to_index_units(corners[:, :2]).min(axis=0)).astype(int)
        high = np.ceil(level.to_index_units(corners[:, 2:]).max(axis=0)).astype(int) + 1
        if low.min() < 0 or high[0] > level.shape[0] or high[1] > level.shape[1]:
            raise CapacityError(
                f"a body does not fit the lattice's index range at t = {time:.6g} "
                f"(domain.capacity = {level.shape[0]} nodes per axis, h = {level.h:g}); "
                "raise domain.capacity or move the body towards domain.origin.")
        self.window = (int(low[0]), int(low[1]), int(high[0]), int(high[1]))
        x, y = level.node_positions(np.arange(low[0], high[0])[:, None],
                                    np.arange(low[1], high[1])[None, :])
        chi_of = np.array([mollified_characteristic(b.signed_distance(x, y), self.half_width)
                           for b in bodies])
        self.chi = np.minimum(chi_of.sum(axis=0), 1.0)
        owner = np.argmax(chi_of, axis=0)
        self._owned = [(owner == n) & (self.chi > 0) for n in range(len(bodies))]
        self._levers = [(x - b.center[0], y - b.center[1]) for b in bodies]
        walls = [body.wall_velocity(x, y, time) for body in self.bodies]
        self._body_velocity = [sum(np.where(owned, wall[axis], 0.0)
                                   for owned, wall in zip(self._owned, walls))
                               for axis in (0, 1)]
        h2 = self.h**2
        self.inertia = np.array([[(self.chi * owned).sum() * h2,
                                  (self.chi * owned * (rx * rx + ry * ry)).sum() * h2]
                                 for owned, (rx, ry) in zip(self._owned, self._levers)])

    def _induced(self, vorticity: np.ndarray) -> list:
        """The velocity (u, v) that ``vorticity`` on the window induces on it (free
        space)."""
        nx, ny = vorticity.shape
        if self._solver is None:
            self._solver = FreeSpaceSolver(self.h)
        work = self._solver.workspace(nx, ny)
        work[:] = vorticity
        return [np.ascontiguousarray(c[:nx, :ny]) for c in self._solver.velocity(work, nx, ny)]

    @property
    def body_velocity(self) -> list:
        """The bodies' velocity u_s on the window, one array per component."""
        return self._body_velocity

    def _add_curl(self, level, curl: np.ndarray, rows) -> None:
        """Add the window's ``curl`` to the level's vorticity (on ``rows`` only)."""
        i0, j0 = self.window[:2]
        first, end = (i0, i0 + len(curl)) if rows is None else (
            max(rows[0], i0), min(rows[1], i0 + len(curl)))
        if end > first:
            support.add_dense(level, np.ascontiguousarray(curl[first - i0:end - i0]),
                              first, j0)

    def _window_slices(self, box):
        i0, j0, i1, j1 = self.window
        return (slice(i0 - box[0], i1 - box[0]), slice(j0 - box[1], j1 - box[1]))

    def rate(self, u, v, box) -> float:
        """||grad u||_inf on the window once the velocity in the bodies is replaced by
        theirs (u (1 - chi) + chi u_s, the limit lambda dt -> inf): the gradient the
        penalization makes, which bounds the step like the flow's own; at least the
        ``motion_rate`` of bodies whose motion changes in time."""
        a = self._window_slices(box)
        hard = [np.ascontiguousarray(w[a] * (1 - self.chi) + self.chi * us)
                for w, us in zip((u, v), self._body_velocity)]
        return max(velocity_bounds(*hard, *self.chi.shape, self.h, False)[0],
                   self.motion_rate)

    def apply(self, level, u, v, box, dt: float, rows=None) -> np.ndarray:
        """Penalize the velocity (u, v) on the dense ``box`` (the total velocity, changed
        in place to u_lambda = (u + lambda dt chi u_s) / (1 + lambda dt chi)) over an
        interval ``dt``, add the curl of the change to the level's vorticity, keep the
        change over dt as ``force_density`` (the window and the forcing f on the fluid
        there), and return the force and torque on each body, (n_bodies, 3): Fx, Fy, M.

        With ``iterations`` > 1 (Hejlesen, Koumoutsakos, Leonard & Walther 2015) the
        velocity the new vorticity induces replaces the penalized one and is
        penalized again, so that the divergence-free velocity of the vorticity itself
        approaches the bodies' inside them: u_{k+1} = u_k + K curl(du_k), each K the
        free-space solve of the curl on the window (which holds it), the changes
        summed into the vorticity, the forcing and the force. ``rows`` (first, end):
        the level rows this process adds the curl to, where ranks hold slabs of the
        level (each computes the whole window)."""
        a = self._window_slices(box)
        weight = self.factor * dt * self.chi / (1.0 + self.factor * dt * self.chi)
        window = [np.array(w[a]) for w in (u, v)]
        du, dv = np.zeros_like(window[0]), np.zeros_like(window[1])
        for k in range(self.iterations):
            step = [weight * (us - w) for w, us in zip(window, self._body_velocity)]
            curl = (central_difference(step[1], 0, self.h)
                    - central_difference(step[0], 1, self.h))
            self._add_curl(level, curl, rows)
            du += step[0]
            dv += step[1]
            if k + 1 < self.iterations:
                window = [w + c for w, c in zip(window, self._induced(curl))]
        u[a] = window[0] + step[0]
        v[a] = window[1] + step[1]
        self.force_density = (self.window, du / dt, dv / dt)
        fx, fy = -du * (self.h**2 / dt), -dv * (self.h**2 / dt)
        return np.array([[fx[owned].sum(), fy[owned].sum(),
                          (rx * fy - ry * fx)[owned].sum()]
                         for owned, (rx, ry) in zip(self._owned, self._levers)])
