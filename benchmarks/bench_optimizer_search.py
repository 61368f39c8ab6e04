"""The optimizer's search against the pinned baseline, on generated three-mount problems.

Problems (``problem(seed)``, 12 by default): a body with coupled inertia (every
product of inertia 10 to 20 percent of its two moments) on three mounts in a
jittered transverse three-point layout; the 18 variables are the rates of each
mount within +-30 % and its angles within +-15 degrees of the start, the
positions fixed; maximize the worst dominant kinetic-energy share (full mass
matrix; dominant DOF by the one-to-one pairing).  Every third problem
(seeds 2, 5, 8, 11) adds frequency windows by dominant DOF (the start's
frequency -20 %/+25 %, one DOF's window above its start: the start misses it) and
static-deflection limits (|C.G. deflection| at ratio 1.5 at most 1.1 times the
start's in the three translations).

- engsim: ``optimize(system, spec, seed=seed)``, every setting its default
  (``effort = "normal"``), from the design file the problem writes.
- the baseline, pinned: scipy's ``differential_evolution`` (``popsize=30``,
  ``maxiter=300``, ``polish=False``, seeded, every other setting scipy's:
  best1bin, tol 0.01, Latin hypercube) on a penalty form (minimize
  ``-worst share + 1000 * sum of the scaled misses``), the whole generation
  in one kernel call (``vectorized=True``), then SLSQP (maxiter 200) from its
  best point with scipy's finite-difference gradients, the constraints as
  constraints and the max-min objective as an epigraph, on the variables scaled
  to [0, 1]; one BLAS thread, as engsim.

Both final designs are judged by one independent function (``judge_system``:
``engsim.solve`` of ``ps.with_vector(x)``, the pairing by scipy's
``linear_sum_assignment``, feasible when no entry misses by more than 1e-6 of
its bound).  Printed: per problem both objectives and times; then how often
engsim's best is at least the baseline's (within 0.01 percentage points), the
worst shortfall, and the time ratio (sum of engsim's times over the sum of the
baseline's; each side the best of ``--repeat`` runs).  Goal: at least the
baseline's value on every problem in at most a third of its time.

The efforts' presets and the choice of the starts were tuned on problems 0-11 (the default set), the
number of starts and finalists of today's ``normal`` on 12-23 and 24-35 (problems 19 and 30);
``--first 12``, ``--first 24`` and ``--first 36`` run twelve others each.  On 2026-12-24 (commit fbf999b,
benchmarks/RESULTS.md) every set of 0-47 gave 12 of 12 at a time ratio of 0.13-0.19.

Not a test: ``python benchmarks/bench_optimizer_search.py [--problems N] [--first SEED] [--repeat N]
[--effort E]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import engsim
from engsim.analysis import kernel
from engsim.model.system import EngineSystem, Mount, RigidBody

#: "At least the baseline's value": engsim's worst share may fall short by at most this (percentage points).
OBJECTIVE_ATOL = 0.01
#: Feasibility tolerance of the judge (fraction of each bound's scale), as engsim's.
RTOL = 1e-6
#: The baseline's penalty weight on the sum of the scaled misses (the worst share is 0..100).
PENALTY = 1000.0
STATIC_RATIO = 1.5
#: The pinned baseline's settings.
BASELINE_POPSIZE, BASELINE_MAXITER, BASELINE_SLSQP_ITER = 30, 300, 200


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


def _list(a) -> str:
    return "[" + ", ".join(f"{float(x):.9g}" for x in a) + "]"


class Limits:
    """The constraints of one problem (None: none): windows by dominant DOF and |static| maxima."""

    def __init__(self, fmin=None, fmax=None, smax=None):
        self.fmin, self.fmax, self.smax = fmin, fmax, smax


def problem(seed: int):
    """(system, design file text, Limits) of one seeded 18-variable three-mount problem."""
    rng = np.random.default_rng(1000 + seed)
    cg = np.array([0.2, -0.1, 0.5]) + rng.uniform(-0.05, 0.05, 3)
    body = RigidBody(mass=float(rng.uniform(160.0, 200.0)), inertia=coupled_inertia(rng), cg=cg)
    offsets = np.array([[0.25, -0.25, -0.10], [-0.20, 0.40, 0.05], [-0.45, 0.05, -0.25]])
    offsets = offsets + rng.uniform(-0.05, 0.05, offsets.shape)
    start_angles = np.array([(0, -60, 0), (10, -45, 30), (0, -20, 90)]) + rng.uniform(-10, 10, (3, 3))
    mounts, variables = [], []
    for i, (off, ang) in enumerate(zip(offsets, start_angles)):
        name = f"mount{i + 1}"
        rates = rng.uniform(8e4, 3e5, 3)
        mounts.append(Mount(position=cg + off, rates=rates, angles_deg=ang, name=name))
        variables.append(f'[[variables]]\nname = "{name}.rates"\nmin = {_list(0.7 * rates)}\n'
                         f'max = {_list(1.3 * rates)}\n')
        variables.append(f'[[variables]]\nname = "{name}.angles_deg"\nmin = {_list(ang - 15)}\n'
                         f'max = {_list(ang + 15)}\n')
    system = EngineSystem(body=body, mounts=tuple(mounts), gravity=9.81, static_ratio=STATIC_RATIO,
                          title=f"three mounts, generated problem {seed}")
    text = "\n".join(variables) + '\n[objective]\nmaximize = "min_dominant_kinetic_energy_percent"\n'
    limits = Limits()
    if seed % 3 == 2:
        from scipy.optimize import linear_sum_assignment
        sol = engsim.solve(system, ratio=STATIC_RATIO)
        ke = np.asarray(sol.kinetic_energy_percent)
        f_dof = np.asarray(sol.frequencies_hz)[np.argsort(linear_sum_assignment(ke, maximize=True)[1])]
        fmin, fmax = 0.8 * f_dof, 1.25 * f_dof
        k = int(rng.integers(6))
        fmin[k], fmax[k] = 1.03 * f_dof[k], 1.3 * f_dof[k]  # the start misses this window
        smax = np.full(6, np.inf)
        smax[:3] = 1.1 * np.abs(np.asarray(sol.static.cg))[:3]
        limits = Limits(fmin, fmax, smax)
        text += (f'\n[[constraints]]\nquantity = "frequency_hz"\nby = "dominant_dof"\nmin = {_list(fmin)}\n'
                 f'max = {_list(fmax)}\n\n[[constraints]]\nquantity = "static_deflection"\nratio = {STATIC_RATIO}\n'
                 f'gravity = 9.81\nmax = [{", ".join(f"{x:.9g}" if np.isfinite(x) else "inf" for x in smax)}]\n')
    return system, text, limits


# --------------------------------------------------------------------------- the independent judge
def _misses(limits: Limits, f_dof, static):
    if limits.fmin is None:
        return np.zeros(0)
    fin = np.isfinite(limits.smax)
    return np.concatenate([np.maximum(limits.fmin - f_dof, 0.0) / np.maximum(limits.fmin, 0.1),
                           np.maximum(f_dof - limits.fmax, 0.0) / limits.fmax,
                           np.maximum(np.abs(static[fin]) - limits.smax[fin], 0.0) / limits.smax[fin]])


def judge(batch, limits: Limits):
    """(objective (N,), scaled misses (N, r)) of a kernel solution at ratio 1.4 (rejected: -inf, 1000)."""
    from scipy.optimize import linear_sum_assignment
    n = len(batch.ok)
    r = 0 if limits.fmin is None else 12 + int(np.isfinite(limits.smax).sum())
    obj = np.full(n, -np.inf)
    misses = np.full((n, r), 1e3)
    ke = batch.kinetic_energy_percent
    freq = np.sqrt(np.maximum(batch.omega2, 0.0)) / (2 * np.pi)
    good = batch.ok & np.all(np.isfinite(ke.reshape(n, -1)), axis=1)
    for i in np.flatnonzero(good):
        dof = linear_sum_assignment(ke[i], maximize=True)[1]
        obj[i] = ke[i, np.arange(6), dof].min()
        misses[i] = _misses(limits, freq[i, np.argsort(dof)], batch.static[i] * STATIC_RATIO / 1.4)
    return obj, misses


def judge_system(system: EngineSystem, limits: Limits):
    """(objective, feasible) of a model by engsim.solve (ratio 1.5), with the judge's rules."""
    from scipy.optimize import linear_sum_assignment
    sol = engsim.solve(system, ratio=STATIC_RATIO)
    ke = np.asarray(sol.kinetic_energy_percent)
    dof = linear_sum_assignment(ke, maximize=True)[1]
    f_dof = np.asarray(sol.frequencies_hz)[np.argsort(dof)]
    miss = _misses(limits, f_dof, np.asarray(sol.static.cg))
    return float(ke[np.arange(6), dof].min()), bool(np.all(miss <= RTOL))


