"""Cost per particle-step of nested levels against one uniform level, stage by stage.

Runs the elliptical vortex on two levels (h0 = 0.02, finest 0.01, blocks of 8, refine
tolerance 5e-3: the configuration of docs/amr.md) and uniform at the finest spacing
(M'6, CFL 0.1, as the AMR scene) to ``--start``, then times the steps to ``--end``,
one step of each in turn so that both see the same load (compilation and the early,
small hierarchy excluded), and prints microseconds per particle-step for both, their
ratio, and the hierarchy's stages.

    python benchmarks/amr_cost.py [--start 0.9] [--end 1.0]     # about 2 minutes
"""

import argparse
import os

import taichi_mr as tm

AMR = {"discretization.h": 0.02, "multiresolution.levels": 2, "discretization.block": 8,
       "multiresolution.refine_tolerance": 5e-3}
UNIFORM = {"discretization.h": 0.01, "discretization.remesh_kernel": "mp6",
           "time.lagrangian_cfl": 0.1}


def windows(runs: dict, start: float, end: float) -> dict:
    """Per run name: (us per particle-step, mean particles, stage seconds) over
    [start, end], the runs stepped in turn (one step each) so that they share the
    machine's load."""
    sims = {name: tm.Simulation(tm.load_scene(scene, {**overrides, "time.end": end}))
            for name, (scene, overrides) in runs.items()}
    try:
        marks = {}
        for name, sim in sims.items():
            sim.run(start)
            sim.timers.reset()
            marks[name] = (sim.wall_time, sim.particle_steps, sim.step_count)
        while any(sim.time < end for sim in sims.values()):
            for sim in sims.values():
                if sim.time < end:
                    sim.step(until=end)
        out = {}
        for name, sim in sims.items():
            wall, particle_steps, steps = (now - then for now, then in zip(
                (sim.wall_time, sim.particle_steps, sim.step_count), marks[name]))
            out[name] = (1e6 * wall / particle_steps, particle_steps / steps,
                         sim.timers.as_dict())
        return out
    finally:
        for sim in sims.values():
            sim.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", type=float, default=0.9)
    parser.add_argument("--end", type=float, default=1.0)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    results = windows({"amr": ("elliptical-vortex-amr", AMR),
                       "uniform": ("elliptical-vortex", UNIFORM)}, args.start, args.end)
    (amr, amr_particles, stages), (uniform, uniform_particles, uniform_stages) = \
        results.values()
    print(f"t = {args.start:g} ... {args.end:g}, load {load:.1f}-{os.getloadavg()[0]:.1f}")
    print(f"AMR, 2 levels:    {amr:.2f} us per particle-step ({amr_particles:,.0f} particles)")
    print(f"uniform h = 0.01: {uniform:.2f} us per particle-step ({uniform_particles:,.0f} "
          f"particles)")
    print(f"ratio: {amr / uniform:.2f}")
    for name, times in (("AMR", stages), ("uniform", uniform_stages)):
        total = sum(times.values())
        print(f"{name} stages: " + ", ".join(
            f"{stage} {100 * seconds / total:.0f}%" for stage, seconds
            in sorted(times.items(), key=lambda kv: -kv[1]) if seconds >= 0.005 * total))


if __name__ == "__main__":
    main()
