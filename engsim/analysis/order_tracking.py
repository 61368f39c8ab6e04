"""Order tracking of a time history: each engine order's complex amplitude against rpm.  numpy only.

The method is a Fourier projection in the crank-angle domain (not a Vold-Kalman filter): the history
``y(t)`` and the crank angle ``phi(t)`` (monotone) are resampled at equal steps of crank angle over a
window of whole engine cycles (``window_cycles`` cycles of ``cycle_turns`` crank turns), each sample
weighted by a Hann window in crank angle, and the order ``k``'s amplitude is

    ``Y_k = 2 sum_j w_j y(phi_j) exp(-i k phi_j) / sum_j w_j``

so that ``y = Re(Y_k exp(i k phi))`` for a steady order, as the analytic side writes it.  Windows step by
one cycle; each track point is placed at the window's mean speed ``60 (phi_b - phi_a) / (2 pi (t_b - t_a))``.

Exactness: over a window of ``T = window_cycles * cycle_turns`` turns the Hann-weighted projections of two
orders whose difference is a multiple of ``1 / T`` and at least ``2 / T`` are orthogonal, and the equally
spaced samples (``samples_per_turn`` above twice the highest order present) make the sum exact, so a signal
made of the tracked orders with constant amplitudes is resolved to round-off whatever ``phi(t)``'s shape
(the resampling's own error aside).  An amplitude that varies linearly with crank angle is exact at the
window's centre (the window is symmetric); its leakage into the other orders is second order in the
amplitude's relative change over a window.  The resampling interpolates ``y(t)`` and ``t(phi)`` with
four-point Lagrange polynomials on the given samples (error ``O((omega h)^4)``, ``h`` the sample spacing):
at 40 samples per period of the highest order about ``1e-5`` of the amplitude.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engsim.errors import OptionError

__all__ = ["OrderTracks", "track_orders", "check_orders", "interpolate4", "WINDOW_CYCLES"]

#: Engine cycles in one tracking window (2: the Hann window separates orders half an order apart on a
#: four-stroke, one order apart on a two-stroke, and the speed changes little across it).
WINDOW_CYCLES = 2


@dataclass(frozen=True)
class OrderTracks:
    """The tracked orders of a history.

    Attributes
    ----------
    rpm : (nw,) float
        Each window's mean crank speed, rev/min.
    time : (nw,) float
        Each window's centre in time (s; the time at its centre crank angle).
    orders : (no,) float
    amplitude : (nw, no, ...) complex
        ``Y_k`` of each window and order, the history's trailing shape kept (``y = Re(Y_k exp(i k phi))``).
    window_turns : float
        Crank turns in one window.
    """

    rpm: np.ndarray
    time: np.ndarray
    orders: np.ndarray
    amplitude: np.ndarray
    window_turns: float


def interpolate4(x, y, xq) -> np.ndarray:
    """Four-point Lagrange interpolation of samples ``y`` (n, ...) at increasing ``x`` (n,) to ``xq`` (q,).

    Parameters
    ----------
    x : (n,) float
        Increasing, ``n >= 4``.
    y : (n, ...) float
    xq : (q,) float
        Within ``[x[0], x[-1]]``.

    Returns
    -------
    numpy.ndarray
        ``(q, ...)``: exact for cubics; the two nodes either side of each point (one-sided at the ends).
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    xq = np.asarray(xq, float)
    i = np.clip(np.searchsorted(x, xq, side="right") - 2, 0, x.size - 4)
    nodes = x[i[:, None] + np.arange(4)]  # (q, 4)
    w = np.ones((xq.size, 4))
    for a in range(4):
        for b in range(4):
            if a != b:
                w[:, a] *= (xq - nodes[:, b]) / (nodes[:, a] - nodes[:, b])
    vals = y[i[:, None] + np.arange(4)]  # (q, 4, ...)
    return np.einsum("qa,qa...->q...", w, vals)


