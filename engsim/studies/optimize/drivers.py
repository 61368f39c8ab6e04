"""The optimizer: a seeded differential evolution, then SLSQP polishes from many starts, best by the feasibility rules.

:func:`optimize` runs the global phase (scipy's differential evolution, the
whole population solved by one kernel call, constraints by the feasibility
rules, not penalties), then the local phase: a short gradient polish (SLSQP on
the scaled variables, exact gradients, the constraints as constraints, a
max-min objective as an epigraph ``max t s.t. KE_i >= t``) from the DE's best
and further distinct members (``polish_starts``: the members of every pairing of the modes
with the DOF in rounds, the best of each pairing, then the second best of each, ...), and the
best distinct ends (``finalists`` of the effort) polished on to ``polish_iterations``, so that
the run does not stop in the first basin it finds.  The polishes of a stage run in step (SLSQP
in reverse communication), the designs they wait for solved in one kernel call a round.  When no feasible design
is known after the global phase, a restoration phase (SLSQP minimizing the
largest scaled constraint miss) runs first, its end one more start.  A tracker
keeps the best design seen, the history and the progress."""

from __future__ import annotations

import dataclasses
import functools
import time

import numpy as np

from engsim.analysis.sensitivity import warn_parallel_angles
from engsim.errors import OptionError
from engsim.model.system import EngineSystem
from engsim.studies.optimize.problem import FEASIBILITY_RTOL, Batch, DesignProblem, gradient_note
from engsim.studies.optimize.results import HistoryPoint, OptimizationResult, describe
from engsim.studies.optimize.spec import EFFORTS, METHODS, DesignSpec
from engsim.util.blas import limited_blas_threads

__all__ = ["optimize", "POLISH_START_DISTANCE", "FINALIST_DISTANCE", "PAIRING_EVERY"]

#: Further polish starts (``polish_starts``) are DE members at least this far (max-norm of the
#: variables scaled to [0, 1]) from every start already taken: a tenth of every range, so that
#: they lie in other basins rather than beside the best.
POLISH_START_DISTANCE = 0.1
#: Two short polishes that ended within this max-norm distance (scaled variables) are in one basin:
#: only the better is polished on.
FINALIST_DISTANCE = 1e-2
#: Basins of these objectives are, mostly, pairings of the modes with the DOF (which DOF dominates
#: which mode, in the order of the frequencies): a polish mostly stays in its start's pairing, and a
#: pairing's basin can be far better than the pairing of the best members.  So the finalists take in
#: turn the best end of the next pairing and the next PAIRING_EVERY best ends (the polish starts take
#: the pairings' members in rounds: :func:`_distinct_starts`).
PAIRING_EVERY = 2


class _Tracker:
    """Keeps the best design by the feasibility rules, the history, and the progress callback."""

    def __init__(self, problem, progress):
        self.problem = problem
        self.progress = progress
        self.history = []
        self.best = None  # (key, u, batch)
        self.pairings = []  # the running best's pairing at every history point
        self.sign = 1.0 if problem.spec.objective.sense == "minimize" else -1.0
        self.local_step = 0   # iterations of the local phase so far
        self.local_total = 0  # and at most (set when it begins)

    def key(self, b: Batch, vals):
        viol = self.problem.scaled_violation(vals)
        feas = bool(b.ok[0]) and bool(np.all(viol <= FEASIBILITY_RTOL))
        total = float(np.sum(viol)) if viol.size else 0.0
        obj = float(b.objective[0])
        return (0, self.sign * obj, 0.0) if feas and np.isfinite(obj) else (1, total, self.sign * obj), feas, \
            float(viol.max()) if viol.size else 0.0

    def offer_local(self, b: Batch, label=None):
        """Record an iterate of the local phase (polishes and restoration: one running count)."""
        self.local_step += 1
        return self.offer(b, "polish", self.local_step, max(self.local_total, self.local_step), label)

    def offer(self, b: Batch, phase, step, total, label=None):
        """Record one design (``label``: the progress text's stage, default the phase's); its key."""
        vals = self.problem.row_values(b)
        key, feas, worst = self.key(b, vals)
        if self.best is None or key < self.best[0]:
            self.best = (key, b.U[0].copy(), b)
        if self.best[2].ok[0]:
            self.pairings.append(tuple(int(j) for j in self.best[2].pairing[0]))
        self.history.append(HistoryPoint(phase=phase, step=step, evaluations=self.problem.evaluations,
                                         objective=float(b.objective[0]), feasible=feas, violation=worst))
        if self.progress is not None:
            state = "feasible" if feas else f"infeasible, worst miss {worst:.3g} of its bound"
            what = {"start": "start", "global": f"generation {step}", "polish": f"polish iteration {step}",
                    "restoration": f"restoration iteration {step}"}[label or phase]
            self.progress(step, total, f"{what}: objective {b.objective[0]:.6g} ({state})")
        return key


