"""Mount-layout optimization: engsim's default against the pinned baseline, and gradient speed.

1. Three 27-variable three-mount problems (seeds 0, 1, 2; ``problem``): a body
   with strongly coupled inertia (every product of inertia 10 to 20 percent of
   both of its moments; a physical tensor: principal moments meet A + B >= C),
   three mounts whose positions may move in 0.2 m boxes that exclude the start
   (the start violates 9 of the 27 bounds), orientations within +-180 degrees
   and the three rates of each mount in [3e4, 6e5] N/m; the constraints of the
   issue's example design (frequency windows by dominant DOF, every dominant
   kinetic-energy share >= 95 %, the static deflection limits with ratio 1.5);
   maximize the worst dominant kinetic-energy share (full-mass convention).

   - engsim: ``optimize(system, read_design(file, system), method="auto", seed=seed)``,
     every setting its default.
   - the baseline, pinned (``baseline``, a plain script): scipy's
     ``differential_evolution`` (seeded, ``polish=False``, every other setting
     scipy's default: popsize 15, maxiter 1000, tol 0.01, best1bin) on a penalty
     form of the same problem (minimize ``-worst share + 1000 * sum of the
     misses``, each miss divided by its bound), the whole generation in one
     kernel call (``vectorized=True``; ``--per-design-baseline``: one kernel call
     with N = 1 per design, slower), then SLSQP from its best point (maxiter
     200) with scipy's finite-difference gradients and the constraints as
     constraints, the max-min objective as an epigraph (``max t s.t. share_i >=
     t``), on the variables scaled to [0, 1] as DE sees them; one BLAS thread,
     as engsim (faster for it too).

   Both final designs are judged by the same independent function (feasible
   when no entry misses by more than 1e-6 of its bound; the objective) through
   ``engsim.solve`` of ``ps.with_vector(x)``.  The two sides alternate, three
   runs each (``--repeat``): best time of 3, and every engsim run must give the
   same design (the reproducibility for a fixed seed).  Target: engsim feasible
   with at least the baseline's objective (1e-6 points) in at most half its time.

2. Gradient of the objective's pieces and every constraint row for the 27
   variables at the (projected) start of problem 0: the optimizer's analytic
   path as the polish runs it at an iterate (the design's kernel solve, then
   ``_Problem.base_jacobian`` -> ``engsim.analysis.sensitivity`` from that
   solution, the row Jacobian and the objective's pieces: value and gradient)
   against central differences
   of frequencies, KE table and static deflection with one model evaluation per
   difference (step 1e-5 of each variable's range), the way a user's script
   would do it (``ps.with_vector(v)`` + ``engsim.solve``, and ``ps.to_arrays`` +
   the kernel with N = 1); best of 3; the largest difference of the two
   answers relative to the largest derivative by each variable.

Not a test: ``make bench`` or ``python benchmarks/bench_optimize.py [SEEDS...] [--repeat N]``
(about 8 minutes on the project's 2-core machine).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import engsim
from engsim.analysis import kernel
from engsim.model.system import EngineSystem, Mount, RigidBody

#: The constraints of the issue's example design (SI; by dominant DOF).
FREQ_MIN = np.array([7.0, 7.0, 9.0, 11.0, 11.0, 0.0])
FREQ_MAX = np.array([100.0, 100.0, 11.0, 14.0, 14.0, 18.0])
KE_MIN = 95.0
STATIC_RATIO = 1.5
STATIC_MAX = np.array([0.025, 0.010, 0.015, 0.02618, 0.06981, 0.02618])
RATE_BOX = (3.0e4, 6.0e5)
POSITION_BOX = 0.2  # m, each axis
#: Feasibility tolerance of the independent judge (fraction of each bound's scale), as engsim's.
RTOL = 1e-6
#: The baseline's penalty weight on the sum of the scaled misses (the worst share is 0..100).
PENALTY = 1000.0
#: "At least the baseline's objective": engsim's worst share may fall short of the baseline's by at
#: most this (percentage points), far below any printed digit (two designs at 100 % tie).
OBJECTIVE_ATOL = 1e-6


# --------------------------------------------------------------------------- the problems
def coupled_inertia(rng) -> np.ndarray:
    """A physical inertia tensor (kg m^2) whose products are 10-20 % of both of their moments."""
    while True:
        d = rng.uniform(5.5, 10.0, 3)
        t = np.diag(d)
        for a, b in ((0, 1), (0, 2), (1, 2)):
            lo, hi = 0.10 * max(d[a], d[b]), 0.20 * min(d[a], d[b])
            t[a, b] = t[b, a] = rng.choice([-1.0, 1.0]) * rng.uniform(lo, hi)
        w = np.linalg.eigvalsh(t)
        if w[0] > 0 and w[0] + w[1] >= w[2]:
            return t


def problem(seed: int):
    """(system, design file text) of one seeded 27-variable three-mount problem."""
    rng = np.random.default_rng(seed)
    cg = np.array([0.2, -0.1, 0.5]) + rng.uniform(-0.05, 0.05, 3)
    body = RigidBody(mass=float(rng.uniform(160.0, 200.0)), inertia=coupled_inertia(rng), cg=cg)
    # a transverse three-point layout (right, left, torque rod) about the C.G., jittered
    offsets = np.array([[0.25, -0.25, -0.10], [-0.20, 0.40, 0.05], [-0.45, 0.05, -0.25]])
    offsets = offsets + rng.uniform(-0.05, 0.05, offsets.shape)
    start_angles = [(0, -90, 0), (10, -60, 30), (0, 0, 90)]
    mounts, variables = [], []
    for i, (off, ang) in enumerate(zip(offsets, start_angles)):
        pos = cg + off
        name = f"mount{i + 1}"
        mounts.append(Mount(position=pos, rates=rng.uniform(5e4, 3e5, 3), angles_deg=ang,
                            viscous=(80.0, 60.0, 60.0), name=name))
        # a box whose nearest face is 0.03 m from the start on every axis: the start violates it
        centre = pos + rng.choice([-1.0, 1.0], 3) * (POSITION_BOX / 2 + 0.03)
        lo, hi = centre - POSITION_BOX / 2, centre + POSITION_BOX / 2
        variables.append(f'[[variables]]\nname = "{name}.position"\nmin = {_list(lo)}\nmax = {_list(hi)}\n')
        variables.append(f'[[variables]]\nname = "{name}.angles_deg"\nmin = [-180, -180, -180]\n'
                         f'max = [180, 180, 180]\n')
        variables.append(f'[[variables]]\nname = "{name}.rates"\nmin = {RATE_BOX[0]:.1f}\nmax = {RATE_BOX[1]:.1f}\n')
    system = EngineSystem(body=body, mounts=tuple(mounts), gravity=9.81,  # the design file's: one static load
                          title=f"three mounts, coupled inertia, seed {seed}")
    constraints = (f'[[constraints]]\nquantity = "frequency_hz"\nby = "dominant_dof"\nmin = {_list(FREQ_MIN)}\n'
                   f'max = {_list(FREQ_MAX)}\n\n'
                   f'[[constraints]]\nquantity = "dominant_kinetic_energy_percent"\nmin = {KE_MIN}\n\n'
                   f'[[constraints]]\nquantity = "static_deflection"\nratio = {STATIC_RATIO}\ngravity = 9.81\n'
                   f'max = {_list(STATIC_MAX)}\n\n'
                   '[objective]\nmaximize = "min_dominant_kinetic_energy_percent"\n')
    return system, "\n".join(variables) + "\n" + constraints


def _list(a) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in a) + "]"


def products_percent(inertia) -> tuple:
    """(smallest, largest) |product| as percent of the larger / smaller of its two moments."""
    d = np.diag(inertia)
    pairs = ((0, 1), (0, 2), (1, 2))
    return (min(100 * abs(inertia[a, b]) / max(d[a], d[b]) for a, b in pairs),
            max(100 * abs(inertia[a, b]) / min(d[a], d[b]) for a, b in pairs))


# --------------------------------------------------------------------------- the independent judge
def judge(batch, *, static_factor=STATIC_RATIO / 1.4):
    """(objective (N,), scaled misses (N, 24)) of every case of a kernel solution at ratio 1.4.

    The worst dominant share (dominant DOF: the one-to-one mode/DOF pairing that
    maximizes the summed shares), the frequency windows by dominant DOF, the
    dominant shares >= KE_MIN and |static| <= STATIC_MAX at ratio 1.5.
    Rejected cases: objective -inf, every miss 1000.
    """
    from scipy.optimize import linear_sum_assignment
    n = len(batch.ok)
    obj = np.full(n, -np.inf)
    misses = np.full((n, 24), 1e3)
    ke = batch.kinetic_energy_percent
    freq = np.sqrt(np.maximum(batch.omega2, 0.0)) / (2 * np.pi)
    good = batch.ok & np.all(np.isfinite(ke.reshape(n, -1)), axis=1)
    for i in np.flatnonzero(good):
        dof = linear_sum_assignment(ke[i], maximize=True)[1]  # DOF of each mode
        share = ke[i, np.arange(6), dof]
        f_dof = freq[i, np.argsort(dof)]                      # frequency of each DOF's mode
        static = np.abs(batch.static[i]) * static_factor
        obj[i] = share.min()
        misses[i] = np.concatenate([np.maximum(FREQ_MIN - f_dof, 0.0) / np.maximum(FREQ_MIN, 0.1),
                                    np.maximum(f_dof - FREQ_MAX, 0.0) / FREQ_MAX,
                                    np.maximum(KE_MIN - share, 0.0) / KE_MIN,
                                    np.maximum(static - STATIC_MAX, 0.0) / STATIC_MAX])
    return obj, misses


def judge_system(system: EngineSystem):
    """(objective, feasible) of a model by engsim.solve (ratio 1.5), with the judge's rules."""
    from scipy.optimize import linear_sum_assignment
    sol = engsim.solve(system, ratio=STATIC_RATIO)
    ke = np.asarray(sol.kinetic_energy_percent)
    dof = linear_sum_assignment(ke, maximize=True)[1]
    share = ke[np.arange(6), dof]
    f_dof = np.asarray(sol.frequencies_hz)[np.argsort(dof)]
    static = np.abs(np.asarray(sol.static.cg))
    misses = np.concatenate([np.maximum(FREQ_MIN - f_dof, 0.0) / np.maximum(FREQ_MIN, 0.1),
                             np.maximum(f_dof - FREQ_MAX, 0.0) / FREQ_MAX,
                             np.maximum(KE_MIN - share, 0.0) / KE_MIN,
                             np.maximum(static - STATIC_MAX, 0.0) / STATIC_MAX])
    return float(share.min()), bool(np.all(misses <= RTOL))


