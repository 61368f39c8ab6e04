"""A transient run with its loads and base motion evaluated at every RK4 stage (MuJoCo time domain).

Why: holding a load's mean over the step through RK4's four stages makes a ramp or a pulse second order
(6-7.5e-4 of the response at 1 ms), and applying a velocity jump as the mean acceleration of the step that
holds it lands it half a step early (first order).  Here:

* **Loads at the stage time.**  ``mjcb_control`` (MuJoCo's control callback, called inside every
  ``mj_forward`` after the passive and bias forces and before ``xfrc_applied`` is used) sets the engine's
  couple ``T(t)`` at ``d.time``, which ``mj_RK4`` sets to each stage's time.  The callback is installed for
  the run alone (the previous one restored afterwards, also on an error) and acts only on the run's own
  model (any other model stepped meanwhile is left alone).
* **Steps split at every corner.**  Every time where an input is not smooth (a torque table's times, a
  base table's times, a bump's start and end) inside a step splits that step there, so each sub-step sees
  smooth inputs and RK4 keeps its fourth order (its error ``O(h^4)`` globally); the samples stay on the
  regular grid.
* **Velocity jumps exact.**  A displacement table's velocity jump (``[event.base]`` or a mount's input) is
  an exact velocity change at the sub-step boundary at its time: in the ground's frame (``[event.base]``)
  every body's relative velocity changes by ``-dv``; a mount's base body's velocity by ``+dv``.
* **Moving bases.**  A mount's base input is a body on a slide joint along the input's axis
  (:func:`engsim.sim.spec.build_spec` ``base_inputs``), so the mount's springs AND dampers see the base's
  motion (a mocap body would carry no velocity into the tendon dampers).  It is driven by the generalized
  force ``M a(t) - qfrc_passive + qfrc_bias`` on its joint at every stage: its own weight and the whole
  force its mount exerts on it at that stage cancelled, so its acceleration is exactly the prescribed
  ``a(t)`` whatever its mass (:data:`BASE_MASS_RATIO` times the system's, which keeps the round-off of that
  cancellation at ``eps * (|a| + g)``).  The base's motion error is then RK4's own on ``z'' = a(t)``:
  exact for a table (``a = 0`` between its jumps), ``O(h^4)`` for a bump (Simpson's rule on its smooth
  acceleration; the tests bound it), and no error from a finite mass.  Euler and the implicit integrators
  evaluate the forces once per step: there the base takes each sub-step's MEAN acceleration (its velocity
  exact at every step, its position off by at most ``h |v|max``, first order like the integrator).

No mujoco.rollout here: one ``mj_step`` per sub-step from Python (about 2-4 times the rollout's cost per
step; a run-up, whose loads are precomputed Gauss means, still uses the rollout).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

import mujoco

from engsim.errors import SimulationError
from engsim.sim import rollout as simulate

__all__ = ["BASE_MASS_RATIO", "StageRun", "StageInputs", "run_stages", "breakpoints"]

#: The mass of a moving base body over the system's total mass (its prescribed motion does not depend on it:
#: the module docstring; heavy so that a plain MuJoCo reading the model without the callback barely moves it).
BASE_MASS_RATIO = 1e6
#: Steps between two progress reports and finiteness checks.
_REPORT_STEPS = 2000


@dataclass(frozen=True)
class StageInputs:
    """What a stage run applies.

    wrench : (nb, 6) -- constant world-axes force and couple on each body's C.G. (the start case's loads)
    torque : TimeTable or None -- the event's couple on the engine (body 0), N*m, at each stage's time
    ground : TimeTable or None -- ``[event.base]``'s ground displacement (the run is in its frame)
    bases : tuple of (dof index, BaseInput, body id) -- the moving bases' slide joints
    """

    wrench: np.ndarray
    torque: object = None
    ground: object = None
    bases: tuple = ()


@dataclass(frozen=True)
class StageRun:
    """qpos (nt, nq), qvel (nt, nv) at the grid times ``n h`` (after any jump at that time), and the
    MuJoCo sub-steps taken."""

    qpos: np.ndarray
    qvel: np.ndarray
    substeps: int


def breakpoints(inputs: StageInputs, duration: float) -> np.ndarray:
    """Sorted unique times in ``(0, duration)`` where an input is not smooth."""
    ts = []
    if inputs.torque is not None:
        ts.extend(inputs.torque.time)
    if inputs.ground is not None:
        ts.extend(inputs.ground.time)
    for _, b, _ in inputs.bases:
        ts.extend(b.breakpoints())
    t = np.unique(np.asarray(ts, float))
    return t[(t > 0) & (t < duration)]


def _jumps(inputs: StageInputs, nb: int, nv: int, layout: tuple) -> dict:
    """{time: (nv,) velocity change}: every table's velocity jump (t >= 0)."""
    out = {}

    def add(t, dv):
        out.setdefault(float(t), np.zeros(nv))
        out[float(t)] += dv

    if inputs.ground is not None:
        g = inputs.ground
        for t in np.unique(g.time_array):
            after = g.slope_at(t)
            before = g.slope_at(np.nextafter(t, -np.inf)) if t > 0 else np.zeros(3)
            if np.any(after != before):
                dv = np.zeros(nv)
                for b in layout[:nb]:  # relative velocities in the ground's frame (a held translation has none)
                    for k, dof in enumerate(b.dofs):
                        if dof < 3:
                            dv[b.qvel + k] = -(after - before)[dof]
                add(t, dv)
    for dof, b, _ in inputs.bases:
        for t, d in b.jumps():
            dv = np.zeros(nv)
            dv[dof] = d
            add(t, dv)
    return out


