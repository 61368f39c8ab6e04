"""Mount-system design: what may change, what must hold, what to optimize (``engsim optimize``).

Design file (TOML; pinned, scripts rely on it)::

    [[variables]]
    name = "mount1.position"        # a parameter name of engsim.parameters, a vector or one entry
    min = [1.25, -0.30, 0.40]       # absolute, in the input file's coordinates and units
    max = [1.40, -0.20, 0.50]       # (one number applies to every entry)

    [[variables]]
    name = "mount3.rates"
    same_as = "mount2.rates"        # linked, not free: mount3's rates are mount2's (free or fixed)

    [[variables]]
    name = "mount4.position"
    mirror_of = "mount1.position"   # linked: mirrored in a plane through the engine's C.G.
    plane = "xz"                    # y -> 2 cg.y - y ("xy": z, "yz": x)

    [[constraints]]
    quantity = "frequency_hz"       # by = "mode" (ascending) or "dominant_dof" (one entry per DOF)
    by = "dominant_dof"
    min = [7, 7, 9, 11, 11, 0]
    max = [100, 100, 11, 14, 14, 18]

    [[constraints]]
    quantity = "dominant_kinetic_energy_percent"
    min = 95                        # one number for every mode, or one per mode / per DOF with `by`

    [[constraints]]
    quantity = "static_deflection"  # |C.G. displacement| per DOF, rates divided by `ratio`
    ratio = 1.5                     # (default: the input's static_ratio, else 1.4; a mount's own always wins)
    gravity = 9.81
    max = [0.025, 0.010, 0.015, 0.02618, 0.06981, 0.02618]

    [[constraints]]
    quantity = "frequency_gap_hz"   # f[i+1] - f[i] of neighbouring modes: one number or 6n - 1
    min = 0.5

    [[constraints]]
    quantity = "idle_isolation_margin"   # firing frequency / (sqrt 2 * highest natural frequency)
    idle_rpm = 750
    cylinders = 6
    min = 1.0

    [objective]
    maximize = "min_dominant_kinetic_energy_percent"
    # or minimize = "sum_squared_kinetic_energy_deficit" | "torque_roll_axis_misalignment_deg"
    #    (crank_axis = "y"; default: the input's crank_axis) | "idle_mount_force" (idle_rpm, cylinders,
    #    torque_amplitude, harmonics, damping; the torque about the input's crank_axis)

    ke_mass = "full"                # or "diagonal" (the KE convention of every KE quantity)

    [optimizer]                     # optional
    generations = 100               # of the differential evolution (global phase)
    population = 15                 # members per free variable
    polish_iterations = 200         # of SLSQP (local phase)

Constraint and objective quantities are SI (Hz, percent, m, rad, N);
variables are in the input file's units.

The dominant DOF of a mode comes from the one-to-one pairing of the 6n
modes with the 6n DOF that maximizes the sum of the paired kinetic-energy
shares (:func:`scipy.optimize.linear_sum_assignment`); the "dominant
kinetic energy" of a mode is its share in its paired DOF (equal to the
largest share of the row when the dominant DOF are all different).

:func:`optimize` runs a seeded differential evolution (scipy, the whole
population solved by one call of the batched kernel, constraints by the
feasibility rules, not penalties) and a gradient polish (SLSQP on the
variables scaled to [0, 1], the constraints as constraints, the max-min
objective as an epigraph ``max t s.t. KE_i >= t``).  Gradients of the
frequencies, full-mass kinetic-energy shares and static deflection come from
:func:`engsim.analysis.sensitivity.sensitivities` (analytic); the other
quantities (torque roll axis, idle mount force, robust corners, the
diagonal-mass KE convention) from central differences over one batched solve.

At an operating point (``engsim optimize --case``: the tangent model of
:func:`engsim.analysis.operating_point.case_system`, which carries the
preload's stiffness ``K_p`` as ``preload_stiffness``) every quantity is of
``K = K_mounts + K_p`` (non-symmetric: modes of the general eigenproblem,
sensitivities with the left eigenvectors); ``K_p`` and the operating point are
held fixed as the variables change (the equilibrium is not re-solved), so the
gradients are exact for that fixed-preload model, without the implicit term
``d x_eq / d p``.  The static deflection is then that of the static tangent
``(K_mounts / ratio + K_p)^-1 F``, solved at the constraints' ratio.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engsim.analysis import kernel
from engsim.analysis.kernel import Layout, SystemArrays, check_physical
from engsim.util.blas import limited_blas_threads, openblas_controls
from engsim.errors import InputError, ModelError, OptionError
from engsim.model.system import DOF_NAMES, EngineSystem
from engsim.parameters import UNIT_FACTORS, Link, Parameter, ParameterSet, resolve

__all__ = ["DesignSpec", "VariableSpec", "ConstraintSpec", "ObjectiveSpec", "OptimizerSettings",
           "ConstraintResult", "DesignEvaluation", "HistoryPoint", "OptimizationResult",
           "read_design", "read_variables", "variables_parameter_set", "evaluate", "optimize", "QUANTITIES", "OBJECTIVES", "METHODS",
           "Robustness", "robustness", "rate_corners", "FEASIBILITY_RTOL", "FD_STEP", "REFERENCE_RATIO",
           "DEFAULT_CORNERS", "MAX_ALL_CORNERS_RATES", "TOLERANCE_CORNER_SAMPLE", "TOLERANCE_MONTE_CARLO",
           "limited_blas_threads"]

#: Constraint quantities and the keys each takes besides ``quantity``.
QUANTITIES = {
    "frequency_hz": ("by", "min", "max"),
    "dominant_kinetic_energy_percent": ("by", "min", "max"),
    "static_deflection": ("ratio", "gravity", "min", "max"),
    "frequency_gap_hz": ("min", "max"),
    "idle_isolation_margin": ("idle_rpm", "cylinders", "min", "max"),
}
#: Objectives: name -> (sense, further keys of the [objective] table).
OBJECTIVES = {
    "min_dominant_kinetic_energy_percent": ("maximize", ()),
    "sum_squared_kinetic_energy_deficit": ("minimize", ()),
    "torque_roll_axis_misalignment_deg": ("minimize", ("crank_axis",)),
    "idle_mount_force": ("minimize", ("idle_rpm", "cylinders", "torque_amplitude", "harmonics", "damping")),
    "robust_min_dominant_kinetic_energy_percent": ("maximize", ("rate_tolerance_percent", "corners")),
}
METHODS = ("auto", "local", "global")
_PLANES = {"xz": "y", "xy": "z", "yz": "x"}
_AXES = ("x", "y", "z")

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
_SCALE_FLOOR = {"frequency_hz": 0.1, "dominant_kinetic_energy_percent": 1.0, "static_deflection": 1e-4,
                "frequency_gap_hz": 0.01, "idle_isolation_margin": 0.01}
#: Rate corners of the robust objective: a seeded sample of this many (plus the nominal design)
#: unless the design file says ``corners = "all"`` (2^n, for n <= MAX_ALL_CORNERS_RATES rates).
DEFAULT_CORNERS = 64
MAX_ALL_CORNERS_RATES = 12
#: Rate corners drawn by ``--tolerance`` beyond MAX_ALL_CORNERS_RATES rates, and its Monte Carlo sample.
TOLERANCE_CORNER_SAMPLE = 4096
TOLERANCE_MONTE_CARLO = 1000
#: Largest values of the ``[optimizer]`` settings.  The population (members per free variable; scipy's
#: default 15) is allocated at once, population x variables x variables doubles: 1,000 members per
#: variable of 27 variables is 27,000 designs (one kernel call per generation, about 0.1 s); the others
#: bound the run (progress shows every generation).
OPTIMIZER_LIMITS = {"generations": 100_000, "population": 1_000, "polish_iterations": 100_000, "polish_starts": 100}

#: Further polish starts (``polish_starts``) are DE members at least this far (max-norm of the
#: variables scaled to [0, 1]) from every start already taken: a tenth of every range, so that
#: they lie in other basins rather than beside the best.
POLISH_START_DISTANCE = 0.1
#: Scaled violation given to every constraint entry of a design the kernel
#: rejects (singular stiffness, indefinite inertia): infeasible beyond any real design.
_REJECTED_VIOLATION = 1e3


# --------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class VariableSpec:
    """One ``[[variables]]`` entry: free (``lower``/``upper`` per scalar) or linked."""

    name: str
    entries: tuple  # scalar names
    lower: tuple = ()
    upper: tuple = ()
    same_as: str = ""
    mirror_of: str = ""
    plane: str = ""
    line: int | None = None

    @property
    def linked(self) -> bool:
        return bool(self.same_as or self.mirror_of)

    @property
    def leader(self) -> str:
        return self.same_as or self.mirror_of


@dataclass(frozen=True)
class ConstraintSpec:
    """One ``[[constraints]]`` entry, bounds expanded to one per entry (``-inf``/``inf``: none)."""

    quantity: str
    lower: tuple
    upper: tuple
    labels: tuple
    by: str = ""
    ratio: float | None = None  # static_deflection: as a command's --ratio (None: the input file's, else 1.4)
    gravity: float | None = None
    idle_rpm: float = float("nan")
    cylinders: int = 0
    line: int | None = None


@dataclass(frozen=True)
class ObjectiveSpec:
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


@dataclass(frozen=True)
class OptimizerSettings:
    generations: int = 100
    population: int = 15
    polish_iterations: int = 200
    polish_starts: int = 3


@dataclass(frozen=True)
class DesignSpec:
    """A parsed design file (:func:`read_design`), valid for systems of one layout."""

    variables: tuple
    constraints: tuple
    objective: ObjectiveSpec
    ke_mass: str = "full"
    units: str = "SI"
    settings: OptimizerSettings = field(default_factory=OptimizerSettings)
    path: str = ""
    dof_labels: tuple = ()

    @property
    def free(self) -> tuple:
        return tuple(v for v in self.variables if not v.linked)

    @property
    def links(self) -> tuple:
        return tuple(v for v in self.variables if v.linked)

    def mirror_offset(self, system: EngineSystem, plane: str) -> float:
        """The mirror plane's position (engine C.G.), in the file's units."""
        axis = _AXES.index(_PLANES[plane])
        return float(system.body.cg[axis]) / UNIT_FACTORS[self.units]["length"]

    def parameter_set(self, system: EngineSystem) -> ParameterSet:
        """The free variables (with bounds) and links on ``system``."""
        return variables_parameter_set(self.variables, system, units=self.units)


def variables_parameter_set(variables, system: EngineSystem, *, units: str = "SI") -> ParameterSet:
    """The free :class:`VariableSpec` entries (with bounds) and the linked ones as links, on ``system``
    (a mirror plane passes through the engine's C.G.)."""
    params = [Parameter(n, lo, hi) for v in variables if not v.linked for n, lo, hi in zip(v.entries, v.lower, v.upper)]
    links = []
    for v in variables:
        if v.same_as:
            links.append(Link.equal(v.same_as, v.name))
        elif v.mirror_of:
            offset = float(system.body.cg[_AXES.index(_PLANES[v.plane])]) / UNIT_FACTORS[units]["length"]
            links.append(Link.mirror(v.mirror_of, v.name, axis=_PLANES[v.plane], offset=offset))
    return ParameterSet(system, params, links=links, units=units)


def _labels(system) -> tuple:
    return DOF_NAMES if system.n_bodies == 1 else tuple(system.dof_names)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)


