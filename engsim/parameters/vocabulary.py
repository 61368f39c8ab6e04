"""The parameter vocabulary: which scalar of a model a parameter name addresses.

A name such as ``mount1.rates`` or ``engine.inertia.xy`` resolves, against a
:class:`~engsim.model.arrays.Layout`, to :class:`Slot` s -- one per scalar,
each a field, owner and index of :class:`~engsim.model.arrays.SystemArrays`
(the vocabulary is that of :mod:`engsim.parameters`).  Names of the study
file's former vocabulary are refused with the new spelling as a hint.
"""


from __future__ import annotations

import re
from dataclasses import dataclass

from engsim.errors import ModelError
from engsim.model.system import HydraulicMount, MaxwellMount
from engsim.model.units import UNIT_SYSTEMS, to_si

__all__ = ["Slot", "UNIT_FACTORS", "ROTATIONAL_QTY", "AXES", "DYNAMIC_AXES", "DYNAMIC_PARAMS", "DECOUPLER_PARAMS",
           "model_params",
           "scalar_names", "resolve",
           "dynamic_names", "old_name_hint", "entry_names"]

#: Factor that converts a value in each unit system to SI, per kind of quantity.
UNIT_FACTORS = {u: {q: to_si(u, q) for q in ("mass", "length", "stiffness", "viscous", "inertia", "angle",
                                            "rot_stiffness", "rot_viscous")}
                for u in UNIT_SYSTEMS}

#: The three axes of a position or C.G. entry.
AXES = ("x", "y", "z")
_AXES = AXES
_RATE_AXES = ("compression", "lateral", "fore_aft")
#: The axes of a mount's ``dynamic`` entries (those of its rates).
DYNAMIC_AXES = _RATE_AXES
#: The decoupler's parameters of the vocabulary (pinned), where the hydraulic model has them.
DECOUPLER_PARAMS = tuple(p for p in ("decoupler_mass", "decoupler_damping", "decoupler_gap")
                         if p in HydraulicMount.PARAMS)
_HYDRAULIC_UNITS = dict(zip(HydraulicMount.PARAMS, HydraulicMount.UNITS))
#: Parameters of each dynamic model (``Mount.dynamic``'s kind) and their unit kinds, in the model's order
#: (the decoupler's only on a mount that has one: :func:`model_params`).
DYNAMIC_PARAMS = {"hydraulic": {p: _HYDRAULIC_UNITS[p] for p in ("k_r", "c_r", "m_f", "c_f", "k_f", "k_b")
                                + DECOUPLER_PARAMS},
                  "maxwell": dict(zip(MaxwellMount.PARAMS, MaxwellMount.UNITS))}
_DYNAMIC_KIND = {n: k for table in DYNAMIC_PARAMS.values() for n, k in table.items()}


def model_params(model) -> dict:
    """{parameter: unit kind} of one dynamic model in the vocabulary ({} for a table or None): a hydraulic
    model's decoupler parameters only where it has a decoupler."""
    table = DYNAMIC_PARAMS.get(getattr(model, "kind", None), {})
    if getattr(model, "kind", None) == "hydraulic" and not getattr(model, "has_decoupler", False):
        table = {p: k for p, k in table.items() if p not in DECOUPLER_PARAMS}
    return table
_INERTIA = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}

# quantity -> (SystemArrays field, entry names, unit kind)
_BODY_QTY = {"mass": ("mass", None, "mass"), "cg": ("cg", _AXES, "length"),
             "inertia": ("inertia", tuple(_INERTIA), "inertia")}
_MOUNT_QTY = {"position": ("positions", _AXES, "length"), "rates": ("rates", _RATE_AXES, "stiffness"),
              "angles_deg": ("angles", _AXES, "angle"), "viscous": ("viscous", _RATE_AXES, "viscous"),
              "structural": ("structural", _RATE_AXES, "stiffness"),
              # about compression, lateral, fore_aft (N*m/rad, N*m*s/rad; N*mm/rad in mm files)
              "rotational_rates": ("rotational_rates", _RATE_AXES, "rot_stiffness"),
              "rotational_viscous": ("rotational_viscous", _RATE_AXES, "rot_viscous"),
              "rotational_structural": ("rotational_structural", _RATE_AXES, "rot_stiffness")}
#: A mount's rotational quantities of the vocabulary (listed by :func:`engsim.analysis.sensitivity.vocabulary`
#: only for a mount that has rotational rates or damping, so other files' parameter lists stay as they were).
ROTATIONAL_QTY = ("rotational_rates", "rotational_viscous", "rotational_structural")


