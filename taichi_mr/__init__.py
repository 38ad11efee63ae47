"""taichi_mr: multiresolution remeshed vortex particle methods on Taichi."""

import os as _os

_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")   # keep stdout for results

__version__ = "0.1.0"

from .errors import CapacityError, NumericalError, SceneError, TaichiMRError  # noqa: E402
from .scenes.schema import Scene  # noqa: E402
from .simulation import Simulation  # noqa: E402
from .nested_simulation import NestedSimulation  # noqa: E402  (mode "amr")
from .mapped_simulation import MappedSimulation  # noqa: E402  (mode "mapped")
from .adaptive_simulation import AdaptiveSimulation  # noqa: E402  (mode "agm")
from .burgers_simulation import BurgersSimulation  # noqa: E402  (flow.equation "burgers")


def load_scene(name_or_path, overrides=None):
    """A scene from a built-in name or a TOML path, with dotted-key overrides."""
    from .scenes.loader import load_scene as _load
    return _load(name_or_path, overrides)


__all__ = ["Scene", "Simulation", "NestedSimulation", "MappedSimulation", "AdaptiveSimulation",
           "BurgersSimulation", "load_scene",
           "SceneError", "NumericalError", "CapacityError", "TaichiMRError", "__version__"]
