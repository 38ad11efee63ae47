"""Body shapes (circles; polygons, among them NACA 4-digit profiles) and their
mollified characteristic function.

A body is described by its signed distance d(x) (negative inside); the penalization
reads the mollified characteristic function chi(d) of half-width eps:

    chi = 1                                          d <= -eps
    chi = (1 - d / eps - sin(pi d / eps) / pi) / 2   |d| < eps
    chi = 0                                          d >= eps

which is C1 (its slope vanishes at d = +-eps) and takes 1/2 on the wall. For a
circle of radius R its integral is pi R^2 + 2 pi eps^2 (1/6 - 1/pi^2) exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


def mollified_characteristic(distance, eps: float):
    """chi of the signed distance (negative inside) for a mollification half-width eps."""
    s = np.clip(np.asarray(distance, dtype=float) / eps, -1.0, 1.0)
    band = 0.5 * (1.0 - s - np.sin(math.pi * s) / math.pi)
    return np.where(s <= -1, 1.0, np.where(s >= 1, 0.0, band))   # exact beyond the band


@dataclass(frozen=True)
class Circle:
    """A circular body: its ``name``, ``center`` (at t = 0), ``radius`` and constant
    ``velocity``."""

    name: str
    center: tuple
    radius: float
    velocity: tuple = (0.0, 0.0)

    def at(self, time: float) -> "Circle":
        """The body where its velocity has carried it at ``time``."""
        if self.velocity == (0.0, 0.0):
            return self
        return replace(self, center=(self.center[0] + self.velocity[0] * time,
                                     self.center[1] + self.velocity[1] * time))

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


@dataclass(frozen=True)
class Polygon:
    """A polygonal body: its ``name``, its ``vertices`` (counterclockwise, at t = 0),
    its constant ``velocity`` and its ``center``, the centroid (the torque's pivot)."""

    name: str
    vertices: tuple
    velocity: tuple = (0.0, 0.0)

    @property
    def center(self) -> tuple:
        """The centroid of the polygon's area."""
        p = np.asarray(self.vertices)
        q = np.roll(p, -1, axis=0)
        cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
        c = ((p + q) * cross[:, None]).sum(axis=0) / (3 * cross.sum())
        return float(c[0]), float(c[1])

    def at(self, time: float) -> "Polygon":
        """The body where its velocity has carried it at ``time``."""
        if self.velocity == (0.0, 0.0):
            return self
        shift = np.asarray(self.velocity) * time
        return replace(self, vertices=tuple(map(tuple, np.asarray(self.vertices) + shift)))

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
    a = math.radians(angle_of_attack)
    turn = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    points = chord * points @ turn.T + np.asarray(center)
    return tuple(map(tuple, points))


BODY_SHAPES = {
    "circle": lambda e: Circle(e["name"], tuple(e["center"]), e["radius"],
                               tuple(e["velocity"])),
    "naca": lambda e: Polygon(e["name"], naca_vertices(e["code"], e["chord"],
                                                       e["angle_of_attack"], e["center"]),
                              tuple(e["velocity"])),
}


def build_bodies(entries) -> list:
    """The bodies of a scene's resolved ``[[body]]`` entries."""
    return [BODY_SHAPES[e["kind"]](e) for e in entries]
