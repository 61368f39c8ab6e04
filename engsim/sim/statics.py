"""The statics check of :func:`engsim.sim.verify.verify`: MuJoCo's equilibrium under gravity against the analytic one.

The curve model (the mounts' static curves built exactly from tendon pairs, :mod:`engsim.sim.curves`; an axis
without a curve is the straight line of rate / static ratio) runs damped under gravity from the undeflected
pose until every velocity is below :data:`STATIC_SETTLED`; the settled state, polished by Newton on MuJoCo's
own forces, must equal the analytic finite-rotation equilibrium (the Newton solver of ``engsim static``:
:func:`engsim.analysis.operating_point.equilibrium`), every body within :data:`STATIC_RTOL` of its deflection
(:data:`STATIC_FLOOR`, :data:`STATIC_PAIR_MARGIN`).  An existing MJCF file (:mod:`engsim.sim.mjcf_file`) is
checked at its own gravity against its reference pose instead.

:func:`static_setup` / :func:`file_static_setup` build the models and predict the run's length (the verifier
batches the run with its others), :func:`static_result` / :func:`file_static_result` judge its end state, and
:func:`static_check` runs the check alone.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from engsim.analysis.solution import DEFAULT_STATIC_RATIO
from engsim.errors import SimulationError
from engsim.model.system import LoadCase
from engsim.sim import operating
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf
from engsim.sim.elements import ANCHOR_LENGTH
from engsim.sim.integrator import steps_for

__all__ = ["BodyStatic", "StaticCheck", "StaticSetup", "static_setup", "static_result", "file_static_setup",
           "file_static_result", "static_check", "settle", "GRAVITY_CASE", "STATIC_RTOL", "STATIC_FLOOR",
           "STATIC_PAIR_MARGIN", "STATIC_SETTLE_RTOL", "STATIC_SETTLED", "STATIC_MAX_S"]

#: against the analytic finite-rotation equilibrium (the Newton solver of ``engsim static``: n bodies,
#: curves, preloads), each body's translation and rotation within this fraction of its deflection.  Both
#: sides solve the same mount law to Newton's round-off (1e-10 of the load); what is left is the tendon
#: pairs' own error (STATIC_PAIR_MARGIN: below 1e-8 for ordinary mounts), so 1e-6 leaves two decades.
STATIC_RTOL = 1e-6
#: ... the deflection of a body being sqrt(|t|^2 + (R |r|)^2), its C.G.'s translation t and rotation r, R the
#: largest distance from its C.G. to one of its mounts (a rotation is judged by how far it moves the mount
#: points), and never less than this fraction of the largest body's (a body that hardly moves is judged on
#: the scale of the system's deflection, not on a vanishing denominator).  1 percent.
STATIC_FLOOR = 1e-2
#: ... or, where the tendon pairs' own error is larger, this many times it: a pair's transverse force is of
#: third order, k_stiff |u|^3 / (2 L^2), which against a soft axis's k_soft |u| is (k_stiff / k_soft)
#: |u|^2 / (2 L^2) (1.3e-6 for 13 mm across a 1 kN/m shear beside a 150 kN/m compression; 1e-9 and below for
#: the bundled examples).  The tolerance used is in the result.
STATIC_PAIR_MARGIN = 10.0
#: ... and the settled run itself within this fraction of the polished equilibrium: the dynamics under
#: gravity reach the equilibrium (the run stops at velocities below STATIC_SETTLED, about 1e-6 of the sag).
STATIC_SETTLE_RTOL = 1e-3
#: Statics: the run counts as settled when every velocity is below this (m/s, rad/s).
STATIC_SETTLED = 1e-6
#: Statics: the run lasts until every velocity is below STATIC_SETTLED; its
#: length is predicted from the slowest decay rate of the linear damped
#: static model and the run is continued, a quarter of that at a time, up to
#: STATIC_MAX_S of simulated time (the former fixed length was 4 s).
STATIC_MAX_S = 8.0

#: The load case of the statics check: the weight of every body, nothing else.
GRAVITY_CASE = LoadCase(name="gravity", gravity=True)


def _floats(values) -> list:
    return [float(v) for v in values]


@dataclass(frozen=True)
class BodyStatic:
    """One body's static deflection (6,: C.G. translation m, rotation vector rad, global axes): MuJoCo's
    equilibrium (``mujoco``; ``settled``: where its damped run stopped) against the analytic finite-rotation
    equilibrium (``analytic``); ENGSIM's linear deflection (``linear``) beside it, not judged.  Errors are
    relative to the body's deflection (:data:`STATIC_FLOOR`)."""

    name: str
    analytic: tuple
    linear: tuple
    mujoco: tuple
    translation_rel_error: float
    rotation_rel_error: float
    linear_translation_rel_error: float
    linear_rotation_rel_error: float
    passed: bool
    settled: tuple = ()
    settle_rel_error: float = 0.0

    def to_dict(self) -> dict:
        return {"analytic": list(self.analytic), "linear": list(self.linear), "mujoco": list(self.mujoco),
                "translation_rel_error": self.translation_rel_error, "rotation_rel_error": self.rotation_rel_error,
                "linear_translation_rel_error": self.linear_translation_rel_error,
                "linear_rotation_rel_error": self.linear_rotation_rel_error, "passed": self.passed,
                "mujoco_settled": list(self.settled), "settle_rel_error": self.settle_rel_error}


