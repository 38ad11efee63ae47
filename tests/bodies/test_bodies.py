"""Bodies: the characteristic function, the free stream, penalization and forces.

Exact references: the mollified characteristic function's closed-form area; a
Lamb-Oseen vortex carried by a free stream (its exact field translated, its centroid
moving at the stream's speed); the velocity far from it (the stream plus a point
vortex's). Properties any correct penalization has: no net circulation from a body at
rest, fluid at rest inside it, no lift on a cylinder in a stream along its symmetry
axis, the impulse and penalization estimates of the force agreeing. The drag against
Koumoutsakos & Leonard's published curve is the slow test beside this file.

Every simulation here runs in a child process (:mod:`tests.bodies.runs` says why).
"""

import csv
import json
import math
import os
import re
import subprocess
import sys

import meshio
import numpy as np
import pytest

from taichi_mr import SceneError
from taichi_mr.bodies.geometry import Circle, mollified_characteristic
from taichi_mr.bodies.penalization import central_difference
from taichi_mr.scenes.schema import Scene

from .runs import ROOT, STREAM, VORTEX_CENTER, measure, stream_scene


def test_the_characteristic_function_is_c1_with_the_closed_form_area():
    eps = 0.1
    d = np.array([-eps, -eps + 1e-7, 0.0, eps - 1e-7, eps])
    chi = mollified_characteristic(d, eps)
    assert chi[0] == 1 and chi[-1] == 0 and chi[2] == 0.5
    slope = (chi[[1, 4]] - chi[[0, 3]]) / 1e-7
    assert np.abs(slope).max() < 1e-5          # the slope vanishes at both ends: C1
    body = Circle("c", (0.1, -0.2), 0.5)
    h = 1 / 512
    x, y = np.meshgrid(np.arange(-1, 1, h), np.arange(-1, 1, h), indexing="ij")
    area = mollified_characteristic(body.signed_distance(x, y), eps).sum() * h * h
    assert abs(area - body.mollified_area(eps)) < 1e-6
    assert abs(body.mollified_area(eps) - math.pi * 0.25) > 1e-3   # the band counts


def test_the_penalization_curl_is_fourth_order():
    errors = []
    for n in (32, 64):
        h = 1 / n
        x, y = np.meshgrid(np.arange(-2 * n, 2 * n) * h, np.arange(-2 * n, 2 * n) * h,
                           indexing="ij")
        g = np.exp(-8 * (x**2 + y**2))                   # below 1e-13 at the edges
        f = g * np.cos(x - 2 * y)
        exact = (2 * np.sin(x - 2 * y) - 16 * y * np.cos(x - 2 * y)) * g
        errors.append(np.abs(central_difference(f, 1, h) - exact).max())
    assert np.log2(errors[0] / errors[1]) > 3.9, errors


@pytest.fixture(scope="module")
def stream():
    return measure("stream")


def test_a_free_stream_carries_the_lamb_oseen_vortex_at_its_speed(stream):
    moved = np.array(VORTEX_CENTER) + np.array(STREAM) * stream["time"]
    assert np.abs(np.array(stream["centroid"]) - moved).max() < 1e-10
    assert stream["field_error"] < 4e-3    # 2.9e-3 measured; 3.1e-3 for the vortex at rest


def test_far_from_the_vortex_the_velocity_is_the_stream_and_a_point_vortex(stream):
    r = np.array(stream["far_points"]) - np.array(stream["centroid"])
    swirl = stream["circulation"] / (2 * np.pi) * np.stack([-r[:, 1], r[:, 0]], axis=1) \
        / (r**2).sum(axis=1, keepdims=True)
    assert np.abs(np.array(stream["far_velocity"]) - (np.array(STREAM) + swirl)).max() < 1e-6


@pytest.fixture(scope="module", params=["in a stream", "towed"])
def cylinder(request):
    """The coarse cylinder fixed in a stream, or towed at the stream's speed through
    fluid at rest (the flow in the body's frame is the same)."""
    towed = request.param == "towed"
    return measure("cylinder", "towed" if towed else "") | {
        "body_velocity": [-1.0 if towed else 0.0, 0.0]}


