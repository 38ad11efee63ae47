"""The uniform inviscid remeshed step in plain NumPy/SciPy, against taichi_mr, in one run.

What a user would otherwise write: the particles are the nonzero nodes of a dense box
(global lattice indices, the same as the Taichi level's), RK2 (Heun) with two velocity
solves per step, each a P2M of the (displaced) particles with M'4 onto the zero-padded
FFT array (``np.bincount`` on flattened indices), the velocity by the *same* free-space
solver (``FreeSpaceSolver.velocity``: the same precomputed Vico-Greengard-Ferrando
kernels and the same threaded ``scipy.fft`` calls, so that both implementations pay
exactly the same FFT cost), and the M2P by fancy indexing; the Lagrangian CFL dt from
central differences of the box velocity, the push, the remesh onto a dense box grown
by the margin, and the release of 16 x 16 blocks below the support threshold (the
same rule as the Taichi level, done on a reshaped dense array; no sparse storage).
The first RK stage uses that the particles sit on the nodes (P2M and M2P are then
copies), as the Taichi step does.

It prints:

1. a correctness check: both take the same fixed-dt steps from the same elliptical
   vortex (Taichi's ``lattice_vorticity()``); the vorticity fields are compared node
   by node (aligned by node coordinates) relative to max |omega| (must be <= 1e-10);
2. timings at about 256^2, 512^2 and 1024^2 active particles (the sizes of
   benchmarks/uniform_step.py), both implementations stepped in lockstep in the same
   run after warm-up: per step, the shared FFT time and the "particle work" (the rest
   of the step: P2M, M2P, push, remesh, support, CFL), and the ratios;
3. the FFT floor: ``FreeSpaceSolver.velocity`` against the bare transforms of one
   free-space velocity solve (one rfft2 of the padded array and two irfft2; and the
   same pruned to the box rows, as the solver performs them) on the box shapes the
   timed steps used.

    python benchmarks/numpy_baseline.py [--sizes 256 512 1024] [--steps 7]
                                        [--check-steps 5]

Expected run time on 2 cores: 30-40 s for the defaults on an idle machine, about a
minute when other processes share the cores (the script prints how much of the cores
they took during each timing; the timings are medians, but Taichi's and SciPy's
two-thread loops suffer more from a busy core than the single-threaded NumPy code).

The fields agree to about 2e-12 of max |omega|, not 1e-16: the positions are
p = node + displacement in global lattice units (nodes near 4096), whose last bit is
9e-13 of a spacing, so a last-bit difference of a displacement (from a different
summation order in P2M or the FFT) can move p by one unit in the last place, and the
M'4 weights by about 1e-12.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections import defaultdict

import numpy as np
import scipy.fft as sfft

import taichi_mr as tm
from taichi_mr.lattice import support
from taichi_mr.velocity.freespace import box_size
from taichi_mr.velocity import freespace
from taichi_mr.velocity.freespace import FreeSpaceSolver

ELLIPSE_BOX_AREA = 1.6 * 3.2 * 1.15    # as in benchmarks/uniform_step.py
BLOCK = 16                            # discretization.block (default)
SUPPORT = 2                           # half-support of M'4
CFL = 0.25                            # time.lagrangian_cfl (default)
THRESHOLD = 1e-12                     # discretization.support_threshold (default)
TAPS = np.arange(2 * SUPPORT)


def scene_for(size: int, threshold: float | None = None) -> dict:
    h = math.sqrt(ELLIPSE_BOX_AREA / size**2)
    scene = {"discretization": {"h": h}, "time": {"end": 10.0, "scheme": "rk2"},
             "domain": {"capacity": 8192},
             "initial": {"vortex": [{"kind": "elliptical"}]}}
    if threshold is not None:
        scene["discretization"]["support_threshold"] = threshold
    return scene


# -- the NumPy implementation ----------------------------------------------------------
def mp4_taps(p: np.ndarray):
    """Base node (int) and the four M'4 weights (n, 4) of positions p (global index
    units, like the Taichi kernels: p = node + displacement, frac = p - base)."""
    base = np.floor(p) - (SUPPORT - 1)
    frac = p - base                         # in [1, 2)
    a0 = np.abs(frac)                       # outer branch: 1 <= a < 2
    a1 = np.abs(frac - 1.0)                 # inner branch: 0 <= a < 1
    a2 = np.abs(frac - 2.0)                 # inner branch: 0 < a <= 1 (0 at a = 1)
    a3 = np.abs(frac - 3.0)                 # outer branch: 1 < a <= 2 (0 at a = 2)
    w = np.empty((len(p), 4))
    w[:, 0] = 0.5 * (2 - a0) * (2 - a0) * (1 - a0)
    w[:, 1] = 1 - 2.5 * a1 * a1 + 1.5 * a1 * a1 * a1
    w[:, 2] = 1 - 2.5 * a2 * a2 + 1.5 * a2 * a2 * a2
    w[:, 3] = 0.5 * (2 - a3) * (2 - a3) * (1 - a3)
    return base.astype(np.int64), w


def stencil(px, py, i0: int, j0: int, stride: int):
    """Flat indices (n, 16) into an array of row length ``stride`` whose node [0, 0] is
    global node (i0, j0), and the tensor-product weights (n, 16), of positions (px, py)."""
    bx, wx = mp4_taps(px)
    by, wy = mp4_taps(py)
    offsets = (TAPS[:, None] * stride + TAPS[None, :]).ravel()
    index = ((bx - i0) * stride + (by - j0))[:, None] + offsets
    weights = np.einsum("na,nb->nab", wx, wy).reshape(len(px), 16)
    return index, weights


class NumpyVortexMethod:
    """Unbounded inviscid remeshed vortex particles on a dense box (RK2, M'4)."""

    def __init__(self, omega: np.ndarray, i0: int, j0: int, h: float, workers: int,
                 threshold: float = THRESHOLD):
        self.h = h
        self.threshold = threshold
        self.solver = FreeSpaceSolver(h, workers, cache_size=8)
        self.margin = BLOCK
        self.timers = defaultdict(float)
        self.boxes = set()
        self._set_support(omega, i0, j0)

    # -- support: the nonzero 16 x 16 blocks, held as one dense block-aligned array --
    def _set_support(self, values, i0, j0):
        """Store ``values`` (global node [i0, j0] at [0, 0]) cropped to the bounding box
        of its nonzero blocks."""
        a0, b0 = -(i0 % BLOCK), -(j0 % BLOCK)          # align to global blocks
        nx = -(-(values.shape[0] - a0) // BLOCK) * BLOCK
        ny = -(-(values.shape[1] - b0) // BLOCK) * BLOCK
        aligned = np.zeros((nx, ny))
        aligned[-a0:-a0 + values.shape[0], -b0:-b0 + values.shape[1]] = values
        blocks = aligned.reshape(nx // BLOCK, BLOCK, ny // BLOCK, BLOCK)    # a view
        peaks = np.abs(blocks).max(axis=(1, 3))
        largest = peaks.max()
        if self.threshold > 0 and largest > 0:           # release quiet blocks
            quiet = peaks < self.threshold * largest
            qi, qj = np.nonzero(quiet)
            blocks[qi, :, qj, :] = 0.0
            peaks[quiet] = 0.0
        bi, bj = np.nonzero(peaks)
        r0, r1, c0, c1 = bi.min(), bi.max() + 1, bj.min(), bj.max() + 1
        self.omega = np.ascontiguousarray(
            aligned[r0 * BLOCK:r1 * BLOCK, c0 * BLOCK:c1 * BLOCK])
        self.i0 = i0 + a0 + r0 * BLOCK
        self.j0 = j0 + b0 + c0 * BLOCK

    def box(self):
        """(i0, j0, nx, ny) of the FFT box: support + margin, on the same size ladder as
        the Taichi simulation (so that both solve on the same boxes)."""
        i0, j0 = self.i0, self.j0
        i1, j1 = i0 + self.omega.shape[0], j0 + self.omega.shape[1]
        m = self.margin
        nx = box_size(i1 - i0 + 2 * m)
        ny = box_size(j1 - j0 + 2 * m)
        return (i0 - m - (nx - (i1 - i0 + 2 * m)) // 2,
                j0 - m - (ny - (j1 - j0 + 2 * m)) // 2, nx, ny)

    # -- pieces of the step -------------------------------------------------------
    def _solve(self, work, box):
        with self._timer("fft"):
            self.boxes.add(box[2:])
            return self.solver.velocity(work, box[2], box[3])

    def _velocity_at_nodes(self, box):
        """Stage velocity of particles on their nodes: P2M and M2P are copies."""
        i0, j0, nx, ny = box
        oi, oj = self.i0 - i0, self.j0 - j0
        with self._timer("p2m"):
            work = self.solver.workspace(nx, ny)
            work[oi:oi + self.omega.shape[0], oj:oj + self.omega.shape[1]] = self.omega
        u, v = self._solve(work, box)
        with self._timer("m2p"):
            ku = u[oi + self.ii, oj + self.jj]
            kv = v[oi + self.ii, oj + self.jj]
        return u, v, ku, kv

    def _velocity_at(self, px, py, box):
        """Stage velocity of displaced particles: P2M (bincount), FFT, M2P (gather)."""
        i0, j0, nx, ny = box
        with self._timer("p2m"):
            work = self.solver.workspace(nx, ny)
            # flat indices for the row length of the solver's (u, v), so that one index
            # array serves the P2M and the M2P
            stride = self.solver.padded_shape(nx, ny)[1]
            index, weights = stencil(px, py, i0, j0, stride)
            deposit = np.bincount(index.ravel(), (self.w[:, None] * weights).ravel(),
                                  minlength=nx * stride).reshape(nx, stride)
            work[:nx, :ny] = deposit[:, :ny]
        u, v = self._solve(work, box)
        assert u.shape[1] == stride and u.flags.c_contiguous and v.flags.c_contiguous
        with self._timer("m2p"):
            ku = np.einsum("ij,ij->i", u.ravel().take(index), weights)
            kv = np.einsum("ij,ij->i", v.ravel().take(index), weights)
        return ku, kv

    def _bounds(self, u, v, box):
        """(max infinity norm of grad u by central differences, max |velocity|)."""
        nx, ny = box[2], box[3]
        u, v = u[:nx, :ny], v[:nx, :ny]
        two_h = 2 * self.h
        ux = np.abs(u[2:, 1:-1] - u[:-2, 1:-1]) / two_h
        uy = np.abs(u[1:-1, 2:] - u[1:-1, :-2]) / two_h
        vx = np.abs(v[2:, 1:-1] - v[:-2, 1:-1]) / two_h
        vy = np.abs(v[1:-1, 2:] - v[1:-1, :-2]) / two_h
        grad = max(float((ux + uy).max()), float((vx + vy).max()))
        speed = max(float(np.abs(u).max()), float(np.abs(v).max()))
        return grad, speed

    def _check_displacement(self, dx, dy):
        largest = max(float(np.abs(dx).max()), float(np.abs(dy).max()))
        if not largest <= self.margin - SUPPORT - 1:
            raise RuntimeError(f"particles would move {largest:.1f} spacings")

    def _timer(self, name):
        return _Timer(self.timers, name)

    def cfl_dt(self) -> float:
        """The Lagrangian CFL step of the current field."""
        box = self.box()
        with self._timer("support"):
            self.ii, self.jj = np.nonzero(self.omega)
        u, v, _, _ = self._velocity_at_nodes(box)
        return CFL / self._bounds(u, v, box)[0]

    def step(self, dt: float | None = None) -> float:
        h = self.h
        with self._timer("support"):
            box = self.box()
            self.ii, self.jj = np.nonzero(self.omega)
            self.w = self.omega[self.ii, self.jj]
            gx = (self.ii + self.i0).astype(float)       # particle nodes, global units
            gy = (self.jj + self.j0).astype(float)
        u, v, k0u, k0v = self._velocity_at_nodes(box)
        with self._timer("cfl"):
            grad, speed = self._bounds(u, v, box)
            if dt is None:
                dt = CFL / grad if grad > 0 else math.inf
        travel = 1.5 * speed * dt / h if math.isfinite(speed) else 0.0
        needed = math.ceil(travel) + SUPPORT + 2
        margin = max(BLOCK, -(-needed // BLOCK) * BLOCK)
        if margin > self.margin:                          # grow the box
            self.margin = margin
            box = self.box()
            u, v, k0u, k0v = self._velocity_at_nodes(box)
        scale = dt / h
        with self._timer("push"):                         # Heun: stage 1 at x + dt k0
            dx, dy = scale * k0u, scale * k0v
            self._check_displacement(dx, dy)
        k1u, k1v = self._velocity_at(gx + dx, gy + dy, box)
        with self._timer("push"):
            c0, c1 = scale * 0.5, scale * 0.5
            dx = c0 * k0u + c1 * k1u
            dy = c0 * k0v + c1 * k1v
            self._check_displacement(dx, dy)
        with self._timer("remesh"):
            i0, j0, nx, ny = box
            index, weights = stencil(gx + dx, gy + dy, i0, j0, ny)
            values = np.bincount(index.ravel(), (self.w[:, None] * weights).ravel(),
                                 minlength=nx * ny).reshape(nx, ny)
        with self._timer("support"):
            self._set_support(values, i0, j0)
        return dt


def cpu_ticks():
    """(busy clock ticks of the whole machine, ticks of this process): to report how
    much of the cores other processes took while the timings ran."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    busy = sum(fields) - fields[3] - fields[4]          # minus idle and iowait
    with open("/proc/self/stat") as f:
        own = f.read().rsplit(")", 1)[1].split()
    return busy, int(own[11]) + int(own[12])            # utime + stime


class _Timer:
    __slots__ = ("timers", "name", "start")

    def __init__(self, timers, name):
        self.timers, self.name = timers, name

    def __enter__(self):
        self.start = time.perf_counter()

    def __exit__(self, *exc):
        self.timers[self.name] += time.perf_counter() - self.start


# -- glue --------------------------------------------------------------------------
def taichi_field(sim):
    """(omega, i0, j0): Taichi's vorticity on its dense box, by global node index
    (recovered from the node coordinates)."""
    x, y, omega = sim.model.lattice_vorticity()
    h = sim.model.level.h
    i0 = int(round((x[0, 0] - sim.model.level.origin[0]) / h))
    j0 = int(round((y[0, 0] - sim.model.level.origin[1]) / h))
    assert abs(sim.model.level.origin[0] + i0 * h - x[0, 0]) < 1e-9 * h
    return np.array(omega), i0, j0


def numpy_from(sim, threshold) -> NumpyVortexMethod:
    omega, i0, j0 = taichi_field(sim)
    return NumpyVortexMethod(omega, i0, j0, sim.model.level.h, sim.model.solver.workers, threshold)


def relative_difference(a, ai, aj, b, bi, bj) -> float:
    """max |a - b| / max |a| with a, b placed by their global node indices."""
    i0, j0 = min(ai, bi), min(aj, bj)
    i1 = max(ai + a.shape[0], bi + b.shape[0])
    j1 = max(aj + a.shape[1], bj + b.shape[1])
    A = np.zeros((i1 - i0, j1 - j0))
    B = np.zeros_like(A)
    A[ai - i0:ai - i0 + a.shape[0], aj - j0:aj - j0 + a.shape[1]] = a
    B[bi - i0:bi - i0 + b.shape[0], bj - j0:bj - j0 + b.shape[1]] = b
    return float(np.abs(A - B).max() / np.abs(A).max())


def correctness(size: int, steps: int, threshold: float):
    with tm.Simulation(scene_for(size, threshold)) as sim:
        ref = numpy_from(sim, threshold)
        omega, i0, j0 = taichi_field(sim)
        start = relative_difference(omega, i0, j0, ref.omega, ref.i0, ref.j0)
        dt = ref.cfl_dt()
        dt_taichi = sim.stable_dt()              # Taichi's own CFL step of the same field
        for _ in range(steps):
            sim.step(dt)
            ref.step(dt)
        omega, i0, j0 = taichi_field(sim)
        diff = relative_difference(omega, i0, j0, ref.omega, ref.i0, ref.j0)
        same_support = (omega != 0).sum() == (ref.omega != 0).sum()
    return {"start": start, "dt": dt, "dt_rel": abs(dt_taichi - dt) / dt, "diff": diff,
            "same_support": bool(same_support), "nodes": int((ref.omega != 0).sum())}


def prewarm(ref: NumpyVortexMethod):
    """Precompute (untimed) the FFT kernels of the box the next step starts from, so that
    no timed step of either implementation pays a kernel precomputation."""
    nx, ny = ref.box()[2:]
    if (ref.h, nx, ny) not in freespace._KERNEL_CACHE:
        ref.solver.velocity(ref.solver.workspace(nx, ny), nx, ny)


def _delta(after: dict, before: dict) -> dict:
    return {k: v - before.get(k, 0.0) for k, v in after.items()}


def _medians(rows: list) -> dict:
    keys = set().union(*rows)
    return {k: float(np.median([r.get(k, 0.0) for r in rows])) for k in keys}


def timings(size: int, steps: int, warmup: int = 2) -> dict:
    """Both implementations stepped in lockstep from the same field (each with its own
    CFL dt); per-step seconds of the whole step and of each stage, medians over the
    timed steps (robust to other processes sharing the cores)."""
    with tm.Simulation(scene_for(size)) as sim:
        ref = numpy_from(sim, THRESHOLD)
        for _ in range(warmup):
            prewarm(ref)
            sim.step()
            ref.step()
        ref.boxes.clear()
        rows = {"taichi": [], "numpy": []}
        particles_taichi = particles_numpy = 0
        misses = 0
        for _ in range(steps):
            prewarm(ref)
            cached = set(freespace._KERNEL_CACHE)
            for name, impl, timers in (("taichi", sim, lambda: sim.timers.as_dict()),
                                       ("numpy", ref, lambda: dict(ref.timers))):
                before = timers()
                start = time.perf_counter()
                impl.step()
                wall = time.perf_counter() - start
                row = _delta(timers(), before)
                row["step"] = wall
                row["untimed"] = wall - sum(v for k, v in row.items()
                                            if k != "step")
                rows[name].append(row)
            misses += bool(set(freespace._KERNEL_CACHE) - cached)
            particles_taichi += support.active_block_count(sim.model.level) * sim.model.level.block**2
            particles_numpy += int(np.count_nonzero(ref.omega))
        boxes = sorted(ref.boxes)
    result = {"size": size, "particles_taichi": particles_taichi / steps,
              "particles_numpy": particles_numpy / steps,
              "taichi": _medians(rows["taichi"]), "numpy": _medians(rows["numpy"]),
              "boxes": boxes, "misses": misses}
    for name in ("taichi", "numpy"):         # consistent with the printed medians
        result[name]["particle"] = result[name]["step"] - result[name]["fft"]
    return result


def fft_floor(h: float, nx: int, ny: int, workers: int, repeats: int = 5) -> dict:
    """Seconds (best of ``repeats``) of one free-space velocity solve of an nx x ny box
    and of its bare transforms: "full", one rfft2 of the zero-padded (mx, my) array and
    two irfft2; "pruned", the same transforms restricted to the box rows (rfft of the nx
    rows, fft of the columns; ifft of the columns, irfft of the nx rows), which is what
    a pruned solver performs."""
    solver = FreeSpaceSolver(h, workers, cache_size=8)
    mx, my = solver.padded_shape(nx, ny)
    rng = np.random.default_rng(0)
    box = rng.standard_normal((nx, ny))
    padded = np.zeros((mx, my))
    padded[:nx, :ny] = box
    work = solver.workspace(nx, ny)
    work[:nx, :ny] = box
    solver.velocity(work, nx, ny)            # kernels cached (and FFT plans warm)
    spectrum = sfft.rfft2(padded, workers=workers)

    def full():
        sfft.rfft2(padded, workers=workers)
        sfft.irfft2(spectrum, s=(mx, my), workers=workers)
        sfft.irfft2(spectrum, s=(mx, my), workers=workers)

    def pruned():
        rows = sfft.rfft(box, n=my, axis=1, workers=workers)
        sfft.fft(rows, n=mx, axis=0, workers=workers)
        for _ in range(2):
            columns = sfft.ifft(spectrum, axis=0, workers=workers)[:nx]
            sfft.irfft(columns, n=my, axis=1, workers=workers)

    times = {"full": [], "pruned": [], "velocity": []}
    for _ in range(repeats):
        for name, call in (("full", full), ("pruned", pruned),
                           ("velocity", lambda: solver.velocity(work, nx, ny))):
            start = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - start)
    return {k: min(v) for k, v in times.items()} | {"padded": (mx, my)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024])
    parser.add_argument("--steps", type=int, default=7, help="timed steps per size")
    parser.add_argument("--check-steps", type=int, default=5)
    parser.add_argument("--check-size", type=int, default=256)
    args = parser.parse_args()
    tm.backend.init()
    began = time.perf_counter()
    threads = tm.backend.settings().threads
    print(f"threads {threads} (Taichi CPU and scipy.fft workers), RK2, M'4, f64")

    print(f"\n1. correctness: {args.check_steps} steps of the same fixed dt from the "
          f"elliptical vortex at {args.check_size}^2")
    for threshold in (0.0, THRESHOLD):
        c = correctness(args.check_size, args.check_steps, threshold)
        ok = "ok" if c["diff"] <= 1e-10 else "FAILED"
        print(f"  support_threshold {threshold:g}: initial field difference {c['start']:.1e}; "
              f"CFL dt {c['dt']:.6g} (Taichi's differs by {c['dt_rel']:.1e}); "
              f"after the steps max|omega_numpy - omega_taichi| / max|omega| = "
              f"{c['diff']:.2e} [{ok}], same nonzero nodes: {c['same_support']} "
              f"({c['nodes']})", flush=True)

    print(f"\n2. timings: median ms per step over {args.steps} steps in lockstep after "
          "2 warm-up steps; particle = step - fft (of the medians);\n   part x = NumPy "
          "particle / Taichi particle,\n   step x = NumPy step / Taichi step, bound = (fft + NumPy "
          "particle) / fft")
    header = (f"{'target':>7} {'particles':>9} {'fft':>7} {'taichi':>7} {'numpy':>7} "
              f"{'ti part':>7} {'np part':>7} {'part x':>6} {'step x':>6} {'bound':>6}")
    print(header)
    results = []
    for size in args.sizes:
        busy, own, wall = *cpu_ticks(), time.perf_counter()
        r = timings(size, args.steps)
        busy2, own2 = cpu_ticks()
        ticks = os.sysconf("SC_CLK_TCK") * (time.perf_counter() - wall) * os.cpu_count()
        r["others"] = max(0.0, (busy2 - busy) - (own2 - own)) / ticks
        results.append(r)
        t, n = r["taichi"], r["numpy"]
        fft = t["fft"]
        print(f"{size:>5}^2 {r['particles_taichi']:9.0f} {1e3 * fft:7.1f} "
              f"{1e3 * t['step']:7.1f} {1e3 * n['step']:7.1f} {1e3 * t['particle']:7.1f} "
              f"{1e3 * n['particle']:7.1f} {n['particle'] / t['particle']:6.2f} "
              f"{n['step'] / t['step']:6.2f} {(fft + n['particle']) / fft:6.2f}", flush=True)
    names = ["fft", "p2m", "m2p", "push", "remesh", "support", "cfl"]
    print("\n  stages, median ms per step (Taichi: sim.timers; untimed = step - sum of "
          "its stages, outside every timer)")
    print(f"  {'target':>7} {'impl':>6} " + " ".join(f"{k:>7}" for k in names)
          + f" {'untimed':>7}")
    for r in results:
        for impl in ("taichi", "numpy"):
            st = r[impl]
            untimed = st["untimed"]
            print(f"  {r['size']:>5}^2 {impl:>6} "
                  + " ".join(f"{1e3 * st.get(k, 0):7.1f}" for k in names)
                  + f" {1e3 * untimed:7.1f}")
        ratio = r["numpy"]["fft"] / r["taichi"]["fft"]
        print(f"  {r['size']:>5}^2 NumPy fft / Taichi fft {ratio:.2f}; "
              f"NumPy nonzero particles {r['particles_numpy']:.0f}; FFT boxes "
              f"{r['boxes']}; timed steps with a kernel precomputation: {r['misses']}; "
              f"other processes took {100 * r['others']:.0f}% of the cores")

    print("\n3. FFT floor: one FreeSpaceSolver.velocity against its bare transforms, ms, "
          "best of 5\n   (full: rfft2 + 2 irfft2 of the padded array; pruned: the same "
          "restricted to the box rows)")
    print(f"  {'box':>11} {'padded':>11} {'full':>7} {'pruned':>7} {'velocity':>8} "
          f"{'vel/full':>8} {'vel/pruned':>10} {'in step':>7}")
    workers = threads
    busy, own, wall = *cpu_ticks(), time.perf_counter()
    for r in results:
        h = math.sqrt(ELLIPSE_BOX_AREA / r["size"] ** 2)
        for nx, ny in r["boxes"]:
            f = fft_floor(h, nx, ny, workers)
            mx, my = f["padded"]
            in_step = r["taichi"]["fft"] / 2 if len(r["boxes"]) == 1 else float("nan")
            print(f"  {f'{nx}x{ny}':>11} {f'{mx}x{my}':>11} {1e3 * f['full']:7.1f} "
                  f"{1e3 * f['pruned']:7.1f} {1e3 * f['velocity']:8.1f} "
                  f"{f['velocity'] / f['full']:8.3f} {f['velocity'] / f['pruned']:10.3f} "
                  f"{1e3 * in_step:7.1f}", flush=True)
    print("  (in step: Taichi's fft per velocity solve inside the timed steps, where the "
          "size used one box)")
    busy2, own2 = cpu_ticks()
    ticks = os.sysconf("SC_CLK_TCK") * (time.perf_counter() - wall) * os.cpu_count()
    print(f"  other processes took {100 * max(0.0, busy2 - busy - own2 + own) / ticks:.0f}% "
          "of the cores")
    print(f"\ntotal run time {time.perf_counter() - began:.0f} s")


if __name__ == "__main__":
    main()
