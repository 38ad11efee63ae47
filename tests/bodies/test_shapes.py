"""Body shapes beyond the circle: polygons, and the NACA 4-digit profiles built as
polygons (taichi_mr/bodies/geometry.py), against closed forms; a profile in a stream
(run in a child process, tests/bodies/runs.py)."""

import math

import numpy as np
import pytest

from taichi_mr import SceneError
from taichi_mr.bodies.geometry import Polygon, naca_vertices
from taichi_mr.scenes.schema import Scene

from .runs import measure


def test_a_squares_signed_distance_is_exact():
    square = Polygon("square", ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)))
    x = np.array([0.5, 1.5, 0.5, -0.5, 0.25])
    y = np.array([0.5, 0.5, 0.9, -0.5, 0.5])
    exact = [-0.5, 0.5, -0.1, math.sqrt(0.5), -0.25]
    assert np.allclose(square.signed_distance(x, y), exact, rtol=0, atol=1e-15)
    assert square.center == (0.5, 0.5)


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
    symmetric about the stream's axis); at 10 degrees a positive lift on which the
    penalization and impulse estimates agree (measured 0.5680 and 0.5681 in this run,
    t = 0.25, D / h = 100)."""
    runs = measure("naca")
    level, angled = runs["0.0"], runs["10.0"]
    assert abs(level["lift_coefficient"]) <= 1e-9 * level["drag_coefficient"]
    assert angled["lift_coefficient"] > 0.3
    assert abs(angled["lift_coefficient_impulse"] / angled["lift_coefficient"] - 1) <= 0.01
