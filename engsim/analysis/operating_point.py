"""Operating points: the static equilibrium under a load case with finite rotations, and the tangent modes there.

The model (issue 11, pinned):

- every body's pose is its C.G. translation ``t`` and its rotation ``R``
  (global axes; reported as the rotation vector ``log R``);
- a mount's local axes stay fixed to its base side: ``A = R_B A0`` (ground:
  ``A0``); its deflection is the motion of the carried side's attachment point
  relative to the base side's, in those axes:
  ``d = A^T (p_C - p_B)`` with ``p = c + t + R (p0 - c)`` for each side (the
  ground's point stays at ``p0``); its restoring force ``f(d)`` (the static
  curve per axis, or ``rates / ratio`` where an axis has none) acts at the
  carried point ``p_C``: ``-A f`` on the carried body, ``+A f`` on the base;
- a mount's rotational rates (``Mount.rotational_rates``, ``k_r / ratio`` static) act on the relative rotation
  vector in the mount axes, ``psi = A0^T log(R_B^T R_C)`` (the carried body's rotation relative to its base
  side, ground: ``R_B = I``): the restoring moment ``A diag(k_r / ratio) psi`` acts as a pure couple, minus
  on the carried body, plus on the base.  For small rotations it is the linear model's
  ``Q diag(k_r) Q^T (theta_C - theta_B)``; a finite rotation by ``angle`` about a principal mount axis gives
  ``k_r * angle`` about that axis, whatever the angle (below pi);
- loads keep their directions in global axes: the couple and the force on the
  engine (the first body), every body's weight (``gravity = true``, along
  ``-up``) and the inertial load ``-m a`` of the vehicle acceleration.

The unknowns are the 6n numbers ``(t, phi)`` per body; a step ``dphi`` turns a
body as ``R <- exp([dphi]x) R`` (a rotation about global axes), stored as a
unit quaternion so that small rotations keep their relative precision.  Newton
uses the exact Jacobian of the residual with respect to these steps (checked
against finite differences in tests/test_operating_point.py); the same
Jacobian, negated, is the tangent stiffness of the modes.  It splits into a
*material* part (linear in the curve slopes) and a *geometric* part (linear in
the mount forces: the preload).  The static tangent uses the slopes; the
dynamic tangent uses slopes x static ratio plus the same geometric part, so
with linear curves built as rate/ratio and no load it is today's K exactly.
The couple fixed in global axes is not conservative in three dimensions, so
the tangent K is slightly non-symmetric (its antisymmetric part is of the order
of the applied couple): the modes come from the general eigenproblem
``K v = lambda M v`` (as ``M^-1 K``, numpy's ``eig``), and a complex eigenvalue is reported.

Loads are applied in steps (load stepping, halving the step where Newton does
not converge within :data:`NEWTON_ITERATIONS`), with a backtracking line search
on the residual; a case that does not converge says so (``converged``,
``iterations``, ``load_reached``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from engsim.analysis import linear, properties
from engsim.errors import ModelError
from engsim.model.system import GROUND, EngineSystem, LoadCase, Mount, RigidBody

__all__ = ["MountState", "TangentModes", "OperatingPoint", "equilibrium", "static", "operating_points", "residual",
           "jacobian", "tangent_system", "rest_case", "RESIDUAL_RTOL", "COMPLEX_RTOL"]

#: Newton stops when the residual (forces in N, moments / L in N, L the mounts' RMS distance from their C.G.s)
#: is below this fraction of the load scale (the largest of the applied loads and the mount forces).  Each force
#: is computed to ~1e-16 relative and summed over a few mounts, so 1e-11 is far above round-off and far
#: below anything a mount designer reads; one more Newton step follows to reach round-off.
RESIDUAL_RTOL = 1e-11

#: Newton iterations per load step before the step is halved.
NEWTON_ITERATIONS = 40

#: The smallest load step tried before the case is reported as not converged.
MIN_LOAD_STEP = 1.0 / 4096

#: Iterations over all load steps before giving up.
MAX_TOTAL_ITERATIONS = 2000

#: An eigenvalue counts as complex when its imaginary part exceeds this fraction of its modulus (eig's
#: round-off on a real eigenvalue is ~1e-14 relative for these 6n x 6n problems).
COMPLEX_RTOL = 1e-9

#: K is treated as symmetric (and solved with eigh, exactly like :func:`engsim.analysis.solution.solve`) when its
#: antisymmetric part is below this fraction of its largest entry: round-off of the assembly only.
SYMMETRIC_RTOL = 1e-14


def rest_case() -> LoadCase:
    """The load case of no load at all: the linear model at rest."""
    return LoadCase(name="rest", gravity=False)


# ---- kinematics -----------------------------------------------------------------------------------------------

def _quat_mul(a, b):
    """Hamilton products of (..., 4) quaternions (w, x, y, z)."""
    w1, v1 = a[..., :1], a[..., 1:]
    w2, v2 = b[..., :1], b[..., 1:]
    return np.concatenate([w1 * w2 - np.sum(v1 * v2, axis=-1, keepdims=True),
                           w1 * v2 + w2 * v1 + np.cross(v1, v2)], axis=-1)


def _quat_from_rotvec(phi):
    phi = np.asarray(phi, float)
    th = np.linalg.norm(phi, axis=-1, keepdims=True)
    half = 0.5 * th
    # sin(th/2)/th, with its series below 1e-4 rad (error th^4/3840 < 1e-19)
    s = np.where(th > 1e-4, np.sin(half) / np.where(th > 0, th, 1.0), 0.5 - th ** 2 / 48.0)
    return np.concatenate([np.cos(half), s * phi], axis=-1)


def _rotvec_from_quat(q):
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    th = 2.0 * np.arctan2(n, q[..., :1])
    return np.where(n > 0, th / np.where(n > 0, n, 1.0), 2.0) * v


def _rot_minus_identity(q):
    """(..., 3, 3) R - I = 2 w [v]x + 2 [v]x^2, accurate for small rotations."""
    w, v = q[..., 0], q[..., 1:]
    sv = skew_batch(v)
    return 2.0 * w[..., None, None] * sv + 2.0 * sv @ sv


def skew_batch(v):
    v = np.asarray(v, float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return out


@dataclass(frozen=True)
class _Geometry:
    """What the residual needs of a system, in arrays (ground is the extra last body row)."""

    n: int
    base: np.ndarray       # (m,) body index, -1 ground
    carried: np.ndarray    # (m,)
    rho_c: np.ndarray      # (m, 3) p0 - c of the carried body
    rho_b: np.ndarray      # (m, 3) p0 - c of the base body (0 for ground)
    a0: np.ndarray         # (m, 3, 3) columns P, Q, R at rest
    cg: np.ndarray         # (n, 3)
    mass: np.ndarray       # (n,)
    inertia: np.ndarray    # (n, 3, 3)
    curves: tuple          # (m, 3) MountCurve or None
    linear_rates: np.ndarray  # (m, 3) static rate where an axis has no curve (else 0)
    has_curve: np.ndarray  # (m, 3) bool
    length: float          # m: RMS mount distance from its bodies' C.G.s (moment scale)
    xs: np.ndarray         # (m, 3, k) the curves' breakpoints, padded with +inf (no curve: all +inf)
    fs: np.ndarray         # (m, 3, k) their forces, padded with the last
    npts: np.ndarray       # (m, 3) points per curve (0: none)
    mid: np.ndarray        # (m, 3) the slope at zero (mean of the two adjacent, MountCurve.slope_at)
    rot_rates: np.ndarray = None  # (m, 3) static rotational rates about P, Q, R (rotational_rates / ratio)


def _geometry(system: EngineSystem, ratios) -> _Geometry:
    names = {b.name: i for i, b in enumerate(system.all_bodies)}
    names[GROUND] = -1
    cg = np.array([b.cg for b in system.all_bodies])
    base = np.array([names[m.base] for m in system.mounts])
    carried = np.array([names[m.carried] for m in system.mounts])
    pos = np.array([m.position for m in system.mounts])
    rho_c = pos - cg[carried]
    rho_b = np.where((base >= 0)[:, None], pos - cg[np.maximum(base, 0)], 0.0)
    rates = np.array([m.rates for m in system.mounts])
    has = np.array([[c is not None for c in m.curves] for m in system.mounts], dtype=bool)
    lin = np.where(has, 0.0, rates / np.asarray(ratios, float)[:, None])
    length = float(np.sqrt(np.mean(np.sum(rho_c ** 2, axis=1)))) or 1.0
    k = max([len(c.deflection) for m in system.mounts for c in m.curves if c is not None], default=2)
    xs = np.full((len(base), 3, k), np.inf)
    fs = np.zeros((len(base), 3, k))
    npts = np.zeros((len(base), 3), dtype=int)
    mid = np.zeros((len(base), 3))
    for j, m in enumerate(system.mounts):
        for a, c in enumerate(m.curves):
            if c is not None:
                n = len(c.deflection)
                xs[j, a, :n], fs[j, a, :n], fs[j, a, n:], npts[j, a] = c.deflection, c.force, c.force[-1], n
                mid[j, a] = c.slope_at_zero
    return _Geometry(
        n=system.n_bodies, base=base, carried=carried, rho_c=rho_c, rho_b=rho_b,
        a0=np.array([m.rotation for m in system.mounts]), cg=cg,
        mass=np.array([b.mass for b in system.all_bodies]),
        inertia=np.array([b.inertia for b in system.all_bodies]),
        curves=tuple(tuple(m.curves) for m in system.mounts), linear_rates=lin, has_curve=has, length=length,
        xs=xs, fs=fs, npts=npts, mid=mid,
        rot_rates=np.array([m.rotational_rates for m in system.mounts], float).reshape(-1, 3)
        / np.asarray(ratios, float)[:, None])


@dataclass
class _Rot:
    """The mounts' relative rotations at a state (the finite-rotation law of the module docstring)."""

    psi: np.ndarray     # (m, 3) rad: relative rotation vector in the mount axes, A0^T log(R_B^T R_C)
    jinv: np.ndarray    # (m, 3, 3) the inverse left Jacobian of log at log(R_B^T R_C)
    rb_t: np.ndarray    # (m, 3, 3) R_B^T


