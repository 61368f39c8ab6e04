"""engsim's modern TOML input: reader (tomllib) and writer.

Every field of the legacy file, plus mount names, a title and the gravity,
and further rigid bodies joined by mounts:

- ``[engine]``: the engine (mass or weight, C.G., inertia: the tensor ``inertia = [[...], [...], [...]]``,
  its six components ``inertia = [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``, or ``moments_of_inertia = [Ixx, Iyy,
  Izz]`` with ENGSIM's ``products_of_inertia = [Pxy, Pxz, Pyz]``, the tensor's off-diagonals being -P);
- ``[[bodies]]``: further bodies (a cradle or subframe, ...), each with a
  ``name`` and the same keys and rules as ``[engine]``;
- ``[[mounts]]``: one table per mount; ``between = [BASE, BODY]`` names the
  base side (``"ground"`` or a body; the mount's P, Q, R axes are fixed to it)
  and the carried body.  Without it a mount is ``["ground", ENGINE]``, ENGINE the
  engine's name (``name`` under ``[engine]``, default ``"engine"``), so a file
  without ``[[bodies]]`` and ``between`` means what it always meant;
- ``[[points]]``: named response points (``name``, ``body``, default the engine, and the global
  ``position``), reported by ``frf``, ``transient`` and the report, and usable wherever a POINT is.

SI by default; ``units = "mm"`` selects the units the industry uses
(mm, N/mm, N*s/mm, kg*mm^2; mass in kg, weight in N, angles always in
degrees, gravity always in m/s^2).  The numbers are converted to SI by a
decimal shift of the number as written (``1312.0`` mm is exactly the double
nearest 1.312 m), and the writer writes the decimal shift of each double's
shortest representation, so ``parse_toml(format_toml(s, units=u)) == s``
exactly in both unit systems.  The documentation's page "Input files and conventions" (docs/input.md)
has a complete example.

Every value goes through :mod:`engsim.io.validate`: numbers must be TOML
integers or floats (a boolean or a string is an error, not 1 or a number),
finite, inside double precision and the ranges of :mod:`engsim.io.limits`;
keys and tables must have their types (``units = ["mm"]``, ``cradle = 5``,
``mounts = [1]`` are located errors).  A file is read only when it is a
regular file within the size limit, UTF-8 (a byte-order mark is accepted),
ending with a line break, nested at most :data:`~engsim.io.limits.MAX_NESTING`
deep.
"""

from __future__ import annotations

import functools
import re
import warnings
try:  # the compiled parser of the [speed] extra: the same TOML 1.0 grammar (tomllib is its copy), ~2x faster
    import tomli as tomllib
except ImportError:  # pragma: no cover - the standard library's
    import tomllib
from decimal import Decimal
from pathlib import Path

import numpy as np

from engsim.errors import InputError, InputWarning, ModelError, OptionError
from engsim.io import limits
from engsim.io.locate import TomlLocator, blank_strings_and_comments
from engsim.io.validate import (DECIMAL_CONTEXT, Where, toml_leaf, check_body, check_count, check_mount_axes,
                                 check_principal_axes, check_system, check_unit_vector, check_values,
                                 out_of_range, read_input_text, show_toml, split_lines, toml_array, toml_float)
from engsim.model import units as units_table
from engsim.model.system import (AXIS_NAMES, DEFAULT_STATIC_RATIO, DOF_NAMES, ENGINE, GROUND,
                                 STANDARD_GRAVITY_ENGSIM, CradleMount, check_dofs, EngineSystem,
                                 HydraulicMount, LoadCase, MaxwellMount, Mount, MountCurve, NamedPoint, RigidBody,
                                 StiffnessTable)

__all__ = ["parse_toml", "read_toml", "format_toml", "write_toml", "load_toml_text", "UNIT_SYSTEMS", "decimal_literal",
           "toml_string"]

#: factors that convert each unit system's numbers to SI (the one table: :mod:`engsim.model.units`)
UNIT_SYSTEMS = {u: {q: units_table.to_si(u, q) for q in ("length", "stiffness", "viscous", "inertia")}
                for u in units_table.UNIT_SYSTEMS}
#: the same factors as powers of ten (SI value = number * 10**exponent), applied as decimal shifts
_EXPONENTS = units_table.EXPONENTS
_UNIT_NAMES = units_table.NAMES
_TOP = {"title", "units", "gravity", "engine", "bodies", "mounts", "cradle", "load_cases",
        "up", "crank_axis", "static_ratio", "crank_train", "points"}  # crank_train: read by engsim.io.crank_train
_BODY = {"name", "mass", "weight", "cg", "inertia", "products_of_inertia", "moments_of_inertia",
         "principal_axes_angles_deg", "dofs"}
_INERTIA_KEYS = ("inertia", "moments_of_inertia", "products_of_inertia")
#: The accepted forms of a body's inertia (about its C.G., reference axes, in the file's unit system: kg*m^2
#: or kg*mm^2), for the messages.
_INERTIA_FORMS = ("inertia = [[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]] (the tensor); "
                  "inertia = [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] (its six components, the same signs); "
                  "moments_of_inertia = [Ixx, Iyy, Izz] with products_of_inertia = [Pxy, Pxz, Pyz] (ENGSIM's "
                  "products: the tensor's off-diagonals are -P; without products_of_inertia they are 0); "
                  "products_of_inertia = [[Ixx, Pxy, Pxz], [Pxy, Iyy, Pyz], [Pxz, Pyz, Izz]] (ENGSIM's form)")


def _raw_shape(value):
    """The shape of a TOML value as nested lists: ``()`` for a scalar, ``(n,)``, ``(n, m)``; None when ragged."""
    if not isinstance(value, list):
        return ()
    if value and all(isinstance(r, list) for r in value):
        lengths = {len(r) for r in value}
        return (len(value), lengths.pop()) if len(lengths) == 1 else None
    return (len(value),)
_MOUNT = {"name", "between", "position", "rates", "angles_deg", "viscous", "structural", "curves", "limits",
          "axes", "static_rates", "static_ratio", "dynamic", "rotational_rates", "rotational_viscous",
          "rotational_structural"}
#: a mount's rotational keys: (key, kind of value, unit quantity of :mod:`engsim.model.units`)
_ROTATIONAL_KEYS = (("rotational_rates", "rate", "rot_stiffness"), ("rotational_viscous", "viscous", "rot_viscous"),
                    ("rotational_structural", "structural", "rot_stiffness"))
_AXES = {"compression", "lateral", "fore_aft"}
_DEFAULT_UP = (0.0, 0.0, 1.0)
_DEFAULT_CRANK = (0.0, 1.0, 0.0)
_CURVE = {"deflection", "force"}
# [mounts.dynamic.<axis>] (issue 12): a table file, an inline table or a lumped model
_DYN_TABLE = ("frequency_hz", "stiffness_n_per_m", "loss_angle_deg")
# the storage/damping form of an inline table (issue 28): its value keys decide the form
_DYN_STORAGE = ("frequency_hz", "storage_n_per_m", "damping_n_s_per_m")
_DYN_MODELS = {"hydraulic": HydraulicMount, "maxwell": MaxwellMount}
_LOAD_CASE = {"name", "gravity", "torque", "force", "acceleration_g"}
_CRADLE = {"position", "stiffness"}
_POINT = {"name", "body", "position"}

# exact decimal shifts: far more digits than any TOML float carries
_CTX = DECIMAL_CONTEXT

_LONG_INT = re.compile(r"\d{%d,}" % 4300)


_BRACKET_STEP = np.zeros(256, dtype=np.int8)
_BRACKET_STEP[[ord("["), ord("{")]] = 1
_BRACKET_STEP[[ord("]"), ord("}")]] = -1


def _depth(text: str) -> np.ndarray:
    """Running depth of [ { minus ] } over the UTF-8 bytes of ``text``."""
    return np.cumsum(_BRACKET_STEP[np.frombuffer(text.encode("utf-8", "surrogatepass"), dtype=np.uint8)],
                     dtype=np.int32)


def _nesting_line(text: str) -> int | None:
    """Line where arrays and inline tables nest deeper than MAX_NESTING (outside strings and comments), or None.

    The brackets are first counted over the raw text (strings and comments
    included: fast, and only ever too many); only a file that looks too deep
    is scanned again without its strings and comments.  Brackets hidden in
    strings can still make a deep file look shallow: tomllib's RecursionError
    is then caught by :func:`load_toml_text`.
    """
    if text.count("[") + text.count("{") <= limits.MAX_NESTING:
        return None
    if _depth(text).max(initial=0) <= limits.MAX_NESTING:
        return None
    blanked = blank_strings_and_comments(text)  # positions kept
    depth = _depth(blanked)
    if depth.max(initial=0) <= limits.MAX_NESTING:
        return None
    pos = int(np.argmax(depth > limits.MAX_NESTING))
    return blanked.encode("utf-8", "surrogatepass").count(b"\n", 0, pos) + 1


