"""The included JSON files (``engsim report --include``): what each is, read and checked, and its tables and plots.

The JSON of ``engsim optimize``, ``static``, ``calibrate``, ``transient`` and ``verify`` (``--json``) is recognised by
its pinned keys (:func:`include_kind`) and shown as that command's tables and plots; anything else as a key/value
table.  The files' numbers are shown as they are: nothing is re-run.

- :class:`Include` / :func:`read_include` / :func:`include_kind` / :data:`INCLUDE_KINDS` -- one included file
- :func:`include_html` -- its part of the page
- :func:`static_html` -- the operating points of ``engsim static``'s JSON (also the report's operating point)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engsim.errors import InputError
from engsim.model.system import DOF_NAMES
from engsim.report.html.checks import verification_html
from engsim.report.html.page import FREQUENCY_DECIMALS, Raw, escape, finite, fmt, heat_table, paragraph, table, verdict

__all__ = ["INCLUDE_KINDS", "Include", "include_kind", "read_include", "include_html", "static_html"]


#: Kinds of included JSON recognised by their keys (anything else: a key/value table).
INCLUDE_KINDS = ("optimize", "static", "calibrate", "transient", "verify", "generic")


@dataclass(frozen=True)
class Include:
    """One included JSON file (``engsim report --include``): its name, the JSON, and the kind recognised by
    its keys."""

    name: str
    kind: str
    data: object


def include_kind(data) -> str:
    """The command whose ``--json`` ``data`` is, recognised by the pinned keys:
    ``optimize`` (feasible, objective, variables, constraints), ``static`` (``cases`` of
    {converged, cg_displacement, ...}), ``calibrate`` (measured_hz, singular_values,
    pairing), ``transient`` (peaks, time_on_stops_s, limit_used_max), ``verify``
    (linearized, blind, modes); else ``generic``."""
    if not isinstance(data, dict):
        return "generic"
    keys = set(data)
    if {"feasible", "objective", "variables", "constraints"} <= keys:
        return "optimize"
    cases = data.get("cases")
    if (isinstance(cases, list) and cases and all(isinstance(c, dict) for c in cases)
            and all({"converged", "cg_displacement"} & set(c) for c in cases)):
        return "static"
    if len({"measured_hz", "singular_values", "pairing", "unidentified", "residual_percent"} & keys) >= 2:
        return "calibrate"
    if len({"peaks", "time_on_stops_s", "limit_used_max"} & keys) >= 2:
        return "transient"
    if {"linearized", "blind", "modes", "passed"} <= keys or {"case", "equilibrium", "linearized", "passed"} <= keys:
        return "verify"
    return "generic"


def read_include(path) -> Include:
    """Read a JSON file to include (the checks of every input: regular file, size, UTF-8).

    Raises
    ------
    InputError
        Naming the file and line when it is not JSON.
    """
    from engsim.io.validate import read_input_text
    text = read_input_text(path, utf8=True, what="JSON file written by engsim optimize/static/calibrate/transient")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not JSON: {exc.msg} (column {exc.colno})", path=str(path), line=exc.lineno,
                         field=f"include={str(path)!r}",
                         hint="give the JSON output of engsim optimize, static, calibrate or transient") from None
    return Include(name=Path(path).name, kind=include_kind(data), data=data)


def _get(d, key, default=None):
    """``d[key]`` if ``d`` is a dict that has it, else ``default`` (an included file may hold anything)."""
    return d.get(key, default) if isinstance(d, dict) else default


def _flatten(value, prefix="", out=None, limit=2000):
    """[(dotted key, value)] of every leaf of ``value`` (lists of numbers shown whole), at most ``limit``."""
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(v, f"{prefix}.{k}" if prefix else str(k), out, limit)
    elif isinstance(value, list) and value and all(finite(x) or x is None for x in value):
        shown = ", ".join(fmt(x, ".6g") for x in value[:60]) + (f", ... ({len(value)} values)" if len(value) > 60
                                                                else "")
        out.append((prefix, Raw(f"<span class=mono>[{escape(shown)}]</span>")))
    elif isinstance(value, list):
        if not value:
            out.append((prefix, "[]"))
        for i, v in enumerate(value):
            _flatten(v, f"{prefix}[{i}]", out, limit)
    else:
        out.append((prefix, value if not isinstance(value, float) else float(value)))
    return out


def _generic_table(data, tid):
    """Any JSON as a key/value table of its leaves (the first 2000)."""
    rows = _flatten(data)
    note = paragraph("(first 2000 entries)") if len(rows) >= 2000 else ""
    return table(["key", "value"], [list(r) for r in rows], formats=[None, ".6g"], tid=tid) + note


def _vec(v, n=None):
    """``v`` as a list whose non-numbers are None (``n``: padded or cut to ``n``); [] for a non-list."""
    v = v if isinstance(v, list) else []
    return [x if finite(x) else None for x in (v if n is None else (v + [None] * n)[:n])]


def _include_optimize(d, tid, plots):
    """``engsim optimize``'s JSON: the optimum, its variables, its constraints met, its modes and KE."""
    start = _get(_get(d, "start"), "objective")
    o = [paragraph(f"objective {fmt(_get(d, 'objective'), '.6g')} (start {fmt(start, '.6g')}"
                   f"); {'feasible' if d.get('feasible') else 'NO feasible design found'}; "
                   f"{d.get('evaluations', '?')} designs evaluated in {fmt(d.get('seconds'), '.2f')} s"
                   + (f"; MuJoCo verification {'passed' if d['verified'] else 'FAILED'}" if "verified" in d else ""),
                   "note" if d.get("feasible") else "fail")]
    rows = []
    for k, v in (d.get("variables") or {}).items():
        vals = v if isinstance(v, list) else [v]
        rows.append([k, Raw("<span class=mono>" + escape(", ".join(fmt(x, ".6g") for x in vals)) + "</span>")])
    o.append(table(["variable", "optimum (input file units)"], rows, tid=f"{tid}-variables", caption="Variables"))
    rows = []
    for c in d.get("constraints") or []:
        vals, lo, hi = _vec(c.get("values")), _vec(c.get("min")), _vec(c.get("max"))
        for j, v in enumerate(vals):
            lo_j = lo[j] if j < len(lo) else None
            hi_j = hi[j] if j < len(hi) else None
            if lo_j is None and hi_j is None:
                continue
            met = (v is not None and (lo_j is None or v >= lo_j - 1e-9 * abs(lo_j))
                   and (hi_j is None or v <= hi_j + 1e-9 * abs(hi_j)))
            rows.append([c.get("quantity", ""), j + 1, v, lo_j, hi_j, verdict(met)])
    if rows:
        o.append(table(["constraint", "entry", "value", "min", "max", "met"], rows,
                       formats=[None, ".0f", ".6g", ".6g", ".6g", None], tid=f"{tid}-constraints",
                       caption="Constraints at the optimum (SI; met within 1e-9 of the bound)"))
    f = _vec(d.get("frequencies_hz"))
    ke = d.get("kinetic_energy_percent") or []
    rows = []
    for i, fi in enumerate(f):
        row = ke[i] if i < len(ke) and isinstance(ke[i], list) else []
        vals = [x for x in row if finite(x)]
        rows.append([i + 1, fi, max(vals) if vals else None])
    o.append(table(["mode", "frequency (Hz)", "largest KE share (%)"], rows,
                   formats=[".0f", f".{FREQUENCY_DECIMALS}f", ".1f"], tid=f"{tid}-modes",
                   caption="Modes of the optimum"))
    if ke and all(isinstance(r, list) for r in ke):
        n = len(ke[0])
        names = _std_dof(n)
        o.append(heat_table(np.array([[x if finite(x) else np.nan for x in r] for r in ke], float),
                            [f"mode {i + 1}" for i in range(len(ke))], names, f"{tid}-ke",
                            caption="Kinetic energy distribution of the optimum (%)"))
    if "robustness" in d:
        o.append(_generic_table(d["robustness"], f"{tid}-robustness"))
    return "\n".join(o)


