"""Reports of a :class:`~engsim.analysis.solution.Solution`: ENGSIM-style text and JSON."""

from __future__ import annotations

import functools

import numpy as np

from engsim.model.system import DOF_NAMES, dof_names
from engsim.analysis import properties
from engsim.analysis.solution import Solution

__all__ = ["to_dict", "participation_to_dict", "format_text", "JSON_SCHEMA_VERSION", "notes", "shown_matrix", "ROUNDOFF_REL",
           "format_input_tables", "format_inertia", "format_section", "format_static_loads", "static_mount_loads",
           "format_complex_modes", "INPUT_SECTIONS", "RESULT_SECTIONS", "reduced_notes"]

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
    out += reduced_notes(s)
    reason = sol.engine_reduced_reason
    if reason:
        out.append(reason)
    return out


def reduced_notes(system) -> list:
    """One line per body with fewer than six DOF: the DOF it has (the others held)."""
    return [f"body {b.name} has the DOF {', '.join(b.dofs)} only (the others held fixed)"
            for b in system.all_bodies if b.is_reduced]


def _l(a):
    return np.asarray(a, float).tolist()


#: A matrix entry below this fraction of the matrix's largest |entry| is round-off of the assembly (a sum of
#: terms of the largest entry's size cancelling to ~1e-16 of it), shown as 0 in the text and HTML reports;
#: the JSON keeps the exact numbers.
ROUNDOFF_REL = 1e-12


def shown_matrix(a) -> np.ndarray:
    """A copy of the matrix ``a`` for display: entries with ``|entry| < ROUNDOFF_REL * max |entry|`` (and
    negative zeros) set to 0.0, the others unchanged."""
    a = np.array(a, dtype=float)
    if a.size:
        big = float(np.max(np.abs(a)))
        a[np.abs(a) < ROUNDOFF_REL * big] = 0.0
        a[a == 0.0] = 0.0  # -0.0 -> 0.0 (a "-0.00" is round-off too)
    return a


def participation_to_dict(sol: Solution) -> dict:
    """``engsim solve --json``'s ``modal_participation``: each mode's part in the response to the six unit loads
    at the engine's C.G. (:func:`engsim.analysis.participation.unit_load_participation`)."""
    from engsim.analysis.participation import unit_load_participation
    p = unit_load_participation(sol)
    return {"loads": list(p.loads), "natural_frequencies_hz": p.natural_frequencies_hz.tolist(),
            "modal_force": p.modal_force.tolist(), "modal_response": p.modal_response.tolist(),
            "share_percent": p.share_percent.tolist(), "compliance": p.compliance.tolist()}


