"""Reports of frequency-dependent mounts (issue 12): ``engsim dynamic-stiffness`` (text, JSON, CSV, the
two-panel data-sheet plot; a decoupler's curves by amplitude), ``engsim fit-mount`` (text, JSON; a decoupler's joint fit by amplitude) and the effective natural frequencies
(also a section of ``engsim frf``'s output for such models)."""

from __future__ import annotations

import numpy as np

from engsim.analysis.decoupler import DecouplerFit, stop_stiffness
from engsim.analysis.dynamic_stiffness import EffectiveFrequencies, MountFit, StiffnessCurve
from engsim.model.system import HydraulicMount, StiffnessTable

__all__ = ["shown_parameters", "curve_to_dict", "curve_to_csv", "format_curve", "plot_curve", "effective_to_dict",
           "format_effective",
           "fit_to_dict", "format_fit", "decoupler_fit_to_dict", "format_decoupler_fit", "model_to_dict", "model_line", "enlarged_modes_to_dict",
           "format_enlarged_modes", "amplitudes_to_dict", "amplitudes_to_csv_columns", "format_amplitudes",
           "plot_amplitudes", "rig_to_dict", "format_rig"]

_UNITS = {"k_r": "N/m", "c_r": "N*s/m", "m_f": "kg", "c_f": "N*s/m", "k_f": "N/m", "k_b": "N/m", "decoupler_mass": "kg",
          "decoupler_damping": "N*s/m", "decoupler_gap": "m", "decoupler_stop_stiffness": "N/m",
          "decoupler_stop_damping": "N*s/m", "k0": "N/m", "k1": "N/m",
          "c1": "N*s/m"}


def _finite(x):
    """A float for JSON (None where it is not finite: exit-0 output never holds NaN or Infinity)."""
    x = float(x)
    return x if np.isfinite(x) else None


def shown_parameters(model) -> tuple:
    """The parameters a text line shows: all but an optional one at its default (``k_b = 0``)."""
    defaults = getattr(model, "DEFAULTS", {})
    return tuple(p for p in getattr(model, "KEYS", model.PARAMS)
                 if not (p in defaults and getattr(model, p) == defaults[p]))


def model_to_dict(model) -> dict:
    """``{"kind": ..., parameters (SI)}``; a table: its form, its rows (its own columns) and its source."""
    if isinstance(model, StiffnessTable):
        return {"kind": "table", "form": model.form, "source": model.source,
                **{c: list(getattr(model, c)) for c in model.columns}}
    out = {"kind": model.kind}
    out.update({p: getattr(model, p) for p in model.PARAMS})
    if getattr(model, "has_decoupler", False):  # without one, the dictionary is the model's as before
        out.update({p: getattr(model, p) for p in model.DECOUPLER})
    if isinstance(model, HydraulicMount):
        out["track_frequency_hz"] = model.track_frequency_hz
    return out


def model_line(model) -> str:
    """One line of a mount axis's dynamic model: a table's size and file, or a model's kind and parameters
    with their units."""
    if isinstance(model, StiffnessTable):
        return (f"table of {model.n_rows} rows" + (", storage and damping" if model.form == "storage" else "")
                + (f" ({model.source})" if model.source else ""))
    return f"{model.kind}: " + ", ".join(f"{p} = {getattr(model, p):.6g} {_UNITS[p]}" for p in shown_parameters(model))


def curve_to_dict(curve: StiffnessCurve, effective: EffectiveFrequencies | None = None) -> dict:
    out = {"mount_axis": curve.label, "model": model_to_dict(curve.model), "reference_rate_n_per_m": curve.reference_rate,
           "frequencies_hz": curve.frequencies_hz.tolist(), "magnitude_n_per_m": curve.magnitude.tolist(),
           "loss_angle_deg": curve.loss_angle_deg.tolist(), "storage_n_per_m": curve.storage.tolist(),
           "loss_n_per_m": curve.loss.tolist(),
           "transmitted": {"magnitude_n_per_m": np.abs(curve.base_stiffness).tolist(),
                           "phase_deg": np.degrees(np.angle(curve.base_stiffness)).tolist()},
           "loss_peak_hz": curve.peak_hz}
    if effective is not None:
        out["effective_natural_frequencies"] = effective_to_dict(effective)
    return out


