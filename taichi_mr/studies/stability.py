"""The stability matrix: stiff and extreme cases, each with its criterion.

Every case builds a scene, runs it (``quick`` for the default test suite, full for the
documented table), and returns its observations and whether its criterion holds.
``python -m taichi_mr.studies.stability > docs/stability.md`` regenerates the table;
``tests/stability/test_matrix.py`` runs the quick versions (``-m slow``: the full ones).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

from ..errors import NumericalError, SceneError
from ..simulation import Simulation
from .errors import exact_vorticity_errors


@dataclass
class Case:
    """One row of the matrix."""

    name: str
    parameters: str
    expected: str
    criterion: str
    run: Callable          # run(quick: bool) -> (passed: bool, observed: str)


def _ellipse(h, end, **time):
    return {"discretization": {"h": h}, "time": {"end": end, **time},
            "initial": {"vortex": [{"kind": "elliptical"}]}}


def stiff_diffusion(number: float):
    """Taylor-Green cell with nu dt / h^2 = ``number``: explicit PSE with sub-steps."""
    def run(quick):
        n, dt = 32, 0.05
        h = 2 * math.pi / n
        scene = {"discretization": {"h": h}, "domain": {"kind": "periodic"},
                 "flow": {"viscosity": number * h * h / dt},
                 "time": {"dt": dt, "end": dt if quick else 4 * dt},
                 "initial": {"vortex": [{"kind": "taylor-green"}]}}
        with Simulation(scene) as sim:
            peak = sim.diagnostics()["max_vorticity"]
            sim.run()
            error = exact_vorticity_errors(sim)["max"] / peak
            substeps = sim.diffusion.last_substeps
        ok = math.isfinite(error) and error < 5e-3
        return ok, f"{substeps} sub-steps per step; max error {error:.1e} of the initial peak"
    return Case(f"stiff diffusion, nu dt/h^2 = {number:g}",
                f"Taylor-Green, n = 32, dt = 0.05, nu = {number:g} h^2/dt",
                "stable; sub-steps grow like nu dt/h^2",
                "finite; max error vs exact < 5e-3 of the initial peak", run)


def cfl(coefficient: float):
    """Elliptical vortex at Lagrangian CFL ``coefficient``."""
    def run(quick):
        scene = _ellipse(0.05, 0.5 if quick else 1.0, lagrangian_cfl=min(coefficient, 1.0))
        if coefficient > 1.0:
            try:
                Simulation({**scene, "time": {"end": 1.0, "lagrangian_cfl": coefficient}})
            except SceneError as err:
                return True, f"refused: {err}"
            return False, "accepted a CFL number above the limit"
        with Simulation(scene) as sim:
            d0 = sim.diagnostics()
            sim.run()
            d1 = sim.diagnostics()
        loss = 1 - d1["enstrophy"] / d0["enstrophy"]
        growth = d1["max_vorticity"] / d0["max_vorticity"] - 1
        if coefficient <= 0.25:
            ok = math.isfinite(loss) and growth < 0.05 and loss < 0.05
        else:
            ok = math.isfinite(loss) and growth < 0.15
        return ok, (f"{sim.step_count} steps; enstrophy loss {100 * loss:.1f}%, max vorticity "
                    f"{100 * growth:+.1f}%, aspect ratio {d1['aspect_ratio']:.3f}")
    expected = "stable, accurate" if coefficient <= 0.25 else (
        "stable, inaccurate" if coefficient <= 1 else "refused with a clear message")
    return Case(f"Lagrangian CFL C = {coefficient:g}", "elliptical vortex, h = 0.05, t = 0.5 (1)",
                expected, "C <= 0.25: max vorticity grows < 5%, enstrophy loss < 5%; "
                "C <= 1: finite, growth < 15%; C > 1: SceneError", run)


def fixed_dt_above_limit():
    def run(quick):
        scene = _ellipse(0.1, 1.0, dt=0.5)
        try:
            with Simulation(scene) as sim:
                sim.step()
        except NumericalError as err:
            return "\n" not in str(err), f"refused: {err}"
        return False, "took the step"
    return Case("fixed dt far above the CFL limit", "elliptical vortex, dt = 0.5",
                "refused with a clear message", "NumericalError of one line", run)


def intense_vorticity():
    def run(quick):
        scene = {"discretization": {"h": 0.02},
                 "time": {"end": 5 * 4 * math.pi / 1e4 * (1 if quick else 4)},
                 "initial": {"vortex": [{"kind": "gaussian", "peak": 1e4, "core": 0.1}]}}
        return _conserves(scene)
    return Case("intense vorticity", "Gaussian vortex, peak 1e4, core 0.1, h = 0.02, 5 (20) turnovers",
                "stable; dt shrinks with 1/omega", "finite; circulation drift < 1e-12", run)


def thin_core():
    def run(quick):
        h = 0.05
        scene = {"discretization": {"h": h}, "time": {"end": 2.0 if quick else 10.0},
                 "initial": {"vortex": [{"kind": "gaussian", "core": 2 * h, "circulation": 1.0,
                                         "center": [0.013, -0.02]}]}}
        return _conserves(scene)
    return Case("core of 2 spacings", "Gaussian, core = 2h, h = 0.05",
                "stable (under-resolved)", "finite; circulation drift < 1e-12", run)


def _run_to_end(scene):
    """Run a scene; returns (steps, time, first and last diagnostics, circulation drift
    relative to the initial circulation, released circulation included)."""
    with Simulation(scene) as sim:
        d0 = sim.diagnostics()
        sim.run()
        d = sim.diagnostics()
        drift = abs(d["circulation"] + sim.released["circulation"] - d0["circulation"])
        return sim.step_count, sim.time, d0, d, drift / abs(d0["circulation"])


def _conserves(scene):
    steps, _, _, d, drift = _run_to_end(scene)
    ok = math.isfinite(d["enstrophy"]) and drift < 1e-12
    return ok, f"{steps} steps; circulation drift {drift:.1e}"


def travelling_pair():
    def run(quick):
        scene = {"discretization": {"h": 0.05, "support_threshold": 1e-8},
                 "time": {"end": 10.0 if quick else 60.0},
                 "initial": {"vortex": [
                     {"kind": "lamb-oseen", "core": 0.2, "center": [0.0, 0.5], "circulation": 1.0},
                     {"kind": "lamb-oseen", "core": 0.2, "center": [0.0, -0.5],
                      "circulation": -1.0}]}}
        from ..lattice import support
        with Simulation(scene) as sim:
            blocks0 = support.active_block_count(sim.level)
            peak_blocks = blocks0
            x0 = sim.diagnostics()["linear_impulse_x"]
            gamma0 = sim.diagnostics()["circulation"]
            while sim.time < sim.end_time:
                sim.step(until=sim.end_time)
                peak_blocks = max(peak_blocks, support.active_block_count(sim.level))
            d = sim.diagnostics()
            x, y, omega = sim.lattice_vorticity()
            weights = omega.clip(min=0)
            travelled = abs(float((x * weights).sum() / weights.sum()))
            net = d["circulation"] + sim.released["circulation"] - gamma0
        impulse = abs(d["linear_impulse_x"] - x0) / abs(x0)
        # the pair leaves a weak wake above the threshold, so the support grows with the
        # distance travelled: at most linearly
        ok = peak_blocks <= blocks0 * (2 + travelled) and impulse < 1e-3 and abs(net) < 1e-12
        return ok, (f"travelled {travelled:.2f} (= {travelled:.1f} separations); active blocks "
                    f"{blocks0} -> peak {peak_blocks}; impulse change {impulse:.1e}; net "
                    f"circulation change (with released) {net:.1e}")
    return Case("counter-rotating pair travelling far",
                "Lamb-Oseen pair +-1, core 0.2, separation 1, h = 0.05, t = 10 (60)",
                "the support follows the pair (and its wake); negative vorticity kept",
                "peak active blocks <= initial x (2 + distance); impulse change < 1e-3; "
                "circulation drift < 1e-12",
                run)


def thin_ellipse():
    def run(quick):
        scene = {"discretization": {"h": 0.05 if quick else 0.025},
                 "time": {"end": 0.5 if quick else 2.0},
                 "initial": {"vortex": [{"kind": "elliptical", "semi_axes": [0.25, 2.5]}]}}
        steps, _, d0, d, drift = _run_to_end(scene)
        ok = d["enstrophy"] <= d0["enstrophy"] * (1 + 1e-3) and drift < 1e-12
        return ok, (f"{steps} steps; enstrophy {d['enstrophy'] / d0['enstrophy']:.3f} "
                    f"of initial; min vorticity {d['min_vorticity']:.2f}; drift {drift:.1e}")
    return Case("10:1 ellipse", "elliptical mmz, semi-axes 0.25 x 2.5, peak 20",
                "violent filamentation, stable", "enstrophy does not grow; drift < 1e-12", run)


def long_inviscid():
    def run(quick):
        turnovers = 10 if quick else 100
        scene = _ellipse(0.1, turnovers * 4 * math.pi / 20)
        steps, end, d0, d, drift = _run_to_end(scene)
        ok = (math.isfinite(d["enstrophy"]) and d["enstrophy"] <= d0["enstrophy"] * (1 + 1e-6)
              and drift < 1e-10)
        return ok, (f"{steps} steps to t = {end:.1f}; enstrophy "
                    f"{d['enstrophy'] / d0['enstrophy']:.3f} of initial; drift {drift:.1e}; "
                    f"aspect ratio {d['aspect_ratio']:.3f}")
    return Case("long inviscid run", "elliptical vortex, h = 0.1, 10 (100) turnovers T_p",
                "no NaN; enstrophy does not grow", "finite; enstrophy <= initial; drift < 1e-10",
                run)


def matrix() -> list:
    """All rows of the stability matrix."""
    return ([stiff_diffusion(d) for d in (0.1, 1, 10, 100, 1000)]
            + [cfl(c) for c in (0.1, 0.25, 0.5, 1.0, 2.0)]
            + [fixed_dt_above_limit(), intense_vorticity(), thin_core(), travelling_pair(),
               thin_ellipse(), long_inviscid()])


PENDING = [
    ("refinement that would oscillate", "needs nested levels (AMR issue)"),
    ("a level jump of more than one", "needs nested levels (AMR issue)"),
    ("an adaptive map driven to fold", "needs adaptive global mappings (AGM issue)"),
]


def table(quick: bool = False) -> str:
    """Run every case and return the matrix as a Markdown table."""
    lines = ["| case | parameters | expected | criterion | observed | passed | seconds |",
             "|---|---|---|---|---|---|---|"]
    for case in matrix():
        start = time.perf_counter()
        passed, observed = case.run(quick)
        seconds = time.perf_counter() - start
        lines.append(f"| {case.name} | {case.parameters} | {case.expected} | {case.criterion} "
                     f"| {observed.replace('|', '/')} | {'yes' if passed else '**no**'} "
                     f"| {seconds:.1f} |")
    for name, why in PENDING:
        lines.append(f"| {name} | | | | not yet: {why} | | |")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys
    print(table(quick="--quick" in sys.argv[1:]))
