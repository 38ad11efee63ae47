"""Cheap invariants of the uniform solver: identity, conservation, composition."""

import numpy as np
import pytest

from taichi_mr import SceneError, Simulation
from taichi_mr.lattice import support

ELLIPSE = {"discretization": {"h": 0.05}, "time": {"end": 1.0},
           "initial": {"vortex": [{"kind": "elliptical"}]}}


def test_zero_step_is_identity():
    with Simulation(ELLIPSE) as sim:
        before = sim.model.lattice_vorticity()[2].copy()
        sim.step(dt=0.0)
        after = sim.model.lattice_vorticity()[2]
        assert sim.time == 0.0
        np.testing.assert_array_equal(before, after)


@pytest.mark.parametrize("kernel", ["mp4", "mp6"])
def test_elliptical_vortex_conserves_circulation_and_impulse(kernel):
    scene = {**ELLIPSE, "discretization": {"h": 0.05, "remesh_kernel": kernel}}
    with Simulation(scene) as sim:
        d0 = sim.diagnostics()
        for _ in range(100):
            sim.step()
        d1 = sim.diagnostics()
        gamma0 = d0["circulation"]
        drift = abs(d1["circulation"] + sim.model.released["circulation"] - gamma0) / abs(gamma0)
        print(f"{kernel}: t = {sim.time:.3f}, circulation drift {drift:.2e}")
        assert drift <= 1e-12
        scale = abs(gamma0)          # impulse starts at 0: compare against Gamma * length
        for key, released in (("linear_impulse_x", "moment_y"),
                              ("linear_impulse_y", "moment_x")):
            sign = 1 if key.endswith("x") else -1
            change = d1[key] + sign * sim.model.released[released] - d0[key]
            assert abs(change) / scale <= 1e-12, (key, change)
        assert sim.time > 0.5        # the vortex really rotated


def test_inviscid_scene_builds_no_diffusion():
    with Simulation(ELLIPSE) as sim:
        assert sim.model.diffusion is None
    viscous = {**ELLIPSE, "flow": {"viscosity": 1e-3}}
    with Simulation(viscous) as sim:
        assert sim.model.diffusion is not None


def test_run_hits_end_time_exactly():
    scene = {**ELLIPSE, "time": {"end": 0.137}}
    with Simulation(scene) as sim:
        sim.run()
        assert sim.time == 0.137
        assert sim.step_count >= 2


def test_support_follows_vorticity_and_releases_quiet_blocks():
    scene = {"discretization": {"h": 0.05, "support_threshold": 1e-6},
             "time": {"end": 2.0},
             "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.2,
                                     "center": [0.0, 0.5], "circulation": 1.0},
                                    {"kind": "lamb-oseen", "core": 0.2,
                                     "center": [0.0, -0.5], "circulation": -1.0}]}}
    with Simulation(scene) as sim:
        x0 = sim.diagnostics()["linear_impulse_x"]
        blocks0 = support.active_block_count(sim.model.level)
        sim.run()
        d = sim.diagnostics()
        # the pair travels in -x (impulse along x is conserved), support stays bounded
        assert support.active_block_count(sim.model.level) <= 3 * blocks0
        assert abs(d["linear_impulse_x"] - x0) / abs(x0) < 1e-3
        assert sim.model.released["blocks"] > 0


@pytest.mark.parametrize("override, word", [
    ({"discretization": {"h": -0.1}}, "discretization.h"),
    ({"flow": {"viscosity": -1.0}}, "flow.viscosity"),
    ({"discretization": {"h": 0.1, "remesh_kernel": "mp5"}}, "remesh_kernel"),
    ({"time": {"scheme": "rk9"}}, "time.scheme"),
])
def test_bad_parameters_name_themselves(override, word):
    scene = {**ELLIPSE, **override}
    with pytest.raises(SceneError, match=word.replace(".", r"\.")) as info:
        Simulation(scene)
    assert "\n" not in str(info.value)