_SYNTAX_HINTS = (
    ("Cannot overwrite", "a key or table appears twice: remove one"),
    ("Cannot declare", "a table appears twice: remove one, or use [[...]] for a list of tables"),
    ("invalid character", "remove the character: TOML allows spaces and tabs between values, and control "
                          "characters nowhere outside strings"),
    ("Invalid value", "write a number such as 1.0 or 1e5, a string in quotes, [an, array] or a table"),
    ("Expected newline", "put one key = value per line (a comment starts with #)"),
    ("Unclosed", "close the bracket or the quote"),
)


def _syntax_hint(what: str) -> str:
    return next((hint for key, hint in _SYNTAX_HINTS if key.lower() in what.lower()),
                "fix the TOML syntax (the documentation's 'Input files and conventions', docs/input.md, "
                "has a complete example)")


#: The subset of TOML that :func:`_scan_mount_tables` reads itself: within ``[[mounts]]`` tables, lines of
#: one bare key and a basic string without escapes, a number, or a one-line array of numbers (decimal,
#: no underscores, no inf or nan), blank lines and comments.  Each is valid TOML meaning what it reads.
_NUM = r"[+-]?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?"
_SPACE = r"[ \t]*"
_COMMENT = r"(?:#[^\x00-\x08\x0a-\x1f\x7f]*)?"
_MOUNTS_HEADER = re.compile(rf"\[\[mounts\]\]{_SPACE}{_COMMENT}")
_SIMPLE_LINE = re.compile(
    rf"{_SPACE}(?:([A-Za-z_][A-Za-z0-9_]*){_SPACE}={_SPACE}(?:\"([^\"\\\x00-\x1f\x7f]*)\"|"
    rf"\[{_SPACE}({_NUM}(?:{_SPACE},{_SPACE}{_NUM})*){_SPACE},?{_SPACE}\]|({_NUM})){_SPACE})?{_COMMENT}")
_INT = re.compile(r"[+-]?(?:0|[1-9][0-9]*)")
#: Files with at least this many [[mounts]] tables are read by :func:`_scan_mount_tables` (fewer: tomllib alone).
_SCAN_MIN_MOUNTS = 256


def _scan_mount_tables(text: str, parse_float, loads):
    """``loads(text)`` for a file with many plain ``[[mounts]]`` tables in one run, about three times faster;
    None when the file is not of that shape (then ``loads`` reads it whole, and reports its errors).

    The run of ``[[mounts]]`` tables (from the first one to the next other table header) is read line by
    line in the subset :data:`_SIMPLE_LINE` (anything else: None); the rest of the file, which must parse
    on its own before the run (so the run starts outside any string or array) and with what follows the
    run, without a ``mounts`` key of its own, is left to ``loads``.  The result equals ``loads(text)``:
    the same values (numbers through ``parse_float``, integers ``int``) and the same key order.
    """
    if "\r" in text or text.count("[[mounts]]") < _SCAN_MIN_MOUNTS:
        return None
    lines = text.split("\n")
    start = next((i for i, ln in enumerate(lines) if ln.startswith("[[mounts]]") and _MOUNTS_HEADER.fullmatch(ln)),
                 None)
    if start is None:
        return None
    tables, cur = [], None
    match, int_form = _SIMPLE_LINE.fullmatch, _INT.fullmatch
    end = len(lines)
    for i in range(start, len(lines)):
        ln = lines[i]
        if ln.startswith("[[mounts]]") and _MOUNTS_HEADER.fullmatch(ln):
            cur = {}
            tables.append(cur)
            continue
        m = match(ln)
        if m is None:
            if ln.lstrip(" \t").startswith("["):
                end = i  # the next table header: the run ends
                break
            return None
        key, st, arr, num = m.groups()
        if key is None:
            continue  # blank, or a comment
        if key in cur:
            return None  # a key twice: loads names the error
        try:
            if st is not None:
                cur[key] = st
            elif num is not None:
                cur[key] = int(num) if int_form(num) else parse_float(num)
            elif "." in arr or "e" in arr or "E" in arr:  # floats (an integer among them: its own type)
                cur[key] = [parse_float(x) if ("." in x or "e" in x or "E" in x) else int(x)
                            for x in map(str.strip, arr.split(","))]
            else:
                cur[key] = [int(x) for x in arr.split(",")]  # int() ignores the spaces around
        except ValueError:  # an integer of more than 4300 digits: loads reports it
            return None
    head = "\n".join(lines[:start])
    try:
        first = loads(head)
        rest = loads(head + "\n" + "\n".join(lines[end:]))
    except (tomllib.TOMLDecodeError, RecursionError, ValueError):
        return None
    if "mounts" in rest:
        return None  # mounts defined elsewhere too: loads decides what that means
    doc = {k: rest[k] for k in first}
    doc["mounts"] = tables
    doc.update((k, v) for k, v in rest.items() if k not in first)
    return doc


def load_toml_text(text: str, path: str, *, parse_float=float) -> dict:
    """``tomllib.loads`` with every failure a located one-line InputError.

    Syntax errors keep tomllib's line; nesting deeper than
    :data:`~engsim.io.limits.MAX_NESTING` is refused before parsing (tomllib
    would recurse out of the stack); an integer of more digits than Python
    converts (4300) is named by its line.
    """
    path = str(path)
    if text.startswith("\ufeff"):
        text = text[1:]  # a byte-order mark
    line = _nesting_line(text)
    if line is not None:
        raise InputError(f"arrays or inline tables nest more than {limits.MAX_NESTING} deep", path=path, line=line,
                         field="nesting", hint="engsim's keys need 2 levels (engsim.io.limits.MAX_NESTING)")
    try:
        loads = functools.partial(tomllib.loads, parse_float=parse_float)
        doc = _scan_mount_tables(text, parse_float, loads)
        return doc if doc is not None else loads(text)
    except tomllib.TOMLDecodeError as exc:
        what = str(exc).split(" (at")[0]
        m = re.search(r"line (\d+), column (\d+)", str(exc))
        col = f" at column {m.group(2)}" if m else ""
        raise InputError(f"TOML syntax error{col}: {what}", path=path, line=int(m.group(1)) if m else None,
                         field="syntax", hint=_syntax_hint(what)) from None
    except RecursionError:  # brackets hidden in strings made a deep file look shallow to _nesting_line
        raise InputError(f"arrays or inline tables nest deeper than the parser can follow (the limit is "
                         f"{limits.MAX_NESTING})", path=path, field="nesting",
                         hint="engsim's keys need 2 levels (engsim.io.limits.MAX_NESTING)") from None
    except ValueError as exc:  # int() of more than sys.get_int_max_str_digits() digits
        m = _LONG_INT.search(text)
        raise InputError(f"a number of more than 4300 digits ({exc})".split(": value")[0] + ")", path=path,
                         line=text.count("\n", 0, m.start()) + 1 if m else None, field="number",
                         hint="write the number with an exponent, such as 1e5") from None


#: The keys of a plain mount (ground to the engine, three numbers per key), which the bulk path reads.
_PLAIN_MOUNT = frozenset({"name", "position", "rates", "angles_deg", "viscous", "structural"})
#: (key, kind of value, unit of the file's unit system or None) of a plain mount's vectors.
_PLAIN_VECTORS = (("position", "length", "length"), ("rates", "rate", "stiffness"), ("angles_deg", "angle", None),
                  ("viscous", "viscous", "viscous"), ("structural", "structural", "stiffness"))
_ZERO3 = [0, 0, 0]


