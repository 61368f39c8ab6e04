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

import copy
import dataclasses
import os
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

import mujoco

from engsim.analysis.solution import DEFAULT_STATIC_RATIO, solve
from engsim.errors import ModelError, OptionError, SimulationError
from engsim.model.system import DOF_NAMES, EngineSystem, LoadCase, Mount
from engsim.sim import identify, operating
from engsim.util.blas import one_blas_thread
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf
from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP, MOUNT_BACKENDS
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
#: Statics: MuJoCo's equilibrium under gravity (its settled run, polished by Newton on MuJoCo's own forces)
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
#: Damping ratio of each mode within 2 percent of the analytic one.
DAMPING_RTOL = 2e-2
#: ... of the analytic one, or of this damping ratio when the analytic one is
#: smaller (zero damping is a valid model: a relative error against zeta = 0
#: means nothing).  Below zeta = 1e-3 a mode loses less than 0.63 percent of
#: its amplitude per cycle, far less than any rubber mount (zeta 0.02 to
#: 0.1); the check then asks |zeta_MuJoCo - zeta_integrator| <= 2e-5, still
#: ten times the fitted runs' decay resolution (their bound, about
#: sqrt(12) r / (2 pi n), is 1e-6 for r = 1e-5 over n = 3 cycles) and above
#: the 1e-16 round-off of an undamped run.
ZETA_FLOOR = 1e-3
#: Per-mode runs: the other modal coordinates stay below this fraction.
LEAKAGE_MAX = 1e-3
#: omega_max * timestep limits beyond which the integrators diverge
#: (RK4: 2.83 on the imaginary axis; semi-implicit Euler: 2).
STABILITY_LIMIT = {"RK4": 2.8, "Euler": 2.0}
#: MuJoCo integrators a run may use.
INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")

#: Initial amplitude of the free-vibration runs: largest DOF = 0.1 mm or 0.1 mrad.
DEFAULT_AMPLITUDE = 1e-4
#: Sweep amplitudes, multiples of DEFAULT_AMPLITUDE (0.1 mm/mrad .. 0.3 m/rad),
#: a decade apart: the frequency shift of a weakly nonlinear mode grows as
#: the square of its amplitude (measured: 100x per decade on the bundled
#: example up to 10 mm), so the log-log interpolation of the 0.1 % and 1 %
#: crossings is exact where that law holds; the former eight amplitudes
#: (half a decade apart) moved the reported limits by at most 3 percent.
SWEEP_FACTORS = np.array([1.0, 10.0, 100.0, 1000.0, 3000.0])
#: The sweep's frequencies are fitted with the first three harmonics of the
#: mode (the nonlinear motion is periodic, not sinusoidal), every amplitude
#: over the same MODE_CYCLES periods: on the bundled example this reads the
#: deviations within 10 percent of 30-period fits wherever the motion stays
#: near its mode (up to about 10 mm / 0.1 rad); at the sweep's top, 0.3 rad,
#: some modes trade energy with others and a "frequency" then depends on the
#: record's length (the former fixed 2 s runs read 9 to 33 periods).
SWEEP_HARMONICS = 3
FD_EPS = 1e-6
#: Blind run: ERA samples every 5 ms (Nyquist 100 Hz) ...
ERA_SAMPLE_S = 5e-3
#: ... or faster, so that the highest mode has at least 2.5 samples per cycle
#: (0.8 of the Nyquist frequency, where ERA still separates modes cleanly).
ERA_SAMPLES_PER_CYCLE = 2.5
#: ERA's Hankel block rows (time lags), their span in cycles of the slowest mode (the lags are spread when 40
#: consecutive samples would span less: a 1 Hz mode beside a 300 Hz one), and its most columns per run.
ERA_ROWS = 40
ERA_LAG_CYCLES = 0.5
ERA_MAX_COLS = 1500

