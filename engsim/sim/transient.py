"""Transient events in MuJoCo: tip-in, tip-out, step, engine start, gear shift, road input.

The model: the system's bodies on their STATIC force-deflection curves, built
exactly in MuJoCo (:mod:`engsim.sim.curves`; an axis without a curve is the
straight line of its static rate, rate / ratio), with the mounts' VISCOUS
damping.  Structural (hysteretic) damping has no time-domain form -- its force
is proportional to the displacement and in phase with the velocity only for a
harmonic motion -- so it is left out, and the run says so.  The dynamic
stiffening of rubber (the static ratio) is not in the time domain either: the
run uses the static curves (the slower, larger response; the dynamic tangent
modes of ``engsim static`` are the small-amplitude view).

Loads (pinned): the couple on the engine is the start case's torque plus the
event's torque ``T(t)`` (global axes, piecewise linear in time), with the start
case's force on the engine and inertial loads ``-m a`` on every body, and the
weight (gravity on unless the start case turns it off).  The run starts at
rest at MuJoCo's own static equilibrium under the loads at t = 0 (the
analytic Newton solution, :func:`engsim.analysis.operating_point.equilibrium`,
polished by Newton on MuJoCo's forces: :func:`engsim.sim.operating.solve_equilibrium`).

Every event but a run-up is run by :func:`engsim.sim.stages.run_stages`: the couple ``T(t)`` and the base
motion evaluated at each RK4 stage's time (MuJoCo's control callback), every step split at the inputs'
corners and a table's velocity jump set exactly at its time, so RK4 keeps its fourth order (the
benchmark ``benchmarks/transient_order.py`` measures it against the exact solution of the linear model).
A run-up is one ``mujoco.rollout`` call per :data:`engsim.sim.rollout.CHUNK_STEPS` steps, with each step's
precomputed load as ``xfrc_applied`` (C code, one thread).

Base inputs per mount (``[[event.base_inputs]]``, :class:`engsim.model.event.BaseInput`): the mount's base
side is a body on a slide joint along the input's axis (world direction of that mount axis), driven so that
its acceleration is exactly the prescribed one (:mod:`engsim.sim.stages`); the mount's springs and dampers
see the relative motion, and its reported deflection, rate and force are relative to the moving base.

A run-up (``shape = "run-up"``, :class:`engsim.model.event.RunUp`) is driven by the crank train: the
crank speed ramps linearly, ``phi(t)`` is its integral, and the load on the crank train's body at time
``t`` is ``sum_k Re(F_k(rpm(t)) exp(i k phi(t)))`` with ``F_k`` of
:func:`engsim.analysis.excitation.order_loads` at the instantaneous rpm: the QUASI-STEADY excitation, each
step's load the two-point Gauss mean over the step (error ``O((k w h)^4)``).  Two effects of the ramp
are neglected: the crank's angular acceleration ``alpha`` adds ``s'(theta) alpha`` to each piston's
acceleration ``s''(theta) w^2`` (relative size ``alpha / w^2`` of the reciprocating forces: 0.7 % at
600 rpm and 0.007 % at 6000 rpm for 600 to 6000 rpm in 20 s), and the reaction ``-J alpha`` to the
spinning parts' acceleration is a constant couple about the crank axis (4 N*m for ``J = 0.15 kg*m^2`` on
that ramp) that moves the equilibrium and no order.  The gyroscopic coupling of ``rotating_inertia`` is
LEFT OUT of the run (MuJoCo's model has no spinning part, and the moment ``J w a x theta'`` depends on the
state, which the precomputed loads cannot): the run reports, from the analytic side, how much it changes
the steady mount forces over the run's rpm (:attr:`TransientResult.gyroscopic_change`).  The run starts at
the static equilibrium plus the analytic periodic state at the start rpm (the steady response of every
order, viscous damping, on the tangent stiffness of the run's static curves at the equilibrium), so the
start rings only by that linear state's small mismatch with MuJoCo's.  Without a timestep the step is chosen from the highest order at the highest rpm
(at least :data:`RUN_UP_STEPS_PER_PERIOD` steps a period, a whole number of steps in the duration).  The
mount forces are then tracked by order
(:func:`engsim.analysis.order_tracking.track_orders`) and set beside the steady analytic response at the
tracks' rpm (:func:`engsim.analysis.orders.order_response_from_loads`, viscous damping, the same tangent
stiffness): a slow ramp is quasi-steady, the difference grows with the ramp rate over the resonances'
bandwidth (``k alpha / (zeta w_n)^2``, the docs' run-up section).

Ground motion (``[event.base]``) is run in the frame that moves with the
ground: a translation ``g(t)`` of the ground is exactly the inertial load
``-m g''(t)`` on every body in that frame (no rotation, so no Coriolis term),
and the mounts see the relative motion in both their springs and their
dampers (a mocap ground would leave the ground's velocity out of the tendon
dampers).  A piecewise-linear ``g`` has velocity jumps: each is an exact change
of every body's relative velocity at its time, the step split there.  Reported motion
adds ``g(t)`` back (absolute C.G. motion); deflections and forces are relative
by nature.

Named points (``[[points]]``, :attr:`EngineSystem.points`) move rigidly with their bodies: displacement
``u + (R(phi) - I) r`` and velocity ``v + omega x R(phi) r`` (``r`` the point from its body's C.G. in the
design pose, ``R`` the finite rotation of the body's rotation vector, ``omega`` its angular velocity in
global axes; absolute, the ground's motion included), and acceleration the central differences of that
velocity over the samples (second order in the step; one-sided second order at the ends).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from engsim.errors import ModelError, OptionError, SimulationError
from engsim.model.event import Event
from engsim.model.system import AXIS_NAMES, EngineSystem, LoadCase
from engsim.sim import curves as _curves
from engsim.sim import operating
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf
from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP
from engsim.sim.integrator import INTEGRATORS, MAX_STEPS, STABILITY_LIMIT, beyond_stability, check_step_size
from engsim.sim.integrator import stability_limit

__all__ = ["TransientOptions", "TransientResult", "Peak", "WorstLimit", "run_event", "prepare_event",
           "PreparedEvent", "run_prepared", "MAX_TRANSIENT_STEPS", "NOTES", "OrderTrack", "RUN_UP_STEPS_PER_PERIOD",
           "MIN_STEPS_PER_PERIOD"]

#: Steps per period of the highest order at the highest rpm when a run-up's timestep is not given.
RUN_UP_STEPS_PER_PERIOD = 40
#: Fewest steps per period of the highest order at the highest rpm a run-up accepts (RK4's amplitude error
#: at 10 steps a period is about 1e-3; the tracking's resampling needs the period resolved).
MIN_STEPS_PER_PERIOD = 10
#: Steps of a run-up's loads computed at once (bounds the memory of the order loads).
_LOAD_CHUNK = 20_000

#: Most integration steps of one event: the one limit of every MuJoCo run (:data:`engsim.sim.integrator.MAX_STEPS`,
#: about two minutes on the 2-core development machine); larger requests are refused before any run, naming
#: the timestep that fits.
MAX_TRANSIENT_STEPS = MAX_STEPS

#: What every run states about its physics.
NOTES = (
    "viscous damping only: structural (hysteretic) damping has no time-domain form and is left out",
    "static force-deflection curves (axes without a curve: rate / static ratio); the dynamic stiffening of the "
    "rubber is not represented in the time domain",
)


@dataclass(frozen=True)
class TransientOptions:
    """Options of :func:`run_event` (validated).

    timestep : float or None, s -- None: the event's, else 1 ms (a run-up: from its highest order)
    integrator : str -- MuJoCo integrator (RK4 by default)
    ratio : float or None -- static ratio of the mounts without their own
    orders : tuple or None -- a run-up's orders (None: the crank train's default orders)
    """

    timestep: Optional[float] = None
    integrator: str = DEFAULT_INTEGRATOR
    ratio: Optional[float] = None
    orders: Optional[tuple] = None

    def __post_init__(self):
        if self.timestep is not None:
            check_step_size(self.timestep)
        if self.integrator not in INTEGRATORS:
            raise OptionError(f"unknown integrator {self.integrator!r}; choose RK4, Euler, implicit or implicitfast")
        if self.ratio is not None and not (isinstance(self.ratio, (int, float)) and np.isfinite(self.ratio)
                                           and self.ratio > 0):
            raise OptionError(f"ratio must be positive, got {self.ratio!r}")


@dataclass(frozen=True)
class Peak:
    """The largest magnitude of one time history: its signed value (SI) and when it occurs."""

    name: str
    quantity: str
    value: float
    time_s: float

    def to_dict(self) -> dict:
        return {"name": self.name, "quantity": self.quantity, "value": self.value, "time_s": self.time_s}


@dataclass(frozen=True)
class WorstLimit:
    """The largest share of a ``[mounts.limits]`` limit used during the run."""

    mount: str
    axis: str
    used: float
    deflection: float
    limit: float
    time_s: float

    def to_dict(self) -> dict:
        return {"mount": self.mount, "axis": self.axis, "used": self.used, "deflection": self.deflection,
                "limit": self.limit, "time_s": self.time_s}


@dataclass(frozen=True)
class OrderTrack:
    """One mount's order track of a run-up beside the steady analytic response.

    Attributes
    ----------
    mount : str
    order : float
    rpm : (nw,) float
        The tracking windows' mean speeds.
    amplitude : (nw, 3) complex
        N, the mount's force in its local axes (P, Q, R), ``Re(F exp(i k phi))``.
    steady : (nw, 3) complex
        N, the steady analytic response at the same rpm (viscous damping, the run's tangent stiffness, no
        gyroscopic coupling, as run).
    """

    mount: str
    order: float
    rpm: np.ndarray
    amplitude: np.ndarray
    steady: np.ndarray

    def to_dict(self) -> dict:
        return {"mount": self.mount, "order": self.order, "rpm": [float(v) for v in self.rpm],
                "magnitude": np.abs(self.amplitude).tolist(),
                "phase_deg": np.degrees(np.angle(self.amplitude)).tolist(),
                "steady_magnitude": np.abs(self.steady).tolist(),
                "steady_phase_deg": np.degrees(np.angle(self.steady)).tolist()}


@dataclass(frozen=True)
class TransientResult:
    """A transient run, sampled at every step (time 0 first).

    time : (nt,) s
    displacement : (nt, 6n) -- each body's C.G. translation from its design position (absolute: the
        ground's motion included) and rotation vector (rad), global axes
    ground : (nt, 3) m or None -- the ground displacement of ``[event.base]``
    base_input_displacement : (nt, k) m or None -- each ``[[event.base_inputs]]`` mount's simulated base
        motion along its axis (relative to the ground of ``[event.base]``)
    torque : (nt, 3) N*m -- the couple on the engine (start case + event)
    deflection, deflection_rate : (nt, m, 3) -- local P, Q, R (m, m/s), relative to the base side
    elastic_force : (nt, m, 3) N -- the static curves' restoring force at the deflection
    force : (nt, m, 3) N -- elastic + viscous (what the mount transmits)
    peaks : tuple of Peak
    time_on_stops_s : (m, 3) s -- beyond the curve's outermost breakpoints (0 for an axis without a curve)
    time_beyond_limits_s : (m, 3) s or NaN where there is no limit
    limit_used_max : (m, 3) -- the largest share of the nearer limit (NaN where there is no limit)
    worst : WorstLimit or None
    start_displacement : (6n,) -- the start equilibrium (same convention as ``displacement``)
    start_iterations : int; start_residual : float -- MuJoCo's Newton polish of it
    steps, wall_s, steps_per_second -- the MuJoCo run (the rollout calls alone)
    rpm : (nt,) float or None -- a run-up's crank speed at each sample
    order_tracks : tuple of OrderTrack -- a run-up's mount forces by order (empty otherwise)
    gyroscopic_change : float or None -- a run-up's largest relative change of the steady mount forces over
        its tracks that the spinning inertia's gyroscopic coupling (left out of the run) would make
    velocity : (nt, 6n) or None -- each body's C.G. velocity (m/s, absolute) and angular velocity (rad/s),
        global axes
    point_displacement, point_velocity, point_acceleration : (nt, np, 3) or None -- the named points'
        absolute motion (m, m/s, m/s^2; global axes), in the order of ``system.points`` (module docstring)
    """

    system: EngineSystem = field(repr=False)
    event: Event
    case: Optional[LoadCase]
    timestep: float
    integrator: str
    time: np.ndarray = field(repr=False)
    displacement: np.ndarray = field(repr=False)
    ground: Optional[np.ndarray] = field(repr=False)
    torque: np.ndarray = field(repr=False)
    deflection: np.ndarray = field(repr=False)
    deflection_rate: np.ndarray = field(repr=False)
    elastic_force: np.ndarray = field(repr=False)
    force: np.ndarray = field(repr=False)
    peaks: tuple
    time_on_stops_s: np.ndarray
    time_beyond_limits_s: np.ndarray
    limit_used_max: np.ndarray
    worst: Optional[WorstLimit]
    start_displacement: np.ndarray
    start_iterations: int
    start_residual: float
    steps: int
    wall_s: float
    steps_per_second: float
    notes: tuple = NOTES
    rpm: Optional[np.ndarray] = field(default=None, repr=False)
    order_tracks: tuple = ()
    gyroscopic_change: Optional[float] = None
    velocity: Optional[np.ndarray] = field(default=None, repr=False)
    point_displacement: Optional[np.ndarray] = field(default=None, repr=False)
    point_velocity: Optional[np.ndarray] = field(default=None, repr=False)
    point_acceleration: Optional[np.ndarray] = field(default=None, repr=False)
    base_input_displacement: Optional[np.ndarray] = field(default=None, repr=False)

    @property
    def point_names(self) -> tuple:
        return tuple(p.name for p in getattr(self.system, "points", ()))

    @property
    def mount_names(self) -> tuple:
        return tuple(m.name for m in self.system.mounts)

    def to_dict(self) -> dict:
        """The JSON of ``engsim transient --json``: the pinned ``peaks``, ``time_on_stops_s`` and
        ``limit_used_max`` ({mount: 3 values, null where an axis has no limit}), and the run's context."""
        def row(values):
            return [None if not np.isfinite(v) else float(v) for v in values]

        out = {
            "event": self.event.name,
            "start_case": self.case.name if self.case is not None else None,
            "duration_s": float(self.time[-1]),
            "timestep_s": self.timestep,
            "integrator": self.integrator,
            "axes": list(AXIS_NAMES),
            "peaks": [p.to_dict() for p in self.peaks],
            "time_on_stops_s": {n: row(v) for n, v in zip(self.mount_names, self.time_on_stops_s)},
            "limit_used_max": {n: row(v) for n, v in zip(self.mount_names, self.limit_used_max)},
            "time_beyond_limits_s": {n: row(v) for n, v in zip(self.mount_names, self.time_beyond_limits_s)},
            "worst_limit": self.worst.to_dict() if self.worst is not None else None,
            "start_displacement": [float(v) for v in self.start_displacement],
            "steps": self.steps,
            "steps_per_second": self.steps_per_second,
            "notes": list(self.notes),
        }
        if self.point_names:
            out["points"] = [{"name": p.name, "body": p.body, "position": list(p.position)}
                             for p in self.system.points]
        if self.event.run_up is not None:
            ru = self.event.run_up
            out["run_up"] = {"rpm": [ru.rpm_start, ru.rpm_end], "duration_s": ru.duration,
                             "gyroscopic_change": self.gyroscopic_change}
            out["order_tracks"] = [tr.to_dict() for tr in self.order_tracks]
        return out