def to_dict(sol: Solution, *, normalization: str = "largest", ke_mass: str = "full") -> dict:
    """A JSON-ready dict of every result (SI: m, rad, Hz, N, kg).

    Mode-indexed lists are "one entry per mode" (the transpose of the
    thesis's column layout).
    """
    s = sol.system
    dom = sol.dominant_dof
    if sol.engine_reduced_reason:
        axes = {"elastic_center": None, "torque_roll_axis": None, "elastic_torque_roll_axis": None,
                "tra_etra_angle_deg": None, "tra_etra_projected_angles_deg": None}
    else:
        axes = {
            "elastic_center": {"point": _l(sol.elastic.point), "axes": _l(sol.elastic.axes)},
            "torque_roll_axis": {"direction": _l(sol.torque_axis), "torque_axis": _l(sol.crank_axis),
                                 "through": "C.G.", "frame": _l(sol.torque_axis_frame)},
            "elastic_torque_roll_axis": {"direction": _l(sol.etra.direction),
                                         "point": _l(s.body.cg_array + sol.etra.point),
                                         "point_from_cg": _l(sol.etra.point), "cg_distance_m": sol.etra.cg_distance},
            "tra_etra_angle_deg": sol.tra_etra_angle_deg,
            "tra_etra_projected_angles_deg": properties.projected_angles_deg(sol.torque_axis, sol.etra.direction)}
    out = {
        "schema_version": JSON_SCHEMA_VERSION,
        "title": s.title,
        "units": {"length": "m", "angle": "rad", "frequency": "Hz", "force": "N", "mass": "kg",
                  "inertia": "kg*m^2", "stiffness": "N/m, N/rad, N*m/rad"},
        "dof_order": list(DOF_NAMES),
        "mass_kg": s.body.mass,
        "weight_n": s.weight,
        "gravity_m_s2": s.gravity,
        "up": list(s.up),
        "crank_axis": list(s.crank_axis),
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
                              "mounts": _l(sol.static.mounts), "mount_ratios": list(sol.static.mount_ratios),
                              "gravity_direction": [-u + 0.0 for u in s.up]},
        **axes,
        "mount_forces": _l(sol.mount_forces),
        "dof_names": list(s.dof_names),
        "bodies": [{"name": b.name, "mass_kg": b.mass, "cg_m": _l(b.cg), "static_deflection": _l(x),
                    **({"dofs": list(b.dofs)} if s.is_reduced else {})}
                   for b, x in zip(s.all_bodies, sol.static.bodies)],
        "mount_between": [list(m.between) for m in s.mounts],
        "body_kinetic_energy_percent": _l(sol.body_kinetic_energy_percent),
        "notes": notes(sol),
    }
    if s.has_rotational:  # beside mount_forces, only where a mount has rotational rates (other files: as before)
        out = {k: v for key, val in out.items()
               for k, v in ((key, val),) + ((("mount_moments", _l(sol.mount_moments)),) if key == "mount_forces"
                                            else ())}
    return out


@functools.lru_cache(maxsize=256)
def _row_format(fmt, width, n):
    """A printf format of ``n`` right-aligned fields (one format for a whole row: ~5x faster per number)."""
    spec = f"%{width}{fmt}" if fmt else f"%{width}s"
    return spec * n


def _row(vals, fmt, width):
    vals = tuple(vals.tolist() if isinstance(vals, np.ndarray) else vals)
    return _row_format(fmt, width, len(vals)) % vals


def _table(lead, labels, *parts) -> list:
    """The lines of a table, formatted by one printf for all rows (20,000 mounts: ~10x faster than a row each).

    Each line is ``lead % label`` followed by ``parts``: literal text, or ``(values, fmt, width)`` with
    ``values`` an (n, k) array of that column block, as :func:`_row` formats one row.
    """
    from itertools import chain
    n = len(labels)
    if not n:
        return []
    line = lead + "".join(p.replace("%", "%%") if isinstance(p, str) else _row_format(p[1], p[2], np.shape(p[0])[1])
                          for p in parts)
    cols = [list(labels)]
    for p in parts:
        if not isinstance(p, str):
            cols += np.asarray(p[0], dtype=float).reshape(n, -1).T.tolist()
    return ("\n".join([line] * n) % tuple(chain.from_iterable(zip(*cols)))).split("\n")


def format_text(sol: Solution, *, normalization: str = "largest", ke_mass: str = "full", units: str = "SI") -> str:
    """ENGSIM-style text report (tables like thesis Appendix A, with units).

    ``units="mm"``: lengths in mm, rates and structural damping in N/mm, viscous in N*s/mm, the
    matrices' rotational blocks in N*mm/rad and kg*mm^2 (:mod:`engsim.report.units`); the
    numbers are the same physics, shown scaled (JSON is always SI).  The report is its input
    sections (:func:`format_input_tables`) and its result sections (:func:`format_section`), in
    ENGSIM's order: the interactive dialogue prints the same sections one at a time.
    """
    o = ["ENGSIM-STYLE REPORT  (engsim)", f"TITLE: {sol.system.title}", ""]
    lines = _input_lines(sol.system, notes(sol), units=units, static=sol.static)
    for name in INPUT_SECTIONS:
        o += lines[name]
    for i, name in enumerate(RESULT_SECTIONS):
        o += ([""] if i else []) + _section_lines(sol, name, normalization=normalization, ke_mass=ke_mass, units=units)
    return "\n".join(o) + "\n"


