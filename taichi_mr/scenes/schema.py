"""The one schema of a scene: every key, its type, default, allowed range, meaning,
and the scenes that read it.

A scene is a nested table (TOML or a dict). :func:`resolve` checks a scene against the
schema and fills in defaults; every problem is reported as a :class:`SceneError` of one
sentence naming the key, what is allowed, and, for a misspelt key, the likely
intended one. A resolved scene holds only the keys it reads: each key names the
conditions on the scene's equation, mode, domain, map, velocity solver, viscosity and
diffusion under which a model reads it (:class:`When`, :class:`EitherOf`), and a key
given where it is not read is refused, naming what reads it. ``docs/scenes.md`` is generated from this module.
"""

from __future__ import annotations

import copy
import difflib
import math
import sys
from dataclasses import dataclass, field
from typing import Any

from ..bodies.geometry import MOTION_PROFILES, build_bodies, crossing_edges, inscribed_diameter
from ..errors import SceneError

REQUIRED = object()
# Every number of a scene lies within +-LARGEST: beyond it squares and products of
# scene values (enstrophy, kernel arguments, map stretching) leave the range of a
# double, where NumPy warns and the run ends in NaN.
LARGEST = 1e12
# Nodes per axis a lattice may have: an unbounded level's index range (domain.capacity),
# a periodic box, a mapped or adaptive reference box; 1D Burgers particles.
MAX_NODES = 32768
MAX_PARTICLES_1D = 2**20


POSITIVE = "> 0"


@dataclass(frozen=True)
class When:
    """A condition on a selector key (``flow.equation``, ``multiresolution.mode``...)
    under which another key is read: the selector's value is one of ``values`` (or,
    for POSITIVE, above zero)."""

    path: str
    values: tuple | str

    @property
    def paths(self) -> tuple:
        return (self.path,)

    def holds(self, selectors: dict) -> bool:
        """Whether the selectors (path to value) meet the condition."""
        value = selectors[self.path]
        return value > 0 if self.values == POSITIVE else value in self.values

    def now(self, selectors: dict) -> str:
        """What the scene has instead, for messages."""
        return f"{self.path} = {show(selectors[self.path])}"

    def __str__(self) -> str:
        if self.values == POSITIVE:
            return f"{self.path} > 0"
        return f"{self.path} " + " or ".join(repr(v) for v in self.values)


@dataclass(frozen=True)
class EitherOf:
    """A condition met where any of ``whens`` is."""

    whens: tuple

    @property
    def paths(self) -> tuple:
        return tuple(w.path for w in self.whens)

    def holds(self, selectors: dict) -> bool:
        return any(w.holds(selectors) for w in self.whens)

    def now(self, selectors: dict) -> str:
        return " and ".join(w.now(selectors) for w in self.whens)

    def __str__(self) -> str:
        return ", or ".join(str(w) for w in self.whens)


def _on(path: str, *values) -> When:
    return When(path, values)


VORTICITY = _on("flow.equation", "vorticity")
VISCOUS = When("flow.viscosity", POSITIVE)
UNBOUNDED = _on("domain.kind", "unbounded")
LATTICE_MODES = _on("multiresolution.mode", "uniform", "amr")
AMR = _on("multiresolution.mode", "amr")
MAPPED = _on("multiresolution.mode", "mapped")
AGM = _on("multiresolution.mode", "agm")
UNIFORM = _on("multiresolution.mode", "uniform")
# PSE diffuses the mapped and adaptive levels, and lattice levels that ask for it
PSE = EitherOf((_on("multiresolution.mode", "mapped", "agm"),
                _on("discretization.diffusion", "pse")))


@dataclass(frozen=True)
class Key:
    """One scene key."""

    path: str
    kind: str                 # "float", "int", "bool", "str", "vector2", "points"
    default: Any
    doc: str
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    choices: tuple = ()
    optional: bool = False    # may be absent (default None)
    reads: tuple = ()         # the conditions (When, EitherOf), all holding, where it is read


def _k(path, kind, default, doc, **kw):
    return Key(path, kind, default, doc, **kw)


