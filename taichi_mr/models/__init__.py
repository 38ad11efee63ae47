"""One model per mode: the numerics of a step behind :class:`~.protocol.Model`.

``MODELS`` maps (``flow.equation``, ``multiresolution.mode``) to the model class that
runs it; :func:`build_model` builds the scene's. A new mode is a file here named after
the mode, with its class, and one entry below.
"""

from __future__ import annotations

from ..errors import SceneError
from .agm import AdaptiveModel
from .amr import AmrModel
from .burgers import BurgersModel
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


def model_class(scene):
    """The model class of the scene's equation and mode (SceneError if none)."""
    key = (scene.get("flow.equation"), scene.get("multiresolution.mode"))
    if key not in MODELS:
        modes = sorted(mode for equation, mode in MODELS if equation == key[0])
        raise SceneError(
            f"multiresolution.mode {key[1]!r} is not available for flow.equation "
            f"{key[0]!r} in this version of taichi_mr; use one of {modes}.")
    return MODELS[key]


def build_model(scene, clock):
    """The model that runs ``scene``, reading ``clock``."""
    return model_class(scene)(scene, clock)
