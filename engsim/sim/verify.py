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

Options travel as a frozen :class:`VerifyOptions`; every check returns a typed
frozen result (:class:`LinearizedCheck`, :class:`ModeCheck`,
:class:`BlindCheck`, :class:`StaticCheck`, :class:`DampingCheck`,
:class:`LinearityCheck`, :class:`FrfCheck`, :class:`BackendCheck`), gathered
in :class:`VerifyResult`, whose :meth:`~VerifyResult.to_dict` is the JSON of
``engsim verify --json``.  The text table is :func:`engsim.report.verify.format_table`.

For the ``weld`` backend the reference is the analytic model of what that
backend represents (each mount isotropic with the mean of its rates, see
:mod:`engsim.sim.spec`), and the distance of that reference from the real
analytic model is reported as ``backend_model_error``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

import mujoco

from engsim.analysis import linear, properties
from engsim.analysis.solution import DEFAULT_STATIC_RATIO, solve
from engsim.errors import OptionError, SimulationError
from engsim.model.system import DOF_NAMES, EngineSystem, Mount
from engsim.sim import identify
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf
from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP, MOUNT_BACKENDS

__all__ = ["verify", "VerifyOptions", "VerifyResult", "ModeCheck", "LinearizedCheck", "BlindCheck", "BodyStatic",
           "StaticCheck", "DampingCheck", "AmplitudeLimit", "LinearityMode", "LinearityCheck", "FrfPoint", "FrfCheck",
           "BackendCheck", "frf_check", "linearize", "isotropic_equivalent", "integrator_eigenvalues",
           "LINEAR_RTOL", "WELD_LINEAR_RTOL", "MAC_MIN", "MAC_OFFDIAG_MAX", "STATIC_RTOL", "STATIC_SETTLED",
           "STATIC_FLOOR", "DAMPING_RTOL", "LEAKAGE_MAX", "STABILITY_LIMIT", "FRF_AMPLITUDE_RTOL", "FRF_PHASE_TOL_DEG",
           "INTEGRATORS"]

#: Tendon backend: MuJoCo's linearized M and K equal the analytic ones to
#: 1e-6 relative (Frobenius); central differences with eps = 1e-6 leave ~1e-9.
LINEAR_RTOL = 1e-6
#: Weld backend vs its isotropic reference: the neglected row coupling is
#: about d * A/A_hat = 1e-4 * (5..10) (see mjcf.WELD_IMPEDANCE); 2e-3 bounds it.
WELD_LINEAR_RTOL = 2e-3
#: Blind identification: paired mass-weighted MAC at least this.
MAC_MIN = 0.999
#: ... and every unpaired mass-weighted MAC at most this. (The unweighted MAC
#: of the bundled example's analytic modes against each other already reaches
#: 0.55, m and rad being mixed, so only the mass-weighted one can separate.)
MAC_OFFDIAG_MAX = 0.05
#: Statics: each body's C.G. translation and rotation within 0.5 percent of the deflection.
STATIC_RTOL = 5e-3
#: ... of a body's own deflection, or of this fraction of the largest body's
#: when its own is smaller (a body that hardly moves is judged on the scale
#: of the system's deflection, not on a vanishing denominator).  1 percent.
STATIC_FLOOR = 1e-2
#: Statics: the run counts as settled when every velocity is below this (m/s, rad/s).
STATIC_SETTLED = 1e-6
#: Damping ratio of each mode within 2 percent of the analytic one.
DAMPING_RTOL = 2e-2
#: Per-mode runs: the other modal coordinates stay below this fraction.
LEAKAGE_MAX = 1e-3
#: omega_max * timestep limits beyond which the integrators diverge
#: (RK4: 2.83 on the imaginary axis; semi-implicit Euler: 2).
STABILITY_LIMIT = {"RK4": 2.8, "Euler": 2.0}
#: MuJoCo integrators a run may use.
INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")

