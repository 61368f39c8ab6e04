"""Cross-validation of the analytic model by MuJoCo: the three-way check, for n bodies.

1. linearized MuJoCo (its mass matrix and finite differences of its
   passive + constraint forces, in analytic DOF) vs analytic M and K (6n x 6n);
2. nonlinear free vibration (``mujoco.rollout``) vs all 6n analytic modes:
   per-mode runs (sine fit of the modal coordinate, leakage into the other
   modal coordinates) and one blind run (ERA, no analytic shapes used, paired
   by the mass-weighted MAC);
3. statics under gravity with the static rates (settled run vs analytic,
   every body);
4. viscous damping: decay of each complex mode vs the analytic damping ratio;
5. linearity limit: amplitude sweep per mode.

Options travel as a frozen :class:`VerifyOptions` (:mod:`engsim.sim.verify_options`, with the tolerances and
run lengths); every check returns a typed
frozen result (:class:`LinearizedCheck`, :class:`ModeCheck`,
:class:`BlindCheck`, :class:`StaticCheck`, :class:`DampingCheck`,
:class:`LinearityCheck`, :class:`FrfCheck`, :class:`BackendCheck`), gathered
in :class:`VerifyResult`, whose :meth:`~VerifyResult.to_dict` is the JSON of
``engsim verify --json``.  The text table is :func:`engsim.report.verify.format_table`.  The statics check
is :mod:`engsim.sim.statics`, the forced-response check :mod:`engsim.sim.forced`, the operating point of a
load case :mod:`engsim.sim.case_check`, the sine dwell of lumped mounts :mod:`engsim.sim.hydro`; their
names used here are re-exported.

For the ``weld`` backend the reference is the analytic model of what that
backend represents (each mount isotropic with the mean of its rates, see
:mod:`engsim.sim.spec`), and the distance of that reference from the real
analytic model is reported as ``backend_model_error``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

import mujoco

from engsim.analysis.solution import solve
from engsim.errors import OptionError, SimulationError
from engsim.model.system import EngineSystem, Mount
from engsim.sim import case_check, hydro, identify, mjcf_file, statics
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf
from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP
from engsim.sim.forced import (FRF_AMPLITUDE_RTOL, FRF_PHASE_TOL_DEG, FrfCheck, FrfPoint, frf_check, frf_run,
                               frf_setup, viscous_modes)
from engsim.sim.integrator import STABILITY_LIMIT, check_timestep, integrator_eigenvalues, steps_for
from engsim.sim.statics import (GRAVITY_CASE, STATIC_FLOOR, STATIC_MAX_S, STATIC_PAIR_MARGIN, STATIC_RTOL,
                                STATIC_SETTLE_RTOL, STATIC_SETTLED, BodyStatic, StaticCheck)
from engsim.sim.verify_options import (BLIND_BEATS, BLIND_CYCLES, BLIND_RETRIES, DAMPING_CYCLES, DAMPING_RTOL,
                                       DEFAULT_AMPLITUDE, ERA_LAG_CYCLES, ERA_MAX_COLS, ERA_ROWS, ERA_SAMPLE_S,
                                       ERA_SAMPLES_PER_CYCLE, FD_EPS, INTEGRATORS, LEAKAGE_MAX, LINEAR_RTOL, MAC_MIN,
                                       MAC_OFFDIAG_MAX, MAX_CYCLES, MAX_VERIFY_STEPS, MEASUREMENT_SHARE, MODE_CYCLES,
                                       SAMPLES_PER_CYCLE, SWEEP_FACTORS, SWEEP_HARMONICS, WELD_LINEAR_RTOL,
                                       ZETA_FLOOR, VerifyOptions, not_verified)
from engsim.util.blas import one_blas_thread
from engsim.versions import environment

__all__ = ["verify", "not_verified", "auto_timestep", "mode_clusters", "blind_clusters", "subspace_mac",
           "VerifyOptions", "VerifyResult", "ModeCheck", "LinearizedCheck", "BlindCheck", "BodyStatic",
           "StaticCheck", "DampingCheck", "AmplitudeLimit", "LinearityMode", "LinearityCheck", "FrfPoint", "FrfCheck",
           "BackendCheck", "frf_check", "check_timestep", "linearize", "isotropic_equivalent", "integrator_eigenvalues",
           "LINEAR_RTOL", "WELD_LINEAR_RTOL", "MAC_MIN", "MAC_OFFDIAG_MAX", "STATIC_RTOL", "STATIC_SETTLED",
           "STATIC_FLOOR", "STATIC_PAIR_MARGIN", "STATIC_SETTLE_RTOL", "DAMPING_RTOL", "ZETA_FLOOR", "LEAKAGE_MAX",
           "STABILITY_LIMIT", "FRF_AMPLITUDE_RTOL",
           "FRF_PHASE_TOL_DEG", "INTEGRATORS", "MODE_CYCLES", "DAMPING_CYCLES", "MEASUREMENT_SHARE", "MAX_CYCLES",
           "SAMPLES_PER_CYCLE", "BLIND_CYCLES", "BLIND_BEATS", "BLIND_RETRIES", "STATIC_MAX_S", "MAX_VERIFY_STEPS",
           "SWEEP_FACTORS"]
__all__ += ["GRAVITY_CASE", "DEFAULT_AMPLITUDE", "SWEEP_HARMONICS", "FD_EPS", "ERA_SAMPLE_S", "ERA_SAMPLES_PER_CYCLE",
            "ERA_ROWS", "ERA_LAG_CYCLES", "ERA_MAX_COLS", "DEFAULT_TIMESTEP", "DEFAULT_INTEGRATOR"]


def _floats(values) -> list:
    return [float(v) for v in values]


@dataclass(frozen=True)
class LinearizedCheck:
    """MuJoCo's linearized M and K vs the analytic (6n, 6n) matrices (Frobenius, relative)."""

    mass_rel_error: float
    stiffness_rel_error: float
    tolerance: float
    passed: bool

    def to_dict(self) -> dict:
        return {"mass_rel_error": self.mass_rel_error, "stiffness_rel_error": self.stiffness_rel_error,
                "tolerance": self.tolerance, "passed": self.passed}


