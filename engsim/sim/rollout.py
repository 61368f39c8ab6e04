"""MuJoCo rollouts of a system of free bodies, in the analytic DOF coordinates.

Each body's free joint has ``qpos = (position of its C.G., quaternion w x y z)``
and ``qvel = (linear velocity in world axes, angular velocity in BODY axes)``.
The analytic DOF of a body ``x = (t, theta)`` are its C.G. translation and the
rotation vector of its orientation (axis * angle, the same in world and body
axes), and the analytic velocities are ``(v, omega_world)``; the conversions
below are explicit, body by body.  A system of n bodies has 6n DOF, body after
body in the order of the model's free joints (:func:`engsim.sim.spec.build_spec`
adds them in the order of ``system.all_bodies``).  A body with fewer than six
DOF is a set of slides and hinges (:func:`layout`): its analytic DOF are its
joint coordinates (hinge angles: the rotation vector to first order), so that
the state has the system's nf free DOF, engine first, each body in DOF order.
Runs are batched with :func:`mujoco.rollout.rollout` (threads = cores), with no
Python loop per step.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

import mujoco
from mujoco import rollout as _rollout

from engsim.errors import OptionError, SimulationError

__all__ = ["all_free", "layout", "input_joints", "free_equivalent", "BodyCoordinates", "n_dof", "velocity_map",
           "qpos_of", "quat_from_rotvec", "rotvec_from_quat", "quat_to_matrix", "initial_states", "analytic_state",
           "Trajectory", "run", "pool", "trajectory_bytes", "dof_jacobian", "n_bodies", "STATE_SPEC",
           "CHUNK_STEPS", "MAX_TRAJECTORY_BYTES"]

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


_DOFS = ("X", "Y", "Z", "THETAX", "THETAY", "THETAZ")


@dataclass(frozen=True)
class BodyCoordinates:
    """Where one system body's coordinates lie in a model: its MuJoCo body id, its first qpos and qvel
    addresses, and its free DOF (indices into X, Y, Z, THETAX, THETAY, THETAZ; all six for a free joint)."""

    body: int
    qpos: int
    qvel: int
    dofs: tuple
    free: bool

    @property
    def n(self) -> int:
        return len(self.dofs)


def layout(model) -> tuple:
    """The system bodies of an engsim model, in joint order (:class:`BodyCoordinates` each): a free joint, or
    the slides and hinges ``<body>_X`` ... ``<body>_THETAZ`` of a body with fewer than six DOF
    (:func:`engsim.sim.spec.build_spec`).  OptionError for a model with any other joint."""
    nj = int(model.njnt)
    out, j = [], 0
    free_t = mujoco.mjtJoint.mjJNT_FREE
    inputs = input_joints(model)
    nj -= len(inputs)
    while j < nj:
        body = int(model.jnt_bodyid[j])
        if int(model.jnt_type[j]) == free_t:
            out.append(BodyCoordinates(body, int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]), tuple(range(6)),
                                       True))
            j += 1
            continue
        bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or ""
        dofs = []
        start = j
        while j < nj and int(model.jnt_bodyid[j]) == body:
            jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
            tag = jname[len(bname) + 1:] if jname.startswith(bname + "_") else ""
            kind = int(model.jnt_type[j])
            if tag not in _DOFS:
                dofs = None
                break
            want = mujoco.mjtJoint.mjJNT_SLIDE if _DOFS.index(tag) < 3 else mujoco.mjtJoint.mjJNT_HINGE
            if kind != want or (dofs and _DOFS.index(tag) <= dofs[-1]):
                dofs = None
                break
            dofs.append(_DOFS.index(tag))
            j += 1
        if not dofs:
            raise OptionError(f"expected a model of engsim bodies only (free joints, or the slides and hinges "
                              f"<body>_X ... <body>_THETAZ of a reduced body), got nq={model.nq}, nv={model.nv}, "
                              f"{nj} joints; build it with engsim.sim.spec.build_model")
        out.append(BodyCoordinates(body, int(model.jnt_qposadr[start]), int(model.jnt_dofadr[start]), tuple(dofs),
                                   False))
    if not out or sum(b.n for b in out) + len(inputs) != model.nv:
        raise OptionError(f"expected a model of engsim bodies only, got nq={model.nq}, nv={model.nv}, {nj} joints; "
                          "build it with engsim.sim.spec.build_model")
    return tuple(out)


def input_joints(model) -> tuple:
    """``(joint id, ...)``: the moving bases of base inputs (``build_spec(base_inputs=...)``: a slide
    ``<mount>_input`` on a body of that name), which follow every system body's joints; not analytic DOF."""
    out = []
    for j in range(int(model.njnt) - 1, -1, -1):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.jnt_bodyid[j])) or ""
        if not (name.endswith("_input") and body == name and int(model.jnt_type[j]) == mujoco.mjtJoint.mjJNT_SLIDE):
            break
        out.append(j)
    return tuple(reversed(out))


