"""The design report: one page of a design's results, its sections in order under a header of its provenance.

:func:`render_report` formats a :class:`engsim.report.html.results.DesignResults` that
:func:`engsim.workflows.report.build_report` computed; it computes nothing itself (plots of the computed
arrays are drawn here, which is formatting).
"""

from __future__ import annotations

from engsim.report.html import checks, inputs, modes, orders, response, statics, videos
from engsim.report.html.includes import include_html, static_html
from engsim.report.html.options import Provenance, ReportResult
from engsim.report.html.page import SvgPlots, escape, page, paragraph, section

__all__ = ["render_report"]


def _header(title, prov: Provenance | None, subtitle) -> str:
    """The title, a line of what the page describes, and the provenance (version, input, SHA-256, date,
    command) when known."""
    o = [f"<h1>{escape(title)}</h1>", f"<div class=muted>{escape(subtitle)}</div>"]
    if prov is not None:
        o.append("<dl class=meta>"
                 f"<dt>engsim</dt><dd>{escape(prov.version)}</dd>"
                 f"<dt>input</dt><dd><code>{escape(prov.input_name)}</code></dd>"
                 f"<dt>SHA-256</dt><dd><code id=input-sha256>{escape(prov.input_sha256)}</code></dd>"
                 f"<dt>date</dt><dd>{escape(prov.date)}</dd>"
                 f"<dt>command</dt><dd><code id=command>{escape(prov.command)}</code></dd></dl>")
    return "\n".join(o)


def _intro(r) -> str:
    """The remarks that belong with the solution and the glance: the numbers a reader looks for first."""
    from engsim.report.text import notes
    sol = r.solution
    glance = [("modes", f"{r.system.n_dof}"),
              ("frequency range", f"{sol.frequencies_hz[0]:.2f}\u2013{sol.frequencies_hz[-1]:.2f} Hz"),
              ("lowest KE purity", f"{min(p for _, p in sol.dominant_dof):.1f} %"),
              ("TRA \u2013 eTRA angle", "none (the engine has fewer than six DOF)" if sol.engine_reduced_reason
               else f"{sol.tra_etra_angle_deg:.2f} deg"),
              ("engine static Z", f"{1000 * sol.static.cg[2]:.2f} mm")]
    if r.verified is not None:
        glance.append(("MuJoCo verification", "PASSED" if r.verified else "FAILED"))
    intro = "".join(paragraph(n) for n in notes(sol))
    return intro + ("<div class=glance>" + "".join(f"<div>{escape(k)}<b>{escape(v)}</b></div>" for k, v in glance)
                    + "</div>")


def _operating_point_html(op, plots) -> str:
    """What the page describes at an operating point, and the operating point itself (``engsim static``'s
    tables of it)."""
    from engsim.report.static import to_dict as static_dict
    return (paragraph("Every table and plot below is at this operating point: mass and stiffness matrices, modes "
                      "and axes of the dynamic tangent (curve slopes times the static ratio, plus the preload's "
                      "geometric stiffness, as engsim solve --case); the damped modes, forced response and idle "
                      "shake of the same tangent (the deflected geometry with the tangent rates and the preload's "
                      "stiffness, as engsim frf --case), whose modes the picture and videos show.")
            + static_html(static_dict([op]), "operating-point", plots))


def _sections(r, plots, incs, step) -> tuple:
    """``([(section id, title, body)], video bytes)``: every section of the page of ``r``, in order."""
    system, sol, options = r.system, r.solution, r.options
    out = [("input", "Input", _intro(r) + inputs.bodies_and_mounts_html(r.given))]
    if r.operating_point is not None:
        out.append(("operating-point", f"Operating point: {r.operating_point.case.name}",
                    _operating_point_html(r.operating_point, plots)))
    out += [("matrices", "Mass and stiffness matrices", inputs.matrices_html(system, sol)),
            ("modes", "Natural frequencies and modes", modes.modes_html(system, sol, r.damped_modes)
             + ("" if r.participation is None else "\n" + modes.participation_html(r.participation)))]
    if r.dynamic is not None:
        out.append(("dynamic-mounts", "Frequency-dependent mounts", modes.dynamic_html(r.dynamic)))
    out.append(("kinetic-energy", "Kinetic energy distribution", modes.kinetic_energy_html(system, sol)))
    step("tables")
    out += [("axes", "Torque roll axis and elastic axes", modes.axes_html(system, sol, r.picture_png)),
            ("statics", "Static deflection and mount forces", statics.statics_html(system, sol, r.static_ratios))]
    step("statics")
    out.append(("frf", "Forced response and transmitted forces", response.frf_html(system, sol, r.responses,
                                                                                    options, plots)))
    missing = ("Not computed: give --idle-rpm RPM for the idle-shake table (the crank train's load at the firing "
               "orders)." if r.excitation is not None else
               "Not computed: give --idle-rpm RPM (and --cylinders N) for the idle-shake table.")
    out.append(("idle", "Idle shake", paragraph(missing) if r.idle is None
                else response.idle_html(sol, r.idle, plots)))
    if r.excitation is not None:
        out.append(("excitation", "Engine excitation", orders.excitation_html(r.excitation)))
    if r.orders is not None:
        out += [("campbell", "Campbell diagram", orders.campbell_html(r.orders, plots)),
                ("order-forces", "Mount forces by order", orders.order_forces_html(r.orders, plots))]
    if r.design is not None:
        out.append(("design", "Design targets", checks.design_targets_html(r.design)))
    if r.verification is not None:
        out.append(("verify", "MuJoCo verification", checks.verification_html(r.verification)))
    video_bytes = 0
    if r.videos is not None:
        body, video_bytes = videos.videos_html(r.videos, options)
        out.append(("videos", "Mode videos", body))
    for k, inc in enumerate(incs, start=1):
        out.append((f"included-{k}", f"Included: {inc.name}", include_html(inc, k, plots)))
    step("page")
    return out, video_bytes


def render_report(results, *, prov: Provenance | None = None, includes=(), progress_step=None) -> tuple:
    """The design report of ``results`` (:class:`engsim.report.html.results.DesignResults`) as one HTML string,
    and its :class:`engsim.report.html.options.ReportResult`.

    ``prov``: the header's provenance (None: none); ``includes``: :class:`engsim.report.html.includes.Include`
    files shown after the design's sections; ``progress_step(stage)``, optional, is called as the tables, the
    statics and the whole page are laid out.
    """
    step = progress_step or (lambda stage: None)
    system = results.system
    plots = SvgPlots()
    try:
        parts, video_bytes = _sections(results, plots, tuple(includes), step)
    finally:
        plots.close()
    toc = [(sid, title) for sid, title, _ in parts]
    title = system.title or "engsim design report"
    sub = (f"engsim design report: {system.n_bodies} bod{'y' if system.n_bodies == 1 else 'ies'}, "
           f"{system.n_mounts} mounts, {system.n_dof} DOF; gravity {system.gravity:g} m/s^2; SI units unless a "
           "column says otherwise")
    text = page(title, _header(title, prov, sub), toc, "\n".join(section(s, t, b) for s, t, b in parts))
    result = ReportResult(sections=tuple(s for s, _ in toc), verified=results.verified, video_bytes=video_bytes,
                          bytes=len(text.encode("utf-8")), includes=tuple(i.kind for i in includes))
    return text, result
