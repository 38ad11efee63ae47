"""The nested velocity at the particles against one free-space solve of the same
composite vorticity at the finest spacing, level by level.

Two scenes: the sharp and the broad Lamb-Oseen vortex of
``tests/multiresolution/test_nested.py`` on three levels (to t = 0.1; its scene and
its uniform reference solve are imported from there), and the built-in
``elliptical-vortex-amr`` (three levels from h = 0.04, to ``--times``). Each
particle's first-stage velocity (on its node: what the step uses) is compared with
the uniform solve's at its position; printed: per level the particles held and the
largest difference relative to max |u|, and the root the solve started from.

    PYTHONPATH=. python benchmarks/nested_velocity_error.py    # about a minute
"""

import argparse

import numpy as np

import taichi_mr as tm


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
    from tests.multiresolution.test_nested import uniform_velocity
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
    # the tests' scene: importable with the repository root on the path
    from tests.multiresolution.test_nested import scene as two_vortices
    cases = [("two vortices, 3 levels from h = 0.04, t = 0.1", two_vortices(),
              two_vortices(**{"multiresolution.mode": "uniform", "domain.capacity": 1024}))]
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
