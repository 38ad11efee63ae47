"""The taichi-mr command: run folders, resume, errors as one line, the getting-started page."""

import csv
import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import meshio
import pytest

from taichi_mr import NumericalError, Simulation, load_scene
from taichi_mr.cli import main
from taichi_mr.io.diagnostics_file import WORDS
from taichi_mr.scenes.loader import parse_override

from .test_scenes import PERLMAN_KEYS, dotted_keys

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--set", "discretization.h=0.1", "--set", "time.end=0.1"]


def child_env(**extra):
    return {**os.environ, "PYTHONPATH": str(ROOT), "ENABLE_TAICHI_HEADER_PRINT": "0", **extra}


def run_cli(*args):
    """rc, stdout, stderr of ``python -m taichi_mr args`` in a fresh process."""
    result = subprocess.run([sys.executable, "-m", "taichi_mr", *args], capture_output=True,
                            text=True, env=child_env(), timeout=120)
    return result.returncode, result.stdout, result.stderr


def error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("taichi-mr: error: "), err
    return err


# -- a run folder -------------------------------------------------------------------
def test_run_writes_a_complete_run_folder(tmp_path, capsys):
    out = tmp_path / "run"
    settings = [*TINY, "--set", "output.particles=true", "--set", "output.fields_every=0.05"]
    assert main(["run", "elliptical-vortex", *settings, "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    scene = load_scene(out / "scene.toml")
    overrides = dict(parse_override(text) for text in settings[1::2])
    assert scene.data == load_scene("elliptical-vortex", overrides).data
    with open(out / "diagnostics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    with Simulation(scene) as sim:
        assert list(rows[0]) == list(sim.diagnostics())
    steps = [int(r["step"]) for r in rows]
    assert steps == list(range(len(rows))) and float(rows[-1]["time"]) == 0.1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "finished" and summary["steps"] == steps[-1]
    assert summary["time"] == 0.1 and summary["final"]["step"] == steps[-1]
    assert summary["particle_steps_per_second"] == pytest.approx(
        summary["particle_steps"] / summary["wall_time"])
    assert summary["peak_particles"] >= max(int(r["particles"]) for r in rows)
    assert set(summary["versions"]) >= {"taichi_mr", "taichi", "numpy", "scipy", "meshio",
                                        "h5py"}
    with meshio.xdmf.TimeSeriesReader(out / "fields.xdmf") as reader:
        reader.read_points_cells()
        times = [reader.read_data(k)[0] for k in range(reader.num_steps)]
    assert times[0] == 0.0 and times[-1] == 0.1 and len(times) >= 3
    assert len(list(out.glob("particles_*.vtu"))) == len(times)
    assert Simulation.from_checkpoint(out / "checkpoint.h5").time == 0.1


def test_the_written_scene_reproduces_the_run(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    assert main(["run", "perlman", *TINY, "--out", str(first), "--quiet"]) == 0
    assert main(["run", str(first / "scene.toml"), "--out", str(second), "--quiet"]) == 0
    assert (first / "scene.toml").read_text() == (second / "scene.toml").read_text()
    assert dotted_keys(tomllib.loads((first / "scene.toml").read_text())) == PERLMAN_KEYS
    tables = []
    for folder in (first, second):
        with open(folder / "diagnostics.csv", newline="") as f:
            tables.append(list(csv.DictReader(f)))
    assert len(tables[0]) == len(tables[1])
    for a, b in zip(*tables):   # sums of parallel atomics: equal to round-off
        assert a.keys() == b.keys() and all(
            a[k] == b[k] if k in WORDS else (a[k] == b[k] == "")
            or float(a[k]) == pytest.approx(float(b[k]), rel=1e-12, abs=1e-15) for k in a)
    summaries = [json.loads((p / "summary.json").read_text()) for p in (first, second)]
    assert summaries[0]["steps"] == summaries[1]["steps"]
    assert summaries[0]["final"]["circulation"] == pytest.approx(
        summaries[1]["final"]["circulation"], rel=1e-12)


def test_the_energy_is_in_the_rows_of_its_own_schedule_and_the_last(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "perlman", "--set", "discretization.h=0.1", "--set", "time.end=2",
                 "--set", "time.lagrangian_cfl=0.1", "--set", "output.energy_every=3",
                 "--out", str(out), "--quiet"]) == 0
    with open(out / "diagnostics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    held = [int(r["step"]) for r in rows if r["energy"]]
    last = int(rows[-1]["step"])
    assert last > 3 and held == sorted({*range(0, last + 1, 3), last})


def test_checkpoints_follow_their_schedule_and_resume_continues_the_folder(tmp_path,
                                                                          monkeypatch):
    written = []
    save_checkpoint = Simulation.save_checkpoint

    def save(sim, path):
        written.append((sim.time, sim.last_dt))
        return save_checkpoint(sim, path)

    monkeypatch.setattr(Simulation, "save_checkpoint", save)
    out = tmp_path / "run"
    assert main(["run", "lamb-oseen", *TINY, "--set", "output.checkpoint_every=0.05",
                 "--out", str(out), "--quiet"]) == 0
    (first, dt), (last, _) = written
    assert first - dt < 0.05 <= first and last == 0.1
    assert main(["resume", str(out / "checkpoint.h5"), "--until", "0.2", "--quiet"]) == 0
    with open(out / "diagnostics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == list(range(len(rows)))
    assert float(rows[-1]["time"]) == 0.2
    assert sorted(p.name for p in out.glob("fields*.xdmf")) == ["fields-2.xdmf", "fields.xdmf"]
    assert json.loads((out / "summary.json").read_text())["time"] == 0.2


def test_resume_into_another_folder_starts_a_new_record(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "perlman", *TINY, "--out", str(out), "--quiet"]) == 0
    other = tmp_path / "more"
    assert main(["resume", str(out / "checkpoint.h5"), "--until", "0.3", "--out", str(other),
                 "--quiet"]) == 0
    with open(other / "diagnostics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert float(rows[0]["time"]) == 0.1 and float(rows[-1]["time"]) == 0.3
    assert (other / "scene.toml").read_text() == (out / "scene.toml").read_text()


# -- errors: one line, exit code 2 -------------------------------------------------------
@pytest.mark.parametrize("argv, fragment", [
    (["run", "ellipse"], "Did you mean 'elliptical-vortex'?"),
    (["run", "perlman", "--set", "time.ned=1"], "Did you mean 'end'?"),
    (["run", "perlman", "--set", "discretization.h=fine"], "must be a number"),
    (["run", "perlman", "--set", "discretization.h=-1"], "must be > 0"),
    (["run", "perlman", "--set", "nonsense"], "key=value"),
    (["run", "perlman", "--arch", "tpu"], "invalid choice"),
    (["runn"], "invalid choice"),
    ([], "required"),
    (["resume", "nowhere/checkpoint.h5"], "does not exist"),
    (["run", "perlman", "--threads", "0"], "positive whole number"),
])
def test_bad_input_is_one_line_and_exit_code_2(argv, fragment, capsys):
    assert main(argv) == 2
    assert fragment in error_line(capsys)


def test_a_run_that_stops_records_why(tmp_path, capsys, monkeypatch):
    step = Simulation.step

    def failing_step(sim, *args, **kwargs):
        if sim.step_count == 3:
            raise NumericalError("the velocity field has blown up.")
        return step(sim, *args, **kwargs)

    monkeypatch.setattr(Simulation, "step", failing_step)
    out = tmp_path / "run"
    assert main(["run", "elliptical-vortex", *TINY, "--out", str(out), "--quiet"]) == 2
    assert "blown up" in error_line(capsys)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed: the velocity field has blown up."
    assert summary["steps"] == 3 and not (out / "checkpoint.h5").exists()
    with open(out / "diagnostics.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 4


def test_resume_before_the_checkpoint_time_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "perlman", *TINY, "--out", str(out), "--quiet"]) == 0
    assert main(["resume", str(out / "checkpoint.h5"), "--until", "0.05"]) == 2
    assert "pass a later --until" in error_line(capsys)


def test_an_existing_run_folder_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "perlman", *TINY, "--out", str(out), "--quiet"]) == 0
    assert main(["run", "elliptical-vortex", *TINY, "--out", str(out), "--quiet"]) == 2
    assert "already holds a run" in error_line(capsys)


def test_scenes_lists_every_builtin(capsys):
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == [
        "burgers-agm", "cylinder-polar-re550", "cylinder-re100", "cylinder-re3000",
        "cylinder-re40", "cylinder-re550",
        "cylinder-re9500", "elliptical-vortex",
        "elliptical-vortex-agm", "elliptical-vortex-amr",
        "elliptical-vortex-quartic", "lamb-oseen", "lamb-oseen-mapped",
        "perlman", "taylor-green"]


@pytest.mark.parametrize("args, fragment", [
    (["run", "nowhere.toml"], "does not exist"),
    (["run", "perlman", "--set", "time.end=[1"], "time.end must be a number"),
    (["resume", "--until", "x", "c.h5"], "invalid float value"),
])
def test_errors_in_a_real_process_have_no_traceback(args, fragment):
    rc, _, err = run_cli(*args)
    assert rc == 2 and "Traceback" not in err
    assert len(err.splitlines()) == 1 and err.startswith("taichi-mr: error: ") and fragment in err


def test_a_syntax_error_in_a_scene_file_names_the_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('description = "x"\n[time\nend = 1\n')
    rc, _, err = run_cli("run", str(path))
    assert rc == 2 and "Traceback" not in err and "line 2" in err and str(path) in err


def test_info_reports_versions_arch_and_threads():
    rc, out, _ = run_cli("info")
    assert rc == 0
    for name in ("taichi_mr", "taichi", "numpy", "scipy", "meshio", "h5py"):
        assert re.search(rf"^{name} \S+$", out, re.M), name
    assert "arch: cpu" in out and re.search(r"^threads: \d+$", out, re.M)
    assert re.search(r"^MPI: (available|not available \(pip install '\.\[mpi\]'\)); "
                     r"ranks: 1$", out, re.M)


# -- docs -------------------------------------------------------------------------------
def test_outputs_doc_describes_every_file_and_column(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "elliptical-vortex", *TINY, "--set", "output.particles=true",
                 "--out", str(out), "--quiet"]) == 0
    text = (ROOT / "docs" / "outputs.md").read_text()
    for path in out.iterdir():
        generic = re.sub(r"\d{5}", "NNNNN", path.name)
        assert f"`{generic}`" in text, generic
    with open(out / "diagnostics.csv", newline="") as f:
        for column in next(csv.reader(f)):
            assert f"`{column}`" in text, column


def getting_started_commands() -> list:
    """The bash blocks of docs/getting-started.md at the tiny resolution the page names."""
    text = (ROOT / "docs" / "getting-started.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, re.S)
    tiny = " --set discretization.h=0.1 --set time.end=0.1"
    out = []
    for block in blocks:
        block = re.sub(r"^(taichi-mr run .*)$", lambda m: m[1] + tiny, block, flags=re.M)
        out.append(re.sub(r"--until \S+", "--until 0.2", block))
    return out


def test_getting_started_commands_run(tmp_path):
    shim = tmp_path / "bin" / "taichi-mr"
    shim.parent.mkdir()
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m taichi_mr "$@"\n')
    shim.chmod(0o755)
    env = child_env(PATH=f"{shim.parent}{os.pathsep}{os.environ['PATH']}")
    work = tmp_path / "work"
    work.mkdir()
    blocks = getting_started_commands()
    assert len(blocks) >= 4
    for block in blocks:
        result = subprocess.run(["bash", "-e", "-c", block], cwd=work, env=env,
                                capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, f"{block}\n{result.stderr}"
    for summary in work.glob("runs/*/summary.json"):
        assert json.loads(summary.read_text())["status"] == "finished"
    assert tomllib.loads((next(work.glob("runs/*/scene.toml"))).read_text())
