"""Reports of ``engsim calibrate``: the before/after table, the parameter table, identifiability, JSON, plot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from engsim.errors import OptionError
from engsim.studies.calibrate import UNIDENTIFIED_RELATIVE_SIGMA, CalibrationResult

__all__ = ["format_text", "to_dict", "plot_calibration", "determination", "determination_text", "JSON_KEYS",
           "PLOT_FORMATS"]

#: The pinned keys of ``engsim calibrate --json`` (more follow them: see :func:`to_dict`).
JSON_KEYS = ("frequencies_hz", "measured_hz", "residual_percent", "parameters", "singular_values", "unidentified",
             "pairing", "converged")
PLOT_FORMATS = (".png", ".svg")
#: Weights below this are left out of a direction's one-line description in the text
#: report (the JSON has every weight).
_SHOWN_WEIGHT = 0.1


def _clean(x):
    """A float for JSON: None for NaN and +-inf (exit-0 output never holds NaN or Infinity)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _num(v, fmt=".6g") -> str:
    if v is None:
        return "-"
    if not math.isfinite(v):
        return "inf" if v > 0 else ("-inf" if v < 0 else "-")
    return f"{v:{fmt}}"


def to_dict(result: CalibrationResult, *, verified: bool | None = None) -> dict:
    """The JSON of ``engsim calibrate --json``: the pinned :data:`JSON_KEYS`, then

    ``start_frequencies_hz`` (the start model's, paired like ``frequencies_hz``),
    ``start_residual_percent``, ``sigma_hz``, ``mac`` / ``start_mac`` (per measured
    mode, null without a shape), ``start_pairing``, ``pairing_history``, ``pairing_rule``,
    ``paired_by``, ``underdetermined``, ``unique``, ``rank``, ``n_data``, ``chi2``,
    ``start_chi2``, ``data_chi2``, ``correlation`` {name: {name: r}}, the model's
    ``model_frequencies_hz`` (all 6n), ``units``, ``evaluations``, ``seconds``, ``notes``, ``consistent``,
    ``dof``, ``pvalue`` (the chi^2 test of the fit), ``determined_by_data`` (how many of the parameters'
    combinations the data determine to better than 10 %: the parameters less ``unidentified``),
    ``set_by_priors`` (how many of the others the priors set: all of them with priors, else 0),
    ``tried`` (every start pairing fitted)
    (and ``verified`` with ``--verify``).  Indices are 0-based; the parameters are in the
    input file's units; a sigma that the data and priors leave undetermined is null.
    """
    names = list(result.names)
    out = {
        "frequencies_hz": [float(m.calibrated_hz) for m in result.modes],
        "measured_hz": [float(m.measured_hz) for m in result.modes],
        "residual_percent": [float(m.error_percent) for m in result.modes],
        "parameters": {p.name: {"start": p.start, "value": p.value, "sigma": _clean(p.sigma),
                                "min": _clean(p.lower), "max": _clean(p.upper),
                                "prior_sigma": None if p.prior_sigma is None else float(p.prior_sigma),
                                "bound": p.bound or None} for p in result.parameters},
        "singular_values": [float(s) for s in result.singular_values],
        "unidentified": [{"singular_value": float(d.singular_value), "direction": dict(d.direction)}
                         for d in result.unidentified],
        "pairing": [[int(i), int(k)] for i, k in result.pairing],
        "converged": bool(result.converged),
        "start_frequencies_hz": [float(m.start_hz) for m in result.modes],
        "start_residual_percent": [float(m.start_error_percent) for m in result.modes],
        "sigma_hz": [float(m.sigma_hz) for m in result.modes],
        "mac": [None if m.mac is None else float(m.mac) for m in result.modes],
        "start_mac": [None if m.start_mac is None else float(m.start_mac) for m in result.modes],
        "start_pairing": [[int(i), int(k)] for i, k in result.start_pairing],
        "pairing_history": [[[int(i), int(k)] for i, k in pr] for pr in result.pairing_history],
        "pairing_rule": result.pairing_rule,
        "paired_by": [m.paired_by for m in result.modes],
        "underdetermined": bool(result.underdetermined),
        "unique": bool(result.unique),
        "rank": int(result.rank),
        "n_data": int(result.n_data),
        "chi2": float(result.chi2),
        "start_chi2": float(result.start_chi2),
        "data_chi2": float(result.data_chi2),
        "correlation": {a: {b: _clean(result.correlation[i, j]) for j, b in enumerate(names)}
                        for i, a in enumerate(names)},
        "model_frequencies_hz": [float(f) for f in result.frequencies_hz],
        "units": result.units,
        "evaluations": int(result.evaluations),
        "seconds": float(result.seconds),
        "notes": list(result.notes),
        "consistent": bool(result.consistent),
        "dof": int(result.dof),
        "pvalue": None if result.pvalue is None else _clean(result.pvalue),
        "determined_by_data": determination(result)[1],
        "set_by_priors": determination(result)[2],
        "tried": [{"start_pairing": [list(q) for q in t[0]], "pairing": [list(q) for q in t[1]], "chi2": float(t[2])}
                  for t in result.tried],
    }
    if verified is not None:
        out["verified"] = bool(verified)
    return out