# --------------------------------------------------------------------------- the baseline (a plain script)
def baseline(ps, lo, hi, seed: int, *, batched: bool = True) -> dict:
    """scipy DE (seeded, polish=False, scipy's defaults) on the penalty form, then SLSQP with
    finite differences from its best point, the constraints as constraints.

    ``batched``: DE's generation as one kernel call (``vectorized=True``, ``updating="deferred"``),
    the stronger form; else one kernel call with N = 1 per design.
    """
    from scipy.optimize import differential_evolution, linear_sum_assignment, minimize
    span = hi - lo
    count = [0]

    def model(U):
        U = np.clip(np.atleast_2d(U), 0.0, 1.0)
        count[0] += len(U)
        return kernel.solve_batch(ps.to_arrays(lo + U * span), ratio=1.4)

    def penalty(U):
        obj, miss = judge(model(U))
        return np.where(np.isfinite(obj), -obj, 1e3) + PENALTY * miss.sum(axis=1)

    t0 = time.perf_counter()
    if batched:
        de = differential_evolution(lambda ut: penalty(np.asarray(ut).T), [(0.0, 1.0)] * len(lo),
                                    rng=np.random.default_rng(seed), polish=False, vectorized=True,
                                    updating="deferred")
    else:
        de = differential_evolution(lambda u: float(penalty(u)[0]), [(0.0, 1.0)] * len(lo),
                                    rng=np.random.default_rng(seed), polish=False)
    n_de = count[0]
    t_de = time.perf_counter() - t0
    cache = {}

    def at(u):
        key = np.asarray(u, float).tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = model(u)
        return cache[key]

    def rows(z):
        """Constraint functions g(z) >= 0 of (u, t): share_i - t, the frequency windows, shares, static."""
        b = at(z[:-1])
        ke = b.kinetic_energy_percent[0]
        if not b.ok[0] or not np.all(np.isfinite(ke)):
            return -np.ones(6 + 12 + 6 + 12)
        dof = linear_sum_assignment(ke, maximize=True)[1]
        share = ke[np.arange(6), dof]
        f_dof = (np.sqrt(np.maximum(b.omega2[0], 0.0)) / (2 * np.pi))[np.argsort(dof)]
        x = b.static[0] * STATIC_RATIO / 1.4
        return np.concatenate([(share - z[-1]) / 100.0,
                               (f_dof - FREQ_MIN) / np.maximum(FREQ_MIN, 0.1), (FREQ_MAX - f_dof) / FREQ_MAX,
                               (share - KE_MIN) / KE_MIN,
                               (STATIC_MAX - x) / STATIC_MAX, (STATIC_MAX + x) / STATIC_MAX])

    u0 = np.asarray(de.x, float)
    t_start = judge(model(u0))[0][0]
    z0 = np.concatenate([u0, [t_start if np.isfinite(t_start) else 0.0]])
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(lambda z: -z[-1] / 100.0, z0, method="SLSQP", bounds=[(0.0, 1.0)] * len(lo) + [(None, None)],
                       constraints=[{"type": "ineq", "fun": rows}], options={"maxiter": 200})
    seconds = time.perf_counter() - t0
    n_total = count[0]
    # the better of the DE's best and the SLSQP result, by the judge (feasible first)
    cands = []
    for u in (u0, np.clip(res.x[:-1], 0.0, 1.0)):
        obj, miss = judge(model(u))
        cands.append((bool(np.all(miss[0] <= RTOL)), float(obj[0]), -float(miss[0].sum()), u))
    feas, obj, _, u = max(cands, key=lambda c: (c[0], c[1] if c[0] else c[2]))
    return dict(objective=obj, feasible=feas, seconds=seconds, de_seconds=t_de, evaluations=n_total,
                de_evaluations=n_de, de_generations=int(de.nit), slsqp_iterations=int(res.nit),
                vector=lo + u * span)


