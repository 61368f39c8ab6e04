"""Parameters of one model as a vector: :class:`Parameter`, :class:`Link` and :class:`ParameterSet`.

:class:`ParameterSet` turns a model into a vector of named values (the input
file's units) and back, and N vectors into the batched arrays of
:class:`~engsim.model.arrays.SystemArrays` in one step: how DOE, Monte Carlo,
optimization and calibration drive the analysis.  Followers of a
:class:`Link` are set from their leaders on every call.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from engsim.errors import ModelError
from engsim.model.arrays import SystemArrays
from engsim.model.system import EngineSystem
from engsim.parameters.vocabulary import AXES as _AXES, UNIT_FACTORS, resolve

__all__ = ["Parameter", "Link", "ParameterSet"]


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

    Raises
    ------
    ModelError
        An unknown name, an entry named twice, or a link whose leader/follower do not fit (the message
        names the offending name).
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
            for s in resolve(p.name, self.layout, system=system):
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
            lead = resolve(ln.leader, self.layout, system=system)
            foll = resolve(ln.follower, self.layout, system=system)
            if any(s.field == "dynamic" for s in (*lead, *foll)):
                raise ModelError(f"link {ln.leader} -> {ln.follower}: dynamic parameters cannot be linked",
                                 field="link", hint="make each dynamic parameter free, or leave it fixed")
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

    @property
    def dynamic_indices(self) -> tuple:
        """Indices of the entries that are parameters of a mount's dynamic model (they do not move the
        arrays, hence not the modes: only :meth:`with_vector` and :meth:`as_vector` carry them)."""
        return tuple(i for i, s in enumerate(self._slots) if s.field == "dynamic")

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
        model = self.system if system is None else system
        return np.array([self._dynamic_value(model, s) / self._factor(s) if s.field == "dynamic"
                         else self._get(arr, s)[0] / self._factor(s) for s in self._slots])

    @staticmethod
    def _dynamic_value(system, slot) -> float:
        """SI value of a dynamic slot in ``system`` (ModelError where its mount's axis lacks the model)."""
        axis, param = slot.index
        dyn = system.mounts[slot.owner].dynamic[axis]
        if not hasattr(dyn, param):
            raise ModelError(f"{slot.name}: the model has no such dynamic parameter", field="system")
        return float(getattr(dyn, param))

    @staticmethod
    def _get(arr, slot):
        if slot.field == "dynamic":
            raise ModelError(f"{slot.name} is not held by the kernel's arrays", field="arrays")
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
        cols = [np.full(len(arr), self._dynamic_value(self.system, s) / self._factor(s)) if s.field == "dynamic"
                else self._get(arr, s) / self._factor(s) for s in self._slots]  # dynamic: the base model's
        return np.stack(cols, axis=-1) if self._slots else np.zeros((len(arr), 0))

    def bounds(self) -> tuple:
        """(lower, upper), each (p,) float in file units (+-inf where unbounded)."""
        return self._lower.copy(), self._upper.copy()

    def to_arrays(self, vectors, *, base: SystemArrays | None = None, labels=None,
                  dynamic: str = "refuse") -> SystemArrays:
        """N vectors (N, p) as N systems (the kernel's arrays); links applied.

        ``base`` (N or 1 cases) supplies the values not named (default: the base model).  The arrays do
        not hold the dynamic-model entries: ``dynamic="refuse"`` (the default) raises ModelError where a
        vector moves one from the base model's value (a study's cases or a calibration would silently not
        vary it); ``"ignore"`` leaves them out (the caller carries them, as :meth:`with_vector` does).
        """
        v = np.atleast_2d(np.asarray(vectors, float))
        if v.ndim != 2 or v.shape[1] != len(self._slots):
            raise ModelError(f"expected vectors of {len(self._slots)} entries ({', '.join(self.names)}), "
                             f"got shape {np.shape(vectors)}", field="vector")
        if dynamic not in ("refuse", "ignore"):
            raise ModelError(f"dynamic must be 'refuse' or 'ignore', got {dynamic!r}", field="dynamic")
        for j in self.dynamic_indices if dynamic == "refuse" else ():
            s = self._slots[j]
            if np.any(v[:, j] * self._factor(s) != self._dynamic_value(self.system, s)):
                raise ModelError(f"{s.name} is a parameter of a mount's dynamic model, which the kernel's arrays "
                                 "(the cases of a study, a calibration) do not hold", field=s.name,
                                 hint="vary it in an optimization (engsim optimize) or with "
                                      "engsim.studies.optimize.forced (forced_monte_carlo)")
        n = v.shape[0]
        src = self._base if base is None else base
        if len(src) == 1 and n != 1:
            src = src.take(np.zeros(n, dtype=int))
        elif len(src) != n:
            raise ModelError(f"base has {len(src)} cases for {n} vectors", field="base")
        arr = src.copy()
        for j, s in enumerate(self._slots):
            if s.field != "dynamic":  # dynamic parameters: not in the arrays (with_vector carries them)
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
        system = self.to_arrays(v[None], dynamic="ignore").system(0, self.system, title=self.system.title)
        return self.with_dynamic(system, v)

    def with_dynamic(self, system: EngineSystem, vector) -> EngineSystem:
        """``system`` with the dynamic-model entries of ``vector`` (p,) set (the others are not looked at).

        Raises ModelError naming the entry when a value is not physical (``m_f <= 0``, ...).
        """
        dyn = self.dynamic_indices
        if not dyn:
            return system
        mounts = list(system.mounts)
        for i in dyn:
            s = self._slots[i]
            axis, param = s.index
            m = mounts[s.owner]
            models = list(m.dynamic)
            try:
                models[axis] = dataclasses.replace(models[axis], **{param: float(vector[i]) * self._factor(s)})
            except ModelError as exc:
                raise ModelError(f"{s.name}: {exc.message}", field=s.name, hint=exc.hint) from None
            mounts[s.owner] = dataclasses.replace(m, dynamic=tuple(models))
        return dataclasses.replace(system, mounts=tuple(mounts))

    def within_bounds(self, vectors) -> np.ndarray:
        """(N,) bool: every entry within its bounds."""
        v = np.atleast_2d(np.asarray(vectors, float))
        return np.all((v >= self._lower) & (v <= self._upper), axis=-1)

    def __repr__(self):
        return f"ParameterSet({', '.join(self.names)}; units={self.units})"