SCENE_KEYS = [
    _k("description", "str", "", "One line saying what the scene shows."),
    _k("time.end", "float", 1.0, "Final time of a run.", minimum=0.0),
    _k("time.dt", "float", None, "Fixed time step; absent: Lagrangian CFL step.",
       minimum=0.0, exclusive_minimum=True, optional=True),
    _k("time.lagrangian_cfl", "float", 0.25,
       "C in dt = C / ||grad u||_inf (seed Eq. 22); above 1 the step is refused.",
       minimum=0.0, exclusive_minimum=True, maximum=1.0),
    _k("time.scheme", "str", "rk2", "Runge-Kutta scheme for the particle push.",
       choices=("rk2", "rk3", "rk4"),
       reads=(VORTICITY, LATTICE_MODES)),
    _k("flow.equation", "str", "vorticity",
       "The equations: 2D incompressible flow in vorticity form, or 1D viscous Burgers "
       "u_t + u u_x = nu u_xx on an interval with walls (docs/agm.md).",
       choices=("vorticity", "burgers")),
    _k("flow.viscosity", "float", 0.0, "Kinematic viscosity nu.", minimum=0.0),
    _k("flow.free_stream", "vector2", None,
       "Velocity U of a uniform stream added to the vortices' (absent: none); bodies at "
       "rest in it start impulsively at t = 0, or on flow.free_stream_ramp.",
       optional=True, reads=(VORTICITY, UNBOUNDED, LATTICE_MODES)),
    _k("flow.free_stream_ramp", "float", None,
       "Duration of a linear ramp of the free stream from rest at t = 0 to U (absent: "
       "an impulsive start); needs flow.free_stream.", minimum=0.0,
       exclusive_minimum=True, optional=True, reads=(VORTICITY, UNBOUNDED, LATTICE_MODES)),
    _k("domain.kind", "str", "unbounded",
       "Unbounded plane, periodic box, or (Burgers) an interval with walls.",
       choices=("unbounded", "periodic", "interval")),
    _k("domain.origin", "vector2", [0.0, 0.0],
       "Lower-left corner of a periodic box; centre of an unbounded lattice.",
       reads=(VORTICITY, _on("multiresolution.map.kind", "identity", "stretched"))),
    _k("domain.size", "vector2", [6.283185307179586, 6.283185307179586],
       "Side lengths of a periodic box.",
       reads=(_on("domain.kind", "periodic"),)),
    _k("domain.interval", "vector2", [-1.0, 1.0],
       "Burgers: the interval [lo, hi]; walls at both ends hold u = 0.",
       reads=(_on("flow.equation", "burgers"),)),
    _k("domain.capacity", "int", 4096,
       "Unbounded lattices: nodes per axis of the index range the support may use.",
       minimum=32, maximum=MAX_NODES,
       reads=(UNBOUNDED, LATTICE_MODES)),
    _k("domain.window_x", "vector2", None,
       "Outflow window [x0, x1]: after each step, blocks of vorticity whose nodes all lie "
       "beyond it are released (booked in released_circulation and carried on by the "
       "free stream; docs/bodies.md); absent: no bound in x.", optional=True,
       reads=(VORTICITY, UNBOUNDED, LATTICE_MODES)),
    _k("domain.window_y", "vector2", None,
       "Outflow window [y0, y1], as domain.window_x along y.", optional=True,
       reads=(VORTICITY, UNBOUNDED, LATTICE_MODES)),
    _k("discretization.h", "float", REQUIRED, "Lattice spacing (particle distance).",
       minimum=0.0, exclusive_minimum=True),
    _k("discretization.remesh_kernel", "str", "mp4", "Remeshing kernel.",
       choices=("mp4", "lambda22", "mp6", "lambda64")),
    _k("discretization.remesh_scheme", "str", "tensor",
       "Remeshing: tensor product after the 2D push, or split (1D push and remesh per "
       "axis, Strang-ordered x, y, x; docs/numerics.md), on a uniform level or on every "
       "nested level.", choices=("tensor", "split"),
       reads=(VORTICITY, LATTICE_MODES)),
    _k("discretization.block", "int", 16, "Nodes per side of a sparse leaf block.",
       choices=(4, 8, 16, 32),
       reads=(UNBOUNDED, LATTICE_MODES)),
    _k("discretization.support_threshold", "float", 1e-12,
       "Blocks whose max |omega| falls below this fraction of max |omega| are released.",
       minimum=0.0, maximum=1.0,
       reads=(UNBOUNDED,)),
    _k("discretization.diffusion", "str", "heat-kernel",
       "Diffusion of a uniform level and of each nested level: heat-kernel, the exact "
       "exponential of the fourth-order lattice Laplacian by FFT, one transform pair a "
       "step whatever nu dt / h^2; or pse, explicit PSE, sub-stepped as its stability "
       "needs (docs/numerics.md). Mapped levels diffuse by PSE.",
       choices=("heat-kernel", "pse"),
       reads=(VORTICITY, VISCOUS, LATTICE_MODES)),
    _k("discretization.pse_kernel", "str", "gaussian2", "PSE kernel for diffusion.",
       choices=("gaussian2", "gaussian4"),
       reads=(VORTICITY, VISCOUS, PSE)),
    _k("discretization.pse_core_ratio", "float", 1.0, "PSE core eps / h.",
       minimum=0.5, maximum=4.0,
       reads=(VORTICITY, VISCOUS, PSE)),
    _k("discretization.pse_integrator", "str", "substeps",
       "Time integration of PSE: substeps, explicit sub-steps (of time.scheme; RK4 on "
       "mapped levels), their number growing with nu dt / h^2; or rkl2, second-order "
       "Runge-Kutta-Legendre super-steps, their stages growing with the square root of "
       "nu dt / h^2 (docs/numerics.md).",
       choices=("substeps", "rkl2"),
       reads=(VORTICITY, VISCOUS, PSE)),
    _k("multiresolution.mode", "str", "uniform", "How resolution varies.",
       choices=("uniform", "amr", "mapped", "agm")),
    _k("multiresolution.levels", "int", 3,
       "AMR: number of nested levels; level l has spacing h / 2^l.", minimum=1, maximum=6,
       reads=(AMR,)),
    _k("multiresolution.refine_tolerance", "float", 1e-3,
       "AMR: refine a block where the detail exceeds this fraction of max |omega|.",
       minimum=0.0, exclusive_minimum=True, maximum=1.0,
       reads=(AMR,)),
    _k("multiresolution.coarsen_tolerance", "float", 2.5e-4,
       "AMR: coarsen a block where the detail stays below this fraction of max |omega|.",
       minimum=0.0, maximum=1.0,
       reads=(AMR,)),
    _k("multiresolution.adapt_every", "int", 4, "AMR: steps between adaptations.",
       minimum=1, maximum=10**6,
       reads=(AMR,)),
    _k("multiresolution.indicator", "str", "detail",
       "AMR refinement indicator: multiresolution detail or vorticity gradient.",
       choices=("detail", "gradient"),
       reads=(AMR,)),
    _k("multiresolution.buffer", "int", 1,
       "AMR: blocks of buffer around each refined region (and nesting margin).",
       minimum=1, maximum=4,
       reads=(AMR,)),
    _k("multiresolution.map.kind", "str", "identity",
       "Mapped: the map x = F(x_hat) of the reference box (docs/mappings.md).",
       choices=("identity", "stretched", "polar"),
       reads=(MAPPED,)),
    _k("multiresolution.map.half_widths", "vector2", [3.0, 3.0],
       "Mapped identity/stretched: half-widths of the box about domain.origin (reference "
       "and physical).", minimum=0.0, exclusive_minimum=True,
       reads=(VORTICITY, _on("multiresolution.mode", "mapped", "agm"),
              _on("multiresolution.map.kind", "identity", "stretched"))),
    _k("multiresolution.map.center", "vector2", [0.0, 0.0],
       "Mapped: where a stretched map clusters its nodes; the pole of a polar map.",
       reads=(MAPPED, _on("multiresolution.map.kind", "stretched", "polar"))),
    _k("multiresolution.map.strength", "vector2", [2.0, 2.0],
       "Mapped stretched: sinh clustering strength per axis (0: uniform on that axis).",
       minimum=0.0, maximum=20.0,
       reads=(MAPPED, _on("multiresolution.map.kind", "stretched"))),
    _k("multiresolution.map.inner_radius", "float", 0.1,
       "Mapped polar: inner radius of the annulus (the pole itself is singular).",
       minimum=0.0, exclusive_minimum=True,
       reads=(MAPPED, _on("multiresolution.map.kind", "polar"))),
    _k("multiresolution.map.outer_radius", "float", 3.0,
       "Mapped polar: outer radius of the annulus.", minimum=0.0, exclusive_minimum=True,
       reads=(MAPPED, _on("multiresolution.map.kind", "polar"))),
    _k("multiresolution.map.logarithmic", "bool", False,
       "Mapped polar: log-polar (rho = ln r, conformal) instead of rho = r.",
       reads=(MAPPED, _on("multiresolution.map.kind", "polar"))),
    _k("multiresolution.agm.cells", "int", 16,
       "AGM: map cells per axis of the B-spline map lattice (at least 4, at most half "
       "the particle cells).", minimum=4, maximum=4096,
       reads=(AGM,)),
    _k("multiresolution.agm.monitor", "str", "arc-length",
       "AGM: the monitor the map equidistributes, of |grad omega| / max |omega| "
       "(arc-length) or |lap omega| / max |omega| (curvature).",
       choices=("arc-length", "curvature"),
       reads=(AGM,)),
    _k("multiresolution.agm.alpha", "float", 0.1,
       "AGM: monitor scale (a length for arc-length, a squared length for curvature).",
       minimum=0.0, maximum=1e6,
       reads=(AGM,)),
    _k("multiresolution.agm.relaxation_time", "float", 0.1,
       "AGM: time scale tau on which the map relaxes to the equidistributing map.",
       minimum=0.0, exclusive_minimum=True,
       reads=(AGM,)),
    _k("multiresolution.agm.flow_fraction", "float", 0.0,
       "AGM: fraction beta of the flow velocity the map nodes follow (Eq. 33).",
       minimum=0.0, maximum=1.0,
       reads=(AGM,)),
    _k("multiresolution.agm.smoothing", "int", 4,
       "AGM: (1, 2, 1) / 4 filter passes on the monitor along and the targets across "
       "map lines.", minimum=0, maximum=64,
       reads=(AGM,)),
    _k("multiresolution.agm.max_ratio", "float", 6.0,
       "AGM: cap of the monitor's interval averages over their minimum per line.",
       minimum=1.0,
       reads=(AGM,)),
    _k("multiresolution.agm.max_stretch", "float", 20.0,
       "AGM guard: largest over smallest local map scale (det DF)^(1/2).",
       minimum=1.0, exclusive_minimum=True,
       reads=(AGM,)),
    _k("multiresolution.agm.max_grading", "float", 0.35,
       "AGM guard: relative change of the local scale between neighbouring particles.",
       minimum=0.0, exclusive_minimum=True,
       reads=(AGM,)),
    _k("multiresolution.agm.max_aspect", "float", 30.0,
       "AGM guard: largest aspect ratio of a particle (singular values of DF).",
       minimum=1.0,
       reads=(VORTICITY, AGM)),
    _k("velocity.solver", "str", "auto",
       "Velocity solver: auto picks freespace (unbounded) or periodic; mapped: direct "
       "below a crossover particle count, fmm above; schwarz (amr mode): the Schwarz "
       "iteration over the level patches (docs/schwarz.md).",
       choices=("auto", "freespace", "periodic", "direct", "fmm", "schwarz"),
       reads=(VORTICITY,)),
    _k("velocity.accuracy", "float", 1e-10,
       "Relative accuracy asked of the FMM (mapped mode).", minimum=5e-15, maximum=0.5,
       reads=(VORTICITY, _on("multiresolution.mode", "mapped", "agm"),
              _on("velocity.solver", "auto", "fmm"))),
    _k("velocity.schwarz_tolerance", "float", 1e-8,
       "Schwarz: stop when psi at the exchanged overlap nodes changes by at most this, "
       "relative to max |psi|.", minimum=0.0, exclusive_minimum=True, maximum=0.1,
       reads=(AMR, _on("velocity.solver", "schwarz"))),
    _k("velocity.schwarz_max_iterations", "int", 20,
       "Schwarz: iteration cap per velocity solve (not converged by then: the run stops).",
       minimum=2, maximum=10**4,
       reads=(AMR, _on("velocity.solver", "schwarz"))),
    _k("velocity.schwarz_overlap", "int", 48,
       "Schwarz: nodes of a level beyond its patch, inside its parent, over which its own "
       "vorticity tapers off (its overlap with the parent); wider than the remeshing "
       "kernel's support.", minimum=1, maximum=1024,
       reads=(AMR, _on("velocity.solver", "schwarz"))),
    _k("velocity.schwarz_variant", "str", "multiplicative",
       "Schwarz: multiplicative (levels in turn, newest data) or additive (all from the "
       "previous iterate, the parallel form).", choices=("multiplicative", "additive"),
       reads=(AMR, _on("velocity.solver", "schwarz"))),
    _k("bodies.penalization", "float", 1e8,
       "Brinkman penalization factor lambda of the bodies (implicit, stable for any "
       "lambda dt; docs/bodies.md). Read where the scene has [[body]] entries.",
       minimum=0.0, exclusive_minimum=True, reads=(VORTICITY, UNBOUNDED, LATTICE_MODES)),
    _k("bodies.penalization_iterations", "int", 1,
       "Penalizations a step: 1, or more for the iterative penalization (Hejlesen et al. "
       "2015), each penalizing the velocity the previous one's vorticity induces "
       "(docs/bodies.md).", minimum=1, maximum=16,
       reads=(VORTICITY, UNBOUNDED, LATTICE_MODES)),
    _k("bodies.mollification", "float", 2.0,
       "Half-width eps / h of the band over which a body's characteristic function "
       "falls from 1 to 0 across its wall.", minimum=0.5, maximum=8.0,
       reads=(VORTICITY, UNBOUNDED, LATTICE_MODES)),
    _k("bodies.refine_band", "float", 8.0,
       "AMR: finest spacings beyond a body's penalization window (its band and the "
       "curl's stencils) that stay on the finest level whatever their detail.",
       minimum=0.0, maximum=1024.0, reads=(VORTICITY, UNBOUNDED, AMR)),
    _k("bodies.reference_length", "float", 1.0,
       "Length L of the force coefficients 2 F / (U^2 L) (a cylinder's diameter).",
       minimum=0.0, exclusive_minimum=True, reads=(VORTICITY, UNBOUNDED, LATTICE_MODES)),
    _k("bodies.reference_speed", "float", 1.0,
       "Speed U of the force coefficients (the free stream's).",
       minimum=0.0, exclusive_minimum=True, reads=(VORTICITY, UNBOUNDED, LATTICE_MODES)),
    _k("output.diagnostics_every", "int", 1, "Steps between diagnostics rows.", minimum=1,
       maximum=10**9),
    _k("output.energy_every", "int", 10,
       "Steps between the diagnostics rows that hold the energy (each costs a velocity "
       "solve): rows of steps that are multiples of it, and the final row; the others "
       "leave it empty.", minimum=1, maximum=10**9, reads=(VORTICITY, LATTICE_MODES)),
    _k("output.check_every", "int", 10, "Steps between NaN/Inf checks.", minimum=1,
       maximum=10**9),
    _k("output.fields_every", "float", 0.0,
       "Simulated time between field exports; 0: initial and final only.", minimum=0.0),
    _k("output.checkpoint_every", "float", 0.0,
       "Simulated time between checkpoints; 0: final only.", minimum=0.0),
    _k("output.particles", "bool", False, "Also export particle snapshots (VTU).",
       reads=(VORTICITY,)),
    _k("backend.arch", "str", "cpu", "Taichi architecture.", choices=("cpu", "gpu")),
    _k("backend.precision", "str", "f64", "Floating-point precision.",
       choices=("f64", "f32")),
]

