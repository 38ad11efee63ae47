"""Versions of taichi_mr and of the libraries it runs on, for run records and ``info``."""

import platform
from importlib.metadata import PackageNotFoundError, version

__version__ = "0.1.0"
LIBRARIES = ("taichi", "numpy", "scipy", "meshio", "h5py")


def versions() -> dict:
    """{"taichi_mr": ..., "taichi": ..., ..., "python": ...} as strings."""
    out = {"taichi_mr": __version__}
    for name in LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    out["python"] = platform.python_version()
    return out
