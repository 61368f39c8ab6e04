"""Text table of a MuJoCo cross-validation (:class:`engsim.sim.verify.VerifyResult`).

Imports nothing from the MuJoCo side: it reads the result's attributes only.
"""

from __future__ import annotations

from engsim.versions import format_environment

__all__ = ["format_table", "format_case_table"]


def _verdict(ok) -> str:
    return "pass" if ok else "FAIL"


def _unverified_lines(r) -> list:
    """The report's list of what the run does not verify (none: no lines)."""
    return ["", "not verified by this run:"] + [f"  - {line}" for line in r.unverified] if r.unverified else []


def format_table(result) -> str:
    """The table ``engsim verify`` prints: linearized check, one row per mode
    (all 6n), blind identification, statics (every body), damping, linearity
    limit, backend error, forced response and the verdict."""
    if hasattr(result, "equilibrium"):  # verify --case: a CaseVerifyResult
        return format_case_table(result)
    r = result
    many = r.n_bodies > 1
    lin = r.linear
    o = [f"engsim verify  (mounts={r.mounts}, {r.integrator} dt={r.timestep:g} s, rtol={r.rtol:g})"]
    if r.options.mjcf is not None:
        o.append(f"checking the MJCF file {r.options.mjcf} as it is"
                 + (f"; the scene adds {len(r.scene)}: " + ", ".join(r.scene) if r.scene else
                    "; nothing beside the model"))
    if many:
        o.append(f"{r.n_bodies} bodies ({', '.join(r.body_names)}), {len(r.dof_names)} DOF")
    o += format_environment()
    o += ["",
          f"linearized MuJoCo vs analytic: M rel err {lin.mass_rel_error:.2e}, "
          f"K rel err {lin.stiffness_rel_error:.2e} (tol {lin.tolerance:.0e})  {_verdict(lin.passed)}", "",
          f"{'mode':>4} {'analytic Hz':>12} {'MuJoCo Hz':>12} {'rel error':>10} {'leakage':>9} "
          f"{'blind Hz':>10} {'MAC(M)':>8} {'pass':>5}" + (f"  {'largest KE share':<18}" if many else "")]
    for m in r.modes:
        o.append(f"{m.mode:4d} {m.analytic_hz:12.6f} {m.mujoco_hz:12.6f} {m.rel_error:10.2e} {m.leakage:9.1e} "
                 f"{m.blind_hz:10.5f} {m.mac:8.5f} {_verdict(m.passed):>5}"
                 + (f"  {m.dominant_dof} {m.dominant_ke_percent:.0f}%" if many else ""))
    runs, clusters = r.blind.runs, r.clusters
    extra = [c for c in r.blind.clusters if c not in clusters]
    together = ("; " + ", ".join("modes " + "-".join(str(j + 1) for j in c) for c in extra)
                + " judged together: the record is shorter than their beat") if extra else ""
    o.append(f"blind identification (ERA{f', {runs} runs' if runs > 1 else ''}{together}): max off-diagonal "
             f"MAC(M) {r.blind.max_offdiag_mac:.2e}  {_verdict(r.blind.passed)}")
    if clusters:
        o.append(f"clusters of close modes (within rtol {r.rtol:g} of each other; judged as subspaces, MAC(M) the "
                 "subspace's, and as sets of frequencies): "
                 + ", ".join("modes " + "-".join(str(j + 1) for j in c)
                             + f" ({r.modes[c[0]].analytic_hz:.4g} Hz)" for c in clusters))
    s = r.static
    if not s.verified:
        o += ["", f"statics: {s.reference}"]
    ratios = sorted(set(s.mount_ratios or (s.ratio,)))
    ratio_text = f"ratio {s.ratio:g}" if ratios == [s.ratio] else "ratios " + ", ".join(f"{x:g}" for x in ratios)
    if s.verified and r.options.mjcf is not None:
        o += ["", f"statics (the file under its gravity, settled and polished) vs {s.reference}: translation error "
                  f"{s.translation_rel_error:.2e}, rotation error {s.rotation_rel_error:.2e} (tol {s.tolerance:g})  "
                  f"{_verdict(s.passed)}" + (f"  [{s.engine.name}]" if many else "")]
    elif s.verified:
        o += ["", f"statics ({ratio_text}, gravity on, settled and polished) vs the finite-rotation equilibrium: "
                  f"translation error {s.translation_rel_error:.2e}, rotation error {s.rotation_rel_error:.2e} "
                  f"(tol {s.tolerance:g})  {_verdict(s.passed)}" + (f"  [{s.engine.name}]" if many else "")]
    if many and s.verified:
        for b in s.bodies[1:]:
            o.append(f"{'':48}translation error {b.translation_rel_error:.2e}, rotation error "
                     f"{b.rotation_rel_error:.2e}  [{b.name}]")
    if s.verified and r.options.mjcf is None:
        o.append(f"  (ENGSIM's linear deflection, not judged, differs from it by "
                 f"{s.linear_translation_rel_error:.2e} / {s.linear_rotation_rel_error:.2e}"
                 + (", engine" if many else "") + "; errors relative to each body's deflection)")
    d = r.damping
    o += ["", f"damping (viscous):  mode  analytic zeta  MuJoCo zeta  rel error  {r.integrator + ' zeta':>11}  rel error"]
    for i, (za, zm, e, zi, ei) in enumerate(zip(d.analytic_zeta, d.mujoco_zeta, d.rel_error, d.integrator_zeta,
                                                d.integrator_rel_error)):
        o.append(f"{'':20}{i + 1:4d}  {za:12.5f}  {zm:11.5f}  {e:9.2e}  {zi:11.5f}  {ei:9.2e}")
    o.append(f"{'':20}(tol {d.tolerance:g} against the {r.integrator}-integrated analytic modes)  {_verdict(d.passed)}")
    o += ["", "linearity limit (amplitude where the frequency departs by 0.1 % / 1 %):"]
    for i, row in enumerate(r.linearity.modes):
        cells = []
        for label, lim in (("0.1%", row.limit_0p1), ("1%", row.limit_1)):
            cells.append(f"{label}: " + (f"{lim.translation_mm:.3g} mm / {lim.rotation_mrad:.3g} mrad" if lim else
                                         f"not reached up to {row.max_tested.translation_mm:.3g} mm / "
                                         f"{row.max_tested.rotation_mrad:.3g} mrad"))
        o.append(f"  mode {i + 1}: " + "; ".join(cells))
    if r.backend_model_error is not None:
        b = r.backend_model_error
        o += ["", f"backend model error ({r.mounts} vs the real analytic model): frequency shifts "
                  + ", ".join(f"{v * 100:+.2f}%" for v in b.frequency_rel_shift)
                  + f"; K rel err {b.stiffness_rel_error:.2e}"]
    if r.frf is not None and getattr(r.frf, "kind", None) == "dwell":
        o += [""] + format_dwell(r.frf)
    elif r.frf is not None:
        f = r.frf
        width = max([7] + [len(p.dof) for p in f.points])
        o += ["", f"forced response ({f.excitation}, viscous damping, around mode {f.resonance_mode}):",
              f"  {'Hz':>8} {'DOF':>{width}} {'analytic':>11} {'MuJoCo':>11} {'amp err':>9} {'phase err':>10}"]
        for p in f.points:
            o.append(f"  {p.frequency_hz:8.3f} {p.dof:>{width}} {p.analytic_amplitude:11.4e} "
                     f"{p.mujoco_amplitude:11.4e} {p.amplitude_rel_error:9.1e} {p.phase_error_deg:9.3f}d "
                     f"{_verdict(p.passed)}")
    o += _unverified_lines(r) + ["", "PASSED" if r.passed else "FAILED: " + "; ".join(r.failures)]
    return "\n".join(o) + "\n"