def _rotations_of(geo: _Geometry, q) -> _Rot:
    qe = np.vstack([q, [[1.0, 0.0, 0.0, 0.0]]])  # ground last: index -1
    qb, qc = qe[geo.base], qe[geo.carried]
    conj = qb * np.array([1.0, -1.0, -1.0, -1.0])
    phi = _rotvec_from_quat(_quat_mul(conj, qc))  # log(R_B^T R_C)
    th = np.linalg.norm(phi, axis=-1)
    # J_l^-1 = I - [phi]/2 + c [phi]^2, c = 1/th^2 - (1 + cos th) / (2 th sin th); its series below 1e-3 rad
    # (1/12 + th^2/720: the next term, th^4/30240, is below 1e-16)
    with np.errstate(invalid="ignore", divide="ignore"):
        big = 1.0 / th ** 2 - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th))
    c = np.where(th > 1e-3, big, 1.0 / 12.0 + th ** 2 / 720.0)
    sp = skew_batch(phi)
    jinv = np.eye(3) - 0.5 * sp + c[:, None, None] * (sp @ sp)
    rb = np.eye(3) + _rot_minus_identity(qb)
    return _Rot(psi=np.einsum("mji,mj->mi", geo.a0, phi), jinv=jinv, rb_t=np.swapaxes(rb, 1, 2))


