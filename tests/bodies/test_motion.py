"""Prescribed body motion (taichi_mr/bodies/geometry.py: Motion, RigidBody) and a
ramped free stream: the profiles against quadrature, the placement and wall velocity
against each other, and in flows (child processes, tests/bodies/runs.py) the added
mass of an accelerating cylinder, the inertia force of an accelerating stream, and the
rigid rotation a spinning cylinder imposes."""

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from taichi_mr.bodies.geometry import Motion, Polygon
from taichi_mr.scenes.schema import Scene

from .runs import measure

ROOT = Path(__file__).resolve().parents[2]


def test_the_documented_moving_body_scene_loads():
    """docs/bodies.md's complete scene (the TOML block with a description) resolves:
    an ellipse heaving on a sine in a ramped stream."""
    blocks = re.findall(r"```toml\n(.*?)```", (ROOT / "docs" / "bodies.md").read_text(), re.S)
    scene = Scene.from_dict(tomllib.loads(next(b for b in blocks if "description" in b)))
    body, = scene.bodies
    assert (body["kind"], body["motion"]) == ("ellipse", "sine")
    assert scene.get("flow.free_stream_ramp") == 0.25


@pytest.mark.parametrize("profile", ["impulsive", "ramp", "sine"])
def test_the_displacement_is_the_integral_of_the_profile(profile):
    motion = Motion((1.0, 0.0), 0.0, profile, 0.3)
    for t in (0.05, 0.3, 0.71):
        integral = quad(motion.factor, 0.0, t, points=[0.3], epsabs=1e-14)[0]
        assert motion.travelled(t) == pytest.approx(integral, abs=1e-13)
    times = np.linspace(0.0, 0.71, 7101)
    assert motion.largest_travel(0.71) == pytest.approx(
        max(motion.travelled(t) for t in times), abs=1e-7)
    if profile != "impulsive":
        assert motion.factor(0.0) == motion.factor(-0.1) == 0.0   # from rest


def test_a_wall_point_moves_at_the_wall_velocity():
    """A square turning and translating on a sine: each vertex's velocity by central
    differences of its placement equals the rigid wall velocity there."""
    square = Polygon("square", ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)),
                     Motion((0.4, -0.2), 1.5, "sine", 2.0))
    step = 1e-6
    for t in (0.1, 0.7, 1.6):
        now = np.asarray(square.at(t).vertices)
        rate = (np.asarray(square.at(t + step).vertices)
                - np.asarray(square.at(t - step).vertices)) / (2 * step)
        u, v = square.wall_velocity(now[:, 0], now[:, 1], t)
        assert np.abs(rate - np.stack([u, v], axis=1)).max() <= 1e-8
    turned = np.asarray(Polygon("s", square.vertices, Motion((0.0, 0.0), math.pi / 2))
                        .at(1.0).vertices)
    assert np.allclose(turned, [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)],
                       rtol=0, atol=1e-15)


#: The added mass of a circular cylinder of radius 1/2, pi R^2 (Lamb, Hydrodynamics,
#: Sec. 68), times the acceleration 5 of the runs, as a drag coefficient 2 F.
ADDED_MASS = 2 * math.pi * 0.25 * 5.0


@pytest.fixture(scope="module")
def accelerating():
    """The accelerating cylinder at D/64 and D/128 in the fluid's frame and in the
    body's (tests/bodies/runs.py)."""
    return {frame: measure("accelerating", "64,128", frame) for frame in ("fluid", "body")}


def test_an_accelerating_cylinder_feels_its_added_mass(accelerating):
    """A cylinder ramped from rest at acceleration a = 5 through fluid at rest: in
    potential flow the fluid pushes back with its added mass, F = pi R^2 a (the
    displaced fluid's mass), drag coefficient 2 F = 7.854; viscosity adds below 0.7%
    here (a rough bound, docs/bodies.md). Both estimates carry the body's own inertia
    term: without it they also hold the displaced fluid's mass (2.36 added masses at
    D/64). The penalization's excess falls at first order in the spacing (measured
    +35.5% at D/64 and +18.6% at D/128 in this test; +69.3% at D/32 and +9.8% at
    D/256, 1.9x a halving, extrapolating to +0.1%); the two estimates agree to 1e-4."""
    runs = accelerating["fluid"]
    excess = {n: run["drag_coefficient"] / ADDED_MASS - 1 for n, run in runs.items()}
    for run in runs.values():
        assert abs(run["drag_coefficient_impulse"] / run["drag_coefficient"] - 1) <= 1e-3
    assert 0 < excess["128"] <= 0.25
    assert excess["64"] / excess["128"] >= 1.7


