"""Reports of ``engsim optimize``: the before/after table, the JSON, the convergence plot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from engsim.errors import OptionError
from engsim.studies.optimize import OptimizationResult

__all__ = ["format_text", "to_dict", "plot_convergence", "JSON_KEYS", "PLOT_FORMATS"]

#: The pinned keys of ``engsim optimize --json`` (``verified`` is added with ``--verify``).
JSON_KEYS = ("feasible", "objective", "start", "variables", "constraints", "frequencies_hz",
             "kinetic_energy_percent", "evaluations", "seconds")
PLOT_FORMATS = (".png", ".svg")

_UNIT = {"frequency_hz": "Hz", "dominant_kinetic_energy_percent": "%", "frequency_gap_hz": "Hz",
         "idle_isolation_margin": "", "transmitted_force_n": "N", "loss_peak_hz": "Hz",
         "max_order_mount_force_n": "N"}
_OBJECTIVE_UNIT = {"min_dominant_kinetic_energy_percent": "%", "sum_squared_kinetic_energy_deficit": "%^2",
                   "torque_roll_axis_misalignment_deg": "deg", "idle_mount_force": "N",
                   "robust_min_dominant_kinetic_energy_percent": "%", "transmitted_force_n": "N",
                   "max_order_mount_force_n": "N"}


def _unit(quantity, label) -> str:
    if quantity == "static_deflection":
        return "rad" if label.split(".")[-1].startswith("THETA") else "m"
    return _UNIT[quantity]


def _num(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-" if v is None or math.isnan(v) else ("inf" if v > 0 else "-inf")
    return f"{v:.6g}"


def _listed(v):
    return [float(x) for x in v] if isinstance(v, (list, tuple)) else float(v)


def to_dict(result: OptimizationResult, *, verified: bool | None = None, robustness=None) -> dict:
    """The JSON of ``engsim optimize --json``: exactly :data:`JSON_KEYS` (and ``verified``
    with ``--verify``, ``robustness`` with ``--tolerance``). SI quantities; variables in the
    input file's units; no NaN (``null``)."""
    def clean(x):
        return None if isinstance(x, float) and not math.isfinite(x) else x

    out = {
        "feasible": bool(result.feasible),
        "objective": clean(float(result.objective)),
        "start": {"objective": clean(float(result.start.objective)), "feasible": bool(result.start.feasible)},
        "variables": {k: _listed(v) for k, v in result.variables.items()},
        "constraints": [c.to_dict() for c in result.constraints],
        "frequencies_hz": [clean(float(f)) for f in result.frequencies_hz],
        "kinetic_energy_percent": [[clean(float(x)) for x in row] for row in result.kinetic_energy_percent],
        "evaluations": int(result.evaluations),
        "seconds": float(result.seconds),
    }
    for c in out["constraints"]:
        c["values"] = [clean(v) for v in c["values"]]
    if verified is not None:
        out["verified"] = bool(verified)
    if robustness is not None:
        out["robustness"] = {k: clean(v) if isinstance(v, float) else v for k, v in robustness.to_dict().items()}
    return out


