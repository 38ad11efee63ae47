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
        x, y, _ = sim.model.lattice_vorticity()
        points = np.stack([x.ravel(), y.ravel()], axis=1)
        u = sim.velocity_at(points)
        ue, ve = sim.model.vortices[0].velocity(points[:, 0], points[:, 1])
        exact = np.stack([ue, ve], axis=1)
        err = np.abs(u - exact).max() / np.abs(exact).max()
        print(f"core/h = {core_over_h}: max relative velocity error {err:.2e}")
        assert err < 1e-10


def test_kernel_quadrants_are_the_inverse_transform_of_the_truncated_kernel():
    """The cosine/sine-transform quadrants equal the full inverse DFT of G_L^ (and of
    its derivatives) on the same periodic grid, and one L serves every box whose
    diagonal it exceeds: the solves of two box shapes under one L agree with the
    solve of the box that holds them both."""
    import scipy.fft as sfft

    from taichi_mr.velocity.freespace import (FreeSpaceSolver, quadrant_kernels,
                                              truncated_green_hat)
    h, span = 0.1, 45
    quadrants = quadrant_kernels(h, span)
    period = 2 * sfft.next_fast_len(span + 1, real=True)
    kx = 2 * np.pi * sfft.fftfreq(period, d=h)[:, None]
    ky = 2 * np.pi * sfft.rfftfreq(period, d=h)[None, :]
    ghat = truncated_green_hat(np.hypot(kx, ky), span * h)
    ikx, iky = 1j * kx, 1j * ky
    ikx[period // 2] = 0.0
    iky[:, -1] = 0.0
    full = {"psi": ghat, "u": iky * ghat, "v": -ikx * ghat}
    for name, spectrum in full.items():
        spatial = sfft.irfft2(spectrum, s=(period, period))[:span + 1, :span + 1]
        scale = np.abs(spatial).max()
        assert np.abs(quadrants[name] - spatial).max() <= 1e-13 * scale, name
    assert np.abs(quadrants["u"][:, 0]).max() == 0 and np.abs(quadrants["v"][0]).max() == 0

    rng = np.random.default_rng(3)
    omega = rng.normal(size=(20, 12))
    solver = FreeSpaceSolver(h)
    big = solver.workspace(40, 24)
    big[5:25, 7:19] = omega
    u_big = solver.velocity(big, 40, 24)[0][5:25, 7:19].copy()
    small = solver.workspace(20, 12)
    small[:] = omega
    u_small = solver.velocity(small, 20, 12)[0][:20, :12]
    assert np.abs(u_small - u_big).max() <= 1e-12 * np.abs(u_big).max()


def test_periodic_solve_is_exact_for_taylor_green():
    n = 32
    scene = {"discretization": {"h": 2 * np.pi / n}, "domain": {"kind": "periodic"},
             "initial": {"vortex": [{"kind": "taylor-green", "wavenumber": 2.0}]}}
    with Simulation(scene) as sim:
        x, y, _ = sim.model.lattice_vorticity()
        points = np.stack([x.ravel(), y.ravel()], axis=1)
        u = sim.velocity_at(points)
        exact = np.stack(sim.model.vortices[0].velocity(points[:, 0], points[:, 1]), axis=1)
        assert np.abs(u - exact).max() < 1e-12


def test_far_points_get_the_blob_sum():
    """Points far outside the support get the blobs' velocity by the FMM (close to a
    point vortex's)."""
    scene = {"discretization": {"h": 0.05},
             "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.2, "circulation": 2.0}]}}
    with Simulation(scene) as sim:
        far = np.array([[90.0, 0.0], [0.0, -120.0]])
        u = sim.velocity_at(far)
        ue, ve = sim.model.vortices[0].velocity(far[:, 0], far[:, 1])
        np.testing.assert_allclose(u, np.stack([ue, ve], axis=1), rtol=1e-6, atol=1e-12)
