"""engsim's modern TOML input: reader (tomllib) and writer.

Every field of the legacy file, plus mount names, a title and the gravity.
SI by default; ``units = "mm"`` selects the units the industry uses
(mm, N/mm, N*s/mm, kg*mm^2; mass in kg, weight in N, angles always in
degrees, gravity always in m/s^2).  See the README for a complete example.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np

from engsim.errors import InputError, ModelError
from engsim.model.system import STANDARD_GRAVITY_ENGSIM, CradleMount, EngineSystem, Mount, RigidBody
from engsim.io._atomic import write_text_atomic
from engsim.io._checks import check_principal_axes, check_system

__all__ = ["parse_toml", "read_toml", "format_toml", "write_toml", "UNIT_SYSTEMS"]

#: factors that convert each unit system's numbers to SI
UNIT_SYSTEMS = {
    "SI": {"length": 1.0, "stiffness": 1.0, "viscous": 1.0, "inertia": 1.0},
    "mm": {"length": 1e-3, "stiffness": 1e3, "viscous": 1e3, "inertia": 1e-6},
}
_UNIT_NAMES = {
    "SI": {"length": "m", "stiffness": "N/m", "viscous": "N*s/m", "inertia": "kg*m^2"},
    "mm": {"length": "mm", "stiffness": "N/mm", "viscous": "N*s/mm", "inertia": "kg*mm^2"},
}
_TOP = {"title", "units", "gravity", "engine", "mounts", "cradle", "format"}
_ENGINE = {"mass", "weight", "cg", "inertia", "products_of_inertia", "principal_axes_angles_deg"}
_MOUNT = {"name", "position", "rates", "angles_deg", "viscous", "structural"}
_CRADLE = {"position", "stiffness"}


class _Locator:
    """Finds the line of a key in the TOML text, for error messages."""

    def __init__(self, text):
        self.lines = text.splitlines()

    def find(self, table=None, index=None, key=None):
        start, seen = 0, -1
        if table is not None:
            pat = re.compile(rf"^\s*\[\[?\s*{re.escape(table)}\s*\]\]?")
            for no, line in enumerate(self.lines):
                if pat.match(line):
                    seen += 1
                    if index is None or seen == index:
                        start = no
                        break
            else:
                return None
        if key is None:
            return start + 1 if table is not None else None
        kpat = re.compile(rf"^\s*{re.escape(key)}\s*=")
        for no in range(start, len(self.lines)):
            if no > start and table is not None and self.lines[no].lstrip().startswith("["):
                break
            if kpat.match(self.lines[no]):
                return no + 1
        return start + 1 if table is not None else None


def load_toml_text(text: str, path: str) -> dict:
    """``tomllib.loads`` with a syntax error turned into a located one-line InputError."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise InputError(f"TOML syntax error: {str(exc).split(' (at')[0]}", path=str(path),
                         line=int(m.group(1)) if m else None, hint="fix the TOML syntax") from None


