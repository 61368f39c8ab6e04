"""The engine/mounts model: frozen, validated dataclasses, SI units.

Vocabulary (fixed):

- *reference axes*: parallel to the global (vehicle) axes, origin at the C.G.;
  by default ENGSIM's: Y along the crankshaft toward the front, Z up, X to the
  rear.  Any right-handed frame works: :attr:`EngineSystem.up` and
  :attr:`EngineSystem.crank_axis` say which way is up and where the crank
  points, and every result is in the system's own coordinates.
- DOF order ``x y z rx ry rz`` (ENGSIM's X Y Z THETAX THETAY THETAZ): small
  translations of the C.G. and small rotations about the reference axes.
- A mount's local axes are P (compression), Q (lateral), R (fore/aft); its three
  *rates* and dampings are along those axes.

Values are stored as tuples of floats so that models are immutable, hashable
and compare exactly; the ``*_array`` properties give numpy views.
"""

from __future__ import annotations

import math
import re
import warnings
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from engsim.errors import InputWarning, ModelError
from engsim.model.orientation import angles_from_rotation, mount_rotation

__all__ = ["RigidBody", "Mount", "MountCurve", "LoadCase", "CradleMount", "EngineSystem", "DOF_NAMES", "GROUND",
           "STANDARD_GRAVITY_ENGSIM", "AXIS_NAMES", "StiffnessTable", "HydraulicMount", "MaxwellMount",
           "DYNAMIC_TYPES", "dof_names", "decoupled_stiffness", "NamedPoint", "POINT_NAME_FORBIDDEN", "check_dofs",
           "require_full", "ROTATIONAL_FIELDS"]

#: A mount's local axes, in the order of its rates, curves and limits (P, Q, R).
AXIS_NAMES = ("compression", "lateral", "fore_aft")

#: The six DOF of one body, in order (ENGSIM's names).  A system of n bodies
#: has 6n DOF, body after body: ``engine.X ... engine.THETAZ, cradle.X ...``.
DOF_NAMES = ("X", "Y", "Z", "THETAX", "THETAY", "THETAZ")


def dof_names(body_names, *, bare_single_body: bool = False) -> tuple:
    """The 6n DOF names of the bodies ``body_names`` (in order): ``engine.X ... cradle.THETAZ``.

    The one spelling of DOF names.  ``bare_single_body``: a single body's are :data:`DOF_NAMES` alone
    (``X ... THETAZ``), the labels of reports and batch records.
    """
    names = tuple(body_names)
    if bare_single_body and len(names) == 1:
        return DOF_NAMES
    return tuple(f"{b}.{d}" for b in names for d in DOF_NAMES)


def check_dofs(value, name) -> tuple:
    """A body's ``dofs``: a non-empty list of distinct names of :data:`DOF_NAMES`, returned in its order."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise ModelError(f"expected a list of DOF names, got {value!r}", field=name,
                         hint=f"give e.g. dofs = [\"Z\", \"THETAX\", \"THETAY\"] (names of {', '.join(DOF_NAMES)})")
    if not value:
        raise ModelError("empty: a body needs at least one DOF", field=name,
                         hint="name the DOF the body has, or remove the body")
    for i, d in enumerate(value):
        if d not in DOF_NAMES:
            raise ModelError(f"unknown DOF {d!r}", field=f"{name}[{i}]", hint=f"DOF are {', '.join(DOF_NAMES)}")
    dup = sorted({d for d in value if list(value).count(d) > 1}, key=DOF_NAMES.index)
    if dup:
        raise ModelError(f"DOF {', '.join(dup)} given twice", field=name, hint="name each DOF once")
    return tuple(d for d in DOF_NAMES if d in value)


#: The name of the (fixed) ground in a mount's ``between``.
GROUND = "ground"

#: Principal moments must meet A + B >= C (for every rigid body: A + B - C = 2 * integral of the squared
#: distance along the C axis); a flat plate meets it with equality, so round-off of the eigenvalues
#: (~1e-15 relative) must pass: 1e-12 relative.
TRIANGLE_RTOL = 1e-12

#: The default name of the first body.
ENGINE = "engine"

#: ENGSIM computed mass = weight / 9.8; kept as the default so that the
#: Appendix A numbers reproduce.
STANDARD_GRAVITY_ENGSIM = 9.8


#: The element types of a number vector that :func:`_vec` converts directly (bool is not int here).
_NUMBER_TYPES = {float, int}

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")


def _vec(value, n, name):
    # the readers' numbers (float arrays or tuples): checked without numpy's conversion (10x slower per mount);
    # a finite sum means finite values (anything else takes the full path below, with its messages)
    t = type(value)
    if t is np.ndarray:
        if value.shape == (n,) and value.dtype.kind == "f":
            values = tuple(value.tolist())
            total = sum(values)
            if total - total == 0.0:
                return values
    elif (t is tuple or t is list) and len(value) == n and set(map(type, value)) <= _NUMBER_TYPES:
        values = tuple(map(float, value))
        total = sum(values)
        if total - total == 0.0:
            return values
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"expected {n} numbers, got {value!r}", field=name) from None
    if arr.shape != (n,):
        raise ModelError(f"expected {n} numbers, got shape {arr.shape}", field=name)
    values = arr.tolist()
    for i, v in enumerate(values):
        if not math.isfinite(v):
            raise ModelError(f"value {v} is not finite", field=f"{name}[{i}]",
                             hint="give a finite number")
    return tuple(values)


#: Default dynamic/static stiffness ratio (ENGSIM asked for it; the Appendix A run answered 1.4);
#: the same value as engsim.analysis.solution.DEFAULT_STATIC_RATIO.
DEFAULT_STATIC_RATIO = 1.4


def _ratio(value, name):
    """A dynamic/static stiffness ratio: positive and finite (None passes through)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ModelError(f"dynamic/static stiffness ratio must be a positive finite number, got {value!r}",
                         field=name, hint="give e.g. 1.4 (1 to 3 for real mounts)")
    return float(value)


#: Unit vectors (up, crank_axis, mount axes) off unit length, and mount axes off orthogonal (|cos|), by
#: up to this much are corrected silently (round-off of 7 or more printed digits): normalized, and the axes
#: orthonormalized (compression kept, lateral made perpendicular to it, fore_aft = compression x lateral).
UNIT_TOL = 1e-6

#: ... and by up to this much with an :class:`~engsim.errors.InputWarning` that names the correction in
#: degrees (a CAD export's 4 printed digits: ``[0.5, 0, 0.866]`` has length 0.99998; 1e-3 is 0.057 degrees of
#: perpendicularity, far below any mount's real tolerance); beyond it they are refused.
AXIS_TOL = 1e-3

#: A vector this close to unit length (two this close to orthogonal) is kept as it is (round-off), so
#: normalizing is idempotent and models read back bit for bit.
EXACT_UNIT_TOL = 1e-15

#: Agreement of angles_deg with axes when a model is given both (round-off of the conversion).
ORTHONORMAL_TOL = 1e-9


def unit_vector(value, name, tol=AXIS_TOL) -> tuple:
    """``value`` as a unit 3-vector: normalized when within ``tol`` of unit length (with an InputWarning
    beyond :data:`UNIT_TOL`), else ModelError; exactly as given when its length is 1 (within round-off)."""
    v = np.array(_vec(value, 3, name))
    norm = float(np.linalg.norm(v))
    if not abs(norm - 1.0) <= tol:
        raise ModelError(f"length {norm:.9g} is not 1 (within {tol:g})", field=name,
                         hint="give a unit vector (to 4 or more digits), e.g. [0, 0, 1]")
    if abs(norm - 1.0) > UNIT_TOL:
        warnings.warn(InputWarning(f"{name}: length {norm:.6g} normalized to unit length (its direction kept, a "
                                   "correction of 0 degrees)"), stacklevel=3)
    return tuple(float(x) for x in (v if abs(norm - 1.0) <= EXACT_UNIT_TOL else v / norm))


def _axes(value, name) -> np.ndarray:
    """(3, 3) rotation with columns P, Q, R from (P, Q[, R]) unit vectors."""
    try:
        rows = list(value)
    except TypeError:
        raise ModelError(f"expected the compression and lateral axes, got {value!r}", field=name) from None
    if len(rows) not in (2, 3):
        raise ModelError(f"expected 2 or 3 axis vectors, got {len(rows)}", field=name)
    p = np.array(unit_vector(rows[0], f"{name}.compression"))
    q = np.array(unit_vector(rows[1], f"{name}.lateral"))
    dot = float(p @ q)
    if abs(dot) > AXIS_TOL:
        ang = math.degrees(math.acos(max(-1.0, min(1.0, dot))))
        raise ModelError(f"compression and lateral are {ang:.6f} degrees apart, not 90 (within {AXIS_TOL:g})",
                         field=f"{name}", hint="give perpendicular compression and lateral axes")
    if abs(dot) > EXACT_UNIT_TOL:
        q0 = q
        q = q - dot * p
        q = q / np.linalg.norm(q)
        if abs(dot) > UNIT_TOL:
            turn = math.degrees(math.atan2(float(np.linalg.norm(np.cross(q0, q))), float(q0 @ q)))
            warnings.warn(InputWarning(f"{name}: compression and lateral |cos| {abs(dot):.3g}: made perpendicular "
                                       f"(compression kept, lateral turned {turn:.3g} degrees)"), stacklevel=4)
    r = np.cross(p, q)
    if len(rows) == 3:
        r_given = np.array(unit_vector(rows[2], f"{name}.fore_aft"))
        if np.linalg.norm(r_given - r) > AXIS_TOL:
            raise ModelError("fore_aft is not compression x lateral", field=f"{name}.fore_aft",
                             hint="give a right-handed set (fore_aft = compression x lateral) or leave fore_aft out")
        if np.linalg.norm(r_given - r) > UNIT_TOL:
            turn = math.degrees(math.atan2(float(np.linalg.norm(np.cross(r_given, r))), float(r_given @ r)))
            warnings.warn(InputWarning(f"{name}: fore_aft turned {turn:.3g} degrees to compression x lateral"),
                          stacklevel=4)
    return np.stack([p, q, r], axis=1)


