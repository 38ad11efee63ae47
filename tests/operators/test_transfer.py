"""The P2M/M2P pair on a level: moments, an independent NumPy reference, adjointness.

P2M with a kernel that conserves moments 0..m conserves the circulation and the moments
of the vorticity up to order m; M2P reproduces lattice polynomials of degree <= m in
each variable; sum_n q_n f_n = sum_p w_p f(p). Periodic levels wrap indices.
"""

import numpy as np
import pytest

from taichi_mr.kernels.remeshing import REMESH_KERNELS
from taichi_mr.lattice import support
from taichi_mr.lattice.level import Level
from taichi_mr.operators.advection import displace
from taichi_mr.operators.transfer import (deposit_particles, interpolate_vorticity,
                                         transfer_kernels)

KERNELS = sorted(REMESH_KERNELS)
H = 0.05
N = 256
ORIGIN = (-6.4, -6.4)          # the lattice covers [-6.4, 6.35]^2


@pytest.fixture
def level():
    lattice = Level(H, ORIGIN, shape=(N, N))
    yield lattice
    lattice.close()


@pytest.fixture
def periodic_level():
    lattice = Level(H, (0.0, 0.0), shape=(64, 64), periodic=True)
    yield lattice
    lattice.close()


def _particles(count=400, seed=0, spread=4.0):
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-spread, spread, size=(count, 2)) + np.array([0.3, -0.2])
    circulations = rng.normal(0.2, 1.0, size=count) * H**2
    return positions, circulations


def _read_all(level):
    return support.read_dense(level, 0, 0, *level.shape)


def _node_coordinates(level):
    i = np.arange(level.shape[0])
    j = np.arange(level.shape[1])
    return level.node_positions(i[:, None], j[None, :])


def _numpy_stencils(kernel, level, positions):
    """Node indices (n, width, 1), (n, 1, width) and weights (n, width, width) of the
    tensor-product stencils of ``positions``, written again with NumPy (independent of
    Taichi); indices wrapped on a periodic level."""
    p = level.to_index_units(positions)
    base = np.floor(p).astype(int) - (kernel.support - 1)
    a = np.arange(kernel.width)
    wx = kernel.weight_numpy(p[:, :1] - (base[:, :1] + a))     # (n, width)
    wy = kernel.weight_numpy(p[:, 1:] - (base[:, 1:] + a))
    ii = base[:, 0, None, None] + a[None, :, None]
    jj = base[:, 1, None, None] + a[None, None, :]
    if level.periodic:
        ii, jj = ii % level.shape[0], jj % level.shape[1]
    return ii, jj, wx[:, :, None] * wy[:, None, :]


def _numpy_deposit(kernel, level, positions, circulations):
    """The tensor-product P2M formula in NumPy."""
    ii, jj, w = _numpy_stencils(kernel, level, positions)
    values = (circulations / level.h**2)[:, None, None] * w
    out = np.zeros(level.shape)
    np.add.at(out, (np.broadcast_to(ii, values.shape), np.broadcast_to(jj, values.shape)),
              values)
    return out


def _numpy_interpolate(kernel, level, field, points):
    """The tensor-product M2P formula in NumPy."""
    ii, jj, w = _numpy_stencils(kernel, level, points)
    return (field[ii, jj] * w).sum(axis=(1, 2))


def _moment(x, y, w, a, b):
    """sum x^a y^b w, and the size sum |x^a y^b w| its round-off is measured against."""
    term = x**a * y**b * w
    return term.sum(), np.abs(term).sum()