@dataclass(frozen=True)
class StaticCheck:
    """Gravity on, static rates, settled MuJoCo run vs the preload-corrected
    analytic deflection of every body (``bodies``, engine first); the ``*_cg``
    and top-level errors are the engine's."""

    ratio: float
    bodies: tuple
    final_speed: float
    tolerance: float
    reference: str
    passed: bool
    mount_ratios: tuple = ()
    settle_tolerance: float = STATIC_SETTLE_RTOL
    verified: bool = True

    @property
    def engine(self) -> BodyStatic:
        return self.bodies[0]

    @property
    def analytic_cg(self):
        return self.engine.analytic

    @property
    def linear_cg(self):
        return self.engine.linear

    @property
    def mujoco_cg(self):
        return self.engine.mujoco

    @property
    def translation_rel_error(self) -> float:
        return self.engine.translation_rel_error

    @property
    def rotation_rel_error(self) -> float:
        return self.engine.rotation_rel_error

    @property
    def linear_translation_rel_error(self) -> float:
        return self.engine.linear_translation_rel_error

    @property
    def linear_rotation_rel_error(self) -> float:
        return self.engine.linear_rotation_rel_error

    @property
    def max_rel_error(self) -> float:
        """The worst translation or rotation error over every body."""
        return max(max(b.translation_rel_error, b.rotation_rel_error) for b in self.bodies)

    def to_dict(self) -> dict:
        e = self.engine
        out = {"ratio": self.ratio, "analytic_cg": list(e.analytic), "linear_cg": list(e.linear),
               "mujoco_cg": list(e.mujoco), "translation_rel_error": e.translation_rel_error,
               "rotation_rel_error": e.rotation_rel_error,
               "linear_translation_rel_error": e.linear_translation_rel_error,
               "linear_rotation_rel_error": e.linear_rotation_rel_error, "final_speed": self.final_speed,
               "reference": self.reference, "passed": self.passed, "mount_ratios": list(self.mount_ratios),
               "tolerance": self.tolerance, "settle_rel_error": max(b.settle_rel_error for b in self.bodies),
               "settle_tolerance": self.settle_tolerance, "verified": self.verified}
        if len(self.bodies) > 1:
            out["bodies"] = {b.name: b.to_dict() for b in self.bodies}
        return out


@dataclass(frozen=True)
class StaticSetup:
    """The statics check's analytic equilibrium, its MuJoCo models and the settle run's predicted length."""

    op: object  # engsim.analysis.operating_point.OperatingPoint
    settle_model: object  # the curve model with gravity and extra joint damping (the run)
    model: object  # the same without the extra damping (MuJoCo's own equilibrium, Newton's polish)
    seconds: float


def _settled_qpos(system, settled_x) -> np.ndarray:
    """(7n,) qpos of the analytic state ``settled_x`` (6n,: translations and rotation vectors of the C.G.s)."""
    cg = np.reshape(mjcf.reference_positions(system), (system.n_bodies, 3))
    xb = np.reshape(settled_x, (system.n_bodies, 6))
    return np.concatenate([np.concatenate([c + xi[:3], simulate.quat_from_rotvec(xi[3:])]) for c, xi in zip(cg, xb)])