_ZERO3 = (0.0, 0.0, 0.0)

#: A mount's rotational fields (rates, viscous and structural damping about P, Q, R) and what each is.
ROTATIONAL_FIELDS = (("rotational_rates", "rotational stiffness"), ("rotational_viscous", "rotational viscous damping"),
                     ("rotational_structural", "rotational structural damping"))


def _nonneg(values, name, what):
    for i, v in enumerate(values):
        if v < 0:
            raise ModelError(f"negative {what} {v:g}", field=f"{name}[{i}]",
                             hint=f"{what} must be >= 0")


@dataclass(frozen=True)
class RigidBody:
    """The engine as a rigid body.

    Parameters
    ----------
    mass : float, kg
    inertia : (3, 3) float, kg*m^2
        Inertia TENSOR about the C.G. in reference axes (off-diagonals are the
        negatives of the products of inertia).
    cg : (3,) float, m
        C.G. position in global coordinates.
    principal_angles_deg : (3, 3) float, degrees, optional
        ENGSIM's "direction cosine angles to principal inertia axis": row i
        holds the angles between principal axis i and X, Y, Z. Informational;
        checked against ``inertia`` by the readers.
    name : str
        ``"engine"`` for the engine; other bodies (``"cradle"``, ...) by name.
    dofs : tuple of str
        The DOF the body has (a subset of :data:`DOF_NAMES`, stored in its order; default all six).  The
        held DOF are fixed relative to ground (a guide, not a spring) and deleted from the equations.  A body
        without free rotations may have no inertia (``None``: stored as zeros); with some rotations free only
        the free rotations' block of the tensor must be positive definite (the rigid-body rule A + B >= C
        applies when all three are free).
    """

    mass: float
    inertia: Optional[tuple] = None
    cg: tuple = (0.0, 0.0, 0.0)
    principal_angles_deg: Optional[tuple] = None
    name: str = ENGINE
    dofs: tuple = DOF_NAMES

    def __post_init__(self):
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name) or self.name == GROUND:
            raise ModelError(f"body name must be a word (letters, digits, _ or -) other than 'ground', got {self.name!r}",
                             field="body.name", hint="name bodies like engine, cradle, subframe")
        b = "body" if self.name == ENGINE else self.name
        object.__setattr__(self, "dofs", check_dofs(self.dofs, f"{b}.dofs"))
        free_rot = [i for i in range(3) if DOF_NAMES[3 + i] in self.dofs]
        if self.inertia is None:
            if free_rot:
                raise ModelError(f"the free rotation{'s' if len(free_rot) > 1 else ''} "
                                 f"{', '.join(DOF_NAMES[3 + i] for i in free_rot)} need{'' if len(free_rot) > 1 else 's'}"
                                 " the inertia", field=f"{b}.inertia",
                                 hint="give the inertia tensor, or remove the rotations from dofs")
            object.__setattr__(self, "inertia", ((0.0, 0.0, 0.0),) * 3)
        if not (isinstance(self.mass, (int, float)) and math.isfinite(self.mass) and self.mass > 0):
            raise ModelError(f"mass must be a positive finite number, got {self.mass!r}",
                             field=f"{b}.mass", hint="give the body mass (or weight) > 0")
        object.__setattr__(self, "mass", float(self.mass))
        inertia = np.asarray(self.inertia, dtype=float)
        if inertia.shape != (3, 3):
            raise ModelError(f"expected a 3x3 matrix, got shape {inertia.shape}", field=f"{b}.inertia")
        if not np.all(np.isfinite(inertia)):
            raise ModelError("inertia has a non-finite entry", field=f"{b}.inertia")
        if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-12 * np.abs(inertia).max()):
            raise ModelError("inertia matrix is not symmetric", field=f"{b}.inertia",
                             hint="entry (i, j) must equal entry (j, i)")
        inertia = 0.5 * (inertia + inertia.T)
        if len(free_rot) < 3:  # held rotations: only the free rotations' block must be positive definite
            if free_rot:
                blk = np.linalg.eigvalsh(inertia[np.ix_(free_rot, free_rot)])
                if blk.min() <= 0:
                    raise ModelError(f"the inertia about the free rotations "
                                     f"{', '.join(DOF_NAMES[3 + i] for i in free_rot)} is not positive definite "
                                     f"(eigenvalues {np.round(blk, 6).tolist()})", field=f"{b}.inertia",
                                     hint="give positive moments about the free rotations")
            eig = None
        else:
            eig = np.linalg.eigvalsh(inertia)
        if eig is None:
            pass
        elif eig.min() <= 0:
            raise ModelError(f"inertia matrix is not positive definite (eigenvalues {np.round(eig, 6).tolist()})",
                             field=f"{b}.inertia",
                             hint="check the signs of the products of inertia and the moments")
        else:
            a, b_, c = eig
        if eig is not None and c - a - b_ > TRIANGLE_RTOL * c:
            raise ModelError(f"principal moments of inertia {a:.6g}, {b_:.6g}, {c:.6g} kg*m^2 break A + B >= C "
                             f"(by {c - a - b_:.3g} kg*m^2), which no rigid body can have",
                             field=f"{b}.inertia",
                             hint="check the moments and products of inertia; a flat plate has A + B = C, "
                                  "anything thicker more")
        object.__setattr__(self, "inertia", tuple(tuple(float(v) for v in row) for row in inertia))
        object.__setattr__(self, "cg", _vec(self.cg, 3, f"{b}.cg"))
        if self.principal_angles_deg is not None:
            ang = np.asarray(self.principal_angles_deg, dtype=float)
            if ang.shape != (3, 3) or not np.all(np.isfinite(ang)):
                raise ModelError("expected a finite 3x3 matrix of angles",
                                 field=f"{b}.principal_angles_deg")
            object.__setattr__(self, "principal_angles_deg",
                               tuple(tuple(float(v) for v in row) for row in ang))

    @property
    def inertia_array(self) -> np.ndarray:
        return np.array(self.inertia)

    @property
    def free_mask(self) -> np.ndarray:
        """(6,) bool: which of :data:`DOF_NAMES` the body has."""
        return np.array([d in self.dofs for d in DOF_NAMES])

    @property
    def is_reduced(self) -> bool:
        """True when the body has fewer than six DOF."""
        return len(self.dofs) < 6

    @property
    def cg_array(self) -> np.ndarray:
        return np.array(self.cg)