def _global(problem: DesignProblem, u0, seed, tracker: _Tracker):
    from scipy.optimize import NonlinearConstraint, differential_evolution
    settings = problem.spec.settings
    cache = {}
    sign = tracker.sign

    def look(Ut):
        Ut = np.asarray(Ut, float)
        U = np.ascontiguousarray(Ut.T if Ut.ndim == 2 else Ut[None])
        keys = [u.tobytes() for u in U]
        todo = [i for i, k in enumerate(keys) if k not in cache]
        if todo:
            if len(cache) > 50000:
                cache.clear()
            b = problem.evaluate(U[todo])
            # one aggregate: the sum of every row's scaled excess beyond the tolerance (0 iff
            # feasible), so that two infeasible designs compare by how much they miss in all
            # (with one constraint per row scipy accepts an infeasible trial only when it is
            # no worse in every row, and the search stalls)
            excess = np.maximum(problem.scaled_violation(problem.row_values(b)) - FEASIBILITY_RTOL, 0.0)
            total = excess.sum(axis=1)
            obj = np.where(b.ok & np.isfinite(b.objective), sign * b.objective, np.inf)
            for j, i in enumerate(todo):
                cache[keys[i]] = (obj[j], total[j], b.pairing[j].tobytes())
        got = [cache[k] for k in keys]
        return np.array([g[0] for g in got], float), np.array([g[1] for g in got], float), [g[2] for g in got]

    def energy(Ut):
        e = look(Ut)[0]
        return e if np.ndim(Ut) == 2 else e[0]

    def cons(Ut):
        c = look(Ut)[1]
        return c[None, :] if np.ndim(Ut) == 2 else c[:1]

    constraints = (NonlinearConstraint(cons, -np.inf, 0.0),) if problem.rows else ()
    generation = [0]

    def callback(intermediate_result):
        generation[0] += 1
        b = problem.evaluate(np.asarray(intermediate_result.x, float)[None])
        problem.evaluations -= 1  # a re-evaluation of a member, not a new design
        tracker.offer(b, "global", generation[0], settings.generations)

    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's notes on constraint handling; the result says it all
        res = differential_evolution(energy, [(0.0, 1.0)] * problem.p, maxiter=settings.generations,
                                     popsize=settings.population, tol=1e-8, rng=np.random.default_rng(seed),
                                     polish=False, init="latinhypercube", updating="deferred", vectorized=True,
                                     constraints=constraints, x0=u0, callback=callback)
    if generation[0] == 0:  # no generation ran: record the initial population's best
        b = problem.evaluate(np.asarray(res.x, float)[None])
        problem.evaluations -= 1
        tracker.offer(b, "global", 0, settings.generations)
    pop = np.asarray(getattr(res, "population", np.zeros((0, problem.p))), float)
    energies, misses, pairings = look(pop.T) if len(pop) else (np.zeros(0), np.zeros(0), [])
    return _distinct_starts(np.asarray(res.x, float), pop, energies, misses, pairings, settings.polish_starts)


def _alternate(a, b, every=None):
    """One of a, then ``every`` of b, in turn (a[0], b[0], b[1], a[1], b[2], b[3], ... for every = 2;
    default :data:`PAIRING_EVERY`); the rest of either after the other ends."""
    every = PAIRING_EVERY if every is None else every
    out, i, j = [], 0, 0
    while i < len(a) or j < len(b):
        if i < len(a):
            out.append(a[i])
            i += 1
        out.extend(b[j:j + every])
        j += every
    return out