@dataclass(frozen=True)
class PreparedEvent:
    """Everything a run needs, computed (and its cost checked) before any step.

    Made by :func:`prepare_event` and run by :func:`run_prepared`: the two halves of :func:`run_event`, kept
    apart so that a caller can check every option and the run's cost before it commits to the run.
    """

    system: EngineSystem = field(repr=False)
    event: Event
    case: Optional[LoadCase]
    options: TransientOptions
    timestep: float
    nstep: int
    model: object = field(repr=False)  # the MuJoCo curve model
    qpos0: np.ndarray = field(repr=False)  # the start equilibrium
    start_iterations: int
    start_residual: float
    wrench: Optional[np.ndarray] = field(repr=False)  # (nstep, 6n) a run-up's per-step loads (else None)
    v0: np.ndarray = field(repr=False)  # (6n,) the start velocities (the ground's, in its frame)
    curves: tuple = field(repr=False)  # per mount, the three static curves
    crank_train: object = field(default=None, repr=False)  # a run-up's crank train
    orders: tuple = ()  # a run-up's orders
    x_periodic: Optional[np.ndarray] = field(default=None, repr=False)  # (6n,) the start's periodic displacement
    tangent: Optional[EngineSystem] = field(default=None, repr=False)  # the linear system the run-up is compared to
    run_model: object = field(default=None, repr=False)  # the model run (the curve model + moving bases)
    stage_inputs: object = field(default=None, repr=False)  # engsim.sim.stages.StageInputs (None: a run-up)


