"""The simulations the body tests measure, each run in a child process.

``python -m tests.bodies.runs NAME [FOLDER]`` prints the measurements of one run as
JSON on its last line; :func:`measure` runs that and parses it. The body tests build
their simulations in children because the full suite with them in its own process
ends in a segmentation fault inside Taichi's sparse runtime, in a later module's first
write into a pooled lattice (docs/bodies.md, "Known problem"); each child is a fresh
runtime, so the suite's own process never holds a lattice a body run used.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
# D / h = 32 and a step 4x the scene's: seconds, and far enough from the published
# drag that only properties any correct penalization has are asserted on it
COARSE = {"discretization.h": 1 / 32, "time.lagrangian_cfl": 0.1,
          "output.diagnostics_every": 1}
STREAM = [0.8, -0.3]
VORTEX_CENTER = [0.1, 0.2]


def stream_scene():
    from taichi_mr.scenes.schema import Scene
    return Scene.from_dict({
        "time": {"end": 0.5}, "flow": {"viscosity": 0.005, "free_stream": STREAM},
        "discretization": {"h": 0.05},
        "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.3,
                                "center": VORTEX_CENTER}]}})


def stream_run() -> dict:
    """A Lamb-Oseen vortex in a free stream: its centroid, its field against the exact
    one translated, and the velocity far from it."""
    from taichi_mr import Simulation
    from taichi_mr.scenes.initial import build_vortices
    scene = stream_scene()
    stream = np.array(STREAM)
    with Simulation(scene) as sim:
        sim.run()
        t = sim.time
        m = sim.diagnostics()
        centroid = np.array([-m["linear_impulse_y"], m["linear_impulse_x"]]) / m["circulation"]
        x, y = np.meshgrid(np.linspace(-1, 1, 41), np.linspace(-1, 1, 41))
        points = np.stack([x.ravel(), y.ravel()], axis=1) + centroid
        exact = build_vortices(scene.vortices)[0].vorticity(
            points[:, 0] - stream[0] * t, points[:, 1] - stream[1] * t, t,
            scene.get("flow.viscosity"))
        far = centroid + np.array([[6.0, 0.0], [0.0, -7.0], [-5.0, 5.0]])
        return {"time": t, "circulation": m["circulation"], "centroid": centroid.tolist(),
                "field_error": float(np.abs(sim.vorticity_at(points) - exact).max()
                                     / exact.max()),
                "far_points": far.tolist(), "far_velocity": sim.velocity_at(far).tolist()}


#: The cylinder towed through fluid at rest: the fixed one's flow in its own frame.
TOWED = {"flow.free_stream": [0.0, 0.0], "body.0.velocity": [-1.0, 0.0]}


def cylinder_run(towed: str = "", spacings: str = "32", end: str = "0.5") -> dict:
    """A cylinder at D / h = ``spacings`` and the coarse step to t = ``end``, in a
    stream or (``towed``) towed through fluid at rest: every step's diagnostics, the
    velocity at r <= 0.4 inside it (about its centre then), and the summed
    |circulation| of its particles."""
    from taichi_mr import Simulation, load_scene
    from taichi_mr.simulation import Callback
    rows = []
    overrides = {**COARSE, "discretization.h": 1 / float(spacings), "time.end": float(end),
                 **(TOWED if towed else {})}
    with Simulation(load_scene("cylinder-re550", overrides)) as sim:
        sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
        center = np.array([-sim.time if towed else 0.0, 0.0])
        r, angle = np.meshgrid([0.0, 0.1, 0.2, 0.3, 0.4], np.linspace(0, 2 * np.pi, 16))
        inside = sim.velocity_at(center + np.stack([(r * np.cos(angle)).ravel(),
                                                    (r * np.sin(angle)).ravel()], axis=1))
        gamma = sim.model.particles()[1]
    return {"rows": rows, "inside": inside.tolist(),
            "summed_circulation": float(np.abs(gamma).sum())}


#: The coarse cylinder on three nested levels whose finest has COARSE's spacing D / 32,
#: with blocks of 8 nodes (of 16, the kept region's nesting holds the whole wake).
NESTED = {"multiresolution.mode": "amr", "multiresolution.levels": 3,
          "discretization.h": 1 / 8}
SMALL_BLOCKS = {"discretization.block": 8}


def nested_run(end: str = "1.0") -> dict:
    """The coarse cylinder to t = ``end`` on nested levels (:data:`NESTED`) and on one
    uniform level of their finest spacing, both with :data:`SMALL_BLOCKS`: every
    step's diagnostics of each, the summed |circulation| of the nested particles, and
    per level the largest |vorticity| at its nodes within the region kept on the
    finest level (r < R + eps + 3 h + 8 h, h the finest spacing)."""
    from taichi_mr import Simulation, load_scene
    from taichi_mr.lattice import support
    from taichi_mr.simulation import Callback
    out = {}
    for name, overrides in (("uniform", {}), ("nested", NESTED)):
        rows = []
        with Simulation(load_scene("cylinder-re550", {**COARSE, **SMALL_BLOCKS, **overrides,
                                                      "time.end": float(end)})) as sim:
            sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
            out[name] = rows
            if name == "nested":
                out["summed_circulation"] = float(np.abs(sim.model.particles()[1]).sum())
                reach = 0.5 + (2 + 3 + 8) / 32
                out["near_body"] = []
                for level in sim.model.levels:
                    i0, j0 = (level.to_index_units(np.array([[-reach, -reach]]))[0]
                              .astype(int) - 1)
                    span = int(2 * reach / level.h) + 3
                    values = support.read_dense(level, int(i0), int(j0), span, span)
                    x, y = level.node_positions(np.arange(i0, i0 + span)[:, None],
                                                np.arange(j0, j0 + span)[None, :])
                    near = np.hypot(x, y) < reach
                    out["near_body"].append(float(np.abs(values[near]).max()))
    return out


#: The coarse cylinder towed at (-1, 0) through fluid at rest, with small blocks.
TOWED = {**COARSE, **SMALL_BLOCKS, "flow.free_stream": [0.0, 0.0], "time.end": 1.5,
         "body": [{"kind": "circle", "radius": 0.5, "velocity": [-1.0, 0.0]}]}


def towed_nested_run() -> dict:
    """The towed cylinder (:data:`TOWED`) on one uniform level and on :data:`NESTED`
    levels of the same finest spacing: every step's diagnostics of each, and per
    coarser level of the nested run at the end, whether every block within R of the
    body's centre then stays refined whatever its detail."""
    from taichi_mr import Simulation, load_scene
    from taichi_mr.simulation import Callback
    out = {}
    for name, overrides in (("uniform", {}), ("nested", NESTED)):
        rows = []
        with Simulation(load_scene("cylinder-re550", {**TOWED, **overrides})) as sim:
            sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
            out[name] = rows
            if name == "nested":
                body = sim.model.bodies.bodies[0].at(sim.time)
                out["kept_at_body"] = []
                for level, required in zip(sim.model.levels, sim.model.hierarchy.required):
                    b = level.block
                    bi, bj = np.meshgrid(np.arange(level.blocks[0]), np.arange(level.blocks[1]),
                                         indexing="ij")
                    x, y = level.node_positions((bi + 0.5) * b - 0.5, (bj + 0.5) * b - 0.5)
                    inside = body.signed_distance(x, y) < 0
                    out["kept_at_body"].append(bool(required[inside].all()))
    return out


