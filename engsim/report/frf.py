"""Reports of the forced response: text, JSON and CSV of a
:class:`~engsim.analysis.frf.FrequencyResponse` and an
:class:`~engsim.analysis.frf.IdleShake` (SI: m, rad, N, Hz; phases in degrees).

Any number of bodies.  The keys of the engine alone stay what they were:
``cg_displacement`` (and velocity, acceleration) describe the engine's C.G.
(frequencies x 6); ``bodies`` holds every body's C.G. motion, the engine first;
``mount_forces`` every mount's force on its base side; ``ground_force`` the sum
over the mounts on ground.

Several inputs (``excitations``, each with its ``form``, body or mount, axis,
gain and delay) act together.  Base inputs (``base:MOUNT``): the response per
metre of base motion in the JSON (m/m, rad/m, N/m); per mm in the text, CSV and
plots with ``units="mm"`` (mm/mm, rad/mm, N/mm).
"""

from __future__ import annotations

import numpy as np

from engsim.analysis.frf import FrequencyResponse, IdleShake
from engsim.analysis.linear import ComplexModes
from engsim.model.system import GROUND, dof_names

__all__ = ["to_dict", "idle_to_dict", "format_text", "format_idle", "to_csv", "excitation_to_dict", "input_scale"]

_CSV_DOF = ("x", "y", "z", "rx", "ry", "rz")


def _magphase(a) -> dict:
    a = np.asarray(a)
    return {"magnitude": np.abs(a).tolist(), "phase_deg": np.degrees(np.angle(a)).tolist()}


def _split(cg, n_bodies):
    """(nf, 6n) -> n arrays (nf, 6)."""
    return [cg[:, 6 * i:6 * i + 6] for i in range(n_bodies)]


def _modes_dict(cm: ComplexModes) -> dict:
    """The oscillatory modes' lists; with overdamped modes (see
    :class:`engsim.analysis.frf.DampedModes`) also ``overdamped`` (their
    number) and ``overdamped_decay_rates`` (1/s, two real roots each)."""
    out = {"damped_hz": cm.damped_frequencies_hz.tolist(), "natural_hz": cm.natural_frequencies_hz.tolist(),
           "damping_ratio": cm.damping_ratios.tolist()}
    rates = getattr(cm, "overdamped_rates", ())
    if len(rates):
        out["overdamped"] = len(rates) // 2
        out["overdamped_decay_rates"] = [float(r) for r in rates]
    return out


def excitation_to_dict(e) -> dict:
    """One input of ``excitations``: its ``form`` (force, torque, load, base), ``label``, ``body`` (the loaded
    body, or the body a moving mount carries), ``mount`` (base inputs; else None), ``axis``, ``gain``, ``delay`` (s)."""
    base = getattr(e, "form", "") == "base"
    return {"form": getattr(e, "form", "load") or "load", "label": e.label, "body": e.body or None,
            "mount": e.mount if base else None, "axis": getattr(e, "axis", "") or None,
            "gain": float(getattr(e, "gain", 1.0)), "delay": float(getattr(e, "delay", 0.0))}


def input_scale(resp: FrequencyResponse, units: str = "SI") -> tuple:
    """``(factor, words)``: what a per-input SI number is multiplied by in ``units`` for the input's own unit
    (base inputs per mm with ``units="mm"``: 1e-3; loads: 1), and the words ``PER ...`` of the headings."""
    from engsim.report import units as un
    if not resp.is_base_input:
        return 1.0, "PER UNIT EXCITATION"
    length = un.factor(units, "length")
    return 1.0 / length, f"PER {'MM' if length != 1.0 else 'M'} OF BASE MOTION"


