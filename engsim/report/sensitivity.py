"""Reports of :class:`~engsim.analysis.sensitivity.Sensitivities`: text tables, JSON and a heat map.

The text report holds the table of ``d f_i / d p`` (per unit of each
parameter), the normalized sensitivities (percent change of f_i per percent
change of p), the derivative of each mode's dominant kinetic-energy share,
and with damped modes the derivatives of the damped frequencies and damping
ratios.  The heat map (PNG or SVG, matplotlib Agg, written atomically) shows
the normalized sensitivities, and for positions, angles and C.G. entries,
which have none, the percent change of f_i per unit of the parameter.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from engsim.model.units import NAMES
from engsim.analysis.sensitivity import NO_NORMALIZED_FIELDS, Sensitivities
from engsim.errors import OptionError

__all__ = ["to_dict", "format_text", "plot_sensitivities", "check_plot_path", "parameter_units", "PLOT_FORMATS",
           "forced_to_dict", "format_forced_text", "FORCED_UNITS"]

#: The unit of each forced-response quantity.
FORCED_UNITS = {"transmitted_force_n": "N", "loss_peak_hz": "Hz", "max_order_mount_force_n": "N"}

PLOT_FORMATS = (".png", ".svg")
#: The narrowest column of the text tables (a value such as ``-1.234e+00``).
_CELL = 10



def parameter_units(parameters) -> list:
    """The unit of each entry of a ParameterSet (``"N/m"``, ``"mm"``, ``"deg"``, ...)."""
    table = NAMES[parameters.units]
    return [table[s.kind] for s in parameters.slots]


def _list(a):
    """JSON-ready nested lists, NaN as None (null)."""
    arr = np.asarray(a, float)
    out = arr.astype(object)
    out[~np.isfinite(arr)] = None
    return out.tolist()


def to_dict(sens: Sensitivities, parameters=None) -> dict:
    """The JSON of ``engsim sensitivity``.

    Keys: ``parameters`` (scalar names), ``frequencies_hz`` (6n),
    ``dfrequency_dparameter`` (modes x parameters, Hz per unit),
    ``normalized`` (same shape, % per %, null for positions, angles and C.G.),
    ``dkinetic_energy_dparameter`` (modes x DOF x parameters, percent per
    unit); also ``dof_names``, ``units`` (the parameters' unit system),
    ``close_modes`` (1-based pairs of modes closer than 0.1 %),
    ``repeated_modes`` (those of one frequency, 1e-8 relative), and, with
    damped modes, ``damped_frequencies_hz``, ``damping_ratios``,
    ``ddamped_frequency_dparameter``, ``ddamping_ratio_dparameter`` and
    ``damped_close_modes``.
    ``parameters`` (a ParameterSet) adds ``parameter_units``.
    """
    out = {
        "parameters": list(sens.names),
        "frequencies_hz": _list(sens.frequencies_hz),
        "dfrequency_dparameter": _list(sens.dfrequency),
        "normalized": _list(sens.normalized),
        "dkinetic_energy_dparameter": _list(sens.dkinetic_energy) if sens.dkinetic_energy is not None else None,
        "dof_names": list(sens.dof_names),
        "units": sens.units,
        "close_modes": [[i + 1, j + 1] for i, j in sens.close_pairs],
        "repeated_modes": [[i + 1, j + 1] for i, j in sens.repeated_pairs],
    }
    if parameters is not None:
        out["parameter_units"] = parameter_units(parameters)
    if sens.damped_frequencies_hz is not None:
        out.update(damped_frequencies_hz=_list(sens.damped_frequencies_hz), damping_ratios=_list(sens.damping_ratios),
                   ddamped_frequency_dparameter=_list(sens.ddamped_frequency),
                   ddamping_ratio_dparameter=_list(sens.ddamping_ratio),
                   damped_close_modes=[[i + 1, j + 1] for i, j in sens.damped_close_pairs])
    return out


def _table(title, names, units, values, header, fmt):
    """Rows: parameters; columns: modes.  Each column is as wide as its widest header or value (at least
    :data:`_CELL` characters), a space before it, everything right-aligned: the headers stand over their values
    whatever their width."""
    wn = max([len("parameter")] + [len(n) for n in names])
    wu = max([len("unit")] + [len(u) for u in units])
    cells = [["-" if not np.isfinite(v) else fmt(v) for v in row] for row in values]
    widths = [max([_CELL, len(h0), len(h1)] + [len(row[j]) for row in cells])
              for j, (h0, h1) in enumerate(zip(header[0], header[1]))]

    def columns(items):
        return "".join(f" {c:>{w}}" for c, w in zip(items, widths))

    lines = [title, f"{'parameter':<{wn}}  {'unit':<{wu}}" + columns(header[0]),
             f"{'':<{wn}}  {'':<{wu}}" + columns(header[1])]
    for n, u, row in zip(names, units, cells):
        lines.append(f"{n:<{wn}}  {u:<{wu}}" + columns(row))
    return lines


def _dominant(sens):
    ke = sens.kinetic_energy_percent
    return np.argmax(ke, axis=1)


def format_text(sens: Sensitivities, parameters, *, title: str = "") -> str:
    """The text report of ``engsim sensitivity`` (``parameters``: the ParameterSet of ``sens``)."""
    units = parameter_units(parameters)
    n = sens.frequencies_hz.size
    short = [d.split(".", 1)[1] if n == 6 else d for d in sens.dof_names]
    dom = _dominant(sens)
    modes = ([f"mode {i + 1}" for i in range(n)], [f"{f:.3f} Hz" for f in sens.frequencies_hz])
    g = lambda v: f"{v + 0.0:.3e}"  # noqa: E731  (+ 0.0: no "-0.000e+00")
    o = [f"Sensitivities{(' of ' + title) if title else ''}",
         f"{len(sens.names)} parameters, in the input file's units ({sens.units}); derivatives per unit of each "
         "parameter; frequencies of the undamped modes; kinetic energy with the full mass matrix", ""]
    o += _table("d f / d p  (Hz per unit of the parameter)", sens.names, units, sens.dfrequency.T, modes, g)
    o.append("")
    fields = [s.field for s in parameters.slots]
    keep = [j for j, f in enumerate(fields) if f not in NO_NORMALIZED_FIELDS]
    if keep:
        o += _table("normalized: (p / f) d f / d p  (percent of f per percent of p; none for positions, angles, C.G.)",
                    [sens.names[j] for j in keep], [units[j] for j in keep], sens.normalized[:, keep].T, modes,
                    lambda v: f"{v:+.4f}")
        o.append("")
    if sens.dkinetic_energy is not None:
        ke_head = ([f"mode {i + 1}" for i in range(n)],
                   [f"{short[d]} {sens.kinetic_energy_percent[i, d]:.1f}%" for i, d in enumerate(dom)])
        dke = sens.dkinetic_energy[np.arange(n), dom]  # (modes, p)
        o += _table("d KE / d p of each mode's dominant DOF  (percent per unit of the parameter)", sens.names, units,
                    dke.T, ke_head, g)
        o.append("")
    if sens.damped_frequencies_hz is not None:
        dmodes = ([f"mode {i + 1}" for i in range(n)], [f"{f:.3f} Hz" for f in sens.damped_frequencies_hz])
        o += _table("d f_damped / d p  (Hz per unit; viscous C and structural D as K + iD/pi)", sens.names, units,
                    sens.ddamped_frequency.T, dmodes, g)
        o.append("")
        zmodes = ([f"mode {i + 1}" for i in range(n)], [f"z={z + 0.0:.4f}" for z in sens.damping_ratios])
        o += _table("d zeta / d p  (damping ratio per unit)", sens.names, units, sens.ddamping_ratio.T, zmodes, g)
        o.append("")
    repeated = {i for pair in sens.repeated_pairs for i in pair}
    for cl in sens.clusters:
        f = sens.frequencies_hz
        gap = (f[cl[-1]] - f[cl[0]]) / f[cl[0]] * 100
        names = ", ".join(str(i + 1) for i in cl)
        if all(i in repeated for i in cl):
            o.append(f"note: modes {names} have one frequency: each shows the mean d f of the group (only the "
                     "sum is defined there); their single d KE describe the solver's basis, the sum of their KE "
                     "shares per DOF is exact")
        else:
            o.append(f"note: modes {names} lie within {gap:.2g} % of each other: their derivatives hold only for "
                     "parameter changes well below that gap (the modes veer and exchange shapes); the sums over "
                     "them hold further")
    for cl in sens.damped_clusters:
        o.append(f"note: damped modes {', '.join(str(i + 1) for i in cl)} lie within 0.1 % of each other: their "
                 "d f_damped and d zeta hold only for changes well below the gap (for a repeated pair: the mean "
                 "d f_damped of the group, and d zeta are not defined)")
    return "\n".join(o).rstrip() + "\n"


def forced_to_dict(fs, parameters) -> dict:
    """The ``forced`` key of ``engsim sensitivity --json`` for
    :class:`~engsim.studies.optimize.forced.ForcedSensitivities` ``fs``.

    ``method`` (``"by differences"``) and ``quantities``: per quantity its ``quantity``, ``label``,
    ``unit``, ``value``, ``derivatives`` (per unit of each parameter, the order of ``parameters``) and
    ``normalized`` (percent per percent; null for positions, angles and C.G. entries).
    """
    no_norm = [s.field in NO_NORMALIZED_FIELDS for s in parameters.slots]
    out = []
    for i, q in enumerate(fs.quantities):
        norm = [None if skip else v for skip, v in zip(no_norm, _list(fs.normalized[i]))]
        out.append({"quantity": q.quantity, "label": q.label, "unit": FORCED_UNITS[q.quantity],
                    "value": _list(fs.values[i]), "derivatives": _list(fs.derivatives[i]), "normalized": norm})
    return {"method": fs.method, "quantities": out}


def format_forced_text(fs, parameters) -> str:
    """The forced-response table of ``engsim sensitivity`` (derivatives by differences)."""
    units = parameter_units(parameters)
    head = ([q.label for q in fs.quantities],
            [f"{v:.4g} {FORCED_UNITS[q.quantity]}" for q, v in zip(fs.quantities, fs.values)])
    o = _table(f"d q / d p of the forced-response quantities  ({fs.method}: central, per unit of the parameter)",
               fs.names, units, fs.derivatives.T, head, lambda v: f"{v + 0.0:.3e}")
    return "\n".join(o).rstrip() + "\n"


def check_plot_path(path) -> Path:
    """The plot file's path, or OptionError when its extension is not .png or .svg."""
    path = Path(path)
    if path.suffix.lower() not in PLOT_FORMATS:
        raise OptionError(f"plot file {path.name!r}: use a .png or .svg extension")
    return path


def plot_sensitivities(sens: Sensitivities, parameters, path, *, title: str = "") -> Path:
    """Heat map (parameters x modes): normalized sensitivities (% per %); positions,
    angles and C.G. entries in a second panel as the percent change of f per unit."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from engsim.io.atomic import atomic_path
    path = check_plot_path(path)
    units = parameter_units(parameters)
    fields = [s.field for s in parameters.slots]
    rel = [j for j, f in enumerate(fields) if f not in NO_NORMALIZED_FIELDS]
    geo = [j for j, f in enumerate(fields) if f in NO_NORMALIZED_FIELDS]
    n = sens.frequencies_hz.size
    panels = []
    if rel:
        panels.append((rel, sens.normalized[:, rel].T, "normalized: % of f per % of p"))
    if geo:
        per_unit = 100.0 * sens.dfrequency[:, geo].T / sens.frequencies_hz[None]
        panels.append((geo, per_unit, "% of f per unit (positions, angles, C.G.)"))
    rows = max(len(p[0]) for p in panels)
    fig = Figure(figsize=(max(7.0, 0.8 * n + 4) * len(panels), max(4.0, 0.24 * rows + 1.8)), dpi=100,
                 layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (idx, data, label) in zip(axes, panels):
        lim = float(np.nanmax(np.abs(data))) if np.any(np.isfinite(data)) else 1.0
        lim = lim if lim > 0 else 1.0
        im = ax.imshow(data, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto")
        size = 7 if len(idx) > 30 or n > 6 else 8
        if n <= 12 and len(idx) <= 80:
            for r in range(data.shape[0]):
                for c in range(n):
                    v = data[r, c]
                    ax.text(c, r, "0" if abs(v) < 1e-9 * lim else f"{v:.2g}", ha="center", va="center",
                            fontsize=size - 1,
                            color="white" if abs(v) > 0.6 * lim else "black")
        ax.set_xticks(range(n), [f"{i + 1}\n{f:.2f} Hz" for i, f in enumerate(sens.frequencies_hz)], fontsize=size)
        ax.set_yticks(range(len(idx)), [f"{sens.names[j]} [{units[j]}]" for j in idx], fontsize=size)
        ax.set_xlabel("mode")
        ax.set_title(label, fontsize=10)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(title or "Sensitivity of the natural frequencies")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix[1:].lower(), dpi=100)
    return path