def read_design(path, system: EngineSystem, *, units: str = "SI") -> DesignSpec:
    """Parse and check a design file against ``system`` (whose input file has ``units``).

    Raises
    ------
    InputError
        One line naming the file, line and entry: unknown parameter, inverted
        bound, link to a missing entry, unknown quantity, wrong lengths, ...
    """
    from engsim.io.toml_input import load_toml_text
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read design file ({getattr(exc, 'strerror', None) or exc})",
                         path=str(path)) from None
    doc = load_toml_text(text, str(path))
    lines = text.splitlines()
    header = re.compile(r"^\s*\[")

    def tables(name, array):
        pat = re.compile(rf"^\s*\[\[\s*{name}\s*\]\]" if array else rf"^\s*\[\s*{name}\s*\]")
        return [i for i, ln in enumerate(lines) if pat.match(ln)]

    def span(starts, index):
        if index < len(starts):
            s = starts[index]
            e = next((j for j in range(s + 1, len(lines)) if header.match(lines[j])), len(lines))
            return s, e
        return 0, len(lines)

    def key_line(key, start=0, end=None):
        pat = re.compile(rf"^\s*{re.escape(key)}\s*=")
        end = len(lines) if end is None else end
        return next((i + 1 for i in range(start, end) if pat.match(lines[i])), None)

    def err(msg, fld, hint="", line=None):
        return InputError(msg, path=str(path), line=line, field=fld, hint=hint)

    top_end = next((j for j, ln in enumerate(lines) if header.match(ln)), len(lines))
    allowed = {"variables", "constraints", "objective", "ke_mass", "optimizer"}
    unknown = sorted(set(doc) - allowed)
    if unknown:
        raise err(f"unknown key {unknown[0]!r}", unknown[0], "allowed: [[variables]], [[constraints]], "
                  "[objective], ke_mass, [optimizer]", key_line(unknown[0]) or _first_line(lines, unknown[0]))
    ke_mass = doc.get("ke_mass", "full")
    if ke_mass not in ("full", "diagonal"):
        raise err(f"ke_mass must be \"full\" or \"diagonal\", got {ke_mass!r}", "ke_mass",
                  "full: the whole mass matrix (default); diagonal: its diagonal only", key_line("ke_mass", 0, top_end))
    layout = Layout.of(system)
    nd = system.n_dof
    dofs = _labels(system)

    # ------------------------------------------------------------ variables
    entries = doc.get("variables")
    vstarts = tables("variables", True)
    if not isinstance(entries, list) or not entries:
        raise err("no [[variables]]: nothing may change", "variables",
                  "add [[variables]] tables with name, min and max", key_line("variables"))
    variables = read_variables(entries, vstarts, layout=layout, err=err, key_line=key_line, span=span)

    # ------------------------------------------------------------ constraints
    cons_doc = doc.get("constraints", [])
    cstarts = tables("constraints", True)
    if not isinstance(cons_doc, list):
        raise err("constraints must be [[constraints]] tables", "constraints", line=key_line("constraints"))
    constraints = []
    for i, c in enumerate(cons_doc):
        s, t = span(cstarts, i)
        where = f"constraints[{i}]"
        at = s + 1 if i < len(cstarts) else None

        def kl(key, s=s, t=t):
            return key_line(key, s, t) if i < len(cstarts) else None

        if not isinstance(c, dict):
            raise err("expected a table", where, line=at)
        q = c.get("quantity")
        if not isinstance(q, str) or q not in QUANTITIES:
            raise err(f"unknown quantity {q!r}" if q is not None else "missing quantity", f"{where}.quantity",
                      f"quantities: {', '.join(QUANTITIES)}", kl("quantity") or at)
        bad = sorted(set(c) - {"quantity", *QUANTITIES[q]})
        if bad:
            raise err(f"unknown key {bad[0]!r} for {q}", f"{where}.{bad[0]}",
                      f"{q} takes {', '.join(QUANTITIES[q])}", kl(bad[0]))
        if "min" not in c and "max" not in c:
            raise err(f"{q}: give min and/or max", f"{where}.min", line=at)
        by = ""
        if "by" in QUANTITIES[q]:
            by = c.get("by", "mode")
            if by not in ("mode", "dominant_dof"):
                raise err(f"by must be \"mode\" or \"dominant_dof\", got {by!r}", f"{where}.by",
                          "mode: ascending frequency order; dominant_dof: one entry per DOF", kl("by"))
        if q in ("frequency_hz", "dominant_kinetic_energy_percent"):
            labels = dofs if by == "dominant_dof" else tuple(f"mode {k + 1}" for k in range(nd))
            what = f"one per {'DOF (' + ' '.join(dofs) + ')' if by == 'dominant_dof' else 'mode'}"
        elif q == "static_deflection":
            labels, what = dofs, f"one per DOF, m and rad ({' '.join(dofs)})"
        elif q == "frequency_gap_hz":
            labels = tuple(f"modes {k + 1}-{k + 2}" for k in range(nd - 1))
            what = "one per pair of neighbouring modes"
        else:
            labels, what = ("margin",), "one number"
        n = len(labels)
        scalar_ok = q != "static_deflection"
        lower, upper = (-math.inf,) * n, (math.inf,) * n
        vals = {}
        for side in ("min", "max"):
            if side in c:
                vals[side] = _vector(c[side], n, finite=False, what=f"{q}: {side}", entries=labels,
                                     fld=f"{where}.{side}", err=err, line=kl(side), scalar_ok=scalar_ok, hint=what)
        lower = tuple(vals.get("min", lower))
        upper = tuple(vals.get("max", upper))
        for lab, lo, hi in zip(labels, lower, upper):
            if lo > hi:
                raise err(f"inverted bound for {q} {lab}: min {lo:g} > max {hi:g}", f"{where}.min",
                          "swap min and max", kl("min"))
        if q == "static_deflection" and any(v < 0 for v in lower + upper if math.isfinite(v)):
            raise err("static_deflection bounds the magnitude |x|: min and max must be >= 0", f"{where}.max",
                      line=kl("max") or kl("min"))
        extra = {}
        if q == "static_deflection":
            ratio = c.get("ratio")  # None: the input file's static_ratio, else 1.4 (as engsim solve)
            if ratio is not None and not (_number(ratio) and math.isfinite(ratio) and ratio > 0):
                raise err(f"ratio must be a positive number, got {ratio!r}", f"{where}.ratio", line=kl("ratio"))
            grav = c.get("gravity", system.gravity)
            if not (_number(grav) and math.isfinite(grav) and grav > 0):
                raise err(f"gravity must be a positive number (m/s^2), got {grav!r}", f"{where}.gravity",
                          line=kl("gravity"))
            extra = dict(ratio=None if ratio is None else float(ratio), gravity=float(grav))
        if q == "idle_isolation_margin":
            extra = _idle_keys(c, where, kl, at, err)
        constraints.append(ConstraintSpec(quantity=q, lower=lower, upper=upper, labels=labels, by=by, line=at,
                                          **extra))

    # ------------------------------------------------------------ objective
    obj = doc.get("objective")
    ostart = tables("objective", False)
    s, t = span(ostart, 0) if ostart else (0, len(lines))
    oat = s + 1 if ostart else None

    def okl(key):
        return key_line(key, s, t) if ostart else None

    if not isinstance(obj, dict):
        raise err("missing [objective]", "objective",
                  f"e.g. [objective] maximize = \"min_dominant_kinetic_energy_percent\"; objectives: "
                  f"{', '.join(OBJECTIVES)}", oat)
    senses = [k for k in ("maximize", "minimize") if k in obj]
    if len(senses) != 1:
        raise err("give exactly one of maximize or minimize", "objective", line=oat)
    sense = senses[0]
    oname = obj[sense]
    if not isinstance(oname, str) or oname not in OBJECTIVES:
        raise err(f"unknown objective {oname!r}", f"objective.{sense}", f"objectives: {', '.join(OBJECTIVES)}",
                  okl(sense))
    want, keys = OBJECTIVES[oname]
    if sense != want:
        raise err(f"{oname} is {want}d, not {sense}d", f"objective.{sense}", f"write {want} = \"{oname}\"", okl(sense))
    bad = sorted(set(obj) - {sense, *keys})
    if bad:
        raise err(f"unknown key {bad[0]!r} for {oname}", f"objective.{bad[0]}",
                  f"{oname} takes {', '.join(keys)}" if keys else f"{oname} takes no further keys", okl(bad[0]))
    okw = {}
    if oname == "idle_mount_force":
        okw = _idle_keys(obj, "objective", okl, oat, err)
        from engsim.analysis.frf import DAMPING_MODELS
        amp = obj.get("torque_amplitude")
        if amp is None:
            raise err("idle_mount_force needs torque_amplitude (N*m, one number or one per harmonic)",
                      "objective.torque_amplitude", line=oat)
        amps = amp if isinstance(amp, list) else [amp]
        if not amps or not all(_number(a) and math.isfinite(a) and a >= 0 for a in amps):
            raise err(f"torque_amplitude must be numbers >= 0 (N*m), got {amp!r}", "objective.torque_amplitude",
                      line=okl("torque_amplitude"))
        harm = obj.get("harmonics", len(amps) if isinstance(amp, list) else 3)
        if not (isinstance(harm, int) and not isinstance(harm, bool) and harm >= 1):
            raise err(f"harmonics must be a positive integer, got {harm!r}", "objective.harmonics",
                      line=okl("harmonics"))
        if isinstance(amp, list) and len(amps) != harm:
            raise err(f"torque_amplitude has {len(amps)} values for {harm} harmonics", "objective.torque_amplitude",
                      "one number for every harmonic, or one per harmonic", okl("torque_amplitude"))
        damping = obj.get("damping", "both")
        if damping not in DAMPING_MODELS:
            raise err(f"unknown damping {damping!r}", "objective.damping", f"use {', '.join(DAMPING_MODELS)}",
                      okl("damping"))
        okw.update(torque_amplitude=tuple(float(a) for a in amps) * (harm if not isinstance(amp, list) else 1),
                   harmonics=harm, damping=damping)
    if oname == "torque_roll_axis_misalignment_deg":
        from engsim.analysis.frf import parse_axis
        text_axis = obj.get("crank_axis")  # default: the input file's crank_axis (issue 17), as engsim solve
        try:
            axis = system.crank_axis_array if text_axis is None else \
                parse_axis(text_axis, "crank_axis") if isinstance(text_axis, str) else None
        except (OptionError, ModelError) as exc:
            raise err(str(exc), "objective.crank_axis", "x, y, z or 'a,b,c'", okl("crank_axis")) from None
        if axis is None:
            raise err(f"crank_axis must be text such as \"y\", got {text_axis!r}", "objective.crank_axis",
                      line=okl("crank_axis"))
        okw["crank_axis"] = tuple(float(a) for a in axis)
    if oname == "robust_min_dominant_kinetic_energy_percent":
        tol = obj.get("rate_tolerance_percent")
        if not (_number(tol) and 0 < tol < 100):
            raise err(f"rate_tolerance_percent must be a percentage in (0, 100), got {tol!r}",
                      "objective.rate_tolerance_percent", "e.g. rate_tolerance_percent = 10 (every rate +-10 %)",
                      okl("rate_tolerance_percent") or oat)
        corners = obj.get("corners", DEFAULT_CORNERS)
        n_rates = 3 * len(system.mounts)
        if corners == "all":
            if n_rates > MAX_ALL_CORNERS_RATES:
                raise err(f"corners = \"all\" is 2^{n_rates} designs for {n_rates} rates", "objective.corners",
                          f"all corners up to {MAX_ALL_CORNERS_RATES} rates; give a sample size, e.g. corners = 64",
                          okl("corners"))
        elif not (isinstance(corners, int) and not isinstance(corners, bool) and corners >= 1):
            raise err(f"corners must be \"all\" or a positive integer, got {corners!r}", "objective.corners",
                      line=okl("corners"))
        okw.update(rate_tolerance_percent=float(tol), corners=corners)
    objective = ObjectiveSpec(name=oname, sense=sense, **okw)

    # ------------------------------------------------------------ optimizer settings
    opt = doc.get("optimizer", {})
    pstart = tables("optimizer", False)
    ps_, pt_ = span(pstart, 0) if pstart else (0, len(lines))
    if not isinstance(opt, dict):
        raise err("[optimizer] must be a table", "optimizer", line=key_line("optimizer"))
    bad = sorted(set(opt) - {"generations", "population", "polish_iterations", "polish_starts"})
    if bad:
        raise err(f"unknown key {bad[0]!r}", f"optimizer.{bad[0]}", "allowed: generations, population, "
                  "polish_iterations, polish_starts", key_line(bad[0], ps_, pt_) if pstart else None)
    kw = {}
    for key, least in (("generations", 1), ("population", 5), ("polish_iterations", 0), ("polish_starts", 1)):
        if key in opt:
            v = opt[key]
            most = OPTIMIZER_LIMITS[key]
            if not (isinstance(v, int) and not isinstance(v, bool) and least <= v <= most):
                raise err(f"{key} must be an integer from {least} to {most:,} (engsim.studies.optimize."
                          f"OPTIMIZER_LIMITS), got {v!r}", f"optimizer.{key}",
                          "give a smaller value" + (" (the population, members per free variable, is allocated "
                                                    "at once; scipy's default is 15)" if key == "population" else ""),
                          line=key_line(key, ps_, pt_) if pstart else None)
            kw[key] = v
    spec = DesignSpec(variables=tuple(variables), constraints=tuple(constraints), objective=objective,
                      ke_mass=ke_mass, units=units, settings=OptimizerSettings(**kw), path=str(path),
                      dof_labels=dofs)
    try:
        spec.parameter_set(system)
    except ModelError as exc:  # anything the parameter layer refuses that the checks above let through
        raise err(exc.message, exc.field or "variables", exc.hint, vstarts[0] + 1 if vstarts else None) from None
    return spec


