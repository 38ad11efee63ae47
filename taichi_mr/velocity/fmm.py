"""Velocity of Gaussian blobs at scattered points: a point-vortex sum plus a local correction.

The velocity of blobs of circulation Gamma_q and core delta_q (seed Eqs. 19, 29),

    u(x) = sum_q Gamma_q K(x - x_q) (1 - exp(-|x - x_q|^2 / delta_q^2)),
    K(x) = (-x_2, x_1) / (2 pi |x|^2),

is split into the point-vortex sum sum_q Gamma_q K(x - x_q), which a far-field
method evaluates, and the mollifier correction -sum_q Gamma_q K exp(-r^2 / delta_q^2),
which is local: it is dropped beyond r = kappa delta_q, kappa = sqrt(ln(1 / tol)) + 1
(there exp(-kappa^2) < tol / e^2), and summed over cell lists by a Taichi kernel.
The cores may differ per source, as on a mapped level (delta_q proportional to the
particle size), so the same correction serves every summation:

- ``"direct"``: the O(N M) Taichi sum of :mod:`taichi_mr.velocity.nbody` (the
  reference; the correction is then taken to round-off);
- ``"fmm"``: the 2D Laplace FMM of pyfmmlib (``lfmm2dparttarg``, complex charges,
  phi = sum_q c_q log|x - x_q|, gradient returned), with Gamma_q as charges:
  u = -d_y phi / (2 pi), v = d_x phi / (2 pi). Its precision flag iprec = -2..5
  promises tolerances 0.5, 0.05, 5e-3, 5e-4, 5e-7, 5e-10, 5e-13, 5e-15; a requested
  relative accuracy picks the coarsest flag whose tolerance is below it, and an
  accuracy outside [5e-15, 0.5] is refused. The achieved error (max |u - u_direct| /
  max |u_direct|, two to four decades below the flag's tolerance) is measured in
  tests/velocity/test_fmm.py and docs/mappings.md.
"""


import math

import numpy as np
import pyfmmlib
import taichi as ti

from ..errors import SceneError
from .nbody import biot_savart

VELOCITY_METHODS = ("direct", "fmm")
FMM_TOLERANCES = {-2: 0.5, -1: 0.05, 0: 5e-3, 1: 5e-4, 2: 5e-7, 3: 5e-10, 4: 5e-13, 5: 5e-15}
ROUND_OFF = 1e-16


def fmm_precision(accuracy: float) -> int:
    """The pyfmmlib precision flag for a relative ``accuracy`` (SceneError outside its range)."""
    finest, coarsest = min(FMM_TOLERANCES.values()), max(FMM_TOLERANCES.values())
    if not (isinstance(accuracy, (int, float)) and finest <= accuracy <= coarsest):
        raise SceneError(
            f"FMM accuracy must lie in [{finest:g}, {coarsest:g}], the range pyfmmlib "
            f"offers, not {accuracy!r}.")
    return min(flag for flag, tol in FMM_TOLERANCES.items() if tol <= accuracy)


def correction_radius(accuracy: float) -> float:
    """kappa: the mollifier correction is dropped beyond kappa cores."""
    return math.sqrt(math.log(1.0 / accuracy)) + 1.0


def _fmm_gradient(sources, circulations, targets, flag):
    """grad phi at the targets (or at the sources when targets is None), (m, 2)."""
    n = len(sources)
    at_sources = targets is None
    tgt = np.zeros((2, 1)) if at_sources else np.ascontiguousarray(targets.T)
    m = tgt.shape[1]
    out = pyfmmlib.lfmm2dparttarg(
        iprec=flag, source=np.ascontiguousarray(sources.T), ifcharge=1,
        charge=circulations.astype(complex), ifdipole=0, dipstr=np.zeros(n, complex),
        dipvec=np.zeros((2, n)), ifpot=0, iffld=int(at_sources), ifhess=0, ntarget=m,
        target=tgt, ifpottarg=0, pottarg=np.zeros(m, complex),
        iffldtarg=int(not at_sources), fldtarg=np.zeros((2, m), complex), ifhesstarg=0,
        hesstarg=np.zeros((3, m), complex))
    if out[0] != 0:
        raise RuntimeError(f"pyfmmlib lfmm2dparttarg failed with ier = {out[0]}")
    field = out[2] if at_sources else out[5]
    return field.real.T


def point_vortex_velocity(sources, circulations, targets=None, method: str = "fmm",
                          accuracy: float = 1e-10):
    """Velocity (m, 2) of point vortices; at the sources (self excluded) if targets is None."""
    if method == "direct":
        return biot_savart(sources, circulations, sources if targets is None else targets)
    if method != "fmm":
        raise SceneError(f"unknown velocity method {method!r}; known: "
                         f"{', '.join(VELOCITY_METHODS)}.")
    grad = _fmm_gradient(sources, circulations, targets, fmm_precision(accuracy))
    u = np.stack([-grad[:, 1], grad[:, 0]], axis=1) / (2 * math.pi)
    bad = ~np.all(np.isfinite(u), axis=1)     # a target on a source: no self-velocity
    if bad.any():
        u[bad] = biot_savart(sources, circulations, targets[bad])
    return u


