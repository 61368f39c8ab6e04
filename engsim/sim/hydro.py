"""The sine-dwell check of frequency-dependent mounts in MuJoCo (issue 12).

The lumped models themselves (hydraulic and Maxwell axes, built exactly, element by element, their layout,
linearization and forces) are :mod:`engsim.sim.lumped`; their names are re-exported here.  Tables
(:class:`~engsim.model.system.StiffnessTable`) have no time-domain model: :func:`dwell_check` refuses them
unless the caller fits a lumped model first (``fit_tables``).

The sine dwell (``engsim verify --frf`` on a model with lumped axes)
--------------------------------------------------------------------
:func:`dwell_check`: at :data:`DWELL_POINTS` frequencies log-spaced over [1/:data:`DWELL_SPAN`,
:data:`DWELL_SPAN`] times the loss-angle peak(s) of the lumped axes, the engine is loaded with
``A F cos(w t)`` (``excitation``), every run starting on the analytic steady state of the enlarged system
(bodies and internal DOFs).  The complex amplitude at ``w`` of each mount's force on the base (each local
component) and of each lumped axis's deflection and carried-side force is fitted together with every damped
free mode of the enlarged system (any transient).  Each mount's transmitted force must match the analytic
``k*(f)`` response within :data:`DWELL_AMPLITUDE_RTOL` and :data:`DWELL_PHASE_TOL_DEG`; each lumped axis's
loss-angle peak frequency, from a rational fit (of the model's order) through the dwell points' measured
``k*``, within :data:`PEAK_RTOL` of the analytic one.  An axis on a mount whose base is a body is built and
run alike; its internal mass follows the absolute motion, so its force over its deflection is not ``k*(f)``:
its peak is reported unjudged, and its transmitted forces are judged like every mount's (the analytic side's
two-port handles the moving base exactly).
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

import mujoco
from mujoco import rollout as _rollout

from engsim.analysis import linear
from engsim.errors import OptionError, SimulationError
from engsim.model.system import AXIS_NAMES as MODEL_AXIS_NAMES, GROUND, HydraulicMount, MaxwellMount, StiffnessTable
from engsim.model.system import EngineSystem
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf
from engsim.sim.integrator import MAX_STEPS, beyond_stability
from engsim.sim.lumped import (BAND_HZ, MAXWELL_NODE_EFFECT, TAGS, EnlargedLayout, ForceIndex, LumpedAxis,
                               add_lumped_axis, enlarged_matrices, internal_dofs, linearize_enlarged,
                               lumped_axes, lumped_eigenvalues, maxwell_node_mass, mount_forces, node_effect,
                               table_axes)

__all__ = ["LumpedAxis", "lumped_axes", "table_axes", "maxwell_node_mass", "node_effect", "add_lumped_axis",
           "internal_dofs", "linearize_enlarged", "enlarged_reference", "mount_forces", "DwellPoint", "PeakFit",
           "DwellCheck", "dwell_check", "check_dwell_possible", "dwell_frequencies", "loss_angle_peak",
           "fit_rational", "rational_peak", "lumped_eigenvalues", "MAXWELL_NODE_EFFECT", "BAND_HZ", "DWELL_POINTS",
           "DWELL_SPAN", "DWELL_AMPLITUDE_RTOL", "DWELL_PHASE_TOL_DEG", "PEAK_RTOL", "DWELL_CYCLES", "DWELL_MIN_S",
           "DWELL_MAX_S", "SAMPLES_PER_PERIOD", "FORCE_FLOOR", "TAGS", "RigPoint", "RigCheck", "decoupler_rig",
           "RIG_RTOL"]

#: The dwell builds its Maxwell nodes for the band it checks: up to this factor times its highest frequency.
DWELL_BAND_FACTOR = 1.25
#: Number of dwell frequencies (the issue asks at least 10).
DWELL_POINTS = 12
#: The dwell frequencies span [f_peak / DWELL_SPAN, f_peak * DWELL_SPAN] around the loss-angle peaks: the
#: rise to and fall from the peak (the loss angle of the bundled hydromount falls to half its peak within it).
DWELL_SPAN = 2.0
#: Transmitted force: amplitude within 1 percent and phase within 1 degree of the analytic k*(f) response.
DWELL_AMPLITUDE_RTOL = 1e-2
DWELL_PHASE_TOL_DEG = 1.0
#: Loss-angle peak frequency from the fit through the dwell points within 1 percent of the analytic one.
PEAK_RTOL = 1e-2
#: A force component is judged when its amplitude is at least this fraction of the largest transmitted force
#: component at that frequency (a component 1000 times smaller carries no information on the mount model:
#: its relative error is that of the kinematics' second-order terms); smaller ones are reported only.
FORCE_FLOOR = 1e-3
#: Dwell length: at least DWELL_CYCLES periods of the load and DWELL_MIN_S, continued (doubling) while the
#: fitted amplitudes' error bound exceeds a tenth of the tolerance, up to DWELL_MAX_S.
DWELL_CYCLES = 6.0
DWELL_MIN_S = 0.5
DWELL_MAX_S = 8.0
#: Share of the tolerance the fit's own error bound may take (as verify's MEASUREMENT_SHARE).
MEASUREMENT_SHARE = 0.1
#: MuJoCo's implicit integrators (which a stiff Maxwell node needs) are first order: the steady state lags by
#: about w h / 2 (measured on the bundled example's fitted Maxwell node: 0.34 deg at 37.6 Hz and 50 us, against
#: w h / 2 = 0.34 deg); the dwell step is sized so that this lag is a quarter of the phase tolerance.
IMPLICIT_PHASE_SHARE = 0.25
#: Samples kept per period of the highest frequency the fit resolves.
SAMPLES_PER_PERIOD = 24


def enlarged_reference(system: EngineSystem, load, f_hz, *, band_hz: float = BAND_HZ):
    """The analytic response to ``load`` (6n,) at ``f_hz`` (nf,), and MuJoCo's start states.

    Returns ``(start, forces, deflection, carried)``: ``start`` (nf, 6n + n_lumped) complex, the steady state
    of the enlarged system as MuJoCo builds it (:func:`engsim.sim.lumped.enlarged_matrices`: with its Maxwell node masses), to
    start the runs on; ``forces`` (nf, m, 3) complex, each mount's force on its base in its local axes, from the
    analytic forced response with every axis's ``k*(f)``
    (:func:`engsim.analysis.dynamic_stiffness.direct_response`, viscous damping on the other axes): the
    reference of the check; ``deflection`` and ``carried`` (nf, n_lumped): each lumped axis's deflection and
    the force on its carried side, ``k*(f)`` times it (a mount on ground)."""
    from engsim.analysis import dynamic_stiffness as ds
    f = np.atleast_1d(np.asarray(f_hz, float))
    load = np.asarray(load, float)
    x, forces = ds.direct_response(system, load, f, "viscous")
    rot = np.array([m.rotation for m in system.mounts])  # columns P, Q, R
    f_loc = np.einsum("nji,fnj->fni", rot, forces)
    local = np.einsum("mji,mjk->mik", rot, linear.mount_transform(system))  # DOF -> local deflections
    u = np.einsum("mia,fa->fmi", local, x)
    axes = lumped_axes(system)
    defl = np.stack([u[:, a.mount, a.axis] for a in axes], axis=1) if axes else np.zeros((len(f), 0))
    carried = np.stack([a.model.complex_stiffness(f) * defl[:, q] for q, a in enumerate(axes)], axis=1) \
        if axes else np.zeros((len(f), 0))
    m, c, k = enlarged_matrices(system, band_hz=band_hz)
    rhs = np.zeros(len(m), complex)
    rhs[:len(load)] = load
    start = np.array([np.linalg.solve(k + 2j * np.pi * fi * c - (2 * np.pi * fi) ** 2 * m, rhs) for fi in f])
    return start, f_loc, defl, carried


def loss_angle_peak(stiffness: Callable, f_lo: float, f_hi: float) -> float:
    """Hz: the loss-angle peak of ``stiffness(f)`` on [f_lo, f_hi]: the largest interior local maximum of
    ``arg k*(f)`` (a log grid, then a bounded refinement), so that the rise towards 90 degrees of a main rubber
    damper ``i w c_r`` at very high frequency is not taken for the peak; an end when there is no interior one."""
    from scipy.optimize import minimize_scalar
    grid = np.geomspace(f_lo, f_hi, 4001)
    ang = np.angle(stiffness(grid))
    inner = np.flatnonzero((ang[1:-1] > ang[:-2]) & (ang[1:-1] >= ang[2:])) + 1  # interior local maxima
    if inner.size == 0:  # monotonic: the largest lies at an end
        return float(grid[int(np.argmax(ang))])
    i = int(inner[np.argmax(ang[inner])])
    res = minimize_scalar(lambda lf: -float(np.angle(stiffness(np.exp(lf)))),
                          bounds=(np.log(grid[i - 1]), np.log(grid[i + 1])), method="bounded",
                          options={"xatol": 1e-12})
    return float(np.exp(res.x))


def fit_rational(f_hz, k, order: int):
    """Least-squares rational fit ``k(s) = N(s) / D(s)``, ``D`` monic of degree ``order``, ``N`` of degree
    ``order + 1``, ``s = i w / w0`` (``w0`` the points' geometric-mean angular frequency), to the complex
    points ``k`` (n,) at ``f_hz``: Levy's linearized problem, then three Sanathanan-Koerner reweightings (the
    true model is a rational function of this order, so exact data are fitted exactly).  Returns
    ``(numerator, denominator, w0)``, coefficients lowest power first."""
    f = np.asarray(f_hz, float)
    k = np.asarray(k, complex)
    w0 = float(np.exp(np.mean(np.log(2 * np.pi * f))))
    s = 1j * 2 * np.pi * f / w0
    scale = float(np.max(np.abs(k)))
    kk = k / scale
    nb, na = order + 2, order
    weight = np.ones(len(f))
    for _ in range(4):
        # N(s) - k (a_0 + ... + a_{p-1} s^{p-1}) = k s^p
        a = np.column_stack([s ** i for i in range(nb)] + [-kk * s ** i for i in range(na)]) / weight[:, None]
        rhs = kk * s ** na / weight
        ar = np.concatenate([a.real, a.imag])
        br = np.concatenate([rhs.real, rhs.imag])
        coef, *_ = np.linalg.lstsq(ar, br, rcond=None)
        den = np.concatenate([coef[nb:], [1.0]])
        weight = np.abs(np.polyval(den[::-1], s))
    return coef[:nb] * scale, den, w0


def rational_peak(fit, f_lo: float, f_hi: float) -> float:
    """Hz: the loss-angle peak of a :func:`fit_rational` result on [f_lo, f_hi] (:func:`loss_angle_peak`)."""
    num, den, w0 = fit

    def k(f):
        s = 1j * 2 * np.pi * np.asarray(f, float) / w0
        return np.polyval(num[::-1], s) / np.polyval(den[::-1], s)

    return loss_angle_peak(k, f_lo, f_hi)


def dwell_frequencies(system: EngineSystem, n: int = DWELL_POINTS) -> tuple:
    """``(frequencies (n,), peaks (n_lumped,))`` Hz: the dwell points, log-spaced over the loss-angle peaks of the
    lumped axes widened by :data:`DWELL_SPAN`, and each axis's analytic peak."""
    axes = lumped_axes(system)
    if not axes:
        raise OptionError("the system has no hydraulic or Maxwell mount axis to dwell on")
    from engsim.analysis.dynamic_stiffness import loss_peak_hz
    peaks = []
    for a in axes:  # the interior local maximum (not a main rubber damper's rise at high frequency) ...
        coarse = loss_angle_peak(a.model.complex_stiffness, 0.01, 1e4)
        fine = loss_peak_hz(a.model, coarse / 1.2, coarse * 1.2)  # ... refined by the analytic side's search
        peaks.append(coarse if fine is None else fine)
    peaks = np.array(peaks)
    lo, hi = float(peaks.min()) / DWELL_SPAN, float(peaks.max()) * DWELL_SPAN
    return np.geomspace(lo, hi, n), peaks




