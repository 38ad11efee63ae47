"""The impulsively started cylinder at Re = 550 against Koumoutsakos & Leonard 1995 (slow).

The scene's defaults (D / h = 128, Lagrangian CFL 0.025) to T = 5: the penalization's
drag within 5% of the published curve at T = 1 and 3% at T = 2, 3, 5, the impulse
estimate within 2% of it for T >= 1 (about 4 minutes on two cores). The Galilean
check: the cylinder towed through fluid at rest against the fixed one, to T = 2 (about
3 minutes).
"""

import numpy as np
import pytest

from taichi_mr import Simulation, load_scene
from taichi_mr.bodies.references import (KOUMOUTSAKOS_LEONARD_RE550, relative_errors,
                                         window_mean)
from taichi_mr.simulation import Callback

TOLERANCE = {1.0: 0.05, 2.0: 0.03, 3.0: 0.03, 5.0: 0.03}


@pytest.mark.slow
def test_the_drag_follows_koumoutsakos_and_leonard():
    rows = []
    with Simulation(load_scene("cylinder-re550")) as sim:
        sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
    t = np.array([r["time"] for r in rows])
    drag = np.array([r["drag_coefficient"] for r in rows])
    impulse = np.array([r["drag_coefficient_impulse"] for r in rows])
    errors = relative_errors(t, drag, KOUMOUTSAKOS_LEONARD_RE550)
    assert all(abs(errors[T]) < TOLERANCE[T] for T in TOLERANCE), errors
    late = 2 * t >= 1
    assert np.abs(impulse[late] / drag[late] - 1).max() < 0.02


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="towed minus fixed is +1.35% at T = 2 at the "
                   "scene's defaults (+1.9% at D/64, +5.2% at D/32): M'4's remeshing "
                   "error in the frame where the boundary layer crosses the lattice; "
                   "M'6 meets 0.5% but misses the drag's 3% at T = 5 (docs/bodies.md)")
def test_a_towed_cylinder_has_the_fixed_one_s_drag():
    h = load_scene("cylinder-re550").get("discretization.h")
    drags = []
    for extra in ({}, {"flow.free_stream": [0.0, 0.0], "body.0.velocity": [-1.0, 0.0]}):
        rows = []
        with Simulation(load_scene("cylinder-re550", {"time.end": 1.0, **extra})) as sim:
            sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
        drags.append(window_mean([r["time"] for r in rows],
                                 [r["drag_coefficient"] for r in rows], 1.0, h))
    assert abs(drags[1] / drags[0] - 1) < 5e-3, drags
