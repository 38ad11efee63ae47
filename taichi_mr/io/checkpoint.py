"""Checkpoints: the full state of a simulation in one HDF5 file, written atomically.

A checkpoint holds a header (the format mark and version, the resolved scene as
TOML text, its name, the package versions) and the fields of the simulation, which
each simulation class writes and reads itself through two optional methods:

``sim._save_fields(group)``
    write every piece of state that persists between steps into ``group`` (the
    root group of the file: attributes and datasets beside the header's);
``sim._load_fields(group)``
    called on a simulation freshly built from the stored scene: check that the
    stored fields fit it and replace its state by them. Raise
    :class:`~taichi_mr.errors.SceneError` with a clause that completes
    "checkpoint '<path>' ..." (e.g. "its lattice differs from the one its scene
    builds."); a missing or malformed item (KeyError, ValueError, TypeError) is
    reported as an unreadable checkpoint.

A class without them gets the uniform level's fields (:func:`save_level_fields`,
:func:`load_level_fields`): the clock (time, step, last dt), the cost counters, the
margin of the velocity box (it grows with the flow speed and never shrinks), the
released-circulation ledger, the initial moments, and the lattice: the indices of
its active blocks and the vorticity on the bounding box of those blocks. Nothing
else persists between steps (displacements and stage values are recomputed at the
start of every step), so restoring these is restoring the run.

The file is built in memory, written under a temporary name in the same folder,
flushed to disk, and then renamed over the previous checkpoint (``os.replace`` is atomic), so an
interrupted or failed write leaves the previous checkpoint intact (see
:mod:`taichi_mr.io.files`).
"""

import io
import json
import tomllib
from functools import partial
from pathlib import Path

import h5py
import numpy as np
import taichi as ti
import tomli_w

from ..errors import SceneError
from ..lattice import support
from ..scenes.schema import Scene
from ..simulation import Simulation
from ..versions import versions
from .files import fsync_path, replacing, write_failure

FORMAT = "taichi_mr-checkpoint"
FORMAT_VERSION = 1
COUNTERS = ("time", "last_dt", "wall_time")
INTEGER_COUNTERS = ("step_count", "particle_steps", "peak_particles", "margin")


@ti.kernel
def _write_blocks(omega: ti.template(), blocks: ti.types.ndarray(), values: ti.types.ndarray(),
                  i0: ti.i32, j0: ti.i32, block: ti.i32):
    for k, a, b in ti.ndrange(blocks.shape[0], block, block):
        i = blocks[k, 0] * block + a
        j = blocks[k, 1] * block + b
        omega[i, j] = values[i - i0, j - j0]


def active_blocks(level) -> np.ndarray:
    """(n, 2) indices of the level's active blocks, in lexicographic order."""
    found = support.active_block_map(level)
    if found is None:
        return np.zeros((0, 2), dtype=np.int32)
    b0, c0, flags = found
    return (np.argwhere(flags) + (b0, c0)).astype(np.int32)


def save_checkpoint(sim, path) -> Path:
    """Write the state of ``sim`` to ``path`` (HDF5), replacing it atomically.

    A write that fails (a full disk, ...) removes the temporary file, keeps the
    previous checkpoint and raises :class:`~taichi_mr.io.files.OutputError` (one line
    naming the file and the reason).
    """
    path = Path(path)
    with replacing(path, "the checkpoint") as partial:
        with open(partial, "wb") as out:
            # HDF5 builds the file in memory and Python writes it: h5py 3.16 / HDF5
            # 2.0 crash (segmentation fault) closing a file whose disk write failed,
            # while a failed Python write is a plain OSError.
            image = io.BytesIO()
            with h5py.File(image, "w") as f:
                _write_state(f, sim)
            out.write(image.getbuffer())
    try:
        fsync_path(path.parent)
    except OSError as err:
        raise write_failure(path, err, "the checkpoint") from None
    return path


def _write_state(f: h5py.File, sim) -> None:
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["scene"] = tomli_w.dumps(sim.scene.data)
    f.attrs["scene_name"] = sim.scene.name
    f.attrs["versions"] = json.dumps(versions())
    save = getattr(sim, "_save_fields", None) or partial(save_level_fields, sim)
    save(f)


def save_level_fields(sim, f: h5py.Group) -> None:
    """The fields of a uniform simulation (see the module docstring) into ``f``."""
    level = sim.level
    for name in COUNTERS + INTEGER_COUNTERS:
        f.attrs[name] = getattr(sim, name)
    if sim.diffusion is not None:
        f.attrs["diffusion_substeps"] = sim.diffusion.last_substeps
    f.create_group("released").attrs.update(sim.released)
    f.create_group("initial").attrs.update(sim._initial)
    write_level(f.create_group("level"), level)


