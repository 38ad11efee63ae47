"""A remeshed Lagrangian particle method for viscous Burgers in the reference space of an AGM.

u_t + u u_x = nu u_xx on [lo, hi] with u(lo) = u(hi) = 0. Particles carry u and move
with it, dx_p/dt = u_p, du_p/dt = nu u_xx (Lagrangian form). At the start of a step
they sit on the uniform reference lattice x_hat_i = lo + i h_hat (i = 1 .. N-1; the
wall nodes i = 0, N hold u = 0) of an :class:`~taichi_mr.multiresolution.adaptive_map.
AdaptiveMap` x = F(x_hat, t); their physical volumes are v_i = h_hat F'(x_hat_i). One
step of length dt (Strang splitting):

1. node velocities V of the map (Eq. 33, :class:`MapAdaptation`); if the moved map
   mu + dt V would break the :class:`MapGuard`, the particles are first remeshed onto a
   fresh equidistributed map (a re-initialisation, logged and counted);
2. diffusion over dt/2 on the current map (:class:`MappedPSE`);
3. advection: with u_p frozen the particles move on straight lines in x, which in
   reference space is d x_hat/dt = (u_p - dF/dt) / F' on the moving map (RK4); the
   volume of particle p becomes v_p (1 + dt u_x), i.e. its strength
   Gamma_p = h_hat u_p (F'_p + dt (D u)_p) with D the fourth-order central difference in
   x_hat; then Gamma is remeshed (M'4 or M'6) onto the lattice of the moved map and
   u_i = Gamma_i / (h_hat F'(x_hat_i));
4. diffusion over dt/2 on the moved map.

Walls: u is extended beyond each wall by odd images (u_-i = -u_i), which matches
u = 0 and u_xx = 0 there (Burgers gives nu u_xx = u_t + u u_x = 0 at a wall). Every
piece changes sum_i v_i u_i (the discrete integral of u) only through terms that
involve the walls; those are computed from the wall entries alone and summed in
:attr:`BurgersAGM.boundary_flux`, so circulation() - boundary_flux is constant to
round-off (remeshing, re-initialisation and map motion conserve it exactly). With the
identity map and V = 0 (``adaptation=None``) this is the uniform particle method.
"""

import logging
import math
from typing import Callable, Optional

import numpy as np

from ..errors import NumericalError, SceneError
from ..kernels.remeshing import get_remesh_kernel
from ..stepping.runge_kutta import get_runge_kutta
from ..stepping.timestep import check_lagrangian_cfl, diffusion_substeps
from .adaptive_map import AdaptiveMap, MapAdaptation, MapGuard

log = logging.getLogger(__name__)

#: Basdevant et al. (1986): max |u_x| of u(x, 0) = -sin(pi x), nu = 0.01/pi at t = 1.6037/pi.
BASDEVANT_MAX_SLOPE = 152.00516
BASDEVANT_TIME = 1.6037 / math.pi
BASDEVANT_VISCOSITY = 0.01 / math.pi


def odd_extension(interior, pad: int):
    """Node values 0..N with ``pad`` odd images beyond each wall: index k -> k + pad."""
    full = np.concatenate([[0.0], interior, [0.0]])
    return np.concatenate([-full[pad:0:-1], full, -full[-2:-pad - 2:-1]])


