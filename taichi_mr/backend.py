"""Taichi initialisation (arch, precision, threads) and the lifetime of sparse trees.

Taichi may be initialised once per process; :func:`init` is idempotent for the same
settings and refuses conflicting ones. Sparse lattices are allocated with
``ti.FieldsBuilder`` and *pooled*: Taichi 1.7 corrupts its heap when pointer-SNode
trees are destroyed repeatedly (taichi-dev/taichi#5777; reproduced here after about
fifty build/destroy cycles), so a closed lattice returns its tree to a pool and the
next lattice of the same shape reuses it. Reuse has a second benefit: kernels compile
once per distinct field, so a reused tree costs no recompilation.

On the CPU, everything the sparse runtime allocates (pointer blocks, element lists,
allocator bookkeeping) comes from one host pool made of 1 GiB ``mmap`` chunks. Taichi
1.7.4 opens a new chunk with ``tail = data + size + chunk size`` instead of ``data +
chunk size`` (``UnifiedAllocator::allocate``), so a chunk opened by a request of ``size``
bytes claims ``size`` bytes it does not own. The first chunk is opened by a few bytes
at ``ti.init``; the second one, when the first 1 GiB is used up, by a 128 MiB block
chunk of a pointer SNode: from then on blocks are handed out past the end of the
mapping, onto unmapped pages (a segmentation fault, typically in a struct-for) or onto
other memory (silent corruption). A lattice tree takes about 200 MiB of that pool, so
a process holding a handful of pooled trees, or one large support, crossed it.
:func:`init` therefore enlarges the chunk size before ``ti.init`` on the CPU
(:func:`_enlarge_host_pool`), so that the first chunk holds the whole run.
"""

from __future__ import annotations

import ctypes
import os
import struct
import sys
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
    """Number of CPU threads: those Taichi was initialised with, else
    ``TAICHI_MR_THREADS`` where it is set, else the cores this process may use,
    shared with the other MPI ranks on the machine unless the launcher bound each
    rank to its own cores."""
    if _settings is not None:
        return _settings.threads
    if os.environ.get("TAICHI_MR_THREADS", "").isdigit():
        return max(int(os.environ["TAICHI_MR_THREADS"]), 1)
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        cores = os.cpu_count() or 1
    if cores == os.cpu_count():
        cores //= local_ranks()
    return max(cores, 1)


def local_ranks() -> int:
    """The MPI ranks on this machine, as the launcher says (1 without one)."""
    for name in ("OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS", "PMI_LOCAL_SIZE"):
        if os.environ.get(name, "").isdigit():
            return max(int(os.environ[name]), 1)
    return 1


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
        _enlarge_host_pool()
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


def scatter_by_tiles() -> bool:
    """Whether scatters run by tiles without atomics (on the CPU, bit-reproducible);
    GPU scatters use atomic additions."""
    return ensure_initialized().arch == "cpu"


def real_dtype():
    """The Taichi floating-point type of the current precision."""
    return ti.f64 if ensure_initialized().precision == "f64" else ti.f32


def numpy_real():
    """The NumPy floating-point type matching :func:`real_dtype`."""
    import numpy as np
    return np.float64 if ensure_initialized().precision == "f64" else np.float32


# -- the host memory pool of the LLVM runtime (see the module docstring) -----------

_CHUNK_SYMBOL = b"_ZN6taichi4lang16UnifiedAllocator22default_allocator_sizeE"
_ANCHOR_SYMBOL = b"PyInit_taichi_python"
_DEFAULT_CHUNK = 1 << 30
_MAX_CHUNK = 64 << 30
host_pool_chunk_bytes: int | None = None   # what _enlarge_host_pool set, None if untouched


