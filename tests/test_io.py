"""Exports: XDMF field series and VTU particle snapshots read back with meshio."""

from xml.etree import ElementTree as ET

import meshio
import numpy as np
import pytest

from taichi_mr import Simulation, load_scene
from taichi_mr.io.export import FieldSeries, ParticleSeries, box_mesh, write_particles
from taichi_mr.lattice import support


@pytest.fixture
def sim():
    with Simulation(load_scene("elliptical-vortex", {"discretization.h": 0.1})) as sim:
        yield sim


def read_series(path):
    with meshio.xdmf.TimeSeriesReader(path) as reader:
        points, cells = reader.read_points_cells()
        steps = [reader.read_data(k) for k in range(reader.num_steps)]
    return points, cells, steps


def test_field_series_reads_back_as_the_fields_in_memory(sim, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)        # meshio alone would put the .h5 here
    out = tmp_path / "run"
    out.mkdir()
    series = FieldSeries(out)
    expected = []
    for until in (0.0, 0.05, 0.1):
        sim.run(until=until)
        series.write(sim)
        expected.append(sim.time)
    series.close()
    assert sorted(p.name for p in out.iterdir()) == ["fields.h5", "fields.xdmf"]
    points, cells, steps = read_series(out / "fields.xdmf")
    assert [t for t, _, _ in steps] == expected
    box = series._box
    mesh_points, quads = box_mesh(sim.model.level, box)
    assert np.array_equal(points, mesh_points)
    assert cells[0].type == "quad" and np.array_equal(cells[0].data, quads)
    _, data, _ = steps[-1]
    assert np.array_equal(data["vorticity"], support.read_dense(sim.model.level, *box).ravel())
    velocity = sim.velocity_at(mesh_points[:, :2])
    assert data["velocity"].shape == (len(points), 3) and not data["velocity"][:, 2].any()
    assert np.allclose(data["velocity"][:, :2], velocity, rtol=0,
                       atol=1e-12 * np.abs(velocity).max())


def test_field_series_box_holds_the_support(sim, tmp_path):
    series = FieldSeries(tmp_path)
    series.write(sim)
    series.close()
    i0, j0, nx, ny = series._box
    b = support.active_node_bounds(sim.model.level)
    assert i0 <= b[0] and j0 <= b[1] and b[2] <= i0 + nx and b[3] <= j0 + ny
    assert nx == ny    # a square, so that a rotating vortex stays inside


def test_a_support_outgrowing_the_box_starts_a_new_file(sim, tmp_path):
    series = FieldSeries(tmp_path, pad=0.0)
    series.write(sim)
    wider = {"discretization.h": 0.1, "initial.vortex.0.semi_axes": [5, 5]}
    with Simulation(load_scene("elliptical-vortex", wider)) as big:
        series.write(big)
        series.write(big)
    series.close()
    assert [len(read_series(tmp_path / name)[2]) for name in ("fields.xdmf", "fields-2.xdmf")] \
        == [1, 2]


def test_particles_read_back_as_the_particles_in_memory(sim, tmp_path):
    sim.run(until=0.05)
    path = tmp_path / "particles.vtu"
    write_particles(sim, path)
    mesh = meshio.read(path)
    positions, circulation = sim.model.particles()
    assert np.array_equal(mesh.points[:, :2], positions) and not mesh.points[:, 2].any()
    assert np.array_equal(mesh.point_data["circulation"], circulation)
    assert np.allclose(mesh.point_data["vorticity"] * sim.model.h**2, circulation, rtol=1e-15)


def test_particle_series_lists_snapshots_with_their_times(sim, tmp_path):
    series = ParticleSeries(tmp_path)
    series.write(sim)
    sim.run(until=0.05)
    series.write(sim)
    entries = [(float(d.get("timestep")), d.get("file"))
               for d in ET.parse(tmp_path / "particles.pvd").getroot().iter("DataSet")]
    assert entries == [(0.0, "particles_00000.vtu"),
                       (sim.time, f"particles_{sim.step_count:05d}.vtu")]
    assert all((tmp_path / name).exists() for _, name in entries)
    kept = ParticleSeries(tmp_path, until=0.0)
    assert kept.entries == entries[:1]