def _distinct_starts(best, pop, energies, misses, pairings, k):
    """The DE's best and up to k - 1 further members, each at least POLISH_START_DISTANCE (max-norm,
    scaled variables) from the starts already taken, the pairings' members in rounds: the best member
    of every pairing of the modes with the DOF (``pairings``, one per member; the pairings in the order
    of their best members), then the second best of every pairing that has two, and so on; "best" by
    the feasibility rules (feasible by objective, then infeasible by total miss).

    A pairing's basin is often reached from only a few of its members, and not its best by value (a
    polish from the best members of the global phase often ends below one from a worse member of another
    pairing), so every pairing gets starts before any gets many."""
    starts = [best]
    order = np.lexsort((np.where(misses > 0, 0.0, energies), np.where(misses > 0, misses, -np.inf)))
    usable = [int(i) for i in order if np.isfinite(energies[i]) or misses[i] != 0]
    by_pairing = {}
    for i in usable:
        by_pairing.setdefault(pairings[i], []).append(i)
    groups = list(by_pairing.values())  # the pairings best first, each its members best first
    rounds = [g[r] for r in range(max(map(len, groups), default=0)) for g in groups if r < len(g)]
    for i in rounds:
        if len(starts) >= k:
            break
        if all(np.max(np.abs(pop[i] - s)) >= POLISH_START_DISTANCE for s in starts):
            starts.append(pop[i])
    return starts


@functools.lru_cache(maxsize=None)
def _reverse_slsqp():
    """scipy's SLSQP step in reverse communication (``slsqp(state, f, g, C, d, x, mult, xl, xu, buffer,
    indices)``, a private function of scipy >= 1.16), which lets several polishes run in step with their
    designs solved in one kernel call; None where it is not there or does not give, on a small problem,
    ``scipy.optimize.minimize``'s end to the last bit (then each polish runs through ``minimize``, the
    same iterations, one design at a time)."""
    try:
        from scipy.optimize import minimize
        from scipy.optimize._slsqplib import slsqp
    except ImportError:
        return None
    # max t s.t. t <= 1 - (x - 0.3)^2 - (y - 0.6)^2, t <= x + y / 2, on [0, 1]^2 (a max-min epigraph)
    def fun(z):
        return -z[2], np.array([0.0, 0.0, -1.0])

    cons = [{"type": "ineq", "fun": lambda z: np.array([1 - (z[0] - 0.3) ** 2 - (z[1] - 0.6) ** 2 - z[2],
                                                        z[0] + 0.5 * z[1] - z[2]]),
             "jac": lambda z: np.array([[-2 * (z[0] - 0.3), -2 * (z[1] - 0.6), -1.0], [1.0, 0.5, -1.0]])}]
    z0, bounds = np.array([0.9, 0.1, 0.0]), [(0.0, 1.0), (0.0, 1.0), (None, None)]

    def nothing(z):
        return
        yield

    try:
        steps = _slsqp_steps(slsqp, fun, cons, z0, bounds, 50, 1e-10, lambda z: None, nothing)
        try:
            next(steps)
            return None  # it asked for a design: not this loop's
        except StopIteration as stop:
            x, status = stop.value
        ref = minimize(fun, z0, jac=True, method="SLSQP", bounds=bounds, constraints=cons,
                       options={"maxiter": 50, "ftol": 1e-10})
    except Exception:  # noqa: BLE001 (another scipy's private interface: use minimize)
        return None
    return slsqp if np.array_equal(x, ref.x) and status == ref.status else None


class _Designs:
    """A polish's designs (scaled, clipped to [0, 1]) with their batches, the last 64 kept.  ``stepwise``:
    each is sent to the polish (:meth:`solved` yields it) before a step reads it; else :meth:`at` solves it."""

    def __init__(self, problem: DesignProblem, stepwise: bool):
        self.problem, self.stepwise, self.cache = problem, stepwise, {}

    def at(self, u):
        """``(entry, u)``: the design's cache entry (``{"b": Batch, ...}``) and u clipped."""
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        key = u.tobytes()
        if key not in self.cache:
            if self.stepwise:
                raise RuntimeError("a polish read a design it had not been sent")
            self._store(key, self.problem.evaluate(u[None]))
        return self.cache[key], u

    def solved(self, u):
        """A generator step: yields the design to be solved (when stepwise and not at hand), is sent its batch."""
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        key = u.tobytes()
        if self.stepwise and key not in self.cache:
            self._store(key, (yield u))

    def _store(self, key, b):
        if len(self.cache) > 64:
            self.cache.clear()
        self.cache[key] = {"b": b}