def write_level(g: h5py.Group, level) -> None:
    """A level's geometry, active blocks and vorticity (on their bounding box) into g."""
    g.attrs.update({"h": level.h, "origin": level.origin, "shape": level.shape,
                    "block": level.block})
    blocks = active_blocks(level)
    g.create_dataset("blocks", data=blocks)
    bounds = support.active_node_bounds(level) or (0, 0, 0, 0)
    g.attrs["box"] = bounds
    values = support.read_dense(level, bounds[0], bounds[1], bounds[2] - bounds[0],
                                bounds[3] - bounds[1])
    g.create_dataset("vorticity", data=values)


def read_level(g: h5py.Group, level) -> None:
    """Replace a level's vorticity by the one :func:`write_level` stored in g
    (SceneError when the stored lattice does not fit the level)."""
    state = {
        "geometry": (float(g.attrs["h"]), tuple(float(x) for x in g.attrs["origin"]),
                     tuple(int(n) for n in g.attrs["shape"]), int(g.attrs["block"])),
        "box": tuple(int(b) for b in g.attrs["box"]),
        "blocks": np.ascontiguousarray(g["blocks"][()], dtype=np.int32),
        "vorticity": np.ascontiguousarray(g["vorticity"][()], dtype=np.float64),
    }
    _check_lattice(level, state)
    level.storage.clear()
    if len(state["blocks"]):
        i0, j0 = state["box"][:2]
        _write_blocks(level.omega, state["blocks"], state["vorticity"], i0, j0, level.block)


def load_checkpoint(path) -> Simulation:
    """A :class:`~taichi_mr.simulation.Simulation` in the state saved at ``path``."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"checkpoint {str(path)!r} does not exist.")
    sim = Simulation(_read(path, _read_scene))
    load = getattr(sim, "_load_fields", None) or partial(load_level_fields, sim)
    try:
        _read(path, load)
    except BaseException:
        sim.close()
        raise
    return sim


def _read(path: Path, reader):
    """``reader(file)`` on the open checkpoint, its errors as one sentence naming it."""
    try:
        with h5py.File(path, "r") as f:
            return reader(f)
    except SceneError as err:
        raise SceneError(f"checkpoint {str(path)!r} {err}") from None
    except (OSError, KeyError, ValueError, TypeError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise SceneError(f"{str(path)!r} is not a readable taichi_mr checkpoint "
                         f"({reason}).") from None


def _read_scene(f: h5py.File) -> Scene:
    if f.attrs.get("format") != FORMAT:
        raise SceneError("is not a taichi_mr checkpoint (no format mark).")
    if f.attrs["format_version"] != FORMAT_VERSION:
        raise SceneError(f"has format version {f.attrs['format_version']}; this taichi_mr "
                         f"reads version {FORMAT_VERSION}.")
    return Scene.from_dict(tomllib.loads(f.attrs["scene"]), name=f.attrs["scene_name"])


def load_level_fields(sim, f: h5py.Group) -> None:
    """Restore the fields written by :func:`save_level_fields` into ``sim``."""
    counters = ({name: float(f.attrs[name]) for name in COUNTERS}
                | {name: int(f.attrs[name]) for name in INTEGER_COUNTERS})
    released = {k: float(v) for k, v in f["released"].attrs.items()}
    initial = {k: v.item() for k, v in f["initial"].attrs.items()}
    read_level(f["level"], sim.level)
    for name, value in counters.items():
        setattr(sim, name, value)
    if sim.diffusion is not None:
        sim.diffusion.last_substeps = int(f.attrs.get("diffusion_substeps", 0))
    sim.released = released
    sim._initial = initial


def _check_lattice(level, state: dict) -> None:
    """Raise SceneError unless the stored lattice fits the one the scene builds."""
    geometry = (level.h, level.origin, tuple(level.shape), level.block)
    if state["geometry"] != geometry:
        raise SceneError("its lattice (h, origin, shape, block) differs from the one its "
                         "scene builds.")
    blocks, (i0, j0, i1, j1) = state["blocks"], state["box"]
    values = state["vorticity"]
    if blocks.ndim != 2 or blocks.shape[1] != 2 or values.shape != (i1 - i0, j1 - j0):
        raise SceneError("its block list and vorticity box have inconsistent shapes.")
    if len(blocks):
        low = blocks.min(axis=0) * level.block
        high = (blocks.max(axis=0) + 1) * level.block
        if (low < 0).any() or (high > np.asarray(level.shape)).any() \
                or (tuple(low), tuple(high)) != ((i0, j0), (i1, j1)):
            raise SceneError("its active blocks do not match its vorticity box.")
