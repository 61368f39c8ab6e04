"""engsim's modern TOML input: reader (tomllib) and writer.

Every field of the legacy file, plus mount names, a title and the gravity,
and further rigid bodies joined by mounts:

- ``[engine]``: the engine (mass or weight, C.G., inertia);
- ``[[bodies]]``: further bodies (a cradle or subframe, ...), each with a
  ``name`` and the same keys and rules as ``[engine]``;
- ``[[mounts]]``: one table per mount; ``between = [BASE, BODY]`` names the
  base side (``"ground"`` or a body; the mount's P, Q, R axes are fixed to it)
  and the carried body.  Without it a mount is ``["ground", "engine"]``, so a
  file without ``[[bodies]]`` and ``between`` means what it always meant.

SI by default; ``units = "mm"`` selects the units the industry uses
(mm, N/mm, N*s/mm, kg*mm^2; mass in kg, weight in N, angles always in
degrees, gravity always in m/s^2).  The numbers are converted to SI by a
decimal shift of the number as written (``1312.0`` mm is exactly the double
nearest 1.312 m), and the writer writes the decimal shift of each double's
shortest representation, so ``parse_toml(format_toml(s, units=u)) == s``
exactly in both unit systems.  See the README for a complete example.
"""

from __future__ import annotations

import decimal
import math
import re
import tomllib
from decimal import Decimal
from pathlib import Path

import numpy as np

from engsim.errors import InputError, ModelError, OptionError
from engsim.model.system import (ENGINE, GROUND, STANDARD_GRAVITY_ENGSIM, CradleMount, EngineSystem, Mount,
                                 RigidBody)
from engsim.io._atomic import write_text_atomic
from engsim.io._checks import check_principal_axes, check_system

__all__ = ["parse_toml", "read_toml", "format_toml", "write_toml", "UNIT_SYSTEMS"]

#: factors that convert each unit system's numbers to SI
UNIT_SYSTEMS = {
    "SI": {"length": 1.0, "stiffness": 1.0, "viscous": 1.0, "inertia": 1.0},
    "mm": {"length": 1e-3, "stiffness": 1e3, "viscous": 1e3, "inertia": 1e-6},
}
#: the same factors as powers of ten (SI value = number * 10**exponent), applied as decimal shifts
_EXPONENTS = {u: {q: round(math.log10(v)) for q, v in fs.items()} for u, fs in UNIT_SYSTEMS.items()}
_UNIT_NAMES = {
    "SI": {"length": "m", "stiffness": "N/m", "viscous": "N*s/m", "inertia": "kg*m^2"},
    "mm": {"length": "mm", "stiffness": "N/mm", "viscous": "N*s/mm", "inertia": "kg*mm^2"},
}
_TOP = {"title", "units", "gravity", "engine", "bodies", "mounts", "cradle", "format"}
_BODY = {"name", "mass", "weight", "cg", "inertia", "products_of_inertia", "principal_axes_angles_deg"}
_MOUNT = {"name", "between", "position", "rates", "angles_deg", "viscous", "structural"}
_CRADLE = {"position", "stiffness"}
_DEFAULT_BETWEEN = (GROUND, ENGINE)

# exact decimal shifts: far more digits than any TOML float carries
_CTX = decimal.Context(prec=200, Emax=decimal.MAX_EMAX, Emin=decimal.MIN_EMIN)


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


def load_toml_text(text: str, path: str, *, parse_float=float) -> dict:
    """``tomllib.loads`` with a syntax error turned into a located one-line InputError."""
    try:
        return tomllib.loads(text, parse_float=parse_float)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise InputError(f"TOML syntax error: {str(exc).split(' (at')[0]}", path=str(path),
                         line=int(m.group(1)) if m else None, hint="fix the TOML syntax") from None


def _show(v) -> str:
    """A value as the file wrote it (numbers are read as Decimal)."""
    if isinstance(v, list):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    if isinstance(v, Decimal):
        return str(v)
    return repr(v)


