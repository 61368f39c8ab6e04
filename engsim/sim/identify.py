"""Frequency, damping and mode-shape identification from time series (numpy/scipy only).

Time is axis 0 of every series.  Methods:

- :func:`fft_peak` -- Hann-windowed FFT peak with parabolic (log) interpolation
- :func:`fit_damped_sine` -- least-squares fit of ``e^{-s t}(a cos wt + b sin wt) + c``
  (variable projection: ``w`` and ``s`` nonlinear, ``a, b, c`` linear); beats
  the FFT bin resolution by orders of magnitude on clean signals
- :func:`era` -- Eigensystem Realization Algorithm on a multichannel free
  response: all frequencies, dampings and shapes at once, no prior shapes
- :func:`mac`, :func:`pair_modes` -- modal assurance criterion and pairing
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engsim.errors import OptionError

__all__ = ["fft_peak", "SineFit", "fit_damped_sine", "EraResult", "era", "mac", "pair_modes"]


def fft_peak(t, y) -> float:
    """Frequency (Hz) of the largest spectral peak of ``y(t)`` (uniform ``t``)."""
    y = np.asarray(y, float) - np.mean(y)
    dt = t[1] - t[0]
    n = len(y)
    spec = np.abs(np.fft.rfft(y * np.hanning(n), n=4 * n))
    k = int(np.argmax(spec[1:-1])) + 1
    a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
    shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
    return (k + shift) / (4 * n * dt)


@dataclass(frozen=True)
class SineFit:
    """Result of :func:`fit_damped_sine`: ``freq_hz`` (damped), ``decay`` (1/s),
    ``amplitude``, ``residual`` (RMS of the fit error / RMS of the signal),
    ``cycles`` (the record's length in periods of ``freq_hz``) and the error
    bounds ``freq_error_hz`` and ``decay_error`` (1/s).

    The bounds are those of the linearized least-squares estimate: a
    contamination ``e`` of the signal moves the parameters by
    ``(J^T J)^-1 J^T e``, so parameter ``k`` moves by at most
    ``|e| sqrt((J^T J)^-1_kk)`` (Cauchy-Schwarz), with ``J`` the Jacobian at
    the solution and ``|e|`` taken as the norm of the fit residual.  For a
    record of ``n`` cycles this is about ``sqrt(12) residual / (2 pi n)`` in
    relative frequency.  (The part of a contamination that the model itself
    can represent is invisible in the residual; for other modes' sinusoids
    over a few cycles it is a small share.)
    """

    freq_hz: float
    decay: float
    amplitude: float
    residual: float
    cycles: float = float("nan")
    freq_error_hz: float = float("nan")
    decay_error: float = float("nan")

    @property
    def damping_ratio(self) -> float:
        w = 2 * np.pi * self.freq_hz
        return self.decay / np.hypot(self.decay, w)

    @property
    def freq_rel_error(self) -> float:
        """Bound of the relative frequency error, ``freq_error_hz / freq_hz``."""
        return self.freq_error_hz / self.freq_hz if self.freq_hz else float("inf")

    @property
    def damping_ratio_error(self) -> float:
        """Bound of the damping-ratio error (the decay's bound over the natural angular frequency)."""
        return self.decay_error / (float(np.hypot(self.decay, 2 * np.pi * self.freq_hz)) or 1.0)


#: Gauss-Newton iterations of :func:`fit_damped_sine` before it falls back to
#: scipy's trust-region solver (from a start within a few percent of the
#: frequency it converges to round-off in 3 to 6).
_GN_ITERATIONS = 25


def _model(t, p, damped, harmonics=1):
    """The fitted signal and its Jacobian; parameters ``(a, b, c, w[, s][, a2, b2, ...])``."""
    a, b, c, w = p[:4]
    s = p[4] if damped else 0.0
    e = np.exp(-s * t) if damped else np.ones_like(t)
    cw, sw = np.cos(w * t), np.sin(w * t)
    fit = e * (a * cw + b * sw) + c
    dw = e * t * (b * cw - a * sw)
    cols = [e * cw, e * sw, np.ones_like(t), dw]
    if damped:
        cols.append(-t * e * (a * cw + b * sw))
    hp = p[5 if damped else 4:]
    for k in range(2, harmonics + 1):
        ak, bk = hp[2 * (k - 2):2 * (k - 1)]
        ck, sk = np.cos(k * w * t), np.sin(k * w * t)
        fit = fit + ak * ck + bk * sk
        dw += k * t * (bk * ck - ak * sk)
        cols += [ck, sk]
    cols[3] = dw
    return fit, np.column_stack(cols)


def _gauss_newton(t, y, w0, damped, harmonics=1):
    """Gauss-Newton on all parameters; None when it does not converge."""
    e = np.ones_like(t)
    lin = np.column_stack([np.cos(w0 * t), np.sin(w0 * t), e])
    coef, *_ = np.linalg.lstsq(lin, y, rcond=None)
    p = np.concatenate([coef, [w0, 0.0] if damped else [w0], np.zeros(2 * (harmonics - 1))])
    for _ in range(_GN_ITERATIONS):
        fit, jac = _model(t, p, damped, harmonics)
        step, *_ = np.linalg.lstsq(jac, y - fit, rcond=None)
        if not np.all(np.isfinite(step)):
            return None
        p = p + step
        if abs(step[3]) <= 1e-13 * abs(p[3]) and (not damped or abs(step[4]) <= 1e-13 * abs(p[3])):
            return p
    return None


def fit_damped_sine(t, y, *, f0: float | None = None, damped: bool = True, harmonics: int = 1) -> SineFit:
    """Fit ``y = e^{-s t} (a cos 2 pi f t + b sin 2 pi f t) + c``.

    ``f0`` is the starting frequency (default: :func:`fft_peak`); with
    ``damped=False`` the decay ``s`` is fixed at 0.  ``harmonics`` > 1 (only
    with ``damped=False``) adds ``a_k cos 2 pi k f t + b_k sin 2 pi k f t``
    for k = 2 .. harmonics: the periodic motion of a nonlinear oscillator,
    whose harmonics would otherwise bias a short record's frequency.
    Gauss-Newton on all parameters (analytic Jacobian), with scipy's
    trust-region least squares as the fallback; the result carries its
    error bounds (:class:`SineFit`).
    """
    if not (isinstance(harmonics, (int, np.integer)) and harmonics >= 1) or (damped and harmonics > 1):
        raise OptionError(f"harmonics must be an integer >= 1 (> 1 only with damped=False), got {harmonics!r}")
    t = np.asarray(t, float)
    t = t - t[0]
    y = np.asarray(y, float)
    scale = np.max(np.abs(y)) or 1.0
    y = y / scale
    f0 = fft_peak(t, y) if f0 is None else f0
    p = _gauss_newton(t, y, 2 * np.pi * f0, damped, harmonics)
    if p is None or p[3] <= 0:
        p = _trust_region(t, y, f0, damped)
        harmonics = 1
    fit, jac = _model(t, p, damped, harmonics)
    res = y - fit
    rms = np.sqrt(np.mean(res ** 2)) / (np.sqrt(np.mean((y - y.mean()) ** 2)) or 1.0)
    try:
        cov = np.linalg.inv(jac.T @ jac)
        bounds = np.linalg.norm(res) * np.sqrt(np.abs(np.diag(cov)))
    except np.linalg.LinAlgError:
        bounds = np.full(jac.shape[1], np.inf)
    freq = float(p[3] / (2 * np.pi))
    return SineFit(freq_hz=freq, decay=float(p[4]) if damped else 0.0,
                   amplitude=float(np.hypot(p[0], p[1]) * scale), residual=float(rms),
                   cycles=float(freq * (t[-1] + (t[1] - t[0] if len(t) > 1 else 0.0))),
                   freq_error_hz=float(bounds[3] / (2 * np.pi)),
                   decay_error=float(bounds[4]) if damped else 0.0)


def _trust_region(t, y, f0, damped):
    """The fallback: variable projection (``w``, ``s`` nonlinear) with scipy's least squares."""

    def basis(p):
        w = 2 * np.pi * p[0]
        e = np.exp(-p[1] * t) if damped else 1.0
        return np.column_stack([e * np.cos(w * t), e * np.sin(w * t), np.ones_like(t)])

    def resid(p):
        b = basis(p)
        coef, *_ = np.linalg.lstsq(b, y, rcond=None)
        return b @ coef - y

    # with damped=False the decay p[1] is never read: only the frequency is fitted
    p0 = [f0, 0.0] if damped else [f0]
    scale_x = [max(f0, 1e-3) * 1e-3, 1e-3][:len(p0)]
    import scipy.optimize  # the fallback only: its import costs 0.4 s
    sol = scipy.optimize.least_squares(resid, p0, x_scale=scale_x, xtol=1e-15, ftol=1e-15, gtol=1e-15,
                                       max_nfev=200)
    coef, *_ = np.linalg.lstsq(basis(sol.x), y, rcond=None)
    w = 2 * np.pi * sol.x[0]
    return np.concatenate([coef, [w, sol.x[1]] if damped else [w]])


@dataclass(frozen=True)
class EraResult:
    """Identified modes (ascending frequency): ``freq_hz`` (n,), ``damping_ratio`` (n,),
    ``shapes`` (channels, n) real, each column's largest entry +1, and the
    singular values of the Hankel matrix (for order selection)."""

    freq_hz: np.ndarray
    damping_ratio: np.ndarray
    shapes: np.ndarray
    singular_values: np.ndarray


def era(y, dt: float, n_modes: int, *, rows: int | None = None, cols: int | None = None, row_step: int = 1,
        col_step: int = 1) -> EraResult:
    """Eigensystem Realization Algorithm on one free response or several.

    Parameters
    ----------
    y : (nt, nch) or (nrun, nt, nch) float
        Free responses (time axis 0 of each), e.g. the 6n DOF of runs from generic initial states;
        ``y[r, k] = C A^k x0_r``.  One run excites one direction of each eigenspace only, so a mode of
        multiplicity m (a symmetric layout's repeated pair) needs at least m runs: their Hankel blocks
        stand side by side and span the whole eigenspace.
    dt : float, s
    n_modes : int
        Number of oscillatory modes; the realization order is ``2 n_modes``.
    rows, cols : int, optional
        Block rows (time lags) and columns (time shifts) of the Hankel matrices.
    row_step, col_step : int
        Spacing, in samples, of the rows' lags and of the columns' shifts.  The realization needs only that
        the second matrix is the first shifted by ONE sample (``H1 = O A X``), so the lags may be spread
        (``O = [C; C A^s; C A^2s; ...]``) to span the slowest mode's period while the sampling keeps the
        fastest: a 1 Hz and a 300 Hz mode in one record.  Frequencies come from the one-sample ``A``.
    """
    y = np.asarray(y, float)
    runs = y[None] if y.ndim == 2 else y
    _, nt, nch = runs.shape
    order = 2 * n_modes
    row_step, col_step = max(1, int(row_step)), max(1, int(col_step))
    rows = rows or max(order, min(nt // (3 * row_step), 40))
    span = (rows - 1) * row_step + 2  # samples one column needs: its lags and the one-sample shift
    cols = cols or max((nt - span) // col_step + 1, 0)
    if cols < 1 or cols * len(runs) < order or rows * nch < order or nt < span:
        raise OptionError(f"time series too short for ERA of order {order} ({nt} samples)")
    idx = (np.arange(rows) * row_step)[:, None] + (np.arange(cols) * col_step)[None, :]
    h0 = np.hstack([r[idx].transpose(0, 2, 1).reshape(rows * nch, cols) for r in runs])
    h1 = np.hstack([r[idx + 1].transpose(0, 2, 1).reshape(rows * nch, cols) for r in runs])
    u, s, vt = np.linalg.svd(h0, full_matrices=False)
    u, sn, vt = u[:, :order], s[:order], vt[:order]
    sq = np.sqrt(sn)
    a = (u.T @ h1 @ vt.T) / sq[:, None] / sq[None, :]
    c = (u * sq)[:nch]
    mu, psi = np.linalg.eig(a)
    lam = np.log(mu.astype(complex)) / dt
    keep = np.where(lam.imag > 0)[0]
    keep = keep[np.argsort(lam.imag[keep])]
    lam = lam[keep]
    shapes = c @ psi[:, keep]
    lead = shapes[np.argmax(np.abs(shapes), axis=0), np.arange(len(keep))]
    shapes = (shapes / lead).real
    return EraResult(freq_hz=np.abs(lam) / (2 * np.pi), damping_ratio=-lam.real / np.abs(lam),
                     shapes=shapes, singular_values=s)


def mac(a, b, weight=None) -> np.ndarray:
    """Modal assurance criterion between the columns of ``a`` and ``b``:
    ``|a_i^H W b_j|^2 / ((a_i^H W a_i)(b_j^H W b_j))``, ``W`` = identity or
    ``weight`` (the mass matrix gives the mass-weighted MAC, for which distinct
    modes of the same system give exactly 0)."""
    a = np.asarray(a)
    b = np.asarray(b)
    w = np.eye(a.shape[0]) if weight is None else np.asarray(weight)
    num = np.abs(a.conj().T @ w @ b) ** 2
    na = np.einsum("ia,ij,ja->a", a.conj(), w, a).real
    nb = np.einsum("ia,ij,ja->a", b.conj(), w, b).real
    return (num / np.outer(na, nb)).real


def assignment(cost) -> np.ndarray:
    """The assignment of least total cost of a square cost matrix: ``col[i]`` for each row ``i`` (the
    Hungarian method with potentials, O(n^3); numpy only, so that the verifier does not import
    ``scipy.optimize``, 0.2-0.4 s here, for a 6 x 6 to 30 x 30 pairing)."""
    c = np.asarray(cost, float)
    n = c.shape[0]
    if c.shape != (n, n):
        raise ValueError(f"assignment needs a square cost matrix, got {c.shape}")
    inf = np.inf
    u, v = np.zeros(n + 1), np.zeros(n + 1)
    p = np.zeros(n + 1, dtype=int)  # p[j]: the row (1-based) assigned to column j; column 0 is the free one
    way = np.zeros(n + 1, dtype=int)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(n + 1, inf)
        used = np.zeros(n + 1, dtype=bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            cur = c[i0 - 1] - u[i0] - v[1:]  # reduced costs of row i0 against every column
            free = ~used[1:]
            better = free & (cur < minv[1:])
            minv[1:][better] = cur[better]
            way[1:][better] = j0
            cand = np.where(free, minv[1:], inf)
            j1 = int(np.argmin(cand)) + 1
            delta = cand[j1 - 1]
            u[p[used]] += delta
            v[used] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while True:  # augment along the path
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
            if j0 == 0:
                break
    col = np.empty(n, dtype=int)
    col[p[1:] - 1] = np.arange(n)
    return col


def pair_modes(mac_matrix) -> np.ndarray:
    """For each row mode, the column mode paired with it (maximum total MAC)."""
    return assignment(-np.asarray(mac_matrix, float))