def _std_dof(n):
    """DOF names of ``n`` values without body names: ``X .. THETAZ`` for 6, else ``b1.X`` ... ``bN.THETAZ``."""
    if n == 6:
        return list(DOF_NAMES)
    return [f"b{i // 6 + 1}.{DOF_NAMES[i % 6]}" for i in range(n)]


def static_html(d, tid, plots) -> str:
    """The operating points of ``engsim static``'s JSON ``d``: every case's C.G. motion, its mounts, bodies and
    tangent modes, and a plot of every case's frequencies; table ids start with ``tid``."""
    o = []
    cases = d.get("cases") or []
    rows = []
    for c in cases:
        x = _vec(c.get("cg_displacement"), 6)
        load = _get(c, "load") or {}
        torque = _vec(_get(load, "torque"), 3) if isinstance(load, dict) and "torque" in load else [None] * 3
        rows.append([c.get("name", ""), verdict(c.get("converged")), c.get("iterations"),
                     Raw("<span class=mono>" + escape(", ".join(fmt(t, ".6g") for t in torque)) + "</span>")
                     if any(t is not None for t in torque) else None]
                    + [None if v is None else 1000 * v for v in x])
    o.append(table(["load case", "converged", "iterations", "torque (N m)", "X (mm)", "Y (mm)", "Z (mm)",
                    "\u03b8x (mrad)", "\u03b8y (mrad)", "\u03b8z (mrad)"], rows,
                   formats=[None, None, ".0f", None] + [".3f"] * 6,
                   tid=f"{tid}-cases", caption="Static equilibrium of each load case: engine C.G. translation and "
                                               "rotation vector (global axes)"))
    for k, c in enumerate(cases):
        name = c.get("name", f"case {k + 1}")
        o.append(f"<h3>Load case {escape(name)}</h3>")
        rows = []
        for m in c.get("mounts") or []:
            dfl = _vec(m.get("deflection"), 3)
            rows.append([m.get("name", "")] + [None if v is None else 1000 * v for v in dfl]
                        + _vec(m.get("force"), 3) + _vec(m.get("tangent_rates"), 3)
                        + [None if v is None else 100 * v for v in _vec(m.get("limit_used"), 3)])
        if rows:
            o.append(table(["mount", "\u0394P (mm)", "\u0394Q (mm)", "\u0394R (mm)", "FP (N)", "FQ (N)", "FR (N)",
                            "kP (N/m)", "kQ (N/m)", "kR (N/m)", "limit P (%)", "limit Q (%)", "limit R (%)"], rows,
                           formats=[None] + [".3f"] * 3 + [".1f"] * 3 + [".0f"] * 3 + [".1f"] * 3,
                           tid=f"{tid}-mounts-{k + 1}",
                           caption="Mounts at the operating point (local axes): deflection, restoring force, static "
                                   "tangent rates, share of the nearer deflection limit"))
        bodies = c.get("bodies") or []
        if len(bodies) > 1:
            rows = [[b.get("name", "")] + [None if v is None else 1000 * v for v in _vec(b.get("displacement"), 6)]
                    for b in bodies]
            o.append(table(["body", "X (mm)", "Y (mm)", "Z (mm)", "\u03b8x (mrad)", "\u03b8y (mrad)",
                            "\u03b8z (mrad)"], rows, formats=[None] + [".3f"] * 6, tid=f"{tid}-bodies-{k + 1}"))
        f = _vec(c.get("frequencies_hz"))
        ke = c.get("kinetic_energy_percent") or []
        if f:
            if ke and all(isinstance(r, list) for r in ke) and len(ke) == len(f):
                dn = d.get("dof_names")
                names = list(dn) if isinstance(dn, list) and len(dn) == len(ke[0]) else _std_dof(len(ke[0]))
                if len(names) == 6:
                    names = [n.split(".")[-1] for n in names]
                rows = []
                for i, fi in enumerate(f):
                    r = [x if finite(x) else -1 for x in ke[i]]
                    j = int(np.argmax(r))
                    rows.append([i + 1, fi, names[j], ke[i][j]])
                o.append(table(["mode", "frequency (Hz)", "dominant DOF", "KE purity (%)"], rows,
                               formats=[".0f", f".{FREQUENCY_DECIMALS}f", None, ".1f"], tid=f"{tid}-modes-{k + 1}",
                               caption="Tangent modes at the operating point"))
            else:
                o.append(table(["mode", "frequency (Hz)"], [[i + 1, fi] for i, fi in enumerate(f)],
                               formats=[".0f", f".{FREQUENCY_DECIMALS}f"], tid=f"{tid}-modes-{k + 1}"))
    freq_cases = [(c.get("name", f"case {k + 1}"), _vec(c.get("frequencies_hz"))) for k, c in enumerate(cases)]
    freq_cases = [(n, [x for x in f if x is not None]) for n, f in freq_cases]
    if any(f for _, f in freq_cases):
        o.append(plots.figure(_plot_case_frequencies, freq_cases,
                              caption="Tangent natural frequencies of each load case"))
    return "\n".join(o)


