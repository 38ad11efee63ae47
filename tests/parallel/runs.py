"""The runs the MPI tests compare, each in its own processes.

``python -m tests.parallel.runs CASE OUT [CHECKPOINT]`` (under ``mpiexec -n P`` or
alone) runs a case for 20 steps and writes, on rank 0, an ``.npz`` of the whole
field and its diagnostics at the end (and at the start). With ``CHECKPOINT`` the run
first writes a checkpoint after 10 steps there (when it does not exist) or resumes
from it (when it does).
"""

import sys
from pathlib import Path

import numpy as np

STEPS = 20
CASES = {
    # the elliptical vortex: split remesh, inviscid
    "inviscid": ("elliptical-vortex", {"discretization.h": 0.02}),
    # tensor remesh, heat-kernel diffusion, a free stream and the outflow window
    "viscous": ("lamb-oseen", {"discretization.h": 0.025, "flow.free_stream": [0.6, 0.2],
                               "domain.window_x": [-1.0, 0.7]}),
    # a periodic lattice: Taylor-Green vortices, tensor remesh of a wider kernel
    "periodic": ("taylor-green", {"discretization.remesh_kernel": "lambda64",
                                  "discretization.remesh_scheme": "tensor"}),
    # the impulsively started cylinder at Re = 550 by penalization, D / 32
    "cylinder": ("cylinder-re550", {"discretization.h": 1 / 32,
                                    "time.lagrangian_cfl": 0.1}),
}


def scene(case: str):
    from taichi_mr.scenes.loader import load_scene
    name, overrides = CASES[case]
    return load_scene(name, overrides)


PROBES = [[0.0, 0.0], [0.13, -0.21], [0.4, 0.05], [3.0, 2.0]]
FORCES = ("drag_coefficient", "lift_coefficient", "drag_coefficient_impulse",
          "torque_coefficient")


def record(sim) -> dict:
    """The whole field on its box, the diagnostics, and the vorticity and velocity at
    a few points (with the largest difference between the ranks' answers)."""
    from taichi_mr.parallel.world import world
    x, y, w = sim.model.lattice_vorticity()
    d = sim.diagnostics()
    probes = np.concatenate([sim.vorticity_at(PROBES)[:, None], sim.velocity_at(PROBES)],
                            axis=1)
    spread = max(np.abs(p - probes).max() for p in world().gather(probes))
    forces = [d.get(name, np.nan) for name in FORCES]
    return {"x": x[:, 0], "y": y[0], "w": w, "time": sim.time, "probes": probes,
            "forces": forces,
            "rank_spread": spread,
            **{k: v for k, v in d.items() if isinstance(v, (int, float))}}


def main(case: str, out: str, checkpoint: str | None = None) -> None:
    from taichi_mr.parallel.world import world
    from taichi_mr.simulation import Simulation
    first = None
    if checkpoint is not None and Path(checkpoint).exists():
        sim = Simulation.from_checkpoint(checkpoint)
    else:
        sim = Simulation(scene(case))
        first = record(sim)
    while sim.step_count < STEPS:
        sim.step()
        if checkpoint is not None and sim.step_count == STEPS // 2 and first is not None:
            sim.save_checkpoint(checkpoint)
    last = record(sim)
    sim.close()
    if world().root:
        start = {f"start_{k}": v for k, v in (first or {}).items()}
        np.savez(out, **last, **start, ranks=world().size)


if __name__ == "__main__":
    main(*sys.argv[1:])