def format_dwell(d) -> list:
    """Lines of the sine-dwell check of lumped mount models (:class:`engsim.sim.hydro.DwellCheck`)."""
    tol = d.to_dict()["tolerances"]  # the check's own tolerances, as its JSON states them
    amp_tol, phase_tol, peak_tol, floor = (tol["amplitude_rel"], tol["phase_deg"], tol["peak_rel"],
                                           tol["force_floor"])
    o = [f"forced response: MuJoCo sine dwell of the lumped mount models ({d.excitation}; {len(d.frequencies_hz)} "
         f"frequencies {d.frequencies_hz[0]:.3f} .. {d.frequencies_hz[-1]:.3f} Hz, {d.run_seconds:.3g} s each, "
         f"{d.integrator} dt={d.timestep:g} s)"]
    for a, kind, res in d.fitted:
        o.append(f"  {a}: its table is not a time-domain model; checked as the fitted {kind} model "
                 f"(RMS residual {res:.2e})")
    o.append(f"  transmitted force (force on the base, every mount, each local component >= {floor:g} of the "
             f"largest) vs the analytic k*(f) response:")
    o.append(f"  {'Hz':>8} {'worst amp err':>14} {'worst phase err':>16}  (tol {amp_tol:g}, "
             f"{phase_tol:g} deg)")
    for f in d.frequencies_hz:
        pts = [p for p in d.points if p.frequency_hz == f and p.judged]
        amp = max(abs(p.amplitude_rel_error) for p in pts)
        ph = max(abs(p.phase_error_deg) for p in pts)
        o.append(f"  {f:8.3f} {amp:14.2e} {ph:15.4f}d {_verdict(all(p.passed for p in pts))}")
    o.append(f"  worst: amplitude {d.worst_amplitude_rel_error:.2e}, phase {d.worst_phase_error_deg:.4f} deg")
    o.append(f"  loss-angle peak from a rational fit through the dwell points' MuJoCo k*(f) (tol {peak_tol:g}):")
    for p in d.peaks:
        if not p.judged:
            o.append(f"  {p.mount}.{p.axis} ({p.model}): on a moving base, not judged (its forces are)")
            continue
        o.append(f"  {p.mount}.{p.axis} ({p.model}): analytic {p.analytic_peak_hz:.4f} Hz "
                 f"({p.analytic_peak_loss_angle_deg:.2f} deg), MuJoCo fit {p.mujoco_peak_hz:.4f} Hz, rel err "
                 f"{p.rel_error:+.2e} {_verdict(p.passed)}")
    for note in d.notes:
        o.append(f"  note: {note}")
    return o


