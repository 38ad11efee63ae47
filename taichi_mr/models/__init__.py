"""One model per mode: the numerics of a step behind :class:`~.protocol.Model`.

``MODELS`` maps (``flow.equation``, ``multiresolution.mode``) to the model class that
runs it; :func:`build_model` builds the scene's. A new mode is a file here named after
the mode, with its class, and one entry below. A scene whose body is ``fitted =
"polar"`` runs the composite :class:`~.fitted.FittedModel` instead.
"""

from __future__ import annotations

from ..errors import SceneError
from ..parallel.world import world
from .agm import AdaptiveModel
from .amr import AmrModel
from .burgers import BurgersModel
from .distributed import DistributedUniformModel
from .fitted import FittedModel, fitted_body
from .mapped import MappedModel
from .uniform import UniformModel

MODELS = {
    ("vorticity", "uniform"): UniformModel,
    ("vorticity", "amr"): AmrModel,
    ("vorticity", "mapped"): MappedModel,
    ("vorticity", "agm"): AdaptiveModel,
    ("burgers", "uniform"): BurgersModel,
    ("burgers", "agm"): BurgersModel,
}


# The models that run on many MPI ranks (docs/parallel.md).
DISTRIBUTED = {
    ("vorticity", "uniform"): DistributedUniformModel,
}


def model_class(scene):
    """The model class of the scene's equation and mode, on this run's ranks
    (SceneError if none)."""
    key = (scene.get("flow.equation"), scene.get("multiresolution.mode"))
    size = world().size
    if fitted_body(scene) is not None:
        if size > 1:
            raise SceneError(f"a body with fitted = 'polar' does not run on {size} MPI "
                             "ranks yet; run it on one process.")
        return FittedModel
    if size > 1 and key in MODELS:
        if key not in DISTRIBUTED:
            raise SceneError(
                f"multiresolution.mode {key[1]!r} (flow.equation {key[0]!r}) does not run "
                f"on {size} MPI ranks yet; run it on one process, or use one of "
                f"{sorted(mode for _, mode in DISTRIBUTED)} (docs/parallel.md).")
        return DISTRIBUTED[key]
    if key not in MODELS:
        modes = sorted(mode for equation, mode in MODELS if equation == key[0])
        raise SceneError(
            f"multiresolution.mode {key[1]!r} is not available for flow.equation "
            f"{key[0]!r} in this version of taichi_mr; use one of {modes}.")
    return MODELS[key]


def build_model(scene, clock):
    """The model that runs ``scene``, reading ``clock``."""
    return model_class(scene)(scene, clock)