@dataclass(frozen=True)
class ModeCheck:
    """One analytic mode against its MuJoCo run and its blind (ERA) counterpart.

    ``dominant_dof`` / ``dominant_ke_percent``: the DOF with the largest share
    of the mode's kinetic energy (``engine.X`` style names for n bodies).
    """

    mode: int
    analytic_hz: float
    mujoco_hz: float
    rel_error: float
    leakage: float
    blind_hz: float
    blind_rel_error: float
    mac: float
    mac_unweighted: float
    passed: bool
    dominant_dof: str = ""
    dominant_ke_percent: float = float("nan")
    cluster: Optional[int] = None
    integrator_hz: float = float("nan")
    continuous_rel_error: float = float("nan")

    def to_dict(self, bodies: bool = False) -> dict:
        """The JSON keys; ``bodies`` adds the dominant DOF (n-body systems).  ``cluster``: the index in the
        result's ``clusters`` of the cluster this mode belongs to, or None; in a cluster ``blind_hz`` is the
        identified frequency of the same rank within the cluster and ``mac`` the subspace MAC.  ``rel_error``
        and ``blind_rel_error`` are judged against the analytic mode as the integrator makes it
        (``integrator_hz``: RK4 shortens a period by about (omega h)^4 / 120, 10 % at 300 Hz and 1 ms);
        ``continuous_rel_error`` is the per-mode run's error against the continuous-time frequency."""
        out = {"mode": self.mode, "analytic_hz": self.analytic_hz, "mujoco_hz": self.mujoco_hz,
               "rel_error": self.rel_error, "leakage": self.leakage, "blind_hz": self.blind_hz,
               "blind_rel_error": self.blind_rel_error, "mac": self.mac, "mac_unweighted": self.mac_unweighted,
               "passed": self.passed, "cluster": self.cluster, "integrator_hz": self.integrator_hz,
               "continuous_rel_error": self.continuous_rel_error}
        if bodies:
            out.update(dominant_dof=self.dominant_dof, dominant_ke_percent=self.dominant_ke_percent)
        return out


@dataclass(frozen=True)
class BlindCheck:
    """ERA on runs from random states (one, or as many as the largest cluster has modes), paired to the
    analytic modes (tuples in analytic mode order); a cluster's modes are paired as a subspace, their
    frequencies as a set (in rank order), and ``mac`` holds the subspace MAC for each of them."""

    frequencies_hz: tuple
    mac: tuple
    max_offdiag_mac: float
    damping_ratio: tuple
    passed: bool
    runs: int = 1
    clusters: tuple = ()

    def to_dict(self) -> dict:
        return {"frequencies_hz": list(self.frequencies_hz), "mac": list(self.mac),
                "max_offdiag_mac": self.max_offdiag_mac, "damping_ratio": list(self.damping_ratio),
                "passed": self.passed, "runs": self.runs, "clusters": [[j + 1 for j in c] for c in self.clusters]}




@dataclass(frozen=True)
class DampingCheck:
    """Fitted decay of each (viscous) complex mode vs its damping ratio.

    ``rel_error`` is MuJoCo's against the analytic (continuous-time) ratio;
    the pass test is on ``integrator_rel_error``, against the ratio the
    integrator makes of the analytic modes (``integrator_zeta``, RK4's
    amplification ``R(lambda h)``: its numerical dissipation, ``(omega h)^5 / 144``
    in damping ratio, is 3 percent of a lightly damped 70 Hz mode at 1 ms).
    """

    analytic_zeta: tuple
    mujoco_zeta: tuple
    rel_error: tuple
    analytic_damped_hz: tuple
    integrator_zeta: tuple
    integrator_rel_error: tuple
    tolerance: float
    passed: bool

    def to_dict(self) -> dict:
        return {"analytic_zeta": list(self.analytic_zeta), "mujoco_zeta": list(self.mujoco_zeta),
                "rel_error": list(self.rel_error), "analytic_damped_hz": list(self.analytic_damped_hz),
                "integrator_zeta": list(self.integrator_zeta),
                "integrator_rel_error": list(self.integrator_rel_error), "passed": self.passed}


@dataclass(frozen=True)
class AmplitudeLimit:
    """An amplitude of a mode: its largest translation (mm) and largest rotation (mrad) over every body."""

    translation_mm: float
    rotation_mrad: float

    def to_dict(self) -> dict:
        return {"translation_mm": self.translation_mm, "rotation_mrad": self.rotation_mrad}


@dataclass(frozen=True)
class LinearityMode:
    """Amplitude sweep of one mode: where the frequency departs by 0.1 % and 1 % (None: not reached)."""

    max_tested: AmplitudeLimit
    limit_0p1: Optional[AmplitudeLimit]
    limit_1: Optional[AmplitudeLimit]
    deviation: tuple
    amplitudes: tuple

    def to_dict(self) -> dict:
        return {"max_tested": self.max_tested.to_dict(),
                "0.1%": self.limit_0p1.to_dict() if self.limit_0p1 else None,
                "1%": self.limit_1.to_dict() if self.limit_1 else None,
                "deviation": list(self.deviation), "amplitudes": list(self.amplitudes)}


@dataclass(frozen=True)
class LinearityCheck:
    modes: tuple

    def to_dict(self) -> dict:
        return {"modes": [m.to_dict() for m in self.modes]}




@dataclass(frozen=True)
class BackendCheck:
    """Weld backend: how far its isotropic reference is from the real analytic model."""

    frequency_rel_shift: tuple
    stiffness_rel_error: float
    note: str

    def to_dict(self) -> dict:
        return {"frequency_rel_shift": list(self.frequency_rel_shift),
                "stiffness_rel_error": self.stiffness_rel_error, "note": self.note}