def read_variables(entries, starts, *, layout, err, key_line, span, section: str = "variables",
                   extra_keys=()) -> list:
    """The ``[[variables]]`` entries of a design file (or a file with the same syntax: the
    ``[[calibration.parameters]]`` of a measured-data file), checked against ``layout``.

    ``entries``: the parsed list of tables; ``starts``: 0-based lines of their headers;
    ``err(msg, field, hint, line)`` makes the InputError; ``key_line(key, start, end)`` and
    ``span(starts, i)`` locate keys (those of :func:`read_design`); ``section`` names the
    entries in messages; ``extra_keys`` are further keys the caller reads itself.
    Returns the :class:`VariableSpec` list.
    """
    vstarts = starts
    variables, owner = [], {}  # owner: scalar name -> index of the entry that sets it
    for i, e in enumerate(entries):
        s, t = span(vstarts, i)
        where = f"{section}[{i}]"
        at = s + 1 if i < len(vstarts) else None
        if not isinstance(e, dict):
            raise err("expected a table", where, line=at)

        def kl(key, s=s, t=t):
            return key_line(key, s, t) if i < len(vstarts) else None

        name = e.get("name")
        if name is None:
            raise err("missing name", f"{where}.name", "name = \"mount1.rates\" (a parameter name)", at)
        try:
            slots = resolve(name, layout)
        except ModelError as exc:
            raise err(exc.message, f"{where}.name", exc.hint, kl("name")) from None
        bad = sorted(set(e) - {"name", "min", "max", "same_as", "mirror_of", "plane", *extra_keys})
        if bad:
            raise err(f"unknown key {bad[0]!r}", f"{where}.{bad[0]}",
                      "a variable has name and min/max, or same_as, or mirror_of with plane", kl(bad[0]))
        link_keys = [k for k in ("same_as", "mirror_of") if k in e]
        names = tuple(sl.name for sl in slots)
        if len(link_keys) > 1:
            raise err("give same_as or mirror_of, not both", f"{where}.mirror_of", line=kl("mirror_of"))
        if link_keys:
            key = link_keys[0]
            for side in ("min", "max"):
                if side in e:
                    raise err(f"{name} is linked ({key}) and takes its value from {e[key]!r}: it has no {side}",
                              f"{where}.{side}", f"drop {side}, or drop {key} to make it free", kl(side))
            leader = e[key]
            if not isinstance(leader, str) or not leader:
                raise err(f"{key} must be a parameter name", f"{where}.{key}", line=kl(key))
            try:
                lead = resolve(leader, layout)
            except ModelError as exc:
                raise err(f"{key} names a missing entry: {exc.message}", f"{where}.{key}", exc.hint, kl(key)) from None
            if len(lead) != len(slots) or any((a.field, a.index) != (b.field, b.index) for a, b in zip(lead, slots)):
                raise err(f"{name} and {leader} address different quantities", f"{where}.{key}",
                          "link like with like, e.g. mount3.rates to mount2.rates", kl(key))
            if any(a.name == b.name for a, b in zip(lead, slots)):
                raise err(f"{name} is linked to itself", f"{where}.{key}", line=kl(key))
            plane = ""
            if key == "mirror_of":
                if slots[0].field not in ("positions", "cg"):
                    raise err(f"only positions and C.G.s can be mirrored, not {name}", f"{where}.mirror_of",
                              "use same_as for other quantities", kl("mirror_of"))
                plane = e.get("plane")
                if not isinstance(plane, str) or plane not in _PLANES:
                    raise err(f"mirror plane must be \"xz\", \"xy\" or \"yz\", got {plane!r}", f"{where}.plane",
                              "xz mirrors y through the engine's C.G. (y -> 2 cg.y - y)", kl("plane") or kl("mirror_of"))
            elif "plane" in e:
                raise err("plane belongs to mirror_of", f"{where}.plane", "drop it, or use mirror_of", kl("plane"))
            spec = VariableSpec(name=name, entries=names, same_as=leader if key == "same_as" else "",
                                mirror_of=leader if key == "mirror_of" else "", plane=plane, line=at)
        else:
            if "plane" in e:
                raise err("plane belongs to mirror_of", f"{where}.plane", "drop it, or use mirror_of", kl("plane"))
            bounds = {}
            for side in ("min", "max"):
                if side not in e:
                    raise err(f"{name}: missing {side}", f"{where}.{side}",
                              "a free variable needs min and max (absolute, in the input file's units), "
                              "or same_as / mirror_of to link it", at)
                bounds[side] = _vector(e[side], len(names), finite=True, what=f"{name}: {side}",
                                       entries=names, fld=f"{where}.{side}", err=err, line=kl(side))
            for n, lo, hi in zip(names, bounds["min"], bounds["max"]):
                if lo > hi:
                    raise err(f"inverted bound for {n}: min {lo:g} > max {hi:g}", f"{where}.min",
                              "swap min and max", kl("min"))
            spec = VariableSpec(name=name, entries=names, lower=tuple(bounds["min"]), upper=tuple(bounds["max"]),
                                line=at)
        for n in names:
            if n in owner:
                raise err(f"{n} is already set by {section}[{owner[n]}] ({variables[owner[n]].name})",
                          f"{where}.name", "name each entry once (a vector name covers all its entries)", kl("name"))
            owner[n] = i
        variables.append(spec)
    followers = {n: i for i, v in enumerate(variables) if v.linked for n in v.entries}
    for i, v in enumerate(variables):
        if v.linked:
            s, t = span(vstarts, i)
            key = "same_as" if v.same_as else "mirror_of"
            chained = [n for n in (sl.name for sl in resolve(v.leader, layout)) if n in followers]
            if chained:
                j = followers[chained[0]]
                raise err(f"{key} names {v.leader}, which is itself linked ({section}[{j}], {variables[j].name})",
                          f"{section}[{i}].{key}", f"link to {variables[j].leader} instead",
                          key_line(key, s, t) if i < len(vstarts) else None)
    if not any(not v.linked for v in variables):
        raise err("every variable is linked: nothing is free to change", section,
                  "give at least one variable min and max", vstarts[0] + 1 if vstarts else None)
    return variables