def _polish_steps(problem: DesignProblem, u0, tracker: _Tracker, analytic, maxiter: int, stepwise: bool):
    """SLSQP from u0 on (u, [t]): constraints as constraints, the max/min objective as an epigraph.

    A generator: with ``stepwise`` it yields each design (scaled, (p,)) it needs solved and is sent
    its one-row :class:`Batch` (:func:`_run_polishes` solves the designs of several polishes in one
    call); else it solves them itself and yields nothing.  At most ``maxiter`` iterations; returns
    ``(end, (key, u), done)``: where SLSQP ended (None for a rejected start), the best iterate by
    the feasibility rules with its key, and whether SLSQP stopped before the iteration limit."""
    p = problem.p
    designs = _Designs(problem, stepwise)
    at, solved = designs.at, designs.solved

    def jac_at(u):
        c, u = at(u)
        if "jac" not in c:
            b = c["b"]
            if not b.ok[0]:
                c["jac"] = None
            else:
                j = problem.base_jacobian(u, b, analytic=analytic)
                c["jac"] = (problem.row_jacobian(b, j), problem.objective_parts(b, j))
        return c

    yield from solved(u0)
    b0 = at(u0)[0]["b"]
    if not b0.ok[0]:
        return None, (tracker.key(b0, problem.row_values(b0))[0], np.asarray(u0, float)), True
    kind, vals0, _ = problem.objective_parts(b0, None)
    sense = problem.spec.objective.sense
    epi = kind == "epigraph"
    # scale of the objective: its size at the start (floored), so SLSQP's ftol is relative
    obj_scale = max(abs(float(np.min(vals0) if sense == "maximize" else np.max(vals0))) if epi else abs(vals0), 1e-12)
    if not epi and problem.spec.objective.name == "torque_roll_axis_misalignment_deg":
        obj_scale = max(obj_scale, 1e-8)
    nz = p + (1 if epi else 0)

    def split(z):
        return np.asarray(z[:p], float), (float(z[p]) if epi else 0.0)

    def fun(z):
        u, t = split(z)
        g = np.zeros(nz)
        if epi:
            g[p] = (-1.0 if sense == "maximize" else 1.0) / obj_scale
            return (-t if sense == "maximize" else t) / obj_scale, g
        c = jac_at(u)
        if c["jac"] is None:
            return 1e3, g
        _, v, d = c["jac"][1]
        g[:p] = d / obj_scale
        return v / obj_scale, g

    rows_lo, rows_hi, sc = problem.row_lo, problem.row_hi, problem.row_scale
    eq = np.isfinite(rows_lo) & (rows_lo == rows_hi)
    has_lo = np.isfinite(rows_lo) & ~eq
    has_hi = np.isfinite(rows_hi) & ~eq

    def ineq(z):
        u, t = split(z)
        c = at(u)[0]
        b = c["b"]
        if not b.ok[0]:
            return -np.ones(_n_ineq())
        vals = problem.row_values(b)[0]
        parts = [((vals - rows_lo) / sc)[has_lo], ((rows_hi - vals) / sc)[has_hi]]
        if epi:
            _, ov, _ = problem.objective_parts(b, None)
            parts.append(((ov - t) if sense == "maximize" else (t - ov)) / obj_scale)
        return np.concatenate(parts)

    def ineq_jac(z):
        u, t = split(z)
        c = jac_at(u)
        if c["jac"] is None:
            return np.zeros((_n_ineq(), nz))
        rj, (_, _, od) = c["jac"]
        blocks = []
        for mask, sgn in ((has_lo, 1.0), (has_hi, -1.0)):
            blk = np.zeros((int(mask.sum()), nz))
            blk[:, :p] = sgn * rj[mask] / sc[mask, None]
            blocks.append(blk)
        if epi:
            blk = np.zeros((len(od), nz))
            s = 1.0 if sense == "maximize" else -1.0
            blk[:, :p] = s * od / obj_scale
            blk[:, p] = -s / obj_scale
            blocks.append(blk)
        return np.vstack(blocks)

    def _n_ineq():
        return int(has_lo.sum() + has_hi.sum()) + (len(vals0) if epi else 0)

    def eqf(z):
        u, _ = split(z)
        b = at(u)[0]["b"]
        if not b.ok[0]:
            return np.ones(int(eq.sum()))
        return ((problem.row_values(b)[0] - rows_lo) / sc)[eq]

    def eq_jac(z):
        u, _ = split(z)
        c = jac_at(u)
        out = np.zeros((int(eq.sum()), nz))
        if c["jac"] is not None:
            out[:, :p] = c["jac"][0][eq] / sc[eq, None]
        return out

    cons = []
    if eq.any():
        cons.append({"type": "eq", "fun": eqf, "jac": eq_jac})
    if _n_ineq():
        cons.append({"type": "ineq", "fun": ineq, "jac": ineq_jac})
    z0 = np.concatenate([u0, [float(np.min(vals0) if sense == "maximize" else np.max(vals0))]]) if epi else u0.copy()
    bounds = [(0.0, 1.0)] * p + ([(None, None)] if epi else [])
    step = [0]
    last = [None]
    own = [(tracker.key(b0, problem.row_values(b0))[0], np.clip(np.asarray(u0, float), 0.0, 1.0))]

    def record(u):
        c, u = at(u)
        key = tracker.offer_local(c["b"])
        if key < own[0][0]:
            own[0] = (key, u)

    def callback(zk, *args):
        step[0] += 1
        u, _ = split(zk)
        last[0] = np.clip(u, 0.0, 1.0)
        record(u)

    maxiter = max(maxiter, 1)
    if stepwise:
        x, status = yield from _slsqp_steps(_reverse_slsqp(), fun, cons, z0, bounds, maxiter, 1e-10, callback,
                                            lambda z: solved(z[:p]))
    else:
        from scipy.optimize import minimize
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # SLSQP notes on bounds; the tracker judges every iterate
            res = minimize(fun, z0, jac=True, method="SLSQP", bounds=bounds, constraints=cons, callback=callback,
                           options={"maxiter": maxiter, "ftol": 1e-10})
        x, status = res.x, res.status
    u, _ = split(x)
    u = np.clip(u, 0.0, 1.0)
    if step[0] == 0 or not np.array_equal(u, last[0]):  # the result is not the last iterate recorded
        yield from solved(u)
        record(u)
    return u, own[0], status != 9  # 9: the iteration limit (not converged)


