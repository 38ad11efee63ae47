"""Overlapping Schwarz velocity solves: two rectangles side by side, and nested levels.

Side by side: the union [0, 2] x [0, 1] of two overlapping rectangles, Dirichlet psi on
the outer boundary from an exact solution. The iteration contracts by the factor rho of
the slowest discrete mode (``side_by_side_rate``), which falls as the overlap widens; the
additive iteration contracts by sqrt(rho); the converged iterate is the one-domain solve.

Nested: three levels (h, h/2, h/4), level 0 unbounded, with a broad vortex crossing the
patch edges and a narrow one (core 2 h, under-resolved on level 0) inside the finest
patch; the finest velocity must agree with one uniform free-space solve at h/4 of the
composite vorticity to 1e-6 relative in the max norm.

Polar: an annulus of a polar map about a Lamb-Oseen vortex (inner radius half the core)
inside a Cartesian background; the annulus' velocity converges to the exact one at the
second order of its radial differences.
"""

import numpy as np
import pytest
from scipy.special import exp1

from taichi_mr.errors import NumericalError, SceneError
from taichi_mr.velocity.dirichlet import DirichletSolver
from taichi_mr.velocity.freespace import FreeSpaceSolver
from taichi_mr.lattice.mapping import Polar
from taichi_mr.velocity.schwarz import (Annulus, AnnulusPatch, DirichletPatch, Level, Region,
                                        Subdomain, composite_vorticity, geometric_rate,
                                        schwarz_solve, side_by_side, side_by_side_rate,
                                        solve_nested)

N = 33                                   # nodes across the unit height: h = 1/32


def _exact(x, y, shift=0.0):
    return np.exp(-((x - 0.7 - shift) ** 2 + (y - 0.4) ** 2) / 0.1) + x * y


def _omega(x, y, shift=0.0):
    r2 = ((x - 0.7 - shift) ** 2 + (y - 0.4) ** 2) / 0.1
    return -np.exp(-r2) * (4 * r2 - 4) / 0.1


def _pair(overlap, shift=0.0, order=4):
    union = Region(1.0 / (N - 1), (0.0, 0.0), (2 * N - 1, N))
    X, Y = np.meshgrid(union.x, union.y, indexing="ij")
    return union, side_by_side(union, _omega(X, Y, shift), N - 1, overlap, order)


def _solve_pair(overlap, mode="multiplicative", tol=1e-12, shift=0.0, initial=None):
    union, subdomains = _pair(overlap, shift)
    result = schwarz_solve(subdomains, lambda x, y: _exact(x, y, shift), mode=mode, tol=tol,
                           max_iterations=300, initial=initial)
    return union, subdomains, result


@pytest.mark.parametrize("mode", ["multiplicative", "additive"])
def test_rate_matches_theory_and_improves_with_overlap(mode):
    rates = []
    for overlap in (2, 4, 8):
        union, _, result = _solve_pair(overlap, mode)
        rate = geometric_rate(result.residuals, skip=5)
        predicted = side_by_side_rate(union, N - 1, overlap)
        if mode == "additive":
            predicted = np.sqrt(predicted)
        print(f"{mode}, overlap {overlap} h: rate = {rate:.4f} (expected {predicted:.4f}), "
              f"{result.schwarz_iterations} iterations")
        assert result.converged and result.schwarz_residual <= 1e-12
        assert rate == pytest.approx(predicted, rel=2e-3)
        rates.append(rate)
    assert rates[0] > rates[1] > rates[2]
    assert rates[2] < 0.25 if mode == "multiplicative" else rates[2] < 0.5


def test_converged_iterate_is_the_one_domain_solve():
    union, subdomains, result = _solve_pair(4)
    X, Y = np.meshgrid(union.x, union.y, indexing="ij")
    whole = DirichletSolver(union.h, *union.shape).solve(_omega(X, Y), _exact(X, Y))
    for sub, psi in zip(subdomains, result.streamfunctions):
        i0 = int(round(sub.region.origin[0] / union.h))
        part = whole[i0:i0 + sub.region.shape[0]]
        assert np.abs(psi - part).max() < 1e-10 * np.abs(whole).max()
    # and the discretisation error is the fourth-order one of the Mehrstellen stencil
    assert np.abs(whole - _exact(X, Y)).max() < 1e-5