# ---- results ----------------------------------------------------------------------------------------------

def _finite(v):
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class DwellPoint:
    """One mount's transmitted force (one local component) at one dwell frequency."""

    frequency_hz: float
    mount: str
    axis: str
    analytic_amplitude: float  # N
    mujoco_amplitude: float
    amplitude_rel_error: float
    analytic_phase_deg: float
    mujoco_phase_deg: float
    phase_error_deg: float
    judged: bool  # False: below FORCE_FLOOR of the largest component (reported only)
    passed: bool

    def to_dict(self) -> dict:
        return {f: (_finite(getattr(self, f)) if isinstance(getattr(self, f), float) else getattr(self, f))
                for f in self.__dataclass_fields__}


@dataclass(frozen=True)
class PeakFit:
    """One lumped axis: its loss-angle peak frequency, analytic and from the fit through MuJoCo's dwell points."""

    mount: str
    axis: str
    model: str
    analytic_peak_hz: float
    mujoco_peak_hz: float
    rel_error: float
    analytic_peak_loss_angle_deg: float
    mujoco_loss_angle_deg: tuple  # at each dwell frequency
    analytic_loss_angle_deg: tuple
    mujoco_stiffness_n_per_m: tuple  # |k*| at each dwell frequency
    analytic_stiffness_n_per_m: tuple
    passed: bool
    judged: bool = True  # False: a mount on a moving base, where F/x is not k*(f) (reported only)

    def to_dict(self) -> dict:
        out = {}
        for f in self.__dataclass_fields__:
            v = getattr(self, f)
            out[f] = [_finite(x) for x in v] if isinstance(v, tuple) else (_finite(v) if isinstance(v, float) else v)
        return out


