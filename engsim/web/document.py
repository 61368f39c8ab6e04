"""A model as TOML text, edited field by field: the editable fields of a file, one named edit, the mount
actions, and the TOML text written back.

Each field is named in the dotted form of the parameter vocabulary (:mod:`engsim.parameters.vocabulary`:
``mount1.rates.compression``, ``mount2.position.x``, ``engine.mass``, ``engine.inertia.xy``), and the keys
the vocabulary has no name for in the same form (``mount1.name``, ``mount1.between``,
``mount1.axes.compression.x``, ``engine.weight``, ``engine.products_of_inertia.xy``,
``engine.principal_axes_angles_deg.1.x``, ``gravity``).  Values are numbers as the file writes them, in
the file's units.  An edit never validates anything itself: the new text is read by the file reader,
whose message (file, line, field, hint) is the edit's error.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass

from engsim.errors import InputError
from engsim.io.toml_input import toml_string
from engsim.model.units import NAMES, check_unit_system

__all__ = ["Field", "fields", "apply_edit", "mount_action", "dumps", "loads", "body_tables", "mount_names",
           "RATE_ENTRIES", "INERTIA_ENTRIES"]

#: the entries of a vector along a mount's P, Q, R axes
RATE_ENTRIES = ("compression", "lateral", "fore_aft")
#: the entries of a symmetric 3x3 inertia, as the vocabulary names them
INERTIA_ENTRIES = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
_XYZ = ("x", "y", "z")
_ROWS = ("1", "2", "3")
_RATE_KEYS = {"rates", "viscous", "structural", "static_rates"}
_SYMMETRIC = {"inertia", "products_of_inertia"}
_KIND = {"mass": "mass", "cg": "length", "position": "length", "rates": "stiffness", "structural": "stiffness",
         "static_rates": "stiffness", "viscous": "viscous", "angles_deg": "angle", "principal_axes_angles_deg":
         "angle", "inertia": "inertia", "products_of_inertia": "inertia", "moments_of_inertia": "inertia",
         "axes": "none", "static_ratio": "none"}
_BARE = re.compile(r"[A-Za-z0-9_-]+")


@dataclass(frozen=True)
class Field:
    """One editable field: its dotted ``name``, ``value`` (a number or text), ``unit``, ``group``
    (``model``, ``bodies`` or ``mounts``), ``item`` (the body's or mount's name) and ``label``."""

    name: str
    value: object
    unit: str
    group: str
    item: str
    label: str

    def to_dict(self) -> dict:
        """The field as the page's JSON."""
        return {"name": self.name, "value": self.value, "unit": self.unit, "group": self.group, "item": self.item,
                "label": self.label}


def loads(text: str) -> dict:
    """The TOML document of ``text`` (the reader has accepted it before)."""
    return tomllib.loads(text)


def _key(k: str) -> str:
    return k if _BARE.fullmatch(k) else toml_string(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return v.isoformat()  # a TOML date or time


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _table(d: dict, path: list, lines: list):
    for k, v in d.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in d.items():
        dotted = ".".join(_key(p) for p in path + [k])
        if isinstance(v, dict):
            lines += ["", f"[{dotted}]"]
            _table(v, path + [k], lines)
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{dotted}]]"]
                _table(item, path + [k], lines)


def dumps(doc: dict) -> str:
    """TOML text of a document (keys in their order; tables after the keys of their parent)."""
    lines: list = []
    _table(doc, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def body_tables(doc: dict) -> list:
    """``(name, table)`` of each body: ``[engine]`` then each ``[[bodies]]``."""
    out = [(doc.get("engine", {}).get("name", "engine"), doc.get("engine", {}))]
    return out + [(b.get("name", f"body{i + 2}"), b) for i, b in enumerate(doc.get("bodies", []))
                  if isinstance(b, dict)]


def mount_names(doc: dict) -> list:
    """The name of each ``[[mounts]]`` entry, as the reader names it (``mountN`` without a ``name``)."""
    return [m.get("name", f"mount{i + 1}") if isinstance(m, dict) else f"mount{i + 1}"
            for i, m in enumerate(doc.get("mounts", []))]


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _entries(key: str, v):
    """``(suffix, index)`` of each scalar of the value ``v`` of ``key``, or None when not editable."""
    if _is_number(v) or (isinstance(v, str) and key != "units"):
        return [("", ())]
    if isinstance(v, list) and len(v) == 3 and all(_is_number(x) for x in v):
        names = RATE_ENTRIES if key in _RATE_KEYS else _XYZ
        return [(f".{n}", (i,)) for i, n in enumerate(names)]
    if isinstance(v, dict) and key == "axes":  # axes = {compression = [x, y, z], lateral = [x, y, z]}
        return [(f".{a}.{c}", (a, j)) for a, vec in v.items() if isinstance(vec, list) and len(vec) == 3
                and all(map(_is_number, vec)) for j, c in enumerate(_XYZ)]
    if isinstance(v, list) and v and all(isinstance(x, str) for x in v):
        return [("", ())]  # between: the names joined by commas
    if (isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) and len(r) == 3 and all(map(_is_number, r))
                                                    for r in v)):
        if key in _SYMMETRIC:
            return [(f".{n}", ij) for n, ij in INERTIA_ENTRIES.items()]
        rows = RATE_ENTRIES if key == "axes" else _ROWS
        return [(f".{r}.{c}", (i, j)) for i, r in enumerate(rows) for j, c in enumerate(_XYZ)]
    return None