def _plain_mounts(raw_mounts, exps, engine=ENGINE):
    """All the mounts at once when every ``[[mounts]]`` table is plain (only :data:`_PLAIN_MOUNT`'s keys, with
    position and rates) and every value valid; None otherwise, and the general loop reads them one by one
    and names the first problem.  The values are those of that loop (``float`` of each number times the
    unit's power of ten, exactly: :func:`engsim.io.validate.toml_leaf`) under the same rules (the kinds'
    ranges of :func:`check_values`, :meth:`Mount.plain_many`'s checks): 20,000 mounts in about 0.1 s
    instead of 1 s.  ``engine``: the engine's name, the carried side of every plain mount (``between`` is
    ``["ground", engine]`` by default)."""
    n = len(raw_mounts)
    if not all(md.keys() <= _PLAIN_MOUNT and "position" in md and "rates" in md for md in raw_mounts):
        return None
    names = [md.get("name", f"mount{i + 1}") for i, md in enumerate(raw_mounts)]
    if not all(type(s) is str and s for s in names) or len(set(names)) != n:
        return None
    cols = {}
    for key, kind, unit in _PLAIN_VECTORS:
        vals = [md.get(key, _ZERO3) for md in raw_mounts]
        if not all(type(v) is list and len(v) == 3 for v in vals):
            return None
        flat = [x for v in vals for x in v]
        types = set(map(type, flat))
        if not types <= {Decimal, int}:
            return None
        exp = exps[unit] if unit else 0
        try:
            arr = np.array(flat, dtype=float) if types == {Decimal} and not exp else \
                np.array([toml_leaf(x, exp) for x in flat], dtype=float)
        except (OverflowError, ValueError):
            return None
        if out_of_range(arr, kind).any():
            return None
        cols[key] = arr.reshape(n, 3)
    try:
        return Mount.plain_many(names, **cols, between=(GROUND, engine))
    except ModelError:  # a rule the ranges above do not hold: the general loop names it
        return None


#: How a TOML file selects its units, for the scale diagnosis (:func:`engsim.io.validate.scale_findings`).
_UNITS_ADVICE = {
    "SI": 'check the units: this file is in SI (metres, kg*m^2; no units key); a length in mm? write it in metres, '
          'or set units = "mm" and give every length in mm',
    "mm": 'check the units: this file is in mm (units = "mm": mm, kg*mm^2); a length in metres? write it in mm, or '
          'remove units = "mm" and give every length in metres',
}


def _did_you_mean(key, allowed) -> str:
    """``"did you mean 'x'? "`` for the closest of ``allowed`` to a misspelt ``key`` ("" when none is close)."""
    import difflib  # an error's hint only: not loaded by a file that reads
    close = difflib.get_close_matches(str(key), sorted(allowed), n=1)
    return f"did you mean {close[0]!r}? " if close else ""


def _header_line(text: str, key: str):
    """Line of the first table header ``[key]``, ``[[key]]`` or ``[key.sub...]`` (a bare key; strings and
    comments blanked first), or None."""
    head = re.compile(rf"^[ \t]*\[\[?[ \t]*{re.escape(key)}[ \t]*[.\]]", re.M)
    m = head.search(blank_strings_and_comments(text))
    return None if m is None else text.count("\n", 0, m.start()) + 1


def _suffix(k, shape):
    return "".join(f"[{i}]" for i in np.unravel_index(k, shape)) if shape else ""


def _every(kind, n):
    return ((kind, 0, n),)