VORTEX_KINDS = {
    "lamb-oseen": ("center", "circulation", "core"),
    "gaussian": ("center", "circulation", "peak", "core"),
    "perlman": ("center", "radius", "peak"),
    "elliptical": ("center", "semi_axes", "peak", "profile"),
    "taylor-green": ("wavenumber", "peak"),
}

VORTEX_KEYS = {
    "kind": _k("kind", "str", REQUIRED, "Vortex kind.", choices=tuple(VORTEX_KINDS)),
    "center": _k("center", "vector2", [0.0, 0.0], "Centre of the vortex."),
    "circulation": _k("circulation", "float", 1.0, "Total circulation Gamma."),
    "core": _k("core", "float", 0.1, "Core size sigma (omega ~ exp(-r^2/sigma^2)).",
               minimum=0.0, exclusive_minimum=True),
    "radius": _k("radius", "float", 1.0, "Radius of a compact patch.", minimum=0.0,
                 exclusive_minimum=True),
    "peak": _k("peak", "float", None, "Peak vorticity (overrides circulation).",
               optional=True),
    "semi_axes": _k("semi_axes", "vector2", [0.8, 1.6], "Semi-axes (a_x, a_y) of an ellipse.",
                    minimum=0.0, exclusive_minimum=True),
    "profile": _k("profile", "str", "mmz", "Elliptical profile: mmz (q = 2.56085) or quartic.",
                  choices=("mmz", "quartic")),
    "wavenumber": _k("wavenumber", "float", 1.0, "Wavenumber k of a Taylor-Green cell.",
                     minimum=0.0, exclusive_minimum=True),
}