# --------------------------------------------------------------------------- gradients
def gradient_bench(system, spec, repeat: int) -> dict:
    """The optimizer's analytic gradient path against central differences (one model per difference)."""
    from engsim.studies.optimize import _Problem
    prob = _Problem(system, spec)
    ps = prob.ps
    u = prob.to_u(np.clip(ps.as_vector(), prob.lo, prob.hi))
    v = prob.to_v(u)

    def analytic():
        """What the polish does at an iterate: solve the design (its values), then the analytic
        derivatives from that solution, the row Jacobian and the objective's pieces."""
        b = prob.evaluate(u[None])
        jac = prob.base_jacobian(u, b)
        return jac, prob.row_jacobian(b, jac), prob.objective_parts(b, jac)

    # central differences per unit of each variable (file units), step 1e-5 of its range
    steps = 1e-5 * prob.span

    def by_solve(x):
        sol = engsim.solve(ps.with_vector(x), ratio=1.4)
        return sol.frequencies_hz, sol.kinetic_energy_percent, sol.static.cg

    def by_kernel(x):
        b = kernel.solve_batch(ps.to_arrays(x[None]), ratio=1.4)
        return b.frequencies_hz[0], b.kinetic_energy_percent[0], b.static[0]

    def central(model):
        out = [np.zeros((6, len(v))), np.zeros((6, 6, len(v))), np.zeros((6, len(v)))]
        for j, h in enumerate(steps):
            e = np.zeros(len(v))
            e[j] = h
            plus, minus = model(v + e), model(v - e)
            for o, a, b in zip(out, plus, minus):
                o[..., j] = (a - b) / (2 * h)
        return out

    def best(fn, calls):
        t = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(calls):
                fn()
            t = min(t, (time.perf_counter() - t0) / calls)
        return t

    t_analytic = best(analytic, 20)
    t_solve = best(lambda: central(by_solve), 3)
    t_kernel = best(lambda: central(by_kernel), 3)
    jac = analytic()[0]
    fd = central(by_solve)
    fd_kernel = central(by_kernel)
    errors = {}
    for name, a, f, g in (("frequencies", jac["freq"], fd[0], fd_kernel[0]),
                          ("KE table", jac["ke"], fd[1], fd_kernel[1]),
                          ("static deflection", jac["static"], fd[2], fd_kernel[2])):
        a = np.asarray(a) / prob.span  # per unit of u -> per unit of each variable
        scale = np.max(np.abs(a.reshape(-1, a.shape[-1])), axis=0)
        errors[name] = max(float(np.max(np.abs((a - x).reshape(-1, a.shape[-1])) / scale)) for x in (f, g))
    return dict(analytic=t_analytic, solve=t_solve, kernel=t_kernel, errors=errors, p=len(v))