def _check_stability(system, curves_, timestep, integrator):
    """OptionError when the stiffest segments of the curves make ``timestep`` unstable for ``integrator``."""
    allowed = stability_limit(integrator)
    if allowed is None:
        return
    import dataclasses

    from engsim.analysis import linear
    mounts = []
    for m, row in zip(system.mounts, curves_):
        rates = [float(np.max(c.slopes)) if c is not None else 0.0 for c in row]
        mounts.append(dataclasses.replace(m, rates=tuple(rates), curves=(None, None, None), limits=(None, None, None),
                                          static_ratio=None))
    stiff = dataclasses.replace(system, mounts=tuple(mounts), load_cases=())
    k = linear.stiffness_matrix(stiff)
    mm = linear.mass_matrix(stiff)
    w2 = np.linalg.eigvals(np.linalg.solve(mm, k)).real
    omega = float(np.sqrt(max(w2.max(), 0.0)))
    if beyond_stability(omega, timestep, integrator):
        raise OptionError(
            f"timestep={timestep:g}: timestep {timestep:g} s is too large for the stiffest segments of the curves (up "
            f"to {omega / (2 * np.pi):.3g} Hz on the stops) with the {integrator} integrator (omega*h = "
            f"{omega * timestep:.2f}, stability limit {STABILITY_LIMIT[integrator]:.3g}); use at most "
            f"{allowed / omega:.2g} s (stable), or "
            f"{0.2 / omega:.2g} s for RK4's period error (omega h)^4 / 120 below 1e-5 on the stops")


