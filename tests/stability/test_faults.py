"""Faults during `taichi-mr run`: NaN/Inf, SIGINT/SIGTERM, failed writes, half-written files.

The guarantees (docs/outputs.md, "Faults"): a run that stops on a numerical error
exits with 2 and one line naming the step, the time and the field, and keeps the
last good checkpoint (none of the broken state is written); a signal stops the run
after the step in progress with a checkpoint of that state, summary.json and exit
code 128 + signal; a write that fails (disk full) keeps the previous file, leaves
no temporary file and exits with 2 and one line naming the file and the reason;
no file of a run folder is ever half-written.
"""

import csv
import errno
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import h5py
import meshio
import numpy as np
import pytest

from taichi_mr import Simulation, TaichiMRError
from taichi_mr import cli
from taichi_mr.cli import main
from taichi_mr.io import checkpoint
from taichi_mr.io.files import OutputError

ROOT = Path(__file__).resolve().parents[2]
ENOSPC = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

# perlman at h = 0.1: inviscid and quick, dt about 0.5; a checkpoint after every step
EVERY_STEP = ["perlman", "--set", "discretization.h=0.1", "--set", "time.end=50",
              "--set", "output.checkpoint_every=0.01", "--quiet"]


def child_env():
    return {**os.environ, "PYTHONPATH": str(ROOT), "ENABLE_TAICHI_HEADER_PRINT": "0"}


def one_line(capsys, prefix="taichi-mr: error: ") -> str:
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith(prefix), err
    return err


def checkpoint_step(path) -> int:
    with h5py.File(path, "r") as f:
        return int(f["state/clock"].attrs["step"])


def diagnostics_steps(folder) -> list:
    with open(folder / "diagnostics.csv", newline="") as f:
        return [int(row["step"]) for row in csv.DictReader(f)]


def summary(folder) -> dict:
    return json.loads((folder / "summary.json").read_text())


def after_step(monkeypatch, action):
    """Patch Simulation.step so that ``action(sim)`` runs after every real step."""
    step = Simulation.step

    def patched(sim, *args, **kwargs):
        dt = step(sim, *args, **kwargs)
        action(sim)
        return dt

    monkeypatch.setattr(Simulation, "step", patched)


def poison(sim, value=math.nan) -> None:
    """Put ``value`` into the vorticity at the node nearest the origin (python scope)."""
    i, j = (int(round(x)) for x in sim.model.level.to_index_units(np.array([[0.0, 0.0]]))[0])
    sim.model.level.omega[i, j] = value


def assert_resumable(folder, step: int) -> None:
    """checkpoint.h5 holds the state of ``step`` and a resume from it runs to the end."""
    path = folder / "checkpoint.h5"
    assert checkpoint_step(path) == step
    assert not (folder / "checkpoint.h5.partial").exists()
    with Simulation.from_checkpoint(path) as sim:
        assert sim.step_count == step and math.isfinite(sim.diagnostics()["enstrophy"])
        until = sim.time + 0.6
    assert main(["resume", str(path), "--until", repr(until), "--quiet"]) == 0
    steps = diagnostics_steps(folder)
    assert steps == list(range(len(steps))) and steps[-1] > step
    assert summary(folder)["status"] == "finished" and summary(folder)["time"] == until


# -- 1. NaN / Inf ------------------------------------------------------------------------
@pytest.mark.parametrize("check_every, value", [(2, math.nan), (1000, math.inf)])
def test_nan_stops_the_run_and_keeps_the_last_good_checkpoint(tmp_path, capsys, monkeypatch,
                                                               check_every, value):
    """NaN/Inf injected after step 4: found by the schedule check (every 2 steps), or,
    with the check rarely due, by the guard of the checkpoint written after the step.
    Either way the checkpoint of step 3 stays and no checkpoint of step 4 is written,
    and the one line is all the user sees (no NumPy warning of the steps between)."""
    after_step(monkeypatch, lambda sim: poison(sim, value) if sim.step_count == 4 else None)
    out = tmp_path / "run"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["run", *EVERY_STEP, "--set", f"output.check_every={check_every}",
                     "--out", str(out)]) == 2
    assert not caught, [str(w.message) for w in caught]
    err = one_line(capsys)
    assert "the vorticity field holds NaN or Inf at step 4, t = " in err
    assert re.search(r"t = \d\.\d+", err)
    record = summary(out)
    assert record["status"].startswith("failed: the vorticity field holds NaN or Inf")
    assert record["steps"] == 4 and record["final"]["enstrophy"] is None
    steps = diagnostics_steps(out)      # the row of step 4 only when the check came late
    assert steps == list(range(len(steps))) and steps[-1] == (3 if check_every == 2 else 4)
    monkeypatch.undo()
    assert_resumable(out, 3)


