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
``-i k w`` times the momentum's order-``k`` coefficient, a discrete Fourier sum over the cycle's equal steps.
(MuJoCo's per-step interaction forces, ``cfrc_int``, are the accelerations of one evaluation, not the
average over the RK4 step.)  The rods are kept at their length by :class:`engsim.sim.crank_train.ExactRods`.

The crankshaft is held at the rpm by the driveline's torque (``drive="torque"``): at every RK4 stage,
:class:`engsim.sim.crank_train.ExactRods` (``hold``) sets the torque on the crank's hinge that, with the rods'
constraint forces, gives it no acceleration, and records it; the body's load is then minus the rate of
change of the mechanism's momentum less the driveline's impulse (RK4's weights on the stages' torques), so
that the body takes the crank torque's reaction ``-T`` as in the analytic model.

Where the error came from (of the largest order force, the inline four at 800 rpm unless named; the earlier
check, on a flywheel at three steps extrapolated, 9.4e-6 to 3.0e-5 on the examples):

- the rods' stabilization at ``CONSTRAINT_RATE / dt``: its stiffness grows as ``1 / dt^2``, so RK4's
  intermediate stages, off the rods' length by O(dt^2), see forces of O(1) and the load's error is linear in
  the step (1.0e-2, 5.0e-3, 2.5e-3 at 400, 800, 1600 steps a cycle, in the second order).  Held fixed, the
  rods are stabilized at :data:`HELD_ROD_FREQUENCY` times the highest order's frequency instead, whatever
  the step (ExactRods makes the rods' length an invariant, so the stabilization only damps RK4's drift):
  3.0e-6 at 400 steps, the rest the flywheel's.
- the pressure curve's kinks (linear between its rows) inside RK4 steps: the moments at 4.9e-6 (400 steps),
  1.8e-7 with the steps a whole multiple of the curve's rows (:func:`_cycle_steps`, 720) and the gas force
  taken at every RK4 stage (ExactRods' ``before``).
- the flywheel (the earlier drive, ``drive="flywheel"``, the crank's inertia times
  :data:`engsim.sim.crank_train.FLYWHEEL_SCALE`): the crank torque changes its speed and the pistons' inertia
  forces follow, an error inversely proportional to the flywheel (3.2e-6 at 1e7, 1.1e-6 at 3e7, 3.0e-7 at
  1e8, the mean torque held off), while the round-off of its momentum ``J w`` grows with it (the moments
  1.8e-7 at 1e7, 1.6e-6 at 1e8; 2.3e-6 at 3e7 on the four at 3000 rpm): no flywheel gives 1e-6 with margin.
  Held by the torque, the speed is exact (deviation 0) and the four is at 1.8e-8 (720 steps).
- the step, then: RK4's fourth order (the V-6's third order force, 1.5e-6 at 720 steps a cycle, 9.3e-8 at
  1440: 16 times less), hence :attr:`VerifyOrdersOptions.steps_per_period` 100.
- not the start (the mechanism starts on its kinematics), nor gravity (off).

Measured at 100 steps per period of the highest order (1440 a cycle), of the largest order force / moment:
1.1e-9 / 4.4e-8 (inline four, 800 rpm), 1.1e-9 / 2.6e-8 (3000), 9.3e-8 / 6.8e-9 (V-6, 750, and on its
cradle), 9.3e-8 / 5.3e-9 (3000).  These engines are well balanced: their largest free force is a few
newtons against kilonewtons of each piston's inertia force.

Check 2, free on the mounts (:data:`MOUNT_RTOL`): viscous damping only (structural damping has no
time-domain form), the body started from the analytic periodic state (:func:`engsim.analysis.orders.order_response` with
``damping="viscous"``, positions and velocities at ``t = 0``, the mechanism on its kinematics), the crankshaft
on its velocity servo; each mount's force (its tendons' tensions) by orders over whole cycles after
:attr:`VerifyOrdersOptions.free_warmup_cycles` must equal the analytic order response's within
:attr:`VerifyOrdersOptions.mount_rtol` of the largest order force.