def _slsqp_steps(slsqp, fun, cons, z0, bounds, maxiter, ftol, callback, solve):
    """scipy.optimize.minimize(fun, z0, jac=True, method="SLSQP", ...)'s loop around ``slsqp``
    (:func:`_reverse_slsqp`), written out so that before each evaluation at a new point the generator
    ``solve(z)`` can hand that design out; ``cons``: SLSQP's dicts, equalities first.  Returns
    ``(x, status)`` (status 9: the iteration limit)."""
    lo = np.array([-np.inf if a is None else a for a, _ in bounds], float)
    hi = np.array([np.inf if b is None else b for _, b in bounds], float)
    x = np.clip(np.asarray(z0, float).copy(), lo, hi)
    n = len(x)
    xl = np.where(np.isfinite(lo), lo, np.nan)
    xu = np.where(np.isfinite(hi), hi, np.nan)
    yield from solve(x)
    sizes = [(c["type"], len(np.atleast_1d(c["fun"](x)))) for c in cons]
    meq = sum(k for t, k in sizes if t == "eq")
    m = sum(k for _, k in sizes)
    memo = {}

    def f_and_g(z):
        if memo.get("x") is None or not np.array_equal(memo["x"], z):
            f, g = fun(z)
            memo.update(x=z.copy(), f=float(f), g=np.asarray(g, float).copy())
        return memo["f"], memo["g"]

    def constraints(z, out):
        row = 0
        for c in cons:
            v = np.atleast_1d(c["fun"](z)).ravel()
            out[row:row + len(v)] = v
            row += len(v)

    def normals(z, out):
        row = 0
        for c in cons:
            v = np.atleast_2d(c["jac"](z))
            out[row:row + v.shape[0], :] = v
            row += v.shape[0]

    state = {"acc": ftol, "alpha": 0.0, "f0": 0.0, "gs": 0.0, "h1": 0.0, "h2": 0.0, "h3": 0.0, "h4": 0.0,
             "t": 0.0, "t0": 0.0, "tol": 10.0 * ftol, "exact": 0, "inconsistent": 0, "reset": 0, "iter": 0,
             "itermax": int(maxiter), "line": 0, "m": m, "meq": meq, "mode": 0, "n": n}
    indices = np.zeros([max(m + 2 * n + 2, 1)], dtype=np.int32)
    size = n * (n + 1) // 2 + 3 * m * n - (m + 5 * n + 7) * meq + 9 * m + 8 * n * n + 35 * n + meq * meq + 28
    if m - meq == 0:
        size += 2 * n * (n + 1)
    buffer = np.zeros(max(size, 1), dtype=np.float64)
    fx, g = f_and_g(x)
    g = g.copy()
    mult = np.zeros([max(1, m + 2 * n + 2)], dtype=np.float64)
    C = np.zeros([max(1, m), n], dtype=np.float64, order="F")
    d = np.zeros([max(1, m)], dtype=np.float64)
    normals(x, C)
    constraints(x, d)
    previous = 0
    while True:
        slsqp(state, fx, g, C, d, x, mult, xl, xu, buffer, indices)
        if state["mode"] == 1:
            yield from solve(x)
            fx = f_and_g(x)[0]
            constraints(x, d)
        if state["mode"] == -1 and state["iter"] < maxiter:  # at the limit SLSQP stops (9) without them
            g = f_and_g(x)[1].copy()
            normals(x, C)
        if state["iter"] > previous:
            callback(np.copy(x))
        if abs(state["mode"]) != 1:
            break
        previous = state["iter"]
    return x, state["mode"]