@dataclass(frozen=True)
class DwellCheck:
    """``verify(..., frf=True)`` on a model with lumped mount axes: the sine-dwell check."""

    excitation: str
    frequencies_hz: tuple
    points: tuple  # DwellPoint, frequency by frequency, mount by mount, P Q R
    peaks: tuple  # PeakFit per lumped axis
    worst_amplitude_rel_error: float
    worst_phase_error_deg: float
    worst_peak_rel_error: float
    run_seconds: float  # simulated seconds per dwell
    steps: int  # integration steps, all runs
    timestep: float
    integrator: str
    fitted: tuple = ()  # ("mount.axis", model kind, fit residual) for tables replaced by a fitted lumped model
    notes: tuple = ()
    passed: bool = False

    kind = "dwell"

    def to_dict(self) -> dict:
        return {"kind": self.kind, "excitation": self.excitation, "frequencies_hz": list(self.frequencies_hz),
                "points": [p.to_dict() for p in self.points], "peaks": [p.to_dict() for p in self.peaks],
                "worst_amplitude_rel_error": _finite(self.worst_amplitude_rel_error),
                "worst_phase_error_deg": _finite(self.worst_phase_error_deg),
                "worst_peak_rel_error": _finite(self.worst_peak_rel_error),
                "run_seconds": self.run_seconds, "steps": self.steps, "timestep": self.timestep,
                "integrator": self.integrator,
                "fitted_tables": [{"axis": a, "model": k, "residual": _finite(r)} for a, k, r in self.fitted],
                "notes": list(self.notes), "passed": self.passed,
                "tolerances": {"amplitude_rel": DWELL_AMPLITUDE_RTOL, "phase_deg": DWELL_PHASE_TOL_DEG,
                               "peak_rel": PEAK_RTOL, "force_floor": FORCE_FLOOR}}



# ---- the dwell ----------------------------------------------------------------------------------------------

def _fit_tables(system, kind):
    """The system with every tabled axis replaced by its fitted ``kind`` model, and (axis, kind, residual)."""
    try:
        from engsim.analysis.dynamic_stiffness import fit_mount  # engsim fit-mount's fit
    except ImportError:  # pragma: no cover - shipped together
        raise OptionError(f"fit_tables={kind!r} needs engsim fit-mount's fit, which this installation "
                          "lacks") from None
    mounts, fitted = [], []
    for m in system.mounts:
        dyn = list(m.dynamic)
        for j, d in enumerate(dyn):
            if isinstance(d, StiffnessTable):
                fit = fit_mount(d, kind)
                dyn[j] = fit.model
                fitted.append((f"{m.name}.{MODEL_AXIS_NAMES[j]}", kind, float(fit.residual_rms)))
        mounts.append(dataclasses.replace(m, dynamic=tuple(dyn)))
    return dataclasses.replace(system, mounts=tuple(mounts)), tuple(fitted)


