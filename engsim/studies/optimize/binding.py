"""A :class:`~engsim.studies.optimize.spec.DesignSpec` on one system: names resolved, bounds expanded.

:func:`resolve_design` checks what the spec's objects could not alone (the
parameter names exist, the vector lengths fit the layout, the links are
compatible, all corners of the robust objective are few enough) with the
design file's messages, and gives the :class:`ResolvedDesign` that the
problem, the drivers and the reports work on: every variable a
:class:`~engsim.parameters.VariableSpec` (scalar entries and bounds), every
constraint a :class:`ConstraintSpec` (one bound and label per entry), the
objective an :class:`ObjectiveSpec` (its defaults taken from the system).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from engsim.errors import ModelError
from engsim.model.arrays import Layout
from engsim.model.system import DOF_NAMES, EngineSystem
from engsim.parameters import UNIT_FACTORS, ParameterSet, bind_variables, variables_parameter_set
from engsim.parameters.variables import PLANES, bound_vector
from engsim.parameters.vocabulary import AXES
from engsim.studies.optimize.spec import (DEFAULT_CORNERS, MAX_ALL_CORNERS_RATES, Constraint, DesignSpec,
                                          Objective, OptimizerSettings, forced_quantity)

__all__ = ["ConstraintSpec", "ObjectiveSpec", "ResolvedDesign", "resolve_design", "as_resolved", "dof_labels"]


@dataclass(frozen=True)
class ConstraintSpec:
    """One constraint on a system, bounds expanded to one per entry (``-inf``/``inf``: none)."""

    quantity: str
    lower: tuple
    upper: tuple
    labels: tuple
    by: str = ""
    ratio: float | None = None  # static_deflection: as solve's ratio (None: the input file's, else 1.4)
    gravity: float | None = None
    idle_rpm: float = float("nan")
    cylinders: int = 0
    line: int | None = None
    forced: object = None  # a forced-response quantity: its ForcedQuantity (engsim.studies.optimize.forced)


@dataclass(frozen=True)
class ObjectiveSpec:
    """The objective on a system: its name and sense, every further key with its default filled in."""

    name: str
    sense: str
    idle_rpm: float = float("nan")
    cylinders: int = 0
    torque_amplitude: tuple = ()
    harmonics: int = 3
    damping: str = "both"
    crank_axis: tuple = (0.0, 1.0, 0.0)
    rate_tolerance_percent: float = 0.0
    corners: int | str = 64
    forced: object = None  # a forced-response objective: its ForcedQuantity


@dataclass(frozen=True)
class ResolvedDesign:
    """A design spec resolved on systems of one layout (:func:`resolve_design`)."""

    variables: tuple
    constraints: tuple
    objective: ObjectiveSpec
    ke_mass: str = "full"
    units: str = "SI"
    settings: OptimizerSettings = field(default_factory=OptimizerSettings)
    path: str = ""
    dof_labels: tuple = ()
    crank_train: object = None  # the input's, for max_order_mount_force_n

    @property
    def forced(self) -> tuple:
        """The forced-response quantities the design evaluates: the constraints' in order, then the objective's."""
        return tuple(c.forced for c in self.constraints if c.forced is not None) + \
            ((self.objective.forced,) if self.objective.forced is not None else ())

    @property
    def free(self) -> tuple:
        return tuple(v for v in self.variables if not v.linked)

    @property
    def links(self) -> tuple:
        return tuple(v for v in self.variables if v.linked)

    def mirror_offset(self, system: EngineSystem, plane: str) -> float:
        """The mirror plane's position (engine C.G.), in the design's units."""
        axis = AXES.index(PLANES[plane])
        return float(system.body.cg[axis]) / UNIT_FACTORS[self.units]["length"]

    def parameter_set(self, system: EngineSystem) -> ParameterSet:
        """The free variables (with bounds) and links on ``system``."""
        return variables_parameter_set(self.variables, system, units=self.units)


def dof_labels(system) -> tuple:
    """The DOF labels of a design's per-DOF entries: ``X ... THETAZ`` of one body, else ``engine.X ...``."""
    return DOF_NAMES if system.n_bodies == 1 else tuple(system.dof_names)


def _prefixed(exc: ModelError, where: str) -> ModelError:
    return ModelError(exc.message, field=f"{where}.{exc.field}" if exc.field else where, hint=exc.hint)


def _constraint(c: Constraint, system: EngineSystem, where: str) -> ConstraintSpec:
    """One constraint with its entries' labels and bounds on ``system``'s layout."""
    q, nd, dofs = c.quantity, system.n_dof, dof_labels(system)
    by = (c.by or "mode") if q in ("frequency_hz", "dominant_kinetic_energy_percent") else ""
    if q in ("frequency_hz", "dominant_kinetic_energy_percent"):
        labels = dofs if by == "dominant_dof" else tuple(f"mode {k + 1}" for k in range(nd))
        what = f"one per {'DOF (' + ' '.join(dofs) + ')' if by == 'dominant_dof' else 'mode'}"
    elif q == "static_deflection":
        labels, what = dofs, f"one per DOF, m and rad ({' '.join(dofs)})"
    elif q == "frequency_gap_hz":
        labels = tuple(f"modes {k + 1}-{k + 2}" for k in range(nd - 1))
        what = "one per pair of neighbouring modes"
    elif q == "idle_isolation_margin":
        labels, what = ("margin",), "one number"
    else:
        labels, what = ("value",), "one number"
    n = len(labels)
    bounds = {"min": (-math.inf,) * n, "max": (math.inf,) * n}
    for side in ("min", "max"):
        value = getattr(c, side)
        if value is not None:
            bounds[side] = tuple(bound_vector(value, n, finite=False, what=f"{q}: {side}", entries=labels,
                                              fld=f"{where}.{side}", scalar_ok=q != "static_deflection", hint=what))
    lower, upper = bounds["min"], bounds["max"]
    for lab, lo, hi in zip(labels, lower, upper):
        if lo > hi:
            raise ModelError(f"inverted bound for {q} {lab}: min {lo:g} > max {hi:g}", field=f"{where}.min",
                             hint="swap min and max")
    extra = {}
    if q == "static_deflection":
        extra = dict(ratio=None if c.ratio is None else float(c.ratio),
                     gravity=float(system.gravity if c.gravity is None else c.gravity))
    if q == "idle_isolation_margin":
        extra = dict(idle_rpm=float(c.idle_rpm), cylinders=int(c.cylinders))
    forced = forced_quantity(c)
    if forced is not None:
        _check_forced(forced, system, where)
        extra = dict(forced=forced)
    return ConstraintSpec(quantity=q, lower=lower, upper=upper, labels=labels, by=by, line=c.line, **extra)