def _axis_name(axis):
    for i, n in enumerate("XYZ"):
        e = np.zeros(3)
        e[i] = 1
        if np.allclose(axis, e):
            return n
    return "(" + ", ".join(f"{v:.3f}" for v in axis) + ")"


# ---- sections of the report, one at a time (the interactive dialogue prints them in ENGSIM's order) -------------
#
# Each section helper gives exactly the lines that :func:`format_text` prints for that section (a test checks
# that every section is a verbatim part of the full report), so the dialogue and ``engsim solve`` cannot drift.

#: The input tables of :func:`format_input_tables`, in ENGSIM's order.
INPUT_SECTIONS = ("notes", "weight", "bodies", "coordinates", "stiffness", "damping")

#: The result sections of :func:`format_section`.
RESULT_SECTIONS = ("mass", "stiffness", "viscous", "structural", "elastic", "torque", "etra", "static", "shapes",
                   "frequencies", "kinetic_energy", "mount_forces")


def _input_lines(system, notes_=(), *, units="SI", static=None) -> dict:
    """The input sections' lines by name (each ends with a blank line); ``static`` (a solution's static
    deflection) adds the per-mount ratio table when the ratios differ."""
    from engsim.report import units as un
    s, b = system, system.body
    L, LN = un.factor(units, "length"), un.name(units, "length").upper()
    KF, KN = un.factor(units, "stiffness"), un.name(units, "stiffness").upper()
    CF = un.factor(units, "viscous")
    mm = units != "SI"
    dig = 1 if mm else 4  # coordinates: 0.1 mm either way
    multi = s.n_bodies > 1
    out = {"notes": [f" NOTE: {n.upper()}" for n in notes_] + ([""] if notes_ else []),
           "weight": [f" WEIGHT (NEWTONS) {s.weight:9.2f}   MASS (KILOGRAMS) {b.mass:8.2f}",
                      f" GRAVITY (M/S^2)  {s.gravity:g}  (WEIGHT = MASS * GRAVITY, ALONG -UP)", ""], "bodies": []}
    if multi:
        o = [f" BODIES ({s.n_bodies})      MASS (KG)   C.G. X ({'M' if not mm else LN})      Y         Z     "
             f"INERTIA XX, YY, ZZ ({un.name(units, 'inertia').upper()})"]
        for bb in s.all_bodies:
            o.append(f" {bb.name[:13]:13}{bb.mass:11.2f}" + _row(np.array(bb.cg) * L, f".{dig}f", 10) + "  "
                     + _row(np.diag(bb.inertia_array) * un.factor(units, "inertia"), ".0f" if mm else ".3f", 9))
        o += ["", " MOUNTS BETWEEN  (BASE -> CARRIED; DEFLECTION = CARRIED SIDE RELATIVE TO BASE SIDE)"]
        o += [f" {m.name[:13]:13}  {m.base} -> {m.carried}" for m in s.mounts]
        out["bodies"] = o + [""]
    names = [m.name for m in s.mounts]
    o = [f" COORDINATES ({'METERS' if not mm else LN})           GLOBAL                      LOCAL"
         + (" (FROM THE ENGINE C.G.)" if multi else ""),
         f"{'':14}{'X':>9}{'Y':>9}{'Z':>9}   {'X':>9}{'Y':>9}{'Z':>9}",
         f" {'C.G.':13}" + _row(np.array(b.cg) * L, f".{dig}f", 9) + "   " + _row((0, 0, 0), f".{dig}f", 9)]
    o += _table(" %-13.13s", names, (np.array([m.position for m in s.mounts]) * L, f".{dig}f", 9), "   ",
                (np.asarray(s.mount_offsets()).reshape(-1, 3) * L, f".{dig}f", 9))
    if getattr(s, "points", ()):  # the named points ([[points]]): global, and from their own body's C.G.
        w = max([13] + [len(p.name) for p in s.points])  # names whole (the table is the points' only echo)
        o += ["", f" {'NAMED POINTS':{w}}{'':4}GLOBAL{'':22}FROM THEIR BODY'S C.G." + ("   BODY" if multi else "")]
        for p in s.points:
            rel = (np.array(p.position) - np.array(s.get_body(p.body).cg)) * L
            o.append(f" {p.name:{w}}" + _row(np.array(p.position) * L, f".{dig}f", 9) + "   "
                     + _row(rel, f".{dig}f", 9) + (f"   {p.body}" if multi else ""))
    out["coordinates"] = o + [""]
    axes_given = any(m.axes is not None for m in s.mounts)
    o = [f" MOUNT STIFFNESS ({'NEWTONS/METER' if not mm else KN})                      ORIENTATION (DEGREES)"
         + ("  (FROM AXIS VECTORS WHERE GIVEN)" if axes_given else ""),
         f"{'':14}{'COMPRESSION':>12}{'LATERAL':>11}{'FORE/AFT':>11}{'THETAX':>9}{'THETAY':>9}{'THETAZ':>9}"]
    rates = _table("%s", [""] * len(names), (np.array([m.rates for m in s.mounts]) * KF, ".1f" if mm else ".0f", 11))
    angles = _table("%s", [""] * len(names), (np.array([m.angles_deg for m in s.mounts]), ".1f", 9))
    o += [f" {nm[:13]:13}" + r.rjust(34) + a for nm, r, a in zip(names, rates, angles)]
    if axes_given:
        o += ["", " MOUNT AXES (UNIT VECTORS IN THE FILE'S COORDINATES)",
              f"{'':14}{'COMPRESSION':>24}{'LATERAL':>27}{'FORE/AFT':>27}"]
        o += [f" {m.name[:13]:13}" + "   ".join(_row(col, ".4f", 8) for col in m.rotation.T) for m in s.mounts]
    if s.has_rotational:  # only where a mount has them (other files' text as before)
        rf, rn = un.factor(units, "rot_stiffness"), un.name(units, "rot_stiffness").upper()
        vf, vn_ = un.factor(units, "rot_viscous"), un.name(units, "rot_viscous").upper()
        o += ["", f" MOUNT ROTATIONAL RATES ({rn}), VISCOUS ({vn_}) AND STRUCTURAL ({rn}) ABOUT",
              f"{'':14}" + _row(("COMPR", "LATERAL", "FORE/AFT") * 3, "", 11)]
        o += _table(" %-13.13s", names, (np.array([tuple(v * rf for v in m.rotational_rates)
                                                   + tuple(v * vf for v in m.rotational_viscous)
                                                   + tuple(v * rf for v in m.rotational_structural)
                                                   for m in s.mounts]).reshape(-1, 9), ".4g", 11))
    if static is not None and not static.uniform:
        o += ["", " DYNAMIC/STATIC STIFFNESS RATIO PER MOUNT"]
        o += [f" {m.name[:13]:13}{r:9.3g}" for m, r in zip(s.mounts, static.mount_ratios)]
    out["stiffness"] = o + [""]
    vn = "N-SEC/M" if not mm else "N-SEC/MM"
    o = [f" MOUNT DAMPING              VISCOUS ({vn})                  STRUCTURAL ({'N/M' if not mm else 'N/MM'})",
         f"{'':14}" + _row(("COMPR", "LATERAL", "FORE/AFT") * 2, "", 11)]
    o += _table(" %-13.13s", names, (np.array([tuple(v * CF for v in m.viscous) + tuple(v * KF for v in m.structural)
                                               for m in s.mounts]).reshape(-1, 6), ".3f" if mm else ".1f", 11))
    out["damping"] = o + [""]
    return out


