"""Damped forced response (thesis chapter 3, Eq. 13-21): complex modes, FRF,
transmitted mount forces, force into the ground, idle-shake excitation.
numpy/scipy only.  Any number of bodies: the DOF are those of
:mod:`engsim.analysis.linear`, body after body (6n).

Damping model: viscous ``[C]`` and structural ``[D]``; the harmonic response
to ``F e^{i w t}`` solves ``(K + i D/pi + i w C - w^2 M) X = F`` (Eq. 5 with
``x = X e^{i w t}``: the structural term ``D/(pi w) dx/dt`` becomes the
frequency-independent complex stiffness ``i D / pi``; the loss factor of a
mount direction in the ``k (1 + i eta)`` convention is ``eta = d / (pi k)``).
K includes a model's ``preload_stiffness`` where it has one (a model at an
operating point, ``--case``: the preload's geometric stiffness, non-symmetric
in general; the modal method then takes the left eigenvectors too).

Two methods, which agree to round-off:

- ``"direct"``: a complex 6n x 6n solve per frequency;
- ``"modal"``: superposition of the 12n complex modes of the first-order
  problem ``Mz dz/dt + Kz z = Fz`` (Eq. 13-14), ``Mz = [[0, M], [M, C]]``,
  ``Kz = [[-M, 0], [0, K + i D/pi]]``, both complex symmetric, so the modes are
  orthogonal under the plain transpose: ``P_i = B_i^T Fz / (m_i (i w - lambda_i))``
  (Eq. 21) with ``m_i = B_i^T Mz B_i``.

Each mount transmits ``(k + i d/pi + i w c) u_rel`` to its base side, where
``u_rel`` is the motion of its carried-side attachment point relative to the
base side (:func:`engsim.analysis.linear.mount_transform`); the force into
the ground is the sum over the mounts whose base is ground.

Frequency-dependent mounts (``Mount.dynamic``: tables, hydraulic and Maxwell models, issue 12):
``K*(w)`` is assembled at every frequency from each model's ``k*(f)`` and solved directly
(:func:`engsim.analysis.dynamic_stiffness.direct_response`; a modelled axis's force is the force on
the BASE, which differs from the carried side's by a fluid mass's inertia).  ``method="modal"`` is
refused for them: the complex-mode path needs frequency-independent matrices.

Points (``--point``, and where a force acts), global coordinates in m:

- ``cg``: the engine's C.G.; ``X,Y,Z``: a point on the engine;
- ``MOUNT`` (a mount name): the mount's position, on the body it carries;
- ``BODY`` (a body name): that body's C.G.;
- ``BODY:X,Y,Z``: a point on BODY; ``BODY:MOUNT``: a mount's position on
  BODY (either of the mount's two sides, e.g. ``cradle:mount1``); ``BODY:cg``;
- ``NAME``: a named point of the input (``[[points]]``, :attr:`EngineSystem.points`) on its body;
  :func:`named_points` gives them all (``engsim frf`` reports every one).

Excitations (unit loads):

- ``torque:AXIS`` about the engine's C.G.; ``torque:AXIS@BODY`` about BODY's;
- ``force:AXIS`` at the engine's C.G.; ``force:AXIS@POINT`` at a point as above,
  e.g. ``force:z@1.9,-0.2,0.41``, ``force:x@mount3``, ``force:z@cradle:1.7,0,0.4``.

AXIS is ``x``, ``y``, ``z``, ``a,b,c`` (normalized) or ``crank``: the system's
``crank_axis`` (ENGSIM's Y unless the input says otherwise; ``torque:crank``
is the default excitation of ``engsim frf``).

Base inputs (road input, :class:`BaseInput`): ``base:MOUNT[:AXIS]``, the base of a
mount whose base is ground moves by a unit displacement ``u`` along the mount's
``compression`` axis (or ``lateral``, ``fore_aft``), positive along it; the
response is per metre of base motion.  With the mount's complex stiffness tensor
``k*_j(w) = k + i d/pi + i w c`` (reference axes) and ``e`` the axis direction, the
load on the system is ``G_j^T k*_j e u`` and the mount transmits
``k*_j (G_j x - e u)`` to its base.  A modelled axis (``Mount.dynamic``) uses its
two-port: the load ``-k12 g_C s_B`` and the force on the base ``-(k12 s_C + k22 s_B)``
with ``s_B = a . e u`` (:mod:`engsim.analysis.dynamic_stiffness`; ``k12 = -k*``,
``k22 = k*`` for a table or a Maxwell element, the tensor form above).  Each base
input has a ``gain`` G and a ``delay`` tau (s): its response factor is
``G exp(-i w tau)`` (a rear wheel at wheelbase / speed; ``G = -1`` anti-phase).

Several inputs (a list given to :func:`frequency_response`) act together: the
response is their superposition.  They are all loads (forces and torques, per
unit load) or all base inputs (per metre): the two cannot be mixed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from engsim.analysis import linear, properties
from engsim.errors import ModelError, OptionError
from engsim.model.system import AXIS_NAMES, GROUND, EngineSystem

__all__ = ["Point", "Excitation", "BaseInput", "parse_excitation", "parse_base_input", "with_gains", "parse_point",
           "parse_axis", "FrequencyResponse",
           "frequency_response", "frequency_grid", "damped_modes", "IdleShake", "idle_shake",
           "firing_frequency_hz", "DampedModes", "response_bytes", "check_response_size", "ISOLATION_RATIO",
           "DAMPING_MODELS", "MAX_FREQUENCY_HZ", "MAX_RESPONSE_BYTES", "AXIS_LENGTH_RANGE", "MAX_RPM",
           "MAX_CYLINDERS", "MAX_HARMONICS", "MAX_TORQUE_AMPLITUDE", "named_points", "with_named_points",
           "mount_moments", "peak_over_cycle"]

#: Classic isolation rule: transmissibility < 1 only above sqrt(2) times a natural frequency.
ISOLATION_RATIO = float(np.sqrt(2.0))
DAMPING_MODELS = linear.DAMPING_MODELS
#: Highest frequency a response may be asked at, Hz: three orders of magnitude
#: above the rigid-body modes of any body on rubber mounts (they lie below
#: about 1 kHz), and far below where omega^2 M would leave double precision.
MAX_FREQUENCY_HZ = 1e6
#: Largest forced response one request may allocate, bytes (the complex
#: dynamic stiffness, responses and mount forces of every frequency):
#: 2 GiB, a quarter of the smallest machine engsim runs on.
MAX_RESPONSE_BYTES = 2 * 1024 ** 3
#: Length of an ``a,b,c`` direction before it is normalized: below 1e-100 or
#: above 1e100 its squared length under- or overflows double precision
#: (1e-200 squared is 0), so such a direction is refused, not guessed.
AXIS_LENGTH_RANGE = (1e-100, 1e100)
#: Idle-shake request ranges: engine speed (rpm; no piston engine turns
#: 100,000 rpm), cylinders, harmonics of the firing frequency, and the torque
#: amplitude (N*m; 1e9 N*m is a thousand times a ship's diesel).
MAX_RPM = 1e5
MAX_CYLINDERS = 64
MAX_HARMONICS = 100
MAX_TORQUE_AMPLITUDE = 1e9
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
_CG = ("cg", "c.g.")


def peak_over_cycle(f) -> np.ndarray:
    """The largest magnitude over a cycle of the vectors ``Re(F exp(i w t))`` of complex amplitudes ``f`` (the
    last axis, 3): the ellipse's semi-major axis ``sqrt((|F|^2 + |F . F|) / 2)``, whatever the axes (the plain
    dot product is invariant under a rotation); N for forces, N*m for moments."""
    f = np.asarray(f)
    return np.sqrt(0.5 * (np.sum(np.abs(f) ** 2, axis=-1) + np.abs(np.sum(f * f, axis=-1))))


def parse_axis(text: str, what: str = "axis", *, crank: bool = False) -> np.ndarray:
    """Unit vector of ``"x"``, ``"y"``, ``"z"`` or ``"a,b,c"``; ``what`` names it in errors; ``crank``: the
    caller also accepts ``crank`` (the system's crank axis), so the message lists it."""
    t = text.strip().lower()
    if t in _AXES:
        return np.array(_AXES[t])
    try:
        v = np.array([float(s) for s in t.split(",")])
    except ValueError:
        v = np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.any(v):
        also = ", crank (the crank axis)" if crank else ""
        raise OptionError(f"{what}: expected x, y, z{also} or three numbers 'a,b,c' (not all zero), got {text!r}")
    big = float(np.abs(v).max())
    length = big * float(np.linalg.norm(v / big))  # scaled: no under- or overflow on the way
    lo, hi = AXIS_LENGTH_RANGE
    if not lo <= length <= hi:
        raise OptionError(f"{what}: the direction 'a,b,c' must have a length in {lo:g}..{hi:g} (it is normalized), "
                          f"got {length:.3g}; give e.g. 1,0,0")
    return v / big / np.linalg.norm(v / big)


class Point(NamedTuple):
    """A point on one body: ``label``, global ``position`` (3,) in m, and the ``body`` (name) it moves with."""

    label: str
    position: np.ndarray
    body: str


def _xyz(text):
    try:
        p = np.array([float(s) for s in text.split(",")])
    except ValueError:
        return None
    return p if p.shape == (3,) and np.all(np.isfinite(p)) else None


def _point_names(system):
    names = ["cg"] + [m.name for m in system.mounts]
    if system.n_bodies > 1:
        names += list(system.body_names)
    names += list(system.point_names)
    return ", ".join(names)


def named_points(system: EngineSystem) -> list:
    """The :class:`Point` of every named point of ``system`` (:attr:`EngineSystem.points`), in order."""
    return [Point(p.name, p.position_array, p.body) for p in system.points]


def with_named_points(system: EngineSystem, points=()) -> list:
    """Every named point of ``system`` first, then ``points`` (:class:`Point`) less those that are a named
    point again (``--point NAME``): the points a report lists, each once."""
    out = named_points(system)
    names = set(system.point_names)
    return out + [p for p in points if not (isinstance(p, Point) and p.label in names)]


def _unknown_point(text, system, why=""):
    forms = "X,Y,Z in meters (global, a point on the engine)"
    if system.n_bodies > 1:
        forms += ", BODY:X,Y,Z, BODY:MOUNT"
    raise OptionError(f"unknown point {text!r}{why}: give {forms} or one of {_point_names(system)}")


def _on_body(text, body, rest, system):
    """``BODY:REST``: REST is ``cg``, X,Y,Z or a mount attached to BODY."""
    b = system.get_body(body)
    if rest.lower() in _CG:
        return Point(text, np.array(b.cg), body)
    for m in system.mounts:
        if m.name == rest:
            if body not in m.between:
                raise OptionError(f"point {text!r}: mount {m.name} joins {m.base} and {m.carried}, not {body}")
            return Point(text, np.array(m.position), body)
    p = _xyz(rest)
    if p is None:
        _unknown_point(text, system, f" (after '{body}:')")
    return Point(text, p, body)


def parse_point(text: str, system: EngineSystem) -> Point:
    """:class:`Point` ``(label, global position (3,), body)`` of a point written as in the module docstring."""
    t = (text or "").strip()
    engine = system.body.name
    if t.lower() in _CG:
        return Point("cg", np.array(system.body.cg), engine)
    named = system.named_point(t)  # never a body or mount name (EngineSystem checks)
    if named is not None:
        return Point(named.name, named.position_array, named.body)
    mount = next((m for m in system.mounts if m.name == t), None)
    if t in system.body_names:
        if mount is not None:
            raise OptionError(f"point {t!r} names both a body and a mount: write {t}:cg for the body's C.G. "
                              f"or {mount.carried}:{t} for the mount")
        return Point(t, np.array(system.get_body(t).cg), t)
    if mount is not None:
        return Point(mount.name, np.array(mount.position), mount.carried)
    if ":" in t:
        body, rest = (s.strip() for s in t.split(":", 1))
        if body not in system.body_names:
            _unknown_point(t, system, f" (no body {body!r}; bodies are {', '.join(system.body_names)})")
        return _on_body(t, body, rest, system)
    p = _xyz(t)
    if p is None:
        _unknown_point(t, system)
    return Point(t, p, engine)


@dataclass(frozen=True)
class Excitation:
    """A unit harmonic load.

    Attributes
    ----------
    vector : (6n,) float
        Generalized force on the system's DOF (forces and moments about each
        body's C.G., body after body).  A (6,) vector given for a system of
        several bodies is a load on the engine.
    label : str
    body : str
        The body the load acts on.
    form : str
        ``"force"`` or ``"torque"`` (from :func:`parse_excitation`), ``"load"`` for any other vector,
        ``"combined"`` for the sum of several (:func:`frequency_response`'s ``excitation`` of a list).
    axis : str
        The direction as written (``"z"``, ``"0,1,0"``); empty where none.
    """

    vector: np.ndarray
    label: str
    body: str = "engine"
    form: str = "load"
    axis: str = ""
    gain = 1.0
    delay = 0.0

    def on(self, system: EngineSystem) -> np.ndarray:
        """(6n,) the generalized force for ``system`` (a (6,) vector pads to a load on the engine)."""
        try:
            v = np.asarray(self.vector, float)
        except (TypeError, ValueError):
            v = np.zeros(0)
        if not np.all(np.isfinite(v)):
            raise OptionError(f"excitation {self.label!r}: the load has a non-finite entry")
        if v.shape == (system.n_coordinates,):
            return system.restrict(v)  # a reduced system's load: the free DOF's entries (held ones: guides)
        if v.shape == (6,):
            return system.restrict(np.concatenate([v, np.zeros(system.n_coordinates - 6)]))
        raise OptionError(f"excitation {self.label!r}: expected {system.n_coordinates} generalized forces "
                          f"(6 per body) or 6 (a load on the engine), got shape {v.shape}")

    @property
    def wrench(self) -> np.ndarray:
        """(6,) force and moment (about the C.G.) on the loaded body, the first body with a load."""
        v = np.asarray(self.vector, float).reshape(-1, 6)
        loaded = np.flatnonzero(np.any(v != 0, axis=1))
        return v[loaded[0] if loaded.size else 0].copy()


@dataclass(frozen=True)
class BaseInput:
    """A unit harmonic displacement of the base of a ground-based mount (module docstring), per metre.

    Attributes
    ----------
    mount : str
        The mount whose base moves (its base must be ground).
    axis : str
        ``"compression"``, ``"lateral"`` or ``"fore_aft"``: the mount axis the base moves along, positive
        along it.
    gain : float
        Scale of this input (``-1``: anti-phase).
    delay : float
        Delay, s: the input's response factor is ``gain * exp(-i w delay)``.
    body : str
        The body the mount carries (set by :func:`parse_base_input`; informative).
    """

    mount: str
    axis: str = "compression"
    gain: float = 1.0
    delay: float = 0.0
    body: str = ""
    form = "base"

    @property
    def label(self) -> str:
        out = f"unit base displacement along {self.axis} at {self.mount}"
        if self.gain != 1.0:
            out += f", gain {self.gain:g}"
        if self.delay != 0.0:
            out += f", delay {self.delay:g} s"
        return out

    def factor(self, omega) -> np.ndarray:
        """(nf,) complex: ``gain * exp(-i w delay)``."""
        return self.gain * np.exp(-1j * np.asarray(omega, float) * self.delay)

    def check(self, system: EngineSystem) -> int:
        """The mount's index; OptionError for an unknown mount or axis, a mount on a body, a bad gain/delay."""
        names = [m.name for m in system.mounts]
        if self.mount not in names:
            raise OptionError(f"base input {self.mount!r}: unknown mount; mounts are {', '.join(names)}")
        j = names.index(self.mount)
        mt = system.mounts[j]
        if mt.base != GROUND:
            grounded = [m.name for m in system.mounts if m.base == GROUND]
            raise OptionError(f"base input {self.mount!r}: its base is the body {mt.base!r}, not ground; a base input "
                              "moves a ground-based mount's base" + (f" ({', '.join(grounded)})" if grounded else ""))
        if self.axis not in AXIS_NAMES:
            raise OptionError(f"base input {self.mount!r}: axis {self.axis!r}; the axes are {', '.join(AXIS_NAMES)}")
        for what, v in (("gain", self.gain), ("delay", self.delay)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v):
                raise OptionError(f"base input {self.mount!r}: {what} must be a finite number, got {v!r}")
        return j


def parse_base_input(text: str, system: EngineSystem) -> BaseInput:
    """Parse ``base:MOUNT[:AXIS]`` (AXIS ``compression`` (default), ``lateral`` or ``fore_aft``)."""
    m = re.fullmatch(r"\s*base\s*:\s*([^:]+?)\s*(?::\s*(.*?))?\s*", text or "")
    if not m or not m.group(1):
        raise OptionError(f"excitation {text!r}: expected base:MOUNT or base:MOUNT:AXIS (AXIS "
                          f"{', '.join(AXIS_NAMES)}), e.g. base:mount1")
    mount, axis = m.group(1), (m.group(2) if m.group(2) is not None else "compression")
    axis = axis.lower().replace("-", "_")
    names = [mt.name for mt in system.mounts]
    inp = BaseInput(mount, axis, body=system.mounts[names.index(mount)].carried if mount in names else "")
    try:
        inp.check(system)
    except OptionError as e:
        raise OptionError(f"excitation {text!r}: {str(e).split(': ', 1)[1]}") from None
    return inp


def with_gains(inputs, system: EngineSystem, *, gains=None, delays=None) -> tuple:
    """``inputs`` with ``gains`` and ``delays`` (``{mount name: value}``) applied to the base inputs of those
    mounts; OptionError naming a mount that is not a base input."""
    import dataclasses
    inputs = tuple(inputs)
    moving = {i.mount for i in inputs if isinstance(i, BaseInput)}
    for what, table in (("gain", gains or {}), ("delay", delays or {})):
        for name in table:
            if name not in moving:
                raise OptionError(f"{what} {name!r}: not a base input; the base inputs are "
                                  + (", ".join(sorted(moving)) if moving else "none"))
    out = []
    for i in inputs:
        if isinstance(i, BaseInput):
            i = dataclasses.replace(i, gain=float((gains or {}).get(i.mount, i.gain)),
                                    delay=float((delays or {}).get(i.mount, i.delay)))
            i.check(system)
        out.append(i)
    return tuple(out)


def parse_excitation(text: str, system: EngineSystem):
    """Parse ``torque:AXIS[@BODY]`` or ``force:AXIS[@POINT]`` (an :class:`Excitation`), or ``base:MOUNT[:AXIS]``
    (a :class:`BaseInput`, :func:`parse_base_input`); see the module docstring."""
    if re.match(r"\s*base\s*:", text or ""):
        return parse_base_input(text, system)
    m = re.fullmatch(r"\s*(torque|force)\s*:\s*([^@]+?)\s*(?:@\s*(.+?))?\s*", text or "")
    if not m:
        raise OptionError(f"excitation {text!r}: expected torque:AXIS or force:AXIS (torque:AXIS@BODY, "
                          "force:AXIS@POINT) or base:MOUNT[:AXIS], e.g. torque:y or force:z@1.9,-0.2,0.41")
    kind, axis, point = m.groups()
    if axis.strip().lower() == "crank":  # the file's crankshaft direction
        d = system.crank_axis_array
        named = [f"{'-' if d[i] < 0 else ''}{n}" for i, n in enumerate("xyz") if abs(d[i]) == 1.0]
        axis = named[0] if named else ",".join(f"{v:.6g}" for v in d)  # as torque:y reads for ENGSIM's Y
    else:
        d = parse_axis(axis, f"excitation {text!r}", crank=True)
    several = system.n_bodies > 1
    gen = np.zeros(system.n_coordinates)  # 6 per body; Excitation.on restricts it to the free DOF
    if kind == "torque":
        body = point or system.body.name
        if body not in system.body_names:
            raise OptionError(f"excitation {text!r}: a torque acts on the rigid body as a whole; after '@' "
                              f"name a body ({', '.join(system.body_names)}), not a point, or drop '@{point}'")
        i = system.body_index(body)
        gen[6 * i + 3:6 * i + 6] = d
        return Excitation(gen, f"unit torque about {axis}" + (f" on {body}" if several else ""), body, "torque",
                          axis)
    p = parse_point(point, system) if point else Point("cg", np.array(system.body.cg), system.body.name)
    i = system.body_index(p.body)
    r = p.position - np.array(system.all_bodies[i].cg)
    gen[6 * i:6 * i + 3] = d
    gen[6 * i + 3:6 * i + 6] = np.cross(r, d)
    return Excitation(gen, f"unit force along {axis} at {p.label}" + (f" on {p.body}" if several else ""), p.body,
                      "force", axis)


def frequency_grid(fmin: float, fmax: float, df: float | None = None, n: int | None = None,
                   system: EngineSystem | None = None, n_points: int = 0) -> np.ndarray:
    """Evaluation frequencies (Hz): ``fmin..fmax`` with step ``df`` or ``n`` points.

    With ``system`` (and the number of response points), the count is limited
    so that the response fits in :data:`MAX_RESPONSE_BYTES`
    (:func:`response_bytes`); without it, to 10 million frequencies.
    Errors name the parameters (``fmin``, ``fmax``, ``df``, ``n``).
    """
    if system is not None:
        per = response_bytes(system, 1, n_points)
        max_count = max(2, MAX_RESPONSE_BYTES // per)
        limit_why = (f"{per} bytes each for this model, at most {MAX_RESPONSE_BYTES / 1024 ** 3:g} GiB of response: "
                     "MAX_RESPONSE_BYTES")
    else:
        per, max_count, limit_why = 0, 10_000_000, "the frequency grid's own limit"
    for name, v in (("fmin", fmin), ("fmax", fmax)):
        if not (np.isfinite(v) and 0 <= v <= MAX_FREQUENCY_HZ):
            raise OptionError(f"{name}={v!r}: must be a frequency in 0..{MAX_FREQUENCY_HZ:g} Hz")
    if fmin >= fmax:
        raise OptionError(f"fmin ({fmin:g} Hz) must be below fmax ({fmax:g} Hz)")
    if df is not None:
        if not (np.isfinite(df) and df > 0):
            raise OptionError(f"df={df!r}: the frequency resolution must be positive")
        count = np.floor((fmax - fmin) / df + 1e-9) + 1
        if count > max_count:
            need = f" ({count * per / 1024 ** 3:.3g} GiB)" if per else ""
            raise OptionError(f"df={df:g}: {count:.4g} frequencies{need} from {fmin:g} to {fmax:g} Hz, more than the "
                              f"limit of {max_count} ({limit_why}); use df={(fmax - fmin) / (max_count - 1):.3g} "
                              "or coarser")
        return fmin + df * np.arange(int(count))
    n = 500 if n is None else n
    if not (isinstance(n, (int, np.integer)) and n >= 2):
        raise OptionError(f"n={n!r}: the number of frequencies must be an integer >= 2")
    if n > max_count:
        need = f" would need {n * per / 1024 ** 3:.3g} GiB:" if per else ""
        raise OptionError(f"n={n}:{need} more than the limit of {max_count} frequencies ({limit_why})")
    return np.linspace(fmin, fmax, int(n))


@dataclass(frozen=True)
class DampedModes(linear.ComplexModes):
    """The damped modes of :func:`damped_modes`: the oscillatory ones
    (``eigenvalues`` (n_osc,) with positive imaginary part, ascending by it,
    ``vectors`` (6n, n_osc), as :class:`~engsim.analysis.linear.ComplexModes`)
    and the overdamped ones, which do not oscillate: their real eigenvalues'
    decay rates ``overdamped_rates`` (2 per overdamped mode, 1/s, ascending).
    """

    overdamped_rates: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n_overdamped(self) -> int:
        return len(self.overdamped_rates) // 2


def damped_modes(system: EngineSystem, damping: str = "both") -> DampedModes:
    """The 6n damped modes with the damping of ``damping`` (one of :data:`DAMPING_MODELS`).

    A mode is overdamped when the viscous problem (M, C, K) gives it two real
    eigenvalues instead of a complex pair (structural damping, a
    frequency-domain loss, has no decay of its own in time).  Overdamped modes
    are a valid model (very soft, heavily damped mounts): they are returned
    apart, as decay rates, and ``engsim verify`` names them when it cannot fit
    an oscillation's decay to them.
    """
    m, c, k, d = linear.damped_matrices(system, damping)
    n = len(m)
    lam_v = np.linalg.eigvals(np.block([[np.zeros((n, n)), np.eye(n)],
                                        [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]]))
    n_osc = int(np.sum(lam_v.imag > 0))
    if n_osc == n:
        cm = linear.complex_modes(m, c, k, d)
        return DampedModes(eigenvalues=cm.eigenvalues, vectors=cm.vectors)
    import scipy.linalg  # the overdamped case only: its import costs 0.2 s
    rates = np.sort(-lam_v[lam_v.imag == 0].real)
    kc = k.astype(complex) + 1j * d / np.pi
    zn = np.zeros((n, n))
    lam, vec = scipy.linalg.eig(-np.block([[-m, zn], [zn, kc]]), np.block([[zn, m], [m, c]]))
    up = np.where(lam.imag > 0)[0]
    # the n_osc most oscillatory roots (largest imag / |lambda|); the overdamped
    # modes' real roots only pick up small imaginary parts from structural damping
    keep = up[np.argsort(-lam.imag[up] / np.abs(lam[up]))][:n_osc]
    keep = keep[np.argsort(lam.imag[keep])]
    x = vec[n:, keep]
    lead = x[np.argmax(np.abs(x), axis=0), np.arange(len(keep))] if len(keep) else np.ones(0)
    return DampedModes(eigenvalues=lam[keep], vectors=x / lead, overdamped_rates=rates)


def mount_moments(system: EngineSystem, x, omega, damping: str = "both"):
    """(nf, m, 3) complex, N*m: each mount's moment on its base side from its rotational rates and dampings,
    ``(Q diag(k_rot + i d_rot / pi + i w c_rot) Q^T) (theta_carried - theta_base)`` in reference axes (small
    rotations; ``theta_base`` = 0 on ground), for the C.G. motions ``x`` (nf, 6n) at ``omega`` (nf,); None where
    no mount has rotational rates or damping."""
    if not system.has_rotational:
        return None
    rot = np.array([mt.rotation for mt in system.mounts])  # (m, 3, 3), columns P Q R
    kl = np.array([mt.rotational_rates for mt in system.mounts], dtype=complex)[None].repeat(len(omega), axis=0)
    if damping in ("both", "structural"):
        kl = kl + 1j * np.array([mt.rotational_structural for mt in system.mounts])[None] / np.pi
    if damping in ("both", "viscous"):
        c_rot = np.array([mt.rotational_viscous for mt in system.mounts])
        kl = kl + 1j * np.asarray(omega)[:, None, None] * c_rot[None]
    x = np.asarray(x)
    if x.shape[-1] != 6 * system.n_bodies:  # free-DOF vectors of bodies with held DOF: per-body 6-vectors
        x = system.expand(x)
    xb = x.reshape(len(omega), system.n_bodies, 6)
    index = {b.name: i for i, b in enumerate(system.all_bodies)}
    th = xb[:, [index[mt.carried] for mt in system.mounts], 3:]
    for j, mt in enumerate(system.mounts):
        if mt.base != GROUND:
            th[:, j] = th[:, j] - xb[:, index[mt.base], 3:]
    th_loc = np.einsum("nji,fnj->fni", rot, th)
    return np.einsum("nij,fnj->fni", rot, kl * th_loc)


def _mount_dynamic_stiffness(system, omega, damping):
    """(nf, m, 3, 3) complex: k + i d/pi + i w c per mount, reference axes."""
    k = np.array([m.stiffness_tensor for m in system.mounts]).astype(complex)
    if damping in ("both", "structural"):
        k = k + 1j * np.array([m.structural_tensor for m in system.mounts]) / np.pi
    out = np.broadcast_to(k, (len(omega),) + k.shape).copy()
    if damping in ("both", "viscous"):
        c = np.array([m.viscous_tensor for m in system.mounts])
        out += 1j * omega[:, None, None, None] * c[None]
    return out


@dataclass(frozen=True)
class FrequencyResponse:
    """Harmonic response per unit excitation.

    Attributes
    ----------
    frequencies_hz : (nf,) float
    cg : (nf, 6n) complex -- C.G. displacement (m, rad) of every body, body
        after body (the engine's six first); see :meth:`body_displacement`
    points : (nf, np, 3) complex -- displacement of the requested points (m)
    point_labels : list of str
    mount_forces : (nf, m, 3) complex -- force each mount transmits to its base
        side (the ground, or the base body), reference axes (N)
    excitation : Excitation
    method : str
    ground_force : (nf, 3) complex -- sum of the forces of the mounts on ground (N):
        what the vehicle feels
    mount_moments : (nf, m, 3) complex or None -- moment each mount's rotational rates transmit to its base
        side, reference axes (N*m); None where no mount has rotational rates
    body_names, dof_names, mount_names : tuples of str
    mount_bases, mount_carried : tuples of str -- each mount's two sides (``between``)
    point_bodies : tuple of str -- the body of each point
    damping : str
    excitations : tuple of Excitation or BaseInput -- every input, in the order given (one for a single
        input); the response is their superposition.  Base inputs: the response is per metre of base motion
        (m/m, rad/m, N/m).  ``excitation`` is the single input, or for several a combined description
        (loads: an Excitation of their summed vector, form ``combined``; base inputs: ``label`` and ``body``).
    """

    frequencies_hz: np.ndarray
    cg: np.ndarray
    points: np.ndarray
    point_labels: list
    mount_forces: np.ndarray
    excitation: Excitation
    method: str
    ground_force: np.ndarray = None
    body_names: tuple = ("engine",)
    dof_names: tuple = ()
    mount_names: tuple = ()
    mount_bases: tuple = ()
    mount_carried: tuple = ()
    point_bodies: tuple = ()
    damping: str = "both"
    excitations: tuple = ()
    mount_moments: np.ndarray = None

    @property
    def is_base_input(self) -> bool:
        """True when the inputs are base displacements (per metre), False for loads (per N or N*m)."""
        return any(isinstance(e, BaseInput) for e in (self.excitations or (self.excitation,)))

    @property
    def omega(self):
        return 2 * np.pi * self.frequencies_hz

    @property
    def n_bodies(self) -> int:
        return len(self.body_names)

    def _body(self, body) -> int:
        if isinstance(body, (int, np.integer)) and 0 <= body < self.n_bodies:
            return int(body)
        if body in self.body_names:
            return self.body_names.index(body)
        raise OptionError(f"unknown body {body!r}; bodies are {', '.join(self.body_names)}")

    def body_displacement(self, body=0) -> np.ndarray:
        """(nf, 6) complex: C.G. displacement of one body (name or index)."""
        i = self._body(body)
        return self.cg[:, 6 * i:6 * i + 6]

    def cg_velocity(self):
        return 1j * self.omega[:, None] * self.cg

    def cg_acceleration(self):
        return -(self.omega ** 2)[:, None] * self.cg

    def point_velocity(self):
        return 1j * self.omega[:, None, None] * self.points

    def point_acceleration(self):
        return -(self.omega ** 2)[:, None, None] * self.points


def _direct(m, c, k, d, f, omega):
    """``f``: the load, (n,) or (nf, n) (one per frequency)."""
    n = len(m)
    z = (k + 1j * d / np.pi)[None] + 1j * omega[:, None, None] * c[None] - (omega ** 2)[:, None, None] * m[None]
    try:
        return np.linalg.solve(z, np.broadcast_to(np.asarray(f, complex), (len(omega), n))[..., None])[..., 0]
    except np.linalg.LinAlgError:
        raise ModelError("the dynamic stiffness K + i D/pi + i w C - w^2 M is singular at a requested frequency "
                         "(an undamped resonance, or a DOF the mounts leave free)", field="mounts",
                         hint="add damping, move the frequency, or " + linear.SINGULAR_HINT) from None


def _scaled_pencil(m, c, k, d):
    """``(L, L^-1, w0, Mz, Kz)`` of :func:`_modal`'s mass-normalized, time-scaled first-order pencil (``M = L L^T``)."""
    import scipy.linalg  # on first use: `engsim solve` never needs scipy (0.15 s import)
    n = len(m)
    low = np.linalg.cholesky(m)
    li = scipy.linalg.solve_triangular(low, np.eye(n), lower=True)
    kt = li @ (k + 1j * d / np.pi) @ li.T
    w0 = float(np.sqrt(np.mean(np.diag(kt).real)))
    eye, zn = np.eye(n), np.zeros((n, n))
    mz = np.block([[zn, eye], [eye, li @ c @ li.T / w0]]).astype(complex)
    kz = np.block([[-eye, zn], [zn, kt / w0 ** 2]]).astype(complex)
    return low, li, w0, mz, kz


def _modal(m, c, k, d, f, omega):
    """Eq. 21 in mass-normalized, time-scaled coordinates (the same modes, better conditioned).

    With ``M = L L^T``, ``x = L^-T y`` and the time scale ``1 / w0``
    (``w0^2`` the mean of the diagonal of ``L^-1 K L^-T``) the pencil reads
    ``Mz = [[0, I], [I, C~/w0]]``, ``Kz = [[-I, 0], [0, K~/w0^2]]``, with eigenvalues
    ``lambda / w0`` of order one; translations and rotations then enter the
    eigen-solve with comparable weights.  Each eigenpair gets one step of
    inverse iteration with its (transpose) Rayleigh quotient, which takes the
    superposition from ~1e-12 to ~1e-14 of the direct solve.
    """
    import scipy.linalg  # on first use: `engsim solve` never needs scipy (0.15 s import)
    if not linear.is_symmetric(k):
        return _modal_general(m, c, k, d, f, omega)
    n = len(m)
    low, li, w0, mz, kz = _scaled_pencil(m, c, k, d)
    lam, b = scipy.linalg.eig(-kz, mz)  # Kz B = -lambda Mz B (thesis Eq. 16)
    if not np.all(np.isfinite(lam)):
        raise ModelError("the complex modes are degenerate (an infinite eigenvalue)", field="mounts",
                         hint="use method 'direct', or " + linear.SINGULAR_HINT)
    for i in range(2 * n):  # one inverse-iteration step per mode
        try:
            v = np.linalg.solve(-kz - lam[i] * mz, mz @ b[:, i])
        except np.linalg.LinAlgError:  # already exact to round-off
            continue
        v /= np.linalg.norm(v)
        lam[i], b[:, i] = (v @ -kz @ v) / (v @ mz @ v), v
    mi = np.einsum("ai,ab,bi->i", b, mz, b)  # plain transpose: complex symmetric pencil
    if np.any(np.abs(mi) == 0):
        raise ModelError("the complex modes are degenerate (a zero modal mass)", field="mounts",
                         hint="use method 'direct', or " + linear.SINGULAR_HINT)
    proj = (_modal_load(f, li, w0, n) @ b) / mi  # (nf or 1, 2n)
    p = proj / (1j * omega[:, None] / w0 - lam[None, :])  # Eq. 21
    y = (p @ b.T)[:, n:]
    return scipy.linalg.solve_triangular(low.T, y.T, lower=False).T


def _modal_load(f, li, w0, n):
    """(nf or 1, 2n) complex: the first-order load ``Fz = (0, L^-1 f / w0^2)`` of a load ``f`` (n,) or (nf, n)."""
    f = np.atleast_2d(np.asarray(f, complex))
    return np.concatenate([np.zeros((len(f), n)), f @ li.T / w0 ** 2], axis=1)


def _modal_general(m, c, k, d, f, omega):
    """:func:`_modal` for a non-symmetric K (a model at an operating point, with its preload's geometric
    stiffness): the pencil is no longer symmetric, so the superposition takes the LEFT eigenvectors ``A_i``
    (``A_i^T Kz = -lambda_i A_i^T Mz``; the two sets are bi-orthogonal under ``Mz``):
    ``P_i = A_i^T Fz / (A_i^T Mz B_i (i w - lambda_i))``.  Same scaling; one step of two-sided inverse
    iteration per mode, with the two-sided Rayleigh quotient."""
    import scipy.linalg  # on first use: `engsim solve` never needs scipy (0.15 s import)
    n = len(m)
    low, li, w0, mz, kz = _scaled_pencil(m, c, k, d)
    lam, a, b = scipy.linalg.eig(-kz, mz, left=True, right=True)  # a^H (-Kz) = lambda a^H Mz
    a = a.conj()
    if not np.all(np.isfinite(lam)):
        raise ModelError("the complex modes are degenerate (an infinite eigenvalue)", field="mounts",
                         hint="use method 'direct', or " + linear.SINGULAR_HINT)
    for i in range(2 * n):  # one two-sided inverse-iteration step per mode
        shifted = -kz - lam[i] * mz
        try:
            v = np.linalg.solve(shifted, mz @ b[:, i])
            u = np.linalg.solve(shifted.T, mz.T @ a[:, i])
        except np.linalg.LinAlgError:  # already exact to round-off
            continue
        v /= np.linalg.norm(v)
        u /= np.linalg.norm(u)
        lam[i], a[:, i], b[:, i] = (u @ -kz @ v) / (u @ mz @ v), u, v
    mi = np.einsum("ai,ab,bi->i", a, mz, b)
    if np.any(np.abs(mi) == 0):
        raise ModelError("the complex modes are degenerate (a zero modal mass)", field="mounts",
                         hint="use method 'direct', or " + linear.SINGULAR_HINT)
    proj = (_modal_load(f, li, w0, n) @ a) / mi
    p = proj / (1j * omega[:, None] / w0 - lam[None, :])
    y = (p @ b.T)[:, n:]
    return scipy.linalg.solve_triangular(low.T, y.T, lower=False).T


def _points(system, points):
    """(offsets from their body's C.G. (np, 3), body indices (np,), labels, body names)."""
    labels, offs, idx = [], [], []
    for p in points:
        if not isinstance(p, (tuple, list)):
            raise OptionError(f"a point is (label, position) or (label, position, body), got {p!r}")
        if len(p) == 2:
            label, pos, body = p[0], p[1], system.body.name
        elif len(p) == 3:
            label, pos, body = p
        else:
            raise OptionError(f"a point is (label, position) or (label, position, body), got {p!r}")
        if isinstance(body, (int, np.integer)):
            if not 0 <= body < system.n_bodies:
                raise OptionError(f"point {label!r}: body index {body} out of range 0..{system.n_bodies - 1}")
            i = int(body)
        elif body in system.body_names:
            i = system.body_names.index(body)
        else:
            raise OptionError(f"point {label!r}: unknown body {body!r}; bodies are {', '.join(system.body_names)}")
        raw = pos
        try:
            pos = np.asarray(pos, float)
        except (TypeError, ValueError):
            pos = np.zeros(0)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise OptionError(f"point {label!r}: expected a finite global position (3 numbers), got {raw!r}")
        labels.append(str(label))
        offs.append(pos - np.array(system.all_bodies[i].cg))
        idx.append(i)
    return np.array(offs).reshape(-1, 3), np.array(idx, int), labels, tuple(system.body_names[i] for i in idx)


def response_bytes(system: EngineSystem, n_frequencies: int, n_points: int = 0) -> int:
    """Bytes a :func:`frequency_response` of ``n_frequencies`` allocates at its peak (complex128):
    the dynamic stiffness matrices (6n x 6n) and the right-hand sides of the
    solve, the responses of the C.G.s and points, and the mounts' dynamic
    stiffness (3 x 3), relative motion and forces."""
    nd, nm = system.n_dof, system.n_mounts
    per = nd * nd + 3 * nd + 3 * n_points + nm * (9 + 3 + 3) + 3
    return int(16 * per * max(int(n_frequencies), 0))


def check_response_size(system: EngineSystem, n_frequencies: int, n_points: int = 0, what: str = "frequencies"):
    """OptionError when a response would allocate more than :data:`MAX_RESPONSE_BYTES`."""
    need = response_bytes(system, n_frequencies, n_points)
    if need > MAX_RESPONSE_BYTES:
        per = response_bytes(system, 1, n_points)
        raise OptionError(f"{what}: the response at {n_frequencies} frequencies would need {need / 1024 ** 3:.3g} GiB, "
                          f"more than the limit of {MAX_RESPONSE_BYTES / 1024 ** 3:g} GiB (MAX_RESPONSE_BYTES): at "
                          f"most {MAX_RESPONSE_BYTES // per} frequencies for this model")


def _inputs(system, excitation, excitations) -> tuple:
    """The inputs as a non-empty tuple of Excitation (all) or BaseInput (all); OptionError otherwise."""
    if excitations is not None:
        if excitation is not None:
            raise OptionError("give excitation or excitations, not both")
        excitation = excitations
    if isinstance(excitation, (Excitation, BaseInput)):
        inputs = (excitation,)
    else:
        try:
            inputs = tuple(excitation)
        except TypeError:
            inputs = ()
    if not inputs or not all(isinstance(e, (Excitation, BaseInput)) for e in inputs):
        raise OptionError(f"excitation: expected an Excitation, a BaseInput or a non-empty list of them, "
                          f"got {excitation!r}")
    base = [isinstance(e, BaseInput) for e in inputs]
    if any(base) and not all(base):
        raise OptionError("excitations: base inputs (per metre of base motion) and forces or torques (per N, N*m) "
                          "cannot be combined in one response (their units differ); run them separately")
    import dataclasses
    out = []
    for e in inputs:
        if isinstance(e, BaseInput):
            j = e.check(system)
            if not e.body:  # the body the mount carries, as parse_base_input sets it
                e = dataclasses.replace(e, body=system.mounts[j].carried)
        out.append(e)
    return tuple(out)


def _combined(inputs):
    """The response's ``excitation``: the single input, or the sum of several loads (form ``combined``), or
    (several base inputs) the first one's with a label naming them all."""
    if len(inputs) == 1:
        return inputs[0]
    label = " + ".join(e.label for e in inputs)
    bodies = ", ".join(dict.fromkeys(e.body for e in inputs if e.body))
    if isinstance(inputs[0], BaseInput):
        return _Combined(label, bodies)
    return Excitation(np.sum([np.asarray(e.vector, float) for e in inputs], axis=0), label, bodies, "combined")


class _Combined(NamedTuple):
    """Several base inputs together, as :attr:`FrequencyResponse.excitation` (``label``, ``body``)."""

    label: str
    body: str
    form: str = "base"


def _base_terms(system, inputs, freqs, damping):
    """``(load (nf, 6n), force correction (nf, m, 3))`` of base inputs: the load each moving base puts on the
    system and the part of each mount's force on its base that the base motion adds (module docstring)."""
    omega = 2 * np.pi * freqs
    nm = system.n_mounts
    b = np.zeros((len(freqs), nm, 3), complex)  # each base's motion, reference axes
    for e in inputs:
        j = e.check(system)
        b[:, j] += e.factor(omega)[:, None] * system.mounts[j].rotation[:, AXIS_NAMES.index(e.axis)][None]
    if system.has_dynamic:  # the modelled axes' two-ports (engsim.analysis.dynamic_stiffness)
        from engsim.analysis import dynamic_stiffness
        return dynamic_stiffness.base_motion_terms(system, b, freqs, damping)
    kb = np.einsum("fnij,fnj->fni", _mount_dynamic_stiffness(system, omega, damping), b)  # k* e u
    return np.einsum("nia,fni->fa", linear.mount_transform(system), kb), -kb


def frequency_response(system: EngineSystem, excitation=None, frequencies_hz=None, *, points=(),
                       method: str = "direct", damping: str = "both", excitations=None) -> FrequencyResponse:
    """Harmonic response to a unit ``excitation`` at ``frequencies_hz``.

    ``excitation`` is an :class:`Excitation` (a unit load), a :class:`BaseInput` (a unit base displacement,
    the response per metre), or a list of either kind (``excitations=`` takes the same list): the inputs act
    together and the response is their superposition, each base input with its ``gain`` and ``delay``.
    Loads and base inputs cannot be mixed (their units differ).

    Parameters
    ----------
    points : sequence of :class:`Point` (see :func:`parse_point`), or of
        ``(label, global position (3,))`` for points on the engine
    method : {"direct", "modal"}
    damping : {"both", "viscous", "structural", "none"}

    Raises
    ------
    OptionError
        For a bad request (frequencies, method, damping, points).
    ModelError
        When the system cannot respond (a singular dynamic stiffness).
    """
    try:
        freqs = np.asarray(frequencies_hz, float)
    except (TypeError, ValueError):
        freqs = np.zeros(0)
    if (freqs.ndim != 1 or freqs.size == 0 or not np.all(np.isfinite(freqs)) or np.any(freqs < 0)
            or np.any(freqs > MAX_FREQUENCY_HZ)):
        raise OptionError(f"frequencies must be a non-empty list of values in 0..{MAX_FREQUENCY_HZ:g} Hz")
    if method not in ("direct", "modal"):
        raise OptionError(f"method must be 'direct' or 'modal', got {method!r}")
    m, c, k, d = linear.damped_matrices(system, damping)
    inputs = _inputs(system, excitation, excitations)
    base = isinstance(inputs[0], BaseInput)
    offs, idx, labels, pbodies = _points(system, points)
    check_response_size(system, freqs.size, len(offs))
    omega = 2 * np.pi * freqs
    if base:
        load, base_forces = _base_terms(system, inputs, freqs, damping)
    else:
        load = np.sum([e.on(system) for e in inputs], axis=0)
    if system.has_dynamic:  # issue 12: K*(w) assembled at every frequency (the modal path needs constant K, C)
        from engsim.analysis import dynamic_stiffness
        if method != "direct":
            raise OptionError(dynamic_stiffness.modal_refusal(system))
        x, forces = dynamic_stiffness.direct_response(system, load, freqs, damping)
    else:
        x = (_direct if method == "direct" else _modal)(m, c, k, d, load, omega)
    x_free, x = x, system.expand(x)  # per-body 6-vectors (held entries 0)
    if len(offs):
        per_body = x.reshape(len(freqs), system.n_bodies, 6)[:, idx]  # (nf, np, 6)
        pts = np.einsum("pia,fpa->fpi", linear.point_transform(offs), per_body)
    else:
        pts = np.zeros((len(freqs), 0, 3), complex)
    if not system.has_dynamic:
        u_rel = np.einsum("nia,fa->fni", linear.mount_transform(system), x_free)
        forces = np.einsum("fnij,fnj->fni", _mount_dynamic_stiffness(system, omega, damping), u_rel)
    if base:
        forces = forces + base_forces  # the moving bases: k* (G x - e u)
    turn = properties.preload_turn(system, x.T)  # at an operating point: the preload turned with the base
    if turn is not None:
        forces = forces + np.transpose(turn, (2, 0, 1))
    on_ground = np.array([mt.base == GROUND for mt in system.mounts])
    moments = mount_moments(system, x, omega, damping)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(forces)) and np.all(np.isfinite(pts))
            and (moments is None or np.all(np.isfinite(moments)))):
        raise ModelError("the forced response overflowed double precision (a non-finite value) for this model and "
                         "these frequencies", field="mounts",
                         hint="check the model's magnitudes (rates, masses) and the frequency range")
    return FrequencyResponse(frequencies_hz=freqs, cg=x, points=pts, point_labels=labels, mount_forces=forces,
                             excitation=_combined(inputs), method=method,
                             ground_force=forces[:, on_ground].sum(axis=1),
                             body_names=tuple(system.body_names), dof_names=tuple(system.dof_names),
                             mount_names=tuple(mt.name for mt in system.mounts),
                             mount_bases=tuple(mt.base for mt in system.mounts),
                             mount_carried=tuple(mt.carried for mt in system.mounts), point_bodies=pbodies,
                             damping=damping, excitations=inputs, mount_moments=moments)