@dataclass(frozen=True)
class MountCurve:
    """A mount's STATIC force-deflection curve along one local axis: piecewise linear.

    Parameters
    ----------
    deflection : (k,) float, m
        Breakpoints, strictly increasing, one of them exactly 0 (the curve
        passes through (0, 0)); ``k >= 2``.  Deflection is the carried side's
        motion along the local axis (+P, +Q, +R as the angles define them).
    force : (k,) float, N
        The mount's restoring force at each breakpoint (positive for positive
        deflection), 0 at deflection 0; every segment's slope is positive and finite.

    Notes
    -----
    Beyond both ends the end segment's slope continues (a stop is the last,
    steep segment).  Slope convention at a breakpoint (where the curve has a
    kink): the slope of the segment on the side away from zero (the segment
    a growing deflection enters: the loading side); at 0 itself, the mean of
    the two adjacent slopes (a curve smooth at zero has them equal).
    """

    deflection: tuple
    force: tuple

    def __post_init__(self):
        for fld in ("deflection", "force"):
            v = getattr(self, fld)
            if isinstance(v, (str, bytes)) or not hasattr(v, "__len__"):
                raise ModelError(f"expected a sequence of numbers, got {v!r}", field=f"curve.{fld}")
            try:
                arr = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                raise ModelError(f"expected numbers, got {v!r}", field=f"curve.{fld}") from None
            if arr.ndim != 1:
                raise ModelError(f"expected a flat list of numbers, got shape {arr.shape}", field=f"curve.{fld}")
            if not np.all(np.isfinite(arr)):
                i = int(np.argmax(~np.isfinite(arr)))
                raise ModelError(f"value {arr[i]} is not finite", field=f"curve.{fld}[{i}]",
                                 hint="give finite numbers")
            object.__setattr__(self, fld, tuple(arr.tolist()))
        x, f = np.array(self.deflection), np.array(self.force)
        if x.size != f.size:
            raise ModelError(f"{x.size} deflections but {f.size} forces", field="curve",
                             hint="give one force per deflection")
        if x.size < 2:
            raise ModelError(f"a curve needs at least 2 points, got {x.size}", field="curve.deflection",
                             hint="give e.g. deflection = [-0.01, 0.0, 0.01]")
        dx = np.diff(x)
        if np.any(dx <= 0):
            i = int(np.argmax(dx <= 0)) + 1
            raise ModelError(f"deflections are not strictly increasing ({x[i - 1]:g} then {x[i]:g})",
                             field=f"curve.deflection[{i}]", hint="list the deflections from the most negative up")
        zero = np.flatnonzero(x == 0.0)
        if zero.size != 1 or f[zero[0]] != 0.0:
            raise ModelError("the curve does not pass through (0, 0)" + (
                f" (force {f[zero[0]]:g} N at deflection 0)" if zero.size else " (no deflection is 0)"),
                field="curve", hint="include the point deflection = 0, force = 0")
        slopes = np.diff(f) / dx
        if not np.all(np.isfinite(slopes)) or np.any(slopes <= 0):
            i = int(np.argmax(~(np.isfinite(slopes) & (slopes > 0))))
            raise ModelError(f"segment {i} ({x[i]:g} to {x[i + 1]:g}) has slope {slopes[i]:g} N/m; slopes must be "
                             "positive and finite", field=f"curve.force[{i + 1}]",
                             hint="the force must grow with the deflection on every segment")

    @property
    def deflection_array(self) -> np.ndarray:
        return np.array(self.deflection)

    @property
    def force_array(self) -> np.ndarray:
        return np.array(self.force)

    @property
    def slopes(self) -> np.ndarray:
        """(k - 1,) N/m: each segment's slope."""
        x, f = self.deflection_array, self.force_array
        return np.diff(f) / np.diff(x)

    @classmethod
    def linear(cls, rate: float, reach: float = 1.0) -> "MountCurve":
        """The straight line of slope ``rate`` (N/m) through (-reach, 0, reach)."""
        return cls(deflection=(-reach, 0.0, reach), force=(-rate * reach, 0.0, rate * reach))

    def segment(self, x) -> np.ndarray:
        """Index of the segment (0 .. k-2) whose slope :meth:`slope_at` gives at ``x`` (vectorized)."""
        xs = self.deflection_array
        x = np.asarray(x, dtype=float)
        n = xs.size - 1
        # x > 0: a breakpoint belongs to the segment beyond it (away from zero); x < 0: to the one before it
        right = np.searchsorted(xs, x, side="right") - 1
        left = np.searchsorted(xs, x, side="left") - 1
        seg = np.where(x >= 0, right, left)
        return np.clip(seg, 0, n - 1)

    def force_at(self, x) -> np.ndarray:
        """N: the restoring force at deflection ``x`` (m; any shape), end slopes continued."""
        x = np.asarray(x, dtype=float)
        xs, fs = self.deflection_array, self.force_array
        seg = self.segment(x)
        # anchored at the segment's end nearer zero, so that small deflections keep their relative precision
        anchor = np.where(x >= 0, seg, seg + 1)
        return fs[anchor] + (x - xs[anchor]) * self.slopes[seg]

    def slope_at(self, x) -> np.ndarray:
        """N/m: the tangent slope at ``x`` (any shape; at a breakpoint the outward segment's, at 0 the mean of
        the two adjacent slopes)."""
        x = np.asarray(x, dtype=float)
        s = self.slopes
        out = s[self.segment(x)]
        k0 = int(np.flatnonzero(self.deflection_array == 0.0)[0])
        if 0 < k0 < s.size:
            out = np.where(x == 0.0, 0.5 * (s[k0 - 1] + s[k0]), out)
        return out

    @property
    def slope_at_zero(self) -> float:
        return float(self.slope_at(0.0))


def _curves(value, n):
    if value is None:
        value = (None, None, None)
    if not isinstance(value, (tuple, list)) or len(value) != 3:
        raise ModelError(f"curves must be 3 entries (compression, lateral, fore_aft), got {value!r}",
                         field=f"{n}.curves")
    for i, c in enumerate(value):
        if c is not None and not isinstance(c, MountCurve):
            raise ModelError(f"expected a MountCurve or None, got {type(c).__name__}",
                             field=f"{n}.curves.{AXIS_NAMES[i]}")
    return tuple(value)


def _limits(value, n):
    if value is None:
        value = (None, None, None)
    if not isinstance(value, (tuple, list)) or len(value) != 3:
        raise ModelError(f"limits must be 3 entries (compression, lateral, fore_aft), got {value!r}",
                         field=f"{n}.limits")
    out = []
    for i, lim in enumerate(value):
        if lim is None:
            out.append(None)
            continue
        fld = f"{n}.limits.{AXIS_NAMES[i]}"
        lo, hi = _vec(lim, 2, fld)
        if not lo < 0 < hi:
            raise ModelError(f"limits [{lo:g}, {hi:g}] must be [min < 0, max > 0] (m)", field=fld,
                             hint="give the deflection limit on each side of the rest position")
        out.append((lo, hi))
    return tuple(out)


# ---- frequency-dependent dynamic stiffness (issue 12) ---------------------------------------------------

def _positive_param(value, name, *, zero_ok=False):
    ok = (not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
          and math.isfinite(value) and (value >= 0 if zero_ok else value > 0))
    if not ok:
        raise ModelError(f"must be a {'non-negative' if zero_ok else 'positive'} finite number, got {value!r}",
                         field=name, hint="give the parameter in SI units (N/m, N*s/m, kg)")
    return float(value)


def _omega(f_hz):
    return 2.0 * np.pi * np.asarray(f_hz, dtype=float)


@dataclass(frozen=True)
class StiffnessTable:
    """Measured complex dynamic stiffness of one mount axis against frequency, in one of two forms.

    The magnitude/loss-angle form (a supplier's data sheet): ``stiffness_n_per_m`` and ``loss_angle_deg``.
    The storage/damping form (an FE deck's frequency-dependent bushing): ``storage_n_per_m`` and
    ``damping_n_s_per_m``.  Exactly one pair is given; :attr:`form` says which.

    Parameters
    ----------
    frequency_hz : (k,) float, Hz
        Strictly increasing, >= 0, ``k >= 2``.
    stiffness_n_per_m : (k,) float, N/m, or None
        The dynamic stiffness MAGNITUDE ``|k*(f)|`` (what data sheets plot), >= 0.
    loss_angle_deg : (k,) float, degrees, or None
        The loss angle ``delta(f)``, 0..90 (the phase of the force after the deflection).
    source : str
        The file the table was read from ("" for one built in code); informational, not compared.
    storage_n_per_m : (k,) float, N/m, or None
        The storage stiffness ``K(f)``, >= 0.
    damping_n_s_per_m : (k,) float, N*s/m, or None
        The viscous damping ``B(f)``, >= 0.

    Notes
    -----
    Magnitude/loss-angle form: ``k*(f) = |k*| (cos delta + i sin delta) = k'(f) (1 + i tan delta(f))``, with
    ``|k*|`` and ``delta`` linear in frequency between the rows.
    Storage/damping form: ``k*(f) = K(f) + i 2 pi f B(f)``, with ``K`` and ``B`` linear in frequency between
    the rows.  Either form is constant (the end row's values) below the first and above the last frequency
    (pinned); :meth:`complex_stiffness` is the one place a table becomes ``k*(f)``.
    """

    frequency_hz: tuple
    stiffness_n_per_m: tuple | None = None
    loss_angle_deg: tuple | None = None
    source: str = field(default="", compare=False)
    storage_n_per_m: tuple | None = None
    damping_n_s_per_m: tuple | None = None

    kind = "table"
    #: The two forms' value columns (after ``frequency_hz``), by :attr:`form`.
    FORMS = {"magnitude": ("stiffness_n_per_m", "loss_angle_deg"),
             "storage": ("storage_n_per_m", "damping_n_s_per_m")}

    def __post_init__(self):
        given = [name for name, cols in self.FORMS.items() if any(getattr(self, c) is not None for c in cols)]
        if len(given) != 1:
            raise ModelError("give one pair of columns: stiffness_n_per_m and loss_angle_deg, or storage_n_per_m "
                             "and damping_n_s_per_m" + (" (both pairs given)" if given else ""), field="table",
                             hint="a table is in the magnitude/loss-angle form or in the storage/damping form")
        form = given[0]
        cols = {}
        for fld in ("frequency_hz", *self.FORMS[form]):
            v = getattr(self, fld)
            if v is None:
                raise ModelError(f"missing column {fld}", field=f"table.{fld}",
                                 hint=f"the {form} form gives {' and '.join(self.FORMS[form])}")
            try:
                arr = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                raise ModelError(f"expected numbers, got {v!r}", field=f"table.{fld}") from None
            if arr.ndim != 1:
                raise ModelError(f"expected a flat list of numbers, got shape {arr.shape}", field=f"table.{fld}")
            bad = ~np.isfinite(arr)
            if bad.any():
                i = int(np.argmax(bad))
                raise ModelError(f"value {arr[i]} is not finite", field=f"table.{fld}[{i}]",
                                 hint="give finite numbers")
            cols[fld] = arr
        first, second = self.FORMS[form]
        f, k, d = cols["frequency_hz"], cols[first], cols[second]
        if not (f.size == k.size == d.size):
            raise ModelError(f"columns of different lengths ({f.size}, {k.size}, {d.size})", field="table",
                             hint=f"give one {first} and one {second} per frequency")
        if f.size < 2:
            raise ModelError(f"a table needs at least 2 rows, got {f.size}", field="table.frequency_hz",
                             hint="give the stiffness at two or more frequencies")
        if f[0] < 0:
            raise ModelError(f"negative frequency {f[0]:g} Hz", field="table.frequency_hz[0]",
                             hint="frequencies are >= 0 Hz")
        df = np.diff(f)
        if np.any(df <= 0):
            i = int(np.argmax(df <= 0)) + 1
            raise ModelError(f"frequencies are not strictly increasing ({f[i - 1]:g} then {f[i]:g} Hz)",
                             field=f"table.frequency_hz[{i}]", hint="list the rows from the lowest frequency up")
        if np.any(k < 0):
            i = int(np.argmax(k < 0))
            what = "the dynamic stiffness magnitude" if form == "magnitude" else "the storage stiffness"
            raise ModelError(f"negative {'stiffness' if form == 'magnitude' else 'storage stiffness'} {k[i]:g} N/m",
                             field=f"table.{first}[{i}]", hint=f"{what} is >= 0")
        if form == "magnitude" and np.any((d < 0) | (d > 90)):
            i = int(np.argmax((d < 0) | (d > 90)))
            raise ModelError(f"loss angle {d[i]:g} degrees is outside 0..90", field=f"table.loss_angle_deg[{i}]",
                             hint="a passive mount's loss angle lies between 0 and 90 degrees")
        if form == "storage" and np.any(d < 0):
            i = int(np.argmax(d < 0))
            raise ModelError(f"negative damping {d[i]:g} N*s/m", field=f"table.damping_n_s_per_m[{i}]",
                             hint="a passive mount's damping is >= 0")
        for fld, arr in cols.items():
            object.__setattr__(self, fld, tuple(arr.tolist()))
        object.__setattr__(self, "source", str(self.source))

    @property
    def form(self) -> str:
        """``"magnitude"`` (``|k*|`` and loss angle) or ``"storage"`` (storage stiffness and damping)."""
        return "magnitude" if self.stiffness_n_per_m is not None else "storage"

    @property
    def columns(self) -> tuple:
        """The table's column names in order (``frequency_hz`` and its form's two)."""
        return ("frequency_hz",) + self.FORMS[self.form]

    @property
    def n_rows(self) -> int:
        return len(self.frequency_hz)

    def magnitude(self, f_hz) -> np.ndarray:
        """N/m: ``|k*(f)|`` (any shape; the magnitude form interpolates it, the storage form derives it)."""
        if self.form == "magnitude":
            return np.interp(np.asarray(f_hz, dtype=float), self.frequency_hz, self.stiffness_n_per_m)
        return np.abs(self.complex_stiffness(f_hz))

    def loss_angle(self, f_hz) -> np.ndarray:
        """degrees: ``delta(f)`` (any shape; the magnitude form interpolates it, the storage form derives it)."""
        if self.form == "magnitude":
            return np.interp(np.asarray(f_hz, dtype=float), self.frequency_hz, self.loss_angle_deg)
        return np.degrees(np.angle(self.complex_stiffness(f_hz)))

    def complex_stiffness(self, f_hz) -> np.ndarray:
        """Complex N/m: ``|k*(f)| exp(i delta(f))`` or ``K(f) + i 2 pi f B(f)`` by :attr:`form` (any shape, Hz)."""
        f = np.asarray(f_hz, dtype=float)
        if self.form == "storage":
            return (np.interp(f, self.frequency_hz, self.storage_n_per_m)
                    + 1j * _omega(f) * np.interp(f, self.frequency_hz, self.damping_n_s_per_m))
        return self.magnitude(f) * np.exp(1j * np.radians(self.loss_angle(f)))

    def base_stiffness(self, f_hz) -> np.ndarray:
        """The stiffness of the force on the base side: the same (a table has no internal mass)."""
        return self.complex_stiffness(f_hz)

    def static_stiffness(self) -> float:
        """N/m: the storage stiffness k' at the table's lowest frequency."""
        return float(self.complex_stiffness(self.frequency_hz[0]).real)