def _plot_case_frequencies(cases, path):
    """Each load case's tangent natural frequencies on its own line ([(name, frequencies)])."""
    from engsim.report.plots import figure, save
    fig = figure(10, 1.2 + 0.6 * max(len(cases), 2))
    ax = fig.subplots()
    for i, (name, f) in enumerate(cases):
        ax.plot(f, [i] * len(f), "o", ms=7)
        for j, x in enumerate(f):
            ax.annotate(str(j + 1), (x, i), textcoords="offset points", xytext=(0, 7), ha="center", fontsize=8)
    ax.set_yticks(range(len(cases)), [n for n, _ in cases])
    ax.set_ylim(-0.7, len(cases) - 0.3)
    ax.set_xlabel("frequency (Hz)")
    ax.grid(True, axis="x", alpha=0.3)
    ax.set_title("Natural frequencies at each operating point")
    return save(fig, path)


def _include_calibrate(d, tid, plots):
    """``engsim calibrate``'s JSON: measured against calibrated frequencies, the parameters, identifiability."""
    flags = [f"converged: {'yes' if d.get('converged') else 'NO'}"]
    if "underdetermined" in d:
        flags.append("UNDERDETERMINED (more parameters than the data and priors fix; the result is not unique)"
                     if d.get("underdetermined") else "determined by the data")
    if d.get("pairing_rule"):
        flags.append(f"pairing: {d['pairing_rule']}")
    o = [paragraph("; ".join(flags), "fail" if d.get("underdetermined") or not d.get("converged") else "note")]
    meas, model, res = _vec(d.get("measured_hz")), _vec(d.get("frequencies_hz")), _vec(d.get("residual_percent"))
    pairing = d.get("pairing") or []
    n = max(len(meas), len(model))
    rows = []
    for i in range(n):
        pair = pairing[i] if i < len(pairing) and isinstance(pairing[i], list) else [None, None]
        rows.append([i + 1, meas[i] if i < len(meas) else None, model[i] if i < len(model) else None,
                     res[i] if i < len(res) else None, None if len(pair) < 2 or pair[1] is None else pair[1]])
    o.append(table(["measured mode", "measured (Hz)", "calibrated (Hz)", "residual (%)", "paired model mode"],
                   rows, formats=[".0f", f".{FREQUENCY_DECIMALS}f", f".{FREQUENCY_DECIMALS}f", ".3f", ".0f"],
                   tid=f"{tid}-modes", caption="Measured against calibrated frequencies"))
    rows = []
    for name, p in (d.get("parameters") or {}).items():
        rows.append([name, _get(p, "start"), _get(p, "value"), _get(p, "sigma"),
                     (100 * (_get(p, "value") / _get(p, "start") - 1)
                      if finite(_get(p, "value")) and finite(_get(p, "start")) and _get(p, "start") else None)])
    if rows:
        o.append(table(["parameter", "start", "calibrated", "\u03c3 (posterior)", "change (%)"], rows,
                       formats=[None, ".6g", ".6g", ".3g", ".2f"], tid=f"{tid}-parameters",
                       caption="Parameters (input file units)"))
    sv = _vec(d.get("singular_values"))
    if sv:
        o.append(table(["#", "singular value"], [[i + 1, s] for i, s in enumerate(sv)], formats=[".0f", ".4g"],
                       tid=f"{tid}-singular", caption="Singular values of the weighted Jacobian at the solution"))
    un = d.get("unidentified") or []
    if un:
        rows = []
        for u in un:
            direction = _get(u, "direction") or {}
            rows.append([_get(u, "singular_value"), ", ".join(f"{k} {fmt(v, '+.3f')}" for k, v in direction.items())])
        o.append(table(["singular value", "direction (parameter weights)"], rows, formats=[".3g", None],
                       tid=f"{tid}-unidentified", caption="Parameter combinations the data do not determine"))
    else:
        o.append(paragraph("Every parameter combination is determined by the data (no unidentified direction)."))
    if meas and model:
        pairs = [(a, b) for a, b in zip(meas, model) if a is not None and b is not None]
        if pairs:
            o.append(plots.figure(_plot_calibration, pairs, caption="Measured against calibrated frequencies"))
    return "\n".join(o)