@dataclass(frozen=True)
class VerifyResult:
    """Outcome of :func:`verify`; ``passed`` is True when every check passed.

    ``modes`` holds all 6n modes; ``dof_names`` / ``body_names`` the system's.
    """

    options: VerifyOptions
    modes: tuple
    linear: LinearizedCheck
    blind: BlindCheck
    static: StaticCheck
    damping: DampingCheck
    linearity: LinearityCheck
    backend_model_error: Optional[BackendCheck]
    frf: Optional[FrfCheck]
    failures: tuple
    dof_names: tuple
    body_names: tuple
    passed: bool
    clusters: tuple = ()
    scene: tuple = ()
    unverified: tuple = ()

    @property
    def mounts(self) -> str:
        return self.options.mounts

    @property
    def integrator(self) -> str:
        return self.options.integrator

    @property
    def timestep(self) -> float:
        return self.options.timestep

    @property
    def rtol(self) -> float:
        return self.options.rtol

    @property
    def n_bodies(self) -> int:
        return len(self.body_names)

    def to_dict(self) -> dict:
        """The JSON of ``engsim verify --json`` (README, "Cross-validation with
        MuJoCo"); for n bodies also ``body_names``, ``dof_names``, each mode's
        dominant DOF and each body's statics (``static.bodies``)."""
        many = self.n_bodies > 1
        out = {
            "passed": self.passed, "failures": list(self.failures),
            "mounts": self.mounts, "integrator": self.integrator, "timestep": self.timestep, "rtol": self.rtol,
            "modes": [m.to_dict(bodies=many) for m in self.modes],
            "linearized": self.linear.to_dict(), "blind": self.blind.to_dict(), "static": self.static.to_dict(),
            "damping": self.damping.to_dict(), "linearity_limit": self.linearity.to_dict(),
            "backend_model_error": self.backend_model_error.to_dict() if self.backend_model_error else {},
            "versions": environment(),
            "clusters": [[j + 1 for j in c] for c in self.clusters],
            "cluster_rtol": self.options.rtol,
            "not_verified": list(self.unverified),
        }
        if self.options.mjcf is not None:
            out["mjcf"] = self.options.mjcf
            out["scene"] = list(self.scene)
        if self.frf is not None:
            out["frf"] = self.frf.to_dict()
        if many:
            out["body_names"] = list(self.body_names)
            out["dof_names"] = list(self.dof_names)
        return out



def isotropic_equivalent(system: EngineSystem) -> EngineSystem:
    """The system the weld backend represents: each mount isotropic with the
    mean of its three rates and of its three viscous coefficients."""
    mounts = tuple(Mount(position=m.position, rates=(np.mean(m.rates),) * 3, angles_deg=m.angles_deg,
                         viscous=(np.mean(m.viscous),) * 3, structural=m.structural, name=m.name,
                         between=m.between)
                   for m in system.mounts)
    return EngineSystem(body=system.body, mounts=mounts, gravity=system.gravity, title=system.title,
                        cradle=system.cradle, bodies=system.bodies)


def linearize(model, cg, *, eps: float = FD_EPS):
    """MuJoCo's own linearization about the reference pose, in analytic DOF.

    ``cg``: the bodies' reference C.G.s, (3,) or (n, 3) (None: the model's).
    Returns ``(M, K)``, (6n, 6n): ``M = E^-T M_q E^-1`` from ``mj_fullM`` and
    ``K`` from central differences of ``qfrc_passive + qfrc_constraint``
    (converted to analytic generalized forces ``E^-T qfrc``) w.r.t. analytic
    displacements, with ``E`` the per-body velocity map of
    :func:`engsim.sim.rollout.dof_jacobian`.
    """
    nb = simulate.n_bodies(model)
    nd = 6 * nb
    data = mujoco.MjData(model)

    def quats():
        return data.qpos.reshape(nb, 7)[:, 3:7]

    state = simulate.initial_states(model, cg, np.zeros((1, nd)))[0]
    mujoco.mj_setState(model, data, state, simulate.STATE_SPEC)
    mujoco.mj_forward(model, data)
    mq = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mq)
    e_inv = np.linalg.inv(simulate.dof_jacobian(quats()))
    m = e_inv.T @ mq @ e_inv
    k = np.zeros((nd, nd))
    for j in range(nd):
        forces = []
        for sgn in (1, -1):
            x = np.zeros((1, nd))
            x[0, j] = sgn * eps
            mujoco.mj_setState(model, data, simulate.initial_states(model, cg, x)[0], simulate.STATE_SPEC)
            mujoco.mj_forward(model, data)
            e_inv = np.linalg.inv(simulate.dof_jacobian(quats()))
            forces.append(e_inv.T @ (data.qfrc_passive + data.qfrc_constraint))
        k[:, j] = -(forces[0] - forces[1]) / (2 * eps)
    return m, k


def _rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def auto_timestep(system: EngineSystem, ratio=None) -> float:
    """The default step of :func:`verify`: :data:`DEFAULT_TIMESTEP` (1 ms), or finer so that the highest
    analytic mode has :data:`SAMPLES_PER_CYCLE` steps a cycle, rounded down to 3 significant digits."""
    f_max = float(solve(system, ratio=ratio).frequencies_hz[-1])
    h = min(DEFAULT_TIMESTEP, 1.0 / (SAMPLES_PER_CYCLE * f_max))
    if h < DEFAULT_TIMESTEP:
        digits = 10.0 ** (np.floor(np.log10(h)) - 2)
        h = float(np.floor(h / digits) * digits)
    return float(h)



class _Plan:
    """Lengths (steps) and sampling of every run of one verification, sized from the tolerances."""

    def __init__(self, ref, cm, opt, static_seconds, undamped, clusters=(), blind_runs=1):
        h = opt.timestep
        f = ref.frequencies_hz
        nd = len(f)
        fd = cm.damped_frequencies_hz
        self.decimate = max(1, int(np.floor(1.0 / (SAMPLES_PER_CYCLE * float(f[-1]) * h))))
        d = self.decimate
        if opt.duration is not None:  # fixed length, as asked
            self.mode = [steps_for(opt.duration, h, d)] * nd
            self.blind = steps_for(opt.duration, h, d)
        else:
            self.mode = [steps_for(max(MODE_CYCLES / f[j], DAMPING_CYCLES / fd[j]), h, d) for j in range(nd)]
            # the record resolves the closest pair of modes that are not in one cluster (a cluster is judged as a
            # subspace: its own beats need not be resolved)
            gaps = _gaps_outside_clusters(f, clusters)
            beat = BLIND_BEATS / float(gaps.min()) if gaps.size and gaps.min() > 0 else np.inf
            self.blind = steps_for(max(BLIND_CYCLES / float(f[0]), min(beat, STATIC_MAX_S)), h, d)
        self.static = steps_for(static_seconds, h, d)
        self.runs_per_mode = len(SWEEP_FACTORS) + (0 if undamped else 1)
        self.blind_runs = int(blind_runs)

    def steps(self) -> int:
        """Integration steps of the planned runs (without continuations)."""
        return int(sum(self.runs_per_mode * n for n in self.mode) + self.blind_runs * self.blind + self.static)


def _check_cost(steps, opt, what="the checks"):
    if steps > MAX_VERIFY_STEPS:
        fit = opt.timestep * steps / MAX_VERIFY_STEPS
        raise OptionError(f"timestep={opt.timestep:g}: {what} would take {steps:,} integration steps, more than "
                          f"the limit of {MAX_VERIFY_STEPS:,} (about two minutes of computing); use "
                          f"timestep={fit:.2g} or larger")