#: A weak Lamb-Oseen vortex carried by a stream across the outflow window's edge x = 0.8
#: (no body): its self-induced velocity moves its centroid by little, the stream by much.
WINDOW_STREAM = [1.0, 0.25]
WINDOW_VORTEX = {"circulation": 0.02, "center": [0.0, 0.1]}


def window_vortex_run(mode: str = "uniform") -> dict:
    """The vortex of :data:`WINDOW_VORTEX` to t = 2 (1.2 past the window's edge by then,
    beyond the coarse level's last block there, which holds vorticity up to one
    block, 0.64, past the edge) on a uniform level or two nested ones: every tenth
    step's time, kept and released circulation, and the moments of all the
    vorticity, released included."""
    from taichi_mr import Simulation
    from taichi_mr.scenes.schema import Scene
    data = {"time": {"end": 2.0, "dt": 0.01},
            "flow": {"viscosity": 0.001, "free_stream": WINDOW_STREAM},
            "domain": {"window_x": [-1.0, 0.8]}, "discretization": {"h": 0.02},
            "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.15, **WINDOW_VORTEX}]}}
    if mode == "amr":
        data |= {"multiresolution": {"mode": "amr", "levels": 2},
                 "discretization": {"h": 0.04}}
    rows = []
    with Simulation(Scene.from_dict(data)) as sim:
        while sim.time < 2.0:
            sim.step(until=2.0)
            if sim.step_count % 10 == 0:
                m, released = sim.model.moments(), sim.model.released
                rows.append({"time": sim.time, "kept": m["circulation"],
                             "released": released["circulation"],
                             "moment_x": -m["linear_impulse_y"] + released["moment_x"],
                             "moment_y": m["linear_impulse_x"] + released["moment_y"]})
    return {"rows": rows}


#: The coarse cylinder with an outflow window a quarter diameter behind it, inside its
#: near wake.
WINDOW = {"domain.window_x": [-1.0, 0.75], "time.end": 2.5}


def window_run() -> dict:
    """The coarse cylinder (:data:`SMALL_BLOCKS`) with the outflow window of
    :data:`WINDOW`: every step's diagnostics, the released ledger, int y omega of
    the kept vorticity, and the largest x of a particle holding vorticity."""
    from taichi_mr import Simulation, load_scene
    from taichi_mr.simulation import Callback
    rows = []
    with Simulation(load_scene("cylinder-re550", {**COARSE, **SMALL_BLOCKS,
                                                  **WINDOW})) as sim:
        sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
        positions, gamma = sim.model.particles()
        return {"rows": rows, "released": sim.model.released,
                "kept_moment_y": sim.model.moments()["linear_impulse_x"],
                "largest_x": float(positions[gamma != 0, 0].max())}


#: A cylinder at rest inside a Lamb-Oseen vortex centred on it, no stream: the wall
#: brakes the swirl, so the fluid turns the body (a torque and no force).
SPIN = {"flow.free_stream": [0.0, 0.0], "time.end": 0.3,
        "initial.vortex": [{"kind": "lamb-oseen", "center": [0.0, 0.0], "core": 1.0,
                            "circulation": 6.0}]}


def spin_run() -> dict:
    """Every step's diagnostics of the cylinder in the vortex (:data:`SPIN`)."""
    from taichi_mr import Simulation, load_scene
    from taichi_mr.simulation import Callback
    rows = []
    with Simulation(load_scene("cylinder-re550", {**COARSE, **SPIN})) as sim:
        sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
    return {"rows": rows}


def restart_run(folder: str, nested: str = "") -> dict:
    """The diagnostics at t = 0.1 of a coarse cylinder (on :data:`NESTED` levels where
    ``nested``) run straight (stopping at 0.05 on the way, as the checkpointed run does)
    and resumed from a checkpoint at 0.05."""
    from taichi_mr import Simulation, load_scene
    scene = load_scene("cylinder-re550", {**COARSE, **(NESTED if nested else {}),
                                          "time.end": 0.1})
    with Simulation(scene) as straight:
        straight.run(until=0.05)
        straight.run()
        expected = straight.diagnostics(energy=False)
    with Simulation(scene) as first:
        first.run(until=0.05)
        path = first.save_checkpoint(Path(folder) / "checkpoint.h5")
    with Simulation.from_checkpoint(path) as resumed:
        resumed.run()
        return {"expected": expected, "resumed": resumed.diagnostics(energy=False)}


def study_run() -> dict:
    """The cylinder study on a short ladder: finest spacings D/8 and D/16 against D/32,
    to T = 1, the drag compared from T = 0.5; its result rows."""
    from dataclasses import replace
    from taichi_mr.studies.builtin import STUDIES
    from taichi_mr.studies.study import run_study
    study = STUDIES["cylinder"]
    uniform, nested = study.methods
    short = replace(study, quick_spacings=[1 / 8, 1 / 16, 1 / 32], quick_end_time=0.5,
                    history_start=0.25,
                    methods=[uniform, replace(nested, quick_spacings=[0.5, 0.25, 0.125])])
    return {"rows": run_study(short, quick=True, progress=None)}


def surface_run(spacings: str = "64", cfl: str = "0.05", end: str = "1.0") -> dict:
    """The cylinder at D / h = ``spacings`` and Lagrangian CFL ``cfl``: at t = end / 4,
    end / 2 and ``end``, the penalization's drag and the integrals of the wall
    distributions (pressure and friction)."""
    from taichi_mr import Simulation, load_scene
    from taichi_mr.bodies.surface import wall_distributions
    out = []
    scene = load_scene("cylinder-re550", {"discretization.h": 1 / float(spacings),
                                          "time.lagrangian_cfl": float(cfl),
                                          "time.end": float(end)})
    with Simulation(scene) as sim:
        for t in (float(end) / 4, float(end) / 2, float(end)):
            sim.run(until=t)
            wall = wall_distributions(sim.model)[0]
            out.append({"time": sim.time,
                        "drag": sim.diagnostics(energy=False)["drag_coefficient"],
                        "pressure_drag": wall["pressure_drag"],
                        "friction_drag": wall["friction_drag"],
                        "upper_front_vorticity": float(wall["vorticity"][
                            (wall["angle"] > 100) & (wall["angle"] < 170)].max())})
    return {"rows": out}


def penalization_run() -> dict:
    """A cylinder (D = 1, D / h = 32) in a uniform stream U = (1, 0) with no vorticity
    yet, penalized once with 1 to 4 iterations: per count, the largest and r.m.s.
    speed, over the nodes where chi = 1, of the velocity the new vorticity induces
    with the stream, and the force."""
    from taichi_mr.bodies.geometry import Circle
    from taichi_mr.bodies.penalization import Penalization
    from taichi_mr.lattice import support
    from taichi_mr.lattice.level import Level
    from taichi_mr.velocity.freespace import FreeSpaceSolver
    h, n = 1 / 32, 256
    out = []
    for iterations in (1, 2, 3, 4):
        level = Level(h, (-n // 2 * h, -n // 2 * h), (n, n))
        try:
            body = Penalization([Circle("cylinder", (0.0, 0.0), 0.5)], 1e8, 2 * h, level,
                                iterations)
            body.place(0.0)
            u, v = np.ones((n, n)), np.zeros((n, n))
            force = body.apply(level, u, v, (0, 0, n, n), 1e-3)[0]
            solver = FreeSpaceSolver(h)
            work = solver.workspace(n, n)
            work[:] = support.read_dense(level, 0, 0, n, n)
            iu, iv = (c[:n, :n] for c in solver.velocity(work, n, n))
            i0, j0, i1, j1 = body.window
            inside = body.chi == 1.0
            speed = np.hypot(1.0 + iu[i0:i1, j0:j1], iv[i0:i1, j0:j1])[inside]
            out.append({"iterations": iterations, "max": float(speed.max()),
                        "rms": float(np.sqrt((speed**2).mean())), "force": force.tolist()})
        finally:
            level.close()
    return {"rows": out}


def naca_run() -> dict:
    """A NACA 0012 profile (chord 1, D / h = 100, nu = 1e-3) in a stream U = (1, 0) to
    t = 0.25, at 0 and 10 degrees: the last diagnostics of each."""
    from taichi_mr import Simulation
    from taichi_mr.scenes.schema import Scene
    out = {}
    for angle in (0.0, 10.0):
        scene = Scene.from_dict({
            "time": {"end": 0.25, "lagrangian_cfl": 0.1},
            "flow": {"viscosity": 1e-3, "free_stream": [1.0, 0.0]},
            "discretization": {"h": 0.01}, "domain": {"capacity": 1024},
            "body": [{"kind": "naca", "code": "0012", "angle_of_attack": angle}]})
        with Simulation(scene) as sim:
            sim.run()
            out[str(angle)] = sim.diagnostics(energy=False)
    return out


#: A cylinder in fluid at rest ramped from rest to velocity (-1, 0) over 0.2: a
#: constant acceleration of 5, at a viscosity too small to matter before t = 0.15.
ACCELERATING = {"flow.free_stream": [0.0, 0.0], "flow.viscosity": 1e-5, "time.end": 0.15,
                "body": [{"kind": "circle", "radius": 0.5, "velocity": [-1.0, 0.0],
                          "motion": "ramp", "motion_duration": 0.2}]}
#: The same flow seen from the body: the cylinder at rest in a stream ramped from rest
#: to (1, 0) over 0.2.
ACCELERATING_STREAM = {**ACCELERATING, "flow.free_stream": [1.0, 0.0],
                       "flow.free_stream_ramp": 0.2,
                       "body": [{"kind": "circle", "radius": 0.5}]}


def accelerating_run(spacings: str = "64,128", frame: str = "fluid") -> dict:
    """Per D / h of ``spacings``, the two drag estimates of the accelerating cylinder
    (:data:`ACCELERATING`; in the body's ``frame``, :data:`ACCELERATING_STREAM`),
    averaged over 0.05 <= t <= 0.15."""
    from taichi_mr import Simulation, load_scene
    from taichi_mr.simulation import Callback
    out = {}
    for n in spacings.split(","):
        rows = []
        flow = ACCELERATING if frame == "fluid" else ACCELERATING_STREAM
        scene = load_scene("cylinder-re550", {**COARSE, **flow,
                                              "discretization.h": 1 / int(n)})
        with Simulation(scene) as sim:
            sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
        kept = [r for r in rows if r["time"] >= 0.05]
        out[n] = {name: float(np.mean([r[name] for r in kept]))
                  for name in ("drag_coefficient", "drag_coefficient_impulse")}
    return out


def spinning_run(nested: str = "", towed: str = "") -> dict:
    """A cylinder spun impulsively at angular velocity 2 in fluid at rest (nu = 0.01),
    D / 64 (on two nested levels where ``nested``; towed at (-1, 0) as well where
    ``towed``), to t = 0.2: every step's
    diagnostics, the vorticity at two points inside, and at the end the torque
    coefficient of the wall distributions' friction (2 sum tau r ds, with the shear
    stress tau = C_f / 2 at unit speed, on the contour of radius r they sample)."""
    from taichi_mr import Simulation, load_scene
    from taichi_mr.bodies.surface import wall_distributions
    from taichi_mr.simulation import Callback
    over = {**COARSE, "discretization.h": 1 / 64, "flow.free_stream": [0.0, 0.0],
            "flow.viscosity": 0.01, "time.end": 0.2,
            "body": [{"kind": "circle", "radius": 0.5, "angular_velocity": 2.0,
                      "velocity": [-1.0, 0.0] if towed else [0.0, 0.0]}]}
    if nested:
        over.update({"multiresolution.mode": "amr", "multiresolution.levels": 2,
                     "discretization.h": 1 / 32, "domain.capacity": 512})
    rows = []
    with Simulation(load_scene("cylinder-re550", over)) as sim:
        sim.run(callbacks=[Callback(lambda s: rows.append(s.diagnostics(energy=False)))])
        inside = sim.vorticity_at(np.array([[0.0, 0.0], [0.2, 0.1]]))
        wall = wall_distributions(sim.model)[0]
    radius = float(np.hypot(wall["x"][0], wall["y"][0]))
    friction = float((wall["skin_friction_coefficient"] * radius).sum() * wall["arc_length"][1])
    return {"rows": rows, "inside": inside.tolist(), "friction_torque": friction}


RUNS = {"towed_nested": towed_nested_run, "accelerating": accelerating_run, "spinning": spinning_run, "naca": naca_run, "penalization": penalization_run, "surface": surface_run, "stream": stream_run, "cylinder": cylinder_run, "spin": spin_run,
        "restart": restart_run, "nested": nested_run, "window_vortex": window_vortex_run,
        "window": window_run, "study": study_run}


def measure(name: str, *args) -> dict:
    """The JSON a child process prints for the run ``name``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "ENABLE_TAICHI_HEADER_PRINT": "0"}
    result = subprocess.run([sys.executable, "-m", "tests.bodies.runs", name, *map(str, args)],
                            capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    print(json.dumps(RUNS[sys.argv[1]](*sys.argv[2:])))