def all_free(model) -> bool:
    """True for a model whose joints are all free joints (every body with six DOF, no moving base)."""
    nj = int(model.njnt)
    return nj > 0 and model.nq == 7 * nj and model.nv == 6 * nj and all(
        int(t) == mujoco.mjtJoint.mjJNT_FREE for t in model.jnt_type)


def n_dof(model) -> int:
    """The analytic DOF of an engsim model: 6 per free body, one per joint of a reduced body (``nv`` less the
    moving bases' slides)."""
    return sum(b.n for b in layout(model))


def velocity_map(model, qpos) -> np.ndarray:
    """(nv, nv) ``E`` with ``xdot = E qvel`` at ``qpos``: a free body's block as :func:`dof_jacobian`, a reduced
    body's the identity (its analytic DOF are its joint coordinates: the hinge angles, equal to the rotation
    vector to first order)."""
    e = np.eye(model.nv)
    q = np.asarray(qpos, float)
    for b in layout(model):
        if b.free:
            r = quat_to_matrix(q[b.qpos + 3:b.qpos + 7])
            e[b.qvel + 3:b.qvel + 6, b.qvel + 3:b.qvel + 6] = r
    return e


def _layout(model):
    """Column offsets of time, qpos and qvel in a FULLPHYSICS state (they lead it)."""
    t_size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    return 0, t_size, t_size + model.nq


def n_bodies(model) -> int:
    """Number of system bodies of an engsim model (free joints, or a reduced body's slides and hinges)."""
    if all_free(model):
        return int(model.njnt)
    return len(layout(model))


def _positions(model, cg) -> np.ndarray:
    """(n, 3): the reference positions of the bodies' C.G.s (``cg`` (3,) for one body, (n, 3))."""
    n = n_bodies(model)
    if cg is None:
        if all_free(model):
            return model.qpos0.reshape(n, 7)[:, :3].copy()
        return np.array([model.body_pos[b.body] for b in layout(model)], float)
    pos = np.asarray(cg, float).reshape(-1, 3)
    if pos.shape != (n, 3):
        raise OptionError(f"expected the reference C.G. of each of the model's {n} bodies ({n} x 3 numbers), "
                          f"got shape {np.shape(cg)}")
    return pos


def _reduced_qpos(model, pos, x, v):
    """(qpos, qvel) (nbatch, nq), (nbatch, nv) of analytic ``x``, ``v`` (nbatch, nf) on a model with reduced
    bodies: a free body as in :func:`initial_states`, a reduced body's joint coordinates equal to its DOF."""
    lay = layout(model)
    qpos = np.repeat(np.asarray(model.qpos0, float)[None], len(x), axis=0)
    qvel = np.zeros((len(x), model.nv))
    col = 0
    for i, b in enumerate(lay):
        xs, vs = x[:, col:col + b.n], v[:, col:col + b.n]
        if b.free:
            quat = quat_from_rotvec(xs[:, 3:])
            qpos[:, b.qpos:b.qpos + 3] = pos[i] + xs[:, :3]
            qpos[:, b.qpos + 3:b.qpos + 7] = quat
            qvel[:, b.qvel:b.qvel + 3] = vs[:, :3]
            qvel[:, b.qvel + 3:b.qvel + 6] = np.einsum("bji,bj->bi", quat_to_matrix(quat), vs[:, 3:])
        else:
            qpos[:, b.qpos:b.qpos + b.n] = xs
            qvel[:, b.qvel:b.qvel + b.n] = vs
        col += b.n
    return qpos, qvel