def central_weights(order: int):
    """c_1..c_K (K = order / 2) of the central first difference sum_k c_k (u_i+k - u_i-k)."""
    if order not in (2, 4, 6, 8):
        raise SceneError(f"a central difference order must be 2, 4, 6 or 8, not {order!r}.")
    k = np.arange(1, order // 2 + 1, dtype=float)
    moments = np.vstack([2 * k ** (2 * m - 1) for m in range(1, order // 2 + 1)])
    target = np.zeros(order // 2)
    target[0] = 1.0
    return np.linalg.solve(moments, target)


def central_difference(interior, spacing: float, order: int = 4, walls: bool = False):
    """Central d/dx_hat of the given order at the interior nodes (and the wall nodes
    too with ``walls``), odd images beyond walls."""
    c = central_weights(order)
    r, n = len(c), len(interior) + 1
    e = odd_extension(interior, r)            # node k at e[k + r]
    i = (np.arange(0, n + 1) if walls else np.arange(1, n)) + r
    return sum(ck * (e[i + k] - e[i - k]) for k, ck in enumerate(c, start=1)) / spacing


def central_difference_wall_term(interior, order: int = 4) -> float:
    """h_hat u^T D u for the difference D above: only the odd images contribute.

    D is skew-symmetric but for its image entries: a node i < k near the left wall sees
    u_i-k = -u_k-i, a node i > N - k near the right wall u_i+k = -u_2N-i-k, so
    h_hat u^T D u = sum_k c_k (sum_{i=1}^{k-1} u_i u_k-i - sum_{i=N-k+1}^{N-1} u_i u_2N-i-k).
    """
    u = np.asarray(interior, dtype=float)          # u[j] is node j + 1
    total = 0.0
    for k, ck in enumerate(central_weights(order), start=1):
        left = u[: k - 1]
        total += ck * (np.dot(left, left[::-1]) - np.dot(u[::-1][: k - 1], u[::-1][: k - 1][::-1]))
    return float(total)


def remesh_with_walls(s, strengths, cells: int, kernel):
    """Strengths Gamma at node coordinates s (in (0, N)) remeshed onto the nodes 1..N-1.

    Odd images beyond both walls: node i receives R_i - R_-i - R_2N-i, where R is the
    plain remesh onto the unbounded lattice. Returns (node strengths, change), the
    change of the total being -(R_0 + R_N + 2 sum_{i<0} R_i + 2 sum_{i>N} R_i).
    """
    support = kernel.support
    extended = np.zeros(cells + 1 + 2 * support)
    base = np.floor(s).astype(int)
    for offset in range(1 - support, support + 1):
        node = base + offset
        np.add.at(extended, node + support, strengths * kernel.weight_numpy(s - node))
    left, right = extended[:support], extended[cells + support + 1:]
    nodes = extended[support:cells + support + 1].copy()        # R_0 .. R_N
    nodes[1:support + 1] -= left[::-1]
    nodes[cells - support:cells] -= right[::-1]
    change = -(nodes[0] + nodes[-1] + 2 * left.sum() + 2 * right.sum())
    return nodes[1:-1], change


class MappedPSE:
    """1D PSE on a mapped lattice (seed Eq. 31 with d = 1), conservative, with odd walls.

    In 1D, Delta u = J d_hat(J d_hat u) with the seed's J = 1 / F' (Eq. 30, b = J), and
    Eq. 31 on the lattice reads

        du_p/dt = (nu / h_hat^2) J_p sum_{0 < |k| <= K} w_k J((x_hat_p + x_hat_p+k) / 2) (u_p+k - u_p).

    The kernel is the lattice one: the weights w_k = w_-k solve the moment conditions
    sum_k w_k k^2 = 2 and sum_k w_k k^2m = 0 for m = 2..K (K = order / 2), which are the
    weights of the central difference Laplacian of that order. Expanding J(x + z/2) and
    u(x + z) - u(x) in z, every term of degree 2m in z carries the moment of degree 2m,
    so the operator is of order 2K for a smooth J. On a cubic-spline map F is only C2
    (J is C1), and near the map knots the fourth-order stencil falls to first order in
    the max norm (measured in docs/agm.md); the second-order one keeps its order. The
    pair weight is symmetric and
    v_p = h_hat / J_p, so sum_p v_p du_p/dt is the sum over pairs with one node at or
    beyond a wall: :meth:`rate` returns it as the wall flux.
    """

    def __init__(self, cells: int, spacing: float, viscosity: float, order: int = 4):
        if order not in (2, 4, 6):
            raise SceneError(f"the mapped PSE order must be 2, 4 or 6, not {order!r}.")
        self.cells, self.spacing, self.viscosity = cells, spacing, float(viscosity)
        self.reach = order // 2
        k = np.arange(1, self.reach + 1, dtype=float)
        moments = np.vstack([k ** (2 * m) for m in range(1, self.reach + 1)])
        target = np.zeros(self.reach)
        target[0] = 1.0                         # sum over +-k: 2 sum_k w_k k^2 = 2
        self.weights = np.linalg.solve(moments, target)
        self.stepper = get_runge_kutta("rk4")
        self.bound = self.stepper.stability_bound()

    def setup(self, amap: AdaptiveMap):
        """Tabulate J = 1/F' at the nodes 0..N and on the half lattice beyond the walls."""
        lo, hi = amap.bounds[0]
        r, n = self.reach, self.cells
        half = lo + np.arange(-r, 2 * n + r + 1) * 0.5 * self.spacing
        folded = np.where(half < lo, 2 * lo - half, np.where(half > hi, 2 * hi - half, half))
        self.half_j = 1.0 / amap.jacobian(folded[:, None])[:, 0, 0]   # index m -> m + r
        self.node_j = self.half_j[r:2 * n + r + 1:2]
        nodes = np.arange(1, n)
        row = sum(abs(w) * self.half_j[2 * nodes + sign * k + r]
                  for k, w in zip(range(1, r + 1), self.weights) for sign in (1, -1))
        scale = self.viscosity / self.spacing**2
        self.max_rate = float(2 * scale * (self.node_j[1:-1] * row).max())   # Gershgorin

    def rate(self, interior):
        """(du/dt at the interior nodes, sum_p v_p du_p/dt = the wall flux)."""
        n, r = self.cells, self.reach
        e = odd_extension(interior, r)            # node k at e[k + r]
        nodes = np.arange(1, n)
        total = np.zeros(n - 1)
        flux = 0.0
        for k, w in zip(range(1, r + 1), self.weights):
            for sign in (1, -1):
                q = nodes + sign * k
                pair = w * self.half_j[2 * nodes + sign * k + r] * (e[q + r] - interior)
                total += pair
                outside = (q <= 0) | (q >= n)
                flux += pair[outside].sum()
        scale = self.viscosity / self.spacing**2
        return scale * self.node_j[1:-1] * total, scale * self.spacing * flux

    def step(self, interior, dt: float):
        """(u diffused over dt, the wall flux integrated over dt) with explicit RK4."""
        steps = diffusion_substeps(dt, self.max_rate, self.bound)
        state = np.concatenate([interior, [0.0]])

        def f(t, y):
            du, flux = self.rate(y[:-1])
            return np.concatenate([du, [flux]])

        out = self.stepper.integrate(f, state, 0.0, dt, steps)
        return out[:-1], float(out[-1])


class BurgersAGM:
    """Viscous Burgers by remeshed particles on an adaptive global map (see module doc).

    ``particles`` moving particles (N = particles + 1 reference cells); ``initial`` u0(x)
    (vectorised); ``map_cells`` the map lattice; ``adaptation`` a :class:`MapAdaptation`
    or None for the identity map (the uniform particle method); ``guard`` the
    :class:`MapGuard`; ``remesh_kernel`` a registered kernel name; ``cfl`` C in
    dt = C / max(|u_x|, |d_hat w|), w the reference velocity.
    """

    def __init__(self, particles: int, initial: Callable, viscosity: float = BASDEVANT_VISCOSITY,
                 domain=(-1.0, 1.0), map_cells: int = 16,
                 adaptation: Optional[MapAdaptation] = None, guard: MapGuard = MapGuard(),
                 remesh_kernel: str = "mp6", cfl: float = 0.25, diffusion_order: int = 4):
        lo, hi = (float(v) for v in domain)
        if not (isinstance(particles, int) and particles >= 8):
            raise SceneError(f"the Burgers solver needs at least 8 particles, not {particles!r}.")
        if not (math.isfinite(cfl) and 0 < cfl < 1):
            raise SceneError(f"the Lagrangian CFL number must lie in (0, 1), not {cfl!r}.")
        if not (math.isfinite(viscosity) and viscosity >= 0):
            raise SceneError(f"the viscosity must be >= 0, not {viscosity!r}.")
        self.cells = particles + 1
        self.spacing = (hi - lo) / self.cells
        if map_cells * 2 > self.cells:
            raise SceneError(
                f"the map lattice ({map_cells} cells) must be coarser than the particles: "
                f"at least 2 particle cells per map cell ({self.cells} here).")
        self.kernel = get_remesh_kernel(remesh_kernel)
        self.adaptation, self.guard, self.cfl = adaptation, guard, float(cfl)
        self.diffusion = MappedPSE(self.cells, self.spacing, viscosity, diffusion_order)
        self.reference = lo + np.arange(self.cells + 1) * self.spacing     # nodes 0..N
        self.time, self.steps, self.reinitialisations = 0.0, 0, 0
        self.boundary_flux = 0.0
        self._plan = None       # node velocities, dt and moved map of the next step
        identity = AdaptiveMap([(lo, hi)], [map_cells])
        if adaptation is None:
            self.map = identity
        else:
            self.map = adaptation.equidistributed(identity, self._initial_monitor(initial))
        self.u = np.asarray(initial(self.physical()[1:-1]), dtype=float)
        self.set_map(self.map)
        if adaptation is not None:
            self._check_start()

    # -- state ------------------------------------------------------------------
    @property
    def particles(self) -> int:
        """Number of moving particles (interior nodes)."""
        return self.cells - 1

    def physical(self):
        """Physical positions F(x_hat_i) of the nodes 0..N (walls included)."""
        return self.map.forward(self.reference[:, None])[:, 0]

    def nodal(self):
        """u at the nodes 0..N (zero on the walls)."""
        return np.concatenate([[0.0], self.u, [0.0]])

    def volumes(self):
        """Physical particle volumes v_i = h_hat F'(x_hat_i), interior nodes."""
        return self.spacing * self.jac[1:-1]

    def circulation(self) -> float:
        """sum_i v_i u_i: the discrete integral of u."""
        return float(np.dot(self.volumes(), self.u))

    def slope(self):
        """Physical u_x at the interior nodes (fourth order)."""
        return central_difference(self.u, self.spacing) / self.jac[1:-1]

    def max_slope(self) -> float:
        """max |u_x| over the nodes, from the eighth-order central difference."""
        return float(np.abs(central_difference(self.u, self.spacing, 8) / self.jac[1:-1]).max())

    def velocity_at(self, x):
        """u at physical points x (n,) of the interval: the remeshing kernel's
        interpolation of the nodes in x_hat, with the odd images beyond the walls."""
        x = np.asarray(x, dtype=float).ravel()
        lo, hi = self.map.bounds[0]
        if not np.all((x >= lo) & (x <= hi)):
            raise SceneError(f"Burgers velocities are defined on [{lo:g}, {hi:g}] only.")
        s = (self.map.inverse(x) - self.reference[0]) / self.spacing
        reach = self.kernel.support
        extended = odd_extension(self.u, reach)           # node k at extended[k + reach]
        base = np.floor(s).astype(int)
        out = np.zeros_like(s)
        for offset in range(1 - reach, reach + 1):
            node = base + offset
            out += extended[node + reach] * self.kernel.weight_numpy(s - node)
        return out

    def set_map(self, amap: AdaptiveMap):
        """Place the particles under the map ``amap`` (its Jacobian, the diffusion)."""
        self.map = amap
        self.jac = amap.jacobian(self.reference[:, None])[:, 0, 0]
        self.diffusion.setup(amap)

    # -- adaptation -------------------------------------------------------------
    def _monitor_state(self, u_interior):
        """(x, u, M) at the nodes 0..N for the current map."""
        ux = central_difference(u_interior, self.spacing) / self.jac[1:-1]
        uxx = central_difference(ux, self.spacing) / self.jac[1:-1]
        wall = np.zeros(1)
        monitor = self.adaptation.monitor_values(np.concatenate([ux[:1], ux, ux[-1:]]),
                                                 np.concatenate([wall, uxx, wall]))
        return self.physical(), np.concatenate([wall, u_interior, wall]), monitor

    def _initial_monitor(self, initial):
        def monitor_at(x):
            u = initial(x)
            ux = np.gradient(u, x)
            return self.adaptation.monitor_values(ux, np.gradient(ux, x))
        return monitor_at

    def _node_velocity(self):
        if self.adaptation is None:
            return np.zeros_like(self.map.coefficients)
        return self.adaptation.node_velocity(self.map, *self._monitor_state(self.u))

    def _rate(self, node_velocity) -> float:
        """max(|u_x|, |d_hat w|): the rate of strain of the particles and of the map
        moving with node velocities ``node_velocity``."""
        xh = self.reference[1:-1, None]
        w = self.map.reference_velocity(xh, self.u[:, None], node_velocity)[:, 0]
        return max(np.abs(self.slope()).max(),
                   np.abs(central_difference(w, self.spacing)).max(), 1e-12)

    @property
    def max_step(self) -> float:
        """The longest step: tau / 2 on an adaptive map, else unbounded."""
        return math.inf if self.adaptation is None else 0.5 * self.adaptation.relaxation_time

    def _time_step(self, rate: float, until: float, fixed: Optional[float] = None) -> float:
        """C / rate (at most :attr:`max_step`), or the ``fixed`` step (refused above the
        Lagrangian CFL limit), not past ``until``."""
        if fixed is not None:
            check_lagrangian_cfl(fixed, rate, self.steps, self.time)
            dt = fixed
        else:
            dt = min(self.cfl / rate, self.max_step)
        remaining = until - self.time
        return remaining if dt >= remaining * (1 - 1e-12) else dt

    def _check_start(self):
        if self.adaptation.max_ratio >= self.guard.max_stretch:
            raise SceneError(
                f"adaptation max_ratio {self.adaptation.max_ratio:g} must be below the guard's "
                f"max_stretch {self.guard.max_stretch:g}, or a fresh map would break the guard.")
        velocity = self._node_velocity()
        dt = self._time_step(self._rate(velocity), math.inf)
        why = (self.guard.violation(self.map, self.reference)
               or self.guard.violation(self.map.moved(velocity, dt), self.reference))
        if why is not None:
            raise SceneError(f"the adaptation parameters break the map guard at the start "
                             f"(first step dt = {dt:.3g}): {why}.")

    def reinitialise(self):
        """Remesh the particles onto a fresh equidistributed map (conservative)."""
        x, u, monitor = self._monitor_state(self.u)
        fresh = self.adaptation.equidistributed(self.map, lambda xs: np.interp(xs, x, monitor))
        why = self.guard.violation(fresh, self.reference)
        if why is not None:
            raise NumericalError(f"a fresh equidistributed map breaks the guard ({why}); "
                                 "lower adaptation.max_ratio or relax the guard.")
        strengths = self.spacing * self.jac[1:-1] * self.u
        s = (fresh.inverse(x[1:-1]) - self.reference[0]) / self.spacing
        self.set_map(fresh)
        self._remesh(s, strengths)
        self.reinitialisations += 1
        log.info("AGM map re-initialised at t = %.6g (step %d), #%d", self.time, self.steps,
                 self.reinitialisations)

    def _remesh(self, s, strengths):
        nodes, change = remesh_with_walls(s, strengths, self.cells, self.kernel)
        self.boundary_flux += change
        self.u = nodes / (self.spacing * self.jac[1:-1])

    # -- stepping -----------------------------------------------------------------
    def _diffuse(self, dt: float):
        self.u, flux = self.diffusion.step(self.u, dt)
        self.boundary_flux += flux

    def prepare(self, fixed: Optional[float] = None, until: float = math.inf) -> float:
        """Choose the map's node velocities for the next step and return the rate that
        bounds it (see :meth:`_rate`). When the map, moved over the step it would take
        (``fixed``, or the CFL step, not past ``until``), breaks the guard, the map is
        re-initialised first; when the fresh map would break it too, it is held (zero
        node velocities) for the step."""
        velocity = self._node_velocity()
        rate = self._rate(velocity)
        dt = self._time_step(rate, until, fixed)
        moved = self.map.moved(velocity, dt)
        why = self.guard.violation(moved, self.reference)
        if why is not None:
            log.info("AGM guard at t = %.6g: %s", self.time, why)
            self.reinitialise()
            velocity = self._node_velocity()
            rate = self._rate(velocity)
            dt = self._time_step(rate, until, fixed)
            moved = self.map.moved(velocity, dt)
            if self.guard.violation(moved, self.reference) is not None:
                velocity = np.zeros_like(velocity)      # hold the fresh map for this step
                rate = self._rate(velocity)
                dt, moved = None, self.map
        self._plan = (velocity, dt, moved)
        return rate

    def advance(self, dt: float) -> None:
        """The step of length dt that :meth:`prepare` planned: half a diffusion step,
        the push of particles and map, the remesh, half a diffusion step."""
        velocity, planned, moved = self._plan
        if planned is not None and dt != planned:
            moved = self.map.moved(velocity, dt)
        self._diffuse(0.5 * dt)
        strengths = self.spacing * self.u * (self.jac[1:-1]
                                             + dt * central_difference(self.u, self.spacing))
        self.boundary_flux += dt * central_difference_wall_term(self.u)
        xh = self.map.transport(self.reference[1:-1, None], self.u[:, None], velocity, dt)
        s = (xh[:, 0] - self.reference[0]) / self.spacing
        if not np.all((s > 0) & (s < self.cells)):
            raise NumericalError(f"a particle left the domain at t = {self.time:.6g}.")
        self.set_map(moved)
        self._remesh(s, strengths)
        self._diffuse(0.5 * dt)
        if not np.all(np.isfinite(self.u)):
            raise NumericalError(f"u became non-finite at t = {self.time:.6g}.")

    def step(self, until: float = math.inf, dt: Optional[float] = None) -> float:
        """Advance one step (not past ``until``; of length ``dt`` when given, else the
        CFL step); returns the dt taken."""
        fixed = dt
        dt = self._time_step(self.prepare(fixed, until), until, fixed)
        self.advance(dt)
        self.time = until if dt == until - self.time else self.time + dt
        self.steps += 1
        return dt

    def run(self, until: float):
        """Step until ``time`` reaches ``until``."""
        while self.time < until * (1 - 1e-14):
            self.step(until)
        return self