def _rot_residual(geo: _Geometry, kin: _Kin, rot: _Rot, rates) -> tuple:
    """((n, 6) the mounts' moments on each body, (m, 3) global moments A diag(rates) psi)."""
    g = np.einsum("mij,mj->mi", kin.a, rates * rot.psi)
    out = np.zeros((geo.n + 1, 6))
    np.add.at(out, (geo.carried, slice(3, 6)), -g)
    np.add.at(out, (geo.base, slice(3, 6)), g)
    return out[:-1], g


def _rot_jacobian(geo: _Geometry, kin: _Kin, rot: _Rot, moments, slopes) -> np.ndarray:
    """(6n, 6n) d(rotational residual)/d(dt, dphi): ``dM = W (dphi_C - dphi_B) - [M] dphi_B`` with
    ``W = A diag(slopes) A0^T J_l^-1 R_B^T`` (the material part) and ``M`` the global moments (the turn of
    the base's axes: the geometric part)."""
    w = (kin.a * slopes[:, None, :]) @ np.swapaxes(geo.a0, 1, 2) @ rot.jinv @ rot.rb_t
    sm = skew_batch(moments)
    n6 = 6 * geo.n
    jac = np.zeros((n6 + 6, n6 + 6))
    rows = lambda body: np.where(body < 0, geo.n, body) * 6 + 3  # noqa: E731
    for j in range(len(geo.base)):
        c, b = rows(geo.carried[j]), rows(geo.base[j])
        jac[c:c + 3, c:c + 3] -= w[j]
        jac[c:c + 3, b:b + 3] += w[j] + sm[j]
        jac[b:b + 3, c:c + 3] += w[j]
        jac[b:b + 3, b:b + 3] -= w[j] + sm[j]
    return jac[:n6, :n6]


def _has_rot(geo: _Geometry) -> bool:
    return geo.rot_rates is not None and bool(np.any(geo.rot_rates != 0))


def _curve_eval(geo: _Geometry, d):
    """Local restoring forces, static slopes and segment indices (-1: no curve) at deflections d (m, 3)."""
    f = geo.linear_rates * d
    s = geo.linear_rates.copy()
    seg = np.full(d.shape, -1, dtype=int)
    has = geo.has_curve
    if has.any():
        # MountCurve.segment / force_at / slope_at, vectorized over every curve (same rules, same arithmetic)
        x = d[has]
        xs, fs, n = geo.xs[has], geo.fs[has], geo.npts[has]
        right = np.sum(xs <= x[:, None], axis=1) - 1
        left = np.sum(xs < x[:, None], axis=1) - 1
        sg = np.clip(np.where(x >= 0, right, left), 0, n - 2)
        rows = np.arange(x.size)
        x0, x1, f0, f1 = xs[rows, sg], xs[rows, sg + 1], fs[rows, sg], fs[rows, sg + 1]
        slope = (f1 - f0) / (x1 - x0)
        anchor_x, anchor_f = np.where(x >= 0, x0, x1), np.where(x >= 0, f0, f1)
        f[has] = anchor_f + (x - anchor_x) * slope
        s[has] = np.where(x == 0.0, geo.mid[has], slope)
        seg[has] = sg
    return f, s, seg


@dataclass
class _Kin:
    delta: np.ndarray   # (m, 3) p_C - p_B, global
    a: np.ndarray       # (m, 3, 3) axes at the state
    d: np.ndarray       # (m, 3) local deflection
    r_c: np.ndarray     # (m, 3) p_C - x_C
    l_b: np.ndarray     # (m, 3) p_C - x_B (ground: p_C - p0 = delta)
    rb_rho: np.ndarray  # (m, 3) R_B rho_B


def _kinematics(geo: _Geometry, t, q) -> _Kin:
    te = np.vstack([t, np.zeros((1, 3))])            # ground last: index -1
    qe = np.vstack([q, [[1.0, 0.0, 0.0, 0.0]]])
    rm1 = _rot_minus_identity(qe)                     # (n+1, 3, 3)
    b, c = geo.base, geo.carried
    rc_rho = geo.rho_c + np.einsum("mij,mj->mi", rm1[c], geo.rho_c)
    rb_rho = geo.rho_b + np.einsum("mij,mj->mi", rm1[b], geo.rho_b)
    delta = (te[c] + np.einsum("mij,mj->mi", rm1[c], geo.rho_c)
             - te[b] - np.einsum("mij,mj->mi", rm1[b], geo.rho_b))
    a = geo.a0 + rm1[b] @ geo.a0
    d = np.einsum("mji,mj->mi", a, delta)
    return _Kin(delta=delta, a=a, d=d, r_c=rc_rho, l_b=rb_rho + delta, rb_rho=rb_rho)


def _loads(system: EngineSystem, geo: _Geometry, case: LoadCase) -> np.ndarray:
    """(n, 6) the applied loads: forces at the C.G.s and couples, global axes."""
    up = np.asarray(getattr(system, "up", (0.0, 0.0, 1.0)), float)
    g = system.gravity
    out = np.zeros((geo.n, 6))
    acc = case.acceleration_array * g
    out[:, :3] -= geo.mass[:, None] * acc[None, :]
    if case.gravity:
        out[:, :3] -= geo.mass[:, None] * g * up[None, :]
    out[0, :3] += case.force_array
    out[0, 3:] += case.torque_array
    return out