def test_a_blow_up_found_inside_a_step_names_the_step_time_and_field(tmp_path, capsys,
                                                                       monkeypatch):
    """NaN left unchecked after step 3 blows the next velocity solve up: the error
    raised inside step 4 still makes one line with the step, the time and the field."""
    after_step(monkeypatch, lambda sim: poison(sim) if sim.step_count == 3 else None)
    out = tmp_path / "run"
    assert main(["run", *EVERY_STEP[:-3], "--set", "output.checkpoint_every=1.0",
                 "--set", "output.check_every=1000", "--quiet", "--out", str(out)]) == 2
    err = one_line(capsys)
    assert re.search(r"\bstep 3\b", err) and re.search(r"t = \d", err), err
    assert "field" in err and ("velocity" in err or "vorticity" in err), err
    assert summary(out)["status"].startswith("failed: ") and summary(out)["steps"] == 3
    monkeypatch.undo()
    assert_resumable(out, 2)       # written at t >= 1.0, before the NaN


# -- 2. SIGINT / SIGTERM -----------------------------------------------------------------
@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_after_the_step_with_a_checkpoint(tmp_path, capsys, monkeypatch,
                                                         signum, code):
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    after_step(monkeypatch,
               lambda sim: os.kill(os.getpid(), signum) if sim.step_count == 3 else None)
    out = tmp_path / "run"
    assert main(["run", *EVERY_STEP[:-3], "--set", "output.checkpoint_every=100",
                 "--quiet", "--out", str(out)]) == code
    err = one_line(capsys, f"taichi-mr: interrupted by {signal.Signals(signum).name} at step 3")
    assert f"checkpoint written to {str(out / 'checkpoint.h5')!r}" in err
    assert "taichi-mr resume" in err
    assert {s: signal.getsignal(s) for s in previous} == previous
    record = summary(out)
    assert record["status"] == "interrupted" and record["steps"] == 3
    assert diagnostics_steps(out) == [0, 1, 2, 3]
    monkeypatch.undo()
    assert_resumable(out, 3)


def test_a_second_signal_stops_at_once_without_a_checkpoint(tmp_path, capsys, monkeypatch):
    def twice(sim):
        if sim.step_count == 3:
            os.kill(os.getpid(), signal.SIGINT)     # sets the flag
            time.sleep(0.01)                        # (the handler runs)
            os.kill(os.getpid(), signal.SIGINT)     # raises here, as if mid-step

    after_step(monkeypatch, twice)
    out = tmp_path / "run"
    assert main(["run", *EVERY_STEP, "--out", str(out)]) == 130
    err = one_line(capsys, "taichi-mr: interrupted by SIGINT at step 3")
    assert "no checkpoint of this state was written" in err
    assert summary(out)["status"] == "interrupted"
    monkeypatch.undo()
    assert_resumable(out, 2)       # the scheduled checkpoint of the step before