def format_input_tables(system, sections=INPUT_SECTIONS, *, units: str = "SI", static=None) -> str:
    """The input echo of ENGSIM's Appendix A (weight and mass, global and local coordinates, stiffness and
    orientation, damping; with several bodies the bodies table), as :func:`format_text` prints it.

    ``sections``: a subset of :data:`INPUT_SECTIONS`, printed in that order.  ``"notes"`` are the remarks
    that need no solution (a legacy file's cradle data).
    """
    unknown = [n for n in sections if n not in INPUT_SECTIONS]
    if unknown:
        raise ValueError(f"unknown input sections {unknown}; choose from {INPUT_SECTIONS}")
    remarks = [f"{len(system.cradle)} {CRADLE_NOT_MODELLED}"] if system.cradle and system.n_bodies == 1 else []
    if system.n_bodies > 1:
        remarks.append(ENGINE_ONLY)
    remarks += reduced_notes(system)
    lines = _input_lines(system, remarks, units=units, static=static)
    return "\n".join(line for n in INPUT_SECTIONS if n in sections for line in lines[n]) + "\n"


def format_inertia(body) -> str:
    """A body's inertia tensor about its C.G. (the rotational block of the MASS MATRIX)."""
    o = [f" INERTIA TENSOR OF {body.name.upper()} ABOUT ITS C.G. (KG*M^2; PRODUCTS OF INERTIA ARE THE NEGATIVES "
         "OF THE OFF-DIAGONAL ENTRIES)", f"{'':8}" + _row(("X", "Y", "Z"), "", 11)]
    o += [f" {n:7}" + _row(r, ".4f", 11) for n, r in zip(("X", "Y", "Z"), body.inertia_array)]
    return "\n".join(o) + "\n"


