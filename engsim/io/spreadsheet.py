"""Mount tables from spreadsheets (CSV, XLSX) plus an engine file -> an engsim system.

A mount table has one header row, then (optionally) one units row, then one row per mount::

    name,   x,    y,    z,   compression, lateral, fore_aft, theta_x, theta_y, theta_z
    units,  mm,   mm,   mm,  N/mm,        N/mm,    N/mm,     deg,     deg,     deg
    mount1, 1312, -240, 462, 223.667,     44.733,  44.733,   0,       -45,     0

CSV cells are separated by ``,``, or by ``;`` or tabs when the header row has more of those (then a
decimal comma, ``223,667``, is read as a decimal point).

Columns (header names are case-insensitive; spaces, ``-`` and ``/`` read as ``_``):

- required: ``name, x, y, z`` (the mount's position, file coordinates) and the rates
  ``compression, lateral, fore_aft`` (dynamic), or instead ``static_compression,
  static_lateral, static_fore_aft`` (static rates, times the mount's ``static_ratio``);
- orientation, optional: ``theta_x, theta_y, theta_z`` (degrees, ENGSIM's rotations) or the axis
  vectors ``compression_x, compression_y, compression_z, lateral_x, lateral_y, lateral_z`` (unit
  vectors, fore_aft = compression x lateral), not both; neither: the mount's axes are X, Y, Z;
- optional: ``viscous_compression, viscous_lateral, viscous_fore_aft``,
  ``structural_compression, structural_lateral, structural_fore_aft`` (damping, 0 when absent),
  ``static_ratio`` (the mount's dynamic/static ratio) and ``base``, ``body`` (text: the TOML's
  ``between = [BASE, BODY]``, the body names of the engine file or ``ground``; an empty cell or no
  column: ``ground`` and ``engine``, the TOML's default).

The units row is the row after the header whose ``name`` cell is ``units`` (or empty); each cell
names its column's unit: ``m``/``mm``, ``N/m``/``N/mm``, ``N*s/m``/``N*s/mm`` (also ``Ns/mm``,
``N.s/mm``), ``deg``; axis and ratio columns take none (empty or ``-``).  Without a units row the
table is in ``units`` (``"SI"`` or ``"mm"``, the command's ``--units``); with a units row, the row governs.

Numbers are converted by a decimal shift of the cell as written (like the TOML reader), so a table
in mm and its TOML in mm read to the same doubles.  Every bad cell is an
:class:`~engsim.errors.InputError` naming the file, the sheet (XLSX), the row and the column.

The engine file (``--engine``) is an engsim TOML without ``[[mounts]]``: ``[engine]``, its
``[[bodies]]`` (a cradle, ...) and anything top-level (``title``, ``units``, ``gravity``, ``up``,
``crank_axis``, ``static_ratio``).  The table's mounts are appended to it (in its units) and the whole
is read by :func:`engsim.io.toml_input.parse_toml`, so every rule of the TOML input applies (an unknown
body in ``base``/``body`` is named with its row).  An engine file with ``[[bodies]]`` needs the
``base``/``body`` columns.
"""

from __future__ import annotations

import csv
import io
import re
import tomllib
from decimal import Decimal, InvalidOperation
from pathlib import Path

from engsim.errors import InputError
from engsim.io.validate import (DECIMAL_CONTEXT, Where, check_mount_axes, check_unit_vector, check_values,
                                 read_input_text)

__all__ = ["read_mount_table", "parse_mount_table", "system_from_table", "TABLE_SUFFIXES"]

#: File suffixes read as mount tables by ``engsim convert``.
TABLE_SUFFIXES = (".csv", ".xlsx")

