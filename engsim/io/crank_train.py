"""The ``[crank_train]`` table of a TOML input file: the explicit form, the short form, the pressure tables.

:func:`read_crank_train` reads it into a :class:`~engsim.model.crank_train.CrankTrain` (None when the file
has none), in the file's unit system (lengths in m or mm, ``rotating_inertia`` in kg*m^2 or kg*mm^2,
``mass_radius`` in kg*m or kg*mm; masses in kg, angles in degrees, pressures in bar), with the system's
``up`` and ``crank_axis``.  Every error is one located line (file, line, field, fix).

The short form (``layout = "inline" | "V" | "boxer"``) generates the cylinder tables; its conventions:

- Cylinders are numbered 1, 2, ... along the crank axis from ``crank_centre``, ``cylinder_pitch`` apart:
  inline and boxer, cylinder ``j`` at offset ``(j - 1) * cylinder_pitch``, each on its own throw; a V,
  cylinders ``2k - 1`` and ``2k`` on throw ``k`` at offset ``(k - 1) * cylinder_pitch`` (the even one
  ``bank_stagger`` further along, default 0).
- Banks: ``axis`` (default ``up`` made perpendicular to the crank axis) is the inline cylinders' axis, a V's
  bisector; a V's odd cylinders lie on bank A at ``+bank_angle_deg / 2`` about the crank axis from it, its
  even ones on bank B at ``-bank_angle_deg / 2``; a boxer's odd cylinders point along ``axis`` turned
  +90 degrees about the crank axis, its even ones the opposite way.
- The firing order fires evenly: the ``n``-th cylinder of ``firing_order`` has its firing TDC at crank angle
  ``(n - 1) * 720 / cylinders`` (360 for a two-stroke).  That fixes each throw's angle (a cylinder at axis
  angle ``alpha`` is at TDC when its throw points along it: ``throw = alpha - tdc``), so the firing order
  implies the crank: inline four 1-3-4-2 the flat crank (throws 0, 180, 180, 0), inline six 1-5-3-6-2-4
  throws 0, 240, 120, 120, 240, 0; a V's pair shares one crank pin when its two TDCs are ``bank_angle_deg``
  apart (mod 360) as the banks are, else each has its own (split pins: a V6 firing 1-6-5-4-3-2 evenly has
  its pair's pins 60 degrees apart at a 60-degree bank angle, 30 at 90); a V8 with shared pins is flat-plane (throws at 0 and 180) or cross-plane
  (0, 90, 270, 180), and ``crank = "flat" | "cross"`` checks which (and picks the firing order
  when none is given: cross 1-8-4-3-6-5-7-2, flat 1-4-3-2-7-6-5-8).
- ``rotating_mass`` is per throw (kg at crank radius): a V's two cylinders get half each.

Default firing orders: inline 2: 1-2, 3: 1-3-2, 4: 1-3-4-2, 5: 1-2-4-5-3, 6: 1-5-3-6-2-4; V6: 1-6-5-4-3-2;
V8: by ``crank``; boxer 2: 1-2, 4: 1-3-2-4, 6: 1-6-3-2-5-4 (others: give ``firing_order``).

A pressure table is a CSV file (path relative to the input file): a header line ``crank_angle_deg,
pressure_bar`` then one row per angle, from the cylinder's firing TDC (0) over the cycle (720 or 360
degrees); ``#`` starts a comment.
"""

from __future__ import annotations

import difflib
import math
from decimal import Decimal
from pathlib import Path

import numpy as np

from engsim.errors import InputError, ModelError
from engsim.io.locate import TomlLocator
from engsim.io.toml_input import load_toml_text
from engsim.io.validate import Where, check_values, read_input_text, show_toml, split_lines, toml_float
from engsim.model import units as units_table
from engsim.model.crank_train import (BalanceShaft, Counterweight, CrankTrain, Cylinder, GasPressure,
                                      PressureCurve, perpendicular_unit)

__all__ = ["read_crank_train", "parse_crank_train", "short_form_cylinders", "throw_angles", "DEFAULT_FIRING_ORDERS",
           "read_pressure_csv", "BAR"]

#: Pa per bar.
BAR = 1e5

