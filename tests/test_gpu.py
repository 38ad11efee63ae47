"""The CUDA path (``--arch gpu``): the same runs as on the CPU, where a CUDA GPU exists.

Taichi runs on one architecture per process and the test session runs on the CPU, so
each GPU run is a ``taichi-mr run`` in a process of its own; its final diagnostics are
compared with the same scene run here on the CPU. The GPU's scatters use atomic
additions (the CPU's run by block colours), so f64 results agree to round-off, not bit
for bit; f32 runs agree to single precision. Without CUDA every test is skipped.
"""

import json
import math
import subprocess
import sys

import pytest
import taichi as ti

from taichi_mr import Simulation, load_scene

pytestmark = pytest.mark.skipif(not ti.lang.misc.is_arch_supported(ti.cuda),
                                reason="no CUDA GPU on this machine")

CASES = {
    "unbounded": ("elliptical-vortex", {"discretization.h": 0.08, "time.end": 0.1}),
    "periodic, viscous": ("taylor-green", {"discretization.h": 2 * math.pi / 64, "time.end": 0.1}),
    "nested levels": ("elliptical-vortex-amr", {"discretization.h": 0.08, "time.end": 0.05,
                                                "multiresolution.levels": 2}),
    "adaptive map": ("elliptical-vortex-agm", {"discretization.h": 0.08, "time.end": 0.02}),
}
COMPARED = ("circulation", "enstrophy", "max_vorticity", "min_vorticity", "angular_impulse")


def gpu_run(tmp_path, scene: str, overrides: dict, precision: str = "f64") -> dict:
    """The final diagnostics of ``taichi-mr run scene --arch gpu`` in a fresh process."""
    out = tmp_path / f"gpu-{precision}"
    sets = [f"--set={key}={value}" for key, value in overrides.items()]
    command = [sys.executable, "-m", "taichi_mr", "run", scene, "--arch", "gpu", "--quiet",
               "--out", str(out), f"--set=backend.precision={precision}", *sets]
    done = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["backend"]["arch"] == "gpu" and summary["backend"]["precision"] == precision
    return summary["final"]


def cpu_run(scene: str, overrides: dict) -> dict:
    with Simulation(load_scene(scene, overrides)) as sim:
        sim.run()
        return sim.diagnostics()


@pytest.mark.parametrize("case", CASES)
def test_gpu_f64_run_matches_the_cpu_run(tmp_path, case):
    scene, overrides = CASES[case]
    gpu, cpu = gpu_run(tmp_path, scene, overrides), cpu_run(scene, overrides)
    assert gpu["step"] == cpu["step"]
    for key in COMPARED:
        assert gpu[key] == pytest.approx(cpu[key], rel=1e-10, abs=1e-12), key


def test_gpu_f32_run_matches_the_cpu_run_to_single_precision(tmp_path):
    scene, overrides = CASES["unbounded"]
    gpu, cpu = gpu_run(tmp_path, scene, overrides, "f32"), cpu_run(scene, overrides)
    for key in COMPARED:
        assert gpu[key] == pytest.approx(cpu[key], rel=1e-4, abs=1e-6), key