def _plot_calibration(pairs, path):
    """Calibrated against measured frequency of each mode ([(measured, calibrated)]), the diagonal dashed."""
    from engsim.report.plots import figure, save
    fig = figure(7, 5)
    ax = fig.subplots()
    m, c = np.array(pairs, float).T
    lim = [0, 1.1 * max(m.max(), c.max())]
    ax.plot(lim, lim, color="0.6", lw=1, ls="--", label="calibrated = measured")
    ax.plot(m, c, "o", ms=7, label="modes")
    for i, (a, b) in enumerate(zip(m, c)):
        ax.annotate(str(i + 1), (a, b), textcoords="offset points", xytext=(6, -10), fontsize=8)
    ax.set_xlim(lim)
    ax.set_ylim(lim)
    ax.set_xlabel("measured (Hz)")
    ax.set_ylabel("calibrated model (Hz)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)


def _include_transient(d, tid, plots):
    """``engsim transient``'s JSON: the peaks, the time on the stops and beyond the limits, the worst mount."""
    o = []
    peaks = d.get("peaks") or []
    if peaks:
        rows = [[_get(p, "name"), _get(p, "quantity"), _get(p, "value"), _get(p, "time_s")] for p in peaks]
        o.append(table(["name", "quantity", "peak value (SI)", "at (s)"], rows, formats=[None, None, ".5g", ".4f"],
                       tid=f"{tid}-peaks", sortable=True, caption="Peak values and when they occur"))
    for key, caption, scale, unit in (("time_on_stops_s", "Time beyond each curve's outermost breakpoints (on the "
                                       "stops)", 1.0, "s"),
                                      ("time_beyond_limits_s", "Time beyond each deflection limit", 1.0, "s"),
                                      ("limit_used_max", "Largest share of each deflection limit used", 100.0, "%")):
        per_mount = d.get(key) or {}
        if per_mount:
            rows = [[name] + [None if v is None else scale * v for v in _vec(vals, 3)]
                    for name, vals in per_mount.items()]
            o.append(table(["mount", f"P ({unit})", f"Q ({unit})", f"R ({unit})"], rows,
                           formats=[None] + [".4f" if unit == "s" else ".1f"] * 3, tid=f"{tid}-{key}",
                           caption=caption))
    if d.get("event") is not None:
        o.insert(0, paragraph(f"event {d.get('event')}"
                              + (f" from load case {d['start_case']}" if d.get("start_case") else "")
                              + (f"; {fmt(d.get('duration_s'), '.3g')} s at {fmt(d.get('timestep_s'), '.3g')} s steps"
                                 if "duration_s" in d else "")
                              + (f" ({d.get('integrator')})" if d.get("integrator") else "")))
    worst = [(name, max(x for x in _vec(vals, 3) if x is not None)) for name, vals in
             (d.get("limit_used_max") or {}).items() if any(x is not None for x in _vec(vals, 3))]
    if worst:
        name, share = max(worst, key=lambda t: t[1])
        o.append(paragraph(f"Worst against the limits: {name}, {100 * share:.1f} % of its limit.",
                           "fail" if share > 1 else "note"))
    return "\n".join(o)


_INCLUDE_TITLE = {"optimize": "engsim optimize", "static": "engsim static (operating points)",
                  "calibrate": "engsim calibrate (model updating)", "transient": "engsim transient (event)",
                  "verify": "engsim verify (MuJoCo cross-validation)", "generic": "included JSON"}


def include_html(inc: Include, k: int, plots) -> str:
    """The part of the page of the ``k``-th included file ``inc``: its kind's tables and plots (``plots``: an
    :class:`engsim.report.html.page.SvgPlots`), and its other keys as a key/value table."""
    tid = f"include-{k}"
    d = inc.data
    render = {"optimize": _include_optimize, "static": static_html, "calibrate": _include_calibrate,
              "transient": _include_transient}.get(inc.kind)
    o = [f"<h3>{escape(_INCLUDE_TITLE[inc.kind])}: <code>{escape(inc.name)}</code></h3>"]
    if render is not None:
        o.append(render(d, tid, plots))
    elif inc.kind == "verify":
        o.append(verification_html(d))
    else:
        o.append(_generic_table(d, tid))
    pinned = {"optimize": {"feasible", "objective", "start", "variables", "constraints", "frequencies_hz",
                           "kinetic_energy_percent", "evaluations", "seconds", "verified", "robustness"},
              "static": {"cases", "dof_names"},
              "calibrate": {"frequencies_hz", "measured_hz", "residual_percent", "parameters", "singular_values",
                            "unidentified", "pairing", "converged", "underdetermined", "pairing_rule"},
              "transient": {"peaks", "time_on_stops_s", "limit_used_max", "time_beyond_limits_s", "event",
                            "start_case", "duration_s", "timestep_s", "integrator"}}.get(inc.kind)
    if pinned is not None and isinstance(d, dict):
        rest = {key: v for key, v in d.items() if key not in pinned}
        if rest:
            o.append("<details><summary>Further keys of this file</summary>" + _generic_table(rest, f"{tid}-rest")
                     + "</details>")
    return "\n".join(o)
