"""Model updating from modal test data (``engsim calibrate``): fit named parameters to measured modes.

The fit is weighted least squares (:func:`scipy.optimize.least_squares`,
trust-region reflective, the parameters' bounds respected) on the residual
vector

- ``(f_k(i) - f_i) / sigma_i`` for every measured mode i paired with model mode k(i);
- where a shape was measured, ``(u - s a) / shape_sigma``: the measured
  shape ``u`` (scaled to unit norm) minus the model's shape ``a`` at the same
  points after the best (complex) scale ``s = a^T u / a^T a``.  Its squared
  norm is ``1 - MAC``, but unlike ``1 - MAC`` its gradient does not vanish at
  the solution, so Gauss-Newton converges on it;
- ``(theta_j - theta0_j) / prior_sigma_j`` for every parameter with a prior.

The Jacobian is analytic: the frequency and eigenvector derivatives of
:func:`engsim.analysis.sensitivity.sensitivities`, the point shapes
``a = P(cg) phi`` (the rigid-body motion of a point, ``u = x_t + theta x (q - cg)``,
as :func:`engsim.analysis.kernel.point_motion`) differentiated through ``phi``
and through the C.G. (``dP`` is exact from the parameter set's affine map).

Pairing: modes with a measured shape pair with the model's modes by MAC (the
one-to-one assignment of the largest total MAC, scipy's linear_sum_assignment);
the others, among the model's remaining modes, by the file's rule
(:data:`~engsim.io.measured.PAIRING_RULES`: the assignment of the least total
squared frequency residual, or ascending frequency order).  The pairing is
held fixed during a least-squares run and made again at its end; when it
changed, the fit runs again from there (at most ``max_repairings`` times),
and every pairing on the way is reported.

Identifiability at the solution: the singular values of the data part of the
weighted Jacobian with respect to RELATIVE changes of the parameters (one unit
= the parameter's start value), so a singular value ``s`` means that the data
pin the combination (its right singular vector) to a 1-sigma of ``1/s`` of the
values.  A combination with ``1/s`` above :data:`UNIDENTIFIED_RELATIVE_SIGMA`
is reported as not determined by the data (named, with its direction).  The
posterior covariance is the linearized ``(J^T J)^-1`` of the whole weighted
Jacobian (data and priors); its diagonal gives each parameter's sigma, its
normalized form the correlation matrix.  When that Jacobian is rank deficient
(more parameters than data and no prior on the rest) the problem is
underdetermined: the result is one of a family that fits equally well, it is
flagged and never called unique, and the sigmas along the free family are
infinite.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from scipy.stats import chi2 as chi2_dist

from engsim.analysis import kernel
from engsim.analysis.sensitivity import sensitivities
from engsim.errors import OptionError
from engsim.model.orientation import skew
from engsim.model.system import EngineSystem

__all__ = ["CalibrationOptions", "ModeComparison", "ParameterEstimate", "Direction", "CalibrationResult",
           "calibrate", "point_transform", "residuals_and_jacobian", "mac", "UNIDENTIFIED_RELATIVE_SIGMA",
           "BOUND_RTOL", "RANK_RTOL", "FIT_PVALUE"]

#: A parameter combination is "not determined by the data" when the data alone leave its
#: 1-sigma above this fraction of the parameters' values (singular value below 1 / 0.1 = 10
#: in relative units).  10 % is what a modal test is expected to beat: a calibrated rate
#: known only to +-10 % or worse is not a measurement of it.
UNIDENTIFIED_RELATIVE_SIGMA = 0.1
#: The fit "explains the data" when its chi^2 (data and priors) is not beyond the upper
#: 1e-3 tail of the chi^2 distribution with m - p degrees of freedom: with the stated sigmas
#: right, a correct model fails this once in a thousand tests.
FIT_PVALUE = 1e-3
#: A parameter within this fraction of its range (or of its start value) of a bound has hit it.
BOUND_RTOL = 1e-6
#: Numerical rank: singular values below RANK_RTOL * max(m, p) * the largest are zero (the
#: usual round-off threshold of a rank decision, numpy's matrix_rank with an explicit factor).
RANK_RTOL = np.finfo(float).eps


@dataclass(frozen=True)
class CalibrationOptions:
    """Settings of :func:`calibrate`.

    max_evaluations : int
        Of each least-squares run (residual and Jacobian evaluations).
    max_repairings : int
        How often the fit may run again after the pairing changed at its end.
    tolerance : float
        ftol, xtol and gtol of least_squares (relative; 1e-12 resolves the
        parameters far below the 1e-4 the acceptance asks of a synthetic truth).
    ratio : float
        Dynamic/static stiffness ratio passed to the sensitivities (statics only; no effect on the fit).
    """

    max_evaluations: int = 200
    max_repairings: int = 5
    tolerance: float = 1e-12
    ratio: float = 1.4

    def __post_init__(self):
        if not (isinstance(self.max_evaluations, int) and self.max_evaluations >= 1):
            raise OptionError(f"max_evaluations must be a positive integer, got {self.max_evaluations!r}")
        if not (isinstance(self.max_repairings, int) and self.max_repairings >= 0):
            raise OptionError(f"max_repairings must be an integer >= 0, got {self.max_repairings!r}")
        if not (isinstance(self.tolerance, float) and np.finfo(float).eps <= self.tolerance < 1):
            raise OptionError(f"tolerance must be a float in [2.2e-16, 1), got {self.tolerance!r}")


@dataclass(frozen=True)
class ModeComparison:
    """One measured mode against the model before and after (model modes 0-based)."""

    index: int
    measured_hz: float
    sigma_hz: float
    start_hz: float
    calibrated_hz: float
    start_mode: int
    model_mode: int
    paired_by: str  # "mac", "assignment" or "order"
    start_mac: float | None = None
    mac: float | None = None

    @property
    def start_error_percent(self) -> float:
        return 100.0 * (self.start_hz - self.measured_hz) / self.measured_hz

    @property
    def error_percent(self) -> float:
        return 100.0 * (self.calibrated_hz - self.measured_hz) / self.measured_hz


@dataclass(frozen=True)
class ParameterEstimate:
    """A free parameter entry (the input file's units): start, calibrated value, posterior sigma."""

    name: str
    start: float
    value: float
    sigma: float  # inf where the data and priors leave it undetermined
    lower: float
    upper: float
    prior_sigma: float | None = None
    bound: str = ""  # "min", "max" or ""


@dataclass(frozen=True)
class Direction:
    """A parameter combination: a right singular vector (relative units) and its singular value."""

    singular_value: float
    direction: dict  # name -> weight (unit vector over dtheta_j / |theta0_j|)

    @property
    def relative_sigma(self) -> float:
        return math.inf if self.singular_value == 0 else 1.0 / self.singular_value


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """What :func:`calibrate` found.

    Attributes
    ----------
    system, start_system : EngineSystem
        The calibrated model and the start model (the input with the links applied).
    modes : tuple of ModeComparison
    parameters : tuple of ParameterEstimate
    names : (p,) str
    covariance, correlation : (p, p) float
        Linearized posterior (file units); inf / NaN where undetermined.
    singular_values : (p,) float
        Of the data's weighted Jacobian in relative units, descending (zeros past the data count).
    directions : (p, p) float
        Right singular vectors (columns), relative units.
    unidentified : tuple of Direction
        The combinations the data leave above :data:`UNIDENTIFIED_RELATIVE_SIGMA`.
    pairing, start_pairing : tuple of (int, int)
        (measured index, model mode index), 0-based.
    pairing_history : tuple of tuples
        Every pairing the fit ran with (the first is ``start_pairing``).
    converged : bool
        least_squares met its tolerance and the pairing settled.
    underdetermined : bool
        The weighted Jacobian (data and priors) is rank deficient: not unique.
    rank : int
        Rank of the whole weighted Jacobian.
    n_data : int
        Data residuals (frequencies plus shape entries; priors not counted).
    chi2, start_chi2 : float
        Sum of squared weighted residuals (data and priors) at the solution and start.
    data_chi2 : float
        Its data part at the solution.
    jacobian : (m, p) float
        Weighted Jacobian at the solution per unit of each parameter (file units), data rows then priors.
    residuals : (m,) float
        Weighted residuals at the solution.
    frequencies_hz, start_frequencies_hz : (6n,) float
        All model frequencies after and before.
    dof, pvalue, consistent : int, float or None, bool
        m - p, the chi^2 tail probability, and whether it is above :data:`FIT_PVALUE`
        (None / True when there are no degrees of freedom).
    tried : tuple of (start pairing, final pairing, chi2)
        Every start pairing fitted (by MAC and, where it differs, by the frequency rule).
    message, status : least_squares' last message and status
    evaluations : int
    seconds : float
    """

    system: EngineSystem
    start_system: EngineSystem
    modes: tuple
    parameters: tuple
    names: tuple
    covariance: np.ndarray
    correlation: np.ndarray
    singular_values: np.ndarray
    directions: np.ndarray
    unidentified: tuple
    pairing: tuple
    start_pairing: tuple
    pairing_history: tuple
    converged: bool
    underdetermined: bool
    rank: int
    n_data: int
    chi2: float
    start_chi2: float
    data_chi2: float
    jacobian: np.ndarray
    residuals: np.ndarray
    frequencies_hz: np.ndarray
    start_frequencies_hz: np.ndarray
    pairing_rule: str = "assignment"
    units: str = "SI"
    message: str = ""
    status: int = 0
    evaluations: int = 0
    seconds: float = 0.0
    measured_path: str = ""
    notes: tuple = field(default_factory=tuple)
    dof: int = 0
    pvalue: float | None = None
    consistent: bool = True
    tried: tuple = ()

    @property
    def unique(self) -> bool:
        """False when underdetermined (never call such a result unique)."""
        return not self.underdetermined

    @property
    def pairing_changed(self) -> bool:
        return len(self.pairing_history) > 1

    @property
    def sigma(self) -> np.ndarray:
        return np.array([p.sigma for p in self.parameters])

    @property
    def values(self) -> np.ndarray:
        return np.array([p.value for p in self.parameters])

    @property
    def start(self) -> np.ndarray:
        return np.array([p.start for p in self.parameters])


# --------------------------------------------------------------------------- point shapes
def point_transform(arrays: kernel.SystemArrays, coordinates, body: int) -> np.ndarray:
    """(3k, 6n): the translations of k points (global, m) of body ``body`` for a motion x (6n,).

    ``u = x_t + theta x (q - cg) = [I, -skew(q - cg)] x_body`` (small rotations; the
    motion of a point of a rigid body, as :func:`engsim.analysis.kernel.point_motion`).
    """
    q = np.asarray(coordinates, float).reshape(-1, 3)
    k = q.shape[0]
    lay = arrays.layout
    nd = lay.n_coordinates
    out = np.zeros((k, 3, nd))
    o = 6 * body
    out[:, :, o:o + 3] = np.eye(3)
    out[:, :, o + 3:o + 6] = -skew(q - arrays.cg[0, body])
    out = out.reshape(3 * k, nd)
    return out if lay.free is None else out[:, np.asarray(lay.free)]  # held DOF: the free columns (3k, nf)


def _point_tangent(dcg, k, layout, body) -> np.ndarray:
    """(p, 3k, 6n): dP per unit of each parameter, from the C.G. tangents dcg (p, 3) of the points' body
    (``layout`` with held DOF: the free columns, (p, 3k, nf))."""
    p = dcg.shape[0]
    nd = layout.n_coordinates
    out = np.zeros((p, k, 3, nd))
    out[:, :, :, 6 * body + 3:6 * body + 6] = skew(dcg)[:, None]  # -skew(q - cg - dcg) = -skew(q - cg) + skew(dcg)
    out = out.reshape(p, 3 * k, nd)
    return out if layout.free is None else out[:, :, np.asarray(layout.free)]


def mac(u, a) -> float:
    """Modal assurance criterion of a measured (possibly complex) and a real model shape, 0..1."""
    u = np.asarray(u).ravel()
    a = np.asarray(a, float).ravel()
    den = float(np.real(np.vdot(u, u)) * (a @ a))
    return float(abs(a @ u) ** 2 / den) if den > 0 else 0.0


# --------------------------------------------------------------------------- the problem
class _Problem:
    """The calibration problem of one system and one measured-data file (file units throughout)."""

    def __init__(self, system: EngineSystem, measured, options: CalibrationOptions):
        self.system = system
        self.measured = measured
        self.options = options
        self.ps = measured.parameter_set(system)
        self.names = self.ps.names
        self.theta0 = self.ps.as_vector()
        self.lower, self.upper = self.ps.bounds()
        p = len(self.names)
        span = self.upper - self.lower
        fallback = np.where(np.isfinite(span) & (span > 0), span, 1.0)
        self.scale = np.where(self.theta0 != 0, np.abs(self.theta0), fallback)
        self.prior_sigma = np.array([measured.priors.get(n, np.nan) for n in self.names])
        self.has_prior = np.isfinite(self.prior_sigma)
        lay = self.ps.layout
        self.modes = measured.modes
        # measurement points: one P per point set, and its C.G. tangent (exact: cg is affine in theta)
        base = self.ps.to_arrays(self.theta0[None])
        shifted = self.ps.to_arrays(self.theta0[None] + np.eye(p)) if p else None
        self.sets = {}
        for name, pts in measured.points.items():
            b = lay.body_names.index(pts.body)
            dcg = (shifted.cg[:, b] - base.cg[0, b]) if p else np.zeros((0, 3))
            self.sets[name] = (pts.coordinates, b, dcg)
        self.shape_modes = [i for i, m in enumerate(self.modes) if m.shape is not None]
        self.unit_shapes = {}
        for i in self.shape_modes:
            u = np.asarray(self.modes[i].shape.values).ravel()
            self.unit_shapes[i] = u / np.linalg.norm(u)
        self.complex_rows = {i: bool(np.iscomplexobj(self.unit_shapes[i]) and np.any(self.unit_shapes[i].imag))
                             for i in self.shape_modes}
        self.n_data = len(self.modes) + sum(self.unit_shapes[i].size * (2 if self.complex_rows[i] else 1)
                                            for i in self.shape_modes)
        self.evaluations = 0
        self._cache = None

    # ----------------------------------------------------------------- evaluation
    def at(self, theta):
        """(sensitivities, point transforms by set) at theta (cached on the last theta)."""
        theta = np.asarray(theta, float)
        if self._cache is not None and np.array_equal(self._cache[0], theta):
            return self._cache[1]
        arrays = self.ps.to_arrays(theta[None])
        sens = sensitivities(arrays, self.ps, ratio=self.options.ratio, eigenvectors=bool(self.shape_modes))
        ptr = {name: point_transform(arrays, q, b) for name, (q, b, _) in self.sets.items()}
        self.evaluations += 1
        self._cache = (theta.copy(), (sens, ptr))
        return sens, ptr

    def model_shapes(self, theta) -> dict:
        """{point set: (3k, 6n)}: every model mode's translations at the set's points."""
        sens, ptr = self.at(theta)
        return {name: p @ sens.vectors for name, p in ptr.items()}

    def pair(self, theta, *, use_shapes: bool = True) -> tuple:
        """((measured index, model mode index), ...) and the rule of each, by MAC then the file's rule
        (``use_shapes=False``: the file's rule for every mode)."""
        from scipy.optimize import linear_sum_assignment
        sens, _ = self.at(theta)
        f = sens.frequencies_hz
        n = f.size
        taken, out, rule = set(), {}, {}
        if self.shape_modes and use_shapes:
            shapes = self.model_shapes(theta)
            m = np.array([[mac(self.unit_shapes[i], shapes[self.modes[i].shape.points][:, k]) for k in range(n)]
                          for i in self.shape_modes])
            rows, cols = linear_sum_assignment(-m)
            for r, c in zip(rows, cols):
                out[self.shape_modes[r]] = int(c)
                rule[self.shape_modes[r]] = "mac"
                taken.add(int(c))
        others = [i for i in range(len(self.modes)) if i not in out]
        free = [k for k in range(n) if k not in taken]
        if others:
            if self.measured.pairing == "order":
                for i, k in zip(sorted(others, key=lambda i: self.modes[i].frequency_hz), free):
                    out[i], rule[i] = k, "order"
            else:
                cost = np.array([[((f[k] - self.modes[i].frequency_hz) / self.modes[i].sigma_hz) ** 2 for k in free]
                                 for i in others])
                rows, cols = linear_sum_assignment(cost)
                for r, c in zip(rows, cols):
                    out[others[r]], rule[others[r]] = free[c], "assignment"
        return tuple((i, out[i]) for i in range(len(self.modes))), rule

    def residuals(self, theta, pairing, *, jacobian: bool = True):
        """Weighted residuals (m,) and Jacobian (m, p) per unit of each parameter (file units)."""
        sens, ptr = self.at(theta)
        p = len(self.names)
        rows, jrows = [], []
        for i, k in pairing:
            mode = self.modes[i]
            rows.append(np.array([(sens.frequencies_hz[k] - mode.frequency_hz) / mode.sigma_hz]))
            if jacobian:
                jrows.append(sens.dfrequency[k][None] / mode.sigma_hz)
        for i, k in pairing:
            if i not in self.unit_shapes:
                continue
            mode = self.modes[i]
            u = self.unit_shapes[i]
            name = mode.shape.points
            pmat = ptr[name]
            phi = sens.vectors[:, k]
            a = pmat @ phi
            aa = a @ a
            s = (a @ u) / aa
            r = (u - s * a) / mode.shape_sigma
            cplx = self.complex_rows[i]
            rows.append(np.concatenate([r.real, r.imag]) if cplx else np.real(r))
            if jacobian:
                q, b, dcg = self.sets[name]
                da = pmat @ sens.dvectors[:, k, :]  # (3k, p)
                if np.any(dcg):
                    da = da + np.einsum("pij,j->ip", _point_tangent(dcg, len(q), self.ps.layout, b), phi)
                ds = (da.T @ u) / aa - (a @ u) * 2 * (da.T @ a) / aa ** 2  # (p,)
                dr = -(a[:, None] * ds[None] + s * da) / mode.shape_sigma
                jrows.append(np.concatenate([dr.real, dr.imag]) if cplx else np.real(dr))
        n_prior = int(self.has_prior.sum())
        if n_prior:
            sel = np.flatnonzero(self.has_prior)
            rows.append((theta[sel] - self.theta0[sel]) / self.prior_sigma[sel])
            if jacobian:
                jp = np.zeros((n_prior, p))
                jp[np.arange(n_prior), sel] = 1.0 / self.prior_sigma[sel]
                jrows.append(jp)
        r = np.concatenate(rows)
        return (r, np.vstack(jrows)) if jacobian else r


def residuals_and_jacobian(system: EngineSystem, measured, theta=None, pairing=None, *,
                           options: CalibrationOptions | None = None):
    """The weighted residuals (m,) and analytic Jacobian (m, p) of the calibration problem at
    ``theta`` (file units; default the start), with ``pairing`` (default: the pairing at theta).
    Rows: the frequencies, the shape entries, the priors.  Returns (r, J, pairing)."""
    prob = _Problem(system, measured, options or CalibrationOptions())
    theta = prob.theta0 if theta is None else np.asarray(theta, float)
    if pairing is None:
        pairing, _ = prob.pair(theta)
    r, j = prob.residuals(theta, pairing)
    return r, j, tuple(pairing)


# --------------------------------------------------------------------------- the fit
def calibrate(system: EngineSystem, measured=None, *, modes=None, parameters=None, points=None,
              pairing: str = "assignment", units: str = "SI", options: CalibrationOptions | None = None,
              progress=None) -> CalibrationResult:
    """Fit the free parameters to the measured modes: those of ``measured`` (a
    :class:`~engsim.io.measured.MeasuredData`, read by :func:`engsim.io.measured.read_measured`), or
    ``modes`` and ``parameters`` given in code.

    Parameters
    ----------
    system : EngineSystem
        The start model.
    measured : MeasuredData, optional
        A measured-data file's content; or give ``modes`` and ``parameters`` (not both).
    modes : sequence of engsim.io.measured.MeasuredMode, optional
    parameters : sequence of engsim.io.measured.CalibrationParameter, optional
    points : dict name -> engsim.io.measured.PointSet, optional
        The point sets of the modes' shapes.
    pairing : ``"assignment"`` or ``"order"``
        How modes without a shape pair with the model's.
    units : str
        The unit system of the parameters' bounds and priors.
    options : CalibrationOptions, optional
    progress : callable, optional
        ``progress(done, total, stage)``, called during the fit (evaluations of the model).

    Raises
    ------
    OptionError
        Both ``measured`` and ``modes``/``parameters``, or neither.
    ModelError
        A mode, parameter or point set that is wrong (with its field); the start model, or a model
        inside the bounds, is not physical (e.g. singular).
    """
    from engsim.io.measured import MeasuredData, measured_data
    given = modes is not None or parameters is not None or points is not None
    if measured is not None and given:
        raise OptionError("give measured= (a MeasuredData) or modes= and parameters=, not both")
    if measured is None:
        if modes is None or parameters is None:
            raise OptionError("calibrate needs measured= (a MeasuredData, engsim.io.measured.read_measured) or "
                              "modes= and parameters=")
        measured = measured_data(system, modes=modes, parameters=parameters, points=points, pairing=pairing,
                                 units=units)
    elif not isinstance(measured, MeasuredData):
        raise OptionError(f"measured must be a MeasuredData (engsim.io.measured.read_measured), got "
                          f"{type(measured).__name__}")
    return _fit_measured(system, measured, options or CalibrationOptions(), progress)


def _fit_measured(system: EngineSystem, measured, options: CalibrationOptions, progress) -> CalibrationResult:
    """:func:`calibrate` of the checked measured data."""
    t0 = time.perf_counter()
    prob = _Problem(system, measured, options)
    p = len(prob.names)
    scale = prob.scale
    theta0 = prob.theta0
    z_lo, z_hi = prob.lower / scale, prob.upper / scale
    start_pairing, rules = prob.pair(theta0)
    r0 = prob.residuals(theta0, start_pairing, jacobian=False)
    start_sens, _ = prob.at(theta0)
    start_shapes = prob.model_shapes(theta0) if prob.shape_modes else {}
    # candidate start pairings: by MAC (where shapes were measured) and, when it differs, the file's
    # frequency rule for every mode; each is fitted (re-paired until it settles), the least chi^2 kept
    candidates = [start_pairing]
    if prob.shape_modes:
        alt, _ = prob.pair(theta0, use_shapes=False)
        if alt != start_pairing:
            candidates.append(alt)
    total = options.max_evaluations * (options.max_repairings + 1) * len(candidates)
    runs = []
    for c, first in enumerate(candidates):
        runs.append(_fit(prob, first, theta0 / scale, (z_lo, z_hi), options, progress, total,
                         f"start {c + 1} of {len(candidates)}, " if len(candidates) > 1 else ""))
    best = min(range(len(runs)), key=lambda c: (runs[c][4], runs[c][5]))  # converged first, then chi^2
    z, pairing, history, settled, _, _, res = runs[best]
    rules = prob.pair(z * scale)[1]
    tried = tuple((tuple(candidates[c]), tuple(runs[c][1]), float(runs[c][5])) for c in range(len(runs)))
    # a bound reached is the bound itself (z * scale would miss it by a rounding)
    theta = np.where(z <= z_lo, prob.lower, np.where(z >= z_hi, prob.upper, z * scale))
    r, jfull = prob.residuals(theta, pairing)
    sens, _ = prob.at(theta)
    if progress is not None:
        progress(total, total, "identifiability")
    n_data = prob.n_data
    jdata = jfull[:n_data]
    # ------------------------------------------------------------ identifiability (relative units)
    jrel = jdata * scale[None]
    _, s_all, vt = np.linalg.svd(jrel, full_matrices=True) if p else (None, np.zeros(0), np.zeros((0, 0)))
    sing = np.zeros(p)
    sing[:min(len(s_all), p)] = s_all[:p]
    vecs = vt.T if p else np.zeros((0, 0))  # columns: right singular vectors
    if p:
        vecs = vecs * np.where(vecs[np.argmax(np.abs(vecs), axis=0), np.arange(p)] < 0, -1.0, 1.0)[None]
    unidentified = []
    for k in range(p):
        if sing[k] < 1.0 / UNIDENTIFIED_RELATIVE_SIGMA:
            unidentified.append(Direction(float(sing[k]), {n: float(w) for n, w in zip(prob.names, vecs[:, k])}))
    # ------------------------------------------------------------ posterior (whole weighted Jacobian)
    jz = jfull * scale[None]
    s_full = np.linalg.svd(jz, compute_uv=False) if jz.size else np.zeros(0)
    thresh = RANK_RTOL * max(jz.shape) * (s_full[0] if s_full.size else 0.0)
    rank = int(np.sum(s_full > thresh)) if s_full.size else 0
    underdetermined = rank < p
    info = jz.T @ jz
    if underdetermined:
        cz = np.linalg.pinv(info, rcond=RANK_RTOL * max(jz.shape) * 10, hermitian=True)
        _, _, vtf = np.linalg.svd(jz, full_matrices=True)
        null = vtf[rank:].T  # (p, p - rank)
        free_dir = np.linalg.norm(null, axis=1) > 1e-8
    else:
        cz = np.linalg.inv(info)
        free_dir = np.zeros(p, bool)
    cov = cz * scale[:, None] * scale[None]
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    sd[free_dir] = np.inf
    cov[free_dir, :] = np.inf
    cov[:, free_dir] = np.inf
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    corr[free_dir, :] = np.nan
    corr[:, free_dir] = np.nan
    np.fill_diagonal(corr, 1.0)
    # ------------------------------------------------------------ the result
    estimates = []
    for j, n in enumerate(prob.names):
        lo, hi = prob.lower[j], prob.upper[j]
        tol = BOUND_RTOL * (hi - lo if np.isfinite(hi - lo) and hi > lo else scale[j])
        bound = "min" if theta[j] - lo <= tol else ("max" if hi - theta[j] <= tol else "")
        estimates.append(ParameterEstimate(n, float(theta0[j]), float(theta[j]), float(sd[j]), float(lo), float(hi),
                                           float(prob.prior_sigma[j]) if prob.has_prior[j] else None, bound))
    shapes = prob.model_shapes(theta) if prob.shape_modes else {}
    start_k = dict(start_pairing)
    comparisons = []
    for i, k in pairing:
        m = prob.modes[i]
        macs = (None, None)
        if m.shape is not None:
            u = prob.unit_shapes[i]
            macs = (mac(u, start_shapes[m.shape.points][:, start_k[i]]), mac(u, shapes[m.shape.points][:, k]))
        comparisons.append(ModeComparison(i, m.frequency_hz, m.sigma_hz, float(start_sens.frequencies_hz[start_k[i]]),
                                          float(sens.frequencies_hz[k]), start_k[i], k, rules[i], macs[0], macs[1]))
    converged = bool(res.status > 0 and settled)
    notes = []
    dof = r.size - p
    pvalue = float(chi2_dist.sf(float(r @ r), dof)) if dof > 0 else None
    consistent = pvalue is None or pvalue >= FIT_PVALUE
    if not consistent:
        notes.append(f"the calibrated model does not explain the data within their sigmas: chi^2 {float(r @ r):.4g} "
                     f"for {dof} degrees of freedom (p = {pvalue:.2g} < {FIT_PVALUE:g}): a local minimum, a wrong "
                     "pairing, sigmas too small, or parameters that cannot explain the test")
    if len(tried) > 1:
        notes.append("fitted from " + " and ".join(
            f"the {'MAC' if c == 0 else measured.pairing} start pairing (chi^2 {t[2]:.4g})" for c, t in enumerate(tried))
            + f"; kept the {'MAC' if best == 0 else measured.pairing} one")
    if not settled:
        notes.append(f"the pairing still changed after {options.max_repairings + 1} fits: not converged")
    if res.status == 0:
        notes.append(f"least squares stopped at {options.max_evaluations} evaluations: not converged")
    calibrated = prob.ps.with_vector(theta)
    start_system = prob.ps.with_vector(theta0)
    return CalibrationResult(
        system=_titled(calibrated), start_system=start_system, modes=tuple(comparisons), parameters=tuple(estimates),
        names=tuple(prob.names), covariance=cov, correlation=corr, singular_values=sing, directions=vecs,
        unidentified=tuple(unidentified), pairing=tuple(pairing), start_pairing=tuple(start_pairing),
        pairing_history=tuple(history), converged=converged, underdetermined=bool(underdetermined), rank=rank,
        n_data=n_data, chi2=float(r @ r), start_chi2=float(r0 @ r0), data_chi2=float(r[:n_data] @ r[:n_data]),
        jacobian=jfull, residuals=r, frequencies_hz=sens.frequencies_hz.copy(),
        start_frequencies_hz=start_sens.frequencies_hz.copy(), pairing_rule=measured.pairing, units=measured.units,
        message=str(res.message), status=int(res.status), evaluations=prob.evaluations,
        seconds=time.perf_counter() - t0, measured_path=measured.path, notes=tuple(notes), dof=int(dof),
        pvalue=pvalue, consistent=bool(consistent), tried=tried)


def _fit(prob: "_Problem", pairing, z, bounds, options, progress, total, label):
    """Least squares from ``z`` with ``pairing`` held, re-paired at each end until it settles.

    Returns (z, pairing, history, settled, not converged, chi2, least_squares result).
    """
    from scipy.optimize import least_squares
    scale = prob.scale
    history = [pairing]
    settled, res = False, None
    for attempt in range(options.max_repairings + 1):
        stage = f"{label}pairing {attempt + 1}"

        def fun(zz, pairing=pairing, stage=stage):
            if progress is not None:
                progress(min(prob.evaluations, total), total, stage)
            return prob.residuals(zz * scale, pairing, jacobian=False)

        def jac(zz, pairing=pairing):
            return prob.residuals(zz * scale, pairing)[1] * scale[None]

        tol = options.tolerance
        res = least_squares(fun, np.clip(z, *bounds), jac=jac, bounds=bounds, method="trf", x_scale=1.0,
                            ftol=tol, xtol=tol, gtol=tol, max_nfev=options.max_evaluations)
        z = res.x
        new, _ = prob.pair(z * scale)
        if new == pairing:
            settled = True
            break
        pairing = new
        history.append(new)
    chi2 = float(np.sum(np.square(prob.residuals(z * scale, pairing, jacobian=False))))
    return z, pairing, tuple(history), settled, not (settled and res.status > 0), chi2, res


def _titled(system: EngineSystem) -> EngineSystem:
    import dataclasses
    title = system.title or "engsim model"
    return dataclasses.replace(system, title=title if title.endswith("(calibrated)") else f"{title} (calibrated)")

