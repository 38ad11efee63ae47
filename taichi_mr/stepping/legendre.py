"""Runge-Kutta-Legendre super-steps (RKL2) for stiff diffusion.

The second-order Runge-Kutta-Legendre scheme of Meyer, Balsara & Aslam (2014,
J. Comput. Phys. 257:594-626) advances dy/dt = L y over a step tau in s stages,

    Y_0 = y,  Y_1 = Y_0 + mu~_1 tau L Y_0,
    Y_j = mu_j Y_{j-1} + nu_j Y_{j-2} + (1 - mu_j - nu_j) Y_0
          + mu~_j tau L Y_{j-1} + gamma~_j tau L Y_0      (j = 2 .. s),

with b_0 = b_1 = b_2 = 1/3, b_j = (j^2 + j - 2) / (2 j (j + 1)), a_j = 1 - b_j,
w_1 = 4 / (s^2 + s - 2), mu~_1 = b_1 w_1, mu_j = (2j - 1) b_j / (j b_{j-1}),
nu_j = -(j - 1) b_j / (j b_{j-2}), mu~_j = mu_j w_1, gamma~_j = -a_{j-1} mu~_j. Its
stability polynomial is bounded by 1 on the real interval [-(s^2 + s - 2) / 2, 0], so
the stages grow with the square root of the stiffness tau ||L|| where explicit
sub-steps grow with it linearly; it is second order for every s, and each stage is a
combination whose coefficients sum to 1, so a conservative L keeps the sum of y to
round-off (tests/stepping/test_legendre.py).

Stable is not accurate: near the end of the interval the polynomial does not decay,
and for the intermediate modes a smooth field still holds (|z| of a few) its error is
of order 0.1. :func:`rkl2_integrate` therefore cuts a step into super-steps short
enough that the field's own decay rate ||L y|| / ||y|| times the super-step stays
below ``ACCURACY``. At 0.03 the stiff Lamb-Oseen vortex (nu = 1, h = 0.02, one step
at nu dt / h^2 = 50) and the same vortex on two nested levels (nu = 0.1) are as
accurate against the exact solution as with explicit sub-steps at half the cost per
particle-step; at 0.1 and 0.05 they were 2.8-3x cheaper and 1.1-2.2x less accurate
(docs/numerics.md, "Stiff diffusion").
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import NumericalError
from .timestep import MAX_DIFFUSION_SUBSTEPS


def rkl2_stages(dt: float, max_rate: float, safety: float = 0.9) -> int:
    """Stages s of one RKL2 step of dt for an operator of spectral radius ``max_rate``:
    the least s >= 2 with dt max_rate <= safety (s^2 + s - 2) / 2."""
    if dt <= 0 or max_rate == 0:
        return 2
    need = 2 * dt * max_rate / safety
    if not need <= MAX_DIFFUSION_SUBSTEPS**2:
        raise NumericalError(
            f"a diffusion step of dt = {dt:.4g} needs more than {MAX_DIFFUSION_SUBSTEPS} "
            "Runge-Kutta-Legendre stages; lower time.dt or the viscosity.")
    return max(2, math.ceil((-1 + math.sqrt(9 + 4 * need)) / 2))


def rkl2_coefficients(s: int) -> list:
    """(mu_j, nu_j, mu~_j, gamma~_j) for j = 1 .. s (mu_1 = 1, nu_1 = gamma~_1 = 0)."""
    w1 = 4.0 / (s * s + s - 2)
    b = [1 / 3, 1 / 3] + [(j * j + j - 2) / (2 * j * (j + 1)) for j in range(2, s + 1)]
    rows = [(1.0, 0.0, b[1] * w1, 0.0)]
    for j in range(2, s + 1):
        mu = (2 * j - 1) / j * b[j] / b[j - 1]
        nu = -(j - 1) / j * b[j] / b[j - 2]
        rows.append((mu, nu, mu * w1, -(1 - b[j - 1]) * mu * w1))
    return rows


def rkl2_step(y0, rate, tau: float, s: int, l0=None):
    """One RKL2 step of ``tau`` in ``s`` stages from the array ``y0`` (not changed);
    ``rate(y)`` gives L y (``l0``, if given, is L y0). Returns the new array."""
    first, *rows = rkl2_coefficients(s)
    l0 = rate(y0) if l0 is None else l0
    previous, current = y0, y0 + (tau * first[2]) * l0
    for mu, nu, mu_tilde, gamma_tilde in rows:
        following = (mu * current + nu * previous + (1 - mu - nu) * y0
                     + (tau * mu_tilde) * rate(current) + (tau * gamma_tilde) * l0)
        previous, current = current, following
    return current


ACCURACY = 0.03     # super-step times the field's decay rate


def rkl2_integrate(y0, rate, dt: float, max_rate: float, safety: float = 0.9) -> tuple:
    """(y after dt, rate evaluations): RKL2 super-steps of dt / m each, m the least
    with (dt / m) ||L y0|| / ||y0|| <= ACCURACY, each in the stages its stiffness
    (dt / m) max_rate needs."""
    l0 = rate(y0)
    size = float(np.linalg.norm(y0))
    decay = float(np.linalg.norm(l0)) / size if size > 0 else 0.0
    m = max(1, math.ceil(dt * decay / ACCURACY))
    tau = dt / m
    s = rkl2_stages(tau, max_rate, safety)
    y = y0
    for k in range(m):
        y = rkl2_step(y, rate, tau, s, l0 if k == 0 else None)
    return y, m * s