def _run_up_setup(event, opt, crank_train):
    """(orders, timestep) of a run-up, checked before any run."""
    from engsim.analysis import excitation, order_tracking
    ru = event.run_up
    if crank_train is None:
        raise ModelError("a run-up needs the crank train: its excitation drives the run", field="crank_train",
                         hint="add [crank_train] to the input, or give another event")
    orders = tuple(float(k) for k in (opt.orders if opt.orders is not None else excitation.default_orders(crank_train)))
    window = order_tracking.WINDOW_CYCLES * crank_train.strokes / 2.0
    order_tracking.check_orders(orders, window)
    turns = float(ru.phase_at(ru.duration)) / (2 * np.pi)
    if turns < window + crank_train.strokes / 2.0:
        raise OptionError(f"the run-up turns the crank {turns:.3g} times, fewer than the {window:g} turns of one "
                          "order-tracking window and one cycle; lengthen its duration")
    top = max(orders) * max(ru.rpm_start, ru.rpm_end) / 60.0  # Hz, the highest order at the highest rpm
    h = opt.timestep or event.timestep
    if h is None:
        h = min(DEFAULT_TIMESTEP, 1.0 / (RUN_UP_STEPS_PER_PERIOD * top))
        h = ru.duration / int(np.ceil(ru.duration / h))  # a whole number of steps: the run ends at the ramp's end
    elif 1.0 / (h * top) < MIN_STEPS_PER_PERIOD:
        raise OptionError(f"timestep={h:g}: order {max(orders):g} at {max(ru.rpm_start, ru.rpm_end):g} rpm "
                          f"({top:.4g} Hz) gets {1.0 / (h * top):.3g} steps a period, fewer than "
                          f"{MIN_STEPS_PER_PERIOD}; use at most {1.0 / (MIN_STEPS_PER_PERIOD * top):.2g} s "
                          f"(or leave the timestep out: {RUN_UP_STEPS_PER_PERIOD} steps a period)")
    return orders, float(h)


