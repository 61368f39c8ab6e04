"""Measured modal data for ``engsim calibrate``: the measured-data file (TOML) and universal files (UFF).

The file (pinned, scripts rely on it)::

    [[modes]]
    frequency_hz = 4.17
    sigma_hz = 0.05                  # optional (default: 1 % of the frequency, DEFAULT_SIGMA_FRACTION)
    damping_ratio = 0.012            # optional (reported, not fitted: the undamped modes are calibrated)
    shape = { points = "accelerometers", values = [[ux, uy, uz], ...] }   # optional, 3 translations per point
    shape_sigma = 0.01               # optional: sigma of each entry of the unit-norm shape (DEFAULT_SHAPE_SIGMA)

    [points]                         # optional: named point sets, global coordinates in the INPUT file's units
    accelerometers = [[x, y, z], ...]

    [point_bodies]                   # optional: the body a point set is on (default: the engine)
    accelerometers = "engine"

    pairing = "assignment"           # optional: how modes without a shape are paired ("assignment" or "order")
    uff = "test.unv"                 # optional: modes and points from a universal file instead of [[modes]]

    [[calibration.parameters]]       # the syntax of design.toml's [[variables]] (engsim optimize)
    name = "mount1.rates.lateral"    # a parameter name, a vector or one entry
    min = 20000                      # absolute bounds, in the input file's units
    max = 200000
    prior_sigma = "30%"              # optional: a prior toward the start value, percent of it or absolute

    [[calibration.parameters]]
    name = "mount2.rates.lateral"
    same_as = "mount1.rates.lateral" # linked (not free), as in design files

A measured shape's values are the measured translations of its points (any
common scale and sign; the calibration compares shapes after the best scale).
A universal file brings dataset 55 (modes: real normal modes, analysis type 2,
or complex ones, types 3 and 7) and dataset 15 or 2411 (node coordinates, in
the input file's units like ``[points]``); its nodes form the point set
``"uff"`` and its shapes keep their complex values.  It is read with the
optional ``pyuff`` package (``pip install engsim[uff]``).

Every value goes through :mod:`engsim.io.validate`; a bad file is one
located :class:`~engsim.errors.InputError` (file, line, field, hint).
"""

from __future__ import annotations

import math
import re
from dataclasses import KW_ONLY, dataclass, field
from decimal import Decimal
from pathlib import Path

import numpy as np

from engsim.errors import InputError, ModelError
from engsim.io.locate import TomlLocator
from engsim.io.validate import Where, check_values, read_input_text, show_toml, toml_array, toml_float
from engsim.parameters import Variable, bind_variables, variables_parameter_set
from engsim.parameters.variables import VARIABLE_KEYS, field_line

__all__ = ["MeasuredMode", "MeasuredShape", "PointSet", "MeasuredData", "CalibrationParameter", "measured_data",
           "read_measured", "read_uff", "DEFAULT_SIGMA_FRACTION", "DEFAULT_SHAPE_SIGMA", "PAIRING_RULES",
           "UFF_POINT_SET", "MAX_POINTS"]

#: Default frequency uncertainty: 1 % of the measured frequency (the issue's default; a
#: modal test of a mounted powertrain resolves its rigid-body modes to about that).
DEFAULT_SIGMA_FRACTION = 0.01
#: Default uncertainty of each entry of a measured shape scaled to unit norm: 0.01,
#: i.e. the noise of each accelerometer channel is 1 % of the whole shape's amplitude.
DEFAULT_SHAPE_SIGMA = 0.01
#: How modes without a measured shape are paired with the model's modes:
#: "assignment" (the one-to-one pairing minimizing the sum of squared frequency
#: residuals, scipy's linear_sum_assignment) or "order" (ascending frequency order).
PAIRING_RULES = ("assignment", "order")
#: The point set of a universal file's nodes.
UFF_POINT_SET = "uff"
#: Most points in one measured file (every mode's shape has 3 values per point; a
#: modal test of a powertrain has tens).  Bounds the cost of the shape residuals.
MAX_POINTS = 10_000

_TOP = {"modes", "points", "point_bodies", "pairing", "uff", "calibration"}
_MODE = {"frequency_hz", "sigma_hz", "damping_ratio", "shape", "shape_sigma"}
_EXP = {"SI": 0, "mm": -3}


@dataclass(frozen=True, eq=False)
class MeasuredShape:
    """A measured mode shape: ``values`` (k, 3) float or complex translations of the k points of ``points``."""

    points: str
    values: np.ndarray
    line: int | None = None