def _modal(vec, mass, x):
    """Mass-normalized modal coordinates (nbatch, nt, 6n) of displacements ``x``."""
    return np.asarray(x) @ (mass @ vec)


def _join(a: simulate.Trajectory, b: simulate.Trajectory, rows=None) -> simulate.Trajectory:
    """``a`` (its ``rows``) followed by the continuation ``b`` (time restarting at 0)."""
    ax, av = (a.x, a.v) if rows is None else (a.x[rows], a.v[rows])
    return simulate.Trajectory(time=np.concatenate([a.time, a.time[-1] + b.time]),
                               x=np.concatenate([ax, b.x], axis=1), v=np.concatenate([av, b.v], axis=1))


#: The stages :func:`verify` reports to its ``progress`` callback (one per mode in between).
_STAGES = ("linearized model", "blind run and statics", "fits")




def verify(system: EngineSystem, options: VerifyOptions | None = None, *,
           progress: Callable[[int, int, str], None] | None = None, **kwargs) -> VerifyResult:
    """Run all checks; see the module docstring.

    Parameters
    ----------
    system : EngineSystem
        Any number of bodies.
    options : VerifyOptions, optional
        Keyword arguments (``mounts="weld"``, ``rtol=2e-3``, ...) replace fields of it.
    progress : callable, optional
        ``progress(done, total, stage)`` before each stage (the linearized
        model, the runs of each mode, the blind run and statics, the fits, the
        forced response), within long runs as they go (the stage then ends in
        a percentage), and once at the end (``done == total``, ``"done"``).

    Raises
    ------
    OptionError
        For an unknown or invalid option, a timestep beyond the integrator's
        stability limit, or runs that would exceed :data:`MAX_VERIFY_STEPS`.
    SimulationError
        When a check cannot be completed: a run diverges, the blind
        identification does not find every mode, overdamped modes (nothing to
        fit a decay to).
    """
    mjcf.refuse_rotational(system)  # not built in MuJoCo yet: one line before any work
    opt = VerifyOptions.of(options, **kwargs)
    file_model = None
    if opt.mjcf is not None:  # the file's step and integrator unless given
        file_model = mjcf_file.load_file_model(system, opt.mjcf, timestep=opt.timestep, integrator=opt.integrator)
        opt = dataclasses.replace(opt, timestep=file_model.timestep, integrator=file_model.integrator)
    if opt.integrator is None:
        opt = dataclasses.replace(opt, integrator=DEFAULT_INTEGRATOR)
    if opt.timestep is None:
        opt = dataclasses.replace(opt, timestep=auto_timestep(system, opt.ratio))
    with one_blas_thread():  # small matrices: one BLAS thread is the fastest, and never waits for a busy core
        if opt.case is not None:  # the operating point of a load case (issue 11)
            stages = {"analytic operating point": 0, "linearized model": 2, "free vibration about the loaded state": 3}

            def step(stage):
                if progress is not None:
                    progress(stages.get(stage, 1), 4, stage)

            result = case_check.verify_case(system, opt.case, opt, progress=step)
            if progress is not None:
                progress(4, 4, "done")
            return result
        return _verify(system, opt, progress, file_model)




class _Reporter:
    """The stages of one verification and its ``progress`` callback: ``stage(i)`` before stage ``i``,
    ``steps(i)`` a callback for a long run within it (the stage then ends in a percentage)."""

    def __init__(self, nd, frf, progress):
        self.stages = (_STAGES[0],) + tuple(f"mode {j + 1} of {nd}: free vibration, sweep and damping runs"
                                            for j in range(nd)) + _STAGES[1:] + (("forced response",) if frf else ())
        self.progress = progress

    def stage(self, i, sub=None):
        if self.progress is not None:
            stage = self.stages[i] if i < len(self.stages) else "done"
            self.progress(i, len(self.stages), stage if sub is None else f"{stage} {sub}")

    def steps(self, i):
        return lambda done, total: self.stage(i, f"{100 * done // total}%") if total > simulate.CHUNK_STEPS else None


@dataclass(frozen=True)
class _Setup:
    """What every run of one verification shares, computed (and its cost checked) before any run."""

    opt: VerifyOptions
    ref: object  # the analytic solution of the reference (the system, or the weld backend's isotropic one)
    truth: object  # the analytic solution of the system itself
    ref_system: EngineSystem
    cg: np.ndarray
    cm: object  # the reference's viscous damped modes
    undamped: bool  # no viscous damping: the damping runs would be the per-mode runs
    common: dict  # the generated models' options
    static_setup: object
    clusters: tuple
    cluster_of: np.ndarray
    blind_runs: int
    plan: object
    dwell: bool  # the forced-response check is the sine dwell of lumped mount models
    frf_setup: object


def _setup(system, opt, file_model) -> _Setup:
    """The analytic references, the models' options, the statics' setup, the clusters and the plan of every
    run; OptionError for a timestep beyond the stability limit or runs beyond :data:`MAX_VERIFY_STEPS`."""
    mounts, timestep, integrator = opt.mounts, opt.timestep, opt.integrator
    ref_system = system if mounts == "tendon" else isotropic_equivalent(system)
    ref = solve(ref_system, ratio=opt.ratio)
    truth = solve(system, ratio=opt.ratio) if mounts != "tendon" else ref
    check_timestep(float(ref.modes.omega[-1]), timestep, integrator)
    cm = viscous_modes(ref_system, "damping check")
    undamped = not np.any(ref.viscous_matrix)
    common = dict(mounts=mounts, timestep=timestep, integrator=integrator, geometry=opt.geometry, visual=False)
    if file_model is None:  # the statics of the model itself, whatever the backend
        static_setup = statics.static_setup(system, opt.ratio, common)
    else:  # the file's own, when it has gravity
        static_setup = statics.file_static_setup(system, ref, file_model)
    clusters = mode_clusters(ref.frequencies_hz, opt.rtol)
    # one run from a random state excites one direction of each eigenspace: a cluster of m modes needs m runs
    blind_runs = max([len(c) for c in clusters] + [1])
    plan = _Plan(ref, cm, opt, static_setup.seconds, undamped, clusters, blind_runs)
    frf_setup_ = None
    dwell = opt.frf and system.has_dynamic  # issue 12: the sine dwell of the lumped mount models
    if dwell:
        hydro.check_dwell_possible(system, opt.fit_tables)  # tables without fit_tables: before any run
    elif opt.frf:
        frf_setup_ = frf_setup(system, opt.frf_excitation, timestep, integrator, DEFAULT_AMPLITUDE, 8)
    _check_cost(plan.steps() + (frf_setup_.steps if frf_setup_ else 0), opt)
    return _Setup(opt=opt, ref=ref, truth=truth, ref_system=ref_system, cg=mjcf.reference_positions(system), cm=cm,
                  undamped=undamped, common=common, static_setup=static_setup, clusters=clusters,
                  cluster_of=_cluster_of(system.n_dof, clusters), blind_runs=blind_runs, plan=plan, dwell=dwell,
                  frf_setup=frf_setup_)