def idle_to_dict(idle: IdleShake) -> dict:
    """JSON-ready dict of an idle-shake analysis."""
    motion = _split(idle.cg, len(idle.body_names))
    return {"firing_hz": idle.firing_hz, "rpm": idle.rpm, "cylinders": idle.cylinders, "source": idle.source,
            "orders": [float(k) for k in idle.orders],
            "harmonics_hz": idle.harmonics_hz.tolist(), "torque_amplitude_nm": idle.amplitudes.tolist(),
            "cg_motion": _magphase(motion[0]), "mount_forces": _magphase(idle.mount_forces),
            "ground_force": _magphase(idle.ground_force),
            "bodies": [{"name": n, "motion": _magphase(x)} for n, x in zip(idle.body_names, motion)],
            "natural_hz": idle.natural_hz.tolist(), "frequency_ratio": idle.ratio.tolist(),
            "isolated": idle.isolated.tolist(), "isolation_margin": idle.margin,
            **_moments(idle)}


def _moments(r) -> dict:
    """``mount_moments`` (N*m, each mount's moment on its base side from its rotational rates) where a mount has
    rotational rates; nothing otherwise (the keys of other files as before)."""
    mom = getattr(r, "mount_moments", None)
    return {} if mom is None else {"mount_moments": _magphase(mom)}


def to_dict(resp: FrequencyResponse, modes: ComplexModes | None = None, idle: IdleShake | None = None, *,
            gravity: float | None = None) -> dict:
    """JSON-ready dict of a forced response (and optionally its complex modes and an idle-shake analysis);
    ``gravity``: the system's (m/s^2), ``gravity_m_s2`` in the dict when given."""
    n = resp.n_bodies
    disp, vel, acc = (_split(a, n) for a in (resp.cg, resp.cg_velocity(), resp.cg_acceleration()))
    pv, pa = resp.point_velocity(), resp.point_acceleration()
    out = {"excitation": resp.excitation.label, "excited_body": resp.excitation.body, "method": resp.method,
           "damping": resp.damping, "frequencies_hz": resp.frequencies_hz.tolist(),
           "cg_displacement": _magphase(disp[0]), "cg_velocity": _magphase(vel[0]),
           "cg_acceleration": _magphase(acc[0]),
           "points": {lab: {"body": body, "displacement": _magphase(resp.points[:, i]),
                            "velocity": _magphase(pv[:, i]), "acceleration": _magphase(pa[:, i])}
                      for i, (lab, body) in enumerate(zip(resp.point_labels, resp.point_bodies))},
           "mount_forces": _magphase(resp.mount_forces), **_moments(resp),
           "mounts": [{"name": m, "between": [b, c]}
                      for m, b, c in zip(resp.mount_names, resp.mount_bases, resp.mount_carried)],
           "ground_force": _magphase(resp.ground_force),
           "dof_names": list(resp.dof_names),
           "bodies": [{"name": name, "displacement": _magphase(d), "velocity": _magphase(v),
                       "acceleration": _magphase(a)}
                      for name, d, v, a in zip(resp.body_names, disp, vel, acc)],
           "excitations": [excitation_to_dict(e) for e in (resp.excitations or (resp.excitation,))]}
    if modes is not None:
        out["complex_modes"] = _modes_dict(modes)
    if idle is not None:
        out["idle_shake"] = idle_to_dict(idle)
    if gravity is not None:
        out["gravity_m_s2"] = float(gravity)
    return out


