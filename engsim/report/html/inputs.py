"""The design's inputs: its bodies, mounts and mount damping as given, and the mass, stiffness and damping
matrices of the system the page describes (at an operating point: its tangent)."""

from __future__ import annotations

import numpy as np

from engsim.model.system import AXIS_NAMES
from engsim.report.html.page import free_dof_labels, paragraph, table
from engsim.report.text import shown_matrix

__all__ = ["bodies_and_mounts_html", "matrices_html"]


def _matrix_table(mat, names, unit_note, tid, spec=".6g"):
    """One matrix as a table, rows and columns named by the DOF, its units noted above; entries of pure
    round-off (below :data:`engsim.report.text.ROUNDOFF_REL` of the largest) shown as 0."""
    rows = [[n] + list(map(float, r)) for n, r in zip(names, shown_matrix(mat))]
    return paragraph(unit_note) + table([""] + list(names), rows, formats=[None] + [spec] * len(names), tid=tid)


def bodies_and_mounts_html(system) -> str:
    """The tables of ``system``'s bodies, its mounts and their damping, and the engine's weight."""
    o = []
    rows = []
    for b in system.all_bodies:
        inn = np.asarray(b.inertia)
        rows.append([b.name, b.mass, *b.cg, inn[0, 0], inn[1, 1], inn[2, 2], inn[0, 1], inn[0, 2], inn[1, 2]])
    o.append(table(["body", "mass (kg)", "C.G. X (m)", "C.G. Y (m)", "C.G. Z (m)", "Ixx (kg m^2)", "Iyy (kg m^2)",
                    "Izz (kg m^2)", "Ixy (kg m^2)", "Ixz (kg m^2)", "Iyz (kg m^2)"], rows,
                   formats=[None, ".2f"] + [".4f"] * 3 + [".4f"] * 6, tid="bodies",
                   caption="Bodies (inertia tensor about the C.G. in reference axes; off-diagonals are the "
                           "negatives of the products of inertia)"))
    o.append(paragraph(f"Weight of the engine {system.weight:.1f} N (gravity {system.gravity:g} m/s^2); "
                       f"{system.n_mounts} mounts; DOF order X Y Z THETAX THETAY THETAZ at each C.G."))
    axes = [a.replace("_", "/") for a in AXIS_NAMES]
    rows = [[m.name, f"{m.base} \u2192 {m.carried}", *m.position, *m.rates, *m.angles_deg] for m in system.mounts]
    head = (["mount", "between (base \u2192 carried)", "X (m)", "Y (m)", "Z (m)"]
            + [f"k {a} (N/m)" for a in axes] + ["\u03b8x (deg)", "\u03b8y (deg)", "\u03b8z (deg)"])
    o.append(table(head, rows, formats=[None, None] + [".4f"] * 3 + [".0f"] * 3 + [".1f"] * 3, tid="mounts",
                   caption="Mounts: positions (global), dynamic rates along compression P, lateral Q, fore/aft R, "
                           "orientation angles"))
    rows = [[m.name, *m.viscous, *m.structural] for m in system.mounts]
    head = ["mount"] + [f"c {a} (N s/m)" for a in axes] + [f"d {a} (N/m)" for a in axes]
    o.append(table(head, rows, formats=[None] + [".1f"] * 6, tid="mount-damping",
                   caption="Mount damping: viscous c and structural d (complex stiffness k + i d/\u03c0)"))
    return "\n".join(o)


def matrices_html(system, sol) -> str:
    """The mass and stiffness matrices of ``sol``, the viscous and structural damping ones folded."""
    names = free_dof_labels(system)  # the free DOF (all of them when each body has six)
    return (_matrix_table(sol.mass_matrix, names, "kg, kg m, kg m^2 (rows and columns in DOF order)", "mass-matrix",
                          ".4f")
            + _matrix_table(sol.stiffness_matrix, names, "N/m, N/rad, N m/rad", "stiffness-matrix", ".6g")
            + "<details><summary>Viscous and structural damping matrices</summary>"
            + _matrix_table(sol.viscous_matrix, names, "viscous: N s/m, N s/rad, N m s/rad", "viscous-matrix", ".6g")
            + _matrix_table(sol.structural_matrix, names, "structural: N/m (complex stiffness K + i D/pi)",
                            "structural-matrix", ".6g") + "</details>")