def check_dwell_possible(system: EngineSystem, fit_tables: Optional[str] = None) -> None:
    """SimulationError (a check that cannot be completed) for a tabled axis without ``fit_tables``; OptionError
    for an unknown ``fit_tables`` (before any run)."""
    tables = table_axes(system)
    if tables and fit_tables is None:
        names = ", ".join(f"{m}.{a}" for m, a in tables)
        raise SimulationError(
            f"the forced-response check could not be completed: {names} {'has' if len(tables) == 1 else 'have'} a "
            "measured dynamic-stiffness table, and tables are not time-domain models (MuJoCo cannot run them); "
            'add fit_tables="hydraulic" or fit_tables="maxwell" to check the nearest fitted lumped model instead '
            "(engsim fit-mount shows the fit and its residual)")
    if fit_tables is not None and fit_tables not in ("maxwell", "hydraulic"):
        raise OptionError(f"fit_tables must be maxwell or hydraulic, got {fit_tables!r}")


@dataclass(frozen=True)
class _DwellSetup:
    """Everything the dwell runs need, computed (and their cost checked) before any run.

    ``integrator`` / ``timestep``: what the runs use (``given_*``: what was asked; a stiff internal node
    moves the runs to ``implicitfast``, whose first order divides the step by ``sub``).
    """

    load: np.ndarray  # (6n,) the unit load on the bodies
    freqs: np.ndarray  # Hz
    peaks: np.ndarray  # Hz, each lumped axis's analytic loss-angle peak
    band_hz: float
    lam: np.ndarray  # the enlarged model's eigenvalues (the analytic masses)
    fastest: float  # the largest |lambda| of the model MuJoCo runs, 1/s
    integrator: str
    timestep: float
    given_integrator: str
    given_timestep: float
    sub: int
    x_ref: np.ndarray  # (nf, 6n + n_lumped) the analytic steady states
    f_ref: np.ndarray
    d_ref: np.ndarray
    c_ref: np.ndarray
    scale: np.ndarray  # (nf,) load scale: largest body DOF = the amplitude
    hold: np.ndarray  # (nf,) the zero-order hold's gain of the fundamental
    basis_lam: np.ndarray  # the free modes fitted beside the harmonic
    decimate: int
    dt: float  # s between kept samples
    nstep: int  # steps of the first piece of every run

    @property
    def omega(self) -> np.ndarray:
        return 2 * np.pi * self.freqs


def _dwell_setup(system, load, n_points, timestep, integrator, amplitude, mass_scale, band_hz) -> _DwellSetup:
    """The dwell's frequencies, integrator and step, analytic references and run lengths (OptionError for runs
    beyond :data:`engsim.sim.integrator.MAX_STEPS`)."""
    freqs, peaks = dwell_frequencies(system, n_points)
    omega = 2 * np.pi * freqs
    if band_hz is None:
        band_hz = DWELL_BAND_FACTOR * float(freqs.max())
    lam = lumped_eigenvalues(system, band_hz=band_hz)
    lam_mj = lumped_eigenvalues(system, mass_scale=mass_scale, band_hz=band_hz)
    fastest = float(np.max(np.abs(lam_mj)))
    sub = 1
    given_integrator, given_timestep = integrator, timestep
    if beyond_stability(fastest, timestep, integrator):  # a stiff internal node (a Maxwell element's)
        integrator = "implicitfast"  # damping implicit: the node's fast pole (about -c1 / m) is stable
    if integrator in ("implicit", "implicitfast"):  # first order: size the step from its phase lag w h / 2
        h_acc = 2 * IMPLICIT_PHASE_SHARE * math.radians(DWELL_PHASE_TOL_DEG) / float(omega.max())
        sub = max(1, int(np.ceil(timestep / h_acc)))
    timestep = timestep / sub
    x_ref, f_ref, d_ref, c_ref = enlarged_reference(system, load, freqs, band_hz=band_hz)
    scale = amplitude / np.abs(x_ref[:, :system.n_dof]).max(axis=1)  # largest body DOF = amplitude
    # the zero-order hold of xfrc_applied (sampled at each step's midpoint) passes the fundamental times
    # sinc(w h / 2): the load is divided by it, so that the applied fundamental is the intended one
    hold = np.sinc(omega * timestep / (2 * np.pi))
    # the transient basis: every free mode of the enlarged model that survives one sample
    osc = lam[lam.imag >= 0]
    fmax = max(float(freqs.max()), float(np.abs(osc.imag).max()) / (2 * np.pi))
    decimate = max(1, int(1.0 / (SAMPLES_PER_PERIOD * fmax * timestep)))
    dt = decimate * timestep
    seconds = max(DWELL_MIN_S, DWELL_CYCLES / float(freqs.min()))
    nstep = int(np.ceil(seconds / dt)) * decimate
    if nstep * len(freqs) > MAX_STEPS:
        raise OptionError(f"frf=True: the dwell would take {len(freqs)} x {nstep:,} steps at {timestep:.3g} s (the "
                          f"fastest internal pole, |lambda| = {fastest:.3g} 1/s, bounds the {integrator} step), more "
                          f"than MAX_VERIFY_STEPS = {MAX_STEPS:,}")
    return _DwellSetup(load=load, freqs=freqs, peaks=peaks, band_hz=float(band_hz), lam=lam, fastest=fastest,
                       integrator=integrator, timestep=float(timestep), given_integrator=given_integrator,
                       given_timestep=given_timestep, sub=sub, x_ref=x_ref, f_ref=f_ref, d_ref=d_ref, c_ref=c_ref,
                       scale=scale, hold=hold, basis_lam=osc[-osc.real * dt < 30], decimate=decimate, dt=dt,
                       nstep=nstep)