def _si(v, exp):
    """A TOML number (Decimal or int) times 10**exp, correctly rounded to float; lists element-wise.

    ``exp`` may be a tuple: one exponent per element of a list.  Anything else
    is returned unchanged for the shape/type checks to reject.
    """
    if isinstance(v, list):
        if isinstance(exp, tuple):
            return [_si(x, e) for x, e in zip(v, exp)] if len(exp) == len(v) else [_si(x, 0) for x in v]
        return [_si(x, exp) for x in v]
    if isinstance(exp, tuple):
        exp = 0
    if isinstance(v, bool) or not isinstance(v, (int, Decimal)):
        return v
    d = Decimal(v)
    if d.is_nan():
        return math.nan
    try:
        return float(d.scaleb(exp, _CTX) if exp and d.is_finite() else d)
    except OverflowError:  # pragma: no cover - float(Decimal) saturates to inf
        return math.copysign(math.inf, d)


def parse_toml(text: str, *, path: str = "<input.toml>") -> EngineSystem:
    """Parse engsim TOML text into an :class:`EngineSystem`.

    Raises
    ------
    InputError
        With file, line and field for a syntax error, an unknown or missing
        key, a value of the wrong shape or a non-physical value, and for
        bodies and ``between`` that do not fit together (an unknown body, a
        duplicate body name, a body called ``ground``, a body without mounts).
    """
    loc = _Locator(text)
    doc = load_toml_text(text, path, parse_float=Decimal)

    def err(msg, fld, line=None, hint=""):
        return InputError(msg, path=path, line=line, field=fld, hint=hint)

    def unknown(d, allowed, where, table=None, index=None):
        for k in d:
            if k not in allowed:
                raise err(f"unknown key {k!r}", f"{where}{k}", loc.find(table, index, k),
                          f"allowed keys: {', '.join(sorted(allowed))}")

    unknown(doc, _TOP, "")
    units = doc.get("units", "SI")
    if not isinstance(units, str) or units not in UNIT_SYSTEMS:
        raise err(f"unknown unit system {_show(units)}", "units", loc.find(None, None, "units"),
                  f"use one of {', '.join(UNIT_SYSTEMS)}")
    e = _EXPONENTS[units]

    def number_array(value, shape, fld, line, exp=0):
        try:
            arr = np.array(_si(value, exp), dtype=float)
        except (TypeError, ValueError):
            raise err(f"expected numbers of shape {shape}, got {_show(value)}", fld, line,
                      f"give {' x '.join(map(str, shape)) or 'one'} number(s)") from None
        if arr.shape != shape:
            raise err(f"expected shape {shape}, got {arr.shape}", fld, line,
                      f"give {' x '.join(map(str, shape))} numbers")
        if not np.all(np.isfinite(arr)):
            raise err("value is not finite (NaN or inf)", fld, line, "give finite numbers")
        return arr

    def get(d, key, shape, fld, table=None, index=None, default=None, exp=0):
        line = loc.find(table, index, key)
        if key not in d:
            if default is not None:
                return np.array(default, float)
            raise err(f"missing key {key!r}", fld, line, f"add '{key} = ...'")
        return number_array(d[key], shape, fld, line, exp)

    def table_list(key, what):
        raw = doc.get(key, [])
        if not isinstance(raw, list) or not all(isinstance(x, dict) for x in raw):
            raise err(f"{key} must be an array of tables [[{key}]]", key, loc.find(key),
                      f"write one [[{key}]] table per {what}")
        return raw

    gravity = doc.get("gravity", STANDARD_GRAVITY_ENGSIM)
    if (not isinstance(gravity, (int, float, Decimal)) or isinstance(gravity, bool)
            or not math.isfinite(float(gravity)) or not gravity > 0):
        raise err(f"gravity must be a positive number (m/s^2), got {_show(gravity)}", "gravity",
                  loc.find(None, None, "gravity"))
    gravity = float(gravity)

    def parse_body(d, where, table, index, name):
        """A RigidBody from an [engine] or [[bodies]] table (``where`` prefixes the field names)."""
        unknown(d, _BODY, where, table, index)
        if ("mass" in d) == ("weight" in d):
            raise err("give exactly one of 'mass' (kg) or 'weight' (N)", f"{where}mass", loc.find(table, index),
                      "e.g. mass = 35.0, or weight = 343.0 (mass = weight / gravity)")
        if "mass" in d:
            mass = float(get(d, "mass", (), f"{where}mass", table, index))
        else:
            mass = float(get(d, "weight", (), f"{where}weight", table, index)) / gravity
        if mass <= 0:
            raise err(f"mass must be positive, got {mass:g}", f"{where}mass",
                      loc.find(table, index, "mass" if "mass" in d else "weight"), "give the body's mass (or weight) > 0")
        cg = get(d, "cg", (3,), f"{where}cg", table, index, exp=e["length"])
        if ("inertia" in d) == ("products_of_inertia" in d):
            raise err("give exactly one of 'inertia' (tensor) or 'products_of_inertia' (ENGSIM's form)",
                      f"{where}inertia", loc.find(table, index), "3 x 3 numbers about the C.G., reference axes")
        key = "inertia" if "inertia" in d else "products_of_inertia"
        inertia = get(d, key, (3, 3), f"{where}{key}", table, index, exp=e["inertia"])
        if key == "products_of_inertia":
            diag = np.diag(inertia).copy()
            inertia = -inertia
            np.fill_diagonal(inertia, diag)
        principal = None
        if "principal_axes_angles_deg" in d:
            principal = get(d, "principal_axes_angles_deg", (3, 3), f"{where}principal_axes_angles_deg",
                            table, index)
        try:
            return RigidBody(mass=mass, inertia=inertia, cg=cg, principal_angles_deg=principal, name=name)
        except ModelError as exc:
            k = "name" if exc.field.endswith(".name") else key
            raise err(exc.message, f"{where}{k}", loc.find(table, index, k), exc.hint) from None

    engine = doc.get("engine")
    if not isinstance(engine, dict):
        raise err("missing table [engine]", "engine", None, "add an [engine] table with mass, cg and inertia")
    ename = engine.get("name", ENGINE)
    if not isinstance(ename, str) or not ename:
        raise err(f"name must be a non-empty string, got {_show(ename)}", "engine.name",
                  loc.find("engine", None, "name"), 'e.g. name = "engine"')
    body = parse_body(engine, "engine.", "engine", None, ename)

    bodies = []
    body_lines = {body.name: loc.find("engine", None, "name" if "name" in engine else None)}
    body_fields = {body.name: "engine.name" if "name" in engine else "engine"}
    for i, bd in enumerate(table_list("bodies", "body")):
        where = f"bodies[{i}]."
        nline = loc.find("bodies", i, "name")
        if "name" not in bd:
            raise err("missing key 'name'", f"{where}name", nline, 'name each body: name = "cradle"')
        name = bd["name"]
        if not isinstance(name, str) or not name:
            raise err(f"name must be a non-empty string, got {_show(name)}", f"{where}name", nline,
                      'e.g. name = "cradle"')
        if name == GROUND:
            raise err("a body cannot be called 'ground' (the fixed base of mounts)", f"{where}name", nline,
                      "name it e.g. cradle or subframe")
        if name in body_lines:
            first = body_lines[name]
            raise err(f"duplicate body name {name!r}" + (f" (first on line {first})" if first else ""),
                      f"{where}name", nline, "give each body a unique name")
        bodies.append(parse_body(bd, where, "bodies", i, name))
        body_lines[name] = nline
        body_fields[name] = f"{where}name"
    known = [b.name for b in [body] + bodies]

    raw_mounts = doc.get("mounts")
    if not isinstance(raw_mounts, list) or not raw_mounts:
        raise err("no [[mounts]] tables", "mounts", None, "add one [[mounts]] table per mount")
    raw_mounts = table_list("mounts", "mount")
    mounts = []
    for i, md in enumerate(raw_mounts):
        where = f"mounts[{i}]."
        unknown(md, _MOUNT, where, "mounts", i)
        name = md.get("name", f"mount{i + 1}")
        if not isinstance(name, str) or not name:
            raise err("name must be a non-empty string", f"{where}name", loc.find("mounts", i, "name"),
                      'e.g. name = "front_left"')
        between = _DEFAULT_BETWEEN
        bline = loc.find("mounts", i, "between")
        if "between" in md:
            b = md["between"]
            if not (isinstance(b, list) and len(b) == 2 and all(isinstance(s, str) and s for s in b)):
                raise err(f"between must be two names [BASE, BODY], got {_show(b)}", f"{where}between", bline,
                          'e.g. between = ["ground", "engine"] or ["cradle", "engine"]')
            between = tuple(b)
        for side in between:
            if side != GROUND and side not in known:
                raise err(f"unknown body {side!r} in between = [{_str(between[0])}, {_str(between[1])}]",
                          f"{where}between", bline,
                          f"bodies are {', '.join(known)} (and ground): check the spelling or add a [[bodies]] "
                          f"table named {_str(side)}"
                          if "between" in md else
                          f"without between a mount is [\"ground\", \"engine\"]; bodies are {', '.join(known)}: "
                          "add between = [BASE, BODY]")
        vals = {
            "position": get(md, "position", (3,), f"{where}position", "mounts", i, exp=e["length"]),
            "rates": get(md, "rates", (3,), f"{where}rates", "mounts", i, exp=e["stiffness"]),
            "angles_deg": get(md, "angles_deg", (3,), f"{where}angles_deg", "mounts", i, (0, 0, 0)),
            "viscous": get(md, "viscous", (3,), f"{where}viscous", "mounts", i, (0, 0, 0), e["viscous"]),
            "structural": get(md, "structural", (3,), f"{where}structural", "mounts", i, (0, 0, 0), e["stiffness"]),
        }
        for k in ("rates", "viscous", "structural"):
            bad = np.where(vals[k] < 0)[0]
            if bad.size:
                raise err(f"negative value {_show(md[k][bad[0]])}", f"{where}{k}[{bad[0]}]",
                          loc.find("mounts", i, k), "stiffness and damping must be >= 0")
        try:
            mounts.append(Mount(name=name, between=between, **vals))
        except ModelError as exc:
            k = exc.field.split(".")[-1].split("[")[0] if "." in exc.field else "name"
            raise err(exc.message, f"{where}{k}", loc.find("mounts", i, k), exc.hint) from None
    names = [m.name for m in mounts]
    for i, n in enumerate(names):
        if names.index(n) != i:
            raise err(f"duplicate mount name {n!r}", f"mounts[{i}].name", loc.find("mounts", i, "name"),
                      "give each mount a unique name")
    used = {s for m in mounts for s in m.between}
    for b in known:
        if b not in used:
            fld = body_fields[b]
            line = body_lines[b] if body_lines[b] is not None else loc.find("engine")
            raise err(f"body {b!r} has no mount", fld, line,
                      f"add a [[mounts]] table with between = [\"ground\", {_str(b)}] (or another body as base)"
                      + (", or remove the body" if b != body.name else ""))
    cradle = []
    for i, cd in enumerate(table_list("cradle", "cradle mount")):
        unknown(cd, _CRADLE, f"cradle[{i}].", "cradle", i)
        pos = get(cd, "position", (3,), f"cradle[{i}].position", "cradle", i, exp=e["length"])
        # X Y Z rates, then three values taken as they are (presumably angles, see legacy.py)
        stiff = get(cd, "stiffness", (6,), f"cradle[{i}].stiffness", "cradle", i, exp=(e["stiffness"],) * 3 + (0,) * 3)
        try:
            cradle.append(CradleMount(position=pos, stiffness=stiff))
        except ModelError as exc:
            raise err(exc.message, f"cradle[{i}].stiffness", loc.find("cradle", i, "stiffness"), exc.hint) from None
    title = doc.get("title", Path(path).name)
    try:
        system = EngineSystem(body=body, mounts=tuple(mounts), gravity=gravity, title=str(title),
                              cradle=tuple(cradle), bodies=tuple(bodies))
    except ModelError as exc:  # pragma: no cover - every case is caught above with its own line
        raise err(exc.message, exc.field, loc.find("mounts", 0), exc.hint) from None
    check_system(system, path=path, line=loc.find("mounts", 0), field="mounts")
    for b, (table, index) in zip(system.all_bodies, [("engine", None)] + [("bodies", i) for i in range(len(bodies))]):
        if b.principal_angles_deg is not None:
            check_principal_axes(b, path=path, line=loc.find(table, index, "principal_axes_angles_deg"))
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


