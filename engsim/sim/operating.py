"""Operating points on the MuJoCo side: loads, equilibrium, linearization and mount kinematics of a
curve model (``build_spec(curves=True)``, :mod:`engsim.sim.curves`).

Coordinates (the analytic side's, :mod:`engsim.analysis.operating_point`): per body the C.G.
translation and a SPATIAL rotation increment ``dphi`` (``R <- expm([dphi]x) R``, global axes);
generalized forces are the force and the couple about the C.G. in global axes.  MuJoCo's free joint
has the linear velocity in world axes and the angular velocity in BODY axes, so ``E = blockdiag(I,
R_1, I, R_2, ...)`` maps its velocities to these, and ``E^T`` (= ``E^-1``) its generalized forces.

Loads (pinned by issue 11): a case's couple and force on the engine and each body's inertial load
``-m a`` keep their directions in the global axes (``xfrc_applied``, at each body's C.G., which is
its body-frame origin); the weight is MuJoCo's gravity (``build_spec(gravity=True)``).  Such a
couple does no work on a conservative path in three dimensions, so the tangent stiffness is not
symmetric: it is kept whole.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import mujoco

from engsim.errors import SimulationError
from engsim.model.system import EngineSystem, LoadCase
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf

__all__ = ["case_wrench", "case_model", "settle_damping", "residual", "linearize_at", "solve_equilibrium",
           "perturb",
           "mount_kinematics", "mount_rotations", "MountMotion", "spatial_difference", "perturb_model",
           "model_difference", "EQUILIBRIUM_RTOL", "FD_EPS"]

#: Newton on MuJoCo's forces stops when the residual is below this fraction of the load scale (the largest
#: applied force or couple / lever, or the weight).  MuJoCo's forces have a round-off floor: the ulp of a
#: 100 m tendon length (1.4e-14 m) times rates up to 1e6 N/m over some hundred tendons, ~1e-7 N, i.e.
#: ~3e-11 of a 3.5 kN load; 1e-10 is above that floor and 1e-7 of the 0.1 % that verify --case asks.
EQUILIBRIUM_RTOL = 1e-10
#: ... or, for very stiff mounts, this many times that floor computed for the model: the ulp of the longest
#: tendon times the sum of the tendons' stiffnesses (a 2e7 N/m cradle mount puts it at 1.7e-9 of the weight).
ROUND_OFF_FACTOR = 4.0


def settle_damping(system: EngineSystem, w1: float) -> list:
    """(nf,) joint damping of about critical for a mode at ``w1`` rad/s on every body, for runs that settle to
    an equilibrium: the slowest decay is then close to that frequency (the largest a damping of this form can
    give it); no equilibrium moves."""
    extra = []
    for b in system.all_bodies:
        imax = float(np.linalg.eigvalsh(b.inertia_array).max())
        six = [2 * b.mass * w1] * 3 + [2 * imax * w1] * 3
        extra += [v for v, free in zip(six, b.free_mask) if free]  # one per free DOF (joint DOF of a reduced body)
    return extra


def _round_off_rtol(model, scale) -> float:
    """The residual's round-off floor relative to ``scale`` (see ROUND_OFF_FACTOR)."""
    if model.ntendon == 0:
        return 0.0
    lengths = np.asarray(model.tendon_lengthspring, float)
    ulp = float(np.spacing(max(float(np.abs(lengths).max()), 1.0)))
    return ROUND_OFF_FACTOR * ulp * float(np.abs(model.tendon_stiffness).sum()) / scale
#: Central-difference step of the linearization (m and rad): truncation ~eps^2 (1e-12 relative) against the
#: round-off of 100 m tendon lengths (1e-14 m / 1e-6 = 1e-8 relative); the measured K error is ~1e-9.
FD_EPS = 1e-6
_MAX_NEWTON = 60


