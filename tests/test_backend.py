"""Backend: pooled lattice storage, and a small run with Taichi's bounds checks on.

Taichi 1.7 corrupts its heap when pointer-SNode trees are destroyed repeatedly, and a
process may hold at most 512 trees, so levels take their storage from a pool: building
and closing many levels must not grow the number of trees. Out-of-range indices are
only caught under ``ti.init(debug=True)``, which needs its own process.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from taichi_mr import backend
from taichi_mr.errors import SceneError
from taichi_mr.lattice import support
from taichi_mr.lattice.level import Level

ROOT = Path(__file__).resolve().parents[1]
SHAPES = [(32, 32), (64, 32), (48, 48)]


def test_init_is_idempotent_and_refuses_conflicts():
    current = backend.settings()
    assert current is not None and current.precision == "f64"
    assert backend.init(current.arch, current.precision) is current
    assert backend.init(current.arch, current.precision, debug=current.debug) is current
    with pytest.raises(SceneError, match="already initialised"):
        backend.init(current.arch, "f32")
    with pytest.raises(SceneError, match="already initialised"):
        backend.init(current.arch, current.precision, debug=not current.debug)
    with pytest.raises(SceneError, match="arch must be one of"):
        backend.init("tpu")


def test_many_levels_reuse_pooled_trees():
    """600 close/reuse cycles over three shapes. After the solver tests this used to
    segfault: the trees pushed Taichi's host pool past its first 1 GiB chunk, and Taichi
    1.7.4 hands out memory past the end of the next chunk (see taichi_mr.backend)."""
    # warm up: two levels of each shape open at once, then closed
    for shape in SHAPES:
        pair = [Level(0.1, (0.0, 0.0), shape) for _ in range(2)]
        for level in pair:
            level.close()
    trees = backend.live_tree_count()
    built = backend.tree_pool.built
    for n in range(600):
        shape = SHAPES[n % len(SHAPES)]
        levels = [Level(0.1, (0.0, 0.0), shape) for _ in range(2 if n % 10 == 0 else 1)]
        for k, level in enumerate(levels):
            # a reused tree comes back empty
            assert support.active_block_count(level) == 0
            support.write_dense(level, np.array([[float(n + k + 1)]]), 17, 3)
        if len(levels) == 2:
            # two open levels never share storage
            assert levels[0].storage is not levels[1].storage
            a = support.read_dense(levels[0], 17, 3, 1, 1)[0, 0]
            b = support.read_dense(levels[1], 17, 3, 1, 1)[0, 0]
            assert (a, b) == (n + 1, n + 2)
        for level in levels:
            level.close()
    assert backend.live_tree_count() == trees
    assert backend.tree_pool.built == built


POOL_RUN = textwrap.dedent("""
    import numpy as np
    from taichi_mr import backend
    backend.init("cpu", "f64")
    import taichi as ti
    from taichi_mr.lattice import support
    from taichi_mr.lattice.level import Level

    # every block of a 4096^2 lattice: 2 GiB of blocks (32 KiB each), far past the
    # stock 1 GiB host pool chunk, where blocks used to land outside the mapping
    level = Level(0.1, (0.0, 0.0), (4096, 4096))
    nb = level.blocks[0]
    for bi in range(nb):
        row = np.zeros((1, 4096))
        row[0, ::16] = bi * nb + np.arange(nb) + 1.0
        support.write_dense(level, row, bi * 16, 0)
    assert support.active_block_count(level) == nb * nb

    @ti.kernel
    def wrong(omega: ti.template(), nb: ti.i32) -> ti.i32:
        bad = 0
        for bi, bj in ti.ndrange(nb, nb):     # one node per block: no block is read whole
            if omega[bi * 16, bj * 16] != bi * nb + bj + 1.0 or omega[bi * 16 + 1, bj * 16] != 0:
                bad += 1
        return bad

    assert wrong(level.omega, nb) == 0, "blocks overlap"
    # no level.close(): freeing zero-fills every block, touching all 2 GiB
    print("pool ok", backend.host_pool_chunk_bytes)