# --------------------------------------------------------------------------- the baseline (a plain script)
def baseline(ps, lo, hi, limits: Limits, seed: int) -> dict:
    """The pinned baseline: DE (popsize 30, maxiter 300, polish off) on the penalty form, then SLSQP
    with finite differences from its best point."""
    from scipy.optimize import differential_evolution, linear_sum_assignment, minimize
    span = hi - lo

    def model(U):
        U = np.clip(np.atleast_2d(U), 0.0, 1.0)
        return kernel.solve_batch(ps.to_arrays(lo + U * span), ratio=1.4)

    def penalty(U):
        obj, miss = judge(model(U), limits)
        return np.where(np.isfinite(obj), -obj, 1e3) + PENALTY * miss.sum(axis=1)

    t0 = time.perf_counter()
    de = differential_evolution(lambda ut: penalty(np.asarray(ut).T), [(0.0, 1.0)] * len(lo),
                                popsize=BASELINE_POPSIZE, maxiter=BASELINE_MAXITER, rng=np.random.default_rng(seed),
                                polish=False, vectorized=True, updating="deferred")
    cache = {}

    def at(u):
        key = np.asarray(u, float).tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = model(u)
        return cache[key]

    n_rows = 6 + (0 if limits.fmin is None else 12 + 2 * int(np.isfinite(limits.smax).sum()))

    def rows(z):
        b = at(z[:-1])
        ke = b.kinetic_energy_percent[0]
        if not b.ok[0] or not np.all(np.isfinite(ke)):
            return -np.ones(n_rows)
        dof = linear_sum_assignment(ke, maximize=True)[1]
        share = ke[np.arange(6), dof]
        out = [(share - z[-1]) / 100.0]
        if limits.fmin is not None:
            f_dof = (np.sqrt(np.maximum(b.omega2[0], 0.0)) / (2 * np.pi))[np.argsort(dof)]
            fin = np.isfinite(limits.smax)
            x = (b.static[0] * STATIC_RATIO / 1.4)[fin]
            out += [(f_dof - limits.fmin) / np.maximum(limits.fmin, 0.1), (limits.fmax - f_dof) / limits.fmax,
                    (limits.smax[fin] - x) / limits.smax[fin], (limits.smax[fin] + x) / limits.smax[fin]]
        return np.concatenate(out)

    u0 = np.asarray(de.x, float)
    t_start = judge(model(u0), limits)[0][0]
    z0 = np.concatenate([u0, [t_start if np.isfinite(t_start) else 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(lambda z: -z[-1] / 100.0, z0, method="SLSQP", bounds=[(0.0, 1.0)] * len(lo) + [(None, None)],
                       constraints=[{"type": "ineq", "fun": rows}], options={"maxiter": BASELINE_SLSQP_ITER})
    seconds = time.perf_counter() - t0
    cands = []
    for u in (u0, np.clip(res.x[:-1], 0.0, 1.0)):
        obj, miss = judge(model(u), limits)
        cands.append((bool(np.all(miss[0] <= RTOL)), float(obj[0]), -float(miss[0].sum()), u))
    feas, obj, _, u = max(cands, key=lambda c: (c[0], c[1] if c[0] else c[2]))
    return dict(objective=obj, feasible=feas, seconds=seconds, generations=int(de.nit), vector=lo + u * span)


# --------------------------------------------------------------------------- the comparison
def compare(seed: int, repeat: int, effort: str | None) -> dict:
    from engsim.studies.optimize import DesignProblem, limited_blas_threads, optimize, read_design
    system, text, limits = problem(seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "design.toml"
        path.write_text(text)
        spec = read_design(path, system)
    prob = DesignProblem(system, spec)
    ps, lo, hi = prob.ps, prob.lo, prob.hi
    runs, bruns = [], []
    for _ in range(repeat):  # alternate, so that both sides see the same machine
        runs.append(optimize(system, spec, seed=seed, **({"effort": effort} if effort else {})))
        with limited_blas_threads(1):
            bruns.append(baseline(ps, lo, hi, limits, seed))
    r = min(runs, key=lambda x: x.seconds)
    b = min(bruns, key=lambda x: x["seconds"])
    e_obj, e_feas = judge_system(r.system, limits)
    b_obj, b_feas = judge_system(ps.with_vector(b["vector"]), limits)
    shortfall = (b_obj - e_obj) if b_feas else (-np.inf if e_feas else 0.0)
    if b_feas and not e_feas:
        shortfall = np.inf
    at_least = shortfall <= OBJECTIVE_ATOL
    kind = "windows + static" if limits.fmin is not None else "unconstrained"
    print(f"problem {seed:>2} ({kind:>16}): engsim {e_obj:8.4f} % {'feasible' if e_feas else 'INFEASIBLE'} "
          f"{r.seconds:6.2f} s | baseline {b_obj:8.4f} % {'feasible' if b_feas else 'INFEASIBLE'} "
          f"{b['seconds']:6.2f} s "
          f"({b['generations']} generations) | engsim - baseline {e_obj - b_obj:+.4f} points, time ratio "
          f"{r.seconds / b['seconds']:.2f}{'' if at_least else '  (SHORT)'}", flush=True)
    return dict(seed=seed, at_least=at_least, shortfall=shortfall, e=r.seconds, b=b["seconds"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=12, help="number of generated problems (default 12)")
    ap.add_argument("--first", type=int, default=0, help="seed of the first problem (default 0)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each side per problem (best time of them)")
    ap.add_argument("--effort", default=None, help="engsim's effort (default: its default)")
    args = ap.parse_args(argv)
    import scipy
    print(f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy "
          f"{np.__version__}, scipy {scipy.__version__}; load average {os.getloadavg()[0]:.1f} at start", flush=True)
    out = [compare(s, args.repeat, args.effort) for s in range(args.first, args.first + args.problems)]
    n_ok = sum(x["at_least"] for x in out)
    worst = max(x["shortfall"] for x in out)
    ratio = sum(x["e"] for x in out) / sum(x["b"] for x in out)
    worst_ratio = max(x["e"] / x["b"] for x in out)
    print(f"\nengsim at least the baseline's value (within {OBJECTIVE_ATOL} points): {n_ok} of {len(out)}")
    print(f"worst shortfall: {max(worst, 0.0):.4f} points" + (" (engsim infeasible where the baseline is feasible)"
                                                            if worst == np.inf else ""))
    print(f"time ratio engsim / baseline: {ratio:.3f} in all (worst problem {worst_ratio:.3f})")
    met = n_ok == len(out) and ratio <= 1 / 3
    print(f"goal (at least the baseline's value on every problem, at most a third of its time): "
          f"{'met' if met else 'MISSED'}; load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main(sys.argv[1:])
