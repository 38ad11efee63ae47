"""Checkpoints: restart reproduces the run, writes are atomic, bad files give one sentence."""

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
import tomli_w

from taichi_mr import SceneError, Simulation, load_scene
from taichi_mr.cli import main
from taichi_mr.lattice import support
from taichi_mr.lattice.support import active_blocks
from taichi_mr.scenes.schema import SCENE_KEYS

ROOT = Path(__file__).resolve().parents[1]
TINY = {"discretization.h": 0.1}


def vorticity(sim):
    i0, j0, nx, ny = sim.model.support_box()
    return (i0, j0), support.read_dense(sim.model.level, i0, j0, nx, ny)


def child_env():
    return {**os.environ, "PYTHONPATH": str(ROOT), "ENABLE_TAICHI_HEADER_PRINT": "0"}


@pytest.mark.parametrize("name, half", [("lamb-oseen", 0.2), ("taylor-green", 0.5)])
def test_checkpoint_restores_the_state_exactly(tmp_path, name, half):
    h = {"taylor-green": 2 * np.pi / 32}.get(name, 0.1)
    sim = Simulation(load_scene(name, {"discretization.h": h}))
    sim.run(until=half)
    path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
    restored = Simulation.from_checkpoint(path)
    for attribute in ("time", "step_count", "last_dt", "wall_time", "particle_steps",
                      "peak_particles"):
        assert getattr(restored, attribute) == getattr(sim, attribute), attribute
    for attribute in ("margin", "released", "initial"):
        assert getattr(restored.model, attribute) == getattr(sim.model, attribute), attribute
    assert restored.scene.data == sim.scene.data and restored.scene.name == name
    assert np.array_equal(active_blocks(restored.model.level), active_blocks(sim.model.level))
    (o1, v1), (o2, v2) = vorticity(sim), vorticity(restored)
    assert o1 == o2 and np.array_equal(v1, v2)
    # the diagnostics sum the nodes in a fixed order: bit for bit
    assert restored.diagnostics() == sim.diagnostics()
    sim.close()
    restored.close()


def test_restart_continues_like_the_uninterrupted_run(tmp_path):
    """Run to 2t vs run to t, checkpoint, resume to 2t, with the process's threads:
    bit-identical, because the CPU scatters run by block colours without atomics."""
    t = 0.05
    whole = Simulation(load_scene("elliptical-vortex", TINY))
    whole.run(until=t)
    whole.run(until=2 * t)
    first = Simulation(load_scene("elliptical-vortex", TINY))
    first.run(until=t)
    first.save_checkpoint(tmp_path / "checkpoint.h5")
    first.close()
    resumed = Simulation.from_checkpoint(tmp_path / "checkpoint.h5")
    resumed.run(until=2 * t)
    assert resumed.step_count == whole.step_count and resumed.time == whole.time
    (o1, v1), (o2, v2) = vorticity(whole), vorticity(resumed)
    whole.close()
    resumed.close()
    assert o1 == o2
    assert np.array_equal(v1, v2)


RESTART_SCRIPT = """
import json, sys
import numpy as np
from taichi_mr import Simulation, load_scene
from taichi_mr.lattice import support

def field(sim):
    i0, j0, nx, ny = sim.model.support_box()
    return support.read_dense(sim.model.level, i0, j0, nx, ny)

out = {}
for name, t in (("elliptical-vortex", 0.2), ("lamb-oseen", 0.3)):
    scene = load_scene(name, {"discretization.h": 0.1})
    with Simulation(scene) as whole:       # closing returns the lattice to the pool,
        expected = field(whole.run(until=t).run(until=2 * t))   # so kernels compile once
    with Simulation(scene) as first:
        first.run(until=t).save_checkpoint(sys.argv[1])
    with Simulation.from_checkpoint(sys.argv[1]) as resumed:
        resumed.run(until=2 * t)
        out[name] = {"steps": resumed.step_count,
                     "identical": bool(np.array_equal(expected, field(resumed)))}
print(json.dumps(out))
"""


def test_restart_is_bit_identical_on_one_thread(tmp_path):
    cpu = min(os.sched_getaffinity(0))
    result = subprocess.run(
        [sys.executable, "-c", RESTART_SCRIPT, str(tmp_path / "checkpoint.h5")],
        capture_output=True, text=True, env=child_env(), timeout=120,
        preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout.strip().splitlines()[-1])
    for name, entry in out.items():
        assert entry["steps"] > 5, name
        assert entry["identical"], name


KILL_SCRIPT = """
import os, sys, time
from pathlib import Path
from taichi_mr.io import checkpoint
from taichi_mr.cli import main

out = Path(sys.argv[1])
write_tree = checkpoint._write_tree

def slow_write_tree(group, tree):
    write_tree(group, tree)
    f = group.file
    if (out / "checkpoint.h5").exists():   # a previous checkpoint is on disk
        f.flush()
        (out / "writing").touch()
        time.sleep(120)

checkpoint._write_tree = slow_write_tree
main(["run", "perlman", "--set", "discretization.h=0.1", "--set", "time.end=10",
      "--set", "output.checkpoint_every=1.0", "--out", str(out), "--quiet"])
"""