def case_wrench(system: EngineSystem, case: LoadCase | None, torque=None) -> np.ndarray:
    """(n, 6) world-axes ``[force, couple]`` on each body's C.G. for ``xfrc_applied``: the case's force and
    couple on the engine plus ``torque`` (3,) N*m, and every body's ``-m a`` (``a = acceleration_g * g``)."""
    out = np.zeros((system.n_bodies, 6))
    if case is not None:
        out[0, :3] += case.force_array
        out[0, 3:] += case.torque_array
        a = case.acceleration_array * system.gravity
        for i, b in enumerate(system.all_bodies):
            out[i, :3] -= b.mass * a
    if torque is not None:
        out[0, 3:] += np.asarray(torque, float)
    return out


def case_model(system: EngineSystem, *, gravity: bool, damping: bool = False, ratio=None, timestep=None,
               integrator=None, extra_damping=None, base_inputs=()) -> mujoco.MjModel:
    """The curve model (physics only) of ``system``: static curves, gravity on or off; ``base_inputs`` as for
    :func:`engsim.sim.spec.build_spec` (moving base bodies)."""
    kw = {"base_inputs": base_inputs} if base_inputs else {}
    if timestep is not None:
        kw["timestep"] = timestep
    if integrator is not None:
        kw["integrator"] = integrator
    return mjcf.build_model(system, curves=True, ratio=ratio, gravity=gravity, damping=damping, visual=False,
                            extra_damping=extra_damping, **kw)


def residual(model, data, qpos, wrench, qvel=None) -> np.ndarray:
    """(6n,) the net generalized force (global axes) at ``qpos`` under ``wrench`` (n, 6): ``E^-T M qacc``
    ((nf,) with reduced bodies: their joints' generalized forces)."""
    data.qpos[:] = qpos
    data.qvel[:] = 0 if qvel is None else qvel
    _set_wrench(model, data, wrench)
    mujoco.mj_forward(model, data)
    mq = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mq)
    e = simulate.velocity_map(model, qpos)
    return e @ (mq @ data.qacc)  # E^-T = E for the orthogonal blocks


def _set_wrench(model, data, wrench):
    data.xfrc_applied[:] = 0
    if wrench is None:
        return
    w = np.asarray(wrench, float).reshape(-1, 6)
    bodies = [b.body for b in simulate.layout(model)]
    for i in range(len(w)):
        data.xfrc_applied[bodies[i]] = w[i]


def perturb(qpos, dx, nb) -> np.ndarray:
    """``qpos`` moved by ``dx`` (6n,): translations added, rotations ``R <- expm([dphi]x) R`` (spatial)."""
    q = np.array(qpos, float).reshape(nb, 7)
    d = np.asarray(dx, float).reshape(nb, 6)
    q[:, :3] += d[:, :3]
    for i in range(nb):
        dq = simulate.quat_from_rotvec(d[i, 3:])
        out = np.empty(4)
        mujoco.mju_mulQuat(out, dq, q[i, 3:7])
        q[i, 3:7] = out / np.linalg.norm(out)
    return q.ravel()


def perturb_model(model, qpos, dx) -> np.ndarray:
    """:func:`perturb` on ``model``'s layout: a free body as there, a reduced body's joints moved by its
    entries of ``dx`` (nf,)."""
    if simulate.all_free(model):
        return perturb(qpos, dx, simulate.n_bodies(model))
    q = np.array(qpos, float)
    d = np.asarray(dx, float)
    col = 0
    for b in simulate.layout(model):
        if b.free:
            q[b.qpos:b.qpos + 7] = perturb(q[b.qpos:b.qpos + 7], d[col:col + 6], 1)
        else:
            q[b.qpos:b.qpos + b.n] += d[col:col + b.n]
        col += b.n
    return q