def firing_frequency_hz(rpm: float, cylinders: int) -> float:
    """Four-stroke firing frequency: ``rpm / 60 * cylinders / 2``."""
    if not (isinstance(rpm, (int, float, np.integer, np.floating)) and np.isfinite(rpm) and 0 < rpm <= MAX_RPM):
        raise OptionError(f"idle_rpm={rpm!r}: must be in (0, {MAX_RPM:g}] rpm")
    if not (isinstance(cylinders, (int, np.integer)) and not isinstance(cylinders, bool)
            and 1 <= cylinders <= MAX_CYLINDERS):
        raise OptionError(f"cylinders={cylinders!r}: must be an integer in 1..{MAX_CYLINDERS}")
    return rpm / 60.0 * cylinders / 2.0


@dataclass(frozen=True)
class IdleShake:
    """Response to the idle torque pulsation on the engine (per harmonic of the firing frequency).

    Attributes
    ----------
    firing_hz : float
    harmonics_hz : (nh,) float
    amplitudes : (nh,) float, N*m
    cg : (nh, 6n) complex -- C.G. motion of every body (m, rad), the engine's six first
    mount_forces : (nh, m, 3) complex -- N, each mount's force on its base side
    natural_hz : (6n,) float -- every undamped natural frequency
    ratio : (6n,) float -- firing frequency / natural frequency
    isolated : (6n,) bool -- ratio > sqrt(2)
    ground_force : (nh, 3) complex -- N, total force into the ground
    mount_moments : (nh, m, 3) complex or None -- N*m, each mount's moment on its base side from its rotational
        rates (None where no mount has them)
    rpm, cylinders, damping : the request
    body_names, mount_names : tuples of str
    source : str
        ``"cylinder_count"`` (a torque pulsation of the given amplitudes about the crank axis at the
        harmonics of the firing frequency, :func:`idle_shake`) or ``"crank_train"`` (the crank train's whole
        load at the firing orders, :func:`engsim.analysis.crank_idle.crank_train_idle_shake`).
    orders : tuple of float
        The engine order of each harmonic (``h * cylinders / 2`` for a four-stroke).
    """

    firing_hz: float
    harmonics_hz: np.ndarray
    amplitudes: np.ndarray
    cg: np.ndarray
    mount_forces: np.ndarray
    natural_hz: np.ndarray
    ratio: np.ndarray
    isolated: np.ndarray
    ground_force: np.ndarray = None
    rpm: float = float("nan")
    cylinders: int = 0
    damping: str = "both"
    body_names: tuple = ("engine",)
    mount_names: tuple = field(default=())
    source: str = "cylinder_count"
    orders: tuple = ()
    mount_moments: np.ndarray = None

    @property
    def margin(self) -> float:
        """Smallest ratio / sqrt(2): above 1, the firing frequency isolates every mode."""
        return float(np.min(self.ratio) / ISOLATION_RATIO)