class _TomlReader:
    """One TOML input text read into an :class:`EngineSystem`: a method per table kind, each value checked
    and every error located (file, line, field) through the one :class:`~engsim.io.locate.TomlLocator`."""

    def __init__(self, text: str, path: str):
        self.path = path
        self.doc = load_toml_text(text, path, parse_float=Decimal)
        self.text = text
        self.loc = TomlLocator(text)

    def read(self, check=None) -> EngineSystem:
        self.read_header()
        body, bodies, body_where = self.parse_bodies()
        known = [b.name for b in [body] + bodies]
        mounts = self.parse_mounts(known)
        self.check_every_body_mounted(known, mounts, body_where, body.name)
        cradle = self.parse_cradle()
        load_cases = self.parse_load_cases()
        points = self.parse_points(known, mounts)
        try:
            system = EngineSystem(body=body, mounts=tuple(mounts), gravity=self.gravity, title=self.title,
                                  cradle=tuple(cradle), bodies=tuple(bodies), load_cases=load_cases,
                                  static_ratio=self.file_ratio, points=points, **self.frame)
        except ModelError as exc:  # pragma: no cover - every case is caught above with its own line
            raise self.where(exc.field, "mounts", 0).error(exc.message, exc.hint) from None
        check_system(system, self.where("mounts", "mounts", 0), check, place=self.place,
                     units_advice=_UNITS_ADVICE[self.units])
        for b, (table, index) in zip(system.all_bodies,
                                     [("engine", None)] + [("bodies", i) for i in range(len(bodies))]):
            if b.principal_angles_deg is not None:
                check_principal_axes(b, path=self.path,
                                     line=lambda t=table, i=index: self.loc.find(t, i, "principal_axes_angles_deg"))
        return system

    def read_header(self) -> None:
        """The top-level keys: units, title, gravity, the frame (up, crank_axis), the file's static ratio."""
        self.unknown(self.doc, _TOP, "")
        units = self.doc.get("units", "SI")
        if not isinstance(units, str) or units not in UNIT_SYSTEMS:
            raise self.where("units", key="units").error(f"unknown unit system {show_toml(units)}",
                                                         f"use one of {', '.join(UNIT_SYSTEMS)} (a string)")
        self.units, self.e = units, _EXPONENTS[units]
        title = self.doc.get("title", Path(self.path).name)
        if not isinstance(title, str):
            raise self.where("title", key="title").error(f"title must be a string, got {show_toml(title)}",
                                                         'e.g. title = "V-6 diesel"')
        self.title = title
        self.gravity = STANDARD_GRAVITY_ENGSIM
        if "gravity" in self.doc:
            self.gravity = float(self.get(self.doc, "gravity", (), "gravity", kinds=_every("gravity", 1)))
        self.frame = {"up": self.unit(self.doc, "up", "up", default=_DEFAULT_UP, what="up"),
                      "crank_axis": self.unit(self.doc, "crank_axis", "crank_axis", default=_DEFAULT_CRANK,
                                              what="crank_axis")}
        self.file_ratio = None
        if "static_ratio" in self.doc:
            self.file_ratio = float(self.get(self.doc, "static_ratio", (), "static_ratio", kinds=_every("ratio", 1)))

    def place(self, what, index, key):
        """The Where of a body's (``index`` in all_bodies) or a mount's value ``key`` (for the scale diagnosis:
        :func:`engsim.io.validate.check_system`); ``key`` "mass" or "inertia" names the key the file used."""
        if what == "mount":
            return self.where(f"mounts[{index}].{key}", "mounts", index, key)
        table, i, prefix = ("engine", None, "engine.") if index == 0 else ("bodies", index - 1, f"bodies[{index - 1}].")
        d = self.doc["engine"] if index == 0 else self.doc["bodies"][index - 1]
        keys = {"mass": ("mass", "weight"), "inertia": ("inertia", "moments_of_inertia", "products_of_inertia")}
        key = next((k for k in keys.get(key, (key,)) if k in d), key)
        return self.where(f"{prefix}{key}", table, i, key)

    def where(self, fld, table=None, index=None, key=None):
        return Where(self.path, lambda: self.loc.find(table, index, key), fld)

    def err(self, msg, fld, line=None, hint=""):
        return Where(self.path, line, fld).error(msg, hint)

    def unknown(self, d, allowed, prefix, table=None, index=None):
        """Refuse a key of ``d`` not in ``allowed``, at its line: a ``key = ...`` line, or the header of a
        table of that name (``[engin]``, ``[[mount]]`` at the top level; ``[mounts.foo]`` inside a table)."""
        for k in d:
            if k not in allowed:
                header = self.header_text(k) if table is None else None
                raise Where(self.path, lambda k=k: self.key_line(table, index, k), f"{prefix}{k}").error(
                    f"unknown key {k!r}" + (f" ({header})" if header else ""),
                    _did_you_mean(k, allowed) + f"allowed keys: {', '.join(sorted(allowed))}")

    def header_text(self, key):
        """``[key]`` or ``[[key]]`` as the file writes the top-level table ``key`` (None: not a table, or a
        table of dotted keys ``key.x = ...`` without a header)."""
        if self.loc.find(None, None, key) is not None or _header_line(self.text, key) is None:
            return None
        value = self.doc.get(key)
        if isinstance(value, dict):
            return f"[{key}]"
        if isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            return f"[[{key}]]"
        return None

    def key_line(self, table, index, key):
        """Line of ``key`` in ``table`` (top level: None): its ``key = ...`` line, else the first header of a
        table named by it (``[key]``, ``[[key]]``, ``[key.sub]``; ``[table.key]`` inside ``table``)."""
        if table is None:
            line = self.loc.find(None, None, key)
            return line if line is not None else _header_line(self.text, key)
        sub = self.loc.find_in(table, index or 0, f"{table}.{key}")
        if sub is None and index is None:  # [engine.key] written before [engine]
            sub = next(iter(self.loc.headers(f"{table}.{key}")), None)
        return sub if sub is not None else self.loc.find(table, index, key)

    def get(self, d, key, shape, fld, table=None, index=None, default=None, exp=0, kinds=()):
        """The value of ``key`` as an array of ``shape``; ``kinds``: (kind, first, stop) of the flat elements."""
        if key not in d:
            if default is not None:
                return np.array(default, float)
            raise self.where(fld, table, index, key).error(f"missing key {key!r}", f"add '{key} = ...'")
        raw = d[key]
        if (len(shape) == 1 and not exp and type(raw) is list and len(raw) == shape[0]
                and all(type(v) is Decimal for v in raw)):
            # the common case (a vector of numbers in SI), as toml_array's own fast self.path, with no locator object
            # built unless a value is out of range (20,000 mounts: a third of the reading time)
            flat, arr = [float(v) for v in raw], None
        else:
            arr, raw = toml_array(raw, shape, exp, self.where(fld, table, index, key))
            flat = arr.ravel().tolist()
        for kind, lo, hi in kinds:
            check_values(flat[lo:hi], kind, lambda k, lo=lo: (self.where(fld, table, index, key).at(fld + _suffix(lo + k, shape)),
                                                               show_toml(raw[lo + k])))
        return np.array(flat) if arr is None else arr

    def table_list(self, key, what, limit_name):
        raw = self.doc.get(key, [])
        if not isinstance(raw, list) or not all(isinstance(x, dict) for x in raw):
            raise self.where(key, key).error(f"{key} must be an array of tables [[{key}]]",
                                        f"write one [[{key}]] table per {what}")
        check_count(len(raw), f"[[{key}]] tables", limit_name, self.where(key, key))
        return raw

    def unit(self, d, key, fld, table=None, index=None, default=None, what=None):
        """A unit 3-vector (normalized within 1e-3 of unit length, with a warning beyond 1e-6; refused beyond
        1e-3: :func:`engsim.io.validate.check_unit_vector`)."""
        if key not in d and default is not None:
            return default
        v = self.get(d, key, (3,), fld, table, index, kinds=_every("component", 3))
        return check_unit_vector(v, self.where(fld, table, index, key), what or key)

    def parse_axes(self, md, i, prefix, name):
        """``axes = { compression = [...], lateral = [...] }``: (P, Q, R) unit vectors, R = P x Q."""
        raw = md["axes"]
        w = self.sub_where(i, "axes", f"{prefix}axes")
        hint = "write axes = { compression = [0, 0, 1], lateral = [0, 1, 0] } (unit vectors, file coordinates)"
        if not isinstance(raw, dict):
            raise w.error(f"axes must be a table of axis vectors, got {show_toml(raw)}", hint)
        for k in raw:
            if k not in _AXES:
                raise self.sub_where(i, "axes", f"{prefix}axes.{k}", k).error(
                    f"unknown axis {k!r}", _did_you_mean(k, _AXES) + "the axes are compression and lateral "
                                           "(fore_aft = compression x lateral, optional)")
        vec, given = {}, {}
        for k in ("compression", "lateral", "fore_aft"):
            if k not in raw:
                if k != "fore_aft":
                    raise w.error(f"missing axis {k!r}", hint)
                continue
            kw = self.sub_where(i, "axes", f"{prefix}axes.{k}", k)
            arr, flat = toml_array(raw[k], (3,), 0, kw)
            check_values(arr.tolist(), "component", lambda j, kw=kw, flat=flat: (kw.at(f"{kw.field}[{j}]"),
                                                                                 show_toml(flat[j])))
            vec[k] = check_unit_vector(arr, kw, f"mount {name!r}: {k} axis", warn=False)
            given[k] = arr
        # one warning per mount for what the corrections did (lengths, perpendicularity, fore_aft)
        return check_mount_axes(vec["compression"], vec["lateral"], w, name, vec.get("fore_aft"),
                                given=tuple(given.values()))

    def parse_body(self, d, prefix, table, index, name):
        """A RigidBody from an [engine] or [[bodies]] table (``prefix`` starts the field names)."""
        self.unknown(d, _BODY, prefix, table, index)
        if ("mass" in d) == ("weight" in d):
            raise self.where(f"{prefix}mass", table, index).error(
                "give exactly one of 'mass' (kg) or 'weight' (N)",
                "e.g. mass = 35.0, or weight = 343.0 (mass = weight / gravity)")
        if "mass" in d:
            mass = float(self.get(d, "mass", (), f"{prefix}mass", table, index, kinds=_every("mass", 1)))
        else:
            weight = float(self.get(d, "weight", (), f"{prefix}weight", table, index, kinds=_every("weight", 1)))
            mass = weight / self.gravity
            w = self.where(f"{prefix}weight", table, index, "weight")
            check_values([mass], "mass", lambda k: (w, f"{mass:g} (weight / gravity)"))
        cg = self.get(d, "cg", (3,), f"{prefix}cg", table, index, exp=self.e["length"], kinds=_every("length", 3))
        dofs = DOF_NAMES
        if "dofs" in d:
            try:
                dofs = check_dofs(d["dofs"], f"{prefix}dofs")
            except ModelError as exc:
                raise self.where(f"{prefix}dofs", table, index, "dofs").error(
                    exc.message if exc.field == f"{prefix}dofs" else f"{exc.field}: {exc.message}",
                    exc.hint) from None
        rotations = any(r in dofs for r in DOF_NAMES[3:])
        given = next((k for k in _INERTIA_KEYS if k in d), None)
        if not rotations:  # a point mass: no inertia needed; one given is ignored
            key, inertia = "mass", None
            if given is not None:
                w = self.where(f"{prefix}{given}", table, index, given)
                line = w.line
                warnings.warn(InputWarning(f"{self.path}{'' if line is None else f':{line}'}: {prefix}{given}: "
                                           f"ignored: the body has no free rotation (dofs = {list(dofs)})"),
                              stacklevel=3)
        elif given is None and len(dofs) < 6:
            free = [r for r in DOF_NAMES[3:] if r in dofs]
            raise self.where(f"{prefix}inertia", table, index).error(
                f"missing the inertia: the free rotation{'s' if len(free) > 1 else ''} {', '.join(free)} "
                f"need{'' if len(free) > 1 else 's'} it",
                "give the inertia tensor (moments about held axes may be 0), or remove the rotations from dofs")
        else:
            key, inertia = self.parse_inertia(d, prefix, table, index)
        principal = None
        if "principal_axes_angles_deg" in d:
            principal = self.get(d, "principal_axes_angles_deg", (3, 3), f"{prefix}principal_axes_angles_deg",
                            table, index, kinds=_every("angle", 9))
        try:
            body = RigidBody(mass=mass, inertia=inertia, cg=cg, principal_angles_deg=principal, name=name,
                             dofs=dofs)
        except ModelError as exc:
            k = "name" if exc.field.endswith(".name") else key
            raise self.where(f"{prefix}{k}", table, index, k).error(exc.message, exc.hint) from None
        if len(dofs) == 6:
            check_body(body, self.where(f"{prefix}{key}", table, index, key))
        return body

    def parse_inertia(self, d, prefix, table, index):
        """A body's inertia tensor (SI) in any of the forms of :data:`_INERTIA_FORMS`, and the key that gave it
        (for the messages).  Products of inertia P are ENGSIM's sign (the tensor's off-diagonals are -P)."""
        has = {k: k in d for k in ("inertia", "moments_of_inertia", "products_of_inertia")}

        def refuse(key, message, hint=""):
            raise self.where(f"{prefix}{key}", table, index, key).error(
                message, f"{hint}the accepted forms: {_INERTIA_FORMS}")

        if has["moments_of_inertia"]:
            if has["inertia"]:
                refuse("moments_of_inertia", "give the inertia once, got inertia and moments_of_inertia")
            key = "moments_of_inertia"
        elif has["inertia"]:
            if has["products_of_inertia"]:
                refuse("products_of_inertia", "products_of_inertia goes with moments_of_inertia, not with inertia "
                                              "(whose off-diagonals are the tensor's own)")
            key = "inertia"
        elif has["products_of_inertia"]:
            if _raw_shape(d["products_of_inertia"]) == (3,):
                refuse("products_of_inertia", "products_of_inertia = [Pxy, Pxz, Pyz] needs moments_of_inertia = "
                                              "[Ixx, Iyy, Izz]", "add moments_of_inertia; ")
            key = "products_of_inertia"  # ENGSIM's 3 x 3 form
        else:
            raise self.where(f"{prefix}inertia", table, index).error("missing the inertia",
                                                                    f"the accepted forms: {_INERTIA_FORMS}")
        wanted = {"inertia": ((3, 3), (6,)), "moments_of_inertia": ((3,),), "products_of_inertia": ((3, 3),)}
        checks = [(key, wanted[key])]
        if key == "moments_of_inertia" and has["products_of_inertia"]:
            checks.append(("products_of_inertia", ((3,),)))  # with the moments: [Pxy, Pxz, Pyz]
        for k, ok in checks:
            shape = _raw_shape(d[k])
            if shape not in ok:
                got = "rows of different lengths" if shape is None else \
                    f"shape {shape}" if shape else show_toml(d[k])
                refuse(k, f"expected shape {' or '.join(map(str, ok))}, got {got}")
        shape = _raw_shape(d[key])
        exp = self.e["inertia"]
        n = int(np.prod(shape))
        value = self.get(d, key, shape, f"{prefix}{key}", table, index, exp=exp, kinds=_every("inertia", n))
        if key == "moments_of_inertia":
            pxy = pxz = pyz = 0.0
            if has["products_of_inertia"]:  # its shape (3,) is checked above
                pxy, pxz, pyz = self.get(d, "products_of_inertia", (3,), f"{prefix}products_of_inertia", table,
                                         index, exp=exp, kinds=_every("inertia", 3)).tolist()
            ixx, iyy, izz = value.tolist()
            nxy, nxz, nyz = 0.0 - pxy, 0.0 - pxz, 0.0 - pyz  # the off-diagonals -P (0.0, not -0.0, for P = 0)
            return key, np.array([[ixx, nxy, nxz], [nxy, iyy, nyz], [nxz, nyz, izz]])
        if shape == (6,):
            ixx, iyy, izz, ixy, ixz, iyz = value.tolist()
            return key, np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if key == "products_of_inertia":  # ENGSIM's 3 x 3 form: the moments on the diagonal, P off it
            diag = np.diag(value).copy()
            value = -value
            np.fill_diagonal(value, diag)
        return key, value

    def sub_where(self, i, sub, fld, key=None):
        return Where(self.path, lambda: self.loc.find_sub("mounts", i, sub, key), fld)

    def axis_table(self, md, i, prefix, sub, what):
        """The ``[mounts.<sub>]`` table of mount ``i`` checked to hold only axis names, or None."""
        raw = md.get(sub)
        if raw is None:
            return None
        if not isinstance(raw, dict):
            raise self.sub_where(i, sub, f"{prefix}{sub}").error(
                f"{sub} must be a table [mounts.{sub}], got {show_toml(raw)}",
                f"write [mounts.{sub}] with {what} per axis: {', '.join(AXIS_NAMES)}")
        for k in raw:
            if k not in AXIS_NAMES:
                raise self.sub_where(i, sub, f"{prefix}{sub}.{k}", k).error(
                    f"unknown axis {k!r}", _did_you_mean(k, AXIS_NAMES) + f"the axes are {', '.join(AXIS_NAMES)} "
                                           "(local P, Q, R)")
        return raw

    def parse_curves(self, md, i, prefix):
        """``[mounts.curves]``: per axis ``{ deflection = [...] (file's length unit), force = [...] (N) }``."""
        raw = self.axis_table(md, i, prefix, "curves", "{ deflection = [...], force = [...] }")
        if raw is None:
            return (None, None, None)
        out = []
        for ax in AXIS_NAMES:
            if ax not in raw:
                out.append(None)
                continue
            fld = f"{prefix}curves.{ax}"
            w = self.sub_where(i, "curves", fld, ax)
            c = raw[ax]
            hint = (f"write {ax} = {{ deflection = [-0.01, 0.0, 0.01], force = [-800, 0, 800] }} "
                    f"(deflection in {_UNIT_NAMES[self.units]['length']}, force in N, through (0, 0))")
            if not isinstance(c, dict):
                raise w.error(f"a curve must be a table of deflection and force, got {show_toml(c)}", hint)
            for k in c:
                if k not in _CURVE:
                    raise w.at(f"{fld}.{k}").error(f"unknown key {k!r}", _did_you_mean(k, _CURVE)
                                                   + "a curve has the keys deflection and force")
            arrays = {}
            for key, exp, kind in (("deflection", self.e["length"], "length"), ("force", 0, "force")):
                kw = w.at(f"{fld}.{key}")
                if key not in c:
                    raise kw.error(f"missing key {key!r}", hint)
                v = c[key]
                n = len(v) if isinstance(v, list) else 2
                arr, flat = toml_array(v, (n,), exp, kw)
                check_values(arr.tolist(), kind, lambda k, kw=kw, flat=flat: (kw.at(f"{kw.field}[{k}]"),
                                                                              show_toml(flat[k])))
                arrays[key] = arr
            if arrays["deflection"].size != arrays["force"].size:
                raise w.at(f"{fld}.force").error(
                    f"{arrays['deflection'].size} deflections but {arrays['force'].size} forces",
                    "give one force per deflection")
            try:
                out.append(MountCurve(deflection=arrays["deflection"], force=arrays["force"]))
            except ModelError as exc:
                sub = exc.field[len("curve"):] if exc.field.startswith("curve") else ""
                raise w.at(fld + sub).error(exc.message, exc.hint) from None
        return tuple(out)

    def parse_limits(self, md, i, prefix):
        """``[mounts.limits]``: per axis ``[min, max]`` in the file's length unit (min < 0 < max)."""
        raw = self.axis_table(md, i, prefix, "limits", "[min, max]")
        if raw is None:
            return (None, None, None)
        out = []
        for ax in AXIS_NAMES:
            if ax not in raw:
                out.append(None)
                continue
            fld = f"{prefix}limits.{ax}"
            w = self.sub_where(i, "limits", fld, ax)
            arr, flat = toml_array(raw[ax], (2,), self.e["length"], w)
            check_values(arr.tolist(), "length", lambda k: (w.at(f"{fld}[{k}]"), show_toml(flat[k])))
            lo, hi = arr.tolist()
            if not lo < 0 < hi:
                raise w.error(f"limits [{show_toml(flat[0])}, {show_toml(flat[1])}] must be [min, max] with "
                              "min < 0 < max", "give the deflection allowed on each side of the rest position, "
                                               f"in {_UNIT_NAMES[self.units]['length']}")
            out.append((lo, hi))
        return tuple(out)

    def dyn_where(self, i, ax, fld, key=None):
        """Line of ``key`` in the ``[mounts.dynamic.<ax>]`` table of mount ``i`` (else of the dynamic table)."""
        def line():
            found = self.loc.find_in("mounts", i, f"mounts.dynamic.{ax}", key)
            return self.loc.find_sub("mounts", i, "dynamic", ax) if found is None else found
        return Where(self.path, line, fld)

    def unknown_dyn(self, d, allowed, i, ax, fld):
        for k in d:
            if k not in allowed:
                raise self.dyn_where(i, ax, f"{fld}.{k}", k).error(
                    f"unknown key {k!r}",
                    _did_you_mean(k, allowed) + f"allowed keys here: {', '.join(sorted(allowed))}")

    def parse_dynamic(self, md, i, prefix):
        """``[mounts.dynamic.<axis>]``: ``table = "FILE.csv"`` (relative to this file), the three table columns
        inline (SI), or ``model = "hydraulic"|"maxwell"`` with its parameters in the file's units."""
        raw = self.axis_table(md, i, prefix, "dynamic", "table = \"FILE.csv\" or model = \"hydraulic\"|\"maxwell\"")
        if raw is None:
            return (None, None, None)
        out = []
        unit_exp = {"stiffness": self.e["stiffness"], "viscous": self.e["viscous"], "mass": 0, "length": self.e["length"]}
        unit_kind = {"stiffness": "rate", "viscous": "viscous", "mass": "mass", "length": "length"}
        for ax in AXIS_NAMES:
            if ax not in raw:
                out.append(None)
                continue
            fld = f"{prefix}dynamic.{ax}"
            w = self.dyn_where(i, ax, fld)
            d = raw[ax]
            hint = ('write table = "mount1-compression.csv" (columns frequency_hz, stiffness_n_per_m, '
                    'loss_angle_deg; self.path relative to this file) or model = "hydraulic" / "maxwell" with its '
                    'parameters')
            if not isinstance(d, dict):
                raise w.error(f"dynamic.{ax} must be a table, got {show_toml(d)}", hint)
            given = [k for k in ("table", "model") if k in d] + (["inline table"] if any(
                k in d for k in _DYN_TABLE + _DYN_STORAGE) else [])
            if len(given) != 1:
                raise w.error(f"give exactly one of table, model or the inline columns (got "
                              f"{', '.join(given) or 'none'})", hint)
            if "table" in d:
                self.unknown_dyn(d, {"table"}, i, ax, fld)
                t = d["table"]
                tw = self.dyn_where(i, ax, f"{fld}.table", "table")
                if not isinstance(t, str) or not t:
                    raise tw.error(f"table must be a file name (a string), got {show_toml(t)}", hint)
                from engsim.io.stiffness_table import read_stiffness_table
                tp = Path(t)
                out.append(read_stiffness_table(tp if tp.is_absolute() else Path(self.path).parent / tp))
                continue
            if "model" not in d:
                keys = _DYN_STORAGE if any(k in d for k in _DYN_STORAGE[1:]) else _DYN_TABLE
                self.unknown_dyn(d, set(keys), i, ax, fld)
                cols = {}
                for key in keys:
                    kw = self.dyn_where(i, ax, f"{fld}.{key}", key)
                    if key not in d:
                        raise kw.error(f"missing key {key!r}", "an inline table gives frequency_hz, "
                                                               "stiffness_n_per_m and loss_angle_deg, or frequency_hz, "
                                                               "storage_n_per_m and damping_n_s_per_m (SI)")
                    v = d[key]
                    arr, flat = toml_array(v, (len(v) if isinstance(v, list) else 2,), 0, kw)
                    check_values(arr.tolist(), "value", lambda k, kw=kw, flat=flat: (kw.at(f"{kw.field}[{k}]"),
                                                                                     show_toml(flat[k])))
                    cols[key] = arr
                try:
                    out.append(StiffnessTable(**cols, source=""))
                except ModelError as exc:
                    sub = exc.field[len("table"):] if exc.field.startswith("table") else ""
                    raise w.at(fld + sub).error(exc.message, exc.hint) from None
                continue
            model = d["model"]
            mw = self.dyn_where(i, ax, f"{fld}.model", "model")
            if not isinstance(model, str) or model not in _DYN_MODELS:
                raise mw.error(f"unknown model {show_toml(model)}", "use model = \"hydraulic\" or \"maxwell\"")
            cls = _DYN_MODELS[model]
            keys, key_units = getattr(cls, "KEYS", cls.PARAMS), getattr(cls, "KEY_UNITS", cls.UNITS)
            self.unknown_dyn(d, {"model", *keys}, i, ax, fld)
            vals = []
            for p_, kind in zip(keys, key_units):
                pw = self.dyn_where(i, ax, f"{fld}.{p_}", p_)
                if p_ not in d and p_ in getattr(cls, "DEFAULTS", {}):  # an optional parameter (k_b = 0)
                    vals.append(cls.DEFAULTS[p_])
                    continue
                if p_ not in d:
                    raise pw.error(f"missing key {p_!r}", f"a {model} model has {', '.join(p + (' (optional)' if p in getattr(cls, 'DEFAULTS', {}) else '') for p in keys)} "
                                                          f"({_UNIT_NAMES[self.units]['stiffness']}, "
                                                          f"{_UNIT_NAMES[self.units]['viscous']}, kg)")
                x = float(toml_float(d[p_], unit_exp[kind], pw))
                check_values([x], unit_kind[kind], lambda k, pw=pw, raw_=d[p_]: (pw, show_toml(raw_)))
                vals.append(x)
            try:
                out.append(cls(*vals))
            except ModelError as exc:
                p_ = exc.field.split(".")[-1]
                raise self.dyn_where(i, ax, f"{fld}.{p_}", p_).error(exc.message, exc.hint) from None
        return tuple(out)

    def parse_load_cases(self):
        """``[[load_cases]]``: name, gravity (bool), torque (N*m), force (N), acceleration_g (g); global axes."""
        cases, seen = [], {}
        for i, cd in enumerate(self.table_list("load_cases", "load case", "MAX_MOUNTS")):
            prefix = f"load_cases[{i}]."
            self.unknown(cd, _LOAD_CASE, prefix, "load_cases", i)
            nw = self.where(f"{prefix}name", "load_cases", i, "name")
            if "name" not in cd:
                raise nw.error("missing key 'name'", 'name each load case: name = "wot-first-gear"')
            name = cd["name"]
            if not isinstance(name, str) or not name:
                raise nw.error(f"name must be a non-empty string, got {show_toml(name)}", 'e.g. name = "wot-first-gear"')
            if name in seen:
                raise nw.error(f"duplicate load case name {name!r} (first in load_cases[{seen[name]}])",
                               "give each load case a unique name")
            seen[name] = i
            grav = cd.get("gravity", True)
            if not isinstance(grav, bool):
                raise self.where(f"{prefix}gravity", "load_cases", i, "gravity").error(
                    f"gravity must be true or false, got {show_toml(grav)}", "gravity = true adds the weight")
            vals = {key: self.get(cd, key, (3,), f"{prefix}{key}", "load_cases", i, (0, 0, 0), kinds=_every(kind, 3))
                    for key, kind in (("torque", "torque"), ("force", "force"), ("acceleration_g", "acceleration"))}
            try:
                cases.append(LoadCase(name=name, gravity=grav, **vals))
            except ModelError as exc:
                raise nw.error(exc.message, exc.hint) from None
        return tuple(cases)

    def parse_points(self, known, mounts) -> tuple:
        """``[[points]]``: named response points, ``name``, ``body`` (default the engine) and the global
        ``position`` in the file's length unit; each name unique, neither a body's nor a mount's nor ``cg``."""
        out, seen = [], {}
        taken = {n: "body" for n in known}
        taken.update({m.name: "mount" for m in mounts})
        for i, pd in enumerate(self.table_list("points", "point", "MAX_MOUNTS")):
            prefix = f"points[{i}]."
            self.unknown(pd, _POINT, prefix, "points", i)
            nw = self.where(f"{prefix}name", "points", i, "name")
            if "name" not in pd:
                raise nw.error("missing key 'name'", 'name each point: name = "seat_rail"')
            name = pd["name"]
            if not isinstance(name, str) or not name.strip():
                raise nw.error(f"name must be a non-empty string, got {show_toml(name)}", 'e.g. name = "seat_rail"')
            if name in seen:
                raise nw.error(f"duplicate point name {name!r} (first in points[{seen[name]}])",
                               "give each point a unique name")
            if name in taken:
                raise nw.error(f"point name {name!r} is also a {taken[name]} name (a POINT named so means the "
                               + ("body's C.G." if taken[name] == "body" else "mount's position") + ")",
                               "give the point a name of its own, e.g. " + toml_string(f"{name}_point"))
            seen[name] = i
            bw = self.where(f"{prefix}body", "points", i, "body")
            body = pd.get("body", known[0])
            if not isinstance(body, str) or body not in known:
                raise bw.error(f"point {name!r}: unknown body {show_toml(body)}",
                               f"bodies are {', '.join(known)}; without body the point is on {known[0]}")
            pos = self.get(pd, "position", (3,), f"{prefix}position", "points", i, exp=self.e["length"],
                           kinds=_every("length", 3))
            try:
                out.append(NamedPoint(name=name, body=body, position=tuple(float(v) for v in pos)))
            except ModelError as exc:
                raise nw.error(exc.message, exc.hint) from None
        return tuple(out)

    def parse_bodies(self) -> tuple:
        """The [engine] and the [[bodies]]: (engine body, further bodies, where each body's name is)."""
        engine = self.doc.get("engine")
        if not isinstance(engine, dict):
            raise self.where("engine", "engine").error(
                "missing table [engine]" if engine is None else f"engine must be a table [engine], got {show_toml(engine)}",
                "add an [engine] table with mass, cg and inertia")
        ename = engine.get("name", ENGINE)
        if not isinstance(ename, str) or not ename:
            raise self.where("engine.name", "engine", None, "name").error(
                f"name must be a non-empty string, got {show_toml(ename)}", 'e.g. name = "engine"')
        body = self.parse_body(engine, "engine.", "engine", None, ename)
        bodies = []
        body_where = {body.name: self.where("engine.name" if "name" in engine else "engine", "engine", None,
                                       "name" if "name" in engine else None)}
        raw_bodies = self.table_list("bodies", "body", "MAX_BODIES")
        check_count(1 + len(raw_bodies), "bodies", "MAX_BODIES", self.where("bodies", "bodies"))
        for i, bd in enumerate(raw_bodies):
            prefix = f"bodies[{i}]."
            nw = self.where(f"{prefix}name", "bodies", i, "name")
            if "name" not in bd:
                raise nw.error("missing key 'name'", 'name each body: name = "cradle"')
            name = bd["name"]
            if not isinstance(name, str) or not name:
                raise nw.error(f"name must be a non-empty string, got {show_toml(name)}", 'e.g. name = "cradle"')
            if name == GROUND:
                raise nw.error("a body cannot be called 'ground' (the fixed base of mounts)",
                               "name it e.g. cradle or subframe")
            if name in body_where:
                first = body_where[name].line
                raise nw.error(f"duplicate body name {name!r}" + (f" (first on line {first})" if first else ""),
                               "give each body a unique name")
            bodies.append(self.parse_body(bd, prefix, "bodies", i, name))
            body_where[name] = nw
        return body, bodies, body_where

    def parse_mounts(self, known) -> list:
        """The [[mounts]]: all at once when every one is plain (the bulk path), else one by one."""
        raw_mounts = self.doc.get("mounts")
        if not isinstance(raw_mounts, list) or not raw_mounts:
            raise self.where("mounts", "mounts").error("no [[mounts]] tables", "add one [[mounts]] table per mount")
        raw_mounts = self.table_list("mounts", "mount", "MAX_MOUNTS")
        mounts, first_of = _plain_mounts(raw_mounts, self.e, known[0]), {}  # known[0]: the engine's name
        bulk = mounts is not None  # every mount plain and valid: read all at once
        mounts = mounts or []
        if not bulk:
            known_set = set(known)
            mounts = [self.parse_mount(i, md, known, known_set, first_of) for i, md in enumerate(raw_mounts)]
        return mounts

    def parse_mount(self, i, md, known, known_set, first_of) -> Mount:
        """The ``i``-th [[mounts]] table (``first_of``: mount name -> index of the tables read so far)."""
        prefix = f"mounts[{i}]."
        self.unknown(md, _MOUNT, prefix, "mounts", i)
        name = md.get("name", f"mount{i + 1}")
        nw = self.where(f"{prefix}name", "mounts", i, "name")
        if not isinstance(name, str) or not name:
            raise nw.error(f"name must be a non-empty string, got {show_toml(name)}", 'e.g. name = "front_left"')
        if name in first_of:
            raise nw.error(f"duplicate mount name {name!r}", "give each mount a unique name")
        first_of[name] = i
        between = (GROUND, known[0])  # the default follows the engine's name
        bw = self.where(f"{prefix}between", "mounts", i, "between")
        if "between" in md:
            b = md["between"]
            if not (isinstance(b, list) and len(b) == 2 and all(isinstance(s, str) and s for s in b)):
                raise bw.error(f"between must be two names [BASE, BODY], got {show_toml(b)}",
                               'e.g. between = ["ground", "engine"] or ["cradle", "engine"]')
            between = tuple(b)
        for side in between:
            if side != GROUND and side not in known_set:
                raise bw.error(f"unknown body {side!r} in between = [{toml_string(between[0])}, {toml_string(between[1])}]",
                               f"bodies are {', '.join(known)} (and ground): check the spelling or add a [[bodies]] "
                               f"table named {toml_string(side)}"
                               if "between" in md else
                               f"without between a mount is [\"ground\", {toml_string(known[0])}]; bodies are "
                               f"{', '.join(known)}: add between = [BASE, BODY]")
        for one, other, hint in (("angles_deg", "axes", "orient the mount once: angles_deg (three rotations) or "
                                                        "axes (compression and lateral vectors)"),
                                 ("rates", "static_rates", "give the dynamic rates, or the static rates with "
                                                           "static_ratio (rates = static_rates * static_ratio)")):
            if one in md and other in md:
                raise self.where(f"{prefix}{other}", "mounts", i, other).error(
                    f"mount {name!r} has both {one!r} and {other!r}", hint)
        if "rates" not in md and "static_rates" not in md:
            raise self.where(f"{prefix}rates", "mounts", i).error(
                "missing key 'rates'", "add 'rates = [...]' (dynamic) or 'static_rates = [...]' (static, times "
                                       "static_ratio)")
        ratio = self.file_ratio
        if "static_ratio" in md:
            ratio = float(self.get(md, "static_ratio", (), f"{prefix}static_ratio", "mounts", i, kinds=_every("ratio", 1)))
        rate_key = "rates" if "rates" in md else "static_rates"
        rates = self.get(md, rate_key, (3,), f"{prefix}{rate_key}", "mounts", i, exp=self.e["stiffness"],
                    kinds=_every("rate", 3))
        if rate_key == "static_rates":
            # the static rates are the data: pin this mount's ratio (a command's --ratio does not change it)
            ratio = DEFAULT_STATIC_RATIO if ratio is None else ratio
            rates = rates * ratio
            rw = self.where(f"{prefix}static_rates", "mounts", i, "static_rates")
            check_values(rates.tolist(), "rate", lambda k: (rw.at(f"{rw.field}[{k}]"),
                                                            f"{rates[k]:g} (static rate * static_ratio)"))
        vals = {
            "position": self.get(md, "position", (3,), f"{prefix}position", "mounts", i, exp=self.e["length"],
                            kinds=_every("length", 3)),
            "rates": rates,
            "static_ratio": ratio if ("static_ratio" in md or rate_key == "static_rates") else None,
            "axes": self.parse_axes(md, i, prefix, name) if "axes" in md else None,
            "angles_deg": self.get(md, "angles_deg", (3,), f"{prefix}angles_deg", "mounts", i, (0, 0, 0),
                              kinds=_every("angle", 3)),
            "viscous": self.get(md, "viscous", (3,), f"{prefix}viscous", "mounts", i, (0, 0, 0), self.e["viscous"],
                           kinds=_every("viscous", 3)),
            "structural": self.get(md, "structural", (3,), f"{prefix}structural", "mounts", i, (0, 0, 0),
                              self.e["stiffness"], kinds=_every("structural", 3)),
        }
        for key, kind, unit in _ROTATIONAL_KEYS:  # about compression, lateral, fore_aft (default 0)
            if key in md:
                vals[key] = self.get(md, key, (3,), f"{prefix}{key}", "mounts", i, (0, 0, 0), self.e[unit],
                                     kinds=_every(kind, 3))
        vals["curves"], vals["limits"] = self.parse_curves(md, i, prefix), self.parse_limits(md, i, prefix)
        vals["dynamic"] = self.parse_dynamic(md, i, prefix)
        try:
            return Mount(name=name, between=between, **vals)
        except ModelError as exc:
            k = exc.field.split(".")[-1].split("[")[0] if "." in exc.field else "name"
            raise self.where(f"{prefix}{k}", "mounts", i, k).error(exc.message, exc.hint) from None

    def check_every_body_mounted(self, known, mounts, body_where, engine_name) -> None:
        """Refuse a body that no mount carries or bases (it would be free)."""
        used = {s for m in mounts for s in m.between}
        for b in known:
            if b not in used:
                bw = body_where[b]
                if bw.line is None:
                    bw = self.where(bw.field, "engine")
                raise bw.error(f"body {b!r} has no mount",
                               f"add a [[mounts]] table with between = [\"ground\", {toml_string(b)}] (or another body as base)"
                               + (", or remove the body" if b != engine_name else ""))

    def parse_cradle(self) -> list:
        """The [[cradle]] mounts (ENGSIM's cradle: X Y Z rates and three further values)."""
        cradle = []
        for i, cd in enumerate(self.table_list("cradle", "cradle mount", "MAX_MOUNTS")):
            self.unknown(cd, _CRADLE, f"cradle[{i}].", "cradle", i)
            pos = self.get(cd, "position", (3,), f"cradle[{i}].position", "cradle", i, exp=self.e["length"],
                      kinds=_every("length", 3))
            # X Y Z rates, then three values taken as they are (presumably angles, see legacy.py)
            stiff = self.get(cd, "stiffness", (6,), f"cradle[{i}].stiffness", "cradle", i,
                        exp=(self.e["stiffness"],) * 3 + (0,) * 3, kinds=(("rate", 0, 3), ("value", 3, 6)))
            try:
                cradle.append(CradleMount(position=pos, stiffness=stiff))
            except ModelError as exc:  # pragma: no cover - every value is checked above
                raise self.where(f"cradle[{i}].stiffness", "cradle", i, "stiffness").error(exc.message, exc.hint) from None
        return cradle


