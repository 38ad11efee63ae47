"""The nested velocity at the particles against one free-space solve of the same
composite vorticity at the finest spacing, level by level.

Two scenes: the sharp and the broad Lamb-Oseen vortex of
``tests/multiresolution/test_nested.py`` on three levels (to t = 0.1), and the
built-in ``elliptical-vortex-amr`` (three levels from h = 0.04, to ``--times``).
Each particle's first-stage velocity (on its node: what the step uses) is compared
with the uniform solve's at its position; printed: per level the particles held and
the largest difference relative to max |u|, and the root the solve started from.

    python benchmarks/nested_velocity_error.py          # about a minute
"""

import argparse
import copy

import numpy as np

import taichi_mr as tm
from taichi_mr.lattice import support

TWO_VORTICES = {
    "description": "a sharp vortex beside a broad one",
    "time": {"end": 0.1},
    "discretization": {"h": 0.04},
    "domain": {"capacity": 256},
    "multiresolution": {"mode": "amr", "levels": 3, "refine_tolerance": 1e-3,
                        "coarsen_tolerance": 2.5e-4, "adapt_every": 2},
    "initial": {"vortex": [
        {"kind": "lamb-oseen", "center": [0.6, 0.1], "circulation": 1.0, "core": 0.08},
        {"kind": "lamb-oseen", "center": [-0.5, 0.0], "circulation": 2.0, "core": 0.5}]},
}


def uniform_velocity(sim, reference_scene, points) -> np.ndarray:
    """The velocity at ``points`` of one free-space solve of ``sim``'s composite
    vorticity on ``reference_scene``'s uniform level at the finest spacing."""
    x, y, w = sim.model.composite()
    h = sim.model.levels[-1].h
    with tm.Simulation(reference_scene.with_overrides({"discretization.h": h})) as reference:
        level = reference.model.level
        level.storage.clear()
        i0 = int(round((x[0, 0] - level.origin[0]) / h))
        j0 = int(round((y[0, 0] - level.origin[1]) / h))
        support.write_dense(level, w, i0, j0)
        return reference.velocity_at(points)


def errors(sim, reference_scene) -> tuple:
    """(root, [(level, particles, max error / max |u|)])."""
    geometry = sim.model.velocity.geometry()
    sim.model.nodal_velocity(geometry)
    rows, got, where = [], [], []
    for level, i, j, _ in sim.model.particle_nodes():
        got.append(level.storage.stage_velocity[0].to_numpy()[i, j])
        x, y = level.node_positions(i, j)
        where.append(np.stack([x, y], axis=1))
        rows.append(level.index)
    want = uniform_velocity(sim, reference_scene, np.concatenate(where))
    scale = np.abs(want).max()
    out, first = [], 0
    for l, v in zip(rows, got):
        d = np.abs(v - want[first:first + len(v)]).max() / scale
        out.append((l, len(v), d))
        first += len(v)
    return geometry.root, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--times", type=float, nargs="+", default=[0.25, 0.75, 1.5])
    args = parser.parse_args()
    uniform = copy.deepcopy(TWO_VORTICES)
    del uniform["multiresolution"]
    uniform["domain"]["capacity"] = 1024
    cases = [("two vortices, 3 levels from h = 0.04, t = 0.1",
              tm.Scene.from_dict(TWO_VORTICES), tm.Scene.from_dict(uniform))]
    cases += [(f"elliptical-vortex-amr, t = {t:g}",
               tm.load_scene("elliptical-vortex-amr", {"time.end": t}),
               tm.load_scene("elliptical-vortex", {"domain.capacity": 1024}))
              for t in args.times]
    print("| case | root | level: particles, max error of max abs(u) |")
    print("|---|---|---|")
    for label, scene, reference in cases:
        with tm.Simulation(scene) as sim:
            sim.run()
            root, rows = errors(sim, reference)
        print(f"| {label} | {root} | " + "; ".join(
            f"{l}: {n:,}, {d:.1e}" for l, n, d in rows) + " |")


if __name__ == "__main__":
    main()