def model_difference(model, qpos, qpos0) -> np.ndarray:
    """:func:`spatial_difference` on ``model``'s layout (..., nf): a free body as there, a reduced body's
    joint coordinates less ``qpos0``'s."""
    if simulate.all_free(model):
        return spatial_difference(qpos, qpos0, simulate.n_bodies(model))
    q = np.asarray(qpos, float)
    q0 = np.asarray(qpos0, float)
    out = []
    for b in simulate.layout(model):
        if b.free:
            out.append(spatial_difference(q[..., b.qpos:b.qpos + 7], q0[b.qpos:b.qpos + 7], 1))
        else:
            out.append(q[..., b.qpos:b.qpos + b.n] - q0[b.qpos:b.qpos + b.n])
    return np.concatenate(out, axis=-1)


def spatial_difference(qpos, qpos0, nb) -> np.ndarray:
    """(..., 6n): translation and spatial rotation vector ``log(R R0^T)`` of ``qpos`` (..., 7n) from ``qpos0``."""
    q = np.asarray(qpos, float)
    q = q.reshape(q.shape[:-1] + (nb, 7))
    q0 = np.asarray(qpos0, float).reshape(nb, 7)
    r = simulate.quat_to_matrix(q[..., 3:7])
    r0 = simulate.quat_to_matrix(q0[:, 3:7])
    rel = np.einsum("...ij,...kj->...ik", r, r0)
    rv = _rotvec_from_matrix(rel)
    out = np.concatenate([q[..., :3] - q0[:, :3], rv], axis=-1)
    return out.reshape(q.shape[:-2] + (6 * nb,))


def _rotvec_from_matrix(r):
    quat = np.empty(r.shape[:-2] + (4,))
    flat_r = r.reshape(-1, 9)
    flat_q = quat.reshape(-1, 4)
    for i in range(len(flat_r)):
        mujoco.mju_mat2Quat(flat_q[i], np.ascontiguousarray(flat_r[i]))
    return simulate.rotvec_from_quat(quat)


def linearize_at(model, qpos, wrench=None, *, eps: float = FD_EPS):
    """MuJoCo's ``(M, K)`` (6n, 6n) at ``qpos`` in the spatial coordinates of the module docstring:
    ``M = E M_q E^T`` from ``mj_fullM``; ``K = -d(residual force)/dx`` by central differences of
    ``qfrc_passive + qfrc_constraint + qfrc_actuator`` (the mounts, their rotational rates' actuators; the
    fixed-direction loads and the weight at the C.G. are constant in
    these coordinates) -- the whole, unsymmetrized matrix."""
    nd = simulate.n_dof(model)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    data.qvel[:] = 0
    _set_wrench(model, data, wrench)
    mujoco.mj_forward(model, data)
    mq = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mq)
    e = simulate.velocity_map(model, qpos)
    m = e @ mq @ e.T
    k = np.zeros((nd, nd))
    for j in range(nd):
        f = []
        for sgn in (1.0, -1.0):
            dx = np.zeros(nd)
            dx[j] = sgn * eps
            qp = perturb_model(model, qpos, dx)
            data.qpos[:] = qp
            mujoco.mj_forward(model, data)
            f.append(simulate.velocity_map(model, qp) @ (data.qfrc_passive + data.qfrc_constraint
                                                         + data.qfrc_actuator))
        k[:, j] = -(f[0] - f[1]) / (2 * eps)
    return m, k


def _load_scale(system, model, wrench):
    g = float(np.linalg.norm(model.opt.gravity)) * system.total_mass
    size = max(float(np.abs(np.array([m.position for m in system.mounts]) - system.body.cg_array).max()), 1e-3)
    w = np.asarray(wrench, float).reshape(-1, 6) if wrench is not None else np.zeros((1, 6))
    return max(g, float(np.abs(w[:, :3]).max()), float(np.abs(w[:, 3:]).max()) / size, 1e-9)


