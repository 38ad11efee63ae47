"""Body shapes (circles, ellipses, polygons, among them NACA 4-digit profiles), their
prescribed rigid motion and their mollified characteristic function.

A body is described by its signed distance d(x) (negative inside); the penalization
reads the mollified characteristic function chi(d) of half-width eps:

    chi = 1                                          d <= -eps
    chi = (1 - d / eps - sin(pi d / eps) / pi) / 2   |d| < eps
    chi = 0                                          d >= eps

which is C1 (its slope vanishes at d = +-eps) and takes 1/2 on the wall. For a
circle of radius R its integral is pi R^2 + 2 pi eps^2 (1/6 - 1/pi^2) exactly.

A body moves rigidly (:class:`Motion`): its centre's velocity V g(t) and its angular
velocity Omega g(t) about the centre share one profile g of time, so that a wall
point x moves at u_s = g (V + Omega e_z x (x - c)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

#: The profiles g(t) of a body's motion: an impulsive start (g = 1 from t = 0), a
#: linear ramp to 1 over ``duration``, and an oscillation of period ``duration``
#: from rest, g = sin(2 pi t / duration).
MOTION_PROFILES = ("impulsive", "ramp", "sine")


def mollified_characteristic(distance, eps: float):
    """chi of the signed distance (negative inside) for a mollification half-width eps."""
    s = np.clip(np.asarray(distance, dtype=float) / eps, -1.0, 1.0)
    band = 0.5 * (1.0 - s - np.sin(math.pi * s) / math.pi)
    return np.where(s <= -1, 1.0, np.where(s >= 1, 0.0, band))   # exact beyond the band


@dataclass(frozen=True)
class Motion:
    """A rigid motion: the centre's ``velocity`` and the counterclockwise
    ``angular_velocity`` (radians per unit time), both times the ``profile``'s g(t)
    (:data:`MOTION_PROFILES`, with its ``duration``)."""

    velocity: tuple = (0.0, 0.0)
    angular_velocity: float = 0.0
    profile: str = "impulsive"
    duration: float = 1.0

    @property
    def at_rest(self) -> bool:
        return self.velocity == (0.0, 0.0) and self.angular_velocity == 0.0

    def factor(self, time: float) -> float:
        """g(t) (a ramp or a sine is at rest before t = 0)."""
        time = max(time, 0.0) if self.profile != "impulsive" else time
        if self.profile == "ramp":
            return min(time / self.duration, 1.0)
        if self.profile == "sine":
            return math.sin(2 * math.pi * time / self.duration)
        return 1.0

    def travelled(self, time: float) -> float:
        """The integral of g from 0 to t (the displacement is V times it)."""
        if self.profile == "ramp":
            T = self.duration
            return time * time / (2 * T) if time < T else time - T / 2
        if self.profile == "sine":
            w = 2 * math.pi / self.duration
            return (1 - math.cos(w * time)) / w
        return time

    def largest_travel(self, end: float) -> float:
        """The largest :meth:`travelled` over 0 <= t <= end (it never falls below 0)."""
        if self.profile == "sine" and end >= self.duration / 2:
            return self.duration / math.pi
        return self.travelled(end)

    def rigid_velocity(self, time: float) -> np.ndarray:
        """(V_x, V_y, Omega) at ``time``."""
        return self.factor(time) * np.array([*self.velocity, self.angular_velocity])


class RigidBody:
    """What every shape shares: its placement at a time and its wall velocity. A
    shape provides ``motion``, ``center`` and ``moved(shift, turn)`` (the shape
    translated by ``shift`` and turned by ``turn`` radians about its centre)."""

    def at(self, time: float):
        """The body where its motion has carried it at ``time``."""
        if self.motion.at_rest:
            return self
        travelled = self.motion.travelled(time)
        return self.moved(np.asarray(self.motion.velocity) * travelled,
                          self.motion.angular_velocity * travelled)

    def reach(self) -> float:
        """The distance from the centre to the farthest wall point (to within half the
        spacing of a 256-point outline, above)."""
        points, _, ds, _ = self.outline(256)
        points = points - np.asarray(self.center)
        return float(np.hypot(points[:, 0], points[:, 1]).max()) + ds / 2

    def largest_speed(self) -> float:
        """A bound on the speed of any wall point over the whole motion."""
        m = self.motion
        return math.hypot(*m.velocity) + abs(m.angular_velocity) * self.reach()

    def largest_rate(self, half_width: float) -> float:
        """A bound on the velocity gradient that the motion makes over its whole course,
        for a wall band of ``half_width``: the largest wall speed across the band, and
        the profile's own rate (a ramp's 1 / duration, a sine's 2 pi / period)."""
        m = self.motion
        profile = {"ramp": 1.0, "sine": 2 * math.pi}.get(m.profile, 0.0) / m.duration
        return max(self.largest_speed() / half_width, profile)

    def swept_bounds(self, pad: float, end: float):
        """(x0, y0, x1, y1) of a rectangle that holds the body and ``pad`` around it
        wherever its motion takes it from t = 0 to ``end`` (a turning body: the circle
        about its centre through its farthest wall point)."""
        x0, y0, x1, y1 = self.bounds(pad)
        if self.motion.angular_velocity != 0.0:
            r = self.reach() + pad
            x0, y0, x1, y1 = (self.center[0] - r, self.center[1] - r,
                              self.center[0] + r, self.center[1] + r)
        dx, dy = np.asarray(self.motion.velocity) * self.motion.largest_travel(end)
        return x0 + min(dx, 0.0), y0 + min(dy, 0.0), x1 + max(dx, 0.0), y1 + max(dy, 0.0)

    def wall_velocity(self, x, y, time: float):
        """(u, v) of the rigid motion at the points (x, y) at ``time`` (the body placed
        there: :meth:`at`)."""
        vx, vy, omega = self.motion.rigid_velocity(time)
        cx, cy = self.at(time).center
        return vx - omega * (y - cy), vy + omega * (x - cx)