def format_case_table(result) -> str:
    """The table of ``engsim verify --case NAME`` (:class:`engsim.sim.case_check.CaseVerifyResult`):
    equilibrium, linearized tangent, free vibration per static-tangent mode, dynamic-tangent frequencies."""
    r = result
    e, lin = r.equilibrium, r.linear
    o = [f"engsim verify --case {r.case}  (static curves, {r.integrator} dt={r.timestep:g} s)",
         *format_environment(), "",
         f"equilibrium: settled MuJoCo ({e.settle_time_s:g} s, final speed {e.final_speed:.1e}) vs Newton: largest "
         f"mount-force error {e.max_force_error:.3g} N = {e.rel_error:.2e} of the largest mount force "
         f"{e.largest_force:.1f} N (tol {e.tolerance:g})  {_verdict(e.passed)}",
         f"linearized at MuJoCo's equilibrium ({lin.newton_distance:.1e} from Newton's) vs the analytic static "
         f"tangent: M rel err {lin.mass_rel_error:.2e}, K rel err {lin.stiffness_rel_error:.2e} (tol "
         f"{lin.tolerance:.0e}; K asymmetry {lin.stiffness_asymmetry:.1e}), frequencies {lin.freq_rel_error:.2e} "
         f"(tol {lin.freq_tolerance:.0e})  {_verdict(lin.passed)}", "",
         f"{'mode':>4} {'static-tangent Hz':>18} {'MuJoCo Hz':>12} {'rel error':>10} {r.integrator + ' Hz':>12} "
         f"{'rel error':>10} {'amplitude':>10} {'pass':>5} {'dynamic-tangent Hz':>19}"]
    for m, fd in zip(r.modes, r.dynamic_hz):
        o.append(f"{m.mode:4d} {m.analytic_hz:18.6f} {m.mujoco_hz:12.6f} {m.rel_error:10.2e} {m.integrator_hz:12.6f} "
                 f"{m.integrator_rel_error:10.2e} {m.amplitude:10.1e} {_verdict(m.passed):>5} {fd:19.4f}")
    o.append(f"  (free vibration about the loaded state, passed against the {r.integrator}-integrated analytic mode; "
             "the dynamic-tangent modes, slopes x ratio + preload, are analytic)")
    for note in r.notes[1:]:
        o.append(f"note: {note}")
    o += _unverified_lines(r) + ["", "PASSED" if r.passed else "FAILED: " + "; ".join(r.failures)]
    return "\n".join(o) + "\n"
