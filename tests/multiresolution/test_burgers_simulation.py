"""The built-in scene ``burgers-agm``: 1D Burgers through Simulation, the CLI and checkpoints."""

import json
import math

import meshio
import numpy as np
import pytest

from taichi_mr import NumericalError, SceneError, Simulation, load_scene
from taichi_mr.models.burgers import BurgersModel
from taichi_mr.cli import main
from taichi_mr.multiresolution.burgers import BASDEVANT_MAX_SLOPE, BASDEVANT_TIME


def burgers(overrides=None):
    return Simulation(load_scene("burgers-agm", overrides))


def test_the_scene_is_the_basdevant_case_and_meets_the_agm_target():
    """127 particles on the adaptive map reach max |u_x| within 0.5% of 152.00516 at
    t = 1.6037/pi, conserving the integral of u through re-initialisations."""
    sim = burgers()
    assert isinstance(sim.model, BurgersModel)
    assert sim.end_time == pytest.approx(BASDEVANT_TIME, rel=1e-15)
    assert sim.model.viscosity == pytest.approx(0.01 / math.pi, rel=1e-15)
    sim.run()
    d = sim.diagnostics()
    assert d["time"] == sim.end_time
    assert d["particles"] == 127
    assert abs(d["max_slope"] / BASDEVANT_MAX_SLOPE - 1) < 0.005
    assert d["map_reinitialisations"] > 0
    assert abs(d["circulation_balance"]) < 1e-12
    assert d["min_spacing"] < 0.1 * 2 / 128          # the map crowds the shock


def test_uniform_mode_is_the_same_scene_on_the_identity_map():
    """Four times the particles without the map miss the 0.5% that the AGM meets."""
    sim = burgers({"multiresolution.mode": "uniform", "discretization.h": 2 / 512})
    sim.run()
    d = sim.diagnostics()
    assert d["particles"] == 511 and d["map_stretch"] == pytest.approx(1.0, abs=1e-12)
    assert abs(d["max_slope"] / BASDEVANT_MAX_SLOPE - 1) > 0.005


def test_velocity_at_the_nodes_is_the_particle_velocity_and_refuses_outside():
    sim = burgers({"time.end": 0.1})
    sim.run()
    x, fields = sim.model.line_fields()
    assert np.allclose(sim.velocity_at(x), fields["u"], rtol=0, atol=1e-10)
    with pytest.raises(SceneError, match="defined on"):
        sim.velocity_at([1.5])


def test_a_fixed_step_is_taken_and_an_unstable_one_refused():
    sim = burgers({"time.dt": 1e-3, "time.end": 0.01})
    sim.run()
    assert sim.step_count == 10 and sim.time == pytest.approx(0.01, rel=1e-14)
    with pytest.raises(NumericalError, match="Lagrangian CFL"):
        burgers({"time.dt": 0.5}).step()


def test_a_resumed_run_continues_bit_for_bit(tmp_path):
    straight = burgers()
    for _ in range(60):
        straight.step()
    path = straight.save_checkpoint(tmp_path / "checkpoint.h5")
    for _ in range(60):
        straight.step()
    resumed = Simulation.from_checkpoint(path)
    assert isinstance(resumed.model, BurgersModel) and resumed.step_count == 60
    for _ in range(60):
        resumed.step()
    assert resumed.time == straight.time
    assert np.array_equal(resumed.model.solver.u, straight.model.solver.u)
    assert np.array_equal(resumed.model.solver.map.coefficients, straight.model.solver.map.coefficients)
    assert resumed.diagnostics() == straight.diagnostics()


def test_the_command_writes_the_run_folder(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "burgers-agm", "--out", str(out), "--quiet",
                 "--set", "output.fields_every=0.25"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "finished" and summary["backend"]["arch"] == "cpu"
    assert (out / "velocity.png").stat().st_size > 0
    collection = (out / "fields.pvd").read_text()
    assert collection.count("<DataSet") == 4            # t = 0, 0.25, 0.5, the end
    mesh = meshio.read(out / f"fields_{summary['steps']:05d}.vtu")
    assert mesh.points.shape == (129, 3) and np.all(np.diff(mesh.points[:, 0]) > 0)
    assert np.abs(mesh.point_data["u_x"]).max() == pytest.approx(
        summary["final"]["max_slope"], rel=1e-12)


@pytest.mark.parametrize("overrides, words", [
    ({"discretization.h": 0.3}, "whole number"),
    ({"initial.velocity.wavenumber": 2.0}, "vanish at the walls"),
    ({"domain.kind": "unbounded"}, "domain.kind = 'interval'"),
    ({"multiresolution.mode": "amr"}, "'uniform' or 'agm'"),
    ({"domain.interval": [1.0, -1.0]}, "lo < hi"),
    ({"output.particles": True}, "output.particles"),
    ({"backend.arch": "gpu"}, "runs on the CPU in f64"),
    ({"initial.vortex": [{"kind": "lamb-oseen"}]}, "initial.vortex is for"),
    ({"initial.velocity.kind": "cosine"}, "must be one of 'sine'"),
])
def test_bad_burgers_scenes_are_refused_in_one_sentence(overrides, words):
    with pytest.raises(SceneError) as info:
        burgers(overrides)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_a_vorticity_scene_refuses_the_interval_and_a_velocity_profile():
    with pytest.raises(SceneError, match="1D domain of flow.equation"):
        load_scene("lamb-oseen", {"domain.kind": "interval"})
    with pytest.raises(SceneError, match="initial condition of flow.equation"):
        load_scene("lamb-oseen", {"initial.velocity": {"kind": "sine"}})