@dataclass(frozen=True)
class Circle(RigidBody):
    """A circular body: its ``name``, ``center`` (at t = 0), ``radius`` and
    ``motion``."""

    name: str
    center: tuple
    radius: float
    motion: Motion = Motion()

    def moved(self, shift, turn: float) -> "Circle":
        return replace(self, center=tuple(float(c) for c in np.asarray(self.center) + shift))

    def signed_distance(self, x, y):
        """Distance to the wall, negative inside."""
        return np.hypot(x - self.center[0], y - self.center[1]) - self.radius

    def bounds(self, pad: float):
        """(x0, y0, x1, y1) of the square holding the body and ``pad`` around it."""
        (cx, cy), r = self.center, self.radius + pad
        return cx - r, cy - r, cx + r, cy + r

    def outline(self, count: int, offset: float = 0.0):
        """(points, normals, ds, angles) of ``count`` equally spaced points on the wall
        moved ``offset`` outwards, counterclockwise from the +x axis: the outward
        normals, the arc length each point stands for, and the polar angles in
        degrees."""
        theta = 2 * math.pi * np.arange(count) / count
        normals = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        radius = self.radius + offset
        points = np.asarray(self.center) + radius * normals
        return points, normals, 2 * math.pi * radius / count, np.degrees(theta)

    def mollified_area(self, eps: float) -> float:
        """The exact integral of the mollified characteristic function."""
        return math.pi * self.radius**2 + 2 * math.pi * eps**2 * (1 / 6 - 1 / math.pi**2)