def test_warm_start_needs_fewer_iterations():
    _, _, previous = _solve_pair(8, tol=1e-8)
    _, _, cold = _solve_pair(8, tol=1e-8, shift=1e-3)
    _, _, warm = _solve_pair(8, tol=1e-8, shift=1e-3, initial=previous)
    print(f"tol 1e-8, overlap 8 h: cold {cold.schwarz_iterations}, "
          f"warm {warm.schwarz_iterations} iterations")
    assert warm.schwarz_iterations < cold.schwarz_iterations - 3
    for a, b in zip(warm.streamfunctions, cold.streamfunctions):
        assert np.abs(a - b).max() < 1e-7


def test_bad_decompositions_are_refused():
    union, subdomains = _pair(2)
    with pytest.raises(SceneError, match="narrower|not wider"):
        schwarz_solve(subdomains, _exact, min_overlap=3 * union.h)
    with pytest.raises(SceneError, match="do not cover"):
        schwarz_solve(subdomains)               # no outer data
    left, right = subdomains
    apart = Region(union.h, (1.5, 0.0), (17, N))
    far = DirichletPatch(apart, np.zeros(apart.shape))
    with pytest.raises(SceneError, match="overlaps no other"):
        schwarz_solve([left, type(right)(apart, far, "apart")], _exact)
    with pytest.raises(SceneError, match="mode"):
        schwarz_solve(subdomains, _exact, mode="simultaneous")


class _Amplifying(DirichletPatch):
    """A broken local solver: it answers -2 times the right streamfunction."""

    def solve(self, boundary):
        return -2.0 * super().solve(boundary)


def test_divergent_iteration_raises():
    union, (left, right) = _pair(2)
    right.local = _Amplifying(right.region, right.local.omega)
    with pytest.raises(NumericalError, match="diverges"):
        schwarz_solve([left, right], _exact, max_iterations=50)
    with pytest.raises(NumericalError, match="did not converge"):
        schwarz_solve(_pair(2)[1], _exact, max_iterations=5)


# --- nested levels -------------------------------------------------------------------

H0 = 0.05
BOXES = [(-2.5, 2.5), (-1.25, 1.25), (-0.5, 0.5)]
VORTICES = [(1.0, 0.0, 0.0, 0.4), (0.8, 0.1, -0.05, 0.1), (-0.5, -0.6, 0.5, 0.15)]


def _nested_omega(x, y):
    return sum(peak * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / core**2)
               for peak, cx, cy, core in VORTICES)


def _levels(boxes=BOXES):
    levels = []
    for n, (lo, hi) in enumerate(boxes):
        h = H0 / 2**n
        x = lo + h * np.arange(int(round((hi - lo) / h)) + 1)
        X, Y = np.meshgrid(x, x, indexing="ij")
        levels.append((h, (lo, lo), _nested_omega(X, Y)))
    return levels


@pytest.fixture(scope="module")
def uniform_velocity():
    """u, v of one free-space solve at h/4 of the composite vorticity, on the finest patch."""
    uniform, omega = composite_vorticity(_levels(), H0 / 4)
    solver = FreeSpaceSolver(uniform.h)
    work = solver.workspace(*uniform.shape)
    work[...] = omega
    u, v = solver.velocity(work, *uniform.shape)
    i0 = int(round((BOXES[2][0] - BOXES[0][0]) / uniform.h))
    inner = slice(i0, i0 + int(round((BOXES[2][1] - BOXES[2][0]) / uniform.h)) + 1)
    return u[inner, inner], v[inner, inner]