#: The keys of a body's prescribed motion, read for every shape.
MOTION = ("velocity", "angular_velocity", "motion", "motion_duration")
#: The keys of a circle's body-fitted polar level.
FITTED = ("fitted", "polar_outer_radius", "polar_radii", "polar_angles")

BODY_KINDS = {
    "circle": ("name", "center", "radius") + MOTION + FITTED,
    "ellipse": ("name", "center", "semi_axes", "angle") + MOTION,
    "polygon": ("name", "points") + MOTION,
    "naca": ("name", "code", "chord", "angle_of_attack", "center") + MOTION,
}

BODY_KEYS = {
    "kind": _k("kind", "str", REQUIRED, "Body shape.", choices=tuple(BODY_KINDS)),
    "name": _k("name", "str", None,
               "Name of the body in the diagnostics (default body<index>).",
               optional=True),
    "center": _k("center", "vector2", [0.0, 0.0],
                 "Centre of a circle or an ellipse; a NACA profile's quarter-chord point "
                 "(a polygon turns about its centroid)."),
    "semi_axes": _k("semi_axes", "vector2", [0.5, 0.25],
                    "Semi-axes (a, b) of an ellipse, a along its major axis's angle.",
                    minimum=0.0, exclusive_minimum=True),
    "angle": _k("angle", "float", 0.0,
                "Angle of an ellipse's first semi-axis, counterclockwise from +x, in "
                "degrees.", minimum=-360.0, maximum=360.0),
    "points": _k("points", "points", REQUIRED,
                 "Vertices [[x, y], ...] of a simple polygon, in either order (at least "
                 "3; at t = 0)."),
    "radius": _k("radius", "float", 0.5, "Radius of a circle.", minimum=0.0,
                 exclusive_minimum=True),
    "velocity": _k("velocity", "vector2", [0.0, 0.0],
                   "Velocity V of the body's centre, times the motion profile g(t)."),
    "angular_velocity": _k("angular_velocity", "float", 0.0,
                           "Angular velocity Omega of the body about its centre, "
                           "counterclockwise, in radians per unit time, times the motion "
                           "profile g(t)."),
    "motion": _k("motion", "str", "impulsive",
                 "Profile g(t) of the velocity and angular velocity: 'impulsive' (g = 1 "
                 "from t = 0), 'ramp' (g = t / motion_duration, then 1), 'sine' (g = "
                 "sin(2 pi t / motion_duration), an oscillation from rest).",
                 choices=MOTION_PROFILES),
    "motion_duration": _k("motion_duration", "float", 1.0,
                          "The ramp's duration, or the sine's period (read for motion "
                          "'ramp' and 'sine').", minimum=0.0, exclusive_minimum=True),
    "fitted": _k("fitted", "str", "none",
                 "'polar': the circle gets a body-fitted polar level from its wall, "
                 "joined to the uniform level by Schwarz, no-slip by a vorticity flux "
                 "(docs/body-fitted.md); 'none': the wall is penalized.",
                 choices=("none", "polar")),
    "polar_outer_radius": _k("polar_outer_radius", "float", 2.0,
                             "Outer radius of a fitted circle's polar level (read with "
                             "fitted = 'polar'; more than the radius).", minimum=0.0,
                             exclusive_minimum=True),
    "polar_radii": _k("polar_radii", "int", 129,
                      "Radii of a fitted circle's polar level, from the wall to its outer "
                      "radius, geometric (log-polar; read with fitted = 'polar').",
                      minimum=9),
    "polar_angles": _k("polar_angles", "int", 512,
                       "Angles of a fitted circle's polar level (read with fitted = "
                       "'polar').", minimum=16),
    "code": _k("code", "str", "0012",
               "NACA 4-digit code: camber %, its position in tenths of the chord, "
               "thickness %."),
    "chord": _k("chord", "float", 1.0, "Chord of a NACA profile.", minimum=0.0,
                exclusive_minimum=True),
    "angle_of_attack": _k("angle_of_attack", "float", 0.0,
                          "Nose-up angle of a NACA profile against a stream along +x, in "
                          "degrees, about its quarter-chord point (its center).",
                          minimum=-90.0, maximum=90.0),
}
#: Spacings a body must span across its thickness (a circle's diameter, a NACA
#: profile's largest thickness) at the finest spacing.
BODY_SPACINGS = 8

PROFILE_KINDS = {
    "sine": ("amplitude", "wavenumber"),
}