def _mount_residual(geo: _Geometry, kin: _Kin, f) -> np.ndarray:
    """(n, 6): the mounts' forces and moments about each C.G."""
    g = np.einsum("mij,mj->mi", kin.a, f)
    out = np.zeros((geo.n + 1, 6))
    np.add.at(out, (geo.carried, slice(0, 3)), -g)
    np.add.at(out, (geo.carried, slice(3, 6)), -np.cross(kin.r_c, g))
    np.add.at(out, (geo.base, slice(0, 3)), g)
    np.add.at(out, (geo.base, slice(3, 6)), np.cross(kin.l_b, g))
    return out[:-1]


def _jacobian(geo: _Geometry, kin: _Kin, f, slopes) -> np.ndarray:
    """(6n, 6n) d(residual)/d(dt, dphi); ``slopes`` (m, 3) the material rates used (static or dynamic)."""
    m = len(geo.base)
    eye = np.broadcast_to(np.eye(3), (m, 3, 3))
    z = np.zeros((m, 3, 3))
    a, at = kin.a, np.swapaxes(kin.a, 1, 2)
    g = np.einsum("mij,mj->mi", a, f)
    sg, src, slb, sd, srb = (skew_batch(v) for v in (g, kin.r_c, kin.l_b, kin.delta, kin.rb_rho))
    dpc = np.concatenate([z, z, eye, -src], axis=2)                       # (m, 3, 12)
    dpb = np.concatenate([eye, -srb, z, z], axis=2)
    dd = at @ (dpc - dpb) + np.concatenate([z, at @ sd, z, z], axis=2)
    dg = np.concatenate([z, -sg, z, z], axis=2) + (a * slopes[:, None, :]) @ dd
    rows_c = np.concatenate([-dg, -src @ dg + np.concatenate([z, z, z, -sg @ src], axis=2)], axis=1)
    rows_b = np.concatenate([dg, -sg @ (dpc - np.concatenate([eye, z, z, z], axis=2)) + slb @ dg], axis=1)
    n6 = 6 * geo.n
    jac = np.zeros((n6 + 6, n6 + 6))  # a ground block, dropped
    idx = lambda body: (np.where(body < 0, geo.n, body)[:, None] * 6 + np.arange(6)[None, :])  # noqa: E731
    cols = np.concatenate([idx(geo.base), idx(geo.carried)], axis=1)    # (m, 12)
    for rows, blk in ((idx(geo.carried), rows_c), (idx(geo.base), rows_b)):
        np.add.at(jac, (rows[:, :, None], cols[:, None, :]), blk)
    return jac[:n6, :n6]


def _state_arrays(system, t, q):
    n = system.n_bodies
    t = np.zeros((n, 3)) if t is None else np.asarray(t, float).reshape(n, 3)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if q is None else np.asarray(q, float).reshape(n, 4)
    return t, q


def residual(system: EngineSystem, case: LoadCase, translations=None, quaternions=None, *,
             ratio: float | None = None, load: float = 1.0) -> np.ndarray:
    """(6n,) N and N*m: applied loads (times ``load``) plus mount forces and moments about each C.G., global axes.

    ``translations`` (n, 3) m, ``quaternions`` (n, 4) (w, x, y, z); None: the rest state.
    """
    geo = _geometry(system, system.static_ratios(override=ratio))
    t, q = _state_arrays(system, translations, quaternions)
    kin = _kinematics(geo, t, q)
    f, _, _ = _curve_eval(geo, kin.d)
    out = load * _loads(system, geo, case) + _mount_residual(geo, kin, f)
    if _has_rot(geo):
        out = out + _rot_residual(geo, kin, _rotations_of(geo, q), geo.rot_rates)[0]
    return out.ravel()


def jacobian(system: EngineSystem, translations=None, quaternions=None, *, ratio: float | None = None,
             kind: str = "static") -> np.ndarray:
    """(6n, 6n) d(residual)/d(dt, dphi) at the state (steps ``R <- exp([dphi]x) R``, global axes).

    ``kind``: ``"static"`` (curve slopes: the exact Jacobian), ``"dynamic"`` (slopes x ratio, same geometric
    part), ``"geometric"`` (the preload part alone: no material rates) or ``"material"`` (static slopes, no
    preload).  The tangent stiffness is its negative.
    """
    ratios = system.static_ratios(override=ratio)
    geo = _geometry(system, ratios)
    t, q = _state_arrays(system, translations, quaternions)
    kin = _kinematics(geo, t, q)
    f, s, _ = _curve_eval(geo, kin.d)
    rs = geo.rot_rates
    if kind == "dynamic":
        s, rs = s * ratios[:, None], rs * ratios[:, None]
    elif kind == "geometric":
        s, rs = np.zeros_like(s), np.zeros_like(rs)
    elif kind == "material":
        f = np.zeros_like(f)
    elif kind != "static":
        raise ModelError(f"unknown tangent kind {kind!r}", field="kind",
                         hint="static, dynamic, geometric or material")
    return _full_jacobian(geo, kin, q, f, s, rs, material=kind == "material")


def _full_jacobian(geo, kin, q, f, s, rot_slopes, *, material=False):
    """:func:`_jacobian` plus the rotational rates' part (their moments at the state: zero for ``material``)."""
    jac = _jacobian(geo, kin, f, s)
    if not _has_rot(geo):
        return jac
    rot = _rotations_of(geo, q)
    moments = np.zeros((len(geo.base), 3)) if material else _rot_residual(geo, kin, rot, geo.rot_rates)[1]
    return jac + _rot_jacobian(geo, kin, rot, moments, rot_slopes)