def _run_up_wrench(system, ct, ru, orders, nstep, h, progress=None) -> np.ndarray:
    """(nstep, 6n): each step's two-point Gauss mean of the quasi-steady excitation; ``progress(done, total,
    stage)`` after every chunk."""
    from engsim.analysis import excitation
    out = np.zeros((nstep, 6 * system.n_bodies))
    k = np.asarray(orders, float)
    g = 0.5 / np.sqrt(3.0)
    for a in range(0, nstep, _LOAD_CHUNK):
        n = np.arange(a, min(nstep, a + _LOAD_CHUNK))
        for c in (0.5 - g, 0.5 + g):
            tq = (n + c) * h
            f = excitation.order_loads(system, ct, ru.rpm_at(tq), orders)  # (n, no, 6n)
            out[n] += 0.5 * np.einsum("nok,no->nk", f, np.exp(1j * np.outer(ru.phase_at(tq), k))).real
        if progress is not None:
            progress(int(n[-1]) + 1, nstep, "run-up loads")
    return out


def _tangent_system(system, curves_, deflection):
    """The linear system of the run's static curves at ``deflection`` (m, 3): each axis's tangent rate,
    viscous damping only (what the run has)."""
    import dataclasses
    mounts = []
    eps = 1e-7
    for i, (m, row) in enumerate(zip(system.mounts, curves_)):
        rates = [float((c.force_at(deflection[i, j] + eps) - c.force_at(deflection[i, j] - eps)) / (2 * eps))
                 if c is not None else 0.0 for j, c in enumerate(row)]
        mounts.append(dataclasses.replace(m, rates=tuple(rates), curves=(None, None, None), limits=(None, None, None),
                                          dynamic=(None, None, None), structural=(0.0, 0.0, 0.0), static_ratio=None))
    return dataclasses.replace(system, mounts=tuple(mounts), load_cases=())


def _periodic_start(system, tangent, ct, ru, orders):
    """(x, v) (6n,): the analytic periodic state of every order at the start rpm, at crank angle 0."""
    from engsim.analysis import excitation
    from engsim.analysis.orders import order_response_from_loads
    loads = excitation.order_loads(system, ct, [ru.rpm_start], orders)
    resp = order_response_from_loads(tangent, [ru.rpm_start], orders, loads, damping="viscous")
    amp = resp.cg[0]  # (no, 6n)
    k = np.asarray(orders, float)[:, None]
    return amp.sum(axis=0).real, (1j * ru.omega_start * k * amp).sum(axis=0).real


def prepare_event(system: EngineSystem, event: Event, options: TransientOptions | None = None, *,
                  crank_train=None, progress: Callable[[int, int, str], None] | None = None) -> PreparedEvent:
    """The model, the start equilibrium and the per-step loads of ``event`` (no run yet).

    ``crank_train`` (:class:`~engsim.model.crank_train.CrankTrain`) drives a run-up (required for one);
    ``progress(done, total, stage)`` after every chunk of a run-up's loads.

    Raises
    ------
    ModelError
        An unknown start case; a run-up without a crank train.
    OptionError
        A timestep beyond the stability limit of the stiffest curve segments, or more than
        :data:`MAX_TRANSIENT_STEPS` steps; a run-up's orders, timestep or duration that the tracking cannot
        resolve.
    SimulationError
        When no static equilibrium is found at t = 0.
    """
    mjcf.refuse_rotational(system)  # not built in MuJoCo yet: one line before any work
    opt = options or TransientOptions()
    case = system.load_case(event.start_case) if event.start_case else None
    orders = ()
    if event.run_up is not None:
        orders, h = _run_up_setup(event, opt, crank_train)
    else:
        h = float(opt.timestep or event.timestep or DEFAULT_TIMESTEP)
    nstep = int(np.ceil(event.duration / h - 1e-9))
    if nstep > MAX_TRANSIENT_STEPS:
        raise OptionError(f"timestep={h:g}: the event of {event.duration:g} s would take {nstep:,} steps, more than "
                          f"the limit of {MAX_TRANSIENT_STEPS:,} (engsim.sim.transient.MAX_TRANSIENT_STEPS); use a "
                          f"timestep of at least {event.duration / MAX_TRANSIENT_STEPS:.2g} s")
    curves_ = _curves.axis_curves(system, opt.ratio)
    _check_stability(system, curves_, h, opt.integrator)
    gravity = True if case is None else case.gravity
    model = operating.case_model(system, gravity=gravity, damping=True, ratio=opt.ratio, timestep=h,
                                 integrator=opt.integrator)
    nb = system.n_bodies
    # the loads at t = 0 and their start equilibrium (analytic Newton, then Newton on MuJoCo's own forces)
    t0_torque = event.torque.first
    base_case = case or LoadCase(name="rest", gravity=gravity)
    start_case = LoadCase(name="event-start", gravity=gravity, torque=tuple(base_case.torque_array + t0_torque),
                          force=base_case.force, acceleration_g=base_case.acceleration_g)
    wrench0 = operating.case_wrench(system, start_case)
    guess = None
    try:
        from engsim.analysis.operating_point import equilibrium
        op = equilibrium(system, start_case, ratio=opt.ratio, modes=False)
        if op.converged:
            guess = np.concatenate([np.concatenate([b.cg_array + t, q]) for b, t, q in
                                    zip(system.all_bodies, op.translations, op.quaternions)])
    except Exception:  # the MuJoCo Newton below starts from rest and steps the load itself
        guess = None
    qpos0, iters, res = operating.solve_equilibrium(model, system, wrench0, guess)
    v0 = np.zeros(6 * nb)
    wrench = None
    if event.run_up is not None:
        # a run-up's per-step loads (n_step, 6n): the case's constant wrench, the event torque's step means, the
        # ground's (a stage run evaluates them at every stage instead: engsim.sim.stages)
        wrench = np.repeat(operating.case_wrench(system, case)[None], nstep, axis=0)
        wrench[:, 0, 3:] += event.torque.step_means(nstep, h)
        if event.base is not None:
            edges = np.arange(nstep + 1) * h
            vel = event.base.slope_at(edges)  # right-continuous ground velocity at every step boundary
            acc = np.diff(vel, axis=0) / h  # the step's mean acceleration (a jump counts in the step ending at it)
            for i, b in enumerate(system.all_bodies):
                wrench[:, i, :3] -= b.mass * acc
                v0[6 * i:6 * i + 3] = -vel[0]
        wrench = wrench.reshape(nstep, 6 * nb)
    x_per, tangent = None, None
    stage_inputs, run_model = None, model
    if event.run_up is None:
        from engsim.sim.stages import BASE_MASS_RATIO, StageInputs
        moving = _moving_bases(system, event, BASE_MASS_RATIO)
        if moving:
            run_model = operating.case_model(system, gravity=gravity, damping=True, ratio=opt.ratio, timestep=h,
                                             integrator=opt.integrator, base_inputs=moving)
        bases = tuple((6 * nb + k, b, int(run_model.dof_bodyid[6 * nb + k]))
                      for k, b in enumerate(event.base_inputs))
        stage_inputs = StageInputs(wrench=operating.case_wrench(system, case), torque=event.torque,
                                   ground=event.base, bases=bases)  # the ground's jump at 0 is one of its jumps
    if event.run_up is not None:
        wrench += _run_up_wrench(system, crank_train, event.run_up, orders, nstep, h, progress)
        d0 = operating.mount_kinematics(system, qpos0[None], np.zeros((1, 6 * nb))).deflection[0]
        tangent = _tangent_system(system, curves_, d0)
        x_per, v_per = _periodic_start(system, tangent, crank_train, event.run_up, orders)
        v0 = v0 + v_per
    return PreparedEvent(system=system, event=event, case=case, options=opt, timestep=h, nstep=nstep, model=model,
                         qpos0=qpos0, start_iterations=iters, start_residual=res,
                         wrench=wrench, v0=v0, curves=curves_, crank_train=crank_train, orders=orders,
                         x_periodic=x_per, tangent=tangent, run_model=run_model, stage_inputs=stage_inputs)


