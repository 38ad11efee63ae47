"""The built-in studies: perlman, lamb-oseen, taylor-green, elliptical-vortex, cylinder."""

from __future__ import annotations

import math

from ..kernels.registry import Registry
from ..scenes.loader import LIBRARY, read_toml
from .study import Method, Study

STUDIES = Registry("study")

_PERLMAN = {"time": {"end": 1.0, "dt": 0.05}, "initial": {"vortex": [{"kind": "perlman"}]},
            "discretization": {"h": 0.1}}
STUDIES.register(Study(
    "perlman", "Perlman patch (steady Euler solution) at t = 1 against the exact vorticity.",
    _PERLMAN,
    [Method(f"{k}-{s}", {"discretization.remesh_kernel": k, "time.scheme": s}, order)
     for k, order in (("mp4", 2.0), ("mp6", 4.0)) for s in ("rk2", "rk4")],
    spacings=[0.1, 0.05, 0.025, 0.0125], quick_spacings=[0.1, 0.05, 0.025]))

# the PSE kernels' study: a uniform level diffuses by PSE only when asked
_LAMB = {"time": {"end": 1.0, "dt": 0.1}, "flow": {"viscosity": 0.01},
         "discretization": {"h": 0.1, "diffusion": "pse"},
         "initial": {"vortex": [{"kind": "lamb-oseen", "core": 0.3}]}}
STUDIES.register(Study(
    "lamb-oseen", "Viscous Lamb-Oseen vortex (nu = 0.01) at t = 1 against the exact vorticity.",
    _LAMB,
    [Method(k, {"discretization.pse_kernel": k, "discretization.pse_core_ratio": r}, 2.0)
     for k, r in (("gaussian2", 1.0), ("gaussian4", 1.5))],
    spacings=[0.1, 0.05, 0.025, 0.0125], quick_spacings=[0.1, 0.05, 0.025]))

_TG = {"time": {"end": 1.0, "dt": 0.05}, "flow": {"viscosity": 0.05},
       "domain": {"kind": "periodic"}, "discretization": {"h": 0.1},
       "initial": {"vortex": [{"kind": "taylor-green"}]}}
STUDIES.register(Study(
    "taylor-green", "Taylor-Green cell (nu = 0.05, periodic) at t = 1 against the exact solution.",
    _TG, [Method("mp4-rk2", {}, 2.0)],
    spacings=[2 * math.pi / n for n in (16, 32, 64, 128)],
    quick_spacings=[2 * math.pi / n for n in (16, 32, 64)]))

_ELLIPSE = {"time": {"end": 1.5}, "discretization": {"h": 0.05},
            "initial": {"vortex": [{"kind": "elliptical"}]}}
# Two nested levels on blocks of 8 (the AMR issue's best setting, docs/amr.md): the
# ladder sweeps level 0, so its finest level runs at half the spacing given.
_AMR = {"multiresolution.mode": "amr", "multiresolution.levels": 2,
        "multiresolution.refine_tolerance": 5e-3, "multiresolution.coarsen_tolerance": 1.25e-3,
        "multiresolution.buffer": 2, "discretization.block": 8}
STUDIES.register(Study(
    "elliptical-vortex",
    "Inviscid elliptical vortex (Koumoutsakos 1997) at t = 1.5: self-convergence against "
    "the finest run of each method (uniform; AMR on 2 levels, h = level 0), and the error "
    "of the aspect-ratio history.",
    _ELLIPSE,
    [Method("uniform-mp4", {}, 2.0),
     Method("amr-2-levels-mp4", _AMR, 2.0, spacings=[0.16, 0.08, 0.04, 0.02, 0.01],
            quick_spacings=[0.2, 0.1, 0.05, 0.025])],
    spacings=[0.08, 0.04, 0.02, 0.01, 0.005], quick_spacings=[0.1, 0.05, 0.025, 0.0125],
    reference="finest", quick_end_time=0.5, history="aspect_ratio"))

# The built-in Re = 550 cylinder (D = 1, U = 1, T = U t / R = 2 t), its Lagrangian CFL
# at every spacing. Nested: three levels, level 0 four times coarser than the finest
# spacing, over the same index range as the uniform level's.
_CYLINDER = read_toml(LIBRARY / "cylinder-re550.toml")
_NESTED = {"multiresolution.mode": "amr", "multiresolution.levels": 3,
           "domain.capacity": 1024}    # level 0: 1024 nodes at 4 h, the default 4096 at h
_FINEST = [1 / 16, 1 / 32, 1 / 64, 1 / 128]
_QUICK = [1 / 8, 1 / 16, 1 / 32, 1 / 64]
STUDIES.register(Study(
    "cylinder",
    "Impulsively started cylinder at Re = 550 to T = 5: the drag history over T >= 1 "
    "against the finest run of each method (uniform; 3 nested levels, h = level 0), "
    "relative to the largest drag, and the vorticity at the end.",
    _CYLINDER,
    [Method("uniform", {}, 1.0),
     Method("nested-3-levels", _NESTED, 1.0, spacings=[4 * h for h in _FINEST],
            quick_spacings=[4 * h for h in _QUICK])],
    spacings=_FINEST, quick_spacings=_QUICK, reference="finest", quick_end_time=1.0,
    history="drag_coefficient", history_start=0.5, history_relative=True,
    error="error_drag_coefficient"))