def test_a_kill_during_a_checkpoint_write_leaves_the_previous_one_resumable(tmp_path):
    out = tmp_path / "run"
    child = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(out)],
                             env=child_env(), stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (out / "writing").exists():
        assert child.poll() is None, child.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert (out / "checkpoint.h5.partial").exists()
    sim = Simulation.from_checkpoint(out / "checkpoint.h5")
    assert 1.0 <= sim.time < 2.0
    sim.close()
    assert main(["resume", str(out / "checkpoint.h5"), "--until", "2.5", "--quiet"]) == 0
    steps = np.loadtxt(out / "diagnostics.csv", delimiter=",", skiprows=1, usecols=1)
    assert np.array_equal(steps, np.arange(len(steps)))
    assert json.loads((out / "summary.json").read_text())["time"] == 2.5


def test_missing_checkpoint_is_one_sentence(tmp_path):
    with pytest.raises(SceneError, match="does not exist"):
        Simulation.from_checkpoint(tmp_path / "none.h5")


@pytest.mark.parametrize("content", [b"", b"not an hdf5 file at all\n", b"\x89HDF\r\n\x1a\n"])
def test_a_corrupt_checkpoint_is_one_sentence(tmp_path, content):
    path = tmp_path / "checkpoint.h5"
    path.write_bytes(content)
    with pytest.raises(SceneError) as info:
        Simulation.from_checkpoint(path)
    assert "not a readable taichi_mr checkpoint" in str(info.value)
    assert "\n" not in str(info.value)


def test_a_foreign_or_truncated_hdf5_file_is_one_sentence(tmp_path):
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = 1
    with pytest.raises(SceneError, match="not a taichi_mr checkpoint"):
        Simulation.from_checkpoint(foreign)
    sim = Simulation(load_scene("perlman", TINY))
    path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
    sim.close()
    with h5py.File(path, "a") as f:
        del f["state/model/level/blocks"]
    with pytest.raises(SceneError, match="not a readable taichi_mr checkpoint"):
        Simulation.from_checkpoint(path)


def test_a_checkpoint_whose_blocks_do_not_match_is_refused(tmp_path):
    sim = Simulation(load_scene("perlman", TINY))
    path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
    sim.close()
    with h5py.File(path, "a") as f:
        blocks = f["state/model/level/blocks"][()]
        del f["state/model/level/blocks"]
        f["state/model/level/blocks"] = blocks + 10**6
    with pytest.raises(SceneError, match="do not match"):
        Simulation.from_checkpoint(path)


def test_a_checkpoint_of_the_first_format_is_refused_naming_its_version(tmp_path):
    """Files of format version 1 (before the one driver held the state tree) carry the
    mark but not the tree: one sentence with both versions."""
    path = tmp_path / "old.h5"
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "taichi_mr-checkpoint"
        f.attrs["format_version"] = 1
        f.attrs["scene"] = ""
        f.attrs["scene_name"] = "perlman"
    with pytest.raises(SceneError) as info:
        Simulation.from_checkpoint(path)
    assert str(info.value) == (f"checkpoint {str(path)!r} has format version 1; this "
                               "taichi_mr reads version 2.")


def test_a_grown_box_margin_is_restored_and_the_run_continues_bit_for_bit(tmp_path):
    """A fast vortex and a long fixed step grow the velocity box's margin past its
    first block (travel 1.5 u dt / h = 13 nodes); the restored run must use the grown
    margin, or its first step solves on another box and differs in the last bits."""
    scene = {"time": {"end": 1.0, "dt": 0.5}, "discretization": {"h": 0.02},
             "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.3}]}}
    with Simulation(scene) as sim:
        start = sim.model.margin
        sim.step()
        assert sim.model.margin > start
        path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
        with Simulation.from_checkpoint(path) as restored:
            assert restored.model.margin == sim.model.margin
            sim.step()
            restored.step()
            (o1, v1), (o2, v2) = vorticity(sim), vorticity(restored)
            assert o1 == o2 and np.array_equal(v1, v2)


def test_a_checkpoint_whose_scene_holds_the_whole_schema_resumes_naming_what_it_drops(
        tmp_path, capsys):
    """Checkpoints written before scenes kept only the keys they read hold every key of
    the schema: resuming one leaves out the keys its run does not read, in one note."""
    sim = Simulation(load_scene("perlman", TINY))
    sim.run(until=0.1)
    path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
    whole = tomllib.loads(tomli_w.dumps(sim.scene.data))
    for key in SCENE_KEYS:
        *tables, leaf = key.path.split(".")
        node = whole
        for table in tables:
            node = node.setdefault(table, {})
        if key.default is not None:
            node.setdefault(leaf, key.default)
    with h5py.File(path, "r+") as f:
        f.attrs["scene"] = tomli_w.dumps(whole)
    capsys.readouterr()
    resumed = Simulation.from_checkpoint(path)
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("note: "), err
    assert "multiresolution.levels" in err and "multiresolution.map.kind" in err
    assert resumed.scene.data == sim.scene.data
    resumed.run(until=0.2)
    sim.run(until=0.2)
    assert np.array_equal(vorticity(resumed)[1], vorticity(sim)[1])
    sim.close()
    resumed.close()
