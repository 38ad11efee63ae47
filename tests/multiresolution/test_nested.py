"""Nested levels (AMR): transfers conserve, levels nest, the composite velocity is right."""

import copy

import numpy as np
import pytest
from scipy import ndimage

import taichi_mr as tm
from taichi_mr.diagnostics import level_moments
from taichi_mr.kernels.remeshing import get_remesh_kernel
from taichi_mr.lattice import support
from taichi_mr.multiresolution.hierarchy import (DENSE_BYTES_PER_BLOCK, dense_block_bytes,
                                             dilated, upsample)

TWO_VORTICES = {
    "description": "a sharp vortex beside a broad one: refinement is local",
    "time": {"end": 0.1},
    "discretization": {"h": 0.04},
    "domain": {"capacity": 256},
    "multiresolution": {"mode": "amr", "levels": 3, "refine_tolerance": 1e-3,
                        "coarsen_tolerance": 2.5e-4, "adapt_every": 2},
    "initial": {"vortex": [
        {"kind": "lamb-oseen", "center": [0.6, 0.1], "circulation": 1.0, "core": 0.08},
        {"kind": "lamb-oseen", "center": [-0.5, 0.0], "circulation": 2.0, "core": 0.5},
    ]},
}


def scene(**overrides):
    """The two-vortex scene with dotted-key overrides (a switch of mode leaves the AMR
    keys out)."""
    return tm.Scene.from_dict(TWO_VORTICES, overrides=overrides)


@pytest.fixture(scope="module")
def nested():
    sim = tm.Simulation(scene())
    yield sim
    sim.close()


MOMENTS = ("circulation", "linear_impulse_x", "linear_impulse_y", "angular_impulse")


def summed_moments(sim):
    """Moments summed level by level (each level's own particles)."""
    total = dict.fromkeys(MOMENTS, 0.0)
    for level in sim.model.hierarchy.levels:
        m = level_moments(level)
        for key in total:
            total[key] += m[key]
    return total


def booked(sim, moments):
    """``moments`` plus what the released blocks took (the ledger), as an array."""
    r = sim.model.released
    return np.array([moments["circulation"] + r["circulation"],
                     moments["linear_impulse_x"] + r["moment_y"],
                     moments["linear_impulse_y"] - r["moment_x"],
                     moments["angular_impulse"] + r["second_moment"]])


def test_flag_dilation_on_the_bounding_box_is_the_whole_map_s():
    """The cropped dilation of the refinement maps is scipy's on the whole map, also
    for flags on the map's edges and for an empty map."""
    rng = np.random.default_rng(3)
    for radius in (1, 2, 4):
        for flags in (rng.random((40, 56)) > 0.995, np.zeros((9, 9), dtype=bool),
                      np.eye(12, dtype=bool)[::-1]):
            whole = ndimage.binary_dilation(flags, np.ones((2 * radius + 1,) * 2, bool))
            assert np.array_equal(dilated(flags, radius), whole)