def test_a_signal_before_the_first_step_writes_no_run_folder(tmp_path, capsys, monkeypatch):
    load_scene = cli.load_scene

    def interrupted_load(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        return load_scene(*args, **kwargs)

    monkeypatch.setattr(cli, "load_scene", interrupted_load)
    out = tmp_path / "run"
    assert main(["run", *EVERY_STEP, "--out", str(out)]) == 143
    assert "before the run started" in one_line(capsys, "taichi-mr: interrupted by SIGTERM")
    assert not out.exists()


def test_handlers_are_restored_after_runs_that_end_and_that_fail(tmp_path, capsys):
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    assert main(["run", "perlman", "--set", "discretization.h=0.1", "--set", "time.end=0.5",
                 "--out", str(tmp_path / "a"), "--quiet"]) == 0
    assert main(["run", "perlman", "--set", "discretization.h=-1"]) == 2
    assert {s: signal.getsignal(s) for s in previous} == previous


SIGNAL_SCRIPT_ARGS = ["-m", "taichi_mr", "run", "perlman", "--set", "discretization.h=0.1",
                      "--set", "time.end=1000", "--set", "output.checkpoint_every=1.0",
                      "--quiet", "--out"]


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_to_a_real_run_checkpoints_it_and_resume_continues(tmp_path, signum, code):
    out = tmp_path / "run"
    child = subprocess.Popen([sys.executable, *SIGNAL_SCRIPT_ARGS, str(out)], env=child_env(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "checkpoint.h5").exists():
            assert child.poll() is None, child.communicate()[1]
            assert time.monotonic() < deadline, "no checkpoint after 120 s"
            time.sleep(0.02)
        child.send_signal(signum)
        _, err = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == code, err
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"taichi-mr: interrupted by {signal.Signals(signum).name} at step ")
    assert "Traceback" not in err
    record = summary(out)
    assert record["status"] == "interrupted"
    step = checkpoint_step(out / "checkpoint.h5")
    assert step == record["steps"] >= 2          # the state at the signal, not t = 1's
    assert diagnostics_steps(out) == list(range(step + 1))
    assert not list(out.glob("*.partial"))
    assert_resumable(out, step)


# -- 3. a checkpoint write that fails ----------------------------------------------------
def fail_checkpoint_writes(monkeypatch, how: str, out: Path) -> None:
    """Make every checkpoint write after the first fail with ENOSPC, in h5py or in
    the final rename."""
    if how == "h5py":
        create_dataset = h5py.Group.create_dataset

        def full(group, name, *args, **kwargs):
            # a checkpoint's last dataset (the field exports name theirs data<n>)
            if name == "vorticity" and (out / "checkpoint.h5").exists():
                raise ENOSPC
            return create_dataset(group, name, *args, **kwargs)

        monkeypatch.setattr(h5py.Group, "create_dataset", full)
    else:
        replace = os.replace

        def full(source, target):
            if str(target).endswith("checkpoint.h5") and Path(target).exists():
                raise ENOSPC
            return replace(source, target)

        monkeypatch.setattr(os, "replace", full)


@pytest.mark.parametrize("how", ["h5py", "os.replace"])
def test_a_failed_checkpoint_write_keeps_the_previous_one(tmp_path, capsys, monkeypatch, how):
    out = tmp_path / "run"
    fail_checkpoint_writes(monkeypatch, how, out)
    assert main(["run", *EVERY_STEP, "--out", str(out)]) == 2
    err = one_line(capsys)
    path = out / "checkpoint.h5"
    assert f"could not write the checkpoint {str(path)!r}: No space left on device" in err
    assert "the previous checkpoint.h5 is kept" in err
    assert not (out / "checkpoint.h5.partial").exists()
    record = summary(out)
    assert record["status"].startswith("failed: could not write the checkpoint")
    assert record["steps"] == 2
    monkeypatch.undo()
    assert_resumable(out, 1)


def test_save_checkpoint_raises_output_error(tmp_path, monkeypatch):
    """The API: an OutputError, which is a TaichiMRError and an OSError."""
    sim = Simulation({"discretization": {"h": 0.1},
                      "initial": {"vortex": [{"kind": "perlman"}]}})
    path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
    before = path.read_bytes()
    monkeypatch.setattr(checkpoint, "_write_tree", lambda group, tree: (_ for _ in ()).throw(ENOSPC))
    with pytest.raises(OutputError) as info:
        sim.save_checkpoint(path)
    sim.close()
    assert isinstance(info.value, TaichiMRError) and isinstance(info.value, OSError)
    assert "\n" not in str(info.value) and "No space left on device" in str(info.value)
    assert path.read_bytes() == before and not (tmp_path / "checkpoint.h5.partial").exists()


FULL_DISK_SCRIPT = """
import resource, signal, sys
from pathlib import Path
from taichi_mr import Simulation
from taichi_mr.cli import main

out = Path(sys.argv[1])
save = Simulation.save_checkpoint

def save_then_fill_the_disk(sim, path):
    written = save(sim, path)
    # the next file (or file growth) past this size fails with EFBIG, as on a full disk
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    limit = path.stat().st_size - 1
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return written

Simulation.save_checkpoint = save_then_fill_the_disk
sys.exit(main(["run", "perlman", "--set", "discretization.h=0.1", "--set", "time.end=50",
               "--set", "output.checkpoint_every=0.01", "--quiet", "--out", str(out)]))
"""


def test_a_real_write_failure_in_hdf5_is_one_line_and_keeps_the_checkpoint(tmp_path):
    """The operating system refuses the write (RLIMIT_FSIZE, EFBIG) inside HDF5."""
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "-c", FULL_DISK_SCRIPT, str(out)],
                            capture_output=True, text=True, env=child_env(), timeout=120)
    assert result.returncode == 2, result.stderr
    err = result.stderr
    assert len(err.splitlines()) == 1 and err.startswith("taichi-mr: error: could not write"), err
    assert str(out / "checkpoint.h5") in err and "kept" in err, err
    assert not (out / "checkpoint.h5.partial").exists()
    assert_resumable(out, 1)