def test_periodic_scene_refuses_non_periodic_vorticity():
    scene = {"discretization": {"h": 0.1}, "domain": {"kind": "periodic", "size": [2.0, 2.0]},
             "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.5}]}}
    with pytest.raises(SceneError, match="not periodic"):
        Simulation(scene)


def test_space_filling_vortex_needs_periodic_domain():
    scene = {"discretization": {"h": 0.1}, "initial": {"vortex": [{"kind": "taylor-green"}]}}
    with pytest.raises(SceneError, match="periodic"):
        Simulation(scene)


def test_nan_stops_the_run_with_a_clear_message():
    from taichi_mr import NumericalError
    with Simulation(ELLIPSE) as sim:
        sim.step()
        i0, j0, _, _ = sim.model.support_box()
        x, y, omega = sim.model.lattice_vorticity()
        a, b = np.unravel_index(np.argmax(omega), omega.shape)
        sim.model.level.omega[int(i0 + a), int(j0 + b)] = float("nan")
        with pytest.raises(NumericalError, match="NaN|non-finite") as info:
            sim.run(until=0.5)
        assert "\n" not in str(info.value)


def test_diagnostics_have_the_contract_names():
    names = {"time", "step", "dt", "particles", "circulation", "linear_impulse_x",
             "linear_impulse_y", "angular_impulse", "enstrophy", "energy",
             "max_vorticity", "min_vorticity", "aspect_ratio", "effective_viscosity"}
    with Simulation(ELLIPSE) as sim:
        d0 = sim.diagnostics()
        assert names <= set(d0)
        assert d0["aspect_ratio"] == pytest.approx(2.0, rel=2e-2)
        sim.run(until=0.2)
        d1 = sim.diagnostics()
        assert abs(d1["energy"] - d0["energy"]) / abs(d0["energy"]) < 1e-3
        assert d1["aspect_ratio"] < d0["aspect_ratio"]


def test_support_dilation_and_full_activation_activate_blocks():
    from taichi_mr.lattice.level import Level
    level = Level(0.1, (0.0, 0.0), (512, 512))
    try:
        support.write_dense(level, np.ones((1, 1)), 200, 200)
        assert support.active_block_count(level) == 1
        support.dilate_support(level)
        assert support.active_block_count(level) == 9
        support.activate_all_blocks(level)
        assert support.active_block_count(level) == level.blocks[0] * level.blocks[1]
    finally:
        level.close()


def test_a_box_replaces_the_vorticity_and_support_block_by_block():
    """The blocks a box touches take its values where they hold any (NaN included),
    0 on their nodes outside it; blocks it leaves empty are freed."""
    from taichi_mr.lattice.level import Level
    level = Level(0.1, (0.0, 0.0), (128, 128), block=16)
    try:
        support.write_dense(level, np.ones((40, 40)), 30, 30)     # blocks 1..4 per axis
        assert support.active_block_count(level) == 16
        box = np.zeros((50, 50))            # nodes 20..69: blocks 1..4 per axis
        box[45, 2] = 2.0                    # node (65, 22): block (4, 1)
        box[0, 49] = np.nan                 # node (20, 69): block (1, 4)
        support.replace_from_box(level, box, 20, 20)
        b0, c0, flags = support.active_block_map(level)
        assert (b0, c0) == (1, 1) and np.argwhere(flags).tolist() == [[0, 3], [3, 0]]
        values = support.read_dense(level, 0, 0, 128, 128)
        assert values[65, 22] == 2.0 and np.isnan(values[20, 69])
        held = np.isfinite(values) & (values != 0)
        assert np.argwhere(held).tolist() == [[65, 22]]
    finally:
        level.close()


def test_aspect_ratio_is_independent_of_the_sign_of_the_vorticity():
    from taichi_mr.diagnostics import aspect_ratio
    assert aspect_ratio(4.0, 0.0, 1.0) == pytest.approx(2.0)
    assert aspect_ratio(-4.0, 0.0, -1.0) == pytest.approx(2.0)
    assert np.isnan(aspect_ratio(1.0, 0.0, -1.0))