def format_text(result: OptimizationResult, *, verified: bool | None = None, verify_failures=(),
                robustness=None) -> str:
    """The before/after report: objective, result, misses, variables, constraints, modes, effort."""
    spec = result.spec
    ob = spec.objective
    o = []
    title = result.system.title
    o.append(f"engsim optimize: {title}")
    o.append(f"design file {spec.path}; method {result.method}, seed {result.seed}; gradients of the polish: "
             f"{result.gradients}; KE shares: {'diagonal of M' if spec.ke_mass == 'diagonal' else 'full mass matrix'}")
    unit = _OBJECTIVE_UNIT[ob.name]
    o.append(f"objective: {ob.sense} {ob.name} ({unit}): start {_num(result.start.objective)}"
             f" ({'feasible' if result.start.feasible else 'infeasible'}) -> optimum {_num(result.objective)}")
    o.append("")
    misses = [(c, m) for c in result.constraints for m in c.misses]
    if result.feasible:
        o.append("RESULT: feasible design found (every constraint met)")
    else:
        o.append("RESULT: NO FEASIBLE DESIGN FOUND; the best infeasible design is written. It misses:")
        for c, (label, value, side, bound, amount) in misses:
            u = _unit(c.quantity, label)
            where = "below min" if side == "min" else "above max"
            o.append(f"  {c.quantity} [{label}]: {_num(value)} {u}, {where} {_num(bound)} by {_num(amount)} {u}")
    if verified is not None:
        if verified:
            o.append("MuJoCo verification of the optimum (engsim verify): passed")
        else:
            o.append("MuJoCo verification of the optimum (engsim verify): FAILED"
                     + (f": {'; '.join(verify_failures)}" if verify_failures else ""))
    if robustness is not None:
        rb = robustness
        o.append(f"Rate tolerance +-{rb.tolerance_percent:g} %: {rb.corners_meeting} of {rb.corners} corners "
                 f"({'all' if rb.all_corners else 'a seeded sample'}; {100 * rb.corner_share:.1f} %) and "
                 f"{rb.monte_carlo_meeting} of {rb.monte_carlo} Monte Carlo samples "
                 f"({100 * rb.monte_carlo_share:.1f} %) meet every constraint")
    o.append("")
    o.append(f"Variables (the input file's units, {spec.units})")
    o.append(f"  {'name':<32} {'start':>14} {'optimum':>14} {'min':>12} {'max':>12}")
    bounds = {}
    for v in spec.free:
        for n, lo, hi in zip(v.entries, v.lower, v.upper):
            bounds[n] = (lo, hi)
    for v in spec.variables:
        now = np.atleast_1d(result.variables[v.name])
        before = np.atleast_1d(result.start.variables[v.name])
        for n, a, b in zip(v.entries, before, now):
            lo, hi = bounds.get(n, (None, None))
            o.append(f"  {n:<32} {_num(float(a)):>14} {_num(float(b)):>14} "
                     f"{_num(lo) if lo is not None else 'linked':>12} {_num(hi) if hi is not None else '':>12}")
    for v in spec.links:
        if v.same_as:
            o.append(f"  linked: {v.name} = {v.same_as}")
        else:
            off = spec.mirror_offset(result.system, v.plane)
            axis = {"xz": "y", "xy": "z", "yz": "x"}[v.plane]
            o.append(f"  linked: {v.name} = {v.mirror_of} mirrored in the plane {axis} = {off:.6g} ({v.plane}, "
                     "through the engine's C.G.)")
    if result.projected:
        o.append("  the input lay outside the bounds; the optimizer started from its projection:")
        for n, a, b in result.projected:
            o.append(f"    {n}: {_num(a)} -> {_num(b)}")
    if spec.constraints:
        o.append("")
        o.append("Constraints (SI)")
        o.append(f"  {'quantity [entry]':<48} {'start':>11} {'optimum':>11} {'min':>9} {'max':>9}  met")
        for c0, c in zip(result.start.constraints, result.constraints):
            by = f" by {c.by}" if c.by else ""
            o.append(f"  {c.quantity}{by}")
            missed = {m[0] for m in c.misses}
            for j, label in enumerate(c.labels):
                lo, hi = c.min[j], c.max[j]
                if not math.isfinite(lo) and not math.isfinite(hi):
                    continue
                u = _unit(c.quantity, label)
                name = f"    [{label}]" + (f" ({u})" if u else "")
                o.append(f"  {name:<48} {_num(c0.values[j]):>11} {_num(c.values[j]):>11} "
                         f"{_num(lo) if math.isfinite(lo) else '':>9} {_num(hi) if math.isfinite(hi) else '':>9}  "
                         f"{'no' if label in missed else 'yes'}")
    o.append("")
    o.append("Modes (Hz; dominant DOF by the best one-to-one pairing of modes and DOF; KE %)")
    o.append(f"  {'mode':>4} {'start Hz':>10} {'DOF':>14} {'KE %':>7}   {'optimum Hz':>10} {'DOF':>14} {'KE %':>7}")
    for i in range(len(result.frequencies_hz)):
        def cell(ev):
            if not ev.pairing:
                return f"{_num(ev.frequencies_hz[i]):>10} {'-':>14} {'-':>7}"
            j = list(spec.dof_labels).index(ev.pairing[i])
            return f"{ev.frequencies_hz[i]:>10.4f} {ev.pairing[i]:>14} {ev.kinetic_energy_percent[i, j]:>7.2f}"
        o.append(f"  {i + 1:>4} {cell(result.start)}   {cell(result.optimum)}")
    if result.pairing_changed:
        o.append("  the pairing of modes and dominant DOF changed during the optimization: start "
                 f"{' '.join(result.start.pairing)} -> optimum {' '.join(result.optimum.pairing)}")
    o.append("")
    phases = {}
    for h in result.history:
        phases[h.phase] = max(phases.get(h.phase, 0), h.step)
    effort = ", ".join(f"{'global phase' if k == 'global' else 'polish'}: {n} "
                       f"{'generations' if k == 'global' else 'iterations'}" for k, n in phases.items() if k != "start")
    o.append(f"{result.evaluations} designs evaluated in {result.seconds:.2f} s" + (f" ({effort})" if effort else ""))
    return "\n".join(o) + "\n"