#: How long the free-vibration runs are, from the tolerances.  A run of a mode
#: (with its linearity sweep and its damping run, batched together) lasts
#: MODE_CYCLES periods of that mode (DAMPING_CYCLES of its damped period);
#: the sine fit bounds its own error from its residual r over n cycles
#: (:class:`engsim.sim.identify.SineFit`, about sqrt(12) r / (2 pi n)), and a
#: run whose bound exceeds MEASUREMENT_SHARE of its check's tolerance (rtol
#: for frequencies, DAMPING_RTOL * max(zeta, ZETA_FLOOR) for damping) is
#: continued to the length that brings the bound there, up to MAX_CYCLES.
#: On the bundled example r is about 1e-5, so three cycles bound the error
#: at 2e-6, 50 times inside rtol = 1e-3 (the fits of 2 s runs agreed with
#: those of 0.3 s ones to 3e-7).
MODE_CYCLES = 3.0
DAMPING_CYCLES = 3.0
#: Share of a check's tolerance that its measurement error may take.
MEASUREMENT_SHARE = 0.1
#: Longest a free-vibration run is continued to, in periods of its mode.
MAX_CYCLES = 100.0
#: Samples kept per period of the highest mode (decimation of the runs): the
#: sine fits need far fewer, and the leakage (the other modal coordinates'
#: largest excursion) is read within 1 - cos(pi / 10) = 5 percent of its peak.
SAMPLES_PER_CYCLE = 10
#: Blind run: at least BLIND_CYCLES periods of the lowest mode and BLIND_BEATS
#: beat periods 1 / (f_j+1 - f_j) of the two closest modes (ERA separates
#: modes once the record holds about one beat: on the bundled example 1 s
#: gives 3e-5, 2 s 2e-6 against rtol = 1e-3); when ERA does not find every
#: mode, or the blind check fails, the run is continued to twice its length,
#: up to BLIND_RETRIES times, before the result stands.
BLIND_CYCLES = 3.0
BLIND_BEATS = 1.5
BLIND_RETRIES = 2
#: Statics: the run lasts until every velocity is below STATIC_SETTLED; its
#: length is predicted from the slowest decay rate of the linear damped
#: static model and the run is continued, a quarter of that at a time, up to
#: STATIC_MAX_S of simulated time (the former fixed length was 4 s).
STATIC_MAX_S = 8.0
#: Most integration steps (over every run) one verification may take: about
#: two minutes on the 2-core development machine (RK4 steps of the bundled
#: example cost about 25 us each per core), a thousand times what the bundled
#: example needs at the default timestep.  Larger requests are refused before
#: any run, naming the timestep that fits.
MAX_VERIFY_STEPS = 5_000_000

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
    timestep : float or None, s; integrator : str or None -- MuJoCo options (None: RK4, or an ``mjcf``
        file's own).  None (default): 1 ms, or finer
        when the highest mode would have fewer than :data:`SAMPLES_PER_CYCLE` steps a cycle (a run is sampled
        at the step at best: a 300 Hz mode gets 0.33 ms); each mode is judged against its frequency as the
        integrator makes it (:func:`integrator_eigenvalues`), so the step sets the sampling, not the verdict
    amplitude : float, m or rad -- largest DOF of the per-mode initial states
    duration : float, s, or None -- length of every free-vibration run (per
        mode, sweep, blind, damping); None (default): sized from the
        tolerances (:data:`MODE_CYCLES`, :data:`BLIND_BEATS`, ...)
    ratio : float or None -- dynamic / static stiffness ratio of the statics check, as a command's
        ``--ratio``: it replaces the file's ``static_ratio`` but not a mount's own; None (default): the
        model's own (a mount's, else the file's, else ENGSIM's 1.4; :meth:`EngineSystem.static_ratios`)
    seed : int -- of the blind run's random initial state
    threads : int or None -- rollout threads (None: all cores)
    geometry : Geometry or None -- the engine's wireframe (visual only; not compared)
    frf : bool -- also run the forced-response check (tendon backend only)
    frf_excitation : str -- its load, ``torque:AXIS`` or ``force:AXIS[@POINT]`` on the engine
    fit_tables : {"maxwell", "hydraulic"} or None -- with ``frf`` on a model whose mounts have measured
        dynamic-stiffness tables: check the nearest fitted lumped model instead (tables are not
        time-domain models; without it the forced-response check is not completed)
    mjcf : str or path or None -- an existing MJCF file to check as it is instead of generating one
        (:mod:`engsim.sim.mjcf_file`; its timestep and integrator unless given)
    case : str or None -- a load case name: verify MuJoCo at that operating point instead
        (:func:`engsim.sim.case_check.verify_case`: equilibrium, linearization and free vibration
        about the loaded state, on the static curves; the result is a ``CaseVerifyResult``)
    """

    mounts: str = "tendon"
    rtol: float = 1e-3
    timestep: Optional[float] = None
    integrator: Optional[str] = None
    amplitude: float = DEFAULT_AMPLITUDE
    duration: Optional[float] = None
    ratio: Optional[float] = None
    seed: int = 0
    threads: Optional[int] = None
    geometry: object = field(default=None, compare=False, repr=False)
    frf: bool = False
    frf_excitation: str = "torque:crank"
    case: Optional[str] = None
    fit_tables: Optional[str] = None
    mjcf: Optional[str] = None

    def __post_init__(self):
        if self.mounts not in MOUNT_BACKENDS:
            raise OptionError(f"unknown mount backend {self.mounts!r}; choose one of {', '.join(MOUNT_BACKENDS)}")
        if self.mjcf is not None:
            if not isinstance(self.mjcf, (str, os.PathLike)):
                raise OptionError(f"verify option mjcf must be the path of an MJCF file, got {self.mjcf!r}")
            object.__setattr__(self, "mjcf", os.fspath(self.mjcf))
            if self.mounts != "tendon" or self.frf or self.case is not None:
                raise OptionError("an MJCF file is checked as engsim mjcf writes it (the tendon backend), by its free "
                                  "vibration, statics and damping: the mjcf option goes with neither the weld "
                                  "backend, nor the forced-response check, nor a load case")
        if self.integrator is not None and self.integrator not in INTEGRATORS:
            raise OptionError(f"unknown integrator {self.integrator!r}; choose one of {', '.join(INTEGRATORS)}")
        for name in ("rtol", "amplitude"):
            _positive(name, getattr(self, name))
        if self.timestep is not None:
            _positive("timestep", self.timestep)
        if self.ratio is not None:
            _positive("ratio", self.ratio)
        if self.duration is not None:
            _positive("duration", self.duration)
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
        if self.case is not None and (not isinstance(self.case, str) or not self.case):
            raise OptionError(f"verify option case must be a load case name, got {self.case!r}")
        if self.fit_tables is not None and self.fit_tables not in ("maxwell", "hydraulic"):
            raise OptionError(f"--fit-tables must be maxwell or hydraulic, got {self.fit_tables!r}")
        if self.case is not None and (self.mounts != "tendon" or self.frf):
            raise OptionError("--case verifies the operating point on the tendon curve model; drop --mounts weld "
                              "and --frf")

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


def not_verified(system: EngineSystem, opt: "VerifyOptions") -> tuple:
    """What the time-domain checks of this run do not cover for ``system``, one sentence each, so that a CI gate
    is not trusted beyond what it checks."""
    out = []
    structural = [m.name for m in system.mounts if any(v > 0 for v in m.structural)]
    if structural:
        out.append(f"structural (hysteretic) damping of {', '.join(structural)}: a frequency-domain model with no "
                   "time-domain counterpart; the damping check covers the viscous damping only")
    dynamic = [m.name for m in system.mounts if any(d is not None for d in m.dynamic)]
    if dynamic and not opt.frf:
        out.append(f"the frequency-dependent dynamic stiffness of {', '.join(dynamic)}: checked only by the "
                   "forced-response check (a sine dwell of the lumped models)")
    elif not opt.frf:
        out.append("the forced response (the forced-response check was not asked for)")
    out.append("the dynamic/static stiffness ratios: inputs, not properties MuJoCo can check (the statics run on "
               "rates / ratio, the modes on the dynamic rates)")
    if system.has_curves and opt.case is None:
        out.append("the mount curves away from the undeflected state (the modes are checked at 0.1 mm about it; "
                   "an operating point is checked with the case option)")
    if system.load_cases and opt.case is None:
        out.append(f"the load cases ({', '.join(c.name for c in system.load_cases)}): checked one at a time with "
                   "the case option")
    limited = [m.name for m in system.mounts if any(lim is not None for lim in m.limits)]
    if limited:
        out.append(f"the deflection limits of {', '.join(limited)}: reported by engsim static, not simulated")
    out.append("the quantities derived from M and K alone (torque roll axis, elastic axes, kinetic-energy "
               "shares): not simulated; the linearized check compares the M and K they come from")
    return tuple(out)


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


def check_timestep(omega_max: float, timestep: float, integrator: str) -> None:
    """OptionError (a bad option, exit 2) for a timestep beyond ``integrator``'s stability limit
    (with margin 0.9) at the highest angular frequency ``omega_max`` (rad/s); the message suggests one."""
    limit = STABILITY_LIMIT.get(integrator)
    if limit is not None and omega_max * timestep > 0.9 * limit:
        raise OptionError(
            f"--timestep: timestep {timestep:g} s is too large for the highest natural frequency "
            f"({omega_max / (2 * np.pi):.3g} Hz) with the {integrator} integrator (omega*h = {omega_max * timestep:.2f}, "
            f"stability limit {limit}); use at most {0.2 / omega_max:.2g} s")


_check_timestep = check_timestep


def _viscous_modes(system, what: str):
    """The viscous damped modes (M, C, K); overdamped modes make ``what`` impossible to complete."""
    from engsim.analysis import frf as frf_mod
    cm = frf_mod.damped_modes(system, "viscous")
    if cm.n_overdamped:
        rates = ", ".join(f"{r:.4g}" for r in cm.overdamped_rates)
        raise SimulationError(
            f"the {what} could not be completed: {cm.n_overdamped} of the {system.n_dof} modes are overdamped "
            f"(the viscous damping gives them real eigenvalues, decay rates {rates} 1/s), so they do not oscillate "
            "and there is no decay of an oscillation to fit; engsim frf lists the same modes. The model is valid: "
            "reduce the viscous damping to cross-validate it")
    return cm


def _steps_for(seconds, timestep, decimate=1) -> int:
    """Steps covering ``seconds``, rounded up to a multiple of ``decimate`` (at least one sample)."""
    n = max(int(np.ceil(seconds / timestep - 1e-9)), 1)
    return int(-(-n // decimate) * decimate)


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
            self.mode = [_steps_for(opt.duration, h, d)] * nd
            self.blind = _steps_for(opt.duration, h, d)
        else:
            self.mode = [_steps_for(max(MODE_CYCLES / f[j], DAMPING_CYCLES / fd[j]), h, d) for j in range(nd)]
            # the record resolves the closest pair of modes that are not in one cluster (a cluster is judged as a
            # subspace: its own beats need not be resolved)
            gaps = _gaps_outside_clusters(f, clusters)
            beat = BLIND_BEATS / float(gaps.min()) if gaps.size and gaps.min() > 0 else np.inf
            self.blind = _steps_for(max(BLIND_CYCLES / float(f[0]), min(beat, STATIC_MAX_S)), h, d)
        self.static = _steps_for(static_seconds, h, d)
        self.runs_per_mode = len(SWEEP_FACTORS) + (0 if undamped else 1)
        self.blind_runs = int(blind_runs)

    def steps(self) -> int:
        """Integration steps of the planned runs (without continuations)."""
        return int(sum(self.runs_per_mode * n for n in self.mode) + self.blind_runs * self.blind + self.static)


def _check_cost(steps, opt, what="the checks"):
    if steps > MAX_VERIFY_STEPS:
        fit = opt.timestep * steps / MAX_VERIFY_STEPS
        raise OptionError(f"--timestep {opt.timestep:g}: {what} would take {steps:,} integration steps, more than "
                          f"the limit of {MAX_VERIFY_STEPS:,} (MAX_VERIFY_STEPS, about two minutes); use "
                          f"--timestep {fit:.2g} or larger")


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
    opt = VerifyOptions.of(options, **kwargs)
    file_model = None
    if opt.mjcf is not None:  # the file's step and integrator unless given
        from engsim.sim.mjcf_file import load_file_model
        file_model = load_file_model(system, opt.mjcf, timestep=opt.timestep, integrator=opt.integrator)
        opt = dataclasses.replace(opt, timestep=file_model.timestep, integrator=file_model.integrator)
    if opt.integrator is None:
        opt = dataclasses.replace(opt, integrator=DEFAULT_INTEGRATOR)
    if opt.timestep is None:
        opt = dataclasses.replace(opt, timestep=auto_timestep(system, opt.ratio))
    with one_blas_thread():  # small matrices: one BLAS thread is the fastest, and never waits for a busy core
        if opt.case is not None:  # the operating point of a load case (issue 11)
            from engsim.sim.case_check import verify_case
            stages = {"analytic operating point": 0, "linearized model": 2, "free vibration about the loaded state": 3}

            def step(stage):
                if progress is not None:
                    progress(stages.get(stage, 1), 4, stage)

            result = verify_case(system, opt.case, opt, progress=step)
            if progress is not None:
                progress(4, 4, "done")
            return result
        return _verify(system, opt, progress, file_model)


def _verify(system, opt, progress, file_model=None):
    nd = system.n_dof
    stages = (_STAGES[0],) + tuple(f"mode {j + 1} of {nd}: free vibration, sweep and damping runs"
                                   for j in range(nd)) + _STAGES[1:] + (
        ("forced response",) if opt.frf else ())

    def report(i, sub=None):
        if progress is not None:
            stage = stages[i] if i < len(stages) else "done"
            progress(i, len(stages), stage if sub is None else f"{stage} {sub}")

    def steps_progress(i):
        return lambda done, total: report(i, f"{100 * done // total}%") if total > simulate.CHUNK_STEPS else None

    mounts, timestep, integrator, amplitude, threads = opt.mounts, opt.timestep, opt.integrator, opt.amplitude, opt.threads
    ref_system = system if mounts == "tendon" else isotropic_equivalent(system)
    ref = solve(ref_system, ratio=opt.ratio)
    truth = solve(system, ratio=opt.ratio) if mounts != "tendon" else ref
    cg = mjcf.reference_positions(system)
    _check_timestep(float(ref.modes.omega[-1]), timestep, integrator)
    cm = _viscous_modes(ref_system, "damping check")
    undamped = not np.any(ref.viscous_matrix)  # the damping runs would be the per-mode runs: reuse them
    common = dict(mounts=mounts, timestep=timestep, integrator=integrator, geometry=opt.geometry, visual=False)
    if file_model is None:  # the statics of the model itself, whatever the backend
        static_setup = _static_setup(system, opt.ratio, common)
    else:  # the file's own, when it has gravity
        static_setup = _file_static_setup(system, ref, file_model)
    static_model, static_seconds = static_setup.settle_model, static_setup.seconds
    clusters = mode_clusters(ref.frequencies_hz, opt.rtol)
    cluster_of = _cluster_of(nd, clusters)
    # one run from a random state excites one direction of each eigenspace: a cluster of m modes needs m runs
    blind_runs = max([len(c) for c in clusters] + [1])
    plan = _Plan(ref, cm, opt, static_seconds, undamped, clusters, blind_runs)
    frf_setup = None
    dwell = opt.frf and system.has_dynamic  # issue 12: the sine dwell of the lumped mount models
    if dwell:
        from engsim.sim import hydro
        hydro.check_dwell_possible(system, opt.fit_tables)  # tables without --fit-tables: before any run
    elif opt.frf:
        frf_setup = _frf_setup(system, opt.frf_excitation, timestep, integrator, DEFAULT_AMPLITUDE, 8)
    _check_cost(plan.steps() + (frf_setup.steps if frf_setup else 0), opt)
    failures = []

    # 1. linearized
    report(0)
    model = mjcf.build_model(system, damping=False, **common) if file_model is None else file_model.undamped
    m_mj, k_mj = linearize(model, cg)
    tol_lin = LINEAR_RTOL if mounts == "tendon" else WELD_LINEAR_RTOL
    m_err, k_err = _rel(m_mj, ref.mass_matrix), _rel(k_mj, ref.stiffness_matrix)
    lin = LinearizedCheck(mass_rel_error=m_err, stiffness_rel_error=k_err, tolerance=tol_lin,
                          passed=bool(m_err <= tol_lin and k_err <= tol_lin))
    if not lin.passed:
        failures.append("linearized M/K differ from the analytic model")
    if file_model is not None:
        damped_model = model if undamped else file_model.dynamic
    else:
        damped_model = model if undamped else mjcf.build_model(system, damping=True, **common)

    vec = ref.modes.vectors  # mass-normalized
    largest = ref.shapes("largest")
    freqs = ref.frequencies_hz
    # each mode as the integrator makes it: the frequency a per-mode run rings at (Im) and the one ERA
    # identifies (|lambda|); the judged references, whatever the step (the error is exactly RK4's own)
    lam_undamped = integrator_eigenvalues(1j * ref.modes.omega, timestep, integrator)
    run_hz, blind_ref_hz = lam_undamped.imag / (2 * np.pi), np.abs(lam_undamped) / (2 * np.pi)
    mass = ref.mass_matrix
    lam_int = integrator_eigenvalues(cm.eigenvalues, timestep, integrator)
    zeta_int = -lam_int.real / np.abs(lam_int)
    nsw = len(SWEEP_FACTORS) - 1
    mode_hz, leak = np.empty(nd), np.empty(nd)
    zeta_mj = np.empty(nd)
    lin_modes = []
    with simulate.pool(threads) as runner:
        # 2a. per mode: its run, its sweep and its damping run, in one batched call
        for j in range(nd):
            report(1 + j)
            x0 = [f * amplitude * largest[:, j] for f in SWEEP_FACTORS]  # the mode's run, then its sweep
            v0 = [np.zeros(nd)] * len(x0)
            models = [model] * len(x0)
            if not undamped:
                x0.append((amplitude * cm.vectors[:, j]).real)
                v0.append((amplitude * cm.vectors[:, j] * cm.eigenvalues[j]).real)
                models.append(damped_model)
            traj = simulate.run(models, cg, np.array(x0), np.array(v0), nstep=plan.mode[j], decimate=plan.decimate,
                                threads=threads, pool=runner, progress=steps_progress(1 + j))
            q_all = _modal(vec, mass, traj.x)
            t = traj.time
            sweep_hz = [identify.fit_damped_sine(t, q_all[i, :, j], f0=freqs[j], damped=False,
                                                 harmonics=SWEEP_HARMONICS).freq_hz for i in range(nsw + 1)]
            rows = [0] if undamped else [0, len(x0) - 1]  # the mode's run and its damping run
            q = q_all[rows]
            last_x, last_v = traj.x[rows, -1], traj.v[rows, -1]
            for attempt in range(2):  # fit; once more after a continuation when the fits' bounds ask for it
                fit = identify.fit_damped_sine(t, q[0, :, j], f0=freqs[j], damped=False)
                # the damping run starts on complex mode j; in a cluster it may lie along any of the cluster's
                # undamped coordinates (any basis of the eigenspace), so the dominant one is fitted
                jd = j
                if cluster_of[j] >= 0:
                    members = list(clusters[cluster_of[j]])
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
                extra = _steps_for(cycles / freqs[j], timestep, plan.decimate) - len(t) * plan.decimate
                if extra <= 0:
                    break
                _check_cost(plan.steps() + extra * len(rows), opt, f"the runs of mode {j + 1} (continued)")
                more = simulate.run([models[r] for r in rows], cg, last_x, last_v, nstep=extra,
                                    decimate=plan.decimate, threads=threads, pool=runner,
                                    progress=steps_progress(1 + j))
                t = np.concatenate([t, t[-1] + more.time])
                q = np.concatenate([q, _modal(vec, mass, more.x)], axis=1)
                last_x, last_v = more.x[:, -1], more.v[:, -1]
            mode_hz[j] = fit.freq_hz
            zeta_mj[j] = dfit.damping_ratio
            # leakage into the modes outside this mode's cluster (within it, any basis is the mode), extrapolated
            # to zero amplitude from the runs at 1x and 10x: a model difference leaks the same share at every
            # amplitude, the mounts' geometric nonlinearity a share that grows with it (a quadratic force's
            # mean pushes a soft mode aside: 1e-3 at 0.1 mm in a 90 Hz mode beside a 1 Hz one)
            same = list(clusters[cluster_of[j]]) if cluster_of[j] >= 0 else [j]

            def share(qq):
                others = np.delete(np.abs(qq).max(axis=0), same)
                return float(others.max() / np.abs(qq[:, j]).max()) if others.size else 0.0
            l1, l10 = share(q_all[0]), share(q_all[1])
            ratio10 = SWEEP_FACTORS[1] / SWEEP_FACTORS[0]
            leak[j] = max(0.0, l1 - (l10 - l1) / (ratio10 - 1.0))
            # the linearity sweep: frequency shift of the larger amplitudes over the same length of run
            dev = np.abs(np.array(sweep_hz) / sweep_hz[0] - 1)
            amps = SWEEP_FACTORS * amplitude
            lin_modes.append(LinearityMode(max_tested=_amp_units(amps[-1], largest[:, j]),
                                           limit_0p1=_crossing(amps, dev, 1e-3, largest[:, j]),
                                           limit_1=_crossing(amps, dev, 1e-2, largest[:, j]),
                                           deviation=tuple(_floats(dev)), amplitudes=tuple(_floats(amps))))

        # 2b. the blind runs (one from a random state, or one per mode of the largest cluster)
        report(1 + nd)
        # random states that excite every mode: each run a random combination of the analytic modes with random
        # signs and sizes of 0.5 to 1 times the amplitude (a plain random state can leave a mode so weak that
        # the mounts' nonlinearity at the others' amplitude drowns it); ERA is told nothing of the shapes
        rng = np.random.default_rng(opt.seed)
        weights = rng.choice([-1.0, 1.0], size=(blind_runs, nd)) * rng.uniform(0.5, 1.0, size=(blind_runs, nd))
        generic = amplitude * weights @ largest.T
        traj = simulate.run([model] * blind_runs, cg, generic, np.zeros_like(generic), nstep=plan.blind,
                            decimate=plan.decimate, threads=threads, pool=runner, progress=steps_progress(1 + nd))
        blind_x, blind_v = traj.x, traj.v[:, -1]  # (runs, samples, 6n); the velocities where the record ends

        # 3. the statics: the curve model under gravity (or the file as it is), damped, from the undeflected
        # pose until settled; a file without gravity has none to check
        static_x = static_v = None
        if static_model is not None:
            traj = simulate.run(static_model, cg, np.zeros((1, nd)), nstep=plan.static, decimate=plan.static,
                                threads=threads, pool=runner)
            static_x, static_v, static_t = traj.x[0, -1], traj.v[0, -1], plan.static * timestep
            chunk = _steps_for(max(0.25 * static_seconds, 0.1), timestep, plan.decimate)
            while float(np.abs(static_v).max()) >= STATIC_SETTLED and static_t < STATIC_MAX_S:
                n_more = min(chunk, _steps_for(STATIC_MAX_S - static_t, timestep, plan.decimate))
                more = simulate.run(static_model, cg, static_x[None], static_v[None], nstep=n_more,
                                    decimate=n_more, threads=threads, pool=runner)
                static_x, static_v, static_t = more.x[0, -1], more.v[0, -1], static_t + n_more * timestep
        if file_model is None:
            static = _static_result(system, truth, opt.ratio, static_x, static_v, static_setup)
        else:
            static = _file_static_result(system, truth, static_x, static_v, static_setup, file_model)
        if not static.passed:
            failures.append("statics")

        # blind: ERA on the generic runs, decimated to 5 ms (Nyquist 100 Hz) or finer for stiff systems; the
        # equilibrium is x = 0 by construction, so no mean is removed (the mean of a finite record of
        # sinusoids is not their offset and would bias ERA)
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
            unresolved = blind_clusters(freqs, clusters, BLIND_BEATS / record_s)
            blind = (_blind_result(er, ref, largest, opt.rtol, unresolved, blind_runs, blind_ref_hz)
                     if er is not None and len(er.freq_hz) == nd else None)
            # a longer record helps ERA, not a model that is off: retry when ERA missed modes, mixed them,
            # or misses a mode whose own run meets the tolerance
            own_ok = np.abs(mode_hz / run_hz - 1) <= opt.rtol
            if blind is not None and blind[0].passed and not np.any(own_ok & ~blind[-1]):
                break
            if opt.duration is not None or attempt == BLIND_RETRIES:
                break
            n_more = blind_x.shape[1] * plan.decimate  # double the record
            _check_cost(plan.steps() + n_more * blind_runs, opt, "the blind run (continued)")
            more = simulate.run([model] * blind_runs, cg, blind_last, blind_v, nstep=n_more, decimate=plan.decimate,
                                threads=threads, pool=runner, progress=steps_progress(1 + nd))
            blind_x = np.concatenate([blind_x, more.x], axis=1)
            blind_last, blind_v = more.x[:, -1], more.v[:, -1]
        if blind is None:
            gaps = _gaps_outside_clusters(freqs, clusters)
            gap = float(gaps.min()) if gaps.size else float("nan")
            raise SimulationError(
                f"the blind identification could not be completed: ERA found {len(er.freq_hz) if er else 0} modes "
                f"instead of {nd} in {blind_x.shape[1] * plan.decimate * timestep:.3g} s of {blind_runs} run(s) from "
                f"random states (the two closest analytic modes outside a cluster are {gap:.3g} Hz apart); the "
                "per-mode runs are not affected. Try another --timestep")

        report(2 + nd)
        blind, inv, paired_mac, mac_u, _ = blind
        if not blind.passed:
            failures.append("blind identification: off-diagonal MAC too large")

        modes = []
        dominant = ref.dominant_dof
        for j in range(nd):
            i = inv[j]
            rel = float(mode_hz[j] / run_hz[j] - 1)
            brel = float(er.freq_hz[i] / blind_ref_hz[j] - 1)
            ok = (abs(rel) <= opt.rtol and abs(brel) <= opt.rtol and paired_mac[j] >= MAC_MIN
                  and leak[j] <= LEAKAGE_MAX)
            modes.append(ModeCheck(mode=j + 1, analytic_hz=float(freqs[j]), mujoco_hz=float(mode_hz[j]), rel_error=rel,
                                   leakage=float(leak[j]), blind_hz=float(er.freq_hz[i]), blind_rel_error=brel,
                                   mac=float(paired_mac[j]), mac_unweighted=float(mac_u[i, j]), passed=bool(ok),
                                   dominant_dof=dominant[j][0], dominant_ke_percent=float(dominant[j][1]),
                                   cluster=int(cluster_of[j]) if cluster_of[j] >= 0 else None,
                                   integrator_hz=float(run_hz[j]),
                                   continuous_rel_error=float(mode_hz[j] / freqs[j] - 1)))
            if not ok:
                failures.append(f"mode {j + 1}")

        # 4. damping: the fitted decay against what the integrator makes of the analytic modes
        damping = _damping_result(cm, zeta_mj, zeta_int)
        if not damping.passed:
            failures.append("damping")

        frf_result = None
        if opt.frf:
            report(3 + nd)
            if dwell:
                frf_result = hydro.dwell_check(system, excitation=opt.frf_excitation, timestep=timestep,
                                               integrator=integrator, threads=threads, fit_tables=opt.fit_tables,
                                               progress=steps_progress(3 + nd))
            else:
                frf_result = _frf_run(frf_setup, threads=threads, pool=runner, progress=steps_progress(3 + nd))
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
                        passed=not failures, clusters=clusters,
                        scene=file_model.extras if file_model is not None else (),
                        unverified=not_verified(system, opt) + (
                            ("the statics: the file has no gravity",) if not static.verified else ()))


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


class _FrfSetup:
    """Everything the forced-response runs need, computed (and their cost checked) before any run."""


def _frf_setup(system, excitation, timestep, integrator, amplitude, cycles) -> _FrfSetup:
    from engsim.analysis import frf as frf_mod
    exc = frf_mod.parse_excitation(excitation, system)
    nd = system.n_dof
    load = _full_vector(exc.vector, nd)
    cm = _viscous_modes(system, "forced-response check")
    _check_timestep(float(np.abs(cm.eigenvalues).max()), timestep, integrator)
    try:
        peaks = frf_mod.frequency_response(system, exc, cm.damped_frequencies_hz, damping="viscous").cg
    except ModelError as err:  # an undamped mode: its resonant response is unbounded
        raise SimulationError("the forced-response check could not be completed: it needs viscous damping in every "
                              f"mode, and the response at a damped frequency is unbounded ({err.message})") from None
    mode = int(np.argmax(np.abs(peaks).max(axis=1)))
    if not cm.damping_ratios[mode] >= ZETA_FLOOR:
        raise SimulationError(
            f"the forced-response check could not be completed: it needs viscous damping in the mode the load "
            f"excites most (mode {mode + 1}, damping ratio {float(cm.damping_ratios[mode]):.2g}, below ZETA_FLOOR = "
            f"{ZETA_FLOOR:g}): at its resonance the response is unbounded and its free vibration, at the same "
            "frequency, cannot be told from the forced one")
    f_r = float(cm.damped_frequencies_hz[mode])
    freqs = np.array([0.7 * f_r, f_r, 1.4 * f_r])
    nstep = int(np.ceil(cycles / freqs.min() / timestep))
    need = simulate.trajectory_bytes(3, nstep, nd) + 8 * 3 * nstep * nd  # + the wrench of every step
    if need > simulate.MAX_TRAJECTORY_BYTES or 3 * nstep > MAX_VERIFY_STEPS:
        raise OptionError(
            f"--frf: the forced-response runs would take 3 x {nstep:,} steps ({cycles} cycles at "
            f"{freqs.min():.3g} Hz, 0.7 times the damped frequency of mode {mode + 1}, which the load excites most) "
            f"and {need / 1024 ** 3:.3g} GiB, more than the limits of {MAX_VERIFY_STEPS:,} steps (MAX_VERIFY_STEPS) "
            f"and {simulate.MAX_TRAJECTORY_BYTES / 1024 ** 3:g} GiB (MAX_TRAJECTORY_BYTES); the mode is heavily "
            f"damped (zeta {float(cm.damping_ratios[mode]):.3g}): drop --frf or use a larger --timestep")
    resp = frf_mod.frequency_response(system, exc, freqs, damping="viscous").cg  # (3, 6n): every body
    if resp.shape != (3, nd):
        raise SimulationError(f"the analytic forced response has {resp.shape[1]} DOF, the system {nd}")
    out = _FrfSetup()
    out.__dict__.update(system=system, exc=exc, load=load, cm=cm, mode=mode, freqs=freqs, nstep=nstep, resp=resp,
                        amplitude=amplitude, timestep=timestep, integrator=integrator, steps=3 * nstep)
    return out


def frf_check(system: EngineSystem, *, excitation: str = "torque:crank", timestep: float = DEFAULT_TIMESTEP,
              integrator: str = DEFAULT_INTEGRATOR, amplitude: float = DEFAULT_AMPLITUDE,
              cycles: int = 8, threads: int | None = None) -> FrfCheck:
    """Harmonic forced MuJoCo runs (tendon backend, viscous damping only) vs the analytic FRF.

    At 0.7, 1.0 and 1.4 times the damped frequency of the mode that dominates
    the response to ``excitation`` (the engine is excited unless the text names
    another body), the load
    ``A F cos(w t)`` is applied through ``xfrc_applied`` (sampled at each
    step's midpoint, which keeps the zero-order hold second-order accurate),
    for ``cycles`` periods of the lowest of the three.
    Runs start on the analytic steady state
    (:func:`engsim.analysis.frf.frequency_response`, every body); the complex
    amplitude of every DOF at ``w`` is fitted together with the 6n damped free
    modes (any transient), and the dominant DOF's amplitude and phase are
    compared with the analytic ones.

    Raises
    ------
    OptionError
        A timestep beyond the stability limit, or runs beyond
        :data:`MAX_VERIFY_STEPS` / :data:`engsim.sim.rollout.MAX_TRAJECTORY_BYTES`
        (a heavily damped resonance: its damped frequency, and so the load's,
        tends to zero).
    SimulationError
        Overdamped modes (no damped frequency), or a run that diverges.
    """
    with one_blas_thread():
        setup = _frf_setup(system, excitation, timestep, integrator, amplitude, cycles)
        return _frf_run(setup, threads=threads)


def _frf_run(setup, *, threads=None, pool=None, progress=None) -> FrfCheck:
    system, nd, timestep = setup.system, setup.system.n_dof, setup.timestep
    freqs, resp, nstep = setup.freqs, setup.resp, setup.nstep
    omega = 2 * np.pi * freqs
    scale = setup.amplitude / np.abs(resp).max(axis=1)  # load amplitudes: largest DOF = amplitude
    model = mjcf.build_model(system, damping=True, timestep=timestep, integrator=setup.integrator, visual=False)
    t_mid = (np.arange(nstep) + 0.5) * timestep
    wrench = scale[:, None, None] * np.cos(omega[:, None] * t_mid[None, :])[..., None] * setup.load[None, None, :]
    x0 = (scale[:, None] * resp).real
    v0 = (scale[:, None] * 1j * omega[:, None] * resp).real
    traj = simulate.run(model, mjcf.reference_positions(system), x0, v0, nstep=nstep, threads=threads,
                        wrench=wrench, pool=pool, progress=progress)
    names = DOF_NAMES if system.n_bodies == 1 else system.dof_names
    rows = []
    for i in range(3):
        t = traj.time
        cols = [np.cos(omega[i] * t), np.sin(omega[i] * t)]
        for lam in setup.cm.eigenvalues:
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
    return FrfCheck(excitation=setup.exc.label, resonance_mode=setup.mode + 1, points=tuple(rows),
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


#: The load case of the statics check: the weight of every body, nothing else.
GRAVITY_CASE = LoadCase(name="gravity", gravity=True)


@dataclass(frozen=True)
class _StaticSetup:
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


def _static_setup(system, ratio, common) -> _StaticSetup:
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
    return _StaticSetup(op=op, settle_model=settle_model, model=model, seconds=float(min(seconds, STATIC_MAX_S)))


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
    from engsim.sim.curves import ANCHOR_LENGTH
    out = 0.0
    for m in op.mounts:
        k = np.abs(np.asarray(m.tangent_rates, float))
        k = k[k > 0]
        if k.size:
            u = float(np.linalg.norm(m.deflection))
            out = max(out, float(k.max() / k.min()) * u ** 2 / (2 * ANCHOR_LENGTH ** 2))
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


def _static_result(system, ref, ratio, settled_x, final_v, setup: _StaticSetup) -> StaticCheck:
    """The settled state (6n,) and MuJoCo's polished equilibrium vs the analytic one, every body."""
    nb = system.n_bodies
    q_settled = _settled_qpos(system, settled_x)
    q_star = operating.solve_equilibrium(setup.model, system, None, q_settled)[0]
    q0 = setup.model.qpos0
    mj = operating.spatial_difference(q_star, q0, nb)
    settled = operating.spatial_difference(q_settled, q0, nb)
    exact = np.asarray(setup.op.displacement, float)
    linear_x = np.asarray(ref.static.x, float)
    tolerance = max(STATIC_RTOL, STATIC_PAIR_MARGIN * _pair_error_bound(setup.op))
    bodies = _static_bodies(system, exact, mj, settled, linear_x, exact, tolerance=tolerance)
    speed = float(np.abs(final_v).max())
    ratios = system.static_ratios(override=ratio)
    common = float(ratio) if ratio is not None else (
        system.static_ratio if system.static_ratio is not None else DEFAULT_STATIC_RATIO)
    return StaticCheck(ratio=common, bodies=bodies, final_speed=speed, tolerance=tolerance,
                       reference="finite-rotation equilibrium under gravity (engsim static's Newton solver)",
                       passed=bool(all(b.passed for b in bodies) and speed < STATIC_SETTLED),
                       mount_ratios=tuple(_floats(ratios)))


def _file_static_setup(system, ref, file_model) -> _StaticSetup:
    """The statics of an MJCF file checked as it is: its own model with gravity, extra joint damping for the
    settle run (about critical for the slowest mode; no equilibrium moves), or nothing when it has no gravity."""
    if file_model.statics is None:
        return _StaticSetup(op=None, settle_model=None, model=None, seconds=0.0)
    w1 = float(ref.modes.omega[0])
    extra = operating.settle_damping(system, w1)
    settle = copy.deepcopy(file_model.statics)
    settle.dof_damping[:] = np.asarray(settle.dof_damping) + np.asarray(extra)
    seconds = min(np.log(1e6) / max(w1, 1e-6) * 2.0, STATIC_MAX_S)
    return _StaticSetup(op=None, settle_model=settle, model=file_model.statics, seconds=float(seconds))


def _file_static_result(system, ref, settled_x, final_v, setup: _StaticSetup, file_model) -> StaticCheck:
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


def _static_check(system, ref, ratio, common, threads) -> StaticCheck:
    """The statics check alone: gravity on, static curves, damped run from the undeflected pose until
    settled, polished by Newton on MuJoCo's forces (as :func:`verify` runs it after the blind runs)."""
    setup = _static_setup(system, ratio, common)
    model = setup.settle_model
    h = model.opt.timestep
    cg = mjcf.reference_positions(system)
    n = _steps_for(setup.seconds, h)
    traj = simulate.run(model, cg, np.zeros((1, system.n_dof)), nstep=n, decimate=n, threads=threads)
    x, v, t = traj.x[0, -1], traj.v[0, -1], n * h
    while float(np.abs(v).max()) >= STATIC_SETTLED and t < STATIC_MAX_S:
        n = _steps_for(min(max(0.25 * setup.seconds, 0.1), STATIC_MAX_S - t), h)
        more = simulate.run(model, cg, x[None], v[None], nstep=n, decimate=n, threads=threads)
        x, v, t = more.x[0, -1], more.v[0, -1], t + n * h
    return _static_result(system, ref, ratio, x, v, setup)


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