@dataclass(frozen=True)
class HydraulicMount:
    """Lumped hydraulic mount (hydromount) along one axis: the complete lumped model of the literature.

    Topology (pinned): the main rubber ``k_r`` in parallel with ``c_r`` between the base and the
    carried side; in parallel with that, the carried side -> ``k_f`` (bulge stiffness, the upper chamber's)
    -> the effective fluid mass ``m_f`` -> ``c_f`` (inertia-track damping) in parallel with ``k_b`` (the
    bellows stiffness, the lower chamber's compliance) -> the base.  ``k_b = 0`` (the default) is the
    model without the bellows: a file without ``k_b`` keeps its meaning.

    With ``u`` the deflection (carried minus base) and ``y`` the fluid mass's motion (relative to a
    base at rest), ``m_f y'' = k_f (u - y) - c_f y' - k_b y``; harmonically ``Y = k_f U / D(w)`` with
    ``D(w) = k_f + k_b - m_f w^2 + i w c_f``, and the force on the carried side is::

        k*(w) = k_r + i w c_r + k_f (k_b - m_f w^2 + i w c_f) / D(w)

    The force on the BASE differs by the fluid mass's inertia (``m_f y''``)::

        k_base*(w) = k_r + i w c_r + k_f (k_b + i w c_f) / D(w)

    which is the transmitted force.  Limits: ``k*(0) = k_r + k_f k_b / (k_f + k_b)`` (static; ``k_r`` when
    ``k_b = 0``); ``c_f -> inf`` (locked track): ``k_r + k_f + i w c_r`` on both sides; ``k_f -> inf`` (a rigid
    upper chamber): ``k_r + k_b + i w (c_r + c_f) - m_f w^2`` on the carried side; ``c_f = 0``: a pole at the
    track resonance ``sqrt((k_f + k_b) / m_f)`` with the notch (anti-resonance of k') at
    ``sqrt((k_r (k_f + k_b) + k_f k_b) / ((k_r + k_f) m_f))`` below it.

    The decoupler (optional; all five decoupler parameters 0, the default, is the mount without one): a free
    plate of equivalent (piston-coordinate) mass ``m_d = decoupler_mass`` and damping
    ``c_d = decoupler_damping`` hydraulically in parallel with the track, so mechanically in series with it:
    the same chamber force drives both and their displacements add (``y = y_i + y_d``)::

        k_f (x - y) - k_b y = m_f y_i'' + c_f y_i' = m_d y_d'' + c_d y_d' + f_s(y_d)

    ``f_s`` is zero within the free travel ``g = decoupler_gap`` to each side and the stop's spring
    ``k_s = decoupler_stop_stiffness`` and damper ``c_s = decoupler_stop_damping`` beyond it
    (``f_s = k_s (y_d - g sign y_d) + c_s y_d'`` for ``|y_d| > g``).  This class's :meth:`complex_stiffness`
    and :meth:`base_stiffness` are the small-amplitude limit (the decoupler free within its gap,
    ``f_s = 0``), what the linear analyses use; the large-amplitude limit and the describing function
    between them are in :mod:`engsim.analysis.decoupler`.

    Parameters (SI): k_r N/m > 0, c_r N*s/m >= 0, m_f kg > 0, c_f N*s/m >= 0, k_f N/m > 0, k_b N/m >= 0;
    a decoupler: decoupler_mass kg > 0, decoupler_damping N*s/m >= 0, decoupler_gap m >= 0,
    decoupler_stop_stiffness N/m > 0, decoupler_stop_damping N*s/m >= 0.
    """

    k_r: float
    c_r: float
    m_f: float
    c_f: float
    k_f: float
    k_b: float = 0.0
    decoupler_mass: float = 0.0
    decoupler_damping: float = 0.0
    decoupler_gap: float = 0.0
    decoupler_stop_stiffness: float = 0.0
    decoupler_stop_damping: float = 0.0

    kind = "hydraulic"
    #: the lumped model's parameter names in order (the order of :meth:`params`; what a fit determines)
    PARAMS = ("k_r", "c_r", "m_f", "c_f", "k_f", "k_b")
    #: the unit kind of each parameter (TOML unit conversion): stiffness, viscous or mass
    UNITS = ("stiffness", "viscous", "mass", "viscous", "stiffness", "stiffness")
    #: the decoupler's parameters (all 0: no decoupler), after PARAMS in the constructor's order
    DECOUPLER = ("decoupler_mass", "decoupler_damping", "decoupler_gap", "decoupler_stop_stiffness",
                 "decoupler_stop_damping")
    #: every TOML key of the model in the constructor's order, and its unit kind (length: the file's length unit)
    KEYS = PARAMS + DECOUPLER
    KEY_UNITS = UNITS + ("mass", "viscous", "length", "stiffness", "viscous")
    #: the keys a file may leave out, and their values then
    DEFAULTS = {"k_b": 0.0, **{p: 0.0 for p in DECOUPLER}}

    def __post_init__(self):
        for p in self.KEYS:
            object.__setattr__(self, p, _positive_param(getattr(self, p), f"hydraulic.{p}",
                                                        zero_ok=p not in ("k_r", "m_f", "k_f")))
        if self.has_decoupler:
            for p in ("decoupler_mass", "decoupler_stop_stiffness"):
                if not getattr(self, p) > 0:
                    raise ModelError(f"a decoupler needs a positive {p}, got {getattr(self, p)!r}", field=f"hydraulic.{p}",
                                     hint="give decoupler_mass and decoupler_stop_stiffness (with decoupler_gap, and "
                                          "optionally decoupler_damping, decoupler_stop_damping), or none of the "
                                          "decoupler keys")

    @property
    def has_decoupler(self) -> bool:
        """True when any decoupler parameter is non-zero."""
        return any(getattr(self, p) != 0.0 for p in self.DECOUPLER)

    @property
    def without_decoupler(self) -> "HydraulicMount":
        """The same mount with no decoupler."""
        return HydraulicMount(self.k_r, self.c_r, self.m_f, self.c_f, self.k_f, self.k_b)

    @property
    def params(self) -> tuple:
        return tuple(getattr(self, p) for p in self.PARAMS)

    def _denominator(self, w):
        return self.k_f + self.k_b - self.m_f * w ** 2 + 1j * w * self.c_f

    def complex_stiffness(self, f_hz) -> np.ndarray:
        """Complex N/m: the carried-side ``k*(w)`` of the class docstring (any shape, Hz); with a decoupler, its
        small-amplitude limit (decoupler free: :func:`engsim.analysis.decoupler.decoupler_stiffness`)."""
        w = _omega(f_hz)
        if self.has_decoupler:
            return _decoupled(self, w, -self.decoupler_mass * w ** 2 + 1j * w * self.decoupler_damping)[0]
        return (self.k_r + 1j * w * self.c_r
                + self.k_f * (self.k_b - self.m_f * w ** 2 + 1j * w * self.c_f) / self._denominator(w))

    def base_stiffness(self, f_hz) -> np.ndarray:
        """Complex N/m: the force on the base (the transmitted force) per unit deflection, base at rest."""
        w = _omega(f_hz)
        if self.has_decoupler:
            return _decoupled(self, w, -self.decoupler_mass * w ** 2 + 1j * w * self.decoupler_damping)[1]
        return self.k_r + 1j * w * self.c_r + (self.k_b + 1j * w * self.c_f) * self.k_f / self._denominator(w)

    def static_stiffness(self) -> float:
        """N/m: ``k_r + k_f k_b / (k_f + k_b)``."""
        return self.k_r + self.k_f * self.k_b / (self.k_f + self.k_b)

    @property
    def track_frequency_hz(self) -> float:
        """Hz: ``sqrt((k_f + k_b) / m_f) / (2 pi)``, the undamped fluid resonance with the carried side held."""
        return math.sqrt((self.k_f + self.k_b) / self.m_f) / (2 * math.pi)


