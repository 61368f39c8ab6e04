"""Damped forced response (thesis chapter 3, Eq. 13-21): complex modes, FRF,
transmitted mount forces, idle-shake excitation.  numpy/scipy only.

Damping model: viscous ``[C]`` and structural ``[D]``; the harmonic response
to ``F e^{i w t}`` solves ``(K + i D/pi + i w C - w^2 M) X = F`` (Eq. 5 with
``x = X e^{i w t}``: the structural term ``D/(pi w) dx/dt`` becomes the
frequency-independent complex stiffness ``i D / pi``; the loss factor of a
mount direction in the ``k (1 + i eta)`` convention is ``eta = d / (pi k)``).

Two methods, which agree to round-off:

- ``"direct"``: a complex 6x6 solve per frequency;
- ``"modal"``: superposition of the 12 complex modes of the first-order
  problem ``Mz dz/dt + Kz z = Fz`` (Eq. 13-14), ``Mz = [[0, M], [M, C]]``,
  ``Kz = [[-M, 0], [0, K + i D/pi]]``, both complex symmetric, so the modes are
  orthogonal under the plain transpose: ``P_i = B_i^T Fz / (m_i (i w - lambda_i))``
  (Eq. 21) with ``m_i = B_i^T Mz B_i``.

Excitations are written ``torque:y`` (unit torque about Y at the C.G.),
``torque:1,0,0``, ``force:z`` (unit force along Z at the C.G.),
``force:z@1.9,-0.2,0.41`` (at a point, global coordinates) or
``force:x@mount3`` (at a named point: a mount name or ``cg``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from engsim.analysis import linear
from engsim.errors import OptionError
from engsim.model.system import EngineSystem

__all__ = ["Excitation", "parse_excitation", "parse_point", "parse_axis", "FrequencyResponse", "frequency_response",
           "frequency_grid", "IdleShake", "idle_shake", "firing_frequency_hz", "ISOLATION_RATIO",
           "DAMPING_MODELS"]

#: Classic isolation rule: transmissibility < 1 only above sqrt(2) times a natural frequency.
ISOLATION_RATIO = float(np.sqrt(2.0))
DAMPING_MODELS = ("both", "viscous", "structural", "none")
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def parse_axis(text: str, what: str = "axis") -> np.ndarray:
    """Unit vector of ``"x"``, ``"y"``, ``"z"`` or ``"a,b,c"``; ``what`` names it in errors."""
    t = text.strip().lower()
    if t in _AXES:
        return np.array(_AXES[t])
    try:
        v = np.array([float(s) for s in t.split(",")])
    except ValueError:
        v = np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.any(v):
        raise OptionError(f"{what}: expected x, y, z or three numbers 'a,b,c' (not all zero), got {text!r}")
    return v / np.linalg.norm(v)


def parse_point(text: str, system: EngineSystem) -> tuple:
    """``(label, global position (3,))`` of ``"cg"``, a mount name, or ``"X,Y,Z"`` (m, global)."""
    t = text.strip()
    if t.lower() in ("cg", "c.g."):
        return "cg", np.array(system.body.cg)
    for m in system.mounts:
        if m.name == t:
            return m.name, np.array(m.position)
    try:
        p = np.array([float(s) for s in t.split(",")])
    except ValueError:
        p = np.zeros(0)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        names = ", ".join(["cg"] + [m.name for m in system.mounts])
        raise OptionError(f"unknown point {text!r}: give X,Y,Z in meters (global) or one of {names}")
    return t, p


@dataclass(frozen=True)
class Excitation:
    """A unit harmonic load: generalized force ``vector`` (6,) at the C.G. and a label."""

    vector: np.ndarray
    label: str


def parse_excitation(text: str, system: EngineSystem) -> Excitation:
    """Parse ``torque:AXIS`` or ``force:AXIS[@POINT]`` (see the module docstring)."""
    m = re.fullmatch(r"\s*(torque|force)\s*:\s*([^@]+?)\s*(?:@\s*(.+?))?\s*", text or "")
    if not m:
        raise OptionError(f"excitation {text!r}: expected torque:AXIS or force:AXIS[@POINT], "
                          "e.g. torque:y or force:z@1.9,-0.2,0.41")
    kind, axis, point = m.groups()
    d = parse_axis(axis, f"excitation {text!r}")
    gen = np.zeros(6)
    if kind == "torque":
        if point:
            raise OptionError(f"excitation {text!r}: a torque acts on the rigid body as a whole; drop '@{point}'")
        gen[3:] = d
        return Excitation(gen, f"unit torque about {axis}")
    label, p = parse_point(point, system) if point else ("cg", np.array(system.body.cg))
    r = p - np.array(system.body.cg)
    gen[:3] = d
    gen[3:] = np.cross(r, d)
    return Excitation(gen, f"unit force along {axis} at {label}")


def frequency_grid(fmin: float, fmax: float, df: float | None = None, n: int | None = None) -> np.ndarray:
    """Evaluation frequencies (Hz): ``fmin..fmax`` with step ``df`` or ``n`` points."""
    for name, v in (("fmin", fmin), ("fmax", fmax)):
        if not (np.isfinite(v) and v >= 0):
            raise OptionError(f"{name} must be a finite frequency >= 0 Hz, got {v!r}")
    if fmin >= fmax:
        raise OptionError(f"fmin ({fmin:g} Hz) must be below fmax ({fmax:g} Hz)")
    if df is not None:
        if not (np.isfinite(df) and df > 0):
            raise OptionError(f"frequency resolution must be positive, got {df!r}")
        count = int(np.floor((fmax - fmin) / df + 1e-9)) + 1
        if count > 10_000_000:
            raise OptionError(f"{count} frequencies requested; use a coarser resolution")
        return fmin + df * np.arange(count)
    n = 500 if n is None else n
    if not (isinstance(n, (int, np.integer)) and n >= 2):
        raise OptionError(f"number of frequencies must be an integer >= 2, got {n!r}")
    return np.linspace(fmin, fmax, int(n))


def _matrices(system, damping):
    if damping not in DAMPING_MODELS:
        raise OptionError(f"damping must be one of {DAMPING_MODELS}, got {damping!r}")
    m = linear.mass_matrix(system)
    k = linear.stiffness_matrix(system)
    c = linear.viscous_damping_matrix(system) if damping in ("both", "viscous") else np.zeros((6, 6))
    d = linear.structural_damping_matrix(system) if damping in ("both", "structural") else np.zeros((6, 6))
    return m, c, k, d


def _mount_dynamic_stiffness(system, omega, damping):
    """(nf, n, 3, 3) complex: k + i d/pi + i w c per mount, reference axes."""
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
    cg : (nf, 6) complex -- C.G. displacement (m, rad)
    points : (nf, np, 3) complex -- displacement of the requested points (m)
    point_labels : list of str
    mount_forces : (nf, n, 3) complex -- force transmitted by each mount to the ground (N)
    excitation : Excitation
    method : str
    """

    frequencies_hz: np.ndarray
    cg: np.ndarray
    points: np.ndarray
    point_labels: list
    mount_forces: np.ndarray
    excitation: Excitation
    method: str

    @property
    def omega(self):
        return 2 * np.pi * self.frequencies_hz

    def cg_velocity(self):
        return 1j * self.omega[:, None] * self.cg

    def cg_acceleration(self):
        return -(self.omega ** 2)[:, None] * self.cg

    def point_velocity(self):
        return 1j * self.omega[:, None, None] * self.points

    def point_acceleration(self):
        return -(self.omega ** 2)[:, None, None] * self.points


