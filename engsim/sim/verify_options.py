"""What one verification asks and what it holds to: :class:`VerifyOptions`, the tolerances and run lengths.

The checks themselves are :mod:`engsim.sim.verify` (the orchestration and the dynamic checks),
:mod:`engsim.sim.statics` (the statics check, with its own tolerances) and :mod:`engsim.sim.forced` (the
forced-response check); :func:`not_verified` says what a run of them leaves out for a given system.  Every
name here is re-exported by :mod:`engsim.sim.verify`.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from engsim.errors import OptionError
from engsim.model.system import EngineSystem
from engsim.sim.defaults import MOUNT_BACKENDS
from engsim.sim.integrator import INTEGRATORS, MAX_STEPS

__all__ = ["VerifyOptions", "not_verified", "LINEAR_RTOL", "WELD_LINEAR_RTOL", "MAC_MIN", "MAC_OFFDIAG_MAX",
           "DAMPING_RTOL", "ZETA_FLOOR", "LEAKAGE_MAX", "INTEGRATORS", "DEFAULT_AMPLITUDE", "SWEEP_FACTORS",
           "SWEEP_HARMONICS", "FD_EPS", "ERA_SAMPLE_S", "ERA_SAMPLES_PER_CYCLE", "ERA_ROWS", "ERA_LAG_CYCLES",
           "ERA_MAX_COLS", "MODE_CYCLES", "DAMPING_CYCLES", "MEASUREMENT_SHARE", "MAX_CYCLES", "SAMPLES_PER_CYCLE",
           "BLIND_CYCLES", "BLIND_BEATS", "BLIND_RETRIES", "MAX_VERIFY_STEPS"]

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
#: Most integration steps (over every run) one verification may take: the one limit of every MuJoCo run,
#: :data:`engsim.sim.integrator.MAX_STEPS` (about two minutes on the 2-core development machine, a thousand
#: times what the bundled example needs at the default timestep).  Larger requests are refused before any
#: run, naming the timestep that fits.
MAX_VERIFY_STEPS = MAX_STEPS


def _positive(name, value, *, integer=False):
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if ok and integer:
        ok = float(value) == int(value)
    if not (ok and np.isfinite(value) and value > 0):
        raise OptionError(f"verify option {name} must be a positive {'integer' if integer else 'number'}, "
                          f"got {value!r}")


@dataclass(frozen=True)
class VerifyOptions:
    """Every option of :func:`engsim.sim.verify.verify` (validated at construction).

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
            raise OptionError('the forced-response check runs on the tendon backend; drop mounts="weld"')
        if self.case is not None and (not isinstance(self.case, str) or not self.case):
            raise OptionError(f"verify option case must be a load case name, got {self.case!r}")
        if self.fit_tables is not None and self.fit_tables not in ("maxwell", "hydraulic"):
            raise OptionError(f"fit_tables must be maxwell or hydraulic, got {self.fit_tables!r}")
        if self.case is not None and (self.mounts != "tendon" or self.frf):
            raise OptionError(f"case={self.case!r} verifies the operating point on the tendon curve model; drop "
                              'mounts="weld" and frf=True')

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