def decoupled_stiffness(mount: HydraulicMount, w, z_d):
    """``(k_carried, k_base, y_d)`` (complex, per unit deflection) of a hydraulic mount whose decoupler branch
    has the impedance ``z_d`` (``F = z_d Y_d``; any shape, broadcast with ``w`` in rad/s), base at rest.

    With ``z_i = -m_f w^2 + i w c_f`` (the track) and the series impedance ``z_e = z_i z_d / (z_i + z_d)``, the
    chamber force is ``F = k_f z_e / (z_e + k_f + k_b)`` per unit deflection and ``Y = F / z_e``; the carried
    side carries ``k_r + i w c_r + k_f (1 - Y)`` and the base that less the inertia of the track's and the
    decoupler's masses, ``+ w^2 (m_f Y_i + m_d Y_d)`` (``Y_i = F / z_i``, ``Y_d = F / z_d``).
    """
    return _decoupled(mount, w, z_d)


def _decoupled(mount, w, z_d):
    w = np.asarray(w, dtype=float)
    z_i = -mount.m_f * w ** 2 + 1j * w * mount.c_f
    z_d = np.asarray(z_d, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / z_i + 1.0 / z_d  # 1 / z_e (w = 0: both infinite; the limit below)
        # k_f (1 - Y) with Y = k_f / (1 + (k_f + k_b) inv^-1 ...): written in inv so that w -> 0 is finite
        y = mount.k_f * inv / (1.0 + (mount.k_f + mount.k_b) * inv)
        y = np.where(np.isfinite(inv), y, mount.k_f / (mount.k_f + mount.k_b))
        force = (1.0 - y) * mount.k_f - mount.k_b * y  # the chamber force F
        y_i, y_d = force / z_i, force / z_d
        y_i = np.where(np.isfinite(y_i), y_i, 0.0)
        y_d = np.where(np.isfinite(y_d), y_d, y)
    rubber = mount.k_r + 1j * w * mount.c_r
    carried = rubber + mount.k_f * (1.0 - y)
    base = carried + w ** 2 * (mount.m_f * y_i + mount.decoupler_mass * y_d)
    return carried, base, y_d


@dataclass(frozen=True)
class MaxwellMount:
    """Rubber as a standard linear solid: ``k0`` in parallel with (``k1`` in series with ``c1``)::

        k*(w) = k0 + k1 i w c1 / (k1 + i w c1)

    Limits: ``k*(0) = k0``, ``k*(inf) = k0 + k1``; the loss angle peaks at
    ``w = (k1 / c1) / sqrt(1 + k1 / k0)`` (``tan delta = k1 x / (k0 + (k0 + k1) x^2)``, ``x = w c1 / k1``).  The series node between ``k1`` and ``c1`` is massless (a
    first-order internal state).  Parameters (SI): k0 N/m > 0, k1 N/m > 0, c1 N*s/m > 0.
    """

    k0: float
    k1: float
    c1: float

    kind = "maxwell"
    PARAMS = ("k0", "k1", "c1")
    UNITS = ("stiffness", "stiffness", "viscous")

    def __post_init__(self):
        for p in self.PARAMS:
            object.__setattr__(self, p, _positive_param(getattr(self, p), f"maxwell.{p}"))

    @property
    def params(self) -> tuple:
        return tuple(getattr(self, p) for p in self.PARAMS)

    def complex_stiffness(self, f_hz) -> np.ndarray:
        """Complex N/m: ``k0 + k1 i w c1 / (k1 + i w c1)`` (any shape, Hz)."""
        w = _omega(f_hz)
        return self.k0 + self.k1 * 1j * w * self.c1 / (self.k1 + 1j * w * self.c1)

    def base_stiffness(self, f_hz) -> np.ndarray:
        """The same as :meth:`complex_stiffness` (the series node is massless)."""
        return self.complex_stiffness(f_hz)

    def static_stiffness(self) -> float:
        return self.k0


#: The dynamic-stiffness types of :attr:`Mount.dynamic`.
DYNAMIC_TYPES = (StiffnessTable, HydraulicMount, MaxwellMount)


def _dynamic(value, n):
    if value is None:
        value = (None, None, None)
    if not isinstance(value, (tuple, list)) or len(value) != 3:
        raise ModelError(f"dynamic must be 3 entries (compression, lateral, fore_aft), got {value!r}",
                         field=f"{n}.dynamic")
    for i, c in enumerate(value):
        if c is not None and not isinstance(c, DYNAMIC_TYPES):
            raise ModelError(f"expected a StiffnessTable, HydraulicMount, MaxwellMount or None, got "
                             f"{type(c).__name__}", field=f"{n}.dynamic.{AXIS_NAMES[i]}")
    return tuple(value)


@dataclass(frozen=True)
class LoadCase:
    """One static load case (an operating point).

    Parameters
    ----------
    name : str
    gravity : bool
        Weight of every body at its C.G., along ``-up`` (:attr:`EngineSystem.up`;
        ENGSIM's -Z by default), of the system's gravity.
    torque : (3,) float, N*m
        Couple applied to the engine, reference (global) axes; its direction
        stays fixed in global axes as the engine turns.
    force : (3,) float, N
        Force at the engine's C.G., global axes.
    acceleration_g : (3,) float, in g (the system's gravity)
        Vehicle acceleration: every body carries the inertial load -m*a at its C.G.
    """

    name: str
    gravity: bool = True
    torque: tuple = (0.0, 0.0, 0.0)
    force: tuple = (0.0, 0.0, 0.0)
    acceleration_g: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            raise ModelError(f"load case name must be a word (letters, digits, _ or -), got {self.name!r}",
                             field="load_case.name", hint='e.g. name = "wot-first-gear"')
        if not isinstance(self.gravity, (bool, np.bool_)):
            raise ModelError(f"gravity must be true or false, got {self.gravity!r}",
                             field=f"{self.name}.gravity")
        object.__setattr__(self, "gravity", bool(self.gravity))
        for fld in ("torque", "force", "acceleration_g"):
            object.__setattr__(self, fld, _vec(getattr(self, fld), 3, f"{self.name}.{fld}"))

    @property
    def torque_array(self) -> np.ndarray:
        return np.array(self.torque)

    @property
    def force_array(self) -> np.ndarray:
        return np.array(self.force)

    @property
    def acceleration_array(self) -> np.ndarray:
        return np.array(self.acceleration_g)


@dataclass(frozen=True)
class Mount:
    """One elastic mount between two bodies, or between a body and ground.

    Parameters
    ----------
    position : (3,) float, m
        Global coordinates of the mount's elastic center.
    rates : (3,) float, N/m
        Dynamic stiffness along compression P, lateral Q, fore/aft R.
    angles_deg : (3,) float, degrees
        Rotations about the fixed X, then Y, then Z that take P, Q, R from
        X, Y, Z to their installed directions (see :mod:`engsim.model.orientation`).
    viscous : (3,) float, N*s/m
    structural : (3,) float, N/m
        Structural damping coefficients d (complex stiffness k + i d/pi).
    name : str
    between : (str, str)
        ``(BASE, BODY)``: the base side (``"ground"`` or a body name; the
        mount's P, Q, R axes are fixed to it) and the body it carries.  The
        deflection is the motion of the BODY-side attachment point relative
        to the base side, in those axes.  Default: ground to engine.
    static_ratio : float, optional
        This mount's dynamic/static stiffness ratio (a supplier's figure for this
        mount); None: the system's (:meth:`EngineSystem.static_ratios`).  Static
        rates are ``rates / ratio``.
    axes : ((3,), (3,), (3,)) float, optional
        The P (compression), Q (lateral), R (fore/aft) axes as unit vectors in
        the file's coordinates, orthonormal and right-handed (R = P x Q): the
        mount's rotation, exactly (its columns).  When given, ``angles_deg`` is
        derived from it (:func:`~engsim.model.orientation.angles_from_rotation`,
        within ~1e-15 of it) and must be left at its default or agree with it.
    curves : (MountCurve or None, x3)
        STATIC force-deflection curves along P, Q, R (order of ``rates``); None:
        the linear static rate ``rates[i] / static ratio`` (issue 11).
    limits : ((min, max) or None, x3), m
        Deflection limits along P, Q, R (min < 0 < max), for the share used.
    dynamic : (StiffnessTable or HydraulicMount or MaxwellMount or None, x3)
        Frequency-dependent complex dynamic stiffness along P, Q, R (issue 12): the axis takes its
        whole complex stiffness in the forced response from it (so ``viscous`` and ``structural``
        must be 0 on that axis); ``rates`` stays the reference rate of modes, statics and MuJoCo's
        free vibration.  None: ``rates + i w viscous + i structural / pi`` as before.
    rotational_rates : (3,) float, N*m/rad
        Rotational rates about compression P, lateral Q, fore/aft R (a bushing's torsional and conical
        rates): the mount's moment on the carried body is ``-Q diag(rotational_rates) Q^T (theta_c - theta_b)``
        for small rotations (``theta_b`` = 0 on ground), equal and opposite on the base; divided by the
        static ratio in the statics like ``rates``.  Default 0 (a point spring, as before).
    rotational_viscous : (3,) float, N*m*s/rad
    rotational_structural : (3,) float, N*m/rad
        The rotational dampings beside them (complex rate ``k + i d / pi``), default 0.
    """

    position: tuple
    rates: tuple
    angles_deg: tuple = (0.0, 0.0, 0.0)
    viscous: tuple = (0.0, 0.0, 0.0)
    structural: tuple = (0.0, 0.0, 0.0)
    name: str = "mount"
    between: tuple = (GROUND, ENGINE)
    static_ratio: Optional[float] = None
    axes: Optional[tuple] = None
    curves: tuple = (None, None, None)
    limits: tuple = (None, None, None)
    dynamic: tuple = (None, None, None)
    rotational_rates: tuple = (0.0, 0.0, 0.0)
    rotational_viscous: tuple = (0.0, 0.0, 0.0)
    rotational_structural: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        n = self.name
        between = tuple(self.between) if isinstance(self.between, (tuple, list)) else None
        if (between is None or len(between) != 2 or not all(isinstance(s, str) and s for s in between)):
            raise ModelError(f"between must be two names [BASE, BODY], got {self.between!r}", field=f"{n}.between",
                             hint='e.g. between = ["ground", "engine"]')
        if between[1] == GROUND:
            raise ModelError("the carried side of a mount cannot be ground", field=f"{n}.between",
                             hint='put ground first: between = ["ground", BODY]')
        if between[0] == between[1]:
            raise ModelError(f"a mount cannot join {between[0]!r} to itself", field=f"{n}.between",
                             hint="name two different bodies, or ground and a body")
        object.__setattr__(self, "between", between)
        object.__setattr__(self, "position", _vec(self.position, 3, f"{n}.position"))
        object.__setattr__(self, "rates", _vec(self.rates, 3, f"{n}.rates"))
        object.__setattr__(self, "angles_deg", _vec(self.angles_deg, 3, f"{n}.angles_deg"))
        object.__setattr__(self, "viscous", _vec(self.viscous, 3, f"{n}.viscous"))
        object.__setattr__(self, "structural", _vec(self.structural, 3, f"{n}.structural"))
        _nonneg(self.rates, f"{n}.rates", "stiffness")
        _nonneg(self.viscous, f"{n}.viscous", "viscous damping")
        _nonneg(self.structural, f"{n}.structural", "structural damping")
        for fld, what in ROTATIONAL_FIELDS:
            object.__setattr__(self, fld, _vec(getattr(self, fld), 3, f"{n}.{fld}"))
            _nonneg(getattr(self, fld), f"{n}.{fld}", what)
        object.__setattr__(self, "curves", _curves(self.curves, n))
        object.__setattr__(self, "limits", _limits(self.limits, n))
        object.__setattr__(self, "dynamic", _dynamic(self.dynamic, n))
        for i, dyn in enumerate(self.dynamic):
            if dyn is not None:
                for fld in ("viscous", "structural"):
                    if getattr(self, fld)[i] != 0:
                        raise ModelError(f"the {AXIS_NAMES[i]} axis has a {dyn.kind} dynamic stiffness and a "
                                         f"{fld} damping {getattr(self, fld)[i]:g}", field=f"{n}.{fld}[{i}]",
                                         hint=f"give 0 (the {dyn.kind} holds the axis's whole complex stiffness)")
        if not isinstance(self.name, str) or not self.name:
            raise ModelError("mount name must be a non-empty string", field="mount.name")
        if self.static_ratio is not None:
            object.__setattr__(self, "static_ratio", _ratio(self.static_ratio, f"{n}.static_ratio"))
        if self.axes is not None:
            q = _axes(self.axes, f"{n}.axes")
            object.__setattr__(self, "axes", tuple(tuple(float(v) for v in q[:, j]) for j in range(3)))
            derived = tuple(float(v) for v in angles_from_rotation(q))
            if self.angles_deg != (0.0, 0.0, 0.0) and not np.allclose(mount_rotation(self.angles_deg), q,
                                                                        rtol=0, atol=ORTHONORMAL_TOL):
                raise ModelError("angles_deg and axes disagree", field=f"{n}.axes",
                                 hint="give the orientation once: angles_deg or axes")
            object.__setattr__(self, "angles_deg", derived)

    @classmethod
    def plain_many(cls, names, position, rates, angles_deg, viscous, structural, *,
                   between=(GROUND, ENGINE)) -> list:
        """Mounts from ground to the engine with only the six basic fields, from (n, 3) float arrays
        (``between``: every mount's, ``("ground", <the engine's name>)``).

        Each comes out equal to ``Mount(name=..., position=..., ...)``, whose checks (finite values,
        rates and damping >= 0, a non-empty name) run here on the whole arrays at once: 20,000 mounts
        in a few milliseconds rather than 0.5 s.  Where a check fails the mounts are made one by one,
        so the error is exactly the one-by-one error of the first bad mount.
        """
        cols = [np.asarray(a, dtype=float) for a in (position, rates, angles_deg, viscous, structural)]
        n = len(names)
        ok = all(c.shape == (n, 3) for c in cols) and all(type(s) is str and s for s in names)
        if ok:
            with np.errstate(invalid="ignore"):
                ok = bool(np.isfinite(np.concatenate(cols, axis=1)).all()) and all(
                    bool((c >= 0).all()) for c in (cols[1], cols[3], cols[4]))  # rates, viscous, structural
        keys = ("position", "rates", "angles_deg", "viscous", "structural")
        if not ok:
            return [cls(name=nm, between=between, **{k: c[i] for k, c in zip(keys, cols)})
                    for i, nm in enumerate(names)]
        template = cls(position=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), between=between).__dict__
        new = object.__new__
        out = []
        for nm, p, r, a, v, s in zip(names, *(map(tuple, c.tolist()) for c in cols)):
            m = new(cls)
            d = m.__dict__
            d.update(template)
            d["name"], d["position"], d["rates"], d["angles_deg"], d["viscous"], d["structural"] = nm, p, r, a, v, s
            out.append(m)
        return out

    @property
    def has_rotational(self) -> bool:
        """True when a rotational rate or damping is non-zero (:attr:`rotational_rates` and beside it)."""
        zero = _ZERO3  # tuples of floats: one C comparison each (a system of 20,000 mounts asks this per solve)
        return not (self.rotational_rates == zero and self.rotational_viscous == zero
                    and self.rotational_structural == zero)

    @property
    def rotational_tensor(self) -> np.ndarray:
        """(3, 3) N*m/rad: the mount's rotational stiffness ``Q diag(rotational_rates) Q^T`` in reference axes."""
        return self._tensor(self.rotational_rates)

    @property
    def has_dynamic(self) -> bool:
        """True when an axis has a frequency-dependent dynamic stiffness (:attr:`dynamic`)."""
        return any(d is not None for d in self.dynamic)

    @property
    def base(self) -> str:
        """Name of the base side (``"ground"`` or a body)."""
        return self.between[0]

    @property
    def carried(self) -> str:
        """Name of the body the mount carries."""
        return self.between[1]

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3): columns are the P, Q, R axes in reference coordinates (``axes`` when given)."""
        if self.axes is not None:
            return np.array(self.axes).T
        return mount_rotation(self.angles_deg)

    def _tensor(self, diag) -> np.ndarray:
        r = self.rotation
        return r @ np.diag(diag) @ r.T

    @property
    def stiffness_tensor(self) -> np.ndarray:
        """(3, 3) N/m: the mount's translational stiffness in reference axes."""
        return self._tensor(self.rates)

    @property
    def viscous_tensor(self) -> np.ndarray:
        return self._tensor(self.viscous)

    @property
    def structural_tensor(self) -> np.ndarray:
        return self._tensor(self.structural)


