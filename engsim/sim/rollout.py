"""MuJoCo rollouts of a system of free bodies, in the analytic DOF coordinates.

Each body's free joint has ``qpos = (position of its C.G., quaternion w x y z)``
and ``qvel = (linear velocity in world axes, angular velocity in BODY axes)``.
The analytic DOF of a body ``x = (t, theta)`` are its C.G. translation and the
rotation vector of its orientation (axis * angle, the same in world and body
axes), and the analytic velocities are ``(v, omega_world)``; the conversions
below are explicit, body by body.  A system of n bodies has 6n DOF, body after
body in the order of the model's free joints (:func:`engsim.sim.spec.build_spec`
adds them in the order of ``system.all_bodies``).  Runs are batched with
:func:`mujoco.rollout.rollout` (threads = cores), with no Python loop per step.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

import mujoco
from mujoco import rollout as _rollout

from engsim.errors import OptionError, SimulationError

__all__ = ["quat_from_rotvec", "rotvec_from_quat", "quat_to_matrix", "initial_states", "analytic_state",
           "Trajectory", "run", "dof_jacobian", "n_bodies", "STATE_SPEC"]

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


def quat_from_rotvec(theta) -> np.ndarray:
    """(..., 4) quaternion w x y z of the rotation vector ``theta`` (..., 3)."""
    theta = np.asarray(theta, float)
    ang = np.linalg.norm(theta, axis=-1, keepdims=True)
    half = 0.5 * ang
    safe = np.where(ang > 0, ang, 1.0)
    # sin(half)/ang -> 1/2 as ang -> 0
    k = np.where(ang > 1e-8, np.sin(half) / safe, 0.5 - ang ** 2 / 48)
    return np.concatenate([np.cos(half), k * theta], axis=-1)


def rotvec_from_quat(q) -> np.ndarray:
    """(..., 3) rotation vector of quaternion(s) ``q`` (..., 4), w x y z."""
    q = np.asarray(q, float)
    q = q * np.where(q[..., :1] < 0, -1.0, 1.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    ang = 2 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-12, ang / np.where(s > 0, s, 1.0), 2.0 / q[..., :1])
    return k * v


def quat_to_matrix(q) -> np.ndarray:
    """(..., 3, 3) rotation matrices of quaternions (..., 4), w x y z."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def dof_jacobian(quat) -> np.ndarray:
    """``E`` with ``xdot = E qvel`` at orientation(s) ``quat`` (body origins at the C.G.s).

    ``quat`` (4,) gives the (6, 6) of one body, (n, 4) the (6n, 6n) block
    diagonal of n bodies: ``E = blockdiag(I, R_1, I, R_2, ...)`` (linear
    velocity is already in world axes, the angular velocity is rotated from
    body to world axes).
    """
    q = np.asarray(quat, float)
    quats = q.reshape(-1, 4)
    e = np.eye(6 * len(quats))
    for i, r in enumerate(quat_to_matrix(quats)):
        e[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = r
    return e


def _layout(model):
    """Column offsets of time, qpos and qvel in a FULLPHYSICS state (they lead it)."""
    t_size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    return 0, t_size, t_size + model.nq


def n_bodies(model) -> int:
    """Number of free bodies of an engsim model (its joints are all free joints)."""
    nj = int(model.njnt)
    free = mujoco.mjtJoint.mjJNT_FREE
    if nj == 0 or model.nq != 7 * nj or model.nv != 6 * nj or any(int(t) != free for t in model.jnt_type):
        raise OptionError(f"expected a model of free bodies only (7 qpos, 6 qvel per joint), got nq={model.nq}, "
                          f"nv={model.nv}, {nj} joints; build it with engsim.sim.spec.build_model")
    return nj


def _positions(model, cg) -> np.ndarray:
    """(n, 3): the reference positions of the bodies' C.G.s (``cg`` (3,) for one body, (n, 3))."""
    n = n_bodies(model)
    if cg is None:
        return model.qpos0.reshape(n, 7)[:, :3].copy()
    pos = np.asarray(cg, float).reshape(-1, 3)
    if pos.shape != (n, 3):
        raise OptionError(f"expected the reference C.G. of each of the model's {n} bodies ({n} x 3 numbers), "
                          f"got shape {np.shape(cg)}")
    return pos


def _set(data, pos, x, v):
    """Write analytic DOF ``x`` and velocities ``v`` (6n,) into ``data.qpos/qvel``."""
    for i, p in enumerate(pos):
        xi, vi = x[6 * i:6 * i + 6], v[6 * i:6 * i + 6]
        q = quat_from_rotvec(xi[3:])
        data.qpos[7 * i:7 * i + 3] = p + xi[:3]
        data.qpos[7 * i + 3:7 * i + 7] = q
        data.qvel[6 * i:6 * i + 3] = vi[:3]
        data.qvel[6 * i + 3:6 * i + 6] = quat_to_matrix(q).T @ vi[3:]  # world -> body axes


def initial_states(model, cg, x0, v0=None) -> np.ndarray:
    """Full-physics initial states (nbatch, nstate) from analytic DOF.

    Parameters
    ----------
    model : MjModel of n free bodies
    cg : (3,) or (n, 3) float, m, or None
        Reference positions of the bodies' C.G.s (None: the model's ``qpos0``).
    x0 : (nbatch, 6n) float, m and rad -- displacement from the reference pose
    v0 : (nbatch, 6n) float, m/s and rad/s (world axes), optional
    """
    pos = _positions(model, cg)
    nd = 6 * len(pos)
    x0 = np.atleast_2d(np.asarray(x0, float))
    v0 = np.zeros_like(x0) if v0 is None else np.atleast_2d(np.asarray(v0, float))
    if x0.shape[-1] != nd or v0.shape != x0.shape:
        raise OptionError(f"initial states need {nd} DOF each (6 per body), got x0 {x0.shape} and v0 {v0.shape}")
    data = mujoco.MjData(model)
    size = mujoco.mj_stateSize(model, STATE_SPEC)
    out = np.empty((len(x0), size))
    for i, (x, v) in enumerate(zip(x0, v0)):
        mujoco.mj_resetData(model, data)
        _set(data, pos, x, v)
        mujoco.mj_getState(model, data, out[i], STATE_SPEC)
    return out


def analytic_state(model, cg, qpos, qvel):
    """Analytic ``(x, v)`` (..., 6n) of ``qpos`` (..., 7n) and ``qvel`` (..., 6n)."""
    pos = _positions(model, cg)
    n = len(pos)
    qpos = np.asarray(qpos, float)
    qvel = np.asarray(qvel, float)
    qp = qpos.reshape(qpos.shape[:-1] + (n, 7))
    qv = qvel.reshape(qvel.shape[:-1] + (n, 6))
    quat = qp[..., 3:7]
    rot = rotvec_from_quat(quat)
    vel_w = np.einsum("...ij,...j->...i", quat_to_matrix(quat), qv[..., 3:6])
    x = np.concatenate([qp[..., :3] - pos, rot], -1)
    v = np.concatenate([qv[..., :3], vel_w], -1)
    return x.reshape(qpos.shape[:-1] + (6 * n,)), v.reshape(qvel.shape[:-1] + (6 * n,))


@dataclass(frozen=True)
class Trajectory:
    """Batched run in analytic coordinates.

    Attributes
    ----------
    time : (nstep,) float, s
    x : (nbatch, nstep, 6n) float -- displacement from the reference pose (m, rad), body after body
    v : (nbatch, nstep, 6n) float -- velocities (m/s, rad/s, world axes)
    """

    time: np.ndarray
    x: np.ndarray
    v: np.ndarray


def run(model, cg, x0, v0=None, *, duration: float, decimate: int = 1, threads: int | None = None,
        wrench=None) -> Trajectory:
    """Runs from analytic initial conditions with ``mujoco.rollout``.

    ``cg``: (3,) or (n, 3) reference C.G. positions (None: the model's).
    ``wrench`` (nbatch, nstep, 6) or (nbatch, nstep, 6n), optional: force (N)
    and torque (N*m) in world axes applied at the C.G. of the first body
    (the engine), or of every body, during each step (``xfrc_applied``); free
    runs without it.

    Raises
    ------
    SimulationError
        On NaN/inf states or on MuJoCo's automatic reset after a divergence,
        with a suggested timestep.
    """
    pos = _positions(model, cg)
    init = initial_states(model, pos, x0, v0)
    nstep = int(round(duration / model.opt.timestep))
    threads = threads or os.cpu_count() or 1
    datas = [mujoco.MjData(model) for _ in range(min(threads, len(init)))]
    warnings_seen = []  # MuJoCo's own warnings go into the error message, not to stderr
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings_seen.append)
    try:
        if wrench is None:
            state, _ = _rollout.rollout(model, datas, init, nstep=nstep)
        else:
            wrench = np.asarray(wrench, float)
            nw = wrench.shape[-1] // 6
            if wrench.shape[-1] % 6 or nw not in (1, len(pos)):
                raise OptionError(f"wrench must have 6 (engine) or {6 * len(pos)} (every body) columns, "
                                  f"got {wrench.shape[-1]}")
            control = np.zeros((len(init), nstep, 6 * model.nbody))
            for i in range(nw):
                body = int(model.jnt_bodyid[i])
                control[:, :, 6 * body:6 * body + 6] = wrench[:, :nstep, 6 * i:6 * i + 6]
            state, _ = _rollout.rollout(model, datas, init, control,
                                        control_spec=mujoco.mjtState.mjSTATE_XFRC_APPLIED, nstep=nstep)
    finally:
        mujoco.set_mju_user_warning(previous)
    _check_finite(model, state, init, warnings_seen)
    t0, iq, iv = _layout(model)
    state = state[:, decimate - 1::decimate]
    x, v = analytic_state(model, pos, state[..., iq:iq + model.nq], state[..., iv:iv + model.nv])
    time = state[0, :, 0] - init[0, 0]
    return Trajectory(time=time, x=x, v=v)


def _check_finite(model, state, init, warnings_seen=()):
    bad = ~np.all(np.isfinite(state), axis=(1, 2))
    # MuJoCo resets the data (time back to 0) when accelerations blow up:
    # a run whose time does not keep increasing has been reset
    time = np.concatenate([init[:, None, 0], state[..., 0]], axis=1)
    reset = np.any(np.diff(time, axis=1) <= 0, axis=1)
    if np.any(bad | reset):
        h = model.opt.timestep
        raise SimulationError(
            f"the MuJoCo simulation diverged (NaN or automatic reset) in {int(np.sum(bad | reset))} of "
            f"{len(state)} runs at timestep {h:g} s"
            + (f" (MuJoCo: {warnings_seen[0].strip()})" if warnings_seen else "")
            + f"; use a smaller timestep (try {h / 4:g} s, or the RK4 integrator) or check the model for "
            "non-physical values")