def curve_to_csv(curve: StiffnessCurve, described=()) -> str:
    """The curve as CSV; ``described`` (decoupler curves by amplitude) add three columns each."""
    names, extra = amplitudes_to_csv_columns(described) if described else ([], np.zeros((len(curve.frequencies_hz), 0)))
    rows = [",".join(["frequency_hz,stiffness_n_per_m,loss_angle_deg,storage_n_per_m,loss_n_per_m,transmitted_n_per_m,"
                      "transmitted_phase_deg"] + names)]
    for f, k, kb, ex in zip(curve.frequencies_hz, curve.stiffness, curve.base_stiffness, extra):
        rows.append(",".join(f"{v:.10g}" for v in (f, abs(k), np.degrees(np.angle(k)), k.real, k.imag, abs(kb),
                                                     np.degrees(np.angle(kb)), *ex)))
    return "\n".join(rows) + "\n"


def format_curve(curve: StiffnessCurve, effective: EffectiveFrequencies | None = None, *, rows: int = 12) -> str:
    f = curve.frequencies_hz
    o = [f"DYNAMIC STIFFNESS: {curve.label} ({model_line(curve.model)})",
         f"  reference rate (modes, statics, MuJoCo free vibration): {curve.reference_rate:.6g} N/m",
         f"  k*(f) = k'(f) (1 + i tan delta); {len(f)} frequencies {f[0]:g} to {f[-1]:g} Hz"]
    if curve.peak_hz is not None:
        d = float(np.degrees(np.angle(curve.model.complex_stiffness(curve.peak_hz))))
        o.append(f"  loss-angle peak: {d:.3f} deg at {curve.peak_hz:.4f} Hz")
    else:
        j = int(np.argmax(curve.loss_angle_deg))
        o.append(f"  largest loss angle in the band: {curve.loss_angle_deg[j]:.3f} deg at {f[j]:.4f} Hz")
    o += ["", f"  {'Hz':>10}{'|k*| N/m':>14}{'delta deg':>11}{'k` N/m':>14}{'transmitted':>14}"]
    idx = np.unique(np.linspace(0, len(f) - 1, min(rows, len(f))).round().astype(int))
    for i in idx:
        o.append(f"  {f[i]:10.3f}{curve.magnitude[i]:14.6g}{curve.loss_angle_deg[i]:11.3f}{curve.storage[i]:14.6g}"
                 f"{abs(curve.base_stiffness[i]):14.6g}")
    if effective is not None:
        o += [""] + format_effective(effective)
    return "\n".join(o).replace("k`", "k'") + "\n"


def _amp_label(a: float) -> str:
    return f"{a * 1e3:g} mm"


def amplitudes_to_dict(curve: StiffnessCurve, described) -> dict:
    """``{"limits": {"free", "stop"}, "amplitudes": [...]}``: a decoupled axis's two linear limits and its
    describing-function curve at each deflection amplitude (:mod:`engsim.analysis.decoupler`)."""
    stop, stop_base = stop_stiffness(curve.model, curve.frequencies_hz)

    def side(k, kb):
        return {"magnitude_n_per_m": np.abs(k).tolist(), "loss_angle_deg": np.degrees(np.angle(k)).tolist(),
                "storage_n_per_m": k.real.tolist(), "loss_n_per_m": k.imag.tolist(),
                "transmitted_magnitude_n_per_m": np.abs(kb).tolist()}

    return {"limits": {"free": side(curve.stiffness, curve.base_stiffness), "stop": side(stop, stop_base)},
            "amplitudes": [{"amplitude_m": d.amplitude_m, **side(d.stiffness, d.base_stiffness),
                            "decoupler_amplitude_m": d.decoupler_amplitude_m.tolist(),
                            "engagement": d.engagement.tolist(), "solutions": d.solutions.tolist()}
                           for d in described]}


