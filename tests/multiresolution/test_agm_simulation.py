"""The 2D adaptive global map (mode "agm"): the map, conservation, checkpoints, errors."""

import logging
import math

import numpy as np
import pytest

from taichi_mr import SceneError, Simulation, load_scene
from taichi_mr.models.agm import AdaptiveModel
from taichi_mr.multiresolution.adaptive_map import AdaptiveMap, MapAdaptation, MapGuard

log = logging.getLogger(__name__)

# A Lamb-Oseen vortex of core 0.2 in [-1.5, 1.5]^2 on 32 x 32 particles, map of 8 cells.
SCENE = "lamb-oseen-mapped"
AGM = {"multiresolution.mode": "agm", "discretization.h": 3 / 32, "velocity.solver": "direct",
       "multiresolution.agm.cells": 8, "multiresolution.agm.alpha": 2.0,
       "multiresolution.agm.smoothing": 1,
       "multiresolution.agm.relaxation_time": 0.05, "time.end": 0.2}


def _wavy_2d() -> AdaptiveMap:
    amap = AdaptiveMap([(-1, 1), (-1, 1)], [8, 8])
    c = amap.coefficients.copy()
    x, y = c[..., 0].copy(), c[..., 1].copy()
    c[..., 0] += 0.04 * np.sin(np.pi * x) * np.cos(np.pi * y)
    c[..., 1] += 0.04 * np.sin(2 * np.pi * x) * np.sin(np.pi * y)
    return amap.with_coefficients(c)


def test_the_2d_inverse_undoes_the_map():
    amap = _wavy_2d()
    rng = np.random.default_rng(3)
    xh = rng.uniform(-1, 1, (500, 2))
    assert np.abs(amap.inverse(amap.forward(xh)) - xh).max() < 1e-12
    outside = np.array([[1.5, 0.0], [-0.2, -3.0]])        # no preimage: returned as given
    assert np.array_equal(amap.inverse(outside), outside)


def test_line_equidistribution_of_a_separable_monitor_matches_the_1d_step():
    """A monitor of x alone: every x-line gets the 1D de Boor targets, y stays put."""
    adaptation = MapAdaptation(alpha=5.0, smoothing=0, max_ratio=1e9)
    square, line = AdaptiveMap([(-1, 1), (-1, 1)], [8, 8]), AdaptiveMap([(-1, 1)], [8])

    def monitor(ux):
        return adaptation.monitor_values(ux, 0 * ux)

    def slope(x):
        return -10 * x * np.exp(-5 * x**2)

    target = adaptation.line_target(square, lambda xh: monitor(slope(xh[..., 0])), 256)
    x = np.linspace(-1, 1, 8 * 256 + 1)
    expected = adaptation.target(line, x, monitor(slope(x)))[1:-1, 0]
    assert np.abs(target[1:-1, 1:-1, 0] - expected[:, None]).max() < 1e-12
    assert np.abs(target[..., 1] - square.coefficients[..., 1]).max() < 1e-13
    assert np.diff(expected).min() < 0.8 * np.diff(expected).max()     # it did move


def test_the_2d_guard_finds_a_fold():
    amap = AdaptiveMap([(-1, 1), (-1, 1)], [8, 8])
    xh = np.stack(np.meshgrid(*[np.linspace(-1, 1, 33)] * 2, indexing="ij"), axis=-1)
    assert MapGuard().violation(amap, xh) is None
    folded = amap.coefficients.copy()
    folded[5, 4, 0] = folded[3, 4, 0] - 0.1          # node 5 jumps behind node 3
    assert "not positive" in MapGuard().violation(amap.with_coefficients(folded), xh)


def test_the_2d_guard_bounds_the_aspect_ratio_of_a_shear():
    """x = x_hat + 0.9 y_hat keeps det DF = 1 (no stretch, no grading) but shears the
    particles: singular values of [[1, 0.9], [0, 1]] have ratio 2.39. (Sampled where
    no spline reaches a wall node, whose wall rules undo the shear.)"""
    amap = AdaptiveMap([(-1, 1), (-1, 1)], [8, 8])
    sheared = amap.coefficients.copy()
    sheared[..., 0] += 0.9 * sheared[..., 1]
    xh = np.stack(np.meshgrid(*[np.linspace(-0.25, 0.25, 9)] * 2, indexing="ij"), axis=-1)
    assert MapGuard(max_aspect=2.4).violation(amap.with_coefficients(sheared), xh) is None
    why = MapGuard(max_aspect=2.35).violation(amap.with_coefficients(sheared), xh)
    assert "aspect ratio 2.39" in why


