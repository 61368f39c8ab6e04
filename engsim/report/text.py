"""Reports of a :class:`~engsim.analysis.solution.Solution`: ENGSIM-style text and JSON."""

from __future__ import annotations

import functools

import numpy as np

from engsim.model.system import DOF_NAMES
from engsim.analysis import properties
from engsim.analysis.solution import Solution

__all__ = ["to_dict", "format_text", "JSON_SCHEMA_VERSION", "notes"]

JSON_SCHEMA_VERSION = 1

#: The report's line for a legacy file's cradle data.
CRADLE_NOT_MODELLED = "cradle mounts present, not modelled: no cradle mass in this format"

#: What the elastic center and the torque roll axis describe when there are several bodies.
ENGINE_ONLY = ("elastic center and axes and the torque roll axis are the engine's: from its own mounts "
               "with their other ends held fixed (the other bodies clamped)")


def notes(sol: Solution) -> list:
    """One-line remarks that belong with a report of ``sol``."""
    s = sol.system
    out = []
    if s.cradle and s.n_bodies == 1:
        out.append(f"{len(s.cradle)} {CRADLE_NOT_MODELLED}")
    if s.n_bodies > 1:
        out.append(ENGINE_ONLY)
    return out


def _l(a):
    return np.asarray(a, float).tolist()


def to_dict(sol: Solution, *, normalization: str = "largest", ke_mass: str = "full") -> dict:
    """A JSON-ready dict of every result (SI: m, rad, Hz, N, kg).

    Mode-indexed lists are "one entry per mode" (the transpose of the
    thesis's column layout).
    """
    s = sol.system
    dom = sol.dominant_dof
    return {
        "schema_version": JSON_SCHEMA_VERSION,
        "title": s.title,
        "units": {"length": "m", "angle": "rad", "frequency": "Hz", "force": "N", "mass": "kg",
                  "inertia": "kg*m^2", "stiffness": "N/m, N/rad, N*m/rad"},
        "dof_order": list(DOF_NAMES),
        "mass_kg": s.body.mass,
        "weight_n": s.weight,
        "gravity_m_s2": s.gravity,
        "mount_names": [m.name for m in s.mounts],
        "mount_offsets_m": _l(s.mount_offsets()),
        "frequencies_hz": _l(sol.frequencies_hz),
        "mode_shapes": _l(sol.shapes("largest").T),
        "normalization": normalization,
        "mode_shapes_normalized": _l(sol.shapes(normalization).T),
        "mass_matrix": _l(sol.mass_matrix),
        "stiffness_matrix": _l(sol.stiffness_matrix),
        "viscous_damping_matrix": _l(sol.viscous_matrix),
        "structural_damping_matrix": _l(sol.structural_matrix),
        "kinetic_energy_percent": _l(sol.kinetic_energy_percent),
        "kinetic_energy_percent_diagonal": _l(sol.kinetic_energy("diagonal")),
        "ke_mass": ke_mass,
        "dominant_dof": [{"dof": d, "percent": p} for d, p in dom],
        "static_deflection": {"ratio": sol.static.ratio, "cg": _l(sol.static.cg),
                              "mounts": _l(sol.static.mounts)},
        "elastic_center": {"point": _l(sol.elastic.point), "axes": _l(sol.elastic.axes)},
        "torque_roll_axis": {"direction": _l(sol.torque_axis), "torque_axis": _l(sol.crank_axis),
                             "through": "C.G.", "frame": _l(sol.torque_axis_frame)},
        "elastic_torque_roll_axis": {"direction": _l(sol.etra.direction), "point": _l(s.body.cg_array + sol.etra.point),
                                     "point_from_cg": _l(sol.etra.point), "cg_distance_m": sol.etra.cg_distance},
        "tra_etra_angle_deg": sol.tra_etra_angle_deg,
        "tra_etra_projected_angles_deg": properties.projected_angles_deg(sol.torque_axis, sol.etra.direction),
        "mount_forces": _l(sol.mount_forces),
        "dof_names": list(s.dof_names),
        "bodies": [{"name": b.name, "mass_kg": b.mass, "cg_m": _l(b.cg), "static_deflection": _l(x)}
                   for b, x in zip(s.all_bodies, sol.static.bodies)],
        "mount_between": [list(m.between) for m in s.mounts],
        "body_kinetic_energy_percent": _l(sol.body_kinetic_energy_percent),
        "notes": notes(sol),
    }


@functools.lru_cache(maxsize=256)
def _row_format(fmt, width, n):
    """A printf format of ``n`` right-aligned fields (one format for a whole row: ~5x faster per number)."""
    spec = f"%{width}{fmt}" if fmt else f"%{width}s"
    return spec * n


