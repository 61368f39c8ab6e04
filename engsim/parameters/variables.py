"""Variables of a design or calibration: what may change, free within bounds or linked to another entry.

A :class:`Variable` is one ``[[variables]]`` table of a design file (or one
``[[calibration.parameters]]`` table of a measured-data file) as an object: a
parameter name with ``min``/``max``, or ``same_as`` another name, or
``mirror_of`` another position in a ``plane`` through the engine's C.G.  It
checks alone what it can (types, which keys go together, inverted bounds,
vector lengths where the name tells them); :func:`bind_variables` checks the
rest against a :class:`~engsim.model.arrays.Layout` (the names exist, the
links fit) and gives the bound :class:`VariableSpec` entries, which
:func:`variables_parameter_set` turns into a
:class:`~engsim.parameters.ParameterSet`.  :func:`read_variables` reads the
tables of a TOML file through both, with the file's lines in its messages.

Every refusal is a :class:`~engsim.errors.ModelError` naming the field
(``min``, ``variables[1].same_as``): the file readers re-raise it as an
:class:`~engsim.errors.InputError` located at the line of that key.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import KW_ONLY, dataclass, field

from engsim.errors import ModelError
from engsim.model.system import EngineSystem
from engsim.parameters.parameter_set import Link, Parameter, ParameterSet
from engsim.parameters.vocabulary import AXES, UNIT_FACTORS, VOCABULARY_HINT, entry_names, resolve

__all__ = ["Variable", "VariableSpec", "PLANES", "VARIABLE_KEYS", "bind_variables", "read_variables",
           "variables_parameter_set", "variables_from_tables", "bound_vector", "is_number", "field_line"]

#: Mirror planes and the axis each one mirrors (through the engine's C.G.).
PLANES = {"xz": "y", "xy": "z", "yz": "x"}
#: The keys of a variable's table (besides those a caller reads itself).
VARIABLE_KEYS = ("name", "min", "max", "same_as", "mirror_of", "plane")


def is_number(v) -> bool:
    """A real number (int or float, not bool, not NaN)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)


def bound_vector(value, n, *, finite, what, entries, fld, scalar_ok=True, hint="") -> list:
    """A bound as ``n`` floats: one number for all entries (when ``scalar_ok``) or exactly ``n``.

    Raises ModelError (field ``fld``) for anything else: not numbers, not finite (``finite``), the wrong count.
    """
    many = isinstance(value, (list, tuple))
    vals = list(value) if many else [value]
    if not all(is_number(v) for v in vals) or (finite and not all(math.isfinite(v) for v in vals)):
        raise ModelError(f"{what} must be {'finite ' if finite else ''}numbers, got {_shown(value)!r}", field=fld,
                         hint=hint or f"one number, or {n} ({', '.join(entries)})")
    if many and len(vals) != n or (not many and not scalar_ok):
        got = f"{len(vals)} number{'s' if len(vals) != 1 else ''}"
        raise ModelError(f"{what} has {got}, expected {n}", field=fld,
                         hint=hint or f"one per entry: {', '.join(entries)}")
    return [float(v) for v in vals] * (1 if many else n)


def _shown(value):
    """A bound as the file wrote it (a tuple the object stores is shown as the list the file had)."""
    return list(value) if isinstance(value, tuple) else value


def _frozen_bound(value):
    """A list (or numpy array) bound kept as a tuple (the objects are frozen and hashable), a numpy scalar as
    its Python number, anything else as given."""
    if hasattr(value, "tolist") and not isinstance(value, (list, tuple)):
        value = value.tolist()
    return tuple(value) if isinstance(value, list) else value


