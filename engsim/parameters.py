"""Named parameters of a model: values as vectors, bounds, links.

A parameter is a name that addresses a value of the model, in the pinned
vocabulary that study, design and calibration files use:

- bodies by name (``engine``, ``cradle``, ...): ``<body>.mass`` (kg),
  ``<body>.cg`` and ``<body>.cg.x|y|z``, ``<body>.inertia`` and
  ``<body>.inertia.xx|yy|zz|xy|xz|yz`` (entries of the inertia TENSOR: the
  products of inertia are their negatives off the diagonal);
- mounts by name: ``<mount>.position`` and ``.position.x|y|z`` (global),
  ``<mount>.rates`` and ``.rates.compression|lateral|fore_aft``,
  ``<mount>.angles_deg`` and ``.angles_deg.x|y|z`` (rotations about the
  fixed X, Y, Z, degrees), ``<mount>.viscous`` and ``<mount>.structural``
  with the three axis names of the rates.

Values are absolute and in the units of the input file (``units="mm"``:
mm, N/mm, N*s/mm, kg*mm^2; mass always kg, angles always degrees).  A
vector name (``mount1.rates``) stands for all its entries.

:class:`ParameterSet` turns a model into a vector and back (``as_vector``,
``with_vector``, ``bounds``), and a matrix of N vectors into the kernel's
:class:`~engsim.analysis.kernel.SystemArrays` in one step (``to_arrays``),
which is how DOE, Monte Carlo, optimization and calibration drive the
analysis.  :class:`Link` ties entries to others: ``Link.equal`` (two
entries share a value) and ``Link.mirror`` (a position mirrored in a plane).
Nothing is mutated in place: every call returns a new model or new arrays.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from engsim.analysis.kernel import SystemArrays
from engsim.model.units import UNIT_SYSTEMS, to_si
from engsim.errors import ModelError
from engsim.model.system import EngineSystem

__all__ = ["Parameter", "Link", "ParameterSet", "Slot", "UNIT_FACTORS", "scalar_names", "resolve",
           "old_name_hint"]

#: Factor that converts a value in each unit system to SI, per kind of quantity.
UNIT_FACTORS = {u: {q: to_si(u, q) for q in ("mass", "length", "stiffness", "viscous", "inertia", "angle")}
                for u in UNIT_SYSTEMS}

_AXES = ("x", "y", "z")
_RATE_AXES = ("compression", "lateral", "fore_aft")
_INERTIA = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}

# quantity -> (SystemArrays field, entry names, unit kind)
_BODY_QTY = {"mass": ("mass", None, "mass"), "cg": ("cg", _AXES, "length"),
             "inertia": ("inertia", tuple(_INERTIA), "inertia")}
_MOUNT_QTY = {"position": ("positions", _AXES, "length"), "rates": ("rates", _RATE_AXES, "stiffness"),
              "angles_deg": ("angles", _AXES, "angle"), "viscous": ("viscous", _RATE_AXES, "viscous"),
              "structural": ("structural", _RATE_AXES, "stiffness")}


@dataclass(frozen=True)
class Slot:
    """One scalar of the model: ``field[case, owner, index...]`` of :class:`SystemArrays`.

    ``field`` is one of mass, cg, inertia (owner: a body index) or positions,
    rates, angles, viscous, structural (owner: a mount index); ``kind`` the
    unit kind (mass, length, stiffness, viscous, inertia, angle).  An
    off-diagonal inertia entry sets both (i, j) and (j, i).
    """

    name: str
    field: str
    owner: int
    index: tuple
    kind: str


def _vocabulary_hint(layout) -> str:
    b = layout.body_names[0]
    m = layout.mount_names[0] if layout.mount_names else "mount1"
    return (f"use {b}.mass, {b}.cg.z, {b}.inertia.xy, {m}.rates.compression, {m}.position.z, "
            f"{m}.angles_deg.y, {m}.viscous.lateral, ...")


def resolve(name: str, layout) -> list:
    """The scalar slots a parameter name addresses (one for a scalar name, 3 or 6 for a vector).

    Raises ModelError (field ``name``) for a name outside the vocabulary.
    """
    if not isinstance(name, str) or not name:
        raise ModelError(f"a parameter name must be a non-empty string, got {name!r}", field="name",
                         hint=_vocabulary_hint(layout))
    parts = name.split(".")
    owner, rest = parts[0], parts[1:]
    hint = old_name_hint(name, layout)
    if owner in layout.body_names:
        table, idx, what = _BODY_QTY, layout.body_names.index(owner), "body"
    elif owner in layout.mount_names:
        table, idx, what = _MOUNT_QTY, layout.mount_names.index(owner), "mount"
    else:
        raise ModelError(f"unknown parameter {name!r}: {owner!r} is neither a body nor a mount", field="name",
                         hint=hint or f"bodies: {', '.join(layout.body_names)}; mounts: {', '.join(layout.mount_names)}")
    if not rest or rest[0] not in table or len(rest) > 2:
        raise ModelError(f"unknown parameter {name!r}: a {what} has {', '.join(table)}", field="name",
                         hint=hint or _vocabulary_hint(layout))
    field, entries, kind = table[rest[0]]
    if entries is None:
        if len(rest) > 1:
            raise ModelError(f"unknown parameter {name!r}: {rest[0]} is a scalar", field="name",
                             hint=f"use {owner}.{rest[0]}")
        return [Slot(name, field, idx, (), kind)]
    if len(rest) == 2 and rest[1] not in entries:
        raise ModelError(f"unknown parameter {name!r}: entries of {rest[0]} are {', '.join(entries)}",
                         field="name", hint=hint or f"e.g. {owner}.{rest[0]}.{entries[0]}")
    chosen = entries if len(rest) == 1 else (rest[1],)
    out = []
    for e in chosen:
        index = _INERTIA[e] if field == "inertia" else (entries.index(e),)
        out.append(Slot(f"{owner}.{rest[0]}.{e}", field, idx, index, kind))
    return out


def scalar_names(name: str, layout) -> list:
    """The scalar names a (possibly vector) parameter name stands for."""
    return [s.name for s in resolve(name, layout)]


_OLD = [  # the study file's names before the pinned vocabulary, for the rejection message only
    (re.compile(r"^mass$"), "{body}.mass"),
    (re.compile(r"^inertia\.(xx|yy|zz|xy|xz|yz)$"), "{body}.inertia.\\1"),
    (re.compile(r"^cg\.([xyz])$"), "{body}.cg.\\1"),
    (re.compile(r"^([^.]+)\.rate\.compression$"), "\\1.rates.compression"),
    (re.compile(r"^([^.]+)\.rate\.lateral$"), "\\1.rates.lateral"),
    (re.compile(r"^([^.]+)\.rate\.(foreaft|fore/aft|fore_aft)$"), "\\1.rates.fore_aft"),
    (re.compile(r"^([^.]+)\.rates\.(foreaft|fore/aft)$"), "\\1.rates.fore_aft"),
    (re.compile(r"^([^.]+)\.angle\.([xyz])$"), "\\1.angles_deg.\\2"),
    (re.compile(r"^([^.]+)\.angles\.([xyz])$"), "\\1.angles_deg.\\2"),
    (re.compile(r"^([^.]+)\.(rate|angle|angles)$"), None),
]


def old_name_hint(name: str, layout) -> str:
    """For a name in the study file's former vocabulary: ``"renamed: use NEW"``; else ``""``."""
    for pat, new in _OLD:
        m = pat.match(name)
        if m:
            if new is None:
                q = {"rate": "rates", "angle": "angles_deg", "angles": "angles_deg"}[m.group(2)]
                return f"renamed: use {m.group(1)}.{q}"
            return "renamed: use " + m.expand(new.replace("{body}", layout.body_names[0]))
    return ""