def solve_equilibrium(model, system: EngineSystem, wrench, qpos0=None, *, rtol: float = EQUILIBRIUM_RTOL):
    """MuJoCo's own static equilibrium under ``wrench`` (n, 6) and the model's gravity: Newton on
    :func:`residual` with the Jacobian of :func:`linearize_at`, backtracking on the residual's norm, and
    load stepping (gravity and wrench scaled together) when a full step fails.  Returns
    ``(qpos, iterations, residual norm / load scale)``.  Raises SimulationError when it does not converge."""
    nb = simulate.n_bodies(model)
    qpos = np.array(model.qpos0 if qpos0 is None else qpos0, float)
    data = mujoco.MjData(model)
    g0 = np.array(model.opt.gravity)
    wrench = np.zeros((nb, 6)) if wrench is None else np.asarray(wrench, float).reshape(nb, 6)
    scale = _load_scale(system, model, wrench)
    rtol = max(rtol, _round_off_rtol(model, scale))
    total = 0
    try:
        qpos_full, its, ok = _newton(model, data, qpos, wrench, scale, rtol, nb)
        total += its
        if ok:
            qpos = qpos_full
        else:  # load stepping from the start: gravity and the wrench scaled together
            for lam in np.linspace(0.125, 1.0, 8):
                model.opt.gravity[:] = lam * g0
                qpos, its, ok = _newton(model, data, qpos, lam * wrench, scale, rtol, nb)
                total += its
                if not ok:
                    raise SimulationError(f"MuJoCo's static equilibrium did not converge at {lam:.0%} of the "
                                          f"load in {_MAX_NEWTON} Newton iterations")
    finally:
        model.opt.gravity[:] = g0
    r = residual(model, data, qpos, wrench)
    return qpos, total, float(np.abs(r).max() / scale)


def _newton(model, data, qpos, wrench, scale, rtol, nb):
    q = np.array(qpos, float)
    r = residual(model, data, q, wrench)
    polished = False
    for it in range(1, _MAX_NEWTON + 1):
        if np.abs(r).max() <= rtol * scale:
            # one more full step once within the tolerance (a polish, as the analytic Newton does): the
            # tolerance is set by the stiffest mounts' round-off, and a soft DOF's residual below it can still
            # be a displacement error far above round-off; the step is kept while it stays within tolerance
            if polished:
                return q, it - 1, True
            polished = True
            try:
                dx = np.linalg.solve(linearize_at(model, q, wrench)[1], r)
            except np.linalg.LinAlgError:
                return q, it - 1, True
            trial = perturb_model(model, q, dx)
            rt = residual(model, data, trial, wrench)
            if np.abs(rt).max() <= rtol * scale:
                q, r = trial, rt
            continue
        _, k = linearize_at(model, q, wrench)
        try:
            dx = np.linalg.solve(k, r)
        except np.linalg.LinAlgError:
            return q, it, False
        step, norm0 = 1.0, float(np.linalg.norm(r))
        while True:
            trial = perturb_model(model, q, step * dx)
            rt = residual(model, data, trial, wrench)
            if np.linalg.norm(rt) < norm0 or np.abs(rt).max() <= rtol * scale:
                break
            step *= 0.5
            if step < 1e-4:  # no decrease along the Newton direction: at the round-off floor, or stuck
                return q, it, bool(np.abs(r).max() <= rtol * scale)
        q, r = trial, rt
    return q, _MAX_NEWTON, bool(np.abs(r).max() <= rtol * scale)


@dataclass(frozen=True)
class MountMotion:
    """Mount deflections and their rates along each mount's P, Q, R axes (the pinned mount model).

    deflection : (..., m, 3) m -- carried point relative to the base side, in the base's mount axes
    rate : (..., m, 3) m/s -- its time derivative (None without velocities)
    """

    deflection: np.ndarray
    rate: np.ndarray | None


def _body_states(system: EngineSystem, qpos, qvel=None) -> tuple:
    """The bodies' states from MuJoCo states ``qpos`` (..., 7n), ``qvel`` (..., 6n): the leading shape, the
    C.G. positions (..., n, 3), rotation matrices (..., n, 3, 3), and (None without ``qvel``) the velocities
    (..., n, 6, angular in body axes) and the angular velocities in world axes (..., n, 3)."""
    nb = system.n_bodies
    q = np.asarray(qpos, float)
    lead = q.shape[:-1]
    q = q.reshape(lead + (nb, 7))
    rot = simulate.quat_to_matrix(q[..., 3:7])
    v = w_world = None
    if qvel is not None:
        v = np.asarray(qvel, float).reshape(lead + (nb, 6))
        w_world = np.einsum("...ij,...j->...i", rot, v[..., 3:])
    return lead, q[..., :3], rot, v, w_world