_TOP = {"strokes", "stroke", "con_rod", "bore", "reciprocating_mass", "rotating_inertia", "crank_centre", "body",
        "cylinders", "counterweights", "balance_shafts", "gas"}
_SHORT = {"layout", "bank_angle_deg", "cylinder_pitch", "firing_order", "rotating_mass", "crank", "axis",
          "bank_stagger"}
_CYLINDER = {"offset", "axis", "tdc_deg", "rotating_mass"}
_COUNTERWEIGHT = {"offset", "mass_radius", "angle_deg"}
_SHAFT = {"order", "sense", "mass_radius", "phase_deg", "position", "direction"}
_GAS = {"pressure", "curves"}
_CURVE = {"rpm", "pressure"}

#: (layout, cylinders) -> the firing order used when the short form gives none.
DEFAULT_FIRING_ORDERS = {
    ("inline", 1): (1,), ("inline", 2): (1, 2), ("inline", 3): (1, 3, 2), ("inline", 4): (1, 3, 4, 2),
    ("inline", 5): (1, 2, 4, 5, 3), ("inline", 6): (1, 5, 3, 6, 2, 4),
    ("V", 6): (1, 6, 5, 4, 3, 2), ("boxer", 2): (1, 2), ("boxer", 4): (1, 3, 2, 4), ("boxer", 6): (1, 6, 3, 2, 5, 4),
}
_V8 = {"cross": (1, 8, 4, 3, 6, 5, 7, 2), "flat": (1, 4, 3, 2, 7, 6, 5, 8)}


class _Reader:
    """One ``[crank_train]`` table: values with their lines."""

    def __init__(self, text, path, doc, system):
        self.path = str(path)
        self.loc = TomlLocator(text)
        self.system = system
        units = doc.get("units", "SI")
        self.units = units if units in units_table.EXPONENTS else "SI"
        self.exp = units_table.EXPONENTS[self.units]

    def where(self, field, table="crank_train", index=None, key=None):
        return Where(self.path, lambda: self.loc.find(table, index, key),
                     f"crank_train.{field}" if field else "crank_train")

    def unknown(self, tab, allowed, where_of, what):
        for key in tab:
            if key not in allowed:
                close = difflib.get_close_matches(key, sorted(allowed), n=1)
                hint = f"did you mean {close[0]!r}?" if close else f"{what} keys are {', '.join(sorted(allowed))}"
                raise where_of(key).error(f"unknown key {key!r}", hint)

    def number(self, tab, key, where, *, quantity="none", default=None, kind="value"):
        if key not in tab:
            if default is None:
                raise where.error(f"missing key {key!r}", f"give {key} = ...")
            return float(default)
        value = toml_float(tab[key], self.exp[quantity], where)
        check_values([value], kind, lambda i: (where, show_toml(tab[key])))
        return value

    def vector(self, tab, key, where, *, quantity="none", default=None):
        if key not in tab:
            if default is None:
                raise where.error(f"missing key {key!r}", f"give {key} = [x, y, z]")
            return tuple(default)
        raw = tab[key]
        if not isinstance(raw, list) or len(raw) != 3:
            raise where.error(f"expected 3 numbers, got {show_toml(raw)}", "give [x, y, z]")
        out = []
        for i, v in enumerate(raw):
            w = where.at(f"{where.field}[{i}]")
            x = toml_float(v, self.exp[quantity], w)
            check_values([x], "length" if quantity == "length" else "value", lambda _i: (w, show_toml(v)))
            out.append(x)
        return tuple(out)

    def integer(self, tab, key, where, allowed=None, default=None):
        if key not in tab:
            if default is None:
                raise where.error(f"missing key {key!r}", f"give {key} = ...")
            return default
        v = tab[key]
        if isinstance(v, bool) or not isinstance(v, int) or (allowed is not None and v not in allowed):
            want = " or ".join(map(str, allowed)) if allowed else "a whole number"
            raise where.error(f"expected {want}, got {show_toml(v)}", f"give {key} = {want.split(' or ')[0]}")
        return v

    def tables(self, tab, key, where):
        v = tab.get(key, [])
        if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
            raise where.error(f"expected tables [[crank_train.{key}]], got {show_toml(v)}",
                              f"write one [[crank_train.{key}]] table per item")
        return v

    def model(self, where_of, make):
        """``make()``, its ModelError located by ``where_of(key)`` at the key the model names."""
        try:
            return make()
        except ModelError as err:
            raise where_of(err.field.split(".")[0].split("[")[0]).error(err.message, err.hint) from None


