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

from .lattice.support import active_node_bounds


@ti.kernel
def _moment_rows(pointer: ti.template(), omega: ti.template(), block: ti.template(),
                 ic: ti.i32, jc: ti.i32, b0: ti.i32, c0: ti.i32, c1: ti.i32,
                 rows: ti.types.ndarray()):
    # one row of blocks per iteration, its blocks and nodes summed serially in index
    # order: no atomics (per node, adds from both threads into the same numbers cost
    # 40 ms a call at 1.6e5 nodes) and the same sums whatever the threads
    for r in range(rows.shape[0]):
        sums = ti.Vector([0.0] * 7, ti.f64)
        largest = -ti.math.inf
        smallest = ti.math.inf
        count = 0.0
        for bj in range(c0, c1):
            if ti.is_active(pointer, [b0 + r, bj]):
                count += block * block
                for a, b in ti.ndrange(block, block):
                    i = (b0 + r) * block + a
                    j = bj * block + b
                    w = ti.cast(omega[i, j], ti.f64)
                    x = ti.cast(i - ic, ti.f64)
                    y = ti.cast(j - jc, ti.f64)
                    sums += ti.Vector([w, w * x, w * y, w * x * x, w * x * y, w * y * y,
                                       w * w])
                    largest = ti.max(largest, w)
                    smallest = ti.min(smallest, w)
        for k in ti.static(range(7)):
            rows[r, k] = sums[k]
        rows[r, 7] = largest
        rows[r, 8] = smallest
        rows[r, 9] = count


def combine_index_moments(world, moments: np.ndarray) -> np.ndarray:
    """The index moments of the ranks' parts of a level combined: sums summed, the
    largest and smallest value reduced."""
    return np.concatenate([world.sum(moments[:7]), [world.max(moments[7]),
                                                    world.min(moments[8]),
                                                    world.sum(moments[9])]])


def _index_moments(level) -> np.ndarray:
    """(sum w, w i, w j, w i^2, w i j, w j^2, w^2, max w, min w, nodes) in index
    units about the lattice centre, summed in a fixed order."""
    bounds = active_node_bounds(level)
    if bounds is None:
        return np.array([0.0] * 7 + [-np.inf, np.inf, 0.0])
    b0, c0, b1, c1 = (x // level.block for x in bounds)
    rows = np.zeros((b1 - b0, 10))
    _moment_rows(level.storage.pointer, level.omega, level.block, level.shape[0] // 2,
                 level.shape[1] // 2, b0, c0, c1, rows)
    return np.concatenate([rows[:, :7].sum(axis=0), [rows[:, 7].max(), rows[:, 8].min(),
                                                      rows[:, 9].sum()]])


def level_moments(level, combine=None) -> dict:
    """Physical moments of the level's vorticity (see the module docstring);
    ``combine`` maps the index moments of :func:`_index_moments` to those of the whole
    field where ranks hold parts of the level (:func:`combine_index_moments`)."""
    ic, jc = level.shape[0] // 2, level.shape[1] // 2
    raw = _index_moments(level)
    m0, ma, mb, maa, mab, mbb, ens, wmax, wmin, count = (
        float(x) for x in (raw if combine is None else combine(raw)))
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


def summed_moments(levels) -> dict:
    """Circulation, linear impulse and int |x|^2 omega of the particles of all
    ``levels`` (nested levels: the moments every transfer between them keeps)."""
    moments = [level_moments(level) for level in levels]
    return {key: sum(m[key] for m in moments)
            for key in ("circulation", "linear_impulse_x", "linear_impulse_y",
                        "angular_impulse")}


def dense_moments(values: np.ndarray, h: float, x0: float, y0: float) -> dict:
    """The moments of :func:`level_moments` for vorticity ``values`` sampled on the
    nodes (x0 + a h, y0 + b h) of a dense array (the composite field of a hierarchy)."""
    a = np.arange(values.shape[0]) - values.shape[0] // 2
    b = np.arange(values.shape[1]) - values.shape[1] // 2
    xc0 = x0 + (values.shape[0] // 2) * h
    yc0 = y0 + (values.shape[1] // 2) * h
    area = h * h
    rows = values.sum(axis=1)
    cols = values.sum(axis=0)
    m0 = rows.sum()
    ma, mb = (rows * a).sum(), (cols * b).sum()
    maa, mbb = (rows * a * a).sum(), (cols * b * b).sum()
    mab = (a[:, None] * values * b[None, :]).sum()
    gamma = m0 * area
    dx, dy = h * ma * area, h * mb * area
    cxx, cxy, cyy = h * h * maa * area, h * h * mab * area, h * h * mbb * area
    if gamma != 0:
        j20, j11, j02 = cxx - dx * dx / gamma, cxy - dx * dy / gamma, cyy - dy * dy / gamma
    else:
        j20 = j11 = j02 = math.nan
    return {
        "circulation": gamma,
        "linear_impulse_x": (yc0 * m0 * area + dy),
        "linear_impulse_y": -(xc0 * m0 * area + dx),
        "angular_impulse": cxx + cyy + 2 * (xc0 * dx + yc0 * dy) + (xc0**2 + yc0**2) * gamma,
        "enstrophy": float((values * values).sum()) * area,
        "max_vorticity": float(values.max()) if values.size else 0.0,
        "min_vorticity": float(values.min()) if values.size else 0.0,
        "J20": j20, "J11": j11, "J02": j02,
    }


def effective_reynolds_number(gamma: float, nu_eff: float) -> float:
    """Re_eff = |Gamma| / nu_eff (Koumoutsakos 1997); inf where nu_eff <= 0 (no spreading
    of the second moment has been measured yet)."""
    if not nu_eff > 0:
        return math.inf
    return abs(gamma) / nu_eff


def local_maximum(times, values, start: float, stop: float):
    """(time, value) of the largest interior local maximum of ``values`` over
    ``start <= t <= stop``; None when the series has none there."""
    t = np.asarray(times, dtype=float)
    v = np.asarray(values, dtype=float)
    inner = np.flatnonzero((v[1:-1] > v[:-2]) & (v[1:-1] >= v[2:])) + 1
    inner = inner[(t[inner] >= start) & (t[inner] <= stop)]
    if not len(inner):
        return None
    k = inner[np.argmax(v[inner])]
    return float(t[k]), float(v[k])


def vorticity_diagnostics(particles: int, m: dict, energy: float, released: float,
                          substeps: int) -> dict:
    """The diagnostics every vorticity model reports (DESIGN contract names, in the order
    of the run's CSV), from its particle count, its moments ``m`` (as
    :func:`level_moments` gives them), its energy, the circulation released so far and
    the PSE sub-steps of the last step."""
    return {
        "particles": particles,
        "circulation": m["circulation"],
        "linear_impulse_x": m["linear_impulse_x"],
        "linear_impulse_y": m["linear_impulse_y"],
        "angular_impulse": m["angular_impulse"],
        "enstrophy": m["enstrophy"],
        "energy": energy,
        "max_vorticity": m["max_vorticity"],
        "min_vorticity": m["min_vorticity"],
        "released_circulation": released,
        "diffusion_substeps": substeps,
    }


def elliptical_diagnostics(m: dict, initial: dict, t: float) -> dict:
    """``aspect_ratio`` and ``effective_viscosity`` of the elliptical vortex benchmark
    (Koumoutsakos 1997) from the moments at time t and at the start."""
    return {"aspect_ratio": aspect_ratio(m["J20"], m["J11"], m["J02"]),
            "effective_viscosity": effective_viscosity(
                m["J20"] + m["J02"], initial["J20"] + initial["J02"], m["circulation"], t)}