def turn_matrix(angle: float) -> np.ndarray:
    """The counterclockwise rotation by ``angle`` radians."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def ellipse_distance(x, y, a: float, b: float):
    """Unsigned distance from the points (x, y) to the ellipse x^2/a^2 + y^2/b^2 = 1
    centred at the origin, to round-off: the closest point's Lagrange multiplier is
    the root of a function monotone on a bracket (Eberly, "Distance from a point to an
    ellipse", 2013), found by bisection."""
    swap = a < b
    e0, e1 = (b, a) if swap else (a, b)
    y0, y1 = (np.abs(y), np.abs(x)) if swap else (np.abs(x), np.abs(y))
    z0, z1 = y0 / e0, y1 / e1
    r0 = (e0 / e1) ** 2
    outside = z0 * z0 + z1 * z1 >= 1
    low = z1 - 1
    high = np.where(outside, np.hypot(r0 * z0, z1) - 1, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):   # the axes' points: below
        for _ in range(80):                   # the bracket shrinks to 2^-80 of itself
            s = 0.5 * (low + high)
            g = (r0 * z0 / (s + r0)) ** 2 + (z1 / (s + 1)) ** 2 - 1
            low, high = np.where(g > 0, s, low), np.where(g > 0, high, s)
        s = 0.5 * (low + high)
        x0, x1 = r0 * y0 / (s + r0), y1 / (s + 1)
        general = np.hypot(x0 - y0, x1 - y1)
        # on the major axis (y1 = 0) the root lies at the bracket's end: the closest
        # point leaves the axis inside the evolute, or is the vertex beyond it
        inner = np.minimum(e0 * y0 / (e0 * e0 - e1 * e1), 1.0)
        on_axis = np.where(e0 * y0 < e0 * e0 - e1 * e1,
                           np.hypot(e0 * inner - y0, e1 * np.sqrt(1 - inner * inner)),
                           np.abs(y0 - e0))
    return np.where(y1 > 0, np.where(y0 > 0, general, np.abs(y1 - e1)), on_axis)


@dataclass(frozen=True)
class Ellipse(RigidBody):
    """An elliptical body: its ``name``, ``center`` (at t = 0), ``semi_axes`` (a, b)
    along its own axes, its major axis ``angle`` (radians, counterclockwise from +x)
    and ``motion``."""

    name: str
    center: tuple
    semi_axes: tuple
    angle: float = 0.0
    motion: Motion = Motion()

    def moved(self, shift, turn: float) -> "Ellipse":
        return replace(self, center=tuple(float(c) for c in np.asarray(self.center) + shift),
                       angle=self.angle + turn)

    def _local(self, x, y):
        """The points in the ellipse's own frame."""
        dx, dy = np.asarray(x) - self.center[0], np.asarray(y) - self.center[1]
        c, s = math.cos(self.angle), math.sin(self.angle)
        return c * dx + s * dy, -s * dx + c * dy

    def signed_distance(self, x, y):
        """Distance to the wall, negative inside."""
        (a, b), (u, v) = self.semi_axes, self._local(x, y)
        distance = ellipse_distance(u, v, a, b)
        return np.where((u / a) ** 2 + (v / b) ** 2 < 1, -distance, distance)

    def bounds(self, pad: float):
        """(x0, y0, x1, y1) of the rectangle holding the body and ``pad`` around it."""
        (a, b), c, s = self.semi_axes, math.cos(self.angle), math.sin(self.angle)
        wx, wy = math.hypot(a * c, b * s) + pad, math.hypot(a * s, b * c) + pad
        return self.center[0] - wx, self.center[1] - wy, self.center[0] + wx, self.center[1] + wy

    def outline(self, count: int, offset: float = 0.0):
        """(points, normals, ds, angles) of ``count`` points equally spaced in arc
        length, counterclockwise from the end of the major axis, moved ``offset``
        along the outward normals, and their polar angles about the centre in
        degrees."""
        a, b = self.semi_axes
        fine = np.linspace(0.0, 2 * math.pi, 64 * count + 1)
        speed = np.hypot(a * np.sin(fine), b * np.cos(fine))
        arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(fine))])
        theta = np.interp(np.arange(count) * arc[-1] / count, arc, fine)
        turn = turn_matrix(self.angle)
        normals = np.stack([b * np.cos(theta), a * np.sin(theta)], axis=1)
        normals = (normals / np.hypot(normals[:, 0], normals[:, 1])[:, None]) @ turn.T
        points = (np.stack([a * np.cos(theta), b * np.sin(theta)], axis=1) @ turn.T
                  + np.asarray(self.center) + offset * normals)
        angles = np.degrees(np.arctan2(points[:, 1] - self.center[1],
                                       points[:, 0] - self.center[0])) % 360
        return points, normals, (arc[-1] + 2 * math.pi * offset) / count, angles