# --------------------------------------------------------------------------- the comparison
def compare(seed: int, repeat: int, *, batched: bool = True) -> dict:
    from engsim.studies.optimize import _Problem, limited_blas_threads, optimize, read_design
    system, text = problem(seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "design.toml"
        path.write_text(text)
        spec = read_design(path, system)
    prob = _Problem(system, spec)
    ps, lo, hi = prob.ps, prob.lo, prob.hi
    v0 = ps.as_vector()
    outside = int(np.sum((v0 < lo) | (v0 > hi)))
    pmin, pmax = products_percent(system.body.inertia_array)
    print(f"\nproblem {seed}: {len(lo)} variables ({outside} of the start outside their bounds), mass "
          f"{system.body.mass:.1f} kg, products of inertia {pmin:.1f}-{pmax:.1f} % of their moments", flush=True)
    runs, bruns = [], []
    for k in range(repeat):  # alternate, so that both sides see the same machine
        runs.append(optimize(system, spec, method="auto", seed=seed))
        with limited_blas_threads(1):  # the baseline's small linear algebra is faster on one thread too
            bruns.append(baseline(ps, lo, hi, seed, batched=batched))
        print(f"  run {k + 1}: engsim {runs[-1].seconds:.1f} s, baseline {bruns[-1]['seconds']:.1f} s", flush=True)
    r, b = min(runs, key=lambda x: x.seconds), min(bruns, key=lambda x: x["seconds"])  # the fastest of each
    same = all(np.array_equal(x.optimum.vector, r.optimum.vector) and x.objective == r.objective for x in runs)
    same_b = all(np.array_equal(x["vector"], b["vector"]) for x in bruns)
    e_judged = judge_system(r.system)
    b_judged = judge_system(ps.with_vector(b["vector"]))
    e_t, b_t = min(x.seconds for x in runs), min(x["seconds"] for x in bruns)
    print(f"  engsim auto : objective {r.objective:.6f} %, feasible {r.feasible} (engsim.solve of the optimum: "
          f"{e_judged[0]:.4f} %, feasible {e_judged[1]}), {e_t:.1f} s best of {repeat}, {r.evaluations} designs, "
          f"reproducible {same}")
    print(f"  baseline    : objective {b['objective']:.6f} %, feasible {b['feasible']} (engsim.solve: "
          f"{b_judged[0]:.4f} %, feasible {b_judged[1]}), {b_t:.1f} s best of {repeat} (DE {b['de_seconds']:.1f} s, "
          f"{b['de_generations']} generations), {b['evaluations']} designs ({b['de_evaluations']} DE, "
          f"{b['slsqp_iterations']} SLSQP iterations), reproducible {same_b}")
    at_least = not b_judged[1] or e_judged[0] >= b_judged[0] - OBJECTIVE_ATOL
    ok = e_judged[1] and at_least and e_t <= 0.5 * b_t and same
    print(f"  time ratio baseline / engsim {b_t / e_t:.2f}x; objective engsim - baseline "
          f"{r.objective - b['objective']:+.6f} points; target (>= objective, <= half the time, reproducible) "
          f"{'met' if ok else 'MISSED'}", flush=True)
    return dict(seed=seed, engsim=r, baseline=b, engsim_seconds=e_t, baseline_seconds=b_t, met=ok,
                reproducible=same, spec=spec, system=system)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seeds", nargs="*", type=int, default=[0, 1, 2], help="problem seeds (default 0 1 2)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each side (best time of them)")
    ap.add_argument("--no-gradient", action="store_true", help="skip the gradient timing")
    ap.add_argument("--per-design-baseline", action="store_true",
                    help="the baseline's DE calls the kernel once per design (N = 1) instead of once per generation")
    args = ap.parse_args(argv)
    import scipy
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy "
          f"{np.__version__}, scipy {scipy.__version__}; load average {os.getloadavg()[0]:.1f} at start")
    results = [compare(seed, args.repeat, batched=not args.per_design_baseline) for seed in args.seeds]
    if not args.no_gradient:
        from engsim.studies.optimize import limited_blas_threads
        r0 = results[0]
        with limited_blas_threads(1):
            g = gradient_bench(r0["system"], r0["spec"], args.repeat)
        print(f"\ngradient of the objective's pieces and every constraint row, {g['p']} variables, "
              f"problem {r0['seed']}'s start (best of {args.repeat}):")
        print(f"  analytic (optimizer path: the design's solve, its sensitivities, row Jacobian): "
              f"{g['analytic'] * 1e3:.2f} ms")
        print(f"  central differences, 2 x {g['p']} x (ps.with_vector + engsim.solve): {g['solve'] * 1e3:.1f} ms "
              f"({g['solve'] / g['analytic']:.1f}x)")
        print(f"  central differences, 2 x {g['p']} x (ps.to_arrays + kernel N = 1): {g['kernel'] * 1e3:.1f} ms "
              f"({g['kernel'] / g['analytic']:.1f}x)")
        print("  largest difference, relative to the largest derivative by each variable: "
              + ", ".join(f"{k} {v:.1e}" for k, v in g["errors"].items()))
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")
    print("summary: " + "; ".join(f"problem {x['seed']}: {x['baseline_seconds'] / x['engsim_seconds']:.1f}x faster, "
                                  f"{x['engsim'].objective:.3f} vs {x['baseline']['objective']:.3f} %"
                                  f"{'' if x['met'] else ' (MISSED)'}" for x in results))


if __name__ == "__main__":
    main(sys.argv[1:])
