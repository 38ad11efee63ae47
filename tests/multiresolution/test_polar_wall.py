"""The body-fitted polar level on a cylinder's wall: its diffusion against the exact heat
kernel, the wall's flux against the circulation it must add, no-slip, Kelvin's
circulation, and the impulsively started cylinder's drag against Koumoutsakos &
Leonard (1995)."""

import numpy as np
import pytest

from taichi_mr.bodies.references import KOUMOUTSAKOS_LEONARD_RE550
from taichi_mr.errors import SceneError
from taichi_mr.multiresolution.polar_wall import PolarWallLevel

RADIUS, OUTER = 0.5, 1.5


def _level(n: int, viscosity: float = 1 / 550) -> PolarWallLevel:
    return PolarWallLevel((0.0, 0.0), RADIUS, OUTER, (n + 1, 4 * n), viscosity)


def _blob(points, t, viscosity, centre=(0.0, 0.9), core=0.05):
    """A Gaussian of circulation 1 diffused for t: the exact heat kernel's (the wall
    and the outer circle are 3.6 and 5.4 of its final widths away: exp(-13) there)."""
    s2 = core**2 + 4 * viscosity * t
    r2 = ((points - centre) ** 2).sum(axis=-1)
    return np.exp(-r2 / s2) / (np.pi * s2)


def test_the_diffusion_is_the_heat_kernel_at_second_order_whatever_the_stiffness():
    viscosity, dt = 0.01, 0.25         # nu dt / dr^2 = 34 at the wall for n = 64
    sizes, errors = [32, 64, 128], []
    for n in sizes:
        level = _level(n, viscosity)
        start = _blob(level.nodes, 0.0, viscosity)
        end = level.diffuse(start, np.zeros(level.annulus.shape[1]), dt)
        exact = _blob(level.nodes, dt, viscosity)
        errors.append(np.abs(end - exact).max() / exact.max())
    order = -np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    print(f"diffusion errors {np.array(errors)}, order {order:.2f}")
    assert 1.8 < order < 2.3 and errors[-1] < 1e-3


def test_the_wall_flux_adds_its_circulation_and_nothing_else():
    level = _level(32)
    theta = level.annulus.angles
    flux = 0.3 + np.cos(theta) - 0.5 * np.sin(3 * theta)
    dt = 0.02
    after = level.diffuse(np.zeros(level.annulus.shape), flux, dt)
    added = float((after * level.volumes).sum())
    assert abs(added - 0.3 * 2 * np.pi * RADIUS * dt) < 1e-14


def test_an_impulsive_start_keeps_kelvins_circulation_and_removes_the_slip():
    level = _level(32)
    assert np.abs(level.slip(level.omega)).max() == pytest.approx(2.0, rel=1e-3)
    for _ in range(5):
        level.step(0.02)
    scale = float((np.abs(level.omega) * level.volumes).sum())
    assert abs(level.circulation()) < 1e-14 * scale
    slip = np.abs(level.slip(level.omega)).max()
    print(f"slip after 5 steps: {slip:.2e} of the free stream")
    assert slip < 1e-2


def test_the_impulsively_started_cylinder_drags_as_koumoutsakos_and_leonard_found():
    level = _level(64)
    dt, drag = 0.01, []
    previous = level.impulse()
    while level.time < 0.5 - 1e-12:                 # T = U t / R = 1
        level.step(dt)
        impulse = level.impulse()
        drag.append(-(impulse[0] - previous[0]) / dt / (0.5 * 2 * RADIUS))
        previous = impulse
    reference = KOUMOUTSAKOS_LEONARD_RE550[1.0]
    print(f"Cd(T = 1) = {drag[-1]:.4f} against {reference}")
    assert abs(drag[-1] / reference - 1) < 0.05


def test_an_inviscid_polar_wall_level_is_refused():
    with pytest.raises(SceneError, match="viscosity > 0"):
        _level(16, 0.0)