#: Initial amplitude of the free-vibration runs: largest DOF = 0.1 mm or 0.1 mrad.
DEFAULT_AMPLITUDE = 1e-4
#: Sweep amplitudes, multiples of DEFAULT_AMPLITUDE (0.1 mm/mrad .. 0.3 m/rad).
SWEEP_FACTORS = np.logspace(0, np.log10(3000), 8)
FD_EPS = 1e-6
#: Blind run: ERA samples every 5 ms (Nyquist 100 Hz) ...
ERA_SAMPLE_S = 5e-3
#: ... or faster, so that the highest mode has at least 2.5 samples per cycle
#: (0.8 of the Nyquist frequency, where ERA still separates modes cleanly).
ERA_SAMPLES_PER_CYCLE = 2.5

#: Forced-response check: amplitude within 1 percent, phase within 2 degrees.
FRF_AMPLITUDE_RTOL = 1e-2
FRF_PHASE_TOL_DEG = 2.0


def _positive(name, value, *, integer=False):
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if ok and integer:
        ok = float(value) == int(value)
    if not (ok and np.isfinite(value) and value > 0):
        raise OptionError(f"verify option {name} must be a positive {'integer' if integer else 'number'}, "
                          f"got {value!r}")


@dataclass(frozen=True)
class VerifyOptions:
    """Every option of :func:`verify` (validated at construction).

    Attributes
    ----------
    mounts : {"tendon", "weld"} -- MuJoCo mount backend
    rtol : float -- pass threshold on |f_mujoco / f_analytic - 1| (per-mode and blind)
    timestep : float, s; integrator : str -- MuJoCo options (RK4 at 1 ms by default)
    amplitude : float, m or rad -- largest DOF of the per-mode initial states
    duration : float, s -- length of the free-vibration runs
    ratio : float -- dynamic / static stiffness ratio of the statics check
    seed : int -- of the blind run's random initial state
    threads : int or None -- rollout threads (None: all cores)
    geometry : Geometry or None -- the engine's wireframe (visual only; not compared)
    frf : bool -- also run the forced-response check (tendon backend only)
    frf_excitation : str -- its load, ``torque:AXIS`` or ``force:AXIS[@POINT]`` on the engine
    """

    mounts: str = "tendon"
    rtol: float = 1e-3
    timestep: float = DEFAULT_TIMESTEP
    integrator: str = DEFAULT_INTEGRATOR
    amplitude: float = DEFAULT_AMPLITUDE
    duration: float = 2.0
    ratio: float = DEFAULT_STATIC_RATIO
    seed: int = 0
    threads: Optional[int] = None
    geometry: object = field(default=None, compare=False, repr=False)
    frf: bool = False
    frf_excitation: str = "torque:y"

    def __post_init__(self):
        if self.mounts not in MOUNT_BACKENDS:
            raise OptionError(f"unknown mount backend {self.mounts!r}; choose one of {', '.join(MOUNT_BACKENDS)}")
        if self.integrator not in INTEGRATORS:
            raise OptionError(f"unknown integrator {self.integrator!r}; choose one of {', '.join(INTEGRATORS)}")
        for name in ("rtol", "timestep", "amplitude", "duration", "ratio"):
            _positive(name, getattr(self, name))
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise OptionError(f"verify option seed must be an integer >= 0, got {self.seed!r}")
        if self.threads is not None:
            _positive("threads", self.threads, integer=True)
        if not isinstance(self.frf, bool):
            raise OptionError(f"verify option frf must be True or False, got {self.frf!r}")
        if not isinstance(self.frf_excitation, str):
            raise OptionError(f"verify option frf_excitation must be text such as 'torque:y', got {self.frf_excitation!r}")
        if self.frf and self.mounts != "tendon":
            raise OptionError("the forced-response check runs on the tendon backend; drop --mounts weld")

    @classmethod
    def of(cls, options: "VerifyOptions | None" = None, **kwargs) -> "VerifyOptions":
        """``options`` (default: the defaults) with ``kwargs`` replaced; unknown names are an OptionError."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise OptionError(f"unknown verify option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
                              f"options are {', '.join(names)}")
        if options is None:
            return cls(**kwargs)
        if not isinstance(options, cls):
            raise OptionError(f"options must be a VerifyOptions, got {type(options).__name__}")
        return dataclasses.replace(options, **kwargs) if kwargs else options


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

    def to_dict(self, bodies: bool = False) -> dict:
        """The JSON keys; ``bodies`` adds the dominant DOF (n-body systems)."""
        out = {"mode": self.mode, "analytic_hz": self.analytic_hz, "mujoco_hz": self.mujoco_hz,
               "rel_error": self.rel_error, "leakage": self.leakage, "blind_hz": self.blind_hz,
               "blind_rel_error": self.blind_rel_error, "mac": self.mac, "mac_unweighted": self.mac_unweighted,
               "passed": self.passed}
        if bodies:
            out.update(dominant_dof=self.dominant_dof, dominant_ke_percent=self.dominant_ke_percent)
        return out


@dataclass(frozen=True)
class BlindCheck:
    """ERA on one run from a random state, paired to the analytic modes (tuples in analytic mode order)."""

    frequencies_hz: tuple
    mac: tuple
    max_offdiag_mac: float
    damping_ratio: tuple
    passed: bool

    def to_dict(self) -> dict:
        return {"frequencies_hz": list(self.frequencies_hz), "mac": list(self.mac),
                "max_offdiag_mac": self.max_offdiag_mac, "damping_ratio": list(self.damping_ratio),
                "passed": self.passed}


@dataclass(frozen=True)
class BodyStatic:
    """One body's settled static deflection (6,) vs the analytic ones (m and rad)."""

    name: str
    analytic: tuple
    linear: tuple
    mujoco: tuple
    translation_rel_error: float
    rotation_rel_error: float
    linear_translation_rel_error: float
    linear_rotation_rel_error: float
    passed: bool

    def to_dict(self) -> dict:
        return {"analytic": list(self.analytic), "linear": list(self.linear), "mujoco": list(self.mujoco),
                "translation_rel_error": self.translation_rel_error, "rotation_rel_error": self.rotation_rel_error,
                "linear_translation_rel_error": self.linear_translation_rel_error,
                "linear_rotation_rel_error": self.linear_rotation_rel_error, "passed": self.passed}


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
               "reference": self.reference, "passed": self.passed}
        if len(self.bodies) > 1:
            out["bodies"] = {b.name: b.to_dict() for b in self.bodies}
        return out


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
class FrfPoint:
    """One harmonic forced run: the dominant DOF's amplitude and phase."""

    frequency_hz: float
    dof: str
    analytic_amplitude: float
    mujoco_amplitude: float
    amplitude_rel_error: float
    analytic_phase_deg: float
    mujoco_phase_deg: float
    phase_error_deg: float
    passed: bool

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class FrfCheck:
    excitation: str
    resonance_mode: int
    points: tuple
    passed: bool

    def to_dict(self) -> dict:
        return {"excitation": self.excitation, "resonance_mode": self.resonance_mode,
                "points": [p.to_dict() for p in self.points], "passed": self.passed}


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
        }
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