def _shown(value) -> str:
    """A value as a message shows it: as the file wrote it (a TOML number), else its repr."""
    return show_toml(value) if isinstance(value, (bool, int, Decimal, str, list)) else repr(value)


def _positive(value, fld: str, what: str, unit: str) -> float:
    """``value`` (a real number) as a positive finite float; ModelError (field ``fld``) otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, Decimal, np.floating, np.integer)):
        raise ModelError(f"expected a number, got {_shown(value)}", field=fld, hint=f"give the {what} in {unit}")
    x = _as_float(value)
    if not math.isfinite(x):
        raise ModelError(f"{_shown(value)} is not a finite number", field=fld, hint=f"give the {what} in {unit}")
    if x <= 0:
        raise ModelError(f"{what} must be positive, got {_shown(value)}", field=fld,
                         hint=f"give the {what} in {unit} (> 0)")
    return x


@dataclass(frozen=True, eq=False)
class MeasuredMode:
    """One measured mode (SI: Hz), checked as the measured-data file's ``[[modes]]`` table is.

    Parameters
    ----------
    frequency_hz : float
        The measured natural frequency (positive, finite).
    sigma_hz : float, optional
        Its standard uncertainty (positive); default :data:`DEFAULT_SIGMA_FRACTION` of the frequency.
    damping_ratio : float, optional
        The fraction of critical damping, in [0, 1) (reported, not fitted).
    shape : MeasuredShape, optional
        The measured shape; None: the frequency only.
    shape_sigma : float, optional
        The uncertainty of each entry of the unit-norm shape (positive; only with a shape); default
        :data:`DEFAULT_SHAPE_SIGMA`.

    Raises
    ------
    ModelError
        With the field ``frequency_hz``, ``sigma_hz``, ``damping_ratio``, ``shape_sigma`` or ``shape``.
    """

    frequency_hz: float
    sigma_hz: float | None = None
    damping_ratio: float | None = None
    shape: MeasuredShape | None = None
    shape_sigma: float | None = None
    line: int | None = None

    def __post_init__(self):
        freq = _positive(self.frequency_hz, "frequency_hz", "frequency", "Hz")
        object.__setattr__(self, "frequency_hz", freq)
        sigma = (DEFAULT_SIGMA_FRACTION * freq if self.sigma_hz is None
                 else _positive(self.sigma_hz, "sigma_hz", "frequency uncertainty", "Hz"))
        object.__setattr__(self, "sigma_hz", sigma)
        if self.damping_ratio is not None:
            d = self.damping_ratio
            x = _as_float(d) if isinstance(d, (int, float, Decimal, np.floating, np.integer)) \
                and not isinstance(d, bool) else math.nan
            if not (math.isfinite(x) and 0 <= x < 1):
                raise ModelError(f"damping ratio must be >= 0 and < 1, got {_shown(d)}", field="damping_ratio",
                                 hint="give the fraction of critical damping, e.g. 0.012 for 1.2 %")
            object.__setattr__(self, "damping_ratio", x)
        if self.shape_sigma is None:
            object.__setattr__(self, "shape_sigma", DEFAULT_SHAPE_SIGMA)
        else:
            object.__setattr__(self, "shape_sigma", _positive(self.shape_sigma, "shape_sigma", "shape uncertainty",
                                                              "(of the unit-norm shape)"))
            if self.shape is None:
                raise ModelError("shape_sigma without a shape", field="shape_sigma", hint="drop it, or give shape")
        if self.shape is not None and not isinstance(self.shape, MeasuredShape):
            raise ModelError(f"expected a MeasuredShape, got {type(self.shape).__name__}", field="shape",
                             hint="MeasuredShape(points=\"accelerometers\", values=[[ux, uy, uz], ...])")


@dataclass(frozen=True, eq=False)
class PointSet:
    """Named measurement points: ``coordinates`` (k, 3) global, SI (m), on body ``body``."""

    name: str
    coordinates: np.ndarray
    body: str


@dataclass(frozen=True, eq=False)
class MeasuredData:
    """A parsed measured-data file (:func:`read_measured`), valid for systems of one layout.

    Attributes
    ----------
    modes : tuple of MeasuredMode
    points : dict name -> PointSet
    variables : tuple of engsim.parameters.VariableSpec
        The ``[[calibration.parameters]]`` (free with bounds, or linked), in the file's units.
    priors : dict scalar name -> float
        Prior standard deviation of each free entry that has one (file units).
    pairing : str
        The rule for modes without a shape (:data:`PAIRING_RULES`).
    units : str
        The input file's unit system (that of the variables, priors and points).
    path : str
    uff : str
        The universal file the modes came from ("" for [[modes]]).
    """

    modes: tuple
    points: dict
    variables: tuple
    priors: dict
    pairing: str = "assignment"
    units: str = "SI"
    path: str = ""
    uff: str = ""
    lines: dict = field(default_factory=dict)

    @property
    def free(self) -> tuple:
        return tuple(v for v in self.variables if not v.linked)

    def parameter_set(self, system):
        """The free parameters (with bounds) and links on ``system`` (an engsim.parameters.ParameterSet)."""
        return variables_parameter_set(self.variables, system, units=self.units)


def _to_float(x):
    """The calibration section with Decimals as floats (the design-file parser's types)."""
    if isinstance(x, Decimal):
        return float(x)
    if isinstance(x, list):
        return [_to_float(v) for v in x]
    if isinstance(x, dict):
        return {k: _to_float(v) for k, v in x.items()}
    return x


def read_measured(path, system, *, units: str = "SI") -> MeasuredData:
    """Parse and check a measured-data file against ``system`` (whose input file has ``units``).

    The TOML parsed, its tables built as objects (:class:`MeasuredMode`, :class:`PointSet`,
    :class:`CalibrationParameter`), then put together by :func:`measured_data`.

    Raises
    ------
    InputError
        One line naming the file, line and entry: a mode without a frequency,
        a frequency that is not positive, a shape of the wrong length or on an
        unknown point set, an unknown parameter name, an inverted bound, a
        start value outside its bounds, a bad prior, ...
    """
    from engsim.io.toml_input import load_toml_text
    path = Path(path)
    text = read_input_text(path, utf8=True, what="measured-data file")
    doc = load_toml_text(text, str(path), parse_float=Decimal)
    loc = TomlLocator(text)
    name = str(path)

    def err(msg, fld, hint="", line=None):
        return InputError(msg, path=name, line=line, field=fld, hint=hint)

    unknown = sorted(set(doc) - _TOP)
    if unknown:
        heads = loc.headers(unknown[0])
        raise err(f"unknown key {unknown[0]!r}", unknown[0],
                  "allowed: [[modes]], [points], [point_bodies], pairing, uff, [[calibration.parameters]]",
                  loc.find(None, None, unknown[0]) or (heads[0] if heads else None))
    pairing = doc.get("pairing", "assignment")
    if pairing not in PAIRING_RULES:
        raise err(f"pairing must be \"assignment\" or \"order\", got {show_toml(pairing)}", "pairing",
                  "assignment: the pairing of least squared frequency residual; order: ascending frequencies",
                  loc.find(None, None, "pairing"))
    if units not in _EXP:
        raise err(f"unknown unit system {units!r}", "units")
    bodies_tab, points = _read_points(doc, loc, name, tuple(system.body_names), units, err)
    uff_file = ""
    if "uff" in doc:
        where = Where(name, loc.find(None, None, "uff"), "uff")
        if "modes" in doc:
            raise where.error("give the modes either as [[modes]] or in a universal file (uff), not both",
                              "drop [[modes]], or drop uff")
        if not isinstance(doc["uff"], str) or not doc["uff"]:
            raise where.error(f"uff must be a file name, got {show_toml(doc['uff'])}", "uff = \"test.unv\"")
        uff_path = Path(doc["uff"])
        if not uff_path.is_absolute():
            uff_path = path.parent / uff_path
        uff_file = str(uff_path)
        modes, points[UFF_POINT_SET] = read_uff(uff_path, units=units,
                                                body=bodies_tab.get(UFF_POINT_SET, system.body_names[0]))
    else:
        modes = _read_modes(doc, loc, name, points, err)
    parameters, entries = _read_parameters(doc, loc, err)
    starts = loc.headers("calibration.parameters")

    def line_of(i, key):
        return None if i >= len(starts) else loc.find("calibration.parameters", i, key)

    try:
        return measured_data(system, modes=modes, parameters=parameters, points=points, pairing=pairing,
                             units=units, path=name, uff=uff_file)
    except ModelError as exc:
        line = (field_line(exc.field, entries, line_of, section="calibration.parameters",
                           fallback={"plane": "mirror_of"}) if exc.field.startswith("calibration") else None)
        raise err(exc.message, exc.field, exc.hint, line) from None


def _read_points(doc, loc, name, layout_bodies, units, err) -> tuple:
    """``[point_bodies]`` (point set -> body) and the ``[points]`` sets (name -> PointSet)."""
    points = {}
    ptab = doc.get("points", {})
    if not isinstance(ptab, dict):
        raise err("points must be a table of named point sets", "points",
                  "[points] with lines such as accelerometers = [[x, y, z], ...]", loc.find(None, None, "points"))
    bodies_tab = doc.get("point_bodies", {})
    if not isinstance(bodies_tab, dict):
        raise err("point_bodies must be a table: point set = body name", "point_bodies",
                  line=loc.find(None, None, "point_bodies"))
    for set_name, body in bodies_tab.items():
        line = loc.find("point_bodies", 0, set_name)
        if set_name not in ptab and not (set_name == UFF_POINT_SET and "uff" in doc):
            raise err(f"point_bodies names the point set {set_name!r}, which [points] does not define",
                      f"point_bodies.{set_name}", f"point sets: {', '.join(ptab) or 'none'}", line)
        if not isinstance(body, str) or body not in layout_bodies:
            raise err(f"unknown body {show_toml(body)}", f"point_bodies.{set_name}",
                      f"bodies: {', '.join(layout_bodies)}", line)
    total = 0
    for set_name, value in ptab.items():
        where = Where(name, loc.find("points", 0, set_name), f"points.{set_name}")
        if set_name == UFF_POINT_SET and "uff" in doc:
            raise where.error(f"the point set {UFF_POINT_SET!r} is the universal file's nodes",
                              "give this point set another name")
        if not isinstance(value, list) or not value:
            raise where.error(f"expected an array of [x, y, z] coordinates, got {show_toml(value)}",
                              f"{set_name} = [[x, y, z], ...] in the input file's units")
        k = len(value)
        total += k
        if total > MAX_POINTS:
            raise where.error(f"{total} measurement points is more than the limit of {MAX_POINTS} "
                              f"(engsim.io.measured.MAX_POINTS)", "check the point sets")
        coords, raw = toml_array(value, (k, 3), _EXP[units], where)
        check_values(coords.ravel().tolist(), "length",
                     lambda i: (where.at(f"points.{set_name}[{i // 3}][{i % 3}]"), show_toml(raw[i])))
        points[set_name] = PointSet(set_name, coords, bodies_tab.get(set_name, layout_bodies[0]))
    return bodies_tab, points


def _read_modes(doc, loc, name, points, err) -> list:
    """The ``[[modes]]`` tables as :class:`MeasuredMode` objects (their shapes on ``points``)."""
    entries = doc.get("modes")
    mstarts = loc.headers("modes")
    if not isinstance(entries, list) or not entries:
        raise err("no [[modes]]: nothing was measured", "modes",
                  "add [[modes]] tables, each with frequency_hz (and optionally sigma_hz, damping_ratio, shape)",
                  loc.find(None, None, "modes"))
    modes = []
    for i, e in enumerate(entries):
        at = mstarts[i] if i < len(mstarts) else None
        fld = f"modes[{i}]"

        def kl(key, i=i):
            return loc.find("modes", i, key) if i < len(mstarts) else None

        if not isinstance(e, dict):
            raise err("expected a table", fld, line=at)
        bad = sorted(set(e) - _MODE)
        if bad:
            raise err(f"unknown key {bad[0]!r}", f"{fld}.{bad[0]}", f"a mode has {', '.join(sorted(_MODE))}",
                      kl(bad[0]))
        if "frequency_hz" not in e:
            raise err("a mode without a frequency", f"{fld}.frequency_hz",
                      "give frequency_hz = the measured natural frequency in Hz", at)
        for key in ("frequency_hz", "sigma_hz", "damping_ratio", "shape_sigma"):  # numbers, as TOML has them
            if key in e:
                toml_float(e[key], 0, Where(name, kl(key), f"{fld}.{key}"))
        shape = _shape(e["shape"], points, Where(name, kl("shape"), f"{fld}.shape")) if "shape" in e else None
        try:
            modes.append(MeasuredMode(e["frequency_hz"], e.get("sigma_hz"), e.get("damping_ratio"), shape,
                                      e.get("shape_sigma"), at))
        except ModelError as exc:
            raise err(exc.message, f"{fld}.{exc.field}", exc.hint, kl(exc.field)) from None
    return modes


def _read_parameters(doc, loc, err) -> tuple:
    """The ``[[calibration.parameters]]`` tables as :class:`CalibrationParameter` objects (and the tables)."""
    cal = doc.get("calibration")
    if cal is None:
        raise err("no [[calibration.parameters]]: nothing may change", "calibration.parameters",
                  "add [[calibration.parameters]] tables with name, min and max (optionally prior_sigma)")
    if not isinstance(cal, dict):
        raise err("calibration must be a table", "calibration", "use [[calibration.parameters]] tables",
                  loc.find(None, None, "calibration"))
    bad = sorted(set(cal) - {"parameters"})
    if bad:
        raise err(f"unknown key {bad[0]!r}", f"calibration.{bad[0]}", "calibration has [[calibration.parameters]]",
                  loc.find("calibration", 0, bad[0]))
    entries = _to_float(cal.get("parameters"))
    starts = loc.headers("calibration.parameters")
    if not isinstance(entries, list) or not entries:
        raise err("no [[calibration.parameters]]: nothing may change", "calibration.parameters",
                  "add [[calibration.parameters]] tables with name, min and max", starts[0] if starts else None)

    def line_of(i, key):
        return None if i >= len(starts) else loc.find("calibration.parameters", i, key)

    out = []
    for i, e in enumerate(entries):
        where = f"calibration.parameters[{i}]"
        if not isinstance(e, dict):
            raise err("expected a table", where, "", line_of(i, None))
        if e.get("name") is None:
            raise err("missing name", f"{where}.name", "name = \"mount1.rates\" (a parameter name)", line_of(i, None))
        bad = sorted(set(e) - {*VARIABLE_KEYS, "prior_sigma"})
        if bad:
            raise err(f"unknown key {bad[0]!r}", f"{where}.{bad[0]}",
                      "a variable has name and min/max, or same_as, or mirror_of with plane", line_of(i, bad[0]))
        try:
            out.append(CalibrationParameter(e["name"], **{k: e[k] for k in (*VARIABLE_KEYS[1:], "prior_sigma")
                                                          if k in e}, line=line_of(i, "name")))
        except ModelError as exc:
            fld = f"{where}.{exc.field}" if exc.field else where
            raise err(exc.message, fld, exc.hint, field_line(fld, entries, line_of, section="calibration.parameters",
                                                             fallback={"plane": "mirror_of"})) from None
    return out, entries


def _shape(value, points: dict, where: Where) -> MeasuredShape:
    hint = "shape = { points = \"accelerometers\", values = [[ux, uy, uz], ...] } (3 translations per point)"
    if not isinstance(value, dict):
        raise where.error(f"expected an inline table, got {show_toml(value)}", hint)
    bad = sorted(set(value) - {"points", "values"})
    if bad:
        raise where.at(f"{where.field}.{bad[0]}").error(f"unknown key {bad[0]!r}", hint)
    for key in ("points", "values"):
        if key not in value:
            raise where.at(f"{where.field}.{key}").error(f"missing {key}", hint)
    set_name = value["points"]
    if not isinstance(set_name, str) or set_name not in points:
        known = ", ".join(points) or "none (add a [points] table)"
        raise where.at(f"{where.field}.points").error(f"unknown point set {show_toml(set_name)}",
                                                      f"point sets of this file: {known}")
    k = len(points[set_name].coordinates)
    vals = value["values"]
    vw = where.at(f"{where.field}.values")
    if not isinstance(vals, list) or len(vals) != k or not all(isinstance(r, list) and len(r) == 3 for r in vals):
        got = (f"{len(vals)} row{'s' if len(vals) != 1 else ''}" if isinstance(vals, list) else show_toml(vals))
        if isinstance(vals, list) and len(vals) == k:
            got = "rows that are not 3 numbers each"
        raise vw.error(f"the point set {set_name!r} has {k} points, so the shape needs {k} rows of 3 translations; "
                       f"got {got}", f"give {k} rows [ux, uy, uz], one per point of {set_name!r}")
    arr, raw = toml_array(vals, (k, 3), 0, vw)
    check_values(arr.ravel().tolist(), "value",
                 lambda i: (vw.at(f"{vw.field}[{i // 3}][{i % 3}]"), show_toml(raw[i])))
    if not np.any(arr):
        raise vw.error("every value of the shape is zero", "give the measured translations at the points")
    return MeasuredShape(set_name, arr, where.line)


_PERCENT = re.compile(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*%\s*")


@dataclass(frozen=True)
class CalibrationParameter:
    """What a calibration may change: one ``[[calibration.parameters]]`` table as an object.

    Parameters
    ----------
    name : str
        A parameter name of :mod:`engsim.parameters` (``"mount1.rates.lateral"``; a vector name stands for
        all its entries).
    min, max : float or list of float, optional
        Absolute bounds of a free parameter, in the input's units (one number, or one per entry).
    same_as, mirror_of, plane : str, optional
        Linked instead of free, as a design's variables (:class:`engsim.parameters.Variable`).
    prior_sigma : float or str, optional
        A prior toward the start value: absolute (the input's units), or ``"N%"`` of the start value.

    Raises
    ------
    ModelError
        With the field ``name``, ``min``, ``max``, ``same_as``, ``mirror_of``, ``plane`` or ``prior_sigma``,
        for what is wrong without a model; :func:`measured_data` checks the rest.
    """

    name: str
    _: KW_ONLY
    min: float | tuple | None = None
    max: float | tuple | None = None
    same_as: str = ""
    mirror_of: str = ""
    plane: str = ""
    prior_sigma: float | str | None = None
    #: the line of its name in a file (for messages; not part of the value)
    line: int | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        variable = self.variable  # the checks of a design's variable
        for side in ("min", "max"):
            object.__setattr__(self, side, getattr(variable, side))
        p = self.prior_sigma
        if p is None:
            return
        if variable.linked:
            raise ModelError(f"{self.name} is linked ({'same_as' if self.same_as else 'mirror_of'}): it has no prior",
                             field="prior_sigma", hint=f"put the prior on {variable.leader}")
        if isinstance(p, str):
            m = _PERCENT.fullmatch(p)
            frac = float(m.group(1)) / 100 if m else float("nan")
            if not (m and math.isfinite(frac) and frac > 0):
                raise ModelError(f"prior_sigma must be a positive percentage such as \"30%\" or a number, got "
                                 f"{show_toml(p)}", field="prior_sigma",
                                 hint="\"30%\": 30 % of the start value; 5000: absolute, the file's units")
        elif not (isinstance(p, (int, float, Decimal)) and not isinstance(p, bool) and 0 < _as_float(p) < math.inf):
            raise ModelError(f"prior_sigma must be a positive percentage such as \"30%\" or a positive number, got "
                             f"{show_toml(p)}", field="prior_sigma",
                             hint="\"30%\": 30 % of the start value; 5000: absolute, in the input file's units")

    @property
    def variable(self) -> Variable:
        """The parameter as a design's :class:`~engsim.parameters.Variable` (its bounds and links)."""
        return Variable(self.name, min=self.min, max=self.max, same_as=self.same_as or None,
                        mirror_of=self.mirror_of or None, plane=self.plane or None, line=self.line)

    def prior(self, start: float) -> float | None:
        """The prior's standard deviation about ``start`` (None without a prior)."""
        p = self.prior_sigma
        if p is None:
            return None
        if isinstance(p, str):
            return float(_PERCENT.fullmatch(p).group(1)) / 100 * abs(start)
        return _as_float(p)


def measured_data(system, *, modes, parameters, points=None, pairing: str = "assignment", units: str = "SI",
                  path: str = "", uff: str = "") -> MeasuredData:
    """The measured modes and the calibration's parameters on ``system``, checked together.

    Parameters
    ----------
    system : EngineSystem
    modes : sequence of MeasuredMode
        At most as many as the model has (6 per body).
    parameters : sequence of CalibrationParameter
        At least one free; their start values (``system``'s) inside their bounds.
    points : dict name -> PointSet, optional
        The point sets the modes' shapes are on.
    pairing : ``"assignment"`` or ``"order"``
        How modes without a shape pair with the model's (:data:`PAIRING_RULES`).
    units : str
        The unit system of the parameters' bounds and priors (and of the system's input file).

    Raises
    ------
    ModelError
        With the field (``modes``, ``modes[2].shape.values``, ``calibration.parameters[1].min``, ...).
    """
    from engsim.model.arrays import Layout
    points = dict(points or {})
    if pairing not in PAIRING_RULES:
        raise ModelError(f"pairing must be \"assignment\" or \"order\", got {pairing!r}", field="pairing",
                         hint="assignment: the pairing of least squared frequency residual; order: ascending "
                              "frequencies")
    if units not in _EXP:
        raise ModelError(f"unknown unit system {units!r}", field="units")
    modes = tuple(modes or ())
    for i, m in enumerate(modes):
        if not isinstance(m, MeasuredMode):
            raise ModelError(f"expected a MeasuredMode, got {type(m).__name__}", field=f"modes[{i}]",
                             hint="MeasuredMode(frequency_hz=4.17, sigma_hz=0.05)")
        if m.shape is not None:
            _check_shape(m.shape, points, f"modes[{i}].shape")
    if not modes:
        raise ModelError("no [[modes]]: nothing was measured", field="modes", hint="give at least one MeasuredMode")
    if len(modes) > system.n_dof:
        raise ModelError(f"{len(modes)} measured modes, but the model has only {system.n_dof}", field="modes",
                         hint=f"a model of {system.n_bodies} bod{'y' if system.n_bodies == 1 else 'ies'} has 6 "
                              "modes per body")
    section = "calibration.parameters"
    parameters = tuple(parameters or ())
    if not parameters:
        raise ModelError("no [[calibration.parameters]]: nothing may change", field=section,
                         hint="add [[calibration.parameters]] tables with name, min and max (optionally prior_sigma)")
    for i, p in enumerate(parameters):
        if not isinstance(p, CalibrationParameter):
            raise ModelError(f"expected a CalibrationParameter, got {type(p).__name__}", field=f"{section}[{i}]",
                             hint="CalibrationParameter(\"mount1.rates.lateral\", min=..., max=...)")
    variables = bind_variables([p.variable for p in parameters], Layout.of(system), section=section)
    priors = _priors(parameters, variables, variables_parameter_set(variables, system, units=units), section)
    lines = {n: p.line for p, v in zip(parameters, variables) for n in v.entries}
    return MeasuredData(modes=modes, points=points, variables=tuple(variables), priors=priors, pairing=pairing,
                        units=units, path=path, uff=uff, lines=lines)


def _check_shape(shape, points, fld):
    """A measured shape on one of ``points``: one row of 3 translations per point."""
    if shape.points not in points:
        raise ModelError(f"unknown point set {shape.points!r}", field=f"{fld}.points",
                         hint=f"point sets: {', '.join(points) or 'none (give points=)'}")
    k = len(points[shape.points].coordinates)
    if np.shape(shape.values) != (k, 3):
        raise ModelError(f"the point set {shape.points!r} has {k} points, so the shape needs {k} rows of 3 "
                         f"translations; got shape {np.shape(shape.values)}", field=f"{fld}.values")


def _priors(parameters, variables, ps, section) -> dict:
    """The prior sigma of each free entry that has one; the start values inside the bounds."""
    start = dict(zip(ps.names, ps.as_vector()))
    priors = {}
    for i, (p, v) in enumerate(zip(parameters, variables)):
        if v.linked:
            continue
        fld = f"{section}[{i}]"
        for n, lo, hi in zip(v.entries, v.lower, v.upper):
            x = start[n]
            if not lo <= x <= hi:
                raise ModelError(f"the start value of {n}, {x:.6g} (the input file's), is outside [{lo:g}, {hi:g}]",
                                 field=f"{fld}.min", hint="widen min/max to include the model's value")
        if p.prior_sigma is None:
            continue
        for n in v.entries:
            if isinstance(p.prior_sigma, str) and start[n] == 0:
                raise ModelError(f"prior_sigma {p.prior_sigma!r} of {n}: a percentage of its start value 0 is 0",
                                 field=f"{fld}.prior_sigma", hint="give an absolute prior_sigma (the file's units)")
            priors[n] = p.prior(start[n])
    return priors


def _as_float(x) -> float:
    """A TOML number as a float; an integer beyond float range (400 digits) is infinite, not an OverflowError."""
    try:
        return float(x)
    except OverflowError:
        return math.inf if x > 0 else -math.inf


def _uff_error(path, msg, hint="", fld="uff"):
    return InputError(msg, path=str(path), field=fld, hint=hint)


def read_uff(path, *, units: str = "SI", body: str = "engine") -> tuple:
    """Modes (dataset 55) and node coordinates (dataset 15 or 2411) of a universal file.

    Returns ``(modes, PointSet)``: the modes in the file's order with the default
    sigma (:data:`DEFAULT_SIGMA_FRACTION`), their shapes at the nodes of the
    coordinate dataset (set :data:`UFF_POINT_SET`; coordinates in the input
    file's ``units``).  Real normal modes (analysis type 2) give real shapes and
    the viscous damping ratio; complex modes (3, 7) give complex shapes, the
    frequency ``|lambda| / 2 pi`` and the damping ratio ``-Re lambda / |lambda|``.

    Raises InputError for a file pyuff cannot read, no dataset 55 or no
    coordinates, a shape without translations or at a node without coordinates,
    and OptionError when pyuff is not installed.
    """
    from engsim.errors import OptionError
    try:
        import pyuff
    except ImportError:
        raise OptionError("reading universal files needs the pyuff package: pip install engsim[uff]") from None
    path = Path(path)
    read_input_text(path, utf8=False, what="universal file")  # the file checks of every input (size, kind)
    try:
        sets = pyuff.UFF(str(path)).read_sets()
    except Exception as exc:  # pyuff raises bare Exceptions of many kinds on a malformed file
        raise _uff_error(path, f"cannot read the universal file ({' '.join(str(exc).split())[:120]})",
                         "export dataset 55 (mode shapes) and dataset 15 or 2411 (node coordinates)") from None
    if isinstance(sets, dict):
        sets = [sets]
    coords = [s for s in sets if s.get("type") in (15, 2411)]
    shapes = [s for s in sets if s.get("type") == 55]
    if not coords:
        raise _uff_error(path, "no node coordinates (dataset 15 or 2411)", "export the geometry with the modes")
    if not shapes:
        raise _uff_error(path, "no mode shapes (dataset 55)", "export the modes as dataset 55")
    nodes, xyz = [], []
    for c in coords:
        nodes += [int(n) for n in np.atleast_1d(c["node_nums"])]
        xyz.append(np.column_stack([np.atleast_1d(c[a]) for a in ("x", "y", "z")]).astype(float))
    xyz = np.concatenate(xyz) * 10.0 ** _EXP[units]
    if len(set(nodes)) != len(nodes):
        raise _uff_error(path, "a node has two coordinate records", "export each node once", "uff.nodes")
    if len(nodes) > MAX_POINTS:
        raise _uff_error(path, f"{len(nodes)} nodes is more than the limit of {MAX_POINTS} "
                               f"(engsim.io.measured.MAX_POINTS)", "export the measured nodes only")
    check_values(xyz.ravel().tolist(), "length",
                 lambda i: (Where(path, None, f"uff.node {nodes[i // 3]}.{'xyz'[i % 3]}"), repr(xyz.ravel()[i])))
    index = {n: i for i, n in enumerate(nodes)}
    modes = []
    for j, s in enumerate(shapes):
        fld = f"uff.dataset55[{j}]"
        kind = int(s.get("analysis_type", 0))
        if kind == 2:
            freq = float(s.get("freq", np.nan))
            damping = float(s.get("modal_damp_vis", 0.0) or 0.0)
        elif kind in (3, 7):
            eig = complex(s.get("eig", np.nan))
            freq = abs(eig) / (2 * np.pi)
            damping = -eig.real / abs(eig) if abs(eig) > 0 else np.nan
        else:
            raise _uff_error(path, f"dataset 55 of analysis type {kind} is not a mode", "export normal (2) or "
                             "complex (3, 7) modes", fld)
        if not (math.isfinite(freq) and freq > 0):
            raise _uff_error(path, f"mode frequency {freq!r} is not a positive number", "check the export", fld)
        if not (math.isfinite(damping) and 0 <= damping < 1):
            damping = None
        if not all(f"r{a}" in s for a in (1, 2, 3)):
            raise _uff_error(path, "the shape has no three translations (r1, r2, r3)",
                             "export 3 (or 6) DOF per node", fld)
        nn = [int(n) for n in np.atleast_1d(s["node_nums"])]
        missing = [n for n in nn if n not in index]
        if missing:
            raise _uff_error(path, f"the shape has node {missing[0]}, which has no coordinates",
                             "export the coordinates of every node of the shapes", fld)
        r = np.column_stack([np.atleast_1d(s[f"r{a}"]) for a in (1, 2, 3)])
        vals = np.zeros((len(nodes), 3), dtype=complex if np.iscomplexobj(r) else float)
        if len(set(nn)) != len(nodes):
            raise _uff_error(path, f"the shape has values at {len(set(nn))} of the {len(nodes)} nodes",
                             "export the shapes at every node of the geometry", fld)
        vals[[index[n] for n in nn]] = r
        if not np.all(np.isfinite(vals)) or not np.any(vals):
            raise _uff_error(path, "the shape is not finite or is zero", "check the export", fld)
        if np.iscomplexobj(vals) and not np.any(vals.imag):
            vals = vals.real
        modes.append(MeasuredMode(freq, DEFAULT_SIGMA_FRACTION * freq, damping,
                                  MeasuredShape(UFF_POINT_SET, vals), DEFAULT_SHAPE_SIGMA))
    return tuple(modes), PointSet(UFF_POINT_SET, xyz, body)
