"""The direct mollified Biot-Savart sum (seed Eq. 19) against NumPy and Lamb-Oseen.

K_delta(x) = (-x_2, x_1) / (2 pi |x|^2) (1 - exp(-|x|^2 / delta^2)) is the velocity
of a Gaussian blob of core delta, so one blob's velocity is exactly the Lamb-Oseen
profile u_theta = Gamma / (2 pi r) (1 - exp(-r^2 / delta^2)).
"""

import numpy as np
import pytest

from taichi_mr.velocity.nbody import biot_savart


def _numpy_biot_savart(sources, gamma, targets, core):
    d = targets[:, None, :] - sources[None, :, :]
    r2 = (d**2).sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = gamma[None, :] / (2 * np.pi * r2)
        if core > 0:
            factor = factor * -np.expm1(-r2 / core**2)
    factor = np.where(r2 > 0, factor, 0.0)
    return np.stack([-(factor * d[..., 1]).sum(axis=1), (factor * d[..., 0]).sum(axis=1)],
                    axis=1)


@pytest.mark.parametrize("core", [0.0, 0.05, 0.3])
def test_matches_numpy_direct_sum(core):
    rng = np.random.default_rng(4)
    sources = rng.normal(size=(300, 2))
    gamma = rng.normal(size=300)
    targets = np.concatenate([rng.normal(size=(200, 2)), sources[:10]])  # some coincide
    u = biot_savart(sources, gamma, targets, core=core)
    reference = _numpy_biot_savart(sources, gamma, targets, core)
    # round-off scale: the sum of the magnitudes of the terms
    d = targets[:, None, :] - sources[None, :, :]
    r = np.sqrt((d**2).sum(axis=-1))
    with np.errstate(divide="ignore"):
        magnitude = np.where(r > 0, np.abs(gamma) / (2 * np.pi * r), 0.0).sum(axis=1)
    assert np.all(np.isfinite(u))
    assert np.all(np.abs(u - reference) <= 1e-13 * magnitude[:, None])


def test_single_blob_is_lamb_oseen():
    gamma, core = 2.5, 0.2
    center = np.array([[0.3, -0.7]])
    rng = np.random.default_rng(8)
    r = np.concatenate([np.geomspace(1e-3, 10.0, 60), [core]])
    theta = rng.uniform(0, 2 * np.pi, len(r))
    targets = center + np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1)
    u = biot_savart(center, np.array([gamma]), targets, core=core)
    ut = gamma / (2 * np.pi * r) * -np.expm1(-(r**2) / core**2)
    exact = np.stack([-ut * np.sin(theta), ut * np.cos(theta)], axis=1)
    # 1 - exp(-r^2/delta^2) as written has an absolute error of about eps, which for
    # r << delta is a relative error eps delta^2 / r^2 (Taichi has no expm1): allow
    # that, measured against the point-vortex speed Gamma / (2 pi r)
    eps = np.finfo(float).eps
    bound = 1e-13 * np.abs(ut) + 4 * eps * gamma / (2 * np.pi * r)
    assert np.all(np.abs(u - exact) <= bound[:, None])
    assert np.all(np.abs(u - exact)[r > core] <= 1e-13 * np.abs(ut[r > core, None]))
    # well outside the core the blob is a point vortex
    far = r > 8 * core
    assert np.allclose(np.hypot(u[far, 0], u[far, 1]), gamma / (2 * np.pi * r[far]),
                       rtol=1e-13)
    # the velocity is azimuthal: u . (x - x0) = 0
    radial = ((targets - center) * u).sum(axis=1)
    assert np.all(np.abs(radial) <= 1e-13 * r * np.abs(ut))
    # and the peak of the Lamb-Oseen profile sits at r = 1.1209 core
    rs = np.linspace(0.5, 2.0, 3001) * core
    speed = np.hypot(*biot_savart(center, np.array([gamma]),
                                  center + np.stack([rs, 0 * rs], axis=1), core=core).T)
    assert rs[speed.argmax()] / core == pytest.approx(1.1209, abs=1e-3)


def test_coincident_target_gets_no_self_velocity():
    sources = np.array([[0.0, 0.0], [1.0, 0.0]])
    u = biot_savart(sources, np.array([1.0, 0.0]), sources, core=0.0)
    assert np.array_equal(u[0], [0.0, 0.0])
    assert u[1] == pytest.approx([0.0, 1 / (2 * np.pi)], abs=1e-16)
