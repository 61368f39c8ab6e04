"""Analytic solve speed: one system, and 100,000 perturbed systems batched vs a loop.

Prints times and the speed-up ratio against a per-system scipy.linalg.eigh
loop run in the same process. Not a test: run `make bench` or
`python benchmarks/bench_linear.py [N]`.
"""

from __future__ import annotations

import platform
import sys
import time

import numpy as np
import scipy.linalg

import engsim
from engsim.analysis import linear


def best_of(fn, repeat=5):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(n=100_000):
    system = engsim.read_input(engsim.example_path("v6-diesel"))
    t_solve = best_of(lambda: engsim.solve(system), 20)
    m = linear.mass_matrix(system)
    k = linear.stiffness_matrix(system)
    t_modes = best_of(lambda: linear.modes(m, k), 50)

    rng = np.random.default_rng(0)
    rates0 = np.array([mt.rates for mt in system.mounts])
    angles = np.array([mt.angles_deg for mt in system.mounts])
    offsets = np.broadcast_to(system.mount_offsets(), (n,) + rates0.shape)
    rates = rates0 * rng.normal(1.0, 0.15 / 3, (n,) + rates0.shape)  # +-15 % at 3 sigma

    t0 = time.perf_counter()
    kb = linear.batch_stiffness(offsets, rates, angles)
    t_asm = time.perf_counter() - t0
    t0 = time.perf_counter()
    freq, vec = linear.batch_modes(m, kb)
    t_eig = time.perf_counter() - t0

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
            engsim.Mount(position=mt.position, rates=rates[i, j], angles_deg=mt.angles_deg, name=mt.name)
            for j, mt in enumerate(system.mounts))))
        scipy.linalg.eigh(kk, m)
    t_full = (time.perf_counter() - t0) * n / n_full
    err = np.max(np.abs(loop_freq / freq - 1))

    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_implementation()} "
          f"{platform.python_version()}, numpy {np.__version__}")
    print(f"one system, engsim.solve (all outputs):       {t_solve * 1e3:8.3f} ms")
    print(f"one system, linear.modes (eigen only):        {t_modes * 1e6:8.1f} us")
    print(f"{n} systems, batched assembly:            {t_asm:8.3f} s")
    print(f"{n} systems, batched eigen (modes+shapes):{t_eig:8.3f} s")
    print(f"{n} systems, batched total:               {t_asm + t_eig:8.3f} s")
    print(f"{n} systems, scipy.linalg.eigh loop:      {t_loop:8.3f} s   (frequencies and shapes, K given)")
    print(f"{n} systems, per-system model+assembly+eigh:{t_full:6.2f} s   (timed on {n_full}, scaled)")
    print(f"speed-up of the batch over the eigh loop:     {t_loop / (t_asm + t_eig):8.1f} x")
    print(f"speed-up over per-system model+assembly+eigh: {t_full / (t_asm + t_eig):8.1f} x")
    print(f"max relative frequency difference:            {err:.1e}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)