def format_section(sol: Solution, name: str, *, normalization: str = "largest", ke_mass: str = "full",
                   units: str = "SI") -> str:
    """One result section of :func:`format_text` (a name of :data:`RESULT_SECTIONS`), the same lines."""
    return "\n".join(_section_lines(sol, name, normalization=normalization, ke_mass=ke_mass, units=units)) + "\n"


def _section_lines(sol: Solution, name: str, *, normalization: str, ke_mass: str, units: str) -> list:
    from engsim.report import units as un
    s = sol.system
    L, LN = un.factor(units, "length"), un.name(units, "length").upper()
    mm = units != "SI"
    multi = s.n_bodies > 1
    nd = s.n_dof
    dofs = dof_names(s.body_names, bare_single_body=True)
    short = [f"{n.split('.')[0][:3]}.{n.split('.')[1]}" for n in dofs] if multi else list(DOF_NAMES)
    reason = sol.engine_reduced_reason
    if s.is_reduced:  # the free DOF only; units scaled on the 6n layout, then the held DOF deleted again
        free = s.free_index
        short = [short[i] for i in free]
        dofs = tuple(dofs[i] for i in free)
        scale_matrix, scale_vector = un.scale_dof_matrix, un.scale_dof_vector

        def _full2(a):
            out = np.zeros((s.n_coordinates, s.n_coordinates))
            out[np.ix_(free, free)] = a
            return out

        un = _ReducedUnits(un, lambda a, u, k: scale_matrix(_full2(a), u, k)[np.ix_(free, free)],
                           lambda x, u: s.restrict(scale_vector(s.expand(x), u)) if np.shape(x)[-1] == len(free)
                           else scale_vector(x, u))
    if reason and name in ("elastic", "torque", "etra"):
        return {"elastic": [f" ELASTIC AXES, TORQUE ROLL AXIS AND ETRA: NOT REPORTED ({reason.upper()})"],
                "torque": [" TORQUE ROLL AXIS: NOT REPORTED (THE ENGINE HAS FEWER THAN SIX DOF)"],
                "etra": [" ELASTIC TORQUE ROLL AXIS: NOT REPORTED (THE ENGINE HAS FEWER THAN SIX DOF)"]}[name]
    if name == "mass":
        o = [" MASS MATRIX EQUALS...  (KG, KG*M^2)" if not mm else " MASS MATRIX EQUALS...  (KG, KG*MM^2)"]
        o += [_row(r, ".2f", 11 if not mm else 13) for r in un.scale_dof_matrix(shown_matrix(sol.mass_matrix), units, "mass")]
    elif name == "stiffness":
        o = [" STIFFNESS MATRIX EQUALS...  (N/M, N/RAD, N*M/RAD)" if not mm else
             " STIFFNESS MATRIX EQUALS...  (N/MM, N/RAD, N*MM/RAD)"]
        o += [_row(r, ".2f", 12 if not mm else 14)
              for r in un.scale_dof_matrix(shown_matrix(sol.stiffness_matrix), units, "stiffness")]
    elif name == "viscous":
        o = [" VISCOUS DAMPING MATRIX EQUALS...  (N-SEC/M, N-SEC/RAD, N*M-SEC/RAD)" if not mm else
             " VISCOUS DAMPING MATRIX EQUALS...  (N-SEC/MM, N-SEC/RAD, N*MM-SEC/RAD)"]
        o += [_row(r, ".3f", 12 if not mm else 14) for r in un.scale_dof_matrix(shown_matrix(sol.viscous_matrix), units, "viscous")]
    elif name == "structural":
        o = [" STRUCTURAL DAMPING MATRIX EQUALS...  (N/M, N/RAD, N*M/RAD; COMPLEX STIFFNESS K + i D/PI)" if not mm
             else " STRUCTURAL DAMPING MATRIX EQUALS...  (N/MM, N/RAD, N*MM/RAD; COMPLEX STIFFNESS K + i D/PI)"]
        o += [_row(r, ".2f", 12 if not mm else 14)
              for r in un.scale_dof_matrix(shown_matrix(sol.structural_matrix), units, "stiffness")]
    elif name == "elastic":
        o = [f" CENTER OF ELASTICITY ({'METERS' if not mm else LN}) (MEASURED FROM THE C.G.)"
             + ("  - OF THE ENGINE, OTHER BODIES CLAMPED" if multi else ""),
             f"{'X':>12}{'Y':>12}{'Z':>12}", _row(sol.elastic.point * L, ".3f" if mm else ".6f", 12),
             "", " ELASTIC CENTER ROTATION MATRIX  (ROWS: ELASTIC AXES IN X Y Z)"]
        o += [_row(r, ".6f", 12) for r in shown_matrix(sol.elastic.axes)]
    elif name == "torque":
        o = [f" TORQUE ROLL AXIS DIRECTION (TORQUE ABOUT {_axis_name(sol.crank_axis)}, THROUGH THE C.G.)",
             _row(sol.torque_axis, ".4f", 10)]
    elif name == "etra":
        o = [" ELASTIC TORQUE ROLL AXIS (STATIC ROTATION UNDER THE TORQUE; POINT NEAREST THE C.G., FROM THE C.G.)",
             "   DIRECTION" + _row(sol.etra.direction, ".4f", 10) + f"   POINT ({LN if mm else 'M'})"
             + _row(sol.etra.point * L, ".1f" if mm else ".4f", 10),
             f"   ANGLE TO THE TORQUE ROLL AXIS {sol.tra_etra_angle_deg:.2f} DEG   "
             + "   ".join(f"{k.upper()} {'-' if v is None else f'{v:.2f}'}"
                          for k, v in properties.projected_angles_deg(sol.torque_axis, sol.etra.direction).items())
             + (f" (PROJECTED)   C.G. DISTANCE {sol.etra.cg_distance:.4f} M" if not mm else
                f" (PROJECTED)   C.G. DISTANCE {sol.etra.cg_distance * L:.1f} MM")]
    elif name == "static":
        o = [f" STATIC DEFLECTIONS ARE ... ({'METERS' if not mm else 'MM'}, RADIANS)  (DYNAMIC/STATIC STIFFNESS = "
             + (f"{sol.static.ratio:g})" if sol.static.uniform else "PER MOUNT, ABOVE)")
             + ("" if tuple(s.up) == (0.0, 0.0, 1.0) else "  (GRAVITY ALONG -UP, UP = ["
                + ", ".join(f"{v:.4g}" for v in s.up) + "])"),
             f"{'':14}" + _row(DOF_NAMES, "", 10)]
        fmt = ".5f" if not mm else ".3f"
        if multi:
            o += [f" {bb.name[:8] + ' C.G.':13}" + _row(un.scale_dof_vector(x, units), fmt, 10)
                  for bb, x in zip(s.all_bodies, sol.static.bodies)]
        else:
            o.append(f" {'C.G.':13}" + _row(un.scale_dof_vector(sol.static.cg, units), fmt, 10))
        o += _table(" %-13.13s", [m.name for m in s.mounts], (np.asarray(sol.static.mounts).reshape(-1, 3) * L, fmt, 10))
    elif name == "shapes":
        shapes = sol.shapes(normalization)
        if mm:  # translations in mm (per unit of the normalization); largest-DOF shapes renormalized in mm
            shapes = un.scale_dof_vector(shapes.T, units).T
            if normalization == "largest":
                idx = np.argmax(np.abs(shapes), axis=0)
                shapes = shapes / shapes[idx, np.arange(shapes.shape[1])]
        label = {"largest": "largest DOF", "mass": "mass matrix", "stiffness": "stiffness matrix"}[normalization]
        o = [f" THE MODE SHAPES ARE ... (normalized to {label}; columns are modes)",
             f"{'':{11 if multi else 8}}" + _row([f"MODE {i + 1}" for i in range(nd)], "", 10)]
        o += [f" {short[i]:{10 if multi else 7}}" + _row(r, ".3f", 10)
              for i, r in enumerate(shown_matrix(shapes))]
    elif name == "frequencies":
        o = [" NATURAL FREQUENCIES (CYCLES/SEC)", f"{'':8}" + _row(sol.frequencies_hz, ".2f", 10)]
    elif name == "kinetic_energy":
        o = [" KINETIC ENERGY DISTRIBUTION (PERCENT OF EACH MODE'S KINETIC ENERGY"
             + ("; DIAGONAL OF THE MASS MATRIX ONLY)" if ke_mass == "diagonal" else ")"),
             f"{'MODE':>5}{'HZ':>8}" + _row(short, "", 9 if not multi else 11)
             + ("   DOMINANT" if not multi else f"   {'DOMINANT':22}")
             + ("".join(f"{bb.name[:8].upper():>9}" for bb in s.all_bodies) if multi else "")]
        ke = sol.kinetic_energy(ke_mass)
        names = dofs
        for i, row in enumerate(ke):
            dom = f"{names[int(np.argmax(row))]} {float(np.max(row)):.1f}%"
            line = (f"{i + 1:5d}{sol.frequencies_hz[i]:8.2f}" + _row(row, ".1f", 9 if not multi else 11)
                    + (f"   {dom}" if not multi else f"   {dom:22}"))
            if multi:
                line += _row(sol.body_kinetic_energy_percent[i], ".1f", 9)
            o.append(line)
    elif name == "mount_forces":
        o = [" NORMALIZED MOUNT FORCES ARE ..." + ("  (FROM EACH MOUNT'S RELATIVE DEFLECTION)" if multi else ""),
             f"{'':22}{'FX':>8}{'FY':>8}{'FZ':>8}{'F RESULT':>10}"]
        names = [m.name for m in s.mounts]
        for i in range(nd):
            f = np.asarray(sol.mount_forces[i]).reshape(-1, 4)
            o += _table(f"   MODE {i + 1}  %-11.11s", names, (f[:, :3], ".2f", 8), (f[:, 3:], ".2f", 10))
        if s.has_rotational:  # the moments of the mounts' rotational rates, normalized the same way
            o += ["", " NORMALIZED MOUNT MOMENTS (ROTATIONAL RATES) ARE ...",
                  f"{'':22}{'MX':>8}{'MY':>8}{'MZ':>8}{'M RESULT':>10}"]
            for i in range(nd):
                f = np.asarray(sol.mount_moments[i]).reshape(-1, 4)
                o += _table(f"   MODE {i + 1}  %-11.11s", names, (f[:, :3], ".2f", 8), (f[:, 3:], ".2f", 10))
    else:
        raise ValueError(f"unknown report section {name!r}; choose from {RESULT_SECTIONS}")
    return o