def _start_states(model, lay, setup: _DwellSetup):
    """(full-physics start states (nf, size), time size, qpos address, qvel address): each run on its
    analytic steady state."""
    omega = setup.omega
    x0 = (setup.scale[:, None] * setup.x_ref).real
    v0 = (setup.scale[:, None] * 1j * omega[:, None] * setup.x_ref).real
    qpos0, qvel0 = lay.qpos_qvel(x0, v0)
    data = mujoco.MjData(model)
    spec_ = mujoco.mjtState.mjSTATE_FULLPHYSICS
    template = np.empty(mujoco.mj_stateSize(model, spec_))
    mujoco.mj_resetData(model, data)
    mujoco.mj_getState(model, data, template, spec_)
    t_size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    iq, iv = t_size, t_size + model.nq
    state0 = np.repeat(template[None], len(setup.freqs), axis=0)
    state0[:, iq:iq + model.nq] = qpos0
    state0[:, iv:iv + model.nv] = qvel0
    return state0, iq, iv


def _load_control(model, system, setup: _DwellSetup, first_step: int, n: int) -> np.ndarray:
    """(nf, n, 6 nbody) ``xfrc_applied`` of steps ``first_step`` .. ``first_step + n - 1``: the harmonic load at
    each step's midpoint, on the engine and on every other body the excitation names."""
    load, freqs, omega = setup.load, setup.freqs, setup.omega
    t_mid = (first_step + np.arange(n) + 0.5) * setup.timestep
    control = np.zeros((len(freqs), n, 6 * model.nbody))
    amp = (setup.scale / setup.hold)[:, None, None] * np.cos(omega[:, None] * t_mid[None, :])[..., None]
    for b in range(system.n_bodies):  # the engine, and a load on another body (force:z@cradle:...)
        if b == 0 or np.any(load[6 * b:6 * b + 6]):
            bid = int(model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                         f"{system.all_bodies[b].name}_free")])
            control[:, :, 6 * bid:6 * bid + 6] = amp * load[None, None, 6 * b:6 * b + 6]
    return control


def _run_dwell(model, system, setup: _DwellSetup, axes, label, fitted, threads, progress):
    """The dwell runs, piece by piece, fitted after each doubling until the fits' error bounds meet their share
    of the tolerances (or :data:`DWELL_MAX_S`); returns (DwellCheck, steps run per dwell)."""
    lay = EnlargedLayout(model, system)
    state0, iq, iv = _start_states(model, lay, setup)
    decimate, timestep, nf = setup.decimate, setup.timestep, len(setup.freqs)
    total_steps = 0
    samples = []
    max_steps = int(np.ceil(DWELL_MAX_S / setup.dt)) * decimate
    done_steps = 0
    runner = _rollout.Rollout(nthread=min(threads or os.cpu_count() or 1, nf))
    datas = [mujoco.MjData(model) for _ in range(runner.nthread)]
    warnings_seen = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings_seen.append)
    try:
        target = setup.nstep
        while True:
            while done_steps < target:
                n = min(simulate.CHUNK_STEPS - simulate.CHUNK_STEPS % decimate, target - done_steps)
                control = _load_control(model, system, setup, done_steps, n)
                state, _ = runner.rollout(model, datas, state0, control,
                                          control_spec=mujoco.mjtState.mjSTATE_XFRC_APPLIED, nstep=n)
                if not np.all(np.isfinite(state)) or np.any(np.diff(state[..., 0], axis=1) <= 0):
                    raise SimulationError(
                        f"the MuJoCo dwell diverged at timestep {timestep:g} s"
                        + (f" (MuJoCo: {warnings_seen[0].strip()})" if warnings_seen else "")
                        + f"; use a smaller timestep (try {timestep / 4:g} s)")
                offset = (decimate - 1 - done_steps) % decimate
                samples.append(state[:, offset::decimate, :iv + model.nv].copy())
                state0 = state[:, -1]
                done_steps += n
                total_steps += n * nf
                if progress is not None:
                    progress(done_steps, target)
            check, grow = _fit_dwell(model, system, lay, np.concatenate(samples, axis=1), setup.freqs,
                                     setup.basis_lam, setup.dt, iq, iv, setup.scale, setup.f_ref, setup.d_ref,
                                     setup.c_ref, setup.peaks, axes, label, timestep, setup.integrator, fitted,
                                     total_steps)
            if grow <= 1 or done_steps >= max_steps:
                break
            target = min(max_steps, 2 * done_steps)
    finally:
        mujoco.set_mju_user_warning(previous)
        runner.close()
    return check, done_steps


def _dwell_notes(check, setup: _DwellSetup, axes, mass_scale) -> tuple:
    """The fit's notes and what the run states about its own model: a deliberate mass error, the other axes,
    the Maxwell nodes' masses, a change of integrator or step."""
    notes = list(check.notes)
    if mass_scale != 1.0:
        notes.append(f"the MuJoCo model's fluid masses are {mass_scale:g} times the model's (a deliberate error)")
    notes.append("the other axes are Kelvin-Voigt (rate + viscous); structural damping is not represented in "
                 "the time domain")
    if any(isinstance(a.model, MaxwellMount) for a in axes):
        notes.append(f"Maxwell nodes carry the mass that keeps their effect on k*(f) below {MAXWELL_NODE_EFFECT:g} "
                     f"up to {setup.band_hz:.4g} Hz")
    if setup.integrator != setup.given_integrator:
        notes.append(f"the enlarged model's fastest pole (|lambda| = {setup.fastest:.3g} 1/s, a Maxwell node's) is "
                     f"beyond {setup.given_integrator}'s stability limit at {setup.given_timestep:g} s: the dwell ran "
                     f"on MuJoCo's {setup.integrator} integrator (damping implicit)")
    if setup.sub > 1:
        notes.append(f"the dwell ran at {setup.timestep:.3g} s ({setup.given_timestep:g} s / {setup.sub}): "
                     f"{setup.integrator} is first order, its phase lag w h / 2 is sized to "
                     f"{IMPLICIT_PHASE_SHARE:g} of the phase tolerance at the highest dwell frequency")
    return tuple(notes)