PROFILE_KEYS = {
    "kind": _k("kind", "str", REQUIRED, "Profile kind.", choices=tuple(PROFILE_KINDS)),
    "amplitude": _k("amplitude", "float", 1.0, "Amplitude A of u = A sin(k x)."),
    "wavenumber": _k("wavenumber", "float", 3.141592653589793,
                     "Wavenumber k of u = A sin(k x).", minimum=0.0,
                     exclusive_minimum=True),
}

TABLES = sorted({k.path.split(".")[0] for k in SCENE_KEYS if "." in k.path}
                | {"initial", "body"})
BY_PATH = {k.path: k for k in SCENE_KEYS}
#: The keys whose values decide which other keys a scene reads.
SELECTORS = tuple(dict.fromkeys(p for k in SCENE_KEYS for w in k.reads for p in w.paths))


def suggest(name: str, candidates, cutoff: float = 0.6) -> str:
    """" Did you mean 'x'?" for the closest candidate, or "" when none is close."""
    close = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=1,
                                      cutoff=cutoff)
    return f" Did you mean {close[0]!r}?" if close else ""


def show(value, limit: int = 60) -> str:
    """``repr(value)`` shortened to ``limit`` characters, for one-line messages."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _as_float(value, where: str) -> float:
    """float(value); an integer beyond the range of a double is refused."""
    try:
        return float(value)
    except OverflowError:
        raise SceneError(f"{where} must lie within +-{LARGEST:g}, not {show(value)}.") from None


def check_value(key: Key, value, where: str):
    """Return ``value`` converted to the key's type, or raise SceneError."""
    if value is None and key.optional:
        return None
    kind = key.kind
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{where} must be a number, not {show(value)}.")
        value = _as_float(value, where)
        if not math.isfinite(value):
            raise SceneError(f"{where} must be finite, not {show(value)}.")
        if abs(value) > LARGEST:
            raise SceneError(f"{where} must lie within +-{LARGEST:g}, not {show(value)}.")
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer() and abs(value) <= LARGEST:
                value = int(value)
            else:
                raise SceneError(f"{where} must be an integer, not {show(value)}.")
    elif kind == "bool":
        if not isinstance(value, bool):
            raise SceneError(f"{where} must be true or false, not {show(value)}.")
    elif kind == "str":
        if not isinstance(value, str):
            raise SceneError(f"{where} must be a string, not {show(value)}.")
    elif kind == "vector2":
        if (not isinstance(value, (list, tuple)) or len(value) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise SceneError(f"{where} must be a pair of numbers [x, y], not {show(value)}.")
        value = [_as_float(v, where) for v in value]
        if not all(math.isfinite(v) for v in value):
            raise SceneError(f"{where} must hold finite numbers, not {show(value)}.")
        if any(abs(v) > LARGEST for v in value):
            raise SceneError(f"{where} must hold numbers within +-{LARGEST:g}, not "
                             f"{show(value)}.")
    elif kind == "points":
        if (not isinstance(value, (list, tuple)) or len(value) < 3
                or not all(isinstance(p, (list, tuple)) for p in value)):
            raise SceneError(f"{where} must list at least 3 points [[x, y], ...], not "
                             f"{show(value)}.")
        point = Key(key.path, "vector2", None, key.doc)
        return [check_value(point, p, f"{where}[{n}]") for n, p in enumerate(value)]
    if key.choices and value not in key.choices:
        choices = ", ".join(repr(c) for c in key.choices)
        hint = suggest(value, key.choices) if isinstance(value, str) else ""
        raise SceneError(f"{where} must be one of {choices}, not {show(value)}.{hint}")
    numbers = value if kind == "vector2" else [value]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in numbers):
        return value
    each = "each number of " if kind == "vector2" else ""
    if key.minimum is not None:
        op = ">" if key.exclusive_minimum else ">="
        if any(v <= key.minimum if key.exclusive_minimum else v < key.minimum for v in numbers):
            raise SceneError(f"{each}{where} must be {op} {key.minimum:g}, not {show(value)}.")
    if key.maximum is not None and any(v > key.maximum for v in numbers):
        raise SceneError(f"{each}{where} must be <= {key.maximum:g}, not {show(value)}.")
    return value


def _resolve_entry(entry, where: str, kinds: dict, keys: dict, noun: str) -> dict:
    """One ``[[initial.vortex]]`` or ``[initial.velocity]`` entry: its ``kind`` (a key of
    ``kinds``) and the keys that kind takes, checked against ``keys``."""
    if not isinstance(entry, dict):
        raise SceneError(f"{where} must be a table, not {show(entry)}.")
    if "kind" not in entry:
        raise SceneError(f"{where} needs a 'kind' (one of {', '.join(kinds)}).")
    kind = check_value(keys["kind"], entry["kind"], f"{where}.kind")
    allowed = ("kind",) + kinds[kind]
    out = {"kind": kind}
    for name, value in entry.items():
        if name not in allowed:
            raise SceneError(
                f"{where} has no key {show(name)} for a {kind!r} {noun} (allowed: "
                f"{', '.join(allowed)}).{suggest(name, allowed)}")
    for name in kinds[kind]:
        key = keys[name]
        if key.default is REQUIRED and name not in entry:
            raise SceneError(f"{where} needs {name!r} for a {kind!r} {noun}.")
        value = check_value(key, entry.get(name, copy.deepcopy(key.default)), f"{where}.{name}")
        if value is not None:
            out[name] = value
    return out


def _resolve_initial(initial: dict, equation: str, bodies: bool) -> dict:
    """The ``[initial]`` table: vortices for the vorticity equation (none needed in a
    scene with ``bodies``), one velocity profile for Burgers."""
    if equation == "burgers":
        if "vortex" in initial:
            raise SceneError("initial.vortex is for flow.equation = 'vorticity'; a Burgers "
                             "scene gives its initial condition as [initial.velocity].")
        if "velocity" not in initial:
            raise SceneError("a Burgers scene needs [initial.velocity] (kind = 'sine', "
                             "amplitude, wavenumber).")
        return {"velocity": _resolve_entry(initial["velocity"], "initial.velocity",
                                           PROFILE_KINDS, PROFILE_KEYS, "profile")}
    if "velocity" in initial:
        raise SceneError("initial.velocity is the initial condition of flow.equation = "
                         "'burgers'; a vorticity scene lists [[initial.vortex]] entries.")
    vortices = initial.get("vortex", [])
    if isinstance(vortices, dict):
        vortices = [vortices]
    if not isinstance(vortices, list) or not (vortices or bodies):
        raise SceneError("initial.vortex must list at least one vortex ([[initial.vortex]]) "
                         "in a scene without [[body]] entries.")
    return {"vortex": [_resolve_entry(v, f"initial.vortex[{n}]", VORTEX_KINDS, VORTEX_KEYS,
                                      "vortex") for n, v in enumerate(vortices)]}


