"""Bodies: the characteristic function, the free stream, penalization and forces.

Exact references: the mollified characteristic function's closed-form area; a
Lamb-Oseen vortex carried by a free stream (its exact field translated, its centroid
moving at the stream's speed); the velocity far from it (the stream plus a point
vortex's). Properties any correct penalization has: no net circulation from a body at
rest, fluid at rest inside it, no lift on a cylinder in a stream along its symmetry
axis, the impulse and penalization estimates of the force agreeing. The drag against
Koumoutsakos & Leonard's published curve is the slow test beside this file.
"""

import math

import numpy as np
import pytest

from taichi_mr import SceneError, Simulation, load_scene
from taichi_mr.bodies.geometry import Circle, mollified_characteristic
from taichi_mr.bodies.penalization import central_difference
from taichi_mr.scenes.initial import build_vortices
from taichi_mr.scenes.schema import Scene

# D / h = 32 and a step 8x the scene's: seconds, and far enough from the published
# drag that only the properties above are asserted here
COARSE = {"discretization.h": 1 / 32, "time.lagrangian_cfl": 0.1,
          "output.diagnostics_every": 1}


def test_the_characteristic_function_is_c1_with_the_closed_form_area():
    eps = 0.1
    d = np.array([-eps, -eps + 1e-7, 0.0, eps - 1e-7, eps])
    chi = mollified_characteristic(d, eps)
    assert chi[0] == 1 and chi[-1] == 0 and chi[2] == 0.5
    slope = (chi[[1, 4]] - chi[[0, 3]]) / 1e-7
    assert np.abs(slope).max() < 1e-5          # the slope vanishes at both ends: C1
    body = Circle("c", (0.1, -0.2), 0.5)
    h = 1 / 512
    x, y = np.meshgrid(np.arange(-1, 1, h), np.arange(-1, 1, h), indexing="ij")
    area = mollified_characteristic(body.signed_distance(x, y), eps).sum() * h * h
    assert abs(area - body.mollified_area(eps)) < 1e-6
    assert abs(body.mollified_area(eps) - math.pi * 0.25) > 1e-3   # the band counts


def test_the_penalization_curl_is_fourth_order():
    errors = []
    for n in (32, 64):
        h = 1 / n
        x, y = np.meshgrid(np.arange(-2 * n, 2 * n) * h, np.arange(-2 * n, 2 * n) * h,
                           indexing="ij")
        g = np.exp(-8 * (x**2 + y**2))                   # below 1e-13 at the edges
        f = g * np.cos(x - 2 * y)
        exact = (2 * np.sin(x - 2 * y) - 16 * y * np.cos(x - 2 * y)) * g
        errors.append(np.abs(central_difference(f, 1, h) - exact).max())
    assert np.log2(errors[0] / errors[1]) > 3.9, errors


def stream_scene(stream, **extra):
    return Scene.from_dict({
        "time": {"end": 0.5}, "flow": {"viscosity": 0.005, "free_stream": stream},
        "discretization": {"h": 0.05},
        "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.3, "center": [0.1, 0.2]}]},
        **extra})


def test_a_free_stream_carries_the_lamb_oseen_vortex_at_its_speed():
    stream = np.array([0.8, -0.3])
    scene = stream_scene(stream.tolist())
    with Simulation(scene) as sim:
        sim.run()
        t = sim.time
        m = sim.diagnostics()
        gamma = m["circulation"]
        centroid = np.array([-m["linear_impulse_y"], m["linear_impulse_x"]]) / gamma
        assert np.abs(centroid - (np.array([0.1, 0.2]) + stream * t)).max() < 1e-10
        vortex = build_vortices(scene.vortices)[0]
        x, y = np.meshgrid(np.linspace(-1, 1, 41), np.linspace(-1, 1, 41))
        points = np.stack([x.ravel(), y.ravel()], axis=1) + centroid
        exact = vortex.vorticity(points[:, 0] - stream[0] * t, points[:, 1] - stream[1] * t,
                                 t, scene.get("flow.viscosity"))
        error = np.abs(sim.vorticity_at(points) - exact).max() / exact.max()
        assert error < 4e-3, error     # 2.9e-3 measured; 3.1e-3 for the vortex at rest
        # far away: the stream plus the point vortex Gamma / (2 pi r) about the centroid
        far = centroid + np.array([[6.0, 0.0], [0.0, -7.0], [-5.0, 5.0]])
        r = far - centroid
        swirl = gamma / (2 * np.pi) * np.stack([-r[:, 1], r[:, 0]], axis=1) \
            / (r**2).sum(axis=1, keepdims=True)
        assert np.abs(sim.velocity_at(far) - (stream + swirl)).max() < 1e-6


@pytest.fixture(scope="module")
def cylinder():
    """A coarse cylinder run to t = 0.5 (T = 1): the simulation and its diagnostics."""
    with Simulation(load_scene("cylinder-re550", {**COARSE, "time.end": 0.5})) as sim:
        rows = []
        sim.run(callbacks=[_record(rows)])
        r, angle = np.meshgrid([0.0, 0.1, 0.2, 0.3, 0.4], np.linspace(0, 2 * np.pi, 16))
        inside = sim.velocity_at(np.stack([(r * np.cos(angle)).ravel(),
                                           (r * np.sin(angle)).ravel()], axis=1))
        yield sim, rows, inside


