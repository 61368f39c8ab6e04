"""The design file reader: TOML -> the :class:`~engsim.studies.optimize.spec.DesignSpec` objects.

:func:`read_design` parses the file, builds the spec's objects from its
tables (each constructor checks its table) and resolves the spec on the
system (:func:`~engsim.studies.optimize.binding.resolve_design` checks names,
lengths and links), so a design file and the Python API share every rule and
message.  A refusal is one located :class:`~engsim.errors.InputError`: the
file, the line of the key the object's ModelError names
(:class:`~engsim.io.locate.TomlLocator`), the field and a hint.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from engsim.errors import InputError, ModelError
from engsim.io.locate import TomlLocator
from engsim.io.toml_input import load_toml_text
from engsim.model.arrays import Layout
from engsim.model.system import EngineSystem
from engsim.parameters.variables import field_line, variables_from_tables
from engsim.studies.optimize.binding import resolve_design
from engsim.studies.optimize.spec import (OBJECTIVES, QUANTITIES, Constraint, DesignSpec, Objective,
                                          OptimizerSettings, check_ke_mass, constraint_key_error,
                                          objective_key_error)

__all__ = ["read_design", "DESIGN_KEYS"]

#: The top-level keys and tables of a design file.
DESIGN_KEYS = ("variables", "constraints", "objective", "ke_mass", "optimizer")
_CONSTRAINT_KEYS = ("by", "min", "max", "ratio", "gravity", "idle_rpm", "cylinders", "mount", "frequencies_hz",
                    "excite", "axis", "orders", "rpm")
_OBJECTIVE_KEYS = ("maximize", "minimize", "crank_axis", "idle_rpm", "cylinders", "torque_amplitude", "harmonics",
                   "damping", "rate_tolerance_percent", "corners", "mount", "frequencies_hz", "excite", "orders",
                   "rpm")
_SETTINGS = ("effort", "generations", "population", "polish_iterations", "polish_starts")
#: a missing key reported at another one's line: a mirror's plane at its mirror_of, a magnitude's max at its min
_FALLBACK = {"variables": {"plane": "mirror_of"}, "constraints": {"max": "min"}}


def read_design(path, system: EngineSystem, *, units: str = "SI", crank_train=None) -> DesignSpec:
    """Parse and check a design file against ``system`` (whose input file has ``units``; ``crank_train``:
    its ``[crank_train]``, which ``max_order_mount_force_n`` needs).

    Returns the :class:`~engsim.studies.optimize.spec.DesignSpec` the file describes (what the Python
    API builds), already checked against ``system``'s layout.

    Raises
    ------
    InputError
        One line naming the file, line and entry: unknown parameter, inverted
        bound, link to a missing entry, unknown quantity, wrong lengths, ...
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read design file ({getattr(exc, 'strerror', None) or exc})",
                         path=str(path)) from None
    doc = load_toml_text(text, str(path))
    lines = _Lines(TomlLocator(text[1:] if text.startswith("\ufeff") else text), doc)
    try:
        spec = _build(doc, Layout.of(system), lines.loc, units=units, path=str(path))
        if crank_train is not None:
            spec = dataclasses.replace(spec, crank_train=crank_train)
        resolve_design(system, spec)
    except ModelError as exc:
        raise InputError(exc.message, path=str(path), line=lines.of(exc.field), field=exc.field,
                         hint=exc.hint) from None
    return spec


class _Lines:
    """The line of the key a field names (``constraints[1].min``, ``objective.corners``, ``ke_mass``)."""

    _FIELD = re.compile(r"^(?P<table>\w+)(?:\[(?P<index>\d+)\])?(?:\.(?P<key>\w+))?$")

    def __init__(self, loc: TomlLocator, doc: dict):
        self.loc, self.doc = loc, doc

    def of(self, fld):
        m = self._FIELD.match(fld or "")
        table = m.group("table") if m else None
        if table in ("variables", "constraints"):
            entries = self.doc.get(table)
            entries = entries if isinstance(entries, list) else []
            if m.group("index") is None:
                heads = self.loc.headers(table)
                return heads[0] if heads else self.loc.find(None, None, table)
            return field_line(fld, entries, lambda i, key: self._in_array(table, i, key), section=table,
                              fallback=_FALLBACK[table])
        if table in ("objective", "optimizer"):
            heads = self.loc.headers(table)
            key = m.group("key")
            if key is None:
                return heads[0] if heads else self.loc.find(None, None, table)
            body = self.doc.get(table)
            return None if not heads else self.loc.find(table, 0, key if isinstance(body, dict) and key in body
                                                        else None)
        if table is not None and table in self.doc:  # a top-level key (ke_mass, an unknown one) or table
            heads = self.loc.headers(table)
            return self.loc.find(None, None, table) or (heads[0] if heads else None)
        heads = self.loc.headers("variables")  # what the parameter layer refuses: the variables
        return heads[0] if heads else None

    def _in_array(self, table, i, key):
        if i >= len(self.loc.headers(table)):
            return None  # an inline table: no header of its own
        return self.loc.find(table, i, key)