def test_the_map_crowds_the_particles_at_the_core():
    with Simulation(load_scene(SCENE, AGM)) as sim:
        assert isinstance(sim.model, AdaptiveModel)
        scale = np.sqrt(sim.model.solver.map.determinant(sim.model.solver.reference))
        core = scale[np.linalg.norm(sim.model.solver.nodes, axis=-1) < 0.3].min()
        log.info("local map scale: smallest at the core %.3f, stretch %.2f", core,
                 sim.model.map_stretch())
        assert core < 0.6 and sim.model.map_stretch() > 2


def test_circulation_is_conserved_through_adaptation_and_reinitialisation():
    with Simulation(load_scene(SCENE, AGM)) as sim:
        before = sim.diagnostics()["circulation"]
        for _ in range(3):
            sim.step()
        sim.model.solver.reinitialise()
        for _ in range(3):
            sim.step()
        after = sim.diagnostics()
        assert after["map_reinitialisations"] == 1
        drift = abs(after["circulation"] + after["released_circulation"] - before) / before
        log.info("circulation drift %.2e over 6 steps and one re-initialisation", drift)
        assert drift < 1e-12


def test_a_map_that_follows_the_flow_is_reinitialised_by_the_guard():
    """Nodes that follow the flow (beta = 1) wind the map up until the stretch bound,
    set 0.5% above the fresh map's, is crossed; the particles then go to a fresh map."""
    scene = load_scene(SCENE, {**AGM, "multiresolution.agm.flow_fraction": 1.0,
                               "multiresolution.agm.relaxation_time": 1.0,
                               "time.end": 0.4})
    with Simulation(scene) as sim:
        before = sim.diagnostics()["circulation"]
        sim.model.solver.guard = MapGuard(max_stretch=1.005 * sim.model.map_stretch())
        sim.run()
        after = sim.diagnostics()
        log.info("re-initialisations %d in %d steps, stretch %.3f",
                 after["map_reinitialisations"], sim.step_count, after["map_stretch"])
        assert after["map_reinitialisations"] >= 1
        assert after["map_stretch"] <= sim.model.solver.guard.max_stretch
        assert abs(after["circulation"] + after["released_circulation"] - before) < 1e-12


def test_the_time_step_respects_the_relaxation_rate():
    with Simulation(load_scene(SCENE, {**AGM, "multiresolution.agm.relaxation_time": 1e-3})) as sim:
        assert sim.stable_dt() == pytest.approx(0.25 * 1e-3)


@pytest.mark.parametrize("overrides, words", [
    ({"multiresolution.agm.cells": 3}, "must be >= 4"),
    ({"multiresolution.agm.cells": 20}, "at least 2 particle cells per map cell"),
    ({"multiresolution.agm.max_ratio": 30.0}, "must be below the guard's max_stretch"),
    ({"multiresolution.agm.alpha": 40.0, "multiresolution.agm.smoothing": 0,
      "multiresolution.agm.max_ratio": 15.0}, "break the map guard at the start"),
    ({"multiresolution.agm.monitor": "hessian"}, "multiresolution.agm.monitor"),
    ({"multiresolution.agm.relaxation_time": 0.0}, "relaxation_time must be > 0"),
    ({"multiresolution.agm.max_aspect": 0.5}, "max_aspect must be >= 1"),
    ({"multiresolution.agm.flow_fraction": 1.0, "multiresolution.agm.relaxation_time": 10.0,
      "time.dt": 2.0}, "break the map guard in the first step"),
])
def test_bad_input_is_refused_in_one_sentence(overrides, words):
    with pytest.raises(SceneError, match=words) as error:
        Simulation(load_scene(SCENE, {**AGM, **overrides}))
    assert "\n" not in str(error.value)


def test_inviscid_run_keeps_the_lamb_oseen_vortex_close_to_steady():
    scene = load_scene(SCENE, {**AGM, "flow.viscosity": 0.0})
    with Simulation(scene) as sim:
        start = sim.vorticity_at(np.array([[0.0, 0.0], [0.15, 0.0]]))
        sim.run()
        end = sim.vorticity_at(np.array([[0.0, 0.0], [0.15, 0.0]]))
        change = np.abs(end - start).max() / start[0]
        log.info("inviscid Lamb-Oseen to t = 0.2: max change of omega at two points %.2e",
                 change)
        assert math.isfinite(change) and change < 0.02
