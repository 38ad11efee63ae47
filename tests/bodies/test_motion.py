"""Prescribed body motion (taichi_mr/bodies/geometry.py: Motion, RigidBody): the
profiles against quadrature, the placement and wall velocity against each other, and
in flows (child processes, tests/bodies/runs.py) the added mass of an accelerating
cylinder and the rigid rotation a spinning one imposes."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from taichi_mr.bodies.geometry import Motion, Polygon

from .runs import measure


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


def test_an_accelerating_cylinder_feels_its_added_mass():
    """A cylinder ramped from rest at acceleration a = 5 through fluid at rest: in
    potential flow the fluid pushes back with its added mass, F = pi R^2 a (the
    displaced fluid's mass; Lamb, Hydrodynamics, Sec. 68), drag coefficient 2 F =
    7.854; the viscous part, 8 sqrt(nu t / pi) / R of it on a Stokes layer, is below
    0.7% here. Both estimates carry the body's own inertia term: without it they give
    twice the added mass. The penalization's excess falls at first order in the
    spacing (measured +35.5% at D/64 and +18.6% at D/128 in this test; +69.3% at
    D/32 and +9.8% at D/256, 1.9x a halving, extrapolating to +0.1%); the two
    estimates agree to 1e-4."""
    added = 2 * math.pi * 0.25 * 5.0
    runs = measure("accelerating", "64,128")
    excess = {n: run["drag_coefficient"] / added - 1 for n, run in runs.items()}
    for run in runs.values():
        assert abs(run["drag_coefficient_impulse"] / run["drag_coefficient"] - 1) <= 1e-3
    assert 0 < excess["128"] <= 0.25
    assert excess["64"] / excess["128"] >= 1.7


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
