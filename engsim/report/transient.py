"""Report of a transient event (:class:`engsim.sim.transient.TransientResult`): text, JSON, CSV, plots.

Imports nothing from the MuJoCo side: it reads the result's attributes only.
Files are written atomically (:mod:`engsim.io.atomic`); plots are matplotlib
(Agg), PNG.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from engsim.io.atomic import write_text_atomic
from engsim.model.system import AXIS_NAMES
from engsim.report.plots import figure, save

__all__ = ["format_text", "to_json", "history_csv", "write_outputs", "plot_cg", "plot_mounts", "plot_path",
           "plot_order_tracks", "format_order_tracks"]

_DOF = ("x", "y", "z", "rx", "ry", "rz")


def to_json(result) -> str:
    """``engsim transient --json`` (NaN never printed: absent values are null)."""
    return json.dumps(result.to_dict(), indent=1, allow_nan=False) + "\n"


def _fmt_si(quantity, value):
    if quantity.startswith("force"):
        return f"{value:10.1f} N"
    if quantity.startswith("rotation"):
        return f"{value * 1e3:10.3f} mrad"
    if quantity.startswith("velocity"):
        return f"{value * 1e3:10.3f} mm/s"
    if quantity.startswith("acceleration"):
        return f"{value:10.4f} m/s2"
    return f"{value * 1e3:10.3f} mm"


def format_text(result) -> str:
    """The summary ``engsim transient`` prints: the run, the peaks, the stops and the limits."""
    r = result
    o = [f"engsim transient  event {r.event.name!r}"
         + (f", start case {r.case.name!r}" if r.case is not None else "")
         + f"  ({r.integrator} dt={r.timestep:g} s, {r.steps:,} steps, {r.steps_per_second:,.0f} steps/s)"]
    o.append(f"start: static equilibrium at t = 0 (MuJoCo Newton, {r.start_iterations} iterations, residual "
             f"{r.start_residual:.1e} of the load); engine C.G. "
             + " ".join(f"{v * 1e3:+.3f}" for v in r.start_displacement[:3]) + " mm, rotation "
             + " ".join(f"{v * 1e3:+.3f}" for v in r.start_displacement[3:6]) + " mrad")
    for note in r.notes:
        o.append(f"note: {note}")
    o += ["", f"{'peak':<10} {'quantity':<24} {'value':>15} {'at':>9}"]
    for p in r.peaks:
        o.append(f"{p.name:<10} {p.quantity:<24} {_fmt_si(p.quantity, p.value):>15} {p.time_s:8.3f}s")
    o += ["", f"{'mount':<10} {'time on stops (s)':>30}   {'largest share of limit':>30}   (" + ", ".join(AXIS_NAMES) + ")"]
    for i, name in enumerate(r.mount_names):
        stops = " ".join(f"{v:9.3f}" for v in r.time_on_stops_s[i])
        used = " ".join(f"{v * 100:8.1f}%" if np.isfinite(v) else f"{'-':>9}" for v in r.limit_used_max[i])
        o.append(f"{name:<10} {stops:>30}   {used:>30}")
    if r.worst is not None:
        w = r.worst
        verdict = "BEYOND the limit" if w.used > 1 else "within the limit"
        o += ["", f"worst against the limits: {w.mount} {w.axis} {w.deflection * 1e3:+.3f} mm at {w.time_s:.3f} s, "
                  f"{w.used * 100:.1f}% of its {w.limit * 1e3:+.3f} mm limit ({verdict})"]
    else:
        o += ["", "no [mounts.limits] in the input: nothing to check the deflections against"]
    if r.event.run_up is not None:
        o += [""] + format_order_tracks(r)
    return "\n".join(o) + "\n"


def format_order_tracks(result) -> list:
    """A run-up's lines: per mount and order, the largest tracked force and its largest difference from the
    steady analytic response at the same rpm (both over the three local axes), relative to that order's
    largest steady force and to the largest of all."""
    r = result
    ru = r.event.run_up
    big = max((float(np.abs(tr.steady).max()) for tr in r.order_tracks), default=0.0)
    o = [f"run-up {ru.rpm_start:g} to {ru.rpm_end:g} rpm in {ru.duration:g} s: mount forces by order, tracked "
         f"against the steady analytic orders at the same rpm",
         f"{'mount':<18} {'order':>5} {'largest, N':>11} {'steady, N':>11} {'difference, N':>14} {'of own':>8} "
         f"{'of all':>8}"]
    for tr in r.order_tracks:
        a, st = np.abs(tr.amplitude), np.abs(tr.steady)
        diff = float(np.abs(a - st).max())
        own = float(st.max())
        o.append(f"{tr.mount:<18} {tr.order:5g} {a.max():11.3f} {own:11.3f} {diff:14.3g} "
                 + (f"{diff / own:8.1e}" if own > 1e-9 * max(big, 1e-300) else f"{'-':>8}")
                 + (f" {diff / big:8.1e}" if big > 0 else f" {'-':>8}"))
    if r.gyroscopic_change is not None:
        o.append(f"the gyroscopic coupling (left out of the run) changes the steady mount forces by at most "
                 f"{r.gyroscopic_change:.1e} of the largest over these rpm")
    return o


def history_csv(result) -> str:
    """Every step's time (s), each body's C.G. motion (m, rad; from the design position), the ground (m), each
    base input's base motion (m, ``<mount>.base.<axis>``), the couple on the engine (N*m), every mount's
    deflection (m), rate (m/s) and force (N) per local axis (with rotational rates also its rotation (rad),
    rotation rate (rad/s) and moment (N*m)), and every named point's displacement (m), velocity
    (m/s) and acceleration (m/s^2), global axes."""
    r = result
    cols = ["time_s"]
    data = [r.time[:, None]]
    for i, b in enumerate(r.system.all_bodies):
        cols += [f"{b.name}.{d}" for d in _DOF]
        data.append(r.displacement[:, 6 * i:6 * i + 6])
    if r.ground is not None:
        cols += ["ground.x", "ground.y", "ground.z"]
        data.append(r.ground)
    if r.base_input_displacement is not None:
        cols += [f"{b.mount}.base.{AXIS_NAMES[b.axis]}" for b in r.event.base_inputs]
        data.append(r.base_input_displacement)
    cols += ["torque.x", "torque.y", "torque.z"]
    data.append(r.torque)
    if r.rpm is not None:
        cols.append("rpm")
        data.append(r.rpm[:, None])
    moment = getattr(r, "moment", None)
    for i, name in enumerate(r.mount_names):
        for what, arr in (("deflection", r.deflection), ("deflection_rate", r.deflection_rate), ("force", r.force)):
            cols += [f"{name}.{what}.{ax}" for ax in AXIS_NAMES]
            data.append(arr[:, i, :])
        if moment is not None and r.system.mounts[i].has_rotational:  # rad, rad/s, N*m
            for what, arr in (("rotation", r.rotation), ("rotation_rate", r.rotation_rate), ("moment", moment)):
                cols += [f"{name}.{what}.{ax}" for ax in AXIS_NAMES]
                data.append(arr[:, i, :])
    for k, name in enumerate(getattr(r, "point_names", ())):
        for what, arr in (("displacement", r.point_displacement), ("velocity", r.point_velocity),
                          ("acceleration", r.point_acceleration)):
            cols += [f"{name}.{what}.{ax}" for ax in "xyz"]
            data.append(arr[:, k, :])
    table = np.hstack(data)
    buf = io.StringIO()
    buf.write(",".join(cols) + "\n")
    np.savetxt(buf, table, delimiter=",", fmt="%.9g")
    return buf.getvalue()


def plot_cg(result, path) -> Path:
    """The engine's C.G. translation (mm) and rotation (mrad) against time, with the couple."""
    r = result
    fig = figure(10, 7)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    for j, d in enumerate(_DOF[:3]):
        ax1.plot(r.time, r.displacement[:, j] * 1e3, label=d)
    for j, d in enumerate(_DOF[3:]):
        ax2.plot(r.time, r.displacement[:, 3 + j] * 1e3, label=d)
    for j, d in enumerate("xyz"):
        if np.any(r.torque[:, j]):
            ax3.plot(r.time, r.torque[:, j], label=f"T{d}")
    ax1.set_ylabel("C.G. translation, mm")
    ax2.set_ylabel("rotation, mrad")
    ax3.set_ylabel("couple, N*m")
    ax3.set_xlabel("time, s")
    for a in (ax1, ax2, ax3):
        a.grid(True, alpha=0.3)
        if a.lines:
            a.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{r.event.name}: engine C.G. motion (from the design position)")
    return save(fig, path)


