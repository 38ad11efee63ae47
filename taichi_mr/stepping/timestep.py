"""Time-step bounds: the Lagrangian CFL condition and the explicit PSE limit."""

from __future__ import annotations

import math

from ..errors import NumericalError

# Above this Lagrangian CFL number the remeshed scheme loses its accuracy (measured:
# docs/stability.md); the solver refuses such steps instead of returning garbage.
MAX_LAGRANGIAN_CFL = 1.0


def lagrangian_dt(velocity_gradient_norm: float, coefficient: float) -> float:
    """dt = C / ||grad u||_inf (seed Eq. 22); independent of the spacing."""
    if not math.isfinite(velocity_gradient_norm):
        raise NumericalError(
            f"the velocity gradient is non-finite ({velocity_gradient_norm}); the "
            "vorticity field has blown up")
    if velocity_gradient_norm <= 0:
        return math.inf         # a field at rest: the caller bounds the step
    return coefficient / velocity_gradient_norm


def check_lagrangian_cfl(dt: float, velocity_gradient_norm: float, step: int,
                         time: float) -> None:
    """Refuse a step whose Lagrangian CFL number dt ||grad u|| exceeds the limit."""
    if not math.isfinite(velocity_gradient_norm):
        raise NumericalError(
            f"the velocity gradient is non-finite at step {step}, t = {time:.6g}: the "
            "vorticity field has blown up.")
    number = dt * velocity_gradient_norm
    if number > MAX_LAGRANGIAN_CFL * (1 + 1e-12):
        raise NumericalError(
            f"the step dt = {dt:.4g} at step {step}, t = {time:.6g} has Lagrangian CFL "
            f"number {number:.3g} (dt ||grad u||), above the stable limit "
            f"{MAX_LAGRANGIAN_CFL:g}; lower time.dt or time.lagrangian_cfl.")


MAX_DIFFUSION_SUBSTEPS = 100_000


def diffusion_substeps(dt: float, max_rate: float, stability_bound: float,
                       safety: float = 0.9) -> int:
    """Number of equal explicit sub-steps keeping dt_sub * max_rate within the bound.

    More than MAX_DIFFUSION_SUBSTEPS (or a non-finite rate) is refused: such a step
    would run for hours, and says the scene is not what its author meant.
    """
    if dt <= 0 or max_rate == 0:
        return 1
    needed = dt * max_rate / (safety * stability_bound)
    if not needed <= MAX_DIFFUSION_SUBSTEPS:
        raise NumericalError(
            f"a diffusion step of dt = {dt:.4g} needs {needed:.3g} explicit sub-steps "
            f"(more than {MAX_DIFFUSION_SUBSTEPS}); lower time.dt (or time.lagrangian_cfl "
            "for a weak field) or the viscosity.")
    return max(1, math.ceil(needed))


def scene_dt(scene, rate: float, longest: float = math.inf) -> float:
    """The step a scene asks for at the rate ``rate`` (the bound on ||grad u||_inf):
    its fixed ``time.dt``, or the Lagrangian CFL step ``time.lagrangian_cfl`` / rate,
    at most ``longest``."""
    return scene_step(scene, rate, longest)[0]


def scene_step(scene, rate: float, longest: float = math.inf) -> tuple:
    """(dt, the bound that set it) of :func:`scene_dt`: "fixed" (``time.dt``),
    "lagrangian_cfl" or "longest"."""
    fixed = scene.get("time.dt")
    if fixed is not None:
        return fixed, "fixed"
    dt = lagrangian_dt(rate, scene.get("time.lagrangian_cfl"))
    return (dt, "lagrangian_cfl") if dt <= longest else (longest, "longest")
