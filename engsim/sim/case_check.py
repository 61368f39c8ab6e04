"""``engsim verify --case NAME``: MuJoCo against the analytic operating point of a load case.

Three checks on the curve model (static curves built exactly from tendons, :mod:`engsim.sim.curves`;
the case's couple and force fixed in global axes and the inertial loads through ``xfrc_applied``, the
weight through MuJoCo's gravity):

1. **equilibrium**: MuJoCo settles from rest under the case (joint damping of about critical for the
   slowest static-tangent mode added: it changes no equilibrium), and every mount's force, read from
   MuJoCo's own tendon lengths, stiffnesses and bands, must equal the analytic Newton solution's
   (:func:`engsim.analysis.operating_point.equilibrium`) to :data:`CASE_FORCE_RTOL` of the largest
   mount force;
2. **linearized**: at MuJoCo's own equilibrium (the settled state polished by Newton on MuJoCo's forces)
   its mass matrix (``mj_fullM``) and its tangent stiffness (central differences of its passive forces
   in the analytic side's spatial coordinates, whole, non-symmetric) must equal the analytic
   static-tangent M and K to :data:`CASE_LINEAR_RTOL` (Frobenius, relative), and the frequencies of
   MuJoCo's linearization the analytic static-tangent frequencies to :data:`CASE_FREQ_RTOL`;
3. **free vibration**: one undamped run per static-tangent mode about the loaded state, at an amplitude
   that keeps every mount on its segment (half the distance to the nearest kink, at most 0.1 mm /
   0.1 mrad), its modal coordinate fitted with a sine: each must ring at its analytic static-tangent
   frequency to :data:`CASE_FREQ_RTOL`, as the integrator makes it (RK4 shortens a period by
   ``(omega h)^4 / 120``: :func:`engsim.sim.integrator.integrator_eigenvalues`; the error against the
   continuous-time frequency is reported beside it).

The dynamic-tangent modes (slopes x ratio plus the preload's geometric stiffness) are reported from
the analytic side: the time domain has the static curves only.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

import mujoco

from engsim.errors import SimulationError
from engsim.model.system import EngineSystem
from engsim.sim import curves as _curves
from engsim.sim import identify, operating
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf
from engsim.sim.integrator import check_timestep, integrator_eigenvalues
from engsim.sim.verify_options import not_verified
from engsim.versions import environment

__all__ = ["CaseEquilibriumCheck", "CaseLinearizedCheck", "CaseModeCheck", "CaseVerifyResult", "verify_case",
           "CASE_FORCE_RTOL", "CASE_LINEAR_RTOL", "CASE_FREQ_RTOL", "CASE_SETTLED", "CASE_SETTLE_MAX_S",
           "CASE_AMPLITUDE", "CASE_CYCLES"]

#: Equilibrium: every mount force within 0.1 percent of the largest mount force (the issue's figure).
CASE_FORCE_RTOL = 1e-3
#: Linearized M and K within 1e-6 (Frobenius, relative; the issue's figure): the tendon pairs leave
#: errors of relative size |u|^2 / L^2 (1e-7 for 3 cm of deflection on 100 m anchors), the central
#: differences ~1e-9.
CASE_LINEAR_RTOL = 1e-6
#: Frequencies of the linearization and of the free vibration within 1e-4 (the issue's figure).
CASE_FREQ_RTOL = 1e-4
#: Settled when every velocity is below this (m/s, rad/s): a mount force then moves by about
#: k * v / omega ~ 1e6 * 1e-7 / 30 ~ 3e-3 N, far inside 0.1 percent of any mount's load.
CASE_SETTLED = 1e-7
#: Longest settling run, s of simulated time.
CASE_SETTLE_MAX_S = 20.0
#: Largest free-vibration amplitude: the largest DOF of the mode, m or rad.
CASE_AMPLITUDE = 1e-4
#: Length of the free-vibration runs, in periods of the lowest mode (the fit's bound at 1e-5 residual
#: over 6 cycles is ~1e-6, a hundredth of CASE_FREQ_RTOL).
CASE_CYCLES = 6.0


@dataclass(frozen=True)
class CaseEquilibriumCheck:
    """Settled MuJoCo vs the Newton equilibrium: mount forces (m, 3) N local, displacement (6n,)."""

    mujoco_forces: tuple
    analytic_forces: tuple
    max_force_error: float
    largest_force: float
    rel_error: float
    mujoco_displacement: tuple
    analytic_displacement: tuple
    final_speed: float
    settle_time_s: float
    tolerance: float
    passed: bool

    def to_dict(self) -> dict:
        return _record(self)


@dataclass(frozen=True)
class CaseLinearizedCheck:
    """MuJoCo linearized at its own equilibrium vs the analytic static tangent."""

    mass_rel_error: float
    stiffness_rel_error: float
    stiffness_asymmetry: float
    analytic_hz: tuple
    mujoco_hz: tuple
    freq_rel_error: float
    newton_distance: float
    tolerance: float
    freq_tolerance: float
    passed: bool

    def to_dict(self) -> dict:
        return _record(self)


@dataclass(frozen=True)
class CaseModeCheck:
    """One static-tangent mode's free vibration about the loaded state."""

    mode: int
    analytic_hz: float
    mujoco_hz: float
    rel_error: float
    integrator_hz: float
    integrator_rel_error: float
    fit_bound: float
    amplitude: float
    passed: bool

    def to_dict(self) -> dict:
        return _record(self)