def determination(result: CalibrationResult) -> tuple:
    """``(combinations, by the data, set by the priors)``: of the parameters' combinations (one per
    parameter), how many the data determine to better than :data:`UNIDENTIFIED_RELATIVE_SIGMA` and how
    many of the others the priors set (all of them when there are priors, else none)."""
    n = len(result.parameters)
    left = len(result.unidentified)
    priors = any(p.prior_sigma is not None for p in result.parameters)
    return n, n - left, left if priors else 0


def determination_text(result: CalibrationResult) -> str:
    """The headline's account of what the data determine and what only the priors do (e.g. "the data
    determine 3 of 8 parameter combinations; 5 are set by the priors ...")."""
    n, by_data, by_priors = determination(result)
    if by_data == n:
        return (f"the data determine every parameter (all {n} combinations to better than "
                f"{100 * UNIDENTIFIED_RELATIVE_SIGMA:g} %)")
    left = n - by_data
    text = f"the data determine {by_data} of {n} parameter combinations"
    if by_priors:
        return (text + f"; {left} {'is' if left == 1 else 'are'} set by the priors (the data's 1-sigma there "
                f"above {100 * UNIDENTIFIED_RELATIVE_SIGMA:g} %: see Identifiability)")
    return (text + f"; {left} only poorly (the data's 1-sigma there above {100 * UNIDENTIFIED_RELATIVE_SIGMA:g} %, "
            "and no prior: see Identifiability)")


def _direction_text(d, limit=_SHOWN_WEIGHT) -> str:
    items = sorted(d.direction.items(), key=lambda kv: -abs(kv[1]))
    shown = [f"{w:+.2f} {n}" for n, w in items if abs(w) >= limit] or [f"{items[0][1]:+.2f} {items[0][0]}"]
    return " ".join(shown)