def mount_kinematics(system: EngineSystem, qpos, qvel=None) -> MountMotion:
    """Deflections (and rates) of every mount at MuJoCo states ``qpos`` (..., 7n), ``qvel`` (..., 6n), the
    bodies' frames at their C.G.s (the pinned model: ``d = A^T (p_C - p_B)``, ``A = R_B A0``)."""
    lead, pos, rot, v, w_world = _body_states(system, qpos, qvel)
    cgs = mjcf.reference_positions(system)
    a0 = np.array([m.rotation for m in system.mounts])  # (m, 3, 3) columns P, Q, R
    top = system.topology
    defl = np.empty(lead + (system.n_mounts, 3))
    rate = None if v is None else np.empty_like(defl)
    for i, (m, (b, c)) in enumerate(zip(system.mounts, top)):
        p0 = np.array(m.position)
        arm_c = np.einsum("...ij,j->...i", rot[..., c, :, :], p0 - cgs[c])
        p_c = pos[..., c, :] + arm_c
        if b < 0:
            p_b, a = p0, a0[i]
            delta = p_c - p_b
            defl[..., i, :] = delta @ a
        else:
            arm_b = np.einsum("...ij,j->...i", rot[..., b, :, :], p0 - cgs[b])
            p_b = pos[..., b, :] + arm_b
            a = np.einsum("...ij,jk->...ik", rot[..., b, :, :], a0[i])
            delta = p_c - p_b
            defl[..., i, :] = np.einsum("...ji,...j->...i", a, delta)
        if rate is not None:
            v_c = v[..., c, :3] + np.cross(w_world[..., c, :], arm_c)
            if b < 0:
                rate[..., i, :] = v_c @ a
            else:
                v_b = v[..., b, :3] + np.cross(w_world[..., b, :], arm_b)
                rel = v_c - v_b - np.cross(w_world[..., b, :], delta)
                rate[..., i, :] = np.einsum("...ji,...j->...i", a, rel)
    return MountMotion(deflection=defl, rate=rate)



def mount_rotations(system: EngineSystem, qpos, qvel=None):
    """Relative rotations (and their rates) of every mount at MuJoCo states ``qpos`` (..., 7n), ``qvel``
    (..., 6n): ``psi = A0^T log(R_B^T R_C)``, the rotation vector of the carried body relative to the base in
    the mount's axes (what its rotational rates' site actuators measure, :mod:`engsim.sim.spec`), and
    ``A^T (w_C - w_B)`` (``A = R_B A0``; psi's rate to first order).  Returns ``(psi, rate)``, (..., m, 3)
    rad and rad/s (rate None without velocities)."""
    lead, _, rot, v, w_world = _body_states(system, qpos, qvel)
    a0 = np.array([m.rotation for m in system.mounts])
    psi = np.empty(lead + (system.n_mounts, 3))
    rate = None if v is None else np.empty_like(psi)
    for i, (b, c) in enumerate(system.topology):
        rel = rot[..., c, :, :] if b < 0 else np.einsum("...ji,...jk->...ik", rot[..., b, :, :], rot[..., c, :, :])
        psi[..., i, :] = _rotvec_from_matrix(rel) @ a0[i]
        if rate is not None:
            a = a0[i] if b < 0 else np.einsum("...ij,jk->...ik", rot[..., b, :, :], a0[i])
            dw = w_world[..., c, :] - (0.0 if b < 0 else w_world[..., b, :])
            rate[..., i, :] = np.einsum("...ji,...j->...i", a, dw) if b >= 0 else dw @ a
    return psi, rate