def _verify(system, opt, progress, file_model=None):
    nd = system.n_dof
    rep = _Reporter(nd, opt.frf, progress)
    s = _setup(system, opt, file_model)
    ref, truth = s.ref, s.truth
    failures = []

    # 1. linearized
    rep.stage(0)
    model = mjcf.build_model(system, damping=False, **s.common) if file_model is None else file_model.undamped
    m_mj, k_mj = linearize(model, s.cg)
    tol_lin = LINEAR_RTOL if opt.mounts == "tendon" else WELD_LINEAR_RTOL
    m_err, k_err = _rel(m_mj, ref.mass_matrix), _rel(k_mj, ref.stiffness_matrix)
    lin = LinearizedCheck(mass_rel_error=m_err, stiffness_rel_error=k_err, tolerance=tol_lin,
                          passed=bool(m_err <= tol_lin and k_err <= tol_lin))
    if not lin.passed:
        failures.append("linearized M/K differ from the analytic model")
    if s.undamped:
        damped_model = model
    else:
        damped_model = file_model.dynamic if file_model is not None else mjcf.build_model(system, damping=True,
                                                                                          **s.common)
    # each mode as the integrator makes it: the frequency a per-mode run rings at (Im) and the one ERA
    # identifies (|lambda|); the judged references, whatever the step (the error is exactly RK4's own)
    lam_undamped = integrator_eigenvalues(1j * ref.modes.omega, opt.timestep, opt.integrator)
    run_hz, blind_ref_hz = lam_undamped.imag / (2 * np.pi), np.abs(lam_undamped) / (2 * np.pi)
    lam_int = integrator_eigenvalues(s.cm.eigenvalues, opt.timestep, opt.integrator)
    zeta_int = -lam_int.real / np.abs(lam_int)
    with simulate.pool(opt.threads) as runner:
        # 2a. per mode: its run, its sweep and its damping run, in one batched call
        mode_hz, leak, zeta_mj = np.empty(nd), np.empty(nd), np.empty(nd)
        lin_modes = []
        for j in range(nd):
            rep.stage(1 + j)
            mode_hz[j], zeta_mj[j], leak[j], sweep = _mode_runs(s, j, model, damped_model, zeta_int, runner,
                                                                rep.steps(1 + j))
            lin_modes.append(sweep)
        # 2b. the blind runs (one from a random state, or one per mode of the largest cluster)
        rep.stage(1 + nd)
        blind_x, blind_v = _blind_start(s, model, runner, rep.steps(1 + nd))
        # 3. the statics: the curve model under gravity (or the file as it is), damped, from the undeflected
        # pose until settled; a file without gravity has none to check
        static = _statics(system, s, file_model, runner)
        if not static.passed:
            failures.append("statics")
        blind, er = _blind_identification(s, model, blind_x, blind_v, mode_hz / run_hz - 1, blind_ref_hz, runner,
                                          rep.steps(1 + nd))
        rep.stage(2 + nd)
        blind, inv, paired_mac, mac_u, _ = blind
        if not blind.passed:
            failures.append("blind identification: off-diagonal MAC too large")
        modes = _mode_checks(system, s, mode_hz, run_hz, leak, er, blind_ref_hz, inv, paired_mac, mac_u)
        failures += [f"mode {m.mode}" for m in modes if not m.passed]

        # 4. damping: the fitted decay against what the integrator makes of the analytic modes
        damping = _damping_result(s.cm, zeta_mj, zeta_int)
        if not damping.passed:
            failures.append("damping")

        frf_result = None
        if opt.frf:
            rep.stage(3 + nd)
            if s.dwell:
                frf_result = hydro.dwell_check(system, excitation=opt.frf_excitation, timestep=opt.timestep,
                                               integrator=opt.integrator, threads=opt.threads,
                                               fit_tables=opt.fit_tables, progress=rep.steps(3 + nd))
            else:
                frf_result = frf_run(s.frf_setup, threads=opt.threads, pool=runner, progress=rep.steps(3 + nd))
            if not frf_result.passed:
                failures.append("forced response")

    backend = None
    if opt.mounts != "tendon":
        backend = BackendCheck(frequency_rel_shift=tuple(_floats(ref.frequencies_hz / truth.frequencies_hz - 1)),
                               stiffness_rel_error=_rel(k_mj, truth.stiffness_matrix),
                               note="the weld backend makes each mount isotropic (mean rate); checks use that reference")
    rep.stage(len(rep.stages))
    return VerifyResult(options=opt, modes=tuple(modes), linear=lin, blind=blind, static=static, damping=damping,
                        linearity=LinearityCheck(modes=tuple(lin_modes)), backend_model_error=backend, frf=frf_result,
                        failures=tuple(failures), dof_names=system.dof_names, body_names=system.body_names,
                        passed=not failures, clusters=s.clusters,
                        scene=file_model.extras if file_model is not None else (),
                        unverified=not_verified(system, opt) + (
                            ("the statics: the file has no gravity",) if not static.verified else ()))


