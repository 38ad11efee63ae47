"""The mapped mode through Simulation(scene): accuracy, checkpoints, run folders, errors."""

import json
import logging
import math

import h5py
import numpy as np
import pytest

from taichi_mr import SceneError, Simulation, load_scene
from taichi_mr.cli import main
from taichi_mr.models.agm import AdaptiveModel
from taichi_mr.models.mapped import MappedModel
from taichi_mr.scenes.initial import total_vorticity

log = logging.getLogger(__name__)

SCENE = "lamb-oseen-mapped"
SMALL = {"discretization.h": 3 / 32, "time.end": 1.0}       # 32 x 32 particles
AGM = {"multiresolution.mode": "agm", "discretization.h": 3 / 32, "velocity.solver": "direct",
       "multiresolution.agm.cells": 8, "multiresolution.agm.alpha": 2.0,
       "multiresolution.agm.smoothing": 1}
POLAR = {"multiresolution.map.kind": "polar", "discretization.h": 2 * math.pi / 32,
         "multiresolution.map.inner_radius": 0.2,
         "multiresolution.map.outer_radius": 0.2 + 8 * 2 * math.pi / 32}


def max_error(sim) -> float:
    x, y, omega = sim.model.lattice_vorticity()
    return float(np.abs(omega - total_vorticity(sim.model.vortices, x, y, sim.time,
                                                sim.model.viscosity)).max())


def test_the_clustered_map_beats_the_identity_map_against_the_exact_solution():
    errors = {}
    for kind in ("stretched", "identity"):
        with Simulation(load_scene(SCENE, {**SMALL, "multiresolution.map.kind": kind})) as sim:
            assert isinstance(sim.model, MappedModel)
            before = sim.diagnostics()
            sim.run()
            after = sim.diagnostics()
            assert sim.time == 1.0 and 0 < after["particles"] <= 32 * 32
            assert (after["circulation"] + after["released_circulation"]
                    == pytest.approx(before["circulation"], abs=1e-13))
            errors[kind] = max_error(sim) / after["max_vorticity"]
    log.info("relative max error at t = 1, 32^2 particles: stretched %.3e, identity %.3e "
             "(ratio %.2f, expected >= 2)", errors["stretched"], errors["identity"],
             errors["identity"] / errors["stretched"])
    assert errors["stretched"] < 0.03
    assert errors["identity"] >= 2 * errors["stretched"]


def test_lagrangian_step_is_the_cfl_over_the_peak_vorticity_and_fmm_agrees_with_direct():
    runs = {}
    for method in ("direct", "fmm"):
        sim = Simulation(load_scene(SCENE, {**SMALL, "velocity.solver": method}))
        peak = np.abs(sim.model.solver.omega).max()
        assert sim.stable_dt() == pytest.approx(0.25 / peak)
        assert sim.step() == pytest.approx(0.25 / peak)
        sim.step()
        runs[method] = sim.model.lattice_vorticity()[2]
        sim.close()
    assert np.abs(runs["fmm"] - runs["direct"]).max() < 1e-9 * np.abs(runs["direct"]).max()


@pytest.mark.parametrize("overrides, kind", [(SMALL, MappedModel), (AGM, AdaptiveModel)])
def test_checkpoint_round_trip_restores_the_state_and_the_run_continues(tmp_path, overrides,
                                                                        kind):
    """Mapped and adaptive (AGM) levels: the state, the counters and, for the AGM, the
    map's node values come back; the next step is the same."""
    sim = Simulation(load_scene(SCENE, overrides))
    for _ in range(3):
        sim.step()
    path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
    restored = Simulation.from_checkpoint(path)
    assert type(restored.model) is kind
    if kind is AdaptiveModel:
        assert np.array_equal(restored.model.solver.map.coefficients, sim.model.solver.map.coefficients)
    for attribute in ("time", "step_count", "last_dt", "wall_time", "particle_steps",
                      "peak_particles"):
        assert getattr(restored, attribute) == getattr(sim, attribute), attribute
    assert restored.model.initial == sim.model.initial
    assert np.array_equal(restored.model.solver.omega, sim.model.solver.omega)
    a, b = sim.diagnostics(), restored.diagnostics()
    assert a.keys() == b.keys() and math.isnan(a["energy"])
    assert {k: v for k, v in a.items() if k != "energy"} == \
        {k: v for k, v in b.items() if k != "energy"}
    assert sim.step() == restored.step()
    assert np.allclose(restored.model.solver.omega, sim.model.solver.omega, rtol=0, atol=1e-12)
    sim.close()
    restored.close()


