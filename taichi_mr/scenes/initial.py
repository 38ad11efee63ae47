"""Initial conditions: vortex kinds for ``[[initial.vortex]]`` (vorticity profiles,
extents, exact solutions) and the 1D velocity profiles of ``[initial.velocity]``.

Each vortex kind turns one resolved vortex entry into a :class:`Vortex` whose
``vorticity(x, y, t, nu)`` evaluates the field (at t = 0 the initial condition; for
kinds with an exact solution, the exact field at time t), ``velocity`` where the
exact velocity is known, and ``extent`` the half-widths of the box outside which the
vorticity is zero or below 1e-16 of its peak.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MMZ_Q = 2.56085


@dataclass
class Vortex:
    """One vortex of a scene."""

    kind: str
    params: dict

    @property
    def center(self):
        return self.params.get("center", [0.0, 0.0])

    # -- profiles -------------------------------------------------------------
    def _peak(self, default: float) -> float:
        """The entry's peak vorticity, or ``default`` when it gives none (0 is a peak)."""
        peak = self.params.get("peak")
        return default if peak is None else peak

    def _gaussian_amplitude(self, s2):
        peak = self.params.get("peak")
        if peak is not None:
            return peak * self.params["core"] ** 2 / s2
        return self.params["circulation"] / (math.pi * s2)

    def vorticity(self, x, y, t: float = 0.0, nu: float = 0.0):
        """Vorticity at (x, y); for kinds with an exact solution, at time t."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        k = self.kind
        if k == "taylor-green":
            kw = self.params["wavenumber"]
            peak = self._peak(2 * kw)
            return peak * np.sin(kw * x) * np.sin(kw * y) * math.exp(-2 * nu * kw**2 * t)
        cx, cy = self.center
        dx, dy = x - cx, y - cy
        if k in ("lamb-oseen", "gaussian"):
            s2 = self.params["core"] ** 2 + 4 * nu * t
            return self._gaussian_amplitude(s2) * np.exp(-(dx**2 + dy**2) / s2)
        if k == "perlman":
            R = self.params["radius"]
            peak = self._peak(1.0)
            r2 = (dx**2 + dy**2) / R**2
            return peak * np.where(r2 < 1, np.clip(1 - r2, 0, None) ** 7, 0.0)
        if k == "elliptical":
            ax, ay = self.params["semi_axes"]
            peak = self._peak(20.0)
            r = np.sqrt((dx / ax) ** 2 + (dy / ay) ** 2)
            if self.params["profile"] == "quartic":
                return peak * np.where(r < 1, 1 - r**4, 0.0)
            return peak * (1 - _mmz(r))
        raise AssertionError(k)

    def velocity(self, x, y, t: float = 0.0, nu: float = 0.0):
        """Exact velocity (u, v) for axisymmetric kinds; None for the others."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        cx, cy = self.center
        dx, dy = x - cx, y - cy
        r2 = dx**2 + dy**2
        r = np.sqrt(r2)
        safe = np.where(r > 0, r, 1.0)
        if self.kind in ("lamb-oseen", "gaussian"):
            s2 = self.params["core"] ** 2 + 4 * nu * t
            gamma = self._gaussian_amplitude(s2) * math.pi * s2
            ut = gamma / (2 * math.pi * safe) * (1 - np.exp(-r2 / s2))
        elif self.kind == "perlman":
            R = self.params["radius"]
            peak = self._peak(1.0)
            q = np.clip(1 - r2 / R**2, 0, None)
            ut = peak * R**2 * (1 - q**8) / (16 * safe)
        elif self.kind == "taylor-green":
            kw = self.params["wavenumber"]
            peak = self._peak(2 * kw)
            decay = math.exp(-2 * nu * kw**2 * t)
            amp = peak / (2 * kw) * decay
            return (amp * np.sin(kw * x) * np.cos(kw * y),
                    -amp * np.cos(kw * x) * np.sin(kw * y))
        else:
            return None
        ut = np.where(r > 0, ut, 0.0)
        return -ut * dy / safe, ut * dx / safe

    @property
    def has_exact_solution(self) -> bool:
        """True when ``vorticity(x, y, t)`` is the exact solution at any t."""
        return self.kind in ("lamb-oseen", "gaussian", "taylor-green", "perlman")

    @property
    def is_steady_inviscid(self) -> bool:
        return self.kind in ("perlman", "lamb-oseen", "gaussian", "taylor-green")

    def extent(self):
        """Half-widths (ex, ey) about the centre outside which omega is negligible."""
        k = self.kind
        if k in ("lamb-oseen", "gaussian"):
            r = self.params["core"] * math.sqrt(-math.log(1e-17))
            return (r, r)
        if k == "perlman":
            return (self.params["radius"],) * 2
        if k == "elliptical":
            return tuple(self.params["semi_axes"])
        return None   # fills the domain


def _mmz(r):
    """f_q(z) = exp(-(q/z) exp(1/(z-1))) for 0 < z < 1, 0 at z = 0, 1 for z >= 1."""
    r = np.asarray(r, dtype=float)
    out = np.ones_like(r)
    inside = r < 1
    z = np.clip(r[inside], 1e-300, 1 - 1e-16)
    with np.errstate(over="ignore", under="ignore", divide="ignore"):
        out[inside] = np.exp(-(MMZ_Q / z) * np.exp(1.0 / (z - 1.0)))
    return out


def build_vortices(entries: list) -> list:
    """Vortex objects for the resolved ``initial.vortex`` entries."""
    return [Vortex(e["kind"], e) for e in entries]


def total_vorticity(vortices, x, y, t: float = 0.0, nu: float = 0.0):
    """Superposed vorticity of all vortices."""
    return sum(v.vorticity(x, y, t, nu) for v in vortices)


def velocity_profile(entry: dict):
    """u0(x), vectorised, of a resolved ``[initial.velocity]`` entry (Burgers scenes):
    kind ``sine``, u = amplitude sin(wavenumber x)."""
    amplitude, wavenumber = entry["amplitude"], entry["wavenumber"]
    return lambda x: amplitude * np.sin(wavenumber * np.asarray(x, dtype=float))
