"""The outflow window: vorticity carried past it is released, and what it held goes on
with the free stream in the books.

Exact references: a vortex in a uniform stream, whose vorticity's centroid (released
vorticity included) moves at the stream's speed whatever the window takes; and, for
a cylinder whose window cuts its near wake, the penalization's force (which never
reads the books) against the impulse estimate (which does). Then the refusals: a
window that is empty, cuts a body's wall band, or leaves out an initial vortex.

Every simulation here runs in a child process (:mod:`tests.bodies.runs` says why).
"""

import numpy as np
import pytest

from taichi_mr import SceneError
from taichi_mr.scenes.schema import Scene

from .runs import WINDOW, WINDOW_STREAM, WINDOW_VORTEX, measure


@pytest.fixture(scope="module", params=["uniform", "amr"])
def vortex(request):
    return measure("window_vortex", request.param)


def test_released_vorticity_goes_on_with_the_stream(vortex):
    """With the released books frozen where they leave, the centroid falls behind
    (1.4e-9 of the path already at t = 0.1, from the support's quiet releases)."""
    rows = vortex["rows"]
    gamma = WINDOW_VORTEX["circulation"]
    x0, y0 = WINDOW_VORTEX["center"]
    assert rows[-1]["released"] > 0.999 * gamma      # the window took it all by t = 2
    assert any(0.2 * gamma < row["released"] < 0.8 * gamma for row in rows)  # and part
    for row in rows:
        t = row["time"]
        assert abs(row["kept"] + row["released"] - gamma) < 1e-12 * gamma
        # measured: 3e-14 of the path
        assert abs(row["moment_x"] / gamma - (x0 + WINDOW_STREAM[0] * t)) < 1e-10
        assert abs(row["moment_y"] / gamma - (y0 + WINDOW_STREAM[1] * t)) < 1e-10


@pytest.fixture(scope="module")
def cylinder():
    return measure("window")


def test_the_window_empties_its_outside_and_the_force_estimates_still_agree(cylinder):
    """The window takes a quarter of the drag's impulse (int y omega); booked where it
    leaves, the impulse estimate stays with the penalization's. Not booked, each release
    is a spike of the impulse drag."""
    edge = WINDOW["domain.window_x"][1]
    assert cylinder["largest_x"] < edge + 8 / 32           # within a block of the edge
    released, kept = cylinder["released"]["moment_y"], cylinder["kept_moment_y"]
    assert released / kept > 0.2                            # 0.32 measured
    late = [r for r in cylinder["rows"] if r["time"] >= 0.25]     # T >= 0.5
    penalization = np.array([r["drag_coefficient"] for r in late])
    impulse = np.array([r["drag_coefficient_impulse"] for r in late])
    assert np.abs(impulse / penalization - 1).max() < 1e-2      # 2.9e-3 measured


def window_scene(**domain):
    return {"flow": {"viscosity": 0.01, "free_stream": [1.0, 0.0]},
            "discretization": {"h": 0.05}, "time": {"end": 2.0},
            "domain": domain, "body": [{"kind": "circle", "radius": 0.5}]}


@pytest.mark.parametrize("domain, fragment", [
    ({"window_x": [2.0, 1.0]}, "domain.window_x must be [lo, hi] with lo < hi"),
    ({"window_y": [-0.7, 3.0]}, "domain.window_y [-0.7, 3.0] must hold body[0] ('body0') "
                                "and its wall band, from -0.8 to 0.8."),
    ({"window_x": [-2.0, 5.0], "window_y": [-3.0, 0.75]},
     "domain.window_y [-3.0, 0.75] must hold body[0]"),
])
def test_a_window_that_cuts_a_body_is_refused_in_one_sentence(domain, fragment):
    with pytest.raises(SceneError) as err:
        Scene.from_dict(window_scene(**domain))
    assert fragment in str(err.value)
    assert "\n" not in str(err.value)


def test_a_moving_body_must_stay_inside_the_window():
    scene = window_scene(window_x=[-2.5, 4.0])
    scene["body"][0]["velocity"] = [-1.0, 0.0]
    with pytest.raises(SceneError, match=r"from -2.8 to 0.8"):
        Scene.from_dict(scene)


def test_an_initial_vortex_outside_the_window_is_refused():
    with pytest.raises(SceneError, match=r"must hold the centre of initial.vortex\[0\]"):
        Scene.from_dict({"discretization": {"h": 0.05}, "domain": {"window_x": [-1.0, 1.0]},
                         "initial": {"vortex": [{"kind": "lamb-oseen", "center": [2.0, 0.0],
                                                 "core": 0.3}]}})