def test_a_full_disk_stops_field_exports_before_hdf5_writes(tmp_path, capsys, monkeypatch):
    """h5py crashes when a flush of fields.h5 fails, so a full disk is refused first."""
    out = tmp_path / "run"
    disk_usage = shutil.disk_usage

    def nearly_full(path):
        usage = disk_usage(path)
        return usage._replace(free=1000) if (out / "fields.xdmf").exists() else usage

    monkeypatch.setattr(shutil, "disk_usage", nearly_full)
    assert main(["run", *EVERY_STEP, "--set", "output.fields_every=0.01", "--out",
                 str(out)]) == 2
    err = one_line(capsys)
    assert (f"could not write the field export {str(out / 'fields.h5')!r}: No space left on "
            "device; 0.0 MB free") in err
    monkeypatch.undo()
    with meshio.xdmf.TimeSeriesReader(out / "fields.xdmf") as reader:
        reader.read_points_cells()
        assert reader.num_steps == 1 and reader.read_data(0)[0] == 0.0
    assert summary(out)["status"].startswith("failed: could not write the field export")


# -- 4. nothing half-written -------------------------------------------------------------
def test_scene_summary_and_checkpoint_are_written_by_rename(tmp_path, monkeypatch):
    replaced = []
    replace = os.replace

    def spy(source, target):
        assert Path(source).name == Path(target).name + ".partial"
        replaced.append(Path(target).name)
        return replace(source, target)

    monkeypatch.setattr(os, "replace", spy)
    out = tmp_path / "run"
    assert main(["run", "perlman", "--set", "discretization.h=0.1", "--set", "time.end=0.5",
                 "--out", str(out), "--quiet"]) == 0
    assert {"scene.toml", "summary.json", "checkpoint.h5", "diagnostics.csv",
            "fields.xdmf"} <= set(replaced)
    assert not list(out.glob("*.partial"))


@pytest.mark.parametrize("name", ["summary.json", "scene.toml"])
def test_a_failed_write_keeps_the_previous_file(tmp_path, capsys, monkeypatch, name):
    out = tmp_path / "run"
    assert main(["run", "perlman", "--set", "discretization.h=0.1", "--set", "time.end=0.5",
                 "--out", str(out), "--quiet"]) == 0
    before = (out / name).read_text()
    replace = os.replace

    def full(source, target):
        if Path(target).name == name:
            raise ENOSPC
        return replace(source, target)

    monkeypatch.setattr(os, "replace", full)
    if name == "scene.toml":           # a new run: the first write of the folder fails
        other = tmp_path / "other"
        assert main(["run", "perlman", "--set", "discretization.h=0.1", "--out", str(other),
                     "--quiet"]) == 2
        err = one_line(capsys)
        assert f"could not write {str(other / name)!r}: No space left on device." in err
        assert list(other.iterdir()) == []
        return
    assert main(["resume", str(out / "checkpoint.h5"), "--until", "1.0", "--quiet"]) == 2
    err = one_line(capsys)
    assert f"could not write {str(out / name)!r}: No space left on device" in err
    assert "the previous summary.json is kept" in err
    assert (out / name).read_text() == before and json.loads(before)["status"] == "finished"
    assert not list(out.glob("*.partial"))


def test_diagnostics_rows_are_on_disk_after_every_write(tmp_path, monkeypatch):
    seen = []

    def count_rows_on_disk(sim):
        seen.append((sim.step_count, len(diagnostics_steps(out))))

    out = tmp_path / "run"
    step = Simulation.step

    def patched(sim, *args, **kwargs):      # before each step: the rows so far are there
        count_rows_on_disk(sim)
        return step(sim, *args, **kwargs)

    monkeypatch.setattr(Simulation, "step", patched)
    assert main(["run", "perlman", "--set", "discretization.h=0.1", "--set", "time.end=2",
                 "--out", str(out), "--quiet"]) == 0
    assert len(seen) >= 3 and all(rows == n + 1 for n, rows in seen)


def test_a_failed_row_write_leaves_whole_rows(tmp_path, capsys, monkeypatch):
    """A row write that stops half-way (disk full) is cut back: the file ends in a
    complete row, and the run stops with one line naming the file."""
    write = os.write

    def half_then_full(fd, data):
        name = os.readlink(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd") else ""
        if name.endswith("diagnostics.csv") and os.fstat(fd).st_size > 600:
            write(fd, bytes(data)[:len(data) // 2])
            raise ENOSPC
        return write(fd, data)

    monkeypatch.setattr(os, "write", half_then_full)
    out = tmp_path / "run"
    assert main(["run", *EVERY_STEP, "--out", str(out)]) == 2
    err = one_line(capsys)
    assert f"could not write {str(out / 'diagnostics.csv')!r}: No space left on device" in err
    monkeypatch.undo()
    text = (out / "diagnostics.csv").read_bytes()
    assert text.endswith(b"\r\n")
    with open(out / "diagnostics.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert len(rows) >= 3 and len({len(row) for row in rows}) == 1
    steps = diagnostics_steps(out)
    assert steps == list(range(len(steps)))
    assert summary(out)["steps"] == steps[-1] + 1