# ---- results --------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MountState:
    """One mount at an operating point (local P, Q, R axes, fixed to its base side).

    Attributes
    ----------
    name : str
    deflection : (3,) float, m
    force : (3,) float, N: the restoring force of the curve (positive for positive deflection)
    tangent_rates : (3,) float, N/m: static tangent rates (curve slopes; ``rates / ratio`` without a curve)
    segment : (3,) int: the curve segment the slope is taken from (-1: no curve)
    limit_used : (3,) float or None per axis, or None: deflection / the limit on its side (1 = at the limit)
    on_stop : (3,) bool: beyond the curve's outermost breakpoints (on the end segments' continuation)
    rotation : (3,) float, rad: the relative rotation vector in the mount axes, ``A0^T log(R_B^T R_C)``
    moment : (3,) float, N*m: the restoring moment of the rotational rates about P, Q, R
        (``rotational_rates / ratio * rotation``; zeros without rotational rates)
    """

    name: str
    deflection: tuple
    force: tuple
    tangent_rates: tuple
    segment: tuple
    limit_used: tuple | None
    on_stop: tuple
    rotation: tuple = (0.0, 0.0, 0.0)
    moment: tuple = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TangentModes:
    """Modes of ``K v = lambda M v`` with a possibly non-symmetric tangent K.

    Attributes
    ----------
    omega2 : (6n,) float, rad^2/s^2, ascending (real parts)
    vectors : (6n, 6n) float: columns, real parts, largest DOF = +1
    complex : bool: an eigenvalue has an imaginary part above :data:`COMPLEX_RTOL` of its modulus
    max_imag_ratio : float: the largest |Im lambda| / |lambda|
    symmetric : bool: K was symmetric (solved with eigh exactly like ``solve``)
    """

    omega2: np.ndarray
    vectors: np.ndarray
    complex: bool
    max_imag_ratio: float
    symmetric: bool

    @property
    def frequencies_hz(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.omega2, 0.0)) / (2 * np.pi)


def tangent_modes(m: np.ndarray, k: np.ndarray, dof_names=None) -> TangentModes:
    """Modes of the tangent (general eigenproblem; eigh when K is symmetric to round-off)."""
    scale = np.abs(k).max()
    if np.abs(k - k.T).max() <= SYMMETRIC_RTOL * scale:
        md = linear.modes(m, 0.5 * (k + k.T), dof_names=dof_names)
        return TangentModes(omega2=md.omega2, vectors=linear.normalize(md.vectors, "largest"), complex=False,
                            max_imag_ratio=0.0, symmetric=True)
    lam, vec = np.linalg.eig(np.linalg.solve(m, k))  # M positive definite: the standard problem, numpy only
    ratio = np.abs(lam.imag) / np.maximum(np.abs(lam), np.finfo(float).tiny)
    order = np.argsort(lam.real)
    lam, vec, ratio = lam[order], vec[:, order], ratio[order]
    if np.any(lam.real <= 0):
        raise ModelError("the tangent stiffness at this operating point has a zero or negative eigenvalue "
                         "(the mounts do not hold the bodies there)", field="mounts",
                         hint="check the curves and the load case")
    v = vec.real
    # each column's phase: rotate so that its largest entry is real before taking the real part
    idx = np.argmax(np.abs(vec), axis=0)
    lead = vec[idx, np.arange(vec.shape[1])]
    v = (vec * (np.abs(lead) / lead)[None, :]).real
    return TangentModes(omega2=lam.real, vectors=linear.normalize(v, "largest"),
                        complex=bool(np.any(ratio > COMPLEX_RTOL)), max_imag_ratio=float(ratio.max()),
                        symmetric=False)


@dataclass(frozen=True)
class OperatingPoint:
    """The static equilibrium of one load case and the tangent modes there.

    Attributes
    ----------
    system : EngineSystem
    case : LoadCase
    converged : bool
    iterations : int: Newton iterations over all load steps
    load_reached : float: the fraction of the load at which the last converged state holds (1 when converged)
    residual_norm : float, N: the scaled residual left (moments divided by the mounts' RMS lever)
    translations : (n, 3) float, m: each body's C.G. translation, global axes
    quaternions : (n, 4) float: each body's rotation (w, x, y, z)
    mounts : tuple of MountState
    ratios : (m,) float: each mount's dynamic/static ratio
    mass_matrix : (6n, 6n): rotational blocks R I R^T at the operating point
    static_stiffness : (6n, 6n): static tangent (curve slopes + preload), non-symmetric in general
    dynamic_stiffness : (6n, 6n): dynamic tangent (slopes x ratio + preload)
    geometric_stiffness : (6n, 6n): the preload part of both
    modes : TangentModes: of the dynamic tangent (the modes at this operating point)
    static_modes : TangentModes: of the static tangent (what a settled MuJoCo model linearizes to)
    kinetic_energy_percent : (6n modes, 6n DOF)
    """

    system: EngineSystem
    case: LoadCase
    converged: bool
    iterations: int
    load_reached: float
    residual_norm: float
    translations: np.ndarray
    quaternions: np.ndarray
    mounts: tuple
    ratios: np.ndarray
    mass_matrix: np.ndarray = field(repr=False)
    static_stiffness: np.ndarray = field(repr=False)
    dynamic_stiffness: np.ndarray = field(repr=False)
    geometric_stiffness: np.ndarray = field(repr=False)
    modes: TangentModes | None = field(repr=False)
    static_modes: TangentModes | None = field(repr=False)
    kinetic_energy_percent: np.ndarray | None = field(repr=False)

    @property
    def rotation_vectors(self) -> np.ndarray:
        """(n, 3) rad: each body's rotation vector, global axes."""
        return _rotvec_from_quat(self.quaternions)

    @property
    def displacement(self) -> np.ndarray:
        """(6n,) m and rad: per body the C.G. translation and rotation vector."""
        return np.hstack([self.translations, self.rotation_vectors]).ravel()

    @property
    def cg_displacement(self) -> np.ndarray:
        """(6,) the engine's C.G. translation (m) and rotation vector (rad), global axes."""
        return self.displacement[:6]

    @property
    def rotations(self) -> np.ndarray:
        """(n, 3, 3) each body's rotation matrix."""
        return np.eye(3) + _rot_minus_identity(self.quaternions)

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.modes.frequencies_hz if self.modes is not None else np.array([])

    @property
    def max_mount_force(self) -> float:
        return float(max((np.max(np.abs(ms.force)) for ms in self.mounts), default=0.0))