def plot_convergence(result: OptimizationResult, path) -> Path:
    """Objective of the best-so-far and of each generation's / iteration's design against the
    designs evaluated (filled: feasible, hollow: infeasible), and the worst constraint miss
    (scaled by its bound), PNG or SVG by the extension, written atomically."""
    path = Path(path)
    if path.suffix.lower() not in PLOT_FORMATS:
        raise OptionError(f"plot file {path.name!r}: use a .png or .svg extension")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from engsim.io.atomic import atomic_path
    fig = Figure(figsize=(9, 6), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    hist = result.history
    ev = np.array([h.evaluations for h in hist], float)
    obj = np.array([h.objective for h in hist], float)
    feas = np.array([h.feasible for h in hist], bool)
    viol = np.array([h.violation for h in hist], float)
    colors = {"start": "k", "global": "tab:blue", "polish": "tab:orange"}
    for phase in ("start", "global", "polish"):
        sel = np.array([h.phase == phase for h in hist], bool)
        if not sel.any():
            continue
        label = {"start": "start", "global": "differential evolution (best per generation)",
                 "polish": "SLSQP polish (per iteration)"}[phase]
        ax.plot(ev[sel], obj[sel], "-", color=colors[phase], lw=1, alpha=0.6)
        if (sel & feas).any():
            ax.plot(ev[sel & feas], obj[sel & feas], "o", color=colors[phase], ms=4, label=f"{label}, feasible")
        if (sel & ~feas).any():
            ax.plot(ev[sel & ~feas], obj[sel & ~feas], "o", mfc="none", color=colors[phase], ms=4,
                    label=f"{label}, infeasible")
        missed = sel & (viol > 0)
        if missed.any():
            ax2.semilogy(ev[missed], viol[missed], "o-", color=colors[phase], lw=1, ms=3)
    if not np.any(viol > 0):
        ax2.text(0.5, 0.5, "every constraint met at every design shown", transform=ax2.transAxes,
                 ha="center", va="center", color="0.4")
        ax2.set_yticks([])
    ob = result.spec.objective
    ax.axhline(result.objective, color="0.5", lw=0.8, ls="--")
    ax.set_ylabel(f"{ob.name} ({_OBJECTIVE_UNIT[ob.name]})")
    ax.set_title(f"engsim optimize: {ob.sense} {ob.name}; "
                 f"{'feasible' if result.feasible else 'no feasible design'}", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax2.set_ylabel("worst miss / bound")
    ax2.set_xlabel("designs evaluated")
    ax2.grid(True, alpha=0.3)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix[1:].lower(), dpi=100)
    return path