def _finest_error(uniform_velocity, levels=None, **options):
    velocities, result = solve_nested(levels or _levels(), **options)
    (u, v), (ur, vr) = velocities[-1], uniform_velocity
    scale = max(np.abs(ur).max(), np.abs(vr).max())
    return max(np.abs(u - ur).max(), np.abs(v - vr).max()) / scale, result


def test_nested_levels_agree_with_uniform_fine_solve(uniform_velocity):
    error, result = _finest_error(uniform_velocity)
    print(f"nested split solve: max relative velocity difference {error:.2e}, "
          f"{result.schwarz_iterations} iterations, residuals {result.residuals}")
    assert error < 1e-6
    # levels take data from their parent only: one coarse-to-fine sweep is exact
    assert result.converged and result.residuals[-1] == 0.0 and result.schwarz_iterations == 2


def _levels_with_halo(halo):
    """_levels() with each finer level's own vorticity over ``halo`` nodes beyond its patch."""
    levels = _levels()
    out = [levels[0]]
    for h, origin, omega in levels[1:]:
        x = origin[0] + h * (np.arange(omega.shape[0] + 2 * halo) - halo)
        X, Y = np.meshgrid(x, x, indexing="ij")
        out.append(Level(h, origin, _nested_omega(X, Y), halo))
    return out


def test_nested_levels_with_their_own_halo_agree_with_uniform_fine_solve(uniform_velocity):
    error, result = _finest_error(uniform_velocity, _levels_with_halo(48))
    assert error < 1e-6 and result.schwarz_iterations == 2
    with pytest.raises(SceneError, match="level 0 takes none"):
        solve_nested([Level(*_levels()[0], 2)])


def test_nested_plain_dirichlet_solves_fall_short(uniform_velocity):
    error, _ = _finest_error(uniform_velocity, patch_solver="mehrstellen")
    print(f"nested Mehrstellen solve: max relative velocity difference {error:.2e}")
    assert error > 1e-5


def test_nested_additive_needs_a_sweep_per_level(uniform_velocity):
    error, result = _finest_error(uniform_velocity, mode="additive")
    assert error < 1e-6 and result.schwarz_iterations == 4


PAIR = [(1.0, -1.2, 0.0, 0.15), (-0.7, 1.2, 0.3, 0.12)]
PAIR_PATCHES = [((-1.7, -0.5), 41), ((0.7, -0.2), 41)]     # (origin, nodes) at H0 / 2


def _pair_omega(x, y):
    return sum(peak * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / core**2)
               for peak, cx, cy, core in PAIR)


def _sampled(h, origin, nodes):
    x = origin[0] + h * np.arange(nodes)
    y = origin[1] + h * np.arange(nodes)
    X, Y = np.meshgrid(x, y, indexing="ij")
    return (h, origin, _pair_omega(X, Y))


def test_disjoint_patches_of_one_level_agree_with_uniform_fine_solve():
    """Two vortices far apart, each in its own patch of level 1 inside one level 0: the
    velocity on both patches equals one free-space solve at the patches' spacing of the
    same composite vorticity."""
    levels = [_sampled(H0, (-3.0, -3.0), 121),
              [_sampled(H0 / 2, origin, nodes) for origin, nodes in PAIR_PATCHES]]
    velocities, result = solve_nested(levels)
    assert len(velocities) == 2 and len(velocities[1]) == 2
    assert result.converged and result.schwarz_iterations == 2
    uniform, omega = composite_vorticity(levels, H0 / 2)
    solver = FreeSpaceSolver(uniform.h)
    work = solver.workspace(*uniform.shape)
    work[...] = omega
    u, v = solver.velocity(work, *uniform.shape)
    scale = max(np.abs(u).max(), np.abs(v).max())
    for (origin, nodes), (up, vp) in zip(PAIR_PATCHES, velocities[1]):
        i0, j0 = (int(round((o + 3.0) / uniform.h)) for o in origin)
        ur, vr = u[i0:i0 + nodes, j0:j0 + nodes], v[i0:i0 + nodes, j0:j0 + nodes]
        error = max(np.abs(up - ur).max(), np.abs(vp - vr).max()) / scale
        print(f"patch at {origin}: max relative velocity difference {error:.2e}")
        assert error < 1e-6
    with pytest.raises(SceneError, match="strictly inside a patch of level 0"):
        solve_nested([levels[0], [levels[1][0], _sampled(H0 / 2, (2.5, 2.5), 41)]])
    with pytest.raises(SceneError, match="level 0 is one unbounded patch"):
        solve_nested([[levels[0], levels[0]]])