@pytest.mark.parametrize("name", KERNELS)
def test_deposit_conserves_moments(level, name):
    """Circulation, sum x w, sum y w, sum |x|^2 w, and every x^a y^b w with a, b <= m.

    The tensor-product kernel conserves each axis' moments 0..m, hence every mixed
    moment x^a y^b with a, b <= m (x^2 y^2 for M'4 too); x^(m+1) is changed.
    """
    kernel = REMESH_KERNELS[name]
    m = kernel.moments
    positions, circulations = _particles()
    deposit_particles(level, positions, circulations, kernel=name)
    q = _read_all(level) * H**2
    x, y = _node_coordinates(level)
    px, py = positions[:, 0], positions[:, 1]
    named = {"circulation": (0, 0), "linear x": (1, 0), "linear y": (0, 1)}
    for what, (a, b) in named.items():
        lattice, _ = _moment(x, y, q, a, b)
        particles, scale = _moment(px, py, circulations, a, b)
        assert abs(lattice - particles) <= 1e-12 * scale, f"{name}: {what}"
    if m >= 2:
        lattice = _moment(x, y, q, 2, 0)[0] + _moment(x, y, q, 0, 2)[0]
        particles = _moment(px, py, circulations, 2, 0)[0] + _moment(px, py, circulations, 0, 2)[0]
        scale = (np.abs(circulations) * (px**2 + py**2)).sum()
        assert abs(lattice - particles) <= 1e-12 * scale, f"{name}: second moment"
    for a in range(m + 1):
        for b in range(m + 1):
            lattice, _ = _moment(x, y, q, a, b)
            particles, scale = _moment(px, py, circulations, a, b)
            assert abs(lattice - particles) <= 1e-12 * scale, f"{name}: x^{a} y^{b}"
    # moment m + 1 is changed, by about h^(m+1) sum |w| times a random-sign factor
    lattice, _ = _moment(x, y, q, m + 1, 0)
    particles, scale = _moment(px, py, circulations, m + 1, 0)
    # (far above the round-off of the sum, about 1e-16 * scale)
    assert abs(lattice - particles) > 1e-3 * H ** (m + 1) * np.abs(circulations).sum()


@pytest.mark.parametrize("name", KERNELS)
def test_deposit_matches_numpy_reference(level, name):
    kernel = REMESH_KERNELS[name]
    positions, circulations = _particles(seed=1)
    # include particles exactly on nodes and on half-nodes
    positions[:5] = np.asarray(ORIGIN) + H * np.array([[100, 100], [101, 120], [130, 90],
                                                       [100.5, 100], [110.5, 110.5]])
    deposit_particles(level, positions, circulations, kernel=name)
    q = _read_all(level)
    reference = _numpy_deposit(kernel, level, positions, circulations)
    scale = np.abs(reference).max()
    assert np.abs(q - reference).max() <= 1e-13 * scale


def test_deposit_onto_nodes_is_identity():
    """Interpolating kernels: particles on nodes land on their node only, exactly.

    A dyadic spacing and origin make node coordinates exact in binary, so the
    particles sit exactly on their nodes and the weights are exactly 0 and 1.
    """
    h = 1 / 32
    level = Level(h, (-4.0, -4.0), shape=(N, N))
    try:
        i = np.array([40, 41, 200, 128])
        j = np.array([50, 50, 17, 128])
        x, y = level.node_positions(i, j)
        gamma = np.array([1.0, -2.0, 0.5, 3.0]) * h**2
        expected = np.zeros(level.shape)
        expected[i, j] = gamma / h**2
        for name in KERNELS:
            level.storage.clear()
            deposit_particles(level, np.stack([x, y], axis=1), gamma, kernel=name)
            assert np.array_equal(_read_all(level), expected), name
    finally:
        level.close()


def test_deposit_outside_range_is_refused(level):
    inside = np.asarray(ORIGIN) + H * 128
    outside = np.asarray(ORIGIN) + H * np.array([0.5, 128.0])    # stencil reaches i < 0
    with pytest.raises(ValueError, match="1 particles lie outside"):
        deposit_particles(level, np.stack([inside, outside]), np.array([1.0, 1.0]))


def _monomials(degree):
    return [(a, b) for a in range(degree + 1) for b in range(degree + 1)]