def _first_line(lines, key):
    pat = re.compile(rf"^\s*\[*\s*{re.escape(key)}\b")
    return next((i + 1 for i, ln in enumerate(lines) if pat.match(ln)), None)


def _vector(value, n, *, finite, what, entries, fld, err, line, scalar_ok=True, hint=""):
    """A bound as n floats: one number for all entries (when ``scalar_ok``) or exactly n."""
    many = isinstance(value, list)
    vals = value if many else [value]
    if not all(_number(v) for v in vals) or (finite and not all(math.isfinite(v) for v in vals)):
        raise err(f"{what} must be {'finite ' if finite else ''}numbers, got {value!r}", fld,
                  hint or f"one number, or {n} ({', '.join(entries)})", line)
    if many and len(vals) != n or (not many and not scalar_ok):
        got = f"{len(vals)} number{'s' if len(vals) != 1 else ''}"
        raise err(f"{what} has {got}, expected {n}", fld, hint or f"one per entry: {', '.join(entries)}", line)
    return [float(v) for v in vals] * (1 if many else n)


def _idle_keys(table, where, kl, at, err):
    from engsim.analysis.frf import firing_frequency_hz
    for key in ("idle_rpm", "cylinders"):
        if key not in table:
            raise err(f"missing {key}", f"{where}.{key}", "idle_rpm (1/min) and cylinders of the four-stroke engine",
                      at)
    rpm, cyl = table["idle_rpm"], table["cylinders"]
    if isinstance(rpm, bool) or isinstance(cyl, bool) or not isinstance(cyl, int):
        raise err(f"cylinders must be a positive integer, got {cyl!r}", f"{where}.cylinders", line=kl("cylinders"))
    try:
        firing_frequency_hz(rpm, cyl)
    except OptionError as exc:
        key = "idle_rpm" if "rpm" in str(exc) else "cylinders"
        raise err(str(exc), f"{where}.{key}", line=kl(key)) from None
    return dict(idle_rpm=float(rpm), cylinders=int(cyl))