def qpos_of(model, cg, x) -> np.ndarray:
    """(..., nq) the qpos of analytic displacements ``x`` (..., nf) (the inverse of :func:`analytic_state`)."""
    x = np.asarray(x, float)
    init = initial_states(model, cg, x.reshape(-1, x.shape[-1]))
    _, iq, _ = _layout(model)
    return init[:, iq:iq + model.nq].reshape(x.shape[:-1] + (model.nq,))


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
    full = all_free(model)
    nd = 6 * len(pos) if full else n_dof(model)
    x0 = np.atleast_2d(np.asarray(x0, float))
    v0 = np.zeros_like(x0) if v0 is None else np.atleast_2d(np.asarray(v0, float))
    if x0.shape[-1] != nd or v0.shape != x0.shape:
        raise OptionError(f"initial states need {nd} DOF each (the system's free DOF), got x0 {x0.shape} and "
                          f"v0 {v0.shape}")
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    template = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
    mujoco.mj_getState(model, data, template, STATE_SPEC)
    n = len(pos)
    if full:
        xb, vb = x0.reshape(len(x0), n, 6), v0.reshape(len(v0), n, 6)
        quat = quat_from_rotvec(xb[..., 3:])
        qpos = np.concatenate([pos[None] + xb[..., :3], quat], axis=-1).reshape(len(x0), 7 * n)
        w_body = np.einsum("bnji,bnj->bni", quat_to_matrix(quat), vb[..., 3:])  # world -> body axes
        qvel = np.concatenate([vb[..., :3], w_body], axis=-1).reshape(len(x0), 6 * n)
    else:
        qpos, qvel = _reduced_qpos(model, pos, x0, v0)
    _, iq, iv = _layout(model)
    out = np.repeat(template[None], len(x0), axis=0)
    out[:, iq:iq + model.nq] = qpos
    out[:, iv:iv + model.nv] = qvel
    return out


def analytic_state(model, cg, qpos, qvel):
    """Analytic ``(x, v)`` (..., 6n) of ``qpos`` (..., 7n) and ``qvel`` (..., 6n); (..., nf) of (..., nq),
    (..., nv) on a model with reduced bodies (their joint coordinates are their DOF)."""
    pos = _positions(model, cg)
    n = len(pos)
    qpos = np.asarray(qpos, float)
    qvel = np.asarray(qvel, float)
    if not all_free(model):
        xs, vs = [], []
        for i, b in enumerate(layout(model)):
            if b.free:
                xi, vi = _free_state(qpos[..., b.qpos:b.qpos + 7], qvel[..., b.qvel:b.qvel + 6], pos[i])
            else:
                xi, vi = qpos[..., b.qpos:b.qpos + b.n], qvel[..., b.qvel:b.qvel + b.n]
            xs.append(xi)
            vs.append(vi)
        return np.concatenate(xs, -1), np.concatenate(vs, -1)
    qp = qpos.reshape(qpos.shape[:-1] + (n, 7))
    qv = qvel.reshape(qvel.shape[:-1] + (n, 6))
    quat = qp[..., 3:7]
    rot = rotvec_from_quat(quat)
    vel_w = np.einsum("...ij,...j->...i", quat_to_matrix(quat), qv[..., 3:6])
    x = np.concatenate([qp[..., :3] - pos, rot], -1)
    v = np.concatenate([qv[..., :3], vel_w], -1)
    return x.reshape(qpos.shape[:-1] + (6 * n,)), v.reshape(qvel.shape[:-1] + (6 * n,))