def _moving_bases(system, event, mass_ratio) -> tuple:
    """``((mount index, world direction, mass), ...)`` of the event's base inputs (ModelError for a mount that
    is not on the ground, or unknown)."""
    from engsim.model.system import GROUND
    names = [m.name for m in system.mounts]
    total = float(sum(b.mass for b in system.all_bodies))
    out = []
    for i, b in enumerate(event.base_inputs):
        if b.mount not in names:
            raise ModelError(f"unknown mount {b.mount!r}", field=f"event.base_inputs[{i}].mount",
                             hint=f"the system's mounts: {', '.join(names)}")
        k = names.index(b.mount)
        m = system.mounts[k]
        if m.base != GROUND:
            raise ModelError(f"mount {b.mount!r} sits on the body {m.base!r}, not the ground",
                             field=f"event.base_inputs[{i}].mount", hint="a base input moves a ground mount's base")
        out.append((k, np.asarray(m.rotation, float)[:, b.axis], mass_ratio * total))
    return tuple(out)


def run_event(system: EngineSystem, event: Event, options: TransientOptions | None = None, *,
              progress: Callable[[int, int, str], None] | None = None, crank_train=None) -> TransientResult:
    """Run ``event`` on ``system`` in MuJoCo (see the module docstring); ``progress(done, total, stage)``
    after every piece of :data:`~engsim.sim.rollout.CHUNK_STEPS` steps; ``crank_train`` drives a run-up."""
    prep = prepare_event(system, event, options, crank_train=crank_train)
    return run_prepared(prep, progress)


