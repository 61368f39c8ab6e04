"""The forced response: per unit excitation the peak C.G. response, the named points' peak response and the
transmitted forces with their plots,
and the idle shake (isolation of every mode, mount forces and motion per firing harmonic)."""

from __future__ import annotations

import numpy as np

from engsim.model.system import GROUND, dof_names
from engsim.report.html.page import FREQUENCY_DECIMALS, escape, paragraph, table

__all__ = ["frf_html", "idle_html"]

#: The unit of each DOF's displacement (per unit excitation: N or N*m appended).
_DOF_UNITS = ("m", "m", "m", "rad", "rad", "rad")


def frf_html(system, sol, responses, options, plots) -> str:
    """Per forced response of ``responses`` (one per ``options.excitations``): the peak C.G. response and the
    peak transmitted forces per unit excitation, the FRF plot of every body and the mount-force plot."""
    from engsim.report import plots as P
    o = []
    for k, resp in enumerate(responses):
        exc, freqs = resp.excitation, resp.frequencies_hz
        names = list(dof_names(system.body_names, bare_single_body=True))
        unit_per = "m" if resp.is_base_input else "N*m" if not np.any(exc.wrench[:3]) else "N"  # base: per metre
        units = [u + "/" + unit_per for u in _DOF_UNITS * system.n_bodies]
        peak = np.argmax(np.abs(resp.cg), axis=0)
        rows = [[n, float(abs(resp.cg[peak[j], j])), float(freqs[peak[j]]), units[j]] for j, n in enumerate(names)]
        o.append(f"<h3>{escape(exc.label)} ({options.damping} damping, {options.fmin:g}\u2013{options.fmax:g} Hz, "
                 f"{len(freqs)} frequencies)</h3>")
        o.append(table(["DOF", "peak |x|", "at (Hz)", "unit"], rows, formats=[None, ".4e", ".3f", None],
                       tid=f"frf-peaks-{k + 1}", caption="Peak C.G. response per unit excitation"))
        gpk = np.argmax(np.abs(resp.ground_force), axis=0)
        ground = ", ".join(n for n, b in zip(resp.mount_names, resp.mount_bases) if b == GROUND)
        rows = [[ax, float(abs(resp.ground_force[gpk[j], j])), float(freqs[gpk[j]]), f"N/{unit_per}"]
                for j, ax in enumerate(("FX", "FY", "FZ"))]
        mf = np.linalg.norm(np.abs(resp.mount_forces), axis=2)
        mpk = np.argmax(mf, axis=0)
        rows += [[f"{n} resultant", float(mf[mpk[i], i]), float(freqs[mpk[i]]), f"N/{unit_per}"]
                 for i, n in enumerate(resp.mount_names)]
        o.append(table(["force", "peak", "at (Hz)", "unit"], rows, formats=[None, ".4e", ".3f", None],
                       tid=f"frf-forces-{k + 1}",
                       caption=f"Peak transmitted force per unit excitation (into the ground: sum over {ground})"))
        if len(resp.point_labels):
            o.append(_points_table(resp, unit_per, k))
        for b in system.body_names:
            o.append(plots.figure(P.plot_frf, resp, sol.frequencies_hz, body=b,
                                  caption=f"Frequency response of the {b} C.G. (magnitude and phase; natural "
                                          "frequencies dashed)"))
        o.append(plots.figure(P.plot_mount_forces, resp, None, sol.frequencies_hz,
                              caption="Force each mount transmits to its base side, and the sum into the ground"))
    return "\n".join(o)