@dataclass(frozen=True)
class Polygon(RigidBody):
    """A polygonal body: its ``name``, its ``vertices`` (counterclockwise, at t = 0),
    its ``motion`` and its ``center``, the centroid (the pivot of its rotation and
    torque)."""

    name: str
    vertices: tuple
    motion: Motion = Motion()

    @property
    def center(self) -> tuple:
        """The centroid of the polygon's area."""
        p = np.asarray(self.vertices)
        q = np.roll(p, -1, axis=0)
        cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
        c = ((p + q) * cross[:, None]).sum(axis=0) / (3 * cross.sum())
        return float(c[0]), float(c[1])

    def moved(self, shift, turn: float) -> "Polygon":
        c = np.asarray(self.center)
        p = (np.asarray(self.vertices) - c) @ turn_matrix(turn).T + c + shift
        return replace(self, vertices=tuple(map(tuple, p)))

    def signed_distance(self, x, y):
        """Distance to the nearest edge, negative inside (the even-odd rule)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        p = np.asarray(self.vertices)
        distance = np.full(x.shape, np.inf)
        inside = np.zeros(x.shape, dtype=bool)
        for (ax, ay), (bx, by) in zip(p, np.roll(p, -1, axis=0)):
            ex, ey = bx - ax, by - ay
            t = np.clip(((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
            distance = np.minimum(distance, np.hypot(x - ax - t * ex, y - ay - t * ey))
            crosses = (ay > y) != (by > y)
            with np.errstate(divide="ignore", invalid="ignore"):
                inside ^= crosses & (x < ax + (y - ay) * ex / ey)
        return np.where(inside, -distance, distance)

    def bounds(self, pad: float):
        """(x0, y0, x1, y1) of the rectangle holding the body and ``pad`` around it."""
        p = np.asarray(self.vertices)
        return (*(p.min(axis=0) - pad), *(p.max(axis=0) + pad))

    def outline(self, count: int, offset: float = 0.0):
        """(points, normals, ds, angles) of ``count`` points equally spaced in arc
        length along the edges, moved ``offset`` along their edges' outward normals,
        and their polar angles about the centre in degrees."""
        p = np.asarray(self.vertices)
        edges = np.roll(p, -1, axis=0) - p
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        perimeter = lengths.sum()
        s = (np.arange(count) + 0.5) * perimeter / count
        edge = np.searchsorted(np.cumsum(lengths), s, side="right")
        along = (s - np.r_[0.0, np.cumsum(lengths)][edge]) / lengths[edge]
        normals = np.stack([edges[edge, 1], -edges[edge, 0]], axis=1) / lengths[edge, None]
        points = p[edge] + along[:, None] * edges[edge] + offset * normals
        c = np.asarray(self.center)
        angles = np.degrees(np.arctan2(points[:, 1] - c[1], points[:, 0] - c[0])) % 360
        return points, normals, perimeter / count, angles


def naca_vertices(code: str, chord: float, angle_of_attack: float, center,
                  count: int = 200) -> tuple:
    """The vertices (counterclockwise) of the NACA 4-digit profile ``code`` (maximum
    camber m = code[0] %, at p = code[1] tenths of the chord, thickness t = code[2:] %),
    its trailing edge closed (the thickness polynomial's last coefficient -0.1036), of
    ``chord``, its quarter-chord point at ``center``, turned nose-up by
    ``angle_of_attack`` degrees against a stream along +x; ``count`` points per side,
    cosine-spaced towards the edges."""
    m, p, t = int(code[0]) / 100, int(code[1]) / 10, int(code[2:]) / 100
    x = 0.5 * (1 - np.cos(np.linspace(0.0, math.pi, count)))
    half = 5 * t * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3
                    - 0.1036 * x**4)
    camber, slope = np.zeros_like(x), np.zeros_like(x)
    if m > 0:
        front = x < p
        camber = np.where(front, m / p**2 * (2 * p * x - x**2),
                          m / (1 - p)**2 * (1 - 2 * p + 2 * p * x - x**2))
        slope = np.where(front, 2 * m / p**2 * (p - x), 2 * m / (1 - p)**2 * (p - x))
    theta = np.arctan(slope)
    upper = np.stack([x - half * np.sin(theta), camber + half * np.cos(theta)], axis=1)
    lower = np.stack([x + half * np.sin(theta), camber - half * np.cos(theta)], axis=1)
    # counterclockwise: the upper side from the trailing edge to the leading edge, then
    # the lower side back (the edges' points once each)
    points = np.concatenate([upper[::-1], lower[1:-1]]) - [0.25, 0.0]
    points = chord * points @ turn_matrix(-math.radians(angle_of_attack)).T + np.asarray(center)
    return tuple(map(tuple, points))


def counterclockwise(points) -> tuple:
    """The polygon ``points`` ordered counterclockwise (positive signed area)."""
    p = np.asarray(points, dtype=float)
    area = 0.5 * (p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]).sum()
    return tuple((float(x), float(y)) for x, y in (p if area > 0 else p[::-1]))


def crossing_edges(points, rows: int = 256):
    """(m, n), the first pair of edges of the closed polygon ``points`` that are not
    neighbours and touch or cross, or None for a simple polygon (``rows`` edges
    against all the others at a time)."""
    p = np.asarray(points, dtype=float)
    a, b = p, np.roll(p, -1, axis=0)
    n = len(p)

    def side(o, q, r):        # the sign of the cross product (q - o) x (r - o)
        return np.sign((q[..., 0] - o[..., 0]) * (r[..., 1] - o[..., 1])
                       - (q[..., 1] - o[..., 1]) * (r[..., 0] - o[..., 0]))

    C, D = a[None, :], b[None, :]
    for first in range(0, n, rows):
        m = np.arange(first, min(first + rows, n))
        A, B = a[m, None], b[m, None]
        touch = (side(A, B, C) * side(A, B, D) <= 0) & (side(C, D, A) * side(C, D, B) <= 0)
        gap = (np.arange(n)[None, :] - m[:, None]) % n
        touch &= (gap > 1) & (gap < n - 1)        # neighbours share a vertex
        hits = np.argwhere(touch)
        if len(hits):
            return int(m[hits[0, 0]]), int(hits[0, 1])
    return None


def inscribed_diameter(body, samples: int = 128) -> float:
    """Twice the largest distance from the wall inside ``body`` (the thickness the
    lattice must resolve): the deepest of ``samples`` x ``samples`` points over its
    bounds, then of as many around that one, within a spacing of the first grid."""
    x0, y0, x1, y1 = body.bounds(0.0)
    for _ in range(2):
        x, y = np.meshgrid(np.linspace(x0, x1, samples), np.linspace(y0, y1, samples))
        depth = -body.signed_distance(x, y)
        k = np.unravel_index(np.argmax(depth), depth.shape)
        dx, dy = (x1 - x0) / (samples - 1), (y1 - y0) / (samples - 1)
        x0, x1, y0, y1 = x[k] - dx, x[k] + dx, y[k] - dy, y[k] + dy
    return 2 * max(float(depth[k]), 0.0)


def _motion(e) -> Motion:
    return Motion(tuple(e["velocity"]), e["angular_velocity"], e["motion"],
                  e.get("motion_duration", 1.0))


BODY_SHAPES = {
    "circle": lambda e: Circle(e["name"], tuple(e["center"]), e["radius"], _motion(e)),
    "ellipse": lambda e: Ellipse(e["name"], tuple(e["center"]), tuple(e["semi_axes"]),
                                 math.radians(e["angle"]), _motion(e)),
    "polygon": lambda e: Polygon(e["name"], counterclockwise(e["points"]), _motion(e)),
    "naca": lambda e: Polygon(e["name"], naca_vertices(e["code"], e["chord"],
                                                       e["angle_of_attack"], e["center"]),
                              _motion(e)),
}


def build_bodies(entries) -> list:
    """The bodies of a scene's resolved ``[[body]]`` entries."""
    return [BODY_SHAPES[e["kind"]](e) for e in entries]
