"""MuJoCo rollouts of the engine model, in the analytic DOF coordinates.

The free joint's state is ``qpos = (position of the C.G., quaternion w x y z)``
and ``qvel = (linear velocity in world axes, angular velocity in BODY axes)``.
The analytic DOF ``x = (t, theta)`` are the C.G. translation and the rotation
vector of the body's orientation (axis * angle, the same in world and body
axes), and the analytic velocities are ``(v, omega_world)``; the conversions
below are explicit.  Runs are batched with :func:`mujoco.rollout.rollout`
(threads = cores), with no Python loop per step.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

import mujoco
from mujoco import rollout as _rollout

from engsim.errors import SimulationError

__all__ = ["quat_from_rotvec", "rotvec_from_quat", "quat_to_matrix", "initial_states", "Trajectory",
           "run", "dof_jacobian", "STATE_SPEC"]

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
    """(6, 6) ``E`` with ``xdot = E qvel`` at orientation ``quat`` (body origin at the C.G.).

    ``E = blockdiag(I, R)``: linear velocity is already in world axes, the
    angular velocity is rotated from body to world axes.
    """
    e = np.eye(6)
    e[3:, 3:] = quat_to_matrix(quat)
    return e


def _layout(model):
    """Column offsets of time, qpos and qvel in a FULLPHYSICS state (they lead it)."""
    t_size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    return 0, t_size, t_size + model.nq


def initial_states(model, cg, x0, v0=None) -> np.ndarray:
    """Full-physics initial states (nbatch, nstate) from analytic DOF.

    Parameters
    ----------
    x0 : (nbatch, 6) float, m and rad -- displacement from the equilibrium
    v0 : (nbatch, 6) float, m/s and rad/s (world axes), optional
    """
    x0 = np.atleast_2d(np.asarray(x0, float))
    v0 = np.zeros_like(x0) if v0 is None else np.atleast_2d(np.asarray(v0, float))
    data = mujoco.MjData(model)
    size = mujoco.mj_stateSize(model, STATE_SPEC)
    out = np.empty((len(x0), size))
    for i, (x, v) in enumerate(zip(x0, v0)):
        mujoco.mj_resetData(model, data)
        q = quat_from_rotvec(x[3:])
        data.qpos[:3] = np.asarray(cg) + x[:3]
        data.qpos[3:7] = q
        data.qvel[:3] = v[:3]
        data.qvel[3:6] = quat_to_matrix(q).T @ v[3:]  # world -> body axes
        mujoco.mj_getState(model, data, out[i], STATE_SPEC)
    return out


@dataclass(frozen=True)
class Trajectory:
    """Batched run in analytic coordinates.

    Attributes
    ----------
    time : (nstep,) float, s
    x : (nbatch, nstep, 6) float -- displacement from the reference pose (m, rad)
    v : (nbatch, nstep, 6) float -- velocities (m/s, rad/s, world axes)
    """

    time: np.ndarray
    x: np.ndarray
    v: np.ndarray


def run(model, cg, x0, v0=None, *, duration: float, decimate: int = 1, threads: int | None = None,
        wrench=None) -> Trajectory:
    """Runs from analytic initial conditions with ``mujoco.rollout``.

    ``wrench`` (nbatch, nstep, 6), optional: force (N) and torque (N*m) in world
    axes applied at the engine's C.G. during each step (``xfrc_applied``); free
    runs without it.

    Raises
    ------
    SimulationError
        On NaN/inf states or on MuJoCo's automatic reset after a divergence,
        with a suggested timestep.
    """
    init = initial_states(model, cg, x0, v0)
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
            control = np.zeros((len(init), nstep, 6 * model.nbody))
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "engine")
            control[:, :, 6 * body:6 * body + 6] = wrench[:, :nstep]
            state, _ = _rollout.rollout(model, datas, init, control,
                                        control_spec=mujoco.mjtState.mjSTATE_XFRC_APPLIED, nstep=nstep)
    finally:
        mujoco.set_mju_user_warning(previous)
    _check_finite(model, state, init, warnings_seen)
    t0, iq, iv = _layout(model)
    state = state[:, decimate - 1::decimate]
    pos = state[..., iq:iq + 3] - np.asarray(cg)
    quat = state[..., iq + 3:iq + 7]
    rot = rotvec_from_quat(quat)
    vel_w = np.einsum("...ij,...j->...i", quat_to_matrix(quat), state[..., iv + 3:iv + 6])
    time = state[0, :, 0] - init[0, 0]
    return Trajectory(time=time, x=np.concatenate([pos, rot], -1),
                      v=np.concatenate([state[..., iv:iv + 3], vel_w], -1))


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
