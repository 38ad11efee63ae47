"""The bodies' term of a level's step: penalization, forces and their diagnostics.

A model with bodies calls, once per step:

- :meth:`BodyForcing.rate` on the step's first velocity (the step bound the walls
  ask for);
- :meth:`BodyForcing.apply` on that velocity, before the push (the velocity is
  penalized in place and the curl of the change joins the vorticity);
- :meth:`BodyForcing.record_impulse` with the vorticity's totals once the step is done
  (the second estimate of the force and torque).

The penalization at the start of a step covers the interval since the previous one
(the time over which the fluid carried the momentum that it removes), so a step
shortened to land on an output time does not penalize the band's outer nodes less.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import CapacityError, SceneError
from ..stepping.stream import FreeStream
from .forces import ImpulseForce, angular_impulse, force_coefficients
from .geometry import Circle, build_bodies, mollified_characteristic
from .penalization import WINDOW_PAD, Penalization
from .statistics import shedding_statistics
from .wake import drag_change, recirculation_length


class BodyForcing:
    """The bodies of a scene (its ``[[body]]`` entries and ``[bodies]`` table) on
    ``level``, where they are at the ``clock``'s time."""

    def __init__(self, scene, level, clock):
        self.bodies = build_bodies(scene.bodies)
        self.clock = clock
        self.penalization = Penalization(
            self.bodies, scene.get("bodies.penalization"),
            scene.get("bodies.mollification") * level.h, level,
            scene.get("bodies.penalization_iterations"))
        try:
            self.penalization.place(clock.time)
        except CapacityError as err:      # at the start: the scene's lattice is too small
            raise SceneError(str(err)) from None
        self.viscosity = scene.get("flow.viscosity")
        self.stream = FreeStream.of(scene)
        self.reference = (scene.get("bodies.reference_length"),
                          scene.get("bodies.reference_speed"))
        self.forces = np.full((len(self.bodies), 3), math.nan)     # Fx, Fy, M per body
        self.impulse_force = np.full(3, math.nan)
        self._inertia = np.zeros((len(self.bodies), 3))
        self._impulse = ImpulseForce()
        self._previous_dt = None        # the last step's length
        self._interval = math.nan       # the interval the last penalization covered

    def window(self, block: int):
        """(i0, j0, i1, j1): the penalization's nodes now, widened to whole blocks (every
        block the penalization can activate lies inside)."""
        self.penalization.place(self.clock.time)
        i0, j0, i1, j1 = self.penalization.window
        return (i0 // block * block, j0 // block * block,
                -(-i1 // block) * block, -(-j1 // block) * block)

    def near(self, band: float, ahead: float = 0.0):
        """The predicate ``near(x, y, reach)`` of the points within ``reach`` of the
        region a nested hierarchy keeps on its finest level: the bodies' penalization
        window (their band and the curl's stencils) where they are now, ``band`` beyond
        it, and twice the way the fastest wall can travel in the time ``ahead`` (until
        the region is moved again)."""
        p = self.penalization
        speed = max(b.largest_speed() for b in self.bodies)
        pad = p.half_width + WINDOW_PAD * p.h + band + 2 * ahead * speed
        bodies = [b.at(self.clock.time) for b in self.bodies]
        return lambda x, y, reach: np.min([b.signed_distance(x, y) for b in bodies],
                                          axis=0) < pad + reach

    def characteristic(self, points) -> np.ndarray:
        """chi of the bodies where they are now at ``points`` (n, 2): their mollified
        characteristic functions summed, at most 1 (evaluated only within the bodies'
        bounds and band)."""
        points = np.asarray(points, dtype=float)
        chi = np.zeros(len(points))
        eps = self.penalization.half_width
        for body in (b.at(self.clock.time) for b in self.bodies):
            x0, y0, x1, y1 = body.bounds(eps)
            near = ((points[:, 0] >= x0) & (points[:, 0] <= x1)
                    & (points[:, 1] >= y0) & (points[:, 1] <= y1))
            chi[near] += mollified_characteristic(
                body.signed_distance(points[near, 0], points[near, 1]), eps)
        return np.minimum(chi, 1.0)

    @property
    def penalization_interval(self) -> float:
        """The interval the last penalization covered (NaN before the first step)."""
        return self._interval

    def rate(self, u, v, box) -> float:
        """The gradient bound of the penalized velocity on the bodies' window."""
        return self.penalization.rate(u, v, box)

    def apply(self, level, u, v, box, dt: float, rows=None) -> None:
        """Penalize the step's first velocity (u, v) on ``box`` (in place) and add the
        curl of the change to ``level`` (on its ``rows`` only, where ranks hold slabs
        of it); ``dt`` is the coming step's length."""
        interval = dt if self._previous_dt is None else self._previous_dt
        self._previous_dt = dt
        if not interval > 0:
            return
        self._interval = interval
        self._inertia = self._body_inertia(self.clock.time, interval)
        self.forces = self.penalization.apply(level, u, v, box, interval, rows) \
            + self._inertia

    def _body_inertia(self, time: float, interval: float) -> np.ndarray:
        """Per body (Fx, Fy, M): the rate of change of the momentum and the angular
        momentum of the fluid it displaces (unit density), A dV/dt and J dOmega/dt
        over the ``interval`` before ``time``, with A and J the area and the polar
        moment of its share of chi. The penalization takes the momentum of all the
        fluid, the displaced included, so the force of the fluid outside on a body is
        the penalization's plus this (and likewise -dI/dt plus this)."""
        if not self.penalization.moving:
            return np.zeros((len(self.bodies), 3))
        self.penalization.place(time)
        change = np.array([b.motion.rigid_velocity(time) - b.motion.rigid_velocity(time - interval)
                           for b in self.bodies]) / interval
        area, polar = self.penalization.inertia.T
        return change * np.stack([area, area, polar], axis=1)

    def record_impulse(self, totals: dict) -> None:
        """Take the totals of all the vorticity (released included: ``circulation``,
        ``linear_impulse_x``, ``linear_impulse_y``, ``angular_impulse``) after the step:
        the change of the linear impulse and of the angular impulse about the body's
        centre at t = 0 (the pivot p) since the last step, over the interval the
        penalization covered, is the impulse estimate of the force and torque, with the
        displaced fluid's inertia of :meth:`_body_inertia`. The torque about the body's
        centre c now is that about p less (c - p) x F, F = -dI/dt (for a body whose
        centre moves: the torque about a fixed point, -dL/dt, holds for bodies in any
        motion once the displaced fluid's angular momentum is booked, and its change,
        A (c - p) x dV/dt, cancels against the moment of the displaced fluid's
        force). -dL/dt is taken less what changes L with no torque on anything over
        the step: the free stream U carrying the vorticity, dL/dt = -U . int (x - p)
        omega (the middle of the step's), and the viscous spreading of the circulation
        Gamma, d(int |x - p|^2 omega)/dt = 4 nu Gamma (the Laplacian of |x - p|^2 is
        4; that of x and y vanishes, so the force has no such term)."""
        pivot = self.bodies[0].center
        impulse = (totals["linear_impulse_x"], totals["linear_impulse_y"],
                   angular_impulse(totals, pivot))
        previous = self._impulse.previous
        force = self._impulse.update(impulse, self._interval)
        lever = np.subtract(self.bodies[0].at(self.clock.time).center, pivot)
        force[2] -= lever[0] * force[1] - lever[1] * force[0]
        self.impulse_force = force + self._inertia[0]
        gamma = totals["circulation"]
        spread = 2 * self.viscosity * gamma
        if self.stream is not None and previous is not None:
            # int (x - p) omega = (-I_y - p_x Gamma, I_x - p_y Gamma), over the step
            px, py = pivot
            dipole = 0.5 * np.array([-impulse[1] - previous[1] - 2 * px * gamma,
                                     impulse[0] + previous[0] - 2 * py * gamma])
            stream = self.stream.at(self.clock.time + self._previous_dt / 2)
            spread += float(np.asarray(stream) @ dipole)
        self.impulse_force[2] -= spread * self._previous_dt / self._interval

    def diagnostics(self) -> dict:
        """Drag, lift and torque coefficients, by the penalization (per body, suffixed by
        its name when there are several) and, for one body, by the impulses."""
        out = {}
        names = ("drag_coefficient", "lift_coefficient", "torque_coefficient")
        for body, force in zip(self.bodies, self.forces):
            for name, value in zip(names, force_coefficients(force, *self.reference)):
                out[f"{name}{self._suffix(body)}"] = value
        if len(self.bodies) == 1:
            for name, value in zip(names, force_coefficients(self.impulse_force,
                                                             *self.reference)):
                out[f"{name}_impulse"] = value
        return out

    def _suffix(self, body) -> str:
        """The suffix of a body's diagnostics columns: its name when there are several."""
        return f"_{body.name}" if len(self.bodies) > 1 else ""

    def shedding(self, history: dict) -> dict:
        """Per body name, :func:`~taichi_mr.bodies.statistics.shedding_statistics` of its
        penalization force coefficients in ``history`` (the diagnostics' columns by
        name), None while its shedding is not periodic."""
        return {body.name: shedding_statistics(
                    history["time"], history[f"drag_coefficient{self._suffix(body)}"],
                    history[f"lift_coefficient{self._suffix(body)}"], *self.reference)
                for body in self.bodies}

    def wake(self, history: dict, velocity_at, stream, tolerance: float = 1e-3) -> dict:
        """Per body name at rest in a ``stream``: its drag's relative change over the
        last unit of time of ``history`` and, once that is below ``tolerance``, the
        steady drag and the recirculation length of the field ``velocity_at``
        (:mod:`~taichi_mr.bodies.wake`; None for a moving body, one not a circle, or
        with no stream)."""
        out = {}
        for body in self.bodies:
            if (not isinstance(body, Circle) or not body.motion.at_rest or stream is None
                    or not any(stream)):
                out[body.name] = None       # the recirculation length is a circle's
                continue
            drag = history[f"drag_coefficient{self._suffix(body)}"]
            change = drag_change(history["time"], drag)
            steady = change < tolerance
            out[body.name] = {
                "drag_change_per_unit_time": change, "steady": bool(steady),
                "steady_drag_coefficient": float(drag[-1]) if steady else None,
                "recirculation_length": recirculation_length(
                    velocity_at, body.center, body.radius, stream, self.penalization.h,
                    self.reference[0]) if steady else None}
        return out

    def state(self) -> dict:
        """The force history a restart needs to continue bit for bit."""
        previous = self._impulse.previous
        return {"forces": self.forces.copy(), "impulse_force": self.impulse_force.copy(),
                "impulse": np.full(3, math.nan) if previous is None else previous.copy(),
                "previous_dt": math.nan if self._previous_dt is None else self._previous_dt,
                "interval": self._interval}

    def restore(self, state: dict) -> None:
        """Take a :meth:`state`."""
        forces = np.asarray(state["forces"], dtype=float).reshape(len(self.bodies), -1)
        self.forces = with_torque(forces)
        self.impulse_force = with_torque(np.asarray(state["impulse_force"], dtype=float))
        impulse = with_torque(np.asarray(state["impulse"], dtype=float))
        self._impulse = ImpulseForce(None if np.isnan(impulse[:2]).any() else impulse)
        previous = float(state["previous_dt"])
        self._previous_dt = None if math.isnan(previous) else previous
        self._interval = float(state["interval"])


def with_torque(values: np.ndarray) -> np.ndarray:
    """Force rows (Fx, Fy, M) from a checkpoint of any version: those written before
    the torque (Fx, Fy) get a NaN torque."""
    if values.shape[-1] == 3:
        return values
    return np.concatenate([values, np.full(values.shape[:-1] + (1,), math.nan)], axis=-1)
