"""The steady wake of a body at rest in a stream: whether its drag has settled, and
the length of the closed wake behind it.

The drag is steady once it changes by less than a relative ``tolerance`` (0.1% by
default) over the last unit of time of the history. The recirculation length is the
distance, in reference lengths, from the body's rear (its farthest point along the
stream) to the end of the closed wake: the first point on the axis behind the body
where the velocity along the stream turns from backwards to forwards (located by
linear interpolation between samples a fraction of a spacing apart).
"""

from __future__ import annotations

import numpy as np


def drag_change(time, drag) -> float:
    """|Cd(t_end) - Cd(t_end - 1)| / |Cd(t_end)| of a drag history (NaN when it is
    shorter than one unit of time)."""
    time, drag = np.asarray(time, dtype=float), np.asarray(drag, dtype=float)
    keep = np.isfinite(time) & np.isfinite(drag)
    time, drag = time[keep], drag[keep]
    if len(time) < 2 or time[-1] - time[0] < 1.0:
        return float("nan")
    earlier = np.interp(time[-1] - 1.0, time, drag)
    return float(abs(drag[-1] - earlier) / abs(drag[-1]))


def recirculation_length(velocity_at, center, radius: float, stream, spacing: float,
                         reference_length: float, reach: float = 20.0) -> float:
    """The recirculation length behind a circle (see the module docstring) in the
    velocity field ``velocity_at`` (points (n, 2) -> velocities (n, 2)), sampled every
    spacing / 4 out to ``reach`` reference lengths; 0 without backward flow, NaN when
    the wake does not close within ``reach``."""
    direction = np.asarray(stream, dtype=float) / np.hypot(*stream)
    rear = np.asarray(center, dtype=float) + radius * direction
    distance = np.arange(0.0, reach * reference_length, spacing / 4)
    along = velocity_at(rear + distance[:, None] * direction) @ direction
    backward = np.nonzero(along < 0)[0]
    if len(backward) == 0:
        return 0.0
    forward = np.nonzero(along[backward[0]:] >= 0)[0]
    if len(forward) == 0:
        return float("nan")
    k = backward[0] + forward[0]            # along[k - 1] < 0 <= along[k]
    crossing = distance[k - 1] + (distance[k] - distance[k - 1]) \
        * -along[k - 1] / (along[k] - along[k - 1])
    return float(crossing / reference_length)