@pytest.mark.parametrize("name", KERNELS)
def test_interpolation_reproduces_polynomials(level, name):
    """M2P reproduces x^a y^b exactly for a, b <= kernel.moments (tensor product)."""
    kernel = REMESH_KERNELS[name]
    x, y = _node_coordinates(level)
    rng = np.random.default_rng(5)
    points = rng.uniform(-5.0, 5.0, size=(300, 2))
    px, py = points[:, 0], points[:, 1]
    # centre and scale the variables so the polynomials are O(1) on the lattice
    u = lambda x: (x - 0.2) / 3.0   # noqa: E731
    v = lambda y: (y + 0.1) / 3.0   # noqa: E731
    for a, b in _monomials(kernel.moments):
        level.storage.clear()
        support.write_dense(level, u(x) ** a * v(y) ** b, 0, 0, threshold=-1.0)
        value = interpolate_vorticity(level, points, kernel=name)
        exact = u(px) ** a * v(py) ** b
        scale = max(1.0, np.abs(u(x) ** a * v(y) ** b)[100:156, 100:156].max())
        assert np.abs(value - exact).max() <= 1e-12 * scale, f"{name}: x^{a} y^{b}"
    # one degree up the interpolation error is visible (the degree is tight)
    level.storage.clear()
    m = kernel.moments + 1
    support.write_dense(level, u(x) ** m, 0, 0, threshold=-1.0)
    error = np.abs(interpolate_vorticity(level, points, kernel=name) - u(px) ** m).max()
    assert error > 1e-9


@pytest.mark.parametrize("name", KERNELS)
def test_interpolation_outside_range_is_zero(level, name):
    support.write_dense(level, np.ones(level.shape), 0, 0, threshold=-1.0)
    far = np.array([[-100.0, 0.0], [0.0, 50.0], [ORIGIN[0] + 0.1 * H, 0.0]])
    assert np.all(interpolate_vorticity(level, far, kernel=name) == 0.0)


@pytest.mark.parametrize("name", KERNELS)
def test_transfer_pair_is_adjoint(level, name):
    """sum_n q_n f_n h^2 = sum_p Gamma_p f(p), for q = P2M(Gamma) and f(p) = M2P(f)."""
    positions, circulations = _particles(seed=2)
    deposit_particles(level, positions, circulations, kernel=name)
    q = _read_all(level)
    level.storage.clear()
    f = np.random.default_rng(9).normal(size=level.shape)
    support.write_dense(level, f, 0, 0, threshold=-1.0)
    fp = interpolate_vorticity(level, positions, kernel=name)
    left = (q * f).sum() * H**2
    right = (circulations * fp).sum()
    scale = (np.abs(q) * np.abs(f)).sum() * H**2
    assert abs(left - right) <= 1e-13 * scale