def test_a_body_at_rest_makes_no_net_circulation(cylinder):
    last = cylinder["rows"][-1]
    total = last["circulation"] + last["released_circulation"]
    assert abs(total) < 1e-10 * cylinder["summed_circulation"]
    assert cylinder["summed_circulation"] > 1.0       # the walls did make vorticity


def test_the_walls_bound_the_first_step(cylinder):
    """At the impulsive start there is no vorticity: the penalized velocity at the
    walls alone bounds the step, and dt_limit says so."""
    limits = [row["dt_limit"] for row in cylinder["rows"]]
    assert limits[0] == "lagrangian_cfl_walls" and limits[-1] == "end"


def test_the_fluid_inside_the_body_moves_with_it(cylinder):
    """At r <= 0.4 (the band begins at R - eps = 0.4375), after a step's transport
    and diffusion have moved the walls' vorticity (the next penalization removes what
    it leaves): within a few percent of the stream's speed of the body's velocity (a
    difference of 1 without the body)."""
    slip = np.array(cylinder["inside"]) - cylinder["body_velocity"]
    assert np.abs(slip).max() < 0.05


def test_no_lift_and_no_torque_in_a_stream_along_the_symmetry_axis(cylinder):
    drag = np.abs([r["drag_coefficient"] for r in cylinder["rows"]]).max()
    for name in ("lift_coefficient", "torque_coefficient"):
        assert np.abs([r[name] for r in cylinder["rows"]]).max() < 1e-9 * drag, name
    late = [r["torque_coefficient_impulse"] for r in cylinder["rows"][1:]]
    assert np.abs(late).max() < 1e-9 * drag


@pytest.fixture(scope="module")
def spin():
    return measure("spin")


def test_a_cylinder_inside_a_vortex_feels_a_torque_and_no_force(spin):
    """The wall brakes the swirl, which turns the body with it (a positive torque for
    a positive circulation), the two estimates of the torque within 1% of each other
    (0.32% measured; without the viscous term 2 nu Gamma of the impulse estimate they
    differ by 50%), and no force."""
    rows = spin["rows"][5:]
    penalization = np.array([r["torque_coefficient"] for r in rows])
    impulse = np.array([r["torque_coefficient_impulse"] for r in rows])
    assert penalization.min() > 0.05
    assert np.abs(impulse / penalization - 1).max() < 1e-2
    for name in ("drag_coefficient", "lift_coefficient", "drag_coefficient_impulse"):
        assert np.abs([r[name] for r in rows]).max() < 1e-9 * penalization.min(), name


def test_the_two_force_estimates_agree(cylinder):
    late = [r for r in cylinder["rows"] if r["time"] >= 0.25]     # T >= 0.5
    penalization = np.array([r["drag_coefficient"] for r in late])
    impulse = np.array([r["drag_coefficient_impulse"] for r in late])
    assert np.abs(impulse / penalization - 1).max() < 1e-2
    assert penalization.min() > 0.5


@pytest.mark.parametrize("nested", ["", "nested"])
def test_a_cylinder_restart_continues_bit_for_bit(tmp_path, nested):
    run = measure("restart", tmp_path, nested)
    got, expected = run["resumed"], run["expected"]
    # the release ledger sums with atomics (the order of the threads' adds varies):
    # it and the impulse estimate that reads it agree to rounding, the rest bit for bit
    rounding = {"released_circulation", "drag_coefficient_impulse",
                "lift_coefficient_impulse", "torque_coefficient_impulse"}
    assert {k: v for k, v in got.items() if k not in rounding} \
        == {k: v for k, v in expected.items() if k not in rounding}
    assert abs(got["released_circulation"] - expected["released_circulation"]) < 1e-13
    assert got["drag_coefficient_impulse"] == pytest.approx(
        expected["drag_coefficient_impulse"], rel=1e-9)
    # zero by symmetry: its rounding, against the drag
    assert abs(got["torque_coefficient_impulse"] - expected["torque_coefficient_impulse"]) \
        < 1e-9 * abs(expected["drag_coefficient_impulse"])