def dwell_check(system: EngineSystem, *, excitation: str = "torque:crank", timestep: float = 1e-3,
                integrator: str = "RK4", amplitude: float = 1e-4, n_points: int = DWELL_POINTS,
                threads: Optional[int] = None, fit_tables: Optional[str] = None, mass_scale: float = 1.0,
                band_hz: Optional[float] = None, progress: Optional[Callable[[int, int], None]] = None) -> DwellCheck:
    """The sine-dwell check of the module docstring.

    ``fit_tables`` ("maxwell" or "hydraulic"): replace every tabled axis by the nearest fitted lumped model
    (``engsim fit-mount``'s fit) and check that; without it a tabled axis is a SimulationError (tables are not
    time-domain models).  ``mass_scale`` multiplies the fluid masses of the MuJoCo model ONLY (the analytic
    reference keeps the model's): a way to show that the check fails for a wrong MuJoCo model.
    ``progress(done, total)``: steps done.

    Raises
    ------
    OptionError
        For bad options, a timestep beyond the integrator's stability limit for the enlarged model's fastest
        pole (a Maxwell node), or runs beyond the step limit.
    SimulationError
        A tabled axis without ``fit_tables``, a run that diverges.
    """
    from engsim.analysis import frf as frf_mod
    if n_points < 10:
        raise OptionError(f"the dwell needs at least 10 frequencies, got {n_points}")
    fitted = ()
    check_dwell_possible(system, fit_tables)
    if table_axes(system):
        system, fitted = _fit_tables(system, fit_tables)
    axes = lumped_axes(system)
    if not axes:
        raise OptionError("the dwell check needs a hydraulic or Maxwell mount axis")
    exc = frf_mod.parse_excitation(excitation, system)
    load = np.zeros(system.n_dof)
    v = np.asarray(exc.vector, float)
    load[:v.size] = v
    setup = _dwell_setup(system, load, n_points, timestep, integrator, amplitude, mass_scale, band_hz)
    model = mjcf.build_model(system, dynamic=True, damping=True, timestep=setup.timestep,
                             integrator=setup.integrator, visual=False, internal_mass_scale=mass_scale,
                             band_hz=setup.band_hz)
    check, done_steps = _run_dwell(model, system, setup, axes, exc.label, fitted, threads, progress)
    return dataclasses.replace(check, run_seconds=float(done_steps * setup.timestep),
                               notes=_dwell_notes(check, setup, axes, mass_scale))

