"""Many ranks give the serial run's fields: each case run on 1 and on 2 MPI ranks in
child processes (skipped where the ``mpi`` extra or an MPI launcher is missing)."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from taichi_mr.parallel.world import mpi_available

ROOT = Path(__file__).resolve().parents[2]
LAUNCHER = shutil.which("mpiexec")
pytestmark = pytest.mark.skipif(not (mpi_available() and LAUNCHER),
                                reason="needs the 'mpi' extra and an MPI launcher")
# Open MPI refuses root without these (CI runs as root) and counts slots by cores
ROOT_OK = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}


def launch(ranks: int, *args, module: str = "tests.parallel.runs",
           check: bool = True) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", module, *map(str, args)]
    if ranks > 1:
        command = [LAUNCHER, "--oversubscribe", "-n", str(ranks)] + command
    done = subprocess.run(command, cwd=ROOT, env=os.environ | ROOT_OK,
                          capture_output=True, text=True, timeout=600)
    if check:
        assert done.returncode == 0, done.stderr[-3000:]
    return done


def run(tmp_path, ranks: int, case: str, checkpoint=None) -> dict:
    out = tmp_path / f"{case}-{ranks}-{'resumed' if checkpoint else 'run'}.npz"
    launch(ranks, case, out, *([checkpoint] if checkpoint else []))
    return dict(np.load(out))


def field_difference(a: dict, b: dict) -> float:
    """max |omega_a - omega_b| / max |omega_a| on the same nodes."""
    assert a["time"] == pytest.approx(b["time"], rel=1e-13, abs=0)
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["y"], b["y"])
    return np.abs(a["w"] - b["w"]).max() / np.abs(a["w"]).max()


@pytest.mark.parametrize("case", ["inviscid", "viscous", "periodic", "cylinder"])
def test_two_ranks_give_the_serial_field(tmp_path, case):
    serial, parallel = run(tmp_path, 1, case), run(tmp_path, 2, case)
    assert parallel["ranks"] == 2
    assert field_difference(serial, parallel) < 1e-12
    # the force coefficients (NaN without bodies); lift and torque of the symmetric
    # start are round-off, so the tolerance is a fraction of the largest; the impulse
    # estimate differences the impulse over a step (4.3e-13 of it measured)
    scale = np.nanmax(np.abs(serial["forces"]), initial=0.0)
    assert np.allclose(parallel["forces"], serial["forces"], rtol=0, atol=1e-11 * scale,
                       equal_nan=True)
    for name in ("circulation", "enstrophy", "particles"):
        assert parallel[name] == pytest.approx(serial[name], rel=1e-12)
    # vorticity_at and velocity_at: the serial answer, the same on every rank
    scale = np.abs(serial["probes"]).max()
    assert np.abs(parallel["probes"] - serial["probes"]).max() < 1e-12 * scale
    assert parallel["rank_spread"] == 0.0
    if case == "inviscid":
        # particles crossed the ranks' cut: the circulation is the initial one
        assert abs(parallel["circulation"] - parallel["start_circulation"]) \
            < 1e-12 * abs(parallel["start_circulation"])


def test_a_checkpoint_of_two_ranks_resumes_on_one_and_two(tmp_path):
    uninterrupted = run(tmp_path, 1, "viscous")
    checkpoint = tmp_path / "checkpoint.h5"
    run(tmp_path, 2, "viscous", checkpoint)           # writes it after 10 steps
    for ranks in (1, 2):
        resumed = run(tmp_path, ranks, "viscous", checkpoint)
        assert field_difference(uninterrupted, resumed) < 1e-12


def test_the_command_on_two_ranks_writes_the_serial_run_folder(tmp_path):
    """``mpiexec -n 2 taichi-mr run`` of a cylinder: rank 0 writes the folder the
    serial run writes (field exports, wall distributions, figures), with the same
    diagnostics; the bytes the ranks sent are in summary.json."""
    folders = {}
    for ranks in (1, 2):
        folders[ranks] = tmp_path / f"run-{ranks}"
        launch(ranks, "run", "cylinder-re550", "--quiet", "--out", folders[ranks],
               "--set", "discretization.h=0.03125", "--set", "time.lagrangian_cfl=0.1",
               "--set", "time.end=0.1", "--set", "output.fields_every=0.05",
               module="taichi_mr")
    assert sorted(p.name for p in folders[2].iterdir()) \
        == sorted(p.name for p in folders[1].iterdir())
    serial, parallel = (np.genfromtxt(folders[n] / "diagnostics.csv", delimiter=",",
                                      names=True, dtype=None, encoding="utf-8")
                        for n in (1, 2))
    assert len(serial) == len(parallel)
    # (the circulation is round-off here, about 1e-15: the field tests compare it;
    # the impulse estimate differences the impulse over a step, which scales its
    # round-off by about 100: 1.9e-12 measured)
    tolerances = dict.fromkeys(("time", "particles", "enstrophy", "energy",
                                "max_vorticity", "drag_coefficient"), 1e-12)
    for name, tolerance in (tolerances | {"drag_coefficient_impulse": 1e-11}).items():
        assert np.allclose(parallel[name], serial[name], rtol=tolerance, atol=0,
                           equal_nan=True), name
    summary = json.loads((folders[2] / "summary.json").read_text())
    assert summary["ranks"]["ranks"] == 2
    assert summary["ranks"]["sent_bytes"]["transpose"] > 0
    assert summary["ranks"]["sent_bytes"]["halo"] > 0
    assert json.loads((folders[1] / "summary.json").read_text())["ranks"]["sent_bytes"] \
        == {"halo": 0, "transpose": 0}


def test_a_mode_not_distributed_is_refused_in_one_line(tmp_path):
    done = launch(2, "run", "elliptical-vortex-amr", "--out", tmp_path / "amr",
                  module="taichi_mr", check=False)
    assert done.returncode == 2
    errors = [line for line in done.stderr.splitlines() if line.startswith("taichi-mr:")]
    assert errors == ["taichi-mr: error: multiresolution.mode 'amr' (flow.equation "
                      "'vorticity') does not run on 2 MPI ranks yet; run it on one "
                      "process, or use one of ['uniform'] (docs/parallel.md)."]
    assert not (tmp_path / "amr").exists()


def test_sigterm_stops_every_rank_after_the_same_step_with_a_checkpoint(tmp_path):
    out = tmp_path / "run"
    command = [LAUNCHER, "--oversubscribe", "-n", "2", sys.executable, "-m", "taichi_mr",
               "run", "elliptical-vortex", "--quiet", "--out", str(out),
               "--set", "discretization.h=0.01", "--set", "output.diagnostics_every=1"]
    job = subprocess.Popen(command, cwd=ROOT, env=os.environ | ROOT_OK,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rows = out / "diagnostics.csv"
    deadline = time.monotonic() + 300
    while not (rows.exists() and len(rows.read_text().splitlines()) > 5):
        assert job.poll() is None and time.monotonic() < deadline, job.stderr.read()
        time.sleep(0.2)
    job.send_signal(signal.SIGTERM)
    _, stderr = job.communicate(timeout=300)
    lines = [line for line in stderr.splitlines() if line.startswith("taichi-mr:")]
    assert len(lines) == 1 and "interrupted by SIGTERM" in lines[0], stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    from taichi_mr.io.checkpoint import read_checkpoint
    _, state = read_checkpoint(out / "checkpoint.h5")
    assert state["clock"]["step"] == summary["steps"]


def test_the_documented_python_script_runs_on_two_ranks(tmp_path):
    text = (ROOT / "docs" / "parallel.md").read_text()
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent(re.findall(r"```python\n(.*?)```", text, re.S)[0]))
    command = [LAUNCHER, "--oversubscribe", "-n", "2", sys.executable, str(script)]
    done = subprocess.run(command, cwd=tmp_path, env=os.environ | ROOT_OK,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [line for line in done.stdout.splitlines() if line.startswith("t = ")]
    assert len(lines) == 1, done.stdout
    found = re.fullmatch(r"t = 0\.5 on 2 ranks: circulation (\S+), \d+ particles",
                         lines[0])
    assert found and float(found[1]) == pytest.approx(1.0, abs=1e-11)  # Lamb-Oseen's
