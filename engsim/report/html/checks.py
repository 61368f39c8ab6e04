"""Checks of the design: the MuJoCo cross-validation (at rest or at an operating point) and a design file's
targets evaluated at this design."""

from __future__ import annotations

import math

from engsim.report.html.page import escape, finite, fmt, paragraph, table, verdict

__all__ = ["verification_html", "design_targets_html"]


def verification_html(d: dict) -> str:
    """The MuJoCo cross-validation tables of a verification's dict (``engsim verify --json``'s, also an included
    ``verify.json``): the verdict, every check, every mode, the forced-response runs."""
    ok = bool(d.get("passed"))
    how = ", ".join(t for t in (f"mounts={d['mounts']}" if "mounts" in d else "",
                                f"{d.get('integrator', '')} dt={d['timestep']:g} s" if finite(d.get("timestep"))
                                else "", f"rtol={d['rtol']:g}" if finite(d.get("rtol")) else "") if t)
    o = [f"<p><span class=\"verdict {'pass' if ok else 'fail'}\">{'PASSED' if ok else 'FAILED'}</span> "
         f"<span class=muted>{escape(how)}</span></p>"]
    if d.get("failures"):
        o.append("<ul>" + "".join(f"<li class=fail>{escape(f)}</li>" for f in d["failures"]) + "</ul>")
    if "equilibrium" in d:
        return "\n".join(o) + _case_verification_html(d)
    lin = d.get("linearized") or {}
    checks = []
    if lin:
        checks.append(["linearized MuJoCo M and K vs analytic",
                       f"M {fmt(lin.get('mass_rel_error'), '.2e')}, K {fmt(lin.get('stiffness_rel_error'), '.2e')}",
                       fmt(lin.get("tolerance"), ".0e"), verdict(lin.get("passed"))])
    bl = d.get("blind") or {}
    if bl:
        checks.append(["blind identification (ERA): max off-diagonal MAC", fmt(bl.get("max_offdiag_mac"), ".2e"),
                       "", verdict(bl.get("passed"))])
    st = d.get("static") or {}
    if st:
        checks.append([f"statics (gravity on, ratio {st.get('ratio', '?')}, settled)",
                       f"translation {fmt(st.get('translation_rel_error'), '.2e')}, rotation "
                       f"{fmt(st.get('rotation_rel_error'), '.2e')}", "", verdict(st.get("passed"))])
    dm = d.get("damping") or {}
    if dm:
        err = [abs(x) for x in dm.get("rel_error", []) if finite(x)]
        checks.append(["damping ratios (viscous)", fmt(max(err) if err else None, ".2e"), "",
                       verdict(dm.get("passed"))])
    fr = d.get("frf")
    if fr:
        checks.append([f"forced response ({fr.get('excitation', '')}, around mode {fr.get('resonance_mode', '?')})",
                       f"{len(fr.get('points', []))} harmonic runs", "", verdict(fr.get("passed"))])
    if checks:
        o.append(table(["check", "error", "tolerance", "result"], checks, tid="verify-checks",
                       caption="MuJoCo cross-validation checks"))
    modes = d.get("modes") or []
    if modes:
        many = "dominant_dof" in modes[0]
        head = ["mode", "analytic (Hz)", "MuJoCo (Hz)", "rel. error", "leakage", "blind ERA (Hz)", "MAC (M)", "result"]
        rows = []
        for m in modes:
            row = [m.get("mode"), m.get("analytic_hz"), m.get("mujoco_hz"), m.get("rel_error"), m.get("leakage"),
                   m.get("blind_hz"), m.get("mac"), verdict(m.get("passed"))]
            if many:
                row.append(f"{m.get('dominant_dof', '')} {fmt(m.get('dominant_ke_percent'), '.0f')}%")
            rows.append(row)
        o.append(table(head + (["largest KE share"] if many else []), rows,
                       formats=[".0f", ".6f", ".6f", ".2e", ".1e", ".5f", ".5f", None, None], tid="verify-modes",
                       caption="Every mode: analytic vs MuJoCo (linearized) and blind identification"))
    if fr and fr.get("points"):
        rows = [[p.get("frequency_hz"), p.get("dof"), p.get("analytic_amplitude"), p.get("mujoco_amplitude"),
                 p.get("amplitude_rel_error"), p.get("phase_error_deg"), verdict(p.get("passed"))]
                for p in fr["points"]]
        o.append(table(["Hz", "DOF", "analytic", "MuJoCo", "amplitude error", "phase error (deg)", "result"], rows,
                       formats=[".3f", None, ".4e", ".4e", ".1e", ".3f", None], tid="verify-frf",
                       caption="Forced response: harmonic MuJoCo runs vs the analytic FRF"))
    return "\n".join(o)