def _free_state(qp, qv, pos):
    """One free body's analytic (x, v) (..., 6) of its qpos (..., 7) and qvel (..., 6)."""
    quat = qp[..., 3:7]
    vel_w = np.einsum("...ij,...j->...i", quat_to_matrix(quat), qv[..., 3:6])
    return (np.concatenate([qp[..., :3] - pos, rotvec_from_quat(quat)], -1),
            np.concatenate([qv[..., :3], vel_w], -1))


def free_equivalent(model, cg, qpos, qvel):
    """Every system body's pose and velocity in the free-joint convention: ``(qpos (..., 7n), qvel (..., 6n))``
    (C.G. position and quaternion; linear velocity in world axes, angular in body axes) of a model's states
    ``qpos`` (..., nq), ``qvel`` (..., nv).  A reduced body's exactly: its slides added to its C.G., its
    orientation the product of its hinges' rotations in joint order, its angular velocity the hinge rates
    about their (turned) axes."""
    pos = _positions(model, cg)
    qpos = np.asarray(qpos, float)
    qvel = np.asarray(qvel, float)
    lead = qpos.shape[:-1]
    out_q = np.zeros(lead + (len(pos), 7))
    out_v = np.zeros(lead + (len(pos), 6))
    eye = np.eye(3)
    for i, b in enumerate(layout(model)):
        if b.free:
            out_q[..., i, :] = qpos[..., b.qpos:b.qpos + 7]
            out_v[..., i, :] = qvel[..., b.qvel:b.qvel + 6]
            continue
        out_q[..., i, :3] = pos[i]
        rot = np.broadcast_to(eye, lead + (3, 3)).copy()
        w = np.zeros(lead + (3,))
        for k, dof in enumerate(b.dofs):
            angle, rate = qpos[..., b.qpos + k], qvel[..., b.qvel + k]
            if dof < 3:
                out_q[..., i, dof] += angle
                out_v[..., i, dof] = rate
                continue
            axis = eye[dof - 3]
            w = w + rate[..., None] * np.einsum("...ij,j->...i", rot, axis)  # the hinge's axis, turned so far
            rot = np.einsum("...ij,...jk->...ik", rot, quat_to_matrix(quat_from_rotvec(angle[..., None] * axis)))
        quat = np.empty(lead + (4,))
        flat_r, flat_q = rot.reshape(-1, 9), quat.reshape(-1, 4)
        for j in range(len(flat_r)):
            mujoco.mju_mat2Quat(flat_q[j], np.ascontiguousarray(flat_r[j]))
        out_q[..., i, 3:] = quat
        out_v[..., i, 3:] = np.einsum("...ji,...j->...i", rot, w)  # world -> body axes
    return out_q.reshape(lead + (7 * len(pos),)), out_v.reshape(lead + (6 * len(pos),))


@dataclass(frozen=True)
class Trajectory:
    """Batched run in analytic coordinates.

    Attributes
    ----------
    time : (nstep,) float, s
    x : (nbatch, nstep, 6n) float -- displacement from the reference pose (m, rad), body after body
    v : (nbatch, nstep, 6n) float -- velocities (m/s, rad/s, world axes)
    inputs : (nbatch, nstep, k) float or None -- the moving bases' slide coordinates, m
    """

    time: np.ndarray
    x: np.ndarray
    v: np.ndarray
    inputs: np.ndarray = None  # (nbatch, nstep, k) m: the moving bases' coordinates (None without)


#: Steps per rollout call of a long run: a run longer than this is cut into
#: pieces that continue exactly from the previous piece's final full-physics
#: state (RK4 and Euler keep no history), so that long runs report progress,
#: stop at the first diverging piece and hold at most this many full states
#: per run in memory (20,000 x ~40 doubles = 6 MB per run).
CHUNK_STEPS = 20_000
#: Largest trajectory a run may keep (the decimated analytic x and v of every
#: run), bytes: 2 GiB, a quarter of the smallest machine this runs on; larger
#: requests are refused before anything is allocated.
MAX_TRAJECTORY_BYTES = 2 * 1024 ** 3