def _points_table(resp, unit_per, k) -> str:
    """The named points' peak displacement, velocity and acceleration (resultants) per unit excitation."""
    freqs = resp.frequencies_hz
    rows = []
    for what, arr, unit in (("displacement", resp.points, "m"), ("velocity", resp.point_velocity(), "m/s"),
                            ("acceleration", resp.point_acceleration(), "m/s\u00b2")):
        mag = np.linalg.norm(np.abs(arr), axis=2)
        for i, (lab, body) in enumerate(zip(resp.point_labels, resp.point_bodies)):
            j = int(np.argmax(mag[:, i]))
            rows.append([lab, body, what, float(mag[j, i]), float(freqs[j]), f"{unit}/{unit_per}"])
    return table(["point", "body", "response", "peak |x|", "at (Hz)", "unit"], rows,
                 formats=[None, None, None, ".4e", ".3f", None], tid=f"frf-points-{k + 1}",
                 caption="Peak response of the named points ([[points]]) per unit excitation (resultant of the "
                         "three global components)")


def idle_html(sol, idle, plots) -> str:
    """The idle shake ``idle`` (:class:`engsim.analysis.frf.IdleShake`): the isolation of every mode from the
    firing frequency, the mount forces and the engine's motion per harmonic, and the frequency map."""
    from engsim.report import plots as P
    crank = getattr(idle, "source", "cylinder_count") == "crank_train"
    source = ("Excitation: the crank train's whole load (gas, inertia, counterweights, balance shafts) at the "
              "firing orders " + ", ".join(f"{k:g}" for k in idle.orders) + "; the torque column is its moment "
              "about the crank axis." if crank else
              "Excitation: the cylinder-count approximation (a torque of the given amplitude about the crank axis "
              "at each firing harmonic).")
    o = [paragraph(source),
         paragraph(f"{idle.cylinders} cylinders at {idle.rpm:g} rpm: firing frequency {idle.firing_hz:.2f} Hz; "
                   f"isolation margin {idle.margin:.2f} (firing / natural over \u221a2; above 1 every mode is "
                   "isolated): "
                   + ("all modes isolated." if idle.isolated.all() else "NOT all modes isolated."),
                   "note" if idle.isolated.all() else "fail")]
    rows = [[i + 1, float(f), float(r), bool(s)] for i, (f, r, s) in
            enumerate(zip(idle.natural_hz, idle.ratio, idle.isolated))]
    o.append(table(["mode", "natural (Hz)", "firing / natural", "isolated (> \u221a2)"], rows,
                   formats=[".0f", f".{FREQUENCY_DECIMALS}f", ".3f", None], tid="idle-modes",
                   caption="Isolation of every mode from the firing frequency"))
    head = ["harmonic", "frequency (Hz)", "torque (N m)"] + [f"{n} |F| (N)" for n in idle.mount_names] + \
        ["into ground |F| (N)"]
    rows = []
    for h, hz in enumerate(idle.harmonics_hz):
        rows.append([h + 1, float(hz), float(idle.amplitudes[h])]
                    + [float(np.linalg.norm(np.abs(fv))) for fv in idle.mount_forces[h]]
                    + [float(np.linalg.norm(np.abs(idle.ground_force[h])))])
    o.append(table(head, rows, formats=[".0f", ".2f", ".4g"] + [".2f"] * (len(idle.mount_names) + 1),
                   tid="idle-shake", caption="Idle shake: mount force resultants per firing harmonic"))
    cg = idle.cg[:, :6]
    rows = [[h + 1, float(hz)] + [float(abs(v)) * 1000 for v in cg[h]] for h, hz in enumerate(idle.harmonics_hz)]
    o.append(table(["harmonic", "frequency (Hz)", "X (mm)", "Y (mm)", "Z (mm)", "\u03b8x (mrad)", "\u03b8y (mrad)",
                    "\u03b8z (mrad)"], rows, formats=[".0f", ".2f"] + [".4f"] * 6, tid="idle-motion",
                   caption="Idle shake: engine C.G. motion amplitude per harmonic"))
    o.append(plots.figure(P.plot_frequency_map, sol, firing_hz=idle.firing_hz,
                          caption="Natural frequencies against the idle firing frequency and its isolation limit"))
    return "\n".join(o)
