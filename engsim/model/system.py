"""The engine/mounts model: frozen, validated dataclasses, SI units.

Vocabulary (fixed):

- *reference axes*: parallel to the global (vehicle) axes, origin at the C.G.;
  Y along the crankshaft toward the front, Z up, X to the rear.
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
from collections import Counter
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from engsim.errors import ModelError
from engsim.model.orientation import mount_rotation

__all__ = ["RigidBody", "Mount", "CradleMount", "EngineSystem", "DOF_NAMES", "GROUND",
           "STANDARD_GRAVITY_ENGSIM"]

#: The six DOF of one body, in order (ENGSIM's names).  A system of n bodies
#: has 6n DOF, body after body: ``engine.X ... engine.THETAZ, cradle.X ...``.
DOF_NAMES = ("X", "Y", "Z", "THETAX", "THETAY", "THETAZ")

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


#: Integers that a float holds exactly.
_EXACT_INT = 2 ** 53

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")


def _vec(value, n, name):
    if type(value) in (tuple, list) and len(value) == n and all(
            type(v) is float or (type(v) is int and -_EXACT_INT <= v <= _EXACT_INT) for v in value):
        values = tuple(float(v) for v in value)  # the readers' numbers: numpy's conversion is 10x slower
        if all(math.isfinite(v) for v in values):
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
    """

    mass: float
    inertia: tuple
    cg: tuple = (0.0, 0.0, 0.0)
    principal_angles_deg: Optional[tuple] = None
    name: str = ENGINE

    def __post_init__(self):
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name) or self.name == GROUND:
            raise ModelError(f"body name must be a word (letters, digits, _ or -) other than 'ground', got {self.name!r}",
                             field="body.name", hint="name bodies like engine, cradle, subframe")
        b = "body" if self.name == ENGINE else self.name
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
        eig = np.linalg.eigvalsh(inertia)
        if eig.min() <= 0:
            raise ModelError(f"inertia matrix is not positive definite (eigenvalues {np.round(eig, 6).tolist()})",
                             field=f"{b}.inertia",
                             hint="check the signs of the products of inertia and the moments")
        a, b_, c = eig
        if c - a - b_ > TRIANGLE_RTOL * c:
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
    def cg_array(self) -> np.ndarray:
        return np.array(self.cg)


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
    """

    position: tuple
    rates: tuple
    angles_deg: tuple = (0.0, 0.0, 0.0)
    viscous: tuple = (0.0, 0.0, 0.0)
    structural: tuple = (0.0, 0.0, 0.0)
    name: str = "mount"
    between: tuple = (GROUND, ENGINE)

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
        if not isinstance(self.name, str) or not self.name:
            raise ModelError("mount name must be a non-empty string", field="mount.name")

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
        """(3, 3): columns are the P, Q, R axes in reference coordinates."""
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


@dataclass(frozen=True)
class EngineSystem:
    """Rigid bodies on elastic mounts: the engine, optionally further bodies
    (a cradle or subframe, ...), and mounts between two bodies or a body and ground.

    Parameters
    ----------
    body : RigidBody
        The engine (the first body; its name is usually ``"engine"``).
    mounts : sequence of Mount
    gravity : float, m/s^2
        Used for weight <-> mass and for the static deflection (ENGSIM: 9.8).
    title : str
    cradle : sequence of CradleMount
        Cradle data of a legacy file, kept for the round trip but not modelled
        (the format has no cradle mass).
    bodies : sequence of RigidBody
        Further bodies, after the engine.  The system's DOF are the six of
        each body in the order of :attr:`all_bodies`.
    """

    body: RigidBody
    mounts: tuple
    gravity: float = STANDARD_GRAVITY_ENGSIM
    title: str = ""
    cradle: tuple = field(default=())
    bodies: tuple = field(default=())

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

    @property
    def all_bodies(self) -> tuple:
        """Every body, the engine first: the order of the DOF blocks."""
        return (self.body,) + self.bodies

    @property
    def n_bodies(self) -> int:
        return 1 + len(self.bodies)

    @property
    def n_dof(self) -> int:
        return 6 * self.n_bodies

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
        """(6n,) ``engine.X ... cradle.THETAZ``."""
        return tuple(f"{b}.{d}" for b in self.body_names for d in DOF_NAMES)

    @property
    def topology(self) -> tuple:
        """((base index, carried index) per mount); -1 is ground."""
        index = {name: i for i, name in enumerate(self.body_names)}
        index[GROUND] = -1
        return tuple((index[m.base], index[m.carried]) for m in self.mounts)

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

    def mount_offsets(self) -> np.ndarray:
        """(n, 3) m: mount positions relative to the engine C.G. (ENGSIM's LOCAL)."""
        return np.array([m.position for m in self.mounts]) - self.body.cg_array