def _check_timestep(omega_max, timestep, integrator):
    limit = STABILITY_LIMIT.get(integrator)
    if limit is not None and omega_max * timestep > 0.9 * limit:
        raise SimulationError(
            f"timestep {timestep:g} s is too large for the highest natural frequency "
            f"({omega_max / (2 * np.pi):.3g} Hz) with the {integrator} integrator (omega*h = {omega_max * timestep:.2f}, "
            f"stability limit {limit}); use at most {0.2 / omega_max:.2g} s")


#: The stages :func:`verify` reports to its ``progress`` callback.
_STAGES = ("linearized model", "free vibration runs", "statics", "damping")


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
        ``progress(done, total, stage)`` before each stage and once at the end
        (``done == total``); for a progress bar.

    Raises
    ------
    OptionError
        For an unknown or invalid option.
    SimulationError
        When the timestep is beyond the integrator's stability limit or a run diverges.
    """
    opt = VerifyOptions.of(options, **kwargs)
    stages = _STAGES + (("forced response",) if opt.frf else ())

    def report(i):
        if progress is not None:
            progress(i, len(stages), stages[i] if i < len(stages) else "done")

    mounts, timestep, integrator, amplitude, threads = opt.mounts, opt.timestep, opt.integrator, opt.amplitude, opt.threads
    ref_system = system if mounts == "tendon" else isotropic_equivalent(system)
    ref = solve(ref_system, ratio=opt.ratio)
    truth = solve(system, ratio=opt.ratio) if mounts != "tendon" else ref
    cg = mjcf.reference_positions(system)
    nd = system.n_dof
    _check_timestep(float(ref.modes.omega[-1]), timestep, integrator)
    common = dict(mounts=mounts, timestep=timestep, integrator=integrator, geometry=opt.geometry)
    failures = []

    # 1. linearized
    report(0)
    model = mjcf.build_model(system, damping=False, **common)
    m_mj, k_mj = linearize(model, cg)
    tol_lin = LINEAR_RTOL if mounts == "tendon" else WELD_LINEAR_RTOL
    m_err, k_err = _rel(m_mj, ref.mass_matrix), _rel(k_mj, ref.stiffness_matrix)
    lin = LinearizedCheck(mass_rel_error=m_err, stiffness_rel_error=k_err, tolerance=tol_lin,
                          passed=bool(m_err <= tol_lin and k_err <= tol_lin))
    if not lin.passed:
        failures.append("linearized M/K differ from the analytic model")

    vec = ref.modes.vectors  # mass-normalized
    largest = ref.shapes("largest")
    freqs = ref.frequencies_hz

    # 2a. per-mode runs + sweep in one batch, 2b. blind run
    report(1)
    rng = np.random.default_rng(opt.seed)
    generic = rng.normal(size=nd) * amplitude
    x0 = [amplitude * largest[:, j] for j in range(nd)]
    sweep = [f * amplitude * largest[:, j] for j in range(nd) for f in SWEEP_FACTORS[1:]]
    traj = simulate.run(model, cg, np.array(x0 + sweep + [generic]), duration=opt.duration, threads=threads)
    q = np.einsum("dm,de,bte->btm", vec, ref.mass_matrix, traj.x)  # modal coordinates
    t = traj.time
    mode_hz, leak = np.empty(nd), np.empty(nd)
    for j in range(nd):
        fit = identify.fit_damped_sine(t, q[j, :, j], f0=freqs[j], damped=False)
        mode_hz[j] = fit.freq_hz
        others = np.delete(np.abs(q[j]).max(axis=0), j)
        leak[j] = float(others.max() / np.abs(q[j, :, j]).max())

    # linearity sweep
    nsw = len(SWEEP_FACTORS) - 1
    lin_modes = []
    for j in range(nd):
        fs = [mode_hz[j]] + [identify.fit_damped_sine(t, q[nd + j * nsw + i, :, j], f0=freqs[j], damped=False).freq_hz
                             for i in range(nsw)]
        dev = np.abs(np.array(fs) / mode_hz[j] - 1)
        amps = SWEEP_FACTORS * amplitude
        lin_modes.append(LinearityMode(max_tested=_amp_units(amps[-1], largest[:, j]),
                                       limit_0p1=_crossing(amps, dev, 1e-3, largest[:, j]),
                                       limit_1=_crossing(amps, dev, 1e-2, largest[:, j]),
                                       deviation=tuple(_floats(dev)), amplitudes=tuple(_floats(amps))))

    # blind: ERA on the generic run, decimated to 5 ms (Nyquist 100 Hz) or finer
    # for stiff systems; the equilibrium is x = 0 by construction, so no mean is
    # removed (the mean of a finite record of sinusoids is not their offset and
    # would bias ERA)
    sample = min(ERA_SAMPLE_S, 1.0 / (ERA_SAMPLES_PER_CYCLE * float(freqs[-1])))
    step = max(1, int(round(sample / timestep)))
    xb = traj.x[-1, ::step]
    er = identify.era(xb, timestep * step, nd)
    if len(er.freq_hz) != nd:
        raise SimulationError(f"blind identification found {len(er.freq_hz)} modes instead of {nd}")
    mac_m = identify.mac(er.shapes, largest, weight=ref.mass_matrix)
    mac_u = identify.mac(er.shapes, largest)
    pair = identify.pair_modes(mac_m)  # identified i -> analytic pair[i]
    inv = np.argsort(pair)  # analytic j -> identified inv[j]
    off = mac_m.copy()
    off[np.arange(nd), pair] = 0
    blind = BlindCheck(frequencies_hz=tuple(_floats(er.freq_hz[inv])), mac=tuple(_floats(mac_m[inv, np.arange(nd)])),
                       max_offdiag_mac=float(off.max()), damping_ratio=tuple(_floats(er.damping_ratio[inv])),
                       passed=bool(off.max() <= MAC_OFFDIAG_MAX))
    if not blind.passed:
        failures.append("blind identification: off-diagonal MAC too large")

    modes = []
    dominant = ref.dominant_dof
    for j in range(nd):
        i = inv[j]
        rel = float(mode_hz[j] / freqs[j] - 1)
        brel = float(er.freq_hz[i] / freqs[j] - 1)
        ok = (abs(rel) <= opt.rtol and abs(brel) <= opt.rtol and mac_m[i, j] >= MAC_MIN and leak[j] <= LEAKAGE_MAX)
        modes.append(ModeCheck(mode=j + 1, analytic_hz=float(freqs[j]), mujoco_hz=float(mode_hz[j]), rel_error=rel,
                               leakage=float(leak[j]), blind_hz=float(er.freq_hz[i]), blind_rel_error=brel,
                               mac=float(mac_m[i, j]), mac_unweighted=float(mac_u[i, j]), passed=bool(ok),
                               dominant_dof=dominant[j][0], dominant_ke_percent=float(dominant[j][1])))
        if not ok:
            failures.append(f"mode {j + 1}")

    # 3. statics
    report(2)
    static = _static_check(system if mounts == "tendon" else ref_system, ref, opt.ratio, common, threads)
    if not static.passed:
        failures.append("statics")

    # 4. damping
    report(3)
    damping = _damping_check(ref_system, ref, cg, common, amplitude, threads)
    if not damping.passed:
        failures.append("damping")

    frf_result = None
    if opt.frf:
        report(4)
        frf_result = frf_check(system, excitation=opt.frf_excitation, timestep=timestep, integrator=integrator,
                               threads=threads)
        if not frf_result.passed:
            failures.append("forced response")

    backend = None
    if mounts != "tendon":
        backend = BackendCheck(frequency_rel_shift=tuple(_floats(freqs / truth.frequencies_hz - 1)),
                               stiffness_rel_error=_rel(k_mj, truth.stiffness_matrix),
                               note="the weld backend makes each mount isotropic (mean rate); checks use that reference")
    report(len(stages))
    return VerifyResult(options=opt, modes=tuple(modes), linear=lin, blind=blind, static=static, damping=damping,
                        linearity=LinearityCheck(modes=tuple(lin_modes)), backend_model_error=backend, frf=frf_result,
                        failures=tuple(failures), dof_names=system.dof_names, body_names=system.body_names,
                        passed=not failures)


def _full_vector(vector, n_dof):
    """A generalized load (6,) on the engine, or already (6n,), as (6n,)."""
    v = np.asarray(vector, float)
    if v.shape == (n_dof,):
        return v
    if v.shape != (6,):
        raise OptionError(f"excitation vector has {v.size} entries; expected 6 (engine) or {n_dof}")
    out = np.zeros(n_dof)
    out[:6] = v
    return out


def frf_check(system: EngineSystem, *, excitation: str = "torque:y", timestep: float = DEFAULT_TIMESTEP,
              integrator: str = DEFAULT_INTEGRATOR, amplitude: float = DEFAULT_AMPLITUDE,
              cycles: int = 8, threads: int | None = None) -> FrfCheck:
    """Harmonic forced MuJoCo runs (tendon backend, viscous damping only) vs the analytic FRF.

    At 0.7, 1.0 and 1.4 times the damped frequency of the mode that dominates
    the response to ``excitation`` (the engine is excited unless the text names
    another body), the load
    ``A F cos(w t)`` is applied through ``xfrc_applied`` (sampled at each
    step's midpoint, which keeps the zero-order hold second-order accurate).
    Runs start on the analytic steady state
    (:func:`engsim.analysis.frf.frequency_response`, every body); the complex
    amplitude of every DOF at ``w`` is fitted together with the 6n damped free
    modes (any transient), and the dominant DOF's amplitude and phase are
    compared with the analytic ones.
    """
    from engsim.analysis import frf as frf_mod
    exc = frf_mod.parse_excitation(excitation, system)
    nd = system.n_dof
    load = _full_vector(exc.vector, nd)
    m, c, k = linear.mass_matrix(system), linear.viscous_damping_matrix(system), linear.stiffness_matrix(system)
    cm = linear.complex_modes(m, c, k)
    _check_timestep(float(np.abs(cm.eigenvalues).max()), timestep, integrator)
    peaks = frf_mod.frequency_response(system, exc, cm.damped_frequencies_hz, damping="viscous").cg
    mode = int(np.argmax(np.abs(peaks).max(axis=1)))
    f_r = float(cm.damped_frequencies_hz[mode])
    freqs = np.array([0.7 * f_r, f_r, 1.4 * f_r])
    resp = frf_mod.frequency_response(system, exc, freqs, damping="viscous").cg  # (3, 6n): every body
    if resp.shape != (3, nd):
        raise SimulationError(f"the analytic forced response has {resp.shape[1]} DOF, the system {nd}")
    omega = 2 * np.pi * freqs
    scale = amplitude / np.abs(resp).max(axis=1)  # load amplitudes: largest DOF = amplitude
    model = mjcf.build_model(system, damping=True, timestep=timestep, integrator=integrator)
    duration = cycles / freqs.min()
    nstep = int(round(duration / timestep))
    t_mid = (np.arange(nstep) + 0.5) * timestep
    wrench = scale[:, None, None] * np.cos(omega[:, None] * t_mid[None, :])[..., None] * load[None, None, :]
    x0 = (scale[:, None] * resp).real
    v0 = (scale[:, None] * 1j * omega[:, None] * resp).real
    traj = simulate.run(model, mjcf.reference_positions(system), x0, v0, duration=nstep * timestep, threads=threads,
                        wrench=wrench)
    names = DOF_NAMES if system.n_bodies == 1 else system.dof_names
    rows = []
    for i in range(3):
        t = traj.time
        cols = [np.cos(omega[i] * t), np.sin(omega[i] * t)]
        for lam in cm.eigenvalues:
            e = np.exp(lam.real * t)
            cols += [e * np.cos(lam.imag * t), e * np.sin(lam.imag * t)]
        basis = np.column_stack(cols)
        coef, *_ = np.linalg.lstsq(basis, traj.x[i], rcond=None)
        y = coef[0] - 1j * coef[1]  # x = Re(Y e^{iwt})
        expected = scale[i] * resp[i]
        j = int(np.argmax(np.abs(expected)))
        amp_err = float(abs(y[j]) / abs(expected[j]) - 1)
        ph_err = float(np.degrees(np.angle(y[j] / expected[j])))
        rows.append(FrfPoint(frequency_hz=float(freqs[i]), dof=names[j],
                             analytic_amplitude=float(abs(expected[j])), mujoco_amplitude=float(abs(y[j])),
                             amplitude_rel_error=amp_err, analytic_phase_deg=float(np.degrees(np.angle(expected[j]))),
                             mujoco_phase_deg=float(np.degrees(np.angle(y[j]))), phase_error_deg=ph_err,
                             passed=bool(abs(amp_err) <= FRF_AMPLITUDE_RTOL and abs(ph_err) <= FRF_PHASE_TOL_DEG)))
    return FrfCheck(excitation=exc.label, resonance_mode=mode + 1, points=tuple(rows),
                    passed=all(r.passed for r in rows))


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


def _static_check(system, ref, ratio, common, threads) -> StaticCheck:
    """Gravity on, static rates, damped run from the undeflected pose."""
    w1 = float(ref.modes.omega[0])
    # critical-ish damping of the slowest mode on every body: settles in ~1 s, equilibrium unchanged
    extra = []
    for b in system.all_bodies:
        imax = float(np.linalg.eigvalsh(b.inertia_array).max())
        extra += [2 * b.mass * w1] * 3 + [2 * imax * w1] * 3
    model = mjcf.build_model(system, gravity=True, preload=False, rate_scale=1.0 / ratio, damping=False,
                             extra_damping=extra, **common)
    traj = simulate.run(model, mjcf.reference_positions(system), np.zeros((1, system.n_dof)), duration=4.0,
                        threads=threads)
    final = traj.x[0, -1].reshape(-1, 6)
    # the nonlinear run includes the preload's geometric stiffness, which the
    # linear (ENGSIM) deflection leaves out: compare with the corrected one,
    # and report the distance from the linear one too
    expected = properties.static_deflection(system, ratio=ratio, preload_stiffness=True).bodies
    linear_x = ref.static.bodies

    def scales(target):
        t = np.array([np.linalg.norm(row[:3]) for row in target])
        r = np.array([np.linalg.norm(row[3:]) for row in target])
        return np.maximum(t, STATIC_FLOOR * t.max()), np.maximum(r, STATIC_FLOOR * r.max())

    settled = float(np.abs(traj.v[0, -1]).max())
    bodies = []
    for (st, sr), (lt, lr), name, f, e, lin in zip(zip(*scales(expected)), zip(*scales(linear_x)), system.body_names,
                                                   final, expected, linear_x):
        tr = float(np.linalg.norm(f[:3] - e[:3]) / st)
        rot = float(np.linalg.norm(f[3:] - e[3:]) / sr)
        bodies.append(BodyStatic(name=name, analytic=tuple(_floats(e)), linear=tuple(_floats(lin)),
                                 mujoco=tuple(_floats(f)), translation_rel_error=tr, rotation_rel_error=rot,
                                 linear_translation_rel_error=float(np.linalg.norm(f[:3] - lin[:3]) / lt),
                                 linear_rotation_rel_error=float(np.linalg.norm(f[3:] - lin[3:]) / lr),
                                 passed=bool(tr <= STATIC_RTOL and rot <= STATIC_RTOL)))
    return StaticCheck(ratio=ratio, bodies=tuple(bodies), final_speed=settled, tolerance=STATIC_RTOL,
                       reference="analytic static deflection with the preload geometric stiffness",
                       passed=bool(all(b.passed for b in bodies) and settled < STATIC_SETTLED))


def integrator_eigenvalues(eigenvalues, timestep: float, integrator: str) -> np.ndarray:
    """Continuous-time eigenvalues that ``integrator`` at ``timestep`` makes of ``eigenvalues``.

    RK4 advances ``z' = lambda z`` by ``R(lambda h) = 1 + q + q^2/2 + q^3/6 + q^4/24``
    (``q = lambda h``) per step, so a simulated mode decays and turns as
    ``log(R(lambda h)) / h``.  Other integrators: returned unchanged.
    """
    lam = np.asarray(eigenvalues, complex)
    if integrator != "RK4":
        return lam
    q = lam * timestep
    return np.log(1 + q + q ** 2 / 2 + q ** 3 / 6 + q ** 4 / 24) / timestep


def _damping_check(system, ref, cg, common, amplitude, threads) -> DampingCheck:
    """Start on each (viscous) complex mode and fit the decay of its modal coordinate."""
    cm = linear.complex_modes(ref.mass_matrix, ref.viscous_matrix, ref.stiffness_matrix)
    model = mjcf.build_model(system, damping=True, **common)
    psi = cm.vectors
    x0 = (amplitude * psi).real.T
    v0 = (amplitude * psi * cm.eigenvalues[None, :]).real.T
    duration = 4.0
    traj = simulate.run(model, cg, x0, v0, duration=duration, threads=threads)
    vec = ref.modes.vectors
    q = np.einsum("dm,de,bte->btm", vec, ref.mass_matrix, traj.x)
    zeta_mj = []
    for j in range(system.n_dof):
        fit = identify.fit_damped_sine(traj.time, q[j, :, j], f0=float(cm.damped_frequencies_hz[j]))
        zeta_mj.append(fit.damping_ratio)
    zeta_mj = np.array(zeta_mj)
    rel = np.abs(zeta_mj / cm.damping_ratios - 1)
    lam = integrator_eigenvalues(cm.eigenvalues, common["timestep"], common["integrator"])
    zeta_int = -lam.real / np.abs(lam)
    rel_int = np.abs(zeta_mj / zeta_int - 1)
    return DampingCheck(analytic_zeta=tuple(_floats(cm.damping_ratios)), mujoco_zeta=tuple(_floats(zeta_mj)),
                        rel_error=tuple(_floats(rel)), analytic_damped_hz=tuple(_floats(cm.damped_frequencies_hz)),
                        integrator_zeta=tuple(_floats(zeta_int)), integrator_rel_error=tuple(_floats(rel_int)),
                        tolerance=DAMPING_RTOL, passed=bool(np.all(rel_int <= DAMPING_RTOL)))
