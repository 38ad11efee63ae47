"""Exports for ParaView through meshio: lattice fields as XDMF, particles as VTU.

Fields: the vorticity and the velocity on the nodes of a box of the lattice, as a
mesh of quadrilaterals (points in the plane z = 0, velocity with a zero third
component so that ParaView treats it as a vector), written as an XDMF temporal
series (``<stem>.xdmf`` and its ``<stem>.h5``). A series has one mesh: the box of the
active blocks at its first export, widened to a square (a rotating vortex stays
inside it) and padded by ``pad`` of its side and a block on every side (the whole
box for a periodic domain). When the support outgrows it, the series ends and the
next one starts in a new file ``<stem>-2.xdmf``, ``<stem>-3.xdmf``, ...

1D (Burgers) runs: one VTU polyline of the nodes per export (``fields_<step>.vtu``,
listed in ``fields.pvd``), since their nodes move with the map.

Bodies: their wall distributions at every field export, ``surface_<step>.csv``.

Particles: one VTU point cloud per snapshot (``particles_<step>.vtu``, with the
circulation and vorticity of every particle), listed with their times in
``particles.pvd`` so that ParaView plays them against simulated time.
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.etree import ElementTree as ET

import h5py
import meshio
import numpy as np

from ..bodies.surface import wall_distributions
from ..parallel.world import world
from .files import atomic_write_text, ensure_free_space, replacing


class _SeriesWriter(meshio.xdmf.TimeSeriesWriter):
    """meshio's XDMF series writer, with three changes.

    Its HDF5 file is placed beside the XDMF file (meshio 5.3 puts it in the working
    directory), its datasets are compressed (gzip; mostly zeros outside the support),
    and the XML is rewritten after every time step, so that a run that is interrupted
    leaves a readable series of the steps written so far.
    """

    def __enter__(self):
        self.h5_filename = str(self.filename.with_suffix(".h5"))
        self.h5_file = h5py.File(self.h5_filename, "w")
        return self

    def numpy_to_xml_string(self, data):
        name = f"data{self.data_counter}"
        self.data_counter += 1
        self.h5_file.create_dataset(name, data=data, compression="gzip", shuffle=True)
        return f"{os.path.basename(self.h5_filename)}:/{name}"

    def write_data(self, t, point_data=None, cell_data=None):
        super().write_data(t, point_data, cell_data)
        self.h5_file.flush()
        _write_xml_atomically(self.filename, self.xdmf_file)


def _write_xml_atomically(path: Path, root: ET.Element) -> None:
    with replacing(path) as partial:
        ET.ElementTree(root).write(partial, xml_declaration=True, encoding="utf-8")


def box_mesh(level, box):
    """(points (n, 3), quads (m, 4)) of the nodes of box = (i0, j0, nx, ny), C order."""
    i0, j0, nx, ny = box
    x, y = level.node_positions(np.arange(i0, i0 + nx)[:, None], np.arange(j0, j0 + ny)[None, :])
    x, y = np.broadcast_arrays(x, y)
    points = np.column_stack([x.ravel(), y.ravel(), np.zeros(nx * ny)])
    index = np.arange(nx * ny).reshape(nx, ny)
    quads = np.stack([index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]],
                     axis=-1).reshape(-1, 4)
    return points, quads


def box_fields(sim, box, points, grid: int = 0) -> dict:
    """Vorticity (n,) and velocity (n, 3) of ``sim`` on the box nodes ``points`` of its
    export grid ``grid`` (see ``Simulation.export_grids``), and with bodies their
    characteristic function chi (n,)."""
    velocity = np.zeros((len(points), 3))
    velocity[:, :2] = sim.velocity_at(points[:, :2])
    out = {"vorticity": sim.model.export_grids()[grid].vorticity(box).ravel(),
           "velocity": velocity}
    bodies = getattr(sim.model, "bodies", None)
    if bodies is not None:
        out["characteristic_function"] = bodies.characteristic(points[:, :2])
    return out


def _contains(outer, inner) -> bool:
    return (outer[0] <= inner[0] and outer[1] <= inner[1]
            and inner[0] + inner[2] <= outer[0] + outer[2]
            and inner[1] + inner[3] <= outer[1] + outer[3])


class FieldSeries:
    """Lattice fields of a run as XDMF time series files in ``folder``: those of the
    simulation's export grid ``grid`` (one per level of a hierarchy)."""

    def __init__(self, folder, stem: str = "fields", pad: float = 0.25, grid: int = 0):
        self.folder = Path(folder)
        self.stem = stem
        self.pad = pad
        self.grid = grid
        self._writer = None
        self._box = None
        self._points = None

    def _next_path(self) -> Path:
        n = 1
        path = self.folder / f"{self.stem}.xdmf"
        while path.exists():
            n += 1
            path = self.folder / f"{self.stem}-{n}.xdmf"
        return path

    def _padded(self, level, box):
        """A square about the box, ``pad`` of its longer side wider on every side (from
        an even node, so that nested levels line up)."""
        i0, j0, nx, ny = box
        side = 2 * ((int(max(nx, ny) * (1 + 2 * self.pad)) + 2 * level.block) // 2)
        shape = level.shape
        i0 = max(2 * ((i0 - (side - nx) // 2) // 2), 0)
        j0 = max(2 * ((j0 - (side - ny) // 2) // 2), 0)
        return i0, j0, min(side, shape[0] - i0), min(side, shape[1] - j0)

    def write(self, sim) -> None:
        """Append the current fields of ``sim`` (starting a new file when needed); a
        grid without particles (an empty level) writes nothing."""
        _, level, bounds_of, _ = sim.model.export_grids()[self.grid]
        bounds = bounds_of()
        if bounds is None and not level.periodic:
            if self.grid:
                return
            box = sim.model.support_box()
        else:
            box = sim.model.support_box() if level.periodic else (
                bounds[0], bounds[1], bounds[2] - bounds[0], bounds[3] - bounds[1])
        new_file = self._box is None or not _contains(self._box, box)
        if new_file:
            self.close()
            self._box = box if level.periodic else self._padded(level, box)
            self._points, quads = box_mesh(level, self._box)
        fields = box_fields(sim, self._box, self._points, self.grid)    # on every rank
        if not world().root:
            return
        if new_file:
            path = self._next_path()
            self._ensure_space(path.with_suffix(".h5"), mesh=True)
            self._writer = _SeriesWriter(path).__enter__()
            self._writer.write_points_cells(self._points, [("quad", quads)])
        else:
            self._ensure_space(Path(self._writer.h5_filename), mesh=False)
        self._writer.write_data(sim.time, point_data=fields)

    def _ensure_space(self, path: Path, mesh: bool) -> None:
        """Refuse an export the disk has no room for (before HDF5 writes any of it):
        vorticity, velocity and chi (5 values a node), with the mesh (3 + 4) for a new
        file."""
        nodes = self._box[2] * self._box[3]
        ensure_free_space(path, 8 * nodes * (5 + 7 * mesh), "the field export")

    def close(self) -> None:
        """Finish the current file, if any."""
        if self._writer is not None:
            self._writer.__exit__(None, None, None)
            self._writer = None


class SnapshotSeries:
    """One VTU file per snapshot (``<stem>_<step>.vtu``, written by ``write(sim, path)``),
    listed with their times in ``<stem>.pvd`` so that ParaView plays them against
    simulated time.

    ``until`` (resuming in the same folder) keeps the snapshots of an existing
    ``<stem>.pvd`` up to that time.
    """

    def __init__(self, folder, stem: str, write, until: float | None = None):
        self.folder = Path(folder)
        self.stem = stem
        self._write = write
        self.collection = self.folder / f"{stem}.pvd"
        self.entries: list = []
        if until is not None and self.collection.exists():
            for item in ET.parse(self.collection).getroot().iter("DataSet"):
                if float(item.get("timestep")) <= until:
                    self.entries.append((float(item.get("timestep")), item.get("file")))

    def write(self, sim) -> Path:
        """Write the snapshot of ``sim`` now; returns the VTU path."""
        path = self.folder / f"{self.stem}_{sim.step_count:05d}.vtu"
        self._write(sim, path)
        if not world().root:
            return path
        self.entries.append((sim.time, path.name))
        root = ET.Element("VTKFile", type="Collection", version="0.1")
        collection = ET.SubElement(root, "Collection")
        for time, name in self.entries:
            ET.SubElement(collection, "DataSet", timestep=repr(time), part="0", file=name)
        _write_xml_atomically(self.collection, root)
        return path

    def close(self) -> None:
        """Nothing stays open between snapshots."""


class ParticleSeries(SnapshotSeries):
    """Particle snapshots of a run: ``particles_<step>.vtu`` and ``particles.pvd``."""

    def __init__(self, folder, until: float | None = None):
        super().__init__(folder, "particles", write_particles, until)


def write_line_fields(sim, path) -> None:
    """The nodes of a 1D simulation as a VTU polyline on the x axis, with the point
    fields of ``sim.model.line_fields()``."""
    x, fields = sim.model.line_fields()
    points = np.zeros((len(x), 3))
    points[:, 0] = x
    segments = np.column_stack([np.arange(len(x) - 1), np.arange(1, len(x))])
    mesh = meshio.Mesh(points, [("line", segments)], point_data=fields)
    with replacing(path) as partial:
        mesh.write(partial, file_format="vtu")


class SurfaceSeries:
    """The bodies' wall distributions at every field export: ``surface_<step>.csv``,
    one row per outline point of every body (:mod:`~taichi_mr.bodies.surface`)."""

    COLUMNS = ("angle", "arc_length", "x", "y", "vorticity", "pressure_coefficient",
               "skin_friction_coefficient")

    def __init__(self, folder):
        self.folder = Path(folder)

    def write(self, sim) -> Path:
        """Write the distributions of ``sim`` now; returns the CSV path."""
        distributions = wall_distributions(sim.model)     # on every rank
        path = self.folder / f"surface_{sim.step_count:05d}.csv"
        if not world().root:
            return path
        lines = [",".join(("body", "time") + self.COLUMNS)]
        for body in distributions:
            rows = np.column_stack([body[c] for c in self.COLUMNS])
            lines += [",".join([body["name"], repr(sim.time)] + [repr(float(v)) for v in row])
                      for row in rows]
        atomic_write_text(path, "\n".join(lines) + "\n")
        return path

    def close(self) -> None:
        """Nothing stays open between exports."""


def field_series(folder, sim, until: float | None = None) -> list:
    """The field exports of ``sim`` into ``folder``: an XDMF series per export grid in
    2D (and the bodies' wall distributions where the scene has bodies), VTU polylines
    (``fields.pvd``) in 1D; ``until`` as in :class:`SnapshotSeries`."""
    if sim.dimension == 1:
        return [SnapshotSeries(folder, "fields", write_line_fields, until)]
    series = [FieldSeries(folder, f"fields{grid.suffix}", grid=k)
              for k, grid in enumerate(sim.model.export_grids())]
    if getattr(sim.model, "bodies", None) is not None:
        series.append(SurfaceSeries(folder))
    return series


def write_particles(sim, path) -> None:
    """The particles of ``sim`` (positions, circulation, vorticity) as a VTU point cloud."""
    positions, circulation = sim.model.particles()
    n = len(positions)
    points = np.column_stack([positions, np.zeros(n)])
    # the field at the particle, not circulation / h^2: particles of nested or mapped
    # levels have volumes of their own
    vorticity = sim.vorticity_at(positions) if n else np.zeros(0)
    if not world().root:
        return
    mesh = meshio.Mesh(points, [("vertex", np.arange(n).reshape(-1, 1))],
                       point_data={"circulation": circulation, "vorticity": vorticity})
    with replacing(path) as partial:
        mesh.write(partial, file_format="vtu")