@ti.kernel
def _correction(points: ti.types.ndarray(), sources: ti.types.ndarray(),
                gamma: ti.types.ndarray(), cores: ti.types.ndarray(),
                starts: ti.types.ndarray(), origin_x: ti.f64, origin_y: ti.f64,
                cell: ti.f64, kappa: ti.f64, out: ti.types.ndarray()):
    """Add to ``out`` the correction of the sources binned in cells of side ``cell``
    (sorted by cell, ``starts`` the offsets of a row-major (nx, ny) cell grid) at every
    point, from the 3 x 3 cells about the point's cell."""
    nx = starts.shape[0]
    ny = starts.shape[1] - 1
    for t in range(points.shape[0]):
        cx = int(ti.floor((points[t, 0] - origin_x) / cell))
        cy = int(ti.floor((points[t, 1] - origin_y) / cell))
        u = 0.0
        v = 0.0
        for ix in range(ti.max(cx - 1, 0), ti.min(cx + 2, nx)):
            for iy in range(ti.max(cy - 1, 0), ti.min(cy + 2, ny)):
                for k in range(starts[ix, iy], starts[ix, iy + 1]):
                    dx = points[t, 0] - sources[k, 0]
                    dy = points[t, 1] - sources[k, 1]
                    r2 = dx * dx + dy * dy
                    core2 = cores[k] * cores[k]
                    if r2 > 0 and r2 < kappa * kappa * core2:
                        factor = gamma[k] * ti.exp(-r2 / core2) / (2 * math.pi * r2)
                        u += factor * dy
                        v -= factor * dx
        out[t, 0] += u
        out[t, 1] += v


def mollifier_correction(sources, circulations, cores, targets=None,
                         accuracy: float = ROUND_OFF):
    """-sum_q Gamma_q K(x - x_q) exp(-r^2 / delta_q^2) over pairs with r < kappa delta_q.

    Sources are taken in groups of cores within a factor sqrt(2), each binned in cells
    of side kappa times the group's largest core, so that the few large cores of a
    mapped level do not widen the search for the many small ones; a Taichi kernel then
    sums, for every point, the sources of the 3 x 3 cells about it (no atomics: the
    sum is the same run to run)."""
    points = np.ascontiguousarray(sources if targets is None else targets, dtype=np.float64)
    cores = np.broadcast_to(np.asarray(cores, dtype=float), circulations.shape)
    kappa = correction_radius(accuracy)
    group = np.floor(2 * np.log2(cores / cores.min())).astype(np.int64)
    out = np.zeros((len(points), 2))
    for g in np.unique(group):
        members = np.flatnonzero(group == g)
        cell = kappa * float(cores[members].max())
        lower = sources[members].min(axis=0)
        index = np.floor((sources[members] - lower) / cell).astype(np.int64)
        shape = index.max(axis=0) + 1
        flat = index[:, 0] * shape[1] + index[:, 1]
        order = np.argsort(flat, kind="stable")
        counts = np.bincount(flat, minlength=shape[0] * shape[1]).reshape(shape)
        starts = np.zeros((shape[0], shape[1] + 1), dtype=np.int32)
        starts[:, 1:] = np.cumsum(counts, axis=1)
        starts += np.concatenate([[0], np.cumsum(counts.sum(axis=1))[:-1]])[:, None]
        chosen = members[order]
        _correction(points, np.ascontiguousarray(sources[chosen]),
                    np.ascontiguousarray(circulations[chosen], dtype=np.float64),
                    np.ascontiguousarray(cores[chosen]), starts, float(lower[0]),
                    float(lower[1]), cell, kappa, out)
    return out


def blob_velocity(sources, circulations, cores, targets=None, method: str = "fmm",
                  accuracy: float = 1e-10):
    """Velocity (m, 2) of Gaussian blobs with per-source (or one) core.

    ``targets=None`` evaluates at the sources; no sources, no velocity. ``accuracy`` is the relative accuracy
    asked of the FMM and of the truncated correction; ``"direct"`` ignores it (the sum
    and the correction are then exact to round-off).
    """
    sources = np.ascontiguousarray(sources, dtype=np.float64).reshape(-1, 2)
    circulations = np.ascontiguousarray(circulations, dtype=np.float64).ravel()
    if targets is not None:
        targets = np.ascontiguousarray(targets, dtype=np.float64).reshape(-1, 2)
    if np.any(np.asarray(cores) <= 0):
        raise SceneError("blob cores must be > 0.")
    if not len(sources):
        return np.zeros((len(sources if targets is None else targets), 2))
    far = point_vortex_velocity(sources, circulations, targets, method, accuracy)
    tolerance = ROUND_OFF if method == "direct" else accuracy
    return far + mollifier_correction(sources, circulations, cores, targets, tolerance)
