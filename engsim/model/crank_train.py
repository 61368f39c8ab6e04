"""The crank train of an engine: cylinders, throws, counterweights, balance shafts and the gas pressure.

Frozen, validated dataclasses in SI units (m, kg, kg*m, Pa, degrees for angles); numpy only.  The
excitation they produce (free forces and moments, the torque reaction, by engine order) is computed by
:mod:`engsim.analysis.excitation`; the TOML table ``[crank_train]`` is read by :mod:`engsim.io.crank_train`.

Conventions (the same as the input file's):

- The crank turns positively about :attr:`CrankTrain.crank_axis` (right-hand rule); the crank angle is
  ``phi = w t``.  Cylinder ``i``'s crank angle is ``theta_i = phi - tdc_i``; its throw points along its
  ``axis`` (from the crank towards the head) when ``theta_i`` is 0 mod 360 and turns with ``phi``.
- A counterweight's ``angle_deg`` is its direction at crank angle 0, measured positively about the crank
  axis from the *reference direction* ``e0``: :attr:`CrankTrain.up` made perpendicular to the crank axis.
- A balance shaft's ``phase_deg`` is its unbalance direction at crank angle 0, measured positively about
  its ``direction`` from ``up`` made perpendicular to that direction; it turns at ``sense * order * phi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from engsim.errors import ModelError

__all__ = ["CrankTrain", "Cylinder", "Counterweight", "BalanceShaft", "GasPressure", "PressureCurve",
           "PERPENDICULAR_TOL", "perpendicular_unit"]

#: How far (|cos|) a cylinder axis may be from perpendicular to the crank axis (and ``up`` from a balance
#: shaft's direction, the other way round) and still be accepted: 1e-3 is 0.057 degrees, a CAD export's
#: printed digits; the axis is then made exactly perpendicular (projected and normalized).
PERPENDICULAR_TOL = 1e-3

#: A unit vector's length may be off 1 by this much (then normalized), as for the system's axes.
UNIT_LENGTH_TOL = 1e-3


def _number(value, name, *, positive=False, nonneg=False, hint=""):
    ok = (not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
          and math.isfinite(float(value)))
    if not ok:
        raise ModelError(f"expected a finite number, got {value!r}", field=name, hint=hint or "give a number")
    v = float(value)
    if positive and not v > 0:
        raise ModelError(f"must be > 0, got {v:g}", field=name, hint=hint or "give a positive value")
    if nonneg and v < 0:
        raise ModelError(f"must be >= 0, got {v:g}", field=name, hint=hint or "give a value >= 0")
    return v


def _vector(value, name):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"expected 3 numbers, got {value!r}", field=name, hint="give [x, y, z]") from None
    if arr.shape != (3,):
        raise ModelError(f"expected 3 numbers, got shape {arr.shape}", field=name, hint="give [x, y, z]")
    if not np.all(np.isfinite(arr)):
        raise ModelError("values must be finite", field=name, hint="give finite numbers")
    return arr


def _unit(value, name):
    v = _vector(value, name)
    norm = float(np.linalg.norm(v))
    if not abs(norm - 1.0) <= UNIT_LENGTH_TOL:
        raise ModelError(f"length {norm:.9g} is not 1 (within {UNIT_LENGTH_TOL:g})", field=name,
                         hint="give a unit vector, e.g. [0, 0, 1]")
    return v / norm


def perpendicular_unit(v, axis) -> np.ndarray:
    """(3,) ``v`` made perpendicular to the unit ``axis`` (projected) and normalized."""
    v = np.asarray(v, dtype=float)
    axis = np.asarray(axis, dtype=float)
    w = v - (v @ axis) * axis
    return w / np.linalg.norm(w)


@dataclass(frozen=True)
class Cylinder:
    """One cylinder.

    Parameters
    ----------
    offset : float, m
        Its point on the crank axis: ``crank_centre + offset * crank_axis``.
    axis : (3,) float, unit
        From the crank towards the head, perpendicular to the crank axis (checked by :class:`CrankTrain`).
    tdc_deg : float, degrees
        The crank angle at this cylinder's firing TDC: ``0 <= tdc_deg < 720`` (four strokes) or ``< 360``.
    rotating_mass : float, kg
        Mass at crank radius on this cylinder's throw (its share of the throw's unbalance, net of the
        counterweights not listed separately); >= 0.
    """

    offset: float
    axis: tuple
    tdc_deg: float = 0.0
    rotating_mass: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "offset", _number(self.offset, "offset"))
        object.__setattr__(self, "axis", tuple(_unit(self.axis, "axis").tolist()))
        object.__setattr__(self, "tdc_deg", _number(self.tdc_deg, "tdc_deg"))
        object.__setattr__(self, "rotating_mass", _number(self.rotating_mass, "rotating_mass", nonneg=True,
                                                          hint="give the mass at crank radius, kg >= 0"))

    @property
    def axis_array(self) -> np.ndarray:
        return np.array(self.axis)


@dataclass(frozen=True)
class Counterweight:
    """A counterweight on the crankshaft.

    Parameters
    ----------
    offset : float, m
        Its point on the crank axis from ``crank_centre``.
    mass_radius : float, kg*m
        Its unbalance (mass times the radius of its centre of mass), >= 0.
    angle_deg : float, degrees
        Its direction at crank angle 0, positive about the crank axis from the reference direction ``e0``
        (``up`` made perpendicular to the crank axis).
    """

    offset: float
    mass_radius: float
    angle_deg: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "offset", _number(self.offset, "offset"))
        object.__setattr__(self, "mass_radius", _number(self.mass_radius, "mass_radius", nonneg=True,
                                                        hint="give the unbalance in kg*m, >= 0"))
        object.__setattr__(self, "angle_deg", _number(self.angle_deg, "angle_deg"))


@dataclass(frozen=True)
class BalanceShaft:
    """A balance shaft: an unbalance turning at ``order`` times crank speed.

    Parameters
    ----------
    order : float
        Its speed in multiples of crank speed (> 0; a multiple of 0.5 for a four-stroke, of 1 for a
        two-stroke, so that it repeats over the cycle: checked by :class:`CrankTrain`).
    sense : int
        +1 turns with the crank (positively about ``direction``), -1 against it.
    mass_radius : float, kg*m
        Its unbalance, >= 0.
    phase_deg : float, degrees
        Its unbalance direction at crank angle 0, from ``up`` made perpendicular to ``direction``, positive
        about ``direction``.
    position : (3,) float, m
        A point on its axis (global): its force acts there.
    direction : (3,) float, unit, optional
        Its axis; None: the crank axis (filled in by :class:`CrankTrain`).
    """

    order: float
    sense: int
    mass_radius: float
    position: tuple
    phase_deg: float = 0.0
    direction: Optional[tuple] = None

    def __post_init__(self):
        object.__setattr__(self, "order", _number(self.order, "order", positive=True,
                                                  hint="give the shaft speed in multiples of crank speed, e.g. 2"))
        if isinstance(self.sense, bool) or self.sense not in (1, -1):
            raise ModelError(f"must be +1 or -1, got {self.sense!r}", field="sense",
                             hint="+1: turns with the crank, -1: against it")
        object.__setattr__(self, "sense", int(self.sense))
        object.__setattr__(self, "mass_radius", _number(self.mass_radius, "mass_radius", nonneg=True,
                                                        hint="give the unbalance in kg*m, >= 0"))
        object.__setattr__(self, "phase_deg", _number(self.phase_deg, "phase_deg"))
        object.__setattr__(self, "position", tuple(_vector(self.position, "position").tolist()))
        if self.direction is not None:
            object.__setattr__(self, "direction", tuple(_unit(self.direction, "direction").tolist()))


@dataclass(frozen=True)
class PressureCurve:
    """One cylinder-pressure curve over the cycle, from the cylinder's firing TDC.

    Parameters
    ----------
    crank_angle_deg : (k,) float, degrees
        Strictly increasing, starting at 0, ending at most at the cycle (720 or 360) and less than its
        largest step before it (so the table covers the cycle; between the last row and the cycle's end it
        is interpolated towards the first row, periodically).
    pressure : (k,) float, Pa
        The pressure above the crankcase's.
    source : str
        The file it was read from (informational, not compared).
    """

    crank_angle_deg: tuple
    pressure: tuple
    source: str = field(default="", compare=False)

    def __post_init__(self):
        cols = {}
        for name in ("crank_angle_deg", "pressure"):
            try:
                arr = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise ModelError("expected numbers", field=name, hint="give a column of numbers") from None
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise ModelError("expected a flat column of finite numbers", field=name,
                                 hint="give one finite number per row")
            cols[name] = arr
        x, p = cols["crank_angle_deg"], cols["pressure"]
        if x.size != p.size:
            raise ModelError(f"{x.size} angles but {p.size} pressures", field="pressure",
                             hint="give one pressure per crank angle")
        if x.size < 2:
            raise ModelError("a pressure curve needs at least 2 rows", field="crank_angle_deg",
                             hint="give the pressure over the whole cycle")
        if np.any(np.diff(x) <= 0):
            i = int(np.argmax(np.diff(x) <= 0)) + 1
            raise ModelError(f"crank angles are not strictly increasing ({x[i - 1]:g} then {x[i]:g})",
                             field=f"crank_angle_deg[{i}]", hint="list the crank angles in increasing order")
        object.__setattr__(self, "crank_angle_deg", tuple(x.tolist()))
        object.__setattr__(self, "pressure", tuple(p.tolist()))

    def check_cycle(self, cycle_deg: float) -> None:
        """Raise ModelError unless the table covers the cycle ``0 .. cycle_deg`` (see the class)."""
        x = np.array(self.crank_angle_deg)
        step = float(np.max(np.diff(x)))
        if x[0] != 0.0:
            raise ModelError(f"the table starts at {x[0]:g} degrees, not 0", field="crank_angle_deg",
                             hint="start the table at the cylinder's firing TDC, crank angle 0")
        if x[-1] > cycle_deg:
            raise ModelError(f"the table ends at {x[-1]:g} degrees, beyond the cycle ({cycle_deg:g})",
                             field="crank_angle_deg", hint=f"give crank angles from 0 to {cycle_deg:g}")
        if x[-1] < cycle_deg - step:
            raise ModelError(f"the table ends at {x[-1]:g} degrees and does not cover the cycle of "
                             f"{cycle_deg:g} degrees", field="crank_angle_deg",
                             hint=f"give crank angles from 0 to {cycle_deg:g}")

    def at(self, angle_deg, cycle_deg: float) -> np.ndarray:
        """Pa: the pressure at crank angles ``angle_deg`` (any shape), linear in angle, periodic over
        ``cycle_deg`` (a row at ``cycle_deg`` itself is the same point as 0, whose value is used)."""
        x = np.array(self.crank_angle_deg)
        p = np.array(self.pressure)
        if x[-1] == cycle_deg:
            x, p = x[:-1], p[:-1]
        return np.interp(np.asarray(angle_deg, dtype=float), x, p, period=cycle_deg)


@dataclass(frozen=True)
class GasPressure:
    """The cylinder pressure: one curve for every rpm, or curves at operating points.

    Parameters
    ----------
    curves : sequence of PressureCurve
        One curve, or one per entry of ``rpm``.
    rpm : sequence of float, optional
        Strictly increasing engine speeds of the curves (empty with one curve: that curve at every rpm).
        Between them the pressure is linear in rpm; beyond the ends the end curve holds.
    """

    curves: tuple
    rpm: tuple = ()

    def __post_init__(self):
        curves = tuple(self.curves)
        if not curves or not all(isinstance(c, PressureCurve) for c in curves):
            raise ModelError("expected one or more PressureCurve", field="gas.curves",
                             hint="give pressure = FILE or [[crank_train.gas.curves]] tables")
        rpm = tuple(_number(r, f"gas.curves[{i}].rpm", positive=True) for i, r in enumerate(self.rpm))
        if rpm and len(rpm) != len(curves):
            raise ModelError(f"{len(curves)} curves but {len(rpm)} rpm", field="gas.curves",
                             hint="give one rpm per curve")
        if not rpm and len(curves) > 1:
            raise ModelError("several curves without their rpm", field="gas.curves", hint="give each curve's rpm")
        if any(b <= a for a, b in zip(rpm, rpm[1:])):
            raise ModelError("curve rpm are not strictly increasing", field="gas.curves",
                             hint="list the curves from the lowest rpm up")
        object.__setattr__(self, "curves", curves)
        object.__setattr__(self, "rpm", rpm)

    def weights(self, rpm) -> np.ndarray:
        """(n_rpm, n_curves): each curve's weight at each ``rpm`` (linear between, constant beyond)."""
        rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
        n = len(self.curves)
        if n == 1:
            return np.ones((rpm.size, 1))
        eye = np.eye(n)
        return np.stack([np.interp(rpm, self.rpm, eye[j]) for j in range(n)], axis=1)


