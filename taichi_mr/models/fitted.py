"""A uniform Cartesian level with a body-fitted polar level on a circular body's wall
(``fitted = "polar"`` on a circular ``[[body]]``): the composite model of issue #26.

The :class:`~taichi_mr.multiresolution.polar_wall.PolarWallLevel` holds the vorticity
within the hand-off radius c of the body's centre (its Schwarz circle, between the wall
and the annulus' outer circle), the uniform level the rest. One step:

1. **Velocity, once per Runge-Kutta stage for both.** The annulus' vorticity is the
   polar particles plus the Cartesian field near it, interpolated onto the annulus'
   nodes by the Cartesian kernel (:func:`spreading_matrix`: a coarser lattice's
   particles deposited with the finer lattice's kernel alias); the lattice's (the
   uniform level's velocity box) is the Cartesian particles plus the polar ones,
   deposited with the Cartesian kernel and tapered to zero towards the wall (inside the
   circle the lattice's vorticity changes nothing); :class:`~taichi_mr.velocity.body_fitted.AroundCircle`
   solves, with the free stream. The Cartesian particles read the lattice's velocity,
   which in a ring inside the circle, as wide as their stencils reach, is the
   annulus' interpolated (zero further in, where they never are); the polar
   particles read the annulus'. The step's rate is the larger of the box's gradient
   bound and the polar level's distortion rate (:meth:`PolarWallLevel.rate`).
2. **Push** both by the scene's tableau (one stage loop), **remesh** each on its own
   lattice; the uniform level diffuses by its heat kernel.
3. **No-slip**: the polar level's wall flux from the slip of one more solve of both,
   and its diffusion with it.
4. **Exchange**: the Cartesian vorticity within r < c moves onto the polar lattice
   (spread with the Cartesian kernel, each particle's weights normalised), the polar
   vorticity beyond c onto the Cartesian one (deposited with the Cartesian kernel);
   circulation kept to round-off.

Forces come from the fluid's impulses (both levels and the released ledger): F =
-dI/dt, and the torque about the centre as in :mod:`~taichi_mr.bodies.forces`. A
checkpoint carries the last solve's Schwarz data, so a resumed run is the uninterrupted
one bit for bit. Not yet here: a moving or non-circular fitted body, several fitted
bodies, nested Cartesian levels, the wall distributions (``surface_*.csv``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sparse
from scipy.spatial import cKDTree

from ..bodies.forces import (ImpulseForce, angular_impulse, force_coefficients,
                             vorticity_totals)
from ..errors import SceneError
from ..lattice import support
from ..multiresolution.polar_wall import PolarWallLevel, deposit
from ..velocity.body_fitted import AroundCircle
from ..velocity.schwarz import (INTERPOLATION_ORDER, Region, SchwarzResult,
                                interpolate_points)
from .protocol import ExportGrid
from .uniform import UniformModel

DIAGNOSTIC_NAMES = ("drag_coefficient", "lift_coefficient", "torque_coefficient")
# Polar vorticity beyond the hand-off circle below this fraction of the level's peak is
# round-off of its diffusion and is not moved (it would activate Cartesian blocks).
ROUND_OFF = 1e-12
# The hand-off circle's place between the wall and the polar level's outer circle.
HANDOFF = 0.4
# A step shorter than this fraction of the last force interval is differenced with the next.
SHORT_STEP = 0.1


def fitted_body(scene):
    """The scene's one body with ``fitted = "polar"`` (None without any); SceneError for
    what the composite model does not carry yet."""
    fitted = [b for b in scene.bodies if b.get("fitted", "none") == "polar"]
    if not fitted:
        return None
    body = fitted[0]
    if len(scene.bodies) > 1:
        raise SceneError("a body with fitted = 'polar' must be the scene's only body for "
                         "now (several bodies, fitted or penalized, are not carried yet).")
    if scene.get("multiresolution.mode") != "uniform":
        raise SceneError("a body with fitted = 'polar' joins a uniform Cartesian level "
                         "(multiresolution.mode = 'uniform'); nested levels are not "
                         "carried yet.")
    if body["angular_velocity"] != 0 or any(body["velocity"]):
        raise SceneError(f"body {body['name']!r} with fitted = 'polar' must be at rest "
                         "(velocity [0, 0], angular_velocity 0): moving fitted bodies "
                         "are not carried yet.")
    return body


class PolarGrid:
    """The polar lattice as the field exports see it (nodes at their physical places)."""

    periodic = False

    def __init__(self, level: PolarWallLevel):
        self.level = level
        self.shape = level.annulus.shape
        self.block = 1

    def node_positions(self, i, j):
        nodes = self.level.nodes
        i, j = np.broadcast_arrays(np.asarray(i), np.asarray(j))
        return nodes[i, j, 0], nodes[i, j, 1]


class FittedModel(UniformModel):
    """A uniform level joined to a polar level on a fitted circular body (see the module
    docstring)."""

    def __init__(self, scene, clock):
        self._fitted = fitted_body(scene)
        super().__init__(scene, clock)
        try:
            self._build_polar(scene)
        except BaseException:
            self.close()        # a refused scene gives its pooled lattice back
            raise
        self.reference = (scene.get("bodies.reference_length"),
                          scene.get("bodies.reference_speed"))
        self._geometry = None
        self._warm = None
        self._resumed = None            # (box, warm start) of a restored state
        self._impulse = ImpulseForce()
        self._interval = 0.0            # time since the force was last differenced
        self._last_interval = 0.0
        self.forces = np.full(3, math.nan)
        self.initial = self.moments()

    def _build_polar(self, scene) -> None:
        """The polar level, refused in one sentence where the lattices do not fit."""
        body = self._fitted
        radius, outer = body["radius"], body["polar_outer_radius"]
        circle = radius + HANDOFF * (outer - radius)
        stencil = INTERPOLATION_ORDER * self.h
        if outer - circle <= stencil:
            raise SceneError(
                f"the polar level of body {body['name']!r} ends at r = {outer:g}, within the "
                f"Cartesian interpolation stencil ({INTERPOLATION_ORDER} h = {stencil:g}) of "
                f"its hand-off circle r = {circle:g}: set discretization.h below "
                f"{(outer - circle) / INTERPOLATION_ORDER:.4g} or raise polar_outer_radius.")
        self.polar = PolarWallLevel(
            body["center"], body["radius"], body["polar_outer_radius"],
            (body["polar_radii"], body["polar_angles"]), self.viscosity, circle=circle,
            scheme=scene.get("time.scheme"))
        if self.polar.annulus.h > 4 * self.h:
            raise SceneError(
                f"the polar level of body {body['name']!r} is coarser than the Cartesian one "
                f"(mean radial spacing {self.polar.annulus.h:.3g} > 4 h = {4 * self.h:.3g}): "
                "raise polar_radii.")

    def _body_forcing(self, scene):
        """No penalization: the fitted body's wall is the polar level's."""
        return None

    # -- geometry -------------------------------------------------------------------------
    def support_box(self, extra=None):
        """The uniform level's box, grown to hold the annulus with the stencils."""
        cx, cy = self._fitted["center"]
        reach = self._fitted["polar_outer_radius"] + 12 * self.h
        low = np.floor(self.level.to_index_units(np.array([[cx - reach, cy - reach]]))[0])
        high = np.ceil(self.level.to_index_units(np.array([[cx + reach, cy + reach]]))[0])
        annulus = (int(low[0]), int(low[1]), int(high[0]) + 1, int(high[1]) + 1)
        if extra is not None:
            annulus = (min(extra[0], annulus[0]), min(extra[1], annulus[1]),
                       max(extra[2], annulus[2]), max(extra[3], annulus[3]))
        return super().support_box(annulus)

    def _box_geometry(self, box):
        """What a velocity box needs, kept while the box stays: its region and solver, the
        box nodes that feed the annulus, and the interpolation of the annulus' velocity
        onto the box nodes inside the circle."""
        if self._geometry is not None and self._geometry[0] == box:
            return self._geometry[1]
        i0, j0, nx, ny = box
        x, y = self.level.node_positions(np.arange(i0, i0 + nx)[:, None],
                                         np.arange(j0, j0 + ny)[None, :])
        x, y = np.broadcast_to(x, (nx, ny)), np.broadcast_to(y, (nx, ny))
        region = Region(self.h, (float(x[0, 0]), float(y[0, 0])), (nx, ny))
        polar = self.polar
        r = np.hypot(x - polar.center[0], y - polar.center[1])
        reach = self.kernel.support * self.h
        feeds = (r > polar.radius - reach) & (r < polar.outer + reach)
        inward = r < polar.circle
        stencil = (self.kernel.support + 1) * np.sqrt(2) * self.h
        fill = (r > max(polar.radius, polar.circle - stencil)) & (r <= polar.circle)
        nodes = polar.nodes.reshape(-1, 2)
        volumes = polar.volumes.ravel()
        geometry = {
            "region": region,
            "solver": AroundCircle(polar.annulus, region, polar.circle, tol=1e-10,
                                   min_overlap=self.kernel.support * self.h),
            "feeds": feeds,
            "feed_matrix": spreading_matrix(np.stack([x[feeds], y[feeds]], axis=1), self.h,
                                            self.kernel, nodes, volumes, conserve=False),
            "inward": inward,
            "inward_matrix": spreading_matrix(np.stack([x[inward], y[inward]], axis=1),
                                              self.h, self.kernel, nodes, volumes,
                                              conserve=True),
            "fill": fill,
            "fill_matrix": polar.interpolation_matrix(np.stack([x[fill], y[fill]], axis=1)),
        }
        self._geometry = (box, geometry)
        resumed, self._resumed = self._resumed, None
        self._warm = resumed[1] if resumed is not None and resumed[0] == box else None
        return geometry

    # -- the composite solve --------------------------------------------------------------
    def _solve(self, box, cartesian: np.ndarray, polar_omega: np.ndarray, particles):
        """((u, v) on the annulus, (u, v) on the box, the annulus' total vorticity) of the
        Cartesian vorticity on the box, the polar one on its nodes and its particles
        (positions, circulations)."""
        g = self._box_geometry(box)
        polar = self.polar
        fed = g["feed_matrix"] @ (cartesian[g["feeds"]] * self.h**2)
        on_annulus = polar_omega + fed.reshape(polar.annulus.shape) / polar.volumes
        positions, gamma = particles
        indices = (positions - np.asarray(g["region"].origin)) / self.h
        spread, _ = deposit(indices, gamma * polar.taper(positions), g["region"].shape,
                            self.kernel)
        on_lattice = cartesian + spread / self.h**2
        stream = (0.0, 0.0) if self.free_stream is None else tuple(self.free_stream)
        (ua, va), (ul, vl), result = g["solver"].solve(on_annulus, on_lattice,
                                                       initial=self._warm,
                                                       free_stream=stream)
        self._warm = result
        for lattice, annulus in ((ul, ua), (vl, va)):
            lattice[g["fill"]] = g["fill_matrix"] @ annulus.ravel()
        return (np.stack([ua, va], axis=-1), (np.ascontiguousarray(ul), np.ascontiguousarray(vl)),
                on_annulus)

    def _cartesian_box(self, box) -> np.ndarray:
        """The Cartesian particles, at their current displacement, on the box's nodes."""
        i0, j0, nx, ny = box
        work = self.solver.workspace(nx, ny)
        self._deposit_to_box(work, box)
        return work[:nx, :ny].copy()

    def _stage_velocity(self, box, stage: int):
        """One solve of both levels at the stage's positions; each level keeps its
        velocity as the stage's."""
        with self.timers("p2m"):
            cartesian = self._cartesian_box(box)
            pushing = stage > 0
            polar_omega = self.polar.stage_vorticity() if pushing else self.polar.omega
        with self.timers("fft"):
            annulus, (u, v), _ = self._solve(box, cartesian, polar_omega,
                                             self.polar.particles())
        with self.timers("m2p"):
            i0, j0, nx, ny = box
            self.transfer.interpolate_box_to_level(
                self.level, self.level.storage.stage_velocity[stage], u, v, i0, j0, nx, ny,
                self._largest_displacement)
            if pushing:
                self.polar.take_stage_velocity(annulus)
            else:
                self.polar.begin_push(annulus)
        return u, v

    def _add_free_stream(self, u, v) -> None:
        """Nothing: the composite solve carries the free stream."""

    def _displace(self, coefficients) -> float:
        largest = super()._displace(coefficients)
        self.polar.displace(np.asarray(coefficients, dtype=float) * self.h)
        return largest

    def rate(self) -> float:
        """The larger of the Cartesian box's gradient bound and the polar level's
        distortion rate."""
        cartesian = super().rate()
        return max(cartesian, self.polar.rate())

    def advance(self, dt: float) -> None:
        """The uniform level's step with the polar level's push in its stages, then the
        wall's flux and the polar diffusion, then the exchange between the levels."""
        super().advance(dt)
        with self.timers("polar"):
            pushed = self.polar.end_push()
            self._displace([])              # the Cartesian particles are on their nodes
            box = self.support_box()        # the step's diffusion may have grown the support
            *_, on_annulus = self._solve(box, self._cartesian_box(box), pushed,
                                         self.polar.particles(pushed))
            slip = self.polar.slip_of(on_annulus, self._warm.streamfunctions[0])
            self.polar.omega = self.polar.diffuse(pushed, slip / dt if dt > 0 else 0 * slip,
                                                  dt)
            self.polar.time += dt
            self.polar.steps += 1
        with self.timers("exchange"):
            self._exchange()
        self._record_forces(dt)

    def _exchange(self) -> None:
        """Cartesian vorticity within the hand-off radius to the polar level, polar
        vorticity beyond it to the Cartesian level."""
        polar = self.polar
        box = self.support_box()
        i0, j0, nx, ny = box
        g = self._box_geometry(box)
        values = self.read_field(i0, j0, nx, ny)
        inward = g["inward"]
        if np.any(values[inward]):
            gamma = g["inward_matrix"] @ (values[inward] * self.h**2)
            polar.omega += gamma.reshape(polar.annulus.shape) / polar.volumes
            support.add_dense(self.level, np.where(inward, -values, 0.0), i0, j0)
        # the polar diffusion's round-off (1e-16 of its peak) stays where it is
        outward = polar.beyond_handoff() & (np.abs(polar.omega)
                                            > ROUND_OFF * np.abs(polar.omega).max())
        if outward.any():
            gamma = (polar.omega * polar.volumes)[outward]
            indices = (polar.nodes[outward] - np.asarray(g["region"].origin)) / self.h
            spread, lost = deposit(indices, gamma, (nx, ny), self.kernel)
            if lost:
                raise SceneError("the polar level's vorticity left the Cartesian box; "
                                 "enlarge the domain.")
            support.add_dense(self.level, spread / self.h**2, i0, j0)
            polar.omega[outward] = 0.0

    # -- forces and diagnostics -----------------------------------------------------------
    def moments(self) -> dict:
        """The moments of both levels together (the centroid moments J are NaN)."""
        cartesian = super().moments()
        if not hasattr(self, "polar"):
            return cartesian
        polar = self.polar.moments()
        out = {k: cartesian[k] + polar[k] for k in
               ("circulation", "linear_impulse_x", "linear_impulse_y", "angular_impulse",
                "enstrophy")}
        out["max_vorticity"] = max(cartesian["max_vorticity"], polar["max_vorticity"])
        out["min_vorticity"] = min(cartesian["min_vorticity"], polar["min_vorticity"])
        out["nodes"] = cartesian["nodes"] + polar["nodes"]
        out |= {"J20": math.nan, "J11": math.nan, "J02": math.nan}
        return out

    def _record_forces(self, dt: float) -> None:
        """F = -dI/dt and M = -dL/dt - U . int (x - c) omega - 2 nu Gamma since the last
        estimate. A step much shorter than the last one (the final step to an output
        time, often of round-off length) is differenced with the next, and keeps the
        last estimate."""
        self._interval += dt
        if self._interval < SHORT_STEP * self._last_interval:
            return
        totals = vorticity_totals(self.moments(), self.released_ledger())
        center = self._fitted["center"]
        impulse = (totals["linear_impulse_x"], totals["linear_impulse_y"],
                   angular_impulse(totals, center))
        force = self._impulse.update(impulse, self._interval)
        stream = np.zeros(2) if self.free_stream is None else np.asarray(self.free_stream)
        first = np.array([-totals["linear_impulse_y"] - center[0] * totals["circulation"],
                          totals["linear_impulse_x"] - center[1] * totals["circulation"]])
        force[2] -= float(stream @ first) + 2 * self.viscosity * totals["circulation"]
        self.forces = force
        self._last_interval, self._interval = self._interval, 0.0

    def diagnostics(self, energy: bool = True) -> dict:
        """The vorticity diagnostics of both levels and the fitted body's force
        coefficients (energy NaN: the composite has no single streamfunction yet)."""
        return self._diagnostics(
            self.moments(), math.nan, self.released_ledger()["circulation"],
            self.diffusion.last_substeps if self.diffusion else 0,
            dict(zip(DIAGNOSTIC_NAMES, force_coefficients(self.forces, *self.reference))))

    def particle_count(self) -> int:
        return super().particle_count() + int(np.count_nonzero(self.polar.omega))

    def is_finite(self) -> bool:
        return super().is_finite() and bool(np.all(np.isfinite(self.polar.omega)))

    def vorticity_at(self, points) -> np.ndarray:
        """Both levels' vorticity at physical points (n, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        return super().vorticity_at(points) + self.polar.vorticity_at(points)

    def velocity_at(self, points) -> np.ndarray:
        """The composite solve's velocity at physical points (n, 2): the annulus' within
        it, the lattice's beyond (points inside the body get the wall's)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        kept = self._geometry, self._warm       # the stepping's, left as they were
        p = self.level.to_index_units(points)
        extra = (int(np.floor(p[:, 0].min())) - 4, int(np.floor(p[:, 1].min())) - 4,
                 int(np.ceil(p[:, 0].max())) + 5, int(np.ceil(p[:, 1].max())) + 5)
        box = self.support_box(extra)
        self.stream_at(self.clock.time)
        self._displace([])
        annulus, (u, v), _ = self._solve(box, self._cartesian_box(box), self.polar.omega,
                                         self.polar.particles())
        out = np.empty((len(points), 2))
        inside = self.polar.holds(points)
        readable = self.polar.clamped(points[inside])
        for k in (0, 1):
            out[inside, k] = self.polar.interpolate(annulus[..., k], readable)
        g = self._box_geometry(box)
        far = ~inside
        if far.any():
            out[far, 0] = interpolate_points(g["region"], u, points[far])
            out[far, 1] = interpolate_points(g["region"], v, points[far])
        self._geometry, self._warm = kept
        return out

    def export_grids(self) -> list:
        """The uniform level's grid and the polar lattice (suffix ``_polar``)."""
        grid = PolarGrid(self.polar)
        return super().export_grids() + [ExportGrid(
            "_polar", grid, lambda: (0, 0, *grid.shape),
            lambda box: self.polar.omega[box[0]:box[0] + box[2], box[1]:box[1] + box[3]])]

    def fitted_vorticity(self) -> list:
        """[(x, y, omega)] of the polar level (closed in theta), for figures."""
        nodes, omega = self.polar.nodes, self.polar.omega
        closed = np.concatenate([nodes, nodes[:, :1]], axis=1)
        return [(closed[..., 0], closed[..., 1], np.concatenate([omega, omega[:, :1]], axis=1))]

    def particles(self):
        """Both levels' particles: (positions (n, 2), circulations (n,))."""
        positions, gamma = super().particles()
        held = self.polar.omega != 0
        return (np.concatenate([positions, self.polar.nodes[held]]),
                np.concatenate([gamma, (self.polar.omega * self.polar.volumes)[held]]))

    def streamfunction_energy(self) -> float:
        return math.nan

    # -- state ------------------------------------------------------------------------------
    def state(self) -> dict:
        """The uniform level's state; the polar level's vorticity, ledger and force
        history; the last solve's box and Schwarz data (its warm start, so that a
        resumed run is the uninterrupted one)."""
        state = super().state()
        if self._warm is not None:
            state["schwarz"] = {"box": np.array(self._geometry[0]),
                                "psi_annulus": self._warm.streamfunctions[0],
                                "psi_lattice": self._warm.streamfunctions[1],
                                "data_annulus": self._warm.interface[0],
                                "data_lattice": self._warm.interface[1]}
        state["polar"] = {"omega": self.polar.omega, "released": self.polar.released,
                          "time": self.polar.time, "steps": self.polar.steps,
                          "impulse": (np.full(3, math.nan) if self._impulse.previous is None
                                      else self._impulse.previous),
                          "forces": self.forces,
                          "intervals": np.array([self._interval, self._last_interval])}
        return state

    def restore(self, state: dict) -> None:
        """Take the state :meth:`state` gave (SceneError when a lattice differs)."""
        super().restore(state)
        polar = state["polar"]
        omega = np.array(polar["omega"], dtype=float)
        if omega.shape != self.polar.omega.shape:
            raise SceneError(f"holds a polar lattice of shape {omega.shape}, not the "
                             f"{self.polar.omega.shape} its scene builds.")
        self.polar.omega = omega
        self.polar.released = float(polar["released"])
        self.polar.time, self.polar.steps = float(polar["time"]), int(polar["steps"])
        previous = np.array(polar["impulse"], dtype=float)
        self._impulse.previous = None if np.isnan(previous).all() else previous
        self.forces = np.array(polar["forces"], dtype=float)
        self._interval, self._last_interval = (float(v) for v in polar["intervals"])
        self._geometry = self._warm = self._resumed = None
        if "schwarz" in state:
            warm = state["schwarz"]
            self._resumed = (tuple(int(v) for v in warm["box"]), SchwarzResult(
                [np.array(warm["psi_annulus"]), np.array(warm["psi_lattice"])], [], True,
                [np.array(warm["data_annulus"]), np.array(warm["data_lattice"])]))


