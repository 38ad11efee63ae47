"""Diffusion by the exact exponential of the lattice Laplacian
(``discretization.diffusion = "heat-kernel"``, the default of a uniform level).

Against closed forms: a Lamb-Oseen vortex, omega = Gamma / (pi s^2) exp(-r^2 / s^2)
with s^2 = core^2 + 4 nu t, whose diffusion is the heat equation's Gaussian (one step,
no advection, matches it at the fourth order in h whatever nu dt / h^2); a Taylor-Green
cell, a sine mode and so an eigenvector of the lattice Laplacian, which one step
multiplies by exp(2 nu dt lambda(k)), lambda written here from the stencil's
coefficients. A whole stiff run (the Lamb-Oseen vortex is a steady Euler flow, so only
the diffusion moves it) stays within the remeshing error of the exact field and keeps
the circulation; a step keeps the support local.
"""

import json
import math

import numpy as np
import pytest

import taichi_mr as tm
from taichi_mr import SceneError
from taichi_mr.cli import main
from taichi_mr.lattice import support

STIFF = {"flow.viscosity": 1.0, "discretization.h": 0.02, "initial.vortex.0.core": 0.2,
         "initial.vortex.0.circulation": 1.0, "initial.vortex.0.center": [0.0, 0.0],
         "discretization.diffusion": "heat-kernel", "domain.capacity": 2048}


def lamb_oseen(x, y, t, nu, core=0.2, circulation=1.0):
    s2 = core**2 + 4 * nu * t
    return circulation / (math.pi * s2) * np.exp(-(x**2 + y**2) / s2)


def one_step_error(h: float, dt: float) -> float:
    """max |omega - exact| / max exact after one diffusion step of dt at spacing h."""
    with tm.Simulation(tm.load_scene("lamb-oseen", {**STIFF, "discretization.h": h})) as sim:
        sim.model.diffusion.step(dt)
        x, y, omega = sim.model.lattice_vorticity()
        exact = lamb_oseen(x, y, dt, 1.0)
        assert omega.sum() * h**2 == pytest.approx(1.0, rel=1e-12)
        return float(np.abs(omega - exact).max() / exact.max())


@pytest.mark.parametrize("dt", [1e-4, 0.5])   # nu dt / h^2 = 0.25 and 1250 at h = 0.02
def test_one_step_of_a_lamb_oseen_vortex_is_the_gaussian_at_fourth_order(dt):
    coarse, fine = one_step_error(0.04, dt), one_step_error(0.02, dt)
    assert math.log2(coarse / fine) > 3.8, (coarse, fine)
    assert fine < 1e-6


def test_one_step_of_taylor_green_is_the_lattice_laplacians_exponential():
    h = 2 * math.pi / 32
    overrides = {"discretization.h": h, "flow.viscosity": 0.1}
    with tm.Simulation(tm.load_scene("taylor-green", overrides)) as sim:
        _, _, before = sim.model.lattice_vorticity()
        k = sim.scene.vortices[0]["wavenumber"]
        sim.model.diffusion.step(2.0)
        _, _, after = sim.model.lattice_vorticity()
    # (-f[i-2] + 16 f[i-1] - 30 f[i] + 16 f[i+1] - f[i+2]) / (12 h^2) on sin(k x)
    symbol = (-2 * math.cos(2 * k * h) + 32 * math.cos(k * h) - 30) / (12 * h * h)
    decay = math.exp(2 * 0.1 * 2.0 * symbol)
    assert np.abs(after - decay * before).max() < 1e-13 * np.abs(before).max()
    assert decay == pytest.approx(math.exp(-2 * 0.1 * k**2 * 2.0), rel=1e-4)


def test_a_mild_step_keeps_the_support_local():
    """nu dt / h^2 = 0.04: the kernel reaches a few nodes, and the blocks beyond the
    vortex's stay free (the exact heat symbol, cut at the Nyquist wavenumber, would
    ring over the whole box)."""
    scene = {"discretization": {"h": 0.05}, "domain": {"capacity": 128},
             "flow": {"viscosity": 0.01}, "time": {"dt": 0.01},
             "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.3}]}}
    with tm.Simulation(scene) as sim:
        first = support.active_node_bounds(sim.model.level)
        for _ in range(3):
            sim.step()
        assert support.active_node_bounds(sim.model.level) == first


def test_a_stiff_run_stays_on_the_exact_field_and_keeps_the_circulation():
    with tm.Simulation(tm.load_scene("lamb-oseen", {**STIFF, "time.end": 0.25})) as sim:
        sim.run()
        x, y, omega = sim.model.lattice_vorticity()
        exact = lamb_oseen(x, y, sim.time, 1.0)
        error = np.abs(omega - exact).max() / exact.max()
        diagnostics = sim.diagnostics()
        circulation = diagnostics["circulation"] + sim.model.released["circulation"]
    assert diagnostics["diffusion_substeps"] == 1
    assert error < 1e-5, error       # 6.3e-6 measured: the remeshing of the first steps
    assert circulation == pytest.approx(1.0, rel=1e-12)


def test_the_run_folder_records_the_integrator(tmp_path):
    for name in ("pse", "heat-kernel"):
        out = tmp_path / name
        assert main(["run", "lamb-oseen", "--set", "discretization.h=0.1", "--set",
                     "time.end=0.05", "--set", f"discretization.diffusion={name}",
                     "--out", str(out), "--quiet"]) == 0
        assert json.loads((out / "summary.json").read_text())["diffusion"] == name


def test_only_a_uniform_level_takes_the_heat_kernel():
    with pytest.raises(SceneError, match=r"discretization.diffusion is read only with "
                                         r"flow.viscosity > 0"):
        tm.load_scene("lamb-oseen", {"flow.viscosity": 0.0,
                                     "discretization.diffusion": "heat-kernel"})
    with pytest.raises(SceneError, match=r"discretization.diffusion is read only with "
                                         r"multiresolution.mode 'uniform'"):
        tm.load_scene("lamb-oseen-mapped", {"discretization.diffusion": "heat-kernel"})