@dataclass(frozen=True)
class CradleMount:
    """A cradle mount as ENGSIM's input file holds it (parsed and kept; the
    cradle model itself is not part of the analysis yet).

    ``stiffness`` holds the six numbers of the "Cradle stiffness" row: X, Y, Z
    rates in N/m, then three values the sample file gives as 0 (by analogy with
    the mount stiffness rows, presumably orientation angles in degrees).
    """

    position: tuple
    stiffness: tuple

    def __post_init__(self):
        object.__setattr__(self, "position", _vec(self.position, 3, "cradle.position"))
        object.__setattr__(self, "stiffness", _vec(self.stiffness, 6, "cradle.stiffness"))
        _nonneg(self.stiffness[:3], "cradle.stiffness", "stiffness")


#: Characters a point name may not hold: they separate the parts of a POINT (``BODY:X,Y,Z``) and of an
#: excitation (``force:AXIS@POINT``).
POINT_NAME_FORBIDDEN = (":", ",", "@")


@dataclass(frozen=True)
class NamedPoint:
    """A named point fixed to one body (``[[points]]``): a seat rail, a steering column.

    Parameters
    ----------
    name : str
        Unique among the points, and neither a body nor a mount name nor ``cg`` (in any case); no ``:``,
        ``,`` or ``@`` (:data:`POINT_NAME_FORBIDDEN`).
    body : str
        The body it moves with.
    position : (3,) float, m
        Global position (in the design pose).
    """

    name: str
    body: str
    position: tuple

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise ModelError(f"a point's name must be a non-empty string, got {self.name!r}", field="points.name",
                             hint='e.g. name = "seat_rail"')
        bad = [c for c in POINT_NAME_FORBIDDEN if c in self.name]
        if bad:
            raise ModelError(f"point name {self.name!r} contains {' and '.join(repr(c) for c in bad)}, which "
                             "separate the parts of a point or an excitation", field=f"points.{self.name}.name",
                             hint="use letters, digits, '_', '-' or '.', e.g. seat_rail")
        if self.name.strip().lower() == "cg":
            raise ModelError(f"point name {self.name!r} is reserved (cg is a body's C.G.)",
                             field=f"points.{self.name}.name", hint="give the point another name")
        if not isinstance(self.body, str) or not self.body:
            raise ModelError(f"point {self.name!r}: body must be a body name, got {self.body!r}",
                             field=f"points.{self.name}.body")
        try:
            pos = np.asarray(self.position, dtype=float)
        except (TypeError, ValueError):
            pos = np.zeros(0)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ModelError(f"point {self.name!r}: position must be 3 finite numbers, got {self.position!r}",
                             field=f"points.{self.name}.position", hint="position = [x, y, z], global")
        object.__setattr__(self, "position", tuple(float(v) for v in pos))

    @property
    def position_array(self) -> np.ndarray:
        return np.array(self.position)


