"""The crank train checked in MuJoCo (``engsim verify INPUT --orders RPM``): the mechanism of
:mod:`engsim.sim.crank_train` against the analytic excitation and order response.

Check 1, held fixed: the crank train's body is fixed to the world and the crankshaft, on its flywheel
(:data:`engsim.sim.crank_train.FLYWHEEL_SCALE`), turns at the rpm; the load the mechanism puts on the body,
resolved by orders over a whole cycle, must equal :func:`engsim.analysis.excitation.excitation` within
:attr:`VerifyOrdersOptions.excitation_rtol` of the largest order (forces and moments each against their
largest).  The load is the rate of change of the mechanism's momentum as MuJoCo integrates it: with the body
held, the body's load is minus the force and moment the body exerts on the mechanism, which by Newton's law is
minus the rate of change of the mechanism's linear and angular momentum about the C.G. (the gas forces on a
piston and on its head are an equal and opposite pair on one line, so they cancel).  At order ``k`` that is
``-i k w`` times the momentum's order-``k`` coefficient.  (MuJoCo's per-step interaction forces,
``cfrc_int``, are the accelerations of one evaluation, not the average over the RK4 step, and differ from
the integrated motion by ~3e-3 with the stiff rod constraints.)  The rods' soft constraints make the
motion differ from the rigid crank-slider's by ``(w_k / sqrt(K))^2`` of itself, with ``K`` proportional to
``1 / dt^2``: exactly quadratic in the step, so the check runs at the step ``dt`` (from the highest order
kept: :attr:`VerifyOrdersOptions.steps_per_period` steps per its period) and at ``dt / 2`` and extrapolates
(Richardson: ``(4 F(dt/2) - F(dt)) / 3``).

Check 2, free on the mounts: viscous damping only (structural damping has no time-domain form), the body
started from the analytic periodic state (:func:`engsim.analysis.orders.order_response` with
``damping="viscous"``, positions and velocities at ``t = 0``, the mechanism on its kinematics), the crankshaft
on its velocity servo; each mount's force (its tendons' tensions) by orders over whole cycles after
:attr:`VerifyOrdersOptions.free_warmup_cycles` must equal the analytic order response's within
:attr:`VerifyOrdersOptions.mount_rtol` of the largest order force.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

import mujoco

from engsim.analysis.excitation import default_orders, excitation, piston_motion
from engsim.errors import OptionError
from engsim.sim.crank_train import SHAFT_RADIUS, RodTargets, build_crank_train_spec, mean_mass, pressures, servo_torque
from engsim.sim.rollout import quat_from_rotvec, quat_to_matrix

__all__ = ["VerifyOrdersOptions", "OrderCheck", "VerifyOrdersResult", "verify_orders", "held_fixed_loads",
           "free_mount_forces", "EXCITATION_RTOL", "MOUNT_RTOL", "STATE_ORDER_FACTOR"]

#: Held fixed: the mechanism's load against the analytic excitation, of the largest order (the issue's
#: target: the two sides are the same physics, so only round-off and the extrapolated step error remain).
EXCITATION_RTOL = 1e-6
#: Free on the mounts: the start state and the fit take the orders up to this times the highest kept.
STATE_ORDER_FACTOR = 4
#: Free on the mounts: each mount's force against the analytic order response, of the largest order force
#: (the rigid body model leaves out the mechanism's parametric inertia variation and the coupling of the
#: pistons' motion with the body's, both ~1e-4).
MOUNT_RTOL = 1e-3


@dataclass(frozen=True)
class VerifyOrdersOptions:
    """Options of :func:`verify_orders`.

    Parameters
    ----------
    orders : tuple of float, optional
        Default :func:`engsim.analysis.excitation.default_orders`.
    excitation_rtol, mount_rtol : float
        The two checks' tolerances (:data:`EXCITATION_RTOL`, :data:`MOUNT_RTOL`).
    steps_per_period : int
        Held fixed: steps per period of the highest order kept (and twice as many for the extrapolation).
    free_step : float
        Free: the step times the highest order's angular frequency (rad per step): the rods' constraint error
        ``(free_step / CONSTRAINT_RATE)^2`` is 1e-4 of the highest order's motion.
    free_cycles, free_warmup_cycles : int
        Free: cycles resolved, after the warm-up cycles.
    """

    orders: tuple | None = None
    excitation_rtol: float = EXCITATION_RTOL
    mount_rtol: float = MOUNT_RTOL
    steps_per_period: int = 200
    free_step: float = 0.005
    free_cycles: int = 3
    free_warmup_cycles: int = 1

    def __post_init__(self):
        for name in ("excitation_rtol", "mount_rtol", "free_step"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0 and np.isfinite(v)):
                raise OptionError(f"{name} must be a positive number, got {v!r}")
        for name in ("steps_per_period", "free_cycles"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise OptionError(f"{name} must be a positive integer, got {v!r}")
        if not (isinstance(self.free_warmup_cycles, int) and self.free_warmup_cycles >= 0):
            raise OptionError(f"free_warmup_cycles must be an integer >= 0, got {self.free_warmup_cycles!r}")


@dataclass(frozen=True)
class OrderCheck:
    """One check's comparison by order.

    Attributes
    ----------
    name : str
        ``"held_fixed"`` or ``"free"``.
    orders : tuple of float
    errors : tuple of float
        Per order: the largest component error, relative to the reference (below).
    reference : float
        The largest order's magnitude (N, or N*m for the held-fixed moments: see ``moment_errors``).
    max_error : float
        The largest relative error (forces and moments).
    tolerance : float
    passed : bool
    timestep : float, s
    steps : int
        All runs together.
    moment_errors : tuple of float
        Held fixed: per order, the moments' errors relative to the largest order moment (empty when free).
    details : dict
        Held fixed: ``speed_deviation`` (the crank speed's largest deviation, of the rpm); free:
        ``speed_deviation``, ``inertia_variation`` (:class:`engsim.sim.crank_train.MeanMass`), ``mounts``.
    """

    name: str
    orders: tuple
    errors: tuple
    reference: float
    max_error: float
    tolerance: float
    passed: bool
    timestep: float
    steps: int
    moment_errors: tuple = ()
    details: dict = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"name": self.name, "orders": list(self.orders), "errors": list(self.errors),
                "moment_errors": list(self.moment_errors), "reference": self.reference,
                "max_error": self.max_error, "tolerance": self.tolerance, "passed": self.passed,
                "timestep": self.timestep, "steps": self.steps, "details": dict(self.details)}


@dataclass(frozen=True)
class VerifyOrdersResult:
    """The two checks at one rpm."""

    rpm: float
    held_fixed: OrderCheck
    free: OrderCheck

    @property
    def passed(self) -> bool:
        return self.held_fixed.passed and self.free.passed

    def to_dict(self) -> dict:
        return {"rpm": self.rpm, "passed": self.passed, "held_fixed": self.held_fixed.to_dict(),
                "free": self.free.to_dict()}


def _cycle_time(ct, rpm):
    return ct.cycle_deg / 360.0 * 60.0 / rpm


def _start_mechanism(model, data, ct, mech, w):
    """The mechanism on its kinematics at crank angle 0 and speed ``w`` (relative to the body)."""
    data.qvel[model.jnt_dofadr[model.joint(mech.crank_joint).id]] = w
    for i, c in enumerate(ct.cylinders):
        _, ds, _ = piston_motion(-np.deg2rad(c.tdc_deg), ct.lam)
        data.qvel[model.jnt_dofadr[model.joint(mech.piston_joints[i]).id]] = ct.radius * w * float(ds)
    for j, sh in enumerate(ct.balance_shafts):
        data.qvel[model.jnt_dofadr[model.joint(mech.shaft_joints[j]).id]] = sh.sense * sh.order * w
    # the rods start stretched as their soft constraints run (``dJ/dt qdot / K``: RodTargets), not with the
    # kick a rod at its exact length would give the pistons
    mujoco.mj_forward(model, data)
    rods = RodTargets(model, mech)
    if len(rods.eq):
        rows = rods.rows(data)
        stretch = rods.jdot_qdot(data) / (data.efc_KBIP[rows, 0] * data.efc_KBIP[rows, 2])
        for i, c in enumerate(ct.cylinders):
            p1, p2 = data.site_xpos[rods.pins[i]], data.site_xpos[rods.piston_pins[i]]
            n = (p2 - p1) / np.linalg.norm(p2 - p1)
            u = data.xmat[model.body(mech.pistons[i]).id].reshape(3, 3) @ c.axis_array
            data.qpos[model.jnt_qposadr[model.joint(mech.piston_joints[i]).id]] += stretch[i] / float(n @ u)
        mujoco.mj_forward(model, data)


class _Gas:
    """The gas forces of every step as ``xfrc_applied``, from MuJoCo's crank angle (vectorized)."""

    def __init__(self, model, system, ct, mech, rpm):
        self.ct, self.rpm = ct, rpm
        self.body = model.body(ct.body).id
        self.pistons = np.array([model.body(p).id for p in mech.pistons])
        cg = system.get_body(ct.body).cg_array
        self.axes = np.array([c.axis_array for c in ct.cylinders])
        self.heads = np.array([ct.point(c.offset) - cg + (ct.radius + ct.con_rod) * c.axis_array
                               for c in ct.cylinders])
        self.on = ct.gas is not None
        self.mean_torque = 0.0  # N*m about the crank axis: its reaction, carried by the body (free runs)

    def apply(self, data, phi):
        if not self.on:
            return
        rot = data.xmat[self.body].reshape(3, 3)
        u = self.axes @ rot.T
        f = (pressures(self.ct, self.rpm, phi) * self.ct.piston_area)[:, None] * u
        data.xfrc_applied[self.pistons, :3] = -f
        heads = data.xpos[self.body] + self.heads @ rot.T - data.xipos[self.body]
        data.xfrc_applied[self.body, :3] = f.sum(axis=0)
        data.xfrc_applied[self.body, 3:] = (np.cross(heads, f).sum(axis=0)
                                            + self.mean_torque * (rot @ self.ct.crank_axis_array))


def _momentum(model, data, children, cg):
    mujoco.mj_subtreeVel(model, data)
    p = np.zeros(3)
    ang = np.zeros(3)
    for ch in children:
        pc = model.body_subtreemass[ch] * data.subtree_linvel[ch]
        p += pc
        ang += data.subtree_angmom[ch] + np.cross(data.subtree_com[ch] - cg, pc)
    return np.concatenate([p, ang])


def _held_fixed_run(system, ct, rpm, orders, steps_per_cycle, warmup):
    """(n_orders, 6) complex: the mechanism's load by orders at one step; the step; the speed deviation."""
    w = 2 * np.pi * rpm / 60.0
    dt = _cycle_time(ct, rpm) / steps_per_cycle
    spec, mech = build_crank_train_spec(system, ct, held_fixed=True, timestep=dt)
    model = spec.compile()
    data = mujoco.MjData(model)
    _start_mechanism(model, data, ct, mech, w)
    mujoco.mj_forward(model, data)
    gas = _Gas(model, system, ct, mech, rpm)
    body = model.body(ct.body).id
    children = [b for b in range(model.nbody) if model.body_parentid[b] == body and b != body]
    cg = system.get_body(ct.body).cg_array
    qa = model.jnt_qposadr[model.joint(mech.crank_joint).id]
    va = model.jnt_dofadr[model.joint(mech.crank_joint).id]
    n = steps_per_cycle
    samples = np.empty((n + 1, 6))
    phis = np.empty(n + 1)
    dev = 0.0
    for step in range(warmup + n + 1):
        phi = float(data.qpos[qa])
        if step >= warmup:
            mujoco.mj_forward(model, data)
            samples[step - warmup] = _momentum(model, data, children, cg)
            phis[step - warmup] = phi
            dev = max(dev, abs(float(data.qvel[va]) / w - 1.0))
        if step == warmup + n:
            break
        gas.apply(data, phi + 0.5 * w * dt)
        mujoco.mj_step(model, data)
    # the mean torque turns the flywheel slowly: a straight line in its momentum (order 0, not an order); the
    # momentum is fitted by least squares with that line, a constant (the flywheel's huge J w, which would
    # leak into every order through the tiny non-uniformity of the angle's steps) and every order up to
    # STATE_ORDER_FACTOR times the highest kept (so that none leaks into another)
    base = 2.0 / ct.strokes
    every = base * np.arange(1, int(round(STATE_ORDER_FACTOR * orders.max() / base)) + 1)
    x = phis - phis[0]
    cols = [np.ones_like(x), x / x[-1]]
    for k in every:
        cols += [np.cos(k * phis), np.sin(k * phis)]
    fit, *_ = np.linalg.lstsq(np.column_stack(cols), samples, rcond=None)
    mean_torque = float(fit[1, 3:] @ ct.crank_axis_array / (x[-1] / w))
    pick = [2 + 2 * int(np.argmin(np.abs(every - k))) for k in orders]
    coef = fit[pick] - 1j * fit[[i + 1 for i in pick]]
    return -(1j * orders * w)[:, None] * coef, dt, dev, warmup + n + 1, mean_torque


def held_fixed_loads(system, crank_train, rpm, orders=None, *, steps_per_period: int = 200):
    """The held-fixed mechanism's load on its body by orders (Richardson-extrapolated, module docstring).

    Parameters
    ----------
    system : EngineSystem
    crank_train : CrankTrain
    rpm : float
    orders : sequence of float, optional
    steps_per_period : int
        Per period of the highest order, at the coarser step.

    Returns
    -------
    loads : (n_orders, 6) complex
        Force and moment about the body's C.G., global axes, ``Re(F exp(i k w t))``.
    info : dict
        ``timestep`` (the coarser), ``steps`` (both runs), ``speed_deviation``, ``mean_torque`` (N*m, the
        crankshaft's mean torque as the flywheel took it).
    """
    ct = crank_train
    ords = np.asarray(default_orders(ct) if orders is None else orders, float)
    turns = ct.strokes / 2
    per_cycle = int(np.ceil(steps_per_period * ords.max() * turns))
    warm = per_cycle // 8
    coarse, dt, dev1, n1, _ = _held_fixed_run(system, ct, rpm, ords, per_cycle, warm)
    fine, _, dev2, n2, mean = _held_fixed_run(system, ct, rpm, ords, 2 * per_cycle, 2 * warm)
    return (4.0 * fine - coarse) / 3.0, {"timestep": dt, "steps": n1 + n2, "speed_deviation": max(dev1, dev2),
                                         "mean_torque": mean}


def _set_free_state(model, data, system, x0, v0):
    """The free bodies at the analytic displacement ``x0`` and velocity ``v0`` (6n, world axes)."""
    for i, b in enumerate(system.all_bodies):
        jid = model.joint(f"{b.name}_free").id
        qa, va = model.jnt_qposadr[jid], model.jnt_dofadr[jid]
        x, v = x0[6 * i:6 * i + 6], v0[6 * i:6 * i + 6]
        quat = quat_from_rotvec(x[3:])
        data.qpos[qa:qa + 3] = b.cg_array + x[:3]
        data.qpos[qa + 3:qa + 7] = quat
        data.qvel[va:va + 3] = v[:3]
        data.qvel[va + 3:va + 6] = quat_to_matrix(quat).T @ v[3:]


def _mean_torque(ct, rpm):
    """N*m: the crankshaft's mean gas torque over the cycle (the inertia torque has no mean)."""
    if ct.gas is None:
        return 0.0
    theta = np.arange(7200) * (np.deg2rad(ct.cycle_deg) / 7200)
    _, ds, _ = piston_motion(theta, ct.lam)
    w = ct.gas.weights([rpm])[0]
    curve = sum(wj * c.at(np.rad2deg(theta), ct.cycle_deg) for wj, c in zip(w, ct.gas.curves))
    return float(len(ct.cylinders) * np.mean(-curve * ct.piston_area * ct.radius * ds))


def _fit_orders(system, omegas, t, samples):
    """(n_orders, ...) complex: the order harmonics of ``samples`` (n_t, ...) fitted by least squares together
    with the damped free modes (the start transient of a state that is not exactly the periodic one), but
    those the window cannot tell from an order (within ``2 pi / T`` rad/s)."""
    from engsim.sim.forced import viscous_modes
    cols = []
    for om in omegas:
        cols += [np.cos(om * t), np.sin(om * t)]
    resolution = 2 * np.pi / (t[-1] - t[0])  # rad/s: what the window tells apart
    for lam in viscous_modes(system, "free check on the mounts").eigenvalues:
        if lam.imag > 0 and np.min(np.abs(omegas - lam.imag)) > resolution:
            e = np.exp(lam.real * t)
            cols += [e * np.cos(lam.imag * t), e * np.sin(lam.imag * t)]
    basis = np.column_stack(cols)
    flat = samples.reshape(len(t), -1)
    coef, *_ = np.linalg.lstsq(basis, flat, rcond=None)
    y = coef[0:2 * len(omegas):2] - 1j * coef[1:2 * len(omegas):2]
    return y.reshape((len(omegas),) + samples.shape[1:])


def free_mount_forces(system, crank_train, rpm, orders=None, *, free_step: float = 0.005, cycles: int = 2,
                      warmup_cycles: int = 1, mean_torque: float | None = None):
    """Each mount's force by orders with the body free on its mounts (module docstring, check 2).

    Parameters
    ----------
    system : EngineSystem
    crank_train : CrankTrain
    rpm : float
    orders : sequence of float, optional
    free_step : float
        The step times the highest order's angular frequency.
    cycles, warmup_cycles : int
    mean_torque : float, optional
        N*m: the crankshaft's mean torque, whose reaction the body carries as a constant torque about the
        crank axis (the mean goes to the driveline, order 0: without it the body would start off its static
        deflection under the mean reaction).  Default: the mean of the pressure curve's torque.

    Returns
    -------
    forces : (n_orders, n_mounts, 3) complex
        On each mount's base, its local axes, ``Re(F exp(i k w t))``.
    analytic : OrderResponse
        The viscous order response it started from.
    info : dict
        ``timestep``, ``steps``, ``speed_deviation``, ``inertia_variation``.
    """
    from engsim.analysis.orders import order_response
    from engsim.sim.elements import AXIS_TAGS
    ct = crank_train
    ords = np.asarray(default_orders(ct) if orders is None else orders, float)
    w = 2 * np.pi * rpm / 60.0
    t_cycle = _cycle_time(ct, rpm)
    per_cycle = int(np.ceil(t_cycle * ords.max() * w / free_step))
    dt = t_cycle / per_cycle
    spec, mech = build_crank_train_spec(system, ct, held_fixed=False, timestep=dt, damping=True)
    model = spec.compile()
    data = mujoco.MjData(model)
    resp = order_response(system, ct, [rpm], ords, damping="viscous")
    # the start state and the fit take every order up to STATE_ORDER_FACTOR times the highest kept: the
    # orders not reported (a V-6's ninth, say) are part of the periodic state, and a start without them
    # would set off the mounts' free vibration
    base = 2.0 / ct.strokes
    every = base * np.arange(1, int(round(STATE_ORDER_FACTOR * ords.max() / base)) + 1)
    state = order_response(system, ct, [rpm], every, damping="viscous")
    phase = 1j * every * w
    x0 = state.cg[0].sum(axis=0).real
    v0 = (phase[:, None] * state.cg[0]).sum(axis=0).real
    _set_free_state(model, data, system, x0, v0)
    _start_mechanism(model, data, ct, mech, w)
    gas = _Gas(model, system, ct, mech, rpm)
    gas.mean_torque = _mean_torque(ct, rpm) if mean_torque is None else float(mean_torque)
    crank = model.joint(mech.crank_joint).id
    qa, va = model.jnt_qposadr[crank], model.jnt_dofadr[crank]
    shafts = [(model.jnt_qposadr[model.joint(j).id], model.jnt_dofadr[model.joint(j).id], sh.sense * sh.order * w,
               sh.mass_radius * SHAFT_RADIUS) for j, sh in zip(mech.shaft_joints, ct.balance_shafts)]
    acts = [model.actuator(a).id for a in mech.actuators]
    tendons = np.array([[model.tendon(f"{m.name}_{tag}").id for tag in AXIS_TAGS] for m in system.mounts])
    k = model.tendon_stiffness[tendons]
    c = model.tendon_damping[tendons]
    rest = model.tendon_lengthspring[tendons, 0]
    total = (warmup_cycles + cycles) * per_cycle
    start = warmup_cycles * per_cycle
    samples = np.empty((cycles * per_cycle, system.n_mounts, 3))
    times = np.empty(cycles * per_cycle)
    dev = 0.0
    mujoco.mj_forward(model, data)
    for step in range(total):
        t = float(data.time)
        phi = float(data.qpos[qa])
        gas.apply(data, phi + 0.5 * w * dt)
        # the servos hold the shafts' speeds relative to the body (servo_torque)
        data.ctrl[acts[0]] = servo_torque(mech.spin_inertia, dt, float(data.qvel[va]), w, w * t - phi)
        for a, (q, v, speed, spin) in zip(acts[1:], shafts):
            data.ctrl[a] = servo_torque(spin, dt, float(data.qvel[v]), speed, speed * t - float(data.qpos[q]))
        mujoco.mj_step(model, data)
        if step >= start:  # the tendons at the new state (RK4 leaves its last stage's in data)
            mujoco.mj_fwdPosition(model, data)
            mujoco.mj_fwdVelocity(model, data)
            samples[step - start] = k * (data.ten_length[tendons] - rest) + c * data.ten_velocity[tendons]
            times[step - start] = float(data.time)
        dev = max(dev, abs(float(data.qvel[va]) / w - 1.0))
    fitted = _fit_orders(system, every * w, times - times[0], samples) * np.exp(-1j * every * w * times[0])[:, None, None]
    forces = fitted[[int(np.argmin(np.abs(every - k))) for k in ords]]
    info = {"timestep": dt, "steps": total, "speed_deviation": dev,
            "inertia_variation": mean_mass(system, ct).inertia_variation}
    return forces, resp, info


def _errors(mujoco_side, analytic):
    """Per order, the largest component error relative to the largest analytic order (by magnitude)."""
    ref = float(np.abs(analytic).max())
    diff = np.abs(mujoco_side - analytic).reshape(len(analytic), -1).max(axis=1)
    return tuple(float(d / ref) if ref > 0 else float(d) for d in diff), ref


def verify_orders(system, crank_train, rpm: float, options: VerifyOrdersOptions | None = None,
                  *, progress=None) -> VerifyOrdersResult:
    """Both checks of the crank train at ``rpm`` (module docstring).

    Parameters
    ----------
    system : EngineSystem
    crank_train : CrankTrain
    rpm : float
    options : VerifyOrdersOptions, optional
    progress : callable, optional
        Called with a short text before each run.

    Returns
    -------
    VerifyOrdersResult

    Raises
    ------
    OptionError
        A non-positive rpm or an order off the cycle.
    SimulationError
        Overdamped modes (the free check needs oscillating modes to fit the start transient).
    """
    opts = options or VerifyOrdersOptions()
    if not (isinstance(rpm, (int, float)) and np.isfinite(rpm) and rpm > 0):
        raise OptionError(f"rpm must be a positive number, got {rpm!r}")
    ords = tuple(float(k) for k in (default_orders(crank_train) if opts.orders is None else opts.orders))
    exc = excitation(system, crank_train, rpm, ords)  # validates the orders before any run
    analytic = np.array([o.load for o in exc.orders])
    if progress:
        progress(f"held fixed at {rpm:g} rpm")
    loads, info = held_fixed_loads(system, crank_train, rpm, ords, steps_per_period=opts.steps_per_period)
    f_err, f_ref = _errors(loads[:, :3], analytic[:, :3])
    m_err, m_ref = _errors(loads[:, 3:], analytic[:, 3:])
    worst = max(max(f_err), max(m_err))
    held = OrderCheck(name="held_fixed", orders=ords, errors=f_err, moment_errors=m_err, reference=f_ref,
                      max_error=worst, tolerance=opts.excitation_rtol, passed=bool(worst <= opts.excitation_rtol),
                      timestep=info["timestep"], steps=info["steps"],
                      details={"speed_deviation": info["speed_deviation"], "moment_reference": m_ref,
                               "mean_torque": info["mean_torque"]})
    if progress:
        progress(f"free on the mounts at {rpm:g} rpm")
    forces, resp, finfo = free_mount_forces(system, crank_train, rpm, ords, free_step=opts.free_step,
                                            cycles=opts.free_cycles, warmup_cycles=opts.free_warmup_cycles,
                                            mean_torque=info["mean_torque"])
    err, ref = _errors(forces, resp.mount_forces[0])
    free = OrderCheck(name="free", orders=ords, errors=err, reference=ref, max_error=max(err),
                      tolerance=opts.mount_rtol, passed=bool(max(err) <= opts.mount_rtol),
                      timestep=finfo["timestep"], steps=finfo["steps"],
                      details={"speed_deviation": finfo["speed_deviation"],
                               "inertia_variation": finfo["inertia_variation"],
                               "mounts": list(resp.mount_names)})
    return VerifyOrdersResult(rpm=float(rpm), held_fixed=held, free=free)