def _resolve_bodies(out: dict, data: dict, lenient: bool) -> None:
    """The ``[[body]]`` entries (into ``out["body"]``, each named) and the ``[bodies]``
    table, which is read only where there are bodies."""
    entries = data.get("body", [])
    if isinstance(entries, dict):
        entries = [entries]
    if not isinstance(entries, list):
        raise SceneError(f"body must list tables ([[body]]), not {show(entries)}.")
    if not entries:
        out.pop("bodies", None)
        if "bodies" in data and not lenient:
            raise SceneError("[bodies] is read only where the scene has [[body]] entries; "
                             "remove the table or add a body.")
        return
    bodies = [_resolve_entry(e, f"body[{n}]", BODY_KINDS, BODY_KEYS, "body")
              for n, e in enumerate(entries)]
    for n, (body, entry) in enumerate(zip(bodies, entries)):
        body.setdefault("name", f"body{n}")
        if body["motion"] == "impulsive":
            if "motion_duration" in entry:
                raise SceneError(f"body[{n}].motion_duration is read for motion 'ramp' "
                                 "or 'sine'; remove it or choose a profile.")
            del body["motion_duration"]
        if body["kind"] == "polygon":
            _check_polygon(body["points"], f"body[{n}]")
        if body["kind"] == "circle":
            _check_fitted(body, entry, f"body[{n}]")
    names = [b["name"] for b in bodies]
    repeated = next((name for name in names if names.count(name) > 1), None)
    if repeated is not None:
        raise SceneError(f"body names must differ; {repeated!r} names two bodies.")
    mode = out["multiresolution"]["mode"]
    where = (out["flow"]["equation"], out["domain"]["kind"], mode)
    if where[:2] != ("vorticity", "unbounded") or mode not in ("uniform", "amr"):
        raise SceneError("bodies run on a uniform level or nested levels of an unbounded "
                         "vorticity scene (flow.equation 'vorticity', domain.kind "
                         "'unbounded', multiresolution.mode 'uniform' or 'amr'), not "
                         f"{where[0]!r}, {where[1]!r}, {where[2]!r}.")
    if mode == "amr" and out["velocity"]["solver"] == "schwarz":
        raise SceneError("bodies on nested levels take the velocity level by level; set "
                         "velocity.solver to 'auto' (Schwarz does not carry them yet).")
    if not out["flow"]["viscosity"] > 0:
        raise SceneError("a scene with bodies needs flow.viscosity > 0 (no-slip walls make "
                         "boundary layers of thickness sqrt(nu t)).")
    ratio, spacing = 1, "discretization.h"
    if mode == "amr":
        ratio, spacing = 2 ** (out["multiresolution"]["levels"] - 1), \
            "the finest level's spacing"
    h = out["discretization"]["h"] / ratio
    for n, body in enumerate(bodies):
        thickness = _body_thickness(body, f"body[{n}]")
        across = thickness / h
        if across < BODY_SPACINGS:
            raise SceneError(
                f"body[{n}] ({body['name']!r}) spans {across:.3g} spacings of "
                f"{spacing} = {h:g} across its thickness; at least {BODY_SPACINGS} are "
                f"needed (discretization.h <= {thickness / BODY_SPACINGS * ratio:g}).")
    out["body"] = bodies


def _check_fitted(body: dict, entry: dict, where: str) -> None:
    """A circle's polar-level keys: read only with fitted = 'polar' (removed otherwise),
    the outer radius beyond the wall."""
    if body["fitted"] != "polar":
        given = [k for k in FITTED[1:] if k in entry]
        if given:
            raise SceneError(f"{where}.{given[0]} is read with fitted = 'polar'; remove it "
                             "or fit the body.")
        for key in FITTED:
            body.pop(key, None)
        return
    if not body["polar_outer_radius"] > 1.2 * body["radius"]:
        raise SceneError(f"{where}.polar_outer_radius ({body['polar_outer_radius']:g}) must "
                         f"exceed 1.2 times the radius ({body['radius']:g}).")


def _body_thickness(body: dict, where: str) -> float:
    """A body's narrowest extent (a circle's diameter, an ellipse's minor axis, a NACA
    profile's thickness, a polygon's largest inscribed circle); SceneError for a NACA
    code that is not one."""
    if body["kind"] == "circle":
        return 2 * body["radius"]
    if body["kind"] == "ellipse":
        return 2 * min(body["semi_axes"])
    if body["kind"] == "polygon":
        return inscribed_diameter(build_bodies([body])[0])
    code = body["code"]
    if not (len(code) == 4 and code.isdigit() and int(code[2:]) > 0
            and (code[0] == "0") == (code[1] == "0")):
        raise SceneError(f"{where}.code must be a NACA 4-digit code with a thickness and, "
                         f"with camber, its position (e.g. '0012', '2412'), not {code!r}.")
    return int(code[2:]) / 100 * body["chord"]


def _check_polygon(points, where: str) -> None:
    """Refuse a polygon with repeated consecutive points or crossing edges."""
    p = [tuple(q) for q in points]
    repeated = next((n for n in range(len(p)) if p[n] == p[(n + 1) % len(p)]), None)
    if repeated is not None:
        raise SceneError(f"{where}.points repeats the point {list(p[repeated])} "
                         f"(points {repeated} and {(repeated + 1) % len(p)}); remove one.")
    crossing = crossing_edges(p)
    if crossing is not None:
        m, n = crossing
        raise SceneError(
            f"{where}.points is not a simple polygon: its edge from point {m} to "
            f"{(m + 1) % len(p)} meets the edge from point {n} to {(n + 1) % len(p)}.")


def _check_equation(scene: dict) -> None:
    """Refuse keys that do not fit the scene's equation (one sentence each)."""
    domain, mode = scene["domain"]["kind"], scene["multiresolution"]["mode"]
    if scene["flow"]["equation"] == "vorticity":
        if domain == "interval":
            raise SceneError("domain.kind 'interval' is the 1D domain of flow.equation = "
                             "'burgers'; a vorticity scene is 'unbounded' or 'periodic'.")
        return
    if domain != "interval":
        raise SceneError(f"flow.equation 'burgers' runs on domain.kind = 'interval', not "
                         f"{domain!r}.")
    if mode not in ("uniform", "agm"):
        raise SceneError(f"flow.equation 'burgers' runs with multiresolution.mode 'uniform' "
                         f"or 'agm', not {mode!r}.")
    lo, hi = scene["domain"]["interval"]
    if not lo < hi:
        raise SceneError(f"domain.interval must be [lo, hi] with lo < hi, not {[lo, hi]}.")
    if (scene["backend"]["arch"], scene["backend"]["precision"]) != ("cpu", "f64"):
        raise SceneError("flow.equation 'burgers' runs on the CPU in f64 (NumPy particles, "
                         "a Taichi map); leave backend.arch = 'cpu' and backend.precision = "
                         "'f64'.")
    if scene["output"]["particles"]:
        raise SceneError("output.particles: the field snapshots of a Burgers run already "
                         "hold every particle (fields_<step>.vtu); leave it false.")


