"""Force and torque coefficients, and the force and torque from the time derivatives
of the vorticity's impulses (the second, independent estimate beside the
penalization's).

In 2D, with unit density, the linear impulse I = (int y omega, -int x omega) and the
angular impulse about a point c, L = -1/2 int |x - c|^2 omega, of all the vorticity
(the released vorticity's included), the force the fluid exerts on bodies at rest or
in steady translation is F = -dI/dt (Wu 1981; Koumoutsakos & Leonard 1995; an
accelerating body adds the rate of change of the momentum of the fluid it displaces),
and the torque about c on a body at rest in a stream U
M = -dL/dt - U . int (x - c) omega - 2 nu Gamma: the stream carries L along, and
viscosity alone spreads a circulation Gamma, d(int |x - c|^2 omega)/dt = 4 nu Gamma,
with no body to turn (Gamma = 0 for a body started in fluid at rest).
"""

from __future__ import annotations

import math

import numpy as np


def force_coefficients(force, reference_length: float, reference_speed: float):
    """(drag, lift, torque) coefficients 2 F / (U^2 L) and 2 M / (U^2 L^2) of a force
    and torque (Fx, Fy, M) at unit density."""
    scale = 2.0 / (reference_speed**2 * reference_length)
    return (scale * float(force[0]), scale * float(force[1]),
            scale / reference_length * float(force[2]))


def vorticity_totals(moments: dict, released: dict) -> dict:
    """Circulation, linear impulse (int y omega, -int x omega) and int |x|^2 omega of
    the vorticity of ``moments`` and the ``released`` ledger together."""
    return {"circulation": moments["circulation"] + released["circulation"],
            "linear_impulse_x": moments["linear_impulse_x"] + released["moment_y"],
            "linear_impulse_y": moments["linear_impulse_y"] - released["moment_x"],
            "angular_impulse": moments["angular_impulse"] + released["second_moment"]}


def angular_impulse(totals: dict, center) -> float:
    """L = -1/2 int |x - c|^2 omega about ``center`` from the vorticity's totals
    (``circulation``, ``linear_impulse_x`` = int y omega, ``linear_impulse_y`` =
    -int x omega, ``angular_impulse`` = int |x|^2 omega)."""
    cx, cy = center
    second = (totals["angular_impulse"]
              + 2 * (cx * totals["linear_impulse_y"] - cy * totals["linear_impulse_x"])
              + (cx**2 + cy**2) * totals["circulation"])
    return -0.5 * second


class ImpulseForce:
    """-dI/dt from successive impulses (any number of components): each change
    divided by the interval it covers."""

    def __init__(self, impulse=None):
        self.previous = None if impulse is None else np.asarray(impulse, dtype=float)

    def update(self, impulse, interval: float) -> np.ndarray:
        """The force over ``interval`` since the last call (NaN at the first)."""
        impulse = np.asarray(impulse, dtype=float)
        previous, self.previous = self.previous, impulse
        if previous is None or not interval > 0:
            return np.full(impulse.shape, math.nan)
        return -(impulse - previous) / interval