@dataclass(frozen=True)
class Variable:
    """What may change: ``name`` free within ``min``/``max``, or linked (``same_as``, ``mirror_of``).

    Parameters
    ----------
    name : str
        A parameter name of :mod:`engsim.parameters` (``"mount1.rates"``, ``"engine.cg.z"``): a vector
        name stands for all its entries.
    min, max : float or list of float
        Absolute bounds of a free variable, in the input file's units: one number for every entry, or one
        per entry.
    same_as : str
        Linked, not free: the entries take the values of this parameter (free or fixed).
    mirror_of : str
        Linked: this position (or C.G.) mirrored in ``plane`` through the engine's C.G.
    plane : ``"xz"``, ``"xy"`` or ``"yz"``
        The mirror plane of ``mirror_of`` (``"xz"``: ``y -> 2 cg.y - y``).

    Raises
    ------
    ModelError
        What is wrong without a model (field ``name``, ``min``, ``max``, ``same_as``, ``mirror_of`` or
        ``plane``).

    Notes
    -----
    The names and the layout are checked by :func:`bind_variables`.
    """

    name: str
    _: KW_ONLY
    min: float | tuple | None = None
    max: float | tuple | None = None
    same_as: str | None = None
    mirror_of: str | None = None
    plane: str | None = None
    #: the line of its table in a file (for messages; not part of the value)
    line: int | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        for side in ("min", "max"):
            object.__setattr__(self, side, _frozen_bound(getattr(self, side)))
        name = self.name
        if not isinstance(name, str) or not name:
            raise ModelError(f"a parameter name must be a non-empty string, got {name!r}", field="name",
                             hint=VOCABULARY_HINT)
        links = [k for k in ("same_as", "mirror_of") if getattr(self, k) is not None]
        if len(links) > 1:
            raise ModelError("give same_as or mirror_of, not both", field="mirror_of")
        if links:
            self._check_link(links[0])
        else:
            self._check_free()

    def _check_link(self, key):
        leader = getattr(self, key)
        for side in ("min", "max"):
            if getattr(self, side) is not None:
                raise ModelError(f"{self.name} is linked ({key}) and takes its value from {leader!r}: it has no "
                                 f"{side}", field=side, hint=f"drop {side}, or drop {key} to make it free")
        if not isinstance(leader, str) or not leader:
            raise ModelError(f"{key} must be a parameter name", field=key)
        if key == "mirror_of":
            if not isinstance(self.plane, str) or self.plane not in PLANES:
                raise ModelError(f"mirror plane must be \"xz\", \"xy\" or \"yz\", got {self.plane!r}", field="plane",
                                 hint="xz mirrors y through the engine's C.G. (y -> 2 cg.y - y)")
        elif self.plane is not None:
            raise ModelError("plane belongs to mirror_of", field="plane", hint="drop it, or use mirror_of")

    def _check_free(self):
        if self.plane is not None:
            raise ModelError("plane belongs to mirror_of", field="plane", hint="drop it, or use mirror_of")
        names = entry_names(self.name)  # None: not of the vocabulary (bind_variables says why)
        for side in ("min", "max"):
            value = getattr(self, side)
            if value is None:
                raise ModelError(f"{self.name}: missing {side}", field=side,
                                 hint="a free variable needs min and max (absolute, in the input file's units), "
                                      "or same_as / mirror_of to link it")
            if names is not None:
                bound_vector(value, len(names), finite=True, what=f"{self.name}: {side}", entries=names, fld=side)
                continue
            vals = list(value) if isinstance(value, tuple) else [value]
            if not all(is_number(v) and math.isfinite(v) for v in vals):
                raise ModelError(f"{self.name}: {side} must be finite numbers, got {_shown(value)!r}",
                                 field=side, hint="one number, or one per entry")
        if names is not None:
            _check_bounds(self.name, names, self.min, self.max)

    @property
    def linked(self) -> bool:
        """True for ``same_as`` / ``mirror_of``."""
        return self.same_as is not None or self.mirror_of is not None

    @property
    def leader(self) -> str:
        """The name a linked variable takes its values from (``""`` when free)."""
        return self.same_as or self.mirror_of or ""


def _check_bounds(name, names, lo_value, hi_value) -> tuple:
    """(lower, upper) of a free variable with the scalar entries ``names``, each checked."""
    bounds = {side: bound_vector(v, len(names), finite=True, what=f"{name}: {side}", entries=names, fld=side)
              for side, v in (("min", lo_value), ("max", hi_value))}
    for n, lo, hi in zip(names, bounds["min"], bounds["max"]):
        if lo > hi:
            raise ModelError(f"inverted bound for {n}: min {lo:g} > max {hi:g}", field="min", hint="swap min and max")
    return tuple(bounds["min"]), tuple(bounds["max"])


@dataclass(frozen=True)
class VariableSpec:
    """One variable bound to a layout: free (``lower``/``upper`` per scalar entry) or linked."""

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