def _mode_runs(s: _Setup, j, model, damped_model, zeta_int, runner, progress):
    """Mode ``j``'s run, its linearity sweep and its damping run, batched, continued once when the fits'
    bounds ask for it; returns (fitted Hz, fitted damping ratio, leakage, LinearityMode)."""
    opt, ref, cm, plan = s.opt, s.ref, s.cm, s.plan
    nd = len(ref.frequencies_hz)
    vec, mass, freqs = ref.modes.vectors, ref.mass_matrix, ref.frequencies_hz  # mass-normalized
    largest = ref.shapes("largest")
    x0 = [f * opt.amplitude * largest[:, j] for f in SWEEP_FACTORS]  # the mode's run, then its sweep
    v0 = [np.zeros(nd)] * len(x0)
    models = [model] * len(x0)
    if not s.undamped:
        x0.append((opt.amplitude * cm.vectors[:, j]).real)
        v0.append((opt.amplitude * cm.vectors[:, j] * cm.eigenvalues[j]).real)
        models.append(damped_model)
    traj = simulate.run(models, s.cg, np.array(x0), np.array(v0), nstep=plan.mode[j], decimate=plan.decimate,
                        threads=opt.threads, pool=runner, progress=progress)
    q_all = _modal(vec, mass, traj.x)
    t = traj.time
    sweep_hz = [identify.fit_damped_sine(t, q_all[i, :, j], f0=freqs[j], damped=False,
                                         harmonics=SWEEP_HARMONICS).freq_hz for i in range(len(SWEEP_FACTORS))]
    rows = [0] if s.undamped else [0, len(x0) - 1]  # the mode's run and its damping run
    q = q_all[rows]
    last_x, last_v = traj.x[rows, -1], traj.v[rows, -1]
    cluster = s.cluster_of[j]
    for attempt in range(2):  # fit; once more after a continuation when the fits' bounds ask for it
        fit = identify.fit_damped_sine(t, q[0, :, j], f0=freqs[j], damped=False)
        # the damping run starts on complex mode j; in a cluster it may lie along any of the cluster's
        # undamped coordinates (any basis of the eigenspace), so the dominant one is fitted
        jd = j
        if cluster >= 0:
            members = list(s.clusters[cluster])
            jd = members[int(np.argmax(np.abs(q[-1][:, members]).max(axis=0)))]
        dfit = identify.fit_damped_sine(t, q[-1, :, jd], f0=float(cm.damped_frequencies_hz[j]))
        need = (MEASUREMENT_SHARE * opt.rtol,
                MEASUREMENT_SHARE * DAMPING_RTOL * max(abs(float(zeta_int[j])), ZETA_FLOOR))
        grow = max(fit.freq_rel_error / need[0], dfit.damping_ratio_error / need[1])
        if attempt or opt.duration is not None or not grow > 1 or not np.isfinite(grow):
            break
        cycles = 1.2 * grow * fit.cycles
        if cycles > MAX_CYCLES:  # no run length reaches the share: the verdict stands on this record
            break
        extra = steps_for(cycles / freqs[j], opt.timestep, plan.decimate) - len(t) * plan.decimate
        if extra <= 0:
            break
        _check_cost(plan.steps() + extra * len(rows), opt, f"the runs of mode {j + 1} (continued)")
        more = simulate.run([models[r] for r in rows], s.cg, last_x, last_v, nstep=extra, decimate=plan.decimate,
                            threads=opt.threads, pool=runner, progress=progress)
        t = np.concatenate([t, t[-1] + more.time])
        q = np.concatenate([q, _modal(vec, mass, more.x)], axis=1)
        last_x, last_v = more.x[:, -1], more.v[:, -1]
    # leakage into the modes outside this mode's cluster (within it, any basis is the mode), extrapolated
    # to zero amplitude from the runs at 1x and 10x: a model difference leaks the same share at every
    # amplitude, the mounts' geometric nonlinearity a share that grows with it (a quadratic force's
    # mean pushes a soft mode aside: 1e-3 at 0.1 mm in a 90 Hz mode beside a 1 Hz one)
    same = list(s.clusters[cluster]) if cluster >= 0 else [j]

    def share(qq):
        others = np.delete(np.abs(qq).max(axis=0), same)
        return float(others.max() / np.abs(qq[:, j]).max()) if others.size else 0.0
    l1, l10 = share(q_all[0]), share(q_all[1])
    ratio10 = SWEEP_FACTORS[1] / SWEEP_FACTORS[0]
    leak = max(0.0, l1 - (l10 - l1) / (ratio10 - 1.0))
    # the linearity sweep: frequency shift of the larger amplitudes over the same length of run
    dev = np.abs(np.array(sweep_hz) / sweep_hz[0] - 1)
    amps = SWEEP_FACTORS * opt.amplitude
    sweep = LinearityMode(max_tested=_amp_units(amps[-1], largest[:, j]),
                          limit_0p1=_crossing(amps, dev, 1e-3, largest[:, j]),
                          limit_1=_crossing(amps, dev, 1e-2, largest[:, j]),
                          deviation=tuple(_floats(dev)), amplitudes=tuple(_floats(amps)))
    return fit.freq_hz, dfit.damping_ratio, leak, sweep


def _blind_start(s: _Setup, model, runner, progress):
    """The blind runs' first record: (samples (runs, n, 6n), last velocities (runs, 6n)).

    Random states that excite every mode: each run a random combination of the analytic modes with random
    signs and sizes of 0.5 to 1 times the amplitude (a plain random state can leave a mode so weak that the
    mounts' nonlinearity at the others' amplitude drowns it); ERA is told nothing of the shapes."""
    opt, nd = s.opt, len(s.ref.frequencies_hz)
    rng = np.random.default_rng(opt.seed)
    weights = rng.choice([-1.0, 1.0], size=(s.blind_runs, nd)) * rng.uniform(0.5, 1.0, size=(s.blind_runs, nd))
    generic = opt.amplitude * weights @ s.ref.shapes("largest").T
    traj = simulate.run([model] * s.blind_runs, s.cg, generic, np.zeros_like(generic), nstep=s.plan.blind,
                        decimate=s.plan.decimate, threads=opt.threads, pool=runner, progress=progress)
    return traj.x, traj.v[:, -1]


def _statics(system, s: _Setup, file_model, runner):
    """The statics run (when there is a model with gravity to settle) and its StaticCheck."""
    setup = s.static_setup
    static_x = static_v = None
    if setup.settle_model is not None:
        static_x, static_v = statics.settle(setup.settle_model, system, setup.seconds, s.opt.timestep,
                                            decimate=s.plan.decimate, threads=s.opt.threads, pool=runner)
    if file_model is None:
        return statics.static_result(system, s.truth, s.opt.ratio, static_x, static_v, setup)
    return statics.file_static_result(system, s.truth, static_x, static_v, setup, file_model)


