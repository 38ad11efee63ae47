"""Cost per particle-step of nested levels against one uniform level, stage by stage.

Runs the elliptical vortex on two levels (h0 = 0.02, finest 0.01, blocks of 8, refine
tolerance 5e-3: the configuration of docs/amr.md) and uniform at the finest spacing
(M'6, CFL 0.1, as the AMR scene) to ``--start``, then times the steps to ``--end``
(compilation and the early, small hierarchy excluded) and prints microseconds per
particle-step for both, their ratio, and the hierarchy's stages.

    python benchmarks/amr_cost.py [--start 0.9] [--end 1.0]     # about 2 minutes
"""

import argparse
import os

import taichi_mr as tm

AMR = {"discretization.h": 0.02, "multiresolution.levels": 2, "discretization.block": 8,
       "multiresolution.refine_tolerance": 5e-3}
UNIFORM = {"discretization.h": 0.01, "discretization.remesh_kernel": "mp6",
           "time.lagrangian_cfl": 0.1}


def window(scene: str, overrides: dict, start: float, end: float):
    """(us per particle-step, mean particles, stage seconds) over [start, end]."""
    with tm.Simulation(tm.load_scene(scene, {**overrides, "time.end": end})) as sim:
        sim.run(start)
        sim.timers.reset()
        wall, particle_steps, steps = sim.wall_time, sim.particle_steps, sim.step_count
        sim.run(end)
        wall = sim.wall_time - wall
        particle_steps = sim.particle_steps - particle_steps
        steps = sim.step_count - steps
        return 1e6 * wall / particle_steps, particle_steps / steps, sim.timers.as_dict()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", type=float, default=0.9)
    parser.add_argument("--end", type=float, default=1.0)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    amr, amr_particles, stages = window("elliptical-vortex-amr", AMR, args.start, args.end)
    uniform, uniform_particles, _ = window("elliptical-vortex", UNIFORM, args.start, args.end)
    print(f"t = {args.start:g} ... {args.end:g}, load {load:.1f}-{os.getloadavg()[0]:.1f}")
    print(f"AMR, 2 levels:    {amr:.2f} us per particle-step ({amr_particles:,.0f} particles)")
    print(f"uniform h = 0.01: {uniform:.2f} us per particle-step ({uniform_particles:,.0f} "
          f"particles)")
    print(f"ratio: {amr / uniform:.2f}")
    total = sum(stages.values())
    print("AMR stages: " + ", ".join(f"{name} {100 * seconds / total:.0f}%" for name, seconds
                                     in sorted(stages.items(), key=lambda kv: -kv[1])))


if __name__ == "__main__":
    main()