def _elf_symbols(path: str, names) -> dict:
    """{name: (value, size)} of the named symbols in the .symtab of an ELF64 file."""
    import numpy as np
    with open(path, "rb") as f:
        header = f.read(64)
        if header[:4] != b"\x7fELF" or header[4] != 2 or header[5] != 1:
            return {}
        shoff, = struct.unpack_from("<Q", header, 0x28)
        shentsize, shnum = struct.unpack_from("<HH", header, 0x3A)
        f.seek(shoff)
        table = f.read(shentsize * shnum)
        sections = [struct.unpack_from("<IIQQQQIIQQ", table, k * shentsize)
                    for k in range(shnum)]
        symtab = next((sec for sec in sections if sec[1] == 2), None)   # SHT_SYMTAB
        if symtab is None:
            return {}
        strtab = sections[symtab[6]]
        f.seek(strtab[4])
        strings = f.read(strtab[5])
        f.seek(symtab[4])
        dtype = np.dtype([("name", "<u4"), ("info", "u1"), ("other", "u1"),
                          ("shndx", "<u2"), ("value", "<u8"), ("size", "<u8")])
        symbols = np.frombuffer(f.read(symtab[5]), dtype=dtype)
    found = {}
    for name in names:
        at = strings.find(b"\0" + name + b"\0")
        if at < 0:
            continue
        hit = np.nonzero(symbols["name"] == at + 1)[0]
        if len(hit) == 1:
            found[name] = (int(symbols["value"][hit[0]]), int(symbols["size"][hit[0]]))
    return found


def _meminfo() -> dict:
    """/proc/meminfo in bytes."""
    out = {}
    with open("/proc/meminfo") as f:
        for line in f:
            key, _, rest = line.partition(":")
            parts = rest.split()
            if parts:
                out[key] = int(parts[0]) * (1024 if parts[1:] == ["kB"] else 1)
    return out


def _host_pool_chunk_target() -> int:
    """The chunk size to ask for: as large as the address-space accounting allows."""
    import resource
    info = _meminfo()
    with open("/proc/sys/vm/overcommit_memory") as f:
        mode = int(f.read())
    target = min(_MAX_CHUNK, info.get("MemTotal", 0) + info.get("SwapTotal", 0))
    if mode == 2:       # strict accounting: the whole mapping is charged
        free = info.get("CommitLimit", 0) - info.get("Committed_AS", 0)
        target = min(target, free // 2)
    limit = resource.getrlimit(resource.RLIMIT_AS)[0]
    if limit != resource.RLIM_INFINITY:
        target = min(target, limit // 4)
    return target // (1 << 30) * (1 << 30)


def _enlarge_host_pool() -> int | None:
    """Raise Taichi 1.7's host pool chunk size (a global in its core library) so that the
    runtime never opens a second chunk (see the module docstring). Only done where the
    library is exactly what is expected: Linux x86-64, Taichi 1.7, the global found by
    name in the symbol table, holding the stock 1 GiB. Returns the new size, or None."""
    global host_pool_chunk_bytes
    if not (sys.platform.startswith("linux") and ti.__version__[:2] == (1, 7)
            and struct.calcsize("P") == 8):
        return None
    try:
        from taichi._lib import core
        path = core.__file__
        symbols = _elf_symbols(path, (_CHUNK_SYMBOL, _ANCHOR_SYMBOL))
        if set(symbols) != {_CHUNK_SYMBOL, _ANCHOR_SYMBOL} or symbols[_CHUNK_SYMBOL][1] != 8:
            return None
        anchor = ctypes.cast(getattr(ctypes.CDLL(path), _ANCHOR_SYMBOL.decode()),
                             ctypes.c_void_p).value
        base = anchor - symbols[_ANCHOR_SYMBOL][0]
        cell = ctypes.c_size_t.from_address(base + symbols[_CHUNK_SYMBOL][0])
        target = _host_pool_chunk_target()
    except (OSError, ValueError, AttributeError, ImportError):
        return None
    if cell.value != _DEFAULT_CHUNK and cell.value != host_pool_chunk_bytes:
        return None
    if target > _DEFAULT_CHUNK:
        cell.value = target
        host_pool_chunk_bytes = target
    return host_pool_chunk_bytes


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