def _case_verification_html(d: dict) -> str:
    """``engsim verify --case``'s checks: MuJoCo settled vs the Newton equilibrium, MuJoCo linearized
    there vs the static tangent, free vibration about the loaded state."""
    eq, lin = d.get("equilibrium") or {}, d.get("linearized") or {}
    o = [paragraph(f"load case {d.get('case', '?')}: MuJoCo with the static curves, settled under the load")]
    checks = [["settled MuJoCo vs Newton equilibrium (largest mount force error / largest force)",
               fmt(eq.get("rel_error"), ".2e"), fmt(eq.get("tolerance"), ".0e"), verdict(eq.get("passed"))],
              ["MuJoCo linearized vs analytic static tangent (M, K)",
               f"M {fmt(lin.get('mass_rel_error'), '.2e')}, K {fmt(lin.get('stiffness_rel_error'), '.2e')}",
               fmt(lin.get("tolerance"), ".0e"), verdict(lin.get("passed"))],
              ["static-tangent frequencies (linearized)", fmt(lin.get("freq_rel_error"), ".2e"),
               fmt(lin.get("freq_tolerance"), ".0e"), ""]]
    o.append(table(["check", "error", "tolerance", "result"], checks, tid="verify-checks",
                   caption="MuJoCo cross-validation at the operating point"))
    rows = [[m.get("mode"), m.get("analytic_hz"), m.get("mujoco_hz"), m.get("rel_error"), m.get("fit_bound"),
             verdict(m.get("passed"))] for m in d.get("modes") or []]
    if rows:
        o.append(table(["mode", "static tangent (Hz)", "MuJoCo free vibration (Hz)", "rel. error", "fit bound",
                        "result"], rows, formats=[".0f", ".6f", ".6f", ".2e", ".1e", None], tid="verify-modes",
                       caption="Free vibration about the loaded state (small amplitude)"))
    if d.get("notes"):
        o.append("".join(paragraph(n) for n in d["notes"]))
    return "\n".join(o)


def design_targets_html(targets) -> str:
    """A design file's objective and constraints at this design (``targets``:
    :class:`engsim.report.html.results.DesignTargets`), each constraint entry met or missed."""
    spec, ev = targets.spec, targets.evaluation
    o = [paragraph(f"Design file {spec.path}: objective {spec.objective.sense} {spec.objective.name} = "
                   f"{fmt(ev.objective, '.6g')}; this design is "
                   + ("feasible (every constraint met)." if ev.feasible else "NOT feasible (a constraint is missed)."),
                   "note" if ev.feasible else "fail"),
         paragraph("Values outside a variable's bounds are evaluated at their projection into the bounds, as "
                   "engsim optimize starts from them.")]
    rows = []
    for c in ev.constraints:
        missed = {m[0] for m in c.misses}
        for j, label in enumerate(c.labels):
            lo, hi = c.min[j], c.max[j]
            if not math.isfinite(lo) and not math.isfinite(hi):
                continue
            rows.append([c.quantity + (f" by {c.by}" if c.by else ""), label, float(c.values[j]),
                         lo if math.isfinite(lo) else None, hi if math.isfinite(hi) else None,
                         verdict(label not in missed)])
    o.append(table(["constraint", "entry", "value (SI)", "min", "max", "met"], rows,
                   formats=[None, None, ".6g", ".6g", ".6g", None], tid="design-constraints",
                   caption="The design file's constraints at this design"))
    return "\n".join(o)