@dataclass(frozen=True)
class Slot:
    """One scalar of the model: ``field[case, owner, index...]`` of :class:`SystemArrays`.

    ``field`` is one of mass, cg, inertia (owner: a body index) or positions,
    rates, angles, viscous, structural, rotational_rates, rotational_viscous,
    rotational_structural (owner: a mount index); ``kind`` the unit kind (mass,
    length, stiffness, viscous, inertia, angle, rot_stiffness, rot_viscous).  An
    off-diagonal inertia entry sets both (i, j) and (j, i).  ``field``
    ``"dynamic"`` is a parameter of a mount's dynamic model, not an array of
    :class:`SystemArrays`: ``index`` is ``(axis index, parameter name)`` (it
    does not move the modes).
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


def _dynamic_slots(name, owner, idx, rest, system) -> list:
    """The slots of ``<mount>.dynamic.<axis>[.<parameter>]`` (``rest``: the parts after the mount)."""
    if len(rest) < 2 or len(rest) > 3 or rest[1] not in DYNAMIC_AXES:
        raise ModelError(f"unknown parameter {name!r}: a dynamic parameter is {owner}.dynamic.<axis>.<parameter> "
                         f"with the axis {', '.join(DYNAMIC_AXES)}", field="name",
                         hint=f"e.g. {owner}.dynamic.compression.m_f")
    axis = DYNAMIC_AXES.index(rest[1])
    if system is None:
        if len(rest) == 2:
            raise ModelError(f"{name!r} needs the model to tell its parameters", field="name",
                             hint=f"name one: {owner}.dynamic.{rest[1]}.m_f")
        if rest[2] not in _DYNAMIC_KIND:
            raise ModelError(f"unknown parameter {name!r}: dynamic parameters are {', '.join(_DYNAMIC_KIND)}",
                             field="name", hint=f"e.g. {owner}.dynamic.{rest[1]}.m_f")
        return [Slot(name, "dynamic", idx, (axis, rest[2]), _DYNAMIC_KIND[rest[2]])]
    dyn = system.mounts[idx].dynamic[axis]
    table = model_params(dyn)
    if not table:
        what = "no dynamic model" if dyn is None else f"a {dyn.kind} (no parameters)"
        raise ModelError(f"unknown parameter {name!r}: {owner} has {what} on its {rest[1]} axis", field="name",
                         hint="dynamic parameters exist on an axis with a hydraulic or maxwell model")
    if len(rest) == 3 and rest[2] not in table:
        raise ModelError(f"unknown parameter {name!r}: the {dyn.kind} model of {owner}.{rest[1]} has "
                         f"{', '.join(table)}", field="name",
                         hint=f"e.g. {owner}.dynamic.{rest[1]}.{next(iter(table))}")
    chosen = tuple(table) if len(rest) == 2 else (rest[2],)
    return [Slot(f"{owner}.dynamic.{rest[1]}.{p}", "dynamic", idx, (axis, p), table[p]) for p in chosen]


def dynamic_names(system) -> tuple:
    """Every dynamic parameter name of ``system`` (mounts in order, axes in order, each model's parameters)."""
    out = []
    for m in system.mounts:
        for axis, dyn in zip(DYNAMIC_AXES, m.dynamic):
            out += [f"{m.name}.dynamic.{axis}.{p}" for p in model_params(dyn)]
    return tuple(out)


def resolve(name: str, layout, *, system=None) -> list:
    """The scalar slots a parameter name addresses (one for a scalar name, 3 or 6 for a vector).

    ``<mount>.dynamic.<axis>.<parameter>`` (``k_r``, ``c_r``, ``m_f``, ``c_f``, ``k_f``, ``k_b`` of a
    hydraulic model, and ``decoupler_mass``, ``decoupler_damping``, ``decoupler_gap`` where it has a
    decoupler; ``k0``, ``k1``, ``c1`` of a Maxwell model) addresses a parameter of the mount's dynamic
    model on that axis; with ``system`` (the model of ``layout``) the model must have it there, and
    ``<mount>.dynamic.<axis>`` stands for all of its parameters.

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
    if what == "mount" and rest and rest[0] == "dynamic":
        return _dynamic_slots(name, owner, idx, rest, system)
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


def scalar_names(name: str, layout, *, system=None) -> list:
    """The scalar names a (possibly vector) parameter name stands for."""
    return [s.name for s in resolve(name, layout, system=system)]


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


#: The vocabulary in general (the hint of a name refused before any layout is known).
VOCABULARY_HINT = ("a parameter name such as engine.mass, engine.cg.z, engine.inertia.xy, mount1.rates, "
                   "mount1.rates.compression, mount1.position.z or mount1.angles_deg.y")


def entry_names(name) -> tuple | None:
    """The scalar names ``name`` stands for, as :func:`resolve` names them, where the name alone tells.

    The entries of a quantity do not depend on the layout (``mount1.rates`` is
    ``mount1.rates.compression|lateral|fore_aft`` whatever the mounts), so a
    bound's length can be checked before a system is known.  None where the
    quantity or entry is not of the vocabulary (:func:`resolve` then says why).
    """
    if not isinstance(name, str):
        return None
    parts = name.split(".")
    if len(parts) == 4 and parts[1] == "dynamic" and parts[2] in DYNAMIC_AXES and parts[3] in _DYNAMIC_KIND:
        return (name,)
    if len(parts) not in (2, 3) or not parts[0]:
        return None
    quantity = parts[1]
    table = _BODY_QTY if quantity in _BODY_QTY else _MOUNT_QTY if quantity in _MOUNT_QTY else None
    if table is None:
        return None
    entries = table[quantity][1]
    if entries is None:
        return (name,) if len(parts) == 2 else None
    if len(parts) == 3:
        return (name,) if parts[2] in entries else None
    return tuple(f"{name}.{e}" for e in entries)