_AX = ("compression", "lateral", "fore_aft")
_KIND = {  # column -> (quantity, TOML key, index)
    "x": ("length", "position", 0), "y": ("length", "position", 1), "z": ("length", "position", 2),
    **{a: ("rate", "rates", i) for i, a in enumerate(_AX)},
    **{f"static_{a}": ("rate", "static_rates", i) for i, a in enumerate(_AX)},
    **{f"theta_{c}": ("angle", "angles_deg", i) for i, c in enumerate("xyz")},
    **{f"compression_{c}": ("component", "compression", i) for i, c in enumerate("xyz")},
    **{f"lateral_{c}": ("component", "lateral", i) for i, c in enumerate("xyz")},
    **{f"viscous_{a}": ("viscous", "viscous", i) for i, a in enumerate(_AX)},
    **{f"structural_{a}": ("structural", "structural", i) for i, a in enumerate(_AX)},
    "static_ratio": ("ratio", "static_ratio", None),
    "base": ("text", "between", 0), "body": ("text", "between", 1),
}
#: Text columns (no unit, no number): the two sides of ``between``, their defaults.
_TEXT = {"base": "ground", "body": "engine"}
_GROUPS = {  # TOML key -> its columns (all or none)
    "position": ("x", "y", "z"), "rates": _AX, "static_rates": tuple(f"static_{a}" for a in _AX),
    "angles_deg": ("theta_x", "theta_y", "theta_z"),
    "compression": ("compression_x", "compression_y", "compression_z"),
    "lateral": ("lateral_x", "lateral_y", "lateral_z"),
    "viscous": tuple(f"viscous_{a}" for a in _AX), "structural": tuple(f"structural_{a}" for a in _AX),
}
#: unit text -> (quantity family, power of ten to SI)
_UNITS = {
    "m": ("length", 0), "mm": ("length", -3),
    "n/m": ("stiffness", 0), "n/mm": ("stiffness", 3),
    "n*s/m": ("viscous", 0), "ns/m": ("viscous", 0), "n.s/m": ("viscous", 0), "n s/m": ("viscous", 0),
    "n*s/mm": ("viscous", 3), "ns/mm": ("viscous", 3), "n.s/mm": ("viscous", 3), "n s/mm": ("viscous", 3),
    "deg": ("angle", 0), "degrees": ("angle", 0), "°": ("angle", 0),
    "": ("none", 0), "-": ("none", 0), "1": ("none", 0),
}
_FAMILY = {"length": "length", "rate": "stiffness", "structural": "stiffness", "viscous": "viscous",
           "angle": "angle", "component": "none", "ratio": "none", "text": "none"}
_SYSTEM_EXP = {"SI": {"length": 0, "stiffness": 0, "viscous": 0, "angle": 0, "none": 0},
               "mm": {"length": -3, "stiffness": 3, "viscous": 3, "angle": 0, "none": 0}}
_UNIT_HINT = {"length": "m or mm", "stiffness": "N/m or N/mm", "viscous": "N*s/m or N*s/mm", "angle": "deg",
              "none": "nothing (leave it empty)"}


def _col_letter(j: int) -> str:
    s = ""
    j += 1
    while j:
        j, r = divmod(j - 1, 26)
        s = chr(65 + r) + s
    return s


def _norm_header(text) -> str:
    return re.sub(r"[\s/\-]+", "_", str(text if text is not None else "").strip().lower()).strip("_")