def _prefixed(exc: ModelError, where: str) -> ModelError:
    return ModelError(exc.message, field=f"{where}.{exc.field}" if exc.field else where, hint=exc.hint)


def _build(doc: dict, layout, loc: TomlLocator, *, units: str, path: str) -> DesignSpec:
    """The spec's objects from the parsed tables (ModelError with the field of the offending key); each
    variable and constraint keeps the line of its table's header (``loc``) for later messages."""
    unknown = sorted(set(doc) - set(DESIGN_KEYS))
    if unknown:
        raise ModelError(f"unknown key {unknown[0]!r}", field=unknown[0],
                         hint="allowed: [[variables]], [[constraints]], [objective], ke_mass, [optimizer]")
    ke_mass = check_ke_mass(doc.get("ke_mass", "full"))
    entries = doc.get("variables")
    variables = entries
    if isinstance(entries, list):
        heads = loc.headers("variables")
        variables = [dataclasses.replace(v, line=heads[i] if i < len(heads) else None)
                     for i, v in enumerate(variables_from_tables(entries, layout=layout))]
    cons = doc.get("constraints", [])
    if not isinstance(cons, list):
        raise ModelError("constraints must be [[constraints]] tables", field="constraints")
    heads = loc.headers("constraints")
    constraints = [dataclasses.replace(_constraint(c, f"constraints[{i}]"), line=heads[i] if i < len(heads) else None)
                   for i, c in enumerate(cons)]
    objective = _objective(doc.get("objective"))
    opt = doc.get("optimizer", {})
    if not isinstance(opt, dict):
        raise ModelError("[optimizer] must be a table", field="optimizer")
    bad = sorted(set(opt) - set(_SETTINGS))
    if bad:
        raise ModelError(f"unknown key {bad[0]!r}", field=f"optimizer.{bad[0]}",
                         hint="allowed: effort, generations, population, polish_iterations, polish_starts")
    try:
        settings = OptimizerSettings(**opt)
    except ModelError as exc:
        raise _prefixed(exc, "optimizer") from None
    return DesignSpec(variables=variables, constraints=constraints, objective=objective,
                      ke_mass=ke_mass, settings=settings, units=units, path=path)


def _constraint(c, where: str) -> Constraint:
    """One ``[[constraints]]`` table as a :class:`Constraint`."""
    if not isinstance(c, dict):
        raise ModelError("expected a table", field=where)
    q = c.get("quantity")
    try:
        if isinstance(q, str) and q in QUANTITIES:
            bad = sorted(set(c) - {"quantity", *QUANTITIES[q]})
            if bad:
                raise constraint_key_error(q, bad[0])
        return Constraint(q, **{k: c[k] for k in _CONSTRAINT_KEYS if k in c})
    except ModelError as exc:
        raise _prefixed(exc, where) from None


def _objective(obj) -> Objective:
    """The ``[objective]`` table as an :class:`Objective`."""
    if not isinstance(obj, dict):
        raise ModelError("missing [objective]", field="objective",
                         hint=f"e.g. [objective] maximize = \"min_dominant_kinetic_energy_percent\"; objectives: "
                              f"{', '.join(OBJECTIVES)}")
    senses = [k for k in ("maximize", "minimize") if k in obj]
    try:
        name = obj[senses[0]] if len(senses) == 1 else None
        if isinstance(name, str) and name in OBJECTIVES and OBJECTIVES[name][0] == senses[0]:
            bad = sorted(set(obj) - {senses[0], *OBJECTIVES[name][1]})
            if bad:
                raise objective_key_error(name, bad[0])
        return Objective(**{k: obj[k] for k in _OBJECTIVE_KEYS if k in obj})
    except ModelError as exc:
        raise _prefixed(exc, "objective") from None
