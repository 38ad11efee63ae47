"""The velocity around a circular body (an annulus on the wall, a lattice outside a circle)
against exact solutions: a Gaussian vortex beside a cylinder at rest (its image system by
the circle theorem) and potential flows past a moving cylinder."""

import numpy as np
import pytest

from taichi_mr.errors import SceneError
from taichi_mr.lattice.mapping import Polar
from taichi_mr.velocity.body_fitted import AroundCircle, predicted_rate
from taichi_mr.velocity.schwarz import Annulus, Region, geometric_rate

WALL, CIRCLE, OUTER = 0.5, 0.7, 1.0
VORTEX, GAMMA, CORE = 1.0 + 0.45j, 1.0, 0.1      # 6 cores from the wall: exp(-36) there
LATTICE = Region(1 / 40, (-2.0, -1.8), (181, 169))


def _gaussian(x, y):
    r2 = (x - VORTEX.real) ** 2 + (y - VORTEX.imag) ** 2
    return GAMMA / (np.pi * CORE**2) * np.exp(-r2 / CORE**2)


def _point_vortices(targets, sources, strengths):
    """u + i v at complex ``targets`` of point vortices (counter-clockwise positive)."""
    out = np.zeros(len(targets), dtype=complex)
    for k in range(0, len(targets), 2000):
        d = targets[k:k + 2000, None] - sources[None, :]
        out[k:k + 2000] = (1j * strengths / (2 * np.pi * np.conj(d))).sum(axis=1)
    return out


def _exact_vortex(points):
    """u + i v of the Gaussian outside the cylinder at rest, with no circulation at
    infinity: the vortex's own closed-form velocity plus its image, the circle theorem's
    vortex -omega dA at R^2 / conj(z') for each element, summed on a fine lattice of the
    Gaussian (spectrally accurate at a quarter core: the images lie inside the
    cylinder, the points outside)."""
    z = points[:, 0] + 1j * points[:, 1]
    d = z - VORTEX
    r2 = np.abs(d) ** 2
    own = 1j * d * GAMMA * (1 - np.exp(-r2 / CORE**2)) / (2 * np.pi * r2)
    step = CORE / 4
    s = np.arange(-6 * CORE, 6 * CORE + step / 2, step)
    qx, qy = np.meshgrid(VORTEX.real + s, VORTEX.imag + s, indexing="ij")
    q = (qx + 1j * qy).ravel()
    return own + _point_vortices(z, WALL**2 / np.conj(q), -_gaussian(qx, qy).ravel() * step**2)


def _annulus(n: int, logarithmic: bool) -> Annulus:
    return Annulus(Polar((0.0, 0.0), WALL, OUTER, logarithmic=logarithmic), (n + 1, 8 * n))


def _lattice_points(low: float, high: float):
    """The lattice's nodes with low < r < high, and their mask."""
    X, Y = np.meshgrid(LATTICE.x, LATTICE.y, indexing="ij")
    r = np.hypot(X, Y)
    mask = (r > low) & (r < high)
    return np.stack([X[mask], Y[mask]], axis=1), mask


def _errors(velocities, points, exact, scale):
    """max |u - u_exact| relative to ``scale`` over each of the paired arrays."""
    return [np.abs((u + 1j * v).ravel()[m] - e).max() / scale
            for (u, v), m, e in zip(velocities, points, exact)]


def _vortex_run(n: int, logarithmic: bool, inside=None):
    annulus = _annulus(n, logarithmic)
    nodes = annulus.nodes(np.ones(annulus.shape, dtype=bool))
    X, Y = np.meshgrid(LATTICE.x, LATTICE.y, indexing="ij")
    omega = _gaussian(X, Y) + (0.0 if inside is None else inside(X, Y))
    solver = AroundCircle(annulus, LATTICE, CIRCLE)
    on_annulus, on_lattice, result = solver.solve(
        _gaussian(nodes[:, 0], nodes[:, 1]).reshape(annulus.shape), omega)
    return annulus, nodes, on_annulus, on_lattice, result