def to_csv(resp: FrequencyResponse, *, units: str = "SI") -> str:
    """One row per frequency: the engine's C.G. and every mount force (as for the engine alone), then
    the further bodies' C.G. and the force into the ground; magnitude and phase (deg) of each.

    ``units="mm"``: C.G. translations in mm per unit excitation, their magnitude columns named
    ``..._mag_mm`` (forces in N and rotations in rad either way).  Base inputs with ``units="mm"``: every
    number per mm of base motion, the magnitude columns named ``..._mag_mm_per_mm`` (translations) and
    ``..._mag_per_mm`` (rotations, forces)."""
    from engsim.report import units as un
    mm = un.check_units(units) != "SI"
    per, _ = input_scale(resp, units)
    tail = "_per_mm" if mm and resp.is_base_input else ""

    def mag(d):
        return ("mag_mm" if mm and d in ("x", "y", "z") else "mag") + tail

    cols = ["frequency_hz"] + [f"cg_{d}_{q if q != 'mag' else mag(d)}" for d in _CSV_DOF
                               for q in ("mag", "phase_deg")]
    cols += [f"{n}_f{a}_{q if q != 'mag' else 'mag' + tail}" for n in resp.mount_names for a in "xyz"
             for q in ("mag", "phase_deg")]
    cols += [f"{b}_{d}_{q if q != 'mag' else mag(d)}" for b in resp.body_names[1:] for d in _CSV_DOF
             for q in ("mag", "phase_deg")]
    cols += [f"ground_f{a}_{q if q != 'mag' else 'mag' + tail}" for a in "xyz" for q in ("mag", "phase_deg")]
    nf = len(resp.frequencies_hz)
    cg = un.scale_dof_vector(resp.cg.real, units) + 1j * un.scale_dof_vector(resp.cg.imag, units)
    z = np.concatenate([cg[:, :6], resp.mount_forces.reshape(nf, -1), cg[:, 6:], resp.ground_force], axis=1) * per
    table = np.empty((nf, 1 + 2 * z.shape[1]))
    table[:, 0] = resp.frequencies_hz
    table[:, 1::2] = np.abs(z)
    table[:, 2::2] = np.degrees(np.angle(z))
    rows = [",".join(cols)] + [",".join(repr(float(v)) for v in row) for row in table]
    return "\n".join(rows) + "\n"


def _dof_labels(resp):
    return list(dof_names(resp.body_names, bare_single_body=True))


def format_idle(idle: IdleShake) -> list:
    """Lines of the idle-shake table."""
    nn = len(idle.natural_hz)
    w = len(str(nn))
    rpm = f"{idle.rpm:g} rpm" if np.isfinite(idle.rpm) else "idle"
    crank = idle.source == "crank_train"
    source = ("the crank train's load at the firing orders " + ", ".join(f"{k:g}" for k in idle.orders)
              + " (gas, inertia, counterweights, balance shafts)" if crank else
              "the cylinder-count approximation (a torque about the crank axis)")
    o = [f" IDLE SHAKE: {idle.cylinders} cylinders at {rpm}, firing {idle.firing_hz:.2f} Hz"
         + ("" if len(idle.body_names) == 1 or crank else f" (torque on {idle.body_names[0]})"),
         f"   excitation: {source}",
         f"   isolation (firing / natural > sqrt(2)): margin {idle.margin:.2f} "
         f"({'all modes isolated' if idle.isolated.all() else 'NOT all isolated'})"]
    for i in range(nn):
        o.append(f"   mode {i + 1:<{w}} {idle.natural_hz[i]:7.2f} Hz  ratio {idle.ratio[i]:5.2f}  "
                 f"{'isolated' if idle.isolated[i] else 'NOT isolated'}")
    for h, hz in enumerate(idle.harmonics_hz):
        amp = (f"order {idle.orders[h]:g}, torque {idle.amplitudes[h]:.4g} N*m" if crank
               else f"{idle.amplitudes[h]:g} N*m")
        o.append(f"   harmonic {h + 1} ({hz:.2f} Hz, {amp}): mount force resultants "
                 + ", ".join(f"{n} {np.linalg.norm(np.abs(fv)):.1f} N"
                             for n, fv in zip(idle.mount_names, idle.mount_forces[h])))
        if idle.mount_moments is not None:
            o.append(f"   harmonic {h + 1}: mount moment resultants "
                     + ", ".join(f"{n} {np.linalg.norm(np.abs(mv)):.3g} N*m"
                                 for n, mv in zip(idle.mount_names, idle.mount_moments[h])))
        o.append(f"   harmonic {h + 1}: force into the ground {np.linalg.norm(np.abs(idle.ground_force[h])):.1f} N")
    return o