def format_text(result: CalibrationResult, *, verified: bool | None = None, verify_failures=()) -> str:
    """Before/after table, parameter table, identifiability (singular values, undetermined
    combinations, correlations) and the verdict."""
    o = [f"engsim calibrate: {result.start_system.title}",
         f"measured data {result.measured_path}; {len(result.modes)} modes, {len(result.parameters)} free "
         f"parameters, {result.n_data} data residuals"
         + (f" + {sum(p.prior_sigma is not None for p in result.parameters)} priors" if any(
             p.prior_sigma is not None for p in result.parameters) else " (no prior)"), ""]
    if result.underdetermined:
        o.append(f"RESULT: UNDERDETERMINED: {len(result.parameters)} parameters, but the data and priors determine "
                 f"only {result.rank} combinations. The calibrated values are ONE of infinitely many that fit "
                 "equally well: NOT a unique result. Add measured modes or shapes, priors, or fewer parameters.")
    elif result.converged and result.consistent:
        o.append(f"RESULT: converged; {determination_text(result)} (unique at this solution: a local answer, other "
                 "minima are not excluded)")
    elif result.converged:
        o.append("RESULT: converged, but the calibrated model does NOT explain the data within their sigmas")
    else:
        o.append("RESULT: NOT CONVERGED")
    if result.underdetermined and not result.converged:
        o.append("  and NOT CONVERGED")
    for note in result.notes:
        o.append(f"  note: {note}")
    if verified is not None:
        o.append("MuJoCo verification of the calibrated model (engsim verify): "
                 + ("passed" if verified else "FAILED" + (f": {'; '.join(verify_failures)}" if verify_failures else "")))
    o.append(f"chi^2 (weighted residuals squared, data and priors): start {result.start_chi2:.4g} -> "
             f"calibrated {result.chi2:.4g} (data part {result.data_chi2:.4g}; {result.n_data} data residuals"
             f"{', ' + str(len(result.residuals) - result.n_data) + ' prior terms' if len(result.residuals) > result.n_data else ''}"
             + (f"; {result.dof} degrees of freedom, p = {result.pvalue:.3g})" if result.pvalue is not None
                else "; no degrees of freedom left)"))
    o.append("")
    rule = {"assignment": "the assignment of least total squared frequency residual",
            "order": "ascending frequency order"}[result.pairing_rule]
    shapes = any(m.mac is not None for m in result.modes)
    o.append("Modes (Hz; model modes numbered from 1 in ascending frequency; pairing: "
             + ("by MAC where a shape was measured, otherwise " if shapes else "") + rule + ")")
    head = f"  {'meas':>4} {'measured':>9} {'sigma':>7}   {'start':>9} {'mode':>4} {'error %':>8}   " \
           f"{'calibrated':>10} {'mode':>4} {'error %':>8}"
    if shapes:
        head += f" {'MAC start':>9} {'MAC':>6}"
    o.append(head)
    for m in result.modes:
        line = (f"  {m.index + 1:>4} {m.measured_hz:>9.4f} {m.sigma_hz:>7.4f}   {m.start_hz:>9.4f} "
                f"{m.start_mode + 1:>4} {m.start_error_percent:>+8.2f}   {m.calibrated_hz:>10.4f} "
                f"{m.model_mode + 1:>4} {m.error_percent:>+8.2f}")
        if shapes:
            line += f" {_num(m.start_mac, '.4f'):>9} {_num(m.mac, '.4f'):>6}"
        o.append(line)
    unpaired = [k for k in range(len(result.frequencies_hz)) if k not in {k for _, k in result.pairing}]
    if unpaired:
        o.append("  model modes without a measurement: " + ", ".join(
            f"{k + 1} ({result.start_frequencies_hz[k]:.4f} -> {result.frequencies_hz[k]:.4f} Hz)" for k in unpaired))
    if result.pairing_changed:
        o.append(f"  the pairing changed during the fit ({len(result.pairing_history)} pairings, each fitted in turn):")
        for j, pr in enumerate(result.pairing_history):
            o.append(f"    {j + 1}: " + " ".join(f"{i + 1}->{k + 1}" for i, k in pr))
    else:
        o.append("  the pairing did not change during the fit")
    o.append("")
    o.append(f"Parameters (the input file's units, {result.units}; sigma: linearized posterior, 1-sigma)")
    o.append(f"  {'name':<30} {'start':>12} {'calibrated':>12} {'change %':>9} {'sigma':>11} {'prior sigma':>11} "
             f"{'min':>10} {'max':>10}  bound")
    for p in result.parameters:
        change = 100 * (p.value - p.start) / p.start if p.start else float("nan")
        o.append(f"  {p.name:<30} {_num(p.start):>12} {_num(p.value):>12} {_num(change, '+.2f'):>9} "
                 f"{_num(p.sigma, '.4g'):>11} {_num(p.prior_sigma, '.4g') if p.prior_sigma is not None else 'none':>11} "
                 f"{_num(p.lower, '.4g'):>10} {_num(p.upper, '.4g'):>10}  {p.bound or '-'}")
    hits = [p.name for p in result.parameters if p.bound]
    if hits:
        o.append(f"  at a bound: {', '.join(hits)} (the linearized sigma there ignores the bound)")
    o.append("")
    o.append("Identifiability (what the measured data determine, priors left out)")
    o.append("  singular values of the weighted data Jacobian per relative change of the parameters "
             "(1/s = the data's 1-sigma of that combination, as a fraction of the values):")
    o.append("    " + " ".join(f"{s:.4g}" for s in result.singular_values))
    if result.unidentified:
        o.append(f"  NOT determined by the data (1-sigma above {100 * UNIDENTIFIED_RELATIVE_SIGMA:g} % of the values): "
                 f"{len(result.unidentified)} combination{'s' if len(result.unidentified) != 1 else ''} of "
                 "relative changes")
        for d in result.unidentified:
            sig = "no information" if d.singular_value == 0 else f"data 1-sigma {100 * d.relative_sigma:.3g} %"
            o.append(f"    s = {d.singular_value:.4g} ({sig}): {_direction_text(d)}")
        if not result.underdetermined and any(p.prior_sigma is not None for p in result.parameters):
            o.append("  there the calibrated values follow the priors, not the measurement")
    else:
        o.append(f"  every combination is determined by the data to better than {100 * UNIDENTIFIED_RELATIVE_SIGMA:g} %")
    corr = result.correlation
    names = result.names
    strong = [(abs(corr[i, j]), corr[i, j], names[i], names[j]) for i in range(len(names)) for j in range(i)
              if np.isfinite(corr[i, j]) and abs(corr[i, j]) >= 0.8]
    if strong:
        o.append("  strongly correlated parameters (|r| >= 0.8, posterior):")
        for _, r, a, b in sorted(strong, reverse=True)[:10]:
            o.append(f"    {a} ~ {b}: r = {r:+.3f}")
    o.append("  correlation matrix (posterior):")
    width = max(len(n) for n in names) if names else 4
    o.append("    " + " " * width + "".join(f" {j + 1:>6}" for j in range(len(names))))
    for i, n in enumerate(names):
        o.append(f"    {n:<{width}}" + "".join(f" {_num(corr[i, j], '+.2f'):>6}" for j in range(len(names)))
                 + f"   ({i + 1})")
    o.append("")
    o.append(f"{result.evaluations} model evaluations in {result.seconds:.2f} s; least squares: {result.message}")
    return "\n".join(o) + "\n"


