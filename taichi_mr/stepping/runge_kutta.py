"""Explicit Runge-Kutta schemes as data: Butcher tableau, order, citation.

The simulation integrates particle positions (and PSE sub-steps) with any registered
tableau; tests loop over the registry and fit each scheme's order on an ODE.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kernels.registry import Registry


@dataclass(frozen=True)
class RungeKutta:
    """An explicit Runge-Kutta scheme given by its Butcher tableau."""

    name: str
    order: int
    a: np.ndarray
    b: np.ndarray
    reference: str
    c: np.ndarray = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "a", np.asarray(self.a, dtype=float))
        object.__setattr__(self, "b", np.asarray(self.b, dtype=float))
        object.__setattr__(self, "c", self.a.sum(axis=1))
        if np.any(np.triu(self.a) != 0):
            raise ValueError(f"tableau {self.name!r} is not explicit")

    @property
    def stages(self) -> int:
        return len(self.b)

    def stability_bound(self) -> float:
        """Largest x such that |R(-y)| <= 1 for all y in [0, x] (R: stability function)."""
        ones = np.ones(self.stages)
        eye = np.eye(self.stages)
        ys = np.linspace(0.0, 6.0, 60001)[1:]
        for y in ys:
            r = 1 - y * self.b @ np.linalg.solve(eye + y * self.a, ones)
            if abs(r) > 1 + 1e-12:
                return float(y - ys[0])
        return float(ys[-1])

    def integrate(self, f, y0, t0: float, t1: float, steps: int):
        """Integrate y' = f(t, y) from t0 to t1 in ``steps`` equal steps (NumPy)."""
        y = np.asarray(y0, dtype=float)
        dt = (t1 - t0) / steps
        t = t0
        for _ in range(steps):
            k = []
            for i in range(self.stages):
                yi = y + dt * sum(self.a[i, j] * k[j] for j in range(i))
                k.append(np.asarray(f(t + self.c[i] * dt, yi)))
            y = y + dt * sum(bi * ki for bi, ki in zip(self.b, k))
            t += dt
        return y


def _williamson_to_butcher(A, B):
    """Butcher tableau of a 2N-storage scheme q_i = A_i q_{i-1} + dt f(y_{i-1}),
    y_i = y_{i-1} + B_i q_i."""
    s = len(A)
    a = np.zeros((s, s))
    y = np.zeros(s)          # y_i as combination of stage derivatives k_j
    q = np.zeros(s)
    rows = []
    for i in range(s):
        rows.append(y.copy())
        q = A[i] * q
        q[i] += 1.0
        y = y + B[i] * q
    for i in range(s):
        a[i] = rows[i]
    return a, y


RUNGE_KUTTA = Registry("time stepper")
RUNGE_KUTTA.register(RungeKutta(
    "rk2", 2, [[0, 0], [1, 0]], [0.5, 0.5], "Heun's method"))
_a3, _b3 = _williamson_to_butcher([0.0, -5 / 9, -153 / 128], [1 / 3, 15 / 16, 8 / 15])
RUNGE_KUTTA.register(RungeKutta(
    "rk3", 3, _a3, _b3, "Williamson 1980, J. Comput. Phys. 35:48 (2N-storage)"))
RUNGE_KUTTA.register(RungeKutta(
    "rk4", 4, [[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]],
    [1 / 6, 1 / 3, 1 / 3, 1 / 6], "Kutta 1901, the classical fourth-order scheme"))


def get_runge_kutta(name: str) -> RungeKutta:
    """The time stepper called ``name`` (SceneError if unknown)."""
    return RUNGE_KUTTA.get_named(name)
