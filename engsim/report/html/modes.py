"""The modes: natural frequencies with the damped ones beside them, the frequency-dependent mounts and their
effective frequencies, the kinetic-energy distribution, and the elastic and torque roll axes."""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np

from engsim.analysis import properties
from engsim.report.dynamic_stiffness import shown_parameters
from engsim.report.html.page import FREQUENCY_DECIMALS, free_dof_labels, heat_table, paragraph, table
from engsim.report.text import shown_matrix

__all__ = ["modes_html", "participation_html", "dynamic_html", "kinetic_energy_html", "axes_html"]


def modes_html(system, sol, cm) -> str:
    """The frequency table (with ``cm``, the damped modes paired by frequency) and the mode shapes."""
    names = free_dof_labels(system)  # the free DOF (all of them when each body has six)
    dom = sol.dominant_dof
    multi = system.n_bodies > 1
    head = ["mode", "frequency (Hz)", "dominant DOF", "KE purity (%)"]
    if cm is not None:
        head += ["damped frequency (Hz)", "damping ratio"]
    if multi:
        head += [f"{b} KE (%)" for b in system.body_names]
    rows = []
    damped = {}
    if cm is not None:
        nat = np.asarray(cm.natural_frequencies_hz)
        for i, f in enumerate(sol.frequencies_hz):  # pair the damped modes with the undamped by frequency
            if len(nat):
                j = int(np.argmin(np.abs(nat - f)))
                if abs(nat[j] - f) <= 0.05 * f:
                    damped[i] = (float(cm.damped_frequencies_hz[j]), float(cm.damping_ratios[j]))
    for i, (f, (d, pct)) in enumerate(zip(sol.frequencies_hz, dom)):
        row = [i + 1, float(f), d, pct]
        if cm is not None:
            row += list(damped.get(i, (None, None)))
        if multi:
            row += list(map(float, sol.body_kinetic_energy_percent[i]))
        rows.append(row)
    fmts = [".0f", f".{FREQUENCY_DECIMALS}f", None, ".1f"] + ([f".{FREQUENCY_DECIMALS}f", ".4f"] if cm else [])
    fmts += [".1f"] * (system.n_bodies if multi else 0)
    o = [table(head, rows, formats=fmts, tid="frequencies", sortable=True,
               caption="Natural frequencies (undamped), dominant DOF and its share of the mode's kinetic energy "
                       "(KE purity; full mass matrix)" + ("; damped modes with the mounts' damping" if cm else ""))]
    if cm is not None and len(getattr(cm, "overdamped_rates", ())):
        o.append(paragraph(f"{len(cm.overdamped_rates) // 2} overdamped mode(s): no oscillation, decay rates "
                           + ", ".join(f"{r:.4g}" for r in cm.overdamped_rates) + " 1/s."))
    shapes = shown_matrix(sol.shapes("largest"))  # round-off as 0 (no "-0.0000")
    rows = [[n] + list(map(float, shapes[i])) for i, n in enumerate(names)]
    o.append("<details><summary>Mode shapes (columns are modes; largest DOF = +1; m and rad)</summary>"
             + table(["DOF"] + [f"mode {j + 1}" for j in range(system.n_dof)], rows,
                     formats=[None] + [".4f"] * system.n_dof, tid="mode-shapes") + "</details>")
    return "\n".join(o)


def participation_html(p) -> str:
    """The modes' shares of the six unit loads at the engine's C.G.
    (:class:`engsim.analysis.participation.UnitLoadParticipation`): a row per mode."""
    head = ["mode", "frequency (Hz)"] + [f"{load} share (%)" for load in p.loads]
    rows = [[i + 1, float(f)] + [float(v) for v in p.share_percent[:, i]]
            for i, f in enumerate(p.natural_frequencies_hz)]
    rows.append(["compliance", None] + [float(c) for c in p.compliance])
    return (paragraph("Modal participation: each mode's share of the static response to a unit force along, or a "
                      "unit torque about, each axis at the engine's C.G. (its part of the load's work Fᵀx; a "
                      "column sums to 100). The last row is the compliance Fᵀx: m/N for a force, rad/(N m) "
                      "for a torque.")
            + table(head, rows, formats=[None, f".{FREQUENCY_DECIMALS}f"] + [".4g"] * len(p.loads),
                    tid="modal-participation", caption="Modal participation of the unit loads at the C.G."))


