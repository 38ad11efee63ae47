"""A circular body with a fitted polar level joined to a uniform level: the composite
velocity against the exact image solution, the exchange between the levels, Kelvin's
circulation, the impulsively started cylinder's drag against Koumoutsakos & Leonard
(1995), and the refusals."""

import numpy as np
import pytest

from taichi_mr import Simulation, load_scene
from taichi_mr.bodies.references import KOUMOUTSAKOS_LEONARD_RE550
from taichi_mr.errors import SceneError
from taichi_mr.scenes.loader import LIBRARY
from tests.velocity.test_body_fitted import CORE, GAMMA, VORTEX, _exact_vortex

# A small Cartesian lattice (256 nodes a side, blocks of 8, as other tests build) keeps
# these runs off the suite's large pooled trees (every tree the process builds stays in
# Taichi's host pool).
# Behind the slow marker: with these runs in the same process, the default suite
# segfaults later, in test_checkpoint's first Taichi write (deterministic; not found in
# Taichi's debug bounds checks; docs/body-fitted.md). Run them with -m slow.
pytestmark = pytest.mark.slow

COARSE = {"body.0.polar_radii": 65, "body.0.polar_angles": 256, "time.dt": 0.01,
          "domain.capacity": 256, "discretization.block": 8}


def _scene(overrides=None):
    return load_scene("cylinder-polar-re550", overrides={**COARSE, **(overrides or {})})


def _vortex_scene(tmp_path, h: float, overrides=None, center=VORTEX):
    """The cylinder at rest in fluid at rest with a vortex beside it (by default the
    image test's)."""
    text = (LIBRARY / "cylinder-polar-re550.toml").read_text().replace(
        "free_stream = [1.0, 0.0]", "free_stream = [0.0, 0.0]")
    text += (f"\n[[initial.vortex]]\nkind = \"lamb-oseen\"\ncenter = [{center.real}, "
             f"{center.imag}]\ncirculation = {GAMMA}\ncore = {CORE}\n")
    path = tmp_path / "vortex-beside-cylinder.toml"
    path.write_text(text)
    return load_scene(path, overrides={**COARSE, "discretization.h": h, **(overrides or {})})


def _image_errors(tmp_path, radii: int, angles: int):
    """max |u - u_exact| / max |u_exact| of the composite velocity on the annulus' nodes
    and at lattice points beyond it, for the vortex beside the cylinder."""
    scene = _vortex_scene(tmp_path, 1 / 64, {"body.0.polar_radii": radii,
                                             "body.0.polar_angles": angles})
    with Simulation(scene) as sim:
        on_annulus = sim.model.polar.nodes.reshape(-1, 2)
        x, y = np.meshgrid(np.linspace(-1.8, 2.0, 60), np.linspace(-1.6, 1.9, 60))
        outside = np.stack([x.ravel(), y.ravel()], axis=1)
        outside = outside[np.hypot(*outside.T) > 1.05]
        exact = [_exact_vortex(p) for p in (on_annulus, outside)]
        scale = np.abs(exact[0]).max()
        return [np.abs(u[:, 0] + 1j * u[:, 1] - reference).max() / scale
                for u, reference in ((sim.velocity_at(p), e)
                                     for p, e in zip((on_annulus, outside), exact))]


def test_the_composite_velocity_of_a_vortex_beside_the_cylinder_is_the_image_solution(tmp_path):
    coarse, fine = _image_errors(tmp_path, 65, 256), _image_errors(tmp_path, 129, 512)
    print(f"composite velocity against the image solution: annulus {coarse[0]:.2e} then "
          f"{fine[0]:.2e}, lattice {coarse[1]:.2e} then {fine[1]:.2e}")
    assert coarse[0] / fine[0] > 3.0                 # second order in the polar spacing
    assert max(fine) < 5e-4