def _decimal_literal(d: Decimal) -> str:
    """A TOML float literal for ``d``, in the style of ``repr(float)``."""
    d = d.normalize(_CTX)
    sign, digits, exp = d.as_tuple()
    adjusted = exp + len(digits) - 1
    if d.is_zero() or -5 <= adjusted < 16:
        s = format(d, "f")
        return s if "." in s else s + ".0"
    text = "".join(map(str, digits))
    mantissa = text[0] + ("." + text[1:] if len(text) > 1 else "")
    return f"{'-' if sign else ''}{mantissa}e{adjusted:+03d}"


def _fmt_in(v, exp) -> str:
    """``v`` (SI) as the number that reads back to it exactly after ``* 10**exp`` (see :func:`_si`)."""
    if isinstance(exp, tuple):
        return "[" + ", ".join(_fmt_in(x, ex) for x, ex in zip(v, exp)) + "]"
    arr = np.asarray(v, float)
    if arr.ndim:
        return "[" + ", ".join(_fmt_in(x, exp) for x in arr) + "]"
    if not exp:
        return repr(float(arr))
    return _decimal_literal(Decimal(repr(float(arr))).scaleb(-exp, _CTX))


def _str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _body_lines(b: RigidBody, e, u) -> list:
    return [f"mass = {_fmt(b.mass)}  # kg",
            f"cg = {_fmt_in(b.cg, e['length'])}  # {u['length']}, global",
            f"inertia = {_fmt_in(b.inertia, e['inertia'])}  # {u['inertia']}, tensor about the C.G."] + (
        [f"principal_axes_angles_deg = {_fmt(b.principal_angles_deg)}"] if b.principal_angles_deg is not None else [])