def _direct(m, c, k, d, f, omega):
    z = (k + 1j * d / np.pi)[None] + 1j * omega[:, None, None] * c[None] - (omega ** 2)[:, None, None] * m[None]
    return np.linalg.solve(z, np.broadcast_to(f.astype(complex), (len(omega), 6))[..., None])[..., 0]


def _modal(m, c, k, d, f, omega):
    z6 = np.zeros((6, 6))
    mz = np.block([[z6, m], [m, c]]).astype(complex)
    kz = np.block([[-m, z6], [z6, k + 1j * d / np.pi]]).astype(complex)
    lam, b = scipy.linalg.eig(-kz, mz)  # Kz B = -lambda Mz B (thesis Eq. 16)
    mi = np.einsum("ai,ab,bi->i", b, mz, b)  # plain transpose: complex symmetric pencil
    fz = np.concatenate([np.zeros(6), f]).astype(complex)
    proj = (b.T @ fz) / mi  # (12,)
    p = proj[None, :] / (1j * omega[:, None] - lam[None, :])  # Eq. 21
    return (p @ b.T)[:, 6:]


def frequency_response(system: EngineSystem, excitation: Excitation, frequencies_hz, *, points=(),
                       method: str = "direct", damping: str = "both") -> FrequencyResponse:
    """Harmonic response to a unit ``excitation`` at ``frequencies_hz``.

    Parameters
    ----------
    points : sequence of (label, global position (3,)), see :func:`parse_point`
    method : {"direct", "modal"}
    damping : {"both", "viscous", "structural", "none"}
    """
    freqs = np.asarray(frequencies_hz, float)
    if freqs.ndim != 1 or freqs.size == 0 or not np.all(np.isfinite(freqs)) or np.any(freqs < 0):
        raise OptionError("frequencies must be a non-empty list of finite values >= 0 Hz")
    m, c, k, d = _matrices(system, damping)
    omega = 2 * np.pi * freqs
    if method == "direct":
        x = _direct(m, c, k, d, excitation.vector, omega)
    elif method == "modal":
        x = _modal(m, c, k, d, excitation.vector, omega)
    else:
        raise OptionError(f"method must be 'direct' or 'modal', got {method!r}")
    cg = np.array(system.body.cg)
    labels = [p[0] for p in points]
    offs = np.array([np.asarray(p[1], float) - cg for p in points]).reshape(-1, 3)
    pts = np.einsum("pia,fa->fpi", linear.point_transform(offs), x) if len(offs) else np.zeros((len(freqs), 0, 3), complex)
    u_mounts = np.einsum("nia,fa->fni", linear.point_transform(system.mount_offsets()), x)
    forces = np.einsum("fnij,fnj->fni", _mount_dynamic_stiffness(system, omega, damping), u_mounts)
    return FrequencyResponse(frequencies_hz=freqs, cg=x, points=pts, point_labels=labels, mount_forces=forces,
                             excitation=excitation, method=method)