def parse_toml(text: str, *, path: str = "<input.toml>") -> EngineSystem:
    """Parse engsim TOML text into an :class:`EngineSystem`.

    Raises
    ------
    InputError
        With file, line and field for a syntax error, an unknown or missing
        key, a value of the wrong shape or a non-physical value.
    """
    loc = _Locator(text)
    doc = load_toml_text(text, path)

    def err(msg, fld, line=None, hint=""):
        return InputError(msg, path=path, line=line, field=fld, hint=hint)

    def unknown(d, allowed, where, table=None, index=None):
        for k in d:
            if k not in allowed:
                raise err(f"unknown key {k!r}", f"{where}{k}", loc.find(table, index, k),
                          f"allowed keys: {', '.join(sorted(allowed))}")

    unknown(doc, _TOP, "")
    units = doc.get("units", "SI")
    if units not in UNIT_SYSTEMS:
        raise err(f"unknown unit system {units!r}", "units", loc.find(None, None, "units"),
                  f"use one of {', '.join(UNIT_SYSTEMS)}")
    f = UNIT_SYSTEMS[units]

    def number_array(value, shape, fld, line):
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise err(f"expected numbers of shape {shape}, got {value!r}", fld, line) from None
        if arr.shape != shape:
            raise err(f"expected shape {shape}, got {arr.shape}", fld, line,
                      f"give {' x '.join(map(str, shape))} numbers")
        if not np.all(np.isfinite(arr)):
            raise err("value is not finite (NaN or inf)", fld, line, "give finite numbers")
        return arr

    def get(d, key, shape, fld, table=None, index=None, default=None):
        line = loc.find(table, index, key)
        if key not in d:
            if default is not None:
                return np.array(default, float)
            raise err(f"missing key {key!r}", fld, line, f"add '{key} = ...'")
        return number_array(d[key], shape, fld, line)

    gravity = doc.get("gravity", STANDARD_GRAVITY_ENGSIM)
    if not isinstance(gravity, (int, float)) or isinstance(gravity, bool) or not gravity > 0:
        raise err(f"gravity must be a positive number (m/s^2), got {gravity!r}", "gravity",
                  loc.find(None, None, "gravity"))
    engine = doc.get("engine")
    if not isinstance(engine, dict):
        raise err("missing table [engine]", "engine", None, "add an [engine] table with mass, cg and inertia")
    unknown(engine, _ENGINE, "engine.", "engine")
    if ("mass" in engine) == ("weight" in engine):
        raise err("give exactly one of 'mass' (kg) or 'weight' (N)", "engine.mass", loc.find("engine"))
    if "mass" in engine:
        mass = float(get(engine, "mass", (), "engine.mass", "engine"))
    else:
        mass = float(get(engine, "weight", (), "engine.weight", "engine")) / gravity
    if mass <= 0:
        raise err(f"mass must be positive, got {mass:g}", "engine.mass",
                  loc.find("engine", None, "mass" if "mass" in engine else "weight"))
    cg = get(engine, "cg", (3,), "engine.cg", "engine") * f["length"]
    if ("inertia" in engine) == ("products_of_inertia" in engine):
        raise err("give exactly one of 'inertia' (tensor) or 'products_of_inertia' (ENGSIM's form)",
                  "engine.inertia", loc.find("engine"))
    key = "inertia" if "inertia" in engine else "products_of_inertia"
    inertia = get(engine, key, (3, 3), f"engine.{key}", "engine") * f["inertia"]
    if key == "products_of_inertia":
        diag = np.diag(inertia).copy()
        inertia = -inertia
        np.fill_diagonal(inertia, diag)
    principal = None
    if "principal_axes_angles_deg" in engine:
        principal = get(engine, "principal_axes_angles_deg", (3, 3), "engine.principal_axes_angles_deg", "engine")
    try:
        body = RigidBody(mass=mass, inertia=inertia, cg=cg, principal_angles_deg=principal)
    except ModelError as exc:
        raise err(exc.message, f"engine.{key}", loc.find("engine", None, key), exc.hint) from None

    raw_mounts = doc.get("mounts")
    if not isinstance(raw_mounts, list) or not raw_mounts:
        raise err("no [[mounts]] tables", "mounts", None, "add one [[mounts]] table per mount")
    mounts = []
    for i, md in enumerate(raw_mounts):
        where = f"mounts[{i}]."
        unknown(md, _MOUNT, where, "mounts", i)
        name = md.get("name", f"mount{i + 1}")
        if not isinstance(name, str) or not name:
            raise err("name must be a non-empty string", f"{where}name", loc.find("mounts", i, "name"))
        vals = {
            "position": get(md, "position", (3,), f"{where}position", "mounts", i) * f["length"],
            "rates": get(md, "rates", (3,), f"{where}rates", "mounts", i) * f["stiffness"],
            "angles_deg": get(md, "angles_deg", (3,), f"{where}angles_deg", "mounts", i, (0, 0, 0)),
            "viscous": get(md, "viscous", (3,), f"{where}viscous", "mounts", i, (0, 0, 0)) * f["viscous"],
            "structural": get(md, "structural", (3,), f"{where}structural", "mounts", i, (0, 0, 0)) * f["stiffness"],
        }
        for k in ("rates", "viscous", "structural"):
            bad = np.where(vals[k] < 0)[0]
            if bad.size:
                raise err(f"negative value {md[k][bad[0]]!r}", f"{where}{k}[{bad[0]}]",
                          loc.find("mounts", i, k), "stiffness and damping must be >= 0")
        mounts.append(Mount(name=name, **vals))
    names = [m.name for m in mounts]
    for i, n in enumerate(names):
        if names.index(n) != i:
            raise err(f"duplicate mount name {n!r}", f"mounts[{i}].name", loc.find("mounts", i, "name"),
                      "give each mount a unique name")
    cradle = []
    for i, cd in enumerate(doc.get("cradle", [])):
        unknown(cd, _CRADLE, f"cradle[{i}].", "cradle", i)
        pos = get(cd, "position", (3,), f"cradle[{i}].position", "cradle", i) * f["length"]
        stiff = get(cd, "stiffness", (6,), f"cradle[{i}].stiffness", "cradle", i)
        stiff[:3] *= f["stiffness"]
        try:
            cradle.append(CradleMount(position=pos, stiffness=stiff))
        except ModelError as exc:
            raise err(exc.message, f"cradle[{i}].stiffness", loc.find("cradle", i, "stiffness"), exc.hint) from None
    title = doc.get("title", Path(path).name)
    system = EngineSystem(body=body, mounts=tuple(mounts), gravity=float(gravity), title=str(title),
                          cradle=tuple(cradle))
    check_system(system, path=path, line=loc.find("mounts", 0), field="mounts")
    if principal is not None:
        check_principal_axes(body, path=path, line=loc.find("engine", None, "principal_axes_angles_deg"))
    return system