def test_a_checkpoint_of_another_lattice_is_refused(tmp_path):
    with Simulation(load_scene(SCENE, SMALL)) as sim:
        path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
    with h5py.File(path, "r+") as f:
        del f["state/model/reference_vorticity"]
        f["state/model/reference_vorticity"] = np.zeros((8, 8))
    with pytest.raises(SceneError, match=r"holds a mapped lattice of shape \(8, 8\)"):
        Simulation.from_checkpoint(path)


def test_the_cli_runs_the_scene_into_a_run_folder(tmp_path):
    out = tmp_path / "run"
    assert main(["run", SCENE, "--set", "time.end=0.05", "--out", str(out), "--quiet"]) == 0
    for name in ("scene.toml", "diagnostics.csv", "summary.json", "fields.xdmf",
                 "checkpoint.h5"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "finished" and summary["final"]["energy"] is None
    with h5py.File(out / "fields.h5") as f:     # the mesh is the mapped lattice's
        points = [f[name][()] for name in f if f[name].ndim == 2 and f[name].shape[1] == 3]
    nodes = Simulation(load_scene(SCENE)).model.lattice_vorticity()
    assert any(np.allclose(np.sort(p[:, 0]), np.sort(nodes[0].ravel())) for p in points)


def test_a_polar_annulus_runs_and_conserves_circulation():
    scene = load_scene(SCENE, {**POLAR, "initial.vortex.0.center": [0.9, 0.0],
                               "initial.vortex.0.core": 0.12})
    with Simulation(scene) as sim:
        before = sim.diagnostics()["circulation"]
        sim.step()
        sim.step()
        after = sim.diagnostics()
        assert after["circulation"] + after["released_circulation"] == \
            pytest.approx(before, abs=1e-12)


@pytest.mark.parametrize("overrides, words", [
    ({**POLAR}, "reaches the edge of the mapped region"),
    ({**POLAR, "multiresolution.map.inner_radius": 0.0}, "inner_radius must be > 0"),
    ({**POLAR, "multiresolution.map.outer_radius": 0.1}, "needs outer > inner"),
    ({"multiresolution.map.center": [2.0, 0.0]}, "must lie inside"),
    ({"multiresolution.map.half_widths": [0.5, 0.5]}, "reaches the edge"),
    ({"discretization.h": 0.07}, "must divide the reference box side"),
    ({"velocity.accuracy": 1e-20}, "velocity.accuracy must be >= 5e-15"),
    ({"velocity.accuracy": 0.9}, "velocity.accuracy must be <= 0.5"),
    ({"velocity.solver": "freespace"}, "takes 'auto', 'direct' or 'fmm'"),
    ({"time.scheme": "rk4"}, "time.scheme is read only with multiresolution.mode 'uniform' "
                             "or 'amr'"),
    ({"domain.kind": "periodic"}, "needs domain.kind = 'unbounded'"),
    ({"multiresolution.map.strenght": [1.0, 1.0]}, "Did you mean 'strength'?"),
    ({"multiresolution.map": 3}, r"\[multiresolution.map\] must be a table"),
])
def test_bad_input_is_refused_in_one_sentence(overrides, words):
    with pytest.raises(SceneError, match=words) as error:
        Simulation(load_scene(SCENE, overrides))
    assert "\n" not in str(error.value)