def _fit_dwell(model, system, lay, states, freqs, basis_lam, dt, iq, iv, scale, f_ref, d_ref, c_ref, peaks,
               axes, label, timestep, integrator, fitted, total_steps):
    """Fit every run's forces; (DwellCheck, growth factor the error bound asks of the run length)."""
    nf, nt = states.shape[:2]
    data = mujoco.MjData(model)
    nm = system.n_mounts
    forces = np.empty((nf, nt, nm * 3))
    defl = np.empty((nf, nt, len(axes)))
    carried = np.empty_like(defl)
    index = ForceIndex(model, system)
    for i in range(nf):
        for n in range(nt):
            data.qpos[:] = states[i, n, iq:iq + model.nq]
            data.qvel[:] = states[i, n, iv:iv + model.nv]
            mujoco.mj_fwdPosition(model, data)
            mujoco.mj_fwdVelocity(model, data)
            fb, dx, cf = mount_forces(model, data, system, index=index)
            forces[i, n] = fb.ravel()
            defl[i, n] = dx
            carried[i, n] = cf
    t = (np.arange(nt) + 1) * dt
    points = []
    grow = 0.0
    worst_amp = worst_ph = 0.0
    k_mj = np.empty((nf, len(axes)), complex)
    for i, f in enumerate(freqs):
        w = 2 * np.pi * f
        cols = [np.cos(w * t), np.sin(w * t)]
        for lam in basis_lam:
            e = np.exp(lam.real * t)
            if abs(lam.imag) > 0:
                cols += [e * np.cos(lam.imag * t), e * np.sin(lam.imag * t)]
            else:
                cols.append(e)
        basis = np.column_stack(cols)
        ys = np.concatenate([forces[i], defl[i], carried[i]], axis=1)
        coef, *_ = np.linalg.lstsq(basis, ys, rcond=None)
        resid = ys - basis @ coef
        dof = max(nt - basis.shape[1], 1)
        sigma = np.sqrt(np.sum(resid ** 2, axis=0) / dof)
        cov = np.linalg.pinv(basis.T @ basis)
        se = sigma * np.sqrt(max(cov[0, 0], cov[1, 1]))  # standard error of each harmonic coefficient
        amp = coef[0] - 1j * coef[1]  # y = Re(Y e^{iwt})
        fm = amp[:nm * 3].reshape(nm, 3)
        k_mj[i] = amp[nm * 3 + len(axes):] / amp[nm * 3:nm * 3 + len(axes)]
        expected = scale[i] * f_ref[i]
        big = float(np.abs(expected).max())
        for m in range(nm):
            for j in range(3):
                e = expected[m, j]
                y = fm[m, j]
                judged = bool(abs(e) >= FORCE_FLOOR * big)
                a_err = float(abs(y) / abs(e) - 1) if abs(e) > 0 else float("inf")
                p_err = float(np.degrees(np.angle(y / e))) if abs(e) > 0 and abs(y) > 0 else 180.0
                ok = (not judged) or (abs(a_err) <= DWELL_AMPLITUDE_RTOL and abs(p_err) <= DWELL_PHASE_TOL_DEG)
                if judged:
                    worst_amp = max(worst_amp, abs(a_err))
                    worst_ph = max(worst_ph, abs(p_err))
                    bound = float(se[m * 3 + j]) / abs(e)
                    grow = max(grow, bound / (MEASUREMENT_SHARE * DWELL_AMPLITUDE_RTOL),
                               np.degrees(bound) / (MEASUREMENT_SHARE * DWELL_PHASE_TOL_DEG))
                points.append(DwellPoint(frequency_hz=float(f), mount=system.mounts[m].name, axis=MODEL_AXIS_NAMES[j],
                                         analytic_amplitude=float(abs(e)), mujoco_amplitude=float(abs(y)),
                                         amplitude_rel_error=a_err,
                                         analytic_phase_deg=float(np.degrees(np.angle(e))),
                                         mujoco_phase_deg=float(np.degrees(np.angle(y))), phase_error_deg=p_err,
                                         judged=judged, passed=bool(ok)))
    peak_fits = []
    worst_peak = 0.0
    notes = []
    for q, ax in enumerate(axes):
        order = 2 if isinstance(ax.model, HydraulicMount) else 1
        fit = fit_rational(freqs, k_mj[:, q], order)
        f_mj = rational_peak(fit, float(freqs.min()), float(freqs.max()))
        edge = f_mj <= freqs.min() * (1 + 1e-9) or f_mj >= freqs.max() * (1 - 1e-9)
        rel = float(f_mj / peaks[q] - 1)
        base = system.mounts[ax.mount].base
        judged = base == GROUND
        if not judged:
            notes.append(f"{ax.label} sits on the moving base {base!r}: its internal mass follows the absolute "
                         "motion, so the force over the deflection there is not k*(f) and its loss-angle peak is "
                         "not judged; its transmitted forces are (against the analytic two-port)")
        elif edge:
            notes.append(f"{ax.label}: the fitted loss angle peaks at an end of the dwell range")
        if judged:
            worst_peak = max(worst_peak, abs(rel))
        k_an = ax.model.complex_stiffness(freqs)
        peak_fits.append(PeakFit(
            mount=ax.mount_name, axis=MODEL_AXIS_NAMES[ax.axis], model=ax.kind, analytic_peak_hz=float(peaks[q]),
            mujoco_peak_hz=float(f_mj), rel_error=rel,
            analytic_peak_loss_angle_deg=float(np.degrees(np.angle(ax.model.complex_stiffness(peaks[q])))),
            mujoco_loss_angle_deg=tuple(float(v) for v in np.degrees(np.angle(k_mj[:, q]))),
            analytic_loss_angle_deg=tuple(float(v) for v in np.degrees(np.angle(k_an))),
            mujoco_stiffness_n_per_m=tuple(float(v) for v in np.abs(k_mj[:, q])),
            analytic_stiffness_n_per_m=tuple(float(v) for v in np.abs(k_an)),
            passed=bool(not judged or (abs(rel) <= PEAK_RTOL and not edge)), judged=judged))
    passed = all(p.passed for p in points) and all(p.passed for p in peak_fits)
    check = DwellCheck(excitation=label, frequencies_hz=tuple(float(f) for f in freqs), points=tuple(points),
                       peaks=tuple(peak_fits), worst_amplitude_rel_error=worst_amp, worst_phase_error_deg=worst_ph,
                       worst_peak_rel_error=worst_peak, run_seconds=float(nt * dt), steps=int(total_steps),
                       timestep=float(timestep), integrator=integrator, fitted=fitted, notes=tuple(notes),
                       passed=bool(passed))
    return check, grow


# ---- the decoupler rig (one hydromount, base fixed, carried side driven) ----------------------------------

#: The rig's tolerance at each frequency is RIG_RTOL plus the higher harmonics' share measured there: the
#: describing function keeps only the first harmonic of the decoupler's motion, so its error is of the order
#: of the harmonics it leaves out (a rule of thumb, not a bound: on the bundled example the error is at most
#: the share plus 1 %, 10 % where the share is 9 %); RIG_RTOL (2 %) is the rig's own part, twenty times what
#: halving its step changes (1e-3).
RIG_RTOL = 0.02
#: Steps per period of the stop's own frequency ``sqrt((k_s + k_f + k_b) / m_d)`` (semi-implicit Euler is stable
#: below 2 / w dt; 50 steps per period keeps its phase error small) and per period of the drive.
RIG_STEPS_PER_STOP_PERIOD = 50
RIG_STEPS_PER_DRIVE_PERIOD = 400
#: The rig runs at least this long (s) or this many drive periods, and judges the last RIG_FIT_PERIODS periods:
#: the track's transient decays like exp(-c_f t / (2 m_f)) (the rig's duration is checked against it).
RIG_MIN_S = 1.0
RIG_MIN_PERIODS = 10
RIG_FIT_PERIODS = 4


@dataclass(frozen=True)
class RigPoint:
    """One frequency of the decoupler rig: ``measured`` and ``described`` complex N/m (the carried-side force's
    first harmonic over the deflection's, MuJoCo, and the describing function), ``rel_error``,
    ``harmonics`` (the RMS of the force's harmonics 2-10 over its first), ``tolerance``
    (:data:`RIG_RTOL` + ``harmonics``), ``passed``."""

    frequency_hz: float
    measured: complex
    described: complex
    rel_error: float
    harmonics: float
    tolerance: float
    passed: bool


@dataclass(frozen=True)
class RigCheck:
    """The decoupler rig at one deflection amplitude (:func:`decoupler_rig`): ``points``, ``passed``,
    ``tolerance`` (:data:`RIG_RTOL`, to which each point adds its harmonics' share), ``timestep`` (s)."""

    label: str
    amplitude_m: float
    points: tuple
    passed: bool
    tolerance: float
    timestep: float