def amplitudes_to_csv_columns(described):
    """(header names, (nf, ncol) values): three columns per amplitude for :func:`curve_to_csv`."""
    names, cols = [], []
    for d in described:
        tag = f"{d.amplitude_m:g}m"
        names += [f"stiffness_n_per_m_at_{tag}", f"loss_angle_deg_at_{tag}", f"decoupler_amplitude_m_at_{tag}"]
        cols += [np.abs(d.stiffness), np.degrees(np.angle(d.stiffness)), d.decoupler_amplitude_m]
    return names, np.array(cols).T


def format_amplitudes(curve: StiffnessCurve, described, *, rows: int = 12) -> list:
    """Text lines: |k*| and the loss angle against frequency for each amplitude, beside the two limits."""
    f = curve.frequencies_hz
    stop = stop_stiffness(curve.model, f)[0]
    cols = [("free", curve.stiffness)] + [(_amp_label(d.amplitude_m), d.stiffness) for d in described] + [("stop", stop)]
    o = [" AMPLITUDE-DEPENDENT STIFFNESS (the decoupler: describing function of its stop at each peak deflection; "
         "free: the small-amplitude limit, stop: the large-amplitude limit)",
         "   |k*| N/m / loss angle deg", "   " + f"{'Hz':>10}" + "".join(f"{name:>22}" for name, _ in cols)]
    idx = np.unique(np.linspace(0, len(f) - 1, min(rows, len(f))).round().astype(int))
    for i in idx:
        o.append("   " + f"{f[i]:10.3f}" + "".join(f"{abs(k[i]):13.6g} /{np.degrees(np.angle(k[i])):7.2f}" for _, k in cols))
    multi = [(_amp_label(d.amplitude_m), int(np.sum(d.solutions > 1))) for d in described if np.any(d.solutions > 1)]
    for name, n in multi:
        o.append(f"   at {name}: {n} frequencies have several solutions; the smallest decoupler amplitude is shown")
    return o


