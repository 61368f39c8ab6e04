"""Design studies: a base system plus a DOE (full factorial or Latin hypercube)
over named parameters and/or a Monte Carlo tolerance study.

Study file (TOML)::

    base = "engine.toml"          # relative to the study file; or: example = "v6-diesel"
    name = "mount rate study"

    [doe]                         # optional
    type = "full-factorial"       # or "latin-hypercube" (then: samples = 50, seed = 1)
    [[doe.parameters]]
    name = "mount1.rates.compression"
    values = [180000.0, 223667.0, 260000.0]      # levels, absolute, in the base file's units
    [[doe.parameters]]
    name = "mount3.position.z"
    range = [0.40, 0.46]                          # latin hypercube: uniform in the range
    # or scale = [0.9, 1.1] (factors on the base value; levels or range)

    [monte_carlo]                 # optional; applied on top of every DOE point
    samples = 1000
    seed = 42
    distribution = "normal"       # or "uniform"
    rate_tolerance_percent = 15   # every mount rate; uniform: +-15 %; normal: 15 % = 3 sigma
    sigma_level = 3
    [[monte_carlo.parameters]]    # optional: tolerances of named parameters instead
    name = "engine.mass"
    tolerance_percent = 5

    [targets]                     # optional: share of cases meeting them is reported
    min_dominant_ke_percent = 80
    frequency_band_hz = [4.0, 20.0]

    [[quantities]]                # optional: forced-response quantities each case reports
    quantity = "transmitted_force_n"   # or loss_peak_hz (mount, axis), max_order_mount_force_n (rpm, ...)
    mount = "mount1"              # the keys of an optimization's constraint (engsim.studies.optimize.spec)
    frequencies_hz = [7.5, 12.0]
    excite = "torque:y"

Parameter names are those of :mod:`engsim.parameters` (``engine.mass``,
``engine.inertia.xy``, ``mount1.rates.compression``, ``mount1.rates``,
``mount3.position.z``, ``mount2.angles_deg.y``, ``cradle.cg.z``, ...),
values in the units of the base file; ``mount1.dynamic.compression.m_f`` (a parameter of a mount's dynamic
model) too, in a study that reports ``[[quantities]]`` (those parameters do not move the modes): such a
study's cases are models of their own (:meth:`Study.system`), run case by case by a batch
(:attr:`Study.per_case`).  A vector name sets all its entries
(one value for all, or one list per level).  A study written with a name of
the former vocabulary (``mass``, ``mount1.rate.compression``, ``angle.y``)
is rejected with a message naming the new one.

The file's tables are objects that a script builds without a file:
:class:`LevelParameter` and :class:`DesignOfExperiments` (``[doe]``),
:class:`ToleranceParameter` and :class:`MonteCarlo` (``[monte_carlo]``),
:class:`Targets` (``[targets]``); :func:`build_study` makes the cases on a base
system.  Each object checks itself on construction (the rules and messages of
the file, a :class:`~engsim.errors.ModelError` naming the field: ``samples``,
``parameters[1].values``); :func:`build_study` checks what needs the base (the
names, the width of per-level vectors, physical cases, the case count).
:func:`read_study` parses the file, builds these objects and re-raises their
errors as an :class:`~engsim.errors.InputError` located at the line of the key.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engsim.analysis.kernel import SystemArrays, check_physical
from engsim.errors import InputError, ModelError
from engsim.model.system import EngineSystem
from engsim.parameters import ParameterSet, resolve, scalar_names

__all__ = ["Study", "read_study", "build_study", "quantity_columns", "LevelParameter", "DesignOfExperiments",
           "ToleranceParameter",
           "MonteCarlo", "Targets", "DOE_TYPES", "DISTRIBUTIONS"]

#: The DOE types of ``[doe]``'s ``type``.
DOE_TYPES = ("full-factorial", "latin-hypercube")
#: The Monte Carlo distributions (uniform: +-tolerance; normal: tolerance = ``sigma_level`` sigma).
DISTRIBUTIONS = ("normal", "uniform")
#: The level keys of a ``[[doe.parameters]]`` table (exactly one of them).
LEVEL_KEYS = ("values", "range", "scale")


class Study:
    """A study's cases: its base system, the generated cases and the targets.

    ``parameters`` is the :class:`~engsim.parameters.ParameterSet` of every
    name the study varies; ``arrays`` holds the cases (the kernel's form),
    made when first read: a Monte Carlo's samples are generated in order, chunk by
    chunk, by :meth:`chunks` (what a batch reads: memory of one chunk, not of the
    study), and ``arrays`` is the same cases at once.
    Made by :func:`build_study` (or :func:`read_study` from a file).
    """

    def __init__(self, name: str, base: EngineSystem, arrays: SystemArrays | None = None, targets: dict | None = None,
                 path: str = "", digest: str = "", parameters: ParameterSet | None = None, units: str = "SI", *,
                 cases=None, dynamic=None, quantities=(), crank_train=None):
        self.name, self.base, self.targets, self.path, self.digest = name, base, dict(targets or {}), path, digest
        self.parameters, self.units = parameters, units
        self._arrays, self._cases = arrays, cases
        self.layout = (arrays if arrays is not None else cases.pre).layout
        #: the dynamic-model parameters the cases move (``(ParameterSet, (N, d) values)``, file units), or None
        self._dynamic = dynamic
        #: the forced-response quantities each case reports (``[[quantities]]``: ForcedQuantity objects)
        self.quantities = tuple(quantities)
        #: the base input's crank train (for ``max_order_mount_force_n``), or None
        self.crank_train = crank_train

    @property
    def dynamic_names(self) -> tuple:
        """The scalar names of the dynamic-model parameters the cases move (``mount1.dynamic.compression.m_f``)."""
        return () if self._dynamic is None else tuple(self._dynamic[0].names)

    @property
    def dynamic_values(self) -> np.ndarray:
        """(N, d) float: each case's values of :attr:`dynamic_names` (file units); (N, 0) without them."""
        if self._dynamic is None:
            return np.zeros((len(self), 0))
        vals = self._dynamic[1]
        if callable(vals):  # a Monte Carlo's: drawn when first read
            vals = vals()
            self._dynamic = (self._dynamic[0], vals)
        return vals

    @property
    def per_case(self) -> bool:
        """True where every case is a model of its own (dynamic parameters moved) or reports forced-response
        quantities: a batch runs such a study case by case, not in the kernel's vectorized arrays."""
        return self._dynamic is not None or bool(self.quantities)

    @property
    def arrays(self) -> SystemArrays:
        """Every case at once (generated on first reading for a Monte Carlo)."""
        if self._arrays is None:
            self._arrays = self._cases.whole()
        return self._arrays

    def __len__(self):
        return len(self._arrays) if self._arrays is not None else self._cases.total

    def __repr__(self):
        return f"Study(name={self.name!r}, cases={len(self)}, path={self.path!r})"

    def chunks(self, size: int):
        """The cases in order, ``size`` at a time: ``(start, arrays)`` of cases ``start .. start + len(arrays)``;
        the same cases as :attr:`arrays` (a Monte Carlo's random draws are made in the same order)."""
        if self._arrays is None:
            yield from self._cases.chunks(size)
            return
        for start in range(0, len(self._arrays), size):
            yield start, self._arrays.take(np.arange(start, min(start + size, len(self._arrays))))

    def system(self, i: int) -> EngineSystem:
        """Case ``i`` as an :class:`EngineSystem` (its mounts' dynamic models rebuilt with the case's values of
        :attr:`dynamic_names`)."""
        system = self.arrays.system(i, self.base)
        if self._dynamic is None:
            return system
        return self._dynamic[0].with_dynamic(system, self.dynamic_values[i])


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _count(v) -> bool:
    """A positive integer (not a bool)."""
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def _seed(value):
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise ModelError(f"seed must be a non-negative integer, got {value!r}", field="seed")


def _tolerance(value, fld) -> None:
    if not (_number(value) and 0 <= value < 100):
        raise ModelError(f"tolerance must be a percentage in [0, 100), got {value!r}", field=fld)


def _prefixed(exc: ModelError, where: str) -> ModelError:
    """``exc`` with its field under ``where`` (``values`` -> ``parameters[1].values``)."""
    return ModelError(exc.message, field=f"{where}.{exc.field}" if exc.field else where, hint=exc.hint)


def _frozen(vals: np.ndarray):
    """Levels kept as (nested) tuples: the objects are frozen and compare by value."""
    return tuple(tuple(r) for r in vals.tolist()) if vals.ndim == 2 else tuple(vals.tolist())


@dataclass(frozen=True)
class LevelParameter:
    """A varied parameter of a DOE: one ``[[doe.parameters]]`` table.

    Parameters
    ----------
    name : str
        A parameter name of :mod:`engsim.parameters` (``"mount1.rates.compression"``, ``"mount1.rates"``).
    values : list of float, optional
        The levels, absolute, in the base's units (a vector name: one number for all its entries, or a
        list of one per entry, per level).
    range : [lo, hi], optional
        A latin hypercube's range, absolute.
    scale : list of float, optional
        Factors on the base value: the levels (full factorial) or ``[lo, hi]`` (latin hypercube).

    Raises
    ------
    ModelError
        Not exactly one of ``values``, ``range``, ``scale``, or a bad one (field ``values``, ``range`` or
        ``scale``).

    Notes
    -----
    Give exactly one of ``values``, ``range``, ``scale``.  The name is checked against the base by
    :func:`build_study`.
    """

    name: str
    values: tuple | None = None
    range: tuple | None = None
    scale: tuple | None = None

    def __post_init__(self):
        keys = [k for k in LEVEL_KEYS if getattr(self, k) is not None]
        if len(keys) != 1:
            raise ModelError(f"parameter {self.name!r}: give exactly one of values, range or scale", field="values")
        key = keys[0]
        try:
            vals = np.asarray(getattr(self, key), float)
        except (TypeError, ValueError):
            raise ModelError(f"parameter {self.name!r}: {key} must be a list of numbers", field=key) from None
        if not (vals.ndim == 1 or (vals.ndim == 2 and key == "values")) or vals.shape[0] < 1 \
                or not np.all(np.isfinite(vals)):
            hint = ("a list of finite numbers (a vector name: one number per level, or a list of one per entry "
                    "per level)" if key == "values" else "a list of finite numbers")
            raise ModelError(f"parameter {self.name!r}: {key} must be a list of numbers", field=key, hint=hint)
        object.__setattr__(self, key, _frozen(vals))

    @property
    def key(self) -> str:
        """Which of ``values``, ``range``, ``scale`` this parameter gives."""
        return next(k for k in LEVEL_KEYS if getattr(self, k) is not None)

    @property
    def levels(self) -> np.ndarray:
        """The levels (or ``[lo, hi]``) as floats: (k,) or (k, entries)."""
        return np.asarray(getattr(self, self.key), float)

    @property
    def relative(self) -> bool:
        """True for ``scale`` (factors on the base value)."""
        return self.scale is not None


@dataclass(frozen=True)
class DesignOfExperiments:
    """The ``[doe]`` table: a full factorial of the parameters' levels, or a latin hypercube of their ranges.

    Parameters
    ----------
    parameters : sequence of LevelParameter
        At least one.
    type : ``"full-factorial"`` or ``"latin-hypercube"``
    samples : int, optional
        A latin hypercube's sample count (a full factorial runs every combination: no samples).
    seed : int
        A latin hypercube's random seed (>= 0).

    Raises
    ------
    ModelError
        A bad value (field ``type``, ``parameters``, ``parameters[i].range``, ``samples``, ``seed``).
    """

    parameters: tuple
    type: str = "full-factorial"
    samples: int | None = None
    seed: int = 0

    def __post_init__(self):
        if self.type not in DOE_TYPES:
            raise ModelError(f"unknown DOE type {self.type!r}", field="type",
                             hint="use full-factorial or latin-hypercube")
        params = self.parameters
        if not isinstance(params, (list, tuple)) or not params:
            raise ModelError("[doe] has no [[doe.parameters]]", field="parameters",
                             hint="add at least one parameter table")
        object.__setattr__(self, "parameters", tuple(params))
        lhs = self.type == "latin-hypercube"
        for i, p in enumerate(self.parameters):
            if not isinstance(p, LevelParameter):
                raise ModelError(f"expected a LevelParameter, got {type(p).__name__}", field=f"parameters[{i}]",
                                 hint="LevelParameter(\"mount1.rates\", scale=[0.9, 1.1])")
            vals = p.levels
            if lhs and (vals.ndim != 1 or vals.size != 2):
                raise ModelError(f"parameter {p.name!r}: a latin hypercube needs range = [lo, hi] or "
                                 "scale = [lo, hi]", field=f"parameters[{i}].range")
            if lhs and vals[0] > vals[1]:
                raise ModelError(f"parameter {p.name!r}: {p.key} = [lo, hi] with lo > hi",
                                 field=f"parameters[{i}].{p.key}", hint="swap the two numbers")
        if not lhs:
            if self.samples is not None:
                raise ModelError("samples is for latin-hypercube; a full factorial runs every combination",
                                 field="samples")
            return
        if not _count(self.samples):
            raise ModelError("latin-hypercube needs samples = N (a positive integer)", field="samples")
        _seed(self.seed)


@dataclass(frozen=True)
class ToleranceParameter:
    """A toleranced parameter of a Monte Carlo study: one ``[[monte_carlo.parameters]]`` table.

    ``tolerance_percent`` in [0, 100): uniform: +- that much; normal: that much is ``sigma_level`` sigma.
    Raises ModelError (field ``tolerance_percent``); the name is checked by :func:`build_study`.
    """

    name: str
    tolerance_percent: float

    def __post_init__(self):
        _tolerance(self.tolerance_percent, "tolerance_percent")


@dataclass(frozen=True)
class MonteCarlo:
    """The ``[monte_carlo]`` table: random factors on every DOE point (or on the base).

    Parameters
    ----------
    samples : int
        Samples of each DOE case (of the base without a DOE).
    seed : int
    distribution : ``"normal"`` or ``"uniform"``
    rate_tolerance_percent : float, optional
        The tolerance of every mount rate (default 15); or give ``parameters``, not both.
    sigma_level : float
        How many sigma a normal distribution's tolerance is (default 3).
    parameters : sequence of ToleranceParameter, optional
        Tolerances of named parameters instead of the mount rates.

    Raises
    ------
    ModelError
        A bad value (field ``samples``, ``distribution``, ``sigma_level``, ``seed``,
        ``rate_tolerance_percent``, ``parameters``, ``parameters[i]``).
    """

    samples: int
    seed: int = 0
    distribution: str = "normal"
    rate_tolerance_percent: float | None = None
    sigma_level: float = 3.0
    parameters: tuple | None = None

    def __post_init__(self):
        if not _count(self.samples):
            raise ModelError("monte_carlo needs samples = N (a positive integer)", field="samples")
        if self.distribution not in DISTRIBUTIONS:
            raise ModelError(f"unknown distribution {self.distribution!r}", field="distribution",
                             hint="use normal or uniform")
        if not (_number(self.sigma_level) and self.sigma_level > 0):
            raise ModelError(f"sigma_level must be a positive number, got {self.sigma_level!r}", field="sigma_level")
        _seed(self.seed)
        if self.parameters is None:
            _tolerance(self.rate_tolerance, "rate_tolerance_percent")
            return
        if self.rate_tolerance_percent is not None:
            raise ModelError("give rate_tolerance_percent or [[monte_carlo.parameters]], not both",
                             field="rate_tolerance_percent")
        if not isinstance(self.parameters, (list, tuple)) or not self.parameters:
            raise ModelError("[[monte_carlo.parameters]] is empty", field="parameters")
        object.__setattr__(self, "parameters", tuple(self.parameters))
        for i, p in enumerate(self.parameters):
            if not isinstance(p, ToleranceParameter):
                raise ModelError(f"expected a ToleranceParameter, got {type(p).__name__}", field=f"parameters[{i}]",
                                 hint="ToleranceParameter(\"engine.mass\", tolerance_percent=5)")

    @property
    def rate_tolerance(self) -> float:
        """The mount rates' tolerance, percent (15 when not given)."""
        return 15.0 if self.rate_tolerance_percent is None else self.rate_tolerance_percent


@dataclass(frozen=True)
class Targets:
    """The ``[targets]`` table: what the batch summary reports the share of cases meeting.

    ``min_dominant_ke_percent`` in [0, 100]: every mode's dominant DOF holds at least this share of its
    kinetic energy; ``frequency_band_hz`` ``[lo, hi]`` (lo <= hi): every frequency inside.
    Raises ModelError (field ``min_dominant_ke_percent`` or ``frequency_band_hz``).
    """

    min_dominant_ke_percent: float | None = None
    frequency_band_hz: tuple | None = None

    def __post_init__(self):
        ke = self.min_dominant_ke_percent
        if ke is not None and not (_number(ke) and 0 <= ke <= 100):
            raise ModelError("min_dominant_ke_percent must be a number in [0, 100]", field="min_dominant_ke_percent")
        band = self.frequency_band_hz
        if band is not None:
            if not (isinstance(band, (list, tuple)) and len(band) == 2 and all(_number(b) for b in band)
                    and band[0] <= band[1]):
                raise ModelError("frequency_band_hz must be [lo, hi] with lo <= hi", field="frequency_band_hz")
            object.__setattr__(self, "frequency_band_hz", tuple(band))

    def as_dict(self) -> dict:
        """The targets given, as the batch summary takes them (``frequency_band_hz`` a list)."""
        out = {}
        if self.min_dominant_ke_percent is not None:
            out["min_dominant_ke_percent"] = self.min_dominant_ke_percent
        if self.frequency_band_hz is not None:
            out["frequency_band_hz"] = list(self.frequency_band_hz)
        return out


def _latin_hypercube(n, d, rng):
    u = (rng.random((n, d)) + np.arange(n)[:, None]) / n
    for j in range(d):
        u[:, j] = u[rng.permutation(n), j]
    return u


def _too_many(count, fld, what):
    """Refuse a study of more cases than MAX_STUDY_CASES before any is made."""
    from engsim.io.limits import MAX_STUDY_CASES
    if count > MAX_STUDY_CASES:
        raise ModelError(f"{what} makes {count:,} cases, more than the limit of {MAX_STUDY_CASES:,} "
                         "(about 1.2 KB of results on disk per case)", field=fld,
                         hint="split the study into several files (other seeds or parameter ranges) and run them as "
                              "separate batches")


def _slots(name, layout, where):
    try:
        return resolve(name, layout)
    except ModelError as exc:
        raise ModelError(exc.message, field=f"{where}.name", hint=exc.hint) from None


def _doe_cases(base, layout, doe: DesignOfExperiments, units) -> tuple:
    """The DOE's cases (SystemArrays, labelled), the names it varies, and its dynamic-model parameters
    ``(scalar names, (K, d) values)`` (the kernel's arrays do not hold them)."""
    parsed = []
    for i, p in enumerate(doe.parameters):
        slots = _slots(p.name, layout, f"doe.parameters[{i}]")
        vals = p.levels
        if vals.ndim == 2 and vals.shape[1] != len(slots):
            hint = (f"one number per level, or a list of {len(slots)} per level" if len(slots) > 1
                    else "a list of finite numbers")
            raise ModelError(f"parameter {p.name!r}: values must be a list of numbers",
                             field=f"doe.parameters[{i}].values", hint=hint)
        parsed.append((p.name, slots, vals, p.relative))
    if doe.type == "full-factorial":
        count = 1
        for _, _, v, _ in parsed:
            count *= len(v)  # Python integers: no overflow before the check
        _too_many(count, "doe.parameters", "a full factorial of these levels")
        grids = np.meshgrid(*[np.arange(len(v)) for _, _, v, _ in parsed], indexing="ij")
        level = np.column_stack([g.ravel() for g in grids])  # (K, d) level indices
        points = [v[level[:, j]] for j, (_, _, v, _) in enumerate(parsed)]
    else:
        _too_many(doe.samples, "doe.samples", "the latin hypercube")
        u = _latin_hypercube(doe.samples, len(parsed), np.random.default_rng(doe.seed))
        points = [v[0] + u[:, j] * (v[1] - v[0]) for j, (_, _, v, _) in enumerate(parsed)]
    try:  # the parameter layer refuses an entry named twice (a vector name covers all its entries)
        ps = ParameterSet(base, [n for n, _, _, _ in parsed], units=units)
    except ModelError as exc:
        raise ModelError(f"DOE {exc.message}", field="doe.parameters.name", hint=exc.hint) from None
    k = len(points[0])
    base_v = ps.as_vector()
    vec = np.repeat(base_v[None], k, axis=0)
    col = 0
    for (name, slots, vals, rel), pts in zip(parsed, points):
        cols = slice(col, col + len(slots))
        pts = pts if pts.ndim == 2 else pts[:, None]
        vec[:, cols] = base_v[cols] * pts if rel else np.broadcast_to(pts, (k, len(slots)))
        col += len(slots)
    labels = []
    for r in range(k):
        labels.append("doe " + ", ".join(
            f"{name}={'x' if rel else ''}{_fmt_level(pts[r])}"
            for (name, _, _, rel), pts in zip(parsed, points)))
    dyn = ps.dynamic_indices
    dynamic = ([ps.names[j] for j in dyn], vec[:, list(dyn)])
    return ps.to_arrays(vec, labels=labels, dynamic="ignore"), [n for n, _, _, _ in parsed], dynamic


class _MonteCarloCases:
    """``mc.samples`` random copies of each case of ``pre`` (the DOE's, or the base), generated in order."""

    def __init__(self, pre: SystemArrays, mc: MonteCarlo, mps: ParameterSet | None, tols, dynamic=None):
        self.pre, self.mc, self.mps, self.tols = pre, mc, mps, tols
        self.total = len(pre) * mc.samples
        # the dynamic-model parameters: (ParameterSet of their scalar names, (len(pre), d) values of the cases
        # copied); the Monte Carlo's own dynamic entries are drawn with the others
        self.dynamic = dynamic

    def chunks(self, size: int):
        """``(start, arrays)`` of the cases in order; the random factors are drawn row after row, so that
        the cases do not depend on ``size``."""
        for start, rep, _ in self.chunks_dynamic(size):
            yield start, rep

    def chunks_dynamic(self, size: int):
        """``(start, arrays, dynamic)``: :meth:`chunks` with each case's dynamic-model values ((n, d), file
        units, the columns of ``self.dynamic[0]``; None without them)."""
        mc, n = self.mc, self.mc.samples
        dps, dpre = self.dynamic if self.dynamic is not None else (None, None)
        dcols = [] if dps is None or self.mps is None else \
            [(j, dps.names.index(self.mps.names[j])) for j in self.mps.dynamic_indices]
        rng = np.random.default_rng(mc.seed)

        def factors(shape, tol):
            if mc.distribution == "uniform":
                f = 1 + rng.uniform(-tol / 100, tol / 100, shape)
            else:
                f = 1 + rng.normal(0.0, tol / 100 / mc.sigma_level, shape)
            return np.clip(f, 1e-6, None)  # a normal tail never flips a sign

        for start in range(0, self.total, size):
            rows = np.arange(start, min(start + size, self.total))
            rep = self.pre.take(rows // n)
            dyn = None if dpre is None else dpre[rows // n].copy()
            if self.mps is not None:
                vec = self.mps.from_arrays(rep)
                for j, k in dcols:  # the copied case's value (from_arrays gives the base model's)
                    vec[:, j] = dyn[:, k]
                vec = vec * factors(vec.shape, self.tols)
                for j, k in dcols:
                    dyn[:, k] = vec[:, j]
                rep = self.mps.to_arrays(vec, base=rep, labels=rep.labels, dynamic="ignore")
            else:
                rep.rates = rep.rates * factors(rep.rates.shape, float(mc.rate_tolerance))
            rep.labels = [f"{lab}; mc {i % n}" for i, lab in zip(rows.tolist(), rep.labels)]
            yield start, rep, dyn

    def whole(self) -> SystemArrays:
        return next(self.chunks(self.total))[1]

    def whole_dynamic(self) -> np.ndarray:
        """(total, d): every case's dynamic-model values (file units)."""
        return next(self.chunks_dynamic(self.total))[2]


#: Cases generated at a time when a Monte Carlo's cases are checked without being kept.
_CHECK_CHUNK = 65_536


def _monte_carlo_cases(base, layout, arrays, mc: MonteCarlo, units, dynamic=None) -> tuple:
    """``mc.samples`` random copies of each case of ``arrays`` (a :class:`_MonteCarloCases`, generated when
    read) and the names it varies; ``dynamic``: the DOE's ``(scalar names, (K, d) values)`` of dynamic-model
    parameters (the copies keep them; the Monte Carlo's own dynamic entries are added)."""
    n = mc.samples
    _too_many(len(arrays) * n, "monte_carlo.samples",
              "the Monte Carlo" + (f" ({n} samples of each of the {len(arrays)} DOE cases)" if len(arrays) > 1
                                   else ""))
    for i, p in enumerate(mc.parameters or ()):
        _slots(p.name, layout, f"monte_carlo.parameters[{i}]")
    mps = tols = None
    if mc.parameters is not None:
        names = [p.name for p in mc.parameters]
        try:
            mps = ParameterSet(base, names, units=units)
        except ModelError as exc:
            raise ModelError(exc.message, field="monte_carlo.parameters.name", hint=exc.hint) from None
        tols = np.array([float(p.tolerance_percent) for p in mc.parameters
                         for _ in range(len(resolve(p.name, layout)))])
    else:
        names = [f"{m}.rates" for m in layout.mount_names]
    dnames, dvals = dynamic if dynamic is not None else ([], np.zeros((len(arrays), 0)))
    extra = [] if mps is None else [mps.names[j] for j in mps.dynamic_indices if mps.names[j] not in dnames]
    dyn = None
    if dnames or extra:
        dps = ParameterSet(base, list(dnames) + extra, units=units)
        base_v = dps.as_vector()
        dvals = np.column_stack([dvals] + [np.full(len(arrays), base_v[len(dnames) + i]) for i in range(len(extra))])
        dyn = (dps, dvals)
    return _MonteCarloCases(arrays, mc, mps, tols, dyn), names


def _check_cases(arrays, cases):
    """Refuse a study with a case that is not physical (the first named, with the count).

    A Monte Carlo of the rates alone scales them by positive factors: its cases are physical when the
    cases it copies are (checked on those, named as their first sample); one of named parameters is
    generated chunk by chunk and checked (the cases are not kept).
    """
    if cases is not None and cases.mps is None:
        ok, reasons = check_physical(cases.pre)
        n = cases.mc.samples
        if not ok.all():
            j = int(np.flatnonzero(~ok)[0])
            _not_physical(j * n, f"{cases.pre.labels[j]}; mc 0", reasons[j], int(np.sum(~ok)) * n, cases.total)
        return
    first, bad = None, 0
    for start, chunk in (cases.chunks(_CHECK_CHUNK) if cases is not None else [(0, arrays)]):
        ok, reasons = check_physical(chunk)
        if not ok.all() and first is None:
            j = int(np.flatnonzero(~ok)[0])
            first = (start + j, chunk.labels[j], reasons[j])
        bad += int(np.sum(~ok))
    if first is not None:
        _not_physical(*first, bad, len(arrays) if cases is None else cases.total)


def _not_physical(i, label, reason, bad, total):
    raise ModelError(f"case {i} ({label}) is not physical: {reason} ({bad} of {total} cases)", field="doe",
                     hint="check the parameter values and ranges")


def _design_digest(base, doe, monte_carlo, targets, units, quantities=()) -> str:
    """The digest of a study built in code: its base (as TOML) and tables, which fix every case."""
    from engsim.io import format_toml
    text = "\n".join([format_toml(base), repr(doe), repr(monte_carlo), repr(targets), units]
                     + ([repr(tuple(quantities))] if quantities else []))
    return hashlib.sha256(text.encode()).hexdigest()


def build_study(base: EngineSystem, *, doe: DesignOfExperiments | None = None, monte_carlo: MonteCarlo | None = None,
                targets: Targets | None = None, name: str = "study", units: str = "SI", path: str = "",
                digest: str | None = None, quantities=(), crank_train=None) -> Study:
    """A study's cases on ``base``: the DOE's points (or the base alone), then the Monte Carlo's samples of each.

    A study that moves parameters of the mounts' dynamic models (``mount1.dynamic.compression.m_f``) or
    reports quantities is run case by case by a batch (:attr:`Study.per_case`): each case's model is
    the base with the case's values, its dynamic models rebuilt (:meth:`Study.system`).

    Parameters
    ----------
    base : EngineSystem
    doe, monte_carlo, targets : optional
        The study's tables as objects (:class:`DesignOfExperiments`, :class:`MonteCarlo`, :class:`Targets`).
    name : str
    units : str
        The unit system of the parameters' values (``"SI"`` or ``"mm"``; a file's: its base file's).
    path : str
        The study's source in batch records (a file's path; ``""`` for a study built in code).
    digest : str, optional
        What fixes every case, part of every case key (a file's: of its text, base file and seed); default:
        the digest of ``base`` and the tables.
    quantities : sequence of ForcedQuantity
        Forced-response quantities each case reports (:class:`~engsim.studies.optimize.forced.ForcedQuantity`:
        ``transmitted_force_n``, ``loss_peak_hz``, ``max_order_mount_force_n``; a file's ``[[quantities]]``).
    crank_train : CrankTrain, optional
        The base input's crank train, which ``max_order_mount_force_n`` needs.

    Raises
    ------
    ModelError
        With the field (``doe.parameters[1].name``, ``monte_carlo.samples``, ``doe``): a name outside the
        vocabulary or named twice, a per-level vector of the wrong width, more cases than
        :data:`engsim.io.limits.MAX_STUDY_CASES`, a case that is not physical.
    """
    for value, cls, fld in ((base, EngineSystem, "base"), (doe, DesignOfExperiments, "doe"),
                            (monte_carlo, MonteCarlo, "monte_carlo"), (targets, Targets, "targets")):
        if value is not None and not isinstance(value, cls):
            raise ModelError(f"expected a {cls.__name__}, got {type(value).__name__}", field=fld)
    if base is None:
        raise ModelError("a study needs a base system", field="base")
    quantities = _check_quantities(base, quantities, crank_train)
    arrays = SystemArrays.from_system(base)
    layout = arrays.layout
    all_names = []
    dynamic = None
    if doe is not None:
        arrays, names, dynamic = _doe_cases(base, layout, doe, units)
        all_names += names
    cases = None
    if monte_carlo is not None:
        cases, names = _monte_carlo_cases(base, layout, arrays, monte_carlo, units, dynamic)
        all_names += names
        dyn = None if cases.dynamic is None else (cases.dynamic[0], cases.whole_dynamic)
    else:
        dyn = (ParameterSet(base, dynamic[0], units=units), dynamic[1]) if dynamic and dynamic[0] else None
    if dyn is not None and not quantities:
        raise ModelError(f"the study moves parameters of the mounts' dynamic models ({', '.join(dyn[0].names)}), "
                         "which do not move the modes, and reports no forced-response quantity",
                         field="doe.parameters.name" if dynamic and dynamic[0] else "monte_carlo.parameters.name",
                         hint='add a [[quantities]] table (quantity = "transmitted_force_n" with mount, '
                              'frequencies_hz and excite; or "loss_peak_hz", "max_order_mount_force_n")')
    _check_cases(arrays, cases)
    targets = targets or Targets()
    scalars = _unique([s for n in all_names for s in scalar_names(n, layout)])
    params = ParameterSet(base, scalars, units=units) if scalars else None
    study = Study(name=str(name), base=base, arrays=None if cases is not None else arrays, targets=targets.as_dict(),
                  path=str(path), digest=digest or _design_digest(base, doe, monte_carlo, targets, units,
                                                                   quantities),
                  parameters=params, units=units, cases=cases, dynamic=dyn, quantities=quantities,
                  crank_train=crank_train)
    if dyn is not None:
        _check_dynamic(study)
    return study


def _check_quantities(base, quantities, crank_train) -> tuple:
    """The forced-response quantities of a study, checked on its base (field ``quantities[i].KEY``)."""
    from engsim.studies.optimize.forced import ForcedQuantity, check_quantity
    out = tuple(quantities or ())
    for i, q in enumerate(out):
        if not isinstance(q, ForcedQuantity):
            raise ModelError(f"expected a ForcedQuantity, got {type(q).__name__}", field=f"quantities[{i}]",
                             hint='ForcedQuantity("loss_peak_hz", mount="mount1", axis="compression")')
        try:
            check_quantity(base, q)
        except ModelError as exc:
            raise _prefixed(exc, f"quantities[{i}]") from None
        if q.quantity == "max_order_mount_force_n" and crank_train is None:
            raise ModelError("max_order_mount_force_n needs the base input's [crank_train]",
                             field=f"quantities[{i}].quantity",
                             hint="add a [crank_train] to the base file, or use transmitted_force_n")
    return out


def _check_dynamic(study: Study):
    """Refuse a study with a case whose dynamic-model values are not physical (``m_f <= 0``: the first
    named, with the count), checked on the base model (the model's own checks)."""
    dps, vals = study._dynamic[0], study.dynamic_values
    first, bad = None, 0
    for i, row in enumerate(vals):
        try:
            dps.with_dynamic(study.base, row)
        except ModelError as exc:
            bad += 1
            if first is None:
                first = (i, exc.message)
    if first is not None:
        i, reason = first
        _not_physical(i, study.arrays.labels[i], reason, bad, len(study))


_TOP_KEYS = {"base", "example", "name", "doe", "monte_carlo", "targets", "quantities"}
_DOE_KEYS = {"type", "parameters", "samples", "seed"}
_MC_KEYS = {"samples", "seed", "distribution", "rate_tolerance_percent", "sigma_level", "parameters"}
_TARGET_KEYS = {"min_dominant_ke_percent", "frequency_band_hz"}


def _field_line(loc, fld: str):
    """The line of the key a study's field names (``doe.parameters[1].range``, ``monte_carlo.samples``)."""
    m = re.fullmatch(r"(doe|monte_carlo)\.parameters\[(\d+)\](?:\.(\w+))?", fld)
    if m:
        table, i, key = f"{m[1]}.parameters", int(m[2]), m[3]
        line = loc.find(table, i, key)
        if key == "range" and line == loc.find(table, i):  # no range: a latin hypercube's scale = [lo, hi]
            line = loc.find(table, i, "scale")
        return line
    m = re.fullmatch(r"quantities\[(\d+)\](?:\.(\w+))?", fld)
    if m:
        line = loc.find("quantities", int(m[1]), m[2])
        return line if line is not None else loc.find("quantities", int(m[1]))
    m = re.fullmatch(r"(doe|monte_carlo)\.parameters(\.name)?", fld)
    if m:
        heads = loc.headers(f"{m[1]}.parameters")
        if not heads:
            return loc.find(m[1], 0, "parameters")
        return loc.find(f"{m[1]}.parameters", 0, "name") if m[2] else heads[0]
    m = re.fullmatch(r"(doe|monte_carlo|targets)(?:\.(\w+))?", fld)
    if m:
        return loc.find(m[1], 0, m[2])
    if fld in _TARGET_KEYS:
        return loc.find("targets", 0, fld)
    return loc.find(None, None, fld.split(".")[0])


def _tables(doc, section, err, loc, keys, unknown, build):
    """The ``[[section.parameters]]`` tables of ``doc[section]`` as objects (``build(table)``), or the value
    itself when it is no list (the section's object refuses it).  ``unknown(name, bad)``: the message, the
    key the field names and the hint for a table with keys outside ``keys``."""
    entries = doc[section].get("parameters")
    if not isinstance(entries, list):
        return entries
    heads = loc.headers(f"{section}.parameters")
    out = []
    for i, p in enumerate(entries):
        where = f"{section}.parameters[{i}]"
        line = heads[i] if i < len(heads) else None
        if not isinstance(p, dict):
            raise err("expected a table", where, line=line)
        bad = set(p) - keys
        if bad:
            msg, key, hint = unknown(p.get("name"), sorted(bad))
            raise err(msg, f"{where}.{key}", hint, line=line)
        try:
            out.append(build(p))
        except ModelError as exc:
            raise _prefixed(exc, where) from None
    return out


def _read_doe(doc, err, loc):
    doe = doc.get("doe")
    if doe is None:
        return None
    if not isinstance(doe, dict):
        raise err("[doe] must be a table", "doe")
    bad = set(doe) - _DOE_KEYS
    if bad:
        raise err(f"unknown key(s) {sorted(bad)} in [doe]", f"doe.{sorted(bad)[0]}",
                  "allowed: type, samples, seed, [[doe.parameters]]")
    params = _tables(doc, "doe", err, loc, {"name", *LEVEL_KEYS},
                     lambda name, bad: (f"unknown key(s) {bad}", bad[0],
                                        "allowed: name and one of values, range, scale"),
                     lambda p: LevelParameter(p.get("name"), **{k: p[k] for k in LEVEL_KEYS if k in p}))
    try:
        return DesignOfExperiments(params if params is not None else [], type=doe.get("type", "full-factorial"),
                                   samples=doe.get("samples"), seed=doe.get("seed", 0))
    except ModelError as exc:
        raise _prefixed(exc, "doe") from None


def _read_monte_carlo(doc, err, loc):
    mc = doc.get("monte_carlo")
    if mc is None:
        return None
    if not isinstance(mc, dict):
        raise err("[monte_carlo] must be a table", "monte_carlo")
    bad = set(mc) - _MC_KEYS
    if bad:
        raise err(f"unknown key(s) {sorted(bad)} in [monte_carlo]", f"monte_carlo.{sorted(bad)[0]}",
                  "allowed: samples, seed, distribution, rate_tolerance_percent, sigma_level, "
                  "[[monte_carlo.parameters]]")
    params = None
    if mc.get("parameters") is not None:
        params = _tables(doc, "monte_carlo", err, loc, {"name", "tolerance_percent"},
                         lambda name, bad: (f"parameter {name!r}: give name and tolerance_percent",
                                            "tolerance_percent", ""),
                         _tolerance_parameter)
    try:
        return MonteCarlo(mc.get("samples"), seed=mc.get("seed", 0), distribution=mc.get("distribution", "normal"),
                          rate_tolerance_percent=mc.get("rate_tolerance_percent"),
                          sigma_level=mc.get("sigma_level", 3.0), parameters=params)
    except ModelError as exc:
        raise _prefixed(exc, "monte_carlo") from None


def _tolerance_parameter(p) -> ToleranceParameter:
    if "tolerance_percent" not in p:
        raise ModelError(f"parameter {p.get('name')!r}: give name and tolerance_percent", field="tolerance_percent")
    return ToleranceParameter(p.get("name"), p["tolerance_percent"])


def _read_quantities(doc, err, loc) -> tuple:
    """``[[quantities]]``: the forced-response quantities each case reports, with the keys (and spelling)
    of an optimization's constraint (:data:`engsim.studies.optimize.spec.FORCED_KEYS`)."""
    from engsim.studies.optimize.forced import FORCED_QUANTITIES, ForcedQuantity
    from engsim.studies.optimize.spec import FORCED_KEYS
    entries = doc.get("quantities")
    if entries is None:
        return ()
    if not isinstance(entries, list):
        raise err("quantities must be [[quantities]] tables", "quantities",
                  'e.g. [[quantities]] quantity = "loss_peak_hz", mount = "mount1", axis = "compression"')
    heads = loc.headers("quantities")
    out = []
    for i, q in enumerate(entries):
        where, line = f"quantities[{i}]", heads[i] if i < len(heads) else None
        if not isinstance(q, dict):
            raise err("expected a table", where, line=line)
        bad = sorted(set(q) - {"quantity", *FORCED_KEYS})
        if bad:
            raise err(f"unknown key(s) {bad} in [[quantities]]", f"{where}.{bad[0]}",
                      f"allowed: quantity and its keys ({', '.join(FORCED_KEYS)})")
        if "quantity" not in q:
            raise err("missing quantity", f"{where}.quantity", f"quantity = one of {', '.join(FORCED_QUANTITIES)}",
                      line=line)
        try:
            out.append(ForcedQuantity(q["quantity"], **{k: q[k] for k in FORCED_KEYS if k in q}))
        except ModelError as exc:
            raise _prefixed(exc, where) from None
        except TypeError:
            raise err("the keys of a quantity must be numbers, lists of numbers or text", where, line=line) from None
    return tuple(out)


def quantity_columns(quantities) -> tuple:
    """The result columns of a study's forced-response quantities: the quantity's name
    (``transmitted_force_n``), or ``q<k>_<name>`` (k: its place in ``[[quantities]]``, from 1) where the
    study names that quantity more than once."""
    names = [q.quantity for q in quantities]
    return tuple(n if names.count(n) == 1 else f"q{k + 1}_{n}" for k, n in enumerate(names))


def _read_targets(doc, err) -> Targets:
    targets = doc.get("targets", {})
    if not isinstance(targets, dict):
        raise err("[targets] must be a table", "targets")
    bad = set(targets) - _TARGET_KEYS
    if bad:
        raise err(f"unknown target(s) {sorted(bad)}", "targets", "use min_dominant_ke_percent, frequency_band_hz")
    return Targets(**targets)


def read_study(path) -> Study:
    """Parse a study file and generate its cases: the TOML parsed, its tables built as objects
    (:class:`DesignOfExperiments`, :class:`MonteCarlo`, :class:`Targets`), then :func:`build_study`.

    Raises
    ------
    InputError
        With file, line, field and how to fix it.
    """
    from engsim.examples import EXAMPLES, example_path
    from engsim.analysis.linear import check_system
    from engsim.io import input_units, read_input
    from engsim.io.locate import TomlLocator
    from engsim.io.toml_input import load_toml_text
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read study file ({getattr(exc, 'strerror', None) or exc})", path=str(path)) from None
    doc = load_toml_text(text, str(path))
    loc = TomlLocator(text)

    def err(msg, fld, hint="", line=None):
        return InputError(msg, path=str(path), line=line if line is not None else _field_line(loc, fld), field=fld,
                          hint=hint)

    unknown = set(doc) - _TOP_KEYS
    if unknown:
        raise err(f"unknown key(s) {sorted(unknown)}", sorted(unknown)[0],
                  "allowed: base, example, name, [doe], [monte_carlo], [targets], [[quantities]]")
    if ("base" in doc) == ("example" in doc):
        raise err("give exactly one of 'base' (an input file) or 'example'", "base")
    if "base" in doc:
        if not isinstance(doc["base"], str):
            raise err("base must be a file name (a string)", "base")
        base_path = (path.parent / doc["base"]).resolve()
    else:
        if doc["example"] not in EXAMPLES:
            raise err(f"unknown example {doc['example']!r}", "example", f"available: {', '.join(EXAMPLES)}")
        base_path = example_path(doc["example"])
    base = read_input(base_path, check=check_system)
    base_text = base_path.read_bytes()
    units = input_units(base_path)
    try:
        doe = _read_doe(doc, err, loc)
        mc = _read_monte_carlo(doc, err, loc)
        targets = _read_targets(doc, err)
        quantities = _read_quantities(doc, err, loc)
        crank_train = None
        if any(q.quantity == "max_order_mount_force_n" for q in quantities):
            from engsim.io.crank_train import read_crank_train
            crank_train = read_crank_train(base_path, base)
        seed = mc.seed if mc is not None else None
        digest = hashlib.sha256(text.encode() + base_text + repr(seed).encode()).hexdigest()
        return build_study(base, doe=doe, monte_carlo=mc, targets=targets, name=str(doc.get("name", path.stem)),
                           units=units, path=str(path), digest=digest, quantities=quantities,
                           crank_train=crank_train)
    except ModelError as exc:
        raise err(exc.message, exc.field, exc.hint) from None


def _fmt_level(v) -> str:
    v = np.atleast_1d(v)
    return f"{v[0]:.6g}" if v.size == 1 else "[" + ",".join(f"{x:.6g}" for x in v) + "]"


def _unique(names):
    seen, out = set(), []
    for n in names:
        if n not in seen:
            seen.add(n)
            out.append(n)
    return out