def _blind_identification(s: _Setup, model, blind_x, blind_v, own_rel, blind_ref_hz, runner, progress):
    """ERA on the blind runs, continued (the record doubled) up to BLIND_RETRIES times while ERA misses or mixes
    modes; returns (:func:`_blind_result`'s tuple, the ERA result), or SimulationError when ERA never finds
    every mode.  ``own_rel``: each per-mode run's frequency error (a mode whose own run meets the tolerance
    must be found blind too)."""
    opt, ref, plan, timestep = s.opt, s.ref, s.plan, s.opt.timestep
    freqs, nd = ref.frequencies_hz, len(ref.frequencies_hz)
    largest = ref.shapes("largest")
    # ERA on the generic runs, decimated to 5 ms (Nyquist 100 Hz) or finer for stiff systems; the equilibrium
    # is x = 0 by construction, so no mean is removed (the mean of a finite record of sinusoids is not their
    # offset and would bias ERA)
    sample = min(ERA_SAMPLE_S, 1.0 / (ERA_SAMPLES_PER_CYCLE * float(freqs[-1])))
    stride = max(1, int(round(sample / (timestep * plan.decimate))))
    dt_s = timestep * plan.decimate * stride
    # the Hankel lags span ERA_LAG_CYCLES of the slowest mode, whatever the sampling the fastest needs
    row_step = max(1, int(np.ceil(ERA_LAG_CYCLES / (float(freqs[0]) * ERA_ROWS * dt_s))))
    blind_last = blind_x[:, -1]
    for attempt in range(BLIND_RETRIES + 1):
        era_x = blind_x[:, stride - 1::stride]
        try:
            er = identify.era(era_x, dt_s, nd, row_step=row_step, col_step=_era_col_step(era_x.shape[1]))
        except OptionError:  # a record too short for ERA's order: continued below, like missing modes
            er = None
        # pairs the record is too short to resolve (fewer than BLIND_BEATS beats) are judged together too
        record_s = blind_x.shape[1] * plan.decimate * timestep
        unresolved = blind_clusters(freqs, s.clusters, BLIND_BEATS / record_s)
        blind = (_blind_result(er, ref, largest, opt.rtol, unresolved, s.blind_runs, blind_ref_hz)
                 if er is not None and len(er.freq_hz) == nd else None)
        # a longer record helps ERA, not a model that is off: retry when ERA missed modes, mixed them,
        # or misses a mode whose own run meets the tolerance
        own_ok = np.abs(own_rel) <= opt.rtol
        if blind is not None and blind[0].passed and not np.any(own_ok & ~blind[-1]):
            break
        if opt.duration is not None or attempt == BLIND_RETRIES:
            break
        n_more = blind_x.shape[1] * plan.decimate  # double the record
        _check_cost(plan.steps() + n_more * s.blind_runs, opt, "the blind run (continued)")
        more = simulate.run([model] * s.blind_runs, s.cg, blind_last, blind_v, nstep=n_more,
                            decimate=plan.decimate, threads=opt.threads, pool=runner, progress=progress)
        blind_x = np.concatenate([blind_x, more.x], axis=1)
        blind_last, blind_v = more.x[:, -1], more.v[:, -1]
    if blind is None:
        gaps = _gaps_outside_clusters(freqs, s.clusters)
        gap = float(gaps.min()) if gaps.size else float("nan")
        raise SimulationError(
            f"the blind identification could not be completed: ERA found {len(er.freq_hz) if er else 0} modes "
            f"instead of {nd} in {blind_x.shape[1] * plan.decimate * timestep:.3g} s of {s.blind_runs} run(s) from "
            f"random states (the two closest analytic modes outside a cluster are {gap:.3g} Hz apart); the "
            "per-mode runs are not affected. Try another timestep")
    return blind, er


def _mode_checks(system, s: _Setup, mode_hz, run_hz, leak, er, blind_ref_hz, inv, paired_mac, mac_u) -> tuple:
    """Each mode's ModeCheck: its own run and its blind counterpart against the mode as the integrator makes
    it, the paired MAC and the leakage."""
    opt, ref = s.opt, s.ref
    freqs = ref.frequencies_hz
    dominant = ref.dominant_dof
    modes = []
    for j in range(system.n_dof):
        i = inv[j]
        rel = float(mode_hz[j] / run_hz[j] - 1)
        brel = float(er.freq_hz[i] / blind_ref_hz[j] - 1)
        ok = (abs(rel) <= opt.rtol and abs(brel) <= opt.rtol and paired_mac[j] >= MAC_MIN
              and leak[j] <= LEAKAGE_MAX)
        modes.append(ModeCheck(mode=j + 1, analytic_hz=float(freqs[j]), mujoco_hz=float(mode_hz[j]), rel_error=rel,
                               leakage=float(leak[j]), blind_hz=float(er.freq_hz[i]), blind_rel_error=brel,
                               mac=float(paired_mac[j]), mac_unweighted=float(mac_u[i, j]), passed=bool(ok),
                               dominant_dof=dominant[j][0], dominant_ke_percent=float(dominant[j][1]),
                               cluster=int(s.cluster_of[j]) if s.cluster_of[j] >= 0 else None,
                               integrator_hz=float(run_hz[j]),
                               continuous_rel_error=float(mode_hz[j] / freqs[j] - 1)))
    return tuple(modes)


def mode_clusters(freqs_hz, rtol: float) -> tuple:
    """Clusters of close modes: runs of consecutive (sorted) frequencies each within ``rtol`` (relative) of the
    next; tuples of 0-based mode indices, only those with two modes or more.

    Why the verifier's frequency tolerance: the frequency check judges each mode to ``rtol``, so it cannot tell
    apart two modes closer than that; and their individual shapes are ill-conditioned: a model difference that
    moves the frequencies by a fraction d turns the shapes within the pair by about d / gap, so at a gap of
    ``rtol`` or less a difference the frequency check accepts may turn them anywhere in their common plane
    (an exactly repeated pair, any symmetric layout, has no unique shapes at all).  Such modes are judged as a
    subspace (principal angles) and as a set of frequencies.
    """
    f = np.asarray(freqs_hz, float)
    return _runs(len(f), lambda j: f[j] - f[j - 1] <= rtol * max(f[j - 1], 1e-300))


def _runs(n, joined) -> tuple:
    """Runs of consecutive indices 0..n-1 in which ``joined(j)`` holds between j - 1 and j; those of two or more."""
    out, run = [], [0]
    for j in range(1, n):
        if joined(j):
            run.append(j)
        else:
            if len(run) > 1:
                out.append(tuple(run))
            run = [j]
    if len(run) > 1:
        out.append(tuple(run))
    return tuple(out)


def blind_clusters(freqs_hz, clusters, resolution_hz: float) -> tuple:
    """``clusters`` merged with the runs of consecutive modes closer than ``resolution_hz`` (the blind record's
    resolution: BLIND_BEATS beats over its length): ERA cannot separate such a pair's shapes from a record that
    does not cover its beat, so the blind check judges it as a subspace (the per-mode runs still judge each)."""
    f = np.asarray(freqs_hz, float)
    of = _cluster_of(len(f), clusters)
    return _runs(len(f), lambda j: f[j] - f[j - 1] < resolution_hz or (of[j] >= 0 and of[j] == of[j - 1]))