@pytest.mark.parametrize("name", KERNELS)
def test_periodic_deposit_wraps(periodic_level, name):
    level = periodic_level
    kernel = REMESH_KERNELS[name]
    n = level.shape[0]
    L = n * H
    # near the low x edge, the high y edge, and at a corner
    positions = np.array([[0.3 * H, 0.5 * L], [0.5 * L, L - 0.4 * H], [0.2 * H, 0.1 * H]])
    circulations = np.array([1.0, -0.5, 2.0]) * H**2
    deposit_particles(level, positions, circulations, kernel=name)
    q = _read_all(level)
    assert q.sum() * H**2 == pytest.approx(circulations.sum(), rel=1e-13)
    reference = _numpy_deposit(kernel, level, positions, circulations)
    assert np.abs(q - reference).max() <= 1e-13 * np.abs(reference).max()
    # the circulation of the first particle appears on the other side of the box
    row = q[:, n // 2]
    assert row[n - 1] != 0 and row[n - kernel.support + 1] != 0
    assert row[n - 1] == pytest.approx(
        circulations[0] / H**2 * kernel.weight_numpy(np.array([1.3]))[0], rel=1e-13)
    # the corner particle reaches all four corners
    assert all(q[i, j] != 0 for i in (0, n - 1) for j in (0, n - 1))
    # the periodic moments about the box: linear moments hold with wrapped coordinates
    x, y = _node_coordinates(level)
    unwrapped_x = np.where(x > 0.5 * L, x - L, x)        # first and third particles
    reach = (kernel.support + 1) * H
    near_x = (np.abs(unwrapped_x - 0.0) < reach) & (np.abs(y - 0.5 * L) < reach)
    assert (unwrapped_x * q)[near_x].sum() * H**2 == pytest.approx(
        positions[0, 0] * circulations[0], rel=1e-12)


@pytest.mark.parametrize("name", KERNELS)
@pytest.mark.parametrize("tiled", [True, False])
def test_periodic_box_transfers_match_numpy_inside_and_across_the_edges(periodic_level,
                                                                        name, tiled):
    """The step's P2M onto the periodic box and M2P from it, for particles at every
    node of the lattice moved by up to 0.9 spacings: stencils inside the box and
    stencils across its edges (which alone wrap their indices) give the NumPy
    formulas."""
    level = periodic_level
    kernel = REMESH_KERNELS[name]
    ops = transfer_kernels(name, True)
    n = level.shape[0]
    rng = np.random.default_rng(7)
    omega = rng.normal(0.2, 1.0, size=(n, n))
    support.write_dense(level, omega, 0, 0, threshold=-1.0)
    s = level.storage
    largest = 0.9
    shift = [rng.uniform(-largest, largest, size=(n, n)) for _ in range(2)]
    ops.interpolate_box_to_level(level, s.stage_velocity[0], *shift, 0, 0, n, n, 0.0)
    displace(s.omega, s.displacement, *s.stage_velocity, np.array([1.0, 0, 0, 0]))
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    nodes = np.stack([i, j], axis=-1) + np.stack(shift, axis=-1)
    positions = (np.asarray(level.origin) + H * nodes).reshape(-1, 2)
    box = np.zeros((n, n))
    ops.deposit_level_to_box(level, box, 0, 0, n, n, largest, tiled)
    reference = _numpy_deposit(kernel, level, positions, omega.ravel() * H**2)
    assert np.abs(box - reference).max() <= 1e-13 * np.abs(reference).max()
    u, v = rng.normal(size=(n, n)), rng.normal(size=(n, n))
    ops.interpolate_box_to_level(level, s.stage_velocity[1], u, v, 0, 0, n, n, largest)
    velocity = s.stage_velocity[1].to_numpy()[:n, :n].reshape(-1, 2)
    for component, values in enumerate((u, v)):
        expected = _numpy_interpolate(kernel, level, values, positions)
        assert np.abs(velocity[:, component] - expected).max() <= 1e-13 * np.abs(values).max()


def test_periodic_interpolation_wraps(periodic_level):
    """M2P near the edge of a periodic box reads the nodes on the other side."""
    level = periodic_level
    n = level.shape[0]
    L = n * H
    x, y = _node_coordinates(level)
    k = 2 * np.pi / L
    f = np.sin(k * x) * np.cos(2 * k * y)
    support.write_dense(level, f, 0, 0, threshold=-1.0)
    points = np.array([[0.2 * H, 0.3], [L - 0.3 * H, 1.1], [0.4 * H, L - 0.2 * H]])
    value = interpolate_vorticity(level, points, kernel="mp6")
    exact = np.sin(k * points[:, 0]) * np.cos(2 * k * points[:, 1])
    # smooth periodic data: the error is the interpolation error (h k)^6, never a jump
    assert np.abs(value - exact).max() < 1e-6
    # points whole periods away are the same points
    far = interpolate_vorticity(level, points + np.array([3 * L, -2 * L]), kernel="mp6")
    assert np.abs(far - value).max() < 1e-12