def _limit_used(mount: Mount, d):
    if all(lim is None for lim in mount.limits):
        return None
    out = []
    for lim, x in zip(mount.limits, d):
        if lim is None:
            out.append(None)
        else:
            out.append(float(x / lim[1]) if x >= 0 else float(x / lim[0]))
    return tuple(out)


def _on_stop(mount: Mount, d):
    return tuple(bool(c is not None and (x > c.deflection[-1] or x < c.deflection[0]))
                 for c, x in zip(mount.curves, d))


def _scaled_norm(r, length):
    r = r.reshape(-1, 6)
    return float(max(np.abs(r[:, :3]).max(), np.abs(r[:, 3:]).max() / length))


def _held_masks(system):
    """(6n,) bool of the held DOF, or None when every body has six."""
    if not system.is_reduced:
        return None
    held = np.ones(system.n_coordinates, dtype=bool)
    held[system.free_index] = False
    return held


def _project_held(q, held):
    """Quaternions whose rotation vectors have the held rotations' components exactly 0 (a body with some
    rotations held turns about the free axes only; composing turns would leave a second-order held part)."""
    if held is None:
        return q
    hr = held.reshape(-1, 6)[:, 3:]
    if not hr.any():
        return q
    phi = _rotvec_from_quat(q)
    phi[hr] = 0.0
    return _quat_from_rotvec(phi)


def _newton(system, geo, loads, t, q, load, max_iter, budget):
    """Newton from (t, q) at ``load``; returns (t, q, converged, iterations, residual norm).  Held DOF (a body
    with fewer than six) stay at 0: their residual (the guide's reaction) is left out and the step is solved
    on the free DOF only."""
    held = _held_masks(system)
    free = None if held is None else np.flatnonzero(~held)
    target = load * loads
    lscale = _scaled_norm(target.ravel(), geo.length) if np.any(target) else 0.0

    rotational = _has_rot(geo)

    def evaluate(t_, q_):
        kin = _kinematics(geo, t_, q_)
        f, s, _ = _curve_eval(geo, kin.d)
        r = target + _mount_residual(geo, kin, f)
        fscale = np.abs(f).max() if f.size else 0.0
        if rotational:
            rm, g = _rot_residual(geo, kin, _rotations_of(geo, q_), geo.rot_rates)
            r = r + rm
            fscale = max(fscale, np.abs(g).max() / geo.length)  # moments / L, as the residual's norm
        r = r.ravel()
        if held is not None:
            r[held] = 0.0
        return kin, f, s, r, max(lscale, fscale, np.finfo(float).tiny)

    kin, f, s, r, ref = evaluate(t, q)
    norm = _scaled_norm(r, geo.length)
    iters = 0
    polished = False
    while iters < min(max_iter, budget):
        if norm <= RESIDUAL_RTOL * ref:
            if polished or norm == 0.0:
                return t, q, True, iters, norm
            polished = True
        jac = _full_jacobian(geo, kin, q, f, s, geo.rot_rates)
        try:
            if free is None:
                step = -np.linalg.solve(jac, r)
            else:
                step = np.zeros_like(r)
                step[free] = -np.linalg.solve(jac[np.ix_(free, free)], r[free])
        except np.linalg.LinAlgError:
            return t, q, False, iters, norm
        if not np.all(np.isfinite(step)):
            return t, q, False, iters, norm
        step = step.reshape(-1, 6)
        iters += 1
        alpha = 1.0
        for _ in range(30):  # backtracking: accept the first step that lowers the residual
            t_new = t + alpha * step[:, :3]
            q_new = _quat_mul(_quat_from_rotvec(alpha * step[:, 3:]), q)
            q_new /= np.linalg.norm(q_new, axis=1, keepdims=True)
            q_new = _project_held(q_new, held)
            kin_n, f_n, s_n, r_n, ref_n = evaluate(t_new, q_new)
            norm_n = _scaled_norm(r_n, geo.length)
            if norm_n < norm or (polished and norm_n <= norm) or norm_n <= RESIDUAL_RTOL * ref_n:
                break
            alpha *= 0.5
        else:
            # no decrease at all: at round-off (converged) or stuck
            return t, q, norm <= RESIDUAL_RTOL * ref, iters, norm
        t, q, kin, f, s, r, ref, norm = t_new, q_new, kin_n, f_n, s_n, r_n, ref_n, norm_n
    return t, q, norm <= RESIDUAL_RTOL * ref, iters, norm