def run_prepared(prep: PreparedEvent, progress: Callable[[int, int, str], None] | None = None) -> TransientResult:
    """Run an event prepared by :func:`prepare_event` in MuJoCo; ``progress`` as in :func:`run_event`.

    Raises
    ------
    SimulationError
        When the run produces a non-finite state.
    """
    system, model, h, nstep = prep.system, prep.model, prep.timestep, prep.nstep
    nb = system.n_bodies
    cg = mjcf.reference_positions(system)
    x0, _ = simulate.analytic_state(model, cg, prep.qpos0, np.zeros(6 * nb))
    if prep.x_periodic is not None:
        x0 = x0 + prep.x_periodic
    if progress is not None:
        progress(0, nstep, "MuJoCo run")
    t_start = _time.perf_counter()
    zb = zbd = None
    if prep.stage_inputs is not None:
        from engsim.sim.stages import run_stages
        rm = prep.run_model
        nin = len(prep.stage_inputs.bases)
        q0 = np.concatenate([prep.qpos0, np.zeros(nin)])
        _, qv0 = _qvel_of(x0, prep.v0, nb)
        qv0 = np.concatenate([qv0, np.zeros(nin)])
        sr = run_stages(rm, q0, qv0, nstep, h, prep.stage_inputs,
                        progress=(lambda d, n: progress(d, n, "MuJoCo run")) if progress is not None else None)
        wall = _time.perf_counter() - t_start
        x, v = simulate.analytic_state(model, cg, sr.qpos[:, :7 * nb], sr.qvel[:, :6 * nb])
        zb, zbd = sr.qpos[:, 7 * nb:], sr.qvel[:, 6 * nb:]
    else:
        traj = simulate.run(model, cg, x0[None], prep.v0[None], nstep=nstep, threads=1, wrench=prep.wrench[None],
                            progress=(lambda d, n: progress(d, n, "MuJoCo run")) if progress is not None else None)
        wall = _time.perf_counter() - t_start
        x = np.concatenate([x0[None], traj.x[0]])  # (nt, 6n), relative to the ground
        v = np.concatenate([prep.v0[None], traj.v[0]])
    t = np.arange(nstep + 1) * h  # the step grid (MuJoCo's time sums h step by step)
    # MuJoCo states again (quaternions; body-axes angular velocity) for the mount kinematics
    xb = x.reshape(len(t), nb, 6)
    quat = simulate.quat_from_rotvec(xb[..., 3:])
    qpos = np.concatenate([cg[None] + xb[..., :3], quat], axis=-1).reshape(len(t), 7 * nb)
    vb = v.reshape(len(t), nb, 6)
    w_body = np.einsum("tnji,tnj->tni", simulate.quat_to_matrix(quat), vb[..., 3:])
    qvel = np.concatenate([vb[..., :3], w_body], axis=-1).reshape(len(t), 6 * nb)
    motion = operating.mount_kinematics(system, qpos, qvel)
    d, dd = motion.deflection, motion.rate
    names = [m.name for m in system.mounts]
    for k, b in enumerate(prep.event.base_inputs):  # relative to the moving base
        i = names.index(b.mount)
        d[:, i, b.axis] -= zb[:, k]
        dd[:, i, b.axis] -= zbd[:, k]
    elastic = np.zeros_like(d)
    for i, row in enumerate(prep.curves):
        for j, c in enumerate(row):
            if c is not None:
                elastic[:, i, j] = c.force_at(d[:, i, j])
    viscous = np.array([m.viscous for m in system.mounts])
    force = elastic + viscous[None] * dd
    ground = None
    disp, vel = x.copy(), v.copy()
    if prep.event.base is not None:
        ground = prep.event.base.at(t)
        ground_rate = prep.event.base.slope_at(t)
        for i in range(nb):
            disp[:, 6 * i:6 * i + 3] += ground
            vel[:, 6 * i:6 * i + 3] += ground_rate
    case = prep.case
    torque = prep.event.torque.at(t) + (case.torque_array if case is not None else 0.0)
    if not (np.all(np.isfinite(disp)) and np.all(np.isfinite(force))):
        raise SimulationError("the transient run produced a non-finite state; use a smaller timestep")
    pd, pv, pa = _point_histories(system, t, disp, vel)
    peaks = _peaks(system, t, disp, d, force) + _point_peaks(system, t, pd, pv, pa)
    stops, beyond, used, worst = _limits(system, prep.curves, t, d, h)
    start = disp[0]
    tracks, gyro, rpm, notes = (), None, None, NOTES
    if prep.event.base_inputs:
        notes = notes + ("base inputs: " + ", ".join(f"{b.mount} ({AXIS_NAMES[b.axis]})" for b in
                                                      prep.event.base_inputs)
                         + " move their mount's base; its deflection and force are relative to the moving base",)
    if prep.event.run_up is not None:
        tracks, gyro = _track(prep, t, force)
        rpm = prep.event.run_up.rpm_at(t)
        notes = NOTES + RUN_UP_NOTES
    return TransientResult(system=system, event=prep.event, case=case, timestep=h,
                           integrator=prep.options.integrator, time=t, displacement=disp, ground=ground,
                           torque=torque, deflection=d, deflection_rate=dd, elastic_force=elastic, force=force,
                           peaks=peaks, time_on_stops_s=stops, time_beyond_limits_s=beyond, limit_used_max=used,
                           worst=worst, start_displacement=start, start_iterations=prep.start_iterations,
                           start_residual=prep.start_residual, steps=nstep, wall_s=wall,
                           steps_per_second=float(nstep / wall) if wall > 0 else float("inf"), notes=notes,
                           rpm=rpm, order_tracks=tracks, gyroscopic_change=gyro, velocity=vel,
                           point_displacement=pd, point_velocity=pv, point_acceleration=pa,
                           base_input_displacement=zb if prep.event.base_inputs else None)


def _point_histories(system, t, disp, vel):
    """The named points' (nt, np, 3) displacement, velocity and acceleration (module docstring; None
    without points)."""
    points = getattr(system, "points", ())
    if not points:
        return None, None, None
    idx = np.array([system.body_index(p.body) for p in points])
    r = np.array([p.position for p in points]) - np.array([system.all_bodies[i].cg for i in idx])  # (np, 3)
    xb, vb = disp.reshape(len(t), -1, 6)[:, idx], vel.reshape(len(t), -1, 6)[:, idx]  # (nt, np, 6)
    rot = simulate.quat_to_matrix(simulate.quat_from_rotvec(xb[..., 3:]))  # (nt, np, 3, 3)
    turned = np.einsum("tpij,pj->tpi", rot, r)
    pd = xb[..., :3] + turned - r[None]
    pv = vb[..., :3] + np.cross(vb[..., 3:], turned)
    pa = np.gradient(pv, t, axis=0, edge_order=2) if len(t) > 2 else np.zeros_like(pv)
    return pd, pv, pa


