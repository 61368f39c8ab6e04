"""The statics: the deflection under gravity of each C.G. and each mount, the static mount forces, and the
normalized mount forces of every mode (ENGSIM's table)."""

from __future__ import annotations

import numpy as np

from engsim.model.system import GROUND
from engsim.report.html.page import paragraph, table

__all__ = ["statics_html"]


def statics_html(system, sol, ratios) -> str:
    """The static deflection of each C.G. and each mount under gravity, the static mount forces (the mounts'
    static rates, the dynamic ones over ``ratios``, times the deflection) and the normalized mount forces of
    every mode."""
    o = []
    ratios = np.asarray(ratios, float)
    rows = []
    for b, x in zip(system.all_bodies, sol.static.bodies):
        rows.append([b.name, *(1000 * x[:3]), *(1000 * x[3:])])
    o.append(table(["body", "X (mm)", "Y (mm)", "Z (mm)", "\u03b8x (mrad)", "\u03b8y (mrad)", "\u03b8z (mrad)"],
                   rows, formats=[None] + [".3f"] * 6, tid="static-cg",
                   caption="Static deflection of each C.G. under gravity (static rates = dynamic rates / "
                           + (f"{ratios[0]:g}" if np.all(ratios == ratios[0]) else "each mount's ratio") + ")"))
    rows = []
    ground = np.zeros(3)
    for m, d, r in zip(system.mounts, sol.static.mounts, ratios):
        f = (m.stiffness_tensor / r) @ np.asarray(d)  # the force the carried side pushes into the mount
        local = m.rotation.T @ np.asarray(d)
        if m.base == GROUND:
            ground += f
        rows.append([m.name, *(1000 * np.asarray(d)), *(1000 * local), *f, float(np.linalg.norm(f))])
    o.append(table(["mount", "\u0394X (mm)", "\u0394Y (mm)", "\u0394Z (mm)", "\u0394P compr. (mm)",
                    "\u0394Q lat. (mm)", "\u0394R f/a (mm)", "FX (N)", "FY (N)", "FZ (N)", "|F| (N)"], rows,
                   formats=[None] + [".3f"] * 6 + [".1f"] * 4, tid="static-mounts",
                   caption="Static mount deflection (carried side relative to base side; global and the mount's own "
                           "P, Q, R axes) and the static mount force (static rates times the deflection, the force "
                           "the carried side pushes into the mount)"))
    total_w = system.total_mass * system.gravity
    o.append(paragraph(f"The mounts on ground carry FZ = {-ground[2]:.1f} N in sum (the weight of all bodies: "
                       f"{total_w:.1f} N)."))
    nd = system.n_dof
    rows = []
    for i in range(nd):
        for m, f in zip(system.mounts, sol.mount_forces[i]):
            rows.append([i + 1, m.name, *map(float, f)])
    o.append("<details><summary>Normalized mount forces of every mode (ENGSIM's table)</summary>"
             + table(["mode", "mount", "FX", "FY", "FZ", "F resultant"], rows,
                     formats=[".0f", None, ".2f", ".2f", ".2f", ".2f"], tid="mode-mount-forces", sortable=True)
             + "</details>")
    return "\n".join(o)
