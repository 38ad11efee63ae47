"""The stability matrix: stiff and extreme cases, each with its criterion.

Every case builds a scene, runs it (``quick`` for the default test suite, full for the
documented table), and returns its observations and whether its criterion holds.
``python -m taichi_mr.studies.stability > table.md`` regenerates the table (``--quick``:
the quick versions; ``--multiresolution``: the AMR and mapped rows only);
``tests/stability/test_matrix.py`` (uniform rows) and ``test_multiresolution.py`` (AMR
and mapped rows) run the quick versions (``-m slow``: the full ones).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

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
    """Taylor-Green cell with nu dt / h^2 = ``number``: explicit PSE with sub-steps. A
    step of that stiffness damps the cell by exp(-2 number (k h)^2), so the lattice is
    refined with the number until the exact field keeps at least a quarter of its
    start over the run (1 step quick, 4 full; a PSE's relative error grows with the
    decay it has integrated), and the error is measured against the exact field at
    the end."""
    def run(quick):
        steps, dt = (1 if quick else 4), 0.05
        n = lattice_for_stiffness(number, steps)
        h = 2 * math.pi / n
        scene = {"discretization": {"h": h, "diffusion": "pse"}, "domain": {"kind": "periodic"},
                 "flow": {"viscosity": number * h * h / dt},
                 "time": {"dt": dt, "end": steps * dt},
                 "initial": {"vortex": [{"kind": "taylor-green"}]}}
        with Simulation(scene) as sim:
            sim.run()
            errors = exact_vorticity_errors(sim)
            left = math.exp(-2 * sim.model.viscosity * sim.time)     # k = 1
            substeps = sim.model.diffusion.last_substeps
        error = errors["relative_max"]
        ok = math.isfinite(error) and error < 5e-3
        return ok, (f"n = {n}; {substeps} sub-steps per step; the exact field keeps "
                    f"{left:.1e} of its peak; max error {error:.1e} of the exact peak")
    return Case(f"stiff diffusion, nu dt/h^2 = {number:g}",
                f"Taylor-Green, dt = 0.05, nu = {number:g} h^2/dt, 1 (4) steps, n^2 nodes "
                "(n the smallest power of 2 >= 64 keeping exp(-2 nu k^2 t) >= 1/4)",
                "stable; sub-steps grow like nu dt/h^2",
                "finite; max error vs the exact field at the end < 5e-3 of its peak", run)


def lattice_for_stiffness(number: float, steps: int) -> int:
    """The smallest power of two n >= 64 for which ``steps`` steps of stiffness
    nu dt / h^2 = ``number`` damp a Taylor-Green cell (k = 1, h = 2 pi / n) by at most
    a factor 4: 2 number steps (2 pi / n)^2 <= ln 4. (At n = 32 the second-order PSE
    with eps = h misses the cell's decay rate by 1%: 0.76% of the field after one step
    at nu dt / h^2 = 10, more than the row allows.)"""
    n = 64
    while 2 * number * steps * (2 * math.pi / n) ** 2 > math.log(4):
        n *= 2
    return n


def cfl(coefficient: float, amr: bool = False):
    """Elliptical vortex at Lagrangian CFL ``coefficient`` (``amr``: on three nested
    levels, h = 0.08 to 0.02, where the strain carries filaments across the levels)."""
    def run(quick):
        if amr:
            scene = {**_ellipse(0.08, 0.5 if quick else 1.0, lagrangian_cfl=coefficient),
                     **_amr_settings(levels=3, refine_tolerance=1e-3, coarsen_tolerance=2.5e-4)}
        else:
            scene = _ellipse(0.05, 0.5 if quick else 1.0, lagrangian_cfl=min(coefficient, 1.0))
        if coefficient > 1.0:
            try:
                Simulation({**scene, "time": {"end": 1.0, "lagrangian_cfl": coefficient}})
            except SceneError as err:
                return True, f"refused: {err}"
            return False, "accepted a CFL number above the limit"
        steps, _, d0, d1, drift = _run_to_end(scene)
        loss = 1 - d1["enstrophy"] / d0["enstrophy"]
        growth = d1["max_vorticity"] / d0["max_vorticity"] - 1
        if coefficient <= 0.25:
            ok = math.isfinite(loss) and growth < 0.05 and loss < 0.05
        else:
            ok = math.isfinite(loss) and growth < 0.15
        ok = ok and drift < 1e-12
        return ok, (f"{steps} steps; enstrophy loss {100 * loss:.1f}%, max vorticity "
                    f"{100 * growth:+.1f}%, aspect ratio {d1['aspect_ratio']:.3f}; "
                    f"circulation drift {drift:.1e}")
    expected = "stable, accurate" if coefficient <= 0.25 else (
        "stable, inaccurate" if coefficient <= 1 else "refused with a clear message")
    if amr:
        return Case(f"AMR: strained ellipse at Lagrangian CFL C = {coefficient:g}",
                    "elliptical vortex, 3 levels h = 0.08 / 0.04 / 0.02, tolerance 1e-3, "
                    "t = 0.5 (1)", expected,
                    "C <= 1: finite, max vorticity grows < 15%, circulation drift < 1e-12; "
                    "C > 1: SceneError", run)
    return Case(f"Lagrangian CFL C = {coefficient:g}", "elliptical vortex, h = 0.05, t = 0.5 (1)",
                expected, "C <= 0.25: max vorticity grows < 5%, enstrophy loss < 5%; "
                "C <= 1: finite, growth < 15%; C > 1: SceneError; circulation drift < 1e-12",
                run)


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
        drift = abs(d["circulation"] + sim.model.released["circulation"] - d0["circulation"])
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
            blocks0 = support.active_block_count(sim.model.level)
            peak_blocks = blocks0
            x0 = sim.diagnostics()["linear_impulse_x"]
            gamma0 = sim.diagnostics()["circulation"]
            while sim.time < sim.end_time:
                sim.step(until=sim.end_time)
                peak_blocks = max(peak_blocks, support.active_block_count(sim.model.level))
            d = sim.diagnostics()
            x, y, omega = sim.model.lattice_vorticity()
            weights = omega.clip(min=0)
            travelled = abs(float((x * weights).sum() / weights.sum()))
            net = d["circulation"] + sim.model.released["circulation"] - gamma0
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


# -- multiresolution: nested levels (AMR) ------------------------------------------------
def _amr_settings(**multiresolution):
    """Scene sections of an AMR run on a 128-node level 0 (each level its own tree)."""
    return {"domain": {"capacity": 128},
            "multiresolution": {"mode": "amr", "buffer": 2, **multiresolution}}


def _sharp_vortex(**overrides):
    """Lamb-Oseen vortex of core 0.08 (2 spacings of level 0 at h = 0.04), off the lattice."""
    return {"kind": "lamb-oseen", "center": [0.31, -0.23], "circulation": 1.0, "core": 0.08,
            **overrides}


def _composite_error(sim) -> float:
    """Max |composite vorticity - exact| at 4000 points around the vortex, relative to the
    exact peak."""
    from ..scenes.initial import total_vorticity
    points = np.random.default_rng(0).uniform(-0.5, 0.5, (4000, 2)) + sim.model.vortices[0].center
    exact = total_vorticity(sim.model.vortices, points[:, 0], points[:, 1], sim.time, sim.model.viscosity)
    return float(np.abs(sim.vorticity_at(points) - exact).max() / np.abs(exact).max())


def particle_circulation(sim) -> float:
    """The circulation of every level's particles plus what was released: conserved.
    (The AMR diagnostic ``circulation`` samples the composite on the finest level's box,
    which cuts the tail of coarse levels; see tests/stability/test_multiresolution.py.)"""
    return float(sim.model.particles()[1].sum()) + sim.model.released["circulation"]


def _net_drift(sim, gamma0) -> float:
    """|particle circulation - initial| relative to the initial circulation."""
    return abs(particle_circulation(sim) - gamma0) / abs(gamma0)


def amr_stiff_diffusion(number: float):
    """Viscous sharp vortex on 3 levels with nu dt / h_finest^2 = ``number``: each level
    diffuses its share with its own PSE (``discretization.diffusion = "pse"``; the
    default heat kernel takes one step whatever the number) and its own sub-steps."""
    def run(quick):
        dt, finest = 0.01, 0.01
        scene = {"discretization": {"h": 0.04, "diffusion": "pse"},
                 "flow": {"viscosity": number * finest**2 / dt},
                 "time": {"dt": dt, "end": dt * (1 if quick else 4)},
                 "initial": {"vortex": [_sharp_vortex()]},
                 **_amr_settings(levels=3, refine_tolerance=3e-3, coarsen_tolerance=7.5e-4)}
        with Simulation(scene) as sim:
            start = sim.model.level_particles()
            gamma0 = particle_circulation(sim)
            sim.run()
            substeps = [d.last_substeps for d in sim.model.diffusions]
            error, drift = _composite_error(sim), _net_drift(sim, gamma0)
        ok = (start[-1] > 0 and substeps[-1] >= 2 * number and math.isfinite(error)
              and error < 1e-2 and drift < 1e-12)
        return ok, (f"particles per level at start {start}; sub-steps per level {substeps}; "
                    f"max error {error:.1e} of the exact peak; circulation drift {drift:.1e}")
    return Case(f"AMR: stiff diffusion, nu dt/h_finest^2 = {number:g}",
                "Lamb-Oseen core 0.08, 3 levels h = 0.04 / 0.02 / 0.01, PSE, dt = 0.01, "
                f"nu = {number:g} h_finest^2/dt, 1 (4) steps",
                "stable; the finest level's sub-steps grow like nu dt/h_finest^2",
                "finest level populated; its sub-steps >= 2 nu dt/h^2; max error vs exact "
                "< 1e-2 of the peak; circulation drift < 1e-12", run)


def amr_tolerance(refine: float):
    """Inviscid sharp vortex with refine_tolerance ``refine`` (coarsen: a quarter of it):
    1e-9 refines wherever there is vorticity, 0.5 nowhere (level 0 alone). The level
    that holds every particle must behave as one uniform level of its spacing: the
    enstrophy change and the error against the exact (steady) vortex are measured
    against those of a uniform run at that spacing."""
    def run(quick):
        base = {"discretization": {"h": 0.04}, "time": {"end": 0.1 if quick else 0.5},
                "initial": {"vortex": [_sharp_vortex()]}}
        scene = {**base, **_amr_settings(levels=3, refine_tolerance=refine,
                                         coarsen_tolerance=refine / 4, adapt_every=2)}
        with Simulation(scene) as sim:
            counts = sim.model.level_particles()
            gamma0, enstrophy0 = particle_circulation(sim), sim.diagnostics()["enstrophy"]
            sim.run()
            change = sim.diagnostics()["enstrophy"] / enstrophy0 - 1
            drift = _net_drift(sim, gamma0)
            error = _composite_error(sim)
        owner = len(counts) - 1 if refine < 1e-6 else 0
        uniform = {**base, "discretization": {"h": 0.04 / 2**owner}}
        with Simulation(uniform) as reference:
            enstrophy0 = reference.diagnostics()["enstrophy"]
            reference.run()
            reference_change = reference.diagnostics()["enstrophy"] / enstrophy0 - 1
            reference_error = _composite_error(reference)
        ok = (math.isfinite(change) and counts[owner] == sum(counts) and drift < 1e-12
              and abs(change - reference_change) <= 0.2 * abs(reference_change) + 1e-3
              and error <= 1.2 * reference_error + 1e-3)
        return ok, (f"{sim.step_count} steps; particles per level at start {counts}; "
                    f"enstrophy {100 * change:+.2f}% (uniform h = {0.04 / 2**owner:g}: "
                    f"{100 * reference_change:+.2f}%); max error {error:.1e} of the exact "
                    f"peak (uniform: {reference_error:.1e}); circulation drift {drift:.1e}")
    return Case(f"AMR: refine tolerance {refine:g}",
                f"Lamb-Oseen core 0.08, 3 levels, refine {refine:g}, coarsen {refine / 4:g}, "
                "t = 0.1 (0.5); a uniform run at the owning level's spacing",
                "the finest level holds everything (1e-9), level 0 alone (0.5); stable",
                "every particle on the finest level (1e-9) / on level 0 (0.5); enstrophy "
                "change within 20% (+-1e-3) of the uniform run's; max error vs exact "
                "within 1.2x (+1e-3) of the uniform run's; particle circulation drift "
                "< 1e-12", run)


def _nesting_faults(hierarchy) -> int:
    """Blocks of level l + 1 whose area is refined but whose level-l parent, with its
    buffer, is not: each would put a level jump of more than one beside them."""
    from scipy import ndimage
    faults = 0
    structure = np.ones((2 * hierarchy.buffer + 1,) * 2, dtype=bool)
    for l in range(1, len(hierarchy.refined)):
        fine = hierarchy.refined[l]
        parent = fine.reshape(fine.shape[0] // 2, 2, fine.shape[1] // 2, 2).any(axis=(1, 3))
        if parent.any():
            faults += int((ndimage.binary_dilation(parent, structure) & ~hierarchy.refined[l - 1]).sum())
    return faults


def _core_coverage(sim) -> float:
    """Fraction of the nodes with |omega| >= 10% of the peak that the finest level owns."""
    x, y, omega = sim.model.composite()
    hierarchy = sim.model.hierarchy
    finest = hierarchy.levels[-1]
    core = np.abs(omega) >= 0.1 * np.abs(omega).max()
    p = finest.to_index_units(np.stack([x[core], y[core]], axis=1))
    blocks = (np.floor(p).astype(int) // (2 * hierarchy.block))
    return float(hierarchy.refined[-1][blocks[:, 0], blocks[:, 1]].mean())


def _track_pair(quick):
    """Run the sharp counter-rotating pair on 3 levels, adapting every step; returns the
    steps, the distance travelled, the worst core coverage, the nesting faults summed
    over the adaptations, the blocks whose flag changed twice or more, the impulse change."""
    scene = {"discretization": {"h": 0.04}, "time": {"end": 0.4 if quick else 1.6},
             "initial": {"vortex": [_sharp_vortex(center=[0.0, 0.2]),
                                    _sharp_vortex(center=[0.0, -0.2], circulation=-1.0)]},
             **_amr_settings(levels=3, refine_tolerance=1e-3,
                             coarsen_tolerance=2.5e-4, adapt_every=1)}
    with Simulation(scene) as sim:
        impulse0 = sim.diagnostics()["linear_impulse_x"]
        history = [f.copy() for f in sim.model.hierarchy.refined]
        changes = [np.zeros_like(f, dtype=int) for f in history]
        coverage, faults = 1.0, 0
        while sim.time < sim.end_time:
            sim.step(until=sim.end_time)
            coverage = min(coverage, _core_coverage(sim))
            faults += _nesting_faults(sim.model.hierarchy)
            for count, old, new in zip(changes, history, sim.model.hierarchy.refined):
                count += old != new
            history = [f.copy() for f in sim.model.hierarchy.refined]
        d = sim.diagnostics()
        x, _, omega = sim.model.composite()
        weights = omega.clip(min=0)
        travelled = abs(float((x * weights).sum() / weights.sum()))
        impulse = abs(d["linear_impulse_x"] - impulse0) / abs(impulse0)
        flips = int(sum((c >= 2).sum() for c in changes))
        return sim.step_count, travelled, coverage, faults, flips, impulse


def amr_moving_pair():
    """A sharp counter-rotating pair travelling across the level boundaries, adapting
    every step: the refinement follows it, levels stay nested, flags do not oscillate."""
    def run(quick):
        steps, travelled, coverage, faults, flips, impulse = _track_pair(quick)
        ok = (travelled > (0.15 if quick else 0.6) and coverage == 1.0 and faults == 0
              and flips == 0 and impulse < 1e-2)
        return ok, (f"{steps} steps; travelled {travelled:.2f} (finest blocks are 0.16 "
                    f"wide); cores owned by the finest level: {100 * coverage:.0f}% at the "
                    f"worst step; nesting faults {faults}; blocks switched back {flips}; "
                    f"impulse change {impulse:.1e}")
    return Case("AMR: pair moving across level boundaries",
                "Lamb-Oseen pair +-1, core 0.08, separation 0.4, 3 levels, tolerances 1e-3 / "
                "2.5e-4, adapt every step, t = 0.4 (1.6)",
                "the finest level follows the cores; levels stay nested (jumps of one); "
                "hysteresis: no block switches back and forth",
                "travelled > 0.15 (0.6); every core node owned by the finest level after "
                "every step; no block whose parent (with buffer) is unrefined; no block "
                "changed twice; impulse change < 1e-2", run)


def amr_nan_in_fine_level():
    """NaN put into the finest level after step 3 of a run folder that checkpoints every
    step: the guard of the checkpoint stops the run with NumericalError, and
    checkpoint.h5 keeps step 2."""
    def run(quick):
        import tempfile
        from ..io.run_folder import RunFolder
        from ..lattice import support
        from ..simulation import Callback

        def poison(sim):
            if sim.step_count == 3:
                level = sim.model.hierarchy.levels[-1]
                i0, j0, i1, j1 = support.active_node_bounds(level)
                values = support.read_dense(level, i0, j0, i1 - i0, j1 - j0)
                i, j = np.unravel_index(np.abs(values).argmax(), values.shape)
                level.omega[i0 + i, j0 + j] = math.nan

        scene = {**_ellipse(0.08, 1.0), "output": {"checkpoint_every": 1e-3, "check_every": 2},
                 **_amr_settings(levels=3, refine_tolerance=1e-3, coarsen_tolerance=2.5e-4)}
        with tempfile.TemporaryDirectory() as folder, Simulation(scene) as sim:
            outputs = RunFolder(folder, sim)
            try:
                sim.run(callbacks=[Callback(poison), *outputs.callbacks()])
                return False, "ran through the NaN"
            except NumericalError as err:
                message = str(err)
            finally:
                outputs.close()
            with Simulation.from_checkpoint(f"{folder}/checkpoint.h5") as kept:
                step, enstrophy = kept.step_count, kept.diagnostics()["enstrophy"]
                populated = kept.model.level_particles()[-1] > 0
        ok = ("NaN or Inf at step 3" in message and "\n" not in message and step == 2
              and math.isfinite(enstrophy) and populated)
        return ok, (f"stopped: {message} checkpoint.h5 holds step {step}, finite "
                    f"({'all' if populated else 'not all'} levels populated)")
    return Case("AMR: NaN injected into the finest level",
                "elliptical vortex, 3 levels h = 0.08 / 0.04 / 0.02; NaN after step 3; NaN "
                "check every 2 steps, checkpoint every step",
                "stopped with a clear message; the last good checkpoint intact",
                "NumericalError of one line naming step 3; checkpoint.h5 of step 2 loads, "
                "finite, finest level populated", run)


# -- multiresolution: a mapped level -----------------------------------------------------
def _mapped(n, end, **overrides):
    """lamb-oseen-mapped with n x n particles to ``end``, with dotted-key overrides."""
    from ..scenes.loader import load_scene
    return load_scene("lamb-oseen-mapped",
                      {"discretization.h": 3 / n, "time.end": end, **overrides})


def _mapped_error(sim) -> float:
    """Max |omega - exact| on the mapped nodes relative to the exact peak."""
    return exact_vorticity_errors(sim)["relative_max"]


def mapped_clustering(strength: float):
    """Lamb-Oseen on a sinh map of ``strength`` per axis: spacing ratios 3:1 to 139:1."""
    limit = 3e-2 if strength <= 4 else 0.1
    def run(quick):
        scene = _mapped(32, 0.5 if quick else 2.0, **{"multiresolution.map.strength":
                                                      [strength, strength]})
        try:
            sim = Simulation(scene)
        except SceneError as err:        # the row expects every strength to run
            return False, f"refused: {err}"
        with sim:
            spacing = np.diff(sim.model.solver.nodes[:, 0, 0])
            gamma0 = sim.diagnostics()["circulation"]
            sim.run()
            d = sim.diagnostics()
            error = _mapped_error(sim)
        drift = abs(d["circulation"] + d["released_circulation"] - gamma0) / gamma0
        ok = math.isfinite(error) and error < limit and drift < 1e-12
        return ok, (f"{sim.step_count} steps; spacing {spacing.min():.3f} to "
                    f"{spacing.max():.3f} ({spacing.max() / spacing.min():.0f}:1); max error "
                    f"{error:.1e} of the peak; circulation drift {drift:.1e}")
    return Case(f"mapped: sinh clustering of strength {strength:g}",
                f"Lamb-Oseen core 0.2, nu = 0.005, 32^2 particles on [-1.5, 1.5]^2, strength "
                f"{strength:g} per axis, t = 0.5 (2)",
                "stable; accurate up to strength 4, the error grows beyond",
                f"finite; max error vs exact < {limit:g} of the peak; circulation drift "
                "(released included) < 1e-12", run)


def mapped_stiff_diffusion(number: float):
    """Lamb-Oseen on the clustered map with nu dt / h_min^2 = ``number``, h_min the
    smallest physical spacing: the anisotropic PSE's explicit sub-steps, against a
    reference run of the same lattice with dt / 10."""
    def run(quick):
        dt = 0.05
        with Simulation(_mapped(32, dt)) as probe:
            h_min = float(np.diff(probe.model.solver.nodes[:, 0, 0]).min())
        fields, substeps = [], []
        for step in (dt, dt / 10):
            scene = _mapped(32, dt * (1 if quick else 4),
                            **{"time.dt": step, "flow.viscosity": number * h_min**2 / dt})
            with Simulation(scene) as sim:
                sim.run()
                substeps.append(sim.diagnostics()["diffusion_substeps"])
                fields.append(sim.model.lattice_vorticity()[2].copy())
                error = _mapped_error(sim)
        difference = float(np.abs(fields[0] - fields[1]).max() / np.abs(fields[1]).max())
        ok = math.isfinite(difference) and difference < 5e-3 and substeps[0] >= number
        return ok, (f"{substeps[0]} sub-steps per step ({substeps[1]} at dt / 10); max "
                    f"difference from the dt / 10 run {difference:.1e} of the peak; (both: "
                    f"max error vs exact {error:.1e}, the lattice's)")
    return Case(f"mapped: stiff diffusion, nu dt/h_min^2 = {number:g}",
                "Lamb-Oseen core 0.2, 32^2 particles, strength 2 (h_min = 0.052), dt = 0.05, "
                f"nu = {number:g} h_min^2/dt, 1 (4) steps; reference dt / 10",
                "stable; sub-steps grow like nu dt/h_min^2",
                "finite; sub-steps >= nu dt/h_min^2; max difference from the reference run "
                "< 5e-3 of the peak", run)


def mapped_fmm_against_direct():
    """The same mapped run with the FMM (accuracy 1e-10) and the direct sum."""
    def run(quick):
        n, steps = (32, 3) if quick else (64, 10)
        fields = {}
        for method in ("direct", "fmm"):
            with Simulation(_mapped(n, 2.0, **{"velocity.solver": method})) as sim:
                for _ in range(steps):
                    sim.step()
                fields[method] = sim.model.lattice_vorticity()[2].copy()
        difference = float(np.abs(fields["fmm"] - fields["direct"]).max()
                           / np.abs(fields["direct"]).max())
        ok = difference < 1e-9
        return ok, f"{n}^2 particles, {steps} steps; max difference {difference:.1e} of the peak"
    return Case("mapped: FMM against the direct sum",
                "lamb-oseen-mapped, 32^2 particles 3 steps (64^2, 10 steps), accuracy 1e-10",
                "the FMM follows the direct run", "max vorticity difference < 1e-9 of the peak",
                run)


# -- multiresolution: an adaptive global map -------------------------------------------
_AGM = {"multiresolution.mode": "agm", "velocity.solver": "direct",
        "multiresolution.agm.cells": 8, "multiresolution.agm.smoothing": 1}


def _agm_run(scene):
    """Run an AGM scene: (passed conservation, observations) or a refusal."""
    try:
        sim = Simulation(scene)
    except SceneError as err:
        return None, f"refused: {err}"
    with sim:
        gamma0 = sim.diagnostics()["circulation"]
        stretch0 = sim.model.map_stretch()
        sim.run()
        d = sim.diagnostics()
        error = _mapped_error(sim)
        guard, amap, reference = sim.model.solver.guard, sim.model.solver.map, sim.model.solver.reference
    drift = abs(d["circulation"] + d["released_circulation"] - gamma0) / gamma0
    ok = math.isfinite(error) and drift < 1e-12 and guard.violation(amap, reference) is None
    return (ok, d), (f"{sim.step_count} steps, {d['map_reinitialisations']} "
                     f"re-initialisations; stretch {stretch0:.2f} -> {d['map_stretch']:.2f}; "
                     f"max error {error:.1e} of the peak; circulation drift {drift:.1e}")


def agm_driven_to_fold():
    """Map nodes that follow the flow (beta = 1) in the differential rotation of a
    Lamb-Oseen vortex: the map winds up until the guard re-initialises it."""
    def run(quick):
        scene = _mapped(32, 1.0 if quick else 3.0, **{
            **_AGM, "multiresolution.agm.alpha": 2.0, "multiresolution.agm.flow_fraction": 1.0,
            "multiresolution.agm.relaxation_time": 10.0, "multiresolution.agm.max_aspect": 6.0})
        result, observed = _agm_run(scene)
        if result is None:
            return False, observed
        ok, d = result
        return ok and d["map_reinitialisations"] >= 1, observed
    return Case("agm: a map driven to fold",
                "Lamb-Oseen core 0.2, nu = 0.005, 32^2 particles, 8^2 map cells, alpha 2, "
                "beta = 1 (nodes follow the flow), tau = 10, guard aspect ratio 6, t = 1 (3)",
                "the winding map is re-initialised before it folds",
                "finite; >= 1 re-initialisation; the map within the guard; circulation "
                "drift (released included) < 1e-12", run)


def agm_extreme_adaptation(alpha: float):
    """An aggressive monitor (scale ``alpha``, one smoothing pass, cap 15): refused before
    the run when the first map breaks the guard, otherwise stable."""
    def run(quick):
        scene = _mapped(32, 0.5 if quick else 2.0, **{
            **_AGM, "multiresolution.agm.alpha": alpha, "multiresolution.agm.max_ratio": 15.0})
        result, observed = _agm_run(scene)
        return (result is None and "map guard" in observed) or bool(result and result[0]), \
            observed
    return Case(f"agm: monitor scale alpha = {alpha:g}",
                "Lamb-Oseen core 0.2, 32^2 particles, 8^2 map cells, 1 smoothing pass, cap "
                "15, t = 0.5 (2)",
                "refused in one sentence, or stable",
                "a SceneError naming the map guard, or finite with circulation drift < 1e-12 "
                "and the map within the guard", run)


def multiresolution_matrix() -> list:
    """The rows of nested (AMR) and mapped levels."""
    return ([amr_stiff_diffusion(d) for d in (1, 10, 100)]
            + [amr_tolerance(t) for t in (1e-9, 0.5)]
            + [amr_moving_pair(), amr_nan_in_fine_level()]
            + [cfl(c, amr=True) for c in (0.5, 1.0)]
            + [mapped_clustering(s) for s in (2, 4, 6)]
            + [mapped_stiff_diffusion(d) for d in (10, 100)]
            + [mapped_fmm_against_direct()]
            + [agm_driven_to_fold()] + [agm_extreme_adaptation(a) for a in (4, 40)])


def uniform_matrix() -> list:
    """The rows of a single uniform level."""
    return ([stiff_diffusion(d) for d in (0.1, 1, 10, 100, 1000)]
            + [cfl(c) for c in (0.1, 0.25, 0.5, 1.0, 2.0)]
            + [fixed_dt_above_limit(), intense_vorticity(), thin_core(), travelling_pair(),
               thin_ellipse(), long_inviscid()])


def matrix() -> list:
    """All rows of the stability matrix."""
    return uniform_matrix() + multiresolution_matrix()


def table(quick: bool = False, cases=None) -> str:
    """Run ``cases`` (default: every case) and return the matrix as a Markdown table."""
    lines = ["| case | parameters | expected | criterion | observed | passed | seconds |",
             "|---|---|---|---|---|---|---|"]
    for case in matrix() if cases is None else cases:
        start = time.perf_counter()
        passed, observed = case.run(quick)
        seconds = time.perf_counter() - start
        lines.append(f"| {case.name} | {case.parameters} | {case.expected} | {case.criterion} "
                     f"| {observed.replace('|', '/')} | {'yes' if passed else '**no**'} "
                     f"| {seconds:.1f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys
    arguments = sys.argv[1:]
    print(table(quick="--quick" in arguments,
                cases=multiresolution_matrix() if "--multiresolution" in arguments else None))