class _ReducedUnits:
    """:mod:`engsim.report.units` with its DOF-matrix and DOF-vector scalings on a reduced system's free DOF."""

    def __init__(self, module, scale_dof_matrix, scale_dof_vector):
        self._module = module
        self.scale_dof_matrix = scale_dof_matrix
        self.scale_dof_vector = scale_dof_vector

    def __getattr__(self, name):
        return getattr(self._module, name)


def static_mount_loads(sol: Solution):
    """Each mount's static deflection in its own P Q R axes (m) and the static force it puts on its carried
    body, in X Y Z and in P Q R (N): ``F = -(k / ratio) u``, ``u`` the relative deflection of
    :attr:`Solution.static`.  For the engine alone on ground the forces' Z components add up to its weight.

    Returns ``(u_pqr (m, 3), force_xyz (m, 3), force_pqr (m, 3))``.
    """
    s, st = sol.system, sol.static
    rot = np.array([m.rotation for m in s.mounts])  # columns P, Q, R in reference axes
    u_pqr = np.einsum("mji,mj->mi", rot, st.mounts)
    ratios = np.array(st.mount_ratios, float) if st.mount_ratios else np.full(len(s.mounts), st.ratio)
    rates = np.array([m.rates for m in s.mounts]) / ratios[:, None]  # each mount's own ratio (issue 17)
    f_pqr = -rates * u_pqr
    f_xyz = np.einsum("mij,mj->mi", rot, f_pqr)
    return u_pqr, f_xyz, f_pqr