@dataclass(frozen=True)
class EngineSystem:
    """Rigid bodies on elastic mounts: the engine, optionally further bodies
    (a cradle or subframe, ...), and mounts between two bodies or a body and ground.

    Parameters
    ----------
    body : RigidBody
        The engine (the first body; its name is usually ``"engine"``).
    mounts : sequence of Mount
        A mount's default ``between``, ``("ground", "engine")``, follows the engine's name: with no
        body called ``"engine"`` it is ``("ground", body.name)``.
    gravity : float, m/s^2
        Used for weight <-> mass and for the static deflection (ENGSIM: 9.8).
    title : str
    cradle : sequence of CradleMount
        Cradle data of a legacy file, kept for the round trip but not modelled
        (the format has no cradle mass).
    bodies : sequence of RigidBody
        Further bodies, after the engine.  The system's DOF are the six of
        each body in the order of :attr:`all_bodies`.
    load_cases : sequence of LoadCase
        Named operating points (``[[load_cases]]``), unique names; :meth:`load_case`.
    static_ratio : float, optional
        The file's dynamic/static stiffness ratio (top-level ``static_ratio``);
        None: a command's ``--ratio`` (default 1.4). See :meth:`static_ratios`.
    up : (3,) float, unit
        The upward direction in the file's coordinates (default Z, ENGSIM's
        frame); gravity acts along ``-up`` (static deflection, MuJoCo, pictures).
    crank_axis : (3,) float, unit
        The crankshaft direction in the file's coordinates (default Y, ENGSIM's
        frame): the torque of the torque roll axis and the eTRA is about it.
        Both are normalized when within :data:`AXIS_TOL` of unit length (with an InputWarning beyond
        :data:`UNIT_TOL`).
    preload_stiffness : (6n, 6n) float, optional
        A stiffness added to the mounts' assembled K (N/m, N/rad, N*m/rad; may be
        non-symmetric): the preload's geometric stiffness of a linear model taken
        at an operating point (:func:`engsim.analysis.operating_point.tangent_system`).
        Not a mount property: it stays as it is when mounts or bodies change, and
        input files do not carry it (None: none, the linear model of today).
    preload_forces : (m, 3) float, N, optional
        Each mount's static force at that operating point (global axes, the sign of
        ``rates x deflection``), held with ``preload_stiffness``: a motion that turns a
        mount's base body turns this force with it, which the mount forces of modes and
        of the forced response include (``dphi_base x F0``; zero for mounts on ground).
    points : sequence of NamedPoint
        Named response points (``[[points]]``), each on a body; unique names that are neither a body's nor
        a mount's.  Reported by the forced response, the transient and the report; a name works wherever a
        point does (:func:`engsim.analysis.frf.parse_point`).

    Notes
    -----
    The analysis runs in the file's own coordinates, whatever frame they are
    (ENGSIM's, ISO 8855, SAE J670, a powertrain frame): every result is in them.
    """

    body: RigidBody
    mounts: tuple
    gravity: float = STANDARD_GRAVITY_ENGSIM
    title: str = ""
    cradle: tuple = field(default=())
    bodies: tuple = field(default=())
    load_cases: tuple = field(default=())
    static_ratio: Optional[float] = None
    up: tuple = (0.0, 0.0, 1.0)
    crank_axis: tuple = (0.0, 1.0, 0.0)
    preload_stiffness: Optional[tuple] = field(default=None, repr=False)
    preload_forces: Optional[tuple] = field(default=None, repr=False)
    points: tuple = field(default=())

    def __post_init__(self):
        if not isinstance(self.body, RigidBody):
            raise ModelError("body must be a RigidBody", field="body")
        bodies = tuple(self.bodies)
        for i, b in enumerate(bodies):
            if not isinstance(b, RigidBody):
                raise ModelError("expected a RigidBody", field=f"bodies[{i}]")
        object.__setattr__(self, "bodies", bodies)
        bnames = [b.name for b in (self.body,) + bodies]
        dupb = sorted(n for n, c in Counter(bnames).items() if c > 1)
        if dupb:
            raise ModelError(f"duplicate body names {dupb}", field="bodies", hint="give each body a unique name")
        mounts = tuple(self.mounts)
        if not mounts:
            raise ModelError("no mounts", field="mounts", hint="give at least one mount")
        for i, m in enumerate(mounts):
            if not isinstance(m, Mount):
                raise ModelError("expected a Mount", field=f"mounts[{i}]")
        names = [m.name for m in mounts]
        dup = {n for n, c in Counter(names).items() if c > 1}  # linear: 20,000 mounts read in well under 1 s
        if dup:
            raise ModelError(f"duplicate mount names {sorted(dup)}", field="mounts",
                             hint="give each mount a unique name")
        known = set(bnames)
        if ENGINE not in known and any(m.between == (GROUND, ENGINE) for m in mounts):
            # Mount's default between is ("ground", "engine"): with the engine renamed it means the engine
            mounts = tuple(replace(m, between=(GROUND, self.body.name)) if m.between == (GROUND, ENGINE) else m
                           for m in mounts)
        for m in mounts:
            for side in m.between:
                if side != GROUND and side not in known:
                    raise ModelError(f"unknown body {side!r} in between = {list(m.between)}",
                                     field=f"{m.name}.between",
                                     hint=f"bodies are {', '.join(bnames)} (and ground)")
        used = {s for m in mounts for s in m.between}
        for b in bnames:
            if b not in used:
                raise ModelError(f"body {b!r} has no mount", field="mounts",
                                 hint=f"add a mount with between = [..., {b!r}] or remove the body")
        object.__setattr__(self, "mounts", mounts)
        object.__setattr__(self, "cradle", tuple(self.cradle))
        g = self.gravity
        if not (isinstance(g, (int, float)) and math.isfinite(g) and g > 0):
            raise ModelError(f"gravity must be positive, got {g!r}", field="gravity")
        object.__setattr__(self, "gravity", float(g))
        cases = tuple(self.load_cases)
        for i, c in enumerate(cases):
            if not isinstance(c, LoadCase):
                raise ModelError("expected a LoadCase", field=f"load_cases[{i}]")
        dupc = sorted(n for n, c in Counter(c.name for c in cases).items() if c > 1)
        if dupc:
            raise ModelError(f"duplicate load case names {dupc}", field="load_cases",
                             hint="give each load case a unique name")
        object.__setattr__(self, "load_cases", cases)
        if self.static_ratio is not None:
            object.__setattr__(self, "static_ratio", _ratio(self.static_ratio, "static_ratio"))
        object.__setattr__(self, "up", unit_vector(self.up, "up"))
        object.__setattr__(self, "crank_axis", unit_vector(self.crank_axis, "crank_axis"))
        if self.preload_stiffness is not None:
            kp = np.asarray(self.preload_stiffness, dtype=float)
            nd = 6 * (1 + len(bodies))
            if kp.shape != (nd, nd) or not np.all(np.isfinite(kp)):
                raise ModelError(f"preload_stiffness must be a finite {nd} x {nd} matrix (6 DOF per body), "
                                 f"got shape {kp.shape}", field="preload_stiffness")
            object.__setattr__(self, "preload_stiffness", tuple(tuple(float(v) for v in row) for row in kp))
        if self.preload_forces is not None:
            fp = np.asarray(self.preload_forces, dtype=float)
            if fp.shape != (len(mounts), 3) or not np.all(np.isfinite(fp)):
                raise ModelError(f"preload_forces must be finite, 3 per mount ({len(mounts)} x 3), got shape "
                                 f"{fp.shape}", field="preload_forces")
            object.__setattr__(self, "preload_forces", tuple(tuple(float(v) for v in row) for row in fp))
        object.__setattr__(self, "points", _check_points(self.points, bnames, names))

    @property
    def preload_stiffness_array(self) -> Optional[np.ndarray]:
        """(6n, 6n) the :attr:`preload_stiffness`, or None."""
        return None if self.preload_stiffness is None else np.array(self.preload_stiffness)

    @property
    def up_array(self) -> np.ndarray:
        """(3,) the unit upward direction (gravity acts along its negative)."""
        return np.array(self.up)

    @property
    def crank_axis_array(self) -> np.ndarray:
        """(3,) the unit crankshaft direction."""
        return np.array(self.crank_axis)

    @property
    def all_bodies(self) -> tuple:
        """Every body, the engine first: the order of the DOF blocks."""
        return (self.body,) + self.bodies

    @property
    def n_bodies(self) -> int:
        return 1 + len(self.bodies)

    @property
    def n_dof(self) -> int:
        """The number of free DOF (``len(dof_names)``; 6n when every body has six)."""
        return int(self.free_index.size)

    @property
    def n_coordinates(self) -> int:
        """6n: the coordinate layout of per-body 6-vectors (body after body, :data:`DOF_NAMES` order)."""
        return 6 * self.n_bodies

    @property
    def is_reduced(self) -> bool:
        """True when a body has fewer than six DOF."""
        return any(b.is_reduced for b in self.all_bodies)

    @property
    def free_index(self) -> np.ndarray:
        """(nf,) int: the free DOF's positions in the 6n coordinate layout."""
        return np.flatnonzero(np.concatenate([b.free_mask for b in self.all_bodies]))

    def expand(self, x) -> np.ndarray:
        """(..., nf) -> (..., 6n): free-DOF values in the coordinate layout, the held entries exactly 0."""
        x = np.asarray(x)
        if not self.is_reduced:
            return x
        out = np.zeros(x.shape[:-1] + (self.n_coordinates,), dtype=x.dtype)
        out[..., self.free_index] = x
        return out

    def restrict(self, v) -> np.ndarray:
        """(..., 6n) -> (..., nf): the free entries (a load vector's generalized forces, S^T f)."""
        v = np.asarray(v)
        return v if not self.is_reduced else v[..., self.free_index]

    @property
    def body_names(self) -> tuple:
        return tuple(b.name for b in self.all_bodies)

    def body_index(self, name: str) -> int:
        """Index of body ``name`` in :attr:`all_bodies`; -1 for ground."""
        if name == GROUND:
            return -1
        try:
            return self.body_names.index(name)
        except ValueError:
            raise ModelError(f"unknown body {name!r}", field="body",
                             hint=f"bodies are {', '.join(self.body_names)}") from None

    def get_body(self, name: str) -> RigidBody:
        i = self.body_index(name)
        if i < 0:
            raise ModelError("ground is not a body", field="body", hint=f"bodies are {', '.join(self.body_names)}")
        return self.all_bodies[i]

    @property
    def dof_names(self) -> tuple:
        """(nf,) ``engine.X ... cradle.THETAZ``: the free DOF, engine first, each body in DOF order."""
        names = dof_names(self.body_names)
        return names if not self.is_reduced else tuple(names[i] for i in self.free_index)

    @property
    def topology(self) -> tuple:
        """((base index, carried index) per mount); -1 is ground."""
        index = {name: i for i, name in enumerate(self.body_names)}
        index[GROUND] = -1
        return tuple((index[m.base], index[m.carried]) for m in self.mounts)

    @property
    def point_names(self) -> tuple:
        """The names of :attr:`points`, in order."""
        return tuple(p.name for p in self.points)

    def named_point(self, name: str) -> Optional[NamedPoint]:
        """The point called ``name`` (None if there is none)."""
        return next((p for p in self.points if p.name == name), None)

    @property
    def n_mounts(self) -> int:
        return len(self.mounts)

    @property
    def weight(self) -> float:
        """N: the engine's weight."""
        return self.body.mass * self.gravity

    @property
    def total_mass(self) -> float:
        """kg: all bodies."""
        return sum(b.mass for b in self.all_bodies)

    @property
    def load_case_names(self) -> tuple:
        return tuple(c.name for c in self.load_cases)

    def load_case(self, name: str) -> LoadCase:
        """The load case called ``name``; ModelError naming the known cases otherwise."""
        for c in self.load_cases:
            if c.name == name:
                return c
        known = ", ".join(self.load_case_names) or "none (add [[load_cases]] tables to the input)"
        raise ModelError(f"unknown load case {name!r}", field="case", hint=f"known load cases: {known}")

    def static_ratios(self, default: float = DEFAULT_STATIC_RATIO, *,
                      override: Optional[float] = None) -> np.ndarray:
        """(n_mounts,) the dynamic/static stiffness ratio of each mount.

        Precedence: the mount's own ``static_ratio`` (a supplier's figure for
        that mount is never overridden), else ``override`` (a command's
        explicit ``--ratio``, which replaces the file's default), else the
        system's (the file's top-level ``static_ratio``), else ``default``
        (ENGSIM's 1.4).  A mount given by ``static_rates`` has its ratio
        pinned by the reader, so its static rates stay what the file says.
        """
        r = default if self.static_ratio is None else self.static_ratio
        if override is not None:
            r = _ratio(override, "ratio")
        return np.array([r if m.static_ratio is None else m.static_ratio for m in self.mounts], dtype=float)

    @property
    def has_curves(self) -> bool:
        return any(c is not None for m in self.mounts for c in m.curves)

    @property
    def has_dynamic(self) -> bool:
        """True when a mount axis has a frequency-dependent dynamic stiffness (issue 12)."""
        return any(m.has_dynamic for m in self.mounts)

    @property
    def has_rotational(self) -> bool:
        """True when a mount has a non-zero rotational rate or damping (:attr:`Mount.has_rotational`)."""
        return any(m.has_rotational for m in self.mounts)

    def mount_offsets(self) -> np.ndarray:
        """(n, 3) m: mount positions relative to the engine C.G. (ENGSIM's LOCAL)."""
        return np.array([m.position for m in self.mounts]) - self.body.cg_array