def trajectory_bytes(nbatch: int, nstep: int, n_dof: int, decimate: int = 1) -> int:
    """Bytes of the trajectory :func:`run` returns (x and v, float64) plus one piece of raw states."""
    kept = nstep // max(int(decimate), 1)
    raw = min(nstep, CHUNK_STEPS) * (2 + 14 * (n_dof // 6) + 6 * (n_dof // 6))
    return int(8 * nbatch * (2 * kept * n_dof + raw))


def pool(threads: int | None = None):
    """A rollout thread pool to share between calls of :func:`run` (a context manager).

    ``with pool() as p: run(..., pool=p); run(..., pool=p)`` saves the pool's
    start per call (about 7 ms on 2 cores).
    """
    return _rollout.Rollout(nthread=threads or os.cpu_count() or 1)


def run(model, cg, x0, v0=None, *, duration: float | None = None, nstep: int | None = None, decimate: int = 1,
        threads: int | None = None, wrench=None, pool=None, progress=None, inputs=None) -> Trajectory:
    """Runs from analytic initial conditions with ``mujoco.rollout``.

    ``model``: one MjModel, or a sequence of one per initial state (all of the
    same sizes, e.g. the same system with and without damping: one batched
    call runs them together).
    ``cg``: (3,) or (n, 3) reference C.G. positions (None: the model's).
    The length is ``nstep`` steps, or ``duration`` (s) rounded to steps; the
    trajectory keeps every ``decimate``-th state (steps ``decimate``,
    ``2 decimate``, ...; ``time`` is the time after those steps).
    ``wrench`` (nbatch, nstep, 6) or (nbatch, nstep, 6n), optional: force (N)
    and torque (N*m) in world axes applied at the C.G. of the first body
    (the engine), or of every body (six each, whatever DOF it has: its joints
    take the components they can move along), during each step (``xfrc_applied``); free
    runs without it.  ``pool``: a :func:`pool` to run on (default: a new one
    per call).  ``progress(done, total)``, optional: steps done of all steps,
    after each piece of :data:`CHUNK_STEPS`.  ``inputs`` ``(qpos, qvel)`` (nbatch, k) each, optional: the
    start of a model's :func:`input_joints` (moving bases); their wrench follows the bodies' in ``wrench``
    (6 per input body) and their coordinates come back in ``Trajectory.inputs``.

    Raises
    ------
    OptionError
        For bad shapes, or a trajectory larger than :data:`MAX_TRAJECTORY_BYTES`.
    SimulationError
        On NaN/inf states or on MuJoCo's automatic reset after a divergence,
        with a suggested timestep.
    """
    models = list(model) if isinstance(model, (list, tuple)) else None
    first = models[0] if models else model
    pos = _positions(first, cg)
    init = initial_states(first, pos, x0, v0)
    nbatch = len(init)
    moving = input_joints(first)
    if inputs is not None:
        _, iq0, iv0 = _layout(first)
        for col, jid in enumerate(moving):
            init[:, iq0 + int(first.jnt_qposadr[jid])] = np.asarray(inputs[0], float)[:, col]
            init[:, iv0 + int(first.jnt_dofadr[jid])] = np.asarray(inputs[1], float)[:, col]
    if models is not None and len(models) != nbatch:
        raise OptionError(f"got {len(models)} models for {nbatch} initial states; give one model or one per state")
    if nstep is None:
        if duration is None or not np.isfinite(duration) or duration < 0:
            raise OptionError(f"a run needs a finite duration >= 0 s or a number of steps, got {duration!r}")
        nstep = int(round(duration / first.opt.timestep))
    nstep = int(nstep)
    decimate = int(decimate)
    if nstep < 1 or decimate < 1:
        raise OptionError(f"a run needs at least one step and decimate >= 1, got {nstep} steps, decimate {decimate}")
    need = trajectory_bytes(nbatch, nstep, max(6 * len(pos), first.nv), decimate)
    if need > MAX_TRAJECTORY_BYTES:
        raise OptionError(f"{nbatch} runs of {nstep} steps would keep {need / 1024 ** 3:.3g} GiB of trajectory, more "
                          f"than the limit of {MAX_TRAJECTORY_BYTES / 1024 ** 3:g} GiB; shorten the runs, use a "
                          "larger timestep or fewer runs")
    control = None
    if wrench is not None:
        wrench = np.asarray(wrench, float)
        nw = wrench.shape[-1] // 6
        if (wrench.ndim != 3 or wrench.shape[-1] % 6 or nw not in (1, len(pos), len(pos) + len(moving))
                or wrench.shape[1] < nstep):
            raise OptionError(f"wrench must be (nbatch, nstep >= {nstep}, 6 or {6 * len(pos)}), got {wrench.shape}")
    t0, iq, iv = _layout(first)
    bodies = [b.body for b in layout(first)] + [int(first.jnt_bodyid[j]) for j in moving]
    own = pool is None
    runner = _rollout.Rollout(nthread=min(threads or os.cpu_count() or 1, nbatch)) if own else pool
    datas = [mujoco.MjData(first) for _ in range(max(1, runner.nthread))]
    warnings_seen = []  # MuJoCo's own warnings go into the error message, not to stderr
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings_seen.append)
    kept = []
    state0 = init
    try:
        done = 0
        while done < nstep:
            n = min(CHUNK_STEPS, nstep - done)
            if wrench is not None:
                control = np.zeros((nbatch, n, 6 * first.nbody))
                for i in range(wrench.shape[-1] // 6):
                    body = bodies[i]
                    control[:, :, 6 * body:6 * body + 6] = wrench[:, done:done + n, 6 * i:6 * i + 6]
                state, _ = runner.rollout(models or first, datas, state0, control,
                                          control_spec=mujoco.mjtState.mjSTATE_XFRC_APPLIED, nstep=n)
            else:
                state, _ = runner.rollout(models or first, datas, state0, nstep=n)
            _check_finite(first, state, state0, warnings_seen, models)
            # keep global steps decimate, 2 decimate, ... (1-based), i.e. indices decimate - 1 + k decimate
            offset = (decimate - 1 - done) % decimate
            kept.append(state[:, offset::decimate, :iv + first.nv].copy())
            state0 = state[:, -1]
            done += n
            if progress is not None:
                progress(done, nstep)
    finally:
        mujoco.set_mju_user_warning(previous)
        if own:
            runner.close()
    state = np.concatenate(kept, axis=1)
    x, v = analytic_state(first, pos, state[..., iq:iq + first.nq], state[..., iv:iv + first.nv])
    time = state[0, :, 0] - init[0, 0]
    base = state[..., [iq + int(first.jnt_qposadr[j]) for j in moving]] if moving else None
    return Trajectory(time=time, x=x, v=v, inputs=base)


def _check_finite(model, state, init, warnings_seen=(), models=None):
    bad = ~np.all(np.isfinite(state), axis=(1, 2))
    # MuJoCo resets the data (time back to 0) when accelerations blow up:
    # a run whose time does not keep increasing has been reset
    time = np.concatenate([init[:, None, 0], state[..., 0]], axis=1)
    reset = np.any(np.diff(time, axis=1) <= 0, axis=1)
    if np.any(bad | reset):
        which = models[int(np.flatnonzero(bad | reset)[0])] if models else model
        h = which.opt.timestep
        rk4 = which.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
        hint = f"try {h / 4:g} s" + ("" if rk4 else ", or the RK4 integrator")
        raise SimulationError(
            f"the MuJoCo simulation diverged (NaN or automatic reset) in {int(np.sum(bad | reset))} of "
            f"{len(state)} runs at timestep {h:g} s"
            + (f" (MuJoCo: {warnings_seen[0].strip()})" if warnings_seen else "")
            + f"; use a smaller timestep ({hint}) or check the model for non-physical values")
