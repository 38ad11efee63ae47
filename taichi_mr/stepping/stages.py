"""The one Runge-Kutta stage loop of a particle push, shared by every model that
pushes particles on lattices (uniform and nested levels, each line sweep of the split
scheme)."""

from __future__ import annotations


def push_through_stages(scheme, displace, stage_velocity, first: int = 1) -> None:
    """Integrate dx/dt = u over one step with the explicit tableau of ``scheme``.

    For each stage s from ``first``: ``displace(a[s, :s])`` moves the particles to the
    stage's position (displacement = dt sum_r a_sr k_r, the caller scaling the row by
    dt / h), then ``stage_velocity(s)`` stores the velocity there as k_s. Finally
    ``displace(b)`` gives the step's displacement. With ``first = 1`` the caller has
    evaluated k_0 at the nodes (the first stage of a remeshed step); with ``first = 0``
    the loop evaluates it too.
    """
    for stage in range(first, scheme.stages):
        displace(scheme.a[stage, :stage])
        stage_velocity(stage)
    displace(scheme.b)