def parse_toml(text: str, *, path: str = "<input.toml>", check=None) -> EngineSystem:
    """Parse engsim TOML text into an :class:`EngineSystem`.

    Raises
    ------
    InputError
        With file, line and field for a syntax error, an unknown or missing
        key, a value of the wrong type or shape (a boolean or a string where a
        number belongs), a non-finite or out-of-range value
        (:mod:`engsim.io.limits`), a non-physical body, and for bodies and
        ``between`` that do not fit together (an unknown body, a duplicate body
        name, a body called ``ground``, a body without mounts).
    """
    return _TomlReader(text, str(path)).read(check)


def read_toml(path, *, check=None) -> EngineSystem:
    """Read an engsim TOML input file (see :func:`parse_toml`; the file checks:
    :func:`engsim.io.validate.read_input_text`; ``check``: :func:`engsim.io.validate.check_system`)."""
    return parse_toml(read_input_text(path, utf8=True), path=str(path), check=check)


def _fmt(v) -> str:
    arr = np.asarray(v, float)
    if arr.ndim == 0:
        return repr(float(arr))
    return "[" + ", ".join(_fmt(x) for x in arr) + "]"


def decimal_literal(d: Decimal) -> str:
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
    return decimal_literal(Decimal(repr(float(arr))).scaleb(-exp, _CTX))