@dataclass(frozen=True)
class CrankTrain:
    """An engine's crank train, in the body ``body`` of an :class:`~engsim.model.system.EngineSystem`.

    Parameters
    ----------
    strokes : int
        4 or 2 (the cycle is 720 or 360 degrees of crank angle).
    stroke : float, m
        The piston stroke; the crank radius is ``r = stroke / 2``.
    con_rod : float, m
        The connecting rod's centre-to-centre length ``l > r``.
    bore : float, m
        The cylinder bore (the piston area is ``pi bore^2 / 4``).
    reciprocating_mass : float, kg
        Per cylinder: piston, rings, pin and the small end's share of the rod; >= 0.
    crank_centre : (3,) float, m
        The first throw's point on the crank axis (global).
    cylinders : sequence of Cylinder
        At least one.
    crank_axis : (3,) float, unit
        The system's crank axis; the crank turns positively about it.
    up : (3,) float, unit
        The system's upward direction (the reference of counterweight and balance-shaft angles); not
        parallel to the crank axis.
    rotating_inertia : float, kg*m^2
        Of all that turns at crank speed, about the crank axis (gyroscopic coupling); >= 0.
    body : str
        The name of the body the crank train sits in (default the engine).
    counterweights : sequence of Counterweight
    balance_shafts : sequence of BalanceShaft
        A shaft with no ``direction`` gets the crank axis.
    gas : GasPressure, optional
        None: no gas torque.

    Raises
    ------
    ModelError
        With the offending field and a hint: ``l <= r``, a cylinder axis not perpendicular to the crank
        axis (within :data:`PERPENDICULAR_TOL`, then made exactly so), a negative mass, strokes other than
        2 or 4, a TDC outside ``[0, cycle)``, a balance-shaft order that does not repeat over the cycle, a
        pressure curve that does not cover the cycle.
    """

    strokes: int
    stroke: float
    con_rod: float
    bore: float
    reciprocating_mass: float
    crank_centre: tuple
    cylinders: tuple
    crank_axis: tuple = (0.0, 1.0, 0.0)
    up: tuple = (0.0, 0.0, 1.0)
    rotating_inertia: float = 0.0
    body: str = "engine"
    counterweights: tuple = ()
    balance_shafts: tuple = ()
    gas: Optional[GasPressure] = None

    def __post_init__(self):
        if isinstance(self.strokes, bool) or self.strokes not in (2, 4):
            raise ModelError(f"must be 4 or 2, got {self.strokes!r}", field="strokes",
                             hint="give strokes = 4 (four-stroke) or 2 (two-stroke)")
        object.__setattr__(self, "strokes", int(self.strokes))
        lengths = {}
        for name in ("stroke", "con_rod", "bore"):
            lengths[name] = _number(getattr(self, name), name, positive=True, hint="give a positive length")
            object.__setattr__(self, name, lengths[name])
        if not lengths["con_rod"] > lengths["stroke"] / 2:
            raise ModelError(f"con_rod {lengths['con_rod']:g} is not longer than the crank radius "
                             f"{lengths['stroke'] / 2:g} (stroke / 2)", field="con_rod",
                             hint="give the rod's centre-to-centre length, longer than half the stroke")
        object.__setattr__(self, "reciprocating_mass", _number(
            self.reciprocating_mass, "reciprocating_mass", nonneg=True, hint="give kg per cylinder, >= 0"))
        object.__setattr__(self, "rotating_inertia", _number(
            self.rotating_inertia, "rotating_inertia", nonneg=True, hint="give kg*m^2, >= 0"))
        object.__setattr__(self, "crank_centre", tuple(_vector(self.crank_centre, "crank_centre").tolist()))
        a = _unit(self.crank_axis, "crank_axis")
        up = _unit(self.up, "up")
        if abs(float(up @ a)) > 1.0 - PERPENDICULAR_TOL:
            raise ModelError("up is parallel to the crank axis", field="up",
                             hint="the crank axis must not point up")
        object.__setattr__(self, "crank_axis", tuple(a.tolist()))
        object.__setattr__(self, "up", tuple(up.tolist()))
        if not isinstance(self.body, str) or not self.body:
            raise ModelError(f"expected a body name, got {self.body!r}", field="body", hint="e.g. engine")
        self._check_parts(a, up)

    def _check_parts(self, a, up):
        cyls = tuple(self.cylinders)
        if not cyls:
            raise ModelError("no cylinders", field="cylinders", hint="give at least one cylinder")
        out = []
        for i, c in enumerate(cyls):
            if not isinstance(c, Cylinder):
                raise ModelError("expected a Cylinder", field=f"cylinders[{i}]")
            cos = float(c.axis_array @ a)
            if abs(cos) > PERPENDICULAR_TOL:
                ang = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
                raise ModelError(f"axis is {ang:.4f} degrees from the crank axis, not 90 (within "
                                 f"|cos| {PERPENDICULAR_TOL:g})", field=f"cylinders[{i}].axis",
                                 hint="give a cylinder axis perpendicular to the crank axis")
            if not 0.0 <= c.tdc_deg < self.cycle_deg:
                raise ModelError(f"tdc_deg {c.tdc_deg:g} is outside [0, {self.cycle_deg:g}) (the cycle)",
                                 field=f"cylinders[{i}].tdc_deg",
                                 hint=f"give 0 <= tdc_deg < {self.cycle_deg:g}")
            out.append(replace(c, axis=tuple(perpendicular_unit(c.axis_array, a).tolist())) if cos else c)
        object.__setattr__(self, "cylinders", tuple(out))
        cws = tuple(self.counterweights)
        for i, c in enumerate(cws):
            if not isinstance(c, Counterweight):
                raise ModelError("expected a Counterweight", field=f"counterweights[{i}]")
        object.__setattr__(self, "counterweights", cws)
        shafts = []
        base = 2.0 / self.strokes  # the lowest order that repeats over the cycle: 0.5 or 1
        for i, s in enumerate(self.balance_shafts):
            if not isinstance(s, BalanceShaft):
                raise ModelError("expected a BalanceShaft", field=f"balance_shafts[{i}]")
            multiple = s.order / base
            if abs(multiple - round(multiple)) > 1e-9:
                raise ModelError(f"order {s.order:g} does not repeat over the cycle", field=f"balance_shafts[{i}].order",
                                 hint=f"give a multiple of {base:g}")
            if s.direction is None:
                s = replace(s, direction=tuple(a.tolist()))
            if abs(float(np.array(s.direction) @ up)) > 1.0 - PERPENDICULAR_TOL:
                raise ModelError("direction is parallel to up (its phase is measured from up)",
                                 field=f"balance_shafts[{i}].direction", hint="give a shaft axis that is not vertical")
            shafts.append(s)
        object.__setattr__(self, "balance_shafts", tuple(shafts))
        if self.gas is not None:
            if not isinstance(self.gas, GasPressure):
                raise ModelError("expected a GasPressure", field="gas")
            for j, curve in enumerate(self.gas.curves):
                try:
                    curve.check_cycle(self.cycle_deg)
                except ModelError as err:
                    raise ModelError(err.message, field=f"gas.curves[{j}].{err.field}", hint=err.hint) from None

    # ---- derived quantities --------------------------------------------------------------------------

    @property
    def radius(self) -> float:
        """m: the crank radius ``r = stroke / 2``."""
        return self.stroke / 2.0

    @property
    def lam(self) -> float:
        """``lambda = r / l``."""
        return self.radius / self.con_rod

    @property
    def cycle_deg(self) -> float:
        """720 (four strokes) or 360 degrees."""
        return 720.0 if self.strokes == 4 else 360.0

    @property
    def piston_area(self) -> float:
        """m^2: ``pi bore^2 / 4``."""
        return math.pi * self.bore ** 2 / 4.0

    @property
    def crank_axis_array(self) -> np.ndarray:
        return np.array(self.crank_axis)

    @property
    def crank_centre_array(self) -> np.ndarray:
        return np.array(self.crank_centre)

    @property
    def reference_direction(self) -> np.ndarray:
        """(3,) ``e0``: ``up`` made perpendicular to the crank axis, the zero of counterweight angles."""
        return perpendicular_unit(self.up, self.crank_axis)

    def point(self, offset: float) -> np.ndarray:
        """(3,) m: the point ``crank_centre + offset * crank_axis``."""
        return self.crank_centre_array + float(offset) * self.crank_axis_array
