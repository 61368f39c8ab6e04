"""What :func:`~engsim.studies.optimize.evaluate` and :func:`~engsim.studies.optimize.optimize` give back.

:class:`ConstraintResult` (one constraint at one design: values, bounds and
misses), :class:`DesignEvaluation` (every quantity of the design at one
design), :class:`HistoryPoint` (one step of a run) and
:class:`OptimizationResult` (the optimum's quantities, the start's, the
history, the optimized system).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from engsim.model.system import EngineSystem
from engsim.parameters import UNIT_FACTORS, resolve
from engsim.studies.optimize.binding import ResolvedDesign, dof_labels
from engsim.studies.optimize.problem import FEASIBILITY_RTOL, Batch, DesignProblem, entry_scale

__all__ = ["ConstraintResult", "DesignEvaluation", "HistoryPoint", "OptimizationResult", "describe", "evaluate"]


@dataclass(frozen=True)
class ConstraintResult:
    """One constraint at one design: values per entry, bounds, which entries miss and by how much."""

    quantity: str
    by: str
    labels: tuple
    values: tuple
    min: tuple
    max: tuple
    satisfied: bool
    misses: tuple = ()  # (label, value, "min" or "max", bound, amount)

    def to_dict(self) -> dict:
        def bound(v):
            return None if not math.isfinite(v) else float(v)
        return {"quantity": self.quantity, "values": [float(v) for v in self.values],
                "min": [bound(v) for v in self.min], "max": [bound(v) for v in self.max],
                "satisfied": bool(self.satisfied)}


@dataclass(frozen=True)
class DesignEvaluation:
    """Every quantity of the design file at one design."""

    objective: float
    feasible: bool
    variables: dict
    constraints: tuple
    frequencies_hz: np.ndarray
    kinetic_energy_percent: np.ndarray
    pairing: tuple  # dominant DOF label of each mode
    vector: np.ndarray  # the free variables (file units)


@dataclass(frozen=True)
class HistoryPoint:
    phase: str          # "start", "global", "polish"
    step: int
    evaluations: int
    objective: float
    feasible: bool
    violation: float    # largest scaled violation


@dataclass(frozen=True)
class OptimizationResult:
    """Outcome of :func:`optimize` (the optimum's quantities, the start's, the history)."""

    feasible: bool
    objective: float
    start: DesignEvaluation
    variables: dict
    constraints: tuple
    frequencies_hz: np.ndarray
    kinetic_energy_percent: np.ndarray
    evaluations: int
    seconds: float
    history: tuple
    pairing_changed: bool
    system: EngineSystem
    spec: ResolvedDesign = None  # the design spec resolved on the system
    method: str = "auto"
    seed: int = 0
    optimum: DesignEvaluation = None
    projected: tuple = ()  # (name, input value, start value) of the entries moved into their bounds
    gradients: str = ""    # "analytic" or "finite differences"


def describe(problem: DesignProblem, b: Batch) -> DesignEvaluation:
    """Evaluation of one design (a one-row batch) for the report."""
    spec = problem.spec
    vals = problem.row_values(b)[0]
    viol = problem.scaled_violation(vals[None])[0] if len(vals) else np.zeros(0)
    dom = problem.dominant_ke(b)[0]
    inv = np.argsort(b.pairing[0])
    results = []
    for ci, c in enumerate(spec.constraints):
        n = len(c.labels)
        k = np.arange(n)
        q = c.quantity
        if q == "frequency_hz":
            v = b.freq[0, inv] if c.by == "dominant_dof" else b.freq[0]
        elif q == "dominant_kinetic_energy_percent":
            v = b.ke[0, inv, k] if c.by == "dominant_dof" else dom
        elif q == "static_deflection":
            v = np.abs(b.static[0]) * (problem.static_scale[ci] * c.gravity / problem.system.gravity)
        elif q == "frequency_gap_hz":
            v = np.diff(b.freq[0])
        elif c.forced is not None:  # its column of the batch's forced-response quantities
            v = b.forced[0, sum(1 for c2 in spec.constraints[:ci] if c2.forced is not None)][None]
        else:
            from engsim.analysis.frf import firing_frequency_hz
            v = np.array([firing_frequency_hz(c.idle_rpm, c.cylinders) / (problem.isolation * b.freq[0, -1])])
        misses = []
        for j in range(n):
            lo, hi, x = c.lower[j], c.upper[j], float(v[j])
            sc = entry_scale(q, lo, hi)
            if not np.isfinite(x):
                misses.append((c.labels[j], x, "min" if math.isfinite(lo) else "max", lo if math.isfinite(lo) else hi,
                               math.inf))
            elif x < lo - FEASIBILITY_RTOL * sc:
                misses.append((c.labels[j], x, "min", lo, lo - x))
            elif x > hi + FEASIBILITY_RTOL * sc:
                misses.append((c.labels[j], x, "max", hi, x - hi))
        results.append(ConstraintResult(quantity=q, by=c.by, labels=c.labels, values=tuple(float(x) for x in v),
                                        min=c.lower, max=c.upper, satisfied=not misses, misses=tuple(misses)))
    vec = problem.to_v(b.U)
    arr = problem.ps.to_arrays(vec, dynamic="ignore")
    names = problem.ps.names
    variables = {}
    for var in spec.variables:
        slots = resolve(var.name, arr.layout, system=problem.system)
        x = [float(vec[0, names.index(s.name)]) if s.field == "dynamic"  # a dynamic model's: not in the arrays
             else float(getattr(arr, s.field)[(0, s.owner) + s.index]) / UNIT_FACTORS[spec.units][s.kind]
             for s in slots]
        variables[var.name] = x[0] if len(x) == 1 and var.entries == (var.name,) else x
    feasible = bool(b.ok[0]) and all(r.satisfied for r in results) and bool(np.all(viol <= FEASIBILITY_RTOL))
    labels = spec.dof_labels or dof_labels(problem.system)
    return DesignEvaluation(objective=float(b.objective[0]), feasible=feasible, variables=variables,
                            constraints=tuple(results), frequencies_hz=b.freq[0].copy(),
                            kinetic_energy_percent=b.ke[0].copy(),
                            pairing=tuple(labels[j] for j in b.pairing[0]) if b.ok[0] else (),
                            vector=problem.to_v(b.U[0]))


def evaluate(system: EngineSystem, spec, design: EngineSystem | None = None) -> DesignEvaluation:
    """Every quantity of ``spec`` (a :class:`~engsim.studies.optimize.spec.DesignSpec`) at ``design``
    (default: ``system``, its values projected into the bounds).

    Raises ModelError when ``spec`` does not fit ``system`` (names, lengths, links: the field names the key).
    """
    problem = DesignProblem(system, spec)
    u = problem.to_u(problem.ps.as_vector(design))
    return describe(problem, problem.evaluate(u[None]))