def _row(vals, fmt, width):
    vals = tuple(vals.tolist() if isinstance(vals, np.ndarray) else vals)
    return _row_format(fmt, width, len(vals)) % vals


def format_text(sol: Solution, *, normalization: str = "largest", ke_mass: str = "full") -> str:
    """ENGSIM-style text report (tables like thesis Appendix A, with units)."""
    s, b = sol.system, sol.system.body
    multi = s.n_bodies > 1
    nd = s.n_dof
    dofs = s.dof_names if multi else DOF_NAMES
    short = [f"{n.split('.')[0][:3]}.{n.split('.')[1]}" for n in dofs] if multi else list(DOF_NAMES)
    o = ["ENGSIM-STYLE REPORT  (engsim)", f"TITLE: {s.title}", ""]
    remarks = notes(sol)
    o += [f" NOTE: {n.upper()}" for n in remarks] + ([""] if remarks else [])
    o += [f" WEIGHT (NEWTONS) {s.weight:9.2f}   MASS (KILOGRAMS) {b.mass:8.2f}", ""]
    if multi:
        o += [f" BODIES ({s.n_bodies})      MASS (KG)   C.G. X (M)      Y         Z     INERTIA XX, YY, ZZ (KG*M^2)"]
        for bb in s.all_bodies:
            o.append(f" {bb.name[:13]:13}{bb.mass:11.2f}" + _row(bb.cg, ".4f", 10) + "  "
                     + _row(np.diag(bb.inertia_array), ".3f", 9))
        o += ["", " MOUNTS BETWEEN  (BASE -> CARRIED; DEFLECTION = CARRIED SIDE RELATIVE TO BASE SIDE)"]
        for m in s.mounts:
            o.append(f" {m.name[:13]:13}  {m.base} -> {m.carried}")
        o.append("")
    o += [
         " COORDINATES (METERS)           GLOBAL                      LOCAL" + (" (FROM THE ENGINE C.G.)" if multi else ""),
         f"{'':14}{'X':>9}{'Y':>9}{'Z':>9}   {'X':>9}{'Y':>9}{'Z':>9}",
         f" {'C.G.':13}" + _row(b.cg, ".4f", 9) + "   " + _row((0, 0, 0), ".4f", 9)]
    for m, off in zip(s.mounts, s.mount_offsets()):
        o.append(f" {m.name[:13]:13}" + _row(m.position, ".4f", 9) + "   " + _row(off, ".4f", 9))
    o += ["", " MOUNT STIFFNESS (NEWTONS/METER)                      ORIENTATION (DEGREES)",
          f"{'':14}{'COMPRESSION':>12}{'LATERAL':>11}{'FORE/AFT':>11}{'THETAX':>9}{'THETAY':>9}{'THETAZ':>9}"]
    for m in s.mounts:
        o.append(f" {m.name[:13]:13}" + _row(m.rates, ".0f", 11).rjust(34) + _row(m.angles_deg, ".1f", 9))
    o += ["", " MOUNT DAMPING              VISCOUS (N-SEC/M)                  STRUCTURAL (N/M)",
          f"{'':14}" + _row(("COMPR", "LATERAL", "FORE/AFT") * 2, "", 11)]
    for m in s.mounts:
        o.append(f" {m.name[:13]:13}" + _row(m.viscous + m.structural, ".1f", 11))
    o += ["", " MASS MATRIX EQUALS...  (KG, KG*M^2)"]
    o += [_row(r, ".2f", 11) for r in sol.mass_matrix]
    o += ["", " STIFFNESS MATRIX EQUALS...  (N/M, N/RAD, N*M/RAD)"]
    o += [_row(r, ".2f", 12) for r in sol.stiffness_matrix]
    o += ["", " VISCOUS DAMPING MATRIX EQUALS...  (N-SEC/M, N-SEC/RAD, N*M-SEC/RAD)"]
    o += [_row(r, ".3f", 12) for r in sol.viscous_matrix]
    o += ["", " STRUCTURAL DAMPING MATRIX EQUALS...  (N/M, N/RAD, N*M/RAD; COMPLEX STIFFNESS K + i D/PI)"]
    o += [_row(r, ".2f", 12) for r in sol.structural_matrix]
    o += ["", " CENTER OF ELASTICITY (METERS) (MEASURED FROM THE C.G.)" + ("  - OF THE ENGINE, OTHER BODIES CLAMPED"
                                                                          if multi else ""),
          f"{'X':>12}{'Y':>12}{'Z':>12}", _row(sol.elastic.point, ".6f", 12),
          "", " ELASTIC CENTER ROTATION MATRIX  (ROWS: ELASTIC AXES IN X Y Z)"]
    o += [_row(r, ".6f", 12) for r in sol.elastic.axes]
    o += ["", f" TORQUE ROLL AXIS DIRECTION (TORQUE ABOUT {_axis_name(sol.crank_axis)}, THROUGH THE C.G.)",
          _row(sol.torque_axis, ".4f", 10), "",
          " ELASTIC TORQUE ROLL AXIS (STATIC ROTATION UNDER THE TORQUE; POINT NEAREST THE C.G., FROM THE C.G.)",
          "   DIRECTION" + _row(sol.etra.direction, ".4f", 10) + "   POINT (M)" + _row(sol.etra.point, ".4f", 10),
          f"   ANGLE TO THE TORQUE ROLL AXIS {sol.tra_etra_angle_deg:.2f} DEG   "
          + "   ".join(f"{k.upper()} {'-' if v is None else f'{v:.2f}'}"
                       for k, v in properties.projected_angles_deg(sol.torque_axis, sol.etra.direction).items())
          + f" (PROJECTED)   C.G. DISTANCE {sol.etra.cg_distance:.4f} M", "",
          f" STATIC DEFLECTIONS ARE ... (METERS, RADIANS)  (DYNAMIC/STATIC STIFFNESS = {sol.static.ratio:g})",
          f"{'':14}" + _row(DOF_NAMES, "", 10)]
    if multi:
        o += [f" {bb.name[:8] + ' C.G.':13}" + _row(x, ".5f", 10) for bb, x in zip(s.all_bodies, sol.static.bodies)]
    else:
        o.append(f" {'C.G.':13}" + _row(sol.static.cg, ".5f", 10))
    for m, d in zip(s.mounts, sol.static.mounts):
        o.append(f" {m.name[:13]:13}" + _row(d, ".5f", 10))
    shapes = sol.shapes(normalization)
    label = {"largest": "largest DOF", "mass": "mass matrix", "stiffness": "stiffness matrix"}[normalization]
    o += ["", f" THE MODE SHAPES ARE ... (normalized to {label}; columns are modes)",
          f"{'':{11 if multi else 8}}" + _row([f"MODE {i + 1}" for i in range(nd)], "", 10)]
    o += [f" {short[i]:{10 if multi else 7}}" + _row(r, ".3f", 10) for i, r in enumerate(shapes)]
    o += ["", " NATURAL FREQUENCIES (CYCLES/SEC)", f"{'':8}" + _row(sol.frequencies_hz, ".2f", 10),
          "", " KINETIC ENERGY DISTRIBUTION (PERCENT OF EACH MODE'S KINETIC ENERGY"
          + ("; DIAGONAL OF THE MASS MATRIX ONLY)" if ke_mass == "diagonal" else ")"),
          f"{'MODE':>5}{'HZ':>8}" + _row(short, "", 9 if not multi else 11) + ("   DOMINANT" if not multi else f"   {'DOMINANT':22}")
          + ("".join(f"{bb.name[:8].upper():>9}" for bb in s.all_bodies) if multi else "")]
    ke = sol.kinetic_energy(ke_mass)
    names = DOF_NAMES if not multi else s.dof_names
    doms = [(names[int(np.argmax(r))], float(np.max(r))) for r in ke]
    for i, (row, (d, p)) in enumerate(zip(ke, doms)):
        dom = f"{d} {p:.1f}%"
        line = (f"{i + 1:5d}{sol.frequencies_hz[i]:8.2f}" + _row(row, ".1f", 9 if not multi else 11)
                + (f"   {dom}" if not multi else f"   {dom:22}"))
        if multi:
            line += _row(sol.body_kinetic_energy_percent[i], ".1f", 9)
        o.append(line)
    o += ["", " NORMALIZED MOUNT FORCES ARE ..." + ("  (FROM EACH MOUNT'S RELATIVE DEFLECTION)" if multi else ""),
          f"{'':22}{'FX':>8}{'FY':>8}{'FZ':>8}{'F RESULT':>10}"]
    for i in range(nd):
        for m, f in zip(s.mounts, sol.mount_forces[i]):
            o.append(f"   MODE {i + 1}  {m.name[:11]:11}" + _row(f[:3], ".2f", 8) + f"{f[3]:10.2f}")
    return "\n".join(o) + "\n"


def _axis_name(axis):
    for i, n in enumerate("XYZ"):
        e = np.zeros(3)
        e[i] = 1
        if np.allclose(axis, e):
            return n
    return "(" + ", ".join(f"{v:.3f}" for v in axis) + ")"
