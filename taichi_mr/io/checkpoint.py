"""Checkpoints: the state of a run in one HDF5 file, written atomically.

A checkpoint holds a header (the format mark and version, the resolved scene as TOML
text, its name, the package versions) and the run's state: a tree of dicts whose leaves
are numbers, strings and arrays (:meth:`taichi_mr.simulation.Simulation.state`: the
driver's clock and counters and ``model.state()``). Dicts become groups, arrays
datasets, scalars attributes. Loading is the Oceananigans checkpointer's way round: the
caller builds a simulation from the stored scene and restores the stored state into it,
so nothing here knows a mode.

The file is built in memory, written under a temporary name in the same folder,
flushed to disk, and then renamed over the previous checkpoint (``os.replace`` is
atomic), so an interrupted or failed write leaves the previous checkpoint intact (see
:mod:`taichi_mr.io.files`).
"""

import io
import json
import tomllib
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np
import tomli_w

from ..errors import SceneError
from ..scenes.schema import Scene
from ..versions import versions
from .files import fsync_path, replacing, write_failure

FORMAT = "taichi_mr-checkpoint"
FORMAT_VERSION = 2     # 2: the driver's state tree (taichi_mr 0.1, the one driver)


def write_checkpoint(path, scene: Scene, state: dict) -> Path:
    """Write ``scene`` and the state tree ``state`` to ``path`` (HDF5), replacing it
    atomically.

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
                f.attrs["format"] = FORMAT
                f.attrs["format_version"] = FORMAT_VERSION
                f.attrs["scene"] = tomli_w.dumps(scene.data)
                f.attrs["scene_name"] = scene.name
                f.attrs["versions"] = json.dumps(versions())
                _write_tree(f.create_group("state"), state)
            out.write(image.getbuffer())
    try:
        fsync_path(path.parent)
    except OSError as err:
        raise write_failure(path, err, "the checkpoint") from None
    return path


def _write_tree(group: h5py.Group, tree: dict) -> None:
    for key, value in tree.items():
        if isinstance(value, dict):
            _write_tree(group.create_group(key), value)
        elif isinstance(value, np.ndarray):
            group.create_dataset(key, data=value)
        else:
            group.attrs[key] = value


def _read_tree(group: h5py.Group) -> dict:
    tree = {key: value.item() if isinstance(value, np.generic) else value
            for key, value in group.attrs.items()}
    for key, item in group.items():
        tree[key] = _read_tree(item) if isinstance(item, h5py.Group) else item[()]
    return tree


def read_checkpoint(path) -> tuple[Scene, dict]:
    """(scene, state tree) of the checkpoint at ``path`` (SceneError, one sentence
    naming the file, when it is missing, foreign, of another format version or
    unreadable)."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"checkpoint {str(path)!r} does not exist.")
    with checkpoint_errors(path), h5py.File(path, "r") as f:
        return _read_scene(f), _read_tree(f["state"])


@contextmanager
def checkpoint_errors(path):
    """Report the errors of reading or restoring the checkpoint at ``path`` as one
    sentence naming it: a SceneError's clause completes "checkpoint '<path>' ...", a
    missing or malformed item (KeyError, ValueError, TypeError) or an HDF5 error makes
    it an unreadable checkpoint."""
    try:
        yield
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
    return Scene.from_dict(tomllib.loads(f.attrs["scene"]), name=f.attrs["scene_name"],
                           lenient=True)