def _acceleration_fn(b) -> Callable[[float, float], float]:
    """``acc(t, mid)``: the base's acceleration at ``t`` within the sub-step whose midpoint is ``mid`` (the
    sub-step decides the piece, so that a stage at a corner takes the sub-step's side of it)."""
    if not b.is_bump:
        return lambda t, mid: 0.0
    w = 2 * math.pi * b.speed / b.length
    amp, t0, t1 = 0.5 * b.height * w * w, b.start_time, b.start_time + b.length / b.speed

    def acc(t, mid):
        return amp * math.cos(w * (t - t0)) if t0 <= mid <= t1 else 0.0
    return acc


def _mean_acceleration_fn(b) -> Callable[[float, float], float]:
    """``mean(a, b)``: the base's mean acceleration over the sub-step ``[a, b]`` (its velocity change / length)."""
    if not b.is_bump:
        return lambda a, c: 0.0
    w = 2 * math.pi * b.speed / b.length
    amp, t0, t1 = 0.5 * b.height * w, b.start_time, b.start_time + b.length / b.speed

    def mean(a, c):
        if not t0 <= 0.5 * (a + c) <= t1:
            return 0.0
        return amp * (math.sin(w * (c - t0)) - math.sin(w * (a - t0))) / (c - a)
    return mean