""")


def test_host_pool_outgrows_one_gib(tmp_path):
    """More than 1 GiB of sparse blocks in one process (its own: the pool is never given
    back). Without the chunk-size workaround in taichi_mr.backend this segfaults."""
    script = tmp_path / "pool_run.py"        # a file: Taichi reads kernels' source
    script.write_text(POOL_RUN)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    result = subprocess.run([sys.executable, str(script)], cwd=ROOT, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "pool ok" in result.stdout


def test_closed_level_releases_its_storage_once():
    level = Level(0.1, (0.0, 0.0), SHAPES[0])
    level.close()
    level.close()                   # a second close is harmless
    assert level.storage is None
    a = Level(0.1, (0.0, 0.0), SHAPES[0])
    b = Level(0.1, (0.0, 0.0), SHAPES[0])
    assert a.storage is not b.storage
    a.close()
    b.close()


def test_node_bytes_are_the_bytes_of_the_fields_in_a_block():
    """What one more particle stores, against the fields' own NumPy copies (f64:
    vorticity 8, displacement 16, four stage velocities 64, four PSE rates 32, the u8
    mask 1)."""
    level = Level(0.1, (0.0, 0.0), SHAPES[0])
    try:
        nodes = SHAPES[0][0] * SHAPES[0][1]
        copies = sum(field.to_numpy().nbytes for field in level.storage.node_fields())
        assert level.storage.node_bytes() == copies // nodes == 121
    finally:
        level.close()


DEBUG_RUN = textwrap.dedent("""
    import math
    import numpy as np
    import taichi_mr
    from taichi_mr import backend

    backend.init("cpu", "f64", debug=True)
    import taichi as ti
    assert ti.lang.impl.current_cfg().debug

    def close(a, b, tol):
        a, b = np.asarray(a), np.asarray(b)
        assert np.all(np.abs(a - b) <= tol), (a, b)

    # inviscid Perlman patch on an unbounded lattice (peak 1, radius 1: Gamma = pi / 8)
    sim = taichi_mr.Simulation({
        "discretization": {"h": 0.1}, "domain": {"capacity": 256},
        "time": {"dt": 0.05},
        "initial": {"vortex": [{"kind": "perlman", "radius": 1.0, "peak": 1.0}]}})
    for _ in range(3):
        sim.step()
    gamma = sim.diagnostics()["circulation"]
    close(gamma, math.pi / 8, 1e-6)
    far = np.array([[100.0, 0.0], [-50.0, -50.0], [0.0, 1e4], [20.0, 0.0], [0.0, -13.0]])
    close(sim.vorticity_at(far), 0.0, 0.0)
    r = np.hypot(far[:, 0], far[:, 1])
    speed = np.hypot(*sim.velocity_at(far).T)
    close(speed * 16 * r, 1.0, 2e-3)          # outside the patch u = 1 / (16 r)
    for points in (far[:3], far[3:], np.array([[0.5, 0.3]])):
        sim.velocity_at(points)               # the direct and the box paths
    sim.close()

    # viscous Lamb-Oseen (the PSE path) and a periodic Taylor-Green cell (wrapping)
    sim = taichi_mr.Simulation({
        "discretization": {"h": 0.05}, "domain": {"capacity": 128},
        "flow": {"viscosity": 0.01}, "time": {"dt": 0.01},
        "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.3}]}})
    sim.step(); sim.step()
    sim.velocity_at(np.array([[0.0, 0.0], [3.0, 3.0], [-40.0, 0.0]]))
    sim.close()
    sim = taichi_mr.Simulation({
        "discretization": {"h": 2 * math.pi / 32, "remesh_kernel": "mp6"},
        "domain": {"kind": "periodic", "size": [2 * math.pi, 2 * math.pi]},
        "time": {"dt": 0.05},
        "initial": {"vortex": [{"kind": "taylor-green"}]}})
    sim.step(); sim.step()
    outside = np.array([[-0.01, 3.0], [2 * math.pi + 0.01, -7.0], [100.0, 100.0]])
    expected = 2 * np.sin(outside[:, 0]) * np.sin(outside[:, 1])
    close(sim.vorticity_at(outside), expected, 1e-3)
    sim.velocity_at(outside)
    sim.close()
    print("debug run ok")
""")


def test_small_runs_under_bounds_checks():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    result = subprocess.run([sys.executable, "-c", DEBUG_RUN], cwd=ROOT, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "debug run ok" in result.stdout
