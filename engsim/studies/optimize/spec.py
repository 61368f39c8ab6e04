"""The design problem as objects: :class:`Constraint`, :class:`Objective`, :class:`DesignSpec`, ...

Each object is one table of the design file (:mod:`engsim.studies.optimize`'s
docstring shows them), with the file's keys as keywords::

    spec = DesignSpec(
        variables=[Variable("mount1.rates", min=[1e5, 5e4, 5e4], max=[4e5, 2e5, 2e5]),
                   Variable("mount2.rates", same_as="mount1.rates")],
        constraints=[Constraint("frequency_hz", by="dominant_dof", min=[5, 5, 5, 5, 5, 5])],
        objective=Objective(maximize="min_dominant_kinetic_energy_percent"))

Each constructor checks what it can without a model (types, which keys go
together, known quantities and objectives, inverted bounds) with the design
file's rules and messages, raising :class:`~engsim.errors.ModelError` with the
key as its field (``min``; ``variables[1].min`` from :class:`DesignSpec`).
What needs the model (the parameter names, the vector lengths, the links)
is checked when a system is given (:func:`engsim.studies.optimize.binding.resolve_design`,
which :func:`~engsim.studies.optimize.optimize` calls).
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass, field

from engsim.errors import ModelError, OptionError
from engsim.parameters import UNIT_FACTORS, Variable
from engsim.parameters.variables import is_number

__all__ = ["Variable", "Constraint", "Objective", "OptimizerSettings", "DesignSpec", "QUANTITIES", "OBJECTIVES",
           "METHODS", "OPTIMIZER_LIMITS", "EFFORTS", "DEFAULT_EFFORT", "DEFAULT_CORNERS", "MAX_ALL_CORNERS_RATES",
           "KE_MASS", "FORCED_KEYS",
           "constraint_key_error", "forced_quantity", "objective_key_error", "free_labels", "check_ke_mass",
           "idle_keys"]

#: Constraint quantities and the keys each takes besides ``quantity``.
QUANTITIES = {
    "frequency_hz": ("by", "min", "max"),
    "dominant_kinetic_energy_percent": ("by", "min", "max"),
    "static_deflection": ("ratio", "gravity", "min", "max"),
    "frequency_gap_hz": ("min", "max"),
    "idle_isolation_margin": ("idle_rpm", "cylinders", "min", "max"),
    # forced-response quantities (engsim.studies.optimize.forced): one value each, N or Hz
    "transmitted_force_n": ("mount", "frequencies_hz", "excite", "min", "max"),
    "loss_peak_hz": ("mount", "axis", "min", "max"),
    "max_order_mount_force_n": ("orders", "rpm", "mount", "min", "max"),
}
#: The keys of a forced-response quantity (in a constraint or the objective).
FORCED_KEYS = ("mount", "frequencies_hz", "excite", "axis", "orders", "rpm")
#: Objectives: name -> (sense, further keys of the [objective] table).
OBJECTIVES = {
    "min_dominant_kinetic_energy_percent": ("maximize", ()),
    "sum_squared_kinetic_energy_deficit": ("minimize", ()),
    "torque_roll_axis_misalignment_deg": ("minimize", ("crank_axis",)),
    "idle_mount_force": ("minimize", ("idle_rpm", "cylinders", "torque_amplitude", "harmonics", "damping")),
    "robust_min_dominant_kinetic_energy_percent": ("maximize", ("rate_tolerance_percent", "corners")),
    "transmitted_force_n": ("minimize", ("mount", "frequencies_hz", "excite")),
    "max_order_mount_force_n": ("minimize", ("orders", "rpm", "mount")),
}
METHODS = ("auto", "local", "global")
#: The kinetic-energy conventions (``ke_mass``) and what each means.
KE_MASS = ("full", "diagonal")
#: Rate corners of the robust objective: a seeded sample of this many (plus the nominal design)
#: unless the design says ``corners = "all"`` (2^n, for n <= MAX_ALL_CORNERS_RATES rates).
DEFAULT_CORNERS = 64
MAX_ALL_CORNERS_RATES = 12
#: Largest values of the ``[optimizer]`` settings.  The population (members per free variable; scipy's
#: default 15) is allocated at once, population x variables x variables doubles: 1,000 members per
#: variable of 27 variables is 27,000 designs (one kernel call per generation, about 0.1 s); the others
#: bound the run (progress shows every generation).
OPTIMIZER_LIMITS = {"generations": 100_000, "population": 1_000, "polish_iterations": 100_000, "polish_starts": 100}
#: The least value of each setting.
_OPTIMIZER_LEAST = {"generations": 1, "population": 5, "polish_iterations": 0, "polish_starts": 1}
#: The ``effort`` presets: the defaults of the ``[optimizer]`` settings, how many iterations the short
#: polish from every start takes (``screen_iterations``), how many of those (distinct, best first) are
#: polished on (``finalists``) and by how many iterations (``finalist_iterations``; then the best of them
#: on to ``polish_iterations`` in all).
EFFORTS = {
    "quick": dict(generations=1, population=20, polish_iterations=200, polish_starts=6, screen_iterations=8,
                  finalists=1, finalist_iterations=40),
    "normal": dict(generations=1, population=40, polish_iterations=200, polish_starts=40, screen_iterations=10,
                   finalists=5, finalist_iterations=30),
    "thorough": dict(generations=30, population=40, polish_iterations=200, polish_starts=40, screen_iterations=12,
                     finalists=8, finalist_iterations=40),
}
DEFAULT_EFFORT = "normal"
_FORCED = ("transmitted_force_n", "loss_peak_hz", "max_order_mount_force_n")


def _shown(value):
    return list(value) if isinstance(value, tuple) else value


def _frozen(value):
    """A list (or numpy array) kept as a tuple, a numpy scalar as its Python number, anything else as given."""
    if hasattr(value, "tolist") and not isinstance(value, (list, tuple)):
        value = value.tolist()
    return tuple(value) if isinstance(value, list) else value


def _given(obj, names) -> list:
    """The names among ``names`` whose attribute of ``obj`` is set (not None)."""
    return [n for n in names if getattr(obj, n) is not None]


def idle_keys(rpm, cylinders) -> dict:
    """``idle_rpm`` and ``cylinders`` of a four-stroke engine at idle, checked (ModelError with the key's field)."""
    from engsim.analysis.frf import firing_frequency_hz
    for key, v in (("idle_rpm", rpm), ("cylinders", cylinders)):
        if v is None:
            raise ModelError(f"missing {key}", field=key, hint="idle_rpm (1/min) and cylinders of the four-stroke "
                                                               "engine")
    if isinstance(rpm, bool) or isinstance(cylinders, bool) or not isinstance(cylinders, int):
        raise ModelError(f"cylinders must be a positive integer, got {cylinders!r}", field="cylinders")
    try:
        firing_frequency_hz(rpm, cylinders)
    except OptionError as exc:
        raise ModelError(str(exc), field="idle_rpm" if "rpm" in str(exc) else "cylinders") from None
    return dict(idle_rpm=float(rpm), cylinders=int(cylinders))


def forced_quantity(obj):
    """The :class:`~engsim.studies.optimize.forced.ForcedQuantity` of a constraint or objective whose
    quantity is a forced-response one (None otherwise); ModelError with the key's field."""
    from engsim.studies.optimize.forced import FORCED_QUANTITIES, ForcedQuantity
    name = obj.quantity if isinstance(obj, Constraint) else obj.name
    if name not in FORCED_QUANTITIES:
        return None
    keys = FORCED_KEYS if isinstance(obj, Constraint) else tuple(k for k in FORCED_KEYS if k != "axis")
    return ForcedQuantity(name, **{k: getattr(obj, k) for k in keys if getattr(obj, k) is not None})


def constraint_key_error(quantity: str, key: str) -> ModelError:
    """The refusal of a key that ``quantity`` does not take."""
    return ModelError(f"unknown key {key!r} for {quantity}", field=key,
                      hint=f"{quantity} takes {', '.join(QUANTITIES[quantity])}")


def objective_key_error(name: str, key: str) -> ModelError:
    """The refusal of a key that the objective ``name`` does not take."""
    keys = OBJECTIVES[name][1]
    return ModelError(f"unknown key {key!r} for {name}", field=key,
                      hint=f"{name} takes {', '.join(keys)}" if keys else f"{name} takes no further keys")


def check_ke_mass(value) -> str:
    """``value`` if it is a kinetic-energy convention of :data:`KE_MASS` (ModelError, field ``ke_mass``, if not)."""
    if value not in KE_MASS:
        raise ModelError(f"ke_mass must be \"full\" or \"diagonal\", got {value!r}", field="ke_mass",
                         hint="full: the whole mass matrix (default); diagonal: its diagonal only")
    return value


def free_labels(quantity: str, by: str, count: int):
    """The labels of the first ``count`` entries of a constraint where the model does not change them
    (modes, pairs of modes, the margin); None for the per-DOF ones (their labels name the bodies)."""
    if quantity in ("frequency_hz", "dominant_kinetic_energy_percent") and by != "dominant_dof":
        return tuple(f"mode {k + 1}" for k in range(count))
    if quantity == "frequency_gap_hz":
        return tuple(f"modes {k + 1}-{k + 2}" for k in range(count))
    if quantity == "idle_isolation_margin":
        return ("margin",)
    return None


@dataclass(frozen=True)
class Constraint:
    """What must hold: a ``quantity`` of every mode (or DOF) within ``min``/``max``.

    Parameters
    ----------
    quantity : str
        One of :data:`QUANTITIES`: ``frequency_hz``, ``dominant_kinetic_energy_percent``,
        ``static_deflection``, ``frequency_gap_hz``, ``idle_isolation_margin``.
    by : ``"mode"`` or ``"dominant_dof"``
        Of the frequency and KE quantities: entries in ascending mode order (default) or one per DOF.
    min, max : float or list of float
        SI bounds (Hz, percent, m and rad): one number for every entry, or one per entry
        (``static_deflection``: one per DOF, always a list); at least one of the two.
    ratio, gravity : float
        Of ``static_deflection``: the dynamic/static ratio (default: the input's, else 1.4; a mount's own
        always wins) and the gravity (default: the system's).
    idle_rpm, cylinders : float, int
        Of ``idle_isolation_margin``: the idle speed (1/min) and cylinders of the four-stroke engine.
    mount, frequencies_hz, excite, axis, orders, rpm
        Of the forced-response quantities ``transmitted_force_n``, ``loss_peak_hz`` and
        ``max_order_mount_force_n`` (:mod:`engsim.studies.optimize.forced`): one value each.

    Raises
    ------
    ModelError
        What is wrong without a model (the key as field).
    """

    quantity: str
    _: KW_ONLY
    by: str | None = None
    min: float | tuple | None = None
    max: float | tuple | None = None
    ratio: float | None = None
    gravity: float | None = None
    idle_rpm: float | None = None
    cylinders: int | None = None
    mount: str | None = None
    frequencies_hz: tuple | None = None
    excite: str | None = None
    axis: str | None = None
    orders: tuple | None = None
    rpm: tuple | None = None
    #: the line of its table in a file (for messages; not part of the value)
    line: int | None = field(default=None, compare=False, repr=False)

    _KEYS = ("by", "min", "max", "ratio", "gravity", "idle_rpm", "cylinders") + FORCED_KEYS

    def __post_init__(self):
        for side in ("min", "max"):
            object.__setattr__(self, side, _frozen(getattr(self, side)))
        q = self.quantity
        if not isinstance(q, str) or q not in QUANTITIES:
            raise ModelError(f"unknown quantity {q!r}" if q is not None else "missing quantity", field="quantity",
                             hint=f"quantities: {', '.join(QUANTITIES)}")
        bad = sorted(set(_given(self, self._KEYS)) - set(QUANTITIES[q]))
        if bad:
            raise constraint_key_error(q, bad[0])
        if self.min is None and self.max is None:
            raise ModelError(f"{q}: give min and/or max", field="min")
        if self.by is not None and self.by not in ("mode", "dominant_dof"):
            raise ModelError(f"by must be \"mode\" or \"dominant_dof\", got {self.by!r}", field="by",
                             hint="mode: ascending frequency order; dominant_dof: one entry per DOF")
        self._check_bounds()
        if q == "static_deflection":
            self._check_static()
        if q == "idle_isolation_margin":
            idle_keys(self.idle_rpm, self.cylinders)
        for k in ("frequencies_hz", "orders", "rpm"):
            object.__setattr__(self, k, _frozen(getattr(self, k)))
        forced_quantity(self)

    def _check_bounds(self):
        q, by = self.quantity, self.by or "mode"
        per_dof = q == "static_deflection" or by == "dominant_dof"
        what = ("one per DOF, m and rad" if q == "static_deflection" else "one per DOF" if per_dof
                else "one per mode" if q != "frequency_gap_hz" else "one per pair of neighbouring modes")
        if q in ("idle_isolation_margin",) + _FORCED:
            what = "one number"
        vals = {}
        for side in ("min", "max"):
            v = getattr(self, side)
            if v is None:
                continue
            listed = list(v) if isinstance(v, tuple) else [v]
            if not all(is_number(x) for x in listed):
                raise ModelError(f"{q}: {side} must be numbers, got {_shown(v)!r}", field=side, hint=what)
            vals[side] = listed
        if len(vals) < 2:
            return
        lo, hi = vals["min"], vals["max"]
        n = max(len(lo), len(hi))
        if not (len(lo) in (1, n) and len(hi) in (1, n)):
            return  # the lengths are checked with the model
        labels = free_labels(q, by, n)
        if labels is None:
            return  # per-DOF labels name the bodies: checked with the model
        for k, lab in enumerate(labels):
            a, b = lo[k if len(lo) > 1 else 0], hi[k if len(hi) > 1 else 0]
            if a > b:
                raise ModelError(f"inverted bound for {q} {lab}: min {a:g} > max {b:g}", field="min",
                                 hint="swap min and max")

    def _check_static(self):
        bounds = [x for v in (self.min, self.max) if v is not None
                  for x in (list(v) if isinstance(v, tuple) else [v])]
        if any(x < 0 for x in bounds if math.isfinite(x)):
            raise ModelError("static_deflection bounds the magnitude |x|: min and max must be >= 0", field="max")
        r = self.ratio
        if r is not None and not (is_number(r) and math.isfinite(r) and r > 0):
            raise ModelError(f"ratio must be a positive number, got {r!r}", field="ratio")
        g = self.gravity
        if g is not None and not (is_number(g) and math.isfinite(g) and g > 0):
            raise ModelError(f"gravity must be a positive number (m/s^2), got {g!r}", field="gravity")


@dataclass(frozen=True)
class Objective:
    """What to optimize: exactly one of ``maximize=`` / ``minimize=`` an objective of :data:`OBJECTIVES`.

    Parameters
    ----------
    maximize, minimize : str
        The objective's name; its sense must be the objective's own (``min_dominant_kinetic_energy_percent``
        is maximized, ``idle_mount_force`` minimized, ...).
    crank_axis : str
        Of ``torque_roll_axis_misalignment_deg``: ``"x"``, ``"y"``, ``"z"`` or ``"a,b,c"`` (default: the
        input's crank axis).
    idle_rpm, cylinders, torque_amplitude, harmonics, damping
        Of ``idle_mount_force``: the idle speed (1/min), the cylinders, the torque (N*m, one number or one per
        harmonic), the harmonics (default 3, or as many as amplitudes) and the damping model (default both).
    rate_tolerance_percent, corners
        Of ``robust_min_dominant_kinetic_energy_percent``: every rate +- this percentage, over ``corners``
        corners (a seeded sample size, default 64, or ``"all"``).
    mount, frequencies_hz, excite, orders, rpm
        Of the forced-response objectives ``transmitted_force_n`` and ``max_order_mount_force_n``
        (:mod:`engsim.studies.optimize.forced`), minimized.

    Raises
    ------
    ModelError
        What is wrong without a model (the key as field; none for a missing or doubled sense).
    """

    _: KW_ONLY
    maximize: str | None = None
    minimize: str | None = None
    crank_axis: str | None = None
    idle_rpm: float | None = None
    cylinders: int | None = None
    torque_amplitude: float | tuple | None = None
    harmonics: int | None = None
    damping: str | None = None
    rate_tolerance_percent: float | None = None
    corners: int | str | None = None
    mount: str | None = None
    frequencies_hz: tuple | None = None
    excite: str | None = None
    orders: tuple | None = None
    rpm: tuple | None = None

    _KEYS = ("crank_axis", "idle_rpm", "cylinders", "torque_amplitude", "harmonics", "damping",
             "rate_tolerance_percent", "corners") + tuple(k for k in FORCED_KEYS if k != "axis")

    def __post_init__(self):
        object.__setattr__(self, "torque_amplitude", _frozen(self.torque_amplitude))
        senses = _given(self, ("maximize", "minimize"))
        if len(senses) != 1:
            raise ModelError("give exactly one of maximize or minimize", field=None)
        sense = senses[0]
        name = getattr(self, sense)
        if not isinstance(name, str) or name not in OBJECTIVES:
            raise ModelError(f"unknown objective {name!r}", field=sense, hint=f"objectives: {', '.join(OBJECTIVES)}")
        want, keys = OBJECTIVES[name]
        if sense != want:
            raise ModelError(f"{name} is {want}d, not {sense}d", field=sense, hint=f"write {want} = \"{name}\"")
        bad = sorted(set(_given(self, self._KEYS)) - set(keys))
        if bad:
            raise objective_key_error(name, bad[0])
        if name == "idle_mount_force":
            self._check_idle()
        if name == "torque_roll_axis_misalignment_deg" and self.crank_axis is not None:
            self.axis()
        if name == "robust_min_dominant_kinetic_energy_percent":
            self._check_robust()
        for k in ("frequencies_hz", "orders", "rpm"):
            object.__setattr__(self, k, _frozen(getattr(self, k)))
        forced_quantity(self)

    @property
    def name(self) -> str:
        """The objective's name."""
        return self.maximize if self.maximize is not None else self.minimize

    @property
    def sense(self) -> str:
        """``"maximize"`` or ``"minimize"``."""
        return "maximize" if self.maximize is not None else "minimize"

    def axis(self):
        """The crank axis given (a unit (3,) array), or None for the input's."""
        from engsim.analysis.frf import parse_axis
        text = self.crank_axis
        if text is None:
            return None
        if not isinstance(text, str):
            raise ModelError(f"crank_axis must be text such as \"y\", got {text!r}", field="crank_axis")
        try:
            return parse_axis(text, "crank_axis")
        except (OptionError, ModelError) as exc:
            raise ModelError(str(exc), field="crank_axis", hint="x, y, z or 'a,b,c'") from None

    def idle_options(self) -> dict:
        """The keyword values of ``idle_mount_force``, checked and completed (amplitudes one per harmonic)."""
        from engsim.analysis.frf import DAMPING_MODELS
        out = idle_keys(self.idle_rpm, self.cylinders)
        amp = self.torque_amplitude
        if amp is None:
            raise ModelError("idle_mount_force needs torque_amplitude (N*m, one number or one per harmonic)",
                             field="torque_amplitude")
        many = isinstance(amp, tuple)
        amps = list(amp) if many else [amp]
        if not amps or not all(is_number(a) and math.isfinite(a) and a >= 0 for a in amps):
            raise ModelError(f"torque_amplitude must be numbers >= 0 (N*m), got {_shown(amp)!r}",
                             field="torque_amplitude")
        harm = self.harmonics if self.harmonics is not None else len(amps) if many else 3
        if not (isinstance(harm, int) and not isinstance(harm, bool) and harm >= 1):
            raise ModelError(f"harmonics must be a positive integer, got {harm!r}", field="harmonics")
        if many and len(amps) != harm:
            raise ModelError(f"torque_amplitude has {len(amps)} values for {harm} harmonics", field="torque_amplitude",
                             hint="one number for every harmonic, or one per harmonic")
        damping = self.damping if self.damping is not None else "both"
        if damping not in DAMPING_MODELS:
            raise ModelError(f"unknown damping {damping!r}", field="damping", hint=f"use {', '.join(DAMPING_MODELS)}")
        out.update(torque_amplitude=tuple(float(a) for a in amps) * (1 if many else harm), harmonics=harm,
                   damping=damping)
        return out

    def _check_idle(self):
        self.idle_options()

    def _check_robust(self):
        tol = self.rate_tolerance_percent
        if not (is_number(tol) and 0 < tol < 100):
            raise ModelError(f"rate_tolerance_percent must be a percentage in (0, 100), got {tol!r}",
                             field="rate_tolerance_percent",
                             hint="e.g. rate_tolerance_percent = 10 (every rate +-10 %)")
        corners = self.corners
        if corners is not None and corners != "all" and not (
                isinstance(corners, int) and not isinstance(corners, bool) and corners >= 1):
            raise ModelError(f"corners must be \"all\" or a positive integer, got {corners!r}", field="corners")


@dataclass(frozen=True)
class OptimizerSettings:
    """How long the optimizer searches (the ``[optimizer]`` table).

    Parameters
    ----------
    effort : str
        One of :data:`EFFORTS` (``"quick"``, ``"normal"``, ``"thorough"``; default ``"normal"``): the
        defaults of the other settings and how many short polishes go on to the full polish.
    generations : int
        Of the differential evolution (global phase); default the effort's.
    population : int
        Members per free variable; default the effort's.
    polish_iterations : int
        Of each SLSQP polish (local phase); default 200.
    polish_starts : int
        The DE's best and further distinct members as polish starts; default the effort's.

    Raises
    ------
    ModelError
        An unknown effort, or a setting that is not an integer within :data:`OPTIMIZER_LIMITS` (the key
        as field).

    Notes
    -----
    A setting given explicitly wins over the effort's; :meth:`with_effort` keeps them.
    """

    effort: str = DEFAULT_EFFORT
    generations: int | None = None
    population: int | None = None
    polish_iterations: int | None = None
    polish_starts: int | None = None
    #: the settings given explicitly (not from the effort; not part of the value)
    explicit: tuple = field(default=(), init=False, compare=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.effort, str) or self.effort not in EFFORTS:
            raise ModelError(f"effort must be one of {', '.join(EFFORTS)}, got {self.effort!r}", field="effort",
                             hint="quick: a short search; normal: the default; thorough: more starts and generations")
        preset = EFFORTS[self.effort]
        object.__setattr__(self, "explicit", tuple(k for k in _OPTIMIZER_LEAST if getattr(self, k) is not None))
        for key, least in _OPTIMIZER_LEAST.items():
            v = getattr(self, key)
            if v is None:
                object.__setattr__(self, key, preset[key])
                continue
            most = OPTIMIZER_LIMITS[key]
            if not (isinstance(v, int) and not isinstance(v, bool) and least <= v <= most):
                raise ModelError(f"{key} must be an integer from {least} to {most:,} (engsim.studies.optimize."
                                 f"OPTIMIZER_LIMITS), got {v!r}", field=key,
                                 hint="give a smaller value" + (" (the population, members per free variable, is "
                                                                "allocated at once; scipy's default is 15)"
                                                                if key == "population" else ""))

    @property
    def finalists(self) -> int:
        """How many of the short polishes (distinct ends, best first) are polished on."""
        return EFFORTS[self.effort]["finalists"]

    @property
    def finalist_iterations(self) -> int:
        """The iterations by which each finalist is polished on (then the best of them to the end)."""
        return EFFORTS[self.effort]["finalist_iterations"]

    @property
    def screen_iterations(self) -> int:
        """The iterations of the short polish from every start."""
        return EFFORTS[self.effort]["screen_iterations"]

    def with_effort(self, effort: str) -> "OptimizerSettings":
        """These settings at another effort, the explicitly given ones kept."""
        return OptimizerSettings(effort=effort, **{k: getattr(self, k) for k in self.explicit})


@dataclass(frozen=True)
class DesignSpec:
    """A design problem: what may change, what must hold, what to optimize (a design file as an object).

    Parameters
    ----------
    variables : sequence of Variable
        At least one free.
    constraints : sequence of Constraint
    objective : Objective
    ke_mass : ``"full"`` or ``"diagonal"``
        The kinetic-energy convention of every KE quantity: the whole mass matrix, or its diagonal.
    settings : OptimizerSettings
    effort : str, optional
        ``"quick"``, ``"normal"`` or ``"thorough"``: shorthand for ``settings`` at that effort (its
        explicitly given settings kept; :meth:`OptimizerSettings.with_effort`).
    units : ``"SI"`` or ``"mm"``
        The units of the variables' bounds (those of the input file).
    path : str
        The design file it was read from (``""``: built in Python; not part of the value).

    Notes
    -----
    Valid for systems of one layout: :func:`engsim.studies.optimize.binding.resolve_design` checks it
    against a system.
    """

    variables: tuple
    _: KW_ONLY
    constraints: tuple = ()
    objective: Objective
    ke_mass: str = "full"
    settings: OptimizerSettings = field(default_factory=OptimizerSettings)
    effort: str | None = field(default=None, compare=False)
    units: str = "SI"
    path: str = field(default="", compare=False)
    #: the input's crank train (engsim.model.crank_train.CrankTrain), for ``max_order_mount_force_n``
    #: (not a key of the design file: the input file's ``[crank_train]``)
    crank_train: object = field(default=None, compare=False)

    def __post_init__(self):
        variables = self.variables
        if isinstance(variables, Variable) or not isinstance(variables, (list, tuple)) or not variables:
            raise ModelError("no [[variables]]: nothing may change", field="variables",
                             hint="add [[variables]] tables with name, min and max")
        object.__setattr__(self, "variables", tuple(variables))
        for i, v in enumerate(self.variables):
            if not isinstance(v, Variable):
                raise ModelError(f"expected a Variable, got {type(v).__name__}", field=f"variables[{i}]",
                                 hint="Variable(\"mount1.rates\", min=..., max=...)")
        if not any(not v.linked for v in self.variables):
            raise ModelError("every variable is linked: nothing is free to change", field="variables",
                             hint="give at least one variable min and max")
        if isinstance(self.constraints, Constraint) or not isinstance(self.constraints, (list, tuple)):
            raise ModelError("constraints must be [[constraints]] tables", field="constraints",
                             hint="a list of Constraint")
        object.__setattr__(self, "constraints", tuple(self.constraints))
        for i, c in enumerate(self.constraints):
            if not isinstance(c, Constraint):
                raise ModelError(f"expected a Constraint, got {type(c).__name__}", field=f"constraints[{i}]",
                                 hint="Constraint(\"frequency_hz\", min=..., max=...)")
        if not isinstance(self.objective, Objective):
            raise ModelError("missing [objective]", field="objective",
                             hint=f"e.g. Objective(maximize=\"min_dominant_kinetic_energy_percent\"); objectives: "
                                  f"{', '.join(OBJECTIVES)}")
        check_ke_mass(self.ke_mass)
        if not isinstance(self.settings, OptimizerSettings):
            raise ModelError(f"settings must be an OptimizerSettings, got {type(self.settings).__name__}",
                             field="settings")
        if self.effort is not None:
            if not isinstance(self.effort, str) or self.effort not in EFFORTS:
                raise ModelError(f"effort must be one of {', '.join(EFFORTS)}, got {self.effort!r}", field="effort")
            object.__setattr__(self, "settings", self.settings.with_effort(self.effort))
        if self.units not in UNIT_FACTORS:
            raise ModelError(f"unknown unit system {self.units!r}", field="units",
                             hint=f"use {', '.join(UNIT_FACTORS)}")

    @property
    def free(self) -> tuple:
        """The free variables."""
        return tuple(v for v in self.variables if not v.linked)

    @property
    def links(self) -> tuple:
        """The linked variables."""
        return tuple(v for v in self.variables if v.linked)