def plot_calibration(result: CalibrationResult, path) -> Path:
    """Measured, start and calibrated frequencies of each measured mode (error bars: the
    measurement's 3 sigma) and the singular values of the data, PNG or SVG, atomically."""
    path = Path(path)
    if path.suffix.lower() not in PLOT_FORMATS:
        raise OptionError(f"plot file {path.name!r}: use a .png or .svg extension")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from engsim.io.atomic import atomic_path
    fig = Figure(figsize=(10, 5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax, ax2 = fig.subplots(1, 2, width_ratios=(3, 2))
    idx = np.arange(1, len(result.modes) + 1)
    meas = np.array([m.measured_hz for m in result.modes])
    sig = np.array([m.sigma_hz for m in result.modes])
    ax.errorbar(idx, meas, yerr=3 * sig, fmt="o", color="k", capsize=4, label="measured (3 sigma)")
    ax.plot(idx - 0.15, [m.start_hz for m in result.modes], "s", mfc="none", color="tab:red", label="start model")
    ax.plot(idx + 0.15, [m.calibrated_hz for m in result.modes], "D", color="tab:blue", ms=5, label="calibrated")
    ax.set_xticks(idx)
    ax.set_xlabel("measured mode")
    ax.set_ylabel("frequency (Hz)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("frequencies: measured, start, calibrated", fontsize=10)
    s = np.asarray(result.singular_values, float)
    k = np.arange(1, s.size + 1)
    shown = np.where(s > 0, s, np.nan)
    ax2.semilogy(k, shown, "o-", color="tab:blue")
    ax2.axhline(1 / UNIDENTIFIED_RELATIVE_SIGMA, color="tab:red", ls="--", lw=1,
                label=f"data 1-sigma {100 * UNIDENTIFIED_RELATIVE_SIGMA:g} % (below: not determined)")
    for kk in k[s == 0]:
        ax2.axvline(kk, color="0.7", lw=1, ls=":")
    ax2.set_xticks(k)
    ax2.set_xlabel("combination (right singular vector)")
    ax2.set_ylabel("singular value (relative units)")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=8)
    ax2.set_title("identifiability" + (" (underdetermined)" if result.underdetermined else ""), fontsize=10)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix[1:].lower(), dpi=100)
    return path
