"""The design problem on the variables scaled to [0, 1]: batched evaluation, constraint rows, Jacobians.

:class:`DesignProblem` holds a resolved design on one system: it evaluates N
scaled designs with one call of the batched kernel (:class:`Batch`: the
frequencies, kinetic-energy shares, static deflection, the dominant-DOF
pairing and the objective), turns the constraints into scalar rows
(:class:`Row`) with their scaled violation, and gives the derivatives of
both: analytic from :func:`engsim.analysis.sensitivity.sensitivities_from_solution`
where the quantity has one, central differences over one batch otherwise.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from engsim.analysis import kernel
from engsim.analysis.kernel import SystemArrays, check_physical
from engsim.errors import OptionError
from engsim.model.system import EngineSystem
from engsim.studies.optimize.binding import ResolvedDesign, as_resolved

__all__ = ["DesignProblem", "Batch", "Row", "static_ratios", "entry_scale", "rate_corners", "diagonal_ke",
           "gradient_note", "FEASIBILITY_RTOL", "FD_STEP", "REFERENCE_RATIO", "REJECTED_VIOLATION"]

#: A constraint entry counts as met when it is violated by at most this
#: fraction of its scale (the bound itself, floored below): SLSQP ends on the
#: boundary of active constraints with a residue of ~1e-10 of the scale, and
#: 1e-6 is far below any digit a report prints.
FEASIBILITY_RTOL = 1e-6
#: Central-difference step, as a fraction of each variable's range: the
#: quantities are smooth on that scale (truncation ~1e-12) and the eigen-solver's
#: round-off (~1e-14) divided by the step stays ~1e-8.
FD_STEP = 1e-6
#: The kernel's static deflection is computed at this ratio and scaled
#: linearly (it is ``ratio K^-1 F`` with ``F`` proportional to gravity).
REFERENCE_RATIO = 1.4
#: Floors of the scale of a constraint entry, per quantity (the unit in which
#: a miss is measured when the bound is zero or tiny).
SCALE_FLOOR = {"frequency_hz": 0.1, "dominant_kinetic_energy_percent": 1.0, "static_deflection": 1e-4,
                "frequency_gap_hz": 0.01, "idle_isolation_margin": 0.01,
               "transmitted_force_n": 1e-3, "loss_peak_hz": 0.01, "max_order_mount_force_n": 1e-3}
#: Scaled violation given to every constraint entry of a design the kernel
#: rejects (singular stiffness, indefinite inertia): infeasible beyond any real design.
REJECTED_VIOLATION = 1e3


@dataclass
class Batch:
    """The quantities of N designs (rows of U)."""

    U: np.ndarray
    ok: np.ndarray
    freq: np.ndarray       # (N, nd) Hz, ascending
    ke: np.ndarray         # (N, nd, nd) percent, spec's convention
    static: np.ndarray     # (N, nd) at REFERENCE_RATIO and the system's gravity
    pairing: np.ndarray    # (N, nd) int: DOF of each mode
    extra: np.ndarray      # (N, k): sin^2 of the TRA misalignment, or idle force amplitudes
    objective: np.ndarray  # (N,) natural units (nan where not ok)
    arrays: SystemArrays | None = None        # one design (N = 1): its kernel arrays and solution (M, K kept),
    solution: kernel.BatchSolution | None = None  # which the analytic gradient reuses instead of solving again
    forced: np.ndarray | None = None  # (N, f): the forced-response quantities (ResolvedDesign.forced), N or Hz
    kept: tuple | None = None  # (rows solved, their arrays, solution, derivatives): DesignProblem.evaluate_rows
    derivatives: tuple | None = None  # one design's sensitivity.CaseDerivatives, per unit of each parameter

    def row(self, i) -> "Batch":
        """Design i as a one-row batch, with its kernel arrays and solution where they were kept
        (N = 1, or :meth:`DesignProblem.evaluate_rows`)."""
        if len(self.ok) == 1:
            return self
        out = self.take(i)
        kept = self.kept
        if kept is not None and out.ok[0]:
            at = np.flatnonzero(kept[0] == i)
            if at.size:
                j = int(at[0])
                out.arrays, out.solution = kept[1].take(np.array([j])), _solution_row(kept[2], j)
                out.derivatives = kept[3][j]
        return out

    def take(self, i) -> "Batch":
        return Batch(U=self.U[i:i + 1], ok=self.ok[i:i + 1], freq=self.freq[i:i + 1], ke=self.ke[i:i + 1],
                      static=self.static[i:i + 1], pairing=self.pairing[i:i + 1], extra=self.extra[i:i + 1],
                      objective=self.objective[i:i + 1],
                      forced=None if self.forced is None else self.forced[i:i + 1])


@dataclass(frozen=True)
class Row:
    """One scalar constraint row: ``lo <= value <= hi`` (raw SI units), ``scale`` for scaling."""

    con: int
    entry: int
    kind: str      # freq_mode, freq_dof, ke_mode, ke_dof, static, static_abs, gap, margin, forced
    index: int
    lo: float
    hi: float
    scale: float
    factor: float = 1.0  # static: (ratio / REFERENCE_RATIO) * (gravity / system gravity); margin: firing Hz


def static_ratios(system: EngineSystem, spec) -> tuple:
    """((m,) the per-mount ratios of the kernel's static deflection, {constraint index: scale}).

    Each static constraint's ratio of each mount is the one engsim solve takes (issue 17): the mount's own,
    else the constraint's ``ratio`` (as solve's ``ratio``), else the input file's, else 1.4.  The deflection is
    ``K_s^-1 F`` with ``K_s`` linear in 1 / ratios, so ``x(s r) = s x(r)``: the kernel solves once, at
    REFERENCE_RATIO times the first constraint's ratios' shape (exactly REFERENCE_RATIO for every mount when
    they are uniform, the arithmetic of before), and each constraint scales by its ``s``.  Constraints whose
    ratios are not one vector times a number (a mount's own ratio with different constraint ratios) and, at an
    operating point (a preload stiffness, not divided by the ratio: x is not proportional), constraints of
    different ratios are refused.
    """
    spec = as_resolved(system, spec)
    arrays = SystemArrays.from_system(system)
    statics = [(ci, c) for ci, c in enumerate(spec.constraints) if c.quantity == "static_deflection"]
    vectors = {ci: arrays.static_ratios(override=c.ratio) for ci, c in statics}
    ref = vectors[statics[0][0]] if statics else arrays.static_ratios()
    lines = ", ".join(str(c.line) for _, c in statics if c.line is not None)
    where = f"static_deflection constraints{' (lines ' + lines + ')' if lines else ''}"
    if system.preload_stiffness is not None:
        given = {c.ratio if c.ratio is not None else system.static_ratio or REFERENCE_RATIO for _, c in statics}
        if len(given) > 1 or any(not np.array_equal(v, ref) for v in vectors.values()):
            raise OptionError(f"{where}: at an operating point (a system with a preload_stiffness) they must share one "
                              "ratio: the preload's stiffness is not divided by it, so the deflection is not "
                              "proportional to it")
        return ref, {ci: 1.0 for ci in vectors}
    shape = ref / ref[0]
    kernel_ratios = REFERENCE_RATIO * shape
    scale = {}
    for ci, v in vectors.items():
        s = float(v[0] / kernel_ratios[0])  # c.ratio / REFERENCE_RATIO without per-mount ratios, as before
        if not np.allclose(v, s * kernel_ratios, rtol=1e-12, atol=0.0):
            raise OptionError(f"{where}: with the mounts' own static ratios, the constraints' ratios give per-mount "
                              f"ratios ({', '.join(f'{r:g}' for r in ref)} and {', '.join(f'{r:g}' for r in v)}) that "
                              "differ by more than one factor; give every static_deflection constraint the same ratio "
                              "(or none: the input file's)")
        scale[ci] = s
    return kernel_ratios, scale


def entry_scale(quantity, lo, hi) -> float:
    finite = [abs(v) for v in (lo, hi) if math.isfinite(v) and v != 0]
    return max(min(finite) if finite else 0.0, SCALE_FLOOR[quantity])


class DesignProblem:
    """The design problem on the variables scaled to [0, 1]: batched evaluation, rows, jacobians."""

    def __init__(self, system: EngineSystem, spec):
        from engsim.analysis.frf import ISOLATION_RATIO, firing_frequency_hz
        spec = as_resolved(system, spec)
        self.system, self.spec = system, spec
        self.ps = spec.parameter_set(system)
        self.lo, self.hi = self.ps.bounds()
        self.span = self.hi - self.lo
        self.p = len(self.lo)
        self.nd = system.n_dof
        # a system with held DOF: the static deflection per free DOF (its constraint lists one entry per DOF)
        self._free = np.asarray(system.free_index) if system.is_reduced else None
        self.evaluations = 0
        self.isolation = ISOLATION_RATIO
        self.static_ratio, self.static_scale = static_ratios(system, spec)
        rows = []
        for ci, c in enumerate(spec.constraints):
            for k, (lo, hi) in enumerate(zip(c.lower, c.upper)):
                if lo == -math.inf and hi == math.inf:
                    continue
                sc = entry_scale(c.quantity, lo, hi)
                q = c.quantity
                if q in ("frequency_hz", "dominant_kinetic_energy_percent"):
                    kind = ("freq_" if q == "frequency_hz" else "ke_") + ("dof" if c.by == "dominant_dof" else "mode")
                    rows.append(Row(ci, k, kind, k, lo, hi, sc))
                elif q == "static_deflection":
                    f = self.static_scale[ci] * c.gravity / system.gravity
                    if lo > 0:
                        rows.append(Row(ci, k, "static_abs", k, lo, hi, sc, f))
                    elif hi < math.inf:  # |x| <= hi as the two smooth rows -hi <= x <= hi
                        rows.append(Row(ci, k, "static", k, -hi, hi, sc, f))
                elif q == "frequency_gap_hz":
                    rows.append(Row(ci, k, "gap", k, lo, hi, sc))
                elif c.forced is not None:  # its column of Batch.forced
                    col = sum(1 for c2 in spec.constraints[:ci] if c2.forced is not None)
                    rows.append(Row(ci, k, "forced", col, lo, hi, sc))
                else:
                    rows.append(Row(ci, k, "margin", 0, lo, hi, sc, firing_frequency_hz(c.idle_rpm, c.cylinders)))
        self.rows = tuple(rows)
        self.row_lo = np.array([r.lo for r in rows])
        self.row_hi = np.array([r.hi for r in rows])
        self.row_scale = np.array([r.scale for r in rows])
        ob = spec.objective
        self._crank = np.array(ob.crank_axis)
        self._corners = rate_corners(len(system.mounts), ob.rate_tolerance_percent, ob.corners) \
            if ob.name == "robust_min_dominant_kinetic_energy_percent" else np.ones((0, len(system.mounts), 3))

    # -- conversions
    def to_v(self, U):
        """Variables (file units) of scaled designs; u = 0 and 1 give the bounds exactly."""
        U = np.asarray(U, float)
        return np.where(U <= 0.0, self.lo, np.where(U >= 1.0, self.hi, self.lo + U * self.span))

    def to_u(self, V):
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(self.span > 0, (np.asarray(V, float) - self.lo) / np.where(self.span > 0, self.span, 1), 0.0)
        return np.clip(u, 0.0, 1.0)

    def system_at(self, u) -> EngineSystem:
        return self.ps.with_vector(self.to_v(u))

    # -- evaluation
    def evaluate(self, U, *, keep_rows: bool = False) -> Batch:
        """Every quantity of N scaled designs (rows of U), one batched solve (``keep_rows``: as
        :meth:`evaluate_rows`)."""
        U = np.atleast_2d(np.asarray(U, float))
        self.evaluations += U.shape[0]
        return self.evaluate_arrays(self.ps.to_arrays(self.to_v(U), dynamic="ignore"), U, keep_rows=keep_rows)

    def evaluate_rows(self, U) -> Batch:
        """:meth:`evaluate`, keeping every design's kernel arrays, solution and analytic derivatives, so
        that :meth:`Batch.row` gives each as if it had been solved alone (the polishes in step)."""
        return self.evaluate(U, keep_rows=True)

    def evaluate_arrays(self, arr: SystemArrays, U=None, *, extras: bool = True, base_system=None,
                        keep_rows: bool = False) -> Batch:
        """Every quantity of the N systems of ``arr`` (``U``: their scaled variables, for the record);
        ``extras=False`` skips what only the objective needs (its value is then NaN).  The forced-response
        quantities take what the arrays do not hold (the mounts' dynamic models) from ``base_system``
        (default: the problem's system), with the dynamic-model variables of ``U`` where it is given."""
        n, nd = len(arr), self.nd
        given = U is not None
        U = np.full((n, self.p), np.nan) if U is None else U
        ok, _ = check_physical(arr)
        freq = np.full((n, nd), np.nan)
        ke = np.full((n, nd, nd), np.nan)
        static = np.full((n, nd), np.nan)
        pairing = np.tile(np.arange(nd), (n, 1))
        objective_name = self.spec.objective.name if extras else ""
        k_extra = {"torque_roll_axis_misalignment_deg": 1,
                   "idle_mount_force": self.spec.objective.harmonics * len(self.system.mounts),
                   "robust_min_dominant_kinetic_energy_percent": len(self._corners) * nd}.get(objective_name, 0)
        extra = np.full((n, k_extra), np.nan)
        idx = np.flatnonzero(ok)
        if idx.size:
            sub = arr.take(idx)
            need_k = objective_name == "torque_roll_axis_misalignment_deg"
            bs = kernel.solve_batch(sub, ratio=self.static_ratio, keep_matrices=need_k or n == 1 or keep_rows)
            good = bs.ok
            freq[idx] = bs.frequencies_hz
            static[idx] = bs.static if self._free is None else bs.static[:, self._free]  # per free DOF
            ke[idx] = self._ke_of(sub, bs)
            ok[idx] = good
            if need_k:
                from engsim.analysis.properties import elastic_axes, torque_roll_axis
                for j, i in enumerate(idx):
                    if not good[j]:
                        continue
                    k_j = bs.stiffness[j] if sub.preload is None else 0.5 * (bs.stiffness[j] + bs.stiffness[j].T)
                    try:
                        axes = elastic_axes(k_j[:6, :6]).axes
                    except np.linalg.LinAlgError:
                        ok[i] = False
                        continue
                    d = torque_roll_axis(sub.inertia[j, 0], self._crank)
                    c = float(np.max(np.abs(axes @ d)))
                    extra[i, 0] = max(0.0, 1.0 - c * c)
            elif objective_name == "idle_mount_force":
                from engsim.analysis.frf import idle_shake
                ob = self.spec.objective
                for j, i in enumerate(idx):
                    if not good[j]:
                        continue
                    sys_i = sub.system(j, self.system, title=self.system.title)
                    if given:  # the dynamic-model variables (not in the arrays)
                        sys_i = self.ps.with_dynamic(sys_i, self.to_v(U[i]))
                    r = idle_shake(sys_i, rpm=ob.idle_rpm, cylinders=ob.cylinders, amplitude=list(ob.torque_amplitude),
                                   harmonics=ob.harmonics, damping=ob.damping)
                    extra[i] = np.sqrt(np.sum(np.abs(r.mount_forces) ** 2, axis=-1)).ravel()
            elif objective_name == "robust_min_dominant_kinetic_energy_percent":
                live = idx[good]
                if live.size:
                    extra[live] = self._corner_dominant(sub.take(np.flatnonzero(good)))
        from scipy.optimize import linear_sum_assignment
        for i in np.flatnonzero(ok):
            if not np.all(np.isfinite(ke[i])):
                ok[i] = False
                continue
            pairing[i] = linear_sum_assignment(ke[i], maximize=True)[1]
        forced = self._forced_values(arr, ok, U if given else None, base_system)
        ok &= np.all(np.isfinite(extra), axis=1) & np.all(np.isfinite(forced), axis=1)
        batch = Batch(U=U, ok=ok, freq=freq, ke=ke, static=static, pairing=pairing, extra=extra,
                       objective=np.full(n, np.nan), forced=forced)
        if n == 1 and ok[0]:
            batch.arrays, batch.solution = sub, bs
        elif keep_rows and idx.size:
            batch.kept = (idx, sub, bs, self._batch_derivatives(sub, bs))
        batch.objective = self.objective(batch) if extras else np.full(n, np.nan)
        return batch

    def _batch_derivatives(self, sub: SystemArrays, bs) -> list:
        """The analytic derivatives of :meth:`base_jacobian` for every case of a batch at once
        (:func:`engsim.analysis.sensitivity.derivatives_of_solutions`), None for a case it leaves to the
        one-case path."""
        from engsim.analysis.sensitivity import derivatives_of_solutions
        ratios = np.atleast_1d(np.asarray(self.static_ratio, float))
        if not np.all(ratios == ratios[0]):
            return [None] * len(bs.ok)
        return derivatives_of_solutions(sub, self.ps, bs, ratio=float(ratios[0]))

    def _forced_values(self, arr: SystemArrays, ok, U, base_system) -> np.ndarray:
        """(N, f) the forced-response quantities of the designs (nan where not ok or not computable)."""
        from engsim.errors import ModelError
        from engsim.studies.optimize.forced import evaluate as forced_value
        qs = self.spec.forced
        out = np.full((len(arr), len(qs)), np.nan)
        if not qs:
            return out
        base = self.system if base_system is None else base_system
        V = None if U is None else self.to_v(U)
        for i in np.flatnonzero(ok):
            try:
                sys_i = arr.system(int(i), base, title=base.title)
                if V is not None:
                    sys_i = self.ps.with_dynamic(sys_i, V[i])
                out[i] = [forced_value(sys_i, q, crank_train=self.spec.crank_train) for q in qs]
            except ModelError:  # an unphysical design: rejected like the kernel's
                continue
        return out

    def _ke_of(self, arrays, bs):
        return diagonal_ke(arrays, bs.vectors) if self.spec.ke_mass == "diagonal" else bs.kinetic_energy_percent

    def _corner_dominant(self, sub: SystemArrays) -> np.ndarray:
        """(N, K * nd): the dominant KE of every mode at every rate corner of each system (best pairing each)."""
        from scipy.optimize import linear_sum_assignment
        k, nd = len(self._corners), self.nd
        corners = sub.take(np.repeat(np.arange(len(sub)), k))
        corners.rates = corners.rates * np.tile(self._corners, (len(sub), 1, 1))
        bs = kernel.solve_batch(corners, ratio=self.static_ratio)
        ke = self._ke_of(corners, bs)
        out = np.full((len(corners), nd), np.nan)
        for i in np.flatnonzero(bs.ok):
            if np.all(np.isfinite(ke[i])):
                out[i] = ke[i, np.arange(nd), linear_sum_assignment(ke[i], maximize=True)[1]]
        return out.reshape(len(sub), k * nd)

    @staticmethod
    def dominant_ke(b: Batch) -> np.ndarray:
        """(N, nd) the share of each mode in its paired DOF."""
        return np.take_along_axis(b.ke, b.pairing[:, :, None], axis=2)[:, :, 0]

    def objective(self, b: Batch) -> np.ndarray:
        name = self.spec.objective.name
        if name == "min_dominant_kinetic_energy_percent":
            out = self.dominant_ke(b).min(axis=1)
        elif name == "sum_squared_kinetic_energy_deficit":
            out = np.sum((100.0 - self.dominant_ke(b)) ** 2, axis=1)
        elif name == "torque_roll_axis_misalignment_deg":
            out = np.degrees(np.arcsin(np.sqrt(np.clip(b.extra[:, 0], 0.0, 1.0))))
        elif name == "robust_min_dominant_kinetic_energy_percent":
            out = b.extra.min(axis=1)
        elif self.spec.objective.forced is not None:
            out = b.forced[:, -1]
        else:
            out = b.extra.max(axis=1)
        return np.where(b.ok, out, np.nan)

    def row_values(self, b: Batch) -> np.ndarray:
        """(N, r) the raw value of every constraint row (nan where not ok)."""
        n = len(b.ok)
        out = np.full((n, len(self.rows)), np.nan)
        if not self.rows:
            return out
        inv = np.argsort(b.pairing, axis=1)  # mode of each DOF
        dom = self.dominant_ke(b)
        rix = np.arange(n)
        for r, row in enumerate(self.rows):
            k = row.index
            if row.kind == "freq_mode":
                out[:, r] = b.freq[:, k]
            elif row.kind == "freq_dof":
                out[:, r] = b.freq[rix, inv[:, k]]
            elif row.kind == "ke_mode":
                out[:, r] = dom[:, k]
            elif row.kind == "ke_dof":
                out[:, r] = b.ke[rix, inv[:, k], k]
            elif row.kind == "static":
                out[:, r] = b.static[:, k] * row.factor
            elif row.kind == "static_abs":
                out[:, r] = np.abs(b.static[:, k]) * row.factor
            elif row.kind == "gap":
                out[:, r] = b.freq[:, k + 1] - b.freq[:, k]
            elif row.kind == "forced":
                out[:, r] = b.forced[:, k]
            else:
                out[:, r] = row.factor / (self.isolation * b.freq[:, -1])
        out[~b.ok] = np.nan
        return out

    def scaled_violation(self, values) -> np.ndarray:
        """(N, r) violation of every row divided by its scale (rejected designs: large)."""
        v = np.maximum(np.maximum(self.row_lo - values, values - self.row_hi), 0.0) / self.row_scale
        return np.where(np.isnan(values), REJECTED_VIOLATION, v)

    def feasible(self, values) -> np.ndarray:
        return np.all(self.scaled_violation(values) <= FEASIBILITY_RTOL, axis=-1)

    # -- derivatives
    def _central(self, u, fn):
        """d fn / du by central differences (one batch of 2p designs); one-sided at the bounds."""
        p = self.p
        h = FD_STEP
        plus = np.repeat(u[None], p, axis=0)
        minus = plus.copy()
        up = np.minimum(u + h, 1.0)
        dn = np.maximum(u - h, 0.0)
        plus[np.arange(p), np.arange(p)] = up
        minus[np.arange(p), np.arange(p)] = dn
        width = up - dn
        b = self.evaluate(np.vstack([plus, minus]))
        vals = fn(b)
        d = (vals[:p] - vals[p:]) / np.where(width > 0, width, 1.0).reshape((p,) + (1,) * (vals.ndim - 1))
        d[width == 0] = 0.0
        return np.moveaxis(d, 0, -1), b

    def base_jacobian(self, u, b0: Batch, *, analytic: bool = True) -> dict:
        """Derivatives per unit of u of freq (nd, p), ke (nd, nd, p), static (nd, p), extra (k, p).

        ``analytic``: the frequencies, full-mass KE shares and static deflection from
        :func:`engsim.analysis.sensitivity.sensitivities`; the rest (and everything with
        ``analytic=False``) by central differences over one batch of 2p designs.
        """
        out = {}
        if analytic:
            from engsim.analysis.sensitivity import sensitivities, sensitivities_from_solution
            full = self.spec.ke_mass == "full"
            if b0.derivatives is not None:  # solved in a batch that differentiated it too
                s = b0.derivatives
            elif b0.solution is not None:  # the design just solved (its arrays are u's, links applied)
                s = sensitivities_from_solution(b0.arrays, self.ps, b0.solution, ratio=self.static_ratio,
                                                eigenvectors=full)
            else:
                arr = self.ps.to_arrays(self.to_v(np.asarray(u, float))[None], dynamic="ignore")
                s = sensitivities(arr, self.ps, ratio=self.static_ratio, eigenvectors=full)
            span = self.span[None, :]
            out["freq"] = np.asarray(s.dfrequency) * span
            dstatic = np.asarray(s.dstatic)
            out["static"] = (dstatic if self._free is None else dstatic[self._free]) * span  # per free DOF
            if self.spec.ke_mass == "full":
                out["ke"] = np.asarray(s.dkinetic_energy) * span[None]
        need = [k for k in ("freq", "static", "ke") if k not in out]
        n_forced = 0 if b0.forced is None else b0.forced.shape[1]
        if need or b0.extra.shape[1] or n_forced:
            def fn(b):
                parts = {"freq": b.freq, "static": b.static, "ke": b.ke.reshape(len(b.ok), -1), "extra": b.extra,
                         "forced": b.forced}
                return np.concatenate([parts[k] for k in need + ["extra", "forced"]], axis=1)
            d, _ = self._central(np.asarray(u, float), fn)
            col = 0
            nd = self.nd
            for k in need:
                width = nd * nd if k == "ke" else nd
                block = d[col:col + width]
                out[k] = block.reshape(nd, nd, -1) if k == "ke" else block
                col += width
            out["extra"] = d[col:col + b0.extra.shape[1]]
            out["forced"] = d[col + b0.extra.shape[1]:]
        else:
            out["extra"] = np.zeros((0, self.p))
            out["forced"] = np.zeros((0, self.p))
        return out

    def row_jacobian(self, b0: Batch, jac: dict) -> np.ndarray:
        """(r, p) d row / du at one design, its pairing held."""
        pair = b0.pairing[0]
        inv = np.argsort(pair)
        out = np.zeros((len(self.rows), self.p))
        for r, row in enumerate(self.rows):
            k = row.index
            if row.kind == "freq_mode":
                out[r] = jac["freq"][k]
            elif row.kind == "freq_dof":
                out[r] = jac["freq"][inv[k]]
            elif row.kind == "ke_mode":
                out[r] = jac["ke"][k, pair[k]]
            elif row.kind == "ke_dof":
                out[r] = jac["ke"][inv[k], k]
            elif row.kind == "static":
                out[r] = jac["static"][k] * row.factor
            elif row.kind == "static_abs":
                out[r] = np.sign(b0.static[0, k]) * jac["static"][k] * row.factor
            elif row.kind == "gap":
                out[r] = jac["freq"][k + 1] - jac["freq"][k]
            elif row.kind == "forced":
                out[r] = jac["forced"][k]
            else:
                f = b0.freq[0, -1]
                out[r] = -row.factor / (self.isolation * f * f) * jac["freq"][-1]
        return out

    def objective_parts(self, b0: Batch, jac: dict | None):
        """The smooth pieces of the objective at one design: ``("epigraph", values (q,), d (q, p))``
        (objective = min or max of the values) or ``("smooth", value, d (p,))``."""
        name = self.spec.objective.name
        pair = b0.pairing[0]
        if name == "min_dominant_kinetic_energy_percent":
            vals = self.dominant_ke(b0)[0]
            d = None if jac is None else jac["ke"][np.arange(self.nd), pair]
            return "epigraph", vals, d
        if name == "sum_squared_kinetic_energy_deficit":
            dom = self.dominant_ke(b0)[0]
            d = None if jac is None else -2.0 * (100.0 - dom) @ jac["ke"][np.arange(self.nd), pair]
            return "smooth", float(np.sum((100.0 - dom) ** 2)), d
        if name == "torque_roll_axis_misalignment_deg":
            return "smooth", float(b0.extra[0, 0]), None if jac is None else jac["extra"][0]
        if self.spec.objective.forced is not None:
            return "smooth", float(b0.forced[0, -1]), None if jac is None else jac["forced"][-1]
        return "epigraph", b0.extra[0], None if jac is None else jac["extra"]  # idle force, robust KE


def _solution_row(bs: kernel.BatchSolution, j: int) -> kernel.BatchSolution:
    """Case j of a kernel solution as a solution of one case."""
    n = len(bs.ok)
    parts = {}
    for f in dataclasses.fields(bs):
        v = getattr(bs, f.name)
        if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == n:
            parts[f.name] = v[j:j + 1]
        elif isinstance(v, list) and len(v) == n:
            parts[f.name] = v[j:j + 1]
    return dataclasses.replace(bs, **parts)


def rate_corners(n_mounts: int, tolerance_percent: float, corners, *, seed: int = 0) -> np.ndarray:
    """(K, m, 3) factors on every mount rate: the nominal design (all 1) and the corners
    ``1 +- tolerance`` (all 2^(3m) for ``corners="all"``, else a seeded sample of ``corners``)."""
    n = 3 * n_mounts
    tol = tolerance_percent / 100.0
    if corners == "all":
        signs = 1 - 2 * ((np.arange(2 ** n)[:, None] >> np.arange(n)[None]) & 1)
    else:
        signs = np.random.default_rng(seed).choice([-1.0, 1.0], size=(int(corners), n))
    f = np.vstack([np.ones((1, n)), 1 + tol * signs])
    return f.reshape(-1, n_mounts, 3)


def diagonal_ke(arrays: SystemArrays, vectors) -> np.ndarray:
    """(N, modes, DOF) percent: KE shares with the diagonal of M only (never negative)."""
    n, nb = arrays.mass.shape
    md = np.empty((n, nb, 6))
    md[:, :, :3] = arrays.mass[:, :, None]
    md[:, :, 3:] = np.diagonal(arrays.inertia, axis1=-2, axis2=-1)
    md = md.reshape(n, -1)
    num = vectors ** 2 * md[:, :, None]  # (N, dof, mode)
    with np.errstate(invalid="ignore", divide="ignore"):
        return 100.0 * np.swapaxes(num / num.sum(axis=1, keepdims=True), 1, 2)


def gradient_note(spec: ResolvedDesign) -> str:
    """Which derivatives the polish takes from where (for the report)."""
    fd = []
    if spec.ke_mass == "diagonal":
        fd.append("the diagonal-mass KE shares")
    if spec.objective.name in ("torque_roll_axis_misalignment_deg", "idle_mount_force",
                               "robust_min_dominant_kinetic_energy_percent"):
        fd.append(spec.objective.name)
    forced = sorted({q.quantity for q in spec.forced})
    return ("analytic" + (f"; central differences for {' and '.join(fd)}" if fd else "")
            + (f"; by differences for {' and '.join(forced)}" if forced else ""))
