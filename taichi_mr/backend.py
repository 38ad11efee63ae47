"""Taichi initialisation (arch, precision, threads) and the lifetime of sparse trees.

Taichi may be initialised once per process; :func:`init` is idempotent for the same
settings and refuses conflicting ones. Sparse lattices are allocated with
``ti.FieldsBuilder`` and *pooled*: Taichi 1.7 corrupts its heap when pointer-SNode
trees are destroyed repeatedly (taichi-dev/taichi#5777; reproduced here after about
fifty build/destroy cycles), so a closed lattice returns its tree to a pool and the
next lattice of the same shape reuses it. Reuse has a second benefit: kernels compile
once per distinct field, so a reused tree costs no recompilation.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import taichi as ti

from .errors import SceneError

ARCHS = ("cpu", "gpu")
PRECISIONS = ("f64", "f32")


@dataclass(frozen=True)
class BackendSettings:
    """The settings Taichi was initialised with."""

    arch: str
    precision: str
    threads: int
    debug: bool


_settings: BackendSettings | None = None


def default_threads() -> int:
    """Number of CPU threads: the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        return os.cpu_count() or 1


def init(arch: str = "cpu", precision: str = "f64", threads: int | None = None,
         debug: bool | None = None) -> BackendSettings:
    """Initialise Taichi once; later calls with the same settings are no-ops.

    ``debug=None`` means "no preference": off for the first initialisation, and
    whatever the current one uses afterwards (so a Simulation runs inside a process
    initialised with ``debug=True``).
    """
    global _settings
    if debug is None:
        debug = _settings.debug if _settings is not None else False
    if arch not in ARCHS:
        raise SceneError(f"arch must be one of {', '.join(ARCHS)}, not {arch!r}.")
    if precision not in PRECISIONS:
        raise SceneError(f"precision must be one of {', '.join(PRECISIONS)}, not {precision!r}.")
    threads = default_threads() if threads is None else int(threads)
    wanted = BackendSettings(arch, precision, threads, bool(debug))
    if _settings is not None:
        if (_settings.arch, _settings.precision, _settings.debug) != (arch, precision, bool(debug)):
            raise SceneError(
                f"Taichi is already initialised with arch={_settings.arch}, "
                f"precision={_settings.precision}, debug={_settings.debug}; one process "
                "runs with one setting (start a new process to change it).")
        return _settings
    fp = ti.f64 if precision == "f64" else ti.f32
    kwargs = dict(default_fp=fp, default_ip=ti.i32, debug=bool(debug), log_level=ti.ERROR,
                  unrolling_limit=0)
    if arch == "cpu":
        ti.init(arch=ti.cpu, cpu_max_num_threads=threads, **kwargs)
    else:
        ti.init(arch=ti.cuda, **kwargs)
        if ti.lang.impl.current_cfg().arch != ti.cuda:
            raise SceneError("arch 'gpu' needs a CUDA device, and Taichi found none.")
    _settings = wanted
    return _settings


def ensure_initialized() -> BackendSettings:
    """Return the current settings, initialising with the defaults if needed."""
    return _settings if _settings is not None else init()


def settings() -> BackendSettings | None:
    """The settings of the current initialisation, or None before it."""
    return _settings


def real_dtype():
    """The Taichi floating-point type of the current precision."""
    return ti.f64 if ensure_initialized().precision == "f64" else ti.f32


def numpy_real():
    """The NumPy floating-point type matching :func:`real_dtype`."""
    import numpy as np
    return np.float64 if ensure_initialized().precision == "f64" else np.float32


def live_tree_count() -> int:
    """Number of SNode trees Taichi holds in this process (pooled ones included)."""
    return ti.lang.impl.get_runtime().prog.get_snode_tree_size()


class TreePool:
    """Reusable Taichi trees, keyed by whatever fully describes their layout.

    ``acquire(key, build)`` returns a free tree of that key, or calls ``build()``
    (which must return an object with a ``clear()`` method) to make one;
    ``release(key, tree)`` clears it and makes it available again.
    """

    def __init__(self):
        self._free: dict = {}
        self.built = 0

    def acquire(self, key, build):
        free = self._free.get(key)
        if free:
            return free.pop()
        self.built += 1
        return build()

    def release(self, key, tree) -> None:
        tree.clear()
        self._free.setdefault(key, []).append(tree)


tree_pool = TreePool()