def toml_string(s: str) -> str:
    """``s`` as a TOML basic string: JSON's escapes are TOML's (quotes, backslashes, control characters);
    JSON leaves DEL as it is, TOML does not."""
    import json
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _body_lines(b: RigidBody, e, u) -> list:
    free_rot = any(r in b.dofs for r in DOF_NAMES[3:])
    return [f"mass = {_fmt(b.mass)}  # kg",
            f"cg = {_fmt_in(b.cg, e['length'])}  # {u['length']}, global"] + (
        [f"dofs = [{', '.join(toml_string(d) for d in b.dofs)}]  # the DOF the body has; the others held"]
        if b.is_reduced else []) + (
        [f"inertia = {_fmt_in(b.inertia, e['inertia'])}  # {u['inertia']}, tensor about the C.G."] if free_rot else []) + (
        [f"principal_axes_angles_deg = {_fmt(b.principal_angles_deg)}"] if b.principal_angles_deg is not None else [])


def format_toml(system: EngineSystem, *, units: str = "SI") -> str:
    """TOML text for ``system`` in the unit system ``units`` ("SI" or "mm").

    ``[[bodies]]`` and a mount's ``between`` are written only where they
    differ from the default (the engine alone, mounts from ground to the
    engine, whatever its name), so a one-body system gives the same text as before they existed.
    """
    if units not in UNIT_SYSTEMS:
        raise OptionError(f"unknown unit system {units!r}; use one of {', '.join(UNIT_SYSTEMS)}")
    e, u = _EXPONENTS[units], _UNIT_NAMES[units]
    b = system.body
    out = ["# engsim input file (layout: docs/input.md, \"Input files and conventions\")",
           f"title = {toml_string(system.title)}",
           f"units = {toml_string(units)}",
           f"gravity = {_fmt(system.gravity)}  # m/s^2"]
    # the frame and the file's static ratio only where they differ from the defaults (same text as before)
    if system.up != _DEFAULT_UP:
        out.append(f"up = {_fmt(system.up)}  # upward direction in this file's coordinates; gravity along -up")
    if system.crank_axis != _DEFAULT_CRANK:
        out.append(f"crank_axis = {_fmt(system.crank_axis)}  # crankshaft direction (torque roll axis, eTRA)")
    if system.static_ratio is not None:
        out.append(f"static_ratio = {_fmt(system.static_ratio)}  # dynamic/static stiffness ratio of every mount "
                   "without its own")
    out += ["", "[engine]"]
    if b.name != ENGINE:
        out.append(f"name = {toml_string(b.name)}")
    out += _body_lines(b, e, u)
    for ob in system.bodies:
        out += ["", "[[bodies]]", f"name = {toml_string(ob.name)}"] + _body_lines(ob, e, u)
    for m in system.mounts:
        out += ["", "[[mounts]]", f"name = {toml_string(m.name)}"]
        if m.between != (GROUND, b.name):  # the default follows the engine's name
            out.append(f"between = [{toml_string(m.base)}, {toml_string(m.carried)}]  # BASE (P, Q, R axes fixed to it), BODY")
        out += [f"position = {_fmt_in(m.position, e['length'])}  # {u['length']}, global",
                f"rates = {_fmt_in(m.rates, e['stiffness'])}  # {u['stiffness']}: compression, lateral, fore/aft"]
        if m.static_ratio is not None:  # the dynamic rates are written (exact); the static ones in the comment
            scale = 10.0 ** -e["stiffness"]
            static = ", ".join(f"{r / m.static_ratio * scale:.7g}" for r in m.rates)
            out.append(f"static_ratio = {_fmt(m.static_ratio)}  # this mount's dynamic/static ratio: static rates "
                       f"[{static}] {u['stiffness']}")
        out += [(f"axes = {{ compression = {_fmt(m.axes[0])}, lateral = {_fmt(m.axes[1])} }}  # unit vectors; "
                 "fore_aft = compression x lateral") if m.axes is not None else
                f"angles_deg = {_fmt(m.angles_deg)}  # about fixed X, then Y, then Z",
                f"viscous = {_fmt_in(m.viscous, e['viscous'])}  # {u['viscous']}",
                f"structural = {_fmt_in(m.structural, e['stiffness'])}  # {u['stiffness']}"]
        for key, _, unit in _ROTATIONAL_KEYS:  # written only where non-zero (files without them read as before)
            if any(getattr(m, key)):
                out.append(f"{key} = {_fmt_in(getattr(m, key), e[unit])}  # {u[unit]}: about compression, "
                           "lateral, fore/aft")
        out += _curve_lines(m, e, u)
        out += _dynamic_lines(m, e, u)
    for c in system.cradle:
        out += ["", "[[cradle]]", f"position = {_fmt_in(c.position, e['length'])}",
                f"stiffness = {_fmt_in(c.stiffness, (e['stiffness'],) * 3 + (0,) * 3)}"]
    for lc in system.load_cases:
        out += ["", "[[load_cases]]", f"name = {toml_string(lc.name)}",
                f"gravity = {'true' if lc.gravity else 'false'}",
                f"torque = {_fmt(lc.torque)}  # N*m on the engine, global axes",
                f"force = {_fmt(lc.force)}  # N at the engine's C.G., global axes",
                f"acceleration_g = {_fmt(lc.acceleration_g)}  # vehicle acceleration in g: load -m*a"]
    for pt in system.points:
        out += ["", "[[points]]", f"name = {toml_string(pt.name)}", f"body = {toml_string(pt.body)}",
                f"position = {_fmt_in(pt.position, e['length'])}  # {u['length']}, global"]
    return "\n".join(out) + "\n"