def plot_mounts(result, path, what: str = "deflection") -> Path:
    """Every mount's deflection (mm; curve ends and limits dashed) or force (N) per local axis against time."""
    r = result
    nm = len(r.mount_names)
    fig = figure(11, 2.2 * nm + 1)
    axes = np.atleast_1d(fig.subplots(nm, 1, sharex=True))
    for i, (ax, name) in enumerate(zip(axes, r.mount_names)):
        m = r.system.mounts[i]
        for j, axis in enumerate(AXIS_NAMES):
            if what == "deflection":
                line, = ax.plot(r.time, r.deflection[:, i, j] * 1e3, label=axis)
                c = m.curves[j]
                if c is not None:
                    for x in (c.deflection[0], c.deflection[-1]):
                        ax.axhline(x * 1e3, color=line.get_color(), ls=":", lw=0.8)
                if m.limits[j] is not None:
                    for x in m.limits[j]:
                        ax.axhline(x * 1e3, color=line.get_color(), ls="--", lw=1.0)
            else:
                ax.plot(r.time, r.force[:, i, j], label=axis)
        ax.set_ylabel(f"{name}\n" + ("mm" if what == "deflection" else "N"))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("time, s")
    fig.suptitle(f"{r.event.name}: mount {what}s, local axes"
                 + (" (dotted: curve ends, the stops; dashed: limits)" if what == "deflection" else
                    " (elastic + viscous)"))
    return save(fig, path)