def _run_polishes(problem: DesignProblem, polishes):
    """Run the :func:`_polish_steps` generators in step: each round solves the designs every unfinished
    one waits for in one kernel call (in the order of the list), then lets each go on, in turn, to its
    next; their results in the order given."""
    results = [None] * len(polishes)
    waiting = {}
    for i, gen in enumerate(polishes):
        try:
            waiting[i] = next(gen)
        except StopIteration as stop:
            results[i] = stop.value
    while waiting:
        order = sorted(waiting)
        batch = problem.evaluate_rows(np.array([waiting[i] for i in order]))
        for j, i in enumerate(order):
            try:
                waiting[i] = polishes[i].send(batch.row(j))
            except StopIteration as stop:
                results[i] = stop.value
                del waiting[i]
    return results


def _polishes(problem: DesignProblem, starts, tracker: _Tracker, analytic, maxiter: int):
    """A polish (:func:`_polish_steps`) from each start, in step where scipy allows (:func:`_reverse_slsqp`)."""
    stepwise = _reverse_slsqp() is not None
    gens = [_polish_steps(problem, np.asarray(u, float), tracker, analytic, maxiter, stepwise) for u in starts]
    return _run_polishes(problem, gens)


def _restore(problem: DesignProblem, u0, tracker: _Tracker, maxiter: int):
    """The restoration phase: SLSQP on (u, s), minimize s >= 0 with every constraint row within its
    bounds widened by s (each row scaled by its scale), exact gradients; ``s = 0`` is a feasible design.
    The tracker records every iterate (as the polish's); returns where SLSQP ended (u0 if rejected)."""
    from scipy.optimize import minimize
    p = problem.p
    lo, hi, sc = problem.row_lo, problem.row_hi, problem.row_scale
    has_lo, has_hi = np.isfinite(lo), np.isfinite(hi)
    n = int(has_lo.sum() + has_hi.sum())
    at = _Designs(problem, stepwise=False).at

    def g(z):
        b = at(z[:p])[0]["b"]
        if not b.ok[0]:
            return -np.ones(n)
        vals = problem.row_values(b)[0]
        return np.concatenate([((vals - lo) / sc)[has_lo], ((hi - vals) / sc)[has_hi]]) + z[p]

    def g_jac(z):
        c, u = at(z[:p])
        out = np.zeros((n, p + 1))
        out[:, p] = 1.0
        if c["b"].ok[0]:
            if "rows" not in c:
                c["rows"] = problem.row_jacobian(c["b"], problem.base_jacobian(u, c["b"]))
            rj = c["rows"] / sc[:, None]
            out[:, :p] = np.vstack([rj[has_lo], -rj[has_hi]])
        return out

    b0 = at(u0)[0]["b"]
    if not b0.ok[0] or n == 0:
        return np.asarray(u0, float)
    s0 = float(np.max(problem.scaled_violation(problem.row_values(b0))))
    grad = np.zeros(p + 1)
    grad[p] = 1.0

    def callback(zk, *args):
        tracker.offer_local(at(zk[:p])[0]["b"], label="restoration")

    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(lambda z: (float(z[p]), grad), np.concatenate([u0, [s0]]), jac=True, method="SLSQP",
                       bounds=[(0.0, 1.0)] * p + [(0.0, None)], constraints=[{"type": "ineq", "fun": g, "jac": g_jac}],
                       callback=callback, options={"maxiter": max(maxiter, 1), "ftol": 1e-12})
    u = np.clip(res.x[:p], 0.0, 1.0)
    tracker.offer_local(at(u)[0]["b"], label="restoration")
    return u