@dataclass(frozen=True)
class Parameter:
    """A named model value with optional bounds (in the input file's units).

    Parameters
    ----------
    name : str
        A name of the vocabulary (module docstring); a vector name stands for all its entries.
    lower, upper : float, optional
        Bounds of every entry; ``None`` is unbounded.
    """

    name: str
    lower: float | None = None
    upper: float | None = None

    def __post_init__(self):
        for side in ("lower", "upper"):
            v = getattr(self, side)
            if v is not None and (not isinstance(v, (int, float)) or math.isnan(v)):
                raise ModelError(f"{self.name}: {side} bound must be a number, got {v!r}", field=side)
        if self.lower is not None and self.upper is not None and self.lower > self.upper:
            raise ModelError(f"{self.name}: lower bound {self.lower:g} above upper bound {self.upper:g}",
                             field="lower", hint="swap the bounds")


@dataclass(frozen=True)
class Link:
    """``follower`` takes its value from ``leader``: equal, or mirrored in a plane.

    ``Link.equal("mount1.rates", "mount2.rates")``: mount2's rates are mount1's.
    ``Link.mirror("mount1.position", "mount2.position", axis="y", offset=0.0)``:
    mount2's position is mount1's mirrored in the plane ``y = offset`` (its
    ``y`` entry becomes ``2 offset - y``, the others equal).  Both names must
    address the same number of entries of the same kind.
    """

    leader: str
    follower: str
    kind: str = "equal"
    axis: str = ""
    offset: float = 0.0

    @classmethod
    def equal(cls, leader: str, follower: str) -> "Link":
        return cls(leader, follower, "equal")

    @classmethod
    def mirror(cls, leader: str, follower: str, *, axis: str = "y", offset: float = 0.0) -> "Link":
        return cls(leader, follower, "mirror", axis, float(offset))

    def __post_init__(self):
        if self.kind not in ("equal", "mirror"):
            raise ModelError(f"unknown link kind {self.kind!r}", field="kind", hint="use equal or mirror")
        if self.kind == "mirror" and self.axis not in _AXES:
            raise ModelError(f"mirror axis must be x, y or z, got {self.axis!r}", field="axis")