def equilibrium(system: EngineSystem, case: LoadCase | str, *, ratio: float | None = None,
                modes: bool = True) -> OperatingPoint:
    """The static equilibrium of ``case`` (a LoadCase or the name of one of ``system.load_cases``).

    Parameters
    ----------
    ratio : float, optional
        A command's ``--ratio`` (see :meth:`EngineSystem.static_ratios`: a mount's own ratio, else this, else
        the file's ``static_ratio``, else 1.4).  It sets the linear static rates of axes without a curve and
        the dynamic tangent (slopes x ratio).
    modes : bool
        Also the tangent matrices and modes (skipped when the case did not converge).
    """
    if isinstance(case, str):
        case = system.load_case(case)
    ratios = system.static_ratios(override=ratio)
    geo = _geometry(system, ratios)
    loads = _loads(system, geo, case)
    t, q = _state_arrays(system, None, None)
    done, step, total, norm = 0.0, 1.0, 0, 0.0
    converged = True
    while done < 1.0:
        trial = min(1.0, done + step)
        t_n, q_n, ok, it, norm_n = _newton(system, geo, loads, t, q, trial, NEWTON_ITERATIONS,
                                           MAX_TOTAL_ITERATIONS - total)
        total += it
        if ok:
            t, q, done, norm = t_n, q_n, trial, norm_n
            step = min(1.0, 2.0 * step)
        else:
            step *= 0.5
            norm = norm_n
            if step < MIN_LOAD_STEP or total >= MAX_TOTAL_ITERATIONS:
                converged = False
                break
    kin = _kinematics(geo, t, q)
    f, s, seg = _curve_eval(geo, kin.d)
    psi = _rotations_of(geo, q).psi if _has_rot(geo) else np.zeros((len(system.mounts), 3))
    mounts = tuple(MountState(name=m.name, deflection=tuple(kin.d[j].tolist()), force=tuple(f[j].tolist()),
                              tangent_rates=tuple(s[j].tolist()), segment=tuple(int(v) for v in seg[j]),
                              limit_used=_limit_used(m, kin.d[j]), on_stop=_on_stop(m, kin.d[j]),
                              rotation=tuple(psi[j].tolist()), moment=tuple((geo.rot_rates[j] * psi[j]).tolist()))
                   for j, m in enumerate(system.mounts))
    mass = ks = kd = kg = md = sm = ke = None
    if modes and converged:
        free = system.free_index
        sub = (lambda a: a) if not system.is_reduced else (lambda a: a[np.ix_(free, free)])  # the free DOF
        mass = sub(_mass_matrix(geo, q))
        rr = geo.rot_rates
        ks = sub(-_full_jacobian(geo, kin, q, f, s, rr))
        kd = sub(-_full_jacobian(geo, kin, q, f, s * ratios[:, None], rr * ratios[:, None]))
        kg = sub(-_full_jacobian(geo, kin, q, f, np.zeros_like(s), np.zeros_like(rr)))
        md = tangent_modes(mass, kd, system.dof_names)
        sm = tangent_modes(mass, ks, system.dof_names)
        ke = properties.kinetic_energy_percent(mass, md.vectors)
    return OperatingPoint(system=system, case=case, converged=converged, iterations=total,
                          load_reached=done, residual_norm=norm if converged else norm,
                          translations=t, quaternions=q, mounts=mounts, ratios=ratios, mass_matrix=mass,
                          static_stiffness=ks, dynamic_stiffness=kd, geometric_stiffness=kg, modes=md,
                          static_modes=sm, kinetic_energy_percent=ke)


