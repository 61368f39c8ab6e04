"""The forced-response check of :func:`engsim.sim.verify.verify` (``frf=True``): harmonic MuJoCo runs against the
analytic frequency response, on the tendon backend with viscous damping only.

(A model with frequency-dependent mounts is checked by the sine dwell of its lumped models instead:
:func:`engsim.sim.hydro.dwell_check`.)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from engsim.errors import ModelError, OptionError, SimulationError
from engsim.model.system import DOF_NAMES, EngineSystem
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf
from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP
from engsim.sim.stages import BASE_MASS_RATIO
from engsim.sim.integrator import MAX_STEPS, check_timestep
from engsim.sim.verify_options import DEFAULT_AMPLITUDE, ZETA_FLOOR
from engsim.util.blas import one_blas_thread

__all__ = ["FrfPoint", "FrfCheck", "FrfSetup", "frf_check", "frf_setup", "frf_run", "viscous_modes",
           "FRF_AMPLITUDE_RTOL", "FRF_PHASE_TOL_DEG"]

#: A base input's axis -> the column of the mount's rotation (P, Q, R).
AXIS_INDEX = {"compression": 0, "lateral": 1, "fore_aft": 2}

#: Forced-response check: amplitude within 1 percent, phase within 2 degrees.
FRF_AMPLITUDE_RTOL = 1e-2
FRF_PHASE_TOL_DEG = 2.0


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



def viscous_modes(system, what: str):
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


@dataclass(frozen=True)
class FrfSetup:
    """Everything the forced-response runs need, computed (and their cost checked) before any run:
    :func:`frf_setup` makes it, :func:`frf_run` runs it (so that the verifier checks every cost first)."""

    system: EngineSystem
    exc: object  # engsim.analysis.frf excitation
    load: np.ndarray  # (6n,) the load: force and couple at each body's C.G., world axes (the joints take theirs)
    cm: object  # the viscous damped modes
    mode: int  # 0-based: the mode the load excites most
    freqs: np.ndarray  # Hz: 0.7, 1.0 and 1.4 times its damped frequency
    nstep: int
    resp: np.ndarray  # (3, nf) the analytic response, every body's free DOF
    amplitude: float
    timestep: float
    integrator: str
    steps: int  # all runs
    base: tuple = None  # a base input: (mount index, (3,) world direction of the base's motion), else None


def frf_setup(system, excitation, timestep, integrator, amplitude, cycles) -> FrfSetup:
    from engsim.analysis import frf as frf_mod
    exc = frf_mod.parse_excitation(excitation, system)
    nd = system.n_dof
    nc = system.n_coordinates  # the load and the analytic response in the coordinate layout (6 per body)
    base = None
    if isinstance(exc, frf_mod.BaseInput):  # a moving base: its mount index and world direction
        names = [m.name for m in system.mounts]
        mi = names.index(exc.mount)
        base = (mi, np.asarray(system.mounts[mi].rotation, float)[:, AXIS_INDEX[exc.axis]])
        load = np.zeros(nc)
    else:
        load = _full_vector(exc.vector, nc)
    cm = viscous_modes(system, "forced-response check")
    check_timestep(float(np.abs(cm.eigenvalues).max()), timestep, integrator)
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
    if need > simulate.MAX_TRAJECTORY_BYTES or 3 * nstep > MAX_STEPS:
        raise OptionError(
            f"frf=True: the forced-response runs would take 3 x {nstep:,} steps ({cycles} cycles at "
            f"{freqs.min():.3g} Hz, 0.7 times the damped frequency of mode {mode + 1}, which the load excites most) "
            f"and {need / 1024 ** 3:.3g} GiB, more than the limits of {MAX_STEPS:,} steps (MAX_VERIFY_STEPS) "
            f"and {simulate.MAX_TRAJECTORY_BYTES / 1024 ** 3:g} GiB (MAX_TRAJECTORY_BYTES); the mode is heavily "
            f"damped (zeta {float(cm.damping_ratios[mode]):.3g}): drop frf=True or use a larger timestep")
    resp = frf_mod.frequency_response(system, exc, freqs, damping="viscous").cg  # (3, 6n): every body
    if resp.shape != (3, nc):
        raise SimulationError(f"the analytic forced response has {resp.shape[1]} coordinates, the system {nc}")
    resp = resp[:, system.free_index] if system.is_reduced else resp  # (3, nf): the free DOF, as MuJoCo's state
    return FrfSetup(system=system, exc=exc, load=load, cm=cm, mode=mode, freqs=freqs, nstep=nstep, resp=resp,
                    amplitude=amplitude, timestep=timestep, integrator=integrator, steps=3 * nstep, base=base)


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
        :data:`engsim.sim.integrator.MAX_STEPS` / :data:`engsim.sim.rollout.MAX_TRAJECTORY_BYTES`
        (a heavily damped resonance: its damped frequency, and so the load's,
        tends to zero).
    SimulationError
        Overdamped modes (no damped frequency), or a run that diverges.
    """
    with one_blas_thread():
        setup = frf_setup(system, excitation, timestep, integrator, amplitude, cycles)
        return frf_run(setup, threads=threads)


def frf_run(setup, *, threads=None, pool=None, progress=None) -> FrfCheck:
    system, timestep = setup.system, setup.timestep
    freqs, resp, nstep = setup.freqs, setup.resp, setup.nstep
    omega = 2 * np.pi * freqs
    scale = setup.amplitude / np.abs(resp).max(axis=1)  # load amplitudes: largest DOF = amplitude
    t_mid = (np.arange(nstep) + 0.5) * timestep
    x0 = (scale[:, None] * resp).real
    v0 = (scale[:, None] * 1j * omega[:, None] * resp).real
    inputs = None
    if setup.base is None:
        model = mjcf.build_model(system, damping=True, timestep=timestep, integrator=setup.integrator, visual=False)
        wrench = scale[:, None, None] * np.cos(omega[:, None] * t_mid[None, :])[..., None] * setup.load[None, None, :]
    else:  # the base on a slide, BASE_MASS_RATIO times the system's mass, driven by its mass times cos's acceleration
        mi, direction = setup.base
        mass = BASE_MASS_RATIO * system.total_mass
        model = mjcf.build_model(system, damping=True, timestep=timestep, integrator=setup.integrator, visual=False,
                                 base_inputs=((mi, direction, mass),))
        wrench = np.zeros((3, nstep, setup.load.size + 6))
        drive = -mass * (scale * omega ** 2)[:, None] * np.cos(omega[:, None] * t_mid[None, :])  # (3, nstep) N
        wrench[..., -6:-3] = drive[..., None] * direction
        inputs = (scale[:, None], np.zeros((3, 1)))  # u(0) = U, u'(0) = 0: u = U cos(w t)
    traj = simulate.run(model, mjcf.reference_positions(system), x0, v0, nstep=nstep, threads=threads,
                        wrench=wrench, pool=pool, progress=progress, inputs=inputs)
    names = DOF_NAMES if system.n_bodies == 1 and not system.is_reduced else system.dof_names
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
        if setup.base is not None:  # per the base motion MuJoCo made (its amplitude and phase fitted): x / u * U
            ub, *_ = np.linalg.lstsq(np.column_stack([cols[0], cols[1], np.ones_like(t), t]), traj.inputs[i, :, 0],
                                     rcond=None)
            y = y * scale[i] / (ub[0] - 1j * ub[1])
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