def require_full(system: EngineSystem, what: str) -> None:
    """ModelError (one line) when ``system`` has a body with fewer than six DOF: ``what`` does not handle it."""
    if system.is_reduced:
        body = next(b for b in system.all_bodies if b.is_reduced)
        raise ModelError(f"{what} does not handle bodies with fewer than six DOF yet (body {body.name!r} has "
                         f"dofs = {list(body.dofs)})", field=f"{body.name}.dofs",
                         hint="give the body all six DOF (remove dofs) for this command")


def _check_points(points, body_names, mount_names) -> tuple:
    """``points`` as a tuple of :class:`NamedPoint`, each name unique and neither a body's nor a mount's, each
    on a known body."""
    pts = tuple(points)
    seen, bodies, mounts = set(), set(body_names), set(mount_names)
    for i, p in enumerate(pts):
        if not isinstance(p, NamedPoint):
            raise ModelError("expected a NamedPoint", field=f"points[{i}]")
        if p.name in seen:
            raise ModelError(f"duplicate point name {p.name!r}", field=f"points[{i}].name",
                             hint="give each point a unique name")
        seen.add(p.name)
        for kind, names in (("body", bodies), ("mount", mounts)):
            if p.name in names:
                raise ModelError(f"point name {p.name!r} is also a {kind} name", field=f"points[{i}].name",
                                 hint=f"rename the point (a {kind}'s name already names a point: its "
                                      + ("C.G." if kind == "body" else "position") + ")")
        if p.body not in bodies:
            raise ModelError(f"point {p.name!r}: unknown body {p.body!r}", field=f"points[{i}].body",
                             hint=f"bodies are {', '.join(body_names)}")
    return pts
