"""The bodies' wall distributions: vorticity, skin friction and pressure along each
outline, from the vorticity of the lattice that holds the bodies.

The pressure comes from the vorticity through the total head H = p + |u|^2 / 2
(density 1). Taking the divergence of the momentum equation with the body force f,

    du/dt + grad(|u|^2 / 2) + omega z x u = -grad p + nu lap u + f,

gives lap H = d(omega v)/dx - d(omega u)/dy + div f: a source as compact as the
vorticity and the bodies (the velocity and the viscous term are divergence-free), so
one free-space solve on a box holding them gives H - H_inf exactly for the lattice
field, with H_inf = |U|^2 / 2 where the pressure is zero. f is the forcing of the
last penalization, the momentum change (u_lambda - u) / dt it made (none before the
first step), and the velocity of the Lamb term the penalized one in its limit
lambda dt -> inf, u (1 - chi) + chi u_s.

The wall the flow sees is not the outline (where chi = 1/2) but lies beyond the
mollified band: the velocity vanishes across the band, and the vorticity the
penalization makes peaks just outside it. The distributions are therefore sampled
one spacing beyond the band, at R + eps + h along the outline's normals (bilinear
interpolation of the nodes). There the shear stress is nu (omega - 2 Omega) along
the counterclockwise tangent for a wall turning at Omega (a rigid rotation has
vorticity 2 Omega and no strain), so the skin friction coefficient is
C_f = 2 nu (omega - 2 Omega) / U_ref^2, and the pressure coefficient is C_p = 2 p / U_ref^2. Their
integrals around that contour are the pressure and friction parts of the force,
which the penalization's estimate checks (docs/bodies.md, "Wall distributions").
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..velocity.freespace import FreeSpaceSolver
from .penalization import central_difference

#: Nodes of zeros around the vorticity and the bodies' window in the dense box of the
#: solves (the differences' and the interpolation's reach, and some).
PAD = 8
#: Points per outline.
OUTLINE_POINTS = 720


def total_head(omega, u, v, fx, fy, solver: FreeSpaceSolver) -> np.ndarray:
    """H - H_inf on a dense box from its vorticity, (penalized) velocity and body force
    (see the module docstring), by ``solver`` (the box's free-space solver, whose
    kernels for the box's shape the velocity solve may already hold)."""
    h = solver.h
    source = (central_difference(omega * v, 0, h) - central_difference(omega * u, 1, h)
              + central_difference(fx, 0, h) + central_difference(fy, 1, h))
    nx, ny = omega.shape
    work = solver.workspace(nx, ny)
    work[:] = -source           # the solver's streamfunction solves lap psi = -work
    return solver.streamfunction(work, nx, ny)[:nx, :ny]


def wall_distributions(model, count: int = OUTLINE_POINTS) -> list:
    """Per body of ``model`` (a vorticity model with bodies): a dict of its wall
    distributions at ``count`` points (``angle`` in degrees, ``arc_length``, ``x``,
    ``y``, ``vorticity``, ``pressure_coefficient``, ``skin_friction_coefficient``) and
    their integrals, the force coefficients ``pressure_drag``, ``friction_drag``,
    ``pressure_lift`` and ``friction_lift``."""
    forcing = model.bodies
    penalization = forcing.penalization
    level, h = penalization.level, penalization.h
    penalization.place(model.clock.time)
    x, y, values = model.lattice_vorticity()
    i0, j0, omega = _box_with_window(level, x, y, values, penalization.window)
    model.stream_at(model.clock.time)
    stream = np.zeros(2) if model.free_stream is None else np.asarray(model.free_stream)
    nx, ny = omega.shape
    solver = FreeSpaceSolver(h)
    work = solver.workspace(nx, ny)
    work[:] = omega
    u, v = (np.ascontiguousarray(c[:nx, :ny]) + s for c, s in
            zip(solver.velocity(work, nx, ny), stream))
    fx, fy = np.zeros_like(u), np.zeros_like(v)
    if penalization.force_density is not None:   # where the last step penalized
        (f0, g0, f1, g1), force_x, force_y = penalization.force_density
        fx[f0 - i0:f1 - i0, g0 - j0:g1 - j0] = force_x
        fy[f0 - i0:f1 - i0, g0 - j0:g1 - j0] = force_y
    a = (slice(penalization.window[0] - i0, penalization.window[2] - i0),
         slice(penalization.window[1] - j0, penalization.window[3] - j0))
    for w, us in zip((u, v), penalization.body_velocity):
        w[a] += penalization.chi * (us - w[a])          # the penalized velocity's limit
    pressure = total_head(omega, u, v, fx, fy, solver) + 0.5 * (stream @ stream - u**2 - v**2)
    length, speed = forcing.reference
    dynamic = 0.5 * speed**2
    out = []
    for body in forcing.bodies:
        points, normals, ds, angles = body.at(model.clock.time).outline(
            count, penalization.half_width + h)
        where = (level.to_index_units(points) - (i0, j0)).T
        wall = [ndimage.map_coordinates(f, where, order=1, mode="nearest")
                for f in (omega, pressure)]
        cp = wall[1] / dynamic
        spin = body.motion.rigid_velocity(model.clock.time)[2]
        cf = model.viscosity * (wall[0] - 2 * spin) / dynamic
        tangents = np.stack([-normals[:, 1], normals[:, 0]], axis=1)
        pressure_force = -(cp[:, None] * normals).sum(axis=0) * ds / length
        friction_force = (cf[:, None] * tangents).sum(axis=0) * ds / length
        out.append({"name": body.name, "angle": angles, "arc_length": np.arange(count) * ds,
                    "x": points[:, 0], "y": points[:, 1], "vorticity": wall[0],
                    "pressure_coefficient": cp, "skin_friction_coefficient": cf,
                    "pressure_drag": pressure_force[0], "friction_drag": friction_force[0],
                    "pressure_lift": pressure_force[1], "friction_lift": friction_force[1]})
    return out


def _box_with_window(level, x, y, values, window):
    """(i0, j0, omega): the lattice vorticity ``values`` at nodes (x, y) of ``level`` on
    a dense box that also holds the bodies' ``window``, with PAD nodes of zeros."""
    if values.size:
        first = np.rint(level.to_index_units(np.array([[x[0, 0], y[0, 0]]]))[0]).astype(int)
        lo = np.minimum(first, window[:2])
        hi = np.maximum(first + values.shape, window[2:])
    else:
        lo, hi = np.asarray(window[:2]), np.asarray(window[2:])
    lo, hi = lo - PAD, hi + PAD
    omega = np.zeros(tuple(int(n) for n in hi - lo))
    if values.size:
        a, b = first - lo
        omega[a:a + values.shape[0], b:b + values.shape[1]] = values
    return int(lo[0]), int(lo[1]), omega