def _mass_matrix(geo: _Geometry, q) -> np.ndarray:
    rot = np.eye(3) + _rot_minus_identity(q)
    m = np.zeros((6 * geo.n, 6 * geo.n))
    for i in range(geo.n):
        m[6 * i:6 * i + 3, 6 * i:6 * i + 3] = geo.mass[i] * np.eye(3)
        ii = rot[i] @ geo.inertia[i] @ rot[i].T
        m[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = 0.5 * (ii + ii.T)
    return m


def static(system: EngineSystem, case: LoadCase | str | None = None, *, ratio: float | None = None,
           modes: bool = True) -> OperatingPoint:
    """The static equilibrium of ``system`` under gravity alone (``case`` None: the weight, nothing else) or
    under ``case`` (a :class:`LoadCase` or the name of one of ``system.load_cases``): mount curves followed
    exactly (Newton on the nonlinear model), mount forces, deflections and the tangent modes there.
    ``engsim.static``; the command ``engsim static``.  See :func:`equilibrium`."""
    if case is None:
        case = LoadCase(name="gravity", gravity=True)
    return equilibrium(system, case, ratio=ratio, modes=modes)


def operating_points(system: EngineSystem, cases=None, *, ratio: float | None = None) -> tuple:
    """:func:`equilibrium` of every named case (None: all of ``system.load_cases``)."""
    names = system.load_case_names if cases is None else tuple(cases)
    return tuple(equilibrium(system, system.load_case(n), ratio=ratio) for n in names)


def tangent_system(op: OperatingPoint) -> EngineSystem:
    """The linear system of the operating point: the deflected geometry with the dynamic tangent rates.

    Bodies at their displaced C.G.s with inertia ``R I R^T``; mounts at their carried attachment points, with
    the axes turned with their base side, rates = the dynamic tangent rates (static slopes x ratio) and the
    mount's ratio, so that its static rates are the curve slopes.  The mounts' assembled stiffness is the
    material part of the dynamic tangent; what no mount rate can carry is the system's ``preload_stiffness``:
    ``op.dynamic_stiffness`` minus that assembly, so that the system's whole K
    (:func:`engsim.analysis.linear.stiffness_matrix`) is the dynamic tangent to round-off.  For mounts on
    ground it is the preload's geometric stiffness ``op.geometric_stiffness`` (to round-off); a mount between
    two bodies adds the turn of its base side's axes under its deflection (slope x deflection terms).  Every
    analysis of the system (``solve``, ``frf``, ``optimize``, sensitivities) includes it and holds it fixed
    as mount or body values change.  Damping is kept as it is; the load cases are not carried (the operating
    point is already in the model).  Named points move with their bodies.
    """
    if not op.converged:
        raise ModelError(f"load case {op.case.name!r} did not converge: no tangent model", field="case",
                         hint="see engsim static for the iterations")
    system = op.system
    rot = op.rotations
    bodies = []
    for i, b in enumerate(system.all_bodies):
        ii = rot[i] @ b.inertia_array @ rot[i].T
        bodies.append(RigidBody(mass=b.mass, inertia=0.5 * (ii + ii.T), cg=b.cg_array + op.translations[i],
                                principal_angles_deg=None, name=b.name, dofs=b.dofs))
    geo = _geometry(system, op.ratios)
    kin = _kinematics(geo, op.translations, op.quaternions)
    cg_now = np.array([b.cg for b in bodies])
    mounts = []
    for j, m in enumerate(system.mounts):
        a = kin.a[j]
        pos = cg_now[geo.carried[j]] + kin.r_c[j]
        rates = np.asarray(op.mounts[j].tangent_rates) * op.ratios[j]
        kw = dict(position=pos, rates=rates, viscous=m.viscous, structural=m.structural, name=m.name,
                  between=m.between, static_ratio=float(op.ratios[j]), rotational_rates=m.rotational_rates,
                  rotational_viscous=m.rotational_viscous, rotational_structural=m.rotational_structural)
        try:
            mounts.append(Mount(axes=tuple(tuple(a[:, k]) for k in range(3)), **kw))
        except TypeError:  # a model without mount axes: angles from the rotation
            from engsim.model.orientation import angles_from_rotation
            mounts.append(Mount(angles_deg=angles_from_rotation(a), **kw))
    extra = {k: getattr(system, k) for k in ("up", "crank_axis") if hasattr(system, k)}
    if getattr(system, "points", ()):  # named points moved rigidly with their bodies: R r from the new C.G.
        extra["points"] = tuple(dataclasses.replace(p, position=tuple(
            cg_now[i] + rot[i] @ (np.array(p.position) - system.all_bodies[i].cg_array)))
            for p, i in ((p, system.body_index(p.body)) for p in system.points))
    plain = EngineSystem(body=bodies[0], mounts=tuple(mounts), gravity=system.gravity,
                         title=f"{system.title} at {op.case.name}", cradle=system.cradle, bodies=tuple(bodies[1:]),
                         static_ratio=system.static_ratio, **extra)
    # each mount's static force in global axes (A f): a motion that turns the base side turns it
    preload = np.einsum("mij,mj->mi", kin.a, np.array([ms.force for ms in op.mounts], float))
    extra_k = op.dynamic_stiffness - linear.stiffness_matrix(plain)
    if plain.is_reduced:  # the preload stiffness is on the 6n coordinates (zero on the held DOF)
        full = np.zeros((plain.n_coordinates, plain.n_coordinates))
        full[np.ix_(plain.free_index, plain.free_index)] = extra_k
        extra_k = full
    return dataclasses.replace(plain, preload_stiffness=extra_k, preload_forces=preload)


def case_system(system: EngineSystem, case: str, *, ratio: float | None = None) -> EngineSystem:
    """The tangent system (:func:`tangent_system`, with its ``preload_stiffness``) of the load case named
    ``case``: what ``frf --case`` and ``optimize --case`` work on.  ModelError for an unknown case (naming the known ones) or one that does not
    converge."""
    return tangent_system(equilibrium(system, system.load_case(case), ratio=ratio))


def solve_at(system: EngineSystem, case: str, *, ratio: float | None = None, crank_axis=None):
    """``solve`` at the operating point of ``case``: returns ``(Solution, OperatingPoint)``.

    The Solution is that of the tangent system (deflected geometry, dynamic tangent rates) with its stiffness
    matrix replaced by the whole dynamic tangent (material + the preload's geometric stiffness; the general
    eigenproblem, so its frequencies are those of ``engsim static``), its modes and kinetic energies from that,
    and the elastic axes and the eTRA from its symmetric part.  The static deflection and the per-mode mount
    forces are those of the tangent system's mounts (material part).
    """
    import dataclasses

    from engsim.analysis.solution import solve
    op = equilibrium(system, system.load_case(case), ratio=ratio)
    ts = tangent_system(op)
    sol = solve(ts, crank_axis=crank_axis)
    k = op.dynamic_stiffness
    md = op.modes
    vec = md.vectors / np.sqrt(np.einsum("ia,ij,ja->a", md.vectors, op.mass_matrix, md.vectors))[None, :]
    ksym = 0.5 * (k + k.T)
    axes = {} if system.body.is_reduced else {
        "elastic": properties.elastic_axes(ksym[:6, :6]),
        "etra": properties.elastic_torque_roll_axis(ksym[:6, :6], sol.crank_axis)}
    sol = dataclasses.replace(
        sol, stiffness_matrix=k, modes=linear.Modes(omega2=md.omega2, vectors=vec),
        kinetic_energy_percent=properties.kinetic_energy_percent(op.mass_matrix, vec),
        mount_forces=properties.mount_forces(ts, md.vectors), mount_moments=properties.mount_moments(ts, md.vectors),
        **axes)
    return sol, op
