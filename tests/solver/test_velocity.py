"""The lattice velocity solves against exact velocities."""

import numpy as np
import pytest

from taichi_mr import Simulation


@pytest.mark.parametrize("core_over_h", [4, 6])
def test_freespace_solve_is_spectrally_accurate(core_over_h):
    """Gaussian vortex with core/h >= 4: exact velocity at the nodes to 1e-10."""
    h = 0.05
    scene = {"discretization": {"h": h}, "flow": {"viscosity": 0.0},
             "initial": {"vortex": [{"kind": "gaussian", "core": core_over_h * h,
                                     "center": [0.013, -0.021]}]}}
    with Simulation(scene) as sim:
        x, y, _ = sim.lattice_vorticity()
        points = np.stack([x.ravel(), y.ravel()], axis=1)
        u = sim.velocity_at(points)
        ue, ve = sim.vortices[0].velocity(points[:, 0], points[:, 1])
        exact = np.stack([ue, ve], axis=1)
        err = np.abs(u - exact).max() / np.abs(exact).max()
        print(f"core/h = {core_over_h}: max relative velocity error {err:.2e}")
        assert err < 1e-10


def test_periodic_solve_is_exact_for_taylor_green():
    n = 32
    scene = {"discretization": {"h": 2 * np.pi / n}, "domain": {"kind": "periodic"},
             "initial": {"vortex": [{"kind": "taylor-green", "wavenumber": 2.0}]}}
    with Simulation(scene) as sim:
        x, y, _ = sim.lattice_vorticity()
        points = np.stack([x.ravel(), y.ravel()], axis=1)
        u = sim.velocity_at(points)
        exact = np.stack(sim.vortices[0].velocity(points[:, 0], points[:, 1]), axis=1)
        assert np.abs(u - exact).max() < 1e-12


def test_far_points_use_direct_biot_savart():
    """Points far outside the support get the blob-sum velocity (close to a point vortex)."""
    scene = {"discretization": {"h": 0.05},
             "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.2, "circulation": 2.0}]}}
    with Simulation(scene) as sim:
        far = np.array([[90.0, 0.0], [0.0, -120.0]])
        u = sim.velocity_at(far)
        ue, ve = sim.vortices[0].velocity(far[:, 0], far[:, 1])
        np.testing.assert_allclose(u, np.stack([ue, ve], axis=1), rtol=1e-6, atol=1e-12)