def test_a_cylinder_in_an_accelerating_stream_feels_twice_its_added_mass(accelerating):
    """The same flow seen from the body: the cylinder at rest in a stream ramped from
    rest (flow.free_stream_ramp). The pressure gradient that accelerates the stream
    pushes on the body as on the fluid it displaces (the Froude-Krylov force, pi R^2 a),
    on top of the added mass: the inertia coefficient of Morison's equation, 2 for a
    circular cylinder, drag coefficient 15.708. Measured +20.1% at D/64 and +10.2% at
    D/128 (+35.8% at D/32, +4.9% at D/256: first order); the difference between the
    two frames is the Froude-Krylov force, 7.854, within 1.9% at D/128 (-0.08% at
    D/256)."""
    fluid, body = accelerating["fluid"], accelerating["body"]
    excess = {n: run["drag_coefficient"] / (2 * ADDED_MASS) - 1 for n, run in body.items()}
    for run in body.values():
        assert abs(run["drag_coefficient_impulse"] / run["drag_coefficient"] - 1) <= 1e-3
    assert 0 < excess["128"] <= 0.15
    assert excess["64"] / excess["128"] >= 1.7
    froude_krylov = body["128"]["drag_coefficient"] - fluid["128"]["drag_coefficient"]
    assert abs(froude_krylov / ADDED_MASS - 1) <= 0.03


@pytest.mark.parametrize("nested", ["", "nested"])
def test_a_spinning_cylinder_turns_its_inside_rigidly_and_feels_a_braking_torque(nested):
    """Spun impulsively at Omega = 2 in fluid at rest: the fluid inside turns with the
    wall (vorticity 2 Omega to 1e-4), the torque brakes the spin, its penalization and
    angular-impulse estimates agree to 1e-3 after the start, there is no force (to
    1e-9 of the torque), and the fluid's circulation stays zero (to 1e-10 of the
    inside's 2 Omega pi R^2). The wall distributions' friction, nu (omega - 2 Omega)
    for a turning wall, gives the penalization's torque within 3% at the end (measured
    1.3%; 26% off without the wall's own 2 Omega). On two nested levels the same (the
    finest at D/64)."""
    run = measure("spinning", nested)
    assert np.allclose(run["inside"], 4.0, rtol=1e-4)
    rows = [r for r in run["rows"] if r["time"] >= 0.05]
    for r in rows:
        torque = r["torque_coefficient"]
        assert torque < 0
        assert abs(r["torque_coefficient_impulse"] / torque - 1) <= 1e-3
        assert max(abs(r["drag_coefficient"]), abs(r["lift_coefficient"])) <= 1e-9 * abs(torque)
        assert abs(r["circulation"]) <= 1e-10 * 2 * 2.0 * math.pi * 0.25
    assert abs(run["friction_torque"] / rows[-1]["torque_coefficient"] - 1) <= 0.03


def test_a_towed_spinning_cylinder_has_one_torque_and_one_lift_by_both_estimates():
    """Spun at Omega = 2 and towed at (-1, 0): the Magnus lift (downwards, -0.72 at
    t = 0.2) and the braking torque (-0.583) by the penalization and by the impulses
    agree, the torque taken about the moving centre: the fixed pivot's torque less
    (c - p) x F (without that shift the impulse torque is -0.438 at t = 0.2, 25% off).
    Measured from t = 0.05: torques within 1.2e-3; lifts within 0.6% of the largest
    (the lift crosses zero near t = 0.06)."""
    rows = [r for r in measure("spinning", "", "towed")["rows"] if r["time"] >= 0.05]
    largest_lift = max(abs(r["lift_coefficient"]) for r in rows)
    assert rows[-1]["lift_coefficient"] < -0.5
    for r in rows:
        torque = r["torque_coefficient"]
        assert torque < 0
        assert abs(r["torque_coefficient_impulse"] / torque - 1) <= 5e-3
        assert abs(r["lift_coefficient_impulse"] - r["lift_coefficient"]) <= 0.01 * largest_lift
