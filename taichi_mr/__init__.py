"""taichi_mr: multiresolution remeshed vortex particle methods on Taichi."""

import os as _os

_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")   # keep stdout for results

from .versions import __version__  # noqa: E402
from .errors import CapacityError, NumericalError, SceneError, TaichiMRError  # noqa: E402
from .scenes.schema import Scene  # noqa: E402
from .simulation import Simulation  # noqa: E402


def load_scene(name_or_path, overrides=None):
    """A scene from a built-in name or a TOML path, with dotted-key overrides."""
    from .scenes.loader import load_scene as _load
    return _load(name_or_path, overrides)


__all__ = ["Scene", "Simulation", "load_scene",
           "SceneError", "NumericalError", "CapacityError", "TaichiMRError", "__version__"]