def plot_path(result, path) -> Path:
    """The engine C.G.'s path (mm) in the three planes of the global axes, start and end marked."""
    r = result
    fig = figure(12, 4)
    axes = fig.subplots(1, 3)
    p = r.displacement[:, :3] * 1e3
    for ax, (a, b) in zip(axes, ((0, 2), (1, 2), (0, 1))):
        ax.plot(p[:, a], p[:, b], lw=1)
        ax.plot(p[0, a], p[0, b], "o", color="green", label="start")
        ax.plot(p[-1, a], p[-1, b], "s", color="red", label="end")
        ax.set_xlabel(f"{'XYZ'[a]}, mm")
        ax.set_ylabel(f"{'XYZ'[b]}, mm")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{r.event.name}: path of the engine C.G.")
    return save(fig, path)


def plot_order_tracks(result, path) -> Path:
    """A run-up's order tracks: each mount's force magnitude (largest local axis) per order against rpm,
    tracked (solid) and steady analytic (dashed), the orders that carry force only."""
    r = result
    names = r.mount_names
    fig = figure(11, 2.4 * len(names) + 1)
    axes = np.atleast_1d(fig.subplots(len(names), 1, sharex=True))
    big = max((float(np.abs(tr.steady).max()) for tr in r.order_tracks), default=0.0)
    for ax, name in zip(axes, names):
        for tr in r.order_tracks:
            if tr.mount != name or np.abs(tr.steady).max() < 1e-3 * big:
                continue
            line, = ax.plot(tr.rpm, np.abs(tr.amplitude).max(axis=1), label=f"order {tr.order:g}")
            ax.plot(tr.rpm, np.abs(tr.steady).max(axis=1), ls="--", color=line.get_color(), lw=1)
        ax.set_ylabel(f"{name}\nN")
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc="upper left", fontsize=7)
    axes[-1].set_xlabel("rpm")
    fig.suptitle(f"{r.event.name}: mount force by order (largest local axis), tracked; dashed: steady analytic")
    return save(fig, path)


def write_outputs(result, outdir) -> list:
    """Write the CSV history, the JSON summary and the plots into ``outdir``; returns the paths written."""
    out = Path(outdir)
    name = result.event.name
    paths = []
    p = out / f"{name}-history.csv"
    write_text_atomic(p, history_csv(result))
    paths.append(p)
    p = out / f"{name}-summary.json"
    write_text_atomic(p, to_json(result))
    paths.append(p)
    paths.append(plot_cg(result, out / f"{name}-cg.png"))
    paths.append(plot_mounts(result, out / f"{name}-deflections.png", "deflection"))
    paths.append(plot_mounts(result, out / f"{name}-forces.png", "force"))
    paths.append(plot_path(result, out / f"{name}-path.png"))
    if result.event.run_up is not None:
        paths.append(plot_order_tracks(result, out / f"{name}-orders.png"))
    return paths
