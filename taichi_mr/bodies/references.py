"""Published force histories the bodies' scenes are compared with."""

import numpy as np

#: Drag coefficient of the impulsively started cylinder at Re = U D / nu = 550 against
#: T = U t / R, read from the drag curve of Koumoutsakos & Leonard (1995, J. Fluid
#: Mech. 296, 1-38): a vortex method with a polar lattice and the vorticity-flux no-slip
#: condition.
KOUMOUTSAKOS_LEONARD_RE550 = {1.0: 0.74, 2.0: 1.11, 3.0: 1.29, 5.0: 1.13}


def relative_errors(times, drag, reference: dict, time_scale: float = 2.0) -> dict:
    """Cd / Cd_ref - 1 at each reference time T of ``reference``, with the drag history
    (``times`` in the scene's t, T = time_scale t) interpolated linearly there (NaN
    where the history does not reach T)."""
    T = time_scale * np.asarray(times, dtype=float)
    drag = np.asarray(drag, dtype=float)
    return {key: (float(np.interp(key, T, drag)) / value - 1 if T[0] <= key <= T[-1]
                  else np.nan) for key, value in reference.items()}


def window_mean(times, values, end: float, width: float) -> float:
    """The mean of the rows of a history with end - width <= t <= end (a moving body's
    force over the time it takes to cross one spacing, where the lattice's sampling of
    its band repeats)."""
    times = np.asarray(times, dtype=float)
    kept = (times >= end - width) & (times <= end)
    return float(np.asarray(values, dtype=float)[kept].mean())