_POINT_QUANTITIES = ("displacement", "velocity", "acceleration")


def _point_peaks(system, t, pd, pv, pa) -> tuple:
    if pd is None:
        return ()
    return tuple(_peak(p.name, f"{q}.{ax}", t, arr[:, k, j]) for k, p in enumerate(system.points)
                 for q, arr in zip(_POINT_QUANTITIES, (pd, pv, pa)) for j, ax in enumerate("xyz"))


#: What a run-up states about its physics, beside :data:`NOTES`.
RUN_UP_NOTES = (
    "run-up: the crank train's quasi-steady excitation at the instantaneous rpm (the ramp's own angular "
    "acceleration terms left out); the gyroscopic coupling of the spinning parts left out (gyroscopic_change "
    "bounds its effect); started from the analytic periodic state at the start rpm",
)


def _qvel_of(x, v, nb):
    """MuJoCo (qpos, qvel) of analytic ``x``, ``v`` (6n,) (the rotation part; qpos's is not used)."""
    xb, vb = x.reshape(nb, 6), v.reshape(nb, 6)
    quat = simulate.quat_from_rotvec(xb[:, 3:])
    w_body = np.einsum("nji,nj->ni", simulate.quat_to_matrix(quat), vb[:, 3:])
    return quat, np.concatenate([vb[:, :3], w_body], axis=-1).ravel()


def _track(prep, t, force):
    """The run-up's order tracks of every mount's force beside the steady analytic response, and the largest
    change the gyroscopic coupling makes to the steady mount forces (relative to the largest)."""
    from engsim.analysis import excitation, order_tracking
    from engsim.analysis.orders import order_response_from_loads
    ru, ct, orders = prep.event.run_up, prep.crank_train, prep.orders
    tr = order_tracking.track_orders(t, ru.phase_at(t), force, orders, cycle_turns=ct.strokes / 2.0)
    loads = excitation.order_loads(prep.system, ct, tr.rpm, orders)
    steady = order_response_from_loads(prep.tangent, tr.rpm, orders, loads, damping="viscous").mount_forces
    gyro = 0.0
    if ct.rotating_inertia > 0:
        spun = order_response_from_loads(prep.tangent, tr.rpm, orders, loads, rotating_inertia=ct.rotating_inertia,
                                         spin_axis=ct.crank_axis, spin_body=ct.body, damping="viscous").mount_forces
        big = float(np.abs(steady).max())
        gyro = float(np.abs(np.abs(spun) - np.abs(steady)).max() / big) if big > 0 else 0.0
    out = []
    for i, m in enumerate(prep.system.mounts):
        for j, k in enumerate(orders):
            out.append(OrderTrack(mount=m.name, order=float(k), rpm=tr.rpm, amplitude=tr.amplitude[:, j, i, :],
                                  steady=steady[:, j, i, :]))
    return tuple(out), gyro


_DOF_QUANTITIES = ("displacement.x", "displacement.y", "displacement.z", "rotation.x", "rotation.y", "rotation.z")


def _peak(name, quantity, t, series):
    k = int(np.argmax(np.abs(series)))
    return Peak(name=name, quantity=quantity, value=float(series[k]), time_s=float(t[k]))


def _peaks(system, t, disp, d, force) -> tuple:
    out = []
    for i, b in enumerate(system.all_bodies):
        for j, q in enumerate(_DOF_QUANTITIES):
            out.append(_peak(b.name, q, t, disp[:, 6 * i + j]))
    for i, m in enumerate(system.mounts):
        for j, ax in enumerate(AXIS_NAMES):
            out.append(_peak(m.name, f"deflection.{ax}", t, d[:, i, j]))
        for j, ax in enumerate(AXIS_NAMES):
            out.append(_peak(m.name, f"force.{ax}", t, force[:, i, j]))
    return tuple(out)


def _limits(system, curves_, t, d, h):
    """Time on the stops, beyond the limits, the largest share of each limit used, and the worst of them.

    Each sample after time 0 stands for the step that ends at it (h of time)."""
    nm = system.n_mounts
    stops = np.zeros((nm, 3))
    beyond = np.full((nm, 3), np.nan)
    used = np.full((nm, 3), np.nan)
    worst = None
    dd = d[1:]
    for i, m in enumerate(system.mounts):
        for j in range(3):
            x = dd[:, i, j]
            c = m.curves[j]
            if c is not None:
                stops[i, j] = h * float(np.count_nonzero((x > c.deflection[-1]) | (x < c.deflection[0])))
            lim = m.limits[j]
            if lim is None:
                continue
            lo, hi = lim
            share = np.where(d[:, i, j] >= 0, d[:, i, j] / hi, d[:, i, j] / lo)
            k = int(np.argmax(share))
            used[i, j] = float(share[k])
            beyond[i, j] = h * float(np.count_nonzero((x > hi) | (x < lo)))
            if worst is None or share[k] > worst.used:
                worst = WorstLimit(mount=m.name, axis=AXIS_NAMES[j], used=float(share[k]),
                                   deflection=float(d[k, i, j]), limit=float(hi if d[k, i, j] >= 0 else lo),
                                   time_s=float(t[k]))
    return stops, beyond, used, worst