def _era_col_step(samples: int) -> int:
    """Spacing of the Hankel columns: at most ERA_MAX_COLS columns a run (the columns are only more starting
    states of the same record; spacing them keeps the SVD small for long records)."""
    return max(1, int(np.ceil(samples / ERA_MAX_COLS)))


def _gaps_outside_clusters(freqs_hz, clusters) -> np.ndarray:
    """Hz: the gaps between consecutive modes that are not in one cluster."""
    f = np.asarray(freqs_hz, float)
    of = _cluster_of(len(f), clusters)
    return np.array([f[j + 1] - f[j] for j in range(len(f) - 1) if of[j] < 0 or of[j] != of[j + 1]])


def _cluster_of(nd, clusters) -> np.ndarray:
    """(nd,) int: each mode's cluster index, -1 for a mode alone."""
    of = np.full(nd, -1)
    for c, members in enumerate(clusters):
        of[list(members)] = c
    return of


def subspace_mac(a, b, weight) -> float:
    """cos^2 of the largest principal angle between the column spaces of ``a`` and ``b`` (same column count)
    in the ``weight`` inner product: 1 for the same subspace, 0 when a direction of one is orthogonal to the
    other.  For single columns it is the MAC."""
    w = np.asarray(weight, float)

    def basis(x):
        x = np.asarray(x, float).reshape(len(w), -1)
        g = x.T @ w @ x
        vals, vecs = np.linalg.eigh(0.5 * (g + g.T))
        return x @ vecs / np.sqrt(np.maximum(vals, 1e-300))  # weight-orthonormal columns
    qa, qb = basis(a), basis(b)
    cos = np.linalg.svd(qa.T @ w @ qb, compute_uv=False)
    return float(np.clip(cos.min(), 0.0, 1.0) ** 2)


def _blind_result(er, ref, largest, rtol, clusters=(), runs=1, reference_hz=None):
    """(BlindCheck, analytic j -> identified index, mass-weighted MAC, plain MAC, per analytic mode:
    blind frequency within ``rtol`` and MAC at least MAC_MIN).

    A cluster's identified modes are paired with it as a whole (by the share of each identified shape in
    the cluster's analytic subspace), then with its analytic modes in frequency order; their ``mac`` is the
    subspace MAC of the identified shapes against the analytic ones, and the off-diagonal MAC leaves out the
    pairs within a cluster."""
    nd = len(ref.frequencies_hz)
    mac_m = identify.mac(er.shapes, largest, weight=ref.mass_matrix)
    mac_u = identify.mac(er.shapes, largest)
    of = _cluster_of(nd, clusters)
    # score of identified i against analytic j: its MAC, or for j in a cluster the sum over the cluster (the
    # cos^2 of i's angle to the cluster's subspace: the analytic modes are mass-orthogonal)
    score = mac_m.copy()
    for members in clusters:
        score[:, list(members)] = mac_m[:, list(members)].sum(axis=1, keepdims=True)
    pair = identify.pair_modes(score)  # identified i -> analytic pair[i]
    inv = np.argsort(pair)  # analytic j -> identified inv[j]
    sub = {}
    for c, members in enumerate(clusters):  # within a cluster: identified by frequency, analytic in order
        ids = sorted((inv[j] for j in members), key=lambda i: er.freq_hz[i])
        for j, i in zip(members, ids):
            inv[j] = i
        sub[c] = subspace_mac(er.shapes[:, ids], ref.modes.vectors[:, list(members)], ref.mass_matrix)
    paired = np.array([sub[of[j]] if of[j] >= 0 else mac_m[inv[j], j] for j in range(nd)])
    off = mac_m.copy()
    for j in range(nd):
        same = list(clusters[of[j]]) if of[j] >= 0 else [j]
        off[inv[j], same] = 0
    blind = BlindCheck(frequencies_hz=tuple(_floats(er.freq_hz[inv])), mac=tuple(_floats(paired)),
                       max_offdiag_mac=float(off.max()), damping_ratio=tuple(_floats(er.damping_ratio[inv])),
                       passed=bool(off.max() <= MAC_OFFDIAG_MAX), runs=int(runs), clusters=tuple(clusters))
    rel = er.freq_hz[inv] / (ref.frequencies_hz if reference_hz is None else reference_hz) - 1
    ok = (np.abs(rel) <= rtol) & (paired >= MAC_MIN)
    return blind, inv, paired, mac_u, ok


def _damping_result(cm, zeta_mj, zeta_int) -> DampingCheck:
    """Fitted damping ratios vs the analytic ones and the integrator's (relative, floored at ZETA_FLOOR)."""
    zeta = cm.damping_ratios
    rel = np.abs(zeta_mj - zeta) / np.maximum(np.abs(zeta), ZETA_FLOOR)
    rel_int = np.abs(zeta_mj - zeta_int) / np.maximum(np.abs(zeta_int), ZETA_FLOOR)
    return DampingCheck(analytic_zeta=tuple(_floats(zeta)), mujoco_zeta=tuple(_floats(zeta_mj)),
                        rel_error=tuple(_floats(rel)), analytic_damped_hz=tuple(_floats(cm.damped_frequencies_hz)),
                        integrator_zeta=tuple(_floats(zeta_int)), integrator_rel_error=tuple(_floats(rel_int)),
                        tolerance=DAMPING_RTOL, passed=bool(np.all(rel_int <= DAMPING_RTOL)))




def _amp_units(a, shape) -> AmplitudeLimit:
    s = np.asarray(shape).reshape(-1, 6)
    return AmplitudeLimit(translation_mm=float(a * np.abs(s[:, :3]).max() * 1e3),
                          rotation_mrad=float(a * np.abs(s[:, 3:]).max() * 1e3))


def _crossing(amps, dev, level, shape):
    """Amplitude where ``dev`` first reaches ``level`` (log-log interpolation), or None."""
    above = np.where(dev >= level)[0]
    if above.size == 0:
        return None
    k = above[0]
    if k == 0:
        return _amp_units(amps[0], shape)
    la, lb = np.log(amps[k - 1]), np.log(amps[k])
    da, db = np.log(max(dev[k - 1], 1e-300)), np.log(dev[k])
    a = np.exp(la + (np.log(level) - da) * (lb - la) / (db - da))
    return _amp_units(a, shape)