@dataclass(frozen=True)
class CaseVerifyResult:
    """Outcome of :func:`verify_case`; ``to_dict`` is ``engsim verify --case --json``."""

    case: str
    integrator: str
    timestep: float
    equilibrium: CaseEquilibriumCheck
    linear: CaseLinearizedCheck
    modes: tuple
    dynamic_hz: tuple
    complex_eigenvalues: bool
    max_imag_ratio: float
    failures: tuple
    dof_names: tuple
    passed: bool
    notes: tuple = ()
    unverified: tuple = ()

    def to_dict(self) -> dict:
        return {"case": self.case, "passed": self.passed, "failures": list(self.failures),
                "integrator": self.integrator, "timestep": self.timestep,
                "equilibrium": self.equilibrium.to_dict(), "linearized": self.linear.to_dict(),
                "modes": [m.to_dict() for m in self.modes], "dynamic_tangent_hz": list(self.dynamic_hz),
                "complex_eigenvalues": self.complex_eigenvalues, "max_imag_ratio": self.max_imag_ratio,
                "dof_names": list(self.dof_names), "notes": list(self.notes), "versions": environment(),
                "not_verified": list(self.unverified)}


def _not_verified_at_case(system, opt) -> tuple:
    """What verify --case does not cover: the verifier's list for the system, less what the case checks."""
    # with opt.case set, the verifier's list leaves out the curves and the load cases
    return not_verified(system, opt) + ("the dynamic-tangent modes (slopes x ratio + preload): analytic only; the "
                                        "time domain has the static curves",)


def _plain(v):
    return [_plain(x) for x in v] if isinstance(v, (tuple, list)) else v


def _record(check) -> dict:
    """A check's fields in order, tuples as lists (its ``--json`` form)."""
    return {f.name: _plain(getattr(check, f.name)) for f in dataclasses.fields(check)}


def _floats(a):
    return tuple(float(v) for v in np.ravel(a))


def _rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def _qpos_of(system, op):
    return np.concatenate([np.concatenate([b.cg_array + t, q]) for b, t, q in
                           zip(system.all_bodies, op.translations, op.quaternions)])


def _kinks(curve):
    """Deflections where ``curve``'s slope changes (its interior breakpoints with a slope change)."""
    s = curve.slopes
    x = curve.deflection_array
    return np.array([x[i] for i in range(1, x.size - 1) if s[i] != s[i - 1]])


def _settle(system, case, op, opt, wrench, progress):
    """Run from rest with extra joint damping until settled; returns (qpos, speed, seconds)."""
    w1 = float(np.sqrt(max(op.static_modes.omega2[0], 1e-12)))
    extra = operating.settle_damping(system, w1)
    model = operating.case_model(system, gravity=case.gravity, damping=False, ratio=opt.ratio,
                                 timestep=opt.timestep, integrator=opt.integrator, extra_damping=extra)
    cg = mjcf.reference_positions(system)
    h = model.opt.timestep
    chunk = max(1, int(np.ceil(2.0 / h)))  # 2 s at a time
    x = np.zeros(system.n_dof)
    v = np.zeros(system.n_dof)
    t = 0.0
    full = np.repeat(wrench.reshape(1, 1, -1), chunk, axis=1)
    while True:
        traj = simulate.run(model, cg, x[None], v[None], nstep=chunk, decimate=chunk, threads=1, wrench=full)
        x, v, t = traj.x[0, -1], traj.v[0, -1], t + chunk * h
        speed = float(np.abs(v).max())
        if progress is not None:
            progress(f"settling {t:.0f} s")
        if speed < CASE_SETTLED or t >= CASE_SETTLE_MAX_S:
            break
    xb = x.reshape(-1, 6)
    qpos = np.concatenate([np.concatenate([c + xi[:3], simulate.quat_from_rotvec(xi[3:])]) for c, xi in zip(cg, xb)])
    return qpos, speed, t


