"""The runs of the elliptical vortex benchmark: one entry per run, grouped by method.

Every run is a built-in scene with ``--set`` overrides, stepped with the ``taichi-mr``
command in two legs: to t = 1.5 (the time of the published error figure; the run
folder's first field series ends there exactly) and then, from that leg's
checkpoint, to the case's end time. A restart is bit-identical on the CPU
(docs/outputs.md), so the two legs are one run.

Adding a method is adding entries to ``CASES`` with its ``method`` name ("amr", "agm")
and the scene keys that select it (``multiresolution.mode`` and its tolerances); the
runner (``run.py``) and the report (``report.py``) pick the entries up unchanged. The
report draws one table per method and, per method, compares every run at t = 1.5
with the case marked ``reference`` (the finest run of that method).
"""

from __future__ import annotations

from dataclasses import dataclass, field

SPLIT_TIME = 1.5          # the time of the error against the reference

# What the uniform runs of the tables share: M'6 tensor-product remeshing and a
# Lagrangian CFL of 0.1. With M'4 at CFL 0.25 the maximum vorticity overshoots by 2%
# within t = 0.4, whatever h (docs/benchmarks/elliptical-vortex.md, "Maximum
# vorticity"). The scene's own defaults (Lambda_6,4, split, CFL 0.25) are the case
# uniform-defaults-h0.005.
UNIFORM = {"discretization.remesh_kernel": "mp6", "discretization.remesh_scheme": "tensor",
           "time.lagrangian_cfl": 0.1}


@dataclass(frozen=True)
class Case:
    """One run: a scene, its overrides and its end time, in the table of ``method``."""

    name: str
    method: str
    scene: str
    overrides: dict = field(default_factory=dict)
    end: float = 8.0
    reference: bool = False          # the finest run of its method and profile
    in_default_set: bool = True      # False: documented, run only when named

    @property
    def profile(self) -> str:
        return "quartic" if self.scene.endswith("quartic") else "mmz"

    def set_arguments(self) -> list:
        """The ``--set key=value`` arguments of the command line."""
        args = []
        for key, value in self.overrides.items():
            args += ["--set", f"{key}={value}"]
        return args


def _uniform(h: float, **changes) -> dict:
    return {"discretization.h": h, **UNIFORM, **changes}


CASES = [
    Case("uniform-mp6-h0.005", "uniform", "elliptical-vortex", _uniform(0.005), reference=True),
    Case("uniform-mp6-h0.01", "uniform", "elliptical-vortex", _uniform(0.01)),
    Case("uniform-mp6-h0.02", "uniform", "elliptical-vortex", _uniform(0.02)),
    # the time step, not h, sets the error of the peak and of nu_eff (section "Why")
    Case("uniform-mp6-cfl0.05-h0.02", "uniform", "elliptical-vortex",
         _uniform(0.02, **{"time.lagrangian_cfl": 0.05})),
    Case("uniform-mp6-cfl0.025-h0.02", "uniform", "elliptical-vortex",
         _uniform(0.02, **{"time.lagrangian_cfl": 0.025})),
    Case("uniform-mp4-cfl0.25-h0.005", "uniform", "elliptical-vortex",
         {"discretization.h": 0.005, "discretization.remesh_kernel": "mp4",
          "discretization.remesh_scheme": "tensor"}),
    # the scene as it is, at the benchmark's spacing
    Case("uniform-defaults-h0.005", "uniform", "elliptical-vortex", {"discretization.h": 0.005}),
    Case("uniform-mp6-h0.01-quartic", "uniform", "elliptical-vortex-quartic", _uniform(0.01),
         reference=True),
    # the finest spacing at the smaller steps of the CFL scan (docs, "The time step
    # sets ..."): run only when named, 15-35 minutes each on 2 shared cores
    Case("uniform-mp6-cfl0.05-h0.005", "uniform", "elliptical-vortex",
         _uniform(0.005, **{"time.lagrangian_cfl": 0.05}), in_default_set=False),
    Case("uniform-mp6-cfl0.025-h0.005", "uniform", "elliptical-vortex",
         _uniform(0.005, **{"time.lagrangian_cfl": 0.025}), in_default_set=False),
    # nu_eff ~ CFL^3: the largest step of the scan's fit with Re_eff(8) near 1.5e7
    Case("uniform-mp6-cfl0.035-h0.005", "uniform", "elliptical-vortex",
         _uniform(0.005, **{"time.lagrangian_cfl": 0.035}), in_default_set=False),
    # AMR (docs/amr.md): the built-in scene elliptical-vortex-amr, levels h = 0.04, 0.02,
    # 0.01 refined by wavelet detail (tolerance 1e-3), to t = 1.5; compared with the
    # uniform reference (report.py). About 6 minutes at load 6.
    Case("amr-mp6-l3-h0.01", "amr", "elliptical-vortex-amr", {}, end=SPLIT_TIME),
    # two levels (h = 0.02, 0.01), blocks of 8, tolerance 5e-3 (docs/amr.md's cheaper
    # hierarchy), to t = 8: run only when named, about 13 minutes at load 5
    Case("amr-mp6-l2-b8-h0.01", "amr", "elliptical-vortex-amr",
         {"discretization.h": 0.02, "multiresolution.levels": 2, "discretization.block": 8,
          "multiresolution.refine_tolerance": 5e-3, "multiresolution.coarsen_tolerance": 1.25e-3},
         in_default_set=False),
    Case("uniform-mp6-h0.01-t24", "uniform", "elliptical-vortex", _uniform(0.01), end=24.0,
         in_default_set=False),
    # AGM (docs/agm.md): the built-in scene elliptical-vortex-agm (M'6, CFL 0.1, 16^2 map
    # cells, alpha = 1) at h = 0.025 in [-2.4, 2.4]^2, to t = 1.5 (issue: inviscid to
    # t = 1.5); compared with the uniform reference. About 4 minutes at load 5.
    Case("agm-mp6-h0.025", "agm", "elliptical-vortex-agm", {"discretization.h": 0.025},
         end=SPLIT_TIME),
]


def cases_of(selection: list) -> list:
    """The cases named in ``selection`` (case or method names); the default set of
    every method when it is empty."""
    if not selection:
        return [c for c in CASES if c.in_default_set]
    known = {c.name for c in CASES} | {c.method for c in CASES}
    unknown = [s for s in selection if s not in known]
    if unknown:
        raise SystemExit(f"unknown case or method {unknown[0]!r}; choose from {sorted(known)}")
    return [c for c in CASES if c.name in selection
            or (c.method in selection and c.in_default_set)]
