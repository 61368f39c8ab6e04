"""Forced-response quantities of a model: what the dynamic-mount parameters move.

The parameters of a mount's dynamic model (``mount1.dynamic.compression.m_f``, ...) do not move the
modes, so the quantities that studies move them for are forced-response ones (pinned names):

- ``transmitted_force_n``: the force one mount passes to its base for a unit harmonic ``excite``
  (``"torque:y"``, ``"force:z@POINT"``: the syntax of ``engsim frf``), reduced by the maximum over
  ``frequencies_hz``;
- ``loss_peak_hz``: the frequency (Hz) of the loss-angle peak of one mount's dynamic model on ``axis``
  (the largest interior local maximum between 0.01 and 2000 Hz);
- ``max_order_mount_force_n``: the largest mount force over the crank train's ``orders`` and the
  ``rpm = [start, stop, step]`` range (:func:`engsim.analysis.orders.order_response` on the input's
  ``[crank_train]``), over every mount or the one named by ``mount``.

A force "magnitude" is the largest force the mount passes over a cycle, ``max_t |Re(F exp(i w t))|``,
the semi-major axis ``sqrt((|F|^2 + |F . F|) / 2)`` of the force ellipse of the complex amplitude F
(N; its length for a force along one line), as ``engsim orders`` reports it.

:func:`forced_sensitivities` differentiates them by central differences (say "by differences" where
shown): a relative step of :data:`DIFFERENCE_STEP` of each parameter's magnitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from engsim.errors import ModelError

__all__ = ["ForcedQuantity", "FORCED_QUANTITIES", "check_quantity", "DIFFERENCE_STEP", "LOSS_SCAN_HZ",
           "force_magnitude",
           "evaluate", "evaluate_all", "loss_peak_hz", "forced_sensitivities", "ForcedSensitivities",
           "ForcedOptimum", "minimize_forced", "ForcedMonteCarlo", "forced_monte_carlo"]

#: The forced-response quantities and the keys each takes (``quantity`` aside).
FORCED_QUANTITIES = {
    "transmitted_force_n": ("mount", "frequencies_hz", "excite"),
    "loss_peak_hz": ("mount", "axis"),
    "max_order_mount_force_n": ("orders", "rpm", "mount"),
}
#: Relative step of the central differences (of ``max(|value|, 1)`` in the file's units): small enough for
#: a truncation error ~1e-8 of smooth quantities, large enough to stay well above the roundoff of a direct
#: solve (~1e-13 relative).
DIFFERENCE_STEP = 1e-4
#: The frequency range (Hz) and count of the loss-angle peak's logarithmic scan before its refinement.
LOSS_SCAN_HZ = (0.01, 2000.0, 4001)
_AXES = ("compression", "lateral", "fore_aft")


def force_magnitude(f) -> np.ndarray:
    """N: ``sqrt((|F|^2 + |F . F|) / 2)`` over the last axis (3) of complex amplitudes ``f``
    (:func:`engsim.analysis.frf.peak_over_cycle`)."""
    from engsim.analysis.frf import peak_over_cycle
    return peak_over_cycle(f)


@dataclass(frozen=True)
class ForcedQuantity:
    """One forced-response quantity and its keys (module docstring).

    Parameters
    ----------
    quantity : str
        One of :data:`FORCED_QUANTITIES`.
    mount : str
        The mount (required but for ``max_order_mount_force_n``, where None is every mount).
    frequencies_hz : tuple of float
        ``transmitted_force_n``: the frequencies (Hz, > 0) it is the maximum over.
    excite : str
        ``transmitted_force_n``: the unit load, ``torque:AXIS[@BODY]`` or ``force:AXIS[@POINT]``.
    axis : str
        ``loss_peak_hz``: ``compression``, ``lateral`` or ``fore_aft``.
    orders : tuple of float
        ``max_order_mount_force_n``: engine orders (default: the crank train's).
    rpm : (start, stop, step)
        ``max_order_mount_force_n``: the rpm range (1/min).

    Raises
    ------
    ModelError
        An unknown quantity, a missing or misplaced key (its field).
    """

    quantity: str
    mount: str | None = None
    frequencies_hz: tuple | None = None
    excite: str | None = None
    axis: str | None = None
    orders: tuple | None = None
    rpm: tuple | None = None

    def __post_init__(self):
        q = self.quantity
        if q not in FORCED_QUANTITIES:
            raise ModelError(f"unknown forced-response quantity {q!r}", field="quantity",
                             hint=f"quantities: {', '.join(FORCED_QUANTITIES)}")
        keys = FORCED_QUANTITIES[q]
        for k in ("mount", "frequencies_hz", "excite", "axis", "orders", "rpm"):
            v = getattr(self, k)
            if v is not None and k not in keys:
                raise ModelError(f"unknown key {k!r} for {q}", field=k, hint=f"{q} takes {', '.join(keys)}")
            if hasattr(v, "tolist") and not isinstance(v, (list, tuple)):
                v = v.tolist()
            if isinstance(v, list):
                object.__setattr__(self, k, tuple(v))
        required = {"transmitted_force_n": ("mount", "frequencies_hz", "excite"), "loss_peak_hz": ("mount", "axis"),
                    "max_order_mount_force_n": ("rpm",)}[q]
        for k in required:
            if getattr(self, k) is None:
                raise ModelError(f"{q}: missing {k}", field=k, hint=f"{q} takes {', '.join(keys)}")
        self._check_values()

    def _check_values(self):
        def numbers(v):
            return isinstance(v, tuple) and len(v) > 0 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        if self.frequencies_hz is not None and not (numbers(self.frequencies_hz)
                                                    and all(x > 0 for x in self.frequencies_hz)):
            raise ModelError(f"frequencies_hz must be a list of positive numbers, got {self.frequencies_hz!r}",
                             field="frequencies_hz", hint="e.g. frequencies_hz = [25.0, 30.0]")
        if self.axis is not None and self.axis not in _AXES:
            raise ModelError(f"axis must be one of {', '.join(_AXES)}, got {self.axis!r}", field="axis")
        if self.orders is not None and not (numbers(self.orders) and all(x > 0 for x in self.orders)):
            raise ModelError(f"orders must be a list of positive numbers, got {self.orders!r}", field="orders",
                             hint="e.g. orders = [1, 2]")
        if self.rpm is not None and not (numbers(self.rpm) and len(self.rpm) == 3 and 0 < self.rpm[0] <= self.rpm[1]
                                         and self.rpm[2] > 0):
            raise ModelError(f"rpm must be [start, stop, step] with 0 < start <= stop and step > 0, got "
                             f"{self.rpm!r}", field="rpm", hint="e.g. rpm = [600, 3000, 50]")
        for k in ("mount", "excite"):
            v = getattr(self, k)
            if v is not None and (not isinstance(v, str) or not v):
                raise ModelError(f"{k} must be a non-empty string, got {v!r}", field=k)

    @property
    def label(self) -> str:
        """A short label: ``transmitted_force_n[mount1]``."""
        where = ",".join(x for x in (self.mount, self.axis) if x) or "all mounts"
        return f"{self.quantity}[{where}]"


def _mount_index(system, name) -> int:
    names = [m.name for m in system.mounts]
    if name not in names:
        raise ModelError(f"unknown mount {name!r}", field="mount", hint=f"mounts: {', '.join(names)}")
    return names.index(name)


def check_quantity(system, q: ForcedQuantity) -> None:
    """What ``q`` names exists on ``system``: the mount, the axis's dynamic model, the excitation.

    Raises ModelError (field ``mount``, ``axis`` or ``excite``).
    """
    if q.mount is not None:
        j = _mount_index(system, q.mount)
        if q.axis is not None and system.mounts[j].dynamic[_AXES.index(q.axis)] is None:
            raise ModelError(f"{q.mount} has no dynamic model on its {q.axis} axis", field="axis",
                             hint="loss_peak_hz needs an axis with a dynamic stiffness")
    if q.excite is not None:
        from engsim.analysis.frf import parse_excitation
        from engsim.errors import OptionError
        try:
            parse_excitation(q.excite, system)
        except OptionError as exc:
            raise ModelError(str(exc), field="excite", hint="torque:AXIS[@BODY] or force:AXIS[@POINT]") from None


def loss_peak_hz(model, *, scan=LOSS_SCAN_HZ) -> float:
    """Hz: the frequency of the loss-angle peak of a dynamic model: the largest interior local maximum of
    ``angle(k*(f))`` (a hydromount's ``c_r`` lifts the loss angle again far above its track peak).

    A logarithmic scan over ``scan`` (lo, hi, n), refined by a bounded search between the neighbours
    of the scan's largest value (to ~1e-10 relative).  Raises ModelError where the peak lies at an end
    of the scan (no interior peak).
    """
    from scipy.optimize import minimize_scalar
    lo, hi, n = scan
    f = np.geomspace(lo, hi, int(n))
    d = np.angle(model.complex_stiffness(f))
    peaks = np.flatnonzero((d[1:-1] > d[:-2]) & (d[1:-1] >= d[2:])) + 1  # interior local maxima
    i = int(peaks[np.argmax(d[peaks])]) if peaks.size else 0
    if i == 0:
        raise ModelError(f"the loss angle has no peak between {lo:g} and {hi:g} Hz", field="axis",
                         hint="loss_peak_hz needs a model whose loss angle peaks inside the band")
    a, b = math.log(f[i - 1]), math.log(f[i + 1])
    res = minimize_scalar(lambda x: -float(np.angle(model.complex_stiffness(math.exp(x)))), bounds=(a, b),
                          method="bounded", options={"xatol": 1e-12})
    return float(math.exp(res.x))


def _crank_train_needed(crank_train):
    if crank_train is None:
        raise ModelError("max_order_mount_force_n needs the input's [crank_train]", field="quantity",
                         hint="add a [crank_train] to the input file, or use transmitted_force_n")


def evaluate(system, q: ForcedQuantity, *, crank_train=None) -> float:
    """The value of ``q`` for ``system`` (N or Hz; ``crank_train``: the input's, for the order force).

    Raises
    ------
    ModelError
        A mount, axis or excitation the model does not have, or no crank train where one is needed.
    """
    if q.quantity == "loss_peak_hz":
        j = _mount_index(system, q.mount)
        model = system.mounts[j].dynamic[_AXES.index(q.axis)]
        if model is None:
            raise ModelError(f"{q.mount} has no dynamic model on its {q.axis} axis", field="axis",
                             hint="loss_peak_hz needs an axis with a dynamic stiffness")
        return loss_peak_hz(model)
    if q.quantity == "transmitted_force_n":
        from engsim.analysis.frf import frequency_response, parse_excitation
        from engsim.errors import OptionError
        j = _mount_index(system, q.mount)
        try:
            ex = parse_excitation(q.excite, system)
        except OptionError as exc:
            raise ModelError(str(exc), field="excite") from None
        r = frequency_response(system, ex, np.array(q.frequencies_hz, float))
        return float(np.max(force_magnitude(r.mount_forces[:, j])))
    from engsim.analysis.orders import order_response, rpm_range
    _crank_train_needed(crank_train)
    rpms = rpm_range(*q.rpm)
    r = order_response(system, crank_train, rpms, None if q.orders is None else np.array(q.orders, float))
    peak = r.peak_mount_force()  # (nr, no, m)
    if q.mount is not None:
        peak = peak[..., _mount_index(system, q.mount)]
    return float(np.max(peak))


def evaluate_all(system, quantities, *, crank_train=None) -> np.ndarray:
    """(q,) float: :func:`evaluate` of each quantity."""
    return np.array([evaluate(system, q, crank_train=crank_train) for q in quantities], float)


@dataclass(frozen=True)
class ForcedSensitivities:
    """Derivatives of forced-response quantities by the parameters, by central differences.

    Attributes
    ----------
    quantities : tuple of ForcedQuantity
    values : (q,) float
        At the parameter set's base model.
    derivatives : (q, p) float
        Per unit of each parameter in the file's units (N or Hz per unit).
    normalized : (q, p) float
        ``(x / value) d value / d x``: the relative change per relative change (0 where the value is 0).
    names : tuple of str
        The parameters' scalar names.
    method : str
        ``"by differences"`` (central, relative step :data:`DIFFERENCE_STEP`; forward where the step
    down leaves the model, e.g. at ``k_b = 0``).
    """

    quantities: tuple
    values: np.ndarray
    derivatives: np.ndarray
    normalized: np.ndarray
    names: tuple
    method: str = "by differences"


def forced_sensitivities(parameters, quantities, *, crank_train=None,
                         step: float = DIFFERENCE_STEP) -> ForcedSensitivities:
    """The derivatives of ``quantities`` by every entry of ``parameters`` (a ParameterSet), by central
    differences of relative step ``step`` about the base model.

    Raises
    ------
    ModelError
        As :func:`evaluate`, or a step that makes the model unphysical (naming the entry).
    """
    qs = tuple(quantities)
    x0 = parameters.as_vector()
    base = parameters.with_vector(x0)
    f0 = evaluate_all(base, qs, crank_train=crank_train)
    d = np.zeros((len(qs), len(x0)))
    for i, x in enumerate(x0):
        h = step * max(abs(x), 1.0)
        up, dn = x0.copy(), x0.copy()
        up[i] += h
        dn[i] -= h
        fu = evaluate_all(parameters.with_vector(up), qs, crank_train=crank_train)
        try:
            fd = evaluate_all(parameters.with_vector(dn), qs, crank_train=crank_train)
            d[:, i] = (fu - fd) / (2 * h)
        except ModelError:  # the step down leaves the model (k_b = 0): the forward difference
            d[:, i] = (fu - f0) / h
    with np.errstate(divide="ignore", invalid="ignore"):
        norm = np.where(f0[:, None] != 0, d * x0[None, :] / f0[:, None], 0.0)
    return ForcedSensitivities(quantities=qs, values=f0, derivatives=d, normalized=norm, names=parameters.names)


@dataclass(frozen=True)
class ForcedOptimum:
    """The result of :func:`minimize_forced`.

    Attributes
    ----------
    vector : (p,) float
        The best design found (file units).
    objective : float
        Its objective value.
    constraints : (c,) float
        Its constraint quantities' values.
    feasible : bool
        Every constraint within its bounds (to :data:`FEASIBLE_TOL` relative).
    system : EngineSystem
        The model at ``vector``.
    method : str
        ``"SLSQP, gradients by differences"``.
    """

    vector: np.ndarray
    objective: float
    constraints: np.ndarray
    feasible: bool
    system: object
    method: str = "SLSQP, gradients by differences"


#: Relative tolerance of a constraint's bound in :attr:`ForcedOptimum.feasible`.
FEASIBLE_TOL = 1e-6


def minimize_forced(parameters, objective: ForcedQuantity, *, maximize: bool = False, constraints=(),
                    crank_train=None, starts: int = 5) -> ForcedOptimum:
    """Minimize (or maximize) a forced-response quantity over the bounded entries of ``parameters``.

    ``constraints``: ``(ForcedQuantity, min or None, max or None)`` triples.  SLSQP from the base model and
    ``starts - 1`` further points spread evenly inside the bounds (the best feasible result wins), its
    gradients by central differences.  Every entry needs finite bounds.

    Raises
    ------
    ModelError
        An entry without finite bounds, or as :func:`evaluate`.
    """
    from scipy.optimize import minimize
    lo, hi = parameters.bounds()
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ModelError("every parameter of a forced-response optimization needs finite bounds", field="bounds",
                         hint="give each variable min and max")
    span = np.where(hi > lo, hi - lo, 1.0)
    sign = -1.0 if maximize else 1.0
    cons = tuple(constraints)

    def at(u):
        return parameters.with_vector(lo + np.clip(u, 0.0, 1.0) * (hi - lo))

    def fobj(u):
        return sign * evaluate(at(u), objective, crank_train=crank_train)

    def fcon(u):
        s = at(u)
        out = []
        for q, cmin, cmax in cons:
            v = evaluate(s, q, crank_train=crank_train)
            out += ([(v - cmin) / max(abs(cmin), 1.0)] if cmin is not None else []) + \
                   ([(cmax - v) / max(abs(cmax), 1.0)] if cmax is not None else [])
        return np.array(out)

    x0 = np.clip((parameters.as_vector() - lo) / span, 0.0, 1.0)
    seeds = [x0] + [np.full_like(x0, (k + 0.5) / (starts - 1)) for k in range(max(starts - 1, 0))]
    best = None
    for u0 in seeds:
        res = minimize(fobj, u0, method="SLSQP", bounds=[(0.0, 1.0)] * len(x0),
                       constraints=[{"type": "ineq", "fun": fcon}] if cons else [],
                       options={"ftol": 1e-12, "maxiter": 200, "eps": DIFFERENCE_STEP})
        u = np.clip(res.x, 0.0, 1.0)
        ok = not cons or bool(np.all(fcon(u) >= -FEASIBLE_TOL))
        key = (not ok, float(fobj(u)))
        if best is None or key < best[0]:
            best = (key, u)
    u = best[1]
    system = at(u)
    values = np.array([evaluate(system, q, crank_train=crank_train) for q, _, _ in cons], float)
    return ForcedOptimum(vector=lo + u * (hi - lo), objective=evaluate(system, objective, crank_train=crank_train),
                         constraints=values, feasible=not best[0][0], system=system)


@dataclass(frozen=True)
class ForcedMonteCarlo:
    """A Monte Carlo study of forced-response quantities (:func:`forced_monte_carlo`).

    Attributes
    ----------
    names : tuple of str
        The parameters varied (scalar names).
    samples : (N, p) float
        Each case's parameter values (file units).
    quantities : tuple of ForcedQuantity
    values : (N, q) float
        Each case's quantities (N or Hz).
    nominal : (q,) float
        At the base model.
    """

    names: tuple
    samples: np.ndarray
    quantities: tuple
    values: np.ndarray
    nominal: np.ndarray

    @property
    def mean(self) -> np.ndarray:
        """(q,) the sample mean of each quantity."""
        return self.values.mean(axis=0)

    @property
    def std(self) -> np.ndarray:
        """(q,) the sample standard deviation (ddof 1) of each quantity."""
        return self.values.std(axis=0, ddof=1) if len(self.values) > 1 else np.zeros(self.values.shape[1])

    def share_within(self, j: int, lo: float = -math.inf, hi: float = math.inf) -> float:
        """The share (0..1) of the cases whose quantity ``j`` lies in ``[lo, hi]``."""
        v = self.values[:, j]
        return float(np.mean((v >= lo) & (v <= hi)))


def forced_monte_carlo(parameters, quantities, tolerance_percent, *, samples: int = 100, seed: int = 0,
                       distribution: str = "normal", sigma_level: float = 3.0,
                       crank_train=None) -> ForcedMonteCarlo:
    """The forced-response quantities over a seeded sample of the entries of ``parameters`` about the base.

    As a study's ``[monte_carlo]``: each entry ``x`` becomes ``x (1 + t e)`` with ``t`` its
    ``tolerance_percent`` / 100 (one number for all, or one per entry) and ``e`` uniform in [-1, 1]
    (``distribution = "uniform"``) or normal with standard deviation ``1 / sigma_level`` (the tolerance is
    ``sigma_level`` sigma).  Each case is a model of its own (:meth:`ParameterSet.with_vector`), so the
    dynamic-model parameters move, which the kernel's arrays do not hold.

    Raises
    ------
    ModelError
        A bad count, tolerance or distribution; a case that is not physical (naming the entry).
    """
    qs = tuple(quantities)
    x0 = parameters.as_vector()
    tol = np.broadcast_to(np.asarray(tolerance_percent, float), x0.shape) / 100.0
    if not (isinstance(samples, int) and not isinstance(samples, bool) and samples >= 1):
        raise ModelError(f"samples must be a positive integer, got {samples!r}", field="samples")
    if not np.all(np.isfinite(tol) & (tol >= 0) & (tol < 1)):
        raise ModelError("tolerance_percent must be in [0, 100)", field="tolerance_percent")
    if distribution not in ("normal", "uniform"):
        raise ModelError(f"unknown distribution {distribution!r}", field="distribution", hint="normal or uniform")
    rng = np.random.default_rng(seed)
    e = rng.uniform(-1.0, 1.0, (samples, len(x0))) if distribution == "uniform" else \
        rng.normal(0.0, 1.0 / sigma_level, (samples, len(x0)))
    xs = x0[None, :] * (1.0 + tol[None, :] * e)
    values = np.array([evaluate_all(parameters.with_vector(x), qs, crank_train=crank_train) for x in xs])
    nominal = evaluate_all(parameters.with_vector(x0), qs, crank_train=crank_train)
    return ForcedMonteCarlo(names=parameters.names, samples=xs, quantities=qs, values=values, nominal=nominal)
