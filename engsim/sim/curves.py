"""Piecewise-linear mount curves built exactly from MuJoCo tendons (no Python in the step loop).

The construction, and why it is exact
-------------------------------------
A MuJoCo tendon with stiffness ``k`` and a two-valued ``springlength``
``[lo, hi]`` (a dead band) has the passive tension

    T(len) = k * (max(len - hi, 0) + min(len - lo, 0))

(no force inside the band, the tendon's stiffness outside it; checked on
every supported MuJoCo, 3.x to 4.2).  Write ``dead(x; lo, hi)`` for the bracket.  A
continuous piecewise-linear function ``h`` through ``(0, 0)`` with breakpoints
``x_0 < ... < x_n`` and segment slopes ``s_0 .. s_{n-1}`` (the end slopes
continued) is exactly

    h(x) = s_r dead(x; -inf, 0) + s_l dead(x; 0, +inf)
           + sum_{x_i > 0 interior} (s_i - s_{i-1}) dead(x; -inf, x_i)
           + sum_{x_i < 0 interior} (s_{i-1} - s_i) dead(x; x_i, +inf)

with ``s_r``/``s_l`` the slopes just right/left of 0 (one tendon with the
band [0, 0] when they are equal): each term adds its slope change beyond its
breakpoint, so both sides agree segment by segment (a softening kink has a
negative slope change, i.e. a tendon of negative stiffness, which MuJoCo
integrates like any other).  :func:`hinge_terms` returns these terms and
:func:`stack_force` evaluates them (the Python mirror of MuJoCo's passive law,
for the tests); infinite band ends become the lengths :data:`NEAR_LENGTH`
and :data:`FAR_LENGTH`, which no tendon of an engine mount can reach.

Why the lower end is not 0: since MuJoCo 4.1 a tendon of NEGATIVE stiffness
whose band starts at exactly 0 gives no force at all, also above the band's
upper end (4.0.1 and 3.x gave ``k * (len - hi)`` there; measured on 3.3.0,
3.8.0, 3.17.0, 4.0.1, 4.1.0 and 4.2.0: stiffness -100, band [0, 1.1],
length 1.2 gives 10 N up to 4.0.1 and 0 from 4.1.0 on, while the band
[1e-9, 1.1] gives 10 N on all of them).  A softening kink is such a tendon,
so 0 standing for minus infinity silently dropped every softening term.

The mount model this realizes (pinned by the issue): the deflection is the
carried point's motion ``u`` relative to the base side, in the mount's axes
fixed to the base, and the force acts at that point along those axes.  Each
axis ``d`` is a PAIR of tendon stacks from the mount point to two anchors on
the base, ``L d`` behind it (stack A, length ``|L d + u|``) and ``L d`` in
front of it (stack B, length ``|L d - u|``), ``L`` = :data:`ANCHOR_LENGTH`.
Stack A carries ``F(x) / 2`` as a function of its extension ``x = len - L``,
stack B ``-F(-x) / 2`` (so that it pushes when A pulls).  With
``delta = d . u`` and ``e = |u_perp|^2 / (2 L)`` the lengths are
``L + delta + e`` and ``L - delta + e`` (to third order), so the force along
``d`` is ``(F(delta + e) + F(delta - e)) / 2``: EXACTLY ``F(delta)`` on a
segment (the second-order terms of the two stacks cancel), and off by at most
``|slope change| * e / 2`` within ``e`` of a kink; the perpendicular force is
``(F(delta + e) - F(delta - e)) / (2 L) * u_perp``, third order.  So unlike
one tendon per axis (whose tension ``T`` adds the geometric stiffness ``T / L``
across the axis: 1e-4 of the rates under a drive torque), the pair has no
geometric stiffness of its own: MuJoCo's tangent stiffness at a loaded
equilibrium equals the pinned model's to the round-off of the lengths.
Viscous damping ``c`` is split as ``c / 2`` on each stack (tendon damping acts
on the length rate whatever the band): ``c`` along the axis, nothing across it.

The element names: ``<mount>_<axis>_a<k>`` / ``<mount>_<axis>_b<k>`` (k-th
term of stack A / B) from the sites ``<mount>_<axis>_anchor_a`` /
``<mount>_<axis>_anchor_b`` on the base, so that a plain MuJoCo reading the
generated MJCF reproduces the curves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engsim.errors import ModelError
from engsim.model.system import EngineSystem, Mount, MountCurve
from engsim.sim.elements import ANCHOR_LENGTH, AXIS_TAGS  # re-exported: the pairs' anchor length, the axis tags

__all__ = ["Hinge", "hinge_terms", "stack_force", "dead_band", "axis_curves", "pair_terms", "add_axis_pair",
           "mount_local_forces", "ANCHOR_LENGTH", "FAR_LENGTH", "NEAR_LENGTH", "AXIS_TAGS"]

#: Band end standing for +infinity (a tendon length no mount of an engine reaches).
FAR_LENGTH = 4.0 * ANCHOR_LENGTH
#: Band end standing for -infinity: a positive length no mount's tendon reaches (an extension of -3/4 of
#: :data:`ANCHOR_LENGTH`); never 0, which MuJoCo 4.1 and later treat as "no spring" for negative stiffness.
NEAR_LENGTH = 0.25 * ANCHOR_LENGTH


@dataclass(frozen=True)
class Hinge:
    """One tendon of a stack: ``k * dead(x; lo, hi)`` of the extension ``x`` (m); ``lo``/``hi`` may be -inf/+inf."""

    lo: float
    hi: float
    stiffness: float


def dead_band(x, lo, hi) -> np.ndarray:
    """``max(x - hi, 0) + min(x - lo, 0)`` (vectorized; infinite ends allowed)."""
    x = np.asarray(x, float)
    return np.maximum(x - hi, 0.0) + np.minimum(x - lo, 0.0)


def hinge_terms(deflection, force) -> tuple:
    """The :class:`Hinge` terms whose sum is the piecewise-linear curve ``(deflection, force)`` everywhere.

    ``deflection`` strictly increasing with one entry 0 where ``force`` is 0
    (a :class:`~engsim.model.system.MountCurve`'s table); beyond the ends the
    end slopes continue, so the outermost breakpoints add no term.
    """
    x = np.asarray(deflection, float)
    f = np.asarray(force, float)
    zero = np.flatnonzero(x == 0.0)
    if x.ndim != 1 or x.size < 2 or x.size != f.size or zero.size != 1 or f[zero[0]] != 0.0 or np.any(np.diff(x) <= 0):
        raise ModelError("a curve needs increasing deflections through (0, 0)", field="curve")
    s = np.diff(f) / np.diff(x)
    z = int(zero[0])
    s_right = s[z] if z < s.size else s[-1]
    s_left = s[z - 1] if z > 0 else s[0]
    out = []
    if s_right == s_left:
        out.append(Hinge(0.0, 0.0, float(s_right)))
    else:
        out.append(Hinge(-np.inf, 0.0, float(s_right)))
        out.append(Hinge(0.0, np.inf, float(s_left)))
    for i in range(z + 1, x.size - 1):  # interior breakpoints above zero
        if s[i] != s[i - 1]:
            out.append(Hinge(-np.inf, float(x[i]), float(s[i] - s[i - 1])))
    for i in range(1, z):  # interior breakpoints below zero
        if s[i - 1] != s[i]:
            out.append(Hinge(float(x[i]), np.inf, float(s[i - 1] - s[i])))
    return tuple(out)


def stack_force(terms, x) -> np.ndarray:
    """Sum of the terms at extensions ``x`` (any shape): the tension of a stack, N."""
    x = np.asarray(x, float)
    return sum((t.stiffness * dead_band(x, t.lo, t.hi) for t in terms), np.zeros_like(x))


def pair_terms(curve: MountCurve) -> tuple:
    """``(terms of stack A, terms of stack B)``: A carries ``F(x) / 2``, B ``-F(-x) / 2``."""
    x, f = curve.deflection_array, curve.force_array
    a = hinge_terms(x, f / 2)
    b = hinge_terms(-x[::-1], -f[::-1] / 2)
    return a, b


def axis_curves(system: EngineSystem, ratio: float | None = None) -> tuple:
    """Per mount, the three STATIC curves MuJoCo builds: the mount's curve on an axis that has one, else the
    straight line of the static rate ``rate / static ratio`` (the mount's ratio, else ``ratio``, else the
    system's, else 1.4: :meth:`~engsim.model.system.EngineSystem.static_ratios`); None for a zero rate."""
    ratios = system.static_ratios(override=ratio) if ratio is not None else system.static_ratios()
    out = []
    for m, r in zip(system.mounts, ratios):
        row = []
        for j in range(3):
            c = m.curves[j]
            if c is None and m.rates[j] > 0:
                c = MountCurve.linear(m.rates[j] / float(r))
            row.append(c)
        out.append(tuple(row))
    return tuple(out)


def _band(lo, hi, length):
    return [NEAR_LENGTH * length / ANCHOR_LENGTH if lo == -np.inf else length + lo,
            FAR_LENGTH * length / ANCHOR_LENGTH if hi == np.inf else length + hi]


def add_axis_pair(spec, base, site_name: str, point, direction, name: str, curve: MountCurve, viscous: float, *,
                  width: float = 0.002, rgba=(0.8, 0.5, 0.1, 1.0), length: float = ANCHOR_LENGTH) -> list:
    """Add one axis's two tendon stacks to ``spec``: anchors at ``point -/+ length * direction`` on ``base`` (a
    spec body; ``point`` in its frame), tendons to the carried body's site ``site_name``.  Returns the names of
    the tendons (A stack first)."""
    point = np.asarray(point, float)
    d = np.asarray(direction, float)
    anchors = {"a": point - length * d, "b": point + length * d}
    names = []
    for side, terms in zip(("a", "b"), pair_terms(curve)):
        anchor = f"{name}_anchor_{side}"
        base.add_site(name=anchor, pos=anchors[side].tolist())
        for k, t in enumerate(terms):
            tname = f"{name}_{side}{k}"
            ten = spec.add_tendon(name=tname, stiffness=[t.stiffness, 0, 0],
                                  damping=[viscous / 2 if k == 0 else 0.0, 0, 0],
                                  springlength=_band(t.lo, t.hi, length), width=width, rgba=list(rgba))
            ten.wrap_site(anchor)
            ten.wrap_site(site_name)
            names.append(tname)
    return names


def mount_local_forces(model, data, system: EngineSystem, *, length: float = ANCHOR_LENGTH) -> np.ndarray:
    """(m, 3) N: each mount's elastic restoring force along its P, Q, R axes as MuJoCo's curve tendons give it at
    ``data``'s state (``mj_forward`` done): stack A's tension minus stack B's, from MuJoCo's own tendon lengths,
    stiffnesses and bands.  Zero for an axis without tendons."""
    import mujoco
    out = np.zeros((system.n_mounts, 3))
    lengths = np.asarray(data.ten_length)
    bands = np.asarray(model.tendon_lengthspring)
    k = np.asarray(model.tendon_stiffness)
    for i, m in enumerate(system.mounts):
        for j, tag in enumerate(AXIS_TAGS):
            for side, sign in (("a", 1.0), ("b", -1.0)):
                n = 0
                while True:
                    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, f"{m.name}_{tag}_{side}{n}")
                    if tid < 0:
                        break
                    x = lengths[tid]
                    out[i, j] += sign * k[tid] * (max(x - bands[tid, 1], 0.0) + min(x - bands[tid, 0], 0.0))
                    n += 1
    return out