def verify_case(system: EngineSystem, case_name: str, opt, progress=None) -> CaseVerifyResult:
    """The three checks of the module docstring for the load case ``case_name``; ``opt`` a
    :class:`engsim.sim.verify.VerifyOptions` (timestep, integrator, ratio); ``progress(stage)``.

    Raises
    ------
    ModelError
        An unknown case (naming the known ones).
    SimulationError
        When a check cannot be completed: the analytic equilibrium does not converge, MuJoCo's Newton
        does not converge, a run diverges.
    """
    from engsim.analysis.operating_point import equilibrium, tangent_modes
    case = system.load_case(case_name)
    nb, nd = system.n_bodies, system.n_dof
    if progress is not None:
        progress("analytic operating point")
    op = equilibrium(system, case, ratio=opt.ratio)
    if not op.converged:
        raise SimulationError(f"the verification at case={case.name!r} could not be completed: the analytic Newton "
                              "equilibrium "
                              f"did not converge ({op.iterations} iterations, {op.load_reached:.0%} of the load); "
                              "see engsim static")
    check_timestep(float(np.sqrt(max(op.static_modes.omega2[-1], 0.0))), opt.timestep, opt.integrator)
    wrench = operating.case_wrench(system, case)
    failures = []

    # 1. settled MuJoCo vs Newton
    q_settled, speed, seconds = _settle(system, case, op, opt, wrench, progress)
    model = operating.case_model(system, gravity=case.gravity, damping=False, ratio=opt.ratio,
                                 timestep=opt.timestep, integrator=opt.integrator)
    data = mujoco.MjData(model)
    data.qpos[:] = q_settled
    mujoco.mj_forward(model, data)
    f_mj = _curves.mount_local_forces(model, data, system)
    f_an = np.array([m.force for m in op.mounts])
    largest = float(np.abs(f_an).max())
    err = float(np.abs(f_mj - f_an).max())
    rel = err / largest if largest > 0 else err
    q_ref = model.qpos0
    eq = CaseEquilibriumCheck(mujoco_forces=tuple(_floats(r) for r in f_mj),
                              analytic_forces=tuple(_floats(r) for r in f_an), max_force_error=err,
                              largest_force=largest, rel_error=float(rel),
                              mujoco_displacement=_floats(operating.spatial_difference(q_settled, q_ref, nb)),
                              analytic_displacement=_floats(op.displacement), final_speed=speed,
                              settle_time_s=seconds, tolerance=CASE_FORCE_RTOL,
                              passed=bool(rel <= CASE_FORCE_RTOL and speed < CASE_SETTLED))
    if not eq.passed:
        failures.append("equilibrium")

    # 2. linearized at MuJoCo's own equilibrium
    if progress is not None:
        progress("linearized model")
    q_star, _, _ = operating.solve_equilibrium(model, system, wrench, q_settled)
    m_mj, k_mj = operating.linearize_at(model, q_star, wrench)
    m_err, k_err = _rel(m_mj, op.mass_matrix), _rel(k_mj, op.static_stiffness)
    tm = tangent_modes(m_mj, k_mj, system.dof_names)
    f_a = op.static_modes.frequencies_hz
    f_m = tm.frequencies_hz
    f_err = float(np.max(np.abs(f_m / f_a - 1)))
    dist = float(np.abs(operating.spatial_difference(q_star, _qpos_of(system, op), nb)).max())
    lin = CaseLinearizedCheck(mass_rel_error=m_err, stiffness_rel_error=k_err,
                              stiffness_asymmetry=float(np.linalg.norm(k_mj - k_mj.T) / np.linalg.norm(k_mj)),
                              analytic_hz=_floats(f_a), mujoco_hz=_floats(f_m), freq_rel_error=f_err,
                              newton_distance=dist, tolerance=CASE_LINEAR_RTOL, freq_tolerance=CASE_FREQ_RTOL,
                              passed=bool(m_err <= CASE_LINEAR_RTOL and k_err <= CASE_LINEAR_RTOL
                                          and f_err <= CASE_FREQ_RTOL))
    if not lin.passed:
        failures.append("linearized M/K or frequencies differ from the analytic static tangent")

    # 3. free vibration about the loaded state, every mode in one batched run
    if progress is not None:
        progress("free vibration about the loaded state")
    vec = op.static_modes.vectors  # largest DOF = 1
    # deflection change of every mount axis per unit of each DOF (finite differences of the kinematics)
    eps = 1e-7
    d0 = operating.mount_kinematics(system, q_star).deflection.ravel()
    jd = np.empty((d0.size, nd))
    for k in range(nd):
        dx = np.zeros(nd)
        dx[k] = eps
        jd[:, k] = (operating.mount_kinematics(system, operating.perturb(q_star, dx, nb)).deflection.ravel() - d0) / eps
    kinks = [(i * 3 + j, _kinks(c)) for i, m in enumerate(system.mounts) for j, c in enumerate(m.curves)
             if c is not None]
    amps = []
    for j in range(nd):
        per = jd @ vec[:, j]
        a = CASE_AMPLITUDE
        for idx, ks in kinks:
            if ks.size and per[idx] != 0:
                a = min(a, 0.5 * float(np.min(np.abs(ks - d0[idx]))) / abs(per[idx]))
        amps.append(a)
    cg = mjcf.reference_positions(system)
    x0 = []
    for j in range(nd):
        qp = operating.perturb(q_star, amps[j] * vec[:, j], nb)
        x0.append(simulate.analytic_state(model, cg, qp, np.zeros(nd))[0])
    h = model.opt.timestep
    nstep = int(np.ceil(CASE_CYCLES / float(f_a[0]) / h))
    decimate = max(1, int(np.floor(1.0 / (20 * float(f_a[-1]) * h))))
    nstep = -(-nstep // decimate) * decimate
    full = np.repeat(wrench.reshape(1, 1, -1), nstep, axis=1).repeat(nd, axis=0)
    traj = simulate.run(model, cg, np.array(x0), nstep=nstep, decimate=decimate, wrench=full, threads=opt.threads)
    vinv = np.linalg.inv(vec)
    modes = []
    for j in range(nd):
        xb = traj.x[j].reshape(len(traj.time), nb, 6)
        qpos = np.concatenate([cg[None] + xb[..., :3], simulate.quat_from_rotvec(xb[..., 3:])], axis=-1)
        dx = operating.spatial_difference(qpos.reshape(len(traj.time), 7 * nb), q_star, nb)
        q = dx @ vinv[j]
        fit = identify.fit_damped_sine(traj.time, q, f0=float(f_a[j]), damped=False)
        relj = float(fit.freq_hz / f_a[j] - 1)
        # what the integrator makes of the analytic mode: RK4 shortens a period by (omega h)^4 / 120, 1.8e-4
        # at 61 Hz and 1 ms (the cradle's top modes), so the pass test is against it, as for the damping check
        f_int = float(integrator_eigenvalues(np.array([2j * np.pi * f_a[j]]), h, opt.integrator)[0].imag / (2 * np.pi))
        rel_int = float(fit.freq_hz / f_int - 1)
        bound = float(fit.freq_error_hz / f_a[j]) if np.isfinite(fit.freq_error_hz) else float("nan")
        ok = abs(rel_int) <= CASE_FREQ_RTOL
        modes.append(CaseModeCheck(mode=j + 1, analytic_hz=float(f_a[j]), mujoco_hz=float(fit.freq_hz),
                                   rel_error=relj, integrator_hz=f_int, integrator_rel_error=rel_int,
                                   fit_bound=bound, amplitude=float(amps[j]), passed=bool(ok)))
        if not ok:
            failures.append(f"mode {j + 1} (free vibration)")
    notes = ["static curves in MuJoCo (the time domain has no dynamic stiffening); the dynamic-tangent "
             "frequencies (slopes x ratio + preload) are the analytic side's"]
    if op.modes.complex or op.static_modes.complex:
        notes.append(f"the tangent has complex eigenvalues (largest |Im|/|lambda| "
                     f"{max(op.modes.max_imag_ratio, op.static_modes.max_imag_ratio):.2g}): the couple fixed in "
                     "global axes is not conservative; frequencies are from the real parts")
    return CaseVerifyResult(case=case.name, integrator=opt.integrator, timestep=float(h), equilibrium=eq, linear=lin,
                            modes=tuple(modes), dynamic_hz=_floats(op.modes.frequencies_hz),
                            complex_eigenvalues=bool(op.modes.complex or op.static_modes.complex),
                            max_imag_ratio=float(max(op.modes.max_imag_ratio, op.static_modes.max_imag_ratio)),
                            failures=tuple(failures), dof_names=tuple(system.dof_names), passed=not failures,
                            notes=tuple(notes), unverified=_not_verified_at_case(system, opt))