def _cell_text(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "TRUE" if v else "FALSE"  # refused below as not a number
    if isinstance(v, (int, float)):
        return repr(v) if isinstance(v, float) else str(v)
    return str(v).strip()


def _delimiter(text: str) -> str:
    """``,`` unless the first non-blank line has more ``;`` (a European spreadsheet's CSV) or tabs."""
    first = next((ln for ln in text.split("\n") if ln.strip()), "")
    counts = {d: first.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=counts.get)
    return best if counts[best] > counts[","] else ","


def _rows_csv(path: Path):
    text = read_input_text(path, utf8=True, what="mount table")
    delim = _delimiter(text)
    rows = [row for row in csv.reader(io.StringIO(text), delimiter=delim)]
    if delim != ",":  # a decimal comma (1,5) where the comma does not separate cells
        rows = [[re.sub(r"^([-+]?\d*),(\d+)$", r"\1.\2", c.strip()) for c in row] for row in rows]
    return rows, None


def _rows_xlsx(path: Path, sheet):
    try:
        import openpyxl
    except ImportError:
        raise InputError("reading .xlsx needs openpyxl", path=str(path),
                         hint="pip install 'engsim[xlsx]' (or openpyxl), or save the sheet as CSV") from None
    import zipfile
    try:
        wb = openpyxl.load_workbook(path, read_only=True, data_only=True)
    except FileNotFoundError:
        raise InputError("no such file", path=str(path), hint="check the path") from None
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as exc:
        raise InputError(f"not a readable .xlsx workbook ({type(exc).__name__})", path=str(path),
                         hint="save it from a spreadsheet program as .xlsx, or as CSV") from None
    try:
        if sheet is None:
            ws = wb.worksheets[0]
        elif sheet in wb.sheetnames:
            ws = wb[sheet]
        else:
            raise InputError(f"no sheet {sheet!r}", path=str(path), field="sheet",
                             hint=f"sheets: {', '.join(wb.sheetnames)}")
        rows = [list(r) for r in ws.iter_rows(values_only=True)]
        return rows, ws.title
    finally:
        wb.close()


def read_mount_table(path, *, units: str | None = None, sheet: str | None = None) -> list:
    """The mounts of a CSV or XLSX table: a list of dicts of TOML-ready values (see :func:`parse_mount_table`)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        rows, title = _rows_csv(path)
        if sheet is not None:
            raise InputError("a CSV file has no sheets", path=str(path), field="sheet", hint="give no sheet")
    elif suffix == ".xlsx":
        rows, title = _rows_xlsx(path, sheet)
    else:
        raise InputError(f"unknown mount table type {suffix!r}", path=str(path), hint="use .csv or .xlsx")
    return parse_mount_table(rows, path=str(path), sheet=title, units=units)


def parse_mount_table(rows, *, path: str = "<table>", sheet: str | None = None, units: str | None = None) -> list:
    """Mounts from rows of cells (header, optional units row, data).

    Returns a list of ``(row number, dict)``; each dict maps TOML mount keys to lists of
    :class:`~decimal.Decimal` in SI (``name`` to the text), ready to be written in any unit system.
    """
    def where(r, j, col):
        place = (f"sheet {sheet!r}, " if sheet else "") + f"row {r}, column {_col_letter(j)}"
        return Where(path, r, f"{place} ({col})" if col else place)

    rows = [[_cell_text(c) for c in row] for row in rows]
    # the header: the first row that is not blank or a comment
    start = next((i for i, row in enumerate(rows) if any(row) and not row[0].startswith("#")), None)
    if start is None:
        raise InputError("the table is empty: no header row", path=path,
                         hint="the first row names the columns: name, x, y, z, compression, lateral, fore_aft")
    header = [_norm_header(h) for h in rows[start]]
    while header and not header[-1]:
        header.pop()
    hr = start + 1
    cols = {}
    for j, h in enumerate(header):
        if h != "name" and h not in _KIND:
            raise where(hr, j, rows[start][j] or "empty").error(
                f"unknown column {rows[start][j]!r}" if h else "a column without a header",
                "columns: name, x, y, z, compression, lateral, fore_aft (or static_...), theta_x/y/z or "
                "compression_x/y/z + lateral_x/y/z, viscous_..., structural_..., static_ratio, base, body")
        if h in cols:
            raise where(hr, j, h).error(f"column {h!r} appears twice (first in column {_col_letter(cols[h])})",
                                        "give each column once")
        cols[h] = j
    for need in ("name", "x", "y", "z"):
        if need not in cols:
            raise where(hr, len(header), need).error(f"missing column {need!r}",
                                                     "the header needs name, x, y, z and the three rates")
    groups = {}
    for key, members in _GROUPS.items():
        have = [c for c in members if c in cols]
        if have and len(have) != len(members):
            miss = [c for c in members if c not in cols]
            raise where(hr, cols[have[0]], have[0]).error(f"column {have[0]!r} without {', '.join(miss)}",
                                                          f"give all of {', '.join(members)} or none")
        groups[key] = bool(have)
    for one, other, what in (("rates", "static_rates", "the rates: compression, lateral, fore_aft (dynamic) or "
                                                       "static_compression, static_lateral, static_fore_aft"),
                             ("angles_deg", "compression", "the orientation: theta_x/y/z or axis vectors")):
        if groups[one] and groups[other]:
            raise where(hr, cols[_GROUPS[other][0]], _GROUPS[other][0]).error(
                f"both {one} and {other} columns", f"give one of {what}")
    if not (groups["rates"] or groups["static_rates"]):
        raise where(hr, len(header), "compression").error("missing the rate columns",
                                                          "add compression, lateral, fore_aft (N/m or N/mm)")
    if groups["compression"] != groups["lateral"]:
        raise where(hr, len(header), "lateral_x").error("axis vectors need both compression_x/y/z and "
                                                        "lateral_x/y/z", "fore_aft = compression x lateral")

    # the units row
    data = start + 1
    exps = {}
    if data < len(rows) and cols["name"] < len(rows[data]) and rows[data][cols["name"]].lower() in ("units", "unit", ""):
        urow = rows[data]  # it governs the table (a command's --units then names the output's units only)
        for h, j in cols.items():
            if h == "name":
                continue
            text = urow[j] if j < len(urow) else ""
            fam = _FAMILY[_KIND[h][0]]
            key = text.strip().lower()
            got = _UNITS.get(key, _UNITS.get(key.replace(" ", "")))
            if got is None or got[0] != fam:
                raise where(data + 1, j, h).error(f"unit {text!r} does not fit column {h!r}",
                                                  f"give {_UNIT_HINT[fam]}")
            exps[h] = got[1]
        data += 1
    else:
        system = units or "SI"
        if system not in _SYSTEM_EXP:
            raise InputError(f"unknown units {system!r}", path=path, field="units", hint="use SI or mm")
        exps = {h: _SYSTEM_EXP[system][_FAMILY[_KIND[h][0]]] for h in cols if h != "name"}

    mounts, seen = [], {}
    for i in range(data, len(rows)):
        row = rows[i]
        r = i + 1
        if not any(row) or row[0].startswith("#"):
            continue
        name = row[cols["name"]] if cols["name"] < len(row) else ""
        if not name:
            raise where(r, cols["name"], "name").error("empty mount name", "name every mount, e.g. front_left")
        if name in seen:
            raise where(r, cols["name"], "name").error(f"duplicate mount name {name!r} (first in row {seen[name]})",
                                                       "give each mount a unique name")
        seen[name] = r
        for j in range(len(header), len(row)):
            if row[j]:
                raise where(r, j, "").error(f"a value {row[j]!r} beyond the last named column",
                                            "name the column in the header or clear the cell")
        m = {"name": name}
        if "base" in cols or "body" in cols:
            m["between"] = [(row[cols[h]] if h in cols and cols[h] < len(row) else "") or _TEXT[h]
                            for h in ("base", "body")]
        for h, j in cols.items():
            if h == "name" or h in _TEXT:
                continue
            kind, key, k = _KIND[h]
            text = row[j] if j < len(row) else ""
            w = where(r, j, h)
            optional = key in ("viscous", "structural", "static_ratio")
            if text == "":
                if optional:
                    continue
                raise w.error("empty cell", "give a number" + (" (a formula without a saved value reads as empty: "
                                                              "save the workbook in a spreadsheet program)"
                                                              if sheet else ""))
            try:
                d = Decimal(text.replace(",", "") if re.fullmatch(r"[-+]?\d{1,3}(,\d{3})+(\.\d*)?", text) else text)
            except InvalidOperation:
                raise w.error(f"{text!r} is not a number", "give a plain number (no unit in the cell)") from None
            if not d.is_finite():
                raise w.error(f"{text!r} is not finite", "give a finite number")
            d = d.scaleb(exps[h], DECIMAL_CONTEXT)
            check_values([float(d)], kind, lambda _k, w=w, text=text: (w, text))
            if k is None:
                m[key] = d
            else:
                m.setdefault(key, [None, None, None])[k] = d
        for key in ("viscous", "structural"):
            if key in m and None in m[key]:
                j = cols[_GROUPS[key][m[key].index(None)]]
                raise where(r, j, _GROUPS[key][m[key].index(None)]).error(
                    "empty cell while the other damping cells of the row are given", "give 0 for no damping")
        if "compression" in m:
            wp = where(r, cols["compression_x"], "compression_x..z")
            wq = where(r, cols["lateral_x"], "lateral_x..z")
            p = check_unit_vector([float(x) for x in m.pop("compression")], wp, f"mount {name!r}: compression axis")
            q = check_unit_vector([float(x) for x in m.pop("lateral")], wq, f"mount {name!r}: lateral axis")
            p, q, _ = check_mount_axes(p, q, wp, name)
            m["axes"] = (p, q)
        mounts.append((r, m))
    if not mounts:
        raise InputError("the table has no mount rows", path=path, line=data + 1,
                         hint="add one row per mount below the header (and units row)")
    return mounts


def _literal(d: Decimal) -> str:
    from engsim.io.toml_input import decimal_literal
    return decimal_literal(d)


def system_from_table(table_path, engine_path, *, units: str | None = None, sheet: str | None = None, check=None):
    """The engsim system of a mount table and an engine file: ``(system, table unit system)``.

    The table unit system is ``units`` when given, else ``"mm"`` when every unit of the units row is a
    mm one (or has no length), else ``"SI"``: the unit system the written TOML should use.
    """
    from engsim.io.toml_input import toml_string, parse_toml
    from engsim.model.units import EXPONENTS
    mounts = read_mount_table(table_path, units=units, sheet=sheet)
    engine_path = Path(engine_path)
    text = read_input_text(engine_path, utf8=True, what="engine file")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        doc = None  # parse_toml below reports the syntax error with its line
    if doc is not None and "mounts" in doc:
        from engsim.io.locate import TomlLocator
        raise InputError("the engine file has [[mounts]]; the mount table gives them", path=str(engine_path),
                         line=TomlLocator(text).find("mounts"), field="mounts",
                         hint="remove the [[mounts]] tables from the engine file (or convert without a table)")
    if doc is not None and doc.get("bodies") and not any("between" in m for _, m in mounts):
        raise InputError("an engine file with [[bodies]] needs the table's base and body columns (which body "
                         "each mount joins to which)", path=str(engine_path), field="bodies",
                         hint="add columns base and body to the table (ground, engine or a body's name)")
    file_units = doc.get("units", "SI") if isinstance(doc, dict) else "SI"
    e = EXPONENTS.get(file_units, EXPONENTS["SI"])
    shift = {"position": e["length"], "rates": e["stiffness"], "static_rates": e["stiffness"],
             "viscous": e["viscous"], "structural": e["stiffness"], "angles_deg": 0, "static_ratio": 0}
    lines = text.rstrip("\n").split("\n")
    start_of = []
    for r, m in mounts:
        lines += ["", "[[mounts]]"]
        start_of.append((len(lines), r))
        lines.append("name = " + toml_string(m["name"]))
        for key in ("position", "rates", "static_rates", "angles_deg", "viscous", "structural", "static_ratio"):
            if key not in m:
                continue
            v = m[key]
            if isinstance(v, list):
                lines.append(f"{key} = [" + ", ".join(_literal(d.scaleb(-shift[key], DECIMAL_CONTEXT))
                                                      for d in v) + "]")
            else:
                lines.append(f"{key} = {_literal(v)}")
        if "axes" in m:
            p, q = m["axes"]
            lines.append(f"axes = {{ compression = [{', '.join(repr(x) for x in p)}], "
                         f"lateral = [{', '.join(repr(x) for x in q)}] }}")
        if "between" in m:
            lines.append("between = [" + ", ".join(toml_string(x) for x in m["between"]) + "]")
    combined = "\n".join(lines) + "\n"
    n_engine = text.count("\n")
    try:
        system = parse_toml(combined, path=str(engine_path), check=check)
    except InputError as exc:
        if exc.line is None or exc.line <= n_engine:
            raise
        row = max((r for start, r in start_of if start <= exc.line), default=start_of[0][1])
        raise InputError(exc.message, path=str(table_path), line=row, field=f"row {row} ({exc.field})",
                         hint=exc.hint) from None
    if units is not None:
        out_units = units
    else:
        out_units = "mm" if _table_is_mm(table_path, sheet) else "SI"
    return system, out_units


def _table_is_mm(table_path, sheet) -> bool:
    """True when the table's units row names mm units (length or rates) and no SI ones."""
    path = Path(table_path)
    rows, _ = _rows_csv(path) if path.suffix.lower() == ".csv" else _rows_xlsx(path, sheet)
    rows = [[_cell_text(c) for c in row] for row in rows]
    start = next(i for i, row in enumerate(rows) if any(row) and not row[0].startswith("#"))
    if start + 1 >= len(rows):
        return False
    urow = [c.strip().lower() for c in rows[start + 1]]
    if not urow or urow[0] not in ("units", "unit", ""):
        return False
    exps = [_UNITS.get(c, ("none", 0)) for c in urow[1:]]
    return any(x[1] != 0 for x in exps if x[0] != "none") and all(x[1] != 0 for x in exps
                                                                   if x[0] not in ("none", "angle"))