def format_toml(system: EngineSystem, *, units: str = "SI") -> str:
    """TOML text for ``system`` in the unit system ``units`` ("SI" or "mm").

    ``[[bodies]]`` and a mount's ``between`` are written only where they
    differ from the default (the engine alone, mounts from ground to the
    engine), so a one-body system gives the same text as before they existed.
    """
    if units not in UNIT_SYSTEMS:
        raise OptionError(f"unknown unit system {units!r}; use one of {', '.join(UNIT_SYSTEMS)}")
    e, u = _EXPONENTS[units], _UNIT_NAMES[units]
    b = system.body
    out = ["# engsim input file (layout: README, section \"TOML input\")",
           f"title = {_str(system.title)}",
           f"units = {_str(units)}",
           f"gravity = {_fmt(system.gravity)}  # m/s^2", "",
           "[engine]"]
    if b.name != ENGINE:
        out.append(f"name = {_str(b.name)}")
    out += _body_lines(b, e, u)
    for ob in system.bodies:
        out += ["", "[[bodies]]", f"name = {_str(ob.name)}"] + _body_lines(ob, e, u)
    for m in system.mounts:
        out += ["", "[[mounts]]", f"name = {_str(m.name)}"]
        if m.between != _DEFAULT_BETWEEN:
            out.append(f"between = [{_str(m.base)}, {_str(m.carried)}]  # BASE (P, Q, R axes fixed to it), BODY")
        out += [f"position = {_fmt_in(m.position, e['length'])}  # {u['length']}, global",
                f"rates = {_fmt_in(m.rates, e['stiffness'])}  # {u['stiffness']}: compression, lateral, fore/aft",
                f"angles_deg = {_fmt(m.angles_deg)}  # about fixed X, then Y, then Z",
                f"viscous = {_fmt_in(m.viscous, e['viscous'])}  # {u['viscous']}",
                f"structural = {_fmt_in(m.structural, e['stiffness'])}  # {u['stiffness']}"]
    for c in system.cradle:
        out += ["", "[[cradle]]", f"position = {_fmt_in(c.position, e['length'])}",
                f"stiffness = {_fmt_in(c.stiffness, (e['stiffness'],) * 3 + (0,) * 3)}"]
    return "\n".join(out) + "\n"


def write_toml(system: EngineSystem, path, *, units: str = "SI") -> None:
    """Write ``system`` as engsim TOML, atomically."""
    write_text_atomic(path, format_toml(system, units=units))
