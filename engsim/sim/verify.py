"""Cross-validation of the analytic model by MuJoCo: the three-way check.

1. linearized MuJoCo (its mass matrix and finite differences of its
   passive + constraint forces, in analytic DOF) vs analytic M and K;
2. nonlinear free vibration (``mujoco.rollout``) vs analytic modes: per-mode
   runs (sine fit of the modal coordinate, leakage into the other modal
   coordinates) and one blind run (ERA, no analytic shapes used, paired by MAC);
3. statics under gravity with the static rates (settled run vs analytic);
4. viscous damping: decay of each complex mode vs the analytic damping ratio;
5. linearity limit: amplitude sweep per mode.

For the ``weld`` backend the reference is the analytic model of what that
backend represents (each mount isotropic with the mean of its rates, see
:mod:`engsim.sim.spec`), and the distance of that reference from the real
analytic model is reported as ``backend_model_error``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import mujoco

from engsim.sim import identify
from engsim.analysis import linear
from engsim.sim import spec as mjcf
from engsim.analysis import properties
from engsim.sim import rollout as simulate
from engsim.errors import OptionError, SimulationError
from engsim.model.system import EngineSystem, Mount
from engsim.analysis.solution import DEFAULT_STATIC_RATIO, solve

__all__ = ["verify", "VerifyResult", "ModeCheck", "linearize", "isotropic_equivalent",
           "LINEAR_RTOL", "WELD_LINEAR_RTOL", "MAC_MIN", "MAC_OFFDIAG_MAX", "STATIC_RTOL", "DAMPING_RTOL",
           "LEAKAGE_MAX", "STABILITY_LIMIT"]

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
#: Statics: C.G. translation and rotation within 0.5 percent of the deflection.
STATIC_RTOL = 5e-3
#: Damping ratio of each mode within 2 percent of the analytic one.
DAMPING_RTOL = 2e-2
#: Per-mode runs: the other modal coordinates stay below this fraction.
LEAKAGE_MAX = 1e-3
#: omega_max * timestep limits beyond which the integrators diverge
#: (RK4: 2.83 on the imaginary axis; semi-implicit Euler: 2).
STABILITY_LIMIT = {"RK4": 2.8, "Euler": 2.0}

#: Initial amplitude of the free-vibration runs: largest DOF = 0.1 mm or 0.1 mrad.
DEFAULT_AMPLITUDE = 1e-4
#: Sweep amplitudes, multiples of DEFAULT_AMPLITUDE (0.1 mm/mrad .. 0.3 m/rad).
SWEEP_FACTORS = np.logspace(0, np.log10(3000), 8)
FD_EPS = 1e-6


def isotropic_equivalent(system: EngineSystem) -> EngineSystem:
    """The system the weld backend represents: each mount isotropic with the
    mean of its three rates and of its three viscous coefficients."""
    mounts = tuple(Mount(position=m.position, rates=(np.mean(m.rates),) * 3, angles_deg=m.angles_deg,
                         viscous=(np.mean(m.viscous),) * 3, structural=m.structural, name=m.name)
                   for m in system.mounts)
    return EngineSystem(body=system.body, mounts=mounts, gravity=system.gravity, title=system.title,
                        cradle=system.cradle)


def linearize(model, cg, *, eps: float = FD_EPS):
    """MuJoCo's own linearization about the reference pose, in analytic DOF.

    Returns ``(M, K)``: ``M = E^-T M_q E^-1`` from ``mj_fullM`` and ``K`` from
    central differences of ``qfrc_passive + qfrc_constraint`` (converted to
    analytic generalized forces ``E^-T qfrc``) w.r.t. analytic displacements.
    """
    data = mujoco.MjData(model)
    x0 = np.zeros((1, 6))
    state = simulate.initial_states(model, cg, x0)[0]
    mujoco.mj_setState(model, data, state, simulate.STATE_SPEC)
    mujoco.mj_forward(model, data)
    mq = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mq)
    e_inv = np.linalg.inv(simulate.dof_jacobian(data.qpos[3:7]))
    m = e_inv.T @ mq @ e_inv
    k = np.zeros((6, 6))
    for j in range(6):
        forces = []
        for sgn in (1, -1):
            x = np.zeros((1, 6))
            x[0, j] = sgn * eps
            mujoco.mj_setState(model, data, simulate.initial_states(model, cg, x)[0], simulate.STATE_SPEC)
            mujoco.mj_forward(model, data)
            e_inv = np.linalg.inv(simulate.dof_jacobian(data.qpos[3:7]))
            forces.append(e_inv.T @ (data.qfrc_passive + data.qfrc_constraint))
        k[:, j] = -(forces[0] - forces[1]) / (2 * eps)
    return m, k


@dataclass(frozen=True)
class ModeCheck:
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


@dataclass(frozen=True)
class VerifyResult:
    """Outcome of :func:`verify`; ``passed`` is True when every check passed."""

    mounts: str
    integrator: str
    timestep: float
    rtol: float
    modes: list
    linear: dict
    blind: dict
    static: dict
    damping: dict
    linearity: dict
    backend_model_error: dict
    passed: bool
    frf: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "passed": self.passed, "failures": list(self.failures),
            "mounts": self.mounts, "integrator": self.integrator, "timestep": self.timestep, "rtol": self.rtol,
            "modes": [vars(m) for m in self.modes],
            "linearized": self.linear, "blind": self.blind, "static": self.static, "damping": self.damping,
            "linearity_limit": self.linearity, "backend_model_error": self.backend_model_error,
            **({"frf": self.frf} if self.frf else {}),
        }

    def format_table(self) -> str:
        o = [f"engsim verify  (mounts={self.mounts}, {self.integrator} dt={self.timestep:g} s, rtol={self.rtol:g})",
             "",
             f"linearized MuJoCo vs analytic: M rel err {self.linear['mass_rel_error']:.2e}, "
             f"K rel err {self.linear['stiffness_rel_error']:.2e} (tol {self.linear['tolerance']:.0e})  "
             f"{'pass' if self.linear['passed'] else 'FAIL'}", "",
             f"{'mode':>4} {'analytic Hz':>12} {'MuJoCo Hz':>12} {'rel error':>10} {'leakage':>9} "
             f"{'blind Hz':>10} {'MAC(M)':>8} {'pass':>5}"]
        for m in self.modes:
            o.append(f"{m.mode:4d} {m.analytic_hz:12.6f} {m.mujoco_hz:12.6f} {m.rel_error:10.2e} {m.leakage:9.1e} "
                     f"{m.blind_hz:10.5f} {m.mac:8.5f} {'pass' if m.passed else 'FAIL':>5}")
        o.append(f"blind identification (ERA): max off-diagonal MAC(M) {self.blind['max_offdiag_mac']:.2e}  "
                 f"{'pass' if self.blind['passed'] else 'FAIL'}")
        s = self.static
        o += ["", f"statics (ratio {s['ratio']:g}, gravity on, settled): translation error {s['translation_rel_error']:.2e}, "
                  f"rotation error {s['rotation_rel_error']:.2e} (tol {STATIC_RTOL:g})  {'pass' if s['passed'] else 'FAIL'}",
              f"  (vs ENGSIM's linear deflection, which leaves out the preload's geometric stiffness: "
              f"{s['linear_translation_rel_error']:.2e} / {s['linear_rotation_rel_error']:.2e})"]
        d = self.damping
        o += ["", "damping (viscous):  mode  analytic zeta  MuJoCo zeta  rel error"]
        for i, (za, zm, e) in enumerate(zip(d["analytic_zeta"], d["mujoco_zeta"], d["rel_error"])):
            o.append(f"{'':20}{i + 1:4d}  {za:12.5f}  {zm:11.5f}  {e:9.2e}")
        o.append(f"{'':20}(tol {DAMPING_RTOL:g})  {'pass' if d['passed'] else 'FAIL'}")
        lim = self.linearity
        o += ["", "linearity limit (amplitude where the frequency departs by 0.1 % / 1 %):"]
        for i, row in enumerate(lim["modes"]):
            o.append(f"  mode {i + 1}: " + "; ".join(
                f"{k}: " + (f"{row[k]['translation_mm']:.3g} mm / {row[k]['rotation_mrad']:.3g} mrad"
                            if row[k] else f"not reached up to {row['max_tested']['translation_mm']:.3g} mm / "
                                           f"{row['max_tested']['rotation_mrad']:.3g} mrad")
                for k in ("0.1%", "1%")))
        if self.backend_model_error:
            b = self.backend_model_error
            o += ["", f"backend model error ({self.mounts} vs the real analytic model): frequency shifts "
                      + ", ".join(f"{v * 100:+.2f}%" for v in b["frequency_rel_shift"])
                      + f"; K rel err {b['stiffness_rel_error']:.2e}"]
        if self.frf:
            o += ["", f"forced response ({self.frf['excitation']}, viscous damping, around mode {self.frf['resonance_mode']}):",
                  f"  {'Hz':>8} {'DOF':>7} {'analytic':>11} {'MuJoCo':>11} {'amp err':>9} {'phase err':>10}"]
            for r in self.frf["points"]:
                o.append(f"  {r['frequency_hz']:8.3f} {r['dof']:>7} {r['analytic_amplitude']:11.4e} "
                         f"{r['mujoco_amplitude']:11.4e} {r['amplitude_rel_error']:9.1e} {r['phase_error_deg']:9.3f}d "
                         f"{'pass' if r['passed'] else 'FAIL'}")
        o += ["", "PASSED" if self.passed else "FAILED: " + "; ".join(self.failures)]
        return "\n".join(o) + "\n"


def _rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def _check_timestep(omega_max, timestep, integrator):
    limit = STABILITY_LIMIT.get(integrator)
    if limit is not None and omega_max * timestep > 0.9 * limit:
        raise SimulationError(
            f"timestep {timestep:g} s is too large for the highest natural frequency "
            f"({omega_max / (2 * np.pi):.3g} Hz) with the {integrator} integrator (omega*h = {omega_max * timestep:.2f}, "
            f"stability limit {limit}); use at most {0.2 / omega_max:.2g} s")


def verify(system: EngineSystem, *, mounts: str = "tendon", rtol: float = 1e-3,
           timestep: float = mjcf.DEFAULT_TIMESTEP, integrator: str = mjcf.DEFAULT_INTEGRATOR,
           amplitude: float = DEFAULT_AMPLITUDE, duration: float = 2.0, ratio: float = DEFAULT_STATIC_RATIO,
           seed: int = 0, threads: int | None = None, geometry=None, frf: bool = False,
           frf_excitation: str = "torque:y") -> VerifyResult:
    """Run all checks; see the module docstring.

    Parameters
    ----------
    rtol : float
        Pass threshold on |f_mujoco / f_analytic - 1| (per-mode and blind).
    timestep, integrator : MuJoCo options (RK4 at 1 ms by default).
    amplitude : float
        Largest DOF of the per-mode initial states, m or rad.
    duration : float, s
        Length of the free-vibration runs.

    Raises
    ------
    SimulationError
        When the timestep is beyond the integrator's stability limit or a run diverges.
    """
    if frf and mounts != "tendon":
        raise OptionError("the forced-response check runs on the tendon backend; drop --mounts weld")
    ref_system = system if mounts == "tendon" else isotropic_equivalent(system)
    ref = solve(ref_system, ratio=ratio)
    truth = solve(system, ratio=ratio) if mounts != "tendon" else ref
    cg = np.array(system.body.cg)
    _check_timestep(float(ref.modes.omega[-1]), timestep, integrator)
    common = dict(mounts=mounts, timestep=timestep, integrator=integrator, geometry=geometry)
    failures = []

    # 1. linearized
    model = mjcf.build_model(system, damping=False, **common)
    m_mj, k_mj = linearize(model, cg)
    tol_lin = LINEAR_RTOL if mounts == "tendon" else WELD_LINEAR_RTOL
    lin = {"mass_rel_error": _rel(m_mj, ref.mass_matrix), "stiffness_rel_error": _rel(k_mj, ref.stiffness_matrix),
           "tolerance": tol_lin}
    lin["passed"] = bool(lin["mass_rel_error"] <= tol_lin and lin["stiffness_rel_error"] <= tol_lin)
    if not lin["passed"]:
        failures.append("linearized M/K differ from the analytic model")

    vec = ref.modes.vectors  # mass-normalized
    largest = ref.shapes("largest")
    freqs = ref.frequencies_hz

    # 2a. per-mode runs + sweep in one batch, 2b. blind run
    rng = np.random.default_rng(seed)
    generic = rng.normal(size=6) * amplitude
    x0 = [amplitude * largest[:, j] for j in range(6)]
    sweep = [f * amplitude * largest[:, j] for j in range(6) for f in SWEEP_FACTORS[1:]]
    traj = simulate.run(model, cg, np.array(x0 + sweep + [generic]), duration=duration, threads=threads)
    q = np.einsum("dm,de,bte->btm", vec, ref.mass_matrix, traj.x)  # modal coordinates
    t = traj.time
    mode_hz, leak = np.empty(6), np.empty(6)
    for j in range(6):
        fit = identify.fit_damped_sine(t, q[j, :, j], f0=freqs[j], damped=False)
        mode_hz[j] = fit.freq_hz
        others = np.delete(np.abs(q[j]).max(axis=0), j)
        leak[j] = float(others.max() / np.abs(q[j, :, j]).max())

    # linearity sweep
    nsw = len(SWEEP_FACTORS) - 1
    lin_modes = []
    for j in range(6):
        fs = [mode_hz[j]] + [identify.fit_damped_sine(t, q[6 + j * nsw + i, :, j], f0=freqs[j], damped=False).freq_hz
                             for i in range(nsw)]
        dev = np.abs(np.array(fs) / mode_hz[j] - 1)
        amps = SWEEP_FACTORS * amplitude
        row = {"max_tested": _amp_units(amps[-1], largest[:, j])}
        for label, level in (("0.1%", 1e-3), ("1%", 1e-2)):
            row[label] = _crossing(amps, dev, level, largest[:, j])
        row["deviation"] = dev.tolist()
        row["amplitudes"] = amps.tolist()
        lin_modes.append(row)

    # blind: ERA on the generic run, decimated to 5 ms (Nyquist 100 Hz); the
    # equilibrium is x = 0 by construction, so no mean is removed (the mean of
    # a finite record of sinusoids is not their offset and would bias ERA)
    step = max(1, int(round(5e-3 / timestep)))
    xb = traj.x[-1, ::step]
    er = identify.era(xb, timestep * step, 6)
    if len(er.freq_hz) != 6:
        raise SimulationError(f"blind identification found {len(er.freq_hz)} modes instead of 6")
    mac_m = identify.mac(er.shapes, largest, weight=ref.mass_matrix)
    mac_u = identify.mac(er.shapes, largest)
    pair = identify.pair_modes(mac_m)  # identified i -> analytic pair[i]
    inv = np.argsort(pair)  # analytic j -> identified inv[j]
    off = mac_m.copy()
    off[np.arange(6), pair] = 0
    blind = {"frequencies_hz": er.freq_hz[inv].tolist(), "mac": mac_m[inv, np.arange(6)].tolist(),
             "max_offdiag_mac": float(off.max()), "damping_ratio": er.damping_ratio[inv].tolist()}
    blind["passed"] = bool(off.max() <= MAC_OFFDIAG_MAX)
    if not blind["passed"]:
        failures.append("blind identification: off-diagonal MAC too large")

    modes = []
    for j in range(6):
        i = inv[j]
        rel = float(mode_hz[j] / freqs[j] - 1)
        brel = float(er.freq_hz[i] / freqs[j] - 1)
        ok = (abs(rel) <= rtol and abs(brel) <= rtol and mac_m[i, j] >= MAC_MIN and leak[j] <= LEAKAGE_MAX)
        modes.append(ModeCheck(mode=j + 1, analytic_hz=float(freqs[j]), mujoco_hz=float(mode_hz[j]), rel_error=rel,
                               leakage=leak[j], blind_hz=float(er.freq_hz[i]), blind_rel_error=brel,
                               mac=float(mac_m[i, j]), mac_unweighted=float(mac_u[i, j]), passed=bool(ok)))
        if not ok:
            failures.append(f"mode {j + 1}")

    # 3. statics
    static = _static_check(system if mounts == "tendon" else ref_system, ref, ratio, common, threads)
    if not static["passed"]:
        failures.append("statics")

    # 4. damping
    damping = _damping_check(ref_system, ref, cg, common, amplitude, threads)
    if not damping["passed"]:
        failures.append("damping")

    frf_result = {}
    if frf:
        frf_result = frf_check(system, excitation=frf_excitation, timestep=timestep, integrator=integrator,
                               threads=threads)
        if not frf_result["passed"]:
            failures.append("forced response")

    backend = {}
    if mounts != "tendon":
        backend = {"frequency_rel_shift": (freqs / truth.frequencies_hz - 1).tolist(),
                   "stiffness_rel_error": _rel(k_mj, truth.stiffness_matrix),
                   "note": "the weld backend makes each mount isotropic (mean rate); checks use that reference"}
    return VerifyResult(mounts=mounts, integrator=integrator, timestep=timestep, rtol=rtol, modes=modes, linear=lin,
                        blind=blind, static=static, damping=damping, linearity={"modes": lin_modes},
                        backend_model_error=backend, frf=frf_result, passed=not failures, failures=failures)


#: Forced-response check: amplitude within 1 percent, phase within 2 degrees.
FRF_AMPLITUDE_RTOL = 1e-2
FRF_PHASE_TOL_DEG = 2.0


def frf_check(system: EngineSystem, *, excitation: str = "torque:y", timestep: float = mjcf.DEFAULT_TIMESTEP,
              integrator: str = mjcf.DEFAULT_INTEGRATOR, amplitude: float = DEFAULT_AMPLITUDE,
              cycles: int = 8, threads: int | None = None) -> dict:
    """Harmonic forced MuJoCo runs (tendon backend, viscous damping only) vs the analytic FRF.

    At 0.7, 1.0 and 1.4 times the damped frequency of the mode that dominates
    the response to ``excitation``, the load ``A F cos(w t)`` is applied through
    ``xfrc_applied`` (sampled at each step's midpoint, which keeps the
    zero-order hold second-order accurate). Runs start on the analytic steady
    state; the complex amplitude of every DOF at ``w`` is fitted together with
    the six damped free modes (any transient), and the dominant DOF's
    amplitude and phase are compared with the analytic ones.
    """
    from engsim.analysis import frf as frf_mod
    exc = frf_mod.parse_excitation(excitation, system)
    m, c, k = linear.mass_matrix(system), linear.viscous_damping_matrix(system), linear.stiffness_matrix(system)
    cm = linear.complex_modes(m, c, k)
    _check_timestep(float(np.abs(cm.eigenvalues).max()), timestep, integrator)
    peaks = frf_mod.frequency_response(system, exc, cm.damped_frequencies_hz, damping="viscous").cg
    mode = int(np.argmax(np.abs(peaks).max(axis=1)))
    f_r = float(cm.damped_frequencies_hz[mode])
    freqs = np.array([0.7 * f_r, f_r, 1.4 * f_r])
    resp = frf_mod.frequency_response(system, exc, freqs, damping="viscous").cg  # (3, 6)
    scale = amplitude / np.abs(resp).max(axis=1)  # load amplitudes: largest DOF = amplitude
    model = mjcf.build_model(system, damping=True, timestep=timestep, integrator=integrator)
    omega = 2 * np.pi * freqs
    duration = cycles / freqs.min()
    nstep = int(round(duration / timestep))
    t_mid = (np.arange(nstep) + 0.5) * timestep
    wrench = scale[:, None, None] * np.cos(omega[:, None] * t_mid[None, :])[..., None] * exc.vector[None, None, :]
    x0 = (scale[:, None] * resp).real
    v0 = (scale[:, None] * 1j * omega[:, None] * resp).real
    traj = simulate.run(model, system.body.cg, x0, v0, duration=nstep * timestep, threads=threads, wrench=wrench)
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
        rows.append({"frequency_hz": float(freqs[i]), "dof": ("X", "Y", "Z", "THETAX", "THETAY", "THETAZ")[j],
                     "analytic_amplitude": float(abs(expected[j])), "mujoco_amplitude": float(abs(y[j])),
                     "amplitude_rel_error": amp_err,
                     "analytic_phase_deg": float(np.degrees(np.angle(expected[j]))),
                     "mujoco_phase_deg": float(np.degrees(np.angle(y[j]))), "phase_error_deg": ph_err,
                     "passed": bool(abs(amp_err) <= FRF_AMPLITUDE_RTOL and abs(ph_err) <= FRF_PHASE_TOL_DEG)})
    return {"excitation": exc.label, "resonance_mode": mode + 1, "points": rows,
            "passed": all(r["passed"] for r in rows)}


def _amp_units(a, shape):
    return {"translation_mm": float(a * np.abs(shape[:3]).max() * 1e3),
            "rotation_mrad": float(a * np.abs(shape[3:]).max() * 1e3)}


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


def _static_check(system, ref, ratio, common, threads):
    """Gravity on, static rates, damped run from the undeflected pose."""
    w1 = float(ref.modes.omega[0])
    m = system.body.mass
    imax = float(np.linalg.eigvalsh(system.body.inertia_array).max())
    # critical-ish damping of the slowest mode: settles in ~1 s, equilibrium unchanged
    extra = [2 * m * w1] * 3 + [2 * imax * w1] * 3
    model = mjcf.build_model(system, gravity=True, preload=False, rate_scale=1.0 / ratio, damping=False,
                             extra_damping=extra, **common)
    traj = simulate.run(model, system.body.cg, np.zeros((1, 6)), duration=4.0, threads=threads)
    final = traj.x[0, -1]
    # the nonlinear run includes the preload's geometric stiffness, which the
    # linear (ENGSIM) deflection leaves out: compare with the corrected one,
    # and report the distance from the linear one too
    expected = properties.static_deflection(system, ratio=ratio, preload_stiffness=True).cg
    linear_cg = ref.static.cg

    def errors(target):
        return (float(np.linalg.norm(final[:3] - target[:3]) / np.linalg.norm(target[:3])),
                float(np.linalg.norm(final[3:] - target[3:]) / np.linalg.norm(target[3:])))

    tr, rot = errors(expected)
    ltr, lrot = errors(linear_cg)
    settled = float(np.abs(traj.v[0, -1]).max())
    return {"ratio": ratio, "analytic_cg": expected.tolist(), "linear_cg": linear_cg.tolist(),
            "mujoco_cg": final.tolist(), "translation_rel_error": tr, "rotation_rel_error": rot,
            "linear_translation_rel_error": ltr, "linear_rotation_rel_error": lrot, "final_speed": settled,
            "reference": "analytic static deflection with the preload geometric stiffness",
            "passed": bool(tr <= STATIC_RTOL and rot <= STATIC_RTOL and settled < 1e-6)}


def _damping_check(system, ref, cg, common, amplitude, threads):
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
    for j in range(6):
        fit = identify.fit_damped_sine(traj.time, q[j, :, j], f0=float(cm.damped_frequencies_hz[j]))
        zeta_mj.append(fit.damping_ratio)
    zeta_mj = np.array(zeta_mj)
    rel = np.abs(zeta_mj / cm.damping_ratios - 1)
    return {"analytic_zeta": cm.damping_ratios.tolist(), "mujoco_zeta": zeta_mj.tolist(), "rel_error": rel.tolist(),
            "analytic_damped_hz": cm.damped_frequencies_hz.tolist(), "passed": bool(np.all(rel <= DAMPING_RTOL))}