def _check_forced(q, system: EngineSystem, where: str):
    """The mount and excitation of a forced-response quantity exist on ``system`` (ModelError under ``where``)."""
    from engsim.studies.optimize.forced import check_quantity
    try:
        check_quantity(system, q)
    except ModelError as exc:
        raise _prefixed(exc, where) from None


def _objective(ob: Objective, system: EngineSystem) -> ObjectiveSpec:
    """The objective with the system's defaults (its crank axis) and the layout's checks (all corners)."""
    okw = {}
    if ob.name == "idle_mount_force":
        okw = ob.idle_options()
    if ob.name == "torque_roll_axis_misalignment_deg":
        if system.body.is_reduced:  # the elastic axes are the engine's 6 x 6 block's
            raise ModelError(f"torque_roll_axis_misalignment_deg needs an engine with six DOF (it has dofs = "
                             f"{list(system.body.dofs)}): no torque roll axis or elastic axes",
                             field="minimize", hint="choose another objective")
        axis = ob.axis()  # default: the input file's crank_axis (issue 17), as engsim solve
        okw["crank_axis"] = tuple(float(a) for a in (system.crank_axis_array if axis is None else axis))
    if ob.name == "robust_min_dominant_kinetic_energy_percent":
        corners = DEFAULT_CORNERS if ob.corners is None else ob.corners
        n_rates = 3 * len(system.mounts)
        if corners == "all" and n_rates > MAX_ALL_CORNERS_RATES:
            raise ModelError(f"corners = \"all\" is 2^{n_rates} designs for {n_rates} rates", field="corners",
                             hint=f"all corners up to {MAX_ALL_CORNERS_RATES} rates; give a sample size, "
                                  f"e.g. corners = 64")
        okw.update(rate_tolerance_percent=float(ob.rate_tolerance_percent), corners=corners)
    forced = forced_quantity(ob)
    if forced is not None:
        from engsim.studies.optimize.forced import check_quantity
        check_quantity(system, forced)
        okw["forced"] = forced
    return ObjectiveSpec(name=ob.name, sense=ob.sense, **okw)


def resolve_design(system: EngineSystem, spec: DesignSpec) -> ResolvedDesign:
    """``spec`` on ``system``: every name, length and link checked against its layout.

    Raises
    ------
    ModelError
        With the field of the offending key (``variables[1].same_as``, ``constraints[0].min``,
        ``objective.corners``) and the design file's message.
    """
    if not isinstance(spec, DesignSpec):
        raise ModelError(f"expected a DesignSpec, got {type(spec).__name__}", field="spec",
                         hint="DesignSpec(variables=[...], constraints=[...], objective=Objective(...)), "
                              "or read_design(path, system)")
    if not isinstance(system, EngineSystem):
        raise ModelError(f"expected an EngineSystem, got {type(system).__name__}", field="system")
    variables = bind_variables(spec.variables, Layout.of(system))
    constraints = tuple(_constraint(c, system, f"constraints[{i}]") for i, c in enumerate(spec.constraints))
    try:
        objective = _objective(spec.objective, system)
    except ModelError as exc:
        raise _prefixed(exc, "objective") from None
    out = ResolvedDesign(variables=tuple(variables), constraints=constraints, objective=objective,
                         ke_mass=spec.ke_mass, units=spec.units, settings=spec.settings, path=spec.path,
                         dof_labels=dof_labels(system), crank_train=spec.crank_train)
    for i, c in enumerate(constraints):
        if c.forced is not None and c.forced.quantity == "max_order_mount_force_n" and spec.crank_train is None:
            raise ModelError("max_order_mount_force_n needs the input's [crank_train]",
                             field=f"constraints[{i}].quantity", hint="add a [crank_train] to the input file")
    if objective.forced is not None and objective.name == "max_order_mount_force_n" and spec.crank_train is None:
        raise ModelError("max_order_mount_force_n needs the input's [crank_train]", field="objective.minimize",
                         hint="add a [crank_train] to the input file")
    try:
        out.parameter_set(system)
    except ModelError as exc:  # anything the parameter layer refuses that the checks above let through
        raise ModelError(exc.message, field=exc.field or "variables", hint=exc.hint) from None
    return out


def as_resolved(system: EngineSystem, spec) -> ResolvedDesign:
    """``spec`` resolved on ``system`` (a :class:`ResolvedDesign` is taken as it is)."""
    return spec if isinstance(spec, ResolvedDesign) else resolve_design(system, spec)