def body_scene(**changes):
    """A small cylinder scene with ``changes`` (dotted paths; None removes a key, and
    a body of another kind drops the circle's radius)."""
    if changes.get("body.0.kind", "circle") != "circle":
        changes = {"body.0.radius": None, **changes}
    data = {"flow": {"viscosity": 0.01, "free_stream": [1.0, 0.0]},
            "discretization": {"h": 0.05},
            "body": [{"kind": "circle", "radius": 0.5}]}
    for path, value in changes.items():
        node = data
        *parents, leaf = path.split(".")
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
        if value is None:
            node.pop(leaf)
        else:
            node[leaf] = value
    return data


@pytest.mark.parametrize("changes, fragment", [
    ({"discretization.h": 0.2}, "at least 8 are needed (discretization.h <= 0.125)"),
    ({"body.0.radius": 0.0}, "body[0].radius must be > 0"),
    ({"body.0.radius": -1.0}, "body[0].radius must be > 0"),
    ({"bodies.penalization": 0.0}, "bodies.penalization must be > 0"),
    ({"flow.viscosity": 0.0}, "needs flow.viscosity > 0"),
    ({"multiresolution.mode": "mapped"}, "bodies run on a uniform level or nested levels"),
    ({"multiresolution.mode": "amr", "velocity.solver": "schwarz"},
     "set velocity.solver to 'auto'"),
    ({"body.0.kind": "polygon", "body.0.points": [[0, 0], [1, 1], [1, 0], [0, 1]]},
     "body[0].points is not a simple polygon: its edge from point 0 to 1 meets the edge "
     "from point 2 to 3"),
    ({"body.0.kind": "polygon", "body.0.points": [[0, 0], [1, 1]]},
     "body[0].points must list at least 3 points"),
    ({"body.0.kind": "polygon", "body.0.points": [[0, 0], [1, 0], [1, 0], [0, 1]]},
     "body[0].points repeats the point [1.0, 0.0] (points 1 and 2)"),
    ({"body.0.kind": "polygon"}, "body[0] needs 'points' for a 'polygon' body"),
    ({"body.0.kind": "polygon", "body.0.points": [[0, 0], [2, 0], [2, 0.3], [0, 0.3]]},
     "spans 6 spacings of discretization.h = 0.05 across its thickness"),
    ({"body.0.kind": "ellipse", "body.0.semi_axes": [1.0, 0.15]},
     "spans 6 spacings of discretization.h = 0.05 across its thickness"),
    ({"body.0.kind": "ellipse", "body.0.semi_axes": [1.0, 0.0]},
     "each number of body[0].semi_axes must be > 0"),
    ({"body.0.motion_duration": 0.5}, "body[0].motion_duration is read for motion 'ramp'"),
    ({"body.0.motion": "sine", "body.0.motion_duration": 0.0},
     "body[0].motion_duration must be > 0"),
    ({"body.0.motion": "rampe"}, "Did you mean 'ramp'?"),
    ({"flow.free_stream": None, "flow.free_stream_ramp": 0.5},
     "flow.free_stream_ramp ramps the free stream; give flow.free_stream"),
    ({"flow.free_stream_ramp": -0.5}, "flow.free_stream_ramp must be > 0"),
    ({"body.0.kind": "naca", "body.0.chord": 5.0, "domain.window_x": [-1.0, 10.0]},
     "domain.window_x [-1.0, 10.0] must hold body[0] ('body0') and its wall band, from "
     "-1.55 to 4.05"),
    ({"body.0.velocity": [0.0, 2.0], "body.0.motion": "sine", "time.end": 1.0,
      "domain.window_y": [-3.0, 1.0]},
     "domain.window_y [-3.0, 1.0] must hold body[0] ('body0') and its wall band, from "
     "-0.8 to 1.43662"),
    ({"multiresolution.mode": "amr", "discretization.h": 1.0},
     "spans 4 spacings of the finest level's spacing = 0.25 across its thickness; at "
     "least 8 are needed (discretization.h <= 0.5)"),
    ({"body.0.kind": "square"}, "body[0].kind must be one of 'circle'"),
    ({"body.0.raduis": 0.5}, "Did you mean 'radius'?"),
])
def test_bad_bodies_are_refused_in_one_sentence(changes, fragment):
    with pytest.raises(SceneError) as err:
        Scene.from_dict(body_scene(**changes))
    assert fragment in str(err.value)
    assert "\n" not in str(err.value)


def cli(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "ENABLE_TAICHI_HEADER_PRINT": "0"}
    return subprocess.run([sys.executable, "-m", "taichi_mr", *args], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=600)