class ParameterSet:
    """Parameters of one model as a vector (the input file's units).

    Parameters
    ----------
    system : EngineSystem
        The base model: everything not named keeps its value.
    parameters : sequence of Parameter or str
    links : sequence of Link
        Followers are set from their leaders on every ``with_vector`` /
        ``to_arrays`` (a follower is not an entry of the vector).
    units : ``"SI"`` or ``"mm"``
        The unit system of the values (that of the input file).

    Raises ModelError (with the offending name) for unknown names, an entry
    named twice, or a link whose leader/follower do not fit.
    """

    def __init__(self, system: EngineSystem, parameters=(), *, links=(), units: str = "SI"):
        if not isinstance(system, EngineSystem):
            raise ModelError("ParameterSet needs an EngineSystem", field="system")
        if units not in UNIT_FACTORS:
            raise ModelError(f"unknown unit system {units!r}", field="units", hint=f"use {', '.join(UNIT_FACTORS)}")
        self.system = system
        self.units = units
        self._base = SystemArrays.from_system(system)
        self.layout = self._base.layout
        params = [p if isinstance(p, Parameter) else Parameter(p) for p in parameters]
        self.parameters = tuple(params)
        self._slots, lower, upper = [], [], []
        for p in params:
            for s in resolve(p.name, self.layout):
                self._slots.append(s)
                lower.append(-np.inf if p.lower is None else float(p.lower))
                upper.append(np.inf if p.upper is None else float(p.upper))
        names = [s.name for s in self._slots]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelError(f"parameter entries named twice: {', '.join(dup)}", field="name",
                             hint="name each entry once (a vector name covers all its entries)")
        self._lower, self._upper = np.array(lower), np.array(upper)
        self.links = tuple(links)
        self._links = []
        for ln in self.links:
            lead, foll = resolve(ln.leader, self.layout), resolve(ln.follower, self.layout)
            if len(lead) != len(foll) or any((a.field, a.index) != (b.field, b.index) for a, b in zip(lead, foll)):
                raise ModelError(f"link {ln.leader} -> {ln.follower}: the two names address different quantities",
                                 field="link", hint="link like with like, e.g. mount1.rates -> mount2.rates")
            if ln.kind == "mirror" and lead[0].field not in ("positions", "cg"):
                raise ModelError(f"link {ln.leader} -> {ln.follower}: only positions and C.G.s can be mirrored",
                                 field="link")
            clash = sorted({b.name for b in foll} & set(names))
            if clash:
                raise ModelError(f"{', '.join(clash)} is both a parameter and a link follower", field="link",
                                 hint="drop it from the parameters: the link sets it")
            self._links.append((ln, lead, foll))

    # ------------------------------------------------------------------ vectors
    @property
    def names(self) -> tuple:
        """(p,) the scalar name of every vector entry."""
        return tuple(s.name for s in self._slots)

    @property
    def slots(self) -> tuple:
        """(p,) the :class:`Slot` each vector entry addresses."""
        return tuple(self._slots)

    def unit_factor(self, i: int) -> float:
        """SI value of one unit of entry ``i`` (1e-3 for a length in a mm file)."""
        return self._factor(self._slots[i])

    @property
    def link_pairs(self) -> tuple:
        """((Link, leader slots, follower slots), ...): how followers derive from leaders."""
        return tuple(self._links)

    def __len__(self):
        return len(self._slots)

    def _factor(self, slot) -> float:
        return UNIT_FACTORS[self.units][slot.kind]

    def as_vector(self, system: EngineSystem | None = None) -> np.ndarray:
        """(p,) float: the values of ``system`` (default: the base model), file units."""
        arr = self._base if system is None else SystemArrays.from_system(system)
        if arr.layout != self.layout:
            raise ModelError("system has another layout than the parameter set's", field="system")
        return np.array([self._get(arr, s)[0] / self._factor(s) for s in self._slots])

    @staticmethod
    def _get(arr, slot):
        return getattr(arr, slot.field)[(slice(None), slot.owner) + slot.index]

    @staticmethod
    def _set(arr, slot, values):
        a = getattr(arr, slot.field)
        a[(slice(None), slot.owner) + slot.index] = values
        if slot.field == "inertia" and slot.index[0] != slot.index[1]:
            a[:, slot.owner, slot.index[1], slot.index[0]] = values

    def from_arrays(self, arr: SystemArrays) -> np.ndarray:
        """(N, p) float: the parameter vectors of N systems (file units)."""
        if arr.layout != self.layout:
            raise ModelError("arrays have another layout than the parameter set's", field="arrays")
        return np.stack([self._get(arr, s) / self._factor(s) for s in self._slots], axis=-1) \
            if self._slots else np.zeros((len(arr), 0))

    def bounds(self) -> tuple:
        """(lower, upper), each (p,) float in file units (+-inf where unbounded)."""
        return self._lower.copy(), self._upper.copy()

    def to_arrays(self, vectors, *, base: SystemArrays | None = None, labels=None) -> SystemArrays:
        """N vectors (N, p) as N systems (the kernel's arrays); links applied.

        ``base`` (N or 1 cases) supplies the values not named (default: the base model).
        """
        v = np.atleast_2d(np.asarray(vectors, float))
        if v.ndim != 2 or v.shape[1] != len(self._slots):
            raise ModelError(f"expected vectors of {len(self._slots)} entries ({', '.join(self.names)}), "
                             f"got shape {np.shape(vectors)}", field="vector")
        n = v.shape[0]
        src = self._base if base is None else base
        if len(src) == 1 and n != 1:
            src = src.take(np.zeros(n, dtype=int))
        elif len(src) != n:
            raise ModelError(f"base has {len(src)} cases for {n} vectors", field="base")
        arr = src.copy()
        for j, s in enumerate(self._slots):
            self._set(arr, s, v[:, j] * self._factor(s))
        self.apply_links(arr)
        if labels is not None:
            arr.labels = list(labels)
        return arr

    def apply_links(self, arr: SystemArrays) -> SystemArrays:
        """Set every link follower from its leader, in place on ``arr`` (returned)."""
        for ln, lead, foll in self._links:
            for a, b in zip(lead, foll):
                val = self._get(arr, a).copy()
                if ln.kind == "mirror" and a.index == (_AXES.index(ln.axis),):
                    off = ln.offset * UNIT_FACTORS[self.units]["length"]
                    val = 2 * off - val
                self._set(arr, b, val)
        return arr

    def with_vector(self, vector) -> EngineSystem:
        """A new model with the values of ``vector`` (p,) (links applied).

        Raises ModelError when the values make it unphysical (negative rate,
        indefinite inertia, ...), naming the entry.
        """
        v = np.asarray(vector, float)
        if v.shape != (len(self._slots),):
            raise ModelError(f"expected a vector of {len(self._slots)} entries ({', '.join(self.names)}), "
                             f"got shape {v.shape}", field="vector")
        bad = [n for n, x in zip(self.names, v) if not np.isfinite(x)]
        if bad:
            raise ModelError(f"non-finite value for {', '.join(bad)}", field=bad[0])
        return self.to_arrays(v[None]).system(0, self.system, title=self.system.title)

    def within_bounds(self, vectors) -> np.ndarray:
        """(N,) bool: every entry within its bounds."""
        v = np.atleast_2d(np.asarray(vectors, float))
        return np.all((v >= self._lower) & (v <= self._upper), axis=-1)

    def __repr__(self):
        return f"ParameterSet({', '.join(self.names)}; units={self.units})"