def idle_shake(system: EngineSystem, *, rpm: float, cylinders: int, amplitude, harmonics: int = 3,
               axis: str = "crank", damping: str = "both") -> IdleShake:
    """Idle-shake torque pulsation of a four-stroke engine about the crank ``axis``, on the engine.

    The cylinder-count approximation, for a model without a crank train (with one,
    :func:`engsim.analysis.crank_idle.crank_train_idle_shake` loads the engine with its whole excitation).

    ``axis``: ``"crank"`` (the system's ``crank_axis``, default), ``x``, ``y``, ``z`` or ``a,b,c``.

    ``amplitude`` (N*m) is one value for every harmonic or one per harmonic.
    The isolation margin compares the firing frequency with all 6n natural frequencies.
    """
    f1 = firing_frequency_hz(rpm, cylinders)
    if not (isinstance(harmonics, (int, np.integer)) and not isinstance(harmonics, bool)
            and 1 <= harmonics <= MAX_HARMONICS):
        raise OptionError(f"harmonics={harmonics!r}: must be an integer in 1..{MAX_HARMONICS}")
    try:
        amps = np.asarray(amplitude, float)
    except (TypeError, ValueError):
        amps = np.full(0, np.nan)
    if amps.ndim == 0:
        amps = np.full(harmonics, float(amps))
    if (amps.shape != (harmonics,) or not np.all(np.isfinite(amps)) or np.any(amps < 0)
            or np.any(amps > MAX_TORQUE_AMPLITUDE)):
        raise OptionError(f"torque_amplitude={amplitude!r}: must be one value or {harmonics} values (one per harmonic) "
                          f"in 0..{MAX_TORQUE_AMPLITUDE:g} N*m")
    exc = parse_excitation(f"torque:{axis}", system)
    hz = f1 * np.arange(1, harmonics + 1)
    if hz[-1] > MAX_FREQUENCY_HZ:
        raise OptionError(f"idle_rpm={rpm:g} with {cylinders} cylinders and {harmonics} harmonics reaches "
                          f"{hz[-1]:.4g} Hz, above the limit of {MAX_FREQUENCY_HZ:g} Hz (MAX_FREQUENCY_HZ)")
    resp = frequency_response(system, exc, hz, damping=damping)
    nat = linear.modes(linear.mass_matrix(system), linear.stiffness_matrix(system),
                       dof_names=system.dof_names).frequencies_hz
    ratio = f1 / nat
    return IdleShake(firing_hz=f1, harmonics_hz=hz, amplitudes=np.array(amps),
                     cg=resp.cg * amps[:, None], mount_forces=resp.mount_forces * amps[:, None, None],
                     natural_hz=nat, ratio=ratio, isolated=ratio > ISOLATION_RATIO,
                     ground_force=resp.ground_force * amps[:, None], rpm=float(rpm), cylinders=int(cylinders),
                     damping=damping, body_names=resp.body_names, mount_names=resp.mount_names,
                     source="cylinder_count", orders=tuple(h * cylinders / 2.0 for h in range(1, harmonics + 1)),
                     mount_moments=None if resp.mount_moments is None else resp.mount_moments * amps[:, None, None])