def static_setup(system, ratio, common) -> StaticSetup:
    """The analytic finite-rotation equilibrium under gravity (the Newton solver of ``engsim static``), the
    MuJoCo curve model that carries the preload exactly (tendon pairs, :mod:`engsim.sim.curves`; the mounts'
    static curves, else rate / static ratio), and the predicted time (s) a damped run from the undeflected
    pose needs for its velocities to fall below STATIC_SETTLED."""
    from engsim.analysis.operating_point import equilibrium
    op = equilibrium(system, GRAVITY_CASE, ratio=ratio)
    if not op.converged:
        raise SimulationError(f"the statics check could not be completed: the analytic equilibrium under gravity "
                              f"did not converge ({op.iterations} Newton iterations, {op.load_reached:.0%} of the "
                              "weight); see engsim static")
    m, k_s = op.mass_matrix, op.static_stiffness
    w1 = float(np.sqrt(max(op.static_modes.omega2[0], 0.0)))
    extra = operating.settle_damping(system, w1)
    model = operating.case_model(system, gravity=True, ratio=ratio, timestep=common["timestep"],
                                 integrator=common["integrator"])
    settle_model = copy.deepcopy(model)
    settle_model.dof_damping[:] = extra
    # the linear damped static model: its slowest decay and the speed scale of the sag it starts with
    n = len(m)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(m, k_s), -np.linalg.solve(m, np.diag(extra))]])
    lam = np.linalg.eigvals(a)
    sigma = float(np.min(-lam.real))
    speed = float(np.abs(op.displacement).max() * np.abs(lam).max())
    seconds = np.log(max(speed / STATIC_SETTLED, np.e)) / sigma if sigma > 0 else STATIC_MAX_S
    return StaticSetup(op=op, settle_model=settle_model, model=model, seconds=float(min(seconds, STATIC_MAX_S)))


def _mount_radii(system) -> np.ndarray:
    """(n_bodies,) m: per body, the largest distance from its C.G. to a mount it carries or bases (the lever
    arm that turns its rotation into a motion of the mount points); 1 m for a body without mounts."""
    out = []
    for b in system.all_bodies:
        d = [float(np.linalg.norm(np.asarray(m.position, float) - b.cg_array)) for m in system.mounts
             if b.name in m.between]
        out.append(max(d) if d and max(d) > 0 else 1.0)
    return np.array(out)


def _deflection_scales(system, deflection):
    """(mount radii, per-body scale): each body's deflection sqrt(|t|^2 + (R |r|)^2) of ``deflection`` (6n,),
    never below STATIC_FLOOR of the largest body's (1 for all when nothing moves)."""
    radii = _mount_radii(system)
    e = np.reshape(deflection, (-1, 6))
    size = np.sqrt(np.sum(e[:, :3] ** 2, axis=1) + (radii * np.linalg.norm(e[:, 3:], axis=1)) ** 2)
    scale = np.maximum(size, STATIC_FLOOR * size.max()) if size.max() > 0 else np.ones(len(e))
    return radii, scale


def _body_errors(x, ref, radii, scale):
    """(translation, rotation) errors of each body's 6-vector in ``x`` against ``ref``, relative to ``scale``."""
    x, ref = np.reshape(x, (-1, 6)), np.reshape(ref, (-1, 6))
    return [(float(np.linalg.norm(a[:3] - b[:3]) / s), float(r * np.linalg.norm(a[3:] - b[3:]) / s))
            for a, b, r, s in zip(x, ref, radii, scale)]


def _pair_error_bound(op) -> float:
    """The tendon pairs' own relative error at the operating point ``op``: the largest over the mounts of
    (stiffest / softest tangent rate) |u|^2 / (2 L^2) (STATIC_PAIR_MARGIN)."""
    out = 0.0
    for m in op.mounts:
        k = np.abs(np.asarray(m.tangent_rates, float))
        k = k[k > 0]
        if k.size:
            u = float(np.linalg.norm(m.deflection))
            out = max(out, float(k.max() / k.min()) * u ** 2 / (2 * ANCHOR_LENGTH ** 2))
    return out


#: A body with two or three free rotations is a chain of hinges in MuJoCo (:func:`engsim.sim.spec.joint_names`):
#: its orientation ``R_X(a) R_Y(b)`` differs from the analytic side's rotation vector by ``a b / 2`` about the
#: third axis, so the two finite-rotation equilibria differ at second order, by a fraction of about theta / 2
#: of the deflection (theta the largest such rotation at the equilibrium); the statics tolerance is widened to
#: that bound (measured: 3.1e-4 at theta = 29 mrad against the bound's 1.5e-2; 0 for one hinge, which is exact).
HINGE_BOUND_FACTOR = 0.5