def test_the_exchange_moves_vorticity_across_the_hand_off_circle_keeping_circulation(tmp_path):
    across = 0.72 + 0.25j                   # r = 0.76, across the circle r = 0.7
    with Simulation(_vortex_scene(tmp_path, 1 / 64, center=across)) as sim:
        model = sim.model
        ring = np.stack(np.meshgrid(np.linspace(0.55, 0.95, 9), np.linspace(0, 2 * np.pi, 64,
                                                                            endpoint=False)),
                        axis=-1).reshape(-1, 2)
        points = np.stack([ring[:, 0] * np.cos(ring[:, 1]), ring[:, 0] * np.sin(ring[:, 1])],
                          axis=1)
        before, total = model.vorticity_at(points), model.moments()["circulation"]
        held = np.abs(model.polar.omega).max()
        model._exchange()
        after = model.vorticity_at(points)
        polar_share = model.polar.circulation()
        assert held == 0 and polar_share > 0.15 * GAMMA    # its inner part moved in
        assert abs(model.moments()["circulation"] - total) < 1e-14 * GAMMA
        peak = np.abs(before).max()
        assert np.abs(after - before).max() < 2e-2 * peak
        inside = np.hypot(*points.T) < model.polar.circle - 4 * model.h
        assert np.abs(model.__class__.__mro__[1].vorticity_at(model, points[inside])).max() \
            == 0.0


def test_the_impulsively_started_cylinder_drags_as_koumoutsakos_and_leonard_found():
    with Simulation(_scene({"time.end": 0.6})) as sim:
        sim.run(until=0.5)
        d = sim.model.diagnostics(energy=False)
        scale = float((np.abs(sim.model.polar.omega) * sim.model.polar.volumes).sum())
        sim.step(until=0.5 + 1e-13)     # a step of round-off length keeps the estimate
        assert sim.model.diagnostics()["drag_coefficient"] == d["drag_coefficient"]
    reference = KOUMOUTSAKOS_LEONARD_RE550[1.0]
    print(f"Cd(T = 1) = {d['drag_coefficient']:.4f} against {reference}")
    assert abs(d["drag_coefficient"] / reference - 1) < 0.05
    assert abs(d["circulation"]) < 1e-13 * scale          # Kelvin: zero in all


@pytest.mark.parametrize("change, message", [
    ({"velocity": [1.0, 0.0]}, "must be at rest"),
    ({"polar_outer_radius": 0.55}, "must exceed 1.2 times the radius"),
    ({"polar_outer_radius": 0.7}, "within the Cartesian interpolation stencil"),
])
def test_what_the_composite_does_not_carry_is_refused(change, message):
    with pytest.raises(SceneError, match=message):
        scene = load_scene("cylinder-polar-re550",
                           overrides={f"body.0.{k}": v for k, v in change.items()})
        Simulation(scene).close()


def test_polar_keys_without_a_fitted_body_and_nested_levels_are_refused():
    with pytest.raises(SceneError, match="is read with fitted = 'polar'"):
        load_scene("cylinder-polar-re550", overrides={"body.0.fitted": "none"})
    with pytest.raises(SceneError, match="joins a uniform Cartesian level"):
        Simulation(load_scene("cylinder-polar-re550",
                              overrides={"multiresolution.mode": "amr"})).close()


def test_a_resumed_run_is_the_uninterrupted_one(tmp_path):
    small = {"body.0.polar_radii": 33, "body.0.polar_angles": 128, "time.end": 0.2}
    whole = Simulation(_scene(small))
    whole.run(until=0.1)
    whole.run(until=0.2)
    first = Simulation(_scene(small))
    first.run(until=0.1)
    first.save_checkpoint(tmp_path / "checkpoint.h5")
    first.close()
    resumed = Simulation.from_checkpoint(tmp_path / "checkpoint.h5")
    resumed.run(until=0.2)
    try:
        assert resumed.step_count == whole.step_count
        assert np.array_equal(resumed.model.polar.omega, whole.model.polar.omega)
        assert resumed.diagnostics() == whole.diagnostics()
    finally:
        whole.close()
        resumed.close()