def test_every_level_holds_particles_and_levels_nest(nested):
    counts = nested.model.level_particles()
    assert all(n > 0 for n in counts), counts
    h = nested.model.hierarchy
    for l in range(1, len(h)):
        fine = h.refined[l] if l < len(h) - 1 else None
        if fine is not None and fine.any():
            parent = fine.reshape(fine.shape[0] // 2, 2, fine.shape[1] // 2, 2).any(axis=(1, 3))
            assert not (parent & ~h.refined[l - 1]).any(), "a refined block outside its parent"


@pytest.mark.parametrize("flags", ["none", "all", "shifted"])
def test_transfers_conserve_circulation_and_impulses(flags):
    with tm.Simulation(scene()) as sim:
        h = sim.model.hierarchy
        before = summed_moments(sim)
        new = []
        for l, f in enumerate(h.refined):
            if flags == "none":
                new.append(np.zeros_like(f))
            elif flags == "all":
                g = np.zeros_like(f)
                g[f.shape[0] // 4: 3 * f.shape[0] // 4, f.shape[1] // 4: 3 * f.shape[1] // 4] = True
                new.append(g)
            else:
                new.append(np.roll(f, 3, axis=0))
        h.set_refined(new)
        h.synchronize()
        after = summed_moments(sim)
    scale = abs(before["circulation"])
    for key in before:
        assert abs(after[key] - before[key]) <= 1e-13 * scale * 4, (key, before, after)


def test_run_with_adaptation_conserves_circulation_and_linear_impulse():
    """Circulation and linear impulse, with the ledger, are kept to round-off: the
    transfers conserve them and the velocity is pairwise antisymmetric."""
    with tm.Simulation(scene(**{"time.end": 0.15})) as sim:
        d0 = sim.diagnostics()
        start = booked(sim, d0)
        sim.run()
        assert sim.model.adaptations >= 2
        change = np.abs(booked(sim, sim.diagnostics()) - start)
    gamma0 = d0["circulation"]
    radius = np.sqrt(d0["angular_impulse"] / gamma0)
    assert change[0] <= 1e-12 * abs(gamma0), change
    assert change[1:3].max() <= 1e-12 * abs(gamma0) * radius, change


def test_the_solve_from_level_0_keeps_the_linear_impulse(monkeypatch):
    """The same with every solve from level 0 (the scene's plans start at level 1):
    each level's particles reach both coarser holes by restriction (ratios 2 and 4) and
    read their far fields by prolongation, and the velocity stays pairwise
    antisymmetric."""
    from taichi_mr.multiresolution.nested_velocity import NestedVelocity
    planned = NestedVelocity.geometry
    monkeypatch.setattr(NestedVelocity, "geometry", lambda self, root=0, extra=None: planned(self, root, extra))
    with tm.Simulation(scene(**{"time.end": 0.04})) as sim:
        d0 = sim.diagnostics()
        start = booked(sim, d0)
        sim.run()
        assert sim.model.velocity.geometry().root == 0 and min(sim.model.level_particles()) > 0
        change = np.abs(booked(sim, sim.diagnostics()) - start)
    gamma0 = d0["circulation"]
    radius = np.sqrt(d0["angular_impulse"] / gamma0)
    assert change[0] <= 1e-12 * abs(gamma0), change
    assert change[1:3].max() <= 1e-12 * abs(gamma0) * radius, change


def test_a_level_appears_with_circulation_and_impulses_kept(monkeypatch):
    """The elliptical vortex on two levels from h = 0.04: the fine level appears at step
    12, where the edge steepens. Every transfer (the split, the adaptation that creates
    the level, the release of quiet blocks with its ledger) keeps circulation, linear
    and angular impulse to round-off, the diagnostics' composite holds the levels'
    moments, and over the run circulation and linear impulse with the ledger are kept
    to round-off. (The angular impulse changes by the time integration's error, about
    2e-6 a step, on one level as on two.)"""
    overrides = {"discretization.h": 0.04, "multiresolution.levels": 2,
                 "discretization.block": 8, "multiresolution.refine_tolerance": 5e-3,
                 "time.lagrangian_cfl": 0.25, "domain.capacity": 256, "time.end": 1.0}
    with tm.Simulation(tm.load_scene("elliptical-vortex-amr", overrides)) as sim:
        changes = []

        def watched(transfer):
            def run(*args, **kwargs):
                before = booked(sim, summed_moments(sim))
                out = transfer(*args, **kwargs)
                changes.append(booked(sim, summed_moments(sim)) - before)
                return out
            return run

        for owner, name in ((sim.model.hierarchy, "synchronize"), (sim.model.hierarchy, "adapt"),
                            (sim.model, "_release")):
            monkeypatch.setattr(owner, name, watched(getattr(owner, name)))
        d0 = sim.diagnostics()
        start = booked(sim, d0)
        assert sim.model.level_particles()[1] == 0
        while sim.model.level_particles()[1] == 0 and sim.step_count < 40:
            sim.step()
        appeared = sim.step_count
        for _ in range(8):
            sim.step()
        d = sim.diagnostics()
        levels = summed_moments(sim)
        drift = np.abs(booked(sim, d) - start)
        counts = sim.model.level_particles()
    gamma0 = d0["circulation"]
    radius = np.sqrt(d0["angular_impulse"] / gamma0)
    scale = abs(gamma0) * np.array([1, radius, radius, radius**2])
    assert 1 < appeared < 40 and min(counts) > 0, (appeared, counts)   # the levels overlap
    worst = (np.abs(changes) / scale).max(axis=0)
    assert worst.max() <= 1e-12, worst
    sampled = np.array([d[k] - levels[k] for k in MOMENTS]) / scale
    assert np.abs(sampled).max() <= 1e-12, sampled
    assert (drift / scale)[:3].max() <= 1e-12, drift / scale


def test_composite_velocity_matches_a_uniform_solve_at_the_finest_spacing(nested):
    """The velocity every particle moves with (its first stage, on its node) against
    one free-space solve, at the finest spacing, of the same composite vorticity: each
    level sees the finer levels at its own spacing and the coarser ones through theirs
    (measured 7.3e-5, 5.2e-5 and 8.9e-6 of max |u| on levels 0, 1, 2; without the
    prolonged far field 0.19 and 0.29 on levels 1 and 2), and at ``velocity_at``'s
    points (the finest box holding them)."""
    nested.model.nodal_velocity()
    got, where, levels = [], [], []
    for level, i, j, _ in nested.model.particle_nodes():
        got.append(level.storage.stage_velocity[0].to_numpy()[i, j])
        where.append(np.stack(level.node_positions(i, j), axis=1))
        levels.append(level.index)
    assert levels == [0, 1, 2]
    reference = scene(**{"multiresolution.mode": "uniform", "domain.capacity": 1024})
    want = uniform_velocity(nested, reference, np.concatenate(where))
    scale = np.abs(want).max()
    first, errors = 0, []
    for v in got:
        errors.append(np.abs(v - want[first:first + len(v)]).max() / scale)
        first += len(v)
    assert max(errors) < 2e-4 and errors[2] < 3e-5, errors
    points = np.concatenate(where)[np.random.default_rng(1).choice(first, 3000, replace=False)]
    error = np.abs(nested.velocity_at(points) - uniform_velocity(nested, reference, points))
    assert error.max() / scale < 5e-5, error.max() / scale


def uniform_velocity(sim, reference_scene, points) -> np.ndarray:
    """The velocity at ``points`` of one free-space solve at the finest spacing of
    ``sim``'s composite vorticity (on ``reference_scene``'s uniform level)."""
    x, y, w = sim.model.composite()
    hf = sim.model.hierarchy.levels[-1].h
    with tm.Simulation(reference_scene.with_overrides({"discretization.h": hf})) as reference:
        reference.model.level.storage.clear()
        i0 = int(round((x[0, 0] - reference.model.level.origin[0]) / hf))
        j0 = int(round((y[0, 0] - reference.model.level.origin[1]) / hf))
        support.write_dense(reference.model.level, w, i0, j0)
        return reference.velocity_at(points)


def test_zero_step_changes_only_sub_tolerance_detail():
    """A step of dt = 0 remeshes every particle onto itself; the synchronisation then
    hands the fine detail just outside a level's kept blocks to its parent, which
    changes the composite only by that detail (far below the refine tolerance)."""
    with tm.Simulation(scene(**{"multiresolution.adapt_every": 1000})) as sim:
        _, _, before = sim.model.composite()
        sim.step(dt=0.0)
        _, _, after = sim.model.composite()
        d = sim.diagnostics()
    change = np.abs(after - before).max() / np.abs(before).max()
    assert change <= 1e-6, change
    assert d["time"] == 0.0


def test_detail_vanishes_on_cubics():
    kernel = get_remesh_kernel("mp4")
    i = np.arange(12, dtype=float)
    cubic = 0.3 * i**3 - i**2 + 2 * i - 5
    fine = upsample(cubic[:, None], kernel, 0)[:, 0]
    exact = 0.3 * (i2 := np.arange(24) / 2) ** 3 - i2**2 + 2 * i2 - 5
    interior = slice(4, 18)     # away from the zero padding at the ends
    assert np.allclose(fine[interior], exact[interior], rtol=0, atol=1e-12)


@pytest.mark.parametrize("overrides, message", [
    ({"multiresolution.coarsen_tolerance": 2e-3}, "coarsen_tolerance"),
    ({"multiresolution.levels": 6, "domain.capacity": 4096}, "levels"),
    ({"domain.kind": "periodic"}, "unbounded"),
    ({"discretization.remesh_scheme": "split", "velocity.solver": "schwarz"},
     "remesh_scheme 'split' on nested levels needs velocity.solver"),
])
def test_bad_hierarchies_are_refused_before_any_work(overrides, message):
    with pytest.raises(tm.SceneError, match=message):
        tm.Simulation(scene(**overrides))


def test_the_builtin_amr_scene_runs_a_step_through_the_cli(tmp_path):
    from taichi_mr.cli import main
    out = tmp_path / "run"
    assert main(["run", "elliptical-vortex-amr", "--set", "discretization.h=0.08",
                 "--set", "multiresolution.levels=2",
                 "--set", "domain.capacity=256", "--set", "time.end=0.02", "--out", str(out),
                 "--quiet"]) == 0
    assert main(["resume", str(out / "checkpoint.h5"), "--until", "0.04", "--quiet"]) == 0
    grids = sorted(p.name for p in out.glob("fields_level_*.xdmf"))
    assert grids and grids[0].startswith("fields_level_"), grids   # one grid per level
    assert (out / "vorticity.png").stat().st_size > 0
    rows = (out / "diagnostics.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert "particles_level_0" in header and "aspect_ratio" in header
    first, last = (dict(zip(header, row.split(","))) for row in (rows[1], rows[-1]))
    assert float(last["time"]) == pytest.approx(0.04)
    gamma = float(first["circulation"])
    assert abs(float(last["circulation"]) - gamma) <= 1e-12 * abs(gamma)


def test_a_resumed_run_continues_bit_for_bit(tmp_path):
    """On the CPU every deposit of the hierarchy sums in a fixed order (tile colours, no
    atomics), so a run resumed from its checkpoint takes the same steps to the bit."""
    with tm.Simulation(scene(**{"time.end": 0.01})) as sim:
        sim.run()
        path = sim.save_checkpoint(tmp_path / "checkpoint.h5")
        with tm.Simulation.from_checkpoint(path) as resumed:
            for _ in range(3):
                resumed.step()
                sim.step()
            assert np.array_equal(resumed.model.composite()[2], sim.model.composite()[2])


@pytest.mark.parametrize("diffusion", ["heat-kernel", "pse"])
def test_viscous_lamb_oseen_on_three_levels_matches_the_exact_solution(diffusion):
    """An offset viscous Lamb-Oseen vortex: the AMR error against the exact solution is
    no worse than 1.5x the uniform run's at the finest spacing with the same diffusion
    (each level diffuses its own smooth share with its own operator; measured 4.6e-3
    against 5.1e-3 with the heat kernel, 4.9e-3 against 6.4e-3 with PSE)."""
    from taichi_mr.scenes.initial import total_vorticity
    data = {"description": "offset viscous Lamb-Oseen", "time": {"end": 0.2},
            "flow": {"viscosity": 1e-3},
            "discretization": {"h": 0.04, "diffusion": diffusion},
            "domain": {"capacity": 256},
            "initial": {"vortex": [{"kind": "lamb-oseen", "center": [0.31, -0.23],
                                    "circulation": 1.0, "core": 0.15}]}}
    amr_data = copy.deepcopy(data)
    amr_data["multiresolution"] = {"mode": "amr", "levels": 3, "refine_tolerance": 3e-3,
                                   "coarsen_tolerance": 7.5e-4, "buffer": 2}
    fine_data = copy.deepcopy(data)
    fine_data["discretization"]["h"] = 0.01
    fine_data["domain"]["capacity"] = 1024
    points = np.random.default_rng(0).uniform(-0.6, 0.6, (20000, 2)) + [0.31, -0.23]
    errors = {}
    for name, d in (("amr", amr_data), ("uniform", fine_data)):
        with tm.Simulation(tm.Scene.from_dict(d)) as sim:
            sim.run()
            exact = total_vorticity(sim.model.vortices, points[:, 0], points[:, 1], sim.time, 1e-3)
            errors[name] = np.abs(sim.vorticity_at(points) - exact).max() / exact.max()
            if name == "amr":
                counts = sim.model.level_particles()
                diag = sim.diagnostics()
                gamma = sim.model.initial["circulation"]
                assert abs(diag["circulation"] + sim.model.released["circulation"] - gamma) \
                    <= 1e-12 * gamma
    assert counts[-1] > 0 and sum(counts) < 0.9 * 1024 ** 2, counts
    assert errors["amr"] <= 1.5 * errors["uniform"], errors


def test_a_finer_root_solves_the_velocity_as_well_on_fewer_nodes():
    """The elliptical vortex on two levels once the fine level holds most particles
    (t = 0.75): one box at the fine spacing holding every particle has fewer nodes than
    the fine box, the coarse box and the hole together, so the solve starts there
    (the coarse particles' deposit prolonged onto it, their velocity restricted from
    it); the particles' velocity matches a uniform solve of the composite vorticity at
    the fine spacing as well as the solve from level 0 does."""
    overrides = {"discretization.h": 0.04, "multiresolution.levels": 2,
                 "discretization.block": 8, "multiresolution.refine_tolerance": 5e-3,
                 "time.lagrangian_cfl": 0.25, "domain.capacity": 256, "time.end": 0.75}
    with tm.Simulation(tm.load_scene("elliptical-vortex-amr", overrides)) as sim:
        sim.run()
        chosen, full = sim.model.velocity.geometry(), sim.model.velocity.geometry(root=0)
        assert chosen.root == 1 and min(sim.model.level_particles()) > 0
        assert chosen.holes[1] is None
        nodes = {name: sum(b[2] * b[3] for b in g.boxes[g.root:] + g.holes if b is not None)
                 for name, g in (("chosen", chosen), ("full", full))}
        assert nodes["chosen"] < nodes["full"], nodes
        got = {}
        for name, geometry in (("chosen", chosen), ("full", full)):
            sim.model.nodal_velocity(geometry)
            got[name] = np.concatenate([
                level.storage.stage_velocity[0].to_numpy()[i, j]
                for level, i, j, _ in sim.model.particle_nodes()])
        positions, _ = sim.model.particles()
        want = uniform_velocity(sim, tm.load_scene("elliptical-vortex",
                                                   {"domain.capacity": 512}), positions)
    errors = {name: np.abs(v - want).max() / np.abs(want).max() for name, v in got.items()}
    assert errors["chosen"] <= errors["full"] < 1e-4, errors



@pytest.mark.parametrize("measured", [True, False])
def test_the_outflow_windows_cut_is_not_refined(monkeypatch, measured):
    """The window's edge at x = -0.6 cuts the broad vortex near its centre (at the edge
    of the block holding x = -0.6, x = -0.64): a jump whose detail is far above the
    refine tolerance. Only the sharp vortex, well inside at x = 2.5, is refined (from
    x = 0.64, with its buffer); measured everywhere (``measure_inside`` made a
    no-op), the cut is too."""
    if not measured:
        monkeypatch.setattr(tm.multiresolution.hierarchy.Hierarchy, "measure_inside",
                            lambda self, window: None)
    vortices = copy.deepcopy(TWO_VORTICES["initial"]["vortex"])
    vortices[0]["center"] = [2.5, 0.0]
    with tm.Simulation(scene(**{"domain.window_x": [-0.6, 4.0],
                                "initial.vortex": vortices})) as sim:
        sim.step()
        sim.step()          # and the first adaptation
        level = sim.model.levels[0]
        rows = np.nonzero(sim.model.hierarchy.refined[0].any(axis=1))[0]
        x = level.node_positions(rows * level.block, 0)[0]
    assert len(x) and x.max() > 2.5
    assert bool(x.min() > 0.5) == measured, x.min()


def test_the_block_maps_estimate_counts_every_levels_blocks(nested):
    """The refusal of too large a hierarchy reads its levels' block counts (4^l more
    blocks on level l than on level 0, not 16^l)."""
    levels = nested.model.levels
    blocks = sum(level.blocks[0] * level.blocks[1] for level in levels)
    assert dense_block_bytes(levels[0].shape[0], len(levels), levels[0].block) \
        == blocks * DENSE_BYTES_PER_BLOCK