# --------------------------------------------------------------------------- evaluation
@dataclass
class _Batch:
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

    def take(self, i) -> "_Batch":
        return _Batch(U=self.U[i:i + 1], ok=self.ok[i:i + 1], freq=self.freq[i:i + 1], ke=self.ke[i:i + 1],
                      static=self.static[i:i + 1], pairing=self.pairing[i:i + 1], extra=self.extra[i:i + 1],
                      objective=self.objective[i:i + 1])


@dataclass(frozen=True)
class _Row:
    """One scalar constraint row: ``lo <= value <= hi`` (raw SI units), ``scale`` for scaling."""

    con: int
    entry: int
    kind: str      # freq_mode, freq_dof, ke_mode, ke_dof, static, static_abs, gap, margin
    index: int
    lo: float
    hi: float
    scale: float
    factor: float = 1.0  # static: (ratio / REFERENCE_RATIO) * (gravity / system gravity); margin: firing Hz


def _static_ratios(system: EngineSystem, spec: DesignSpec) -> tuple:
    """((m,) the per-mount ratios of the kernel's static deflection, {constraint index: scale}).

    Each static constraint's ratio of each mount is the one engsim solve takes (issue 17): the mount's own,
    else the constraint's ``ratio`` (as ``--ratio``), else the input file's, else 1.4.  The deflection is
    ``K_s^-1 F`` with ``K_s`` linear in 1 / ratios, so ``x(s r) = s x(r)``: the kernel solves once, at
    REFERENCE_RATIO times the first constraint's ratios' shape (exactly REFERENCE_RATIO for every mount when
    they are uniform, the arithmetic of before), and each constraint scales by its ``s``.  Constraints whose
    ratios are not one vector times a number (a mount's own ratio with different constraint ratios) and, at an
    operating point (a preload stiffness, not divided by the ratio: x is not proportional), constraints of
    different ratios are refused.
    """
    arrays = SystemArrays.from_system(system)
    statics = [(ci, c) for ci, c in enumerate(spec.constraints) if c.quantity == "static_deflection"]
    vectors = {ci: arrays.static_ratios(override=c.ratio) for ci, c in statics}
    ref = vectors[statics[0][0]] if statics else arrays.static_ratios()
    lines = ", ".join(str(c.line) for _, c in statics if c.line is not None)
    where = f"static_deflection constraints{' (lines ' + lines + ')' if lines else ''}"
    if system.preload_stiffness is not None:
        given = {c.ratio if c.ratio is not None else system.static_ratio or REFERENCE_RATIO for _, c in statics}
        if len(given) > 1 or any(not np.array_equal(v, ref) for v in vectors.values()):
            raise OptionError(f"{where}: at an operating point (--case) they must share one ratio: the preload's "
                              "stiffness is not divided by it, so the deflection is not proportional to it")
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