def firing_frequency_hz(rpm: float, cylinders: int) -> float:
    """Four-stroke firing frequency: ``rpm / 60 * cylinders / 2``."""
    if not (np.isfinite(rpm) and rpm > 0):
        raise OptionError(f"rpm must be positive, got {rpm!r}")
    if not (isinstance(cylinders, (int, np.integer)) and cylinders >= 1):
        raise OptionError(f"cylinders must be a positive integer, got {cylinders!r}")
    return rpm / 60.0 * cylinders / 2.0


@dataclass(frozen=True)
class IdleShake:
    """Response to the idle torque pulsation (per harmonic of the firing frequency).

    Attributes
    ----------
    firing_hz : float
    harmonics_hz : (nh,) float
    amplitudes : (nh,) float, N*m
    cg : (nh, 6) complex -- C.G. motion (m, rad)
    mount_forces : (nh, n, 3) complex -- N
    natural_hz : (6,) float
    ratio : (6,) float -- firing frequency / natural frequency
    isolated : (6,) bool -- ratio > sqrt(2)
    """

    firing_hz: float
    harmonics_hz: np.ndarray
    amplitudes: np.ndarray
    cg: np.ndarray
    mount_forces: np.ndarray
    natural_hz: np.ndarray
    ratio: np.ndarray
    isolated: np.ndarray

    @property
    def margin(self) -> float:
        """Smallest ratio / sqrt(2): above 1, the firing frequency isolates every mode."""
        return float(np.min(self.ratio) / ISOLATION_RATIO)


def idle_shake(system: EngineSystem, *, rpm: float, cylinders: int, amplitude, harmonics: int = 3,
               axis: str = "y", damping: str = "both") -> IdleShake:
    """Idle-shake torque pulsation of a four-stroke engine about the crank ``axis``.

    ``amplitude`` (N*m) is one value for every harmonic or one per harmonic.
    """
    f1 = firing_frequency_hz(rpm, cylinders)
    if not (isinstance(harmonics, (int, np.integer)) and harmonics >= 1):
        raise OptionError(f"harmonics must be a positive integer, got {harmonics!r}")
    amps = np.broadcast_to(np.asarray(amplitude, float), (harmonics,)) if np.ndim(amplitude) == 0 else np.asarray(amplitude, float)
    if amps.shape != (harmonics,) or not np.all(np.isfinite(amps)) or np.any(amps < 0):
        raise OptionError(f"amplitude must be one value >= 0 or {harmonics} values, got {amplitude!r}")
    exc = parse_excitation(f"torque:{axis}", system)
    hz = f1 * np.arange(1, harmonics + 1)
    resp = frequency_response(system, exc, hz, damping=damping)
    nat = linear.modes(linear.mass_matrix(system), linear.stiffness_matrix(system)).frequencies_hz
    ratio = f1 / nat
    return IdleShake(firing_hz=f1, harmonics_hz=hz, amplitudes=np.array(amps),
                     cg=resp.cg * amps[:, None], mount_forces=resp.mount_forces * amps[:, None, None],
                     natural_hz=nat, ratio=ratio, isolated=ratio > ISOLATION_RATIO)
