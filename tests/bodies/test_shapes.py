"""Body shapes beyond the circle: ellipses, polygons, and the NACA 4-digit profiles
built as polygons (taichi_mr/bodies/geometry.py), against closed forms and brute
force; a profile in a stream (run in a child process, tests/bodies/runs.py)."""

import math

import numpy as np
import pytest

from taichi_mr import SceneError
from scipy.spatial import cKDTree
from scipy.special import ellipe

from taichi_mr.bodies.geometry import (Ellipse, Polygon, build_bodies,
                                       mollified_characteristic, naca_vertices)
from taichi_mr.scenes.schema import Scene

from .runs import measure


def test_a_squares_signed_distance_is_exact():
    square = Polygon("square", ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)))
    x = np.array([0.5, 1.5, 0.5, -0.5, 0.25])
    y = np.array([0.5, 0.5, 0.9, -0.5, 0.5])
    exact = [-0.5, 0.5, -0.1, math.sqrt(0.5), -0.25]
    assert np.allclose(square.signed_distance(x, y), exact, rtol=0, atol=1e-15)
    assert square.center == (0.5, 0.5)


ELLIPSE = Ellipse("e", (0.3, -0.2), (1.0, 0.4), math.radians(30.0))


def test_an_ellipses_signed_distance_is_the_distance_to_its_nearest_point():
    """Against the nearest of 4 10^5 points of the wall (their spacing 1.2e-5: the
    brute force is within 1e-10 of the distance), at random points in and out; on the
    axes, the closed forms (inside on the major axis the nearest point leaves it)."""
    a, b = ELLIPSE.semi_axes
    t = np.linspace(0.0, 2 * math.pi, 400_001)
    c, s = math.cos(ELLIPSE.angle), math.sin(ELLIPSE.angle)
    wall = np.stack([a * np.cos(t) * c - b * np.sin(t) * s,
                     a * np.cos(t) * s + b * np.sin(t) * c], axis=1) + ELLIPSE.center
    q = np.random.default_rng(1).uniform(-1.5, 1.5, (2000, 2)) + ELLIPSE.center
    distance = ELLIPSE.signed_distance(q[:, 0], q[:, 1])
    assert np.abs(np.abs(distance) - cKDTree(wall).query(q)[0]).max() <= 1e-7
    inside = ((q - ELLIPSE.center) @ [c, s] / a) ** 2 + ((q - ELLIPSE.center) @ [-s, c] / b) ** 2 < 1
    assert np.array_equal(distance < 0, inside)
    upright = Ellipse("u", (0.0, 0.0), (1.0, 0.4))
    x, y = np.array([0.0, 2.0, 0.0, 0.5]), np.array([0.0, 0.0, 1.0, 0.0])
    on_axis = 0.5 / 0.84                       # x of the nearest point to (0.5, 0)
    exact = [-0.4, 1.0, 0.6, -math.hypot(on_axis - 0.5, 0.4 * math.sqrt(1 - on_axis**2))]
    assert np.allclose(upright.signed_distance(x, y), exact, rtol=0, atol=1e-14)


def test_an_ellipses_outline_lies_on_it_with_its_normals_and_perimeter():
    """The points on the wall, the normals the gradient of the distance, the spacing
    the perimeter's share (4 a E(1 - b^2 / a^2), the complete elliptic integral)."""
    points, normals, ds, _ = ELLIPSE.outline(720)
    assert np.abs(ELLIPSE.signed_distance(points[:, 0], points[:, 1])).max() <= 1e-14
    step = 1e-6
    gradient = np.stack([
        ELLIPSE.signed_distance(points[:, 0] + step, points[:, 1])
        - ELLIPSE.signed_distance(points[:, 0] - step, points[:, 1]),
        ELLIPSE.signed_distance(points[:, 0], points[:, 1] + step)
        - ELLIPSE.signed_distance(points[:, 0], points[:, 1] - step)], axis=1) / (2 * step)
    assert np.abs(gradient - normals).max() <= 1e-8
    a, b = ELLIPSE.semi_axes
    assert abs(ds * 720 / (4 * a * ellipe(1 - (b / a) ** 2)) - 1) <= 1e-12
    x0, y0, x1, y1 = ELLIPSE.bounds(0.0)
    assert np.allclose([x0, y0, x1, y1], [*points.min(axis=0), *points.max(axis=0)],
                       rtol=0, atol=1e-4)