@pytest.mark.parametrize("logarithmic", [False, True], ids=["uniform-r", "log-polar"])
def test_a_vortex_beside_a_cylinder_converges_at_second_order(logarithmic):
    sizes = [16, 32, 64]
    points, mask = _lattice_points(CIRCLE + 2 * LATTICE.h, 1.9)
    errors = []
    for n in sizes:
        annulus, nodes, on_annulus, on_lattice, result = _vortex_run(n, logarithmic)
        exact = [_exact_vortex(nodes), _exact_vortex(points)]
        scale = np.abs(exact[0]).max()
        errors.append(_errors([on_annulus, on_lattice], [slice(None), mask.ravel()], exact,
                              scale))
        u, v = on_annulus
        c, s = np.cos(annulus.angles), np.sin(annulus.angles)
        assert np.abs(u[0] * c + v[0] * s).max() < 1e-14       # no flow through the wall
        wall_circulation = np.mean(-u[0] * s + v[0] * c) * 2 * np.pi * WALL
        assert abs(wall_circulation + GAMMA) < 1e-3 * (32 / n) ** 2   # Kelvin: 0 at infinity
    errors = np.array(errors)
    rates = -np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    print(f"{'log-polar' if logarithmic else 'uniform r'}: annulus {errors[:, 0]}, lattice "
          f"{errors[:, 1]}, orders {rates.round(2)}")
    assert np.all((1.7 < rates) & (rates < 2.3))
    assert errors[-1].max() < 2e-3


def test_the_iteration_contracts_at_the_predicted_rate():
    *_, result = _vortex_run(32, False)
    measured = geometric_rate(result.residuals, skip=20)
    predicted = predicted_rate(WALL, CIRCLE, OUTER)
    print(f"contraction {measured:.4f}, predicted {predicted:.4f} (mode 0)")
    assert result.converged and abs(measured / predicted - 1) < 0.02


def test_what_the_lattice_holds_inside_the_circle_changes_nothing_outside():
    def inside(x, y):
        return 3.0 * np.exp(-((x - 0.1) ** 2 + y**2) / 0.1**2) / (np.pi * 0.1**2)

    _, _, plain_annulus, plain_lattice, _ = _vortex_run(32, True)
    _, _, filled_annulus, filled_lattice, _ = _vortex_run(32, True, inside)
    _, mask = _lattice_points(CIRCLE, np.inf)
    scale = np.abs(plain_annulus[0]).max()
    for plain, filled, where in ((plain_annulus, filled_annulus, slice(None)),
                                 (plain_lattice, filled_lattice, mask)):
        for a, b in zip(plain, filled):
            # to the sixth-order interpolation of the lattice's potential onto the circle
            assert np.abs(a[where] - b[where]).max() < 3e-7 * scale


def _potential_exact(points, stream: complex, body: complex, circulation: float):
    """u + i v of the flow past a cylinder at the origin moving at ``body`` in a stream
    ``stream`` (complex velocities) with ``circulation`` about it: the conjugate of
    u - i v = conj(U) + (U_b - U) R^2 / z^2 - i Gamma / (2 pi z) (Milne-Thomson)."""
    z = points[:, 0] + 1j * points[:, 1]
    w = (np.conj(stream) + (body - stream) * WALL**2 / z**2
         - 1j * circulation / (2 * np.pi * z))
    return np.conj(w)


@pytest.mark.parametrize("stream, body, circulation", [
    (1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (0.3 - 0.2j, 0.5 + 0.1j, 0.7)],
    ids=["at-rest", "with-the-stream", "moving-with-circulation"])
def test_potential_flow_past_a_moving_cylinder(stream, body, circulation):
    annulus = _annulus(64, True)
    solver = AroundCircle(annulus, LATTICE, CIRCLE, circulation=circulation,
                          free_stream=(np.real(stream), np.imag(stream)),
                          body_velocity=(np.real(body), np.imag(body)))
    on_annulus, on_lattice, _ = solver.solve(np.zeros(annulus.shape), np.zeros(LATTICE.shape))
    nodes = annulus.nodes(np.ones(annulus.shape, dtype=bool))
    points, mask = _lattice_points(CIRCLE + 2 * LATTICE.h, 1.7)
    exact = [_potential_exact(p, complex(stream), complex(body), circulation)
             for p in (nodes, points)]
    errors = _errors([on_annulus, on_lattice], [slice(None), mask.ravel()], exact,
                     np.abs(exact[0]).max())
    print(f"potential flow: annulus {errors[0]:.2e}, lattice {errors[1]:.2e}")
    assert max(errors) < 1e-6


def test_a_circle_outside_the_annulus_or_too_narrow_an_overlap_is_refused():
    annulus = _annulus(16, False)
    for circle in (0.4, 0.99):
        with pytest.raises(SceneError, match="must lie between the wall"):
            AroundCircle(annulus, LATTICE, circle)
    solver = AroundCircle(annulus, LATTICE, CIRCLE, min_overlap=0.35)
    with pytest.raises(SceneError, match="not wider than the required"):
        solver.solve(np.zeros(annulus.shape), np.zeros(LATTICE.shape))