def run_stages(model, qpos0, qvel0, nstep: int, h: float, inputs: StageInputs,
               progress: Optional[Callable[[int, int], None]] = None) -> StageRun:
    """Run ``nstep`` steps of ``h`` from ``qpos0``, ``qvel0`` with ``inputs`` applied at every stage.

    The first joints are the system bodies' (free joints, or a reduced body's slides and hinges:
    :func:`engsim.sim.rollout.layout`; ``inputs.wrench`` rows in that order); jumps at time 0 are applied to
    ``qvel0``.

    Raises
    ------
    SimulationError
        When the run produces a non-finite state (or MuJoCo resets it after a divergence).
    """
    data = mujoco.MjData(model)
    nb = len(inputs.wrench)
    lay = simulate.layout(model)
    body_ids = [b.body for b in lay[:nb]]
    engine = body_ids[0]
    base_wrench = np.asarray(inputs.wrench, float)
    xfrc = np.zeros((model.nbody, 6))
    for i, bid in enumerate(body_ids):
        xfrc[bid] = base_wrench[i]
    engine_couple = xfrc[engine, 3:].copy()
    # the slide joint's mass-matrix entry is its body's mass (a slide joint on a child of the world, no armature)
    rk4 = int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4)
    if rk4:
        bases = [(int(dof), _acceleration_fn(b), float(model.body_mass[int(model.dof_bodyid[dof])]))
                 for dof, b, _ in inputs.bases]
    else:  # one force evaluation per step: the sub-step's mean acceleration (its velocity change exact)
        means = [_mean_acceleration_fn(b) for _, b, _ in inputs.bases]
        bases = [(int(dof), (lambda t, mid, k=k: piece["amean"][k]),
                  float(model.body_mass[int(model.dof_bodyid[dof])])) for k, (dof, _, _) in enumerate(inputs.bases)]
    duration = nstep * h
    breaks = breakpoints(inputs, duration)
    jumps = _jumps(inputs, nb, model.nv, lay)
    tol = 1e-9 * h
    # the couple is linear between breakpoints: T(t) = T(start) + slope (t - start) on each segment
    piece = {"a": 0.0, "mid": 0.0, "t0": np.zeros(3), "slope": np.zeros(3), "amean": [0.0] * len(inputs.bases)}
    torque = inputs.torque
    seg_state = {"seg": -1, "hooked": None}

    def set_piece(a, b):
        """The sub-step [a, b]: its segment's couple and whether the callback is needed."""
        piece["mid"] = 0.5 * (a + b)
        if not rk4:
            piece["amean"] = [fn(a, b) for fn in means]
        seg = int(np.searchsorted(breaks, a + tol, side="right"))
        if seg != seg_state["seg"]:
            seg_state["seg"] = seg
            start = 0.0 if seg == 0 else float(breaks[seg - 1])
            piece["a"] = start
            if torque is not None:
                piece["t0"] = torque.at(start)
                piece["slope"] = torque.slope_at(start)
            need = bool(bases) or bool(np.any(piece["slope"] != 0))
            if not need:  # a constant couple on this segment: set once, no callback
                data.xfrc_applied[engine, 3:] = engine_couple + piece["t0"]
            if need != seg_state["hooked"]:
                mujoco.set_mjcb_control(control if need else None)
                seg_state["hooked"] = need

    def control(m, d):
        if m is not model_ref:
            return
        t, mid = d.time, piece["mid"]
        if torque is not None:
            d.xfrc_applied[engine, 3:] = engine_couple + piece["t0"] + piece["slope"] * (t - piece["a"])
        for dof, acc, mass in bases:
            d.qfrc_applied[dof] = mass * acc(t, mid) - d.qfrc_passive[dof] + d.qfrc_bias[dof]

    model_ref = model
    data.qpos[:] = qpos0
    qvel = np.array(qvel0, float)
    for t, dv in jumps.items():
        if abs(t) <= tol:
            qvel += dv
    data.qvel[:] = qvel
    data.xfrc_applied[:] = xfrc
    qpos_out = np.empty((nstep + 1, model.nq))
    qvel_out = np.empty((nstep + 1, model.nv))
    qpos_out[0], qvel_out[0] = data.qpos, data.qvel
    jump_times = np.array(sorted(t for t in jumps if t > tol), float)
    previous = mujoco.get_mjcb_control()
    saved_h = float(model.opt.timestep)
    substeps = 0
    try:
        k = 0  # next breakpoint
        for n in range(nstep):
            a, b = n * h, (n + 1) * h
            cuts = []
            while k < len(breaks) and breaks[k] < b - tol:
                if breaks[k] > a + tol:
                    cuts.append(float(breaks[k]))
                k += 1
            edges = [a] + cuts + [b]
            for s0, s1 in zip(edges[:-1], edges[1:]):
                model.opt.timestep = s1 - s0
                data.time = s0
                set_piece(s0, s1)
                mujoco.mj_step(model, data)
                substeps += 1
                if s1 < b - tol:  # an inner breakpoint: its jump, exactly there
                    hit = _jump_at(jumps, jump_times, s1, tol)
                    if hit is not None:
                        data.qvel[:] += hit
            if n + 1 < nstep:
                hit = _jump_at(jumps, jump_times, b, tol)
                if hit is not None:
                    data.qvel[:] += hit
            qpos_out[n + 1], qvel_out[n + 1] = data.qpos, data.qvel
            if (n + 1) % _REPORT_STEPS == 0 or n + 1 == nstep:
                if not (np.all(np.isfinite(qpos_out[n + 1])) and np.all(np.isfinite(qvel_out[n + 1]))
                        and abs(data.time - b) <= 1e-6 * h + 1e-12):
                    raise SimulationError(f"the transient run diverged near t = {b:g} s; use a smaller timestep")
                if progress is not None:
                    progress(n + 1, nstep)
    finally:
        mujoco.set_mjcb_control(previous)
        model.opt.timestep = saved_h
    return StageRun(qpos=qpos_out, qvel=qvel_out, substeps=substeps)


def _jump_at(jumps, times, t, tol):
    if times.size == 0:
        return None
    i = int(np.searchsorted(times, t - tol))
    if i < times.size and abs(times[i] - t) <= tol:
        return jumps[float(times[i])]
    return None