def test_nested_bad_input_is_refused():
    levels = _levels()
    with pytest.raises(SceneError, match="edge of level 0"):
        solve_nested(_levels([(-1.0, 1.0), (-0.5, 0.5)]))
    with pytest.raises(SceneError, match="not a finer patch strictly inside"):
        solve_nested([levels[0], (H0 / 2, (2.0, 2.0), np.zeros((41, 41)))])
    with pytest.raises(SceneError, match="halo"):
        solve_nested(levels, halo=80)
    with pytest.raises(SceneError, match="not wider"):
        solve_nested(levels, min_overlap=1.0)
    with pytest.raises(SceneError, match="2D array"):
        solve_nested([(H0, (0.0, 0.0), np.zeros(5))])


# --- a polar annulus in a Cartesian background ----------------------------------------

CENTRE, CORE = np.array([0.1, -0.05]), 0.3       # Lamb-Oseen, circulation 1


def _lamb_oseen_psi(x, y):
    q = ((x - CENTRE[0]) ** 2 + (y - CENTRE[1]) ** 2) / CORE**2
    return -(np.log(q) + exp1(q)) / (4 * np.pi)


def _lamb_oseen_omega(x, y):
    return np.exp(-((x - CENTRE[0]) ** 2 + (y - CENTRE[1]) ** 2) / CORE**2) / (np.pi * CORE**2)


def _annulus_error(n: int):
    """(max |u - u_exact| / max |u_exact| on the annulus of n radial intervals, result)."""
    box = Region(1 / 32, (-2.0, -2.0), (129, 129))
    X, Y = np.meshgrid(box.x, box.y, indexing="ij")
    disc = Annulus(Polar(CENTRE, 0.5 * CORE, 3 * CORE), (n + 1, 4 * n))
    points = disc.nodes(np.ones(disc.shape, dtype=bool))
    omega = _lamb_oseen_omega(points[:, 0], points[:, 1]).reshape(disc.shape)
    subdomains = [Subdomain(box, DirichletPatch(box, _lamb_oseen_omega(X, Y)), "background"),
                  Subdomain(disc, AnnulusPatch(disc, omega), "disc")]
    result = schwarz_solve(subdomains, _lamb_oseen_psi, tol=1e-10)
    u, v = subdomains[1].local.velocity(result.streamfunctions[1])
    d = points - CENTRE
    r2 = (d**2).sum(axis=1)
    speed = (1 - np.exp(-r2 / CORE**2)) / (2 * np.pi * r2)
    exact = np.stack([-d[:, 1] * speed, d[:, 0] * speed], axis=1)
    error = max(np.abs(u.ravel() - exact[:, 0]).max(), np.abs(v.ravel() - exact[:, 1]).max())
    return error / np.abs(exact).max(), result


def test_polar_annulus_in_a_cartesian_background_converges_at_second_order():
    sizes = [16, 32, 64]
    errors, results = zip(*(_annulus_error(n) for n in sizes))
    rate = -np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    print(f"annulus velocity errors {', '.join(f'{e:.2e}' for e in errors)}: "
          f"rate = {rate:.2f} (expected 2)")
    assert 1.9 < rate < 2.1 and errors[-1] < 3e-4
    # the disc takes data from the background only: one sweep, then a confirming one
    assert all(r.converged and r.schwarz_iterations == 2 for r in results)

