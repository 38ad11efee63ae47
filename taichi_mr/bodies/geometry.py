"""Body shapes and their mollified characteristic function.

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


BODY_SHAPES = {"circle": Circle}


def build_bodies(entries) -> list:
    """The bodies of a scene's resolved ``[[body]]`` entries."""
    return [BODY_SHAPES[e["kind"]](e["name"], tuple(e["center"]), e["radius"],
                                   tuple(e["velocity"])) for e in entries]