def _entry_scale(quantity, lo, hi) -> float:
    finite = [abs(v) for v in (lo, hi) if math.isfinite(v) and v != 0]
    return max(min(finite) if finite else 0.0, _SCALE_FLOOR[quantity])


class _Problem:
    """The design problem on the variables scaled to [0, 1]: batched evaluation, rows, jacobians."""

    def __init__(self, system: EngineSystem, spec: DesignSpec):
        from engsim.analysis.frf import ISOLATION_RATIO, firing_frequency_hz
        self.system, self.spec = system, spec
        self.ps = spec.parameter_set(system)
        self.lo, self.hi = self.ps.bounds()
        self.span = self.hi - self.lo
        self.p = len(self.lo)
        self.nd = system.n_dof
        self.evaluations = 0
        self._isolation = ISOLATION_RATIO
        self.static_ratio, self._static_scale = _static_ratios(system, spec)
        rows = []
        for ci, c in enumerate(spec.constraints):
            for k, (lo, hi) in enumerate(zip(c.lower, c.upper)):
                if lo == -math.inf and hi == math.inf:
                    continue
                sc = _entry_scale(c.quantity, lo, hi)
                q = c.quantity
                if q in ("frequency_hz", "dominant_kinetic_energy_percent"):
                    kind = ("freq_" if q == "frequency_hz" else "ke_") + ("dof" if c.by == "dominant_dof" else "mode")
                    rows.append(_Row(ci, k, kind, k, lo, hi, sc))
                elif q == "static_deflection":
                    f = self._static_scale[ci] * c.gravity / system.gravity
                    if lo > 0:
                        rows.append(_Row(ci, k, "static_abs", k, lo, hi, sc, f))
                    elif hi < math.inf:  # |x| <= hi as the two smooth rows -hi <= x <= hi
                        rows.append(_Row(ci, k, "static", k, -hi, hi, sc, f))
                elif q == "frequency_gap_hz":
                    rows.append(_Row(ci, k, "gap", k, lo, hi, sc))
                else:
                    rows.append(_Row(ci, k, "margin", 0, lo, hi, sc, firing_frequency_hz(c.idle_rpm, c.cylinders)))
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
    def evaluate(self, U) -> _Batch:
        """Every quantity of N scaled designs (rows of U), one batched solve."""
        U = np.atleast_2d(np.asarray(U, float))
        self.evaluations += U.shape[0]
        return self.evaluate_arrays(self.ps.to_arrays(self.to_v(U)), U)

    def evaluate_arrays(self, arr: SystemArrays, U=None, *, extras: bool = True) -> _Batch:
        """Every quantity of the N systems of ``arr`` (``U``: their scaled variables, for the record);
        ``extras=False`` skips what only the objective needs (its value is then NaN)."""
        n, nd = len(arr), self.nd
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
            bs = kernel.solve_batch(sub, ratio=self.static_ratio, keep_matrices=need_k or n == 1)
            good = bs.ok
            freq[idx] = bs.frequencies_hz
            static[idx] = bs.static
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
        ok &= np.all(np.isfinite(extra), axis=1)
        batch = _Batch(U=U, ok=ok, freq=freq, ke=ke, static=static, pairing=pairing, extra=extra,
                       objective=np.full(n, np.nan))
        if n == 1 and ok[0]:
            batch.arrays, batch.solution = sub, bs
        batch.objective = self.objective(batch) if extras else np.full(n, np.nan)
        return batch

    def _ke_of(self, arrays, bs):
        return _diagonal_ke(arrays, bs.vectors) if self.spec.ke_mass == "diagonal" else bs.kinetic_energy_percent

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
    def dominant_ke(b: _Batch) -> np.ndarray:
        """(N, nd) the share of each mode in its paired DOF."""
        return np.take_along_axis(b.ke, b.pairing[:, :, None], axis=2)[:, :, 0]

    def objective(self, b: _Batch) -> np.ndarray:
        name = self.spec.objective.name
        if name == "min_dominant_kinetic_energy_percent":
            out = self.dominant_ke(b).min(axis=1)
        elif name == "sum_squared_kinetic_energy_deficit":
            out = np.sum((100.0 - self.dominant_ke(b)) ** 2, axis=1)
        elif name == "torque_roll_axis_misalignment_deg":
            out = np.degrees(np.arcsin(np.sqrt(np.clip(b.extra[:, 0], 0.0, 1.0))))
        elif name == "robust_min_dominant_kinetic_energy_percent":
            out = b.extra.min(axis=1)
        else:
            out = b.extra.max(axis=1)
        return np.where(b.ok, out, np.nan)

    def row_values(self, b: _Batch) -> np.ndarray:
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
            else:
                out[:, r] = row.factor / (self._isolation * b.freq[:, -1])
        out[~b.ok] = np.nan
        return out

    def scaled_violation(self, values) -> np.ndarray:
        """(N, r) violation of every row divided by its scale (rejected designs: large)."""
        v = np.maximum(np.maximum(self.row_lo - values, values - self.row_hi), 0.0) / self.row_scale
        return np.where(np.isnan(values), _REJECTED_VIOLATION, v)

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

    def base_jacobian(self, u, b0: _Batch, *, analytic: bool = True) -> dict:
        """Derivatives per unit of u of freq (nd, p), ke (nd, nd, p), static (nd, p), extra (k, p).

        ``analytic``: the frequencies, full-mass KE shares and static deflection from
        :func:`engsim.analysis.sensitivity.sensitivities`; the rest (and everything with
        ``analytic=False``) by central differences over one batch of 2p designs.
        """
        out = {}
        if analytic:
            from engsim.analysis.sensitivity import _from_solution, sensitivities
            full = self.spec.ke_mass == "full"
            if b0.solution is not None:  # the design just solved (its arrays are u's, links applied)
                s = _from_solution(b0.arrays, self.ps, b0.solution, ratio=self.static_ratio, eigenvectors=full)
            else:
                s = sensitivities(self.ps.to_arrays(self.to_v(np.asarray(u, float))[None]), self.ps,
                                  ratio=self.static_ratio, eigenvectors=full)
            span = self.span[None, :]
            out["freq"] = np.asarray(s.dfrequency) * span
            out["static"] = np.asarray(s.dstatic) * span
            if self.spec.ke_mass == "full":
                out["ke"] = np.asarray(s.dkinetic_energy) * span[None]
        need = [k for k in ("freq", "static", "ke") if k not in out]
        if need or b0.extra.shape[1]:
            def fn(b):
                parts = {"freq": b.freq, "static": b.static, "ke": b.ke.reshape(len(b.ok), -1), "extra": b.extra}
                return np.concatenate([parts[k] for k in need + ["extra"]], axis=1)
            d, _ = self._central(np.asarray(u, float), fn)
            col = 0
            nd = self.nd
            for k in need:
                width = nd * nd if k == "ke" else nd
                block = d[col:col + width]
                out[k] = block.reshape(nd, nd, -1) if k == "ke" else block
                col += width
            out["extra"] = d[col:]
        else:
            out["extra"] = np.zeros((0, self.p))
        return out

    def row_jacobian(self, b0: _Batch, jac: dict) -> np.ndarray:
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
            else:
                f = b0.freq[0, -1]
                out[r] = -row.factor / (self._isolation * f * f) * jac["freq"][-1]
        return out

    def objective_parts(self, b0: _Batch, jac: dict | None):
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
        return "epigraph", b0.extra[0], None if jac is None else jac["extra"]  # idle force, robust KE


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