def test_the_mollified_ellipse_holds_the_area_steiners_formula_gives():
    """By Steiner's formula the area within a signed distance d of a convex wall
    grows as A + P d + pi d^2, while the radius of curvature (here b^2 / a = 0.16)
    exceeds |d|: the integral of chi is pi a b + 2 pi eps^2 (1/6 - 1/pi^2), as a
    circle's, whatever the perimeter P."""
    h, eps = 0.002, 0.02
    x, y = np.meshgrid(np.arange(-1.0, 1.6, h), np.arange(-1.2, 0.8, h))
    chi = mollified_characteristic(ELLIPSE.signed_distance(x, y), eps)
    a, b = ELLIPSE.semi_axes
    exact = math.pi * a * b + 2 * math.pi * eps**2 * (1 / 6 - 1 / math.pi**2)
    assert abs(chi.sum() * h * h / exact - 1) <= 1e-6


def test_a_polygon_from_points_is_counterclockwise_whatever_their_order():
    clockwise = [[0.0, 0.0], [0.0, 1.0], [2.0, 1.0], [2.0, 0.0]]
    body = build_bodies([{"kind": "polygon", "name": "box", "points": clockwise,
                          "velocity": [0.0, 0.0], "angular_velocity": 0.0,
                          "motion": "impulsive"}])[0]
    assert area(body.vertices) == pytest.approx(2.0, abs=1e-15)
    assert body.center == pytest.approx((1.0, 0.5), abs=1e-15)
    assert body.signed_distance(np.array([1.0]), np.array([0.5]))[0] == pytest.approx(-0.5)


def area(points) -> float:
    p = np.asarray(points)
    q = np.roll(p, -1, axis=0)
    return 0.5 * float((p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]).sum())


def test_the_naca_0012_profile_has_its_published_shape():
    """Counterclockwise; the largest thickness 12% of the chord at 30% of it; the area
    10 t c^2 int_0^1 (0.2969 sqrt x - 0.1260 x - 0.3516 x^2 + 0.2843 x^3 - 0.1036 x^4)
    = 0.68088 t c^2 by the polynomial's exact integral (within 0.1% for the polygon)."""
    chord = 2.0
    points = np.asarray(naca_vertices("0012", chord, 0.0, (0.0, 0.0), count=400))
    assert area(points) > 0
    x = points[:, 0] / chord + 0.25              # the quarter chord at the origin
    top = np.argmax(points[:, 1])
    assert abs(2 * points[top, 1] / chord - 0.12) <= 1e-4
    assert abs(x[top] - 0.30) <= 0.01
    assert abs(area(points) / (0.68088 * 0.12 * chord**2) - 1) <= 1e-3


def test_a_positive_angle_of_attack_raises_the_nose():
    points = np.asarray(naca_vertices("2412", 1.0, 10.0, (0.0, 0.0)))
    nose, tail = points[np.argmin(points[:, 0])], points[0]
    assert nose[1] > 0 > tail[1]
    assert abs(math.degrees(math.atan2(nose[1] - tail[1], tail[0] - nose[0])) - 10) < 1.0


@pytest.mark.parametrize("entry, message", [
    ({"code": "12"}, "NACA 4-digit code"),
    ({"code": "2012"}, "NACA 4-digit code"),
    ({"code": "0000"}, "NACA 4-digit code"),
    ({"chord": 0.4}, r"spans .* spacings .* across its thickness"),
])
def test_bad_profiles_are_refused(entry, message):
    with pytest.raises(SceneError, match=message):
        Scene.from_dict({"flow": {"viscosity": 1e-3, "free_stream": [1.0, 0.0]},
                         "discretization": {"h": 0.01},
                         "body": [{"kind": "naca", **entry}]})


def test_a_profile_in_a_stream_lifts_only_at_an_angle():
    """At 0 degrees no lift (to 1e-9 of the drag: the lattice and the profile are
    symmetric about the stream's axis); at 10 degrees a positive lift and a nose-down
    torque on which the penalization and impulse estimates agree (measured lift 0.5680
    and 0.5681, torque -0.11137 and -0.11140 in this run, t = 0.25, D / h = 100; the
    impulse torque without the stream's advection of the angular impulse is +0.073)."""
    runs = measure("naca")
    level, angled = runs["0.0"], runs["10.0"]
    assert abs(level["lift_coefficient"]) <= 1e-9 * level["drag_coefficient"]
    assert angled["lift_coefficient"] > 0.3
    assert abs(angled["lift_coefficient_impulse"] / angled["lift_coefficient"] - 1) <= 0.01
    assert angled["torque_coefficient"] < -0.05
    assert abs(angled["torque_coefficient_impulse"] / angled["torque_coefficient"] - 1) <= 0.01