def _prefixed(exc: ModelError, where: str) -> ModelError:
    """``exc`` with its field under ``where`` (``min`` -> ``variables[1].min``)."""
    return ModelError(exc.message, field=f"{where}.{exc.field}" if exc.field else where, hint=exc.hint)


def _bind_one(v: Variable, layout, where: str) -> VariableSpec:
    """One variable against ``layout``: the name exists, the link fits (fields under ``where``)."""
    try:
        slots = resolve(v.name, layout)
    except ModelError as exc:
        raise ModelError(exc.message, field=f"{where}.name", hint=exc.hint) from None
    names = tuple(sl.name for sl in slots)
    if not v.linked:
        try:
            lower, upper = _check_bounds(v.name, names, v.min, v.max)
        except ModelError as exc:
            raise _prefixed(exc, where) from None
        return VariableSpec(name=v.name, entries=names, lower=lower, upper=upper, line=v.line)
    key = "same_as" if v.same_as is not None else "mirror_of"
    try:
        lead = resolve(v.leader, layout)
    except ModelError as exc:
        raise ModelError(f"{key} names a missing entry: {exc.message}", field=f"{where}.{key}", hint=exc.hint) from None
    if len(lead) != len(slots) or any((a.field, a.index) != (b.field, b.index) for a, b in zip(lead, slots)):
        raise ModelError(f"{v.name} and {v.leader} address different quantities", field=f"{where}.{key}",
                         hint="link like with like, e.g. mount3.rates to mount2.rates")
    if any(a.name == b.name for a, b in zip(lead, slots)):
        raise ModelError(f"{v.name} is linked to itself", field=f"{where}.{key}")
    if key == "mirror_of" and slots[0].field not in ("positions", "cg"):
        raise ModelError(f"only positions and C.G.s can be mirrored, not {v.name}", field=f"{where}.mirror_of",
                         hint="use same_as for other quantities")
    return VariableSpec(name=v.name, entries=names, same_as=v.same_as or "", mirror_of=v.mirror_of or "",
                        plane=v.plane or "", line=v.line)


def bind_variables(variables, layout, *, section: str = "variables") -> list:
    """The :class:`VariableSpec` of each :class:`Variable` on ``layout``, checked together.

    Each name must address entries of the layout, each entry be named once, links be between like
    quantities and not chained, and at least one variable be free.  Raises ModelError with the field
    under ``section`` (``variables[2].same_as``).
    """
    out, owner = [], {}  # owner: scalar name -> index of the entry that sets it
    for i, v in enumerate(variables):
        where = f"{section}[{i}]"
        if not isinstance(v, Variable):
            raise ModelError(f"expected a Variable, got {type(v).__name__}", field=where,
                             hint="Variable(\"mount1.rates\", min=..., max=...)")
        spec = _bind_one(v, layout, where)
        for n in spec.entries:
            if n in owner:
                raise ModelError(f"{n} is already set by {section}[{owner[n]}] ({out[owner[n]].name})",
                                 field=f"{where}.name", hint="name each entry once (a vector name covers all its "
                                                             "entries)")
            owner[n] = i
        out.append(spec)
    followers = {n: i for i, v in enumerate(out) if v.linked for n in v.entries}
    for i, v in enumerate(out):
        if v.linked:
            key = "same_as" if v.same_as else "mirror_of"
            chained = [n for n in (sl.name for sl in resolve(v.leader, layout)) if n in followers]
            if chained:
                j = followers[chained[0]]
                raise ModelError(f"{key} names {v.leader}, which is itself linked ({section}[{j}], {out[j].name})",
                                 field=f"{section}[{i}].{key}", hint=f"link to {out[j].leader} instead")
    if not any(not v.linked for v in out):
        raise ModelError("every variable is linked: nothing is free to change", field=section,
                         hint="give at least one variable min and max")
    return out


def variables_parameter_set(variables, system: EngineSystem, *, units: str = "SI") -> ParameterSet:
    """The free :class:`VariableSpec` entries (with bounds) and the linked ones as links, on ``system``
    (a mirror plane passes through the engine's C.G.)."""
    params = [Parameter(n, lo, hi) for v in variables if not v.linked for n, lo, hi in zip(v.entries, v.lower, v.upper)]
    links = []
    for v in variables:
        if v.same_as:
            links.append(Link.equal(v.same_as, v.name))
        elif v.mirror_of:
            offset = float(system.body.cg[AXES.index(PLANES[v.plane])]) / UNIT_FACTORS[units]["length"]
            links.append(Link.mirror(v.mirror_of, v.name, axis=PLANES[v.plane], offset=offset))
    return ParameterSet(system, params, links=links, units=units)


