"""Force coefficients, and the force from the time derivative of the vorticity's
linear impulse (the second, independent estimate beside the penalization's).

In 2D, with unit density and the impulse I = (int y omega, -int x omega) of all the
vorticity (the released vorticity's included), the force the fluid exerts on bodies
at rest or in steady translation is F = -dI/dt (Wu 1981; Koumoutsakos & Leonard 1995;
an accelerating body adds the rate of change of the momentum of the fluid it
displaces).
"""

from __future__ import annotations

import math

import numpy as np


def force_coefficients(force, reference_length: float, reference_speed: float):
    """(drag, lift) coefficients 2 F / (U^2 L) of a force (Fx, Fy) at unit density."""
    scale = 2.0 / (reference_speed**2 * reference_length)
    return scale * float(force[0]), scale * float(force[1])


class ImpulseForce:
    """-dI/dt from successive impulses: each change divided by the interval it covers."""

    def __init__(self, impulse=None):
        self.previous = None if impulse is None else np.asarray(impulse, dtype=float)

    def update(self, impulse, interval: float) -> np.ndarray:
        """The force over ``interval`` since the last call (NaN at the first)."""
        impulse = np.asarray(impulse, dtype=float)
        previous, self.previous = self.previous, impulse
        if previous is None or not interval > 0:
            return np.array([math.nan, math.nan])
        return -(impulse - previous) / interval