def _diagonal_ke(arrays: SystemArrays, vectors) -> np.ndarray:
    """(N, modes, DOF) percent: KE shares with the diagonal of M only (never negative)."""
    n, nb = arrays.mass.shape
    md = np.empty((n, nb, 6))
    md[:, :, :3] = arrays.mass[:, :, None]
    md[:, :, 3:] = np.diagonal(arrays.inertia, axis1=-2, axis2=-1)
    md = md.reshape(n, -1)
    num = vectors ** 2 * md[:, :, None]  # (N, dof, mode)
    with np.errstate(invalid="ignore", divide="ignore"):
        return 100.0 * np.swapaxes(num / num.sum(axis=1, keepdims=True), 1, 2)


def _gradient_note(spec: DesignSpec) -> str:
    """Which derivatives the polish takes from where (for the report)."""
    fd = []
    if spec.ke_mass == "diagonal":
        fd.append("the diagonal-mass KE shares")
    if spec.objective.name in ("torque_roll_axis_misalignment_deg", "idle_mount_force",
                               "robust_min_dominant_kinetic_energy_percent"):
        fd.append(spec.objective.name)
    return "analytic" + (f"; central differences for {' and '.join(fd)}" if fd else "")


# --------------------------------------------------------------------------- results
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
    spec: DesignSpec = None
    method: str = "auto"
    seed: int = 0
    optimum: DesignEvaluation = None
    projected: tuple = ()  # (name, input value, start value) of the entries moved into their bounds
    gradients: str = ""    # "analytic" or "finite differences"


def _describe(problem: _Problem, b: _Batch) -> DesignEvaluation:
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
            v = np.abs(b.static[0]) * (problem._static_scale[ci] * c.gravity / problem.system.gravity)
        elif q == "frequency_gap_hz":
            v = np.diff(b.freq[0])
        else:
            from engsim.analysis.frf import firing_frequency_hz
            v = np.array([firing_frequency_hz(c.idle_rpm, c.cylinders) / (problem._isolation * b.freq[0, -1])])
        misses = []
        for j in range(n):
            lo, hi, x = c.lower[j], c.upper[j], float(v[j])
            sc = _entry_scale(q, lo, hi)
            if not np.isfinite(x):
                misses.append((c.labels[j], x, "min" if math.isfinite(lo) else "max", lo if math.isfinite(lo) else hi,
                               math.inf))
            elif x < lo - FEASIBILITY_RTOL * sc:
                misses.append((c.labels[j], x, "min", lo, lo - x))
            elif x > hi + FEASIBILITY_RTOL * sc:
                misses.append((c.labels[j], x, "max", hi, x - hi))
        results.append(ConstraintResult(quantity=q, by=c.by, labels=c.labels, values=tuple(float(x) for x in v),
                                        min=c.lower, max=c.upper, satisfied=not misses, misses=tuple(misses)))
    arr = problem.ps.to_arrays(problem.to_v(b.U))
    variables = {}
    for var in spec.variables:
        slots = resolve(var.name, arr.layout)
        x = [float(getattr(arr, s.field)[(0, s.owner) + s.index]) / UNIT_FACTORS[spec.units][s.kind] for s in slots]
        variables[var.name] = x[0] if len(x) == 1 and var.entries == (var.name,) else x
    feasible = bool(b.ok[0]) and all(r.satisfied for r in results) and bool(np.all(viol <= FEASIBILITY_RTOL))
    labels = spec.dof_labels or _labels(problem.system)
    return DesignEvaluation(objective=float(b.objective[0]), feasible=feasible, variables=variables,
                            constraints=tuple(results), frequencies_hz=b.freq[0].copy(),
                            kinetic_energy_percent=b.ke[0].copy(),
                            pairing=tuple(labels[j] for j in b.pairing[0]) if b.ok[0] else (),
                            vector=problem.to_v(b.U[0]))


def evaluate(system: EngineSystem, spec: DesignSpec, design: EngineSystem | None = None) -> DesignEvaluation:
    """Every quantity of ``spec`` at ``design`` (default: ``system``, its values projected into the bounds)."""
    problem = _Problem(system, spec)
    u = problem.to_u(problem.ps.as_vector(design))
    return _describe(problem, problem.evaluate(u[None]))


# BLAS threads: engsim.util.blas (shared with the MuJoCo side's verify)
_openblas_controls = openblas_controls


# --------------------------------------------------------------------------- the optimizer
class _Tracker:
    """Keeps the best design by the feasibility rules, the history, and the progress callback."""

    def __init__(self, problem, progress):
        self.problem = problem
        self.progress = progress
        self.history = []
        self.best = None  # (key, u, batch)
        self.pairings = []  # the running best's pairing at every history point
        self.sign = 1.0 if problem.spec.objective.sense == "minimize" else -1.0

    def key(self, b: _Batch, vals):
        viol = self.problem.scaled_violation(vals)
        feas = bool(b.ok[0]) and bool(np.all(viol <= FEASIBILITY_RTOL))
        total = float(np.sum(viol)) if viol.size else 0.0
        obj = float(b.objective[0])
        return (0, self.sign * obj, 0.0) if feas and np.isfinite(obj) else (1, total, self.sign * obj), feas, \
            float(viol.max()) if viol.size else 0.0

    def offer(self, b: _Batch, phase, step, total):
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
            what = {"start": "start", "global": f"generation {step}", "polish": f"polish iteration {step}"}[phase]
            self.progress(step, total, f"{what}: objective {b.objective[0]:.6g} ({state})")
        return feas


def _global(problem: _Problem, u0, seed, tracker: _Tracker):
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
                cache[keys[i]] = (obj[j], total[j])
        got = [cache[k] for k in keys]
        return np.array([g[0] for g in got], float), np.array([g[1] for g in got], float)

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
    energies, misses = look(pop.T) if len(pop) else (np.zeros(0), np.zeros(0))
    return _distinct_starts(np.asarray(res.x, float), pop, energies, misses, settings.polish_starts)


def _distinct_starts(best, pop, energies, misses, k):
    """The DE's best and up to k - 1 further members, best first by the feasibility rules
    (feasible by objective, then infeasible by total miss), each at least
    POLISH_START_DISTANCE (max-norm, scaled variables) from the starts already taken."""
    starts = [best]
    order = np.lexsort((np.where(misses > 0, 0.0, energies), np.where(misses > 0, misses, -np.inf)))
    for i in order:
        if len(starts) >= k:
            break
        if not np.isfinite(energies[i]) and misses[i] == 0:
            continue
        if all(np.max(np.abs(pop[i] - s)) >= POLISH_START_DISTANCE for s in starts):
            starts.append(pop[i])
    return starts