def spreading_matrix(sources: np.ndarray, h: float, kernel, targets: np.ndarray,
                     volumes: np.ndarray, conserve: bool) -> sparse.csr_matrix:
    """(targets, sources) weights that give finer scattered nodes (``targets``, of
    ``volumes``) the circulation of particles of a lattice of spacing ``h`` (at
    ``sources``) with the particles' own kernel, w_ip = W(x_i - x_p) v_i / h^2: the
    targets' vorticity is the lattice's interpolated by its kernel. With ``conserve``
    each column is divided by its sum, so that every particle's circulation arrives
    whole (where the targets do not cover its stencil, at a wall, the rest goes onto
    those that do; a particle whose stencil holds no target goes to the nearest)."""
    tree = cKDTree(targets)
    pairs = cKDTree(sources).query_ball_tree(tree, kernel.support * h * np.sqrt(2))
    columns = np.repeat(np.arange(len(sources)), [len(p) for p in pairs])
    rows = np.fromiter((i for p in pairs for i in p), dtype=np.int64, count=len(columns))
    offset = (targets[rows] - sources[columns]) / h
    weights = (kernel.weight_numpy(offset[:, 0]) * kernel.weight_numpy(offset[:, 1])
               * volumes[rows] / h**2)
    if conserve:
        totals = np.bincount(columns, weights, len(sources))
        lonely = np.abs(totals) < 1e-3      # a whole stencil sums to about 1
        keep = ~lonely[columns]
        rows, columns = rows[keep], columns[keep]
        weights = weights[keep] / totals[columns]
        missing = np.nonzero(lonely)[0]
        rows = np.concatenate([rows, tree.query(sources[missing])[1]])
        columns = np.concatenate([columns, missing])
        weights = np.concatenate([weights, np.ones(len(missing))])
    return sparse.csr_matrix((weights, (rows, columns)), shape=(len(targets), len(sources)))
