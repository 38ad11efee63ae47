"""Diffusion by the exact heat kernel (``discretization.diffusion = "heat-kernel"``).

Against closed forms: a Lamb-Oseen vortex, omega = Gamma / (pi s^2) exp(-r^2 / s^2)
with s^2 = core^2 + 4 nu t, whose diffusion is the heat equation's Gaussian; a
Taylor-Green cell, whose every mode decays as exp(-2 nu k^2 t). One diffusion step
(no advection) must match them to round-off whatever nu dt / h^2; a whole stiff run
(the Lamb-Oseen vortex is a steady Euler flow, so only the diffusion moves it) must
stay within the remeshing error of the exact field and keep the circulation.
"""

import json
import math

import numpy as np
import pytest

import taichi_mr as tm
from taichi_mr import SceneError
from taichi_mr.cli import main

STIFF = {"flow.viscosity": 1.0, "discretization.h": 0.02, "initial.vortex.0.core": 0.2,
         "initial.vortex.0.circulation": 1.0, "initial.vortex.0.center": [0.0, 0.0],
         "discretization.diffusion": "heat-kernel", "domain.capacity": 2048}


def lamb_oseen(x, y, t, nu, core=0.2, circulation=1.0):
    s2 = core**2 + 4 * nu * t
    return circulation / (math.pi * s2) * np.exp(-(x**2 + y**2) / s2)


@pytest.mark.parametrize("dt", [1e-4, 0.5])   # nu dt / h^2 = 0.25 and 1250
def test_one_step_of_a_lamb_oseen_vortex_is_the_exact_gaussian(dt):
    with tm.Simulation(tm.load_scene("lamb-oseen", STIFF)) as sim:
        sim.model.diffusion.step(dt)
        x, y, omega = sim.model.lattice_vorticity()
        exact = lamb_oseen(x, y, dt, 1.0)
        assert np.abs(omega - exact).max() < 1e-12 * exact.max()
        h = sim.model.h
        assert omega.sum() * h**2 == pytest.approx(1.0, rel=1e-12)


def test_one_step_of_taylor_green_decays_every_mode_exactly():
    overrides = {"discretization.h": 2 * math.pi / 32, "flow.viscosity": 0.1,
                 "discretization.diffusion": "heat-kernel"}
    with tm.Simulation(tm.load_scene("taylor-green", overrides)) as sim:
        _, _, before = sim.model.lattice_vorticity()
        k = sim.scene.vortices[0]["wavenumber"]
        sim.model.diffusion.step(2.0)
        _, _, after = sim.model.lattice_vorticity()
        decay = math.exp(-2 * 0.1 * k**2 * 2.0)
        assert np.abs(after - decay * before).max() < 1e-13 * np.abs(before).max()


def test_a_stiff_run_stays_on_the_exact_field_and_keeps_the_circulation():
    with tm.Simulation(tm.load_scene("lamb-oseen", {**STIFF, "time.end": 0.25})) as sim:
        sim.run()
        x, y, omega = sim.model.lattice_vorticity()
        exact = lamb_oseen(x, y, sim.time, 1.0)
        error = np.abs(omega - exact).max() / exact.max()
        diagnostics = sim.diagnostics()
        circulation = diagnostics["circulation"] + sim.model.released["circulation"]
    assert diagnostics["diffusion_substeps"] == 1
    assert error < 1e-5, error       # 6.4e-6 measured: the remeshing of the first steps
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
