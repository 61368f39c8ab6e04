"""``engsim static``: the operating points of the load cases as text and as JSON.

JSON keys (pinned by issue 11): ``cases`` [{``name``, ``converged``, ``iterations``, ``cg_displacement`` (6: the
engine C.G.'s translation in m and rotation vector in rad, global axes), ``bodies`` [{``name``,
``displacement`` (6)}], ``mounts`` [{``name``, ``deflection`` (3, local), ``force`` (3, local, the curve's
restoring force), ``tangent_rates`` (3, static), ``limit_used`` (3, the fraction of the nearer limit, or null)}],
``frequencies_hz``, ``mode_shapes``, ``kinetic_energy_percent``}].  A mount with rotational rates also has
``rotation`` (3, rad: the relative rotation vector in its axes) and ``moment`` (3, N*m, about P, Q, R) beside
``force``.  Besides them: the load case itself, the
fraction of the load reached, the residual, each mount's curve ``segment`` and ``on_stop`` flags, the
static-tangent frequencies (what a settled MuJoCo model linearizes to) and whether an eigenvalue is complex.
A case that did not converge has null modes (``frequencies_hz``: null) and says how far it got.
"""

from __future__ import annotations

import numpy as np

from engsim.model.system import AXIS_NAMES, dof_names

__all__ = ["to_dict", "format_text"]


def _l(a):
    return np.asarray(a, float).tolist()


def _case_dict(op) -> dict:
    n = op.system.n_bodies
    disp = op.displacement.reshape(n, 6)
    d = {
        "name": op.case.name,
        "converged": bool(op.converged),
        "iterations": int(op.iterations),
        "load_reached": float(op.load_reached),
        "residual_n": float(op.residual_norm),
        "load": {"gravity": op.case.gravity, "torque": list(op.case.torque), "force": list(op.case.force),
                 "acceleration_g": list(op.case.acceleration_g)},
        "cg_displacement": _l(op.cg_displacement),
        "bodies": [{"name": b.name, "displacement": _l(disp[i])} for i, b in enumerate(op.system.all_bodies)],
        "mounts": [{"name": m.name, "deflection": list(m.deflection), "force": list(m.force), **_rotational(m, mt),
                    "tangent_rates": list(m.tangent_rates), "limit_used": None if m.limit_used is None
                    else list(m.limit_used), "segment": list(m.segment), "on_stop": list(m.on_stop),
                    "static_ratio": float(r)}
                   for m, r, mt in zip(op.mounts, op.ratios, op.system.mounts)],
        "frequencies_hz": None, "mode_shapes": None, "kinetic_energy_percent": None,
        "static_tangent_frequencies_hz": None, "complex_eigenvalues": None,
    }
    if op.modes is not None:
        d.update({
            "frequencies_hz": _l(op.modes.frequencies_hz),
            "mode_shapes": _l(op.modes.vectors.T),
            "kinetic_energy_percent": _l(op.kinetic_energy_percent),
            "static_tangent_frequencies_hz": _l(op.static_modes.frequencies_hz),
            "complex_eigenvalues": bool(op.modes.complex or op.static_modes.complex),
            "max_imag_ratio": float(max(op.modes.max_imag_ratio, op.static_modes.max_imag_ratio)),
        })
    return d


def _rotational(ms, mount) -> dict:
    """``rotation`` (rad) and ``moment`` (N*m) about P, Q, R beside ``force``, where the mount has rotational
    rates (nothing otherwise: the keys of other files as before)."""
    if not getattr(mount, "has_rotational", False):
        return {}
    return {"rotation": list(ms.rotation), "moment": list(ms.moment)}


def to_dict(ops) -> dict:
    """``{"dof_names": [...], "gravity_m_s2": g, "cases": [...]}`` of a sequence of OperatingPoint (``g``: the
    system's gravity, m/s^2; null without cases)."""
    ops = tuple(ops)
    names = list(ops[0].system.dof_names) if ops else []
    return {"dof_names": names, "gravity_m_s2": float(ops[0].system.gravity) if ops else None,
            "cases": [_case_dict(op) for op in ops]}