def _record(rows):
    from taichi_mr.simulation import Callback
    return Callback(lambda sim: rows.append(sim.diagnostics(energy=False)))


def test_a_body_at_rest_makes_no_net_circulation(cylinder):
    sim, rows, _ = cylinder
    positions, gamma = sim.model.particles()
    total = rows[-1]["circulation"] + rows[-1]["released_circulation"]
    assert abs(total) < 1e-10 * np.abs(gamma).sum()
    assert np.abs(gamma).sum() > 1.0            # the walls did make vorticity


def test_the_fluid_inside_the_body_is_at_rest(cylinder):
    """At r <= 0.4 (the band begins at R - eps = 0.4375), after a step's transport
    and diffusion have moved the walls' vorticity (the next penalization removes what
    it leaves): a few percent of the stream's unit speed, against 1 without the body."""
    _, _, inside = cylinder
    assert np.abs(inside).max() < 0.05


def test_no_lift_in_a_stream_along_the_symmetry_axis(cylinder):
    _, rows, _ = cylinder
    lift = np.array([r["lift_coefficient"] for r in rows])
    drag = np.array([r["drag_coefficient"] for r in rows])
    assert np.abs(lift).max() < 1e-9 * np.abs(drag).max()


def test_the_two_force_estimates_agree(cylinder):
    _, rows, _ = cylinder
    late = [r for r in rows if r["time"] >= 0.25]     # T >= 0.5, past the start
    penalization = np.array([r["drag_coefficient"] for r in late])
    impulse = np.array([r["drag_coefficient_impulse"] for r in late])
    assert np.abs(impulse / penalization - 1).max() < 1e-2
    assert penalization.min() > 0.5


def test_a_cylinder_restart_continues_bit_for_bit(tmp_path):
    scene = load_scene("cylinder-re550", {**COARSE, "time.end": 0.1})
    with Simulation(scene) as straight:
        straight.run(until=0.05)
        straight.run()
        expected = straight.diagnostics(energy=False)
    with Simulation(scene) as first:
        first.run(until=0.05)
        path = first.save_checkpoint(tmp_path / "checkpoint.h5")
    with Simulation.from_checkpoint(path) as resumed:
        resumed.run()
        got = resumed.diagnostics(energy=False)
    # the release ledger sums with atomics (the order of the threads' adds varies):
    # it and the impulse estimate that reads it agree to rounding, the rest bit for bit
    rounding = {"released_circulation", "drag_coefficient_impulse",
                "lift_coefficient_impulse"}
    assert {k: v for k, v in got.items() if k not in rounding} \
        == {k: v for k, v in expected.items() if k not in rounding}
    assert abs(got["released_circulation"] - expected["released_circulation"]) < 1e-13
    assert got["drag_coefficient_impulse"] == pytest.approx(
        expected["drag_coefficient_impulse"], rel=1e-9)


def body_scene(**changes):
    data = {"flow": {"viscosity": 0.01, "free_stream": [1.0, 0.0]},
            "discretization": {"h": 0.05},
            "body": [{"kind": "circle", "radius": 0.5}]}
    for path, value in changes.items():
        node = data
        *parents, leaf = path.split(".")
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
        node[leaf] = value
    return data


@pytest.mark.parametrize("changes, fragment", [
    ({"discretization.h": 0.2}, "at least 8 are needed (h <= 0.125)"),
    ({"body.0.radius": 0.0}, "body[0].radius must be > 0"),
    ({"body.0.radius": -1.0}, "body[0].radius must be > 0"),
    ({"bodies.penalization": 0.0}, "bodies.penalization must be > 0"),
    ({"flow.viscosity": 0.0}, "needs flow.viscosity > 0"),
    ({"multiresolution.mode": "amr"}, "bodies run on one uniform level"),
    ({"body.0.kind": "square"}, "body[0].kind must be one of 'circle'"),
    ({"body.0.raduis": 0.5}, "Did you mean 'radius'?"),
    ({"body.0.center": [150.0, 0.0]}, "does not fit the lattice's index range"),
])
def test_bad_bodies_are_refused_in_one_sentence(changes, fragment):
    with pytest.raises(SceneError, match=None) as err:
        Simulation(Scene.from_dict(body_scene(**changes))).close()
    assert fragment in str(err.value)
    assert "\n" not in str(err.value)


def test_two_bodies_need_two_names_and_bodies_need_a_body():
    data = body_scene()
    data["body"] = [{"kind": "circle", "name": "a", "radius": 0.5},
                    {"kind": "circle", "name": "a", "center": [3.0, 0.0]}]
    with pytest.raises(SceneError, match="'a' names two bodies"):
        Scene.from_dict(data)
    with pytest.raises(SceneError, match=r"\[bodies\] is read only where the scene has"):
        Scene.from_dict({**stream_scene([1.0, 0.0]).data, "bodies": {"penalization": 1e6}})