def _hinge_error_bound(system, exact) -> float:
    """HINGE_BOUND_FACTOR times the largest free rotation (rad) at the equilibrium ``exact`` (6n,) of a body with
    two or more free rotations (0 without such a body)."""
    x = np.reshape(exact, (-1, 6))
    out = 0.0
    for i, b in enumerate(system.all_bodies):
        free = np.asarray(b.free_mask[3:], bool)
        if b.is_reduced and free.sum() >= 2:
            out = max(out, HINGE_BOUND_FACTOR * float(np.abs(x[i, 3:][free]).max()))
    return out


def _static_bodies(system, reference, mj, settled, linear_x, scale_of, *, judge_linear=True,
                   tolerance=STATIC_RTOL) -> tuple:
    """Each body's BodyStatic: MuJoCo's equilibrium ``mj`` and its settled run against ``reference`` (6n each),
    ENGSIM's linear deflection beside them (its errors against ``reference`` when ``judge_linear``, else 0),
    relative to each body's deflection in ``scale_of`` (:func:`_deflection_scales`)."""
    radii, scale = _deflection_scales(system, scale_of)
    errs = _body_errors(mj, reference, radii, scale)
    lin_errs = _body_errors(linear_x, reference, radii, scale) if judge_linear else [(0.0, 0.0)] * len(scale)
    settle = [max(t, r) for t, r in _body_errors(settled, mj, radii, scale)]
    bodies = []
    for i, name in enumerate(system.body_names):
        sl = slice(6 * i, 6 * i + 6)
        (tr, rot), (ltr, lrot) = errs[i], lin_errs[i]
        bodies.append(BodyStatic(name=name, analytic=tuple(_floats(reference[sl])),
                                 linear=tuple(_floats(linear_x[sl])), mujoco=tuple(_floats(mj[sl])),
                                 translation_rel_error=tr, rotation_rel_error=rot, linear_translation_rel_error=ltr,
                                 linear_rotation_rel_error=lrot,
                                 passed=bool(tr <= tolerance and rot <= tolerance and settle[i] <= STATIC_SETTLE_RTOL),
                                 settled=tuple(_floats(settled[sl])), settle_rel_error=float(settle[i])))
    return tuple(bodies)


def static_result(system, ref, ratio, settled_x, final_v, setup: StaticSetup) -> StaticCheck:
    """The settled state (6n,) and MuJoCo's polished equilibrium vs the analytic one, every body."""
    if system.is_reduced:  # joints, not free bodies: the model's own layout, then every body's six entries
        q_settled = simulate.qpos_of(setup.model, mjcf.reference_positions(system), settled_x)
    else:
        q_settled = _settled_qpos(system, settled_x)
    q_star = operating.solve_equilibrium(setup.model, system, None, q_settled)[0]
    q0 = setup.model.qpos0
    mj = system.expand(operating.model_difference(setup.model, q_star, q0))
    settled = system.expand(operating.model_difference(setup.model, q_settled, q0))
    exact = np.asarray(setup.op.displacement, float)
    linear_x = np.asarray(ref.static.x, float)
    tolerance = max(STATIC_RTOL, STATIC_PAIR_MARGIN * _pair_error_bound(setup.op), _hinge_error_bound(system, exact))
    bodies = _static_bodies(system, exact, mj, settled, linear_x, exact, tolerance=tolerance)
    speed = float(np.abs(final_v).max())
    ratios = system.static_ratios(override=ratio)
    common = float(ratio) if ratio is not None else (
        system.static_ratio if system.static_ratio is not None else DEFAULT_STATIC_RATIO)
    return StaticCheck(ratio=common, bodies=bodies, final_speed=speed, tolerance=tolerance,
                       reference="finite-rotation equilibrium under gravity (engsim static's Newton solver)",
                       passed=bool(all(b.passed for b in bodies) and speed < STATIC_SETTLED),
                       mount_ratios=tuple(_floats(ratios)))