def _curve_lines(m: Mount, e, u) -> list:
    """``[mounts.curves]`` and ``[mounts.limits]`` of one mount (nothing where it has none)."""
    out = []
    if any(c is not None for c in m.curves):
        out += ["[mounts.curves]  # static force-deflection: deflection in " + u["length"] + ", force in N"]
        for ax, c in zip(AXIS_NAMES, m.curves):
            if c is not None:
                out.append(f"{ax} = {{ deflection = {_fmt_in(c.deflection, e['length'])}, force = {_fmt(c.force)} }}")
    if any(lim is not None for lim in m.limits):
        out += [f"[mounts.limits]  # [min, max] deflection, {u['length']}"]
        for ax, lim in zip(AXIS_NAMES, m.limits):
            if lim is not None:
                out.append(f"{ax} = {_fmt_in(lim, e['length'])}")
    return out


def _dynamic_lines(m: Mount, e, u) -> list:
    """``[mounts.dynamic.<axis>]`` of one mount: a lumped model's parameters in the file's units, a table INLINE
    (its three columns, SI, exact), so that the text alone reads back to the same model."""
    out = []
    exps = {"stiffness": e["stiffness"], "viscous": e["viscous"], "mass": 0, "length": e["length"]}
    names = {"stiffness": u["stiffness"], "viscous": u["viscous"], "mass": "kg", "length": u["length"]}
    for ax, d in zip(AXIS_NAMES, m.dynamic):
        if d is None:
            continue
        out.append(f"[mounts.dynamic.{ax}]")
        if isinstance(d, StiffnessTable):
            if d.source:
                out[-1] += f"  # read from {d.source}"
            out += [f"{key} = {_fmt(getattr(d, key))}" for key in d.columns]
        else:
            out.append(f"model = {toml_string(d.kind)}")
            defaults = getattr(d, "DEFAULTS", {})  # an optional parameter at its default is left out (k_b = 0)
            out += [f"{p} = {_fmt_in(getattr(d, p), exps[kind])}  # {names[kind]}"
                    for p, kind in zip(getattr(d, "KEYS", d.PARAMS), getattr(d, "KEY_UNITS", d.UNITS))
                    if not (p in defaults and getattr(d, p) == defaults[p])]
    return out


def write_toml(system: EngineSystem, path, *, units: str = "SI") -> None:
    """Write ``system`` as engsim TOML, atomically."""
    from engsim.io.atomic import write_text_atomic  # writers only (tempfile): not loaded by a reader
    write_text_atomic(path, format_toml(system, units=units))
