"""Analytic solve speed: one system, and 100,000 perturbed systems through the batched kernel.

1. One system: ``engsim.solve`` (every output) and ``linear.modes`` (eigen only).
2. 100,000 Monte Carlo variants of the bundled example (rates +-15 % at 3 sigma):
   ``kernel.solve_batch`` (assembly, modes, KE table, static deflection, the
   singular test) against, in the same process, a per-system loop of
   ``scipy.linalg.eigh`` with K given, and a per-system model + assembly +
   eigh loop (timed on 1,000, scaled).
3. The same kernel when positions vary too (no fixed-geometry GEMM), and with
   every case a different geometry and mass.
4. Scaling with the number of bodies: chains of n = 1, 2, 3, 4 bodies
   (each on mounts to the previous one, the first on ground), 20,000 cases each.

Not a test: run ``make bench`` or ``python benchmarks/bench_linear.py [N]``.
"""

from __future__ import annotations

import os
import platform
import sys
import time

import numpy as np
import scipy.linalg

import engsim
from engsim.analysis import kernel, linear

from _timing import best_of  # benchmarks/ is the script folder


def chain(n_bodies):
    """The thesis engine, then n-1 bodies below it, each on four mounts to the one below; the last on ground."""
    v6 = engsim.read_input(engsim.example_path("v6-diesel"))
    bodies = [v6.body]
    for i in range(1, n_bodies):
        bodies.append(engsim.RigidBody(mass=40.0 * i, inertia=np.diag([3.0, 2.5, 5.0]) * i,
                                       cg=np.array(v6.body.cg) - (0, 0, 0.25 * i), name=f"body{i}"))
    mounts = []
    for i, b in enumerate(bodies):
        base = bodies[i + 1].name if i + 1 < len(bodies) else "ground"
        for j, m in enumerate(v6.mounts):
            mounts.append(engsim.Mount(position=np.array(m.position) - (0, 0, 0.25 * i),
                                       rates=np.array(m.rates) * (1 + 2 * i), angles_deg=m.angles_deg,
                                       name=f"{b.name}_m{j + 1}", between=(base, b.name)))
    return engsim.EngineSystem(body=bodies[0], bodies=tuple(bodies[1:]), mounts=tuple(mounts))


def main(n=100_000):
    system = engsim.read_input(engsim.example_path("v6-diesel"))
    t_solve = best_of(lambda: engsim.solve(system), 20)
    m = linear.mass_matrix(system)
    k = linear.stiffness_matrix(system)
    t_modes = best_of(lambda: linear.modes(m, k), 50)

    rng = np.random.default_rng(0)
    arr = kernel.SystemArrays.from_system(system, n)
    arr.rates = arr.rates * rng.normal(1.0, 0.15 / 3, arr.rates.shape)  # +-15 % at 3 sigma
    kernel.solve_batch(arr.take(np.arange(1000)))  # warm up
    t_kernel = best_of(lambda: kernel.solve_batch(arr), 3)
    t_kernel_1 = best_of(lambda: kernel.solve_batch(arr, threads=1), 3)
    res = kernel.solve_batch(arr, keep_matrices=True)
    kb = res.stiffness

    moved = arr.copy()
    moved.positions = moved.positions + rng.normal(0, 0.005, moved.positions.shape)
    t_moved = best_of(lambda: kernel.solve_batch(moved), 3)
    varied = moved.copy()
    varied.mass = varied.mass * rng.uniform(0.9, 1.1, varied.mass.shape)
    t_varied = best_of(lambda: kernel.solve_batch(varied), 3)

    t0 = time.perf_counter()
    loop_freq = np.empty((n, 6))
    for i in range(n):
        w, _ = scipy.linalg.eigh(kb[i], m)
        loop_freq[i] = np.sqrt(w) / (2 * np.pi)
    t_loop = time.perf_counter() - t0
    n_full = 1000
    t0 = time.perf_counter()
    for i in range(n_full):
        kk = linear.stiffness_matrix(engsim.EngineSystem(body=system.body, mounts=tuple(
            engsim.Mount(position=mt.position, rates=arr.rates[i, j], angles_deg=mt.angles_deg, name=mt.name)
            for j, mt in enumerate(system.mounts))))
        scipy.linalg.eigh(kk, m)
    t_full = (time.perf_counter() - t0) * n / n_full
    err = np.max(np.abs(loop_freq / res.frequencies_hz - 1))

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"{platform.python_implementation()} {platform.python_version()}, numpy {np.__version__}")
    print(f"one system, engsim.solve (all outputs):          {t_solve * 1e3:8.3f} ms")
    print(f"one system, linear.modes (eigen only):           {t_modes * 1e6:8.1f} us")
    print(f"{n} systems, kernel (assembly, modes, KE, static), all threads: {t_kernel:6.3f} s")
    print(f"{n} systems, kernel, one thread:                  {t_kernel_1:6.3f} s")
    print(f"{n} systems, kernel, positions varied too:        {t_moved:6.3f} s")
    print(f"{n} systems, kernel, positions and masses varied: {t_varied:6.3f} s")
    print(f"{n} systems, scipy.linalg.eigh loop (K given):    {t_loop:6.3f} s   ratio {t_loop / t_kernel:5.1f} x")
    print(f"{n} systems, per-system model+assembly+eigh:      {t_full:6.2f} s   ratio {t_full / t_kernel:5.1f} x"
          f"   (timed on {n_full}, scaled)")
    print(f"max relative frequency difference kernel vs loop: {err:.1e}")
    n_chain = 20_000
    base_t = None
    for nb in (1, 2, 3, 4):
        a = kernel.SystemArrays.from_system(chain(nb), n_chain)
        a.rates = a.rates * rng.normal(1.0, 0.05, a.rates.shape)
        t = best_of(lambda: kernel.solve_batch(a), 3)
        base_t = base_t or t
        print(f"{n_chain} systems of {nb} bodies ({6 * nb} DOF, {4 * nb} mounts): {t:6.3f} s  "
              f"({t / base_t:5.1f} x one body, {t / n_chain * 1e6:6.1f} us per system)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)
