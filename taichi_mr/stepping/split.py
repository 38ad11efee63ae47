"""The dimension-split transport of a remeshed step (Magni & Cottet 2012; Cottet,
Etancelin, Perignon & Picard 2014), one loop for uniform and nested levels.

Strang sweeps along x over dt/2, y over dt and x over dt/2, each a 1D push along the
axis (the scene's Runge-Kutta scheme) followed by a 1D remesh onto the lattice, in a
velocity frozen over the step. That velocity is the midpoint field u(t + dt/2), solved
from the particles moved by half an Euler step: second order in time, like RK2, with
two solves a step (docs/numerics.md)."""

from __future__ import annotations

import numpy as np

from .stages import push_through_stages

STRANG_SWEEPS = ((0, 0.5), (1, 1.0), (0, 0.5))     # (axis, fraction of the step)


def split_transport(scheme, displace, midpoint_velocity, line_velocity, remesh) -> None:
    """One split step, the first stage velocity k_0 already at the nodes.

    ``displace(row)`` sets every particle's displacement to dt sum_s row_s k_s (the
    model scales the row by dt / h of each level); ``midpoint_velocity()`` solves for
    the velocity of the particles so displaced by half an Euler step and returns it;
    ``line_velocity(velocity, axis, stage)`` stores its component along ``axis`` at the
    particles' current positions as k_stage (the other component zero);
    ``remesh(axis)`` remeshes them along ``axis``."""
    displace(np.array([0.5]))
    velocity = midpoint_velocity()
    for axis, fraction in STRANG_SWEEPS:
        push_through_stages(scheme, lambda row: displace(fraction * row),
                            lambda stage: line_velocity(velocity, axis, stage), first=0)
        remesh(axis)