def field_line(fld, entries, line_of, *, section: str, fallback=None):
    """The line of the key a ModelError's field names in the ``section`` tables of a file.

    ``fld``: ``section[i].key`` or ``section``; ``entries``: the parsed tables; ``line_of(i, key)``: the
    line of ``key`` in table ``i`` (its header line for ``key=None``; None when the table has no header of its
    own); ``fallback``: {key: other key} whose line stands in when ``key`` is absent (a missing plane is
    reported at its ``mirror_of``).  An absent key is reported at the table's header.
    """
    m = re.match(rf"^{re.escape(section)}(?:\[(?P<index>\d+)\])?(?:\.(?P<key>\w+))?$", fld or "")
    if not m:
        return None
    if m.group("index") is None:
        return line_of(0, None) if entries else None
    i, key = int(m.group("index")), m.group("key")
    e = entries[i] if i < len(entries) and isinstance(entries[i], dict) else {}
    if key is not None and key not in e:
        key = (fallback or {}).get(key)
        key = key if key in e else None
    return line_of(i, key)


def variables_from_tables(entries, *, section: str = "variables", extra_keys=(), layout=None) -> list:
    """The :class:`Variable` of each parsed table (a file's ``[[variables]]``), in order.

    Checks what only a file can get wrong (an entry that is not a table, a missing name, an unknown key;
    ``extra_keys`` are further keys the caller reads itself) and, given a ``layout``, that each name exists
    before its other keys are looked at.  Raises ModelError with the field under ``section``.
    """
    variables = []
    for i, e in enumerate(entries):
        where = f"{section}[{i}]"
        if not isinstance(e, dict):
            raise ModelError("expected a table", field=where)
        if e.get("name") is None:
            raise ModelError("missing name", field=f"{where}.name", hint="name = \"mount1.rates\" (a parameter name)")
        if layout is not None:
            try:
                resolve(e["name"], layout)
            except ModelError as exc:
                raise ModelError(exc.message, field=f"{where}.name", hint=exc.hint) from None
        bad = sorted(set(e) - {*VARIABLE_KEYS, *extra_keys})
        if bad:
            raise ModelError(f"unknown key {bad[0]!r}", field=f"{where}.{bad[0]}",
                             hint="a variable has name and min/max, or same_as, or mirror_of with plane")
        try:
            variables.append(Variable(e["name"], **{k: e[k] for k in VARIABLE_KEYS[1:] if k in e}))
        except ModelError as exc:
            raise _prefixed(exc, where) from None
    return variables


def read_variables(entries, starts, *, layout, err, key_line, span, section: str = "variables",
                   extra_keys=()) -> list:
    """The ``[[variables]]`` entries of a design file (or a file with the same syntax: the
    ``[[calibration.parameters]]`` of a measured-data file), checked against ``layout``.

    ``entries``: the parsed list of tables; ``starts``: 0-based lines of their headers;
    ``err(msg, field, hint, line)`` makes the InputError; ``key_line(key, start, end)`` (1-based line of
    ``key`` between the 0-based lines ``start`` and ``end``, None if absent) and ``span(starts, i)``
    (``(start, end)`` of table ``i``) locate keys; ``section`` names the entries in messages;
    ``extra_keys`` are further keys the caller reads itself.  Each table becomes a :class:`Variable`
    (:func:`variables_from_tables`), bound by :func:`bind_variables`.  Returns the :class:`VariableSpec` list.
    """
    def line_of(i, key):
        if i >= len(starts):
            return None
        s, t = span(starts, i)
        return s + 1 if key is None else key_line(key, s, t)

    try:
        variables = variables_from_tables(entries, section=section, extra_keys=extra_keys, layout=layout)
        variables = [dataclasses.replace(v, line=line_of(i, None)) for i, v in enumerate(variables)]
        return bind_variables(variables, layout, section=section)
    except ModelError as exc:
        raise err(exc.message, exc.field, exc.hint,
                  field_line(exc.field, entries, line_of, section=section, fallback={"plane": "mirror_of"})) from None
