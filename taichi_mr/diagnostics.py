"""Diagnostics of a level: moments, conserved quantities, aspect ratio, effective viscosity.

Moments are summed in index units about the lattice centre (to keep the sums well
conditioned) and converted to physical units:

- circulation Gamma = int omega; linear impulse (int y omega, -int x omega);
  angular impulse int |x|^2 omega; enstrophy int omega^2;
- the second moments about the centroid, J_mn = int omega (x - xc)^m (y - yc)^n, give
  J = J20 + J02, D = J20 - J02, R^2 = D^2 + 4 J11^2 and the effective aspect ratio
  lambda = sqrt((J + R) / (J - R)) of an elliptical vortex (Koumoutsakos 1997), and
  nu_eff = (J(t) - J(0)) / (4 Gamma t).
"""


import math

import numpy as np
import taichi as ti


@ti.kernel
def _moments(omega: ti.template(), ic: ti.i32, jc: ti.i32, out: ti.types.ndarray()):
    for i, j in omega:
        w = ti.cast(omega[i, j], ti.f64)
        a = ti.cast(i - ic, ti.f64)
        b = ti.cast(j - jc, ti.f64)
        out[0] += w
        out[1] += w * a
        out[2] += w * b
        out[3] += w * a * a
        out[4] += w * a * b
        out[5] += w * b * b
        out[6] += w * w
        ti.atomic_max(out[7], w)
        ti.atomic_min(out[8], w)
        out[9] += 1.0


def level_moments(level) -> dict:
    """Physical moments of the level's vorticity (see the module docstring)."""
    ic, jc = level.shape[0] // 2, level.shape[1] // 2
    out = np.zeros(10)
    out[7], out[8] = -np.inf, np.inf
    _moments(level.omega, ic, jc, out)
    m0, ma, mb, maa, mab, mbb, ens, wmax, wmin, count = (float(x) for x in out)
    h = level.h
    area = h * h
    xc0 = level.origin[0] + ic * h
    yc0 = level.origin[1] + jc * h
    gamma = m0 * area
    sx = (xc0 * m0 + h * ma) * area            # int x omega
    sy = (yc0 * m0 + h * mb) * area
    # second moments about the lattice centre, then about the centroid
    cxx = h * h * maa * area
    cxy = h * h * mab * area
    cyy = h * h * mbb * area
    dx = h * ma * area                         # int (x - xc0) omega
    dy = h * mb * area
    if gamma != 0:
        j20 = cxx - dx * dx / gamma
        j11 = cxy - dx * dy / gamma
        j02 = cyy - dy * dy / gamma
    else:
        j20 = j11 = j02 = math.nan
    second = cxx + cyy + 2 * (xc0 * dx + yc0 * dy) + (xc0**2 + yc0**2) * gamma
    return {
        "circulation": gamma,
        "linear_impulse_x": sy,
        "linear_impulse_y": -sx,
        "angular_impulse": second,
        "enstrophy": ens * area,
        "max_vorticity": wmax if count else 0.0,
        "min_vorticity": wmin if count else 0.0,
        "nodes": int(count),
        "J20": j20, "J11": j11, "J02": j02,
    }


def aspect_ratio(j20: float, j11: float, j02: float) -> float:
    """Effective aspect ratio lambda from the centroid second moments.

    The moments carry the sign of the circulation, so |J| is used. When R >= |J| (only
    possible for vorticity of both signs) the moments describe no ellipse and the
    aspect ratio is NaN.
    """
    J = abs(j20 + j02)
    R = math.sqrt((j20 - j02) ** 2 + 4 * j11**2)
    if not J - R > 0:
        return math.nan
    return math.sqrt((J + R) / (J - R))


def effective_viscosity(J: float, J0: float, gamma: float, t: float) -> float:
    """nu_eff = (J(t) - J(0)) / (4 Gamma t); 0 at t = 0."""
    if t <= 0 or gamma == 0:
        return 0.0
    return (J - J0) / (4 * gamma * t)
