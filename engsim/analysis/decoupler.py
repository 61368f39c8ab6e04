"""The hydraulic mount's decoupler: its two linear limits and the describing-function dynamic stiffness at a
given amplitude of the mount's deflection.  numpy/scipy only.

The model (:class:`engsim.model.system.HydraulicMount`, equivalent piston coordinates): the track (``m_f``,
``c_f``) and the decoupler (``m_d``, ``c_d``, free travel ``g`` to each side, stop ``k_s``, ``c_s``) are
driven by the same chamber force and their displacements add, ``y = y_i + y_d``::

    k_f (x - y) - k_b y = m_f y_i'' + c_f y_i' = m_d y_d'' + c_d y_d' + f_s(y_d)

Harmonically (``w = 2 pi f``, deflection ``X``), with the branch impedances ``z_i = -m_f w^2 + i w c_f`` and
``z_d`` (``F = z_d Y_d``) in series, ``z_e = z_i z_d / (z_i + z_d)``::

    k*(w) = k_r + i w c_r + k_f (z_e + k_b) / (z_e + k_f + k_b)

(``z_d -> inf``, no decoupler: ``z_e = z_i``, the model without one exactly).  Base side (transmitted):
``k*(w) + w^2 (m_f Y_i + m_d Y_d) / X`` with ``Y_i = F / z_i``, ``Y_d = F / z_d``,
``F = k_f X z_e / (z_e + k_f + k_b)``.

- small-amplitude limit (decoupler free within its gap, ``f_s = 0``): ``z_d = -m_d w^2 + i w c_d``; what
  the linear analyses (frf, orders, modes) use;
- large-amplitude limit (decoupler on its stop): ``f_s = k_s (y_d - g sign y_d) + c_s y_d'``, whose
  part proportional to the motion is ``k_s y_d + c_s y_d'`` (the constant ``k_s g`` preload is the
  contact offset, which has no first harmonic relative to the motion as the amplitude grows):
  ``z_d = -m_d w^2 + i w (c_d + c_s) + k_s``;
- between them, the describing function of the dead zone (first harmonic of ``f_s`` for
  ``y_d = a sin(wt)``, ``beta = g / a``)::

      N(a) = (k_s + i w c_s) n(a),  n(a) = 1 - (2/pi) (asin(beta) + beta sqrt(1 - beta^2))  (a > g; 0 else)

  (Gelb and Vander Velde, *Multiple-Input Describing Functions and Nonlinear System Design*, 1968, the
  dead-zone describing function; the stop's damper, engaged only while ``|y_d| > g``, has the same factor:
  its first harmonic is ``c_s a w (1/pi) int cos^2(theta) [|sin theta| > beta] d theta = c_s a w n(a)``).
  So ``z_d(a) = -m_d w^2 + i w c_d + (k_s + i w c_s) n(a)``, and the decoupler's amplitude solves
  ``a = |Y_d(a)|`` at the deflection's peak amplitude ``A``: a scalar equation, solved by a scan of
  ``a`` over the interval that holds every root (``[0, A max_n |Y_d(n)|]``, ``n`` over [0, 1]) refined by
  Brent's method.  Where several solutions exist (the jump of a nonlinear resonance), the one reported is
  the SMALLEST decoupler amplitude (the branch continued from the free decoupler), and the count is returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from engsim.errors import ModelError, OptionError
from engsim.model.system import HydraulicMount, decoupled_stiffness

__all__ = ["dead_zone_factor", "free_stiffness", "stop_stiffness", "DescribedStiffness", "described_stiffness",
           "DecouplerFit", "fit_decoupled_mount", "DECOUPLER_FIT_PARAMS", "NOT_DETERMINED_RELATIVE_STD",
           "SCAN_POINTS"]

#: Points of the scan that brackets the roots of ``a = |Y_d(a)|`` (per frequency and amplitude): a root pair
#: closer than the scan's spacing (1/400 of the decoupler's amplitude range, geometric) would be missed; such
#: a pair is a fold of the response curve, where the reported smallest root is still found.
SCAN_POINTS = 400
#: Brent's tolerance on the decoupler amplitude, relative to the gap: round-off level.
_XTOL = 1e-14


def dead_zone_factor(a, gap: float) -> np.ndarray:
    """``n(a)`` of the module docstring: the first-harmonic share of a stop engaged beyond ``+-gap`` at peak
    displacement ``a`` (0 within the gap, -> 1 as ``a / gap -> inf``; ``gap = 0``: 1)."""
    a = np.asarray(a, dtype=float)
    if gap <= 0:
        return np.where(a > 0, 1.0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.clip(gap / np.where(a > 0, a, 1.0), 0.0, 1.0)
        n = 1.0 - (2.0 / math.pi) * (np.arcsin(beta) + beta * np.sqrt(1.0 - beta ** 2))
    return np.where(a > gap, np.clip(n, 0.0, 1.0), 0.0)


def _check(mount):
    if not isinstance(mount, HydraulicMount) or not mount.has_decoupler:
        raise ModelError("this axis has no decoupler: an amplitude-dependent stiffness needs a hydraulic model with "
                         "decoupler_mass, decoupler_gap and decoupler_stop_stiffness", field="mounts.dynamic",
                         hint="add the decoupler keys to the [mounts.dynamic.AXIS] table, or leave out the amplitude")


def _z_d(mount, w, n):
    return (-mount.decoupler_mass * w ** 2 + 1j * w * mount.decoupler_damping
            + (mount.decoupler_stop_stiffness + 1j * w * mount.decoupler_stop_damping) * n)


def free_stiffness(mount: HydraulicMount, f_hz):
    """``(k_carried, k_base)`` complex N/m: the small-amplitude limit (decoupler free, ``f_s = 0``)."""
    _check(mount)
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    return decoupled_stiffness(mount, w, _z_d(mount, w, 0.0))[:2]


def stop_stiffness(mount: HydraulicMount, f_hz):
    """``(k_carried, k_base)`` complex N/m: the large-amplitude limit (decoupler on its stop, ``n = 1``)."""
    _check(mount)
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    return decoupled_stiffness(mount, w, _z_d(mount, w, 1.0))[:2]


@dataclass(frozen=True)
class DescribedStiffness:
    """The describing-function dynamic stiffness of one decoupled hydraulic axis at one deflection amplitude.

    Attributes
    ----------
    frequencies_hz : (nf,) float
    amplitude_m : float
        The peak amplitude of the mount's deflection.
    stiffness, base_stiffness : (nf,) complex, N/m
        The carried-side and base-side (transmitted) first-harmonic force per unit deflection.
    decoupler_amplitude_m : (nf,) float
        The decoupler's peak displacement ``a`` (the solution reported).
    engagement : (nf,) float
        ``n(a)``: 0 free within the gap, 1 the stop's linear limit.
    solutions : (nf,) int
        How many solutions ``a = |Y_d(a)|`` has (more than 1: the smallest ``a`` is reported).
    """

    frequencies_hz: np.ndarray
    amplitude_m: float
    stiffness: np.ndarray
    base_stiffness: np.ndarray
    decoupler_amplitude_m: np.ndarray
    engagement: np.ndarray
    solutions: np.ndarray


def _unit_yd(mount, w, n):
    """|Y_d| per unit deflection at engagement ``n`` (scalar w > 0)."""
    return abs(complex(decoupled_stiffness(mount, w, _z_d(mount, w, n))[2]))


def _roots(mount, w, amp):
    """(all roots a of ``a = amp |Y_d(a)|``, ascending) at one frequency."""
    g = mount.decoupler_gap
    free = amp * _unit_yd(mount, w, 0.0)
    if g <= 0:
        return [amp * _unit_yd(mount, w, 1.0)]
    roots = [free] if free <= g else []
    ns = np.linspace(0.0, 1.0, 201)
    top = 1.05 * amp * float(np.max(np.abs(decoupled_stiffness(mount, np.full(ns.shape, w), _z_d(mount, w, ns))[2])))
    if top <= g:
        return roots
    def scan(top):
        a = g + (top - g) * np.concatenate([[0.0], np.geomspace(1e-9, 1.0, SCAN_POINTS - 1)])
        return a, amp * np.abs(decoupled_stiffness(mount, np.full(a.shape, w), _z_d(mount, w, dead_zone_factor(a, g)))[2]) - a

    a, h = scan(top)
    for _ in range(60):  # the bound from 201 engagements could miss a narrow peak of |Y_d(n)|: widen until h < 0
        if h[-1] < 0:
            break
        top *= 2
        a, h = scan(top)

    def fn(x):
        return amp * _unit_yd(mount, w, float(dead_zone_factor(x, g))) - x

    for k in range(len(a) - 1):
        if h[k] == 0.0:
            roots.append(float(a[k]))
        elif h[k] * h[k + 1] < 0:
            roots.append(brentq(fn, a[k], a[k + 1], xtol=_XTOL * g, rtol=4 * np.finfo(float).eps))
    return sorted(roots)


def described_stiffness(mount: HydraulicMount, f_hz, amplitude_m: float) -> DescribedStiffness:
    """The :class:`DescribedStiffness` of ``mount`` at deflection amplitude ``amplitude_m`` (m, > 0), base at rest
    (module docstring); ModelError when the mount has no decoupler, OptionError for an amplitude that is not
    positive."""
    _check(mount)
    amp = float(amplitude_m)
    if not (math.isfinite(amp) and amp > 0):
        raise OptionError(f"amplitude={amplitude_m!r}: the deflection's peak amplitude must be a positive length")
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    w = 2 * np.pi * f
    a_out, n_out, count = np.zeros(len(f)), np.zeros(len(f)), np.zeros(len(f), int)
    for k, wk in enumerate(w):
        if wk <= 0:  # static: the track passes the flow, the chamber force and the decoupler's motion are 0
            count[k] = 1
            continue
        r = _roots(mount, float(wk), amp)
        if not r:  # pragma: no cover - the scan brackets a root whenever the decoupler leaves its gap
            raise ModelError(f"the decoupler's describing function has no solution at {f[k]:g} Hz", field="decoupler",
                             hint="check the decoupler's parameters (a positive stop stiffness)")
        a_out[k], count[k] = r[0], len(r)
        n_out[k] = float(dead_zone_factor(r[0], mount.decoupler_gap))
    carried, base, _ = decoupled_stiffness(mount, w, _z_d(mount, w, n_out))
    return DescribedStiffness(frequencies_hz=f, amplitude_m=amp, stiffness=np.asarray(carried, complex),
                              base_stiffness=np.asarray(base, complex), decoupler_amplitude_m=a_out,
                              engagement=n_out, solutions=count)


# ---- fitting the decoupled hydromount to tables measured at several amplitudes ----------------------------------

#: The parameters :func:`fit_decoupled_mount` fits, in order: the base hydromount's (shared by every amplitude) and
#: the decoupler's mass, damping and gap.  ``k_b`` (not determined by a carried-side table) and the stop's stiffness
#: and damping are given.
DECOUPLER_FIT_PARAMS = ("k_r", "c_r", "m_f", "c_f", "k_f", "decoupler_mass", "decoupler_damping", "decoupler_gap")
#: Gap starts tried in the pre-scan (geometric between a tenth of the smallest and the largest free decoupler
#: amplitude the start model gives at the tables' amplitudes), and how many of the best go to a full fit.
_GAP_SCAN, _GAP_FITS = 13, 2
#: A parameter whose relative standard error exceeds this (or whose Jacobian column is in the null space, singular
#: value below round-off times the largest) is reported as not determined by the tables: an uncertainty of more
#: than 100 % says the tables do not pin it.
NOT_DETERMINED_RELATIVE_STD = 1.0
#: Singular values of the scaled Jacobian below this times the largest count as zero (finite-difference Jacobian:
#: its columns carry ~1e-8 relative error, so 1e-10 squared is far below any real sensitivity).
_RANK_RTOL = 1e-10


@dataclass(frozen=True)
class DecouplerFit:
    """A decoupled hydraulic mount fitted jointly to tables measured at several deflection amplitudes.

    Attributes
    ----------
    model : HydraulicMount
        The fitted model (base parameters, decoupler mass, damping and gap fitted; ``k_b`` and the stop given).
    amplitudes_m : tuple of float, m
        Each table's peak deflection amplitude, in the order given.
    tables : tuple of StiffnessTable
    residuals : tuple of (rows,) float
        Per table, ``|k_model(f) - k_table(f)| / |k_table(f)|`` of each row (the model: the describing function
        at the table's amplitude).
    residual_rms, residual_max : float
        Over every row of every table.
    relative_std : dict
        Per fitted parameter, its relative standard error (the linearized least-squares covariance
        ``s^2 (J^T J)^-1`` in the logarithm of the parameter, ``s^2`` the residual variance), or None where the
        tables do not determine it (a singular direction).
    not_determined : tuple of str
        Fitted parameters the tables do not determine: at a bound of what a file may hold, in a singular direction,
        or with a relative standard error above :data:`NOT_DETERMINED_RELATIVE_STD`.
    fixed : dict
        The given (not fitted) parameters, SI: ``k_b``, ``decoupler_stop_stiffness``, ``decoupler_stop_damping``.
    cost, nfev, success, message, starts
        As :class:`engsim.analysis.dynamic_stiffness.MountFit` (``starts``: full fits run).
    at_bound : tuple of str
        Fitted parameters that ended at a bound of :data:`engsim.analysis.dynamic_stiffness.FIT_RANGE`.
    """

    model: HydraulicMount
    amplitudes_m: tuple
    tables: tuple
    residuals: tuple
    residual_rms: float
    residual_max: float
    relative_std: dict
    not_determined: tuple
    fixed: dict
    cost: float
    nfev: int
    success: bool
    message: str
    starts: int
    at_bound: tuple = ()

    @property
    def residual_rms_by_amplitude(self) -> tuple:
        return tuple(float(np.sqrt(np.mean(r ** 2))) for r in self.residuals)

    @property
    def residual_max_by_amplitude(self) -> tuple:
        return tuple(float(r.max()) for r in self.residuals)


def _mount(p, fixed):
    return HydraulicMount(**dict(zip(DECOUPLER_FIT_PARAMS, (float(v) for v in p))), **fixed)


def _described_rows(mount, freqs, amplitudes):
    return [described_stiffness(mount, f, a).stiffness for f, a in zip(freqs, amplitudes)]


def fit_decoupled_mount(tables, amplitudes_m, *, stop_stiffness: float, stop_damping: float = 0.0,
                        k_b: float | None = None, x0=None, progress=None) -> DecouplerFit:
    """Fit a hydraulic mount with a decoupler to ``tables`` measured at deflection amplitudes ``amplitudes_m``.

    The base hydromount (``k_r, c_r, m_f, c_f, k_f``) is shared by every amplitude; the decoupler's mass, damping
    and gap are fitted with it; the model of each table is :func:`described_stiffness` at its amplitude (the
    describing function, smallest-amplitude branch).  Least squares in the complex plane as
    :func:`engsim.analysis.dynamic_stiffness.fit_mount` (rows weighted by ``1 / |k_table|``, parameters as
    logarithms within :data:`engsim.analysis.dynamic_stiffness.FIT_RANGE`).  ``stop_stiffness`` and
    ``stop_damping`` (N/m, N*s/m) are the decoupler stop's, given; ``k_b`` (N/m, default 0) the bellows
    stiffness, given (a carried-side table does not determine it).

    Starts (unless ``x0``, SI in :data:`DECOUPLER_FIT_PARAMS`' order): the base from a plain hydraulic fit of the
    largest amplitude's table, the decoupler's mass and damping from a plain fit of the smallest's (at small
    amplitude the free decoupler short-circuits the track), the gap from a scan; the best full fit is kept.

    OptionError: fewer than two distinct amplitudes (one amplitude does not determine the gap: the stiffness at
    one amplitude is met by a family of gaps and decoupler masses), fewer rows than parameters, a stop stiffness
    that is not positive.  ``progress(done, total, stage)`` is called during the fit.
    """
    from scipy.optimize import least_squares

    from engsim.analysis import dynamic_stiffness as ds
    tables, amps = tuple(tables), tuple(float(a) for a in amplitudes_m)
    if len(tables) != len(amps):
        raise OptionError(f"{len(tables)} tables and {len(amps)} amplitudes: give one amplitude per table")
    if not all(math.isfinite(a) and a > 0 for a in amps):
        raise OptionError(f"amplitudes {amps}: each table's deflection amplitude must be a positive length")
    if len(set(amps)) < 2:
        raise OptionError("a decoupler fit needs tables measured at two or more different amplitudes: at one "
                          "amplitude the gap is not identifiable (a family of gaps and decoupler masses gives the same "
                          "stiffness)")
    if not (math.isfinite(stop_stiffness) and stop_stiffness > 0):
        raise OptionError(f"stop_stiffness={stop_stiffness!r}: the decoupler stop's stiffness is a positive number, N/m")
    if not (math.isfinite(stop_damping) and stop_damping >= 0):
        raise OptionError(f"stop_damping={stop_damping!r}: the decoupler stop's damping is a number >= 0, N*s/m")
    if k_b is not None and not (math.isfinite(k_b) and k_b >= 0):
        raise OptionError(f"k_b={k_b!r}: the bellows stiffness is a finite number >= 0, N/m")
    fixed = {"k_b": float(k_b or 0.0), "decoupler_stop_stiffness": float(stop_stiffness),
             "decoupler_stop_damping": float(stop_damping)}
    freqs = [np.asarray(t.frequency_hz, float) for t in tables]
    ks = [np.asarray(t.complex_stiffness(f), complex) for t, f in zip(tables, freqs)]
    n_rows = sum(len(f) for f in freqs)
    if n_rows < len(DECOUPLER_FIT_PARAMS):
        raise OptionError(f"{n_rows} rows in all; a decoupled hydraulic model has {len(DECOUPLER_FIT_PARAMS)} fitted "
                          f"parameters: give at least {len(DECOUPLER_FIT_PARAMS)} rows")
    scales = [np.maximum(np.abs(k), 1e-12 * float(np.abs(k).max() or 1.0)) for k in ks]
    lo, hi = np.log(ds.FIT_RANGE[0]), np.log(ds.FIT_RANGE[1])
    calls = [0]
    step = [0, 1, ""]  # progress: stage done, stages, stage name

    def resid(theta):
        calls[0] += 1
        if progress is not None:
            progress(step[0], step[1], step[2], note=f"{calls[0]} evaluations")
        try:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
                rows = _described_rows(_mount(np.exp(theta), fixed), freqs, amps)
                r = np.concatenate([(m - k) / s for m, k, s in zip(rows, ks, scales)])
        except (ModelError, OptionError, ValueError, ZeroDivisionError, OverflowError):
            return np.full(2 * n_rows, 1e10)
        r = np.concatenate([r.real, r.imag])
        return np.where(np.isfinite(r), r, 1e10)

    if x0 is not None:
        if len(x0) != len(DECOUPLER_FIT_PARAMS):
            raise OptionError(f"x0 must give {len(DECOUPLER_FIT_PARAMS)} parameters ({', '.join(DECOUPLER_FIT_PARAMS)}), "
                              f"got {len(x0)}")
        starts = [np.asarray(x0, float)]
    else:
        starts = _decoupler_starts(tables, amps, fixed, freqs)
        step[:] = [0, 1 + min(_GAP_FITS, len(starts)), "gap scan"]
        costs = [float(np.sum(resid(np.log(np.maximum(s, 1e-300))) ** 2)) for s in starts]
        starts = [starts[i] for i in np.argsort(costs)[:_GAP_FITS]]
    best = None
    max_nfev = 300 * len(DECOUPLER_FIT_PARAMS)
    for i, s in enumerate(starts):
        stages = len(starts) + (x0 is None)  # the gap scan is a stage
        step[:] = [stages - len(starts) + i, stages, f"fit {i + 1}/{len(starts)}"]
        calls[0] = 0
        th = np.clip(np.log(np.maximum(np.asarray(s, float), 1e-300)), lo * (1 - 1e-9), hi * (1 - 1e-9))
        res = least_squares(resid, th, method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=max_nfev,
                            bounds=(lo, hi), x_scale="jac")
        if best is None or res.cost < best.cost:
            best = res
    if progress is not None:
        progress(step[1], step[1], "done")
    p = np.exp(best.x)
    fitted = _mount(p, fixed)
    rows = _described_rows(fitted, freqs, amps)
    rel = tuple(np.abs(m - k) / s for m, k, s in zip(rows, ks, scales))
    allrel = np.concatenate(rel)
    at_bound = {n for n, t in zip(DECOUPLER_FIT_PARAMS, best.x) if min(t - lo, hi - t) < 1e-6 * (hi - lo)}
    std = _relative_std(np.asarray(best.jac, float), float(2 * best.cost), 2 * n_rows)
    relative_std = {n: (None if n in at_bound or s is None else s) for n, s in zip(DECOUPLER_FIT_PARAMS, std)}
    not_determined = tuple(n for n in DECOUPLER_FIT_PARAMS
                           if relative_std[n] is None or relative_std[n] > NOT_DETERMINED_RELATIVE_STD)
    return DecouplerFit(model=fitted, amplitudes_m=amps, tables=tables, residuals=rel,
                        residual_rms=float(np.sqrt(np.mean(allrel ** 2))), residual_max=float(allrel.max()),
                        relative_std=relative_std, not_determined=not_determined, fixed=fixed,
                        cost=float(best.cost), nfev=int(best.nfev), success=bool(best.success),
                        message=str(best.message), starts=len(starts),
                        at_bound=tuple(n for n in DECOUPLER_FIT_PARAMS if n in at_bound))


def _relative_std(jac, sum_sq, n_resid):
    """Per parameter (columns of ``jac``, d residual / d log p), the standard error of ``log p`` (= the relative
    standard error, to first order), or None in a singular direction."""
    p = jac.shape[1]
    dof = max(n_resid - p, 1)
    s2 = sum_sq / dof
    u, sv, vt = np.linalg.svd(jac, full_matrices=False)
    if sv.size == 0 or not sv[0] > 0:
        return [None] * p
    keep = sv > _RANK_RTOL * sv[0]
    cov = (vt[keep].T / sv[keep] ** 2) @ vt[keep] * s2
    out = []
    for j in range(p):
        in_null = float(np.sum(vt[~keep, j] ** 2)) > 1e-6  # the parameter moves along a singular direction
        out.append(None if in_null else float(np.sqrt(max(cov[j, j], 0.0))))
    return out


def _decoupler_starts(tables, amps, fixed, freqs):
    """Starting vectors (SI, :data:`DECOUPLER_FIT_PARAMS`' order): see :func:`fit_decoupled_mount`."""
    from engsim.analysis import dynamic_stiffness as ds
    order = np.argsort(amps)
    large = ds.fit_mount(tables[order[-1]], "hydraulic").model
    small = ds.fit_mount(tables[order[0]], "hydraulic").model
    base = [large.k_r, max(large.c_r, 1e-6), large.m_f, max(large.c_f, 1e-6), large.k_f]
    m_d, c_d = min(small.m_f, 0.5 * large.m_f), max(small.c_f, 1e-6)
    trial = HydraulicMount(*base, k_b=fixed["k_b"], decoupler_mass=m_d, decoupler_damping=c_d,
                           decoupler_gap=1.0, decoupler_stop_stiffness=fixed["decoupler_stop_stiffness"],
                           decoupler_stop_damping=fixed["decoupler_stop_damping"])
    free = []
    for f, a in zip(freqs, amps):
        w = 2 * np.pi * f[f > 0]
        if w.size:
            free.append(a * float(np.max(np.abs(decoupled_stiffness(trial, w, _z_d(trial, w, 0.0))[2]))))
    top = max(free) if free else max(amps)
    bottom = 0.1 * min(free) if free else 0.1 * min(amps)
    gaps = np.geomspace(max(bottom, 1e-18), max(top, 2e-18), _GAP_SCAN)
    return [np.array(base + [m_d, c_d, g]) for g in gaps]