def format_static_loads(sol: Solution) -> str:
    """The table of :func:`static_mount_loads`."""
    u_pqr, f_xyz, f_pqr = static_mount_loads(sol)
    per = f"{sol.static.ratio:g}" if sol.static.uniform else "EACH MOUNT'S RATIO"
    o = [f" STATIC MOUNT LOADS  (STATIC RATES = DYNAMIC / {per}; FORCE ON THE CARRIED BODY)",
         f"{'':14}{'DEFLECTION IN P Q R (M)':>30}{'FORCE X Y Z (N)':>30}{'FORCE P Q R (N)':>30}",
         f"{'':14}" + _row(("P", "Q", "R", "FX", "FY", "FZ", "FP", "FQ", "FR"), "", 10)]
    for m, u, fx, fp in zip(sol.system.mounts, u_pqr, f_xyz, f_pqr):
        o.append(f" {m.name[:13]:13}" + _row(u, ".5f", 10) + _row(fx, ".1f", 10) + _row(fp, ".1f", 10))
    o.append(f" {'SUM':13}{'':30}" + _row(f_xyz.sum(axis=0), ".1f", 10))
    return "\n".join(o) + "\n"


def format_complex_modes(cm) -> str:
    """Damped (complex) modes: natural and damped frequencies, damping ratios, and the complex mode shapes
    as magnitude and phase (degrees) of each DOF, each mode scaled so its largest DOF is real and +1
    (:class:`~engsim.analysis.linear.ComplexModes`)."""
    n = len(cm.eigenvalues)
    o = [" COMPLEX (DAMPED) MODES   NATURAL HZ   DAMPED HZ   DAMPING RATIO   EIGENVALUE (1/S)"]
    for i in range(n):
        lam = cm.eigenvalues[i]
        o.append(f"   MODE {i + 1:<3}{'':11}{cm.natural_frequencies_hz[i]:10.3f}{cm.damped_frequencies_hz[i]:12.3f}"
                 f"{cm.damping_ratios[i]:16.4f}   {lam.real:.4g} {'+' if lam.imag >= 0 else '-'} {abs(lam.imag):.4g}i")
    rates = getattr(cm, "overdamped_rates", ())
    if len(rates):
        o.append(f"   AND {len(rates) // 2} OVERDAMPED MODE(S), DECAY RATES " + ", ".join(f"{r:.4g}" for r in rates)
                 + " 1/S")
    nd = cm.vectors.shape[0]
    names = list(DOF_NAMES) if nd == 6 else [f"DOF {j + 1}" for j in range(nd)]
    o += ["", " COMPLEX MODE SHAPES  (MAGNITUDE / PHASE IN DEGREES; COLUMNS ARE MODES)",
          f"{'':8}" + _row([f"MODE {i + 1}" for i in range(n)], "", 14)]
    for j in range(nd):
        z = cm.vectors[j]
        o.append(f" {names[j]:7}" + "".join(f"{abs(v):7.3f}/{np.degrees(np.angle(v)):6.1f}" for v in z))
    return "\n".join(o) + "\n"
