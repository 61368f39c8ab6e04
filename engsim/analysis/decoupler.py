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