def dynamic_html(dynamic) -> str:
    """The mount axes with a frequency-dependent stiffness (tables, hydraulic and Maxwell models: issue 12),
    their loss-angle peaks, and the effective natural frequencies beside the reference-rate ones
    (``dynamic``: :class:`engsim.report.html.results.DynamicMounts`)."""
    rows = []
    for peak in dynamic.axes:
        ax, mdl = peak.axis, peak.axis.model
        if mdl.kind == "table":
            what = (f"table of {len(mdl.frequency_hz)} rows, {mdl.frequency_hz[0]:g} to {mdl.frequency_hz[-1]:g} Hz"
                    + (f" ({Path(mdl.source).name})" if mdl.source else ""))
        else:
            what = ", ".join(f"{f} = {getattr(mdl, f):.6g}" for f in shown_parameters(mdl)) + " (SI)"
        rows.append([ax.label, mdl.kind, what, peak.peak_hz, peak.peak_loss_deg])
    o = [table(["mount axis", "model", "parameters", "loss-angle peak (Hz)", "peak loss angle (deg)"], rows,
               formats=[None, None, None, ".3f", ".2f"], tid="dynamic-axes",
               caption="Mount axes with a frequency-dependent complex stiffness k*(f) = k'(f) (1 + i tan delta(f)); "
                       "the forced response on this page uses k*(f) at every frequency")]
    eff = dynamic.effective
    rows = [[j + 1, float(r), float(e), bool(c)] for j, (r, e, c) in
            enumerate(zip(eff.reference_hz, eff.effective_hz, eff.converged))]
    o.append(table(["mode", "reference rates (Hz)", "effective (Hz)", "converged"], rows,
                   formats=[".0f", f".{FREQUENCY_DECIMALS}f", f".{FREQUENCY_DECIMALS}f", None], tid="effective",
                   caption="Effective natural frequencies: each modelled axis at its storage stiffness k'(f) at the "
                           "mode's own frequency (a fixed point per mode), beside the reference-rate ones"))
    o.append(paragraph("Damped (complex) modes need frequency-independent mounts, so the frequency table above has "
                       "no damped columns for this design; engsim dynamic-stiffness plots each axis's |k*| and loss "
                       "angle."))
    return "\n".join(o)


def kinetic_energy_html(system, sol) -> str:
    """The share of each mode's kinetic energy by DOF (and, with several bodies, by body) as heat maps."""
    labels = [f"{i + 1}: {f:.2f} Hz" for i, f in enumerate(sol.frequencies_hz)]
    body = heat_table(sol.kinetic_energy_percent, labels, free_dof_labels(system),
                      "ke", caption="Share of each mode's kinetic energy by DOF (%; dominant outlined)")
    if system.n_bodies > 1:
        body += heat_table(sol.body_kinetic_energy_percent, [f"{i + 1}" for i in range(system.n_dof)],
                           list(system.body_names), "ke-bodies",
                           caption="Share of each mode's kinetic energy by body (%)")
    return body


def axes_html(system, sol, picture_png) -> str:
    """The axes picture (PNG bytes, or None: none) and the table of the center of elasticity, the elastic
    axes, the torque roll axis and the elastic TRA, with the angle between the two roll axes."""
    o = []
    if sol.engine_reduced_reason:  # no axes: the system at rest and the reason
        if picture_png is not None:
            uri = "data:image/png;base64," + base64.b64encode(picture_png).decode("ascii")
            o.append(f'<figure><img id=axes-picture src="{uri}" alt="the system at rest" width=960>'
                     "<figcaption>The system at rest</figcaption></figure>")
        o.append(paragraph(sol.engine_reduced_reason[0].upper() + sol.engine_reduced_reason[1:] + "."))
        return "\n".join(o)
    if picture_png is not None:
        uri = "data:image/png;base64," + base64.b64encode(picture_png).decode("ascii")
        o.append(f'<figure><img id=axes-picture src="{uri}" alt="elastic axes and torque roll axis" width=960>'
                 "<figcaption>The engine at rest: elastic axes E1 E2 E3 at the center of elasticity (CE) and the "
                 "torque roll axis (TRA) through the C.G. (engsim picture --axes)</figcaption></figure>")
    rows = [["center of elasticity (from the C.G.)", *map(float, sol.elastic.point), "m"]]
    for i, a in enumerate(shown_matrix(sol.elastic.axes)):
        rows.append([f"elastic axis E{i + 1}", *map(float, a), "unit"])
    rows.append([f"torque roll axis (torque about {_axis_label(sol.crank_axis)})", *map(float, sol.torque_axis),
                 "unit"])
    rows.append(["elastic torque roll axis", *map(float, sol.etra.direction), "unit"])
    rows.append(["eTRA point nearest the C.G. (from the C.G.)", *map(float, sol.etra.point), "m"])
    o.append(table(["", "X", "Y", "Z", "unit"], rows, formats=[None, ".5f", ".5f", ".5f", None], tid="axes-table",
                   caption="Center of elasticity, elastic axes, torque roll axis (TRA) and elastic TRA"
                           + (" (the engine's, other bodies clamped)" if system.n_bodies > 1 else "")))
    proj = properties.projected_angles_deg(sol.torque_axis, sol.etra.direction)
    o.append(paragraph(f"Angle between the TRA and the elastic TRA: {sol.tra_etra_angle_deg:.2f} deg (projected: "
                       + ", ".join(f"{k.upper()} {'-' if v is None else f'{v:.2f}'} deg" for k, v in proj.items())
                       + f"); eTRA distance from the C.G. {sol.etra.cg_distance * 1000:.1f} mm."))
    return "\n".join(o)


def _axis_label(axis):
    """``X``, ``Y`` or ``Z`` for a unit axis, else its components."""
    for i, n in enumerate("XYZ"):
        if np.allclose(axis, np.eye(3)[i]):
            return n
    return "(" + ", ".join(f"{v:.3f}" for v in axis) + ")"