def _fmt_limit(v):
    return "     -" if v is None else f"{100 * v:5.0f}%"


def format_text(ops) -> str:
    """A plain-text report: the gravity used, then per case the load, the C.G. motion, every mount, and the
    tangent modes."""
    ops = tuple(ops)
    o = [f" GRAVITY (M/S^2)  {ops[0].system.gravity:g}  (THE WEIGHT OF A CASE WITH WEIGHT ON)", ""] if ops else []
    for op in ops:
        sysm, c = op.system, op.case
        o += [f" LOAD CASE {c.name}: torque {list(c.torque)} N*m, force {list(c.force)} N, "
              f"acceleration {list(c.acceleration_g)} g, weight {'on' if c.gravity else 'off'}",
              f"   {'converged' if op.converged else 'DID NOT CONVERGE'} in {op.iterations} Newton iterations"
              + ("" if op.converged else f" (load reached {100 * op.load_reached:.1f} %, residual "
                                         f"{op.residual_norm:.3g} N)"), ""]
        disp = op.displacement.reshape(sysm.n_bodies, 6)
        o.append(f"   {'body':<10} {'X mm':>9} {'Y mm':>9} {'Z mm':>9} {'RX mrad':>9} {'RY mrad':>9} {'RZ mrad':>9}")
        for b, row in zip(sysm.all_bodies, disp):
            o.append(f"   {b.name:<10} " + " ".join(f"{1e3 * v:9.3f}" for v in row))
        o += ["", "   mount      axis         defl mm    force N  tangent N/mm  segment  limit used"]
        for m, ms in zip(sysm.mounts, op.mounts):
            for a, ax in enumerate(AXIS_NAMES):
                seg = "linear" if ms.segment[a] < 0 else (f"{ms.segment[a]}" + (" stop" if ms.on_stop[a] else ""))
                lim = _fmt_limit(None if ms.limit_used is None else ms.limit_used[a])
                o.append(f"   {m.name if a == 0 else '':<10} {ax:<11} {1e3 * ms.deflection[a]:9.3f} "
                         f"{ms.force[a]:10.1f} {1e-3 * ms.tangent_rates[a]:13.2f}  {seg:>7}  {lim:>10}")
        rot = [(m, ms) for m, ms in zip(sysm.mounts, op.mounts) if m.has_rotational]
        if rot:  # the rotational rates' relative rotation and moment (finite-rotation law), only where given
            o += ["", "   mount      about     rotation mrad   moment N*m"]
            for m, ms in rot:
                for a, ax in enumerate(AXIS_NAMES):
                    o.append(f"   {m.name if a == 0 else '':<10} {ax:<11} {1e3 * ms.rotation[a]:11.4f} "
                             f"{ms.moment[a]:12.4f}")
        if op.modes is not None:
            names = dof_names(sysm.body_names, bare_single_body=True)
            if sysm.is_reduced:  # the free DOF only
                names = tuple(names[i] for i in sysm.free_index)
            idx = np.argmax(op.kinetic_energy_percent, axis=1)
            o += ["", "   mode  dynamic tangent Hz  static tangent Hz  dominant DOF (KE %)"]
            for i, (f, fs) in enumerate(zip(op.modes.frequencies_hz, op.static_modes.frequencies_hz)):
                j = idx[i]
                o.append(f"   {i + 1:4d}  {f:18.3f}  {fs:17.3f}  {names[j]} ({op.kinetic_energy_percent[i, j]:.1f})")
            if op.modes.complex or op.static_modes.complex:
                o.append(f"   note: complex eigenvalues (largest |Im|/|lambda| "
                         f"{max(op.modes.max_imag_ratio, op.static_modes.max_imag_ratio):.2e}): real parts shown")
            else:
                o.append(f"   (tangent K non-symmetric from the couple fixed in global axes; eigenvalues real, "
                         f"largest |Im|/|lambda| {max(op.modes.max_imag_ratio, op.static_modes.max_imag_ratio):.1e})")
        o.append("")
    return "\n".join(o)
