"""``engsim.solve`` on one system against a bare numpy computation of the same outputs, in the same process.

The reference is written here with numpy alone (it does not call engsim's analysis): from the system's numbers
it builds M (block diagonal), each mount's stiffness tensor ``Q diag(k) Q^T`` (the rotation written out from the
angles) and its 3 x 6n transform G, ``K = G^T k G`` (one GEMM over the mounts) and the static stiffness
(rates / each mount's ratio), the undamped modes (Cholesky of M, ``eigh`` of ``L^-1 K L^-T``), the kinetic
energy shares and the static deflection under gravity (a direct solve).  ``engsim.solve``'s timing includes
reading its frequencies, mode shapes, KE shares and static deflection (the outputs it computes on first read,
the axes, the damping matrices and the mount forces, are not read).

Systems: the bundled ``v6-diesel`` (6 DOF, 4 mounts) and ``v6-diesel-cradle`` (12 DOF), each as it is and
as 64 variants (rates +-20 %, angles +-5 degrees) taken in turn, so that no call sees the previous one's
design.  Each timing is the best of N single calls, reference and engsim interleaved call by call.
Goals: 6 DOF at most 2x the reference; 12 DOF at most 1 ms.

Not a test: ``python benchmarks/bench_solve.py [N]``.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import sys
import time

import numpy as np

import engsim


def reference(system):
    """Frequencies (Hz), mass-normalized mode shapes (columns), KE shares (modes x DOF, percent) and the static
    deflection of ``system``, with numpy alone."""
    bodies = system.all_bodies
    nb = len(bodies)
    nd = 6 * nb
    names = {b.name: i for i, b in enumerate(bodies)}
    m = np.zeros((nd, nd))
    for i, b in enumerate(bodies):
        m[6 * i:6 * i + 3, 6 * i:6 * i + 3] = b.mass * np.eye(3)
        m[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = b.inertia
    cg = np.array([b.cg for b in bodies])
    mounts = system.mounts
    nm = len(mounts)
    pos = np.array([mt.position for mt in mounts])
    rates = np.array([mt.rates for mt in mounts])
    c, s = np.cos(np.radians([mt.angles_deg for mt in mounts])).T, np.sin(np.radians([mt.angles_deg
                                                                                      for mt in mounts])).T
    (cx, cy, cz), (sx, sy, sz) = c, s
    q = np.array([[cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
                  [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
                  [-sy, cy * sx, cy * cx]]).transpose(2, 0, 1)  # Rz Ry Rx: columns P, Q, R
    kt = (q * rates[:, None, :]) @ q.transpose(0, 2, 1)
    g = np.zeros((nm, 3, nd))
    for j, mt in enumerate(mounts):
        for side, sign in ((mt.between[1], 1.0), (mt.between[0], -1.0)):
            if side == "ground":
                continue
            b = names[side]
            r = pos[j] - cg[b]
            g[j, :, 6 * b:6 * b + 3] = sign * np.eye(3)
            g[j, :, 6 * b + 3:6 * b + 6] = -sign * np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    kg = kt @ g
    g2 = g.reshape(3 * nm, nd)
    k = g2.T @ kg.reshape(3 * nm, nd)
    own = [system.static_ratio if mt.static_ratio is None else mt.static_ratio for mt in mounts]
    ratios = np.array([1.4 if r is None else r for r in own])
    k_static = g2.T @ (kg / ratios[:, None, None]).reshape(3 * nm, nd)
    l_inv = np.linalg.inv(np.linalg.cholesky(m))
    w, y = np.linalg.eigh(l_inv @ k @ l_inv.T)
    v = l_inv.T @ y
    ke = v * (m @ v)
    ke = 100.0 * (ke / ke.sum(axis=0)).T
    f = np.zeros((nb, 6))
    f[:, :3] = -np.array([b.mass for b in bodies])[:, None] * system.gravity * np.asarray(system.up)
    x = np.linalg.solve(k_static, f.ravel())
    return np.sqrt(w) / (2 * np.pi), v, ke, x


def with_engsim(system):
    sol = engsim.solve(system)
    return sol.frequencies_hz, sol.modes.vectors, sol.kinetic_energy_percent, sol.static.x


def variants(system, n=64, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        mounts = tuple(dataclasses.replace(mt, rates=tuple(np.asarray(mt.rates) * rng.uniform(0.8, 1.2, 3)),
                                           angles_deg=tuple(np.asarray(mt.angles_deg) + rng.uniform(-5, 5, 3)),
                                           axes=None)
                       for mt in system.mounts)
        out.append(dataclasses.replace(system, mounts=mounts))
    return out


def interleaved(systems, n):
    """(best reference seconds, best engsim seconds) over ``n`` calls each, alternating call by call."""
    best_r = best_e = float("inf")
    clock = time.perf_counter
    for i in range(n):
        s = systems[i % len(systems)]
        t0 = clock()
        reference(s)
        t1 = clock()
        with_engsim(s)
        t2 = clock()
        best_r, best_e = min(best_r, t1 - t0), min(best_e, t2 - t1)
    return best_r, best_e


def agreement(system) -> float:
    """Largest relative difference of the reference's outputs from engsim's (mode shapes signed alike)."""
    ref, got = list(reference(system)), with_engsim(system)
    v = ref[1]
    ref[1] = v * np.where(v[np.argmax(np.abs(v), axis=0), np.arange(v.shape[1])] < 0, -1.0, 1.0)
    return max(float(np.abs(a - b).max() / np.abs(b).max()) for a, b in zip(ref, got))


def main(n=3000):
    print(f"engsim {engsim.__version__}, numpy {np.__version__}, Python {platform.python_version()}, "
          f"{platform.machine()}, {os.cpu_count()} CPUs; best of {n} calls, interleaved")
    goals = {6: ("ratio", 2.0), 12: ("ms", 1.0)}
    for name in ("v6-diesel", "v6-diesel-cradle"):
        base = engsim.read_input(engsim.example_path(name))
        nd = base.n_dof
        print(f"\n{name} ({nd} DOF, {base.n_mounts} mounts): reference and engsim agree to "
              f"{agreement(base):.1e} (largest relative difference)")
        for label, systems in (("one design", [base]), ("64 designs in turn", variants(base))):
            interleaved(systems, 50)  # warm up
            t_ref, t_eng = interleaved(systems, n)
            ratio = t_eng / t_ref
            kind, goal = goals.get(nd, ("ratio", 2.0))
            met = (ratio <= goal) if kind == "ratio" else (t_eng * 1e3 <= goal)
            print(f"  {label:20s} reference {t_ref * 1e6:7.1f} us   engsim.solve {t_eng * 1e6:7.1f} us   "
                  f"ratio {ratio:4.2f}   goal {'<=' + str(goal) + 'x' if kind == 'ratio' else '<=' + str(goal) + ' ms'}"
                  f": {'met' if met else 'NOT met'}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:2]))