def check_orders(orders, window_turns: float) -> np.ndarray:
    """The orders as an array, checked: positive, multiples of ``1 / window_turns``, none closer than
    ``2 / window_turns`` (the Hann window's separation).

    Parameters
    ----------
    orders : sequence of float
    window_turns : float
        Crank turns of one tracking window.

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    OptionError
        Orders the window cannot separate.
    """
    k = np.atleast_1d(np.asarray(orders, float))
    if k.ndim != 1 or k.size == 0 or not np.all(np.isfinite(k)) or np.any(k <= 0):
        raise OptionError(f"orders must be positive numbers, got {orders!r}")
    bins = k * window_turns
    if np.any(np.abs(bins - np.round(bins)) > 1e-9):
        raise OptionError(f"orders must be multiples of {1 / window_turns:g} (one over the window's "
                          f"{window_turns:g} turns), got {orders!r}")
    d = np.abs(np.round(bins)[:, None] - np.round(bins)[None, :])
    if np.any((d > 0) & (d < 2)):
        raise OptionError(f"orders closer than {2 / window_turns:g} are not separated by a window of "
                          f"{window_turns:g} turns; track fewer orders or use more window cycles")
    return k


def track_orders(time, phase, signal, orders, *, cycle_turns: float = 2.0, window_cycles: int = WINDOW_CYCLES,
                 samples_per_turn: int | None = None) -> OrderTracks:
    """Each order's complex amplitude over sliding windows of whole cycles (see the module docstring).

    Parameters
    ----------
    time : (n,) float
        s, increasing (``n >= 4``).
    phase : (n,) float
        Crank angle at each time, rad, increasing.
    signal : (n, ...) float
        The history (any trailing shape, e.g. mounts x axes).
    orders : sequence of float
        Orders to track; differences multiples of ``1 / (window_cycles * cycle_turns)``, at least twice that.
    cycle_turns : float
        Crank turns of one engine cycle (2 for a four-stroke, 1 for a two-stroke).
    window_cycles : int
        Cycles per window (windows step by one cycle).
    samples_per_turn : int, optional
        Samples per crank turn in a window; default ``max(64, 16 * ceil(max order))``.

    Returns
    -------
    OrderTracks

    Raises
    ------
    OptionError
        Orders the window cannot separate, a history shorter than one window, or a non-increasing phase.
    """
    t = np.asarray(time, float)
    ph = np.asarray(phase, float)
    y = np.asarray(signal, float)
    if t.ndim != 1 or t.size < 4 or ph.shape != t.shape or y.shape[0] != t.size:
        raise OptionError("time, phase and signal must share their first length (at least 4 samples)")
    if np.any(np.diff(t) <= 0) or np.any(np.diff(ph) <= 0):
        raise OptionError("time and phase must increase (a run at a positive crank speed)")
    if not (isinstance(window_cycles, (int, np.integer)) and window_cycles >= 1):
        raise OptionError(f"window_cycles must be a whole number of cycles >= 1, got {window_cycles!r}")
    turns = float(window_cycles * cycle_turns)
    k = check_orders(orders, turns)
    spt = int(samples_per_turn or max(64, 16 * int(np.ceil(k.max()))))
    cycle = 2 * np.pi * cycle_turns
    span = turns * 2 * np.pi
    n_win = int(np.floor((ph[-1] - ph[0] - span) / cycle + 1e-9)) + 1
    if n_win < 1:
        raise OptionError(f"the history turns the crank {(ph[-1] - ph[0]) / (2 * np.pi):.3g} times, less than one "
                          f"window of {turns:g} turns")
    m = int(round(spt * turns))
    u = (np.arange(m) + 0.5) / m  # midpoints: equally spaced, symmetric about the window's centre
    hann = np.sin(np.pi * u) ** 2
    starts = ph[0] + cycle * np.arange(n_win)
    grid = starts[:, None] + span * u[None, :]  # (nw, m)
    tq = interpolate4(ph, t, grid.ravel())
    yq = interpolate4(t, y.reshape(t.size, -1), tq).reshape((n_win, m) + y.shape[1:])
    basis = np.exp(-1j * grid[:, :, None] * k[None, None, :]) * hann[None, :, None]  # (nw, m, no)
    amp = 2.0 * np.einsum("wmo,wm...->wo...", basis, yq) / hann.sum()
    ends = interpolate4(ph, t, np.concatenate([starts, starts + span]))
    ta, tb = ends[:n_win], ends[n_win:]
    rpm = 60.0 * span / (2 * np.pi * (tb - ta))
    tc = interpolate4(ph, t, starts + span / 2)
    return OrderTracks(rpm=rpm, time=tc, orders=k, amplitude=amp, window_turns=turns)
