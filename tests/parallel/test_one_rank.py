"""The distributed pieces on one rank (no MPI needed): the row cuts, and the
distributed uniform model, whose every box is then one rank's, against the serial
model step by step."""

import re

import numpy as np
import pytest

from taichi_mr.errors import SceneError
from taichi_mr.models.distributed import DistributedUniformModel, refuse_undistributed
from taichi_mr.parallel.rows import add_rows, balanced_rows, even_rows, take_rows
from taichi_mr.parallel.world import World
from taichi_mr.scenes.loader import load_scene
from taichi_mr.simulation import Simulation


def test_even_rows_cut_whole_units_as_evenly_as_they_go():
    assert even_rows(0, 10, 3).bounds == (0, 4, 7, 10)
    assert even_rows(32, 112, 2, unit=16).bounds == (32, 80, 112)   # 5 blocks: 3 and 2
    assert even_rows(0, 8, 4, unit=4).bounds == (0, 4, 8, 8, 8)     # more ranks than units


def test_balanced_rows_give_each_rank_an_equal_share_of_the_particles():
    counts = np.array([0, 0, 4, 4, 4, 4, 0])           # particles per block row
    assert balanced_rows(counts, 2, 16).bounds == (0, 64, 112)
    uneven = np.array([9, 1, 1, 1, 0])
    assert balanced_rows(uneven, 2, 8).bounds == (0, 8, 40)     # the first row alone
    assert balanced_rows(np.zeros(4), 2, 8) is None


def test_rows_on_one_rank_are_the_chunk_itself():
    values = np.arange(12.0).reshape(4, 3)
    rows = even_rows(0, 10, 1)
    held = add_rows(World(), values, 3, rows)
    assert held.shape == (10, 3) and np.array_equal(held[3:7], values) and not held[:3].any()
    assert np.array_equal(take_rows(World(), held, rows, 4, 6), values[1:3])


@pytest.mark.parametrize("name, overrides", [
    ("elliptical-vortex", {"discretization.h": 0.02}),                   # split remesh
    ("elliptical-vortex", {"discretization.h": 0.02, "flow.viscosity": 1e-3,
                           "discretization.remesh_scheme": "tensor"}),   # heat kernel
    ("taylor-green", {}),                                                # periodic
])
def test_distributed_model_on_one_rank_steps_as_the_serial_one(name, overrides):
    fields = []
    for distributed in (False, True):
        sim = Simulation(load_scene(name, overrides))
        if distributed:
            sim.model.close()
            sim.model = DistributedUniformModel(sim.scene, sim.clock)
        for _ in range(8):
            sim.step()
        fields.append((sim.time, sim.model.lattice_vorticity()[2], sim.diagnostics()))
        sim.close()
    (t0, w0, d0), (t1, w1, d1) = fields
    assert t1 == pytest.approx(t0, rel=1e-14)
    assert np.abs(w1 - w0).max() < 1e-12 * np.abs(w0).max()
    for name in ("circulation", "enstrophy", "energy", "particles"):
        assert d1[name] == pytest.approx(d0[name], rel=1e-12)


def test_pse_diffusion_is_refused_in_one_sentence():
    scene = load_scene("lamb-oseen", {"discretization.diffusion": "pse"})
    with pytest.raises(SceneError, match=re.escape(
            "discretization.diffusion = 'pse' does not run on")):
        refuse_undistributed(scene)


def test_without_the_mpi_extra_one_process_runs_and_several_are_refused(monkeypatch):
    import importlib.util

    from taichi_mr.parallel import world as ranks
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name.startswith("mpi4py") else real(name, *a))
    assert not ranks.mpi_available()
    monkeypatch.setattr(ranks, "_WORLD", None)
    assert ranks.world().size == 1                      # no launcher: one process
    monkeypatch.setattr(ranks, "_WORLD", None)
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "2")      # started by mpiexec -n 2
    with pytest.raises(SceneError, match=r"pip install the 'mpi' extra"):
        ranks.world()