def _polish(problem: _Problem, u0, tracker: _Tracker, analytic):
    """SLSQP from u0 on (u, [t]): constraints as constraints, the max/min objective as an epigraph."""
    from scipy.optimize import minimize
    settings = problem.spec.settings
    p = problem.p
    cache = {}

    def at(u):
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        key = u.tobytes()
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            cache[key] = {"b": problem.evaluate(u[None])}
        return cache[key], u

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

    b0 = at(u0)[0]["b"]
    if not b0.ok[0]:
        return None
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
    if _n_ineq():
        cons.append({"type": "ineq", "fun": ineq, "jac": ineq_jac})
    if eq.any():
        cons.append({"type": "eq", "fun": eqf, "jac": eq_jac})
    z0 = np.concatenate([u0, [float(np.min(vals0) if sense == "maximize" else np.max(vals0))]]) if epi else u0.copy()
    bounds = [(0.0, 1.0)] * p + ([(None, None)] if epi else [])
    step = [0]
    last = [None]
    total = settings.polish_iterations

    def callback(zk, *args):
        step[0] += 1
        u, _ = split(zk)
        last[0] = np.clip(u, 0.0, 1.0)
        tracker.offer(at(u)[0]["b"], "polish", step[0], total)

    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SLSQP notes on bounds; the tracker judges every iterate
        res = minimize(fun, z0, jac=True, method="SLSQP", bounds=bounds, constraints=cons, callback=callback,
                       options={"maxiter": max(total, 1), "ftol": 1e-10})
    u, _ = split(res.x)
    if step[0] == 0 or not np.array_equal(u, last[0]):  # the result is not the last iterate recorded
        tracker.offer(at(u)[0]["b"], "polish", step[0] + 1, total)
    return u


def optimize(system: EngineSystem, spec: DesignSpec, *, method: str = "auto", seed: int = 0,
             progress=None) -> OptimizationResult:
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
        Of the global phase; a run is reproducible for a given seed.
    progress : callable, optional
        ``progress(step, total, text)`` once per generation / iteration.

    Raises OptionError for an unknown method or a bad seed; ModelError when
    ``system`` does not have the layout the spec was read for.
    """
    if method not in METHODS:
        raise OptionError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        raise OptionError(f"seed must be an integer >= 0, got {seed!r}")
    t0 = time.perf_counter()
    import scipy.optimize  # noqa: F401  (scipy's OpenBLAS is loaded before its threads are limited)
    with limited_blas_threads(1):
        return _optimize(system, spec, method, int(seed), progress, t0)


def _optimize(system, spec, method, seed, progress, t0) -> OptimizationResult:
    problem = _Problem(system, spec)
    v_in = problem.ps.as_vector()
    v0 = np.clip(v_in, problem.lo, problem.hi)
    u0 = problem.to_u(v0)
    projected = tuple((n, float(a), float(b)) for n, a, b in zip(problem.ps.names, v_in, v0) if a != b)
    tracker = _Tracker(problem, progress)
    b_start = problem.evaluate(u0[None])
    tracker.offer(b_start, "start", 0, 0)
    start = _describe(problem, b_start)
    u = u0
    if method in ("auto", "global"):
        starts = _global(problem, u0, int(seed), tracker)
    if method in ("auto", "local") and spec.settings.polish_iterations > 0:
        for start_u in (starts if method == "auto" else [u0]):
            _polish(problem, start_u, tracker, True)
    best_b = tracker.best[2]
    best = _describe(problem, best_b)
    optimized = problem.ps.with_vector(best.vector)
    optimized = dataclasses.replace(optimized, title=_optimized_title(system.title))
    changed = len(set(tracker.pairings)) > 1
    return OptimizationResult(feasible=best.feasible, objective=best.objective, start=start,
                              variables=best.variables, constraints=best.constraints,
                              frequencies_hz=best.frequencies_hz, kinetic_energy_percent=best.kinetic_energy_percent,
                              evaluations=problem.evaluations, seconds=time.perf_counter() - t0,
                              history=tuple(tracker.history), pairing_changed=changed, system=optimized, spec=spec,
                              method=method, seed=int(seed), optimum=best, projected=projected,
                              gradients=_gradient_note(spec))


@dataclass(frozen=True)
class Robustness:
    """Share of the rate-tolerance corners and of a Monte Carlo sample that meet every constraint."""

    tolerance_percent: float
    corners: int
    all_corners: bool
    corners_meeting: int
    monte_carlo: int
    monte_carlo_meeting: int

    @property
    def corner_share(self) -> float:
        return self.corners_meeting / self.corners if self.corners else float("nan")

    @property
    def monte_carlo_share(self) -> float:
        return self.monte_carlo_meeting / self.monte_carlo if self.monte_carlo else float("nan")

    def to_dict(self) -> dict:
        return {"tolerance_percent": self.tolerance_percent, "corners": self.corners,
                "all_corners": self.all_corners, "corners_meeting_constraints": self.corners_meeting,
                "corner_share": self.corner_share, "monte_carlo": self.monte_carlo,
                "monte_carlo_meeting_constraints": self.monte_carlo_meeting,
                "monte_carlo_share": self.monte_carlo_share}


def robustness(system: EngineSystem, spec: DesignSpec, design: EngineSystem, tolerance_percent: float, *,
               seed: int = 0, samples: int = TOLERANCE_MONTE_CARLO) -> Robustness:
    """Evaluate ``design`` with every mount rate off by +-``tolerance_percent``: over the corners
    (all 2^n for n <= MAX_ALL_CORNERS_RATES rates, else a seeded sample of TOLERANCE_CORNER_SAMPLE)
    and a seeded uniform Monte Carlo sample of ``samples``; the share meeting every constraint."""
    if not (_number(tolerance_percent) and 0 < tolerance_percent < 100):
        raise OptionError(f"rate tolerance must be a percentage in (0, 100), got {tolerance_percent!r}")
    if not (isinstance(samples, int) and not isinstance(samples, bool) and samples >= 0):
        raise OptionError(f"samples must be an integer >= 0, got {samples!r}")
    problem = _Problem(system, spec)
    m = len(design.mounts)
    every = 3 * m <= MAX_ALL_CORNERS_RATES
    corners = rate_corners(m, tolerance_percent, "all" if every else TOLERANCE_CORNER_SAMPLE, seed=seed)[1:]
    rng = np.random.default_rng(seed)
    mc = 1 + tolerance_percent / 100.0 * rng.uniform(-1.0, 1.0, size=(samples, m, 3))
    base = SystemArrays.from_system(design)
    counts = []
    for factors in (corners, mc):
        if not len(factors):
            counts.append(0)
            continue
        arr = base.take(np.zeros(len(factors), dtype=int))
        arr.rates = arr.rates * factors
        b = problem.evaluate_arrays(arr, extras=False)
        counts.append(int(np.sum(b.ok & problem.feasible(problem.row_values(b)))))
    return Robustness(tolerance_percent=float(tolerance_percent), corners=len(corners), all_corners=every,
                      corners_meeting=counts[0], monte_carlo=len(mc), monte_carlo_meeting=counts[1])


def _optimized_title(title: str) -> str:
    suffix = " (optimized by engsim optimize)"
    return title if title.endswith(suffix) else f"{title}{suffix}"