def plot_amplitudes(curve: StiffnessCurve, described, path):
    """|k*| and the loss angle against frequency, one curve per amplitude beside the free and stop limits."""
    from engsim.report.plots import figure, save
    fig = figure(8, 6.5)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    f = curve.frequencies_hz
    stop = stop_stiffness(curve.model, f)[0]
    for name, k, style in ([("small amplitude (decoupler free)", curve.stiffness, "--")]
                           + [(_amp_label(d.amplitude_m), d.stiffness, "-") for d in described]
                           + [("large amplitude (on its stop)", stop, ":")]):
        ax1.plot(f, np.abs(k) / 1e3, ls=style, lw=1.4, label=name)
        ax2.plot(f, np.degrees(np.angle(k)), ls=style, lw=1.4, label=name)
    ax1.set_ylabel("dynamic stiffness |k*| (kN/m)")
    ax2.set_ylabel("loss angle (deg)")
    ax2.set_xlabel("frequency (Hz)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    ax1.set_title(f"{curve.label}: amplitude-dependent stiffness (describing function of the decoupler's stop)\n"
                  f"peak deflection amplitudes; decoupler gap {curve.model.decoupler_gap * 1e3:g} mm to each side",
                  fontsize=9)
    return save(fig, path)


def rig_to_dict(rig) -> dict:
    """The decoupler rig at one amplitude (:func:`engsim.sim.hydro.decoupler_rig`) as JSON."""
    return {"mount_axis": rig.label, "amplitude_m": rig.amplitude_m, "passed": rig.passed, "tolerance": rig.tolerance,
            "timestep_s": rig.timestep,
            "points": [{"frequency_hz": p.frequency_hz, "measured_magnitude_n_per_m": abs(p.measured),
                        "measured_loss_angle_deg": float(np.degrees(np.angle(p.measured))),
                        "described_magnitude_n_per_m": abs(p.described),
                        "described_loss_angle_deg": float(np.degrees(np.angle(p.described))),
                        "rel_error": p.rel_error, "harmonics_share": p.harmonics, "tolerance": p.tolerance,
                        "passed": p.passed}
                       for p in rig.points]}


def format_rig(rig) -> list:
    """Text lines of the decoupler rig at one amplitude."""
    o = [f" DECOUPLER RIG (MuJoCo; base fixed, {rig.label} deflected {_amp_label(rig.amplitude_m)} sinusoidally, step "
         f"{rig.timestep:.3g} s): the carried-side force's first harmonic against the describing function "
         f"(tol {rig.tolerance:g} + the higher harmonics' share: the describing function leaves them out)",
         f"   {'Hz':>8}{'MuJoCo |k*|':>14}{'deg':>8}{'described':>14}{'deg':>8}{'rel err':>10}{'harmonics':>11}"
         f"{'tol':>8}"]
    for p in rig.points:
        o.append(f"   {p.frequency_hz:8.3f}{abs(p.measured):14.6g}{np.degrees(np.angle(p.measured)):8.2f}"
                 f"{abs(p.described):14.6g}{np.degrees(np.angle(p.described)):8.2f}{p.rel_error:10.2e}"
                 f"{p.harmonics:11.3f}{p.tolerance:8.3f}  {'pass' if p.passed else 'FAIL'}")
    o.append(f"   {'PASSED' if rig.passed else 'FAILED'} at {_amp_label(rig.amplitude_m)} (harmonics: the RMS of the "
             "force's harmonics 2-10 over its first)")
    return o


def effective_to_dict(eff: EffectiveFrequencies) -> dict:
    return {"reference_hz": eff.reference_hz.tolist(), "effective_hz": [_finite(v) for v in eff.effective_hz],
            "iterations": eff.iterations.tolist(), "converged": eff.converged.tolist(),
            "storage_n_per_m": {lab: [_finite(v) for v in eff.storage[:, i]] for i, lab in enumerate(eff.axis_labels)}}


def format_effective(eff: EffectiveFrequencies) -> list:
    o = [" EFFECTIVE NATURAL FREQUENCIES (each modelled axis at k'(f) of the mode's own frequency, a fixed point per "
         "mode)", f"   {'mode':6}{'reference Hz':>14}{'effective Hz':>14}   " + "  ".join(
             f"k' {lab} N/m" for lab in eff.axis_labels)]
    for j in range(len(eff.reference_hz)):
        flag = "" if eff.converged[j] else "  (not converged)"
        o.append(f"   {j + 1:<6}{eff.reference_hz[j]:14.4f}{eff.effective_hz[j]:14.4f}   "
                 + "  ".join(f"{v:>{len(lab) + 7}.6g}" for lab, v in zip(eff.axis_labels, eff.storage[j])) + flag)
    return o


def enlarged_modes_to_dict(em) -> dict:
    return {"natural_hz": em.natural_frequencies_hz.tolist(), "damped_hz": em.damped_frequencies_hz.tolist(),
            "damping_ratio": em.damping_ratios.tolist(), "relaxation_rates": em.relaxation_rates.tolist(),
            "dof_names": list(em.labels)}


def format_enlarged_modes(em) -> list:
    o = [f" ENLARGED-SYSTEM COMPLEX MODES (bodies + {len(em.labels) - em.n_body_dof} internal DOF of the lumped "
         "mounts)", "   mode   natural Hz   damped Hz   damping ratio   dominant DOF"]
    for i in range(len(em.eigenvalues)):
        dom = em.labels[int(np.argmax(np.abs(em.vectors[:, i])))]
        o.append(f"   {i + 1:<4}{em.natural_frequencies_hz[i]:12.3f}{em.damped_frequencies_hz[i]:12.3f}"
                 f"{em.damping_ratios[i]:16.4f}   {dom}")
    if len(em.relaxation_rates):
        o.append("   first-order (real) roots, relaxation rates 1/s: " + ", ".join(f"{r:.6g}" for r in em.relaxation_rates))
    return o


def plot_curve(curve: StiffnessCurve, path, *, title: str = ""):
    """The data-sheet plot: |k*| (top) and loss angle (bottom) against frequency; a table's rows as points;
    the reference rate as a dashed line; the loss-angle peak marked."""
    from engsim.report.plots import figure, save
    fig = figure(8, 6.5)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    f = curve.frequencies_hz
    ax1.plot(f, curve.magnitude / 1e3, lw=1.6, label="|k*| (carried side)")
    if isinstance(curve.model, HydraulicMount):
        ax1.plot(f, np.abs(curve.base_stiffness) / 1e3, lw=1.0, ls=":", label="transmitted (base side)")
    ax1.axhline(curve.reference_rate / 1e3, color="0.5", lw=0.8, ls="--", label="reference rate")
    ax2.plot(f, curve.loss_angle_deg, lw=1.6, label="loss angle")
    if curve.table is not None:
        t = curve.table
        ax1.plot(t.frequency_hz, t.magnitude(t.frequency_hz) / 1e3, "o", ms=4, color="C3", label="table points")
        ax2.plot(t.frequency_hz, t.loss_angle(t.frequency_hz), "o", ms=4, color="C3", label="table points")
    if curve.peak_hz is not None:
        ax2.axvline(curve.peak_hz, color="C2", lw=0.8, ls="--", label=f"peak {curve.peak_hz:.2f} Hz")
    ax1.set_ylabel("dynamic stiffness |k*| (kN/m)")
    ax2.set_ylabel("loss angle (deg)")
    ax2.set_xlabel("frequency (Hz)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    ax1.set_title(title or f"{curve.label}\n{model_line(curve.model)}", fontsize=9)
    return save(fig, path)


def fit_to_dict(fit: MountFit) -> dict:
    return {"model": model_to_dict(fit.model), "residual_rms": fit.residual_rms, "residual_max": fit.residual_max,
            "residuals": fit.residuals.tolist(), "cost": fit.cost, "nfev": fit.nfev, "success": fit.success,
            "starts": fit.starts, "table": fit.table.source if fit.table is not None else "",
            "rows": fit.table.n_rows if fit.table is not None else None, "at_bound": list(fit.at_bound)}


def format_fit(fit: MountFit, *, axis: str = "compression") -> str:
    m = fit.model
    o = [f"FIT: {m.kind} model to {fit.table.source or 'the table'} ({fit.table.n_rows} rows), least squares in the "
         "complex plane", f"  residual |k_model - k_table| / |k_table|: RMS {fit.residual_rms:.3e}, "
         f"largest {fit.residual_max:.3e} ({fit.nfev} evaluations, {fit.starts} starts)", ""]
    o += [f"  {p:5} = {getattr(m, p):.10g} {_UNITS[p]}" for p in shown_parameters(m)]
    if isinstance(m, HydraulicMount) and "m_f" not in fit.at_bound and "k_f" not in fit.at_bound:
        kf = "(k_f + k_b)" if m.k_b else "k_f"
        o.append(f"  track frequency sqrt({kf}/m_f)/(2 pi) = {m.track_frequency_hz:.4f} Hz")
    if isinstance(m, HydraulicMount) and m.k_b:
        o.append("  k_b as given: a table of k*(f) does not determine the bellows stiffness (the fit with k_b = 0 has "
                 "the same k*(f); the transmitted force differs)")
    if fit.at_bound:
        o += ["", f"  NOT DETERMINED: {', '.join(fit.at_bound)} ended at the bound of what a model file may hold "
                  f"(1e-20 to 1e20, SI): the table does not determine them, and a {m.kind} model does not describe "
                  "this table there; try the other model"]
    o += ["", "  as TOML (SI file):", f"  [mounts.dynamic.{axis}]", f"  model = \"{m.kind}\""]
    o += [f"  {p} = {getattr(m, p)!r}" for p in shown_parameters(m)]
    return "\n".join(o) + "\n"



def decoupler_fit_to_dict(fit: DecouplerFit) -> dict:
    """``fit-mount --decoupler --json``: the keys of :func:`fit_to_dict` over every row of every table (``table``
    the paths joined by ", ", ``rows`` their total), and per amplitude, the uncertainties and the given values."""
    names = [t.source for t in fit.tables]
    return {"model": model_to_dict(fit.model), "residual_rms": fit.residual_rms, "residual_max": fit.residual_max,
            "residuals": [float(v) for r in fit.residuals for v in r], "cost": fit.cost, "nfev": fit.nfev,
            "success": fit.success, "starts": fit.starts, "table": ", ".join(names),
            "rows": int(sum(t.n_rows for t in fit.tables)),
            "at_bound": list(fit.at_bound),
            "amplitudes": [{"amplitude_m": a, "table": t.source, "rows": t.n_rows, "residual_rms": rms,
                            "residual_max": mx, "residuals": r.tolist()}
                           for a, t, r, rms, mx in zip(fit.amplitudes_m, fit.tables, fit.residuals,
                                                       fit.residual_rms_by_amplitude, fit.residual_max_by_amplitude)],
            "relative_std": {p: (None if v is None else _finite(v)) for p, v in fit.relative_std.items()},
            "not_determined": list(fit.not_determined), "given": dict(fit.fixed)}


def _mm(a):
    return f"{a * 1e3:g} mm"


def format_decoupler_fit(fit: DecouplerFit, *, axis: str = "compression") -> str:
    m = fit.model
    o = [f"FIT: hydraulic model with its decoupler to {len(fit.tables)} tables at {len(fit.amplitudes_m)} amplitudes, "
         "jointly (the describing function at each table's amplitude), least squares in the complex plane",
         f"  residual |k_model - k_table| / |k_table|: RMS {fit.residual_rms:.3e}, largest {fit.residual_max:.3e} "
         f"({fit.nfev} evaluations, {fit.starts} starts)"]
    for a, t, rms, mx in zip(fit.amplitudes_m, fit.tables, fit.residual_rms_by_amplitude,
                             fit.residual_max_by_amplitude):
        o.append(f"    amplitude {_mm(a)} ({t.source or 'table'}, {t.n_rows} rows): RMS {rms:.3e}, largest {mx:.3e}")
    o += ["", "  fitted (relative standard error, from the residual and the Jacobian):"]
    for p, s in fit.relative_std.items():
        err = "not determined" if s is None else f"+- {100 * s:.2g} %"
        o.append(f"  {p:17} = {getattr(m, p):.10g} {_UNITS[p]}  ({err})")
    o.append("  given: " + ", ".join(f"{p} = {v:g} {_UNITS[p]}" for p, v in fit.fixed.items()))
    if "m_f" not in fit.not_determined and "k_f" not in fit.not_determined:
        kf = "(k_f + k_b)" if m.k_b else "k_f"
        o.append(f"  track frequency sqrt({kf}/m_f)/(2 pi) = {m.track_frequency_hz:.4f} Hz")
    if fit.not_determined:
        o += ["", f"  NOT DETERMINED: {', '.join(fit.not_determined)}: the tables do not pin them (at a bound of what "
                  "a model file may hold, or an uncertainty above 100 %); tables at amplitudes that engage the stop "
                  "differently determine the gap"]
    o += ["", "  as TOML (SI file):", f"  [mounts.dynamic.{axis}]", f"  model = \"{m.kind}\""]
    o += [f"  {p} = {getattr(m, p)!r}" for p in shown_parameters(m)]
    return "\n".join(o) + "\n"