def format_text(resp: FrequencyResponse, modes: ComplexModes | None = None, idle: IdleShake | None = None, *,
                units: str = "SI", gravity: float | None = None) -> str:
    """The ``engsim frf`` text report: damped modes, peak responses, force into the ground, idle shake.

    ``units="mm"``: translations (C.G. and points) in mm per unit excitation; forces in N either way.
    ``gravity``: the system's (m/s^2), stated under the report's first line when given."""
    from engsim.report import units as un
    length = un.factor(units, "length")
    per, words = input_scale(resp, units)
    is_trans = np.array([(j % 6) < 3 for j in range(resp.cg.shape[1])])
    o = [f"FREQUENCY RESPONSE: {resp.excitation.label} ({resp.method}, damping: {resp.damping})"]
    if len(resp.excitations) > 1:
        o.append(f" {len(resp.excitations)} INPUTS ACTING TOGETHER (superposed)")
    if gravity is not None:
        o.append(f" GRAVITY (M/S^2)  {gravity:g}")
    if modes is not None:
        nm = len(modes.eigenvalues)
        w = len(str(nm))
        o += ["", " DAMPED MODES      natural Hz   damped Hz   damping ratio"]
        for i in range(nm):
            o.append(f"   mode {i + 1:<{w}}      {modes.natural_frequencies_hz[i]:10.3f}"
                     f"  {modes.damped_frequencies_hz[i]:10.3f}   {modes.damping_ratios[i]:12.4f}")
        rates = getattr(modes, "overdamped_rates", ())
        if len(rates):
            o.append(f"   {'and ' if nm else ''}{len(rates) // 2} overdamped mode{'s' if len(rates) > 2 else ''} "
                     "(no oscillation; the viscous damping gives real roots), decay rates "
                     + ", ".join(f"{r:.4g}" for r in rates) + " 1/s")
    freqs = resp.frequencies_hz
    names = _dof_labels(resp)
    w = max(8, max(len(n) for n in names) + 2)
    peak = np.argmax(np.abs(resp.cg), axis=0)
    o += ["", f" PEAK C.G. RESPONSE {words}" + ("  (TRANSLATIONS IN MM)" if length != 1.0 else ""),
          f"   {'DOF':{w}}{'peak':>12}{'at Hz':>10}"]
    for j, name in enumerate(names):
        o.append(f"   {name:{w}}{abs(resp.cg[peak[j], j]) * (length if is_trans[j] else 1.0) * per:12.4e}"
                 f"{freqs[peak[j]]:10.3f}")
    if len(resp.point_labels):
        o += ["", f" PEAK POINT RESPONSE {words} (resultant" + ("; MM)" if length != 1.0 else ")"),
              f"   {'point':24}{'peak':>12}{'at Hz':>10}"]
        mag = np.linalg.norm(np.abs(resp.points), axis=2) * length * per
        for i, lab in enumerate(resp.point_labels):
            j = int(np.argmax(mag[:, i]))
            where = lab if resp.n_bodies == 1 or lab.startswith(resp.point_bodies[i]) else f"{lab} ({resp.point_bodies[i]})"
            o.append(f"   {where:24}{mag[j, i]:12.4e}{freqs[j]:10.3f}")
    ground = [n for n, b in zip(resp.mount_names, resp.mount_bases) if b == GROUND]
    o += ["", f" PEAK FORCE INTO THE GROUND {words} (sum over {', '.join(ground)})",
          f"   {'axis':8}{'peak':>12}{'at Hz':>10}"]
    gpk = np.argmax(np.abs(resp.ground_force), axis=0)
    for j, ax in enumerate(("FX", "FY", "FZ")):
        o.append(f"   {ax:8}{abs(resp.ground_force[gpk[j], j]) * per:12.4e}{freqs[gpk[j]]:10.3f}")
    if idle is not None:
        o += [""] + format_idle(idle)
    return "\n".join(o) + "\n"