def _orientation(system):
    return tuple(system.crank_axis), tuple(system.up)


def short_form_cylinders(layout: str, n: int, *, pitch: float, crank_axis, up, strokes: int = 4,
                         bank_angle_deg: float = 90.0, firing_order=None, rotating_mass: float = 0.0,
                         axis=None, bank_stagger: float = 0.0) -> tuple:
    """The cylinders of the short form (see the module's conventions).

    Parameters
    ----------
    layout : str
        ``"inline"``, ``"V"`` or ``"boxer"``.
    n : int
        The number of cylinders (even for a V or a boxer).
    pitch : float, m
        The cylinder (a V's throw) spacing along the crank axis.
    crank_axis, up : (3,) float, unit
        The system's.
    strokes : int
    bank_angle_deg : float
        A V's angle between its banks.
    firing_order : sequence of int, optional
        A permutation of 1..n; None: :data:`DEFAULT_FIRING_ORDERS`.
    rotating_mass : float, kg
        Per throw.
    axis : (3,) float, optional
        The inline axis, a V's bisector, the reference of a boxer's banks; None: ``up`` made perpendicular to
        the crank axis.
    bank_stagger : float, m
        A V's even cylinders' further offset along the crank axis.

    Returns
    -------
    tuple of Cylinder

    Raises
    ------
    ValueError
        A firing order that is not a permutation of 1..n (its message names the problem).
    """
    a = np.asarray(crank_axis, float)
    e0 = perpendicular_unit(up if axis is None else axis, a)
    e1 = np.cross(a, e0)
    order = tuple(firing_order)
    if sorted(order) != list(range(1, n + 1)):
        raise ValueError(f"firing order {'-'.join(map(str, order))} is not a permutation of 1..{n}")
    step = (720.0 if strokes == 4 else 360.0) / n
    tdc = {c: step * i for i, c in enumerate(order)}
    half = math.radians(bank_angle_deg) / 2

    def turned(angle):
        return tuple((math.cos(angle) * e0 + math.sin(angle) * e1).tolist())

    out = []
    for j in range(1, n + 1):
        if layout == "inline":
            offset, direction, mass = (j - 1) * pitch, turned(0.0), rotating_mass
        elif layout == "V":
            odd = j % 2 == 1
            offset = ((j - 1) // 2) * pitch + (0.0 if odd else bank_stagger)
            direction, mass = turned(half if odd else -half), rotating_mass / 2
        else:  # boxer
            offset, direction, mass = (j - 1) * pitch, turned(math.pi / 2 if j % 2 else -math.pi / 2), rotating_mass
        out.append(Cylinder(offset=offset, axis=direction, tdc_deg=tdc[j], rotating_mass=mass))
    return tuple(out)


def throw_angles(cylinders, crank_axis, up) -> tuple:
    """Each cylinder's throw angle at crank angle 0, degrees in [0, 360), about the crank axis from ``up``
    made perpendicular to it: ``alpha - tdc`` with ``alpha`` the axis's angle."""
    a = np.asarray(crank_axis, float)
    e0 = perpendicular_unit(up, a)
    e1 = np.cross(a, e0)
    out = []
    for c in cylinders:
        u = c.axis_array
        alpha = math.degrees(math.atan2(float(u @ e1), float(u @ e0)))
        out.append(round((alpha - c.tdc_deg) % 360.0, 9) % 360.0)
    return tuple(out)


def _v8_crank(cylinders, crank_axis, up):
    """"flat", "cross" or None (split pins or another crank) for a V8 of the short form."""
    angles = throw_angles(cylinders, crank_axis, up)
    pairs = [(angles[2 * k], angles[2 * k + 1]) for k in range(4)]
    if any(abs((p - q + 180) % 360 - 180) > 1e-6 for p, q in pairs):
        return None
    rel = [round((p[0] - pairs[0][0]) % 360.0, 6) % 360.0 for p in pairs]
    if set(rel) <= {0.0, 180.0}:
        return "flat"
    if sorted(rel) == [0.0, 90.0, 180.0, 270.0]:
        return "cross"
    return None


def _read_short(rd: _Reader, ct: dict, strokes: int):
    where = rd.where
    layout = ct["layout"]
    w = where("layout", key="layout")
    if layout not in ("inline", "V", "boxer"):
        raise w.error(f"unknown layout {show_toml(layout)}", 'give layout = "inline", "V" or "boxer"')
    wn = where("cylinders", key="cylinders")
    n = rd.integer(ct, "cylinders", wn)
    if not 1 <= n <= 24 or (layout != "inline" and n % 2):
        raise wn.error(f"{n} cylinders for layout {layout!r}", "give 1 to 24 cylinders (an even number for a V or "
                       "a boxer)")
    pitch = rd.number(ct, "cylinder_pitch", where("cylinder_pitch", key="cylinder_pitch"), quantity="length",
                      kind="length", default=0.0 if n == 1 else None)
    bank = 0.0
    if layout == "V":
        wb = where("bank_angle_deg", key="bank_angle_deg")
        bank = rd.number(ct, "bank_angle_deg", wb, kind="angle")
        if not 0.0 < bank < 180.0:
            raise wb.error(f"bank angle {bank:g} degrees", "give the angle between the banks, 0 < bank_angle_deg < 180")
    elif "bank_angle_deg" in ct:
        raise where("bank_angle_deg", key="bank_angle_deg").error(f"bank_angle_deg is for a V, not {layout!r}",
                                                                  "remove it")
    crank = ct.get("crank")
    wc = where("crank", key="crank")
    if crank is not None and not (layout == "V" and n == 8):
        raise wc.error("crank is for a V8 (flat- or cross-plane)", "remove it")
    if crank is not None and crank not in _V8:
        raise wc.error(f"unknown crank {show_toml(crank)}", 'give crank = "cross" or "flat"')
    wf = where("firing_order", key="firing_order")
    if "firing_order" in ct:
        fo = ct["firing_order"]
        if not isinstance(fo, list) or not all(isinstance(c, int) and not isinstance(c, bool) for c in fo):
            raise wf.error(f"expected a list of cylinder numbers, got {show_toml(fo)}", "give e.g. [1, 3, 4, 2]")
    elif layout == "V" and n == 8:
        fo = _V8[crank or "cross"]
    elif (layout, n) in DEFAULT_FIRING_ORDERS:
        fo = DEFAULT_FIRING_ORDERS[(layout, n)]
    else:
        raise wf.error(f"no default firing order for {n} cylinders {layout}", "give firing_order = [1, ...]")
    rot = rd.number(ct, "rotating_mass", where("rotating_mass", key="rotating_mass"), default=0.0)
    stagger = rd.number(ct, "bank_stagger", where("bank_stagger", key="bank_stagger"), quantity="length",
                        kind="length", default=0.0)
    crank_axis, up = _orientation(rd.system)
    axis = None
    if "axis" in ct:
        wa = where("axis", key="axis")
        axis = rd.vector(ct, "axis", wa)
        norm = math.sqrt(sum(x * x for x in axis))
        if not abs(norm - 1) <= 1e-3 or abs(float(np.dot(axis, crank_axis))) > 1e-3:
            raise wa.error(f"axis {show_toml(ct['axis'])} is not a unit vector perpendicular to the crank axis",
                           "give the cylinders' (a V's bisector) direction, perpendicular to crank_axis")
    try:
        cyls = short_form_cylinders(layout, n, pitch=pitch, crank_axis=crank_axis, up=up, strokes=strokes,
                                    bank_angle_deg=bank, firing_order=fo, rotating_mass=rot, axis=axis,
                                    bank_stagger=stagger)
    except ValueError as err:
        raise wf.error(str(err), f"list each cylinder 1..{n} once, in firing order") from None
    if crank is not None and "firing_order" in ct:
        implied = _v8_crank(cyls, crank_axis, up)
        if implied != crank:
            got = f"a {implied}-plane crank" if implied else "split crank pins"
            example = "[" + ", ".join(map(str, _V8[crank])) + "]"
            fix = f'give a {crank}-plane firing order (e.g. {example})' + (f' or crank = "{implied}"' if implied else "")
            raise wf.error(f"firing order {'-'.join(map(str, fo))} implies {got}, not crank = {crank!r}", fix)
    if rot < 0:
        raise where("rotating_mass", key="rotating_mass").error(f"negative rotating mass {rot:g}", "give kg >= 0")
    return cyls


def _read_cylinders(rd: _Reader, ct: dict):
    tabs = rd.tables(ct, "cylinders", rd.where("cylinders", key="cylinders"))
    if not tabs:
        raise rd.where("cylinders", key="cylinders").error(
            "no cylinders", "give [[crank_train.cylinders]] tables or the short form (layout = ...)")
    out = []
    for i, t in enumerate(tabs):
        def w(key, i=i):
            return rd.where(f"cylinders[{i}].{key}", "crank_train.cylinders", i, key)
        rd.unknown(t, _CYLINDER, w, "[[crank_train.cylinders]]")
        offset = rd.number(t, "offset", w("offset"), quantity="length", kind="length")
        axis = rd.vector(t, "axis", w("axis"))
        tdc = rd.number(t, "tdc_deg", w("tdc_deg"), default=0.0)  # the model checks 0 <= tdc < cycle
        mass = rd.number(t, "rotating_mass", w("rotating_mass"), default=0.0)
        out.append(rd.model(w, lambda: Cylinder(offset=offset, axis=axis, tdc_deg=tdc, rotating_mass=mass)))
    return tuple(out)


def _read_counterweights(rd: _Reader, ct: dict):
    out = []
    for i, t in enumerate(rd.tables(ct, "counterweights", rd.where("counterweights", key="counterweights"))):
        def w(key, i=i):
            return rd.where(f"counterweights[{i}].{key}", "crank_train.counterweights", i, key)
        rd.unknown(t, _COUNTERWEIGHT, w, "[[crank_train.counterweights]]")
        offset = rd.number(t, "offset", w("offset"), quantity="length", kind="length")
        mr = rd.number(t, "mass_radius", w("mass_radius"), quantity="length")
        angle = rd.number(t, "angle_deg", w("angle_deg"), kind="angle", default=0.0)
        out.append(rd.model(w, lambda: Counterweight(offset=offset, mass_radius=mr, angle_deg=angle)))
    return tuple(out)


def _read_shafts(rd: _Reader, ct: dict):
    out = []
    for i, t in enumerate(rd.tables(ct, "balance_shafts", rd.where("balance_shafts", key="balance_shafts"))):
        def w(key, i=i):
            return rd.where(f"balance_shafts[{i}].{key}", "crank_train.balance_shafts", i, key)
        rd.unknown(t, _SHAFT, w, "[[crank_train.balance_shafts]]")
        order = rd.number(t, "order", w("order"))
        sense = rd.integer(t, "sense", w("sense"), allowed=(1, -1))
        mr = rd.number(t, "mass_radius", w("mass_radius"), quantity="length")
        phase = rd.number(t, "phase_deg", w("phase_deg"), kind="angle", default=0.0)
        position = rd.vector(t, "position", w("position"), quantity="length")
        direction = rd.vector(t, "direction", w("direction")) if "direction" in t else None
        out.append(rd.model(w, lambda: BalanceShaft(order=order, sense=sense, mass_radius=mr, phase_deg=phase,
                                                 position=position, direction=direction)))
    return tuple(out)


def read_pressure_csv(path, cycle_deg: float = 720.0) -> PressureCurve:
    """A pressure table: header ``crank_angle_deg,pressure_bar``, rows over the cycle (see the module).

    Parameters
    ----------
    path : str or Path
    cycle_deg : float
        720 (four strokes) or 360.

    Returns
    -------
    PressureCurve
        In Pa.

    Raises
    ------
    InputError
        Located in the CSV file: a missing or wrong header, a row that is not two numbers, angles not
        increasing, a table that does not cover the cycle.
    """
    text = read_input_text(path, utf8=True, what="pressure table")
    name = str(path)
    rows, lines = [], []
    header_seen = False
    for no, line in enumerate(split_lines(text), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        cells = [c.strip() for c in body.split(",")]
        if not header_seen:
            if [c.lower() for c in cells] != ["crank_angle_deg", "pressure_bar"]:
                raise InputError(f"expected the header crank_angle_deg,pressure_bar, got {body[:40]!r}", path=name,
                                 line=no, field="header", hint="start the table with the line crank_angle_deg,pressure_bar")
            header_seen = True
            continue
        try:
            if len(cells) != 2:
                raise ValueError
            x, p = float(cells[0]), float(cells[1])
            if not (math.isfinite(x) and math.isfinite(p)):
                raise ValueError
        except ValueError:
            raise InputError(f"expected two finite numbers, got {body[:40]!r}", path=name, line=no, field="row",
                             hint="write crank angle (degrees), pressure (bar) on each row") from None
        if rows and x <= rows[-1][0]:
            raise InputError(f"crank angle {x:g} does not increase (after {rows[-1][0]:g})", path=name, line=no,
                             field="crank_angle_deg", hint="list the rows in increasing crank angle")
        rows.append((x, p))
        lines.append(no)
    if len(rows) < 2:
        raise InputError("a pressure table needs at least 2 rows", path=name, line=lines[-1] if lines else None,
                         field="rows", hint=f"give the pressure from 0 to {cycle_deg:g} degrees")
    arr = np.array(rows)
    curve = PressureCurve(crank_angle_deg=arr[:, 0], pressure=arr[:, 1] * BAR, source=name)
    try:
        curve.check_cycle(cycle_deg)
    except ModelError as err:
        at = lines[0] if "starts" in err.message else lines[-1]
        raise InputError(err.message, path=name, line=at, field="crank_angle_deg", hint=err.hint) from None
    return curve


def _read_gas(rd: _Reader, ct: dict, strokes: int):
    if "gas" not in ct:
        return None
    gas = ct["gas"]

    def w(key):
        return rd.where(f"gas.{key}", "crank_train.gas", None, key)

    if not isinstance(gas, dict):
        raise rd.where("gas", key="gas").error(f"expected a table [crank_train.gas], got {show_toml(gas)}",
                                               'write [crank_train.gas] with pressure = "FILE.csv"')
    rd.unknown(gas, _GAS, w, "[crank_train.gas]")
    cycle = 720.0 if strokes == 4 else 360.0
    base = Path(rd.path).parent

    def curve_at(value, where):
        if not isinstance(value, str) or not value:
            raise where.error(f"expected a file name, got {show_toml(value)}", 'give pressure = "pressure.csv"')
        p = Path(value)
        p = p if p.is_absolute() else base / p
        if not p.is_file():
            raise where.error(f"no pressure table {show_toml(value)} ({p})",
                              "give the CSV file's path, relative to the input file's folder")
        return read_pressure_csv(p, cycle)

    if ("pressure" in gas) == ("curves" in gas):
        raise w("pressure").error("give either pressure or [[crank_train.gas.curves]]",
                                  'one curve: pressure = "FILE.csv"; by rpm: [[crank_train.gas.curves]] tables')
    if "pressure" in gas:
        return GasPressure(curves=(curve_at(gas["pressure"], w("pressure")),))
    tabs = gas["curves"]
    if not isinstance(tabs, list) or not tabs or not all(isinstance(t, dict) for t in tabs):
        raise w("curves").error(f"expected tables [[crank_train.gas.curves]], got {show_toml(tabs)}",
                                "write one [[crank_train.gas.curves]] table (rpm, pressure) per operating point")
    curves, rpms = [], []
    for i, t in enumerate(tabs):
        def wc(key, i=i):
            return rd.where(f"gas.curves[{i}].{key}", "crank_train.gas.curves", i, key)
        rd.unknown(t, _CURVE, wc, "[[crank_train.gas.curves]]")
        r = rd.number(t, "rpm", wc("rpm"))
        if not r > 0 or (rpms and r <= rpms[-1]):
            raise wc("rpm").error(f"rpm {r:g} is not positive and above the previous curve's",
                                  "list the curves by increasing rpm > 0")
        rpms.append(r)
        if "pressure" not in t:
            raise wc("pressure").error("missing key 'pressure'", 'give pressure = "FILE.csv"')
        curves.append(curve_at(t["pressure"], wc("pressure")))
    return GasPressure(curves=tuple(curves), rpm=tuple(rpms))


def parse_crank_train(text: str, system, *, path: str = "<input.toml>"):
    """The crank train of TOML ``text`` (see :func:`read_crank_train`); pressure files relative to ``path``."""
    doc = load_toml_text(text, str(path), parse_float=Decimal)
    ct = doc.get("crank_train")
    if ct is None:
        return None
    rd = _Reader(text, path, doc, system)
    if not isinstance(ct, dict):
        raise rd.where("", table=None, key="crank_train").error(
            f"expected a table [crank_train], got {show_toml(ct)}", "write [crank_train] with its keys")
    short = "layout" in ct
    allowed = (_TOP | _SHORT) if short else _TOP
    rd.unknown(ct, allowed, lambda key: rd.where(key, key=key),
               "[crank_train]" + ("" if short else " (layout = ... for the short form)"))
    strokes = rd.integer(ct, "strokes", rd.where("strokes", key="strokes"), allowed=(4, 2), default=4)
    values = {}
    for key, quantity, kind, default in (("stroke", "length", "length", None), ("con_rod", "length", "length", None),
                                         ("bore", "length", "length", None),
                                         ("reciprocating_mass", "none", "value", None),
                                         ("rotating_inertia", "inertia", "value", 0.0)):
        values[key] = rd.number(ct, key, rd.where(key, key=key), quantity=quantity, kind=kind, default=default)
    centre = rd.vector(ct, "crank_centre", rd.where("crank_centre", key="crank_centre"), quantity="length")
    body = ct.get("body", system.body.name)
    if not isinstance(body, str) or body not in system.body_names:
        raise rd.where("body", key="body").error(f"unknown body {show_toml(body)}",
                                                 f"bodies are {', '.join(system.body_names)}")
    cylinders = _read_short(rd, ct, strokes) if short else _read_cylinders(rd, ct)
    counterweights = _read_counterweights(rd, ct)
    shafts = _read_shafts(rd, ct)
    gas = _read_gas(rd, ct, strokes)
    crank_axis, up = _orientation(system)

    def make():
        return CrankTrain(strokes=strokes, crank_centre=centre, cylinders=cylinders, crank_axis=crank_axis, up=up,
                          body=body, counterweights=counterweights, balance_shafts=shafts, gas=gas, **values)

    try:
        return make()
    except ModelError as err:
        raise _locate(rd, err) from None


def _locate(rd: _Reader, err: ModelError) -> InputError:
    """The InputError of a ModelError of the whole crank train, at its field's line."""
    field = err.field
    head, _, key = field.partition(".")
    if "[" in head:
        table, idx = head.split("[", 1)
        index = int(idx.rstrip("]"))
        where = rd.where(field, f"crank_train.{table}", index, key or None)
    else:
        where = rd.where(field, key=head)
    return where.error(err.message, err.hint)


def read_crank_train(path, system):
    """Read ``[crank_train]`` of a TOML input file.

    Parameters
    ----------
    path : str or Path
        The input file (its pressure tables are relative to it).
    system : EngineSystem
        The system read from the same file: its ``up``, ``crank_axis`` and bodies.

    Returns
    -------
    CrankTrain or None
        None when the file has no ``[crank_train]`` (or is not a TOML file: legacy files have none).

    Raises
    ------
    InputError
        One line with file, line, field and fix: an unknown key, a missing or wrong value, a firing order that
        is not a permutation, an axis not perpendicular to the crank axis, ``con_rod <= stroke / 2``, a
        negative mass, a pressure table that does not cover the cycle.
    """
    if Path(path).suffix.lower() != ".toml":
        return None
    text = read_input_text(path, utf8=True)
    return parse_crank_train(text, system, path=str(path))