def _rig_xml(m: HydraulicMount, dt: float) -> str:
    def body(name, joint, mass, damping, z):
        return (f'<body name="{name}" pos="0 0 {z}"><joint name="{joint}" type="slide" axis="0 0 1" '
                f'damping="{damping!r}"/><inertial pos="0 0 0" mass="{mass!r}" diaginertia="1e-6 1e-6 1e-6"/></body>')
    g = m.decoupler_gap
    return (f'<mujoco model="decoupler-rig"><option timestep="{dt!r}" gravity="0 0 0" integrator="implicitfast"/>'
            "<worldbody>" + body("carried", "x", 1.0, 0.0, 0.0) + body("track", "yi", m.m_f, m.c_f, 0.1)
            + body("plate", "yd", m.decoupler_mass, m.decoupler_damping, 0.2) + "</worldbody><tendon>"
            f'<fixed name="bulge" stiffness="{m.k_f!r}" springlength="0"><joint joint="x" coef="1"/>'
            '<joint joint="yi" coef="-1"/><joint joint="yd" coef="-1"/></fixed>'
            f'<fixed name="bellows" stiffness="{m.k_b!r}" springlength="0"><joint joint="yi" coef="1"/>'
            '<joint joint="yd" coef="1"/></fixed>'
            f'<fixed name="stop" stiffness="{m.decoupler_stop_stiffness!r}" springlength="{-g!r} {g!r}">'
            '<joint joint="yd" coef="1"/></fixed></tendon></mujoco>')


def decoupler_rig(m: HydraulicMount, amplitude_m: float, f_hz, *, label: str = "", progress=None) -> RigCheck:
    """The displacement-driven rig of one hydromount with a decoupler in MuJoCo: base fixed, the carried side
    moved as ``A sin(w t)`` (its joint set each step), the track and the decoupler two slides off the world (each
    its own mass, so no cross-inertia), ``k_f`` and ``k_b`` fixed tendons on ``x - y_i - y_d`` and ``y_i + y_d``,
    the stop a fixed tendon on ``y_d`` with the dead band ``[-g, g]`` (MuJoCo's two-valued spring length) and its
    damper applied beyond the gap each step.  At each frequency the carried-side force
    ``k_r x + c_r x' + k_f (x - y_i - y_d)`` (the MuJoCo states) over the last :data:`RIG_FIT_PERIODS` periods gives
    its first harmonic, judged against :func:`engsim.analysis.decoupler.described_stiffness` within
    :data:`RIG_RTOL` plus the higher harmonics' share (reported).  ``progress(done, total)`` if given."""
    from engsim.analysis.decoupler import described_stiffness
    if not (isinstance(m, HydraulicMount) and m.has_decoupler):
        raise OptionError("the rig needs a hydraulic mount with a decoupler")
    amp = float(amplitude_m)
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    w_stop = math.sqrt((m.decoupler_stop_stiffness + m.k_f + m.k_b) / m.decoupler_mass)
    dt = min(2 * math.pi / w_stop / RIG_STEPS_PER_STOP_PERIOD, 1.0 / (f.max() * RIG_STEPS_PER_DRIVE_PERIOD))
    if math.exp(-m.c_f / (2 * m.m_f) * RIG_MIN_S) > 1e-3:
        raise OptionError(f"the track's transient (decay rate {m.c_f / (2 * m.m_f):g} 1/s) outlasts the rig's "
                          f"{RIG_MIN_S:g} s settling time")
    model = mujoco.MjModel.from_xml_string(_rig_xml(m, dt))
    data = mujoco.MjData(model)
    ix, iy = model.jnt_dofadr[1], model.jnt_dofadr[2]
    described = described_stiffness(m, f, amp).stiffness
    g, cs = m.decoupler_gap, m.decoupler_stop_damping
    points = []
    for k, fk in enumerate(f):
        w = 2 * math.pi * fk
        period = 1.0 / fk
        n_steps = int(math.ceil(max(RIG_MIN_S, RIG_MIN_PERIODS * period) / dt))
        n_fit = int(round(RIG_FIT_PERIODS * period / dt))
        mujoco.mj_resetData(model, data)
        t_fit, force = np.zeros(n_fit), np.zeros(n_fit)
        for step in range(n_steps):
            t = step * dt
            data.qpos[0], data.qvel[0] = amp * math.sin(w * t), amp * w * math.cos(w * t)
            yd, vd = data.qpos[iy], data.qvel[iy]
            data.qfrc_applied[iy] = -cs * vd if abs(yd) > g else 0.0
            j = step - (n_steps - n_fit)
            if j >= 0:
                x, xv = data.qpos[0], data.qvel[0]
                t_fit[j] = t
                force[j] = m.k_r * x + m.c_r * xv + m.k_f * (x - data.qpos[ix] - yd)
            mujoco.mj_step(model, data)
        harm = [2 * np.mean(force * np.exp(-1j * h * w * t_fit)) for h in range(1, 11)]
        measured = complex(harm[0] / (-1j * amp))  # x = A sin(wt) = Re(-i A e^{iwt})
        rel = abs(measured - described[k]) / abs(described[k])
        share = float(np.sqrt(sum(abs(c) ** 2 for c in harm[1:])) / abs(harm[0]))
        tol = RIG_RTOL + share
        points.append(RigPoint(float(fk), measured, complex(described[k]), float(rel), share, tol, bool(rel <= tol)))
        if progress is not None:
            progress(k + 1, len(f))
    return RigCheck(label=label, amplitude_m=amp, points=tuple(points), passed=all(p.passed for p in points),
                    tolerance=RIG_RTOL, timestep=dt)