def _multistart(problem: DesignProblem, starts, tracker: _Tracker, settings):
    """The local phase from several starts, in stages: a short polish (``settings.screen_iterations``)
    from each start, then the best ``settings.finalists`` distinct ends polished on
    (``settings.finalist_iterations``), then the best of those to ``polish_iterations`` in all; an end
    whose SLSQP converged is not polished again."""
    total = settings.polish_iterations
    stages = [(len(starts), settings.screen_iterations), (settings.finalists, settings.finalist_iterations),
              (1, total)]
    plan, used = [], 0
    for count, iterations in stages:
        iterations = min(iterations, total - used)
        if iterations > 0:
            plan.append((count, iterations))
            used += iterations
    tracker.local_total += sum(count * (iterations + 1) for count, iterations in plan)  # iterations and ends
    pool = [((), i, np.asarray(u, float), False) for i, u in enumerate(starts)]
    for stage, (count, iterations) in enumerate(plan):
        chosen = []
        if stage == 0:
            candidates = pool
        else:  # in turn the best end of the next pairing (pairings best first) and the next best ends
            ranked = sorted(pool, key=lambda e: (e[0], e[1]))
            ends = problem.evaluate(np.array([e[2] for e in ranked]))
            problem.evaluations -= len(ranked)  # re-evaluations of designs already seen
            seen, firsts = set(), []
            for j, e in enumerate(ranked):
                pairing = ends.pairing[j].tobytes() if ends.ok[j] else None
                if pairing is not None and pairing not in seen:
                    seen.add(pairing)
                    firsts.append(j)
            candidates = [ranked[j] for j in dict.fromkeys(_alternate(firsts, range(len(ranked))))]
        for entry in candidates:
            if len(chosen) >= count:
                break
            if stage and any(np.max(np.abs(entry[2] - c[2])) < FINALIST_DISTANCE for c in chosen):
                continue  # the same basin as a better one
            chosen.append(entry)
        todo = [e for e in chosen if not e[3]]  # polished on together (one kernel call a round)
        ran = iter(_polishes(problem, [e[2] for e in todo], tracker, True, iterations))
        pool = []
        for key, i, u, done in chosen:
            if not done:
                end, (key, best_u), done = next(ran)
                u, done = (best_u, True) if end is None else (end, done)
            pool.append((key, i, u, done))


