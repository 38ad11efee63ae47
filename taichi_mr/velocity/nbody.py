"""Direct mollified Biot-Savart sum (seed Eq. 19), in Taichi: the O(N M) reference.

u(x) = sum_q Gamma_q K_delta(x - x_q), K_delta(x) = (-x_2, x_1) / (2 pi |x|^2)
(1 - exp(-|x|^2 / delta^2)): the velocity of Gaussian blobs of core delta. With
delta -> 0 it is the point-vortex sum.
"""


import math

import numpy as np
import taichi as ti


@ti.kernel
def _biot_savart(sources: ti.types.ndarray(), gamma: ti.types.ndarray(),
                 targets: ti.types.ndarray(), out: ti.types.ndarray(), delta2: ti.f64):
    for t in range(targets.shape[0]):
        u = 0.0
        v = 0.0
        for s in range(sources.shape[0]):
            dx = targets[t, 0] - sources[s, 0]
            dy = targets[t, 1] - sources[s, 1]
            r2 = dx * dx + dy * dy
            if r2 > 0:
                factor = gamma[s] / (2 * math.pi * r2)
                if delta2 > 0:
                    factor *= 1 - ti.exp(-r2 / delta2)
                u -= factor * dy
                v += factor * dx
        out[t, 0] = u
        out[t, 1] = v


def biot_savart(sources: np.ndarray, circulations: np.ndarray, targets: np.ndarray,
                core: float = 0.0) -> np.ndarray:
    """Velocity (m, 2) at ``targets`` of blobs at ``sources`` with core ``core``."""
    sources = np.ascontiguousarray(sources, dtype=np.float64).reshape(-1, 2)
    targets = np.ascontiguousarray(targets, dtype=np.float64).reshape(-1, 2)
    gamma = np.ascontiguousarray(circulations, dtype=np.float64).ravel()
    out = np.zeros((len(targets), 2))
    _biot_savart(sources, gamma, targets, out, float(core) ** 2)
    return out