def test_a_body_outside_the_lattice_is_one_line_and_exit_code_2(tmp_path):
    result = cli("run", "cylinder-re550", "--set", "body.0.center=[200, 0]",
                 "--out", str(tmp_path / "run"))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "taichi-mr: error: a body does not fit the lattice's index range at t = 0 "
        "(domain.capacity = 4096 nodes per axis, h = 0.0078125); raise domain.capacity "
        "or move the body towards domain.origin."]


def test_two_bodies_need_two_names_and_bodies_need_a_body():
    data = body_scene()
    data["body"] = [{"kind": "circle", "name": "a", "radius": 0.5},
                    {"kind": "circle", "name": "a", "center": [3.0, 0.0]}]
    with pytest.raises(SceneError, match="'a' names two bodies"):
        Scene.from_dict(data)
    with pytest.raises(SceneError, match=r"\[bodies\] is read only where the scene has"):
        Scene.from_dict({**stream_scene().data, "bodies": {"penalization": 1e6}})


@pytest.mark.parametrize("scene, changes", [
    ("cylinder-re550", ["discretization.h=0.03125"]),
    # nested, and no vorticity when the first fields are written: the velocity far
    # from the boxes is the stream's alone
    ("cylinder-re40", ["discretization.h=0.125", "multiresolution.levels=2",
                       "discretization.block=8", "domain.capacity=256"]),
])
def test_a_body_run_folder_has_its_forces_and_documents_them(tmp_path, scene, changes):
    out = tmp_path / "run"
    sets = [arg for change in changes for arg in ("--set", change)]
    result = cli("run", scene, *sets, "--set", "time.end=0.02", "--out", str(out),
                 "--quiet")
    assert result.returncode == 0, result.stderr
    assert (out / "forces.png").stat().st_size > 0
    assert json.loads((out / "summary.json").read_text())["shedding"] == {"cylinder": None}
    text = (ROOT / "docs" / "outputs.md").read_text()
    with open(out / "diagnostics.csv", newline="") as f:
        columns = next(csv.reader(f))
    assert {"drag_coefficient", "drag_coefficient_impulse"} <= set(columns)
    levels = [re.sub(r"_level_\d+$", "_level_l", c) for c in columns]   # one per level
    files = [re.sub(r"_\d{5}\.csv$", "_NNNNN.csv", p.name) for p in out.iterdir()]
    for name in files + levels:
        assert f"`{name}`" in text, name
    check_wall_distributions(sorted(out.glob("surface_*.csv"))[-1])
    check_characteristic_function(sorted(out.glob("fields*.xdmf")))


def check_characteristic_function(paths):
    """Every field file's last export has the bodies' chi: 1 inside the cylinder (well
    within its band), 0 beyond it, between the two on the band."""
    assert paths
    for path in paths:
        with meshio.xdmf.TimeSeriesReader(path) as reader:
            points, _ = reader.read_points_cells()
            chi = reader.read_data(reader.num_steps - 1)[1]["characteristic_function"]
        r = np.hypot(points[:, 0], points[:, 1])
        assert (chi[r < 0.25] == 1).all() and (chi[r > 0.75] == 0).all()
        assert chi.min() >= 0 and chi.max() <= 1
        assert ((chi > 0) & (chi < 1)).any()


def check_wall_distributions(path):
    """The last export's wall distributions: the documented columns, those of a flow
    symmetric about the stream's axis (the pressure even in the angle, the vorticity
    odd), and the most pressure at the front."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert set(rows[0]) == {"body", "time", "angle", "arc_length", "x", "y", "vorticity",
                            "pressure_coefficient", "skin_friction_coefficient"}
    angle = np.array([float(r["angle"]) for r in rows])
    cp = np.array([float(r["pressure_coefficient"]) for r in rows])
    omega = np.array([float(r["vorticity"]) for r in rows])
    mirror = (-np.arange(len(rows))) % len(rows)        # the point at -angle
    assert np.abs(cp - cp[mirror]).max() <= 1e-8 * np.abs(cp).max()
    assert np.abs(omega + omega[mirror]).max() <= 1e-8 * np.abs(omega).max()
    assert abs(angle[np.argmax(cp)] - 180) < 1