def read_toml(path) -> EngineSystem:
    """Read an engsim TOML input file. See :func:`parse_toml`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file ({getattr(exc, 'strerror', None) or exc})", path=str(path)) from None
    return parse_toml(text, path=str(path))


def _fmt(v) -> str:
    arr = np.asarray(v, float)
    if arr.ndim == 0:
        return repr(float(arr))
    return "[" + ", ".join(_fmt(x) for x in arr) + "]"


def _str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def format_toml(system: EngineSystem, *, units: str = "SI") -> str:
    """TOML text for ``system`` in the unit system ``units`` ("SI" or "mm")."""
    if units not in UNIT_SYSTEMS:
        raise ValueError(f"unknown unit system {units!r}; use one of {', '.join(UNIT_SYSTEMS)}")
    f, u = UNIT_SYSTEMS[units], _UNIT_NAMES[units]
    b = system.body
    out = ["# engsim input file (layout: README, section \"TOML input\")",
           f"title = {_str(system.title)}",
           f"units = {_str(units)}",
           f"gravity = {_fmt(system.gravity)}  # m/s^2", "",
           "[engine]",
           f"mass = {_fmt(b.mass)}  # kg",
           f"cg = {_fmt(np.array(b.cg) / f['length'])}  # {u['length']}, global",
           f"inertia = {_fmt(np.array(b.inertia) / f['inertia'])}  # {u['inertia']}, tensor about the C.G."]
    if b.principal_angles_deg is not None:
        out.append(f"principal_axes_angles_deg = {_fmt(b.principal_angles_deg)}")
    for m in system.mounts:
        out += ["", "[[mounts]]", f"name = {_str(m.name)}",
                f"position = {_fmt(np.array(m.position) / f['length'])}  # {u['length']}, global",
                f"rates = {_fmt(np.array(m.rates) / f['stiffness'])}  # {u['stiffness']}: compression, lateral, fore/aft",
                f"angles_deg = {_fmt(m.angles_deg)}  # about fixed X, then Y, then Z",
                f"viscous = {_fmt(np.array(m.viscous) / f['viscous'])}  # {u['viscous']}",
                f"structural = {_fmt(np.array(m.structural) / f['stiffness'])}  # {u['stiffness']}"]
    for c in system.cradle:
        s = np.array(c.stiffness)
        s[:3] /= f["stiffness"]
        out += ["", "[[cradle]]", f"position = {_fmt(np.array(c.position) / f['length'])}",
                f"stiffness = {_fmt(s)}"]
    return "\n".join(out) + "\n"


def write_toml(system: EngineSystem, path, *, units: str = "SI") -> None:
    """Write ``system`` as engsim TOML, atomically."""
    write_text_atomic(path, format_toml(system, units=units))