def _get(v, index):
    for i in index:
        v = v[i]
    return ", ".join(v) if isinstance(v, list) else v


def _table_fields(owner: str, table: dict, group: str, units: str) -> list:
    out = []
    for key, v in table.items():
        for suffix, index in _entries(key, v) or ():
            kind = _KIND.get(key, "mass" if key == "mass" else None)
            unit = "N" if key == "weight" else (NAMES[units][kind] if kind else "")
            name = f"{owner}.{key}{suffix}" if owner else f"{key}{suffix}"
            out.append(Field(name, _get(v, index), unit, group, owner, f"{key} {suffix[1:].replace('.', ' ')}".strip()))
    return out


def _units(doc) -> str:
    try:
        return check_unit_system(doc.get("units", "SI"))
    except (ValueError, TypeError):
        return "SI"


def fields(doc: dict) -> list:
    """Every editable :class:`Field` of the document: the top-level numbers and title, each body's and
    each mount's keys (tables such as ``curves`` and ``dynamic`` are kept as they are, not edited)."""
    units = _units(doc)
    top = {k: v for k, v in doc.items() if not isinstance(v, dict) and not _is_table_array(v) and k != "units"}
    out = _table_fields("", top, "model", units)
    for name, table in body_tables(doc):
        out += _table_fields(name, table, "bodies", units)
    for name, table in zip(mount_names(doc), doc.get("mounts", [])):
        if isinstance(table, dict):
            out += _table_fields(name, table, "mounts", units)
    return out


def _typed(text: str, old):
    """The value typed as the file would hold it: a number or list where TOML reads one, else the text
    (which the reader then refuses with its message where a number belongs)."""
    if isinstance(old, str):
        return text
    if isinstance(old, list):  # between: "base, body"
        return [p.strip() for p in text.split(",")]
    if "#" in text or "\n" in text or "\r" in text:  # one value, never more TOML
        return text.strip()
    try:
        parsed = tomllib.loads(f"v = {text}")
    except (tomllib.TOMLDecodeError, ValueError):
        return text.strip()
    return parsed["v"] if set(parsed) == {"v"} else text.strip()


def _split(name: str, doc: dict):
    """``(table, key, entry suffix)`` of a field name (the longest owner that names a body or mount)."""
    owners = [(n, t) for n, t in body_tables(doc)] + list(zip(mount_names(doc), doc.get("mounts", [])))
    for owner, table in sorted(owners, key=lambda o: -len(o[0])):
        if name.startswith(owner + ".") and isinstance(table, dict):
            rest = name[len(owner) + 1:]
            key, _, suffix = rest.partition(".")
            return table, key, suffix
    key, _, suffix = name.partition(".")
    return doc, key, suffix


def apply_edit(doc: dict, name: str, text: str) -> dict:
    """The document with field ``name`` set to the typed ``text`` (a new document; ``doc`` is unchanged).

    Raises
    ------
    InputError
        For a name that is no field of the document (field ``name``).
    """
    import copy
    new = copy.deepcopy(doc)
    table, key, suffix = _split(name, new)
    entries = dict(_entries(key, table.get(key)) or ()) if key in table else {}
    index = entries.get(f".{suffix}" if suffix else "")
    if index is None or not isinstance(text, str):
        known = ", ".join(f.name for f in fields(doc)[:6])
        raise InputError(f"{name!r} is no editable field of this model (fields such as {known}, ...)",
                         field=name)
    if not index:
        table[key] = _typed(text, table[key])
        return new
    target = table[key]
    for i in index[:-1]:
        target = target[i]
    target[index[-1]] = _typed(text, target[index[-1]])
    if key in _SYMMETRIC and index[0] != index[1]:
        table[key][index[1]][index[0]] = target[index[-1]]
    return new


def _free_name(names, stem: str) -> str:
    stem = re.sub(r"\d+$", "", stem) or "mount"
    n = 1
    while f"{stem}{n}" in names:
        n += 1
    return f"{stem}{n}"


def mount_action(doc: dict, action: str, mount: str) -> dict:
    """The document with a mount added (a mount at ``mount``'s place and between its bodies, its rates,
    no angles, damping or tables), removed, or duplicated (an exact copy); the new mount is named as
    ``mount`` with the first free number (``mount5``, ``cradle7``).

    Raises
    ------
    InputError
        For an unknown action or mount (field ``mount``).
    """
    import copy
    new = copy.deepcopy(doc)
    names = mount_names(new)
    mounts = new.get("mounts", [])
    if action not in ("add", "remove", "duplicate"):
        raise InputError(f"unknown mount action {action!r}: add, remove or duplicate", field="action")
    if mount not in names:
        raise InputError(f"unknown mount {mount!r}: mounts are {', '.join(names)}", field="mount")
    i = names.index(mount)
    if action == "remove":
        del mounts[i]
        return new
    copied = copy.deepcopy(mounts[i])
    if action == "add":
        copied = {k: copied[k] for k in ("between", "position", "rates") if k in copied}
        copied["angles_deg"] = [0.0, 0.0, 0.0]
    for j, (m, n) in enumerate(zip(mounts, names)):  # the reader's default names made explicit, before the new one
        m.setdefault("name", n)
    mounts.insert(i + 1, {"name": _free_name(names, mount), **{k: v for k, v in copied.items() if k != "name"}})
    return new