# The smallest length of each kind of initial vortex, and its name in messages: a
# Gaussian's or Lamb-Oseen's core, a Perlman patch's radius, an ellipse's shorter
# semi-axis, half the wavelength pi / k of a Taylor-Green cell.
FEATURES = {
    "lamb-oseen": ("core", lambda v: v["core"]),
    "gaussian": ("core", lambda v: v["core"]),
    "perlman": ("radius", lambda v: v["radius"]),
    "elliptical": ("shorter semi-axis", lambda v: min(v["semi_axes"])),
    "taylor-green": ("half wavelength pi / k", lambda v: math.pi / v["wavenumber"]),
}


def _check_scales(scene: dict) -> None:
    """Refuse a spacing larger than the flow's smallest feature (on uniform and nested
    levels, where h is a physical spacing; on a mapped level it is the reference one),
    and lattices of more than MAX_NODES nodes per axis (one sentence each)."""
    h = scene["discretization"]["h"]
    if scene["flow"]["equation"] == "burgers":
        lo, hi = scene["domain"]["interval"]
        if (hi - lo) / h > MAX_PARTICLES_1D:
            raise SceneError(f"discretization.h = {h:g} makes {(hi - lo) / h:.3g} Burgers "
                             f"cells; at most {MAX_PARTICLES_1D} are allowed.")
        return
    mode = scene["multiresolution"]["mode"]
    for n, vortex in enumerate(scene["initial"]["vortex"]):
        name, length = FEATURES[vortex["kind"]]
        if mode in ("uniform", "amr") and h > length(vortex):    # a physical spacing there
            raise SceneError(
                f"discretization.h = {h:g} is larger than the smallest length of "
                f"initial.vortex[{n}] ({length(vortex):g}, its {name}); the lattice would "
                "not resolve it.")
    if scene["domain"]["kind"] == "periodic":
        for side in scene["domain"]["size"]:
            if not side / h <= MAX_NODES:
                raise SceneError(f"domain.size {side:g} holds {side / h:.3g} nodes of "
                                 f"discretization.h = {h:g}; at most {MAX_NODES} per axis.")
    elif mode in ("mapped", "agm") and (mode == "agm"
                                        or scene["multiresolution"]["map"]["kind"] != "polar"):
        for half in scene["multiresolution"]["map"]["half_widths"]:
            cells = 2 * half / h
            if not 4 <= cells <= MAX_NODES:
                raise SceneError(
                    f"multiresolution.map.half_widths {half:g} gives {cells:.3g} cells of "
                    f"discretization.h = {h:g} per axis; between 4 and {MAX_NODES} are "
                    "allowed.")


def _check_window(scene: dict) -> None:
    """Refuse an outflow window that is empty or does not hold every body with its wall
    band (mollification + 4 finest spacings beyond the wall, wherever its motion takes
    it from t = 0 to the end time)
    and every initial vortex's centre (one sentence each)."""
    end = scene["time"]["end"]
    if scene.get("body"):
        finest = scene["discretization"]["h"]
        if scene["multiresolution"]["mode"] == "amr":
            finest /= 2 ** (scene["multiresolution"]["levels"] - 1)
        band = (scene["bodies"]["mollification"] + 4) * finest
        swept = [b.swept_bounds(band, end) for b in build_bodies(scene["body"])]
    for axis, name in enumerate("xy"):
        bounds = scene["domain"].get(f"window_{name}")
        if bounds is None:
            continue
        lo, hi = bounds
        if not lo < hi:
            raise SceneError(f"domain.window_{name} must be [lo, hi] with lo < hi, not "
                             f"{[lo, hi]}.")
        for n, body in enumerate(scene.get("body", [])):
            reach = (swept[n][axis], swept[n][axis + 2])
            if not (lo <= reach[0] and reach[1] <= hi):
                raise SceneError(
                    f"domain.window_{name} {[lo, hi]} must hold body[{n}] "
                    f"({body['name']!r}) and its wall band, from {reach[0]:g} to "
                    f"{reach[1]:g}.")
        for n, vortex in enumerate(scene["initial"].get("vortex", [])):
            c = vortex["center"][axis] if "center" in vortex else lo    # Taylor-Green
            if not lo <= c <= hi:
                raise SceneError(f"domain.window_{name} {[lo, hi]} must hold the centre "
                                 f"of initial.vortex[{n}], at {c:g}.")


def _check_keys(table: dict, prefix: str, known: list | None = None) -> None:
    """Refuse a key of ``table`` (the table at dotted ``prefix``) that is not in
    ``known`` (default: the names the scene keys give it), and check its nested tables
    (``[multiresolution.map]``) the same way."""
    depth = prefix.count(".") + 1
    if known is None:
        known = list(dict.fromkeys(k.path.split(".")[depth] for k in SCENE_KEYS
                                   if k.path.startswith(prefix + ".")))
    for sub, value in table.items():
        if sub not in known:
            raise SceneError(
                f"unknown key {show(f'{prefix}.{sub}')}.{suggest(sub, known)} Known keys "
                f"of [{prefix}]: {', '.join(known)}.")
        if any(k.path.startswith(f"{prefix}.{sub}.") for k in SCENE_KEYS):
            if not isinstance(value, dict):
                raise SceneError(f"[{prefix}.{sub}] must be a table, not {show(value)}.")
            _check_keys(value, f"{prefix}.{sub}")


def _defaults_under(data: dict) -> dict:
    """The selector values of the raw table ``data``: its own where given, else the
    defaults (the scene the table would be without the overrides made since)."""
    values = {}
    for when in SELECTORS:
        node = data
        for part in when.split("."):
            node = node.get(part, {}) if isinstance(node, dict) else {}
        values[when] = node if not isinstance(node, dict) else BY_PATH[when].default
    return values


def failing(key: Key, selectors: dict) -> When | None:
    """The first condition under which ``key`` is read that ``selectors`` (path to
    value) do not meet; None when the key is read."""
    return next((w for w in key.reads if not w.holds(selectors)), None)