def file_static_setup(system, ref, file_model) -> StaticSetup:
    """The statics of an MJCF file checked as it is: its own model with gravity, extra joint damping for the
    settle run (about critical for the slowest mode; no equilibrium moves), or nothing when it has no gravity."""
    if file_model.statics is None:
        return StaticSetup(op=None, settle_model=None, model=None, seconds=0.0)
    w1 = float(ref.modes.omega[0])
    extra = operating.settle_damping(system, w1)
    settle = copy.deepcopy(file_model.statics)
    settle.dof_damping[:] = np.asarray(settle.dof_damping) + np.asarray(extra)
    seconds = min(np.log(1e6) / max(w1, 1e-6) * 2.0, STATIC_MAX_S)
    return StaticSetup(op=None, settle_model=settle, model=file_model.statics, seconds=float(seconds))


def file_static_result(system, ref, settled_x, final_v, setup: StaticSetup, file_model) -> StaticCheck:
    """The file's equilibrium under its gravity against the reference pose (its mounts are pre-stretched by the
    static mount forces, so the weight is carried there); errors relative to ENGSIM's static deflection."""
    nb = system.n_bodies
    linear_x = np.asarray(ref.static.x, float)
    zeros = np.zeros(6 * nb)
    if setup.model is None:
        bodies = tuple(BodyStatic(name=name, analytic=tuple(zeros[:6]), linear=tuple(_floats(linear_x[6 * i:6 * i + 6])),
                                  mujoco=tuple(zeros[:6]), translation_rel_error=0.0, rotation_rel_error=0.0,
                                  linear_translation_rel_error=0.0, linear_rotation_rel_error=0.0, passed=True)
                       for i, name in enumerate(system.body_names))
        return StaticCheck(ratio=1.0, bodies=bodies, final_speed=0.0, tolerance=STATIC_RTOL,
                           reference="not verified: the file has no gravity (write it with engsim mjcf --gravity to "
                                     "check its statics)", passed=True, verified=False)
    q_ref = _settled_qpos(system, zeros)
    q_settled = _settled_qpos(system, settled_x)
    q_star = operating.solve_equilibrium(setup.model, system, None, q_settled)[0]
    mj = operating.spatial_difference(q_star, q_ref, nb)
    settled = operating.spatial_difference(q_settled, q_ref, nb)
    bodies = _static_bodies(system, zeros, mj, settled, linear_x, linear_x, judge_linear=False)
    speed = float(np.abs(final_v).max())
    return StaticCheck(ratio=1.0, bodies=bodies, final_speed=speed, tolerance=STATIC_RTOL,
                       reference="the reference pose: the file's mounts pre-stretched by the static mount forces "
                                 "carry the weight there (errors relative to ENGSIM's static deflection)",
                       passed=bool(all(b.passed for b in bodies) and speed < STATIC_SETTLED))


def settle(model, system, seconds: float, timestep: float, *, decimate: int = 1, threads=None, pool=None):
    """The statics run: ``model`` (damped, under gravity) from the undeflected pose for the predicted
    ``seconds``, continued a quarter of that at a time (at least 0.1 s) while any velocity is at least
    :data:`STATIC_SETTLED`, up to :data:`STATIC_MAX_S`; returns the last state ``(x, v)`` (6n,) each.
    ``decimate``: the step counts are multiples of it (the verifier's sampling)."""
    cg = mjcf.reference_positions(system)
    n = steps_for(seconds, timestep, decimate)
    traj = simulate.run(model, cg, np.zeros((1, system.n_dof)), nstep=n, decimate=n, threads=threads, pool=pool)
    x, v, t = traj.x[0, -1], traj.v[0, -1], n * timestep
    chunk = steps_for(max(0.25 * seconds, 0.1), timestep, decimate)
    while float(np.abs(v).max()) >= STATIC_SETTLED and t < STATIC_MAX_S:
        n = min(chunk, steps_for(STATIC_MAX_S - t, timestep, decimate))
        more = simulate.run(model, cg, x[None], v[None], nstep=n, decimate=n, threads=threads, pool=pool)
        x, v, t = more.x[0, -1], more.v[0, -1], t + n * timestep
    return x, v


def static_check(system, ref, ratio, common, threads=None) -> StaticCheck:
    """The statics check alone: gravity on, static curves, damped run from the undeflected pose until
    settled, polished by Newton on MuJoCo's forces (as :func:`engsim.sim.verify.verify` runs it after the
    blind runs).  ``ref``: the analytic solution (its linear statics are reported beside); ``common``: the
    model options (``timestep``, ``integrator``)."""
    setup = static_setup(system, ratio, common)
    model = setup.settle_model
    x, v = settle(model, system, setup.seconds, model.opt.timestep, threads=threads)
    return static_result(system, ref, ratio, x, v, setup)