MuJoCo follows the body's motion exactly, the analytic model to first order: their difference is quadratic
in the amplitude.  Measured on the V-6 at 750 rpm, of the largest order force: 1.30e-3 with the excitation
at full scale, 6.5e-4 at half (its second order, 18.6 N against 1277 N at the first, off by 9 percent of
itself, the same after 1 or 6 cycles and without the gas: the body's first order turns it by 6.9e-3 rad).
So the check runs at :data:`FREE_AMPLITUDES` (:func:`scaled_excitation`: the moving masses, counterweights,
balance shafts and pressure scaled, the linear system not) and extrapolates the response per unit of
excitation to zero amplitude, ``(a1 G(a2) - a2 G(a1)) / (a1 - a2)``.  Measured so, of the largest order
force (the full-scale run's difference from it in brackets): 2.5e-4 [1.3e-3] (V-6, 750 rpm; its first order,
the same at both scales: a linear difference, under the tolerance), 4.0e-6 [1.3e-4] (3000), 2.5e-5 [5.2e-4]
(inline four, 800 rpm), 1.3e-4 [3.0e-4] (3000), 2.7e-6 [6.0e-4] (the V-6 on its cradle, 750 rpm) and
2.9e-4 [5.6e-3] (3000).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

import mujoco

from engsim.analysis.excitation import default_orders, excitation, piston_motion
from engsim.errors import OptionError
from engsim.sim.crank_train import SHAFT_RADIUS, ExactRods, build_crank_train_spec, mean_mass, pressures, servo_torque
from engsim.sim.rollout import quat_from_rotvec, quat_to_matrix

__all__ = ["VerifyOrdersOptions", "OrderCheck", "VerifyOrdersResult", "verify_orders", "held_fixed_loads",
           "free_mount_forces", "start_mechanism", "EXCITATION_RTOL", "MOUNT_RTOL", "STATE_ORDER_FACTOR",
           "HELD_ROD_FREQUENCY", "HELD_DRIVE",
           "FREE_AMPLITUDES", "scaled_excitation"]

#: Held fixed: the mechanism's load against the analytic excitation, of the largest order (module docstring:
#: measured 5.3e-9 to 9.3e-8 on the examples, the floor RK4's fourth-order step error).
EXCITATION_RTOL = 1e-6
#: Free on the mounts: the excitation's scales of the two runs extrapolated to zero amplitude (module
#: docstring, check 2).
FREE_AMPLITUDES = (1.0, 0.5)
#: Free on the mounts: the start state and the fit take the orders up to this times the highest kept.
STATE_ORDER_FACTOR = 4
#: Free on the mounts: each mount's force, extrapolated to zero amplitude, against the analytic order
#: response, of the largest order force (module docstring, check 2: measured 2.7e-6 to 2.9e-4 on the
#: examples; at full amplitude alone up to 5.6e-3, the V-6 on its cradle at 3000 rpm: the motion's second order).
MOUNT_RTOL = 1e-3
#: Held fixed: the rods' constraint frequency (rad/s) as a multiple of the highest kept order's angular
#: frequency, whatever the step (module docstring: a stabilization ``CONSTRAINT_RATE / dt`` makes RK4's
#: stages leave the rods by O(1) of their stiffness and the load's error linear in the step).
HELD_ROD_FREQUENCY = 0.1
#: Held fixed: the crankshaft's drive (:data:`engsim.sim.crank_train.DRIVES`): ``"torque"``, the speed held
#: exactly by the driveline's torque (module docstring); ``"flywheel"``, the earlier one, for comparison.
HELD_DRIVE = "torque"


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
        Held fixed: at least this many steps per period of the highest order kept (rounded up to a whole
        multiple of the pressure curves' rows).
    free_step : float
        Free: the step times the highest order's angular frequency (rad per step): the rods' constraint error
        ``(free_step / CONSTRAINT_RATE)^2`` is 1e-4 of the highest order's motion.
    free_cycles, free_warmup_cycles : int
        Free: cycles resolved, after the warm-up cycles.
    free_amplitudes : tuple of float
        Free: the excitation's scales of the runs (:func:`scaled_excitation`); two are extrapolated to zero
        amplitude (:data:`FREE_AMPLITUDES`), one is compared as it is (per unit of its scale).
    """

    orders: tuple | None = None
    excitation_rtol: float = EXCITATION_RTOL
    mount_rtol: float = MOUNT_RTOL
    steps_per_period: int = 100
    free_step: float = 0.005
    free_cycles: int = 3
    free_warmup_cycles: int = 1
    free_amplitudes: tuple = FREE_AMPLITUDES

    def __post_init__(self):
        amps = self.free_amplitudes
        if not (isinstance(amps, tuple) and len(amps) in (1, 2)
                and all(isinstance(a, (int, float)) and a > 0 and np.isfinite(a) for a in amps)
                and len(set(amps)) == len(amps)):
            raise OptionError(f"free_amplitudes must be one or two distinct positive numbers, got {amps!r}")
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


def start_mechanism(model, data, ct, mech, w, *, exact_rods: bool = True):
    """Set the mechanism on its kinematics at crank angle 0 and speed ``w`` (relative to the body).

    Parameters
    ----------
    model, data : MjModel, MjData
    ct : CrankTrain
    mech : Mechanism
    w : float, rad/s
    exact_rods : bool
        The run keeps :class:`ExactRods` installed (the rods start at their length); without it the rods
        start stretched as their soft constraints run (``dJ/dt qdot / K``), not with the kick a rod at its
        exact length would give the pistons.
    """
    data.qvel[model.jnt_dofadr[model.joint(mech.crank_joint).id]] = w
    for i, c in enumerate(ct.cylinders):
        _, ds, _ = piston_motion(-np.deg2rad(c.tdc_deg), ct.lam)
        data.qvel[model.jnt_dofadr[model.joint(mech.piston_joints[i]).id]] = ct.radius * w * float(ds)
    for j, sh in enumerate(ct.balance_shafts):
        data.qvel[model.jnt_dofadr[model.joint(mech.shaft_joints[j]).id]] = sh.sense * sh.order * w
    mujoco.mj_forward(model, data)
    rods = ExactRods(model, mech)
    if exact_rods or not len(rods.eq):
        return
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
        data.xfrc_applied[self.body, 3:] = (_cross_sum(heads, f)
                                            + self.mean_torque * (rot @ self.ct.crank_axis_array))


def _cross_sum(a, b) -> np.ndarray:
    """(3,): sum_i a_i x b_i for (n, 3) arrays, written out (np.cross's generality costs more than the sum at
    every integrator stage)."""
    return np.array([a[:, 1] @ b[:, 2] - a[:, 2] @ b[:, 1], a[:, 2] @ b[:, 0] - a[:, 0] @ b[:, 2],
                     a[:, 0] @ b[:, 1] - a[:, 1] @ b[:, 0]])


def _momentum(model, data, children, cg):
    mujoco.mj_subtreeVel(model, data)
    p = np.zeros(3)
    ang = np.zeros(3)
    for ch in children:
        pc = model.body_subtreemass[ch] * data.subtree_linvel[ch]
        p += pc
        ang += data.subtree_angmom[ch] + np.cross(data.subtree_com[ch] - cg, pc)
    return np.concatenate([p, ang])


def _held_fixed_run(system, ct, rpm, orders, steps_per_cycle, warmup, drive=None):
    """(n_orders, 6) complex: the mechanism's load by orders at one step; the step; the speed deviation."""
    drive = HELD_DRIVE if drive is None else drive
    w = 2 * np.pi * rpm / 60.0
    dt = _cycle_time(ct, rpm) / steps_per_cycle
    rate = HELD_ROD_FREQUENCY * w * float(max(orders))
    spec, mech = build_crank_train_spec(system, ct, held_fixed=True, timestep=dt, drive=drive, rod_frequency=rate)
    model = spec.compile()
    data = mujoco.MjData(model)
    start_mechanism(model, data, ct, mech, w)
    gas = _Gas(model, system, ct, mech, rpm)
    body = model.body(ct.body).id
    children = [b for b in range(model.nbody) if model.body_parentid[b] == body and b != body]
    cg = system.get_body(ct.body).cg_array
    qa = model.jnt_qposadr[model.joint(mech.crank_joint).id]
    va = model.jnt_dofadr[model.joint(mech.crank_joint).id]
    n = steps_per_cycle
    applied = 0.0
    if drive == "flywheel":
        # the driveline's mean torque (order 0) held by an external torque: the flywheel's speed then has no
        # ramp, which would leak into every order (the rest of the crank torque the flywheel takes)
        applied = _mean_torque(ct, rpm)
        data.qfrc_applied[va] = -applied
    # the gas forces at every RK4 stage, from the stage's crank angle
    rods = ExactRods(model, mech, before=lambda m, d: gas.apply(d, float(d.qpos[qa])),
                     hold=(int(va), w, rate) if drive == "torque" else None)
    mujoco.mj_forward(model, data)
    with rods.installed():
        phis, samples, dev = _held_fixed_steps(model, data, children, cg, qa, va, w, warmup, n, dt, rods)
    loads, dt, dev, steps, mean = _held_fixed_fit(ct, orders, w, phis, samples, dt, dev, warmup + n + 1)
    return loads, dt, dev, steps, mean + applied


def _held_fixed_steps(model, data, children, cg, qa, va, w, warmup, n, dt, rods):
    """The held-fixed run's momenta (n + 1, 6) at its crank angles, after ``warmup`` steps, less the
    driveline's impulse on the crank since the start (``hold``: RK4's weights on its stages' torques, so that
    the difference is the body's side of the momentum balance)."""
    samples = np.empty((n + 1, 6))
    phis = np.empty(n + 1)
    dev = 0.0
    axis = data.xaxis[model.dof_jntid[va]].copy()  # the crank axis, global (the body is held)
    impulse = 0.0
    for step in range(warmup + n + 1):
        phi = float(data.qpos[qa])
        if step >= warmup:
            mujoco.mj_forward(model, data)
            samples[step - warmup] = _momentum(model, data, children, cg)
            samples[step - warmup, 3:] -= impulse * axis
            phis[step - warmup] = phi
            dev = max(dev, abs(float(data.qvel[va]) / w - 1.0))
        if step == warmup + n:
            break
        rods.torques.clear()
        mujoco.mj_step(model, data)
        if rods.hold is not None:
            t = rods.torques
            if len(t) != 4:
                raise RuntimeError(f"expected 4 RK4 stages, got {len(t)}")
            impulse += dt * (t[0] + 2.0 * t[1] + 2.0 * t[2] + t[3]) / 6.0
    return phis, samples, dev


def _held_fixed_fit(ct, orders, w, phis, samples, dt, dev, steps):
    """The held-fixed run's orders from its momenta over one cycle (``n + 1`` samples, both ends included).

    The mean crank torque makes a straight line in the samples (the driveline's impulse, or the flywheel's
    momentum: order 0, not an order), which is exactly the difference of the two ends (the rest is periodic)
    and is taken out; the ``n`` samples of the cycle, at equal steps in time, then give each order by a
    discrete Fourier sum, in which the constant and every other order below ``n / 2`` cancel exactly.  (A least
    squares fit over the ``n + 1`` samples weights the cycle's first point twice and lets the orders it does
    not hold leak into those it does, by about one part in ``n``.)
    """
    n = len(samples) - 1
    drift = samples[n] - samples[0]
    periodic = samples[:n] - np.arange(n)[:, None] / n * drift[None]
    t = (steps - (n + 1) + np.arange(n)) * dt  # the samples' times, t = 0 at crank angle 0
    coef = 2.0 / n * np.exp(-1j * np.outer(orders, w * t)) @ periodic
    mean_torque = float(drift[3:] @ ct.crank_axis_array / (n * dt))
    return -(1j * orders * w)[:, None] * coef, dt, dev, steps, mean_torque


def _cycle_steps(ct, minimum: int) -> int:
    """Steps per cycle: at least ``minimum``, a whole multiple of the pressure curves' breakpoint grid where
    their breakpoints lie on one (every kink of the piecewise linear curve then falls on a step, inside which
    RK4 integrates the gas force exactly; a kink inside a step costs RK4 its order: the held-fixed moments
    at 4.9e-6 of the largest instead of 1.8e-7, the inline four at 800 rpm)."""
    if ct.gas is None:
        return minimum
    angles = np.concatenate([np.asarray(c.crank_angle_deg, float) for c in ct.gas.curves])
    gaps = np.diff(np.unique(angles))
    grid = int(round(ct.cycle_deg / gaps.min())) if len(gaps) else 0
    if grid < 1 or np.abs(angles * grid / ct.cycle_deg - np.round(angles * grid / ct.cycle_deg)).max() > 1e-9:
        return minimum
    return int(np.ceil(minimum / grid)) * grid


def held_fixed_loads(system, crank_train, rpm, orders=None, *, steps_per_period: int = 100):
    """The held-fixed mechanism's load on its body by orders (module docstring).

    Parameters
    ----------
    system : EngineSystem
    crank_train : CrankTrain
    rpm : float
    orders : sequence of float, optional
    steps_per_period : int
        At least this many per period of the highest order (rounded up to a whole multiple of the pressure
        curves' breakpoint grid, :func:`_cycle_steps`).

    Returns
    -------
    loads : (n_orders, 6) complex
        Force and moment about the body's C.G., global axes, ``Re(F exp(i k w t))``.
    info : dict
        ``timestep``, ``steps``, ``speed_deviation``, ``mean_torque`` (N*m, the crankshaft's mean torque: the
        driveline's torque held against it plus what the flywheel took).
    """
    ct = crank_train
    ords = np.asarray(default_orders(ct) if orders is None else orders, float)
    turns = ct.strokes / 2
    per_cycle = _cycle_steps(ct, int(np.ceil(steps_per_period * ords.max() * turns)))
    loads, dt, dev, steps, mean = _held_fixed_run(system, ct, rpm, ords, per_cycle, per_cycle // 8)
    return loads, {"timestep": dt, "steps": steps, "speed_deviation": dev, "mean_torque": mean}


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


def _free_steps(model, data, gas, mech, acts, shafts, qa, va, w, dt, total, start, tendons, k, c, rest, samples,
                times):
    """The free run's steps: the mounts' tendon forces into ``samples`` after ``start`` steps; the largest
    relative speed deviation of the crankshaft."""
    dev = 0.0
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
    return dev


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
    start_mechanism(model, data, ct, mech, w, exact_rods=False)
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
    mujoco.mj_forward(model, data)
    # the rods' soft constraints alone (ExactRods would cost 2.5 times the run for no measurable change here:
    # their error, (free_step / CONSTRAINT_RATE)^2 of the highest order's motion, is 1e-4)
    dev = _free_steps(model, data, gas, mech, acts, shafts, qa, va, w, dt, total, start, tendons, k, c, rest,
                      samples, times)
    fitted = _fit_orders(system, every * w, times - times[0], samples) * np.exp(-1j * every * w * times[0])[:, None, None]
    forces = fitted[[int(np.argmin(np.abs(every - k))) for k in ords]]
    info = {"timestep": dt, "steps": total, "speed_deviation": dev,
            "inertia_variation": mean_mass(system, ct).inertia_variation}
    return forces, resp, info


def scaled_excitation(crank_train, amplitude: float):
    """The crank train with every source of its excitation times ``amplitude``: the reciprocating and rotating
    masses, the counterweights, the balance shafts' unbalance and the gas pressure (not ``rotating_inertia``,
    which is part of the linear system: the body's roll inertia and its gyroscopic coupling)."""
    import dataclasses as dc
    ct, a = crank_train, float(amplitude)
    if a == 1.0:
        return ct
    gas = ct.gas
    if gas is not None:
        gas = dc.replace(gas, curves=tuple(dc.replace(c, pressure=tuple(a * p for p in c.pressure))
                                           for c in gas.curves))
    return dc.replace(ct, reciprocating_mass=a * ct.reciprocating_mass,
                      cylinders=tuple(dc.replace(c, rotating_mass=a * c.rotating_mass) for c in ct.cylinders),
                      counterweights=tuple(dc.replace(w, mass_radius=a * w.mass_radius) for w in ct.counterweights),
                      balance_shafts=tuple(dc.replace(b, mass_radius=a * b.mass_radius) for b in ct.balance_shafts),
                      gas=gas)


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
    runs = []
    for amp in opts.free_amplitudes:
        runs.append(free_mount_forces(system, scaled_excitation(crank_train, amp), rpm, ords,
                                      free_step=opts.free_step, cycles=opts.free_cycles,
                                      warmup_cycles=opts.free_warmup_cycles, mean_torque=amp * info["mean_torque"]))
    per_unit = [f / amp for (f, _, _), amp in zip(runs, opts.free_amplitudes)]
    _, resp, finfo = runs[0]
    analytic_free = resp.mount_forces[0] / opts.free_amplitudes[0]
    if len(runs) == 2:
        # the response per unit excitation is linear plus a part proportional to the amplitude (the motion's
        # second order, module docstring): extrapolated to zero amplitude, the linear model's response
        (a1, a2), (g1, g2) = opts.free_amplitudes, per_unit
        forces = (a1 * g2 - a2 * g1) / (a1 - a2)
    else:
        forces = per_unit[0]
    err, ref = _errors(forces, analytic_free)
    nonlinear = float(np.abs(per_unit[0] - forces).max() / ref) if ref > 0 else 0.0
    free = OrderCheck(name="free", orders=ords, errors=err, reference=ref, max_error=max(err),
                      tolerance=opts.mount_rtol, passed=bool(max(err) <= opts.mount_rtol),
                      timestep=finfo["timestep"], steps=sum(r[2]["steps"] for r in runs),
                      details={"speed_deviation": max(r[2]["speed_deviation"] for r in runs),
                               "inertia_variation": finfo["inertia_variation"],
                               "mounts": list(resp.mount_names),
                               "amplitudes": [float(a) for a in opts.free_amplitudes], "nonlinear": nonlinear})
    return VerifyOrdersResult(rpm=float(rpm), held_fixed=held, free=free)