def _given(data: dict, path: str):
    """(True, value) when the raw table ``data`` holds the dotted ``path``."""
    node = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _drop_unread(out: dict, data: dict, before: dict | None, lenient: bool) -> list:
    """Remove from the resolved ``out`` every key its selectors do not read. A key that
    ``data`` gives is refused (SceneError naming what reads it), unless ``lenient``, or
    it is a key of ``before`` (the table before overrides) left unchanged and read there:
    those are returned as (path, the failing condition) to be named and left out."""
    selectors = {path: _given(out, path)[1] for path in SELECTORS}
    earlier = _defaults_under(before) if before is not None else None
    left_out = []
    for key in SCENE_KEYS:
        condition = failing(key, selectors)
        if condition is None:
            continue
        *parents, leaf = key.path.split(".")
        table = out
        for part in parents:
            table = table.get(part, {})
        table.pop(leaf, None)
        given, value = _given(data, key.path)
        if not given:
            continue
        kept = before is not None and _given(before, key.path) == (True, value) \
            and failing(key, earlier) is None
        if not (lenient or kept):
            raise SceneError(
                f"{key.path} is read only with {condition}, and this scene has "
                f"{condition.now(selectors)}; remove the key.")
        left_out.append((key.path, condition))
    for table in [t for t, value in out.items() if value == {}]:
        del out[table]
    for table in out.values():
        if isinstance(table, dict):
            for sub in [t for t, value in table.items() if value == {}]:
                del table[sub]
    return left_out


def left_out_note(left_out: list, why: str) -> str:
    """One line naming the keys left out of a scene and what would read them."""
    groups: dict = {}
    for path, condition in left_out:
        groups.setdefault(str(condition), []).append(path)
    return f"note: {why}; left out as not read here: " + "; ".join(
        f"{', '.join(paths)} (read only with {condition})"
        for condition, paths in groups.items()) + "."


def resolve(data: dict, before: dict | None = None, lenient: bool = False) -> tuple:
    """Check ``data`` against the schema; return (the resolved scene table, holding
    the keys it reads, defaults filled in; the keys left out as (path, When)).

    A key that ``data`` gives and the scene does not read is refused, except where
    ``lenient`` (a checkpoint written before scenes were lean) or where it was already
    in ``before`` (``data`` before overrides) and read there (an override switched
    the mode): those are left out.
    """
    if not isinstance(data, dict):
        raise SceneError(f"a scene must be a table of tables, not {type(data).__name__}.")
    out: dict = {}
    top_level = {k.path for k in SCENE_KEYS if "." not in k.path}
    for name, value in data.items():
        if name in top_level:
            continue
        if name not in TABLES:
            raise SceneError(f"unknown scene table or key {show(name)}."
                             f"{suggest(name, TABLES + sorted(top_level))}")
        if name == "body":
            continue
        if not isinstance(value, dict):
            raise SceneError(f"[{name}] must be a table, not {show(value)}.")
        _check_keys(value, name, ["vortex", "velocity"] if name == "initial" else None)
    for key in SCENE_KEYS:
        parts = key.path.split(".")
        table = data
        for part in parts[:-1]:
            table = table.get(part, {})
        leaf = parts[-1]
        if leaf in table:
            value = check_value(key, table[leaf], key.path)
        elif key.default is REQUIRED:
            raise SceneError(f"{key.path} is required ({key.doc.rstrip('.').lower()}).")
        else:
            value = copy.deepcopy(key.default)
        target = out
        for part in parts[:-1]:
            target = target.setdefault(part, {})
        if value is not None:
            target[leaf] = value
    out["initial"] = _resolve_initial(data.get("initial", {}), out["flow"]["equation"],
                                      bool(data.get("body")))
    _check_equation(out)
    if out["flow"].get("free_stream_ramp") is not None and out["flow"].get("free_stream") is None:
        raise SceneError("flow.free_stream_ramp ramps the free stream; give "
                         "flow.free_stream or remove the ramp.")
    _resolve_bodies(out, data, lenient)
    left_out = _drop_unread(out, data, before, lenient)
    _check_scales(out)
    _check_window(out)
    return out, left_out


@dataclass
class Scene:
    """A resolved scene: plain nested data, valid against the schema."""

    data: dict
    name: str = "scene"
    source: str | None = field(default=None)

    @classmethod
    def from_dict(cls, data: dict, name: str = "scene", source: str | None = None,
                  overrides: dict | None = None, lenient: bool = False) -> "Scene":
        """The scene of the table ``data`` with dotted-key ``overrides`` applied; the
        keys an override leaves unread (a switch of mode), or with ``lenient`` every
        unread key, are named on stderr in one line and left out (:func:`resolve`)."""
        before = copy.deepcopy(data)
        changed = copy.deepcopy(data)
        for path, value in (overrides or {}).items():
            set_dotted(changed, path, value)
        resolved, left_out = resolve(changed, before if overrides else None, lenient)
        if left_out:
            why = ("the checkpoint's scene holds keys its run does not read" if lenient
                   else "the scene was switched by an override")
            print(left_out_note(left_out, why), file=sys.stderr)
        return cls(resolved, name, source)

    def get(self, path: str, default=None):
        """The value at a dotted ``path`` (``default`` when absent)."""
        node: Any = self.data
        for part in path.split("."):
            if not isinstance(node, dict) or part not in node:
                return default
            node = node[part]
        return node

    @property
    def bodies(self) -> list:
        """The resolved ``[[body]]`` entries (none for most scenes)."""
        return self.data.get("body", [])

    @property
    def vortices(self) -> list:
        """The resolved ``[[initial.vortex]]`` entries (none for a Burgers scene)."""
        return self.data["initial"].get("vortex", [])

    def with_overrides(self, overrides: dict) -> "Scene":
        """A new scene with dotted-key overrides applied, re-validated (keys a switch
        of mode leaves unread named on stderr and left out)."""
        return Scene.from_dict(self.data, self.name, self.source, overrides)


def set_dotted(data: dict, path: str, value) -> None:
    """Set ``data[a][b]... = value`` for path 'a.b...', creating tables as needed."""
    parts = path.split(".")
    node = data
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise SceneError(f"{'.'.join(parts[:i + 1])} is not an index of the list.")
            node = node[int(part)]
            continue
        if part not in node or not isinstance(node[part], (dict, list)):
            node[part] = {}
        node = node[part]
    if isinstance(node, list):
        raise SceneError(f"{path} must name a key inside a list entry.")
    node[parts[-1]] = value