def optimize(system: EngineSystem, spec: DesignSpec, *, method: str = "auto", seed: int = 0,
             effort: str | None = None, progress=None) -> OptimizationResult:
    """Find the best design of ``spec`` starting from ``system``.

    Parameters
    ----------
    system : EngineSystem
        The starting design (its free values are projected into their bounds).
    spec : DesignSpec
        From :func:`read_design`.
    method : ``"auto"`` (global phase, then gradient polish), ``"global"``
        (differential evolution only) or ``"local"`` (polish from the start only)
    seed : int
        Of the global phase; a run is reproducible for a given seed (the same design whatever the
        number of BLAS threads: the run holds OpenBLAS to one).
    effort : str, optional
        ``"quick"``, ``"normal"`` or ``"thorough"`` (:data:`~engsim.studies.optimize.spec.EFFORTS`):
        replaces the spec's ``[optimizer]`` effort, its explicitly given settings kept; default the
        spec's (``"normal"`` unless it says otherwise).
    progress : callable, optional
        ``progress(step, total, text)`` once per generation / iteration.

    Returns
    -------
    OptimizationResult
        The best design found, its history and its report's numbers.

    Raises
    ------
    OptionError
        An unknown method or effort, or a bad seed.
    ModelError
        ``system`` does not have the layout the spec was read for.

    Warns
    -----
    InputWarning
        Two angle variables of a mount turn it about one axis at the start point (a gimbal lock:
        :func:`engsim.analysis.sensitivity.parallel_angles`): their sensitivities are identical and
        optimizing both is degenerate.
    """
    if method not in METHODS:
        raise OptionError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        raise OptionError(f"seed must be an integer >= 0, got {seed!r}")
    if effort is not None:
        if not isinstance(effort, str) or effort not in EFFORTS:
            raise OptionError(f"unknown effort {effort!r}; choose one of {', '.join(EFFORTS)}")
        extra = {"effort": None} if "effort" in {f.name for f in dataclasses.fields(spec)} else {}
        spec = dataclasses.replace(spec, settings=spec.settings.with_effort(effort), **extra)
    t0 = time.perf_counter()
    import scipy.optimize  # noqa: F401  (scipy's OpenBLAS is loaded before its threads are limited)
    with limited_blas_threads(1):
        return _optimize(system, spec, method, int(seed), progress, t0)


def _optimize(system, spec, method, seed, progress, t0) -> OptimizationResult:
    problem = DesignProblem(system, spec)
    v_in = problem.ps.as_vector()
    v0 = np.clip(v_in, problem.lo, problem.hi)
    u0 = problem.to_u(v0)
    projected = tuple((n, float(a), float(b)) for n, a, b in zip(problem.ps.names, v_in, v0) if a != b)
    # at the start point
    warn_parallel_angles(problem.ps.to_arrays(v0[None], dynamic="ignore"), problem.ps, stacklevel=4)
    tracker = _Tracker(problem, progress)
    b_start = problem.evaluate(u0[None])
    tracker.offer(b_start, "start", 0, 0)
    start = describe(problem, b_start)
    starts = [u0]
    if method in ("auto", "global"):
        starts = _global(problem, u0, int(seed), tracker)
    settings = problem.spec.settings
    if method in ("auto", "local") and settings.polish_iterations > 0:
        if tracker.best[0][0] == 1 and problem.rows:  # no feasible design yet: restore the best start first
            tracker.local_total += settings.polish_iterations + 1
            starts = [_restore(problem, starts[0], tracker, settings.polish_iterations)] + list(starts)
        _multistart(problem, starts, tracker, settings)
    best_b = tracker.best[2]
    best = describe(problem, best_b)
    optimized = problem.ps.with_vector(best.vector)
    optimized = dataclasses.replace(optimized, title=_optimized_title(system.title))
    changed = len(set(tracker.pairings)) > 1
    return OptimizationResult(feasible=best.feasible, objective=best.objective, start=start,
                              variables=best.variables, constraints=best.constraints,
                              frequencies_hz=best.frequencies_hz, kinetic_energy_percent=best.kinetic_energy_percent,
                              evaluations=problem.evaluations, seconds=time.perf_counter() - t0,
                              history=tuple(tracker.history), pairing_changed=changed, system=optimized,
                              spec=problem.spec,
                              method=method, seed=int(seed), optimum=best, projected=projected,
                              gradients=gradient_note(problem.spec))


def _optimized_title(title: str) -> str:
    suffix = " (optimized by engsim optimize)"
    return title if title.endswith(suffix) else f"{title}{suffix}"
